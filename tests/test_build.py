"""``usdanim build`` on a synthetic scan: measured against ground truth, and the stage contract of DESIGN.md."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from conftest import shared_data
from pxr import Gf, Kind, Sdf, Usd, UsdGeom

import usdanim.commands.build as build_module
from usdanim.commands.build import BuildOptions, build
from usdanim.commands.evaluation import evaluate
from usdanim.geometry import TriMesh, smoothed_face_normals
from usdanim.proxies.object_proxy import ProxyOptions, make_proxy, sample_faces
from usdanim.reconstruction.mesh_cleanup import face_components
from usdanim.reconstruction.plane_classes import classify_planes
from usdanim.reconstruction.planes import Plane, segment_planes
from usdanim.usd.read import open_stage, scan_to_stage, subsets


def test_reconstruction_and_floor_meet_the_goals(built_scene, synth_scan):
    metrics = evaluate(built_scene, synth_scan)
    assert metrics["mesh"]["fscore"] >= 0.90, metrics
    assert metrics["mesh"]["accuracy_mean_m"] < 0.02
    assert metrics["floor"]["floor_normal_error_deg"] < 1.0
    assert metrics["floor"]["floor_height_error_m"] < 0.02


def test_every_layer_carries_the_contract_metadata(built_scene):
    for name in ("scene.usda", "layers/scan.usdc", "layers/planes.usda", "layers/objects.usda", "layers/proxies.usda"):
        layer = Sdf.Layer.FindOrOpen(str(built_scene / name))
        assert layer.defaultPrim == "World", name
        assert layer.timeCodesPerSecond == 30, name
        assert layer.pseudoRoot.GetInfo("upAxis") == "Y", name
        assert layer.pseudoRoot.GetInfo("metersPerUnit") == 1.0, name
        assert layer.customLayerData["usdanim:version"]


def test_stage_composes_world_mesh_and_floor(built_scene):
    stage = open_stage(built_scene / "scene.usda")
    assert list(stage.GetRootLayer().subLayerPaths) == [
        "layers/proxies.usda", "layers/objects.usda", "layers/planes.usda", "layers/scan.usdc"
    ]  # fmt: skip
    world = stage.GetDefaultPrim()
    assert world.GetPath() == "/World" and world.IsA(UsdGeom.Xform)
    assert Usd.ModelAPI(world).GetKind() == Kind.Tokens.assembly
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Scan/Mesh"))
    points = np.asarray(mesh.GetPointsAttr().Get())
    n_faces = len(mesh.GetFaceVertexCountsAttr().Get())
    ok, why = UsdGeom.Mesh.ValidateTopology(mesh.GetFaceVertexIndicesAttr().Get(),
                                            mesh.GetFaceVertexCountsAttr().Get(), len(points))  # fmt: skip
    assert ok, why
    assert len(mesh.GetDisplayColorPrimvar().Get()) == len(points)
    assert mesh.GetDisplayColorPrimvar().GetInterpolation() == UsdGeom.Tokens.vertex
    assert len(mesh.GetNormalsAttr().Get()) == len(points)
    planes = subsets(stage, "plane")  # face indices of the whole scan: the room's mesh, then the objects'
    assert "floor" in planes and any(k.startswith("wall_") for k in planes)
    from usdanim.usd.read import scan_mesh

    whole = scan_mesh(stage)
    floor_y = whole.vertices[whole.faces[planes["floor"]].ravel(), 1]
    assert abs(np.median(floor_y)) < 0.01 and np.percentile(np.abs(floor_y), 95) < 0.03
    all_faces = np.concatenate(list(planes.values()))
    assert len(np.unique(all_faces)) == len(all_faces)  # non-overlapping family
    assert all_faces.max() < len(whole.faces) and n_faces < len(whole.faces)
    assert UsdGeom.Subset.GetFamilyType(UsdGeom.Imageable(mesh.GetPrim()), "plane") == "nonOverlapping"


def test_scan_to_stage_is_a_typed_matrix_that_maps_cameras_above_the_floor(built_scene, synth_scan):
    layer = Sdf.Layer.FindOrOpen(str(built_scene / "scene.usda"))
    assert isinstance(layer.customLayerData["usdanim:scanToStage"], Gf.Matrix4d)
    assert layer.customLayerData["usdanim:options"]["voxel_size"] == 0.02
    m = scan_to_stage(open_stage(built_scene / "scene.usda"))
    assert np.allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-9)
    pose = np.loadtxt(synth_scan / "pose" / "0.txt")
    camera = m @ pose
    assert 1.3 < camera[1, 3] < 1.9  # the synthetic camera walks at eye height


def test_rebuild_gives_byte_identical_usda_layers(built_scene, synth_scan, tmp_path, monkeypatch):
    """The same layers byte for byte, also on one core: the per-object steps run on every core the build may use
    (``progress.track_tasks``), in any order, and keep the objects' order."""
    from usdanim.progress import cores

    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert cores() == 1
    again = build(synth_scan, tmp_path / "again").parent
    for name in ("scene.usda", "layers/planes.usda", "layers/objects.usda", "layers/proxies.usda"):
        assert (again / name).read_bytes() == (built_scene / name).read_bytes(), name


