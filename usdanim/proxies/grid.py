"""The voxel grid of a proxy: its turn about the vertical (square with the object's sides, then the turn within a
few degrees that lays them flattest) and its offset (few flat surfaces near a voxel boundary)."""

from __future__ import annotations

import numpy as np

from .voxel_fill import (
    main_cluster,
    thin_index,
    thin_out,
)

# object_yaw: the heading is refined within this of the histogram's peak (a wider window averages more of the
# sides' normals; recentring it on its mean until it stays, a mean shift, drifts on small objects)
REFINE = np.radians(15)


RECTANGULAR = 0.9  # share of its smallest bounding rectangle an object's footprint fills, at least, to square with it


# flattest_yaw
FLAT_REACH = np.radians(2.0)


FLAT_GAIN = 1.2  # times as flat, at least


FLAT_STEP = np.radians(0.1)


FLAT_SPACING = 0.005  # m


FLAT_BIN = 0.002  # m


FACING_AXIS = 0.9  # |normal · axis| over this: a point on a side across that axis


def object_yaw(normals: np.ndarray, points: np.ndarray | None = None, window: float = np.radians(5),
               min_share: float = 0.25) -> float:  # fmt: skip
    """The turn about the vertical (stage +Y, radians in (-π/4, π/4]) that squares an object's sides with the grid:
    the 4-fold heading that most of its horizontal surface normals (n, 3) lie within ``window`` of (a histogram
    of 0.5° bins), then the mean of those within ``REFINE`` of it: the fused mesh of a flat side oblique to the
    TSDF's grid is faceted, its facets' normals in two clusters either side of the side's (a monitor at 54.6°:
    48° and 62°; the window's peak alone said 50.6°, and a 4 cm screen 4° off fills 0.62 of its proxy, 0.85
    squared). Where under ``min_share`` of them do (round things: a vase, a
    lamp; evenly spread headings put 11 % in any window; a table, whose few side faces are its top's 4 cm edges and
    its legs), the heading of the rectangle round the footprint of its ``points`` (n, 3) if that is a rectangle
    (``footprint_yaw``), else 0: round things stay on the room's axes. (The 4-fold circular mean of all of them
    was pulled 2-4° off a chair's sides by its rounded, fused edges.)"""
    horizontal = np.abs(normals[:, 1]) < 0.3
    if horizontal.sum() < 20:
        return 0.0 if points is None else footprint_yaw(points)
    heading = np.arctan2(normals[horizontal, 2], normals[horizontal, 0])
    step = np.radians(0.5)
    bins = int(round(np.pi / 2 / step))
    counts = np.bincount(np.floor(np.mod(heading, np.pi / 2) / step).astype(np.int64) % bins, minlength=bins)
    half = int(round(window / step))
    near = sum(np.roll(counts, k) for k in range(-half, half + 1))  # per 0.5° bin: normals within the window
    if near.max() < min_share * len(heading):
        return 0.0 if points is None else footprint_yaw(points)
    top = near == near.max()  # one bin, or on a clean mesh a plateau of equal windows round one bin: its middle
    peak = int(np.argmax(top))
    left = next(k for k in range(bins) if not top[(peak - k - 1) % bins])
    right = next(k for k in range(bins) if not top[(peak + k + 1) % bins])
    best = (peak + (right - left) / 2 + 0.5) * step
    offset = np.angle(np.exp(4j * (heading - best))) / 4  # (-π/4, π/4] from the nearest of the 4 axes at best
    near_best = np.abs(offset) < REFINE  # the fused surface's facets straddle a side's heading: take them all in
    return float(np.angle(np.exp(4j * (best + offset[near_best].mean()))) / 4)


