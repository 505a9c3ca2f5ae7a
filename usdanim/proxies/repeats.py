"""Repeated objects: what no depth frame saw of one instance another instance of the same label shows. The chairs
round a table are one design; one on the far side of the table has its back in the frames and its seat and legs
behind the table top in every one, while a chair on the near side is seen whole. The partial one's points are
registered onto the whole one's proxy (a turn about the vertical and a shift), and that proxy, brought back onto
it, is its proxy. Stage frame (``+Y`` up, the floor at y = 0), metres."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.fft import irfftn, next_fast_len, rfftn
from scipy.spatial import cKDTree

from ..geometry import TriMesh
from .facing_pairs import FacingGrid
from .free_space import FreeSpace
from .grid import _yaw_matrix
from .object_proxy import Proxy, sample_faces, with_twin
from .point_grid import PointGrid
from .voxel_fill import main_cluster, resting_on, thin_index

CELL = 0.02  # m: the registration's grid, and the spacing the points are thinned to
TURNS = np.radians(np.arange(0.0, 360.0, 5.0))  # coarse turns tried; the fine turn is the refinement's
DISTINCT = np.radians(20)  # coarse placements whose turns differ by this much are refined each
CANDIDATES = 4  # distinct coarse placements refined
ITERATIONS = 20  # of the refinement (point-to-point ICP, a turn about +Y and a shift)
# rad and m: a refinement step turning and moving less than this ends it. At 1e-5 most refinements crawled on at
# 0.1 mm a step to their 20th (1,278 steps on the 236-frame room's twins; 846 at this): the proxies 3.62 -> 3.30 s on
# two threads, every proxy harness IoU the same to 1e-4. Looser, a placement slid back along a chair's back stops
# short (``test_proxies``: 4.7 mm off at 1e-5, 5.4 at this, 12 at 1e-3)
TOLERANCE = 3e-4
REACH = 0.05  # m: pairs farther apart than this are left out of a refinement step
JOG = 0.05  # m: how far ``unstuck`` moves a refined placement each way to try it again
JOGS = [np.array(d) for d in ([JOG, 0.0, 0.0], [-JOG, 0.0, 0.0], [0.0, 0.0, JOG], [0.0, 0.0, -JOG])]
JOG_ROUNDS = 3  # of ``unstuck``, at most
PLANE_ITERATIONS = 30  # of its second stage, point-to-plane
PLANE_REACH = 0.03  # m: the same for that stage
PLANE_TOLERANCE = 1e-6  # rad and m: its ``TOLERANCE`` (it refines only the chosen placement)
NEAR = 0.02  # m: a registered point this close to the other instance, facing its way, lies on it
# of the partial instance's points on the registered whole one, at least: a chair seen only between the table's
# legs and over its top lays not much more than this on the chair seen whole; what keeps a wrong twin out is what
# the frames saw through and SCORE_MARGIN, not a high share
MIN_SHARE = 0.65
MAX_SEEN_THROUGH = 0.3  # share of the whole one's surface, brought over, that the partial one's frames saw through
SCORE_MARGIN = 0.1  # twins whose placement scores this much under the best one's are not chosen (``twin_placement``)
ON_FLOOR = 0.05  # m: an instance whose lowest point is this near the floor stands on it, and so does its twin
# what the frames saw of the object itself: the space PROBES m out from its seen surface, where they saw it empty,
# a twin brought over may fill only this share of (a wardrobe, also a cabinet, brought onto a nightstand fills the
# space over its top)
PROBES = (0.025, 0.075)
MAX_PROBES_FILLED = 0.1


@dataclass(frozen=True)
class Placement:
    """Where one instance's points go on another's: ``p ↦ turn_matrix(turn) @ p + shift``. share: of the points
    that land within ``NEAR`` of the other's."""

    turn: float
    shift: np.ndarray
    share: float


@dataclass(frozen=True)
class Surface:
    """A proxy's surface as ``twin_placement`` registers onto it (``proxy_surface``): points (m, 3) thinned to
    ``CELL``, their normals (m, 3), their k-d tree and their ``FacingGrid`` (for pairs within ``REACH``), and the
    height (m) of the lowest point before thinning. Made once per proxy, not once per object it is tried on."""

    points: np.ndarray
    normals: np.ndarray
    tree: cKDTree
    grid: FacingGrid
    lowest: float


