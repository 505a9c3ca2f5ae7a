"""Geometry every step shares: the plain-data triangle mesh, and points inside a convex hull."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np


@dataclass
class TriMesh:
    """A triangle mesh.

    vertices: (n, 3) float64 metres. faces: (m, 3) int64. colors: (n, 3) float32 linear 0..1 or None.
    normals: (n, 3) float32 unit vertex normals or None.
    """

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray | None = None
    normals: np.ndarray | None = None

    def transformed(self, m: np.ndarray) -> TriMesh:
        """The mesh under the rigid 4×4 ``m`` (column-vector convention, p' = m · [p, 1])."""
        r, t = m[:3, :3], m[:3, 3]
        normals = None if self.normals is None else (self.normals @ r.T).astype(np.float32)
        return TriMesh(self.vertices @ r.T + t, self.faces, self.colors, normals)

    def submesh(self, faces: np.ndarray) -> TriMesh:
        """The mesh of the faces ``faces`` (k,) indices, in that order, with only the vertices they use (in
        their order here)."""
        tri = self.faces[np.asarray(faces, dtype=np.int64)]
        used, inverse = np.unique(tri.ravel(), return_inverse=True)
        return TriMesh(self.vertices[used], inverse.reshape(-1, 3).astype(np.int64),
                       None if self.colors is None else self.colors[used],
                       None if self.normals is None else self.normals[used])  # fmt: skip

    @staticmethod
    def concatenate(meshes: list[TriMesh]) -> TriMesh:
        """One mesh of ``meshes`` in order (faces re-indexed); colours and normals where every part has them."""
        offsets = np.cumsum([0] + [len(m.vertices) for m in meshes])
        vertices = np.vstack([m.vertices for m in meshes]) if meshes else np.zeros((0, 3))
        faces = (
            np.vstack([m.faces + o for m, o in zip(meshes, offsets, strict=False)])
            if meshes
            else np.zeros((0, 3), np.int64)
        )
        colors = np.vstack([m.colors for m in meshes]) if meshes and all(m.colors is not None for m in meshes) else None
        normals = (
            np.vstack([m.normals for m in meshes]) if meshes and all(m.normals is not None for m in meshes) else None
        )
        return TriMesh(vertices, faces.astype(np.int64), colors, normals)

    def face_centroids(self) -> np.ndarray:
        """(m, 3) float64."""
        if self.vertices.dtype == np.float64:
            return _centroids(np.ascontiguousarray(self.vertices), self._checked_faces())
        return self.vertices[self.faces].mean(axis=1)

    def face_normals_areas(self) -> tuple[np.ndarray, np.ndarray]:
        """(m, 3) unit face normals (right-hand rule) and (m,) areas in m²."""
        if self.vertices.dtype == np.float64:
            return _normals_areas(np.ascontiguousarray(self.vertices), self._checked_faces())
        tri = self.vertices[self.faces]
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        norm = np.linalg.norm(cross, axis=1)
        normals = cross / np.maximum(norm, 1e-20)[:, None]
        return normals, 0.5 * norm

    def _checked_faces(self) -> np.ndarray:
        """The faces as the compiled passes take them ((m, 3) int64, C order), ``IndexError`` where one names a
        vertex the mesh lacks (the compiled loops do not check)."""
        faces = np.ascontiguousarray(self.faces, dtype=np.int64)
        if len(faces) and (faces.min() < 0 or faces.max() >= len(self.vertices)):
            raise IndexError(f"a face names vertex {faces.min() if faces.min() < 0 else faces.max()} of a mesh of "
                             f"{len(self.vertices)} vertices")  # fmt: skip
        return faces


# A face's centroid, normal and area in one compiled pass over the faces, where numpy gathered every face's corners
# into an (m, 3, 3) array first, twice (0.09 + 0.16 s on the 236-frame room's 565,000 faces; 0.005 + 0.02 s here):
# the same operations in the same order as numpy's mean over the corners, cross product and norm, so the same bits.


@numba.njit(cache=True, nogil=True)
def _centroids(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:  # pragma: no cover
    out = np.empty((faces.shape[0], 3))
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        for k in range(3):
            out[f, k] = (vertices[a, k] + vertices[b, k] + vertices[c, k]) / 3.0
    return out


@numba.njit(cache=True, nogil=True)
def _normals_areas(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    normals, areas = np.empty((faces.shape[0], 3)), np.empty(faces.shape[0])
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        ux, uy, uz = vertices[b, 0] - vertices[a, 0], vertices[b, 1] - vertices[a, 1], vertices[b, 2] - vertices[a, 2]
        vx, vy, vz = vertices[c, 0] - vertices[a, 0], vertices[c, 1] - vertices[a, 1], vertices[c, 2] - vertices[a, 2]
        x, y, z = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        norm = np.sqrt(x * x + y * y + z * z)
        d = max(norm, 1e-20)
        normals[f, 0], normals[f, 1], normals[f, 2] = x / d, y / d, z / d
        areas[f] = 0.5 * norm
    return normals, areas


def smoothed_face_normals(mesh: TriMesh, iterations: int = 2,
                          normals_areas: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:  # fmt: skip
    """(m, 3) unit face normals averaged over the neighbourhood (face → vertex → face, ``iterations`` times);
    ``normals_areas``: the mesh's ``face_normals_areas()`` where the caller has them already.

    Marching-cubes faces of a noisy TSDF point every which way; their neighbourhood average is what a plane
    test should compare.
    """
    normals, areas = mesh.face_normals_areas() if normals_areas is None else normals_areas
    faces = mesh._checked_faces()
    return _smoothed(np.ascontiguousarray(normals, dtype=np.float64), np.ascontiguousarray(areas, dtype=np.float64),
                     faces, len(mesh.vertices), iterations)  # fmt: skip


@numba.njit(cache=True, nogil=True)
def _smoothed(normals, areas, faces, n_vertices, iterations):  # pragma: no cover
    """``smoothed_face_normals``' rounds in one compiled pass each: the area-weighted normals added onto each face's
    corners in face order, then each face's three corners' sums added and made unit. The same sums, in the same
    order, as numpy's ``bincount`` per axis and ``sum`` over the corners (0.30 s with them on the 236-frame room's
    565,000 faces, 0.02 s here)."""
    out = normals.copy()
    vertex = np.empty((n_vertices, 3))
    for _ in range(iterations):
        vertex[:] = 0.0
        for f in range(faces.shape[0]):
            wx, wy, wz = out[f, 0] * areas[f], out[f, 1] * areas[f], out[f, 2] * areas[f]
            for k in range(3):
                v = faces[f, k]
                vertex[v, 0] += wx
                vertex[v, 1] += wy
                vertex[v, 2] += wz
        for f in range(faces.shape[0]):
            a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
            x = vertex[a, 0] + vertex[b, 0] + vertex[c, 0]
            y = vertex[a, 1] + vertex[b, 1] + vertex[c, 1]
            z = vertex[a, 2] + vertex[b, 2] + vertex[c, 2]
            norm = max(np.sqrt(x * x + y * y + z * z), 1e-20)
            out[f, 0], out[f, 1], out[f, 2] = x / norm, y / norm, z / norm
    return out


def in_hull(points: np.ndarray, of: np.ndarray) -> np.ndarray:
    """(n,) bool: the points (n, d) inside the convex hull of the points ``of`` (m, d); all False where those span
    no d-dimensional hull (too few, or flat)."""
    return hull_test(of)(points)


def hull_test(of: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """``in_hull`` against one hull, built once: a function of (n, d) points giving (n,) bool."""
    from scipy.spatial import ConvexHull, Delaunay, QhullError

    try:
        triangulation = Delaunay(of[ConvexHull(of).vertices])
    except (QhullError, ValueError):
        return lambda points: np.zeros(len(points), dtype=bool)
    return lambda points: triangulation.find_simplex(points) >= 0


# numpy ≥ 2.3's plain ``np.unique(values)`` goes through a hash table, and ``np.unique(rows, axis=0)`` sorts rows
# as opaque records: on 845,000 keys of many distinct values they took 1.1 s where one sort takes 0.07 s.


def distinct(values: np.ndarray) -> np.ndarray:
    """The sorted distinct values of a 1-D array (``np.unique(values)``, by one sort)."""
    s = np.sort(np.asarray(values).ravel())
    keep = np.ones(len(s), dtype=bool)
    keep[1:] = s[1:] != s[:-1]
    return s[keep]


def distinct_rows(rows: np.ndarray, return_inverse: bool = False, return_counts: bool = False):
    """``np.unique(rows, axis=0, return_inverse=..., return_counts=...)`` for (n, k) integer rows, by one sort
    of their ``row_keys`` where the rows' ranges fit 62 bits together."""
    rows = np.asarray(rows)
    if len(rows) == 0 or rows.ndim != 2 or rows.dtype.kind not in "iu":
        return np.unique(rows, axis=0, return_inverse=return_inverse, return_counts=return_counts)
    span = rows.max(axis=0).astype(np.float64) - rows.min(axis=0).astype(np.float64) + 1
    if float(np.prod(span)) >= 2.0**62:
        return np.unique(rows, axis=0, return_inverse=return_inverse, return_counts=return_counts)
    _, first, inverse, counts = np.unique(row_keys(rows), return_index=True, return_inverse=True, return_counts=True)
    out = (rows[first],) + ((inverse,) if return_inverse else ()) + ((counts,) if return_counts else ())
    return out if len(out) > 1 else out[0]


def row_keys(rows: np.ndarray) -> np.ndarray:
    """(n,) int64: one key per row of integers (n, k; of any numeric type, whole numbers), ordered as the rows (first
    column most significant: cells by x, then y, then z); equal rows, equal keys. The rows' ranges must fit 63 bits
    together (a room's cells at any voxel size do)."""
    columns = np.array(rows, dtype=np.int64, order="F")  # each column contiguous: its minimum and maximum 1.6x faster
    lo = [int(c.min()) for c in columns.T] if len(columns) else [0] * columns.shape[1]
    hi = [int(c.max()) for c in columns.T] if len(columns) else [0] * columns.shape[1]
    key = columns[:, 0] - lo[0]
    for column in range(1, columns.shape[1]):
        key = key * (hi[column] - lo[column] + 1) + (columns[:, column] - lo[column])
    return key
