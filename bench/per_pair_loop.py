"""The instance step as the report's code does it, for ``bench_build.py`` to measure ours against: per frame, a
full-image mask per detection, NMS by mask IoU over every pair, every instance's voxels projected into a
full-image mask of its own, the report's ``find_assignment`` over every detection × instance pair (the share of
the instance's projected pixels inside the detection's mask, for instances with at least 200 of their points in
view; each detection its best instance, the highest share keeping an instance two detections want, above 0.5, the
function's default threshold), and the detection's depth points voxelised into its instance.

(Mask IoU in place of that share, as this loop had it before, matched almost nothing: an instance's voxel
centres project to scattered pixels, so their IoU with a filled mask stays small, and nearly every detection
started an instance of its own, 441 from the first 120 frames' 661 of the 236-frame synth room, each then
projected in every later frame: 167 s for the 236 frames, against 24-35 s now, with 165 instances.)
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from usdanim.objects.instance import voxel_keys
from usdanim.objects.instances import InstanceMap, InstanceOptions
from usdanim.scan.detections import prediction_files
from usdanim.scan.reader import ReadOptions, ScanFolder


def frames_with_detections(scan_dir: Path) -> int:
    """How many of the scan's valid frames have a detections file: the frames the build's instance step
    integrates, and so those a per-pair time on fewer is scaled to."""
    scan = ScanFolder(scan_dir, ReadOptions(detections=True))
    return sum(prediction_files(scan.root, color.stem)[0].exists() for _, _, color, _ in scan.frames)  # as _job


def _mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 0.0


def _find_assignment(masks: list[np.ndarray], projected: list[tuple[np.ndarray, int]], min_share: float = 0.5,
                     min_observed: int = 200) -> dict[int, int]:  # fmt: skip
    """The report's ``find_assignment``, as its text says it (its code's check for two detections wanting one
    instance sums the wrong axis and never fires): detection -> instance for the matched detections. projected:
    each instance's mask and how many of its points fell in the image."""
    match: dict[int, int] = {}
    if not projected:
        return match
    share = np.zeros((len(masks), len(projected)))
    for j, (p, observed) in enumerate(projected):
        if observed < min_observed or not p.any():
            continue
        for i, m in enumerate(masks):
            share[i, j] = np.logical_and(m, p).sum() / p.sum()
    best = share.argmax(axis=1)
    for i in np.argsort(-share[np.arange(len(masks)), best], kind="stable"):  # the highest share keeps it
        if share[i, best[i]] > min_share and best[i] not in match.values():
            match[int(i)] = int(best[i])
    return match


def instances_per_pair(scan_dir: Path, voxel: float, max_frames: int) -> tuple[float, float, int]:
    """(seconds of the per-pair loop, seconds of our ``InstanceMap`` with its finish, frames) over the scan's first
    ``max_frames`` frames with detections (0: all), one after the other on the same decoded frames (decoding not
    counted, as the build's own instance timing does not count it)."""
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
            projected.append((mask, int(ok.sum())))
        match = _find_assignment(kept, projected)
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
        ours.integrate(frame.index, frame.depth_raw, frame.pose, frame.detections, frame.K_color_file,
                       frame.depth_scale)  # fmt: skip
    ours.finish()
    return per_pair, time.perf_counter() - start, len(frames)
