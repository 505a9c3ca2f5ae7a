"""3D object instances fused from per-frame 2D detections (the report's InstanceMap, after FM-Fusion).

Per frame: drop tiny masks and boxes over 90 % of the image; NMS with smaller masks first; look up which instances
hold the voxel of each cell's depth (the frame's view of the instances, z-buffered by the sensor itself);
associate detections to instances by mask IoU (one detection per instance, highest IoU wins); integrate each
detection's depth points, voxelised, into its instance; fuse label scores into a probability vector over the
normalised vocabulary. After the sequence: merge instances that overlap in 3D with compatible labels, and those
within the hull of a larger one of their label (a fragment of it), drop instances seen in too few frames.

Frames: the scan's pose frame, metres; masks at colour resolution are sampled at the depth camera's pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from ..scan.detections import FrameDetections
from .association import assign, iou_with_overlaps
from .instance import Instance, key_centres, ray_key
from .labels import is_structure, normalize
from .merging import merge
from .voxel_owners import VoxelOwners


@dataclass(frozen=True)
class InstanceOptions:
    voxel_size: float = 0.02
    min_mask_pixels: int = 100  # at colour resolution
    max_box_fraction: float = 0.9
    nms_iou: float = 0.5
    match_iou: float = 0.25
    grid_step: int = 4  # association at 1/step of the depth resolution
    # a detection's voxels from every step-th depth pixel where a voxel at ``reach`` m is that many pixels wide
    # (2 cm at 5 m: 2.3 pixels at 577 px focal length), else from every pixel (a 1 cm voxel there is 1.2)
    pixel_step: int = 2
    reach: float = 5.0
    min_depth_pixels: int = 10  # a detection with fewer pixels with a depth (at depth resolution) adds nothing
    depth_gap: float = 0.15  # metres: a mask's depths split at gaps wider than this; the largest part is kept
    merge_overlap: float = 0.3  # shared voxels / the smaller instance's voxels, with compatible labels
    merge_any_label: float = 0.6  # ... with any labels
    merge_inside: float = 0.5  # a smaller instance's voxels within a larger's hull, with compatible labels
    core_fraction: float = 0.05  # a voxel seen in fewer of an instance's detections is bleeding
    min_frames: int = 3
    min_frame_fraction: float = 0.015  # and at least this share of the frames
    min_voxels: int = 30


@dataclass
class FrameStats:
    detections: int = 0
    small: int = 0
    large_box: int = 0
    suppressed: int = 0
    structure: int = 0
    matched: int = 0
    created: int = 0


class InstanceMap:
    """Accumulates instances over frames; ``finish`` merges and filters them."""

    def __init__(self, K_depth: np.ndarray, depth_shape: tuple[int, int], options: InstanceOptions = InstanceOptions()):
        self.K = np.asarray(K_depth, dtype=np.float64)
        self.h, self.w = depth_shape
        self.options = options
        self.instances: list[Instance] = []
        self.owners = VoxelOwners()  # voxel key -> the instances that saw it most, for ``_visible_instances``
        self.frames = 0
        self.stats = FrameStats()
        wide = options.voxel_size * self.K[0, 0] / options.reach >= options.pixel_step
        self.pixel_step = p = options.pixel_step if wide else 1
        if options.grid_step % p:
            raise ValueError("grid_step must be a multiple of pixel_step")
        vv, uu = np.mgrid[0 : self.h : p, 0 : self.w : p]
        self._rays = np.stack([(uu - self.K[0, 2]) / self.K[0, 0], (vv - self.K[1, 2]) / self.K[1, 1]], -1)
        self._colour_map: tuple | None = None
        q = options.grid_step // p
        grid = self._rays[::q, ::q].reshape(-1, 2)  # camera frame, x/z and y/z
        self._grid_rays = grid, 1.0 / np.linalg.norm(np.column_stack([grid, np.ones(len(grid))]), axis=1)  # 1/length

    # ---- per frame -------------------------------------------------------------------------------------------
    def _kept_detections(self, dets: FrameDetections) -> tuple[list[int], np.ndarray]:
        """The kept detections after filtering and NMS (indices into ``dets.detections``), and (256,) int16 per
        mask value the index into that list of the detection whose pixels it marks (-1 none)."""
        o = self.options
        hc, wc = dets.mask.shape
        areas = dets.areas  # of each mask value, at colour resolution
        kept: list[int] = []
        for k, d in enumerate(dets.detections):
            self.stats.detections += 1
            u0, v0, u1, v1 = d.box
            if areas[d.value] < o.min_mask_pixels:
                self.stats.small += 1
                continue
            if (u1 - u0) * (v1 - v0) > o.max_box_fraction * wc * hc:
                self.stats.large_box += 1
                continue
            top = max(d.labels, key=lambda p: d.labels[p])
            if is_structure(normalize(top)):
                self.stats.structure += 1
                continue
            kept.append(k)
        # NMS, smaller masks scored higher (the report). The PNG's masks are already disjoint (later ones overwrite
        # earlier ones), so overlap is judged on the boxes; a suppressed detection's pixels go to its survivor,
        # which saw the same object.
        order = sorted(kept, key=lambda k: (areas[dets.detections[k].value], k))
        survivors: list[int] = []
        goes_to = {}
        for k in order:
            bk = dets.detections[k].box
            overlaps = [(_box_iou(bk, dets.detections[j].box), j) for j in survivors]
            best = max(overlaps, default=(0.0, -1))
            if best[0] > o.nms_iou:
                self.stats.suppressed += 1
                goes_to[k] = best[1]
                continue
            survivors.append(k)
        place = {k: i for i, k in enumerate(survivors)}
        lut = np.full(256, -1, dtype=np.int16)  # mask value -> its survivor's place (at most 255)
        for k in kept:
            lut[dets.detections[k].value] = place[goes_to.get(k, k)]
        return survivors, lut

    def _depth_to_colour(self, K_color: np.ndarray, hc: int, wc: int) -> np.ndarray:
        """(h/p, w/p) int32: the flat colour pixel of each depth pixel of the ``pixel_step`` grid, -1 where it falls
        outside the colour image (the cameras share the pose; only intrinsics differ). Kept for the next frame with
        the same camera."""
        key = (K_color.tobytes(), hc, wc)
        if self._colour_map is None or self._colour_map[0] != key:
            uu = np.round(K_color[0, 0] * self._rays[..., 0] + K_color[0, 2]).astype(np.int64)
            vv = np.round(K_color[1, 1] * self._rays[..., 1] + K_color[1, 2]).astype(np.int64)
            inside = (uu >= 0) & (uu < wc) & (vv >= 0) & (vv < hc)
            self._colour_map = (key, np.where(inside, vv * wc + uu, -1).astype(np.int32))
        return self._colour_map[1]

    def _visible_instances(self, z: np.ndarray, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The instances seen at the cells of the (h/s, w/s) grid (s = ``grid_step``), from their depths ``z``
        (h/s * w/s,) float64 metres, row-major (0 none) and ``pose``: (cells, instances), (m,) pairs, flat
        cell indices. At each cell with a depth, every instance holding the voxel of the surface the sensor saw
        there; failing that the voxel one in front of it, then one behind (sensor noise; the voxel another view
        put the same surface into). The sensor's depth is the z-buffer, and the cost is a few lookups per cell
        whatever the instances hold."""
        o = self.options
        if not len(self.owners):
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        offsets = np.array([0.0, -o.voxel_size, o.voxel_size])  # along the ray, in this order of preference
        return self.owners.seen_along(z, *self._grid_rays, offsets, pose, o.voxel_size)

    def integrate(self, frame_index: int, depth: np.ndarray, pose: np.ndarray, dets: FrameDetections,
                  K_color: np.ndarray, depth_scale: float = 1.0) -> None:  # fmt: skip
        """One frame: depth (h, w) in 1/``depth_scale`` metres, 0 none (float32 metres, or the sensor's uint16 and
        its scale), pose camera-to-world, detections, colour K."""
        o = self.options
        self.frames += 1
        kept, lut = self._kept_detections(dets)
        if not kept:
            return
        hc, wc = dets.mask.shape
        keys_all, bounds, pixels, det_grid, z = _frame_cells(
            dets.mask.ravel(), self._depth_to_colour(K_color, hc, wc), lut, depth, np.float32(depth_scale),
            self.pixel_step, o.grid_step // self.pixel_step, self._rays, len(kept), o.depth_gap,
            np.ascontiguousarray(pose, np.float64), o.voxel_size)  # fmt: skip
        iou = iou_with_overlaps(det_grid, *self._visible_instances(z, pose), len(kept), len(self.instances))
        matches = assign(iou, o.match_iou)
        p = self.pixel_step
        for i, k in enumerate(kept):
            keys = keys_all[bounds[i] : bounds[i + 1]]
            if pixels[i] * p * p < o.min_depth_pixels:
                continue
            if matches[i] >= 0:
                inst = self.instances[matches[i]]
                self.stats.matched += 1
            else:
                inst = Instance(len(self.instances))
                self.instances.append(inst)
                self.stats.created += 1
            self.owners.update(*inst.add_voxels(keys), inst.id)
            inst.frames.add(frame_index)
            inst.detections += 1
            for phrase, score in dets.detections[k].labels.items():
                label = normalize(phrase)
                if label and not is_structure(label):
                    inst.scores[label] = inst.scores.get(label, 0.0) + score

    # ---- after the sequence ----------------------------------------------------------------------------------
    def finish(self) -> list[Instance]:
        """Merge overlapping compatible instances, and fragments of an instance into it, drop rare or tiny ones;
        returns them in a stable order."""
        o = self.options
        items = [i for i in self.instances if i.scores and len(i.voxels)]
        merge(items, o)
        min_frames = max(o.min_frames, int(np.ceil(o.min_frame_fraction * self.frames)))
        kept = []
        for inst in items:
            if len(inst.frames) < min_frames or len(inst.voxels) < o.min_voxels:
                continue
            # rarely seen voxels are mostly mask bleeding onto what is beside or behind the object
            if len(inst.frames) >= 2 * min_frames:
                solid = inst.counts >= max(2.0, o.core_fraction * inst.detections)
                if solid.sum() >= o.min_voxels:
                    inst.voxels, inst.counts = inst.voxels[solid], inst.counts[solid]
            kept.append(inst)
        kept.sort(key=lambda i: (i.label, tuple(key_centres(i.voxels[:1], 1.0)[0]), len(i.voxels)))
        return kept


