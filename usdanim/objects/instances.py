"""3D object instances fused from per-frame 2D detections (the report's InstanceMap, after FM-Fusion).

Per frame: drop tiny masks and boxes over 90 % of the image; NMS with smaller masks first; project the current
instances into the frame, z-buffered against the depth image; associate detections to instances by mask IoU (one
detection per instance, highest IoU wins); integrate each detection's depth points, voxelised, into its instance;
fuse label scores into a probability vector over the normalised vocabulary. After the sequence: merge instances
that overlap in 3D with compatible labels, and those within the hull of a larger one of their label (a fragment of
it), drop instances seen in too few frames.

Frames: the scan's pose frame, metres; masks at colour resolution are sampled at the depth camera's pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..scan.detections import FrameDetections
from .association import assign, iou_matrix
from .instance import Instance, key_centres, voxel_keys
from .labels import is_structure, normalize
from .merging import merge

MAX_SPLAT = 3  # cells: a voxel's footprint is splatted at most this far from its centre's cell


@dataclass(frozen=True)
class InstanceOptions:
    voxel_size: float = 0.02
    min_mask_pixels: int = 100  # at colour resolution
    max_box_fraction: float = 0.9
    nms_iou: float = 0.5
    match_iou: float = 0.25
    grid_step: int = 4  # association at 1/step of the depth resolution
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
        self.frames = 0
        self.stats = FrameStats()
        s = options.grid_step
        v, u = np.mgrid[0 : self.h : s, 0 : self.w : s]
        self._grid_uv = (u.astype(np.float64), v.astype(np.float64))
        vv, uu = np.mgrid[0 : self.h, 0 : self.w]
        self._rays = np.stack([(uu - self.K[0, 2]) / self.K[0, 0], (vv - self.K[1, 2]) / self.K[1, 1]], -1)
        self._colour_map: tuple | None = None

    # ---- per frame -------------------------------------------------------------------------------------------
    def _masks_at_depth(self, dets: FrameDetections, K_color: np.ndarray) -> tuple[np.ndarray, list[int]]:
        """(h, w) detection index per depth pixel (-1 none) after filtering and NMS, and the kept detections."""
        o = self.options
        mask = dets.mask
        hc, wc = mask.shape
        areas = np.bincount(mask.ravel(), minlength=256)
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
        inside, colour_pixel = self._depth_to_colour(K_color, hc, wc)
        values = np.zeros((self.h, self.w), dtype=np.uint8)
        values[inside] = mask.ravel()[colour_pixel]
        lut = np.full(256, -1, dtype=np.int64)
        for k in kept:
            lut[dets.detections[k].value] = k
        ids = lut[values]
        # NMS, smaller masks scored higher (the report). The PNG's masks are already disjoint (later ones overwrite
        # earlier ones), so overlap is judged on the boxes; a suppressed detection's pixels go to its survivor,
        # which saw the same object.
        order = sorted(kept, key=lambda k: (areas[dets.detections[k].value], k))
        survivors: list[int] = []
        for k in order:
            bk = dets.detections[k].box
            overlaps = [(_box_iou(bk, dets.detections[j].box), j) for j in survivors]
            best = max(overlaps, default=(0.0, -1))
            if best[0] > o.nms_iou:
                self.stats.suppressed += 1
                ids[ids == k] = best[1]
                continue
            survivors.append(k)
        return ids, survivors

    def _depth_to_colour(self, K_color: np.ndarray, hc: int, wc: int) -> tuple[np.ndarray, np.ndarray]:
        """(h, w) bool: depth pixels that fall in the colour image, and the flat colour pixel of each of them (the
        cameras share the pose; only intrinsics differ). Kept for the next frame with the same camera."""
        key = (K_color.tobytes(), hc, wc)
        if self._colour_map is None or self._colour_map[0] != key:
            uu = np.round(K_color[0, 0] * self._rays[..., 0] + K_color[0, 2]).astype(np.int64)
            vv = np.round(K_color[1, 1] * self._rays[..., 1] + K_color[1, 2]).astype(np.int64)
            inside = (uu >= 0) & (uu < wc) & (vv >= 0) & (vv < hc)
            self._colour_map = (key, inside, vv[inside] * wc + uu[inside])
        return self._colour_map[1], self._colour_map[2]

    def _project_instances(self, depth: np.ndarray, world_to_cam: np.ndarray) -> np.ndarray:
        """(h/s, w/s) visible instance index per grid cell (-1 none), z-buffered and checked against depth."""
        o = self.options
        s = o.grid_step
        gh, gw = (self.h + s - 1) // s, (self.w + s - 1) // s
        ids = np.full(gh * gw, -1, dtype=np.int64)
        if not self.instances:
            return ids.reshape(gh, gw)
        pts, owner = [], []
        for index in np.nonzero(self._may_be_in_view(world_to_cam))[0]:
            inst = self.instances[index]
            pts.append(inst.cached(("centres",), lambda inst=inst: key_centres(inst.voxels, o.voxel_size)))
            owner.append(np.full(len(inst.voxels), index))
        if not pts:
            return ids.reshape(gh, gw)
        p = np.concatenate(pts) @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]
        own = np.concatenate(owner)
        z = p[:, 2]
        front = z > 0.1
        p, own, z = p[front], own[front], z[front]
        u = np.round(self.K[0, 0] * p[:, 0] / z + self.K[0, 2]).astype(np.int64)
        v = np.round(self.K[1, 1] * p[:, 1] / z + self.K[1, 2]).astype(np.int64)
        inside = (u >= 0) & (u < self.w) & (v >= 0) & (v < self.h)
        u, v, z, own = u[inside], v[inside], z[inside], own[inside]
        measured = depth[v, u]
        # hidden behind what the sensor saw: not visible (no depth: keep, nothing to contradict it)
        visible = (measured == 0) | (z < measured + max(2.5 * o.voxel_size, 0.03))
        u, v, z, own = u[visible], v[visible], z[visible], own[visible]
        # a voxel covers the cells of its footprint, not only its centre's: at 1 m a 2 cm voxel is 11 pixels wide,
        # three cells, and centres alone covered a ninth of a near table (IoU 0.15 between consecutive frames)
        reach = np.clip(np.round(0.5 * o.voxel_size * self.K[0, 0] / (z * s)), 0, MAX_SPLAT).astype(np.int64)
        cu, cv = u // s, v // s
        cells, zs, owners = [cv * gw + cu], [z], [own]
        reaching = [np.nonzero(reach >= r)[0] for r in range(MAX_SPLAT + 1)]
        for dv in range(-MAX_SPLAT, MAX_SPLAT + 1):
            for du in range(-MAX_SPLAT, MAX_SPLAT + 1):
                sel = reaching[max(abs(du), abs(dv))]
                if (du == 0 and dv == 0) or not len(sel):
                    continue
                nu, nv = cu[sel] + du, cv[sel] + dv
                ok = (nu >= 0) & (nu < gw) & (nv >= 0) & (nv < gh)
                cells.append((nv * gw + nu)[ok])
                zs.append(z[sel][ok])
                owners.append(own[sel][ok])
        cell, z, own = np.concatenate(cells), np.concatenate(zs), np.concatenate(owners)
        # per cell the nearest voxel's instance, ties by instance index (a z-buffer: minima, no sort)
        nearest = np.full(gh * gw, np.inf)
        np.minimum.at(nearest, cell, z)
        front = z == nearest[cell]
        none = np.iinfo(np.int64).max
        first = np.full(gh * gw, none, dtype=np.int64)
        np.minimum.at(first, cell[front], own[front])
        ids[first < none] = first[first < none]
        return ids.reshape(gh, gw)

    def _may_be_in_view(self, world_to_cam: np.ndarray) -> np.ndarray:
        """(instances,) bool: False only where the box around an instance's voxel centres lies wholly behind the
        camera's near plane or wholly past one side of the image (then no voxel of it would be projected), with a
        pixel's margin."""
        box = np.stack([inst.voxel_bounds() for inst in self.instances])
        box = (box + 0.5) * self.options.voxel_size  # (n, 2, 3): lowest and highest centre
        corners = np.stack([box[:, (k >> a) & 1, a] for k in range(8) for a in range(3)], -1).reshape(-1, 8, 3)
        x, y, z = np.moveaxis(corners @ world_to_cam[:3, :3].T + world_to_cam[:3, 3], -1, 0)
        (fx, _, cx), (_, fy, cy) = self.K[0], self.K[1]
        outside = (z <= 0.1, fx * x + (cx + 1.5) * z < 0, fy * y + (cy + 1.5) * z < 0,
                   fx * x + (cx - self.w - 1.5) * z > 0, fy * y + (cy - self.h - 1.5) * z > 0)  # fmt: skip
        return ~np.any([side.all(axis=1) for side in outside], axis=0)

    def integrate(self, frame_index: int, depth: np.ndarray, pose: np.ndarray, dets: FrameDetections,
                  K_color: np.ndarray) -> None:  # fmt: skip
        """One frame: depth (h, w) float32 metres (0 none), pose camera-to-world, detections, colour K."""
        o = self.options
        self.frames += 1
        det_ids, kept = self._masks_at_depth(dets, K_color)
        if not kept:
            return
        world_to_cam = np.linalg.inv(pose)
        inst_grid = self._project_instances(depth, world_to_cam)
        s = o.grid_step
        det_grid = det_ids[::s, ::s]
        index_of = {k: i for i, k in enumerate(kept)}
        lut = np.full(len(dets.detections) + 1, -1, dtype=np.int64)
        for k, i in index_of.items():
            lut[k] = i
        det_compact = np.where(det_grid >= 0, lut[np.maximum(det_grid, 0)], -1)
        iou = iou_matrix(det_compact, inst_grid, len(kept), len(self.instances))
        matches = assign(iou, o.match_iou)
        flat_ids, flat_depth = det_ids.ravel(), depth.ravel()
        measured = np.nonzero((flat_ids >= 0) & (flat_depth > 0))[0]  # row-major, as a boolean mask selects
        measured = measured[np.argsort(flat_ids[measured], kind="stable")]
        starts = np.searchsorted(flat_ids[measured], kept), np.searchsorted(flat_ids[measured], kept, side="right")
        flat_rays = self._rays.reshape(-1, 2)
        for i, k in enumerate(kept):
            pixels = measured[starts[0][i] : starts[1][i]]  # the detection's pixels with a depth, row-major
            if len(pixels) < 10:
                continue
            z = flat_depth[pixels].astype(np.float64)
            keep = _largest_depth_cluster(z, o.depth_gap)
            rays = flat_rays[pixels[keep]]
            zc = z[keep]
            cam = np.column_stack([rays * zc[:, None], zc])
            world = cam @ pose[:3, :3].T + pose[:3, 3]
            keys = voxel_keys(world, o.voxel_size)
            if matches[i] >= 0:
                inst = self.instances[matches[i]]
                self.stats.matched += 1
            else:
                inst = Instance(len(self.instances))
                self.instances.append(inst)
                self.stats.created += 1
            inst.add_voxels(keys)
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


def _largest_depth_cluster(z: np.ndarray, gap: float) -> np.ndarray:
    """Boolean mask of the depths in the largest run of sorted depths without a gap wider than ``gap``."""
    order = np.argsort(z)
    zs = z[order]
    breaks = np.nonzero(np.diff(zs) > gap)[0]
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks + 1, [len(zs)]])
    best = int(np.argmax(ends - starts))
    keep = np.zeros(len(z), dtype=bool)
    keep[order[starts[best] : ends[best]]] = True
    return keep


def _box_iou(a, b) -> float:
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0
