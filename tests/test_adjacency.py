"""Face adjacency through shared edges, against a plain loop over the edges."""

from __future__ import annotations

import numpy as np

from usdanim.reconstruction.adjacency import face_adjacency


def _by_loop(faces: np.ndarray) -> np.ndarray:
    """Each face paired with the face met last on each of its edges (first edges of all faces, then second, then
    third), as sorted unique (smaller, larger) pairs."""
    last: dict[tuple[int, int], int] = {}
    pairs = set()
    for j in range(3):
        for f, face in enumerate(faces.tolist()):
            edge = tuple(sorted((face[j], face[(j + 1) % 3])))
            if edge in last and last[edge] != f:
                pairs.add((min(last[edge], f), max(last[edge], f)))
            last[edge] = f
    return np.array(sorted(pairs), dtype=np.int64).reshape(-1, 2)


def test_face_adjacency_on_a_grid_with_a_fin_and_a_repeated_face():
    n = 9
    q = np.arange(n * n).reshape(n, n)[:-1, :-1].ravel()
    grid = np.concatenate([np.stack([q, q + n, q + 1], 1), np.stack([q + 1, q + n, q + n + 1], 1)])
    rng = np.random.default_rng(3)
    grid = grid[rng.permutation(len(grid))]
    assert len(face_adjacency(grid)) == 176  # an 8 × 8 grid's inner edges: 64 diagonals, 2 × 56 between cells
    assert np.array_equal(face_adjacency(grid), _by_loop(grid))
    fin = [[0, 1, n * n], [1, 0, n * n + 1]]  # two more faces on the grid's first edge: it has three, then four
    faces = np.concatenate([grid, fin, grid[:1]])
    faces = faces[rng.permutation(len(faces))]
    assert np.array_equal(face_adjacency(faces), _by_loop(faces))
    assert face_adjacency(np.zeros((0, 3), dtype=np.int64)).shape == (0, 2)
