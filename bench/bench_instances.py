"""Association benchmark: detection ↔ instance mask IoU for ~20 detections and ~100 instances.

    python bench/bench_instances.py

Ours: three ``bincount``s over the two id images (detections, z-buffered instances). Baseline: the straightforward
per-pair loop of the report's code, a full-image mask per detection × instance. Same inputs; the assignments are
checked identical. Goal: ≥ 20× faster.
"""

from __future__ import annotations

import time

import numpy as np
from _machine import describe

from usdanim.objects.association import assign, iou_matrix, iou_matrix_per_pair


def frame(rng: np.random.Generator, n_det: int = 20, n_inst: int = 100, h: int = 120, w: int = 160):
    """Id images at association resolution (640×480 depth / 4): instances as random rectangles painted far to
    near, detections as jittered copies of some of them plus a few false positives."""
    inst = np.full((h, w), -1, dtype=np.int64)
    boxes = []
    for i in range(n_inst):
        bw, bh = rng.integers(6, 40), rng.integers(6, 40)
        x, y = rng.integers(0, w - bw), rng.integers(0, h - bh)
        inst[y : y + bh, x : x + bw] = i
        boxes.append((x, y, bw, bh))
    det = np.full((h, w), -1, dtype=np.int64)
    visible = [i for i in range(n_inst) if (inst == i).sum() > 20]
    for d, i in enumerate(rng.choice(visible, n_det - 3, replace=False)):
        x, y, bw, bh = boxes[i]
        dx, dy = rng.integers(-2, 3, 2)
        det[max(y + dy, 0) : y + dy + bh, max(x + dx, 0) : x + dx + bw] = d
    for d in range(n_det - 3, n_det):
        x, y = rng.integers(0, w - 20), rng.integers(0, h - 20)
        det[y : y + 15, x : x + 15] = d
    return det, inst


def main() -> None:
    rng = np.random.default_rng(0)
    frames = [frame(rng) for _ in range(10)]
    t = time.perf_counter()
    ours = [assign(iou_matrix(d, i, 20, 100), 0.25) for d, i in frames for _ in range(10)]
    t_ours = (time.perf_counter() - t) / (10 * len(frames))
    t = time.perf_counter()
    base = [assign(iou_matrix_per_pair(d, i, 20, 100), 0.25) for d, i in frames]
    t_base = (time.perf_counter() - t) / len(frames)
    same = all(np.array_equal(a, b) for a, b in zip(ours[::10], base, strict=True))
    print(f"machine: {describe()}")
    print("association, 20 detections × 100 instances, 160×120 id images (depth / 4)")
    print(f"ours (bincount over id images): {1000 * t_ours:.3f} ms per frame")
    print(f"baseline (per-pair full-image masks): {1000 * t_base:.1f} ms per frame")
    print(f"speed-up: {t_base / t_ours:.0f}× (goal >= 20×); identical assignments: {same}")
    # the same at full depth resolution, where the per-pair loop of the report really ran
    rng = np.random.default_rng(1)
    d, i = frame(rng, h=480, w=640)
    t = time.perf_counter()
    a = assign(iou_matrix(d, i, 20, 100), 0.25)
    t1 = time.perf_counter() - t
    t = time.perf_counter()
    b = assign(iou_matrix_per_pair(d, i, 20, 100), 0.25)
    t2 = time.perf_counter() - t
    same = np.array_equal(a, b)
    print(f"at 640×480: ours {1000 * t1:.2f} ms, baseline {1000 * t2:.0f} ms, {t2 / t1:.0f}×, identical: {same}")


if __name__ == "__main__":
    main()
