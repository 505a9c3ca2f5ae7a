"""The instance step as the report's code does it, for ``bench_build.py`` to measure ours against: per frame, a
full-image mask per detection, NMS by mask IoU over every pair, every instance projected into a full-image mask
of its own, IoU over every detection × instance pair, greedy assignment, and the detection's depth points
voxelised into its instance."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from usdanim.objects.instance import voxel_keys
from usdanim.objects.instances import InstanceMap, InstanceOptions
from usdanim.scan.reader import ReadOptions, ScanFolder


def _mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 0.0


def instances_per_pair(scan_dir: Path, voxel: float, max_frames: int) -> tuple[float, float, int]:
    """(seconds of the per-pair loop, seconds of our ``InstanceMap`` with its finish, frames) over the scan's first
    ``max_frames`` frames with detections, one after the other on the same decoded frames (decoding not counted, as
    the build's own instance timing does not count it)."""
    scan = ScanFolder(scan_dir, ReadOptions(detections=True))
    frames = []
    for frame in scan.iter_frames():
        if frame.detections is not None:
            frames.append(frame)
        if len(frames) == max_frames:
            break
    K = scan.K_depth
    h, w = frames[0].depth.shape
    v, u = np.mgrid[0:h, 0:w]
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]], -1)
    start = time.perf_counter()
    instances: list[np.ndarray] = []
    for frame in frames:
        dets, kc = frame.detections, frame.K_color_file
        cu = np.clip(np.round(kc[0, 0] * rays[..., 0] + kc[0, 2]).astype(int), 0, dets.mask.shape[1] - 1)
        cv = np.clip(np.round(kc[1, 1] * rays[..., 1] + kc[1, 2]).astype(int), 0, dets.mask.shape[0] - 1)
        at_depth = dets.mask[cv, cu]
        masks = [at_depth == d.value for d in dets.detections]
        masks = [m for m in masks if m.sum() >= 25]
        masks.sort(key=lambda m: m.sum())
        kept: list[np.ndarray] = []
        for m in masks:  # NMS, smaller first
            if all(_mask_iou(m, k) <= 0.5 for k in kept):
                kept.append(m)
        world_to_cam = np.linalg.inv(frame.pose)
        projected = []
        for keys in instances:
            ijk = np.stack([(keys >> 42) & 0x1FFFFF, (keys >> 21) & 0x1FFFFF, keys & 0x1FFFFF], 1) - (1 << 20)
            p = ((ijk + 0.5) * voxel) @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]
            p = p[p[:, 2] > 0.1]
            pu = np.round(K[0, 0] * p[:, 0] / p[:, 2] + K[0, 2]).astype(int)
            pv = np.round(K[1, 1] * p[:, 1] / p[:, 2] + K[1, 2]).astype(int)
            ok = (pu >= 0) & (pu < w) & (pv >= 0) & (pv < h)
            mask = np.zeros((h, w), dtype=bool)
            mask[pv[ok], pu[ok]] = True
            projected.append(mask)
        pairs = sorted(((_mask_iou(m, p), i, j) for i, m in enumerate(kept) for j, p in enumerate(projected)),
                       reverse=True)  # fmt: skip
        match: dict[int, int] = {}
        for iou, i, j in pairs:
            if iou >= 0.25 and i not in match and j not in match.values():
                match[i] = j
        for i, m in enumerate(kept):
            pixels = m & (frame.depth > 0)
            z = frame.depth[pixels].astype(np.float64)
            world = np.column_stack([rays[pixels] * z[:, None], z]) @ frame.pose[:3, :3].T + frame.pose[:3, 3]
            keys = voxel_keys(world, voxel)
            if i in match:
                instances[match[i]] = np.union1d(instances[match[i]], keys)
            else:
                instances.append(np.unique(keys))
    per_pair = time.perf_counter() - start
    start = time.perf_counter()
    ours = InstanceMap(K, (h, w), InstanceOptions(voxel))
    for frame in frames:
        ours.integrate(frame.index, frame.depth, frame.pose, frame.detections, frame.K_color_file)
    ours.finish()
    return per_pair, time.perf_counter() - start, len(frames)
