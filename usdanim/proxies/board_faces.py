"""A board assembly's flat faces: the object's points on planes across each axis, found per axis by the histogram
of their positions along it, split into connected parts (``faces``). Stage frame, metres."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ..geometry import distinct_rows

SPACING = 0.01  # m: the points are thinned to this spacing


FACING = 0.9  # |normal · axis| over this: a point on a face across that axis


BIN = 0.005  # m: histogram bin of the faces' positions along their axis


BAND = 0.01  # m: a face takes the points within this of its histogram peak


CELL = 0.02  # m: grid in a face's plane for its connected parts


MIN_POINTS = 20  # points of a face, at least (at SPACING: 0.002 m²)


# m: a face is at least this long one way and this wide the other (its 2-98 % extent): the underside of a shelf above
# the cameras is seen in a strip 4-5 cm deep along its front
MIN_LENGTH = 0.10


MIN_WIDTH = 0.03


MIN_FILL = 0.5  # share of the cells of its rectangle a face's points occupy, at least (not a frame's front edges)


@dataclass
class Face:
    """A flat face of the object across ``axis`` (0-2), its outward normal along ``sign`` · axis, at ``offset``
    along it; ``lo``, ``hi`` (3,): its extent (the ``axis`` entries unused); ``count``: its points."""

    axis: int
    sign: int
    offset: float
    lo: np.ndarray
    hi: np.ndarray
    count: int
    seen: bool = False  # placed where the depth frames saw it (``onto_frames``)


def faces(points: np.ndarray, normals: np.ndarray) -> list[Face]:
    """The flat faces among the points (n, 3; normals (n, 3)) facing along each axis either way: per histogram peak
    of their positions along it (``BIN``, fullest first, each taking the points within ``BAND`` not taken yet),
    each 8-connected part (``CELL`` grid in its plane) of ``MIN_POINTS`` points or more, ``MIN_LENGTH`` long and
    ``MIN_WIDTH`` wide, filling ``MIN_FILL`` of its rectangle. Largest first."""
    out: list[Face] = []
    for axis in range(3):
        others = [b for b in range(3) if b != axis]
        for sign in (1, -1):
            facing = sign * normals[:, axis] > FACING
            if facing.sum() < MIN_POINTS:
                continue
            p = points[facing]
            x = p[:, axis]
            counts, edges = np.histogram(x, bins=np.arange(x.min() - BIN, x.max() + 2 * BIN, BIN))
            taken = np.zeros(len(p), dtype=bool)
            for k in np.argsort(-counts, kind="stable"):
                if counts[k] < MIN_POINTS / 8:
                    break
                level = np.nonzero(~taken & (np.abs(x - 0.5 * (edges[k] + edges[k + 1])) < BAND))[0]
                if len(level) < MIN_POINTS:
                    continue
                taken[level] = True
                out.extend(_parts(p[level], axis, sign, others))
    return sorted(out, key=lambda f: -f.count)


def _parts(p: np.ndarray, axis: int, sign: int, others: list[int]) -> list[Face]:
    """The faces among the points ``p`` (n, 3) of one level across ``axis``: its connected parts (``faces``)."""
    corner = p[:, others].min(axis=0)
    ij = np.floor(p[:, others] / CELL).astype(np.int64)
    ij -= ij.min(axis=0)
    occupied = np.zeros(tuple(ij.max(axis=0) + 1), dtype=bool)
    occupied[tuple(ij.T)] = True
    labels, n = ndimage.label(occupied, structure=np.ones((3, 3)))
    owner = labels[tuple(ij.T)]
    out = []
    for group in range(1, n + 1):
        members = p[owner == group]
        if len(members) < MIN_POINTS:
            continue
        lo2, hi2 = np.percentile(members[:, others], [2, 98], axis=0)
        if np.min(hi2 - lo2) < MIN_WIDTH or np.max(hi2 - lo2) < MIN_LENGTH:
            continue
        cells = ij[owner == group]
        a, b = np.floor((lo2 - corner) / CELL), np.floor((hi2 - corner) / CELL)
        inside = np.all((cells >= a) & (cells <= b), axis=1)
        fill = len(distinct_rows(cells[inside])) / float(np.prod(b - a + 1))
        if fill < MIN_FILL:
            continue
        lo, hi = np.zeros(3), np.zeros(3)
        lo[others], hi[others] = lo2, hi2
        out.append(Face(axis, sign, float(np.median(members[:, axis])), lo, hi, len(members)))
    return out
