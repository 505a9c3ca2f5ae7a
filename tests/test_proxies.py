"""Collision proxies: watertight manifolds within the face budget, the layer contract, degenerate input."""

from __future__ import annotations

import manifold3d as m3
import numpy as np
import pytest
import trimesh
from depth_views import depth_view, free_space, ring_of_views, visible
from pxr import UsdGeom, UsdPhysics

from usdanim.commands.evaluation import _occupancy, evaluate
from usdanim.proxies.facet_fit import manifold_to_mesh
from usdanim.proxies.object_proxy import ProxyError, ProxyOptions, make_proxy, sample_faces
from usdanim.proxies.solid import _decimate
from usdanim.usd.read import open_stage


def _is_closed(mesh) -> bool:
    t = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)  # as written: touching parts keep own vertices
    return bool(t.is_watertight and t.is_winding_consistent and t.volume > 0)


def _iou(proxy_mesh, truth: trimesh.Trimesh) -> float:
    a = m3.Manifold(m3.Mesh(np.asarray(proxy_mesh.vertices, np.float32), np.asarray(proxy_mesh.faces, np.uint32)))
    b = m3.Manifold(m3.Mesh(np.asarray(truth.vertices, np.float32), np.asarray(truth.faces, np.uint32)))
    inter = (a ^ b).volume()
    return inter / (a.volume() + b.volume() - inter)


def _floor_within(parts, d: float) -> float:
    """The volume IoU that a proxy is sure of when every face of it lies within ``d`` m of the truth's surface
    (the truth a union of boxes, ``parts``): the truth shrunk by d over the truth grown by d. An expectation
    from the input and a tolerance, not from what the code happened to give."""

    def solid(grow: float) -> m3.Manifold:
        boxes = []
        for part in parts:
            obb = part.bounding_box_oriented
            extents = np.asarray(obb.primitive.extents) + 2 * grow
            if (extents > 0).all():
                b = trimesh.creation.box(extents=extents, transform=obb.primitive.transform)
                boxes.append(m3.Manifold(m3.Mesh(np.asarray(b.vertices, np.float32), np.asarray(b.faces, np.uint32))))
        return m3.Manifold.batch_boolean(boxes, m3.OpType.Add) if boxes else m3.Manifold()

    return solid(-d).volume() / solid(d).volume()


def test_box_surface_becomes_a_tight_closed_proxy():
    # faces off the 5 cm grid, so that the voxels alone are up to a voxel too large on every side
    box = trimesh.creation.box(extents=(0.73, 0.37, 0.58))
    box.apply_translation([0.013, 0.185, 0.021])
    pts, normals = sample_faces(np.asarray(box.vertices), np.asarray(box.faces), 0.02)
    floor = [(np.array([0.0, 1.0, 0.0]), 0.0)]
    proxy = make_proxy(pts, ProxyOptions(0.05, 500), floor, normals=normals)
    assert _is_closed(proxy.mesh) and len(proxy.mesh.faces) <= 500 and proxy.genus == 0
    lo, hi = proxy.mesh.vertices.min(axis=0), proxy.mesh.vertices.max(axis=0)
    # fitted onto the scanned faces (within 1 cm), floor respected; the hollow surface is filled inside
    assert np.allclose(lo, box.bounds[0], atol=0.01) and np.allclose(hi, box.bounds[1], atol=0.01)
    # fitted: within a tenth of a voxel of every face; voxels alone are not (what the fit buys)
    assert _iou(proxy.mesh, box) >= _floor_within([box], 0.005)
    voxels_only = make_proxy(pts, ProxyOptions(0.05, 500, fit_surface=False), floor, normals=normals)
    assert _iou(voxels_only.mesh, box) < _floor_within([box], 0.005)


def test_thin_parts_keep_their_thickness():
    """A 3 cm table top on four 4 cm legs, in 5 cm voxels: fitted, each part is as thick as scanned."""
    top = trimesh.creation.box(extents=(1.0, 0.03, 0.6))
    top.apply_translation([0.0, 0.735, 0.0])
    parts = [top]
    for x in (-0.45, 0.45):
        for z in (-0.25, 0.25):
            leg = trimesh.creation.box(extents=(0.04, 0.72, 0.04))
            leg.apply_translation([x + 0.007, 0.36, z - 0.011])
            parts.append(leg)
    table = trimesh.util.concatenate(parts)
    pts, normals = sample_faces(np.asarray(table.vertices), np.asarray(table.faces), 0.01)
    floor = [(np.array([0.0, 1.0, 0.0]), 0.0)]
    fitted = make_proxy(pts, ProxyOptions(0.05, 500), floor, normals=normals)
    truth = trimesh.boolean.union(parts, engine="manifold")
    assert _is_closed(fitted.mesh) and len(fitted.mesh.faces) <= 500
    voxels_only = make_proxy(pts, ProxyOptions(0.05, 500, fit_surface=False), floor, normals=normals)
    # fitted: each part within 2.5 mm (a twentieth of a voxel); voxels alone (3-4 cm parts fattened to 5-10 cm)
    # fall short of what that guarantees
    within = _floor_within(parts, 0.0025)
    assert _iou(fitted.mesh, truth) >= within and _iou(voxels_only.mesh, truth) < within


def test_degenerate_objects_give_a_proxy_or_a_clear_skip():
    one = make_proxy(np.array([[0.01, 0.3, 0.02]]))
    assert _is_closed(one.mesh) and len(one.mesh.faces) == 12
    flat = np.random.default_rng(0).uniform([-0.3, 0.5, -0.3], [0.3, 0.5, 0.3], (500, 3))
    assert _is_closed(make_proxy(flat).mesh)
    with pytest.raises(ProxyError):
        make_proxy(np.zeros((0, 3)))
    with pytest.raises(ProxyError):  # entirely below the floor
        make_proxy(np.array([[0.0, -0.3, 0.0]]), blockers=[(np.array([0.0, 1.0, 0.0]), 0.0)])
    # the same with normals (grid turn and shift, support, round completion): a point, a flat patch, a thin ring
    up = np.array([[0.0, 1.0, 0.0]])
    assert _is_closed(make_proxy(np.array([[0.01, 0.3, 0.02]]), normals=up).mesh)
    assert _is_closed(make_proxy(flat, normals=np.repeat(up, len(flat), axis=0)).mesh)
    a = np.linspace(0, 6, 200)
    ring = np.stack([0.1 * np.cos(a), np.full(200, 0.5), 0.1 * np.sin(a)], 1)
    outward = np.stack([np.cos(a), np.zeros(200), np.sin(a)], 1)
    for solid in (False, True):
        assert _is_closed(make_proxy(ring, ProxyOptions(solid_inside=solid), normals=outward).mesh)
    # and with depth frames (carving, board edges, mirror planes, the footprint's heading): an empty instance too
    views = free_space(ring_of_views([_box([-0.3, 0.0, -0.3], [0.3, 0.6, 0.3])], [0.0, 0.3, 0.0], 1.5, 1.2, 4))
    with pytest.raises(ProxyError):
        make_proxy(np.zeros((0, 3)), ProxyOptions(), [FLOOR], views, np.zeros((0, 3)))
    assert _is_closed(make_proxy(np.array([[0.01, 0.3, 0.02]]), ProxyOptions(), [FLOOR], views, up).mesh)
    assert _is_closed(make_proxy(flat, ProxyOptions(), [FLOOR], views, np.repeat(up, len(flat), axis=0)).mesh)
    assert _is_closed(make_proxy(ring, ProxyOptions(), [FLOOR], views, outward).mesh)


