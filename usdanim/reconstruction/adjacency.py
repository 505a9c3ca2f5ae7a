"""Face adjacency of a triangle mesh through shared edges."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..geometry import distinct


def face_adjacency(faces: np.ndarray) -> np.ndarray:
    """(k, 2) int64 pairs of faces that share an edge (each pair once, smaller index first, sorted).

    faces: (m, 3) int64. Non-manifold edges (more than two faces) pair every face with the next one on it, taking
    the faces' first edges (vertex 0 to 1) in face order, then their second, then their third. The edges go
    through a compiled hash table in one pass: sorting 3m edge keys took four times as long.
    """
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    if len(faces) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    pair = distinct(_shared_edges(faces, int(faces.max()) + 1))
    return np.stack([pair // len(faces), pair % len(faces)], axis=1)


@njit(cache=True, nogil=True)
def _shared_edges(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """Each pair of faces met on an edge as one key, smaller * m + larger (repeats and all)."""
    m = faces.shape[0]
    size = 1
    while size < 6 * m:  # 3m edges at most, the table at most half full
        size *= 2
    keys = np.full(size, -1, dtype=np.int64)
    last = np.empty(size, dtype=np.int64)  # the face that met the edge last
    out = np.empty(3 * m, dtype=np.int64)
    found = 0
    for j in range(3):
        for f in range(m):
            a, b = faces[f, j], faces[f, (j + 1) % 3]
            key = min(a, b) * n_vertices + max(a, b)
            slot = (key * 0x9E3779B97F4A7C15) & (size - 1)
            while keys[slot] != -1 and keys[slot] != key:
                slot = (slot + 1) & (size - 1)
            if keys[slot] == -1:
                keys[slot] = key
            elif last[slot] != f:
                out[found] = min(last[slot], f) * m + max(last[slot], f)
                found += 1
            last[slot] = f
    return out[:found]
