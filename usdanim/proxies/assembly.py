"""Board assemblies: an object built of flat boards (a bookcase: two sides, a back, its shelves) as the union of one
box per board, each as thick as the boards are, where its surface was scanned and on through the unseen space to
the board it meets. Voxels of 5 cm cannot hold 2.5 cm boards: a bookcase's voxel proxy fills its open shelves
and thickens its boards; one box per board keeps both.

Object's own frame throughout (its sides along x and z, ``+Y`` up; ``grid.object_yaw``), metres."""

from __future__ import annotations

from dataclasses import dataclass

import manifold3d as m3
import numpy as np

from .board_faces import (
    BAND,
    SPACING,
    Face,
    faces,
)
from .boards import seen_plane
from .free_space import FreeSpace
from .voxel_fill import thin_index

THICKENED = 0.04  # m: TSDF fusion puts the far face of a thin board up to this much too far behind its near one
JOIN = 0.03  # m: a board's end reaches the board it meets when it stops this short of it, seen or not
UNSEEN = 0.2  # a board reaches on to the board it meets when under this share of the gap was seen through
SEEN_MARGIN = 0.03  # m: seen through = half the frames that have the point in view saw more than this past it
# a board seen by its front edge only (the top board above the cameras, one at their height seen edge-on): the depth
# frames' profile up the object's open side (``edge_boards``)
EDGE_STEP = 0.005  # m: height step of the profile
EDGE_COLUMNS = 16  # sample columns across the side
EDGE_CORNER = 0.05  # m: no columns this near the side's ends (the side panels' edges)
EDGE_ON = 0.015  # m: a frame saw the edge where it saw a surface within this of the side's plane
EDGE_PAST = 0.05  # m: and past it where it saw this much farther
EDGE_FRAMES = 2  # frames that face and see a sample, at least
EDGE_BOUND = 0.02  # m: the open space above and below an edge begins within this of it (rows between: mixed)
EDGE_HEIGHT = (0.01, 0.06)  # m: how tall a board's edge is (taller: a panel, a drawer front)
MIN_COVER = 0.85  # share of the object's points within COVER_DISTANCE of its boards, at least
COVER_DISTANCE = 0.02  # m
MAX_SEEN_THROUGH = 0.1  # share of the boards' volume that the depth frames saw through, at most
MAX_SEEN_THROUGH_BOARD = 0.3  # of one board's: more, and it is dropped


@dataclass
class Board:
    """A box (``lo``, ``hi`` (3,) corners) across ``axis``, from the ``face`` it was seen by."""

    axis: int
    lo: np.ndarray
    hi: np.ndarray
    face: Face


def _overlap(a_lo: float, a_hi: float, b_lo: float, b_hi: float) -> float:
    return max(0.0, min(a_hi, b_hi) - max(a_lo, b_lo))


def boards(found: list[Face], thickness: float, free_space: FreeSpace | None = None) -> list[Board]:
    """One box per board: behind each face (largest first) ``thickness`` deep, over its extent. A face is an
    existing board's, and widens it, where it lies on that board's far side (facing the other way, at most
    ``THICKENED`` more than a thickness behind its face, over half of the smaller one's area or of its span along
    one side: fused surfaces of a thin board seen from both sides lie 0-4 cm too far apart, so the board keeps the
    face with more points and the thickness, not the gap between its faces, unless only the other one was where the
    depth frames saw it (``onto_frames``: an inner face mirrored from the other side panel, 1.6 cm off, where the
    frames saw the outer one), then that one), or is a fainter copy of its face (facing its way, within
    ``2 BAND``, over half of the smaller one), or lies in its plane (within ``BAND``) beside it, the gap between them
    under ``2 JOIN`` or unseen (``_unseen``): the back of a bookcase, seen between its shelves."""
    out: list[Board] = []
    for face in found:
        a = face.axis
        others = [b for b in range(3) if b != a]
        behind = face.offset - thickness if face.sign > 0 else face.offset
        lo, hi = face.lo.copy(), face.hi.copy()
        lo[a], hi[a] = behind, behind + thickness
        mine = next((b for b in out if _same_board(b, face, lo, hi, thickness, free_space)), None)
        if mine is None:
            out.append(Board(a, lo, hi, face))
            continue
        mine.lo[others] = np.minimum(mine.lo[others], face.lo[others])
        mine.hi[others] = np.maximum(mine.hi[others], face.hi[others])
        if face.seen and not mine.face.seen and face.sign != mine.face.sign:
            mine.face = face  # its other side, which the frames saw: the board goes behind that one
            mine.lo[a], mine.hi[a] = lo[a], hi[a]
    return out


