"""The compiled loops (numba) compiled ahead of the first build: ``python -m usdanim.compiled`` (``make install``
runs it) calls each on tiny arrays of the types a build gives it, so that numba compiles and caches it (in the
package's ``__pycache__``) now, not ~10 s into the first build."""

from __future__ import annotations

import time

import numpy as np


def warm() -> None:
    """Compile (or load from the cache) every compiled loop, with the argument types a build uses."""
    from .geometry import TriMesh, smoothed_face_normals
    from .objects import instances, voxel_owners
    from .objects.association import assign, iou_with_overlaps
    from .objects.instance import Instance, key_bounds, ray_voxel_keys
    from .proxies.boards import to_far_side
    from .proxies.facing_pairs import FacingGrid
    from .proxies.free_space import FreeSpace
    from .proxies.point_grid import PointGrid
    from .reconstruction.adjacency import face_adjacency
    from .reconstruction.mesh_cleanup import clean_mesh
    from .reconstruction.planes import PlaneOptions, _octree_leaves
    from .scan.decode import in_range
    from .scan.detections import value_counts

    depths = np.full((2, 8, 16), 1500, dtype=np.uint16)
    depths[:, :, :4] = 0
    free = FreeSpace(depths, np.stack([np.eye(4)] * 2), np.array([[10.0, 0, 8], [0, 10.0, 4], [0, 0, 1]]))
    points = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 2.0]])
    free.seen_free(points, 0.03)
    free.seen_past_share(points, 0.02, at_silhouettes=False)
    free.surface_offsets(points, -points / np.linalg.norm(points, axis=1, keepdims=True))
    keys = ray_voxel_keys(np.zeros((3, 2)), np.ones((1, 3)), np.eye(4), 0.02)[0]
    inst = Instance(0)
    owners = voxel_owners.VoxelOwners(bits=2)
    for step in range(3):  # the third grows the table
        unique, counts = inst.add_voxels(keys + step)
        owners.update(unique, counts, 0)
    owners.first_held(np.stack([keys, keys + 1]))
    owners.owners(keys)
    key_bounds(keys)
    rays = np.zeros((2, 3, 2))
    owners.seen_along(np.ones(6), rays.reshape(-1, 2), np.ones(6), np.zeros(3), np.eye(4), 0.02)
    colour, lut = np.zeros((2, 3), dtype=np.int32), np.zeros(256, np.int16)
    for depth in (np.ones((4, 6), dtype=np.uint16), np.ones((4, 6), dtype=np.float32)):  # the sensor's, metres
        instances._frame_cells(np.zeros(4, dtype=np.uint8), colour, lut, depth, np.float32(1000.0), 2, 2, rays, 1,
                               0.15, np.eye(4), 0.02)  # fmt: skip
    value_counts(np.zeros((4, 4), dtype=np.uint8))
    for ids in (np.zeros((2, 3), dtype=np.int16), np.zeros((2, 3), dtype=np.int64)):  # the build's, iou_matrix's
        assign(iou_with_overlaps(ids, np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64), 1, 1), 0.25)
    in_range(np.zeros((2, 2), dtype=np.uint16), 100.0, 5000.0)
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float32)
    clean_mesh(square, np.array([[0, 1, 2], [0, 2, 3]]), square, 1)
    face_adjacency(np.array([[0, 1, 2], [0, 2, 3]]))
    square_mesh = TriMesh(square.astype(np.float64), np.array([[0, 1, 2], [0, 2, 3]]))
    smoothed_face_normals(square_mesh)  # and the face normals and areas
    square_mesh.face_centroids()
    instances._largest_runs(np.zeros(3, dtype=np.int64), np.array([1.0, 1.1, 2.0]), 0.15)
    FacingGrid(points, points, 0.05).pairs(points, points, 0.05)
    to_far_side(points, points, np.full(2, 0.04))
    PointGrid(points, 0.05).within(points, 0.05)
    corners = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 1]])
    _octree_leaves(corners, np.tile([0.0, 0, 1], (8, 1)), np.ones(8), PlaneOptions())


if __name__ == "__main__":
    start = time.perf_counter()
    warm()
    print(f"usdanim: compiled loops ready ({time.perf_counter() - start:.1f} s)")
