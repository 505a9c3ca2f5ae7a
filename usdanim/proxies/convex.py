"""Convex decomposition of a collision proxy, for engines whose moving bodies must be convex shapes.

In: a watertight proxy mesh (stage frame, metres). Out: convex pieces (CoACD, approximate convex decomposition
by Monte-Carlo tree search over cutting planes) whose union stands for the proxy, and how well it does (volume
IoU of the union against the proxy, measured with manifold3d).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import manifold3d as m3
import numpy as np

from ..geometry import TriMesh

CONCAVITIES = (0.05, 0.025)  # CoACD's threshold (the concavity a piece may keep, relative to the object's size),
# the finer one tried only where the coarser one's union is not within GOOD_IOU of the proxy
GOOD_IOU = 0.9
SEED = 0  # CoACD's search is random; a fixed seed makes rebuilds byte-identical


@dataclass
class ConvexPieces:
    """pieces: convex meshes, stage frame, in CoACD's order. iou: volume IoU of their union against the proxy.
    seconds: time the decomposition took."""

    pieces: list[TriMesh]
    iou: float
    seconds: float


def _manifold(mesh: TriMesh) -> m3.Manifold:
    return m3.Manifold(m3.Mesh(np.ascontiguousarray(mesh.vertices, dtype=np.float32),
                               np.ascontiguousarray(mesh.faces, dtype=np.uint32)))  # fmt: skip


def union_iou(pieces: list[TriMesh], proxy: TriMesh) -> float:
    """Volume IoU of the union of the convex hulls of ``pieces`` against the watertight ``proxy``."""
    if not pieces:
        return 0.0
    union = m3.Manifold.batch_boolean([m3.Manifold.hull_points(p.vertices) for p in pieces], m3.OpType.Add)
    solid = _manifold(proxy)
    inter = (union ^ solid).volume()
    whole = union.volume() + solid.volume() - inter
    return float(inter / whole) if whole > 0 else 0.0


def convex_pieces(proxy: TriMesh) -> ConvexPieces:
    """The proxy cut into convex pieces. The proxy is already watertight and manifold, so CoACD's own remeshing
    is off; a shallower search than CoACD's default (60 iterations of 10 nodes at 1,000 samples) keeps an object
    to a few seconds on two cores. Thin shells (a lamp's shade) lose volume to any small set of hulls: there a
    finer concavity is tried and the better union kept."""
    import coacd

    coacd.set_log_level("error")
    start = time.perf_counter()
    best: tuple[float, list[TriMesh]] = (-1.0, [])
    for concavity in CONCAVITIES:
        parts = coacd.run_coacd(coacd.Mesh(proxy.vertices.astype(np.float64), proxy.faces.astype(np.int32)),
                                threshold=concavity, max_convex_hull=-1, preprocess_mode="off", resolution=1000,
                                mcts_nodes=10, mcts_iterations=60, seed=SEED)  # fmt: skip
        pieces = [TriMesh(np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)) for v, f in parts]
        iou = union_iou(pieces, proxy)
        if iou > best[0]:
            best = (iou, pieces)
        if iou >= GOOD_IOU:
            break
    return ConvexPieces(best[1], best[0], time.perf_counter() - start)
