"""Triangle-mesh primitives for the procedural room, in the room frame (Y-up, metres, floor at y = 0)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Part:
    """A watertight piece of geometry with one material.

    vertices: (n, 3) float64, metres, room frame. faces: (m, 3) int64, counter-clockwise seen from outside.
    material: index into the room's material table.
    """

    vertices: np.ndarray
    faces: np.ndarray
    material: int


@dataclass
class SceneObject:
    """One furniture item or small object: its label, the parts it is made of, and its walkable top (if any)."""

    label: str
    parts: list[Part] = field(default_factory=list)
    walkable: bool = False


_BOX_FACES = np.array(
    [
        [0, 1, 2], [0, 2, 3],  # bottom (y-)
        [4, 6, 5], [4, 7, 6],  # top (y+)
        [0, 5, 1], [0, 4, 5],  # z-
        [2, 7, 3], [2, 6, 7],  # z+
        [1, 6, 2], [1, 5, 6],  # x+
        [3, 4, 0], [3, 7, 4],  # x-
    ],
    dtype=np.int64,
)  # fmt: skip


def yaw_matrix(yaw: float) -> np.ndarray:
    """(3, 3) rotation about +Y by ``yaw`` radians."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def box(center: np.ndarray, size: np.ndarray, yaw: float, material: int) -> Part:
    """Axis-aligned box of ``size`` (x, y, z extents) rotated by ``yaw`` about its centre, 12 triangles."""
    hx, hy, hz = np.asarray(size, dtype=np.float64) / 2.0
    corners = np.array(
        [[-hx, -hy, -hz], [hx, -hy, -hz], [hx, -hy, hz], [-hx, -hy, hz],
         [-hx, hy, -hz], [hx, hy, -hz], [hx, hy, hz], [-hx, hy, hz]]
    )  # fmt: skip
    vertices = corners @ yaw_matrix(yaw).T + np.asarray(center, dtype=np.float64)
    return Part(vertices, _BOX_FACES.copy(), material)


def cylinder(
    center: np.ndarray, radius: float, height: float, material: int, segments: int = 16, top_radius: float | None = None
) -> Part:
    """Closed (possibly tapered) cylinder standing on y = center.y, axis +Y."""
    top_radius = radius if top_radius is None else top_radius
    a = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    ring = np.stack([np.cos(a), np.zeros_like(a), -np.sin(a)], axis=1)
    c = np.asarray(center, dtype=np.float64)
    bottom = c + ring * radius
    top = c + ring * top_radius + np.array([0.0, height, 0.0])
    vertices = np.vstack([bottom, top, c, c + [0.0, height, 0.0]])
    n = segments
    faces = []
    for i in range(n):
        j = (i + 1) % n
        faces += [[i, j, n + j], [i, n + j, n + i]]
        faces += [[2 * n, j, i], [2 * n + 1, n + i, n + j]]
    return Part(vertices, np.array(faces, dtype=np.int64), material)


def footprint(center: np.ndarray, size_xz: tuple[float, float], yaw: float) -> np.ndarray:
    """(4, 2) corners in the floor plane (x, z) of a rectangle of ``size_xz`` centred at ``center`` (x, z)."""
    hx, hz = size_xz[0] / 2.0, size_xz[1] / 2.0
    local = np.array([[-hx, -hz], [hx, -hz], [hx, hz], [-hx, hz]])
    c, s = np.cos(yaw), np.sin(yaw)
    # yaw_matrix maps (x, z) -> (c x + s z, -s x + c z)
    rot = np.array([[c, s], [-s, c]])
    return local @ rot.T + np.asarray(center, dtype=np.float64)


def rectangles_overlap(a: np.ndarray, b: np.ndarray, margin: float = 0.0) -> bool:
    """Separating-axis test of two convex quads (4, 2); ``margin`` grows both by that distance."""
    for quad in (a, b):
        for i in range(4):
            edge = quad[(i + 1) % 4] - quad[i]
            axis = np.array([-edge[1], edge[0]])
            axis /= np.linalg.norm(axis)
            pa, pb = a @ axis, b @ axis
            if pa.max() + margin < pb.min() or pb.max() + margin < pa.min():
                return False
    return True