@numba.njit(cache=True, nogil=True)
def _frame_cells(mask: np.ndarray, colour: np.ndarray, lut: np.ndarray, depth: np.ndarray, scale: np.float32,
                 p: int, q: int, rays: np.ndarray, n_det: int, gap: float, pose: np.ndarray,
                 voxel: float) -> tuple:  # fmt: skip
    """One pass over a frame's ``pixel_step`` grid (every ``p``-th depth pixel): the detection at each cell,
    ``lut[mask[colour]]`` of the flat uint8 ``mask`` at colour pixels ``colour`` (h/p, w/p) int32 (-1 outside,
    none), and its depth, ``depth`` (h, w) in 1/``scale`` metres (0 none) as ``Frame.depth`` converts it.
    Returns each detection's voxel keys, from the cells with a depth in its largest run
    (``_largest_depth_clusters``) brought to the world along ``rays`` (h/p, w/p, 2) by ``pose``: keys (n,) int64
    by detection, in image order within one, a key the cell before it in the row gave just before left out (a
    third of them: a 2 cm voxel at 2 m is three cells wide); (n_det + 1,) bounds of each detection's keys; (n_det,)
    its cells; and on the association grid (every ``q``-th cell) the detection where there is a depth
    ((h/pq, w/pq) int16, -1 none) and the depths ((h/pq * w/pq,) float64 metres, row-major, 0 none)."""
    rows, cols = colour.shape
    det_grid = np.full(((rows + q - 1) // q, (cols + q - 1) // q), -1, dtype=np.int16)
    z_grid = np.zeros(det_grid.size)
    at_v = np.empty(rows * cols, dtype=np.int32)
    at_u = np.empty(rows * cols, dtype=np.int32)
    det = np.empty(rows * cols, dtype=np.int64)
    z = np.empty(rows * cols)
    n = 0
    for v in range(rows):
        for u in range(cols):
            d = np.float32(depth[v * p, u * p]) / scale
            k = lut[mask[colour[v, u]]] if colour[v, u] >= 0 else -1
            if v % q == 0 and u % q == 0:
                z_grid[(v // q) * det_grid.shape[1] + u // q] = d
                if d > 0:
                    det_grid[v // q, u // q] = k
            if k >= 0 and d > 0:
                at_v[n], at_u[n], det[n], z[n] = v, u, k, d
                n += 1
    keep = _largest_runs(det[:n], z[:n], gap)
    bounds = np.zeros(n_det + 1, dtype=np.int64)
    pixels = np.zeros(n_det, dtype=np.int64)
    keys = np.empty(len(keep), dtype=np.int64)  # in a loop of its own, without the choices below: 6-9 % faster
    for j in range(len(keep)):
        i = keep[j]
        keys[j] = ray_key(rays[0, at_u[i], 0], rays[at_v[i], 0, 1], z[i], pose, voxel)  # a row's y, a column's x
    m, current, start = 0, -1, 0
    for j in range(len(keep)):  # by detection, the kept keys moved down in place: each one's bound, its last's end
        if det[keep[j]] != current:
            current, start = det[keep[j]], m
        pixels[current] += 1
        if m == start or keys[j] != keys[m - 1]:  # the same voxel as the cell before it in the row: kept once
            keys[m] = keys[j]
            m += 1
        bounds[current + 1] = m
    for d in range(n_det):  # a detection without keys ends where the one before it does
        bounds[d + 1] = max(bounds[d + 1], bounds[d])
    return keys[:m], bounds, pixels, det_grid, z_grid


def _largest_depth_clusters(pixels: np.ndarray, det: np.ndarray, z: np.ndarray, gap: float) -> tuple:
    """Each detection's pixels in the largest run of its sorted depths without a gap wider than ``gap`` (the
    nearest such run on a tie): (pixels, det, z) of those, sorted by detection, each detection's in their order
    here. All (n,); ``det`` indices from 0, ``z`` >= 0."""
    keep = _largest_runs(det, z, gap)
    return pixels[keep], det[keep], z[keep]


@numba.njit(cache=True, nogil=True)
def _largest_runs(det: np.ndarray, z: np.ndarray, gap: float) -> np.ndarray:
    """``_largest_depth_clusters``' kept entries, as indices in its output order.

    Without sorting (0.2 ms a frame where sorting each detection's depths took 1.1): depths fall in bins ``gap``
    wide, so a run never splits inside a bin, two bins with an empty one between are always split, and the split
    between neighbouring non-empty bins is decided by the first depth of the one and the last of the other, as the
    sorted depths decide it. Two passes over the entries: each detection's bins' counts and depth ranges, then the
    entries in its best run placed in its part of the output (0.06 ms a frame where a counting sort by detection
    first and a pass per detection took 0.13)."""
    n_det = det.max() + 1 if len(det) else 0
    bins = np.empty(len(z), dtype=np.int64)
    n_bins = 0
    for i in range(len(z)):
        bins[i] = np.int64(z[i] / gap)
        n_bins = max(n_bins, bins[i] + 1)
    count = np.zeros((n_det, n_bins), dtype=np.int64)
    low = np.empty((n_det, n_bins))
    high = np.empty((n_det, n_bins))
    for i in range(len(z)):
        d, b = det[i], bins[i]
        if count[d, b] == 0:
            low[d, b], high[d, b] = z[i], z[i]
        else:
            low[d, b], high[d, b] = min(low[d, b], z[i]), max(high[d, b], z[i])
        count[d, b] += 1
    first = np.zeros(n_det, dtype=np.int64)  # each detection's best run of bins, and where its entries go
    last = np.full(n_det, -1, dtype=np.int64)
    start = np.zeros(n_det + 1, dtype=np.int64)
    for d in range(n_det):
        best_size, lo, size, prev = 0, -1, 0, -1
        for b in range(n_bins + 1):
            if b < n_bins and count[d, b] == 0:
                continue
            if prev >= 0 and (b == n_bins or low[d, b] - high[d, prev] > gap):
                if size > best_size:
                    first[d], last[d], best_size = lo, prev, size
                lo, size = -1, 0
            if b < n_bins:
                lo = b if lo < 0 else lo
                size += count[d, b]
                prev = b
        start[d + 1] = start[d] + best_size
    keep = np.empty(start[n_det], dtype=np.int64)
    for i in range(len(z)):
        d = det[i]
        if first[d] <= bins[i] <= last[d]:
            keep[start[d]] = i
            start[d] += 1
    return keep


def _box_iou(a, b) -> float:
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0
