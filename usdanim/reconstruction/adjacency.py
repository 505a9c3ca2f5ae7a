"""Face adjacency of a triangle mesh through shared edges."""

from __future__ import annotations

import numpy as np


def face_adjacency(faces: np.ndarray) -> np.ndarray:
    """(k, 2) int64 pairs of faces that share an edge (each pair once, smaller index first).

    faces: (m, 3) int64. Non-manifold edges (more than two faces) pair every face with the next one on it.
    """
    m = len(faces)
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    edges.sort(axis=1)
    owner = np.tile(np.arange(m), 3)
    key = edges[:, 0] * (int(edges.max()) + 1 if len(edges) else 1) + edges[:, 1]
    order = np.argsort(key, kind="stable")
    key, owner = key[order], owner[order]
    same = key[1:] == key[:-1]
    pairs = np.stack([owner[:-1][same], owner[1:][same]], axis=1)
    pairs.sort(axis=1)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    return np.unique(pairs, axis=0)
