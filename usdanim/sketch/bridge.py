"""Getting from where one stroke's motion ends to where the next begins: a walk on walkable ground around
what stands in the way (A* over an occupancy grid of the scene at that level), or, where no such walk exists
(another level, no floor, no gap in the furniture), a cut.

Occupancy: a cell is free where the scene has ground within ``STEP`` of the level under it and no triangle of
the scene reaches into the body's height above it (``STEP`` .. ``HEAD``), with ``CLEARANCE`` kept from what
blocks. Stage frame: Y-up, metres.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ..geometry import TriMesh

CELL = 0.1
STEP = 0.12  # ground within this of the level counts as the level; obstacles start above it
HEAD = 1.7
CLEARANCE = 0.25  # half a body's width, arms swinging
NEAR = 0.3  # ends closer than this are simply blended


@dataclass
class Bridge:
    """kind: ``blend`` (close enough), ``walk`` (path (n, 3) on the ground) or ``cut`` (no walk exists)."""

    kind: str
    path: np.ndarray | None = None


class Walkable:
    """Occupancy grids of the scene's meshes (stage frame), one per level asked for."""

    def __init__(self, meshes: list[TriMesh]) -> None:
        verts = [m.vertices[m.faces] for m in meshes if len(m.faces)]
        self.triangles = np.concatenate(verts) if verts else np.zeros((0, 3, 3))
        lo = self.triangles.reshape(-1, 3).min(axis=0) if len(self.triangles) else np.zeros(3)
        hi = self.triangles.reshape(-1, 3).max(axis=0) if len(self.triangles) else np.zeros(3)
        self.origin = lo[[0, 2]] - CELL
        self.shape = tuple(np.ceil((hi[[0, 2]] - lo[[0, 2]]) / CELL).astype(int) + 3)
        self._samples = self._sample_triangles()
        self._grids: dict[int, np.ndarray] = {}

    def _sample_triangles(self) -> np.ndarray:
        """(n, 3) points covering every triangle at half a cell's spacing."""
        out = []
        for tri in self.triangles:
            edge = max(
                np.linalg.norm(tri[1] - tri[0]), np.linalg.norm(tri[2] - tri[0]), np.linalg.norm(tri[2] - tri[1])
            )
            k = max(1, int(np.ceil(edge / (CELL / 2))))
            i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
            keep = i + j <= k
            u, v = i[keep] / k, j[keep] / k
            out.append(tri[0] + u[:, None] * (tri[1] - tri[0]) + v[:, None] * (tri[2] - tri[0]))
        return np.concatenate(out) if out else np.zeros((0, 3))

    def cell(self, xz: np.ndarray) -> np.ndarray:
        return np.floor((np.asarray(xz) - self.origin) / CELL).astype(int)

    def centre(self, ij: np.ndarray) -> np.ndarray:
        return self.origin + (np.asarray(ij) + 0.5) * CELL

    def free(self, level: float) -> np.ndarray:
        """(nx, nz) bool: cells the body can stand in at ``level``."""
        key = int(round(level / 0.05))
        if key in self._grids:
            return self._grids[key]
        p = self._samples
        ij = self.cell(p[:, [0, 2]])
        inside = (ij >= 0).all(axis=1) & (ij[:, 0] < self.shape[0]) & (ij[:, 1] < self.shape[1])
        ground = np.zeros(self.shape, dtype=bool)
        blocked = np.zeros(self.shape, dtype=bool)
        height = p[:, 1] - level
        on_level = inside & (np.abs(height) <= STEP)
        ground[ij[on_level, 0], ij[on_level, 1]] = True
        in_way = inside & (height > STEP) & (height < HEAD)
        blocked[ij[in_way, 0], ij[in_way, 1]] = True
        ground = ndimage.binary_closing(ground, iterations=1)  # the scan's small holes are still floor
        reach = int(np.ceil(CLEARANCE / CELL))
        disk = np.hypot(*np.mgrid[-reach : reach + 1, -reach : reach + 1]) <= reach
        grid = ground & ~ndimage.binary_dilation(blocked, structure=disk)
        self._grids[key] = grid
        return grid

    def path(self, start: np.ndarray, end: np.ndarray) -> np.ndarray | None:
        """A walk (n, 3) from ``start`` to ``end`` (3,) on the level between them, or None."""
        if abs(start[1] - end[1]) > STEP:
            return None
        level = (start[1] + end[1]) / 2
        grid = self.free(level).copy()
        a, b = self.cell(start[[0, 2]]), self.cell(end[[0, 2]])
        for c in (a, b):  # a stroke may end close to furniture: its own cell and neighbours are standable
            if not ((c >= 0).all() and c[0] < self.shape[0] and c[1] < self.shape[1]):
                return None
            grid[max(c[0] - 1, 0) : c[0] + 2, max(c[1] - 1, 0) : c[1] + 2] = True
        cells = _astar(grid, tuple(a), tuple(b))
        if cells is None:
            return None
        pts = self.centre(np.array(cells, dtype=float))
        pts[0], pts[-1] = start[[0, 2]], end[[0, 2]]
        strict = ndimage.binary_erosion(grid, iterations=1)  # straight cuts keep a cell more from what blocks
        for c in (a, b):
            strict[max(c[0] - 1, 0) : c[0] + 2, max(c[1] - 1, 0) : c[1] + 2] = True
        pts = _string_pull(strict, pts, self)
        xz = _resample(pts, 0.05)
        y = np.interp(np.linspace(0, 1, len(xz)), [0, 1], [start[1], end[1]])
        return np.column_stack([xz[:, 0], y, xz[:, 1]])

    def bridge(self, start: np.ndarray, end: np.ndarray) -> Bridge:
        if np.linalg.norm((end - start)[[0, 2]]) < NEAR and abs(end[1] - start[1]) < STEP:
            return Bridge("blend")
        path = self.path(start, end)
        return Bridge("walk", path) if path is not None else Bridge("cut")


