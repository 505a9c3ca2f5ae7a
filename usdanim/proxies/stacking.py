"""What stands on what: the faces of an object that belong to another one standing on it (a vase's foot that the
table's masks took in). Stage frame (+Y up), metres."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ..geometry import in_hull
from .voxel_fill import resting_on

FLOOR_LEVEL = 0.05  # m: what stands this low or lower stands on the floor, not on another object
ABOVE = 0.01  # m: an object's points this far above another's foot, at least, may be that other's
CELL = 0.03  # m: the cells of the clusters those points make
REACH = 0.03  # m: a footprint takes in what lies this close to its points, besides its hull
OVER_TOP = 0.02  # m: and what lies up to this far above the top of the object standing there


@dataclass(frozen=True)
class Foot:
    """Where an object stands on another: ``height`` of the top under it, its own ``top`` (highest point), and its
    ``footprint`` (k, 2): the x, z of its points."""

    height: float
    top: float
    footprint: np.ndarray


def foot(points: np.ndarray, normals: np.ndarray) -> Foot | None:
    """Where the object of points (n, 3; normals (n, 3)) stands on another object (``voxel_fill.resting_on``: the
    upward faces round its foot); None where it stands on the floor or on nothing its faces show."""
    support = resting_on(points, normals)
    if not support.any() or support.all():
        return None
    height = float(np.median(points[support, 1]))
    if height <= FLOOR_LEVEL:
        return None
    rest = points[~support]
    return Foot(height, float(rest[:, 1].max()), rest[:, [0, 2]])


def standing_on_it(points: np.ndarray, feet: list[Foot]) -> np.ndarray:
    """(n,) bool: the points (n, 3) of an object that belong to another standing on it, given where the others
    stand (``feet``): its points over ``ABOVE`` above another's foot, in clusters (``CELL`` cells, 26-connected)
    that lie all within that one's footprint (its hull, or within ``REACH`` of its points) and under its top
    (``OVER_TOP``). A table's faces round the feet of a vase and a monitor on it (a few per cent of its points, up
    to a quarter metre above its top, which would make the table's proxy a box up to them); not the back of a
    chair that a backpack on its seat leans on, which reaches past the backpack's sides or above it."""
    from scipy.spatial import cKDTree

    out = np.zeros(len(points), dtype=bool)
    for f in feet:
        above = np.nonzero(points[:, 1] > f.height + ABOVE)[0]
        if len(above) == 0:
            continue
        xz = points[above][:, [0, 2]]
        inside = np.isfinite(cKDTree(f.footprint).query(xz, distance_upper_bound=REACH)[0])
        inside |= in_hull(xz, f.footprint)  # a footprint on one line: its points alone
        inside &= points[above, 1] < f.top + OVER_TOP
        ijk = np.floor(points[above] / CELL).astype(np.int64)
        ijk -= ijk.min(axis=0)
        grid = np.zeros(tuple(ijk.max(axis=0) + 1), dtype=bool)
        grid[tuple(ijk.T)] = True
        labels, n = ndimage.label(grid, np.ones((3, 3, 3), dtype=bool))
        cluster = labels[tuple(ijk.T)]
        outside = np.bincount(cluster[~inside], minlength=n + 1)
        out[above[outside[cluster] == 0]] = True
    return out if not out.all() else np.zeros(len(points), dtype=bool)
