"""Collision proxies: every object's scan surface → voxels → one watertight manifold → a face budget.

0. What the object stands on is dropped from its points (``resting_on``), and so are the faces of a wall that its
   masks took in (``_on_walls``); a round thing seen from one side, or the round section of a thing that is not
   round as a whole (a lamp's shade), gets its hidden side and its inside as a solid of revolution (``revolve``).
   The voxel grid turns about the vertical to square with the object's sides (``object_yaw``); what no depth frame
   saw mirrors what they did across the object's vertical planes of symmetry in that frame (``symmetry``: a chair's
   hidden legs); and the grid shifts so that few flat surfaces lie near a voxel boundary (``grid_offset``).
1. Voxelize the object's surface points at ``voxel`` (default 5 cm), but those that most depth frames saw past
   (``seen_through``: the sheet TSDF fusion leaves under a chair's seat), and the material a part's thickness behind
   them; fill the inside: unseen space that the object shuts in (``enclosed``) and the unseen rest of a seen board
   (``slab_rectangles``), or for boxy furniture every voxel of its hull and its shadows (on the floor; on a wall
   it stands against), or of its box where two sides seen from one corner say where the hidden two are
   (``hidden_corner_box``), that no depth frame saw through (space carving); nothing behind the floor or a wall.
2. One box per run of voxels along x, exactly on the voxel grid (no half-voxel shift from the scan).
3. Union of all boxes with manifold3d (boxes overlap by 10 µm so that no two only touch), vertices snapped back to
   the voxel grid, rebuilt as a manifold (which drops the 10 µm slivers).
4. Fitted to the scan: each flat facet of that voxel surface moves inward onto the scanned surface facing its way
   (``facet_offsets``), so a 3 cm leg in 5 cm voxels is 3 cm thick again; an unseen underside sits a part's
   thickness below the seen top; where the depth frames saw the surface deeper than the fused mesh, or saw none
   (the far side of a thin board that TSDF fusion thickens), the facet follows them; no facet at the bottom of
   boxy furniture is lifted off the floor or table top it stands on. Then cut to the convex hull
   of what is known to be the object (``trim_to_hull``), set down on the floor (``onto_floor``) and cut at the
   walls' planes (``_cut_at_walls``).
5. Simplified: first losslessly (coplanar faces merge), then, over the face budget, by quadric edge collapse (the
   closed result of three implementations that keeps most of the solid: ``_decimate``), and only if none stays
   closed, with growing tolerance.

Step 1 lives in ``voxel_fill``, step 4 in ``facet_fit``. An object built of boards (``ProxyOptions.boards``: a
bookcase) is one box per board instead (``assembly``), where its boards account for its scan.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import manifold3d as m3
import numpy as np

from ..open3d_lib import open3d
from .assembly import board_assembly
from .boards import board_thickness, part_thickness
from .facet_fit import fit_to_scan, manifold_to_mesh, mesh_to_manifold, trim_to_hull
from .mesh import TriMesh
from .raycast import distances_to_mesh
from .revolve import circle_centre, revolved_side, revolved_solid, round_sections, vertical_axis
from .symmetry import mirrored_unseen
from .voxel_fill import (
    STRUCTURE_MARGIN,
    FreeSpace,
    hidden_corner_box,
    is_wall,
    main_cluster,
    on_planes,
    resting_on,
    seen_through,
    solid_voxels,
    thin_index,
    thin_out,
)

__all__ = ["FreeSpace", "Proxy", "ProxyError", "ProxyOptions", "make_proxy", "manifold_to_mesh", "sample_faces"]

EPS = 1e-5
# object_yaw: synth headings 0.69° off on average refined within 5°, 0.56° within 15°; recentring the window on its
# mean till it stayed (a mean shift) drifted a 40-frame monitor from 0.45° to 2.7° off
REFINE = np.radians(15)
RECTANGULAR = 0.9  # share of its smallest bounding rectangle an object's footprint fills, at least, to square with it
BOARD_PRIOR = 0.025  # m: a board assembly's board thickness where its edges give none (``boards.board_thickness``)
# flattest_yaw
FLAT_REACH = np.radians(2.0)
FLAT_GAIN = 1.2  # times as flat, at least
FLAT_STEP = np.radians(0.1)
FLAT_SPACING = 0.005  # m
FLAT_BIN = 0.002  # m
FACING_AXIS = 0.9  # |normal · axis| over this: a point on a side across that axis
TWIN_GAIN = 0.25  # share of a twin's proxy outside an object's own, at least, for it to complete it (``with_twin``)


@dataclass(frozen=True)
class ProxyOptions:
    voxel_size: float = 0.05
    face_budget: int = 500
    voxel_size_limit: float = 0.05  # coarsest retry is 4 × this
    fit_surface: bool = True  # move the voxel solid's facets onto the scanned surface (sub-voxel fit)
    solid_inside: bool = False  # every unseen voxel of the box is solid (boxy furniture), not only shut-in space
    # with solid_inside: the unseen back reaches a wall within 0.6 m (a sofa, a bed, a cabinet stand against one),
    # not only the floor under the object
    against_wall: bool = False
    # assumed thickness (m) of a part scanned from one side only: table tops, seats, shelves are 2-6 cm (a board
    # whose edges the depth frames saw takes their height, ``boards.part_thickness``); None keeps such a part's
    # unseen side on the voxel face
    one_sided_thickness: float | None = 0.04
    # a round object (``revolve.vertical_axis``) seen from one side is completed all round as a surface of revolution
    complete_round: bool = True
    # the object is built of boards (a bookcase): its proxy is one box per board where they account for its scan
    # (``assembly.board_assembly``), its voxel proxy where they do not
    boards: bool = False
    # what no depth frame saw mirrors what they did across the object's vertical planes of symmetry (``symmetry``)
    complete_mirror: bool = True


@dataclass
class Proxy:
    """A watertight proxy. mesh: stage frame. voxels: solid voxels it was made of. tolerance: simplification
    tolerance used (m). seconds: time."""

    mesh: TriMesh
    voxels: int
    tolerance: float
    seconds: float
    genus: int
    boards: int = 0  # boxes it is the union of, where it is a board assembly (``voxels`` is then 0)
    # round as a whole (a vase, a bin) and completed all round as a solid of revolution: its hidden side is its
    # seen side turned, and another of its label, as often of another size, completes nothing
    revolved: bool = False


class ProxyError(ValueError):
    """An object has too little geometry for a proxy (the build logs it and goes on)."""


def sample_faces(vertices: np.ndarray, faces: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points on triangles and the unit normal of the face each lies on: every face's corners plus barycentric
    samples, so that no face is sparser than ``spacing``. Returns ((n, 3) points, (n, 3) normals)."""
    tri = vertices[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area2 = np.linalg.norm(cross, axis=1)
    normal = cross / np.maximum(area2, 1e-20)[:, None]
    n = np.clip(np.ceil(0.5 * area2 / (spacing * spacing) * 2), 1, 20000).astype(int)
    rng = np.random.default_rng(0)
    reps = np.repeat(np.arange(len(faces)), n)
    w = rng.dirichlet(np.ones(3), size=len(reps))
    samples = np.einsum("nk,nkd->nd", w, tri[reps])
    points = np.vstack([tri.reshape(-1, 3), samples])
    normals = np.vstack([np.repeat(normal, 3, axis=0), normal[reps]])
    return points, normals


def _boxes(solid: np.ndarray, origin: np.ndarray, voxel: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """(lo, hi) corners of the solid voxels merged into runs along x. Voxel (i, j, k) spans exactly
    [origin + (i, j, k) · voxel, origin + (i + 1, j + 1, k + 1) · voxel]: the cubes sit on the voxels that hold the
    scan points, with no half-voxel shift."""
    boxes = []
    edges = np.diff(np.pad(solid.astype(np.int8), ((1, 1), (0, 0), (0, 0))), axis=0)
    for j, k in zip(*np.nonzero(solid.any(axis=0)), strict=True):
        starts = np.nonzero(edges[:, j, k] == 1)[0]
        stops = np.nonzero(edges[:, j, k] == -1)[0]
        for start, stop in zip(starts, stops, strict=True):
            lo = origin + np.array([start, j, k]) * voxel
            hi = origin + np.array([stop, j + 1, k + 1]) * voxel
            boxes.append((lo, hi))
    return boxes


def union_of_boxes(boxes: list[tuple[np.ndarray, np.ndarray]], quantum: float) -> m3.Manifold:
    """One manifold from the boxes (each grown by 10 µm), snapped back to the ``quantum`` grid and rebuilt.
    Box corners must lie on that grid."""
    cubes = [m3.Manifold.cube((hi - lo + 2 * EPS).tolist()).translate((lo - EPS).tolist()) for lo, hi in boxes]
    union = m3.Manifold.batch_boolean(cubes, m3.OpType.Add)
    mesh = manifold_to_mesh(union)
    rebuilt = mesh_to_manifold(np.round(mesh.vertices / quantum) * quantum, mesh.faces)  # snapped vertices merge
    return union if rebuilt is None else rebuilt  # snapping made it non-manifold (rare): keep the exact union


def object_yaw(normals: np.ndarray, points: np.ndarray | None = None, window: float = np.radians(5),
               min_share: float = 0.25) -> float:  # fmt: skip
    """The turn about the vertical (stage +Y, radians in (-π/4, π/4]) that squares an object's sides with the grid:
    the 4-fold heading that most of its horizontal surface normals (n, 3) lie within ``window`` of (a histogram
    of 0.5° bins), then the mean of those within ``REFINE`` of it: the fused mesh of a flat side oblique to the
    TSDF's grid is faceted, its facets' normals in two clusters either side of the side's (a monitor at 54.6°:
    48° and 62°; the window's peak alone said 50.6°, and a 4 cm screen 4° off fills 0.62 of its proxy, 0.85
    squared). Where under ``min_share`` of them do (round things: a vase, a
    lamp; evenly spread headings put 11 % in any window; a table, whose few side faces are its top's 4 cm edges and
    its legs), the heading of the rectangle round the footprint of its ``points`` (n, 3) if that is a rectangle
    (``footprint_yaw``), else 0: round things stay on the room's axes. (The 4-fold circular mean of all of them
    was pulled 2-4° off a chair's sides by its rounded, fused edges.)"""
    horizontal = np.abs(normals[:, 1]) < 0.3
    if horizontal.sum() < 20:
        return 0.0 if points is None else footprint_yaw(points)
    heading = np.arctan2(normals[horizontal, 2], normals[horizontal, 0])
    step = np.radians(0.5)
    bins = int(round(np.pi / 2 / step))
    counts = np.bincount(np.floor(np.mod(heading, np.pi / 2) / step).astype(np.int64) % bins, minlength=bins)
    half = int(round(window / step))
    near = sum(np.roll(counts, k) for k in range(-half, half + 1))  # per 0.5° bin: normals within the window
    if near.max() < min_share * len(heading):
        return 0.0 if points is None else footprint_yaw(points)
    top = near == near.max()  # one bin, or on a clean mesh a plateau of equal windows round one bin: its middle
    peak = int(np.argmax(top))
    left = next(k for k in range(bins) if not top[(peak - k - 1) % bins])
    right = next(k for k in range(bins) if not top[(peak + k + 1) % bins])
    best = (peak + (right - left) / 2 + 0.5) * step
    offset = np.angle(np.exp(4j * (heading - best))) / 4  # (-π/4, π/4] from the nearest of the 4 axes at best
    near_best = np.abs(offset) < REFINE  # the fused surface's facets straddle a side's heading: take them all in
    return float(np.angle(np.exp(4j * (best + offset[near_best].mean()))) / 4)


def footprint_yaw(points: np.ndarray, min_fill: float = RECTANGULAR) -> float:
    """The heading (radians in (-π/4, π/4]) of the smallest rectangle round the footprint (X-Z) of an object's
    points (n, 3; its main part, ``voxel_fill.main_cluster`` on 5 cm cells), if the footprint's convex hull fills
    ``min_fill`` of that rectangle (a table's top: 0.97-1; a disc: 0.79); else 0."""
    from scipy.spatial import ConvexHull, QhullError

    main = main_cluster(np.floor(points / 0.05).astype(np.int64))
    flat = thin_out(points[main], 0.01)[:, [0, 2]]
    try:
        hull = ConvexHull(flat)
    except (QhullError, ValueError):
        return 0.0
    corners = flat[hull.vertices]
    best, best_area = 0.0, np.inf
    for edge in np.roll(corners, -1, axis=0) - corners:  # the smallest rectangle has a side along a hull edge
        t = np.arctan2(edge[1], edge[0])
        u, v = corners @ np.array([np.cos(t), np.sin(t)]), corners @ np.array([-np.sin(t), np.cos(t)])
        area = float(np.ptp(u) * np.ptp(v))
        if area < best_area - 1e-12:
            best, best_area = float(np.angle(np.exp(4j * t)) / 4), area
    return best if hull.volume >= min_fill * best_area else 0.0


def flattest_yaw(points: np.ndarray, normals: np.ndarray, around: float) -> float:
    """The turn about the vertical (radians) within ``FLAT_REACH`` of ``around`` (``object_yaw``'s), in
    ``FLAT_STEP`` steps, that lays the object's sides flattest, where it lays them ``FLAT_GAIN`` times as flat
    as ``around`` does (else ``around``): of the points (n, 3; thinned to ``FLAT_SPACING``) whose normals (n, 3)
    face along x or z in the turned frame, the counts per ``FLAT_BIN`` of position along that axis, squared,
    summed, over the points. Where a side's facets lean off its plane the normals mislead: ``object_yaw`` was 0.9-2.6°
    off seven synth chairs, monitors and bookcases, this within 0.6° (a 1 m bookcase back 1° off spreads over
    1.7 cm, more than half its boards' thickness); a monitor and a table whose sides it laid only 1.1 times as flat
    it would have put 0.4-0.8° farther off."""
    keep = thin_index(points, FLAT_SPACING)
    points, normals = points[keep], normals[keep]
    steps = np.arange(-FLAT_REACH, FLAT_REACH + 1e-9, FLAT_STEP)
    scores = np.zeros(len(steps))
    for k, step in enumerate(steps):
        r = _yaw_matrix(around + step)
        turned, facing = points @ r.T, normals @ r.T
        for axis in (0, 2):
            along = turned[np.abs(facing[:, axis]) > FACING_AXIS, axis]
            if len(along):
                counts = np.bincount(np.floor((along - along.min()) / FLAT_BIN).astype(np.int64))
                scores[k] += float(np.sum(counts.astype(np.float64) ** 2)) / len(along)
    best = int(np.argmax(scores))
    at = int(np.argmin(np.abs(steps)))  # around itself
    if scores[at] > 0 and scores[best] >= FLAT_GAIN * scores[at]:
        return float(around + steps[best])
    return around  # as flat, or no sides to go by


def _yaw_matrix(theta: float) -> np.ndarray:
    """(3, 3) rotation about +Y by ``theta`` that takes a heading theta (in the X-Z plane, atan2(z, x)) to 0."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def grid_offset(points: np.ndarray, normals: np.ndarray, voxel: float, steps: int = 10,
                margin: float = 0.2) -> np.ndarray:  # fmt: skip
    """(3,) where to start the voxel grid (a shift in [0, voxel) per axis) so that few flat surfaces lie near a
    voxel boundary: a seat top at 0.45 m on a 5 cm grid spills its noise into a layer of voxels above it that the
    facet fit can pull back by at most 0.9 voxel. For each axis, the shift (in ``steps``) that puts fewest surface
    points (n, 3) facing along that axis (normals (n, 3)) within ``margin`` (of a voxel) of a boundary."""
    shift = np.zeros(3)
    candidates = np.arange(steps) * voxel / steps
    for axis in range(3):
        facing = points[np.abs(normals[:, axis]) > 0.8, axis]
        if len(facing) == 0:
            continue
        bad = []
        for c in candidates:
            frac = np.mod((facing - c) / voxel, 1.0)
            bad.append(np.count_nonzero(np.minimum(frac, 1.0 - frac) < margin))
        shift[axis] = candidates[int(np.argmin(bad))]
    return shift


def make_proxy(
    points: np.ndarray,
    options: ProxyOptions = ProxyOptions(),
    blockers: list[tuple[np.ndarray, float]] | None = None,
    free_space: FreeSpace | None = None,
    normals: np.ndarray | None = None,
) -> Proxy:
    """The collision proxy of an object's surface points (n, 3), stage frame; with the points' surface normals
    (n, 3) its facets are fitted onto the scan (``ProxyOptions.fit_surface``), its voxel grid is turned about
    the vertical to square with the object's sides (``object_yaw``): a monitor or a box standing at 30° to the walls
    is voxelized along its own faces, not as a staircase; and shifted so that its flat surfaces do not lie just past
    a voxel boundary (``grid_offset``). Upward faces at the object's foot are what it stands on and go
    (``resting_on``); a round object is completed all round (``ProxyOptions.complete_round``)."""
    if normals is None or not options.fit_surface:
        return _make_proxy(points, options, blockers, free_space, normals)
    if len(points) == 0:
        raise ProxyError("no points")
    start = time.perf_counter()
    support = resting_on(points, normals)  # the table top round a vase's foot: the proxy stands on it
    stands_on = float(np.median(points[support, 1])) if support.any() else None
    points, normals = points[~support], normals[~support]
    # the wall behind a lamp that its masks took in is not its shade (the round completion, the grid's turn, the fit)
    on_wall = _on_walls(points, blockers or [], options.voxel_size)
    if not on_wall.all():
        points, normals = points[~on_wall], normals[~on_wall]
    completed = [(points, normals, np.zeros((0, 3)))]
    solids = []  # the round sections as solids of revolution: (solid, bottom, top)
    whole: list[tuple[np.ndarray, np.ndarray]] = []  # the whole object as one round section, where it is round
    if options.complete_round:  # a vase seen from the front, a lamp's shade: its back mirrors it all round
        centre = vertical_axis(points, normals)
        whole = [(np.ones(len(points), dtype=bool), centre)] if centre is not None else []
        spacing = 0.4 * options.voxel_size
        # a round section's axis from where its points are: the fused thin shell of a lamp's shade has facets whose
        # normals cross off its axis; a round thing as a whole (a vase, a bin) is solid and its normals hold
        sections = whole or [(at, circle_centre(points[at], normals[at], c, spacing))
                             for at, c in round_sections(points, normals)]  # fmt: skip
        for at, c in sections:
            completed.append(revolved_side(points[at], normals[at], c, spacing, free_space))
            solids.append(revolved_solid(points[at], normals[at], c, spacing, free_space))
    points, normals, inside = (np.vstack(parts) for parts in zip(*completed, strict=True))
    yaw = object_yaw(normals, points)
    yaw = flattest_yaw(points, normals, yaw)  # where the fused facets lean off the sides' planes
    r = _yaw_matrix(yaw)  # stage -> object frame: p_obj = r @ p - shift
    points, normals = points @ r.T, normals @ r.T  # turned, not yet shifted
    seen = None  # the depth frames, in the object's frame
    if free_space is not None:
        turn = np.eye(4)
        turn[:3, :3] = r.T
        seen = dataclasses.replace(free_space, world_to_cam=free_space.world_to_cam @ turn)
    if seen is not None and options.complete_mirror:  # a chair's legs hidden in every frame
        extra, extra_normals = mirrored_unseen(points, normals, seen, options.voxel_size)
        points, normals = np.vstack([points, extra]), np.vstack([normals, extra_normals])
    if options.boards and seen is not None:  # a bookcase: one box per board, not 5 cm voxels for 2.5 cm boards
        assembled = _board_proxy(points, normals, r, blockers or [], seen, options)
        if assembled is not None:
            assembled.seconds = time.perf_counter() - start
            return assembled
    shift = grid_offset(points, normals, options.voxel_size)
    to_stage = np.eye(4)
    to_stage[:3, :3] = r.T
    to_stage[:3, 3] = r.T @ shift
    free = None
    if free_space is not None:
        free = dataclasses.replace(free_space, world_to_cam=free_space.world_to_cam @ to_stage)
    turned = [(r @ n, d - (r @ n) @ shift) for n, d in (blockers or [])]
    level = None if stands_on is None else stands_on - shift[1]  # turning about +Y keeps heights
    proxy = _make_proxy(points - shift, options, turned, free, normals, level, inside @ r.T - shift)
    proxy.mesh = TriMesh((proxy.mesh.vertices + shift) @ r, proxy.mesh.faces)
    below = [] if stands_on is None else [(np.array([0.0, 1.0, 0.0]), stands_on)]  # a vase's table top
    round_solids = [x for x in solids if x is not None]
    round_proxy = _with_round_sections(proxy.mesh, round_solids, (blockers or []) + below, options.face_budget)
    if round_proxy is not None:
        proxy.mesh, proxy.genus = round_proxy
        proxy.revolved = bool(whole)
    proxy.seconds = time.perf_counter() - start  # the round completion and the grid's turn and shift included
    return proxy


def _on_walls(points: np.ndarray, blockers: list[tuple[np.ndarray, float]], apart: float) -> np.ndarray:
    """(n,) bool: the points (n, 3) within ``STRUCTURE_MARGIN`` of a wall among the ``blockers`` (unit normal into
    the room, offset: n · p = d), or behind it, over ``apart`` (m) from the object's main part (the points off the
    walls in clusters of ``apart`` cells that hold a tenth of them, ``main_cluster``): faces of the wall that its
    masks took in away from it (seed 3 at 150 frames: the wall 63 cm behind a lamp, in a 2 cm band of its shade's
    top, whose median radius it made 0.97 m), not the edges of a bookcase's back 1.6 cm off the wall.
    ``solid_voxels`` leaves every point within the margin out of its voxels."""
    on = on_planes(points, [(normal, offset) for normal, offset in blockers if is_wall(normal)])
    if not on.any() or on.all():
        return np.zeros(len(points), dtype=bool)
    from scipy.spatial import cKDTree

    off = points[~on]
    body = off[main_cluster(np.floor(off / apart).astype(np.int64))]
    near, _ = cKDTree(body).query(points[on], distance_upper_bound=apart)
    out = np.zeros(len(points), dtype=bool)
    out[np.nonzero(on)[0][~np.isfinite(near)]] = True
    return out


def _board_proxy(points: np.ndarray, normals: np.ndarray, r: np.ndarray, blockers: list[tuple[np.ndarray, float]],
                 seen: FreeSpace, options: ProxyOptions) -> Proxy | None:  # fmt: skip
    """The proxy of an object built of boards (``assembly.board_assembly``), from its points (n, 3; normals (n, 3))
    turned into its own frame by ``r`` (stage → object), the depth frames ``seen`` in that frame, cut to the room side
    of the ``blockers`` (stage frame); None where the boards do not account for the object, or their union is not a
    closed manifold within the face budget."""
    turned = [(r @ n, d) for n, d in blockers]
    thickness = board_thickness(points, normals, BOARD_PRIOR, seen)
    assembled = board_assembly(points, normals, thickness, turned, seen)
    if assembled is None:
        return None
    solid, count = assembled
    result = _closed_within(_cut_at(solid, turned), options.face_budget)
    if result is None:
        return None
    mesh, genus = result
    return Proxy(TriMesh(mesh.vertices @ r, mesh.faces), 0, 0.0, 0.0, genus, count)


def _with_round_sections(
    mesh: TriMesh, solids: list[tuple[m3.Manifold, float, float]], blockers: list[tuple[np.ndarray, float]], budget: int
) -> tuple[TriMesh, int] | None:
    """The proxy ``mesh`` with each round section's height range (``revolve.revolved_solid``: solid, bottom, top)
    replaced by the section's solid of revolution, cut to the room side of the ``blockers`` (floor, walls, the table
    top it stands on: normal, offset), within the face ``budget`` and closed; None when there are no round sections
    or the result is not a closed manifold within budget."""
    if not solids:
        return None
    result = mesh_to_manifold(mesh.vertices, mesh.faces)
    if result is None:
        return None
    lo, hi = np.asarray(result.bounding_box()[:3]), np.asarray(result.bounding_box()[3:])
    for solid, bottom, top in solids:
        slab = m3.Manifold.cube([hi[0] - lo[0] + 2.0, top - bottom, hi[2] - lo[2] + 2.0])
        slab = slab.translate([lo[0] - 1.0, bottom, lo[2] - 1.0])
        for normal, offset in blockers:  # a wall lamp's round shade does not go into the wall
            solid = _room_side(solid, normal, offset)
        result = (result - slab) + solid
    return _closed_within(result, budget)


def _closed_within(result: m3.Manifold, budget: int) -> tuple[TriMesh, int] | None:
    """A boolean's ``result`` simplified losslessly, and decimated where that is over the face ``budget``: (its mesh,
    its genus), or None where it is not a closed manifold within budget."""
    if result.status() != m3.Error.NoError or result.is_empty():
        return None
    simple = result.simplify(1e-6)
    if simple.num_tri() > budget:
        simple, _ = _decimate(simple, budget)
        if simple is None:
            return None
    out = manifold_to_mesh(simple)
    return (out, simple.genus()) if closed_surface(out) else None


def with_twin(mesh: TriMesh, twin: TriMesh, blockers: list[tuple[np.ndarray, float]], budget: int,
              min_gain: float = TWIN_GAIN) -> tuple[TriMesh, int] | None:  # fmt: skip
    """The proxy of another instance of an object's label brought onto it (``twin``, stage frame:
    ``repeats.twin_placement``) in place of its own proxy ``mesh``, cut to the room side of the ``blockers``
    (floor, walls), within the face ``budget`` and closed: (mesh, genus); None where the twin adds under
    ``min_gain`` of its volume to the object's own proxy (both were seen whole). The twin, not the union of the
    two: the union carries the errors of both (a synth chair: its own proxy 0.70, the twin's 0.75, their union
    0.62 before decimation)."""
    own, other = mesh_to_manifold(mesh.vertices, mesh.faces), mesh_to_manifold(twin.vertices, twin.faces)
    if own is None or other is None or other.volume() <= 0:
        return None
    for normal, offset in blockers:
        other = _room_side(other, normal, offset)
    if other.is_empty() or (other - own).volume() < min_gain * other.volume():
        return None
    return _closed_within(other, budget)


def _make_proxy(
    points: np.ndarray,
    options: ProxyOptions,
    blockers: list[tuple[np.ndarray, float]] | None,
    free_space: FreeSpace | None,
    normals: np.ndarray | None,
    stands_on: float | None = None,
    inside: np.ndarray | None = None,
) -> Proxy:
    """make_proxy in the grid's frame; ``stands_on``: the height (m) of the surface under the object (a table top
    under a monitor), which the proxy does not go below and whose height its foot takes; ``inside`` (k, 3): points
    known to be inside it (a round thing's solid of revolution), whose voxels are solid."""
    start = time.perf_counter()
    if len(points) == 0:
        raise ProxyError("no points")
    v = options.voxel_size
    behind = options.one_sided_thickness or 0.5 * v  # material assumed behind every seen surface (m)
    if options.one_sided_thickness is not None and normals is not None and not options.solid_inside:
        behind = part_thickness(points, normals, options.one_sided_thickness, free_space)  # a seat: its edges
    blockers = blockers or []
    floors = [(n, d) for n, d in blockers if n[1] > 0.9]  # turning the grid about +Y keeps a normal's y
    cast_on = []  # where boxy furniture's unseen parts reach: the floor, and the wall it stands against
    if options.solid_inside:
        cast_on = floors + _backing_walls(points, blockers) if options.against_wall else floors
    on_floor = stands_on is None or any(abs(stands_on - d) <= STRUCTURE_MARGIN for _, d in floors)
    box = None  # a box seen on two sides from one corner: its hidden corner (not a round thing's)
    if options.solid_inside and options.fit_surface and (inside is None or len(inside) == 0):
        box = hidden_corner_box(points, blockers, v, cast_on)
    occupied = points, normals, behind  # the voxels' points: not those the frames saw through (the facets' all)
    if free_space is not None and normals is not None:
        through = seen_through(points, free_space)
        if through.any() and not through.all():
            occupied = points[~through], normals[~through], behind[~through] if np.ndim(behind) else behind
    solid, origin = solid_voxels(occupied[0], v, blockers, free_space,
                                 occupied[1] if options.fit_surface else None, options.solid_inside, occupied[2],
                                 cast_on, inside, None if on_floor else stands_on, box)  # fmt: skip
    if not solid.any():
        raise ProxyError("nothing solid left (all of it behind the floor or a wall)")
    boxes = _boxes(solid, origin, v)
    manifold = union_of_boxes(boxes, v)
    if options.fit_surface and normals is not None:
        # boxy furniture is solid through to its hull and shadows: an unseen side is where they end, not a part's
        # thickness behind the seen one (a sofa's back against the wall)
        thickness = None if options.solid_inside or options.one_sided_thickness is None else behind
        ground = None  # boxy furniture is solid down to what it stands on: its bottom stays there
        if options.solid_inside:
            ground = stands_on if not on_floor else (floors[0][1] if floors else None)
        manifold = fit_to_scan(manifold, solid, origin, v, points, normals, thickness, free_space, ground)
        manifold = trim_to_hull(manifold, points, normals, behind, cast_on, v, box)
        manifold = onto_floor(manifold, floors, v)
        manifold = _cut_at_walls(manifold, blockers)
        if not on_floor:
            up = np.array([0.0, 1.0, 0.0])  # not below what it stands on (a monitor's foot on a cabinet)
            if manifold.bounding_box()[1] < stands_on - 1e-3:
                above = manifold.trim_by_plane(up.tolist(), stands_on)
                if not above.is_empty() and above.volume() > 0.5 * manifold.volume():
                    manifold = above
            manifold = onto_floor(manifold, [(up, stands_on)], v)
    chosen, tolerance = None, 0.0
    lossless = manifold.simplify(1e-6)
    if lossless.num_tri() <= options.face_budget and closed_surface(manifold_to_mesh(lossless)):
        chosen, tolerance = lossless, 0.0
    else:
        chosen, tolerance = _decimate(lossless, options.face_budget)
    for tol in (0.1 * v, 0.25 * v, 0.5 * v, v, 1.5 * v, 2 * v, 3 * v):
        if chosen is not None:
            break
        candidate = manifold.simplify(tol)
        if candidate.num_tri() <= options.face_budget and closed_surface(manifold_to_mesh(candidate)):
            chosen, tolerance = candidate, tol
    if chosen is None and v < 4 * options.voxel_size_limit:
        # too detailed for the budget even when simplified: the same object on voxels twice as large
        coarser = dataclasses.replace(options, voxel_size=2 * v)
        proxy = _make_proxy(points, coarser, blockers, free_space, normals, stands_on, inside)
        proxy.seconds = time.perf_counter() - start
        return proxy
    if chosen is None:  # last resort: the convex hull (always closed, within budget for any voxel object)
        chosen, tolerance = m3.Manifold.batch_hull([manifold]), float("inf")
    return Proxy(manifold_to_mesh(chosen), int(solid.sum()), tolerance, time.perf_counter() - start, chosen.genus())


def _cut_at_walls(manifold: m3.Manifold, blockers: list[tuple[np.ndarray, float]]) -> m3.Manifold:
    """The proxy cut at the planes of the walls among the ``blockers`` (normal, offset; grid frame): its voxels
    reach into the wall by up to 60 % of one (``voxel_fill.WALL_CLEARANCE``) so that what stands against it keeps
    its back."""
    return _cut_at(manifold, [(normal, offset) for normal, offset in blockers if is_wall(normal)])


def _cut_at(manifold: m3.Manifold, blockers: list[tuple[np.ndarray, float]]) -> m3.Manifold:
    """The proxy cut to the room side of each of the ``blockers`` (normal, offset) in turn, but for a cut that would
    leave nothing."""
    for normal, offset in blockers:
        cut = _room_side(manifold, normal, offset)
        if not cut.is_empty():
            manifold = cut
    return manifold


def _room_side(manifold: m3.Manifold, normal: np.ndarray, offset: float) -> m3.Manifold:
    """What of the manifold lies on the room side of a blocker plane (unit ``normal`` (3,) into the room; normal ·
    p >= ``offset``)."""
    return manifold.trim_by_plane(np.asarray(normal, dtype=np.float64).tolist(), float(offset))


def _backing_walls(points: np.ndarray, blockers: list[tuple[np.ndarray, float]], reach: float = 0.6,
                   corner: float = 0.1) -> list[tuple[np.ndarray, float]]:  # fmt: skip
    """The walls (blockers with a horizontal normal) an object stands against: the nearest one by the 5th
    percentile of its points' distances (n, 3; a few points of a wall its mask took in do not count), if within
    ``reach``, and any other as near within ``corner`` m (a corner unit). A sofa 40 cm from a side wall is not
    filled out to it (seed 29: 9 cm past its arm where the depth frames saw nothing, p95 4.3 voxels)."""
    walls = [(n, d) for n, d in blockers if is_wall(n)]
    if not walls or len(points) == 0:
        return []
    near = np.array([np.percentile(points @ n - d, 5) for n, d in walls])
    return [w for w, q in zip(walls, near, strict=True) if q < reach and q <= near.min() + corner]


def onto_floor(manifold: m3.Manifold, floors: list[tuple[np.ndarray, float]], voxel: float) -> m3.Manifold:
    """The proxy's lowest vertices moved onto the floor when they lie within (-0.5, 0.8) voxel of it: a grid that
    does not start at the floor (``grid_offset``) leaves what stands on the floor up to 4 cm short of it, or 1 cm
    into it. Floors: (normal (3,) ≈ +Y, offset). The proxy itself when the moved surface is not a manifold."""
    if not floors:
        return manifold
    normal, offset = floors[0]
    mesh = manifold_to_mesh(manifold)
    height = mesh.vertices @ normal - offset
    low = height.min()
    if not -0.5 * voxel < low < 0.8 * voxel:
        return manifold
    lowest = height < low + 1e-4
    vertices = mesh.vertices.copy()
    vertices[lowest] -= height[lowest, None] * normal
    moved = mesh_to_manifold(vertices, mesh.faces)
    return manifold if moved is None else moved


def _decimate(manifold: m3.Manifold, budget: int) -> tuple[m3.Manifold | None, float]:
    """Quadric edge collapse to just under ``budget`` triangles, rebuilt as a manifold: of the results of three
    implementations that are closed manifolds within budget (Open3D's, VTK's with its volume-preserving constraint,
    fast-simplification's), the one that keeps most of the solid (volume IoU with it); (None, 0) when none is.
    Error-ordered collapse keeps thin parts (a table top, a chair leg) that a uniform tolerance large enough for the
    budget would flatten, and the implementations differ most on them (a bookcase's 2.5 cm boards from 1404
    triangles: IoU 0.96, -, 0.74). The tolerance returned is the largest distance of the result's vertices from the
    surface before decimation (m)."""
    mesh = manifold_to_mesh(manifold)
    target = int(0.95 * budget)
    best, best_mesh, best_iou = None, None, -1.0
    for simplify in (_open3d_quadric, _vtk_quadric, _fast_quadric):
        vertices, faces = simplify(mesh, target)
        result = mesh_to_manifold(vertices, faces) if len(faces) else None
        if result is None or result.num_tri() > budget:
            continue
        out = manifold_to_mesh(result)
        if not closed_surface(out):
            continue
        common = (result ^ manifold).volume()  # ^: intersection
        iou = common / max(result.volume() + manifold.volume() - common, 1e-12)
        if iou > best_iou:
            best, best_mesh, best_iou = result, out, iou
    if best is None:
        return None, 0.0
    return best, float(distances_to_mesh(best_mesh.vertices, mesh).max())


def _open3d_quadric(mesh: TriMesh, target: int) -> tuple[np.ndarray, np.ndarray]:
    """Open3D's quadric decimation of ``mesh`` to ``target`` triangles: (vertices (n, 3), triangles (m, 3))."""
    o3d = open3d()
    legacy = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(mesh.vertices),
                                       o3d.utility.Vector3iVector(mesh.faces.astype(np.int32)))  # fmt: skip
    out = legacy.simplify_quadric_decimation(target)
    return np.asarray(out.vertices), np.asarray(out.triangles)


