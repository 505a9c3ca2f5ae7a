"""Points sorted into cubic cells, for the proxies' searches within a short reach: which query points have a point
within it (``PointGrid.within``: what scipy's k-d tree answers with ``distance_upper_bound``, point for point), the
k nearest within it (``nearest_k``, in the compiled loops of the twins' facing pairs, ``facing_pairs.FacingGrid``,
and of the boards' far side, ``boards.to_far_side``). Built in one sort; a query looks through the 27 cells round
its point, its own cell first, and stops at the first point in reach. Stage frame, metres."""

from __future__ import annotations

import numba
import numpy as np

from ..geometry import row_keys


class PointGrid:
    """Points (m, 3) sorted into cubic cells ``cell`` m wide over their bounding box (cell order: x slowest, then y,
    then z): ``points`` in that order, ``index`` their indices in the points given, ``starts`` (cells + 1,) where
    each cell's run begins. Searches reach up to ``cell``."""

    def __init__(self, points: np.ndarray, cell: float) -> None:
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        self.cell = float(cell)
        self.lo = points.min(axis=0) if len(points) else np.zeros(3)
        ijk = np.floor((points - self.lo) / self.cell).astype(np.int64)
        self.shape = (ijk.max(axis=0) + 1) if len(points) else np.ones(3, dtype=np.int64)  # int64 (3,)
        flat = row_keys(ijk) if len(points) else np.zeros(0, dtype=np.int64)  # the cells from 0: keys are indices
        order = np.argsort(flat, kind="stable")
        self.index = order  # sorted position -> the point's index in ``points``
        self.points = np.ascontiguousarray(points[order])
        self.starts = np.searchsorted(flat[order], np.arange(int(np.prod(self.shape)) + 1)).astype(np.int64)

    def _check(self, reach: float) -> None:
        if reach > self.cell + 1e-12:
            raise ValueError(f"reach {reach} m is wider than the grid's {self.cell} m cells")

    def within(self, queries: np.ndarray, reach: float) -> np.ndarray:
        """(n,) bool: each query point (n, 3) has a point of the grid within ``reach``, its distance as a k-d tree
        computes it under ``reach``: ``cKDTree(points).query(queries, distance_upper_bound=reach)[0] < reach``."""
        self._check(reach)
        queries = np.ascontiguousarray(queries, dtype=np.float64).reshape(-1, 3)
        if len(self.points) == 0:
            return np.zeros(len(queries), dtype=bool)
        return _within(queries, self.points, self.starts, self.lo, self.shape, self.cell, reach)


@numba.njit(cache=True, nogil=True)
def _within(queries, points, starts, lo, shape, cell, reach):  # pragma: no cover
    """Per query point, whether a point lies at a squared distance (summed x, y, z, as scipy's k-d tree sums it)
    under ``reach``² whose square root is under ``reach`` too (as a k-d tree's returned distance compares)."""
    reach2 = reach * reach
    n = queries.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        qx, qy, qz = queries[i, 0], queries[i, 1], queries[i, 2]
        cx = int(np.floor((qx - lo[0]) / cell))
        cy = int(np.floor((qy - lo[1]) / cell))
        cz = int(np.floor((qz - lo[2]) / cell))
        ux, uy, uz = qx - lo[0] - cx * cell, qy - lo[1] - cy * cell, qz - lo[2] - cz * cell  # within its cell
        hit = False
        for pass_ in range(2):  # its own cell first, then the 26 round it
            for x in range(max(cx - 1, 0), min(cx + 2, shape[0])):
                gx = 0.0 if x == cx else (ux if x < cx else cell - ux)
                for y in range(max(cy - 1, 0), min(cy + 2, shape[1])):
                    gy = 0.0 if y == cy else (uy if y < cy else cell - uy)
                    for z in range(max(cz - 1, 0), min(cz + 2, shape[2])):
                        own = x == cx and y == cy and z == cz
                        if own != (pass_ == 0):
                            continue
                        gz = 0.0 if z == cz else (uz if z < cz else cell - uz)
                        if gx * gx + gy * gy + gz * gz > reach2 + 1e-12:  # by a margin far above the rounding
                            continue
                        flat = (x * shape[1] + y) * shape[2] + z
                        for j in range(starts[flat], starts[flat + 1]):
                            dx, dy, dz = qx - points[j, 0], qy - points[j, 1], qz - points[j, 2]
                            d = dx * dx + dy * dy + dz * dz
                            if d < reach2 and np.sqrt(d) < reach:
                                hit = True
                                break
                        if hit:
                            break
                    if hit:
                        break
                if hit:
                    break
            if hit:
                break
        out[i] = hit
    return out


@numba.njit(cache=True, nogil=True)
def nearest_k(qx, qy, qz, points, starts, lo, shape, cell, reach2, best_d, best_j):  # pragma: no cover
    """The grid's points nearest to (qx, qy, qz), as many as ``best_d`` holds (its length k), at squared distances
    (summed x, y, z) under ``reach2``, nearest first, ties to the lower sorted position: written into ``best_d``
    (squared distances) and ``best_j`` (sorted positions); returns how many there are. A k-d tree's k nearest
    within the reach, for a reach up to the cell."""
    k_max = best_d.shape[0]
    cx = int(np.floor((qx - lo[0]) / cell))
    cy = int(np.floor((qy - lo[1]) / cell))
    cz = int(np.floor((qz - lo[2]) / cell))
    ux, uy, uz = qx - lo[0] - cx * cell, qy - lo[1] - cy * cell, qz - lo[2] - cz * cell  # within its cell
    count = 0
    for x in range(max(cx - 1, 0), min(cx + 2, shape[0])):
        gx = 0.0 if x == cx else (ux if x < cx else cell - ux)
        for y in range(max(cy - 1, 0), min(cy + 2, shape[1])):
            gy = 0.0 if y == cy else (uy if y < cy else cell - uy)
            for z in range(max(cz - 1, 0), min(cz + 2, shape[2])):
                gz = 0.0 if z == cz else (uz if z < cz else cell - uz)
                # a cell farther than the reach, or than the k-th nearest so far, holds none of them (by a margin
                # of 1e-12 m², far above the rounding of the gaps and distances)
                bound = reach2 if count < k_max else min(reach2, best_d[count - 1])
                if gx * gx + gy * gy + gz * gz > bound + 1e-12:
                    continue
                flat = (x * shape[1] + y) * shape[2] + z
                for j in range(starts[flat], starts[flat + 1]):
                    dx, dy, dz = qx - points[j, 0], qy - points[j, 1], qz - points[j, 2]
                    d = dx * dx + dy * dy + dz * dz
                    if d >= reach2 or (count == k_max and d >= best_d[count - 1]):
                        continue
                    k = count if count < k_max else k_max - 1
                    while k > 0 and (best_d[k - 1] > d or (best_d[k - 1] == d and best_j[k - 1] > j)):
                        best_d[k] = best_d[k - 1]  # the last is dropped when the list is full
                        best_j[k] = best_j[k - 1]
                        k -= 1
                    best_d[k] = d
                    best_j[k] = j
                    if count < k_max:
                        count += 1
    return count
