"""Open3D ray-casting scenes over our triangle meshes: one way to build them, and point-to-surface distances."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from ..geometry import TriMesh
from ..open3d_lib import open3d


def raycasting_scene(meshes: Iterable[TriMesh]):
    """An ``open3d.t.geometry.RaycastingScene`` holding the triangles of every non-empty mesh (float32 copies);
    any object with ``vertices`` (n, 3) and ``faces`` (m, 3) will do."""
    o3d = open3d()
    scene = o3d.t.geometry.RaycastingScene()
    for mesh in meshes:
        if len(mesh.faces):
            scene.add_triangles(
                o3d.core.Tensor(mesh.vertices.astype(np.float32)), o3d.core.Tensor(mesh.faces.astype(np.uint32))
            )
    return scene


def distances_to_mesh(points: np.ndarray, mesh: TriMesh) -> np.ndarray:
    """(n,) unsigned distance (m) from each point (n, 3) to the surface of ``mesh``."""
    scene = raycasting_scene([mesh])
    return scene.compute_distance(open3d().core.Tensor(points.astype(np.float32))).numpy().astype(np.float64)
