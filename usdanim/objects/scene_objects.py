"""Objects of the scene: fused instances tied to the faces of the scan mesh, named for the stage."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .instances import Instance, key_centres
from .labels import prim_name

NEAREST = 8  # voxel centres looked at per face: every instance's within reach, where two or three overlap
# a face goes to the instance of its nearest voxel centre unless another's voxel within reach was seen by this much
# larger a share of that one's own detections
OUTVOTED = 0.25


@dataclass
class SceneObject:
    """name: ``<label>_<nn>``. faces: (k,) int64 sorted face indices of the scan mesh. distribution: label →
    probability. score: the probability of ``label``. frames: how many frames saw it. points: (n, 3) voxel
    centres (stage frame, metres)."""

    name: str
    label: str
    score: float
    distribution: dict[str, float]
    frames: int
    faces: np.ndarray
    points: np.ndarray


def assign_faces(centroids: np.ndarray, instances: list[Instance], voxel: float,
                 excluded: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
    """(m,) instance index per face (-1 none): the instance of the nearest voxel centre within 1.5 voxels, unless
    another instance's voxel there was seen by ``OUTVOTED`` more of a share of its own detections (then the one with
    the largest share, the nearest of those): a nightstand's masks spill onto the edge of the bed beside it in a few
    of its frames, the bed's cover it in most of theirs. Between a vase and the table under it, seen about as often
    round the vase's foot, the nearest keeps it.

    centroids: (m, 3) face centroids in the scan frame. excluded: (m,) bool, faces that are room structure (None:
    none).
    """
    face_instance = np.full(len(centroids), -1, dtype=np.int64)
    if not instances:
        return face_instance
    centres = np.concatenate([key_centres(i.voxels, voxel) for i in instances])
    owner = np.concatenate([np.full(len(i.voxels), k) for k, i in enumerate(instances)])
    seen = np.concatenate([i.counts / max(i.detections, 1) for i in instances])
    asked = np.flatnonzero(_maybe_within(centroids, centres, 1.5 * voxel))  # a fifth of a room's faces
    dist, idx = cKDTree(centres).query(centroids[asked], k=NEAREST, distance_upper_bound=1.5 * voxel)
    found = np.isfinite(dist)
    votes = np.where(found, seen[np.minimum(idx, len(seen) - 1)], -1.0)
    rows = np.arange(len(asked))
    best = np.argmax(votes, axis=1)  # the first of the most seen: the nearest of them
    best = np.where(votes[rows, best] >= votes[:, 0] + OUTVOTED, best, 0)  # else the nearest voxel's
    hit = found[rows, best] if excluded is None else found[rows, best] & ~excluded[asked]
    face_instance[asked[hit]] = owner[idx[rows, best][hit]]
    return face_instance


def _maybe_within(points: np.ndarray, centres: np.ndarray, reach: float) -> np.ndarray:
    """(m,) bool: the ``points`` (m, 3) that may have one of ``centres`` (n, 3, n > 0) within ``reach`` metres, a
    superset of those that do: the points in or beside (26-neighbourhood) a cell of a coarse grid that holds a
    centre. Its cells twice ``reach`` wide, and at most 128 along the centres' extent (bounded memory)."""
    lo = centres.min(axis=0)
    cell = max(2 * reach, float((centres.max(axis=0) - lo).max()) / 128)
    held = np.floor((centres - lo) / cell).astype(np.int64) + 1  # a free cell at each end for the dilation
    grid = np.zeros(held.max(axis=0) + 2, dtype=bool)
    grid[tuple(held.T)] = True
    for axis in range(3):  # the 3 x 3 x 3 dilation, one axis at a time
        g = np.moveaxis(grid, axis, 0)  # a view: written in place
        before = g.copy()
        g[:-1] |= before[1:]
        g[1:] |= before[:-1]
    at = np.floor((points - lo) / cell).astype(np.int64) + 1
    inside = np.all((at >= 0) & (at < grid.shape), axis=1)
    out = np.zeros(len(points), dtype=bool)
    out[inside] = grid[tuple(at[inside].T)]
    return out


def make_objects(instances: list[Instance], face_instance: np.ndarray, voxel: float, scan_to_stage: np.ndarray,
                 min_faces: int = 20) -> list[SceneObject]:  # fmt: skip
    """Named objects, ordered by label then position; instances with fewer than ``min_faces`` faces dropped."""
    candidates = []
    for k, inst in enumerate(instances):
        faces = np.nonzero(face_instance == k)[0]
        if len(faces) < min_faces:
            continue
        pts = key_centres(inst.voxels, voxel) @ scan_to_stage[:3, :3].T + scan_to_stage[:3, 3]
        dist = inst.distribution()
        candidates.append((inst.label, tuple(np.round(pts.mean(axis=0), 3)), faces, pts, dist, len(inst.frames)))
    candidates.sort(key=lambda c: (c[0], c[1]))
    objects, counters = [], {}
    for label, _, faces, pts, dist, frames in candidates:
        n = counters.get(label, 0)
        counters[label] = n + 1
        objects.append(SceneObject(f"{prim_name(label)}_{n:02d}", label, float(dist[label]), dist, frames, faces, pts))
    return objects