def test_proxies_layer_contract_and_quality(built_scene, synth_scan):
    stage = open_stage(built_scene / "scene.usda")
    objects = stage.GetPrimAtPath("/World/Objects").GetChildren()
    proxies = [o.GetChild(f"{o.GetName()}_proxy") for o in objects if o.GetChild(f"{o.GetName()}_proxy")]
    room = stage.GetPrimAtPath("/World/Room").GetChildren()
    assert len(proxies) == len(objects) and {"Floor"} <= {p.GetName() for p in room}
    assert any(p.GetName().startswith("Wall_") for p in room)
    for prim in proxies + room:
        mesh = UsdGeom.Mesh(prim)
        assert mesh.GetPurposeAttr().Get() == UsdGeom.Tokens.guide
        assert prim.HasAPI(UsdPhysics.CollisionAPI) and prim.HasAPI(UsdPhysics.MeshCollisionAPI)
        pts = np.asarray(mesh.GetPointsAttr().Get())
        extent = np.asarray(mesh.GetExtentAttr().Get())
        assert np.array_equal(extent, [pts.min(axis=0), pts.max(axis=0)]), prim.GetPath()  # the points' own bounds
        faces = np.asarray(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
        ok, _ = UsdGeom.Mesh.ValidateTopology(mesh.GetFaceVertexIndicesAttr().Get(),
                                              mesh.GetFaceVertexCountsAttr().Get(), len(pts))  # fmt: skip
        assert ok
        t = trimesh.Trimesh(pts, faces, process=False)
        assert t.is_watertight and t.is_winding_consistent and t.volume > 0, prim.GetPath()
    for prim in proxies:
        assert len(UsdGeom.Mesh(prim).GetFaceVertexCountsAttr().Get()) <= 500
    metrics = evaluate(built_scene, synth_scan)["proxies"]
    assert all(m["watertight"] and m["faces"] <= 500 for m in metrics.values())
    # 40 frames, exact volume IoU: boxy furniture solid through (measured sofa 0.68, cabinet 0.92, box 0.92), round
    # things completed all round (vase 0.76, bin 0.79), thin furniture fitted to its scanned parts (chairs 0.64-0.70,
    # table 0.78, monitor 0.77; 0.16-0.24 and 0.17 for chairs and table with plain 5 cm voxels). The lamp's shade is
    # not in 40 frames' reconstruction at all.
    kind = {name: m["true_object"].split(" (")[0] for name, m in metrics.items()}
    bulky = [m for name, m in metrics.items() if kind[name] in ("sofa", "bed", "cabinet", "box", "vase", "trash can")]
    assert len(bulky) >= 4 and all(m["volume_iou"] >= 0.63 and m["p95_distance_voxels"] <= 2 for m in bulky), bulky
    thin = [m for name, m in metrics.items() if kind[name] in ("chair", "table", "monitor")]
    assert len(thin) >= 4 and all(m["volume_iou"] >= 0.58 and m["p95_distance_voxels"] <= 2 for m in thin), thin


def test_volume_iou_is_exact_for_thin_parts_wherever_they_lie():
    """A 4 cm leg against the same leg shifted 1 cm: IoU 3/5 exactly, wherever the pair stands; the true object may
    be overlapping parts of either winding. (The 1 cm sampling grid gave one chair proxy 0.64 to 0.69.)"""
    from usdanim.commands.evaluation import volume_iou
    from usdanim.geometry import TriMesh

    def mesh(t):
        return TriMesh(np.asarray(t.vertices), np.asarray(t.faces))

    for x in (0.0, 0.0033, 0.0071):
        leg = _box([x, 0.0, 0.0], [x + 0.04, 0.4, 0.04])
        proxy = _box([x + 0.01, 0.0, 0.0], [x + 0.05, 0.4, 0.04])
        assert volume_iou(mesh(proxy), mesh(leg)) == pytest.approx(0.6, abs=1e-4)
    inverted = TriMesh(np.asarray(leg.vertices), np.asarray(leg.faces)[:, ::-1])
    overlapping = trimesh.util.concatenate([leg, _box([x, 0.3, 0.0], [x + 0.04, 0.45, 0.04])])
    assert volume_iou(mesh(proxy), inverted) == pytest.approx(0.6, abs=1e-4)
    assert volume_iou(mesh(leg), mesh(overlapping)) == pytest.approx(0.40 / 0.45, abs=1e-4)


def test_turned_box_gets_a_turned_grid():
    """A box standing at 30° to the room's axes is voxelized along its own faces, not as a staircase."""
    box = trimesh.creation.box(extents=(0.9, 0.5, 0.4))
    box.apply_transform(trimesh.transformations.rotation_matrix(np.radians(30), [0, 1, 0]))
    box.apply_translation([0.31, 0.25, -0.17])
    pts, normals = sample_faces(np.asarray(box.vertices), np.asarray(box.faces), 0.02)
    floor = [(np.array([0.0, 1.0, 0.0]), 0.0)]
    proxy = make_proxy(pts, ProxyOptions(0.05, 500), floor, normals=normals)
    assert _is_closed(proxy.mesh) and len(proxy.mesh.faces) <= 500
    assert _iou(proxy.mesh, box) > 0.95


def test_grid_turns_with_the_sides_not_with_stray_normals():
    """The grid's turn follows the headings most side normals share: a chair's sides at 10°, with a third as many
    normals of fused fragments at 35° and tilted rim normals, turns the grid 10° (the 4-fold mean said 14°, and
    with the chairs' 2-4° errors on synth scans their mean volume IoU was 0.03 lower); round things stay at 0."""
    from usdanim.proxies.grid import object_yaw

    rng = np.random.default_rng(0)

    def heading(deg, n, tilt=0.0):
        a = np.radians(deg + rng.normal(0, 1.5, n))
        return np.stack([np.cos(a), np.full(n, tilt), np.sin(a)], 1)

    sides = np.vstack([heading(10 + 90 * k, 300) for k in range(4)])
    stray = np.vstack([heading(35, 400), heading(60, 300, tilt=0.45)])
    normals = np.vstack([sides, stray])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    assert np.degrees(object_yaw(normals)) == pytest.approx(10, abs=0.5)
    mean = np.degrees(np.angle(np.exp(4j * np.arctan2(normals[:, 2], normals[:, 0])).mean()) / 4)
    assert abs(mean - 10) > 3  # what the mean of all of them said
    exact = np.radians(15.876 + 90 * np.arange(4).repeat(50))  # a clean mesh: every side normal in one 0.5° bin
    exact_normals = np.stack([np.cos(exact), np.zeros(200), np.sin(exact)], 1)
    assert np.degrees(object_yaw(exact_normals)) == pytest.approx(15.876, abs=1e-6)
    round_thing = rng.uniform(0, 2 * np.pi, 2000)
    assert object_yaw(np.stack([np.cos(round_thing), np.zeros(2000), np.sin(round_thing)], 1)) == 0.0
    # a fused side oblique to the TSDF's grid is faceted: its facets' normals lie 7° either side of its own (the
    # window's peak alone is on one of them, 7° off)
    faceted = np.vstack([heading(54.6 + 90 * k + d, 150) for k in range(4) for d in (-7.0, 7.0)])
    assert np.degrees(object_yaw(faceted)) % 90 == pytest.approx(54.6, abs=1.5)  # the side's own heading


def test_grid_squares_with_where_the_sides_lie_where_their_normals_lean():
    """A bookcase turned 25° whose fused facets' normals all lean 1.5° off its sides (synth chairs, monitors and
    bookcases: 0.9-2.6° off): the normals say 26.5°; the turn that lays its sides' points flattest says 25°. With
    true normals, or for a round thing, the turn stays where the normals put it."""
    from usdanim.proxies.grid import flattest_yaw, object_yaw

    turn = trimesh.transformations.rotation_matrix(np.radians(25.0), [0, 1, 0])
    parts = [p.copy() for p in _shelf()]
    for p in parts:
        p.apply_transform(turn)
    mesh = trimesh.util.concatenate(parts)
    pts, normals = sample_faces(np.asarray(mesh.vertices), np.asarray(mesh.faces), 0.01)
    lean = trimesh.transformations.rotation_matrix(np.radians(1.5), [0, 1, 0])[:3, :3]
    leaning = normals @ lean.T
    exact = object_yaw(normals, pts)  # headings: -25°
    heading = object_yaw(leaning, pts)
    assert np.degrees(exact) == pytest.approx(-25.0, abs=0.2) and np.degrees(heading) == pytest.approx(-26.5, abs=0.2)
    assert np.degrees(flattest_yaw(pts, leaning, heading)) == pytest.approx(-25.0, abs=0.15)
    assert flattest_yaw(pts, normals, exact) == exact
    drum = trimesh.creation.cylinder(radius=0.3, height=0.8, sections=128)
    dp, dn = sample_faces(np.asarray(drum.vertices), np.asarray(drum.faces), 0.01)
    assert flattest_yaw(dp, dn, 0.3) == 0.3
    up = np.tile([0.0, 1.0, 0.0], (len(pts), 1))  # a flat thing seen from above only: no sides to go by
    assert flattest_yaw(pts, up, 0.3) == 0.3


@pytest.mark.parametrize("shape", ["table", "round table"])
def test_grid_squares_with_a_tables_outline_where_its_side_normals_say_nothing(shape):
    """A table's few side faces (its top's 4 cm edges, its legs) come out of the fusion rounded, their normals
    spread over every heading: under a quarter share any 5° window, as a round thing's do. Its top's outline is a
    rectangle, turned 7° here, and the grid turns with it (synth tables were voxelized 5-8° off); a round top
    fills 79 % of its smallest rectangle and stays on the room's axes."""
    from usdanim.proxies.grid import object_yaw

    rng = np.random.default_rng(1)
    if shape == "table":
        u, v = rng.uniform(-0.6, 0.6, 4000), rng.uniform(-0.4, 0.4, 4000)
    else:
        r, a = 0.5 * np.sqrt(rng.uniform(0, 1, 4000)), rng.uniform(0, 2 * np.pi, 4000)
        u, v = r * np.cos(a), r * np.sin(a)
    t = np.radians(7.0)
    top = np.stack([u * np.cos(t) - v * np.sin(t), np.full(4000, 0.75), u * np.sin(t) + v * np.cos(t)], 1)
    spread = rng.uniform(0, 2 * np.pi, 600)  # the rounded edges' normals
    normals = np.vstack(
        [np.tile([0.0, 1.0, 0.0], (4000, 1)), np.stack([np.cos(spread), np.zeros(600), np.sin(spread)], 1)]
    )
    points = np.vstack([top, top[:600] - [0.0, 0.02, 0.0]])
    assert object_yaw(normals) == 0.0  # by the normals alone
    expected = 7.0 if shape == "table" else 0.0
    assert np.degrees(object_yaw(normals, points)) == pytest.approx(expected, abs=0.3)


def test_top_seen_from_above_only_keeps_a_plausible_thickness():
    """A slab of which only the top was scanned: its bottom goes one assumed part thickness (4 cm) below the
    scanned top, not down to the next voxel face (0.70) and not up to a sliver."""
    slab = trimesh.creation.box(extents=(0.8, 0.04, 0.6))
    slab.apply_translation([0.0, 0.743, 0.0])  # top at 0.763: just above a 5 cm grid plane
    pts, normals = sample_faces(np.asarray(slab.vertices), np.asarray(slab.faces), 0.01)
    seen = normals[:, 1] > 0.5  # the top face only
    proxy = make_proxy(pts[seen], ProxyOptions(0.05, 500), normals=normals[seen])
    lo, hi = proxy.mesh.vertices.min(axis=0), proxy.mesh.vertices.max(axis=0)
    assert hi[1] == pytest.approx(0.763, abs=0.006) and lo[1] == pytest.approx(0.723, abs=0.006)
    assert _is_closed(proxy.mesh)
    no_prior = make_proxy(pts[seen], ProxyOptions(0.05, 500, one_sided_thickness=None), normals=normals[seen])
    assert no_prior.mesh.vertices[:, 1].min() > 0.73  # half a voxel under the top: the prior is what gives 4 cm


FLOOR = (np.array([0.0, 1.0, 0.0]), 0.0)


def _box(lo, hi) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=np.subtract(hi, lo))
    box.apply_translation(np.add(lo, hi) / 2)
    return box


