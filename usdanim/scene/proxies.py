"""Collision proxies: every object's scan surface → voxels → one watertight manifold → a face budget.

1. Voxelize the object's surface points (stage frame) at ``voxel`` (default 5 cm); fill the inside: every voxel of
   the object's box that no depth frame saw through is solid (space carving: internal cavities and unseen backs
   alike), except what lies behind the floor or a wall.
2. One box per run of voxels along x, exactly on the voxel grid (no half-voxel shift from the scan).
3. Union of all boxes with manifold3d (boxes overlap by 10 µm so that no two only touch), vertices snapped back to
   the voxel grid, rebuilt as a manifold (which drops the 10 µm slivers), simplified: first losslessly (coplanar
   faces merge), then with growing tolerance until within the face budget.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import manifold3d as m3
import numpy as np
from scipy import ndimage

from .mesh import TriMesh

EPS = 1e-5


@dataclass(frozen=True)
class ProxyOptions:
    voxel_size: float = 0.05
    face_budget: int = 500
    voxel_size_limit: float = 0.05  # coarsest retry is 4 × this


@dataclass
class Proxy:
    """A watertight proxy. mesh: stage frame. tolerance: simplification tolerance used (m). seconds: time."""

    mesh: TriMesh
    voxels: int
    tolerance: float
    seconds: float
    genus: int


class ProxyError(ValueError):
    """An object has too little geometry for a proxy (the build logs it and goes on)."""


def sample_faces(vertices: np.ndarray, faces: np.ndarray, spacing: float) -> np.ndarray:
    """Points on triangles: the vertices plus barycentric samples so that no face is sparser than ``spacing``."""
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    n = np.clip(np.ceil(area / (spacing * spacing) * 2), 1, 20000).astype(int)
    rng = np.random.default_rng(0)
    reps = np.repeat(np.arange(len(faces)), n)
    w = rng.dirichlet(np.ones(3), size=len(reps))
    samples = np.einsum("nk,nkd->nd", w, tri[reps])
    return np.vstack([vertices[np.unique(faces)], samples])


@dataclass
class FreeSpace:
    """What the depth camera saw through: a subset of the scan's frames, to tell empty space from unseen space.

    depths: (n, h, w) uint16 in 1/depth_scale metres (0 none). world_to_cam: (n, 4, 4) from the stage frame.
    K: (3, 3) of the depth camera.
    """

    depths: np.ndarray
    world_to_cam: np.ndarray
    K: np.ndarray
    depth_scale: float = 1000.0

    def seen_free(self, points: np.ndarray, margin: float) -> np.ndarray:
        """(n,) bool: some frame saw past the point (its depth there is farther than the point + margin)."""
        free = np.zeros(len(points), dtype=bool)
        h, w = self.depths.shape[1:]
        for depth, m in zip(self.depths, self.world_to_cam, strict=True):
            p = points @ m[:3, :3].T + m[:3, 3]
            z = p[:, 2]
            ok = z > 0.1
            u = np.round(self.K[0, 0] * p[:, 0] / np.where(ok, z, 1) + self.K[0, 2]).astype(np.int64)
            v = np.round(self.K[1, 1] * p[:, 1] / np.where(ok, z, 1) + self.K[1, 2]).astype(np.int64)
            ok &= (u >= 0) & (u < w) & (v >= 0) & (v < h)
            d = np.zeros(len(points), dtype=np.float32)
            d[ok] = depth[v[ok], u[ok]] / self.depth_scale
            free |= ok & (d > 0) & (z < d - margin)
        return free


def _main_cluster(ijk: np.ndarray, min_share: float = 0.1) -> np.ndarray:
    """Voxel indices of the 26-connected clusters holding at least ``min_share`` of the points (stray faces
    that the object subset picked up far from the object are dropped)."""
    lo = ijk.min(axis=0)
    shape = tuple(ijk.max(axis=0) - lo + 1)
    if np.prod(shape) > 50_000_000:
        return ijk
    occ = np.zeros(shape, dtype=bool)
    occ[tuple((ijk - lo).T)] = True
    labels, n = ndimage.label(occ, structure=np.ones((3, 3, 3)))
    if n <= 1:
        return ijk
    point_label = labels[tuple((ijk - lo).T)]
    share = np.bincount(point_label, minlength=n + 1) / len(ijk)
    return ijk[share[point_label] >= min_share]


def solid_voxels(points: np.ndarray, voxel: float, blockers: list[tuple[np.ndarray, float]],
                 free_space: FreeSpace | None = None) -> tuple:  # fmt: skip
    """Occupancy of the voxels holding ``points`` (n, 3) plus the space inside the object: every voxel of their
    bounding box that no camera saw through (space carving), except what lies behind the floor or a wall.

    blockers: planes (unit normal pointing into the room, offset: n · p = d). Without ``free_space`` only
    cavities enclosed by the occupied voxels are filled. Returns (solid (X, Y, Z) bool, origin (3,) of voxel
    (0, 0, 0)'s corner).
    """
    ijk = np.floor(points / voxel).astype(np.int64)
    ijk = _main_cluster(ijk)
    lo = ijk.min(axis=0) - 1
    idx = ijk - lo
    shape = tuple(idx.max(axis=0) + 2)
    occ = np.zeros(shape, dtype=bool)
    occ[tuple(idx.T)] = True
    origin = lo * voxel
    centres = np.stack(np.meshgrid(*[origin[a] + (np.arange(shape[a]) + 0.5) * voxel for a in range(3)],
                                   indexing="ij"), -1)  # fmt: skip
    blocked = np.zeros(shape, dtype=bool)
    for normal, offset in blockers:
        blocked |= centres @ normal < offset + 0.25 * voxel
    inbox = np.zeros(shape, dtype=bool)
    inbox[1:-1, 1:-1, 1:-1] = True
    if free_space is not None:
        flat = centres.reshape(-1, 3)
        candidates = (inbox & ~occ & ~blocked).ravel()
        free = np.zeros(flat.shape[0], dtype=bool)
        free[candidates] = free_space.seen_free(flat[candidates], max(0.5 * voxel, 0.03))
        unseen = inbox & ~occ & ~blocked & ~free.reshape(shape)
        return (occ | unseen) & ~blocked, origin
    labels, _ = ndimage.label(~occ)
    outside_label = labels[0, 0, 0]
    return (occ | ((labels != outside_label) & inbox)) & ~blocked, origin


def _boxes(solid: np.ndarray, origin: np.ndarray, voxel: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """(lo, hi) corners of the solid voxels merged into runs along x. Voxel (i, j, k) spans exactly
    [origin + (i, j, k) · voxel, origin + (i + 1, j + 1, k + 1) · voxel]: the cubes sit on the voxels that hold the
    scan points, with no half-voxel shift."""
    boxes = []
    edges = np.diff(np.pad(solid.astype(np.int8), ((1, 1), (0, 0), (0, 0))), axis=0)
    for j, k in zip(*np.nonzero(solid.any(axis=0)), strict=True):
        starts = np.nonzero(edges[:, j, k] == 1)[0]
        stops = np.nonzero(edges[:, j, k] == -1)[0]
        for start, stop in zip(starts, stops, strict=True):
            lo = origin + np.array([start, j, k]) * voxel
            hi = origin + np.array([stop, j + 1, k + 1]) * voxel
            boxes.append((lo, hi))
    return boxes


def manifold_to_mesh(manifold: m3.Manifold) -> TriMesh:
    """A manifold3d solid as a plain triangle mesh (float64 vertices)."""
    mesh = manifold.to_mesh()
    return TriMesh(
        np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3], np.asarray(mesh.tri_verts, dtype=np.int64)
    )


def union_of_boxes(boxes: list[tuple[np.ndarray, np.ndarray]], quantum: float) -> m3.Manifold:
    """One manifold from the boxes (each grown by 10 µm), snapped back to the ``quantum`` grid and rebuilt.
    Box corners must lie on that grid."""
    cubes = [m3.Manifold.cube((hi - lo + 2 * EPS).tolist()).translate((lo - EPS).tolist()) for lo, hi in boxes]
    union = m3.Manifold.batch_boolean(cubes, m3.OpType.Add)
    mesh = union.to_mesh()
    vertices = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    snapped = np.round(vertices / quantum) * quantum
    faces = np.array(mesh.tri_verts, dtype=np.uint32, order="C", copy=True)
    snapped_mesh = m3.Mesh(np.array(snapped, dtype=np.float32, order="C"), faces)
    snapped_mesh.merge()  # coincident vertices after snapping become one
    rebuilt = m3.Manifold(snapped_mesh)
    if rebuilt.status() != m3.Error.NoError or rebuilt.is_empty():
        return union  # snapping made it non-manifold (rare): keep the exact union
    return rebuilt


def make_proxy(
    points: np.ndarray,
    options: ProxyOptions = ProxyOptions(),
    blockers: list[tuple[np.ndarray, float]] | None = None,
    free_space: FreeSpace | None = None,
) -> Proxy:
    """The collision proxy of an object's surface points (n, 3), stage frame."""
    start = time.perf_counter()
    if len(points) == 0:
        raise ProxyError("no points")
    v = options.voxel_size
    solid, origin = solid_voxels(points, v, blockers or [], free_space)
    if not solid.any():
        raise ProxyError("nothing solid left (all of it behind the floor or a wall)")
    boxes = _boxes(solid, origin, v)
    manifold = union_of_boxes(boxes, v)
    chosen, tolerance = None, 0.0
    for tol in (1e-6, 0.1 * v, 0.25 * v, 0.5 * v, v, 1.5 * v, 2 * v, 3 * v):
        candidate = manifold.simplify(tol)
        if candidate.num_tri() <= options.face_budget and closed_surface(manifold_to_mesh(candidate)):
            chosen, tolerance = candidate, tol
            break
    if chosen is None and v < 4 * options.voxel_size_limit:
        # too detailed for the budget even when simplified: the same object on voxels twice as large
        coarser = ProxyOptions(2 * v, options.face_budget, options.voxel_size_limit)
        proxy = make_proxy(points, coarser, blockers, free_space)
        proxy.seconds = time.perf_counter() - start
        return proxy
    if chosen is None:  # last resort: the convex hull (always closed, within budget for any voxel object)
        chosen, tolerance = m3.Manifold.batch_hull([manifold]), float("inf")
    return Proxy(manifold_to_mesh(chosen), int(solid.sum()), tolerance, time.perf_counter() - start, chosen.genus())


def closed_surface(mesh: TriMesh) -> bool:
    """Every edge has exactly two faces, used once in each direction: a closed, consistently oriented surface.
    (Parts that touch at a vertex or an edge keep their own vertices, as manifold3d writes them.)"""
    if len(mesh.faces) == 0:
        return False
    f = mesh.faces
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    if np.any(directed[:, 0] == directed[:, 1]):
        return False
    uniq, counts = np.unique(directed, axis=0, return_counts=True)
    if np.any(counts != 1):
        return False  # an edge used twice in one direction: non-manifold or inconsistent
    reverse = {tuple(e) for e in uniq[:, ::-1].tolist()}
    return all(tuple(e) in reverse for e in uniq.tolist())