def _noisy_room(rng) -> TriMesh:
    """A closed 4 × 2.5 × 3 m box room seen from inside (normals inwards), finely triangulated, with 3 mm noise,
    plus a 0.5 m high platform on the floor, tilted by 7° as a scan's pose frame would be."""
    import trimesh

    room = trimesh.creation.box(extents=(4.0, 2.5, 3.0))
    room.invert()
    room.apply_translation([0, 1.25, 0])
    platform = trimesh.creation.box(extents=(0.8, 0.5, 0.8))
    platform.apply_translation([1.0, 0.25, 0.5])
    mesh = trimesh.util.concatenate([room, platform])
    mesh = mesh.subdivide_to_size(0.04)
    v = np.asarray(mesh.vertices) + rng.normal(0, 0.003, (len(mesh.vertices), 3))
    tilt = trimesh.transformations.rotation_matrix(np.deg2rad(7), [1, 0, 0.3])
    return TriMesh(v, np.asarray(mesh.faces, dtype=np.int64)).transformed(tilt), tilt


def test_octree_segmentation_finds_floor_walls_ceiling_and_platform():
    mesh, tilt = _noisy_room(np.random.default_rng(0))
    seg = segment_planes(mesh)
    big = [p for p in seg.planes if p.area > 0.3]
    assert len(big) == 6 + 5  # 4 walls, floor, ceiling; the platform's top and 4 sides
    assert np.mean(seg.face_plane >= 0) > 0.95
    # back to the room frame: classes from normals and heights
    from usdanim.reconstruction.plane_classes import transform_plane

    inv = np.linalg.inv(tilt)
    planes = [transform_plane(p, inv) for p in seg.planes]
    room = mesh.transformed(inv)
    classify_planes(planes, seg.face_plane, room.vertices, room.faces, np.array([1.5]))
    by_area = {p.label: 0.0 for p in planes}
    for p in planes:
        by_area[p.label] += p.area
    assert by_area["floor"] == pytest.approx(4 * 3 - 0.64, rel=0.03)
    assert by_area["ceiling"] == pytest.approx(12, rel=0.03)
    assert by_area["wall"] == pytest.approx(2 * 2.5 * 7, rel=0.03)
    assert by_area["horizontal"] == pytest.approx(0.64, rel=0.1)


def _quad(x0, x1, y0, y1, z) -> tuple[np.ndarray, np.ndarray]:
    """A vertical rectangle at depth ``z``: (4, 3) corners, (2, 3) faces."""
    corners = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], dtype=float)
    return corners, np.array([[0, 1, 2], [0, 2, 3]])


