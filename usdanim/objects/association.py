"""Detection ↔ instance association by mask IoU on id images (one pass of ``bincount``), and the plain per-pair
loop of the report's code as a reference (and benchmark baseline)."""

from __future__ import annotations

import numpy as np


def iou_matrix(det_ids: np.ndarray, inst_ids: np.ndarray, n_det: int, n_inst: int) -> np.ndarray:
    """(n_det, n_inst) mask IoU from two id images of the same shape.

    det_ids: (h, w) int, detection index 0..n_det-1 per pixel, -1 none (detections are disjoint in the mask PNG).
    inst_ids: (h, w) int, visible instance 0..n_inst-1 per pixel after z-buffering, -1 none.
    """
    cells = np.flatnonzero(inst_ids >= 0)
    return iou_with_overlaps(det_ids, cells, inst_ids.ravel()[cells], n_det, n_inst)


def iou_with_overlaps(det_ids: np.ndarray, cells: np.ndarray, insts: np.ndarray, n_det: int,
                      n_inst: int) -> np.ndarray:  # fmt: skip
    """(n_det, n_inst) mask IoU where instances may share pixels: det_ids as for ``iou_matrix``; instance
    ``insts[k]`` is seen at flat pixel ``cells[k]``, (m,) pairs, each at most once. Three ``bincount``s."""
    d = det_ids.ravel().astype(np.int64)
    area_d = np.bincount(d[d >= 0], minlength=n_det)[:n_det]
    area_i = np.bincount(insts, minlength=n_inst)[:n_inst]
    on = d[cells]
    both = on >= 0
    inter = np.bincount(on[both] * n_inst + insts[both], minlength=n_det * n_inst).reshape(n_det, n_inst)
    union = area_d[:, None] + area_i[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1), 0.0)


def assign(iou: np.ndarray, min_iou: float) -> np.ndarray:
    """(n_det,) instance index per detection, -1 for a new instance.

    Each detection takes the instance of highest IoU above ``min_iou``; when several detections want the same
    instance, the one with the highest IoU keeps it and the others become new instances.
    """
    n_det = iou.shape[0]
    out = np.full(n_det, -1, dtype=np.int64)
    if iou.size == 0:
        return out
    best = np.argmax(iou, axis=1)
    best_iou = iou[np.arange(n_det), best]
    for d in np.argsort(-best_iou, kind="stable"):
        if best_iou[d] < min_iou:
            continue
        if best[d] in out:
            continue  # a detection with higher IoU already holds this instance
        out[d] = best[d]
    return out


def iou_matrix_per_pair(det_ids: np.ndarray, inst_ids: np.ndarray, n_det: int, n_inst: int) -> np.ndarray:
    """The straightforward version: a full-image boolean mask for every detection × instance pair."""
    out = np.zeros((n_det, n_inst))
    for d in range(n_det):
        for i in range(n_inst):
            a = det_ids == d
            b = inst_ids == i
            union = np.logical_or(a, b).sum()
            out[d, i] = np.logical_and(a, b).sum() / union if union else 0.0
    return out