def _with_table_top(pts, normals, keep, views, foot, depth=0.15, step=0.01):
    """The seen points (``keep``) of an object on a table top at 0.75 m plus what its mask also took in: the seen
    table top within 0.2 m (x) and ``depth`` (z) of the origin, outside its ``foot`` (a function of (m, 3) points
    that is True where the object stands), facing up."""
    xs, zs = np.linspace(-0.2, 0.2, 41), np.linspace(-depth, depth, int(round(2 * depth / step)) + 1)
    rim = np.stack(np.meshgrid(xs, [0.75], zs), -1).reshape(-1, 3)
    rim = rim[~foot(rim)]
    rim = rim[visible(rim, views)]
    up = np.tile([0.0, 1.0, 0.0], (len(rim), 1))
    return np.vstack([pts[keep], rim]), np.vstack([normals[keep], up])


def test_unseen_back_reaches_the_wall_only_for_furniture_that_stands_against_one():
    """A sofa 2 cm from the wall, whose back's top was not scanned: boxy furniture that stands against a wall
    (``against_wall``) fills its unseen back up to the wall; other boxy objects only down to the floor."""
    seat, back = _box([-0.9, 0.0, 0.4], [0.9, 0.42, 0.8]), _box([-0.9, 0.0, 0.8], [0.9, 0.84, 0.98])
    sofa = trimesh.util.concatenate([seat, back])
    wall, floor = _box([-3, 0, 1.0], [3, 2.5, 1.1]), _box([-3, -0.1, -3], [3, 0.0, 1.1])
    views = [depth_view([sofa, wall, floor], [x, 1.6, -2.0], [0.0, 0.4, 0.6]) for x in (-1.5, 0.0, 1.5)]
    pts, normals = sample_faces(np.asarray(sofa.vertices), np.asarray(sofa.faces), 0.01)
    keep = visible(pts, views) & (pts[:, 2] < 0.86)  # the back's top not scanned (as from 4 m, grazing)
    blockers = [FLOOR, (np.array([0.0, 0.0, -1.0]), -1.0)]
    free = free_space(views)
    against = make_proxy(pts[keep], ProxyOptions(solid_inside=True, against_wall=True), blockers, free, normals[keep])
    standing = make_proxy(pts[keep], ProxyOptions(solid_inside=True), blockers, free, normals[keep])
    truth = trimesh.boolean.union([seat, back], engine="manifold")
    # a sofa's hidden back goes to the wall (within 5 mm of the truth); a box's hidden gap to the wall stays empty
    # (short of its back by more than the unscanned 12 cm top strip's share)
    assert 0.96 <= against.mesh.vertices[:, 2].max() <= 1.0 and _iou(against.mesh, truth) >= _floor_within(
        [seat, back], 0.005
    )
    assert standing.mesh.vertices[:, 2].max() < 0.92 and _iou(standing.mesh, truth) < _floor_within([seat, back], 0.005)


def _table(quarter: bool) -> list[trimesh.Trimesh]:
    top = [_box([-0.4, 0.73, -0.3], [0.4, 0.77, 0.3])]
    if not quarter:  # an L-shaped top
        top = [_box([-0.4, 0.73, -0.3], [0.0, 0.77, 0.3]), _box([0.0, 0.73, -0.3], [0.4, 0.77, 0.0])]
    legs = [_box([x - 0.02, 0.0, z - 0.02], [x + 0.02, 0.73, z + 0.02]) for x in (-0.35, 0.35) for z in (-0.25, 0.25)]
    if not quarter:
        legs = legs[:3]
    return top + legs


@pytest.mark.parametrize("shape", ["hidden quarter", "L-shaped"])
def test_board_hidden_in_part_is_completed_to_its_rectangle(shape):
    """A table top with a quarter hidden from every camera (a seat under a table) is completed to its rectangle;
    an L-shaped top, whose missing quarter the cameras saw through to the floor, is not. The cameras here are
    coarse (1.4 cm pixels at 2 m): the depth frames must not carve a leg's sides where its silhouette pixels hold
    the floor's depth (0.91 when they did)."""
    parts = _table(shape == "hidden quarter")
    mesh = trimesh.util.concatenate(parts)
    views = ring_of_views([mesh, _box([-3, -0.1, -3], [3, 0.0, 3])], [0.0, 0.5, 0.0], 2.0, 1.6, 12)
    pts, normals = sample_faces(np.asarray(mesh.vertices), np.asarray(mesh.faces), 0.01)
    keep = visible(pts, views)
    if shape == "hidden quarter":  # as if a shelf above had hidden it: nothing scanned there
        keep &= ~((pts[:, 0] > 0.05) & (pts[:, 2] > 0.05))
    proxy = make_proxy(pts[keep], ProxyOptions(), [FLOOR], free_space(views), normals[keep])
    corner = _occupancy(proxy.mesh, np.array([[0.2, 0.75, 0.15]]))[0]
    truth = trimesh.boolean.union(parts, engine="manifold")
    assert corner == (shape == "hidden quarter")
    # the L within 5 mm; the completed rectangle within 5 mm of the rectangle's table, so against the truth that
    # lacks the hidden quarter's leg: at least that floor less the missing leg's share
    assert _iou(proxy.mesh, truth) >= _floor_within(parts, 0.005 if shape == "L-shaped" else 0.01)


def test_surfaces_on_grid_planes_are_fitted_and_the_floor_is_met():
    """A stool-high box whose top lies on a 5 cm grid plane (0.45 m) and whose bottom is on the floor: noise spills
    its top into the next voxel layer; the grid is shifted so that the fit still finds it, and the bottom stays on
    the floor."""
    box = _box([-0.3, 0.0, -0.2], [0.3, 0.45, 0.2])
    pts, normals = sample_faces(np.asarray(box.vertices), np.asarray(box.faces), 0.01)
    pts = pts + np.random.default_rng(1).normal(0.0, 0.002, pts.shape)
    above = pts[:, 1] > 0.005  # the floor under it is not scanned
    proxy = make_proxy(pts[above], ProxyOptions(), [FLOOR], normals=normals[above])
    lo, hi = proxy.mesh.vertices.min(axis=0), proxy.mesh.vertices.max(axis=0)
    # without the shift the top stays 5.3 mm high (the fit moves a facet at most 0.9 voxel)
    assert hi[1] == pytest.approx(0.45, abs=0.002) and lo[1] == pytest.approx(0.0, abs=0.002)
    assert _iou(proxy.mesh, box) > 0.95


def _vase() -> trimesh.Trimesh:
    """A tapered round vase on a table top at 0.75 m: radius 9 cm at its foot, 5.5 cm at its top 28 cm up."""
    ring = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    foot = np.stack([0.09 * np.cos(ring), np.full(32, 0.75), 0.09 * np.sin(ring)], 1)
    rim = np.stack([0.055 * np.cos(ring), np.full(32, 1.03), 0.055 * np.sin(ring)], 1)
    return trimesh.convex.convex_hull(np.vstack([foot, rim]) + [0.013, 0.0, -0.021])


def test_round_thing_seen_from_one_side_is_completed_all_round_and_not_sunk_into_its_table():
    vase = _vase()
    table = _box([-0.5, 0.71, -0.5], [0.5, 0.75, 0.5])
    views = [depth_view([vase, table], [x, 1.3, -1.6], [0.0, 0.85, 0.0]) for x in (-0.2, 0.0, 0.2)]
    pts, normals = sample_faces(np.asarray(vase.vertices), np.asarray(vase.faces), 0.01)
    keep = visible(pts, views)

    # the object's mask also took in the table top round its foot
    def foot(q):
        return np.linalg.norm(q[:, [0, 2]] - [0.013, -0.021], axis=1) <= 0.095

    points, normals = _with_table_top(pts, normals, keep, views, foot, depth=0.2)
    free = free_space(views)
    blockers = [FLOOR]
    proxy = make_proxy(points, ProxyOptions(), blockers, free, normals)
    half = make_proxy(points, ProxyOptions(complete_round=False), blockers, free, normals)
    assert _is_closed(proxy.mesh) and len(proxy.mesh.faces) <= 500
    # seen from the front only (42 % of its surface): measured 0.97 as a solid of revolution, 0.86 as voxels of
    # the completed surface, 0.64 without the completion
    assert _iou(proxy.mesh, vase) > 0.93 and _iou(half.mesh, vase) < 0.7
    # standing on the table top: not down into it (it went 4 cm into it), its foot on it
    assert proxy.mesh.vertices[:, 1].min() == pytest.approx(0.75, abs=0.002)


def _frustum(y0: float, y1: float, r0: float, r1: float, centre=(0.4, 0.3)) -> trimesh.Trimesh:
    ring = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    low = np.stack([centre[0] + r0 * np.cos(ring), np.full(32, y0), centre[1] + r0 * np.sin(ring)], 1)
    high = np.stack([centre[0] + r1 * np.cos(ring), np.full(32, y1), centre[1] + r1 * np.sin(ring)], 1)
    return trimesh.convex.convex_hull(np.vstack([low, high]))