def _astar(grid: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> list[tuple[int, int]] | None:
    moves = [(1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0),
             (1, 1, 2**0.5), (1, -1, 2**0.5), (-1, 1, 2**0.5), (-1, -1, 2**0.5)]  # fmt: skip
    best = {a: 0.0}
    came: dict[tuple[int, int], tuple[int, int]] = {}
    heap = [(0.0, a)]
    while heap:
        _, c = heapq.heappop(heap)
        if c == b:
            out = [c]
            while c in came:
                c = came[c]
                out.append(c)
            return out[::-1]
        for di, dj, cost in moves:
            n = (c[0] + di, c[1] + dj)
            if not (0 <= n[0] < grid.shape[0] and 0 <= n[1] < grid.shape[1]) or not grid[n]:
                continue
            g = best[c] + cost
            if g < best.get(n, np.inf):
                best[n] = g
                came[n] = c
                heapq.heappush(heap, (g + float(np.hypot(b[0] - n[0], b[1] - n[1])), n))
    return None


def _clear(grid: np.ndarray, p: np.ndarray, q: np.ndarray, w: Walkable) -> bool:
    n = max(2, int(np.ceil(np.linalg.norm(q - p) / (CELL / 3))))
    ij = w.cell(p + (q - p) * np.linspace(0, 1, n)[:, None])
    ok = (ij >= 0).all(axis=1) & (ij[:, 0] < grid.shape[0]) & (ij[:, 1] < grid.shape[1])
    return bool(ok.all() and grid[ij[:, 0], ij[:, 1]].all())


def _string_pull(grid: np.ndarray, pts: np.ndarray, w: Walkable) -> np.ndarray:
    """Drop the grid path's corners that a straight line can skip."""
    out, i = [pts[0]], 0
    while i < len(pts) - 1:
        j = len(pts) - 1
        while j > i + 1 and not _clear(grid, pts[i], pts[j], w):
            j -= 1
        out.append(pts[j])
        i = j
    return np.array(out)


def _resample(pts: np.ndarray, step: float) -> np.ndarray:
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    n = max(2, int(np.ceil(s[-1] / step)) + 1)
    t = np.linspace(0, s[-1], n)
    return np.column_stack([np.interp(t, s, pts[:, 0]), np.interp(t, s, pts[:, 1])])
