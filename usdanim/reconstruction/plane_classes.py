"""Class every plane segment of a gravity-aligned mesh: floor, wall, ceiling, horizontal (walkable), other.

Stage frame: Y-up, metres, floor at y = 0.
"""

from __future__ import annotations

import numpy as np

from ..geometry import distinct
from .planes import Plane

HORIZONTAL_COS = np.cos(np.deg2rad(10.0))
VERTICAL_SIN = np.sin(np.deg2rad(10.0))
PLANE_CLASSES = ("floor", "wall", "ceiling", "horizontal", "other")
PARALLEL_COS = np.cos(np.deg2rad(5.0))
# m: a vertical plane this far in front of a larger wall facing its way is furniture against it (nearer: another
# segment of the same wall, split by what stands before it)
IN_FRONT = (0.02, 0.25)


def transform_plane(plane: Plane, m: np.ndarray) -> Plane:
    """The plane under the rigid 4×4 ``m``."""
    normal = m[:3, :3] @ plane.normal
    centroid = m[:3, :3] @ plane.centroid + m[:3, 3]
    return Plane(normal, float(normal @ centroid), centroid, plane.area, plane.label)


def classify_planes(
    planes: list[Plane],
    face_plane: np.ndarray,
    vertices: np.ndarray,
    faces: np.ndarray,
    camera_heights: np.ndarray,
    floor_tolerance: float = 0.05,
) -> list[Plane]:
    """Set ``label`` on each plane (stage frame) and return them.

    floor: facing up at y ≈ 0. ceiling: facing down above every camera. horizontal: facing up between 5 cm and
    2.2 m (tables, seats, platforms: walkable). wall: vertical, at least 0.5 m² and 1 m tall (or 1 m² large),
    with almost no scanned surface behind it. other: the rest.
    """
    y = vertices[:, 1]
    top = float(np.percentile(camera_heights, 90)) if len(camera_heights) else 1.5
    for index, plane in enumerate(planes):
        ny = plane.normal[1]
        h = plane.centroid[1]
        plane.label = "other"
        if ny > HORIZONTAL_COS:
            if abs(h) < floor_tolerance:
                plane.label = "floor"
            elif floor_tolerance <= h < 2.2:
                plane.label = "horizontal"
        elif ny < -HORIZONTAL_COS and h > top:
            plane.label = "ceiling"
        elif abs(ny) < VERTICAL_SIN and plane.area >= 0.5:
            fv = distinct(faces[face_plane == index])
            extent = y[fv].max() - y[fv].min()
            behind = (vertices @ plane.normal) < plane.offset - 0.15
            # nothing scanned behind it, and tall or large (scans rarely see the top of a wall)
            if behind.mean() < 0.03 and (extent >= 1.0 or plane.area >= 1.0):
                plane.label = "wall"
    for plane in _against_walls(planes):
        plane.label = "other"
    return planes


def _against_walls(planes: list[Plane]) -> list[Plane]:
    """The wall-labelled planes that lie ``IN_FRONT`` in front of a larger wall facing the same way
    (within 5°): the back of a tall bookcase a few centimetres from the wall it stands against is large and has
    nothing scanned behind it, yet it is an object's face, not the room's."""
    walls = [p for p in planes if p.label == "wall"]
    out = []
    for plane in walls:
        for other in walls:
            if other is plane or other.area <= plane.area or other.normal @ plane.normal < PARALLEL_COS:
                continue
            if IN_FRONT[0] < other.normal @ plane.centroid - other.offset < IN_FRONT[1]:
                out.append(plane)
                break
    return out


STRUCTURE = ("floor", "wall", "ceiling")


def structure_planes(planes: list[Plane]) -> np.ndarray:
    """(k + 1,) bool: which of the ``planes`` are the floor, a wall or the ceiling, and False last (for a face's
    plane index -1: none)."""
    return np.array([p.label in STRUCTURE for p in planes] + [False])


def structure_faces(planes: list[Plane], face_plane: np.ndarray, centroids: np.ndarray, proud: float) -> np.ndarray:
    """(m,) bool: the faces that are room structure (of a plane classed floor, wall or ceiling; ``face_plane`` (m,)
    indexes ``planes``, -1 for none), but for a wall's faces whose centroid (``centroids`` (m, 3), the planes' frame)
    stands over ``proud`` (m) in front of its plane: a plane takes in what lies within its merge distance (3 cm), and
    the face of a picture 2-3 cm deep on a wall is the picture's, not the wall's. The floor keeps all of its faces
    (what lies on it that flat is walked on, and its proxy is made of them)."""
    if not planes:
        return np.zeros(len(face_plane), dtype=bool)
    structure = structure_planes(planes)
    wall = np.array([p.label == "wall" for p in planes] + [False])
    normals = np.array([p.normal for p in planes] + [[0.0, 0.0, 0.0]])
    offsets = np.array([p.offset for p in planes] + [0.0])
    in_front = np.einsum("ij,ij->i", centroids, normals[face_plane]) - offsets[face_plane]
    return structure[face_plane] & ~(wall[face_plane] & (in_front > proud))
