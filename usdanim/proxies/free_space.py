"""What the depth frames saw through: a subset of the scan's frames kept to tell empty space from unseen space
(``FreeSpace``), and the surface points most frames saw past (``seen_through``). Stage frame, metres."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import row_keys
from . import frame_tests

SILHOUETTE_JUMP = 0.03  # m, and growing by SILHOUETTE_GROWTH per m² of depth: a jump between neighbouring pixels


SILHOUETTE_GROWTH = 0.02  # this large is an object's silhouette (``frame_tests.silhouettes``)


# seen_through: no surface where most frames saw this far past it, voted per cell of this size
THROUGH_MARGIN = 0.02  # m


THROUGH_SHARE = 0.5


THROUGH_CELL = 0.02  # m


def depth_silhouettes(depths: np.ndarray, depth_scale: float) -> np.ndarray:
    """``FreeSpace.silhouettes`` of depth images (n, h, w) in 1/depth_scale metres (``frame_tests.silhouettes``)."""
    return frame_tests.silhouettes(depths, float(depth_scale), SILHOUETTE_JUMP, SILHOUETTE_GROWTH)


@dataclass
class FreeSpace:
    """What the depth camera saw through: a subset of the scan's frames, to tell empty space from unseen space.

    depths: (n, h, w) uint16 in 1/depth_scale metres (0 none). world_to_cam: (n, 4, 4) from the stage frame.
    K: (3, 3) of the depth camera. silhouettes: (n, h, ceil(w / 8)) uint8, bits packed along each row
    (``np.packbits``): the pixels next to a jump in depth or to a pixel without depth (``frame_tests.silhouettes``;
    found when not given).
    """

    depths: np.ndarray
    world_to_cam: np.ndarray
    K: np.ndarray
    depth_scale: float = 1000.0
    silhouettes: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.silhouettes is None:
            self.silhouettes = depth_silhouettes(self.depths, self.depth_scale)

    def _arrays(self) -> tuple:
        """(depths, world_to_cam, K, scale, silhouettes) as the compiled loops (``frame_tests``) take them."""
        assert self.silhouettes is not None
        return (self.depths, np.ascontiguousarray(self.world_to_cam, dtype=np.float64),
                np.ascontiguousarray(self.K, dtype=np.float64), float(self.depth_scale), self.silhouettes)  # fmt: skip

    def seen_free(self, points: np.ndarray, margin: float) -> np.ndarray:
        """(n,) bool: some frame saw past the point (n, 3): its depth there is farther than the point + margin."""
        depths, world_to_cam, K, scale, _ = self._arrays()
        return frame_tests.seen_free(_points(points), depths, world_to_cam, K, scale, float(margin))

    def seen_past_share(self, points: np.ndarray, margin: float, occluded: float = 0.05,
                        at_silhouettes: bool = True) -> np.ndarray:  # fmt: skip
        """(n,) the share of the frames that have the point (n, 3) in view, not behind something more than
        ``occluded`` m in front of it, which saw more than ``margin`` past it (0 where none has it in view): a vote
        that depth noise does not tip, where ``seen_free``'s any frame of hundreds does. Unless ``at_silhouettes``,
        a frame has no vote where the point falls on one of its ``silhouettes``: past a 2.5 cm board's edge."""
        view, past = frame_tests.seen_past(_points(points), *self._arrays(), float(margin), float(occluded),
                                           bool(at_silhouettes))  # fmt: skip
        return np.where(view > 0, past / np.maximum(view, 1), 0.0)

    def surface_offsets(self, points: np.ndarray, normals: np.ndarray, occluded: float = 0.05, min_cos: float = 0.3,
                        at_silhouettes: bool = False) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """((n,) m, (n,) int): per point (n, 3) with an outward direction (n, 3), how far in front of the surface
        the depth frames saw along that direction (negative: behind it), the median over the frames that face
        it (within acos ``min_cos``) and see it (not behind something else, more than ``occluded`` m in front of
        it); NaN where none do; and how many did. A median, so depth noise (1-2 cm at 3-4 m) cancels, where a vote
        of 'saw past it' or not counts every frame whose noise fell on the far side. A frame has no say where the
        point falls on one of its ``silhouettes`` (unless ``at_silhouettes``): a pixel at the edge of a 4 cm chair
        leg holds its depth or the floor's, and the leg came out thinner by the pixel's width."""
        residual = frame_tests.offsets(_points(points), _points(normals), *self._arrays(), float(occluded),
                                       float(min_cos), bool(at_silhouettes))  # fmt: skip
        count = np.count_nonzero(np.isfinite(residual), axis=0)
        out = np.full(len(points), np.nan)
        if count.any():
            out[count > 0] = np.nanmedian(residual[:, count > 0], axis=0)
        return out, count


def _points(points: np.ndarray) -> np.ndarray:
    """(n, 3) float64, C order, as the compiled loops take them."""
    return np.ascontiguousarray(np.reshape(points, (-1, 3)), dtype=np.float64)


def seen_through(points: np.ndarray, free_space: FreeSpace, cell: float = THROUGH_CELL) -> np.ndarray:
    """(n,) bool: the surface points (n, 3) that over ``THROUGH_SHARE`` of the depth frames that have them in view
    (not at one of their silhouettes) saw over ``THROUGH_MARGIN`` past: no surface is there. TSDF fusion leaves one
    under a chair's seat that no frame faced, 2-4 cm under it (a seat's underside seen from none of them, its front
    from frames low down that saw under it), which filled a layer of voxels beneath the seat. Voted per ``cell``
    (its first point's vote): a bed's 160,000 points, every frame, were most of the time of its proxy."""
    if len(points) == 0:
        return np.zeros(0, dtype=bool)
    _, first, inverse = np.unique(row_keys(np.floor(points / cell)), return_index=True, return_inverse=True)
    share = free_space.seen_past_share(points[first], THROUGH_MARGIN, at_silhouettes=False)
    return share[inverse.ravel()] > THROUGH_SHARE
