"""The pairing step of the twins' registration (``repeats``): for each moved point, the nearest of its
``NEIGHBOURS`` nearest target points within a reach whose normal is within 60° of its own (a chair's back is 4 cm
thick: by distance alone its front face lies on the other's back face).

A grid of cells as wide as the longest reach, built once per target surface, and a compiled loop over the 27 cells
round each point, its own cell first and then those nearer than the nearest found so far. It gives the very pairs of
scipy's k-d tree queried for the nearest and then the nearest eight (the twins' points are 2 cm apart, so a cell
holds a handful): on the 1,108 pairings of the 295-frame room's twins 2.2× faster, the twins 3.1 → 2.55 s on one
core. Stage frame, metres."""

from __future__ import annotations

import numba
import numpy as np

from .point_grid import PointGrid, nearest_k

NEIGHBOURS = 8  # nearest target points looked through for one facing a source point's way
FACING = 0.5  # cosine: normals within 60°


class FacingGrid(PointGrid):
    """A target surface's points (m, 3) and unit normals (m, 3), sorted into cubic cells ``cell`` m wide
    (``PointGrid``); ``pairs`` answers for any reach up to ``cell``."""

    def __init__(self, points: np.ndarray, normals: np.ndarray, cell: float) -> None:
        super().__init__(points, cell)
        self.normals = np.ascontiguousarray(np.asarray(normals, dtype=np.float64).reshape(-1, 3)[self.index])

    def pairs(self, moved: np.ndarray, moved_normals: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
        """For each moved point (n, 3; normals (n, 3)): ((n,) bool: it has a target point within ``reach`` (closer
        than it, as a k-d tree's ``distance_upper_bound``) facing its way among its ``NEIGHBOURS`` nearest, (n,)
        that point's index, 0 where none)."""
        self._check(reach)
        moved = np.ascontiguousarray(moved, dtype=np.float64)
        if len(self.points) == 0:
            return np.zeros(len(moved), dtype=bool), np.zeros(len(moved), dtype=np.int64)
        found = _facing_nearest(moved, np.ascontiguousarray(moved_normals, dtype=np.float64), self.points,
                                self.normals, self.starts, self.lo, self.shape, self.cell, reach * reach)  # fmt: skip
        ok = found >= 0
        return ok, np.where(ok, self.index[np.maximum(found, 0)], 0)


@numba.njit(cache=True, nogil=True)
def _facing_nearest(moved, moved_normals, points, normals, starts, lo, shape, cell, reach2):  # pragma: no cover
    """Per moved point, the sorted position of the first of its ``NEIGHBOURS`` nearest points (squared distance
    under ``reach2``; ties to the lower position) whose normal is within 60° of its own; -1 where none. The nearest
    alone is found first: it mostly faces the point's way, and the nearest eight are then not needed."""
    n = moved.shape[0]
    out = np.full(n, -1, dtype=np.int64)
    best_d = np.empty(NEIGHBOURS)
    best_j = np.empty(NEIGHBOURS, dtype=np.int64)
    for i in range(n):
        qx, qy, qz = moved[i, 0], moved[i, 1], moved[i, 2]
        cx, cy, cz = (
            int(np.floor((qx - lo[0]) / cell)),
            int(np.floor((qy - lo[1]) / cell)),
            int(np.floor((qz - lo[2]) / cell)),
        )
        x0, x1, y0, y1 = max(cx - 1, 0), min(cx + 2, shape[0]), max(cy - 1, 0), min(cy + 2, shape[1])
        z0, z1 = max(cz - 1, 0), min(cz + 2, shape[2])
        # the point's own cell first, then the others nearer than the nearest so far
        ux, uy, uz = qx - lo[0] - cx * cell, qy - lo[1] - cy * cell, qz - lo[2] - cz * cell  # within its cell
        near_d, near_j = reach2, -1
        flat = (cx * shape[1] + cy) * shape[2] + cz
        if 0 <= cx < shape[0] and 0 <= cy < shape[1] and 0 <= cz < shape[2]:  # its own cell first
            for j in range(starts[flat], starts[flat + 1]):
                dx, dy, dz = qx - points[j, 0], qy - points[j, 1], qz - points[j, 2]
                d = dx * dx + dy * dy + dz * dz
                if d < near_d or (d == near_d and near_j >= 0 and j < near_j):
                    near_d, near_j = d, j
        # then the others nearer than the nearest so far, in the same order; along each axis only the neighbours
        # whose gap alone is within the nearest found in its own cell (the others fail the test below anyway)
        xa, xb = _span(cx, ux, cell, near_d, x0, x1)
        ya, yb = _span(cy, uy, cell, near_d, y0, y1)
        za, zb = _span(cz, uz, cell, near_d, z0, z1)
        for x in range(xa, xb):
            gx = 0.0 if x == cx else (ux if x < cx else cell - ux)
            for y in range(ya, yb):
                gy = 0.0 if y == cy else (uy if y < cy else cell - uy)
                for z in range(za, zb):
                    if x == cx and y == cy and z == cz:
                        continue
                    gz = 0.0 if z == cz else (uz if z < cz else cell - uz)
                    if gx * gx + gy * gy + gz * gz > near_d:
                        continue
                    flat = (x * shape[1] + y) * shape[2] + z
                    for j in range(starts[flat], starts[flat + 1]):
                        dx, dy, dz = qx - points[j, 0], qy - points[j, 1], qz - points[j, 2]
                        d = dx * dx + dy * dy + dz * dz
                        if d < near_d or (d == near_d and near_j >= 0 and j < near_j):
                            near_d, near_j = d, j
        if near_j < 0:
            continue
        if _facing(moved_normals, i, normals, near_j):
            out[i] = near_j
            continue
        count = nearest_k(qx, qy, qz, points, starts, lo, shape, cell, reach2, best_d, best_j)
        for k in range(1, count):  # the first is the nearest, which does not face its way
            if _facing(moved_normals, i, normals, best_j[k]):
                out[i] = best_j[k]
                break
    return out


@numba.njit(cache=True, inline="always")
def _span(c, u, cell, near_d, lo, hi):  # pragma: no cover
    """The cells along one axis (range lo..hi of c - 1 .. c + 1) whose gap to the point (``u`` into cell ``c``),
    as the loop computes it, is within ``near_d``: c itself, and each neighbour only then."""
    above = cell - u  # the gap to the cell above, as the loop computes it
    return max(lo, c - 1 if u * u <= near_d else c), min(hi, c + 2 if above * above <= near_d else c + 1)


@numba.njit(cache=True, inline="always")
def _facing(a, i, b, j) -> bool:  # pragma: no cover
    return a[i, 0] * b[j, 0] + a[i, 1] * b[j, 1] + a[i, 2] * b[j, 2] > FACING