def test_round_shade_on_a_pole_is_completed_all_round():
    """A floor lamp seen from the front: as a whole it is no round thing (its 1.5 cm pole's noise, its base), but
    its shade is, and is completed all round as a solid of revolution (synth lamps 0.26-0.36 -> 0.71 as voxels
    of the completed surface -> 0.74-0.76 as the solid itself)."""
    from usdanim.proxies.revolve import round_sections

    base, pole, shade = (
        _frustum(0.0, 0.03, 0.14, 0.14),
        _frustum(0.03, 1.25, 0.015, 0.015),
        _frustum(1.25, 1.53, 0.22, 0.13),
    )
    lamp = [base, pole, shade]
    views = [depth_view(lamp, [0.4 + x, 1.5, -1.6], [0.4, 0.9, 0.3]) for x in (-0.4, 0.0, 0.4)]
    # the fused pole: a 3 cm blob of small triangles (half the lamp's points on synth scans) with noisy normals
    spacing = (0.01, 0.003, 0.01)
    parts = [sample_faces(np.asarray(m.vertices), np.asarray(m.faces), s) for m, s in zip(lamp, spacing, strict=True)]
    pts, normals = np.vstack([p for p, _ in parts]), np.vstack([n for _, n in parts])
    keep = visible(pts, views, tolerance=0.02)
    pts, normals = pts[keep], normals[keep]
    side = (np.abs(normals[:, 1]) < 0.5) & (pts[:, 1] > 1.25)
    assert np.quantile(pts[side, 2], 0.99) < 0.35  # the shade's front half only
    rng = np.random.default_rng(0)
    thin = (pts[:, 1] > 0.05) & (pts[:, 1] < 1.2)
    # noisy enough that the lamp as a whole has no axis (0.3 still gives one); with 0.8, normals all but random, the
    # pole's points find a far side behind them at random and its proxy comes out fatter (shade IoU 0.61)
    normals[thin] += rng.normal(0, 0.5, (thin.sum(), 3))
    normals[thin] /= np.linalg.norm(normals[thin], axis=1, keepdims=True)
    from usdanim.proxies.revolve import vertical_axis

    assert vertical_axis(pts, normals) is None
    sections = round_sections(pts, normals)
    shade_section = [c for at, c in sections if pts[at, 1].min() > 1.1 and pts[at, 1].max() > 1.5]
    assert len(shade_section) == 1 and np.allclose(shade_section[0], [0.4, 0.3], atol=0.01)
    proxy = make_proxy(pts, ProxyOptions(), [FLOOR], free_space(views), normals)
    flat = make_proxy(pts, ProxyOptions(complete_round=False), [FLOOR], free_space(views), normals)
    assert _is_closed(proxy.mesh) and len(proxy.mesh.faces) <= 500
    # the shade as a solid of revolution: measured 0.79 (the proxy's pole and base are no part of the shade; the
    # whole lamp 0.84), 0.67 as voxels of its completed surface, 0.15 for its seen half
    assert _iou(proxy.mesh, shade) > 0.72 and _iou(flat.mesh, shade) < 0.3
    boxes = trimesh.util.concatenate([_box([x, 0, z], [x + 0.04, 0.4, z + 0.04]) for x in (0, 0.4) for z in (0, 0.4)])
    bp, bn = sample_faces(np.asarray(boxes.vertices), np.asarray(boxes.faces), 0.01)
    assert round_sections(bp, bn) == []  # a chair's legs are no round section


def test_a_wall_the_masks_took_in_is_no_part_of_a_round_shade():
    """A lamp in front of a wall, whose masks took in the wall behind it (seed 3 at 150 frames: 13 % of its points,
    60 cm behind): the wall is no part of the shade's solid of revolution, whose top band's median radius it made
    0.97 m (that lamp's proxy 0.45; 0.64 with the wall left out)."""
    shade = _frustum(1.25, 1.53, 0.22, 0.13)
    lamp = [_frustum(0.0, 0.03, 0.14, 0.14), _frustum(0.03, 1.25, 0.015, 0.015), shade]
    views = [depth_view(lamp, [0.4 + x, 1.5, -1.6], [0.4, 0.9, 0.3]) for x in (-0.4, 0.0, 0.4)]
    parts = [sample_faces(np.asarray(m.vertices), np.asarray(m.faces), 0.01) for m in lamp]
    pts, normals = np.vstack([p for p, _ in parts]), np.vstack([n for _, n in parts])
    keep = visible(pts, views, tolerance=0.02)
    pts, normals = pts[keep], normals[keep]
    wall_z = 0.9  # 38 cm behind the shade's back
    grid = np.stack(np.meshgrid(np.arange(0.1, 0.7, 0.01), np.arange(0.0, 1.55, 0.01)), -1).reshape(-1, 2)
    wall = np.column_stack([grid[:, 0], grid[:, 1], np.full(len(grid), wall_z - 0.005)])
    points = np.vstack([pts, wall])
    all_normals = np.vstack([normals, np.tile([0.0, 0.0, -1.0], (len(wall), 1))])
    assert len(wall) > 0.5 * len(pts)
    blockers = [FLOOR, (np.array([0.0, 0.0, -1.0]), -wall_z)]
    proxy = make_proxy(points, ProxyOptions(), blockers, free_space(views), all_normals)
    alone = make_proxy(pts, ProxyOptions(), blockers, free_space(views), normals)
    assert _is_closed(proxy.mesh) and proxy.mesh.vertices[:, 2].max() < 0.6
    # measured 0.82 both (0.22 with the wall in the round completion: the shade's solid out to it)
    assert _iou(proxy.mesh, shade) > 0.72 and _iou(proxy.mesh, shade) > _iou(alone.mesh, shade) - 0.02


def test_a_round_things_axis_comes_from_where_its_side_is():
    """A round shade's front half whose normals are turned 12° off the radial (the facets of a thin shell fused
    from one side): their lines cross 2 cm or more off its axis, and the radii about that point come out short;
    the circle through the points themselves finds the axis within 3 mm."""
    from usdanim.proxies.revolve import circle_centre, vertical_axis

    rng = np.random.default_rng(4)
    centre = np.array([0.4, 0.3])
    y = rng.uniform(1.25, 1.53, 3000)
    a = rng.uniform(-np.pi, 0.2, 3000)  # 206° of it, the front
    r = 0.22 - (y - 1.25) / 0.28 * 0.09 + rng.normal(0, 0.003, 3000)
    pts = np.column_stack([centre[0] + r * np.cos(a), y, centre[1] + r * np.sin(a)])
    turn = a + np.radians(12)
    normals = np.column_stack([np.cos(turn), np.full(3000, 0.3), np.sin(turn)])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    by_normals = vertical_axis(pts, normals)
    assert by_normals is not None and np.linalg.norm(by_normals - centre) > 0.02
    found = circle_centre(pts, normals, by_normals, 0.02)
    assert np.linalg.norm(found - centre) < 0.003
    line = np.column_stack([rng.uniform(0, 1, 300), rng.uniform(0, 1, 300), np.zeros(300)])  # a flat side
    side = np.tile([0.0, 0.0, -1.0], (300, 1))
    assert np.array_equal(circle_centre(line, side, centre, 0.02), centre)  # no circle: the given centre


def test_stack_on_a_table_is_solid_down_to_the_table():
    """A stack of books seen from the front and above: its unseen inside is shut in by the table top it stands on
    (the table is no floor or wall, so the bottom 6 cm of a synth stack stayed empty: 0.65 -> 0.81 volume IoU)."""
    stack = _box([-0.12, 0.75, -0.085], [0.12, 0.92, 0.085])
    table = _box([-0.5, 0.71, -0.5], [0.5, 0.75, 0.5])
    views = [depth_view([stack, table], [x, 1.4, -1.1], [0.0, 0.8, 0.0]) for x in (0.1, 0.4)]  # front, top, +x
    pts, normals = sample_faces(np.asarray(stack.vertices), np.asarray(stack.faces), 0.01)
    keep = visible(pts, views)
    assert keep[normals[:, 2] > 0.9].mean() < 0.05  # its back was hardly seen, its -x side under a tenth

    def foot(q):
        return (np.abs(q[:, 0]) <= 0.125) & (np.abs(q[:, 2]) <= 0.09)

    points, normals = _with_table_top(pts, normals, keep, views, foot)
    proxy = make_proxy(points, ProxyOptions(), [FLOOR], free_space(views), normals)
    # within 5 mm of the stack's faces (its bottom layer empty, when the table closed nothing off, was not)
    assert _is_closed(proxy.mesh) and _iou(proxy.mesh, stack) >= _floor_within([stack], 0.005)
    assert _occupancy(proxy.mesh, np.array([[0.0, 0.77, 0.05], [0.1, 0.77, 0.0]])).all()


def test_only_round_things_get_an_axis():
    from usdanim.proxies.revolve import vertical_axis

    vase = _vase()
    pts, normals = sample_faces(np.asarray(vase.vertices), np.asarray(vase.faces), 0.01)
    front = pts[:, 2] < -0.03  # the front half and a bit
    assert np.allclose(vertical_axis(pts[front], normals[front]), [0.013, -0.021], atol=0.005)
    box = _box([0.0, 0.0, 0.0], [0.4, 0.4, 0.3])
    bp, bn = sample_faces(np.asarray(box.vertices), np.asarray(box.faces), 0.01)
    assert vertical_axis(bp, bn) is None and vertical_axis(bp[bp[:, 2] < 0.05], bn[bp[:, 2] < 0.05]) is None