@pytest.mark.parametrize("gap", [0.015, 0.045, 0.2])
def test_bookcase_back_before_a_wall_is_not_a_wall_but_the_walls_other_segment_is(gap):
    """A bookcase's back, 1.8 m tall and 0.8 m wide, ``gap`` in front of the wall it stands against, has nothing
    scanned 15 cm behind it; it is the bookcase's, not the room's (a wall there cuts the bookcase's proxy off at
    its back). The same wall's other segment, split off by the bookcase and 5 mm behind the first, stays a wall."""
    quads = [_quad(-2.0, 2.0, 0.0, 2.5, 3.0), _quad(-0.4, 0.4, 0.0, 1.8, 3.0 - gap - 0.025),
             _quad(2.0, 3.0, 0.0, 2.5, 3.005)]  # fmt: skip
    vertices = np.vstack([q[0] for q in quads])
    faces = np.vstack([q[1] + 4 * k for k, q in enumerate(quads)])
    face_plane = np.repeat(np.arange(3), 2)
    planes = [Plane(np.array([0.0, 0.0, -1.0]), -float(v[:, 2].mean()), v.mean(axis=0),
                    float(np.ptp(v[:, 0]) * np.ptp(v[:, 1]))) for v, _ in quads]  # fmt: skip
    classify_planes(planes, face_plane, vertices, faces, np.array([1.5]))
    assert [p.label for p in planes] == ["wall", "other", "wall"]


def test_plane_segmentation_handles_empty_and_tiny_meshes():
    empty = TriMesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    assert len(segment_planes(empty).planes) == 0
    tri = TriMesh(np.array([[0, 0, 0], [1, 0, 0], [0, 0, 1.0]]), np.array([[0, 1, 2]]))
    seg = segment_planes(tri)
    assert seg.face_plane.shape == (1,)


def _grid_mesh(heights: np.ndarray) -> TriMesh:
    """A 1 cm grid of vertices at ``heights`` (h, w) m above y = 0, two triangles per square, facing +Y."""
    h, w = heights.shape
    x, z = np.meshgrid(np.arange(w) * 0.01, np.arange(h) * 0.01)
    vertices = np.column_stack([x.ravel(), heights.ravel(), z.ravel()])
    i = (np.arange(h - 1)[:, None] * w + np.arange(w - 1)[None, :]).ravel()
    faces = np.concatenate([np.stack([i, i + w, i + 1], 1), np.stack([i + 1, i + w, i + w + 1], 1)])
    return TriMesh(vertices, faces.astype(np.int64))