def _overlapping(board: Board, face: Face, across_one: bool = False) -> bool:
    """Whether the face's extent and the board's overlap over half the smaller one's area; with ``across_one``, or
    overlap at all and over half the smaller one's span along one of the two axes: a side panel's outer face that
    the frames saw only in a strip along its front edge, and its inner face above it."""
    others = [b for b in range(3) if b != face.axis]
    spans = [_overlap(face.lo[b], face.hi[b], board.lo[b], board.hi[b]) for b in others]
    smaller = min(np.prod(face.hi[others] - face.lo[others]), np.prod(board.hi[others] - board.lo[others]))
    if np.prod(spans) > 0.5 * smaller:
        return True
    if not across_one or min(spans) <= 0:
        return False
    sizes = [min(face.hi[b] - face.lo[b], board.hi[b] - board.lo[b]) for b in others]
    return bool(max(span / max(size, 1e-9) for span, size in zip(spans, sizes, strict=True)) >= 0.5)


def _same_board(board: Board, face: Face, lo: np.ndarray, hi: np.ndarray, thickness: float,
                free_space: FreeSpace | None) -> bool:  # fmt: skip
    """Whether ``face`` (its board would be ``lo``-``hi``) is ``board``'s other side or more of it (``boards``)."""
    a = face.axis
    if board.axis != a:
        return False
    others = [b for b in range(3) if b != a]
    if board.face.sign != face.sign:
        depth = board.face.sign * (board.face.offset - face.offset)  # how far behind the board's face
        return -BAND <= depth <= thickness + THICKENED and _overlapping(board, face, across_one=True)
    if abs(board.face.offset - face.offset) > 2 * BAND:
        return False
    if abs(board.face.offset - face.offset) > BAND:  # a second, fainter copy of a face a centimetre off
        return _overlapping(board, face)
    gaps = [max(face.lo[b] - board.hi[b], board.lo[b] - face.hi[b]) for b in others]
    if max(gaps) <= 0:
        return True  # they overlap
    if min(gaps) > 0:
        return False  # diagonal to each other: not one board
    b = others[int(np.argmax(gaps))]
    c = 3 - a - b
    if _overlap(face.lo[c], face.hi[c], board.lo[c], board.hi[c]) < 0.5 * min(face.hi[c] - face.lo[c],
                                                                            board.hi[c] - board.lo[c]):  # fmt: skip
        return False
    if max(gaps) <= 2 * JOIN:
        return True
    between_lo, between_hi = np.minimum(lo, board.lo), np.maximum(hi, board.hi)
    between_lo[b], between_hi[b] = min(face.hi[b], board.hi[b]), max(face.lo[b], board.lo[b])
    between_lo[c], between_hi[c] = max(face.lo[c], board.lo[c]), min(face.hi[c], board.hi[c])
    between_lo[a], between_hi[a] = lo[a], hi[a]
    return _unseen(between_lo, between_hi, free_space)


def _structure(blockers: list[tuple[np.ndarray, float]], cos: float = 0.995) -> list[tuple[int, int, float]]:
    """The blockers (floor, walls: unit normal (3,) into the room, offset) square with the object's axes, as
    (axis, sign of the normal along it, position along the axis)."""
    out = []
    for normal, offset in blockers:
        axis = int(np.argmax(np.abs(normal)))
        if abs(normal[axis]) >= cos:
            sign = 1 if normal[axis] > 0 else -1
            out.append((axis, sign, float(sign * offset)))
    return out


