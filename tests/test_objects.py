"""Object instances from 2D detections: vocabulary, association, the objects layer, and accuracy against
ground truth on synthetic scans."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import copy_frames
from pxr import Kind, Usd, UsdGeom, UsdSemantics

from usdanim.commands.build import build
from usdanim.commands.evaluation import evaluate
from usdanim.objects.association import assign, iou_matrix, iou_matrix_per_pair
from usdanim.objects.labels import is_structure, normalize, prim_name
from usdanim.usd.read import open_stage, subsets


@pytest.mark.parametrize(
    "phrase, label",
    [("Chairs", "chair"), ("couch", "sofa"), ("BOOKSHELVES", "shelf"), ("bookshelf", "shelf"),
     ("Tables ", "table"), ("trash bins", "trash can"), ("boxes", "box"), ("glasses", "glass"), ("TV", "monitor"),
     ("wood floor", "wood floor")],
)  # fmt: skip
def test_phrases_normalise_to_vocabulary(phrase, label):
    assert normalize(phrase) == label


def test_structure_and_prim_names():
    assert is_structure("floor") and is_structure("wall") and is_structure(normalize("Walls"))
    assert not is_structure("table") and not is_structure("picture")
    assert prim_name("trash can") == "trash_can" and prim_name("3d printer") == "_3d_printer"


def test_iou_matrix_matches_the_per_pair_loop_and_assignment_is_one_to_one():
    rng = np.random.default_rng(0)
    det = rng.integers(-1, 6, (60, 80))
    inst = rng.integers(-1, 9, (60, 80))
    assert np.allclose(iou_matrix(det, inst, 6, 9), iou_matrix_per_pair(det, inst, 6, 9))
    iou = np.array([[0.8, 0.1], [0.6, 0.3], [0.1, 0.2], [0.0, 0.05]])
    # detections 0 and 1 both want instance 0: the higher IoU keeps it, the other starts a new instance
    assert assign(iou, 0.25).tolist() == [0, -1, -1, -1]
    assert assign(np.array([[0.3, 0.5]]), 0.25).tolist() == [1]
    assert assign(np.array([[0.5], [0.5]]), 0.25).tolist() == [0, -1]  # a tie: the first detection keeps it
    assert assign(np.zeros((2, 0)), 0.25).tolist() == [-1, -1]  # no instance yet


@pytest.mark.parametrize("distance", [0.8, 1.5, 4.0])
def test_an_instance_is_seen_over_its_whole_footprint_and_not_behind_what_hides_it(distance):
    """An instance's 2 cm voxels, looked up from the next frame's depth, cover the board they came from, near or
    far (centres projected alone covered a ninth of a table beside the camera walk at 0.8 m, so its every
    detection started a new instance); where a nearer thing hides part of the board, that part is not the board's
    (the sensor's depth is the z-buffer)."""
    from usdanim.objects.instance import Instance, voxel_keys
    from usdanim.objects.instances import InstanceMap

    K = np.array([[577.0, 0, 320], [0, 577.0, 240], [0, 0, 1]])
    imap = InstanceMap(K, (480, 640))
    g = np.arange(-0.2, 0.2, 0.005)
    board = np.stack([*np.meshgrid(g, g), np.full((len(g), len(g)), distance)], -1).reshape(-1, 3)
    keys = np.unique(voxel_keys(board, 0.02))
    imap.instances = [Instance(0, keys)]
    imap.owners.update(keys, np.ones(len(keys), dtype=np.int64), 0)
    v, u = np.mgrid[0:480, 0:640]
    x, y = (u - 320) / 577.0 * distance, (v - 240) / 577.0 * distance
    on_board = (np.abs(x) < 0.2) & (np.abs(y) < 0.2)
    hidden = on_board & (x < 0)  # the board's left half behind a box 30 cm nearer
    depth = np.where(on_board, distance, 0.0).astype(np.float32)
    depth[hidden] = distance - 0.3
    cells, instances = imap._visible_instances(depth[::4, ::4].astype(np.float64).ravel(), np.eye(4))
    seen = np.zeros(120 * 160, dtype=bool)
    seen[cells[instances == 0]] = True
    seen = seen.reshape(120, 160)
    truth = (on_board & ~hidden)[::4, ::4]
    assert (seen & truth).sum() / (seen | truth).sum() > 0.9  # the rest: a voxel's width at the board's edges
    assert not (seen & hidden[::4, ::4]).any()


def test_voxel_owners_keep_the_instances_that_saw_each_voxel_most_as_a_dictionary_would():
    """The instance map's hash table against a plain dict, over 400 detections of 30 instances that make it grow
    16x: each voxel keeps the (up to) four instances whose detections saw it most often (a newcomer displaces the
    least seen only by having seen it more), and a key no instance holds has none."""
    from usdanim.objects.voxel_owners import OWNERS, VoxelOwners

    rng = np.random.default_rng(3)
    owners, reference, seen = VoxelOwners(bits=10), {}, {}
    pool = rng.integers(0, 1 << 62, 20_000)
    for _ in range(400):
        instance = int(rng.integers(0, 30))
        keys = np.unique(rng.choice(pool[: int(rng.integers(2_000, 20_000))], int(rng.integers(1, 400))))
        counts = []
        for k in keys.tolist():
            count = seen[instance, k] = seen.get((instance, k), 0) + 1
            counts.append(count)
            held = reference.setdefault(k, [])
            mine = [c for c, (o, _) in enumerate(held) if o == instance]
            if mine:
                held[mine[0]] = (instance, count)
            elif len(held) < OWNERS:
                held.append((instance, count))
            else:
                least = min(range(OWNERS), key=lambda c: held[c][1])
                if count > held[least][1]:
                    held[least] = (instance, count)
        owners.update(keys, np.array(counts), instance)
    queries = np.concatenate([pool, rng.integers(0, 1 << 62, 5_000)])
    got = owners.owners(queries)
    expected = [sorted(o for o, _ in reference.get(k, [])) for k in queries.tolist()]
    assert len(owners) == len(reference) > 16 * 512
    assert [sorted(row[row >= 0].tolist()) for row in got] == expected
    assert sum(len(h) == OWNERS for h in reference.values()) > 1000  # full voxels, where the least seen went
    # a cell's three voxels along its ray, in order of preference: the owners of the first one anybody holds
    rows = rng.choice(queries, (3, 4_000))
    place, instance = owners.first_held(rows)
    want = []
    for i in range(rows.shape[1]):
        first = next((k for k in rows[:, i].tolist() if reference.get(k)), None)
        want += [(i, o) for o in sorted(o for o, _ in reference.get(first, []))]
    assert sorted(zip(place.tolist(), instance.tolist(), strict=True)) == want
    assert 0 < len(set(place.tolist())) < rows.shape[1]  # some places have none held


def test_a_frames_cells_see_the_owners_of_the_first_voxel_held_along_their_ray():
    """``VoxelOwners.seen_along`` (a frame's cell keys computed and looked up in one compiled pass, each offset's
    brick kept from cell to cell) gives cell for cell what ``first_held`` gives for the keys ``ray_voxel_keys``
    computes for the same cells and offsets, where a dozen overlapping instances hold voxels in front of, on and
    behind the surface seen, and some cells have no depth."""
    from usdanim.objects.instance import ray_voxel_keys, voxel_keys
    from usdanim.objects.voxel_owners import VoxelOwners

    rng = np.random.default_rng(11)
    v, u = np.mgrid[0:480:4, 0:640:4]
    rays = np.column_stack([((u - 320) / 577.0).ravel(), ((v - 240) / 577.0).ravel()])
    inverse_length = 1 / np.linalg.norm(np.column_stack([rays, np.ones(len(rays))]), axis=1)
    z = 2.0 + 0.3 * np.sin(5 * rays[:, 0]) + rng.normal(0, 0.01, len(rays))
    z[rng.random(len(z)) < 0.1] = 0.0  # no depth
    pose = np.eye(4)
    pose[:3, :3] = [[np.cos(0.4), 0, np.sin(0.4)], [0, 1, 0], [-np.sin(0.4), 0, np.cos(0.4)]]
    pose[:3, 3] = [1.3, 0.8, -2.1]
    owners = VoxelOwners(bits=4)
    offsets = np.array([0.0, -0.02, 0.02])
    seen = np.flatnonzero(z > 0)
    along = z[seen][None] + offsets[:, None] * inverse_length[seen][None]
    for instance in range(24):  # patches of the surface seen, some a voxel nearer or farther; each frame's look-up
        centre = rng.uniform(-0.4, 0.4, 2)  # after more of them, some seen again, some displacing others
        near = np.linalg.norm(rays - centre, axis=1) < rng.uniform(0.05, 0.25)
        depth = z[near] + rng.choice([-0.02, 0.0, 0.0, 0.02])
        cam = np.column_stack([rays[near] * depth[:, None], depth])
        keys = np.unique(voxel_keys(cam @ pose[:3, :3].T + pose[:3, 3], 0.02))
        owners.update(keys, rng.integers(1, 6, len(keys)), instance % 14)
        place, held = owners.first_held(ray_voxel_keys(rays[seen], along, pose, 0.02))
        cells, instances = owners.seen_along(z, rays, inverse_length, offsets, pose, 0.02)
        assert cells.tolist() == seen[place].tolist() and instances.tolist() == held.tolist()
    assert 1_000 < len(set(cells.tolist())) < len(seen) and len(set(instances.tolist())) == 14
    assert (np.bincount(cells) > 1).any()  # cells where instances overlap
    assert (np.bincount(cells) == 4).any()  # and where four do, the most a voxel keeps


def test_voxel_keys_of_depth_pixels_are_those_of_their_points():
    """``ray_voxel_keys`` (compiled, from a camera's rays and depths) gives the ``voxel_keys`` of the same points
    brought to the world, key for key, also for points on voxel boundaries and behind the origin."""
    from usdanim.objects.instance import key_bounds, key_ijk, ray_voxel_keys, voxel_keys

    rng = np.random.default_rng(7)
    rays = rng.uniform(-0.6, 0.6, (5_000, 2))
    depths = np.vstack([rng.uniform(0.1, 6.0, 5_000), np.round(rng.uniform(0.1, 6.0, 5_000) / 0.02) * 0.02])
    angle = 0.7
    pose = np.eye(4)
    pose[:3, :3] = [[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]]
    pose[:3, 3] = [-3.1, 1.4, 2.2]
    got = ray_voxel_keys(rays, depths, pose, 0.02)
    for row, z in zip(got, depths, strict=True):
        cam = np.column_stack([rays * z[:, None], z])
        want = voxel_keys(cam @ pose[:3, :3].T + pose[:3, 3], 0.02)
        assert np.array_equal(row, want)
    assert (key_ijk(got.ravel()) < 0).any()  # negative voxel indices too
    ijk = key_ijk(got.ravel())  # and the bounds of keys are those of their indices, negative ones too
    assert np.array_equal(key_bounds(got.ravel()), [ijk.min(axis=0), ijk.max(axis=0)])
    assert np.array_equal(key_bounds(got[0, 7:8]), [key_ijk(got[0, 7:8])[0]] * 2)


def test_an_instance_counts_each_voxel_once_per_detection_that_saw_it():
    """``Instance.add_voxels`` against a counter: detections with repeated keys (many pixels in one voxel) raise
    each voxel's count by one per detection; the voxels stay sorted and unique; each call returns the detection's
    unique keys and their counts after it."""
    from usdanim.objects.instance import Instance

    rng = np.random.default_rng(5)
    inst, counter = Instance(0), {}
    for _ in range(200):
        keys = rng.integers(0, 3_000, int(rng.integers(0, 500))) * 7919  # repeats within a detection
        unique, counts = inst.add_voxels(keys)
        for k in set(keys.tolist()):
            counter[k] = counter.get(k, 0) + 1
        assert unique.tolist() == sorted(set(keys.tolist()))
        assert counts.tolist() == [counter[k] for k in unique.tolist()]
    assert inst.voxels.tolist() == sorted(counter)
    assert inst.counts.tolist() == [counter[k] for k in sorted(counter)]
    assert max(counter.values()) > 10


def test_the_sensors_depth_and_its_metres_give_the_same_instances(synth_scan):
    """The build hands the instance map the sensor's uint16 depth and its scale (the step converts only the pixels
    it reads); a caller with float metres (``Frame.depth``) gets the same instances, voxel for voxel and count for
    count."""
    from usdanim.objects.instances import InstanceMap
    from usdanim.scan.reader import ReadOptions, ScanFolder

    scan = ScanFolder(synth_scan, ReadOptions(detections=True))
    frames = [f for f in scan.iter_frames() if f.detections is not None]
    raw, metres = (InstanceMap(scan.K_depth, frames[0].depth_raw.shape) for _ in range(2))
    for f in frames:
        raw.integrate(f.index, f.depth_raw, f.pose, f.detections, f.K_color_file, f.depth_scale)
        metres.integrate(f.index, f.depth, f.pose, f.detections, f.K_color_file)
    assert frames[0].depth_raw.dtype == np.uint16 and len(raw.instances) >= 10
    assert raw.stats == metres.stats
    for a, b in zip(raw.instances, metres.instances, strict=True):
        assert np.array_equal(a.voxels, b.voxels) and np.array_equal(a.counts, b.counts) and a.frames == b.frames


def _detections(*parts):
    """One 640x480 frame's detections: (label, (480, 640) bool mask) each, score 0.9, boxed round its mask."""
    from usdanim.scan.detections import Detection, FrameDetections

    mask = np.zeros((480, 640), dtype=np.uint8)
    found = []
    for value, (label, where) in enumerate(parts, 1):
        mask[where] = value
        rows, cols = np.nonzero(where)
        found.append(Detection(value, {label: 0.9}, (cols.min(), rows.min(), cols.max() + 1, rows.max() + 1)))
    return FrameDetections(mask, tuple(found))


def test_a_vase_the_tables_masks_bled_onto_is_seen_as_the_vase():
    """The table, seen first, took the vase's voxels in a few detections that bled onto it; the vase's own
    detections saw them more often, so a later frame sees the vase there, and its detection joins the vase
    (owned by the first instance to hold them, the vase became a new instance in every frame)."""
    from usdanim.objects.instances import InstanceMap

    K = np.array([[577.0, 0, 320], [0, 577.0, 240], [0, 0, 1]])
    imap = InstanceMap(K, (480, 640))
    v, u = np.mgrid[0:480, 0:640]
    vase = (np.abs(u - 320) < 40) & (np.abs(v - 240) < 60)
    table = (v > 300) & ~vase
    depth = np.where(vase, 1.9, np.where(v > 300, 2.0, 0.0)).astype(np.float32)  # one depth run with the table

    for k in range(3):  # the table's mask spills over the vase
        imap.integrate(k, depth, np.eye(4), _detections(("table", table | vase)), K)
    for k in range(3, 9):
        imap.integrate(k, depth, np.eye(4), _detections(("table", table), ("vase", vase)), K)
    assert len(imap.instances) == 2
    assert imap.instances[1].label == "vase" and imap.instances[1].detections == 6


def test_a_fragment_seen_once_merges_with_what_it_is_not_with_what_bled_onto_it():
    """A monitor fragment seen in one frame overlaps the table's bleeding (voxels seen in few of its detections) and
    the monitor's core: it joins the monitor, and the table stays a table (seed 23: such fragments merged into
    the table and outvoted its label)."""
    from usdanim.objects.instances import Instance, InstanceMap

    monitor_vox = np.arange(1000, 1400, dtype=np.int64)
    table_vox = np.arange(0, 1000, dtype=np.int64)
    table = Instance(0, np.concatenate([table_vox, monitor_vox]), scores={"table": 40.0}, frames=set(range(40)))
    table.counts = np.concatenate([np.full(1000, 30), np.full(400, 1)])  # the monitor is the table's bleeding
    table.detections = 40
    monitor = Instance(1, monitor_vox.copy(), np.full(400, 20), {"monitor": 20.0}, set(range(20)), 20)
    fragment = Instance(2, monitor_vox[::2].copy(), np.ones(200, dtype=np.int64), {"monitor": 30.0}, {50}, 1)
    imap = InstanceMap(np.eye(3), (480, 640))
    imap.instances = [table, monitor, fragment]
    kept = imap.finish()
    assert sorted(i.label for i in kept) == ["monitor", "table"]
    assert next(i for i in kept if i.label == "monitor").detections == 21


def test_a_chairs_seat_seen_apart_joins_the_chair_not_the_chair_beside_it():
    """A chair's back and legs (one instance, 51 frames) and its seat (another, 7 frames), which share no voxel:
    the seat lies within the chair's hull and joins it (seed 5 at 150 frames: the seat became a chair of its own,
    0.17 volume IoU); a second chair 10 cm beside the first shares no hull with it and stays a chair of its own."""
    from usdanim.objects.instance import Instance, voxel_keys
    from usdanim.objects.instances import InstanceMap

    def grid(lo, hi, step=0.02):
        axes = [np.arange(a, b, step) + step / 2 for a, b in zip(lo, hi, strict=True)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)

    def chair(x0):
        back = grid([x0, 0.45, 0.40], [x0 + 0.44, 0.93, 0.44])
        legs = np.vstack([grid([x0 + dx, 0.0, dz], [x0 + dx + 0.04, 0.41, dz + 0.04])
                          for dx in (0.0, 0.40) for dz in (0.0, 0.40)])  # fmt: skip
        seat = grid([x0, 0.41, 0.0], [x0 + 0.44, 0.45, 0.40])
        return np.vstack([back, legs]), seat

    def instance(i, points, frames, label="chair"):
        keys = np.unique(voxel_keys(points, 0.02))
        n = len(frames)
        return Instance(i, keys, np.full(len(keys), n), {label: float(n)}, set(frames), n)

    rest, seat = chair(0.0)
    other_rest, other_seat = chair(0.54)
    imap = InstanceMap(np.eye(3), (480, 640))
    imap.frames = 150
    imap.instances = [instance(0, rest, range(51)), instance(1, seat, range(60, 67)),
                      instance(2, np.vstack([other_rest, other_seat]), range(70, 120))]  # fmt: skip
    kept = imap.finish()
    assert sorted(len(i.frames) for i in kept) == [50, 58]
    whole = next(i for i in kept if len(i.frames) == 58)
    assert np.array_equal(whole.voxels, np.unique(voxel_keys(np.vstack([rest, seat]), 0.02)))
    imap.instances = [instance(0, rest, range(51)), instance(1, seat, range(60, 67), "table")]
    assert len(imap.finish()) == 2  # a table's top under a chair's back is no part of it


def test_objects_meet_the_goals_on_the_synthetic_scan(built_scene, synth_scan):
    metrics = evaluate(built_scene, synth_scan)["objects"]
    assert metrics["precision"] >= 0.9, metrics
    assert metrics["recall"] >= 0.9, metrics
    assert metrics["label_accuracy"] >= 0.9, metrics
    assert metrics["mean_iou"] >= 0.6, metrics


def test_objects_layer_follows_the_contract(built_scene):
    stage = open_stage(built_scene / "scene.usda")
    assert "layers/objects.usda" in stage.GetRootLayer().subLayerPaths
    objects = stage.GetPrimAtPath("/World/Objects").GetChildren()
    assert len(objects) >= 5
    from usdanim.usd.read import objects as read_objects

    faces = {name: f for name, (_, f) in read_objects(stage).items()}
    for prim in objects:
        label = prim.GetAttribute("userProperties:semanticClass").Get()
        assert prim.GetName().rsplit("_", 1)[0] == prim_name(label)
        assert prim.IsA(UsdGeom.Xform) and Usd.ModelAPI(prim).GetKind() == Kind.Tokens.component
        assert list(UsdSemantics.LabelsAPI(prim, "class").GetLabelsAttr().Get()) == [label]
        data = prim.GetCustomData()
        assert set(data) >= {"usdanim:score", "usdanim:labels", "usdanim:framesSeen"}
        assert abs(sum(data["usdanim:labels"].values()) - 1) < 1e-3 and data["usdanim:framesSeen"] >= 3
        assert data["usdanim:labels"][label] == pytest.approx(data["usdanim:score"], abs=1e-4)
        assert len(faces[prim.GetName()]) >= 20
        # its own scan faces: a mesh named after it, beside its proxy, so that importers show it by name
        scan = prim.GetChild(f"{prim.GetName()}_scan")
        assert scan.IsA(UsdGeom.Mesh) and len(UsdGeom.Mesh(scan).GetFaceVertexCountsAttr().Get()) == len(
            faces[prim.GetName()])  # fmt: skip
        assert prim.GetChild(f"{prim.GetName()}_proxy").IsA(UsdGeom.Mesh)
    all_faces = np.concatenate(list(faces.values()))
    assert len(np.unique(all_faces)) == len(all_faces)
    # no object takes floor or wall faces
    planes = subsets(stage, "plane")
    structure = np.concatenate([v for k, v in planes.items() if k == "floor" or k.startswith("wall_")])
    assert len(np.intersect1d(all_faces, structure)) == 0


def test_malformed_detections_are_skipped_counted_and_named(synth_scan, tmp_path, capsys):
    scan = copy_frames(synth_scan, tmp_path / "scan", 12, stride=2)
    (scan / "prediction").mkdir()
    src = synth_scan / "prediction"
    valid = sorted((synth_scan / "pose").glob("*.txt"), key=lambda p: int(p.stem))
    valid = [p for p in valid if np.isfinite(np.loadtxt(p)).all()][::2][:12]
    for k, pose in enumerate(valid):
        for suffix in ("_label.json", "_mask.png"):
            f = src / f"{pose.stem}{suffix}"
            if f.exists():
                (scan / "prediction" / f"{k}{suffix}").write_bytes(f.read_bytes())
    (scan / "prediction" / "3_label.json").write_text("{ not json")
    bad = {"mask": [{"value": 0, "label": "background"}, {"value": 1, "labels": {"chair": 7}}]}
    (scan / "prediction" / "5_label.json").write_text(json.dumps(bad))
    build(scan, tmp_path / "out")
    err = capsys.readouterr().err
    line = next(line for line in err.splitlines() if "detection files" in line)
    assert "skipped 2 detection files: 2 malformed detections" in line
    assert "3_label.json" in line and "5_label.json" in line


@pytest.mark.slow
def test_objects_meet_the_goals_on_a_second_seed(tmp_path):
    from usdanim.synth.generate import SynthOptions, synthesize

    scan = tmp_path / "scan7"
    synthesize(scan, SynthOptions(seed=7, frames=120))
    build(scan, tmp_path / "out7")
    metrics = evaluate(tmp_path / "out7", scan)
    objects = metrics["objects"]
    assert objects["precision"] >= 0.9 and objects["recall"] >= 0.9 and objects["label_accuracy"] >= 0.9, objects
    assert metrics["mesh"]["fscore"] >= 0.9 and metrics["floor"]["floor_normal_error_deg"] < 1.0


def test_a_face_both_instances_reach_goes_to_the_one_whose_detections_saw_it_most():
    """A nightstand's masks spill onto the edge of the bed beside it in a few frames: the bed's voxels there were
    seen in 40 of its 50 detections, the nightstand's in 3 of its 30. The faces on the bed's edge go to the bed even
    where the nightstand's voxel centre is the nearer one; faces only the nightstand reaches stay its own;
    structure none's. It is the share of each one's own detections that counts: a table seen 200 times spills onto
    a vase's foot in 20 of them, the vase's 20 detections saw it in 18, and the foot is the vase's; seen about as
    often by both, a face stays with the nearer voxel's."""
    from usdanim.objects.instance import Instance, voxel_keys
    from usdanim.objects.scene_objects import assign_faces

    voxel = 0.02
    cells = lambda pts: np.unique(voxel_keys(np.asarray(pts) + voxel / 2, voxel))  # noqa: E731
    bed_pts = [[x, 0.5, z] for x in np.arange(0.0, 0.4, voxel) for z in np.arange(0.0, 0.2, voxel)]
    stand_pts = [[x, 0.5, z] for x in np.arange(0.3, 0.6, voxel) for z in np.arange(0.0, 0.2, voxel)]
    bed, stand = Instance(0, voxels=cells(bed_pts)), Instance(1, voxels=cells(stand_pts))
    bed.counts, bed.detections = np.full(len(bed.voxels), 40), 50
    stand.counts, stand.detections = np.full(len(stand.voxels), 3), 30
    # on the bed's edge: one in a voxel only the nightstand's masks reached, nearer its centre than the bed's
    edge = np.array([[0.405, 0.51, 0.05], [0.395, 0.51, 0.11]])
    own = np.array([[0.52, 0.51, 0.05], [0.57, 0.51, 0.15]])  # only the nightstand's voxels reach these
    faces = np.vstack([edge, own, [[0.1, 0.5, 0.1]]])
    excluded = np.array([False, False, False, False, True])
    assert assign_faces(faces, [bed, stand], voxel, excluded).tolist() == [0, 0, 1, 1, -1]
    stand.counts = np.full(len(stand.voxels), 28)  # seen in nearly all the nightstand's detections: its own
    assert assign_faces(faces, [bed, stand], voxel, excluded).tolist()[:2] == [1, 1]
    table, vase = Instance(0, voxels=bed.voxels), Instance(1, voxels=stand.voxels)
    table.counts, table.detections = np.full(len(table.voxels), 20), 200
    vase.counts, vase.detections = np.full(len(vase.voxels), 18), 20
    assert assign_faces(faces, [table, vase], voxel, excluded).tolist()[:4] == [1, 1, 1, 1]
    vase.counts = np.full(len(vase.voxels), 3)  # 0.15 of the vase's, 0.1 of the table's: the nearer keeps it
    near_each = np.array([[0.295, 0.51, 0.05], [0.405, 0.51, 0.05]])  # nearer a voxel only the table, the vase has
    assert assign_faces(near_each, [table, vase], voxel, np.zeros(2, dtype=bool)).tolist() == [0, 1]


def test_faces_far_from_every_instance_are_not_asked_of_the_tree_and_none_within_reach_is_missed():
    """``assign_faces`` asks its k-d tree only of the faces a coarse grid says may have a voxel centre within
    reach (most of a room's faces, on walls and floor, have none): every face with a centre within reach is among
    them, whatever the scale, and most far ones are not."""
    from scipy.spatial import cKDTree

    from usdanim.objects.scene_objects import _maybe_within

    rng = np.random.default_rng(7)
    for reach, spread in [(0.03, 3.0), (0.0075, 1.0), (0.03, 20.0), (0.3, 40.0)]:
        centres = rng.uniform(0, spread, (300, 3))  # far apart for their reach
        way = rng.normal(size=(3000, 3))
        way *= rng.uniform(0, 0.99 * reach, (3000, 1)) / np.linalg.norm(way, axis=1)[:, None]  # any way, in reach
        near = centres[rng.integers(0, 300, 3000)] + way
        points = np.vstack([rng.uniform(-1, spread + 1, (20000, 3)), near])
        within = np.isfinite(cKDTree(centres).query(points, distance_upper_bound=reach)[0])
        asked = _maybe_within(points, centres, reach)
        assert within.sum() >= 3000 and not (within & ~asked).any()
        assert (asked & ~within).sum() < 0.5 * (~within).sum()


def test_a_face_proud_of_its_wall_plane_is_not_room_structure():
    """A wall's plane takes in faces within its merge distance (3 cm): a picture's face 2.5 cm proud of the wall is
    no longer excluded from the objects, the wall's own faces (0-8 mm off, either side) still are, and so are the
    floor's, however proud (its proxy is made of them); faces of a plane of another class (a table top) never are."""
    from usdanim.reconstruction.plane_classes import structure_faces
    from usdanim.reconstruction.planes import Plane

    wall = Plane(np.array([0.0, 0.0, 1.0]), -1.0, np.array([0.0, 1.0, -1.0]), 6.0)
    wall.label = "wall"
    top = Plane(np.array([0.0, 1.0, 0.0]), 0.75, np.array([0.0, 0.75, 0.0]), 1.0)
    top.label = "horizontal"
    floor = Plane(np.array([0.0, 1.0, 0.0]), 0.0, np.array([0.0, 0.0, 0.0]), 12.0)
    floor.label = "floor"
    centroids = np.array([[0.0, 1.5, -1.0], [0.1, 1.5, -0.992], [0.2, 1.5, -1.006], [0.3, 1.5, -0.975],
                          [0.4, 1.5, -0.972], [0.0, 0.76, 0.0], [0.0, 0.0, 0.0], [0.5, 0.025, 0.5]])  # fmt: skip
    face_plane = np.array([0, 0, 0, 0, 0, 1, -1, 2])
    got = structure_faces([wall, top, floor], face_plane, centroids, 0.015)
    assert got.tolist() == [True, True, True, False, False, False, False, True]
    assert not structure_faces([], face_plane, centroids, 0.015).any()


def test_each_detection_keeps_its_largest_run_of_depths_not_what_its_mask_edge_spills_onto():
    """A mask's pixels at the object's depth and a few at the wall 1 m behind (its edge spilling over): only the
    object's run is kept, per detection, and of two runs as large the nearer (pixels interleaved as a row-major
    image gives them)."""
    from usdanim.objects.instances import _largest_depth_clusters

    det = np.array([0, 1, 0, 0, 1, 0, 1, 0, 1, 1])
    z = np.array([1.0, 2.0, 1.02, 2.0, 3.0, 1.05, 2.05, 1.01, 3.03, 3.1])  # 0: 4 at 1 m, 1 at 2; 1: 2 at 2, 3 at 3
    pixels = np.arange(10) * 7
    kept, kept_det, kept_z = _largest_depth_clusters(pixels, det, z, 0.15)
    assert kept_det.tolist() == [0, 0, 0, 0, 1, 1, 1]  # by detection, each one's pixels in their order
    assert kept.tolist() == [0, 14, 35, 49, 28, 56, 63]
    assert kept_z.tolist() == [1.0, 1.02, 1.05, 1.01, 3.0, 3.03, 3.1]
    tie_det, tie_z = np.array([0, 0, 0, 0]), np.array([2.0, 1.0, 2.05, 1.02])
    assert _largest_depth_clusters(np.arange(4), tie_det, tie_z, 0.15)[0].tolist() == [1, 3]
    # split only where neighbours are more than 0.15 apart: 0.3 - 0.15 is 0.15, 0.45 - 0.3 is 0.15000000000000002
    edges = np.array([2.0, 0.3, 0.15, 0.45])
    assert _largest_depth_clusters(np.arange(4), np.zeros(4, dtype=np.int64), edges, 0.15)[0].tolist() == [1, 2]
    # as the definition says on millimetre depths that sit on the 0.15 m bins' edges and runs that cross bins
    rng = np.random.default_rng(3)
    for _ in range(300):
        det = rng.integers(0, 4, 200)
        z = np.round(rng.choice([0.3, 0.45, 0.6, 0.75, 1.5, 3.0], 200) + rng.integers(-150, 151, 200) * 0.001, 3)
        kept = _largest_depth_clusters(np.arange(200), det, z, 0.15)[0]
        assert kept.tolist() == _largest_runs_by_sorting(det, z, 0.15)


def _largest_runs_by_sorting(det: np.ndarray, z: np.ndarray, gap: float) -> list[int]:
    """The definition: per detection, its entries sorted by depth split where neighbours are over ``gap`` apart, the
    largest part (the nearest of the largest), in entry order."""
    out = []
    for d in range(det.max() + 1):
        rows = sorted(np.flatnonzero(det == d).tolist(), key=lambda i: z[i])
        runs, start = [], 0
        for i in range(1, len(rows) + 1):
            if i == len(rows) or z[rows[i]] - z[rows[i - 1]] > gap:
                runs.append(rows[start:i])
                start = i
        out += sorted(max(runs, key=len, default=[]))
    return out


@pytest.mark.parametrize("voxel", [0.01, 0.02])
def test_a_detection_far_away_fills_every_voxel_its_pixels_fall_in(voxel):
    """A detection's voxels come from every 2nd depth pixel only where a voxel at 5 m is 2 pixels wide (2 cm);
    at 1 cm (1.2 pixels there) from every pixel: a board 4.5 m away gets each voxel its pixels fall in but for a
    sliver at its edges (from every 2nd pixel at 1 cm: 40 % of them)."""
    from usdanim.objects.instance import voxel_keys
    from usdanim.objects.instances import InstanceMap, InstanceOptions

    K = np.array([[577.0, 0, 320], [0, 577.0, 240], [0, 0, 1]])
    imap = InstanceMap(K, (480, 640), InstanceOptions(voxel_size=voxel))
    v, u = np.mgrid[0:480, 0:640]
    board = (np.abs(u - 320) < 60) & (np.abs(v - 240) < 60)
    depth = np.where(board, 4.5 + 0.002 * (u - 320) / 60, 0.0).astype(np.float32)  # turned a little
    imap.integrate(0, depth, np.eye(4), _detections(("picture", board)), K)
    z = depth[board].astype(np.float64)
    points = np.column_stack([(u[board] - 320) / 577.0 * z, (v[board] - 240) / 577.0 * z, z])
    every = np.unique(voxel_keys(points, voxel))
    got = imap.instances[0].voxels
    assert np.isin(got, every).all()
    assert len(got) / len(every) > (0.999 if voxel < 0.02 else 0.93)