def test_furniture_stands_against_its_nearest_wall_not_every_wall_in_reach():
    """A sofa 3 cm from its back wall and 40 cm from a side wall, a few points of which its mask took in: only the
    back wall takes its shadows (seed 29's sofa was filled 9 cm out towards the side wall: p95 4.3 voxels); a
    cabinet in a corner stands against both walls."""
    from usdanim.proxies.solid import _backing_walls

    rng = np.random.default_rng(0)
    back = (np.array([0.0, 0.0, -1.0]), -1.0)  # z = 1, facing -z
    side = (np.array([-1.0, 0.0, 0.0]), -1.4)  # x = 1.4
    sofa = rng.uniform([-0.9, 0.0, 0.1], [1.0, 0.84, 0.97], (3000, 3))
    stray = np.column_stack([np.full(20, 1.399), rng.uniform(0, 0.8, 20), rng.uniform(0.2, 0.9, 20)])
    walls = _backing_walls(np.vstack([sofa, stray]), [FLOOR, back, side])
    assert len(walls) == 1 and walls[0][1] == -1.0
    cabinet = rng.uniform([0.9, 0.0, 0.5], [1.38, 0.9, 0.98], (3000, 3))
    assert len(_backing_walls(cabinet, [FLOOR, back, side])) == 2
    assert _backing_walls(sofa - [0.5, 0, 0.8], [FLOOR, back, side]) == []  # 83 and 90 cm out: against none


def test_shadows_reach_the_corner_of_the_wall_and_the_floor():
    """A point seen on a sofa's back, 10 cm from the wall and 50 cm up: its shadows lie on the wall, on the floor,
    and in the corner between them, so that the hull of what is known fills the sofa's back down to the floor."""
    from usdanim.proxies.voxel_fill import shadows

    wall = (np.array([0.0, 0.0, -1.0]), -1.0)  # z = 1
    cast = shadows(np.array([[0.5, 0.5, 0.9]]), [FLOOR, wall], 0.05)
    expected = np.array([[0.5, 0.0125, 0.9], [0.5, 0.5, 0.9875], [0.5, 0.0125, 0.9875]])
    assert all(np.min(np.linalg.norm(cast - e, axis=1)) < 1e-9 for e in expected)


def test_a_thin_foot_stands_on_its_table_not_a_part_thickness_into_it():
    """A monitor's 2 cm foot, seen from above only: the part-thickness prior (4 cm) would sink it into the table;
    the table top the object's mask took in round the foot is what it stands on."""
    parts = [_box([-0.1, 0.75, -0.08], [0.1, 0.77, 0.08]), _box([-0.02, 0.77, -0.02], [0.02, 0.91, 0.02]),
             _box([-0.275, 0.91, -0.04], [0.275, 1.23, 0.0])]  # fmt: skip
    monitor = trimesh.util.concatenate(parts)
    table = _box([-0.6, 0.71, -0.5], [0.6, 0.75, 0.5])
    views = [depth_view([monitor, table], [x, 1.5, -1.4], [0.0, 0.9, 0.0]) for x in (-0.5, 0.0, 0.5)]
    pts, normals = sample_faces(np.asarray(monitor.vertices), np.asarray(monitor.faces), 0.01)
    keep = visible(pts, views)

    def foot(q):
        return (np.abs(q[:, 0]) <= 0.105) & (np.abs(q[:, 2]) <= 0.085)

    points, normals = _with_table_top(pts, normals, keep, views, foot)
    proxy = make_proxy(points, ProxyOptions(), [FLOOR], free_space(views), normals)
    assert proxy.mesh.vertices[:, 1].min() == pytest.approx(0.75, abs=0.002)
    assert _is_closed(proxy.mesh)
    # a fragment of something else 20 cm under the table in its mask (seed 23) does not hide the table top
    rng = np.random.default_rng(0)
    stray = np.column_stack([rng.uniform(0.3, 0.32, 60), rng.uniform(0.52, 0.55, 60), rng.uniform(-0.1, 0.1, 60)])
    side = np.tile([1.0, 0.0, 0.0], (60, 1))
    with_stray = make_proxy(np.vstack([points, stray]), ProxyOptions(), [FLOOR], free_space(views),
                            np.vstack([normals, side]))  # fmt: skip
    above = with_stray.mesh.vertices[with_stray.mesh.vertices[:, 1] > 0.7]
    assert above[:, 1].min() == pytest.approx(0.75, abs=0.002)  # no patch of table top in it


@pytest.mark.parametrize("rear_seen", [False, True])
def test_thin_board_fused_too_thick_gets_its_thickness_from_the_depth_frames(rear_seen):
    """A 4 cm board (a chair back) whose fused far side lies 2 cm out, as TSDF fusion leaves it: a surface at the
    truncation behind the seen side where no frame faced the far side (then it is the assumed part thickness behind
    the seen side), or the far side pulled out by the many frames of the other side (then it goes where the frames
    that face it saw it). The fused surface alone gives 6 cm (IoU 0.67)."""
    board = trimesh.creation.box(extents=(0.44, 0.45, 0.04))
    board.apply_translation([0.012, 0.675, 0.0])
    fused = trimesh.creation.box(extents=(0.44, 0.45, 0.06))
    fused.apply_translation([0.012, 0.675, 0.01])  # front (-z) where it is, far side 2 cm out
    pts, normals = sample_faces(np.asarray(fused.vertices), np.asarray(fused.faces), 0.01)
    floor = [(np.array([0.0, 1.0, 0.0]), 0.0)]
    around = np.radians(np.arange(0, 360, 30) if rear_seen else np.arange(200, 345, 20))
    views = [depth_view([board], [1.5 * np.cos(a), 1.1, 1.5 * np.sin(a)], [0.0, 0.675, 0.0]) for a in around]
    proxy = make_proxy(pts, ProxyOptions(0.05, 500), floor, free_space(views), normals)
    lo, hi = proxy.mesh.vertices.min(axis=0), proxy.mesh.vertices.max(axis=0)
    assert _is_closed(proxy.mesh)
    assert lo[2] == pytest.approx(-0.02, abs=0.005) and hi[2] == pytest.approx(0.02, abs=0.006)
    assert _iou(proxy.mesh, board) > 0.85
    unfitted = make_proxy(pts, ProxyOptions(0.05, 500), floor, None, normals)
    assert unfitted.mesh.vertices[:, 2].max() == pytest.approx(0.04, abs=0.005)  # what the fused surface says


def test_surface_offsets_see_through_depth_noise_and_only_from_the_front():
    """How far in front of the surface the frames saw points, as the median over frames and then over a facet's
    points: 2 cm depth noise (a structured-light camera at 4 m) cancels to a few mm, where asking whether any
    frame saw past a point calls even points behind the surface free; frames behind the surface have no say."""
    from depth_views import K

    from usdanim.proxies.free_space import FreeSpace

    rng = np.random.default_rng(1)
    wall_z = 4.0  # a wall 4 m in front of cameras at the origin looking down +z (OpenCV axes)
    depths = np.stack([np.round(1000 * (wall_z + rng.normal(0, 0.02, (120, 160)))) for _ in range(25)])
    fs = FreeSpace(depths.astype(np.uint16), np.repeat(np.eye(4)[None], 25, axis=0), K)
    grid = np.stack(np.meshgrid(np.linspace(-0.6, 0.6, 8), np.linspace(-0.4, 0.4, 5)), -1).reshape(-1, 2)
    towards = np.tile([0.0, 0.0, -1.0], (len(grid), 1))  # outward: to the cameras
    for ahead in (0.01, -0.01):
        points = np.column_stack([grid, np.full(len(grid), wall_z - ahead)])
        offset, count = fs.surface_offsets(points, towards)
        assert count.min() >= 20  # a frame whose noise put the wall 5 cm nearer takes the point for hidden
        assert np.median(offset) == pytest.approx(ahead, abs=0.002)
        assert fs.seen_free(points, 0.005).all()  # some frame saw past every point, even 1 cm behind the wall
    offset, count = fs.surface_offsets(points, -towards)
    assert not count.any() and np.isnan(offset).all()


def test_round_section_takes_in_a_band_round_about_its_axis_though_its_own_fit_is_off():
    """A lamp shade's top band whose own axis a stray flat patch (another object's points in its mask) pulls 3.7 cm
    off still turns about the axis of the bands below it, and belongs to the shade (synth lamps 0.69 -> 0.74)."""
    from usdanim.proxies.revolve import round_sections, vertical_axis

    shade = _frustum(1.25, 1.53, 0.22, 0.13)
    pts, normals = sample_faces(np.asarray(shade.vertices), np.asarray(shade.faces), 0.01)
    front = (pts[:, 2] < 0.35) & (np.abs(normals[:, 1]) < 0.5)
    rng = np.random.default_rng(0)
    patch = np.stack([np.full(200, 1.0), rng.uniform(1.46, 1.5, 200), rng.uniform(0.0, 0.3, 200)], 1)
    pts = np.vstack([pts[front], patch])
    normals = np.vstack([normals[front], np.tile([1.0, 0.0, 0.0], (200, 1))])
    top = pts[:, 1] >= 1.45
    assert np.linalg.norm(vertical_axis(pts[top], normals[top]) - [0.4, 0.3]) > 0.03
    sections = round_sections(pts, normals)
    assert len(sections) == 1
    at, centre = sections[0]
    assert np.allclose(centre, [0.4, 0.3], atol=0.005) and pts[at, 1].max() == pytest.approx(1.53)


