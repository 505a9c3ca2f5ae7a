"""The marching-cubes clean-up against Open3D's legacy calls that it replaced, on a mesh with what marching cubes
gives: vertices repeated at block borders, faces that collapse once they are merged, small floating pieces."""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from usdanim.open3d_lib import open3d
from usdanim.reconstruction.mesh_cleanup import clean_mesh, face_components


def _open3d_clean(positions, faces, colors, min_faces):
    """Open3D's legacy clean-up, then vertices sorted by position and faces by their rotated indices."""
    o3d = open3d()
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(positions), o3d.utility.Vector3iVector(faces))
    mesh.vertex_colors = o3d.utility.Vector3dVector(colors)
    mesh.remove_duplicated_vertices()
    mesh.remove_degenerate_triangles()
    f = np.asarray(mesh.triangles)
    edges = np.concatenate([f[:, :2], f[:, 1:]])
    n = len(mesh.vertices)
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    labels = connected_components(graph, directed=False)[1][f[:, 0]]
    mesh.remove_triangles_by_mask(np.bincount(labels)[labels] < min_faces)
    mesh.remove_unreferenced_vertices()
    mesh.compute_vertex_normals()
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
    order = np.lexsort((v[:, 2], v[:, 1], v[:, 0]))
    rank = np.argsort(order)
    f = rank[f]
    f = np.array([np.roll(t, -int(np.argmin(t))) for t in f])
    f = f[np.lexsort((f[:, 2], f[:, 1], f[:, 0]))]
    return v[order], f, np.asarray(mesh.vertex_colors)[order], np.asarray(mesh.vertex_normals)[order]


def _grid_sheet(n: int, origin: np.ndarray, rng) -> tuple[np.ndarray, np.ndarray]:
    """A bumpy n × n sheet of 2 (n-1)^2 faces, each face with vertices of its own (a position repeated by up to
    six faces, as blocks repeat theirs), in random orientation."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    grid = np.stack([i, j, rng.integers(0, 3, (n, n))], -1).reshape(-1, 3) * 0.02 + origin
    q = (i[:-1, :-1] * n + j[:-1, :-1]).ravel()
    faces = np.concatenate([np.stack([q, q + n, q + 1], 1), np.stack([q + 1, q + n, q + n + 1], 1)])
    faces = np.where(rng.random(len(faces))[:, None] < 0.5, faces, faces[:, ::-1])
    return grid[faces.ravel()], np.arange(faces.size).reshape(-1, 3)


def test_clean_mesh_is_open3d_clean_up_in_canonical_order():
    rng = np.random.default_rng(7)
    parts = [_grid_sheet(12, np.zeros(3), rng), _grid_sheet(4, np.array([1.0, 0, 0]), rng)]  # 242 and 18 faces
    positions = np.concatenate([parts[0][0], parts[1][0]])
    faces = np.concatenate([parts[0][1], parts[1][1] + len(parts[0][0])])
    # two faces that merging collapses: a vertex of each moved onto another of the same face
    faces = np.concatenate([faces, [[0, 1, 2], [3, 4, 5]]])
    positions = np.concatenate([positions, positions[[7, 7, 9, 11, 12, 11]]])
    faces[-2:] = len(positions) - 6 + np.array([[0, 1, 2], [3, 4, 5]])
    shuffle = rng.permutation(len(positions))  # the hash map's run-dependent order
    positions, faces = positions[shuffle], np.argsort(shuffle)[faces]
    faces = faces[rng.permutation(len(faces))]
    colors = rng.random((len(positions), 3))
    ours = clean_mesh(positions.astype(np.float32), faces, colors.astype(np.float32), 100)
    v, f, c, n = _open3d_clean(positions.astype(np.float32).astype(np.float64), faces, colors.astype(np.float32), 100)
    assert len(ours.faces) == 242  # the small sheet and both collapsed faces gone
    assert len(ours.vertices) == 144
    assert np.array_equal(ours.vertices, v) and np.array_equal(ours.faces, f)
    assert np.array_equal(ours.colors, c.astype(np.float32))
    assert np.allclose(ours.normals, n, atol=1e-6)
    assert np.allclose(np.linalg.norm(ours.normals, axis=1), 1, atol=1e-6)


def test_face_components_join_faces_through_shared_vertices():
    faces = np.array([[0, 1, 2], [5, 6, 7], [2, 3, 4], [7, 8, 9], [10, 11, 12]])
    labels = face_components(faces, 13)
    assert labels[0] == labels[2] and labels[1] == labels[3]
    assert len({labels[0], labels[1], labels[4]}) == 3