def _vtk_quadric(mesh: TriMesh, target: int) -> tuple[np.ndarray, np.ndarray]:
    """VTK's quadric decimation with its volume-preserving constraint (``vtkQuadricDecimation``) to ``target``
    triangles."""
    import pyvista as pv

    poly = pv.PolyData(mesh.vertices, np.column_stack([np.full(len(mesh.faces), 3), mesh.faces]).ravel())
    out = poly.decimate(1.0 - target / len(mesh.faces), volume_preservation=True)
    return np.asarray(out.points, dtype=np.float64), out.faces.reshape(-1, 4)[:, 1:]


def _fast_quadric(mesh: TriMesh, target: int) -> tuple[np.ndarray, np.ndarray]:
    """fast-simplification's quadric decimation (aggressiveness 7) to ``target`` triangles."""
    import fast_simplification

    return fast_simplification.simplify(mesh.vertices.astype(np.float32), mesh.faces.astype(np.int32),
                                        target_reduction=1.0 - target / len(mesh.faces), agg=7)  # fmt: skip


def closed_surface(mesh: TriMesh) -> bool:
    """Every edge has exactly two faces, used once in each direction: a closed, consistently oriented surface.
    (Parts that touch at a vertex or an edge keep their own vertices, as manifold3d writes them.)"""
    if len(mesh.faces) == 0:
        return False
    f = mesh.faces
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    if np.any(directed[:, 0] == directed[:, 1]):
        return False
    uniq, counts = np.unique(directed, axis=0, return_counts=True)
    if np.any(counts != 1):
        return False  # an edge used twice in one direction: non-manifold or inconsistent
    reverse = {tuple(e) for e in uniq[:, ::-1].tolist()}
    return all(tuple(e) in reverse for e in uniq.tolist())