def _shelf(boards=(0.075, 0.6, 1.2), t=0.025) -> list[trimesh.Trimesh]:
    """An 80 cm wide, 33 cm deep open shelf: side panels, a back and boards with their tops at ``boards`` (m)."""
    parts = [_box([x0, 0.0, -0.165], [x0 + t, boards[-1], 0.165]) for x0 in (-0.4, 0.4 - t)]
    parts.append(_box([-0.4 + t, 0.0, -0.165], [0.4 - t, boards[-1], -0.165 + t]))
    parts += [_box([-0.4 + t, top - t, -0.165 + t], [0.4 - t, top, 0.165]) for top in boards]
    return parts


def _volume_in(mesh, box: trimesh.Trimesh) -> float:
    """Share of ``box``'s volume inside the closed ``mesh``."""
    a = m3.Manifold(m3.Mesh(np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.uint32)))
    b = m3.Manifold(m3.Mesh(np.asarray(box.vertices, np.float32), np.asarray(box.faces, np.uint32)))
    return (a ^ b).volume() / b.volume()


def _bookcase_before_a_wall(t: float = 0.025):
    """A bookcase of ``t`` m boards whose back stands 1.6 cm off the wall, seen by seven cameras at 1.6 m, in front
    and above: (its parts, its proxy, the wall's z)."""
    parts = _shelf(boards=(0.075, 0.5, 0.95, 1.4), t=t)
    shelf = trimesh.util.concatenate(parts)
    wall_z = -0.165 - 0.016
    scene = [shelf, _box([-3, 0, wall_z - 0.1], [3, 2.5, wall_z]), _box([-3, -0.1, -3], [3, 0.0, 3])]
    around = np.radians(np.linspace(-50, 50, 7))
    views = [depth_view(scene, [1.8 * np.sin(a), 1.6, 1.8 * np.cos(a)], [0.0, 0.7, 0.0]) for a in around]
    pts, normals = sample_faces(np.asarray(shelf.vertices), np.asarray(shelf.faces), 0.01)
    keep = visible(pts, views)
    blockers = [FLOOR, (np.array([0.0, 0.0, 1.0]), wall_z)]
    proxy = make_proxy(pts[keep], ProxyOptions(), blockers, free_space(views), normals[keep])
    return parts, proxy, wall_z


def test_bookcase_against_a_wall_keeps_its_back_and_its_boards_thickness():
    """A bookcase whose back stands 1.6 cm off the wall, seen from the front and above (1.6 m): its back lies in the
    voxels the wall runs through, and is kept there, cut at the wall's plane (before: blocked a quarter voxel short
    of the wall, half of the back was left, 0.49); its back and sides, each seen from one side only, take the
    thickness measured at its boards' edges (2.5 cm), not the 4 cm prior, which filled the gap to the wall (IoU
    0.50 with the prior, 0.67 with the boards' thickness; 0.56 before either)."""
    parts, proxy, wall_z = _bookcase_before_a_wall()
    assert _is_closed(proxy.mesh) and len(proxy.mesh.faces) <= 500
    assert proxy.mesh.vertices[:, 2].min() >= wall_z - 1e-6  # nothing in the wall
    assert _volume_in(proxy.mesh, parts[2]) > 0.9  # the back
    assert all(_volume_in(proxy.mesh, board) > 0.9 for board in parts[3:])
    assert _iou(proxy.mesh, trimesh.boolean.union(parts, engine="manifold")) > 0.62


@pytest.mark.parametrize("t", [0.015, 0.018])
def test_bookcase_of_thin_boards_takes_their_thickness_not_the_prior(t):
    """A bookcase of 1.5 or 1.8 cm boards: the depth frames read its board edges 1-3 mm thin, and a reading under
    half the 4 cm prior was refused, so its back and sides took 4 cm behind their seen faces (IoU 0.30 and 0.36);
    taking the boards' thickness: 0.69 for both."""
    parts, proxy, _ = _bookcase_before_a_wall(t)
    assert _is_closed(proxy.mesh) and len(proxy.mesh.faces) <= 500
    assert _iou(proxy.mesh, trimesh.boolean.union(parts, engine="manifold")) > 0.62


def test_decimation_keeps_thin_boards():
    """A bookcase of 2.5 cm boards whose edges step by up to 2 cm every 10 cm, as a fitted voxel proxy's do (964
    triangles): decimated to 500 it stays closed and keeps its boards (IoU with itself 0.99; fast-simplification
    alone, as before: 0.74)."""
    rng = np.random.default_rng(0)

    def box(lo, hi):
        return m3.Manifold.cube(list(np.subtract(hi, lo))).translate(list(lo))

    solid = m3.Manifold()
    for y in (0.05, 0.48, 0.91, 1.34, 1.77):
        for x in np.arange(-0.4, 0.4, 0.1):
            solid += box([x, y, 0.0], [x + 0.1, y + 0.025, 0.28 + rng.uniform(0, 0.02)])
    for x in (-0.425, 0.4):
        for y in np.arange(0.0, 1.8, 0.15):
            solid += box([x, y, 0.0], [x + 0.025, y + 0.15, 0.29 + rng.uniform(0, 0.02)])
    for y in np.arange(0.0, 1.8, 0.15):
        solid += box([-0.4, y, -rng.uniform(0, 0.005)], [0.4, y + 0.15, 0.025])
    solid = solid.simplify(1e-6)
    assert solid.num_tri() > 900
    result, tolerance = _decimate(solid, 500)
    assert result is not None and result.num_tri() <= 500 and _is_closed(manifold_to_mesh(result))
    common = (result ^ solid).volume()
    assert common / (result.volume() + solid.volume() - common) > 0.95
    assert 0 <= tolerance < 0.01


def test_side_panel_the_frames_glimpsed_is_mirrored_onto_where_they_saw_it():
    """A bookcase whose +x side panel the fused mesh lost (the depth frames have holes on it at grazing incidence,
    but for glimpses: 15 % of its pixels), and the boards' last 5 mm next to it: its plane of symmetry, found from
    what is left, lies 2 cm off, which put the mirrored -x side 4 cm inside the bookcase, where the frames saw
    through, and it was dropped (its volume in the proxy 0.0, IoU 0.70); moved onto where the glimpses saw it: 0.90,
    IoU 0.80."""
    parts = _shelf(boards=(0.075, 0.5, 0.95, 1.4))
    shelf = trimesh.util.concatenate(parts)
    floor = _box([-3, -0.1, -3], [3, 0.0, 3])
    without_side = trimesh.util.concatenate([p for k, p in enumerate(parts) if k != 1])
    rng = np.random.default_rng(0)
    views = []
    for a in np.radians(np.linspace(-60, 60, 9)):
        eye, target = [1.8 * np.sin(a), 1.5, 1.8 * np.cos(a)], [0.0, 0.7, 0.0]
        depth, pose = depth_view([shelf, floor], eye, target)
        behind, _ = depth_view([without_side, floor], eye, target)
        on_side = (depth > 0) & (depth < behind)
        views.append((np.where(on_side & (rng.random(depth.shape) > 0.15), 0, depth).astype(np.uint16), pose))
    pts, normals = sample_faces(np.asarray(shelf.vertices), np.asarray(shelf.faces), 0.01)
    keep = visible(pts, views) & (pts[:, 0] < 0.4 - 0.025 - 0.005)
    proxy = make_proxy(pts[keep], ProxyOptions(), [FLOOR], free_space(views), normals[keep])
    assert _is_closed(proxy.mesh) and len(proxy.mesh.faces) <= 500
    assert _volume_in(proxy.mesh, parts[1]) > 0.8 and _volume_in(proxy.mesh, parts[0]) > 0.9
    assert _iou(proxy.mesh, trimesh.boolean.union(parts, engine="manifold")) > 0.75


def _chair(turn_deg: float = 0.0) -> list[trimesh.Trimesh]:
    """A 44 cm seat at 45 cm on four 4 cm legs, a back along its -z side, turned about +Y."""
    parts = [_box([-0.22, 0.40, -0.22], [0.22, 0.45, 0.22]), _box([-0.22, 0.45, -0.22], [0.22, 0.92, -0.18])]
    parts += [_box([x - 0.02, 0.0, z - 0.02], [x + 0.02, 0.40, z + 0.02]) for x in (-0.19, 0.19) for z in (-0.19, 0.19)]
    turn = trimesh.transformations.rotation_matrix(np.radians(turn_deg), [0, 1, 0])
    for p in parts:
        p.apply_transform(turn)
    return parts


@pytest.mark.parametrize("turn_deg", [0.0, 30.0])
def test_legs_no_frame_saw_mirror_the_seen_ones_and_the_back_stays_single(turn_deg):
    """A chair whose two +x legs the fused mesh lost (hidden behind its other legs and its seat in every frame of a
    real scan; here their points are dropped): they mirror the -x legs across the chair's plane of symmetry, as the
    frames never saw past them. Front to back a chair is no mirror (its back): no second back in front."""
    parts = _chair(turn_deg)
    mesh = trimesh.util.concatenate(parts)
    views = ring_of_views([mesh, _box([-3, -0.1, -3], [3, 0.0, 3])], [0.0, 0.4, 0.0], 1.8, 1.5, 12)
    pts, normals = sample_faces(np.asarray(mesh.vertices), np.asarray(mesh.faces), 0.01)
    local = pts @ trimesh.transformations.rotation_matrix(np.radians(turn_deg), [0, 1, 0])[:3, :3]
    lost = (local[:, 0] > 0.1) & (local[:, 1] < 0.39)  # the +x legs under the seat
    keep = visible(pts, views) & ~lost
    fs = free_space(views)
    proxy = make_proxy(pts[keep], ProxyOptions(), [FLOOR], fs, normals[keep])
    assert _is_closed(proxy.mesh)
    for leg in parts[4:]:  # the +x legs
        assert _volume_in(proxy.mesh, leg) > 0.9
    truth = trimesh.boolean.union(parts, engine="manifold")
    assert _iou(proxy.mesh, truth) >= _floor_within(parts, 0.0025)  # every part within 2.5 mm: legs not fattened
    front = _box([-0.15, 0.5, 0.12], [0.15, 0.85, 0.22])
    front.apply_transform(trimesh.transformations.rotation_matrix(np.radians(turn_deg), [0, 1, 0]))
    assert _volume_in(proxy.mesh, front) < 0.02
    unmirrored = make_proxy(pts[keep], ProxyOptions(complete_mirror=False), [FLOOR], fs, normals[keep])
    assert all(_volume_in(unmirrored.mesh, leg) < 0.1 for leg in parts[4:])


