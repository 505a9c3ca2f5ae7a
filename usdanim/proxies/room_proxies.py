"""Planar room proxies: the floor as a slab under its outline polygon, walls as thin boxes behind their planes,
the ceiling as a slab above its outline. Stage frame: Y-up, metres, floor at y = 0."""

from __future__ import annotations

from dataclasses import dataclass

import manifold3d as m3
import numpy as np
from scipy import ndimage

from ..geometry import TriMesh
from ..reconstruction.planes import Plane
from .facet_fit import manifold_to_mesh

THICKNESS = 0.05


@dataclass
class RoomPart:
    """name: ``Floor``, ``Ceiling``, ``Wall_00``... mesh: watertight, stage frame."""

    name: str
    mesh: TriMesh


def outline(points_xz: np.ndarray, bounds_xz: np.ndarray | None = None, cell: float = 0.05,
            simplify: float = 0.03) -> m3.CrossSection:  # fmt: skip
    """The outline of points on a plane (n, 2: x, z) as a polygon: occupancy at ``cell``, holes (furniture
    standing on it) filled, the largest region kept, simplified by ``simplify`` metres. ``bounds_xz`` (m, 2): points
    of what bounds it (the walls, seen from above), which close the notches open towards them into holes, filled
    in turn; the outline keeps to the points' own extent (and the ``cell``s round it)."""
    ij = np.floor(points_xz / cell).astype(np.int64)
    lo = ij.min(axis=0) - 3
    shape = tuple(ij.max(axis=0) - lo + 4)
    grid = np.zeros(shape, dtype=bool)
    grid[tuple((ij - lo).T)] = True
    bound = np.zeros(shape, dtype=bool)
    if bounds_xz is not None and len(bounds_xz):
        kl = np.floor(bounds_xz / cell).astype(np.int64) - lo
        inside = np.all((kl >= 0) & (kl < shape), axis=1)
        bound[tuple(kl[inside].T)] = True
    grid = ndimage.binary_closing(grid | bound, iterations=2)
    grid = ndimage.binary_fill_holes(grid)
    labels, n = ndimage.label(grid)
    if n > 1:
        grid = labels == 1 + int(np.argmax(np.bincount(labels.ravel())[1:]))
    squares = []
    for i in np.nonzero(grid.any(axis=1))[0]:
        edges = np.diff(np.concatenate([[0], grid[i].astype(np.int8), [0]]))
        for a, b in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0], strict=True):
            x0, z0 = (lo + [i, a]) * cell
            squares.append(m3.CrossSection.square((cell + 1e-5, (b - a) * cell)).translate((x0, z0)))
    section = m3.CrossSection.batch_boolean(squares, m3.OpType.Add)
    return section.simplify(simplify)


def slab(section: m3.CrossSection, y_top: float, thickness: float = THICKNESS) -> TriMesh:
    """Extrude an (x, z) outline into a slab between y_top − thickness and y_top."""
    solid = m3.Manifold.extrude(section, thickness)  # along +z of the section's (x, y) plane
    # section (x, y) → stage (x, z); extrusion axis → −y ... map (x, y, e) to (x, y_top - thickness + e, y)
    m = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, y_top - thickness], [0, 1.0, 0, 0]])
    solid = solid.transform(m.tolist())
    return manifold_to_mesh(solid)  # manifold keeps the faces outward under a mirroring map


def wall_box(plane: Plane, points: np.ndarray, thickness: float = THICKNESS * 2) -> TriMesh:
    """A thin box behind a wall plane (its normal points into the room) covering the wall's points."""
    n = plane.normal / np.linalg.norm(plane.normal)
    up = np.array([0.0, 1.0, 0.0])
    u = np.cross(up, n)
    u /= np.linalg.norm(u)
    up = np.cross(n, u)
    s = points @ u
    y = points @ up
    length, height = s.max() - s.min(), max(y.max(), 0.0) - min(y.min(), 0.0)
    corner = u * s.min() + up * min(y.min(), 0.0) + n * (plane.offset - thickness)
    box = m3.Manifold.cube((float(length), float(height), float(thickness)))
    m = np.column_stack([u, up, n, corner])  # cube axes → (u, up, n): a rotation (right-handed)
    return manifold_to_mesh(box.transform(m.tolist()))


def room_parts(
    planes: list[Plane], face_plane: np.ndarray, mesh: TriMesh, min_wall_area: float = 0.5
) -> list[RoomPart]:
    """Floor, walls and ceiling proxies from the classified planes of the stage-frame mesh."""
    centroids = mesh.face_centroids()
    parts: list[RoomPart] = []

    def faces_of(label: str) -> np.ndarray:
        """(m,) bool: the faces of the planes labelled ``label``."""
        return np.isin(face_plane, [i for i, p in enumerate(planes) if p.label == label])

    floor = faces_of("floor")
    if floor.any():
        # the walls' feet close the floor's outline: floor no frame saw between a wall and what stands against it
        # (a sofa, a cabinet) is a notch open to the wall, not a hole, and would be left out
        walls = centroids[faces_of("wall")][:, [0, 2]]
        parts.append(RoomPart("Floor", slab(outline(centroids[floor][:, [0, 2]], walls), 0.0)))
    k = 0
    for i, p in enumerate(planes):
        if p.label == "wall" and p.area >= min_wall_area:
            parts.append(RoomPart(f"Wall_{k:02d}", wall_box(p, centroids[face_plane == i])))
            k += 1
    ceiling = faces_of("ceiling")
    if ceiling.any():
        height = float(np.median(centroids[ceiling][:, 1]))
        parts.append(RoomPart("Ceiling", slab(outline(centroids[ceiling][:, [0, 2]]), height + THICKNESS)))
    return parts