def footprint_yaw(points: np.ndarray, min_fill: float = RECTANGULAR) -> float:
    """The heading (radians in (-π/4, π/4]) of the smallest rectangle round the footprint (X-Z) of an object's
    points (n, 3; its main part, ``voxel_fill.main_cluster`` on 5 cm cells), if the footprint's convex hull fills
    ``min_fill`` of that rectangle (a table's top: 0.97-1; a disc: 0.79); else 0."""
    from scipy.spatial import ConvexHull, QhullError

    main = main_cluster(np.floor(points / 0.05).astype(np.int64))
    flat = thin_out(points[main], 0.01)[:, [0, 2]]
    try:
        hull = ConvexHull(flat)
    except (QhullError, ValueError):
        return 0.0
    corners = flat[hull.vertices]
    best, best_area = 0.0, np.inf
    for edge in np.roll(corners, -1, axis=0) - corners:  # the smallest rectangle has a side along a hull edge
        t = np.arctan2(edge[1], edge[0])
        u, v = corners @ np.array([np.cos(t), np.sin(t)]), corners @ np.array([-np.sin(t), np.cos(t)])
        area = float(np.ptp(u) * np.ptp(v))
        if area < best_area - 1e-12:
            best, best_area = float(np.angle(np.exp(4j * t)) / 4), area
    return best if hull.volume >= min_fill * best_area else 0.0


def flattest_yaw(points: np.ndarray, normals: np.ndarray, around: float) -> float:
    """The turn about the vertical (radians) within ``FLAT_REACH`` of ``around`` (``object_yaw``'s), in
    ``FLAT_STEP`` steps, that lays the object's sides flattest, where it lays them ``FLAT_GAIN`` times as flat
    as ``around`` does (else ``around``): of the points (n, 3; thinned to ``FLAT_SPACING``) whose normals (n, 3)
    face along x or z in the turned frame, the counts per ``FLAT_BIN`` of position along that axis, squared,
    summed, over the points. Where a side's facets lean off its plane the normals mislead by a degree or two, and
    a 1 m bookcase back 1° off spreads over 1.7 cm, more than half its boards' thickness; the sides' points
    themselves say the turn within a fraction of that. Under ``FLAT_GAIN`` the gain is noise."""
    keep = thin_index(points, FLAT_SPACING)
    points, normals = points[keep], normals[keep]
    steps = np.arange(-FLAT_REACH, FLAT_REACH + 1e-9, FLAT_STEP)
    scores = np.zeros(len(steps))
    for k, step in enumerate(steps):
        r = _yaw_matrix(around + step)
        turned, facing = points @ r.T, normals @ r.T
        for axis in (0, 2):
            along = turned[np.abs(facing[:, axis]) > FACING_AXIS, axis]
            if len(along):
                counts = np.bincount(np.floor((along - along.min()) / FLAT_BIN).astype(np.int64))
                scores[k] += float(np.sum(counts.astype(np.float64) ** 2)) / len(along)
    best = int(np.argmax(scores))
    at = int(np.argmin(np.abs(steps)))  # around itself
    if scores[at] > 0 and scores[best] >= FLAT_GAIN * scores[at]:
        return float(around + steps[best])
    return around  # as flat, or no sides to go by


def _yaw_matrix(theta: float) -> np.ndarray:
    """(3, 3) rotation about +Y by ``theta`` that takes a heading theta (in the X-Z plane, atan2(z, x)) to 0."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def grid_offset(points: np.ndarray, normals: np.ndarray, voxel: float, steps: int = 10,
                margin: float = 0.2) -> np.ndarray:  # fmt: skip
    """(3,) where to start the voxel grid (a shift in [0, voxel) per axis) so that few flat surfaces lie near a
    voxel boundary: a seat top at 0.45 m on a 5 cm grid spills its noise into a layer of voxels above it that the
    facet fit can pull back by at most 0.9 voxel. For each axis, the shift (in ``steps``) that puts fewest surface
    points (n, 3) facing along that axis (normals (n, 3)) within ``margin`` (of a voxel) of a boundary."""
    shift = np.zeros(3)
    candidates = np.arange(steps) * voxel / steps
    for axis in range(3):
        facing = points[np.abs(normals[:, axis]) > 0.8, axis]
        if len(facing) == 0:
            continue
        bad = []
        for c in candidates:
            frac = np.mod((facing - c) / voxel, 1.0)
            bad.append(np.count_nonzero(np.minimum(frac, 1.0 - frac) < margin))
        shift[axis] = candidates[int(np.argmin(bad))]
    return shift