def _room_walls() -> trimesh.Trimesh:
    """A 6 x 6 m floor and the four walls round it: what rays that pass an object hit."""
    walls = [_box([-3, -0.1, -3], [3, 0.0, 3]), _box([-3, 0, -3], [-2.9, 2.5, 3]), _box([2.9, 0, -3], [3, 2.5, 3])]
    walls += [_box([-3, 0, -3], [3, 2.5, -2.9]), _box([-3, 0, 2.9], [3, 2.5, 3])]
    return trimesh.util.concatenate(walls)


def test_legs_cut_off_from_their_seat_are_kept_and_a_stray_piece_beside_it_is_not(monkeypatch):
    """A chair whose back legs the fused mesh has only up to 28 cm, and the seat's underside only at its front (seed
    7: the back of the seat hidden by the chair's own back in every frame): the legs' voxels are cut off from the
    rest by two empty layers, and each has 4 % of the points, under the 10 % a stray cluster is dropped at; they
    hang under the seat and are kept. A stray piece of something beside the chair (a table's corner) is not."""
    import usdanim.proxies.voxel_fill as voxel_fill

    parts = _chair()
    stray = _box([0.33, 0.50, -0.05], [0.43, 0.60, 0.05])
    mesh = trimesh.util.concatenate(parts + [stray])
    views = ring_of_views([mesh, _box([-3, -0.1, -3], [3, 0.0, 3])], [0.0, 0.4, 0.0], 1.8, 1.5, 12)
    pts, normals = sample_faces(np.asarray(mesh.vertices), np.asarray(mesh.faces), 0.01)
    back_legs = (pts[:, 2] < -0.15) & (pts[:, 1] < 0.40) & (np.abs(pts[:, 0]) > 0.15)
    lost = (back_legs & (pts[:, 1] > 0.28)) | ((np.abs(pts[:, 1] - 0.40) < 1e-6) & (pts[:, 2] < 0.05))
    keep = visible(pts, views) & ~lost
    fs = free_space(views)
    proxy = make_proxy(pts[keep], ProxyOptions(), [FLOOR], fs, normals[keep])
    assert _is_closed(proxy.mesh) and len(proxy.mesh.faces) <= 500
    back = [leg for leg in parts[2:] if leg.bounds[0][2] < -0.15]
    seen = [_box(leg.bounds[0], [leg.bounds[1][0], 0.28, leg.bounds[1][2]]) for leg in back]  # their scanned part
    assert len(back) == 2 and all(_volume_in(proxy.mesh, leg) > 0.98 for leg in seen)
    assert _volume_in(proxy.mesh, stray) < 0.02
    monkeypatch.setattr(voxel_fill, "HANGING_SHARE", 2.0)  # no cluster hangs: the legs' voxels are dropped
    without = make_proxy(pts[keep], ProxyOptions(), [FLOOR], fs, normals[keep])
    assert all(_volume_in(without.mesh, leg) < 0.1 for leg in seen)


def _placed(parts: list[trimesh.Trimesh], turn_deg: float, at) -> list[trimesh.Trimesh]:
    """Copies of ``parts`` turned about +Y by ``turn_deg`` and moved to ``at`` (x, y, z)."""
    out = []
    for p in parts:
        q = p.copy()
        q.apply_transform(trimesh.transformations.rotation_matrix(np.radians(turn_deg), [0, 1, 0]))
        q.apply_translation(at)
        out.append(q)
    return out


def _chairs_at_a_table():
    """Two chairs of one design at a table, the cameras on one side (``test_chair_behind_a_table_...``): (name →
    (visible points, their normals, proxy) for "near", "far" and "table"; the FreeSpace; the near and the far
    chair's parts)."""
    near = _placed(_chair(), 180.0 + 8.0, [0.1, 0.0, 0.72])  # back away from the table, a little askew
    far = _placed(_chair(), -5.0, [-0.15, 0.0, -0.72])
    table = [_box([-0.6, 0.71, -0.4], [0.6, 0.75, 0.4])]
    table += [_box([x - 0.025, 0.0, z - 0.025], [x + 0.025, 0.71, z + 0.025]) for x in (-0.55, 0.55)
              for z in (-0.35, 0.35)]  # fmt: skip
    floor = _box([-4, -0.1, -4], [4, 0.0, 4])
    meshes = [trimesh.util.concatenate(near), trimesh.util.concatenate(far), trimesh.util.concatenate(table), floor]
    views = []
    for a in np.radians(np.arange(25.0, 160.0, 15.0)):  # the near side only
        eye = [2.2 * np.cos(a), 1.5, 2.2 * np.sin(a)]
        views.append(depth_view(meshes, eye, [0.0, 0.5, 0.0]))
    fs = free_space(views)
    made = {}
    for name, mesh in zip(("near", "far", "table"), meshes[:3], strict=True):
        pts, normals = sample_faces(np.asarray(mesh.vertices), np.asarray(mesh.faces), 0.01)
        keep = visible(pts, views)
        made[name] = (pts[keep], normals[keep], make_proxy(pts[keep], ProxyOptions(), [FLOOR], fs, normals[keep]))
    return made, fs, near, far


def test_a_placement_is_made_exact_on_the_twins_planes():
    """The seen sides of a chair (the back of its back, its seat's top and one side, 1 cm samples) placed from 1.4 cm
    and 1 degree off onto the same chair's surface sampled 2 cm apart: point to point it stops millimetres off
    (measured 2.1 mm, 0.12 degrees), on the planes it is exact."""
    import usdanim.proxies.repeats as repeats
    from usdanim.proxies.facing_pairs import FacingGrid
    from usdanim.proxies.voxel_fill import thin_index

    chair = trimesh.util.concatenate([_box([-0.22, 0.40, -0.22], [0.22, 0.45, 0.22]),
                                      _box([-0.22, 0.45, -0.22], [0.22, 0.92, -0.18])])  # fmt: skip
    target, target_normals = sample_faces(np.asarray(chair.vertices), np.asarray(chair.faces), 0.02)
    thin = thin_index(target, repeats.CELL)
    target, target_normals = target[thin], target_normals[thin]
    source, source_normals = sample_faces(np.asarray(chair.vertices), np.asarray(chair.faces), 0.01)
    seen = (source_normals[:, 2] < -0.9) | (source_normals[:, 1] > 0.9) | (source_normals[:, 0] > 0.9)
    source, source_normals = source[seen], source_normals[seen]
    tree = FacingGrid(target, target_normals, repeats.REACH)
    start = repeats.refine(source, source_normals, target, target_normals, tree, np.radians(1.0),
                           np.array([0.01, 0.0, 0.01]), True)  # fmt: skip
    placed = repeats.onto_planes(source, source_normals, target, target_normals, tree, start, True)
    assert np.linalg.norm(placed.shift) < 1e-4 and abs(placed.turn) < np.radians(0.01)
    assert placed.share > 0.95


def test_a_placement_slid_along_a_chairs_back_is_slid_back():
    """The seen side of a chair's back (its back face and top, 1 cm samples) placed 14 cm along the same chair's
    surface: point to point it slides back only half way and stops, 0.82 of its points still on the chair (measured
    7.5 cm off); tried again from either side, it comes back to its place (measured 5 mm off, 0.97 on it)."""
    import usdanim.proxies.repeats as repeats
    from usdanim.proxies.facing_pairs import FacingGrid
    from usdanim.proxies.voxel_fill import thin_index

    chair = trimesh.util.concatenate(_chair())
    target, target_normals = sample_faces(np.asarray(chair.vertices), np.asarray(chair.faces), 0.02)
    thin = thin_index(target, repeats.CELL)
    target, target_normals = target[thin], target_normals[thin]
    back = _chair()[1]
    source, source_normals = sample_faces(np.asarray(back.vertices), np.asarray(back.faces), 0.01)
    seen = (source_normals[:, 2] < -0.9) | (source_normals[:, 1] > 0.9)
    source, source_normals = source[seen], source_normals[seen]
    tree = FacingGrid(target, target_normals, repeats.REACH)
    stuck = repeats.refine(source, source_normals, target, target_normals, tree, 0.0, np.array([0.14, 0.0, 0.0]), True)
    assert stuck.shift[0] > 0.05 and stuck.share < 0.9
    placed = repeats.unstuck(source, source_normals, target, target_normals, tree, stuck, True)
    assert np.linalg.norm(placed.shift) < 0.01 and placed.share > 0.95


