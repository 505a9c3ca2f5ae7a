"""Detection ↔ instance association by mask IoU on id images (compiled passes over them), and the plain per-pair
loop of the report's code as a reference (and benchmark baseline)."""

from __future__ import annotations

import numba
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
    ``insts[k]`` is seen at flat pixel ``cells[k]``, (m,) pairs, each at most once. One compiled pass over each
    (the per-frame numpy calls it replaced, three ``bincount``s and their masks, took 0.12 ms a frame)."""
    return _iou(np.ascontiguousarray(det_ids).ravel(), np.ascontiguousarray(cells, np.int64),
                np.ascontiguousarray(insts, np.int64), n_det, n_inst)  # fmt: skip


@numba.njit(cache=True, nogil=True)
def _iou(det_ids: np.ndarray, cells: np.ndarray, insts: np.ndarray, n_det: int, n_inst: int) -> np.ndarray:
    """``iou_with_overlaps`` of flat ``det_ids``."""
    area_d = np.zeros(n_det, dtype=np.int64)
    for d in det_ids:
        if 0 <= d < n_det:
            area_d[d] += 1
    area_i = np.zeros(n_inst, dtype=np.int64)
    inter = np.zeros((n_det, n_inst), dtype=np.int64)
    for k in range(len(cells)):
        area_i[insts[k]] += 1
        d = det_ids[cells[k]]
        if d >= 0:
            inter[d, insts[k]] += 1
    out = np.zeros((n_det, n_inst))
    for d in range(n_det):
        for i in range(n_inst):
            union = area_d[d] + area_i[i] - inter[d, i]
            if union > 0:
                out[d, i] = inter[d, i] / union
    return out


def assign(iou: np.ndarray, min_iou: float) -> np.ndarray:
    """(n_det,) instance index per detection, -1 for a new instance.

    Each detection takes the instance of highest IoU above ``min_iou``; when several detections want the same
    instance, the one with the highest IoU keeps it and the others become new instances.
    """
    return _assign(np.ascontiguousarray(iou, np.float64).reshape(len(iou), -1), float(min_iou))


@numba.njit(cache=True, nogil=True)
def _assign(iou: np.ndarray, min_iou: float) -> np.ndarray:
    """``assign``."""
    n_det, n_inst = iou.shape
    out = np.full(n_det, -1, dtype=np.int64)
    if n_inst == 0:
        return out
    best = np.empty(n_det, dtype=np.int64)
    best_iou = np.empty(n_det)
    for d in range(n_det):
        best[d] = np.argmax(iou[d])
        best_iou[d] = iou[d, best[d]]
    taken = np.zeros(n_inst, dtype=np.bool_)
    for d in np.argsort(-best_iou, kind="mergesort"):  # stable: the first of equal IoUs keeps it
        if best_iou[d] < min_iou or taken[best[d]]:
            continue  # below the threshold, or a detection with higher IoU already holds this instance
        out[d], taken[best[d]] = best[d], True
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
