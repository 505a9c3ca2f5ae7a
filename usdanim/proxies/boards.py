"""How thick a horizontal board (a seat, a table top, a shelf) is, from how far down the depth frames saw its edges:
its underside is seldom in any frame, but its front and side edges are, and under them the frames see past it.
Object's own frame (its sides along x and z, ``+Y`` up), metres."""

from __future__ import annotations

import numba
import numpy as np
from scipy import ndimage

from .facing_pairs import FacingGrid
from .free_space import FreeSpace
from .point_grid import nearest_k
from .voxel_fill import thin_index

MIN_POINTS = 40  # upward points of a board top, at least
MIN_SIDE = 0.10  # m: a board is at least this wide both ways
STEP = 0.005  # m: height step of the edge profile
REACH = 0.12  # m: how far below its top a board's edge is looked for
SPACING = 0.02  # m: between sample columns along the outline
CORNER = 0.05  # m: no samples this near a corner (legs stand there)
ON_EDGE = 0.01  # m: a sample is on the edge when the frames saw a surface within this of it
MIN_FRAMES = 3  # frames that face and see a sample, at least
MIN_COLUMNS = 5  # sample columns seen in a height step, at least, for it to count
# an object with this many boards measured, all within SHARED_SPREAD m of one thickness, is built of that board:
# its other one-sided parts (a bookcase's back against the wall, its sides) take it (``part_thickness``)
SHARED_BOARDS = 2
SHARED_SPREAD = 0.01
# a measured board thickness within this share of the prior is taken (a 1.5 cm bookcase board, a 7 cm seat): below
# the fused tops the edges read a few millimetres thin (the fused tops lie that much low), and with half the prior
# as the lower bound a bookcase's 2 cm reading would be refused and its back and sides take the 4 cm prior
MEASURED = (0.3, 2.0)
# how deep the material behind a point goes at most: to the object's far side (``to_far_side``)
FAR_SIDE_ACROSS = 0.02  # m: a point facing the other way this near the line straight behind
FAR_SIDE_STEP = 0.01  # m: along that line
FAR_SIDE_FACING = -0.5  # cos between the normals of a point and of the far side behind it, at most
FAR_SIDE_THINNER = 0.01  # m: the far side is taken where it is this much nearer than the part's thickness
FAR_SIDE_SPACING = 0.01  # m: the points looked through, thinned to this
FAR_SIDE_NEAREST = 8  # of those points nearest the line at each step, looked through
# where the depth frames saw a face (``seen_plane``)
PLANE_SPACING = 0.02  # m: sample grid over the face
PLANE_SAMPLES = 600  # samples, at most
PLANE_REACH = 0.015  # m: samples whose surface the frames saw farther off than this have no say
PLANE_FRAMES = 2  # frames that face and see a sample, at least
PLANE_MIN = 10  # samples with a say, at least