def test_chair_behind_a_table_is_completed_by_the_chair_seen_whole():
    """Two chairs of one design at a table, the cameras on one side: the near chair is seen whole, the far one only
    by its back above the table top and its legs under it (its seat is behind the table in every frame).
    Registered onto the near chair's proxy, the far chair takes the near one's seat and legs, facing the table (its
    back's seen face says which way); the near chair, seen whole, is left as it was, and the table is no twin of a
    chair."""
    from usdanim.proxies.repeats import completed_by_twin

    made, fs, near, far = _chairs_at_a_table()
    truth = {k: trimesh.boolean.union(v, engine="manifold") for k, v in (("near", near), ("far", far))}
    alone = _iou(made["far"][2].mesh, truth["far"])
    assert alone < 0.75  # its back, legs glimpsed under the table top, a sliver of its seat
    pts, normals, own = made["far"]
    done = completed_by_twin(own, pts, normals, [made["table"][2], made["near"][2]], fs, [FLOOR], 0.05, 500)
    assert done is not None and _is_closed(done.mesh) and len(done.mesh.faces) <= 500
    assert _iou(done.mesh, truth["far"]) >= _floor_within(far, 0.005)
    seat = _placed([_box([-0.18, 0.41, -0.1], [0.18, 0.44, 0.18])], -5.0, [-0.15, 0.0, -0.72])[0]
    assert _volume_in(done.mesh, seat) > 0.9
    behind = _placed([_box([-0.18, 0.3, -0.6], [0.18, 0.44, -0.3])], -5.0, [-0.15, 0.0, -0.72])[0]
    assert _volume_in(done.mesh, behind) < 0.02  # not a seat on the side away from the table
    pts, normals, own = made["near"]
    assert completed_by_twin(own, pts, normals, [made["far"][2]], fs, [FLOOR], 0.05, 500) is None
    pts, normals, own = made["table"]
    assert completed_by_twin(own, pts, normals, [made["near"][2]], fs, [FLOOR], 0.05, 500) is None


def test_the_floor_reaches_the_wall_behind_what_stands_against_it():
    """A 4 x 4 m floor whose strip behind a sofa against the wall (0.8 x 1.5 m) no frame saw: a notch open to the wall,
    not a hole, which the outline left out (five synth rooms: 10-41 % of the floor). The wall's foot closes it; the
    outline stays on the room side of the wall's far face."""
    from usdanim.proxies.room_proxies import outline

    g = np.arange(-2.0, 2.0, 0.02) + 0.01
    x, z = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    seen = ~((x > 1.2) & (np.abs(z) < 0.75))
    floor = np.column_stack([x[seen], z[seen]])
    wall = np.column_stack([np.full(200, 2.02), np.linspace(-2.0, 2.0, 200)])
    closed, open_ = outline(floor, wall), outline(floor)
    assert 16.0 - 0.2 < closed.area() < 16.0 + 4.0 * 0.05 + 0.2  # out to the wall's cells
    assert abs(open_.area() - (16.0 - 0.8 * 1.5)) < 0.2  # the unseen 0.8 × 1.5 m left out
    inside = m3.CrossSection.square((0.2, 0.2)).translate((1.5, -0.1))
    assert (closed ^ inside).area() > 0.99 * 0.04 and (open_ ^ inside).area() < 0.01 * 0.04
    beyond = m3.CrossSection.square((0.5, 4.0)).translate((2.1, -2.0))
    assert (closed ^ beyond).area() == 0.0


def test_a_vase_is_completed_all_round_not_by_a_vase_of_another_size():
    """Two vases on the floor, one seen from the front only, the other 1.2 cm wider and 5 cm taller seen all round
    (seed 5 at 150 frames: the smaller one's proxy became the larger's, 0.81 -> 0.56, p95 2.1 voxels): a round
    thing completed all round by turning is not completed by another of its label."""
    from types import SimpleNamespace

    from usdanim.commands.build import BuildOptions, object_proxies
    from usdanim.geometry import TriMesh

    small = _frustum(0.0, 0.25, 0.083, 0.05, centre=(0.0, 0.0))
    large = _frustum(0.0, 0.30, 0.095, 0.057, centre=(1.0, 0.0))
    views = [depth_view([small, large], [x, 1.2, -1.5], [0.5, 0.2, 0.0]) for x in (0.0, 0.5, 1.0)]
    views += ring_of_views([small, large], [1.0, 0.2, 0.0], 0.7, 1.0, count=8)[::2]
    free = free_space(views)
    vertices, faces, objects = [], [], []
    for k, (mesh, name) in enumerate(((small, "vase_00"), (large, "vase_01"))):
        v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
        seen = f[visible(v[f].mean(axis=1), views[:3] if k == 0 else views, tolerance=0.02)]
        first = sum(len(x) for x in faces)
        objects.append(SimpleNamespace(name=name, label="vase", faces=np.arange(first, first + len(seen))))
        faces.append(seen + sum(len(x) for x in vertices))
        vertices.append(v)
    model = SimpleNamespace(mesh=TriMesh(np.vstack(vertices), np.vstack(faces)), objects=objects,
                            segmentation=SimpleNamespace(planes=[]))  # fmt: skip
    proxies = object_proxies(model, BuildOptions(), free)
    assert proxies["vase_00"].revolved and proxies["vase_01"].revolved
    assert _iou(proxies["vase_00"].mesh, small) > 0.85  # the larger vase brought there scores 0.62
    assert proxies["vase_00"].mesh.vertices[:, 1].max() < 0.26


def test_a_surface_the_frames_saw_through_under_a_seat_fills_no_voxels(monkeypatch):
    """A chair whose fused mesh has a sheet 3 cm under its seat, facing down (TSDF fusion leaves one where no frame
    faced the seat's underside), seen from above and from cameras low down that see under the seat: the sheet's
    points are left out of the voxels, and the layer under the seat stays empty (measured IoU 0.90, the space under
    the seat 0.17 filled; 0.81 and 0.39 with the sheet's voxels)."""
    import usdanim.proxies.free_space as free_space_module

    parts = _chair()
    mesh = trimesh.util.concatenate(parts)
    room = _room_walls()
    views = ring_of_views([mesh, room], [0.0, 0.4, 0.0], 1.8, 1.5, 8)
    views += ring_of_views([mesh, room], [0.0, 0.3, 0.0], 1.8, 0.25, 8)  # low down: under the seat
    pts, normals = sample_faces(np.asarray(mesh.vertices), np.asarray(mesh.faces), 0.01)
    keep = visible(pts, views)
    xs = np.arange(-0.2, 0.2001, 0.01)
    sheet = np.stack(np.meshgrid(xs, [0.37], xs), -1).reshape(-1, 3)
    sheet = sheet[np.min(np.abs(np.abs(sheet[:, [0, 2]]) - 0.19), axis=1) > 0.03]  # not in the legs
    points = np.vstack([pts[keep], sheet])
    normals = np.vstack([normals[keep], np.tile([0.0, -1.0, 0.0], (len(sheet), 1))])
    fs = free_space(views)
    assert free_space_module.seen_through(points, fs)[-len(sheet) :].mean() > 0.7
    assert free_space_module.seen_through(points, fs)[: -len(sheet)].mean() < 0.1
    truth = trimesh.boolean.union(parts, engine="manifold")
    under = _box([-0.15, 0.33, -0.15], [0.15, 0.395, 0.15])
    proxy = make_proxy(points, ProxyOptions(), [FLOOR], fs, normals)
    assert (
        _is_closed(proxy.mesh)
        and _iou(proxy.mesh, truth) >= _floor_within(parts, 0.005)
        and _volume_in(proxy.mesh, under) < 0.25
    )
    monkeypatch.setattr(free_space_module, "THROUGH_SHARE", 1.1)  # nothing seen through: the sheet fills its voxels
    filled = make_proxy(points, ProxyOptions(), [FLOOR], fs, normals)
    assert _iou(filled.mesh, truth) < 0.84 and _volume_in(filled.mesh, under) > 0.3


def test_only_boards_are_completed_as_slabs():
    """The top edge of a chair back (a strip 2 voxels wide, or 3 where the fusion rounded it backwards, but only 8 cm
    of points) is no board; a seat (6 × 6 voxels) is, down as deep as its seen part and at most two layers more (a
    chair back's full height under its top edge was filled as a slab: 14 cm thick on synth seed 3; the rounded
    edge gave the back of another chair 5 cm too much behind its top 15 cm)."""
    from usdanim.proxies.voxel_fill import slab_rectangles

    tops = np.zeros((12, 20, 12), dtype=bool)
    occupied = np.zeros_like(tops)
    tops[1:10, 18, 1:3] = True  # the back's top edge, 9 × 2
    occupied[1:10, 8:19, 1:3] = True  # the back under it, 11 layers
    tops[2:8, 8, 4:10] = True  # a seat in an L: its corner (5..7, 7..9) hidden
    tops[5:8, 8, 7:10] = False
    occupied[2:8, 7:9, 4:10] = True
    occupied[5:8, 7:9, 7:10] = False
    out = slab_rectangles(tops, occupied)
    assert not out[:, 9:, :].any()  # nothing from the back's edge
    assert out[2:8, 7:9, 4:10].all() and out.sum() == 6 * 6 * 2  # the seat's rectangle, its two layers
    # the fusion rounds the back's top edge backwards: 3 voxels of tops on this grid, 1.6 voxels (8 cm) of points
    tops[1:10, 18, 0] = True
    rng = np.random.default_rng(0)
    edge = np.column_stack([rng.uniform(1, 10, 400), np.full(400, 18.5), rng.uniform(0.6, 2.2, 400)])
    seat = np.column_stack([rng.uniform(2, 8, 400), np.full(400, 8.5), rng.uniform(4, 10, 400)])
    seat = seat[~((seat[:, 0] >= 5) & (seat[:, 2] >= 7))]
    assert slab_rectangles(tops, occupied)[:, 9:, :].any()  # by voxels alone, the edge is a board
    out = slab_rectangles(tops, occupied, np.vstack([edge, seat]))
    assert not out[:, 9:, :].any() and out[2:8, 7:9, 4:10].all() and out.sum() == 6 * 6 * 2
