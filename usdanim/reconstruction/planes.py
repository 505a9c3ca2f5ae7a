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
from dataclasses import dataclass, field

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


def _fit(c: np.ndarray, n: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, float, float, float]:
    """Plane of area-weighted points: normal, offset, RMS distance, area share of faces agreeing in normal."""
    w = a / max(a.sum(), 1e-20)
    mu = w @ c
    d = c - mu
    cov = (d * w[:, None]).T @ d
    _, vecs = np.linalg.eigh(cov)
    normal = vecs[:, 0]
    if normal @ (w @ n) < 0:
        normal = -normal
    rms = float(np.sqrt(w @ (d @ normal) ** 2))
    return normal, float(normal @ mu), rms, float(w @ (n @ normal))


def _octree_leaves(c, n, a, options: PlaneOptions) -> tuple[np.ndarray, list[tuple[np.ndarray, float]]]:
    """Planar leaves: (m,) leaf id per face (-1 outside planar leaves) and each leaf's (normal, offset)."""
    fit_distance, _ = options.distances()
    cos_fit = np.cos(np.deg2rad(options.fit_angle))
    face_leaf = np.full(len(c), -1, dtype=np.int64)
    leaves: list[tuple[np.ndarray, float]] = []
    lo = c.min(axis=0)
    size = float((c.max(axis=0) - lo).max()) + 1e-6
    stack = [(np.arange(len(c)), lo, size)]
    while stack:
        idx, origin, s = stack.pop()
        if len(idx) < options.min_cell_faces:
            continue
        normal, offset, rms, _ = _fit(c[idx], n[idx], a[idx])
        agree = n[idx] @ normal > cos_fit
        share = float(a[idx][agree].sum() / max(a[idx].sum(), 1e-20))
        if rms < fit_distance and share >= options.fit_agreement:
            face_leaf[idx[agree]] = len(leaves)  # faces that disagree stay free for growing
            leaves.append((normal, offset))
            continue
        half = s / 2.0
        if half < options.min_cell:
            continue
        octant = ((c[idx] >= origin + half) * np.array([1, 2, 4])).sum(axis=1)
        for k in range(8):
            child = idx[octant == k]
            if len(child):
                bits = np.array([k & 1, (k >> 1) & 1, (k >> 2) & 1])
                stack.append((child, origin + bits * half, half))
    return face_leaf, leaves


def segment_planes(mesh: TriMesh, options: PlaneOptions = PlaneOptions()) -> PlaneSegmentation:
    """Octree split, neighbour merge and growth; returns a plane id per face and the planes (largest first)."""
    c = mesh.face_centroids()
    _, a = mesh.face_normals_areas()
    n = smoothed_face_normals(mesh, options.normal_smoothing)
    m = len(c)
    if m == 0:
        return PlaneSegmentation(np.zeros(0, dtype=np.int32))
    _, merge_distance = options.distances()
    cos_merge = np.cos(np.deg2rad(options.merge_angle))
    cos_fit = np.cos(np.deg2rad(options.fit_angle))
    face_leaf, leaves = _octree_leaves(c, n, a, options)
    adjacency = face_adjacency(mesh.faces)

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
        # Grow into free faces across mesh edges when they fit the region's plane.
        for _ in range(options.grow_iterations):
            ra, rb = face_region[adjacency[:, 0]], face_region[adjacency[:, 1]]
            src = np.concatenate([adjacency[:, 0][(ra >= 0) & (rb < 0)], adjacency[:, 1][(rb >= 0) & (ra < 0)]])
            dst = np.concatenate([adjacency[:, 1][(ra >= 0) & (rb < 0)], adjacency[:, 0][(rb >= 0) & (ra < 0)]])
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
