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
   (``slab_rectangles``), or for boxy furniture every voxel of its hull and its shadows (on the floor; on a wall it
   stands against) that no depth frame saw through (space carving); nothing behind the floor or a wall.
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

Step 0's grid lives in ``grid``, step 1 in ``voxel_fill`` (what the frames saw through: ``free_space``), steps 2, 3
and 5 and the cuts in ``solid``, step 4 in ``facet_fit``. An object built of boards (``ProxyOptions.boards``: a
bookcase) is one box per board instead (``assembly``), where its boards account for its scan.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import manifold3d as m3
import numpy as np

from ..geometry import TriMesh
from .assembly import board_assembly
from .boards import board_thickness, part_thickness
from .facet_fit import fit_to_scan, manifold_to_mesh, mesh_to_manifold, trim_to_hull
from .free_space import FreeSpace, seen_through
from .grid import (
    _yaw_matrix,
    flattest_yaw,
    grid_offset,
    object_yaw,
)
from .revolve import circle_centre, revolved_side, revolved_solid, round_sections, vertical_axis
from .solid import (
    _backing_walls,
    _boxes,
    _closed_within,
    _cut_at,
    _cut_at_walls,
    _decimate,
    _room_side,
    closed_surface,
    onto_floor,
    union_of_boxes,
)
from .symmetry import mirrored_unseen
from .voxel_fill import STRUCTURE_MARGIN, is_wall, main_cluster, on_planes, resting_on, solid_voxels

__all__ = ["FreeSpace", "Proxy", "ProxyError", "ProxyOptions", "make_proxy", "manifold_to_mesh", "sample_faces"]

BOARD_PRIOR = 0.025  # m: a board assembly's board thickness where its edges give none (``boards.board_thickness``)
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
    masks took in away from it (a band of the wall behind a lamp, which would make its shade's radius the
    distance to the wall), not the edges of a bookcase's back a centimetre or two off the wall.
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


def with_twin(mesh: TriMesh, twin: TriMesh, blockers: list[tuple[np.ndarray, float]], budget: int,
              min_gain: float = TWIN_GAIN) -> tuple[TriMesh, int] | None:  # fmt: skip
    """The proxy of another instance of an object's label brought onto it (``twin``, stage frame:
    ``repeats.twin_placement``) in place of its own proxy ``mesh``, cut to the room side of the ``blockers``
    (floor, walls), within the face ``budget`` and closed: (mesh, genus); None where the twin adds under
    ``min_gain`` of its volume to the object's own proxy (both were seen whole). The twin, not the union of the
    two: the union carries the errors of both and is worse than either."""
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
    occupied = points, normals, behind  # the voxels' points: not those the frames saw through (the facets' all)
    if free_space is not None and normals is not None:
        through = seen_through(points, free_space)
        if through.any() and not through.all():
            occupied = points[~through], normals[~through], behind[~through] if np.ndim(behind) else behind
    solid, origin = solid_voxels(occupied[0], v, blockers, free_space,
                                 occupied[1] if options.fit_surface else None, options.solid_inside, occupied[2],
                                 cast_on, inside, None if on_floor else stands_on)  # fmt: skip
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
        manifold = trim_to_hull(manifold, points, normals, behind, cast_on, v)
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
