"""The marching-cubes mesh made clean and canonical: shared vertices merged, degenerate faces and small floating
components dropped, vertex normals, a run-independent order. One pass of sorts and a compiled union-find over
the faces instead of Open3D's legacy clean-up calls, which took 1.3 s of a 295-frame room's build on one core."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..geometry import TriMesh


def clean_mesh(positions: np.ndarray, faces: np.ndarray, colors: np.ndarray, min_component_faces: int) -> TriMesh:
    """The mesh of marching cubes' (n, 3) positions (m), (k, 3) faces and (n, 3) colours (0..1) made clean.

    Vertices at one position (a block border's edge, computed in both blocks) become one, keeping the attributes
    of the first; faces left with a repeated vertex go; connected components (faces sharing a vertex) of fewer
    than ``min_component_faces`` faces go, and then the vertices no face uses. Vertex normals are the normalised
    sums of their faces' area-weighted normals. Vertices come sorted by position (x, then y, then z) and faces
    by their indices, each rotated to start at its smallest (orientation kept): Open3D's multi-threaded hash map
    returns marching-cubes output in a run-dependent order, and this order makes the mesh, and every face index
    derived from it, the same on every run.
    """
    positions = np.asarray(positions, dtype=np.float64)
    order = np.lexsort((positions[:, 2], positions[:, 1], positions[:, 0]))
    ordered = positions[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = np.any(ordered[1:] != ordered[:-1], axis=1)
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.cumsum(first) - 1  # each vertex's place among the distinct positions, in sorted order
    keep_vertex = order[first]  # the first of each position (lexsort is stable)
    faces = rank[faces]
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    component = _face_components(faces, len(keep_vertex))
    faces = faces[np.bincount(component)[component] >= min_component_faces]
    used = np.zeros(len(keep_vertex), dtype=bool)
    used[faces.ravel()] = True
    renumber = np.cumsum(used) - 1
    faces = renumber[faces]
    vertices = ordered[first][used]
    return TriMesh(
        vertices,
        sorted_faces(faces, len(vertices)),
        np.asarray(colors, dtype=np.float32)[keep_vertex[used]],
        vertex_normals(vertices, faces),
    )


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n, 3) float32 unit vertex normals: each vertex's sum of its faces' cross products (area-weighted)
    normalised; a vertex whose sum is zero gets zero, as Open3D's ``compute_vertex_normals`` gives."""
    return _vertex_normals(np.ascontiguousarray(vertices, dtype=np.float64), np.ascontiguousarray(faces))


@njit(cache=True, nogil=True)
def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    sums = np.zeros((vertices.shape[0], 3))
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        u0, u1, u2 = vertices[b, 0] - vertices[a, 0], vertices[b, 1] - vertices[a, 1], vertices[b, 2] - vertices[a, 2]
        w0, w1, w2 = vertices[c, 0] - vertices[a, 0], vertices[c, 1] - vertices[a, 1], vertices[c, 2] - vertices[a, 2]
        n0, n1, n2 = u1 * w2 - u2 * w1, u2 * w0 - u0 * w2, u0 * w1 - u1 * w0
        for v in (a, b, c):
            sums[v, 0] += n0
            sums[v, 1] += n1
            sums[v, 2] += n2
    out = np.zeros((vertices.shape[0], 3), dtype=np.float32)
    for v in range(vertices.shape[0]):
        norm = np.sqrt(sums[v, 0] ** 2 + sums[v, 1] ** 2 + sums[v, 2] ** 2)
        if norm > 0:
            for k in range(3):
                out[v, k] = sums[v, k] / norm
    return out


def sorted_faces(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """(m, 3) faces each rotated to start at its smallest index (orientation kept), sorted by their indices."""
    faces = _rotated(np.ascontiguousarray(faces, dtype=np.int64))
    if n_vertices < 1 << 21:  # three indices in one 63-bit key: one sort instead of three
        key = (faces[:, 0] << 42) | (faces[:, 1] << 21) | faces[:, 2]
        return faces[np.argsort(key, kind="stable")]
    return faces[np.lexsort((faces[:, 2], faces[:, 1], faces[:, 0]))]


@njit(cache=True, nogil=True)
def _rotated(faces: np.ndarray) -> np.ndarray:
    out = np.empty_like(faces)
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        if b < a and b <= c:
            a, b, c = b, c, a
        elif c < a and c < b:
            a, b, c = c, a, b
        out[f, 0], out[f, 1], out[f, 2] = a, b, c
    return out


def face_components(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """(m,) connected-component label of each face (faces sharing a vertex are connected); labels are the
    smallest vertex index of each component, not 0..k-1."""
    return _face_components(np.ascontiguousarray(faces, dtype=np.int64), n_vertices)


@njit(cache=True, nogil=True)
def _face_components(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    parent = np.arange(n_vertices)
    for f in range(faces.shape[0]):
        a = _root(parent, faces[f, 0])
        for j in range(1, 3):
            b = _root(parent, faces[f, j])
            if a < b:
                parent[b] = a
            elif b < a:
                parent[a] = b
                a = b
    labels = np.empty(faces.shape[0], dtype=np.int64)
    for f in range(faces.shape[0]):
        labels[f] = _root(parent, faces[f, 0])
    return labels


@njit(inline="always")
def _root(parent: np.ndarray, v: int) -> int:
    """The root of ``v``'s set, halving the path on the way (each node then points to its grandparent)."""
    while parent[v] != v:
        parent[v] = parent[parent[v]]
        v = parent[v]
    return v