def test_face_centroids_normals_areas_and_smoothing_are_numpys_to_the_bit():
    rng = np.random.default_rng(9)
    vertices = rng.normal(0.0, 1.0, (500, 3))
    faces = rng.integers(0, 500, (2000, 3))
    faces[:5, 1] = faces[:5, 0]  # degenerate faces: zero area, zero normal
    mesh = TriMesh(vertices, faces)
    tri = vertices[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(cross, axis=1)
    normals, areas = mesh.face_normals_areas()
    assert np.array_equal(mesh.face_centroids(), tri.mean(axis=1))
    assert np.array_equal(normals, cross / np.maximum(norm, 1e-20)[:, None]) and np.array_equal(areas, 0.5 * norm)
    smooth = normals
    for _ in range(2):  # the neighbourhood average as numpy's bincount and corner sum give it
        weighted = np.repeat(smooth * areas[:, None], 3, axis=0)
        vertex = np.stack([np.bincount(faces.ravel(), weighted[:, k], minlength=500) for k in range(3)], axis=1)
        smooth = vertex[faces].sum(axis=1)
        smooth /= np.maximum(np.linalg.norm(smooth, axis=1), 1e-20)[:, None]
    assert np.array_equal(smoothed_face_normals(mesh), smooth)
    broken = TriMesh(vertices, np.vstack([faces, [[0, 1, 500]]]))  # a vertex the mesh lacks: numpy's IndexError
    for call in (broken.face_centroids, broken.face_normals_areas, lambda: smoothed_face_normals(broken)):
        with pytest.raises(IndexError, match="vertex 500 of a mesh of 500"):
            call()


def test_smoothed_face_normals_calm_a_noisy_floor_and_leave_a_flat_one_exact():
    rng = np.random.default_rng(4)
    flat = _grid_mesh(np.zeros((30, 40)))
    assert np.array_equal(smoothed_face_normals(flat), np.tile([0.0, 1.0, 0.0], (len(flat.faces), 1)))
    noisy = _grid_mesh(rng.normal(0.0, 0.002, (30, 40)))  # 2 mm of depth noise on 1 cm faces
    raw = noisy.face_normals_areas()[0]
    assert np.array_equal(smoothed_face_normals(noisy, 0), raw)
    angle = {k: np.degrees(np.arccos(np.clip(smoothed_face_normals(noisy, k)[:, 1], -1, 1))) for k in (0, 1, 2)}
    assert np.median(angle[0]) > 12.0  # the raw faces point every which way
    assert np.median(angle[1]) < 0.5 * np.median(angle[0])
    assert np.median(angle[2]) < 0.75 * np.median(angle[1])  # each round calms them further
    assert np.allclose(np.linalg.norm(smoothed_face_normals(noisy), axis=1), 1.0)


@pytest.mark.slow
def test_real_scan_up_axis_matches_gravity_and_its_parts_get_proxies(tmp_path, monkeypatch):
    scan = shared_data("rgbd/7scenes_redkitchen_0-299")
    captured = {}
    real_object_proxies = build_module.object_proxies

    def capture(model, options, free):
        captured.update(model=model, free=free)
        return real_object_proxies(model, options, free)

    monkeypatch.setattr(build_module, "object_proxies", capture)
    build(scan, tmp_path / "kitchen", BuildOptions())
    m = scan_to_stage(open_stage(tmp_path / "kitchen" / "scene.usda"))
    gravity = np.loadtxt(scan / "gravity-direction.txt")
    up = m[:3, :3].T @ np.array([0.0, 1.0, 0.0])
    angle = np.degrees(np.arccos(np.clip(up @ (-gravity / np.linalg.norm(gravity)), -1, 1)))
    assert angle < 3.0
    # The scan has no detections: the largest connected parts off the floor and walls (counters, appliances,
    # clutter) stand in for objects. Real noise, holes and odd shapes: every proxy closed and within budget.
    model, free = captured["model"], captured["free"]
    seg = model.segmentation
    structure = np.array([p.label in ("floor", "wall", "ceiling") for p in seg.planes] + [False])
    faces = np.nonzero(~structure[seg.face_plane])[0]
    part = face_components(model.mesh.faces[faces], len(model.mesh.vertices))
    ids, counts = np.unique(part, return_counts=True)
    blockers = build_module.proxy_blockers(seg.planes)
    for c in ids[np.argsort(-counts)][:6]:
        points, normals = sample_faces(model.mesh.vertices, model.mesh.faces[faces[part == c]], 0.02)
        for solid in (False, True):
            proxy = make_proxy(points, ProxyOptions(solid_inside=solid), blockers, free, normals)
            t = trimesh.Trimesh(proxy.mesh.vertices, proxy.mesh.faces, process=False)
            assert t.is_watertight and t.is_winding_consistent and t.volume > 0 and len(t.faces) <= 500


def test_up_axis_when_walls_outweigh_the_floor():
    """Walls scanned up high outweigh a floor half hidden by furniture, so a wall's axis scores best by plane
    area alone (41 against 34 here); the cameras, held upright and pitched down, tell the vertical apart."""
    from usdanim.reconstruction.gravity import estimate_up
    from usdanim.reconstruction.planes import Plane
    from usdanim.synth.camera_path import look_at

    turn = trimesh.transformations.random_rotation_matrix(np.random.default_rng(4).random(3))[:3, :3]  # scan frame
    room = [([0, 1, 0], 10.0), ([1, 0, 0], 12.0), ([-1, 0, 0], 12.0), ([0, 0, 1], 12.0), ([0, 0, -1], 12.0)]
    planes = [Plane(turn @ np.array(n, float), 0.0, np.zeros(3), area) for n, area in room]
    poses = []
    for a in np.linspace(0, 2 * np.pi, 24, endpoint=False):  # a loop looking across the room, 30 degrees down
        eye = np.array([np.cos(a), 1.6, np.sin(a)])
        pose = look_at(eye, eye + [-np.cos(a) * np.cos(0.5), -np.sin(0.5), -np.sin(a) * np.cos(0.5)])
        pose[:3, :3] = turn @ pose[:3, :3]
        pose[:3, 3] = turn @ eye
        poses.append(pose)
    up = estimate_up(planes, np.array(poses))
    assert np.degrees(np.arccos(np.clip(up @ (turn @ [0.0, 1.0, 0.0]), -1, 1))) < 0.5
