"""Which voxels of an object are solid: its scanned surface, the material behind it, and the unseen space it shuts
in (or, for boxy furniture, all of its hull that no depth frame saw through); never what lies behind the floor or a
wall. Stage frame, metres."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from ..geometry import distinct, distinct_rows, row_keys
from .free_space import FreeSpace

STRUCTURE_MARGIN = 0.02  # m: object points this close to the floor or a wall are taken for that floor or wall
FLOOR_CLEARANCE = 0.25  # voxel: voxels whose centre lies under this above the floor are not the object's
# voxel: nor those whose centre lies more than this behind a wall; the proxy is cut at the wall's plane instead
# (``solid._cut_at_walls``): a bookcase's back 1.6 cm off the wall lies in the voxel the wall runs through
WALL_CLEARANCE = -0.1
SUPPORT_MARGIN = 0.01  # m: upward faces this close to an object's bottom are what it stands on (``resting_on``)
HANGING_SHARE = 0.8  # of a small cluster's cells under the object's main part: it hangs from it (``main_cluster``)


def shadows(points: np.ndarray, blockers: list[tuple[np.ndarray, float]], voxel: float,
            reach: float = 0.6) -> np.ndarray:  # fmt: skip
    """The points projected onto each blocker (floor, walls) they are within ``reach`` of, a quarter voxel in front
    of it, and those shadows onto the other blockers in reach (a sofa's back fills the corner of the wall and the
    floor behind it, not a wedge from its seen back down to the floor): where boxy furniture that stands on the
    floor or against a wall extends unseen."""

    def cast(p: np.ndarray, skip: int | None) -> list[np.ndarray]:
        out = []
        for k, (normal, offset) in enumerate(blockers):
            if k != skip:
                d = p @ normal - offset
                near = d < reach
                out.append(p[near] - (d[near] - 0.25 * voxel)[:, None] * normal)
        return out

    first = cast(points, None)
    second = [q for k, p in enumerate(first) for q in cast(p, k)] if len(blockers) > 1 else []
    return np.vstack([np.zeros((0, 3)), *first, *second])


def on_planes(
    points: np.ndarray, planes: list[tuple[np.ndarray, float]], margin: float = STRUCTURE_MARGIN
) -> np.ndarray:
    """(n,) bool: the points (n, 3) within ``margin`` (m) in front of any of the ``planes`` (unit normal into the
    room, offset: n · p = d), or behind it."""
    on = np.zeros(len(points), dtype=bool)
    for normal, offset in planes:
        on |= points @ normal - offset < margin
    return on


def is_wall(normal: np.ndarray) -> bool:
    """Whether a blocker plane's unit ``normal`` (3,) is a wall's (near horizontal), not the floor's."""
    return bool(abs(normal[1]) < 0.5)


def resting_on(points: np.ndarray, normals: np.ndarray, margin: float = SUPPORT_MARGIN) -> np.ndarray:
    """(n,) bool: upward-facing points (n, 3; normals (n, 3), +Y up) within ``margin`` of the object's lowest
    point: the table top around a vase's foot, which the object's mask took in (an object's own underside faces
    down, and its lowest upward faces, a monitor's 2 cm foot, lie higher). The lowest point of its main part (a
    2 cm-connected cluster of at least half its points), not of a fragment of something else below it (a few
    points of a monitor's mask on the floor under its table). None for objects under 3 margins tall."""
    if len(points) == 0:
        return np.zeros(0, dtype=bool)
    main = main_cluster(np.floor(points / 0.02).astype(np.int64), 0.5)  # not a stray fragment below it
    low = points[main, 1].min() if main.any() else points[:, 1].min()
    if points[:, 1].max() - low < 3 * margin:
        return np.zeros(len(points), dtype=bool)
    support = (normals[:, 1] > 0.8) & (np.abs(points[:, 1] - low) < margin)
    return support if not support.all() else np.zeros(len(points), dtype=bool)


