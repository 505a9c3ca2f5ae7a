"""Octree-based plane segmentation of a mesh, as in the report this project follows.

1. Split octree cells recursively while the faces inside are not planar (area-weighted PCA: RMS distance to the
   fitted plane and agreement of face normals); planar cells become leaves with a plane.
2. Merge neighbouring planar leaves (leaves joined by a mesh edge) whose planes agree in orientation and offset,
   growing regions from the largest leaf and refitting the region plane as it grows.
3. Grow regions into the faces of non-planar cells that fit their plane, then drop tiny regions.

Every face gets a plane id or -1. Coordinates are whatever frame the mesh is in (metres).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numba
import numpy as np

from ..geometry import TriMesh, distinct_rows, smoothed_face_normals
from .adjacency import face_adjacency


@dataclass(frozen=True)
class PlaneOptions:
    """Thresholds (metres, degrees). ``None`` distances follow the mesh's voxel size."""

    voxel_size: float = 0.02
    fit_distance: float | None = None  # RMS distance for a planar cell; default max(0.6 voxel, 1.5 cm)
    fit_angle: float = 20.0  # face normals within this of the cell's plane
    fit_agreement: float = 0.9  # area share of faces that must agree
    min_cell: float = 0.08  # smallest cell edge
    min_cell_faces: int = 6
    merge_angle: float = 10.0
    merge_distance: float | None = None  # default max(1.5 voxel, 3 cm)
    grow_iterations: int = 8
    normal_smoothing: int = 2  # face → vertex → face averaging rounds before comparing normals
    min_area: float = 0.02  # m²; smaller regions are dropped

    def distances(self) -> tuple[float, float]:
        # Depth noise of consumer sensors is ~1 cm at 3 m: distances never go below that.
        fit = self.fit_distance if self.fit_distance is not None else max(0.6 * self.voxel_size, 0.015)
        merge = self.merge_distance if self.merge_distance is not None else max(1.5 * self.voxel_size, 0.03)
        return fit, merge


@dataclass
class Plane:
    """One plane segment: unit ``normal`` (facing the side the surface was seen from), ``offset`` d with
    normal · p = d, ``centroid`` (3,), ``area`` m², and its class (set by ``classify``)."""

    normal: np.ndarray
    offset: float
    centroid: np.ndarray
    area: float
    label: str = "other"


@dataclass
class PlaneSegmentation:
    """face_plane: (m,) int32 plane index per face, -1 for none. planes: list of ``Plane``."""

    face_plane: np.ndarray
    planes: list[Plane] = field(default_factory=list)


class _Accumulator:
    """Area-weighted moments of face centroids and normals, to refit a plane as faces are added."""

    def __init__(self) -> None:
        self.w = 0.0
        self.s = np.zeros(3)
        self.ss = np.zeros((3, 3))
        self.ns = np.zeros(3)

    def add(self, c: np.ndarray, n: np.ndarray, a: np.ndarray) -> None:
        self.w += float(a.sum())
        self.s += a @ c
        self.ss += (c * a[:, None]).T @ c
        self.ns += a @ n

    def plane(self) -> tuple[np.ndarray, float, np.ndarray]:
        mu = self.s / self.w
        cov = self.ss / self.w - np.outer(mu, mu)
        _, vecs = np.linalg.eigh(cov)
        normal = vecs[:, 0]
        if normal @ self.ns < 0:
            normal = -normal
        return normal, float(normal @ mu), mu


