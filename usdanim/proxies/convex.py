"""Convex decomposition of a collision proxy, for engines whose moving bodies must be convex shapes.

In: a watertight proxy mesh (stage frame, metres). Out: convex pieces (CoACD, approximate convex decomposition
by Monte-Carlo tree search over cutting planes) whose union stands for the proxy, and how well it does (volume
IoU of the union against the proxy, measured with manifold3d).
"""

from __future__ import annotations

import faulthandler
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

import manifold3d as m3
import numpy as np

from ..forked import children_allowed, watch_parent
from ..geometry import TriMesh
from .facet_fit import manifold_to_mesh, mesh_to_manifold

CONCAVITIES = (0.05, 0.025)  # CoACD's threshold (the concavity a piece may keep, relative to the object's size),
# the finer one tried only where the coarser one's union is not within GOOD_IOU of the proxy
GOOD_IOU = 0.9
SEED = 0  # CoACD's search is random; a fixed seed makes rebuilds byte-identical
REMESHED_HULLS = 16  # pieces at most, where CoACD crashed on the proxy and runs again on its own remeshing


@dataclass
class ConvexPieces:
    """pieces: convex meshes, stage frame, in CoACD's order. iou: volume IoU of their union against the proxy.
    seconds: time the decomposition took. crashed: the concavity at which CoACD crashed on the proxy as it is,
    if it did."""

    pieces: list[TriMesh]
    iou: float
    seconds: float
    crashed: float | None = None


def union_iou(pieces: list[TriMesh], proxy: TriMesh) -> float:
    """Volume IoU of the union of the convex hulls of ``pieces`` against the watertight ``proxy``."""
    if not pieces:
        return 0.0
    solid = mesh_to_manifold(proxy.vertices, proxy.faces)
    if solid is None:
        return 0.0
    union = m3.Manifold.batch_boolean([m3.Manifold.hull_points(p.vertices) for p in pieces], m3.OpType.Add)
    inter = (union ^ solid).volume()
    whole = union.volume() + solid.volume() - inter
    return float(inter / whole) if whole > 0 else 0.0


def convex_pieces(proxy: TriMesh) -> ConvexPieces:
    """The proxy cut into convex pieces. The proxy is already watertight and manifold, so CoACD's own remeshing
    is off; a shallower search than CoACD's default (60 iterations of 10 nodes at 1,000 samples) keeps an object
    to a few seconds on two cores. Thin shells (a lamp's shade) lose volume to any small set of hulls: there a
    finer concavity is tried and the better union kept.

    CoACD runs in a child process: on some meshes it crashes (a lamp's 474-face proxy, a segmentation fault at
    either concavity), and a crash must not cost the build. Where it crashes before giving any pieces, it runs
    once more with its own remeshing on, at most ``REMESHED_HULLS`` pieces and a smaller search (the lamp: 16 s,
    0.55 volume IoU; the default search took 31 s for 62 pieces), and where that crashes too the one piece is the
    proxy's hull (the lamp: 0.28)."""
    start = time.perf_counter()
    vertices, faces = proxy.vertices.astype(np.float64), proxy.faces.astype(np.int32)
    best: tuple[float, list[TriMesh]] = (-1.0, [])
    crashed = None
    for concavity in CONCAVITIES:
        parts = _isolated(vertices, faces, threshold=concavity, preprocess_mode="off", resolution=1000,
                          mcts_nodes=10, mcts_iterations=60)  # fmt: skip
        if parts is None:
            crashed = concavity
            break
        best = max(best, _scored(parts, proxy), key=lambda b: b[0])
        if best[0] >= GOOD_IOU:
            break
    if not best[1]:
        parts = _isolated(vertices, faces, threshold=CONCAVITIES[0], preprocess_mode="on",
                          preprocess_resolution=30, resolution=500, mcts_nodes=10, mcts_iterations=30,
                          max_convex_hull=REMESHED_HULLS)  # fmt: skip
        if parts is not None:
            best = _scored(parts, proxy)
    if not best[1]:
        hull = manifold_to_mesh(m3.Manifold.hull_points(proxy.vertices.astype(np.float32)))
        best = (union_iou([hull], proxy), [hull])
    return ConvexPieces(best[1], best[0], time.perf_counter() - start, crashed)


def _scored(parts: list, proxy: TriMesh) -> tuple[float, list[TriMesh]]:
    """(volume IoU against the proxy, pieces) of CoACD's [(vertices, faces)]."""
    pieces = [TriMesh(np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)) for v, f in parts]
    return union_iou(pieces, proxy), pieces


def _coacd(vertices: np.ndarray, faces: np.ndarray, options: dict) -> list:
    import coacd

    coacd.set_log_level("error")
    return coacd.run_coacd(coacd.Mesh(vertices, faces), seed=SEED, **options)


def _in_child(vertices: np.ndarray, faces: np.ndarray, options: dict) -> list:
    faulthandler.disable()  # a crash here is expected and handled: no traceback dump from the child
    return _coacd(vertices, faces, options)  # looked up in the child: the forked module, as the parent left it


def _isolated(vertices: np.ndarray, faces: np.ndarray, **options) -> list | None:
    """CoACD's [(vertices, faces)] of one run (``options`` of ``run_coacd``) in a forked child, None when the child
    died; in this process where the platform cannot fork."""
    if "fork" not in multiprocessing.get_all_start_methods():
        return _coacd(vertices, faces, options)
    context = multiprocessing.get_context("fork")
    with children_allowed(), ProcessPoolExecutor(max_workers=1, mp_context=context, initializer=watch_parent) as pool:
        try:
            return pool.submit(_in_child, vertices, faces, options).result()
        except BrokenProcessPool:
            return None