def main_cluster(ijk: np.ndarray, min_share: float = 0.1, hanging: bool = False) -> np.ndarray:
    """(n,) bool: the points (voxel indices ``ijk``) in 26-connected clusters holding at least ``min_share`` of
    them (stray faces that the object subset picked up far from the object are dropped). With ``hanging``, also
    those of a smaller cluster ``HANGING_SHARE`` of whose cells lie under those clusters' cells (a kept cell higher
    in the same column): a chair's back legs, cut off from a seat whose underside no frame saw at the back, each a
    few per cent of the chair's points; not a table's edge or a stray face beside it."""
    lo = ijk.min(axis=0)
    shape = tuple(ijk.max(axis=0) - lo + 1)
    if np.prod(shape) > 50_000_000:
        return np.ones(len(ijk), dtype=bool)
    occ = np.zeros(shape, dtype=bool)
    occ[tuple((ijk - lo).T)] = True
    labels, n = ndimage.label(occ, structure=np.ones((3, 3, 3)))
    if n <= 1:
        return np.ones(len(ijk), dtype=bool)
    point_label = labels[tuple((ijk - lo).T)]
    main = np.bincount(point_label, minlength=n + 1) / len(ijk) >= min_share
    main[0] = False
    if hanging:
        over = np.zeros(shape, dtype=bool)  # a kept cell strictly higher in the column (+Y, axis 1)
        over[:, :-1] = np.flip(np.logical_or.accumulate(np.flip(main[labels][:, 1:], axis=1), axis=1), axis=1)
        cells = np.bincount(labels.ravel(), minlength=n + 1)
        under = np.bincount(labels[over & occ], minlength=n + 1)
        main |= under >= HANGING_SHARE * cells
        main[0] = False
    return main[point_label]


def solid_voxels(points: np.ndarray, voxel: float, blockers: list[tuple[np.ndarray, float]],
                 free_space: FreeSpace | None = None, normals: np.ndarray | None = None,
                 solid_inside: bool = False, depth_behind: float | np.ndarray = 0.0,
                 cast_on: list[tuple[np.ndarray, float]] | None = None,
                 filled: np.ndarray | None = None, support: float | None = None) -> tuple:  # fmt: skip
    """Occupancy of the voxels holding ``points`` (n, 3) and, given their ``normals``, of the voxels
    ``depth_behind`` (m; one for all or (n,) one each) behind them (every seen surface has material under it: a
    table top seen only from above keeps its thickness when its top lies near a voxel's lower face), plus the unseen
    space shut in by the object (``enclosed``) and the unseen rest of its seen horizontal boards
    (``slab_rectangles``: a seat half under a table) or, with ``solid_inside``, every voxel within the hull of the
    points and their shadows on the planes ``cast_on`` (default: the blockers; the floor, and the walls for
    furniture that stands against one) that no camera saw through (space carving), and the voxels of points known to
    be inside it (``filled`` (k, 3)); never what lies behind the floor or a wall (``FLOOR_CLEARANCE``,
    ``WALL_CLEARANCE``), or below the ``support`` height
    (m) it stands on (a table top, which also closes off the unseen inside of a stack of books on it). Points within
    ``STRUCTURE_MARGIN`` of the floor or a wall are dropped first.

    blockers: planes (unit normal pointing into the room, offset: n · p = d). Without ``free_space`` only
    cavities that the occupied voxels, the floor and the walls close off are filled. Returns (solid (X, Y, Z) bool,
    origin (3,) of voxel (0, 0, 0)'s corner).
    """
    on_structure = on_planes(points, blockers)  # faces of the floor or a wall that the object picked up
    if on_structure.all():
        on_structure[:] = False
    depth_behind = np.broadcast_to(np.asarray(depth_behind, dtype=np.float64), (len(points),))[~on_structure]
    points = points[~on_structure]
    normals = None if normals is None else normals[~on_structure]
    ijk = np.floor(points / voxel).astype(np.int64)
    keep = main_cluster(ijk, hanging=True)  # not a chair's legs whose tops are cut off from its seat
    ijk = ijk[keep]
    if normals is not None:
        behind = np.floor((points[keep] - depth_behind[keep, None] * normals[keep]) / voxel).astype(np.int64)
        ijk = distinct_rows(np.vstack([ijk, behind]))
    reach = ijk
    if solid_inside and free_space is not None:  # the grid reaches the shadows: a sofa's unseen back to the wall
        cast = shadows(points[keep], blockers if cast_on is None else cast_on, voxel)
        reach = np.vstack([ijk, np.floor(cast / voxel).astype(np.int64)])
    lo = reach.min(axis=0) - 1
    idx = ijk - lo
    shape = tuple(reach.max(axis=0) - lo + 2)
    occ = np.zeros(shape, dtype=bool)
    occ[tuple(idx.T)] = True
    if filled is not None and len(filled):  # within the grid of the surface: a solid of revolution lies in its ring
        cells = np.floor(filled / voxel).astype(np.int64) - lo
        cells = cells[np.all((cells >= 1) & (cells < np.array(shape) - 1), axis=1)]
        occ[tuple(cells.T)] = True
    origin = lo * voxel
    centres = np.stack(np.meshgrid(*[origin[a] + (np.arange(shape[a]) + 0.5) * voxel for a in range(3)],
                                   indexing="ij"), -1)  # fmt: skip
    blocked = np.zeros(shape, dtype=bool)
    for normal, offset in blockers:  # the floor: a quarter voxel clear of it; a wall: see WALL_CLEARANCE
        clearance = WALL_CLEARANCE if is_wall(normal) else FLOOR_CLEARANCE
        blocked |= centres @ normal < offset + clearance * voxel
    if support is not None:
        blocked |= centres[..., 1] < support - 0.25 * voxel
    inbox = np.zeros(shape, dtype=bool)
    inbox[1:-1, 1:-1, 1:-1] = True
    if free_space is not None:
        flat = centres.reshape(-1, 3)
        candidates = (inbox & ~occ & ~blocked).ravel()
        free = np.zeros(flat.shape[0], dtype=bool)
        free[candidates] = free_space.seen_free(flat[candidates], max(0.5 * voxel, 0.03))
        unseen = inbox & ~occ & ~blocked & ~free.reshape(shape)
        if solid_inside:  # the hull of the points and their shadows (on the floor; near walls it stands against)
            inside = unseen & within_hull(centres, np.vstack([points[keep], cast]), 0.5 * voxel)
        else:
            inside = unseen & enclosed(unseen, occ | blocked)
            if normals is not None:  # a seat half under a table top: its hidden part completes its rectangle
                tops = np.zeros(shape, dtype=np.int64)
                up = points[keep][normals[keep, 1] > 0.8] / voxel - lo  # voxel units from the grid's origin
                np.add.at(tops, tuple(np.floor(up).astype(np.int64).T), 1)
                inside |= unseen & slab_rectangles(tops >= 3, occ, up)
        return (occ | inside) & ~blocked, origin
    # no depth frames: fill the cavities that the occupied voxels, the floor and the walls close off
    labels, _ = ndimage.label(~(occ | blocked))
    edge = np.concatenate([labels[[0, -1]].ravel(), labels[:, [0, -1]].ravel(), labels[:, :, [0, -1]].ravel()])
    cavity = (labels > 0) & ~np.isin(labels, distinct(edge))
    return (occ | (cavity & inbox)) & ~blocked, origin


