"""Depth images of small test scenes (trimesh meshes) from chosen cameras, by Open3D ray casting: what a depth
camera would measure, for tests of fusion and of free-space carving. OpenCV camera axes, metres."""

from __future__ import annotations

import numpy as np

from usdanim.open3d_lib import open3d
from usdanim.reconstruction.raycast import raycasting_scene
from usdanim.synth.camera_path import look_at

W, H = 160, 120
K = np.array([[140.0, 0.0, 79.5], [0.0, 140.0, 59.5], [0.0, 0.0, 1.0]])


# a ScanNet depth camera: 640 x 480, 3 mm pixels at 1.7 m, for what needs centimetres (a board's edge)
SCANNET_K = np.array([[577.6, 0.0, 318.9], [0.0, 578.7, 242.7], [0.0, 0.0, 1.0]])


def depth_view(meshes, eye, target, k: np.ndarray = K) -> tuple[np.ndarray, np.ndarray]:
    """((h, w) uint16 depth in mm, 0 where nothing is hit; (4, 4) camera-to-world pose) of ``meshes`` seen from
    ``eye`` looking at ``target``, by a camera of intrinsics ``k`` (W x H pixels, or 640 x 480 for
    ``SCANNET_K``)."""
    pose = look_at(np.asarray(eye, float), np.asarray(target, float))
    w, h = (W, H) if k is K else (640, 480)
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    rays_cam = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u, float)], -1)
    dirs = rays_cam.reshape(-1, 3) @ pose[:3, :3].T
    rays = np.hstack([np.repeat(pose[None, :3, 3], len(dirs), 0), dirs]).astype(np.float32)
    hit = raycasting_scene(meshes).cast_rays(open3d().core.Tensor(rays))["t_hit"].numpy()
    z = np.where(np.isfinite(hit), hit, 0.0).reshape(h, w)  # t along a ray of unit z: the depth itself
    return np.round(z * 1000.0).astype(np.uint16), pose


def ring_of_views(meshes, target, radius: float, height: float, count: int = 12):
    """``depth_view`` from ``count`` cameras on a circle of ``radius`` at ``height`` around ``target``."""
    views = []
    for a in np.linspace(0.0, 2 * np.pi, count, endpoint=False):
        eye = np.asarray(target, float) + [radius * np.cos(a), 0.0, radius * np.sin(a)]
        eye[1] = height
        views.append(depth_view(meshes, eye, target))
    return views


def free_space(views, k: np.ndarray = K):
    """A ``FreeSpace`` of the views (depth, pose) from ``depth_view`` with intrinsics ``k``."""
    from usdanim.proxies.free_space import FreeSpace

    depths = np.stack([d for d, _ in views])
    world_to_cam = np.stack([np.linalg.inv(pose) for _, pose in views])
    return FreeSpace(depths, world_to_cam, k)


def visible(points: np.ndarray, views, tolerance: float = 0.01) -> np.ndarray:
    """(n,) bool: the points (n, 3) that some view sees (its depth there within ``tolerance`` of the point's)."""
    seen = np.zeros(len(points), dtype=bool)
    for depth, pose in views:
        p = points @ np.linalg.inv(pose)[:3, :3].T + np.linalg.inv(pose)[:3, 3]
        z = np.maximum(p[:, 2], 1e-6)
        u = np.round(K[0, 0] * p[:, 0] / z + K[0, 2]).astype(int)
        v = np.round(K[1, 1] * p[:, 1] / z + K[1, 2]).astype(int)
        ok = (p[:, 2] > 0.1) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
        d = np.zeros(len(points))
        d[ok] = depth[v[ok], u[ok]] / 1000.0
        seen |= ok & (np.abs(d - p[:, 2]) < tolerance)
    return seen