def seen_plane(free_space: FreeSpace, axis: int, sign: int, offset: float, lo: np.ndarray,
               hi: np.ndarray) -> float | None:  # fmt: skip
    """Where the depth frames saw a flat face across ``axis`` (0-2, its outward normal along ``sign`` · axis) that
    the fused mesh has at ``offset`` over the rectangle ``lo``-``hi`` (3,; the ``axis`` entries unused): the face's
    position (m along the axis) moved by the median of ``FreeSpace.surface_offsets`` on a ``PLANE_SPACING`` grid
    over it (at most ``PLANE_SAMPLES``), those within ``PLANE_REACH`` that ``PLANE_FRAMES`` frames saw; None where
    under ``PLANE_MIN`` samples are. TSDF fusion puts a thin board's top a few millimetres under where the frames
    saw it, and the frames see it within a millimetre."""
    others = [k for k in range(3) if k != axis]
    grids = [np.arange(lo[k] + 0.5 * PLANE_SPACING, hi[k], PLANE_SPACING) for k in others]
    if any(len(g) == 0 for g in grids):
        return None
    flat = np.stack(np.meshgrid(*grids, indexing="ij"), axis=-1).reshape(-1, 2)
    flat = flat[:: max(1, len(flat) // PLANE_SAMPLES)]
    points = np.zeros((len(flat), 3))
    points[:, others[0]], points[:, others[1]], points[:, axis] = flat[:, 0], flat[:, 1], offset
    outward = np.zeros_like(points)
    outward[:, axis] = sign
    off, count = free_space.surface_offsets(points, outward)
    near = (count >= PLANE_FRAMES) & (np.abs(np.nan_to_num(off, nan=np.inf)) < PLANE_REACH)
    if near.sum() < PLANE_MIN:
        return None
    return float(offset - sign * np.median(off[near]))  # a positive offset: the point lies off the seen surface


def board_tops(points: np.ndarray, normals: np.ndarray, band: float = 0.015,
               cell: float = 0.02) -> list[tuple[np.ndarray, float, np.ndarray, np.ndarray]]:  # fmt: skip
    """The flat tops among upward-facing points (n, 3; normals (n, 3)): per height peak (1 cm histogram bins of
    their heights, fullest first, each taking the points within ``band`` of it not taken yet), each 8-connected
    group (``cell`` grid in X-Z) of at least ``MIN_POINTS`` whose 2-98 % extent is ``MIN_SIDE`` both ways.
    Returns (member mask (n,) bool, top height, X-Z low corner (2,), X-Z high corner (2,)) per top."""
    up = normals[:, 1] > 0.8
    tops: list[tuple[np.ndarray, float, np.ndarray, np.ndarray]] = []
    if up.sum() < MIN_POINTS:
        return tops
    heights = points[up, 1]
    counts, edges = np.histogram(heights, bins=np.arange(heights.min() - 0.01, heights.max() + 0.02, 0.01))
    taken = np.zeros(len(points), dtype=bool)
    for k in np.argsort(-counts, kind="stable"):
        if counts[k] < MIN_POINTS:
            break
        level = np.nonzero(up & ~taken & (np.abs(points[:, 1] - 0.5 * (edges[k] + edges[k + 1])) < band))[0]
        if len(level) < MIN_POINTS:
            continue
        taken[level] = True
        ij = np.floor(points[level][:, [0, 2]] / cell).astype(np.int64)
        ij -= ij.min(axis=0)
        occupied = np.zeros(tuple(ij.max(axis=0) + 1), dtype=bool)
        occupied[tuple(ij.T)] = True
        labels, n = ndimage.label(occupied, structure=np.ones((3, 3)))
        owner = labels[tuple(ij.T)]
        for group in range(1, n + 1):
            members = level[owner == group]
            if len(members) < MIN_POINTS:
                continue
            lo, hi = np.percentile(points[members][:, [0, 2]], [2, 98], axis=0)
            if np.min(hi - lo) < MIN_SIDE:
                continue
            mask = np.zeros(len(points), dtype=bool)
            mask[members] = True
            tops.append((mask, float(np.median(points[members, 1])), lo, hi))
    return tops


def _outline(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """((k, 2) X-Z positions on the sides of the rectangle ``lo``-``hi``, ``SPACING`` apart and ``CORNER`` clear
    of its corners; (k, 2) the outward unit normal of the side each is on; (k,) which side, 0-3)."""
    positions, outward, side = [], [], []
    for axis in (0, 1):
        across = 1 - axis
        span = np.arange(lo[across] + CORNER, hi[across] - CORNER + 1e-9, SPACING)
        for sign, at in ((1.0, hi[axis]), (-1.0, lo[axis])):
            p = np.zeros((len(span), 2))
            p[:, axis], p[:, across] = at, span
            n = np.zeros((len(span), 2))
            n[:, axis] = sign
            positions.append(p)
            outward.append(n)
            side.append(np.full(len(span), len(side)))
    return np.vstack(positions), np.vstack(outward), np.concatenate(side)


def _offsets(free_space: FreeSpace, columns: np.ndarray, outward: np.ndarray,
             heights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """``FreeSpace.surface_offsets`` of the points at ``heights`` (h,) over the X-Z ``columns`` (k, 2), looking
    along their ``outward`` (k, 2): ((h, k) m, (h, k) frames)."""
    points = np.zeros((len(heights), len(columns), 3))
    points[..., 0], points[..., 2] = columns[:, 0], columns[:, 1]
    points[..., 1] = heights[:, None]
    directions = np.zeros_like(points)
    directions[..., 0], directions[..., 2] = outward[:, 0], outward[:, 1]
    offset, count = free_space.surface_offsets(points.reshape(-1, 3), directions.reshape(-1, 3), at_silhouettes=True)
    return offset.reshape(len(heights), -1), count.reshape(len(heights), -1)


def edge_thickness(free_space: FreeSpace, top: float, lo: np.ndarray, hi: np.ndarray) -> float | None:
    """How far below its ``top`` the depth frames saw the board's edges (m), on the sides of its X-Z outline
    ``lo``-``hi``. Each sample column (``_outline``) first goes to where the frames saw the edge 1-3 cm under the
    top (its median offset there): a column a centimetre inside the edge would be hit, seen from above, a centimetre
    under the board; a table turned 5° off the grid has its edge 5 cm off at the ends of a side. Then per ``STEP``
    of height, the share of columns whose point the frames facing it saw a surface at (within ``ON_EDGE``;
    ``FreeSpace.surface_offsets``) among the columns seen there; under the board they see past it (``_edge_end``).
    A side whose edge is not seen or runs on past ``REACH`` (a shelf board's ends, flush with the side panels it
    stands between; a cabinet's side; a table with an apron) has no say; None where no side has one. Raw depth, not
    the fused mesh, which rounds the edges off by a centimetre at top and bottom."""
    columns, outward, side = _outline(lo, hi)
    if len(columns) == 0:
        return None
    depths = (np.arange(int(round(REACH / STEP))) + 0.5) * STEP
    edge = (depths > 0.01) & (depths < 0.03)  # the edge just under the top, clear of the top surface itself
    offset, count = _offsets(free_space, columns, outward, top - depths[edge])
    usable = (count >= MIN_FRAMES) & (np.abs(np.nan_to_num(offset, nan=np.inf)) < 4 * ON_EDGE)
    shift = np.array([np.median(o[u]) if u.sum() >= 2 else 0.0 for o, u in zip(offset.T, usable.T, strict=True)])
    columns -= shift[:, None] * outward  # each column onto the edge (a board turned off the grid by a few degrees)
    offset, count = _offsets(free_space, columns, outward, top - depths)
    seen = count >= MIN_FRAMES
    on = seen & (np.abs(np.nan_to_num(offset, nan=np.inf)) < ON_EDGE)
    ends = [s for s in range(4) if _edge_end(on[:, side == s], seen[:, side == s], edge, depths) is not None]
    ending = np.isin(side, ends)
    return _edge_end(on[:, ending], seen[:, ending], edge, depths) if ending.any() else None


def _edge_end(on: np.ndarray, seen: np.ndarray, edge: np.ndarray, depths: np.ndarray) -> float | None:
    """Where an edge ends below the top (m), from which sample columns (h, k) the frames saw (``seen``) and saw a
    surface at (``on``) per height step (``depths`` (h,) under the top; ``edge`` (h,) the steps just under it):
    where the share of columns on it among those seen falls under half its value near the top (interpolated).
    Steps where too few are seen (hidden behind a table top in front) do not count. None where the edge is not seen
    (under half the columns near the top) or runs on past the last step."""
    seen_rows = seen.sum(axis=1)
    if not seen_rows[edge].any():
        return None
    # rows that enough columns are seen in (hidden lower down behind a table top in front: not the edge's end)
    valid = seen_rows >= max(MIN_COLUMNS, 0.25 * seen_rows[edge].max())
    share = np.where(valid, on.sum(axis=1) / np.maximum(seen_rows, 1), np.nan)
    if not valid[edge].any():
        return None
    first = int(np.nonzero(edge)[0][0]) + int(np.nanargmax(share[edge]))
    plateau = float(share[first])
    if plateau < 0.5:
        return None
    rows = np.nonzero(valid)[0]
    rows = rows[rows >= first]
    ends = np.nonzero(share[rows] < 0.5 * plateau)[0]
    if len(ends) == 0:
        return None
    k, before = rows[ends[0]], rows[ends[0] - 1]  # the first valid step under half, the valid one before it
    # between the centres of those steps: where the share crosses half
    fraction = (share[before] - 0.5 * plateau) / max(share[before] - share[k], 1e-9)
    return float(depths[before] + fraction * (depths[k] - depths[before]))


def part_thickness(points: np.ndarray, normals: np.ndarray, prior: float,
                   free_space: FreeSpace | None) -> np.ndarray:  # fmt: skip
    """(n,) m: how much material lies behind each surface point (n, 3; normals (n, 3)), for the unseen far side of
    one-sided parts: the ``prior`` part thickness, or under a board's top how far down the depth frames saw its
    edges (``edge_thickness``) where that is within ``MEASURED`` of the prior (a 5 cm seat, a 2.5 cm shelf); where
    ``SHARED_BOARDS`` boards or more agree (a bookcase's), every other point takes their median, not the prior;
    never past the object's far side (``to_far_side``: a lamp's pole)."""
    thickness = np.full(len(points), prior)
    if free_space is None:
        return to_far_side(points, normals, thickness)
    boards = np.zeros(len(points), dtype=bool)
    measured_all = []
    for mask, measured in measured_boards(points, normals, prior, free_space):
        thickness[mask] = measured
        boards |= mask
        measured_all.append(measured)
    if len(measured_all) >= SHARED_BOARDS and np.ptp(measured_all) <= SHARED_SPREAD:
        thickness[~boards] = float(np.median(measured_all))  # a bookcase: its back and sides are of its boards
    return to_far_side(points, normals, thickness)


def to_far_side(points: np.ndarray, normals: np.ndarray, thickness: np.ndarray) -> np.ndarray:
    """(n,) m: the material behind each point (n, 3; normals (n, 3)), ``thickness`` (n,) m, but only as deep as the
    object's far side where that is ``FAR_SIDE_THINNER`` or more nearer: a point facing the other way straight
    behind it (within ``FAR_SIDE_ACROSS`` of the line, looked for every ``FAR_SIDE_STEP`` along it among the points
    thinned to ``FAR_SIDE_SPACING``). A 3 cm lamp pole would take a seat's 4 cm behind each side and come out twice
    or three times as thick; a seat seen from above only, with nothing under it, keeps its 4 cm."""
    thickness = np.asarray(thickness, dtype=np.float64).copy()
    if len(points) == 0:
        return thickness
    sub = thin_index(points, FAR_SIDE_SPACING)
    grid = FacingGrid(points[sub], normals[sub], FAR_SIDE_ACROSS)
    depths = np.arange(FAR_SIDE_STEP, float(thickness.max()) + 1e-9, FAR_SIDE_STEP)
    far = _far_behind(np.ascontiguousarray(points, dtype=np.float64), np.ascontiguousarray(normals, dtype=np.float64),
                      thickness, depths, grid.points, grid.normals, grid.starts, grid.lo, grid.shape, grid.cell,
                      FAR_SIDE_ACROSS * FAR_SIDE_ACROSS)  # fmt: skip
    return np.where(far <= thickness - FAR_SIDE_THINNER, far, thickness)


@numba.njit(cache=True, nogil=True)
def _far_behind(points, normals, thickness, depths, near, near_normals, starts, lo, shape, cell, reach2
                ):  # pragma: no cover  # fmt: skip
    """(n,) m per point: at the first of ``depths`` (up to its ``thickness`` + 1e-9) straight behind it where any of
    the ``FAR_SIDE_NEAREST`` nearest ``near`` points (sorted into ``cell`` m cells, ``FacingGrid``; squared distance
    under ``reach2``) faces the other way (``FAR_SIDE_FACING``) more than 5 mm behind it, the nearest such one's
    depth along its inward normal; inf where none. As a k-d tree queried depth by depth for the nearest eight."""
    n = points.shape[0]
    far = np.full(n, np.inf)
    best_d = np.empty(FAR_SIDE_NEAREST)
    best_j = np.empty(FAR_SIDE_NEAREST, dtype=np.int64)
    for i in range(n):
        nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
        for depth in depths:
            if not depth <= thickness[i] + 1e-9:
                break
            qx, qy, qz = points[i, 0] - depth * nx, points[i, 1] - depth * ny, points[i, 2] - depth * nz
            count = nearest_k(qx, qy, qz, near, starts, lo, shape, cell, reach2, best_d, best_j)
            found = np.inf
            for k in range(count):
                j = best_j[k]
                sx, sy, sz = near[j, 0] - points[i, 0], near[j, 1] - points[i, 1], near[j, 2] - points[i, 2]
                # numpy's einsum order over the three components: (x + z) + y
                along = -((sx * nx + sz * nz) + sy * ny)
                facing = (near_normals[j, 0] * nx + near_normals[j, 2] * nz) + near_normals[j, 1] * ny
                if facing < FAR_SIDE_FACING and along > 0.005 and along < found:
                    found = along
            if found < np.inf:
                far[i] = found
                break
    return far


def measured_boards(points: np.ndarray, normals: np.ndarray, prior: float, free_space: FreeSpace,
                    onto_frames: bool = False) -> list[tuple[np.ndarray, float]]:  # fmt: skip
    """(member mask (n,), thickness m) of each board top among the points (n, 3; normals (n, 3); ``board_tops``)
    whose edges the depth frames saw (``edge_thickness``) within ``MEASURED`` of the ``prior`` thickness: below
    the fused top (the material behind the fused surface, as ``part_thickness`` takes it), or with ``onto_frames``
    below where the frames saw the top (``seen_plane``; a board assembly's faces are put there)."""
    tops = board_tops(points, normals)
    if onto_frames:  # each top where the frames saw it; the others moved as far as those were (the fusion's bias)
        seen = [seen_plane(free_space, 1, 1, top, np.array([lo[0], 0, lo[1]]), np.array([hi[0], 0, hi[1]]))
                for _, top, lo, hi in tops]  # fmt: skip
        moves = [at - top for at, (_, top, _, _) in zip(seen, tops, strict=True) if at is not None]
        move = float(np.median(moves)) if moves else 0.0
        tops = [(mask, top + move if at is None else at, lo, hi)
                for at, (mask, top, lo, hi) in zip(seen, tops, strict=True)]  # fmt: skip
    out = []
    for mask, top, lo, hi in tops:
        measured = edge_thickness(free_space, top, lo, hi)
        if measured is not None and MEASURED[0] * prior <= measured <= MEASURED[1] * prior:
            out.append((mask, measured))
    return out


def board_thickness(points: np.ndarray, normals: np.ndarray, prior: float, free_space: FreeSpace) -> float:
    """How thick the boards of an object built of one board are (m): the median of its ``measured_boards`` (from
    where the frames saw their tops), the ``prior`` where none was measured."""
    measured = [m for _, m in measured_boards(points, normals, prior, free_space, onto_frames=True)]
    return float(np.median(measured)) if measured else prior