def thin_out(points: np.ndarray, spacing: float) -> np.ndarray:
    """The first of the points (n, 3) in each cell of a ``spacing`` grid (rounded), in the cells' order: enough for
    a hull, a fraction of the work."""
    return points[thin_index(points, spacing)]


def thin_index(points: np.ndarray, spacing: float) -> np.ndarray:
    """(k,) the indices of ``thin_out``'s points: the first in each cell, in the cells' (x, y, z) order."""
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    return np.unique(row_keys(np.round(points / spacing)), return_index=True)[1]


def within_hull(centres: np.ndarray, points: np.ndarray, spacing: float) -> np.ndarray:
    """(X, Y, Z) bool: the voxel centres (X, Y, Z, 3) inside the convex hull of ``points`` (n, 3), so that a box
    turned 45° to the grid does not fill the corners of its axis-aligned box; all True when the points span no
    volume."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(thin_out(points, spacing))
    except (QhullError, ValueError):
        return np.ones(centres.shape[:3], dtype=bool)
    flat = centres.reshape(-1, 3)
    inside = np.ones(len(flat), dtype=bool)
    for normal_offset in np.array_split(hull.equations, max(1, len(hull.equations) // 64)):  # facets: n · p + d <= 0
        inside &= np.all(flat @ normal_offset[:, :3].T + normal_offset[:, 3] <= 1e-9, axis=1)
    return inside.reshape(centres.shape[:3])


def slab_rectangles(tops: np.ndarray, occupied: np.ndarray, top_points: np.ndarray | None = None,
                    min_voxels: int = 6, min_side: int = 3, min_extent: float = 2.0,
                    max_layers: int = 2) -> np.ndarray:  # fmt: skip
    """(X, Y, Z) bool: per horizontal layer (Y), the bounding rectangle in X-Z of each 8-connected group of at
    least ``min_voxels`` voxels holding an upward-facing surface (``tops``), at least ``min_side`` voxels across
    both ways: a seat, a table top, a shelf board is a rectangle in the object's own (grid-squared) frame, so its
    unseen part lies within the rectangle of its seen part. Given the upward-facing points themselves
    (``top_points`` (m, 3), in voxel units from the grid's origin), their 5-95 % spread must also reach
    ``min_extent`` voxels both ways: the fused top edge of a 4 cm chair back, rounded 4 cm backwards by the fusion,
    spans 3 voxels on some grids but 5-9 cm of points, a book's top 19 cm. The rectangle goes as deep as the seen
    part (the layers under it that ``occupied`` fills under most of its tops), at most ``max_layers`` more: a board,
    not the chair back under its top edge. Callers keep only unseen voxels of it: a round top's corners, seen
    through from above, stay empty."""
    out = np.zeros(tops.shape, dtype=bool)
    cell = None if top_points is None else np.floor(top_points).astype(np.int64)
    for j in np.nonzero(tops.any(axis=(0, 2)))[0]:
        labels, n = ndimage.label(tops[:, j, :], structure=np.ones((3, 3)))
        if cell is not None:
            here = (cell[:, 1] == j) & np.all((cell[:, [0, 2]] >= 0) & (cell[:, [0, 2]] < labels.shape), axis=1)
            owner = labels[cell[here, 0], cell[here, 2]]
            spots = top_points[here][:, [0, 2]]
        for region, box in enumerate(ndimage.find_objects(labels), start=1):
            if box is None or min(sl.stop - sl.start for sl in box) < min_side:
                continue
            seen = labels[box] == region
            if np.count_nonzero(seen) < min_voxels:
                continue
            if cell is not None:
                mine = spots[owner == region]
                if len(mine) == 0 or np.min(np.diff(np.quantile(mine, [0.05, 0.95], axis=0), axis=0)) < min_extent:
                    continue
            depth = j
            while depth > max(0, j - max_layers) and occupied[box[0], depth - 1, box[1]][seen].mean() > 0.5:
                depth -= 1
            out[box[0], depth : j + 1, box[1]] = True
    return out


def enclosed(unseen: np.ndarray, surface: np.ndarray, min_share: float = 0.6) -> np.ndarray:
    """(X, Y, Z) bool: the unseen voxels whose connected unseen region is shut in by ``surface`` (scanned voxels,
    floor, walls) over at least ``min_share`` of its boundary; the rest of its boundary is seen-free space or the
    object box's edge.

    A cabinet's or a box's inside (seen from the front, top and sides, on the floor, perhaps one side missed) is
    shut in over 80-100 % of its boundary; the space under a chair seat or a table top only above and below
    (about 40 %), as the sides between the legs are open.
    """
    labels, share = _shut_in(unseen, surface)
    keep = share >= min_share
    keep[0] = False
    return keep[labels]


def _shut_in(unseen: np.ndarray, surface: np.ndarray, axes: tuple[int, ...] = (0, 1, 2)) -> tuple[np.ndarray, ...]:
    """The regions of the ``unseen`` voxels (X, Y, Z bool) connected along ``axes`` (all three: in space; X and Z:
    within each horizontal layer), and how much of each one's boundary along those axes ``surface`` voxels shut in:
    ((X, Y, Z) int labels 1..n, 0 outside; (n + 1,) share, [0] unused). The box's edge is open."""
    labels, n = ndimage.label(unseen, structure=_along(axes))
    total = np.zeros(n + 1)
    shut = np.zeros(n + 1)
    for axis in axes:
        for step in (1, -1):
            neighbour_unseen = np.roll(unseen, -step, axis)
            neighbour_surface = np.roll(surface, -step, axis)
            edge = [slice(None)] * 3
            edge[axis] = -1 if step == 1 else 0
            neighbour_unseen[tuple(edge)] = False  # no wrap-around: the box's edge is open
            neighbour_surface[tuple(edge)] = False
            face = unseen & ~neighbour_unseen
            total += np.bincount(labels[face], minlength=n + 1)
            shut += np.bincount(labels[face & neighbour_surface], minlength=n + 1)
    return labels, shut / np.maximum(total, 1)


def _along(axes: tuple[int, ...]) -> np.ndarray:
    """(3, 3, 3) bool: the ``ndimage.label`` structure that connects voxels to their neighbours along ``axes``."""
    structure = np.zeros((3, 3, 3), dtype=bool)
    for axis in axes:
        structure[tuple(slice(None) if a == axis else 1 for a in range(3))] = True
    return structure