def main_part(points: np.ndarray, normals: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """An instance's points (n, 3) and normals (n, 3) without what it stands on (``voxel_fill.resting_on``) and
    without stray faces away from its main part (``voxel_fill.main_cluster`` on ``voxel`` cells): what is
    registered onto its twins."""
    keep = ~resting_on(points, normals)
    points, normals = points[keep], normals[keep]
    if len(points) == 0:
        return points, normals
    main = main_cluster(np.floor(points / voxel).astype(np.int64))
    return points[main], normals[main]


def turn_matrix(turn: float) -> np.ndarray:
    """(3, 3): the turn about +Y by ``turn`` radians, from +X towards +Z (``grid._yaw_matrix`` turns the other
    way, heading ``theta`` to 0)."""
    return _yaw_matrix(-turn)


Occupancy = tuple[np.ndarray, np.ndarray]  # ``_occupancy``: (counts per cell, the lowest cell's index (3,))


def _occupancy(points: np.ndarray) -> Occupancy:
    """(the ``CELL`` grid's count of points per cell, float32; its lowest cell's index (3,))."""
    ijk = np.floor(points / CELL).astype(np.int64)
    lo = ijk.min(axis=0)
    grid = np.zeros(tuple(ijk.max(axis=0) - lo + 1), dtype=np.float32)
    np.add.at(grid, tuple((ijk - lo).T), 1.0)
    return grid, lo


def turned_occupancies(source: np.ndarray) -> list[Occupancy]:
    """``_occupancy`` of the points ``source`` (n, 3) turned by each of ``TURNS``: what ``coarse_placements``
    correlates, the same for every target it is tried on."""
    return [_occupancy(source @ turn_matrix(turn).T) for turn in TURNS]


def coarse_placements(turned: list[Occupancy], target: np.ndarray, level: bool) -> list[tuple[float, np.ndarray]]:
    """The best placements (turn, shift (3,)) of a source, given as ``turned_occupancies(source)`` (once per source,
    whatever target it is tried on), on ``target`` (m, 3), one per ``DISTINCT`` turn, at most ``CANDIDATES``, best
    first: for each of ``TURNS``, the shift on the ``CELL`` grid that lands the most of the source's points in or
    beside (26-neighbourhood) a target cell (a correlation, by FFT). ``level``: no shift up or down (both stand on
    the floor)."""
    near, near_lo = _occupancy(target)
    near = ndimage.binary_dilation(near > 0, np.ones((3, 3, 3))).astype(np.float32)
    # one transform of the target for every turn: each correlation at a common size that none wraps round
    size = [next_fast_len(n + max(g.shape[a] for g, _ in turned) - 1, real=True) for a, n in enumerate(near.shape)]
    # level: one height shift per turn, so the correlation is a sum over heights of 2-D ones (each source height
    # onto the target's height it lands on), at half the cost of the 3-D one and the same counts
    flat = (size[0], size[2])
    near_f = rfftn(near, flat, axes=(0, 2)) if level else rfftn(near, size)
    scored = []
    for turn, (grid, lo) in zip(TURNS, turned, strict=True):
        full = tuple(np.array(near.shape) + grid.shape - 1)
        if level:  # the vertical shift that keeps heights, cell i + lo onto i + lo
            k1 = lo[1] - near_lo[1] + grid.shape[1] - 1
            on = np.arange(grid.shape[1]) + k1 - grid.shape[1] + 1  # the target height of each source height
            inside = (on >= 0) & (on < near.shape[1])
            if not inside.any():
                continue
            grid_f = rfftn(grid[::-1, inside, ::-1], flat, axes=(0, 2))  # [k]: source cell i onto i + k - s + 1
            plane = irfftn(np.einsum("ajb,ajb->ab", near_f[:, on[inside], :], grid_f), flat)
            counts = np.rint(plane[: full[0], : full[2]])  # counts, so ties fall to the first
            k0, k2 = np.unravel_index(int(np.argmax(counts)), counts.shape)
            k, best = np.array([k0, k1, k2]), counts[k0, k2]
        else:
            product = near_f * rfftn(grid[::-1, ::-1, ::-1], size)  # [k]: source cell i onto target i + k - s + 1
            hits = np.rint(irfftn(product, size)[tuple(slice(0, n) for n in full)])
            k = np.array(np.unravel_index(int(np.argmax(hits)), hits.shape))
            best = hits[tuple(k)]
        shift = (k - (np.array(grid.shape) - 1) + near_lo - lo) * CELL
        scored.append((float(best), float(turn), shift.astype(np.float64)))
    scored.sort(key=lambda s: -s[0])
    chosen: list[tuple[float, np.ndarray]] = []
    for _, turn, shift in scored:
        if all(abs(np.angle(np.exp(1j * (turn - t)))) >= DISTINCT for t, _ in chosen):
            chosen.append((turn, shift))
        if len(chosen) == CANDIDATES:
            break
    return chosen


def refine(source: np.ndarray, source_normals: np.ndarray, target: np.ndarray, target_normals: np.ndarray,
           grid: FacingGrid, turn: float, shift: np.ndarray, level: bool) -> Placement:  # fmt: skip
    """Point-to-point ICP from (``turn``, ``shift``): each step pairs the source points (n, 3) with target points
    (``grid``) within ``REACH`` facing their way (``FacingGrid.pairs``) and takes the turn about +Y and the shift
    that best lay the pairs on each other (no vertical shift change when ``level``); its share: of the source points
    with a target point facing their way within ``NEAR``."""

    def step(p: np.ndarray, q: np.ndarray, _: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        ca, cb = p.mean(axis=0), q.mean(axis=0)
        if level:
            cb[1] = ca[1]
        da, db = p - ca, q - cb
        turn = float(np.arctan2(np.sum(da[:, 0] * db[:, 2] - da[:, 2] * db[:, 0]),
                                np.sum(da[:, 0] * db[:, 0] + da[:, 2] * db[:, 2])))  # fmt: skip
        return turn, ca, cb - ca

    turn, shift = _iterate(source, source_normals, target, target_normals, grid, turn, shift, REACH, ITERATIONS,
                           step, TOLERANCE)  # fmt: skip
    return _placement(source, source_normals, grid, turn, shift)


def unstuck(source: np.ndarray, source_normals: np.ndarray, target: np.ndarray, target_normals: np.ndarray,
            grid: FacingGrid, placed: Placement, level: bool) -> Placement:  # fmt: skip
    """A ``refine``d placement ``refine``d again from it moved ``JOG`` m each way along X and Z, while that lays
    more of the source's points on the target (at most ``JOG_ROUNDS`` times): a chair's back, 44 cm wide, slid
    10 cm along another's still lays most of its points on it, and point-to-point steps reaching ``REACH`` do not
    slide it back; a jog does, and then nearly all its points lie on the other."""
    for _ in range(JOG_ROUNDS):
        tries = [refine(source, source_normals, target, target_normals, grid, placed.turn, placed.shift + jog, level)
                 for jog in JOGS]  # fmt: skip
        best = max(tries, key=lambda p: p.share)
        if best.share <= placed.share + 1e-9:
            break
        placed = best
    return placed


def _iterate(source: np.ndarray, source_normals: np.ndarray, target: np.ndarray, target_normals: np.ndarray,
             grid: FacingGrid, turn: float, shift: np.ndarray, reach: float, iterations: int,
             step: Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[float, np.ndarray, np.ndarray]],
             tolerance: float) -> tuple[float, np.ndarray]:  # fmt: skip
    """The ICP loop of ``refine`` and ``onto_planes``: each of at most ``iterations`` steps pairs the moved source
    points with target points within ``reach`` facing their way (``FacingGrid.pairs``), and ``step`` (paired source
    points, their target points, those points' normals → (turn, centre (3,), move (3,))) says how far to turn them
    about +Y round ``centre`` and move them; done when both are under ``tolerance``. (turn, shift (3,))."""
    shift = np.array(shift, dtype=np.float64)
    for _ in range(iterations):
        rotation = turn_matrix(turn)
        moved = source @ rotation.T + shift
        ok, j = grid.pairs(moved, source_normals @ rotation.T, reach)
        if ok.sum() < 10:
            break
        turned, centre, move = step(moved[ok], target[j[ok]], target_normals[j[ok]])
        turn, shift = turn + turned, turn_matrix(turned) @ (shift - centre) + centre + move
        if abs(turned) < tolerance and np.linalg.norm(move) < tolerance:
            break
    return turn, shift


def _placement(source: np.ndarray, source_normals: np.ndarray, grid: FacingGrid, turn: float, shift: np.ndarray
               ) -> Placement:  # fmt: skip
    """The ``Placement`` (turn, ``shift`` (3,)) with its share."""
    rotation = turn_matrix(turn)
    ok, _ = grid.pairs(source @ rotation.T + shift, source_normals @ rotation.T, NEAR)
    return Placement(float(np.angle(np.exp(1j * turn))), shift, float(np.mean(ok)))


def onto_planes(source: np.ndarray, source_normals: np.ndarray, target: np.ndarray, target_normals: np.ndarray,
                grid: FacingGrid, placed: Placement, level: bool) -> Placement:  # fmt: skip
    """A ``refine``d placement made exact: point-to-plane ICP from it, each step the linearised least-squares turn
    about +Y (about the pairs' centre) and shift (no vertical one when ``level``) that bring the source points,
    paired as ``refine`` pairs them within ``PLANE_REACH``, onto their target points' planes. A twin's proxy is
    flat-sided; matched point to point, the seen sides of a chair stop where the two samplings balance, not where
    the surfaces meet, a centimetre or two off. Only the chosen placement is so refined: refining every candidate
    can let a wrong one outscore the right."""
    generator = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])  # d turn_matrix / d turn at 0
    columns = [0, 1, 3] if level else [0, 1, 2, 3]

    def step(p: np.ndarray, q: np.ndarray, n: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        centre = p.mean(axis=0)
        a = np.column_stack([np.einsum("nc,nc->n", n, (p - centre) @ generator.T), n])[:, columns]
        x, *_ = np.linalg.lstsq(a, -np.einsum("nc,nc->n", n, p - q), rcond=None)
        move = np.zeros(3)
        move[[0, 2] if level else [0, 1, 2]] = x[1:]
        return float(x[0]), centre, move

    turn, shift = _iterate(source, source_normals, target, target_normals, grid, placed.turn, placed.shift,
                           PLANE_REACH, PLANE_ITERATIONS, step, PLANE_TOLERANCE)  # fmt: skip
    return _placement(source, source_normals, grid, turn, shift)


def twin_placement(points: np.ndarray, normals: np.ndarray, others: list[Surface], free_space: FreeSpace,
                   voxel: float) -> tuple[int, Placement] | None:  # fmt: skip
    """Which of the other instances of an object's label (``others``: each one's proxy's surface, ``proxy_surface``)
    completes it, and where its points (n, 3; normals (n, 3): its main part, ``main_part``) go on that one. On each, of
    the placements (``coarse_placements``, then ``refine``; the best then ``unstuck``) that lay ``MIN_SHARE`` of them on
    it, the one whose share less the share of the other's surface, brought back onto the object and more than a
    ``voxel`` from its points, that the object's frames (``free_space``) saw through, is highest, that last share at
    most ``MAX_SEEN_THROUGH`` (a chair's back registers on another's facing either way; the normals tell which, and
    where the frames saw into the space round it, what they saw), and the twin there filling at most
    ``MAX_PROBES_FILLED`` of the space ``PROBES`` out from the object's points that the frames saw empty (``filled``: a
    wardrobe is no nightstand's twin, though both are cabinets and the nightstand's front lies on its front). Of the
    twins with such a placement scoring within ``SCORE_MARGIN`` of the best, the one with the most surface: two chairs
    behind the table register best on each other, and complete each other least; but a twin whose only placement scores
    far below another's is placed wrong (a chair turned 180° on the larger twin). None where no twin has one."""
    if len(points) == 0:
        return None
    grid = PointGrid(points, voxel)
    thin = thin_index(points, CELL)
    source, source_normals = points[thin], normals[thin]
    probes = np.vstack([p[free_space.seen_free(p, 0.4 * out)]  # seen empty, just off its surface
                        for out in PROBES for p in [source + out * source_normals]])  # fmt: skip
    found: list[tuple[float, int, int, Placement]] = []  # per twin with a placement: (score, size, which, where)
    turned = turned_occupancies(source)  # once, not once per twin

    def score(placed: Placement, other: Surface) -> float | None:
        """Its share less what the frames saw through of the twin brought over; None where it is no placement or
        the twin fills space the frames saw empty round the object (``filled``)."""
        target = other.points
        if placed.share < MIN_SHARE or filled(probes, placed, other) > MAX_PROBES_FILLED:
            return None
        images = (target - placed.shift) @ turn_matrix(placed.turn)  # the other's surface on the object
        new = ~grid.within(images, voxel)
        if not new.any():
            return None
        seen_through = float(np.mean(free_space.seen_free(images[new], max(0.5 * voxel, 0.03))))
        return placed.share - seen_through if seen_through <= MAX_SEEN_THROUGH else None

    for index, other in enumerate(others):
        if len(other.points) == 0:
            continue
        target, target_normals, target_grid = other.points, other.normals, other.grid
        level = bool(other.lowest < ON_FLOOR)
        chosen: tuple[float, Placement] | None = None  # (score, where) on this twin
        for turn, shift in coarse_placements(turned, target, level):
            placed = refine(source, source_normals, target, target_normals, target_grid, turn, shift, level)
            scored = score(placed, other)
            if scored is not None and (chosen is None or scored > chosen[0] + 1e-9):
                chosen = (scored, placed)
        if chosen is not None:  # slid along a flat side and stuck there: tried again either way
            moved = unstuck(source, source_normals, target, target_normals, target_grid, chosen[1], level)
            scored = score(moved, other) if moved is not chosen[1] else None
            if scored is not None and scored > chosen[0] + 1e-9:
                chosen = (scored, moved)
            found.append((chosen[0], len(target), index, chosen[1]))  # its surface's area, in CELL squares
    if not found:
        return None
    top = max(score for score, *_ in found)
    _, _, index, placed = max((f for f in found if f[0] >= top - SCORE_MARGIN), key=lambda f: (f[1], -f[2]))
    other = others[index]
    level = bool(other.lowest < ON_FLOOR)
    return index, onto_planes(source, source_normals, other.points, other.normals, other.grid, placed, level)


def filled(probes: np.ndarray, placed: Placement, other: Surface) -> float:
    """The share of the ``probes`` (k, 3; points the object's frames saw empty) that the twin ``other``, its surface
    where ``placed`` puts the object's points, holds inside: behind the nearest point of its surface, as that
    point's normal says. 0 without probes."""
    if len(probes) == 0 or len(other.points) == 0:
        return 0.0
    moved = probes @ turn_matrix(placed.turn).T + placed.shift
    _, j = other.tree.query(moved)
    return float(np.mean(np.einsum("nc,nc->n", moved - other.points[j], other.normals[j]) < 0))


def proxy_surface(proxy: Proxy, spacing: float = CELL) -> Surface:
    """A proxy's surface as ``twin_placement`` takes it: sampled ``spacing`` apart or nearer, thinned to ``CELL``."""
    points, normals = sample_faces(proxy.mesh.vertices, proxy.mesh.faces, spacing)
    thin = thin_index(points, CELL)
    lowest = float(points[:, 1].min()) if len(points) else np.inf
    points, normals = points[thin], normals[thin]
    return Surface(points, normals, cKDTree(points), FacingGrid(points, normals, REACH), lowest)


def completed_by_twin(proxy: Proxy, points: np.ndarray, normals: np.ndarray, twins: list[Proxy],
                      free_space: FreeSpace, blockers: list[tuple[np.ndarray, float]], voxel: float,
                      budget: int, surfaces: list[Surface] | None = None) -> Proxy | None:  # fmt: skip
    """An object's ``proxy`` replaced by the proxy of the one of its ``twins`` (the proxies of the other instances of
    its label) that completes it, brought onto it (``twin_placement`` of its surface ``points`` (n, 3; ``normals``
    (n, 3)) onto each twin's ``proxy_surface``, given in ``surfaces`` where the caller has them;
    ``object_proxy.with_twin``: cut to the room side of the ``blockers``, within the face ``budget``; its voxel
    count and tolerance the twin's);
    None where no twin does. Its time: the object's own proxy's and the registration's."""
    start = time.perf_counter()
    part = main_part(points, normals, voxel)
    if surfaces is None:
        surfaces = [proxy_surface(t) for t in twins]
    found = twin_placement(*part, surfaces, free_space, voxel)
    if found is None:
        return None
    twin, placed = twins[found[0]], found[1]
    brought = TriMesh((twin.mesh.vertices - placed.shift) @ turn_matrix(placed.turn), twin.mesh.faces)
    support = resting_on(points, normals)  # a stack of books on a table: a taller twin is not pushed into it
    below = [(np.array([0.0, 1.0, 0.0]), float(np.median(points[support, 1])))] if support.any() else []
    united = with_twin(proxy.mesh, brought, blockers + below, budget)
    if united is None:
        return None
    seconds = proxy.seconds + time.perf_counter() - start
    return dataclasses.replace(twin, mesh=united[0], genus=united[1], seconds=seconds)  # the twin's voxels
