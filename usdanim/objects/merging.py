"""After the sequence: instances that are one object merged (those that fill the same space with compatible
labels, and fragments within the hull of a larger one of their label).

In: ``Instance`` objects with voxels, counts and label scores. Out: the same list, merged in place.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from ..geometry import hull_test
from .instance import Instance, key_centres

if TYPE_CHECKING:
    from .instances import InstanceOptions


def merge(items: list[Instance], options: InstanceOptions) -> None:
    """Merge overlapping compatible instances, then fragments of an instance into it (in place)."""
    merge_while(items, lambda a, b: overlapping(options, a, b))
    merge_while(items, lambda a, b: fragment_of(options, a, b))


def overlapping(o: InstanceOptions, a: Instance, b: Instance) -> bool:
    """Whether two instances share over ``merge_overlap`` of the smaller's voxels with compatible labels, or
    over ``merge_any_label`` whatever their labels: two things cannot fill the same space."""
    # an instance seen once has no core yet: all its voxels, against the other's core (a fragment of the monitor
    # on a table, against the table's bleeding, took the table's label over)
    if apart(a.bounds(o.core_fraction), b.bounds(o.core_fraction)):
        return False
    ca, cb = a.core_or_all(o.core_fraction), b.core_or_all(o.core_fraction)
    overlap = shared(ca, cb) / min(len(ca), len(cb))
    if overlap < o.merge_overlap:
        return False
    return overlap >= o.merge_any_label or compatible(a.distribution(), b.distribution())


def fragment_of(o: InstanceOptions, a: Instance, b: Instance) -> bool:
    """Whether the smaller instance ``b`` is a part of ``a`` that other detections took for a thing of its own:
    compatible labels, and over ``merge_inside`` of its core voxels within the convex hull of ``a``'s (a chair's
    seat and one leg seen in a few frames, beside the instance of its back and other legs, sharing no voxel
    with it; two distinct objects of one label rarely put a fifth of one within the other's hull)."""
    if not compatible(a.distribution(), b.distribution()):
        return False
    hull = a.core_or_all(o.core_fraction, 4)  # a hull needs 4 points; flat: none inside
    if apart(a.bounds(o.core_fraction, 4), b.bounds(o.core_fraction)):
        return False  # none of it within the hull's box
    inside = a.cached(("hull", o.core_fraction), lambda: hull_test(key_centres(hull, 1.0)))
    return float(np.mean(inside(key_centres(b.core_or_all(o.core_fraction), 1.0)))) >= o.merge_inside


def merge_while(items: list[Instance], joins: Callable[[Instance, Instance], bool]) -> None:
    """Merge, largest first, every pair of ``items`` (in place) that ``joins(larger, smaller)`` says are one, till
    none is left. ``joins`` is asked only about pairs whose voxels' boxes meet (both callers' tests need their
    cores' boxes to meet), and a pair found apart is not asked again while neither has changed (a merge changes
    one instance only, so each pass after a merge asks about that one's pairs, not all of them again)."""
    found_apart: set[tuple[int, int, int, int]] = set()

    def joined(a: Instance, b: Instance) -> bool:
        key = (a.id, a.version, b.id, b.version)
        if key in found_apart:
            return False
        if joins(a, b):
            return True
        found_apart.add(key)
        return False

    merged = True
    while merged:
        merged = False
        items.sort(key=lambda i: -len(i.voxels))
        box = np.stack([i.voxel_bounds() for i in items]) if items else np.zeros((0, 2, 3), dtype=np.int64)
        for a_index, a in enumerate(items):
            lo, hi = box[a_index + 1 :, 0], box[a_index + 1 :, 1]
            meet = np.all(lo <= box[a_index, 1], axis=1) & np.all(hi >= box[a_index, 0], axis=1)
            b_index = next((a_index + 1 + int(k) for k in np.nonzero(meet)[0] if joined(a, items[a_index + 1 + k])),
                           None)  # fmt: skip
            if b_index is not None:
                absorb(a, items.pop(b_index))
                merged = True
                break


def absorb(a: Instance, b: Instance) -> None:
    """``b``'s voxels, label scores, frames and detections into ``a``."""
    keys = np.concatenate([a.voxels, b.voxels])
    counts = np.concatenate([a.counts, b.counts])
    voxels, inverse = np.unique(keys, return_inverse=True)
    a.voxels, a.counts = voxels, np.bincount(inverse, weights=counts).astype(np.int64)
    for label, score in b.scores.items():
        a.scores[label] = a.scores.get(label, 0.0) + score
    a.frames |= b.frames
    a.detections += b.detections


def compatible(a: dict[str, float], b: dict[str, float]) -> bool:
    """Same top label, or each one's top label carries weight in the other's distribution."""
    ta, tb = next(iter(a)), next(iter(b))
    return ta == tb or (b.get(ta, 0.0) >= 0.25 and a.get(tb, 0.0) >= 0.25)


def shared(a: np.ndarray, b: np.ndarray) -> int:
    """How many keys two sorted unique key arrays share (no sort: a binary search of the shorter in the longer)."""
    if len(a) > len(b):
        a, b = b, a
    if not len(a):
        return 0
    at = np.minimum(np.searchsorted(b, a), len(b) - 1)
    return int(np.count_nonzero(b[at] == a))


def apart(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two (2, 3) voxel index bounds share no voxel."""
    return bool(np.any(a[1] < b[0]) or np.any(b[1] < a[0]))