def _unseen(lo: np.ndarray, hi: np.ndarray, free_space: FreeSpace | None, step: float = 0.02) -> bool:
    """Whether under ``UNSEEN`` of the box ``lo``-``hi`` (3,) was seen through (half the frames that have it in view
    or more saw ``SEEN_MARGIN`` past it: ``FreeSpace.seen_past_share``): samples on a ``step`` grid, at most 4000."""
    if free_space is None:
        return False
    axes = [np.arange(lo[k] + 0.5 * min(step, hi[k] - lo[k]), hi[k], step) for k in range(3)]
    if any(len(a) == 0 for a in axes):
        return True
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    grid = grid[:: max(1, len(grid) // 4000)]
    return bool(np.mean(free_space.seen_past_share(grid, SEEN_MARGIN) >= 0.5) < UNSEEN)


def join(found: list[Board], structure: list[tuple[int, int, float]], free_space: FreeSpace | None,
         extent: np.ndarray) -> None:  # fmt: skip
    """Each board's ends (in place) reach on through the nearest board across them that spans them (a shelf to the
    sides and the back it stands between), or to the floor or a wall (``_structure``), where the gap is under
    ``JOIN`` or unseen (``_unseen``): only the front of a shelf board in the lower half is in view, the back of it
    hidden by the board above. Ends within ``JOIN`` of the object's ``extent`` ((2, 3): its points' 1 and 99th
    percentile) go to it, and none goes past it by more."""
    for _ in range(2):  # a board lengthened may now span another's end
        for board in found:
            a = board.axis
            for b in (k for k in range(3) if k != a):
                c = 3 - a - b
                for end in (0, 1):
                    _join_end(board, b, c, end, found, structure, free_space, extent)


def _join_end(board: Board, b: int, c: int, end: int, found: list[Board], structure: list[tuple[int, int, float]],
              free_space: FreeSpace | None, extent: np.ndarray) -> None:  # fmt: skip
    """``join`` for one end (0: low, 1: high) of a board along axis ``b`` (``c``: the third axis)."""
    a, out = board.axis, 1 if end else -1
    at = board.hi[b] if end else board.lo[b]
    targets = []  # (gap, where the end goes)
    for other in found:
        if other is board or other.axis != b:
            continue
        if _overlap(board.lo[c], board.hi[c], other.lo[c], other.hi[c]) < 0.5 * (board.hi[c] - board.lo[c]):
            continue
        if _overlap(board.lo[a], board.hi[a], other.lo[a] - JOIN, other.hi[a] + JOIN) < board.hi[a] - board.lo[a]:
            continue
        near, far = (other.lo[b], other.hi[b]) if end else (other.hi[b], other.lo[b])
        if out * (far - at) <= 0:
            continue  # it does not reach past this end
        targets.append((max(0.0, out * (near - at)), far))
    for axis, sign, position in structure:
        if axis == b and sign == -out and out * (position - at) > 0:
            targets.append((out * (position - at), position))  # the floor or a wall this end faces
    edge = float(extent[end, b])
    if 0 < out * (edge - at) <= JOIN:
        targets.append((out * (edge - at), edge))
    # never past the object's extent: along a wall, a board's strip within SEEN_MARGIN of it is never seen past
    targets = [(gap, to) for gap, to in targets if out * (to - edge) <= JOIN]
    if not targets:
        return
    gap, to = min(targets, key=lambda t: t[0])
    if gap > JOIN:
        lo, hi = board.lo.copy(), board.hi.copy()
        if end:
            lo[b], hi[b] = at, at + gap
        else:
            lo[b], hi[b] = at - gap, at
        if not _unseen(lo, hi, free_space):
            return
    if end:
        board.hi[b] = max(board.hi[b], to)
    else:
        board.lo[b] = min(board.lo[b], to)


def edge_boards(found: list[Board], free_space: FreeSpace | None, extent: np.ndarray) -> list[Board]:
    """The horizontal boards that only the depth frames saw, by their edge on an open side of the object (one with
    no upright board across it): up that side's plane (``extent`` (2, 3): the object's low and high corner), per
    ``EDGE_STEP`` of height, the share of ``EDGE_COLUMNS`` columns where the frames facing it saw a surface on the
    plane (``EDGE_ON``; ``FreeSpace.surface_offsets``) among those they saw; each run of rows where half or more
    did, ``EDGE_HEIGHT`` tall, with rows seen past within ``EDGE_BOUND`` above and below it (``EDGE_PAST``), and
    no board found there, is a board's edge: a board that tall, as wide and as deep as the others. The fused mesh
    loses such edges (a 2.5 cm top board at 1.8 m that a few frames saw); the raw depth keeps them."""
    horizontal = [b for b in found if b.axis == 1]
    if free_space is None or not horizontal:
        return []
    out: list[Board] = []
    for b in (0, 2):
        c = 2 - b
        across_lo = float(np.median([h.lo[c] for h in horizontal]))
        across_hi = float(np.median([h.hi[c] for h in horizontal]))
        if across_hi - across_lo < 2 * EDGE_CORNER + 0.05:
            continue
        for end in (0, 1):
            plane = float(extent[end, b])
            if any(u.axis == b and abs((u.hi[b] if end else u.lo[b]) - plane) < 0.05 for u in found):
                continue  # a back or a side panel closes this side
            out.extend(_edge_runs(found, free_space, extent, b, c, end, plane, (across_lo, across_hi)))
    return out


def _edge_runs(found: list[Board], free_space: FreeSpace, extent: np.ndarray, b: int, c: int, end: int,
               plane: float, across: tuple[float, float]) -> list[Board]:  # fmt: skip
    """``edge_boards`` on the side at ``plane`` along axis ``b`` (``end`` 1: the high side), ``across`` it along
    ``c``."""
    heights = np.arange(extent[0, 1] + 0.5 * EDGE_STEP, extent[1, 1] + 0.15, EDGE_STEP)
    columns = np.linspace(across[0] + EDGE_CORNER, across[1] - EDGE_CORNER, EDGE_COLUMNS)
    points = np.zeros((len(heights), len(columns), 3))
    points[..., b], points[..., c], points[..., 1] = plane, columns[None, :], heights[:, None]
    outward = np.zeros_like(points)
    outward[..., b] = 1.0 if end else -1.0
    offset, count = free_space.surface_offsets(points.reshape(-1, 3), outward.reshape(-1, 3), at_silhouettes=True)
    offset, count = offset.reshape(len(heights), -1), count.reshape(len(heights), -1)
    seen = (count >= EDGE_FRAMES) & np.isfinite(offset)
    near = seen & (np.abs(np.nan_to_num(offset)) < 0.04)
    if near.sum() < EDGE_COLUMNS:
        return []
    at = float(np.median(offset[near]))  # the edges' plane: boards set back a little from the side's
    rows = seen.sum(axis=1)
    valid = rows >= max(3, EDGE_COLUMNS // 4)
    on = np.where(valid, (seen & (np.abs(np.nan_to_num(offset) - at) < EDGE_ON)).sum(axis=1) / np.maximum(rows, 1), 0)
    past = np.where(valid, (seen & (np.nan_to_num(offset) > at + EDGE_PAST)).sum(axis=1) / np.maximum(rows, 1), 0)
    out = []
    depth = float(np.median([h.hi[b] - h.lo[b] for h in found if h.axis == 1]))  # an edge's board: as deep as these
    index = np.nonzero(valid)[0]  # rows too few columns are seen in (hidden behind a board in front) do not count
    edge = on[index] >= 0.5
    for k in np.nonzero(edge & ~np.concatenate([[False], edge[:-1]]))[0]:
        stop = k
        while stop + 1 < len(edge) and edge[stop + 1]:
            stop += 1
        reach = int(round(EDGE_BOUND / EDGE_STEP))
        below, above = past[index[max(0, k - reach) : k]], past[index[stop + 1 : stop + 1 + reach]]
        if not (below >= 0.5).any() or not (above >= 0.5).any():
            continue  # not bounded by open space just above and below (the rows between mixed): a panel
        start, stop = index[k], index[stop]
        y0, y1 = heights[start] - 0.5 * EDGE_STEP, heights[stop] + 0.5 * EDGE_STEP
        if not EDGE_HEIGHT[0] <= y1 - y0 <= EDGE_HEIGHT[1]:
            continue
        if any(h.axis == 1 and _overlap(h.lo[1], h.hi[1], y0, y1) > 0.3 * (y1 - y0) for h in found):
            continue  # a board the mesh has
        lo, hi = np.zeros(3), np.zeros(3)
        front = plane + (at if end else -at)
        lo[b], hi[b] = (front - depth, front) if end else (front, front + depth)
        lo[c], hi[c] = across
        lo[1], hi[1] = y0, y1
        out.append(Board(1, lo, hi, Face(1, 1, float(y1), lo.copy(), hi.copy(), 0)))
    return out


def _box_distance(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(n,) m: how far each point (n, 3) lies outside the box ``lo``-``hi`` (0 inside)."""
    return np.linalg.norm(np.maximum(np.maximum(lo - points, points - hi), 0.0), axis=1)


def covered(found: list[Board], points: np.ndarray) -> float:
    """The share of the object's points (n, 3) within ``COVER_DISTANCE`` of a board."""
    if not found:
        return 0.0
    distance = np.min([_box_distance(points, b.lo, b.hi) for b in found], axis=0)
    return float(np.mean(distance <= COVER_DISTANCE))


def seen_through(board: Board, free_space: FreeSpace | None) -> tuple[int, int]:
    """(samples the depth frames saw through, samples) of the board's volume, on a 2 cm grid through its middle:
    seen through where half the frames having a sample in view saw ``SEEN_MARGIN`` past it."""
    axes = [np.arange(board.lo[k] + 0.01, board.hi[k], 0.02) for k in range(3)]
    axes[board.axis] = np.array([0.5 * (board.lo[board.axis] + board.hi[board.axis])])
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    if free_space is None or len(grid) == 0:
        return 0, len(grid)
    return int(np.count_nonzero(free_space.seen_past_share(grid, SEEN_MARGIN) >= 0.5)), len(grid)


def solid(found: list[Board]) -> m3.Manifold:
    """The union of the boards (one manifold)."""
    cubes = [m3.Manifold.cube((b.hi - b.lo).tolist()).translate(b.lo.tolist()) for b in found]
    return m3.Manifold.batch_boolean(cubes, m3.OpType.Add)


def board_assembly(points: np.ndarray, normals: np.ndarray, thickness: float,
                   blockers: list[tuple[np.ndarray, float]],
                   free_space: FreeSpace | None) -> tuple[m3.Manifold, int] | None:  # fmt: skip
    """The object's points (n, 3; normals (n, 3); thinned to ``SPACING``) as boards ``thickness`` thick: one per
    face (``faces``, ``boards``), their ends on to the boards they meet (``join``), those only the depth frames saw
    by their edges (``edge_boards``); a board that the frames saw through over ``MAX_SEEN_THROUGH_BOARD`` of it goes
    (``seen_through``). If they account for the object (``MIN_COVER`` of its points near them, ``covered``; under
    ``MAX_SEEN_THROUGH`` of their volume seen through): (their union, how many); else None. ``blockers``: floor and
    walls (unit normal into the room, offset), which no face on them makes a board and which boards reach to."""
    index = thin_index(points, SPACING)
    p, n = points[index], normals[index]
    structure = _structure(blockers)
    found = [f for f in faces(p, n) if not _on_structure(f, structure)]
    if free_space is not None:
        onto_frames(found, free_space)
    made = boards(found, thickness, free_space)
    extent = np.percentile(p, [1, 99], axis=0)
    join(made, structure, free_space, extent)
    extra = edge_boards(made, free_space, extent)
    if extra:
        made += extra
        extent = extent.copy()  # up to the boards only the frames saw: a back reaches the top board they found
        extent[0, 1] = min(extent[0, 1], min(b.lo[1] for b in extra))
        extent[1, 1] = max(extent[1, 1], max(b.hi[1] for b in extra))
        join(made, structure, free_space, extent)
    kept = []  # (board, samples seen through, samples)
    for board in made:
        through, samples = seen_through(board, free_space)
        if free_space is None or (samples > 0 and through / samples <= MAX_SEEN_THROUGH_BOARD):
            kept.append((board, through, samples))
    made = [board for board, _, _ in kept]
    samples = sum(s for _, _, s in kept)
    share = 0.0 if free_space is None else (sum(t for _, t, _ in kept) / samples if samples else 1.0)
    if covered(made, p) < MIN_COVER or share > MAX_SEEN_THROUGH:
        return None
    return solid(made), len(made)


def onto_frames(found: list[Face], free_space: FreeSpace) -> None:
    """Each face (in place) where the depth frames saw it (``boards.seen_plane``), not where the fusion put it; one
    they did not see (a top above the cameras or seen at too grazing an angle), as far as the median of the faces
    facing its way that they saw (at least two): the fusion's bias, a few millimetres down for thin boards' tops."""
    moves: dict[tuple[int, int], list[float]] = {}
    unseen = []
    for face in found:
        at = seen_plane(free_space, face.axis, face.sign, face.offset, face.lo, face.hi)
        if at is None:
            unseen.append(face)
            continue
        moves.setdefault((face.axis, face.sign), []).append(at - face.offset)
        face.offset, face.seen = at, True
    for face in unseen:
        seen = moves.get((face.axis, face.sign), [])
        if len(seen) >= 2:
            face.offset += float(np.median(seen))


def _on_structure(face: Face, structure: list[tuple[int, int, float]]) -> bool:
    """A face on the floor or a wall (facing the room, within 2 cm of its plane): the room's, not a board's."""
    return any(axis == face.axis and sign == face.sign and abs(face.offset - position) < 0.02
               for axis, sign, position in structure)  # fmt: skip