def _octree_leaves(c: np.ndarray, n: np.ndarray, a: np.ndarray, options: PlaneOptions
                   ) -> tuple[np.ndarray, list[tuple[np.ndarray, float]]]:  # fmt: skip
    """Planar leaves of face centroids ``c`` (m, 3), unit normals ``n`` (m, 3) and areas ``a`` (m,): (m,) leaf id
    per face (-1 outside planar leaves) and each leaf's (normal, offset), leaves in depth-first order."""
    fit_distance, _ = options.distances()
    lo = c.min(axis=0)
    size = float((c.max(axis=0) - lo).max()) + 1e-6
    depth = int(np.ceil(np.log2(max(size / options.min_cell, 1.0)))) + 2  # deeper than any split goes
    face_leaf, planes = _octree(np.ascontiguousarray(c, np.float64), np.ascontiguousarray(n, np.float64),
                                np.ascontiguousarray(a, np.float64), lo.astype(np.float64), size, fit_distance,
                                np.cos(np.deg2rad(options.fit_angle)), options.fit_agreement, options.min_cell,
                                options.min_cell_faces, 8 * depth + 1)  # fmt: skip
    return face_leaf, [(p[:3].copy(), float(p[3])) for p in planes]


@numba.njit(cache=True, nogil=True)
def _octree(c: np.ndarray, n: np.ndarray, a: np.ndarray, lo: np.ndarray, size: float, fit_distance: float,
            cos_fit: float, fit_agreement: float, min_cell: float, min_cell_faces: int, capacity: int
            ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """``_octree_leaves``' split, depth first from the cube at ``lo`` of edge ``size``: a cell of at least
    ``min_cell_faces`` faces is a leaf when the area-weighted plane of its centroids lies within ``fit_distance``
    (RMS) and its faces agreeing with it in normal (within ``cos_fit``) hold ``fit_agreement`` of its area; else
    it splits into octants no smaller than ``min_cell``, the highest-numbered octant (x, y, z bits) first.
    (face_leaf (m,), (leaves, 4) normal and offset); the stack holds ``capacity`` cells."""
    face_leaf = np.full(len(c), -1, dtype=np.int64)
    planes = np.empty((len(c) // max(min_cell_faces, 1) + 1, 4))
    leaves = 0
    faces = np.arange(len(c))  # each cell on the stack is a run of it
    scratch = np.empty(len(c), dtype=np.int64)
    octant = np.empty(len(c), dtype=np.int64)
    runs = np.empty((capacity, 2), dtype=np.int64)
    cubes = np.empty((capacity, 4))  # origin, edge
    runs[0] = 0, len(c)
    cubes[0, :3], cubes[0, 3] = lo, size
    top = 1
    while top:
        top -= 1
        start, end = runs[top]
        if end - start < min_cell_faces:
            continue
        normal, offset, rms, share = _cell_plane(c, n, a, faces[start:end], cos_fit)
        if rms < fit_distance and share >= fit_agreement:
            for f in faces[start:end]:
                if n[f, 0] * normal[0] + n[f, 1] * normal[1] + n[f, 2] * normal[2] > cos_fit:  # the others stay free
                    face_leaf[f] = leaves
            planes[leaves, :3], planes[leaves, 3] = normal, offset
            leaves += 1
            continue
        half = cubes[top, 3] / 2.0
        if half < min_cell:
            continue
        middle = cubes[top, :3] + half
        counts = np.zeros(9, dtype=np.int64)
        for i in range(start, end):
            f = faces[i]
            octant[i] = (c[f, 0] >= middle[0]) + 2 * (c[f, 1] >= middle[1]) + 4 * (c[f, 2] >= middle[2])
            counts[octant[i] + 1] += 1
        counts = np.cumsum(counts)
        filled = counts[:8].copy()
        for i in range(start, end):  # a stable partition by octant
            scratch[start + filled[octant[i]]] = faces[i]
            filled[octant[i]] += 1
        faces[start:end] = scratch[start:end]
        origin = cubes[top, :3].copy()
        for k in range(8):  # pushed in order, so popped from the last
            if counts[k + 1] > counts[k]:
                runs[top] = start + counts[k], start + counts[k + 1]
                cubes[top, 0] = origin[0] + (k & 1) * half
                cubes[top, 1] = origin[1] + ((k >> 1) & 1) * half
                cubes[top, 2] = origin[2] + ((k >> 2) & 1) * half
                cubes[top, 3] = half
                top += 1
    return face_leaf, planes[:leaves].copy()


@numba.njit(cache=True, nogil=True)
def _cell_plane(c: np.ndarray, n: np.ndarray, a: np.ndarray, faces: np.ndarray, cos_fit: float) -> tuple:
    """The area-weighted plane of the centroids of ``faces``: unit normal (3,) (facing their mean normal's way),
    offset, RMS distance of the centroids, area share of the faces whose normals lie within ``cos_fit`` of it.
    Scalar loops: small arrays made per face would cost more than the sums."""
    total = 0.0
    for f in faces:
        total += a[f]
    scale = 1.0 / max(total, 1e-20)
    mu, mean_normal = np.zeros(3), np.zeros(3)
    for f in faces:
        for j in range(3):
            mu[j] += a[f] * scale * c[f, j]
            mean_normal[j] += a[f] * scale * n[f, j]
    cov = np.zeros((3, 3))
    for f in faces:
        for j in range(3):
            for k in range(j, 3):
                cov[j, k] += a[f] * scale * (c[f, j] - mu[j]) * (c[f, k] - mu[k])
    for j in range(3):
        for k in range(j):
            cov[j, k] = cov[k, j]
    normal = np.linalg.eigh(cov)[1][:, 0].copy()
    if normal @ mean_normal < 0:
        normal = -normal
    square = agreeing = 0.0
    for f in faces:
        distance = (c[f, 0] - mu[0]) * normal[0] + (c[f, 1] - mu[1]) * normal[1] + (c[f, 2] - mu[2]) * normal[2]
        square += a[f] * scale * distance * distance
        if n[f, 0] * normal[0] + n[f, 1] * normal[1] + n[f, 2] * normal[2] > cos_fit:
            agreeing += a[f]
    return normal, normal @ mu, np.sqrt(square), agreeing * scale


def segment_planes(mesh: TriMesh, options: PlaneOptions = PlaneOptions(),
                   adjacent: Callable[[], np.ndarray] | None = None) -> PlaneSegmentation:  # fmt: skip
    """Octree split, neighbour merge and growth; returns a plane id per face and the planes (largest first).
    ``adjacent``: where the caller computes the mesh's ``face_adjacency`` meanwhile (the build, on its other core),
    what gives it when it is needed (a future's ``result``)."""
    c = mesh.face_centroids()
    normals_areas = mesh.face_normals_areas()
    a = normals_areas[1]
    n = smoothed_face_normals(mesh, options.normal_smoothing, normals_areas)
    m = len(c)
    if m == 0:
        return PlaneSegmentation(np.zeros(0, dtype=np.int32))
    _, merge_distance = options.distances()
    cos_merge = np.cos(np.deg2rad(options.merge_angle))
    cos_fit = np.cos(np.deg2rad(options.fit_angle))
    face_leaf, leaves = _octree_leaves(c, n, a, options)
    adjacency = face_adjacency(mesh.faces) if adjacent is None else adjacent()

    # Leaf graph: leaves joined by a mesh edge.
    la, lb = face_leaf[adjacency[:, 0]], face_leaf[adjacency[:, 1]]
    keep = (la >= 0) & (lb >= 0) & (la != lb)
    leaf_pairs = distinct_rows(np.sort(np.stack([la[keep], lb[keep]], 1), axis=1))
    neighbours: list[list[int]] = [[] for _ in leaves]
    for p, q in leaf_pairs:
        neighbours[p].append(int(q))
        neighbours[q].append(int(p))
    faces_of_leaf = _group(face_leaf, len(leaves))
    leaf_area = np.array([a[f].sum() for f in faces_of_leaf]) if leaves else np.zeros(0)

    # Region growing over the leaf graph, largest leaf first.
    region_of_leaf = np.full(len(leaves), -1, dtype=np.int64)
    accumulators: list[_Accumulator] = []
    for seed in np.argsort(-leaf_area, kind="stable"):
        if region_of_leaf[seed] >= 0:
            continue
        r = len(accumulators)
        acc = _Accumulator()
        acc.add(c[faces_of_leaf[seed]], n[faces_of_leaf[seed]], a[faces_of_leaf[seed]])
        region_of_leaf[seed] = r
        normal, offset, _ = acc.plane()
        queue = deque(neighbours[seed])
        while queue:
            q = queue.popleft()
            if region_of_leaf[q] >= 0:
                continue
            qn, _ = leaves[q]
            fq = faces_of_leaf[q]
            mu_q = (a[fq] @ c[fq]) / a[fq].sum()
            if qn @ normal < cos_merge or abs(normal @ mu_q - offset) > merge_distance:
                continue
            region_of_leaf[q] = r
            acc.add(c[fq], n[fq], a[fq])
            normal, offset, _ = acc.plane()
            queue.extend(neighbours[q])
        accumulators.append(acc)

    face_region = np.full(m, -1, dtype=np.int64)
    if leaves:
        face_region = np.where(face_leaf >= 0, region_of_leaf[np.maximum(face_leaf, 0)], -1)
    planes = [acc.plane() for acc in accumulators]
    if planes:
        normals = np.array([p[0] for p in planes])
        offsets = np.array([p[1] for p in planes])
        # Grow into free faces across mesh edges when they fit the region's plane. A face once in a region stays
        # there, so each round looks only at the pairs that still have a free face (in their order).
        pairs = adjacency
        for _ in range(options.grow_iterations):
            ra, rb = face_region[pairs[:, 0]], face_region[pairs[:, 1]]
            free = (ra < 0) | (rb < 0)
            pairs, ra, rb = pairs[free], ra[free], rb[free]
            src = np.concatenate([pairs[:, 0][(ra >= 0) & (rb < 0)], pairs[:, 1][(rb >= 0) & (ra < 0)]])
            dst = np.concatenate([pairs[:, 1][(ra >= 0) & (rb < 0)], pairs[:, 0][(rb >= 0) & (ra < 0)]])
            if len(dst) == 0:
                break
            r = face_region[src]
            ok = (np.einsum("ij,ij->i", n[dst], normals[r]) > cos_fit) & (
                np.abs(np.einsum("ij,ij->i", c[dst], normals[r]) - offsets[r]) < merge_distance
            )
            if not ok.any():
                break
            order = np.lexsort((r[ok], dst[ok]))  # deterministic: lowest region wins a face
            d_ok, r_ok = dst[ok][order], r[ok][order]
            first = np.ones(len(d_ok), dtype=bool)
            first[1:] = d_ok[1:] != d_ok[:-1]
            face_region[d_ok[first]] = r_ok[first]

    # Final planes refit from their faces; tiny ones dropped; sorted by area (largest first).
    result: list[Plane] = []
    final = np.full(m, -1, dtype=np.int32)
    region_faces = _group(face_region, len(accumulators))
    areas = np.array([a[f].sum() for f in region_faces]) if region_faces else np.zeros(0)
    for r in np.argsort(-areas, kind="stable"):
        if areas[r] < options.min_area:
            continue
        f = region_faces[r]
        acc = _Accumulator()
        acc.add(c[f], n[f], a[f])
        normal, offset, mu = acc.plane()
        final[f] = len(result)
        result.append(Plane(normal, offset, mu, float(areas[r])))
    return PlaneSegmentation(final, result)


def _group(labels: np.ndarray, count: int) -> list[np.ndarray]:
    """Indices of each label 0..count-1 (labels < 0 ignored)."""
    order = np.argsort(labels, kind="stable")
    sorted_labels = labels[order]
    bounds = np.searchsorted(sorted_labels, np.arange(count + 1))
    return [order[bounds[i] : bounds[i + 1]] for i in range(count)]
