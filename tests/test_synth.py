"""``usdanim synth``: the scan folder a ScanNet reader accepts, its sensor model and its ground truth."""

from __future__ import annotations

import filecmp
import json

import numpy as np
import pytest

from usdanim.scan.images import read_image
from usdanim.synth.detections import CONFUSIONS
from usdanim.synth.generate import SynthOptions, synthesize
from usdanim.synth.layout import make_room
from usdanim.synth.ply import read_ply
from usdanim.synth.sensor import DepthSensor


def _gt(scan):
    return json.loads((scan / "ground_truth" / "scene.json").read_text())


def _K(scan, which):
    return np.loadtxt(scan / "intrinsic" / f"intrinsic_{which}.txt")[:3, :3]


def _valid_poses(scan):
    out = {}
    for f in sorted((scan / "pose").glob("*.txt"), key=lambda p: int(p.stem)):
        m = np.loadtxt(f)
        assert m.shape == (4, 4)
        if np.all(np.isfinite(m)):
            out[int(f.stem)] = m
    return out


def test_folder_layout_is_scannet_export(synth_scan):
    n = 40
    for sub, ext in [("color", "jpg"), ("depth", "png"), ("pose", "txt")]:
        names = sorted(p.name for p in (synth_scan / sub).iterdir())
        assert names == sorted(f"{i}.{ext}" for i in range(n)), sub
    color = read_image(synth_scan / "color" / "0.jpg")
    depth = read_image(synth_scan / "depth" / "0.png")
    assert color.shape == (968, 1296, 3) and color.dtype == np.uint8
    assert depth.shape == (480, 640) and depth.dtype == np.uint16
    for which in ("color", "depth"):
        m = np.loadtxt(synth_scan / "intrinsic" / f"intrinsic_{which}.txt")
        assert m.shape == (4, 4) and np.allclose(m[3], [0, 0, 0, 1])
    # colour and depth cameras have different intrinsics, like ScanNet, but the same field of view
    kc, kd = _K(synth_scan, "color"), _K(synth_scan, "depth")
    assert not np.allclose(kc, kd)
    assert abs(1296 / kc[0, 0] - 640 / kd[0, 0]) < 0.02


def test_some_poses_are_minus_inf_like_raw_scannet(synth_scan):
    gt = _gt(synth_scan)
    assert len(gt["invalid_frames"]) >= 1
    for i in gt["invalid_frames"]:
        m = np.loadtxt(synth_scan / "pose" / f"{i}.txt")
        assert m.shape == (4, 4) and np.all(np.isneginf(m))
    assert len(_valid_poses(synth_scan)) == 40 - len(gt["invalid_frames"])


def test_pose_frame_is_not_gravity_aligned(synth_scan):
    g = np.array(_gt(synth_scan)["gravity"])
    assert abs(np.linalg.norm(g) - 1) < 1e-6
    # no pose axis is within 2 degrees of gravity
    assert np.max(np.abs(g)) < np.cos(np.deg2rad(2.0))


def _room_frame_camera(gt, pose):
    to_pose = np.array(gt["room_to_pose"])
    return np.linalg.inv(to_pose) @ pose


def test_depth_of_known_walls_matches_the_noise_model(synth_scan):
    """Pixels whose ray meets a wall before the floor and clear of every object's box: measured depth equals the
    analytic ray-plane depth within the sensor's noise."""
    gt = _gt(synth_scan)
    W, H, D = gt["room_size"]
    kd = _K(synth_scan, "depth")
    sensor = DepthSensor()
    checked = 0
    errors = []
    for i, pose in list(_valid_poses(synth_scan).items())[::5]:
        cam = _room_frame_camera(gt, pose)
        depth = read_image(synth_scan / "depth" / f"{i}.png").astype(np.float64) / 1000.0
        v, u = np.mgrid[0:480:3, 0:640:3]
        rays_cam = np.stack([(u - kd[0, 2]) / kd[0, 0], (v - kd[1, 2]) / kd[1, 1], np.ones_like(u, float)], -1)
        d = rays_cam @ cam[:3, :3].T
        o = cam[:3, 3]
        # Distance along each ray to each of the four wall planes; the nearest positive one is hit first.
        with np.errstate(divide="ignore", invalid="ignore"):
            ts = np.stack([(0 - o[0]) / d[..., 0], (W - o[0]) / d[..., 0], (0 - o[2]) / d[..., 2],
                           (D - o[2]) / d[..., 2]], -1)  # fmt: skip
        ts[~(ts > 0)] = np.inf
        t = ts.min(-1)  # z-depth, since rays_cam has z = 1
        hit_y = o[1] + t * d[..., 1]
        high = (hit_y > 0.02) & (hit_y < H - 0.02) & np.isfinite(t)
        for obj in gt["objects"]:  # the ray must miss each object's (conservative) bounding box
            lo, hi = np.array(obj["bounds_room"][0]) - 0.03, np.array(obj["bounds_room"][1]) + 0.03
            with np.errstate(divide="ignore", invalid="ignore"):
                t0, t1 = (lo - o) / d, (hi - o) / d
            near = np.nanmax(np.minimum(t0, t1), -1)
            far = np.nanmin(np.maximum(t0, t1), -1)
            high &= ~((near <= far) & (far > 0) & (near < t))
        measured = depth[v, u]
        ok = high & (measured > 0)
        checked += ok.sum()
        errors.append((measured[ok] - t[ok]) / (sensor.sigma(t[ok]) + 0.0006))
    e = np.concatenate(errors)
    assert checked > 2000
    assert np.mean(np.abs(e) < 4.5) > 0.99, np.percentile(np.abs(e), [50, 99])
    assert abs(np.median(e)) < 0.3


def _measured_room_points(scan, stride: int = 4) -> np.ndarray:
    """(n, 3) room-frame points of every frame's valid depth pixels (every ``stride``-th pixel)."""
    gt = _gt(scan)
    kd = _K(scan, "depth")
    out = []
    for i, pose in _valid_poses(scan).items():
        cam = _room_frame_camera(gt, pose)
        depth = read_image(scan / "depth" / f"{i}.png").astype(np.float64) / 1000.0
        v, u = np.mgrid[0:480:stride, 0:640:stride]
        z = depth[v, u]
        ok = z > 0
        p = np.stack([(u - kd[0, 2]) / kd[0, 0] * z, (v - kd[1, 2]) / kd[1, 1] * z, z], -1)[ok]
        out.append(p @ cam[:3, :3].T + cam[:3, 3])
    return np.vstack(out)


def test_camera_walk_sees_the_walls_high_up_and_the_tops_of_tall_things(synth_scan):
    """As a scanner's operator does, the walk looks down at the floor and up along the walls: the monitor's screen
    (its top at 1.3 m) is in the scan. (A walk that always looked 35° down saw nothing above 1.32 m in 300
    frames, and 4 points of that screen's top.)"""
    points = _measured_room_points(synth_scan)
    assert np.mean(points[:, 1] > 1.6) > 0.01 and points[:, 1].max() > 2.0  # measured 5.5 %, 2.53 m
    monitor = next(o for o in _gt(synth_scan)["objects"] if o["label"] == "monitor")
    lo, hi = np.array(monitor["bounds_room"][0]), np.array(monitor["bounds_room"][1])
    inside = np.all((points[:, [0, 2]] >= lo[[0, 2]]) & (points[:, [0, 2]] <= hi[[0, 2]]), axis=1)
    assert np.count_nonzero(inside & (np.abs(points[:, 1] - hi[1] + 0.01) < 0.02)) > 30  # measured 146


def test_depth_has_sensor_artifacts(synth_scan):
    depth = np.stack([read_image(synth_scan / "depth" / f"{i}.png") for i in range(0, 40, 4)])
    holes = np.mean(depth == 0)
    assert 0.002 < holes < 0.3
    assert depth.max() < 5000 + 5 * 1000 * DepthSensor().sigma(5.0)  # no return beyond 5 m
    # millimetre quantisation with noise: neighbouring pixels on a flat surface differ by a few mm
    assert len(np.unique(depth)) > 500


def test_colour_looks_like_a_lit_textured_room(synth_scan):
    img = read_image(synth_scan / "color" / "10.jpg").astype(np.float64)
    assert 60 < img.mean() < 200
    assert img.std() > 20
    # texture and noise: local detail is present, and colour channels differ (not a grey render)
    assert np.abs(np.diff(img, axis=1)).mean() > 1.0
    assert np.abs(img[..., 0] - img[..., 2]).mean() > 5


def test_detections_parse_and_reference_mask_values(synth_scan):
    files = sorted((synth_scan / "prediction").glob("*_label.json"))
    assert len(files) >= 30
    present, total = 0, 0
    for f in files:
        label = json.loads(f.read_text())
        assert set(label) == {"raw_tags", "tags", "mask"}
        entries = label["mask"]
        assert entries[0] == {"value": 0, "label": "background"}
        assert [e["value"] for e in entries] == list(range(len(entries)))
        mask = read_image(f.with_name(f.name.replace("_label.json", "_mask.png")))
        assert mask.shape == (968, 1296) and mask.dtype == np.uint8
        assert mask.max() <= len(entries) - 1
        values = set(np.unique(mask).tolist())
        for e in entries[1:]:
            assert e["labels"] and all(0 < s <= 1 for s in e["labels"].values())
            u0, v0, u1, v1 = e["box"]
            assert 0 <= u0 < u1 <= 1296 and 0 <= v0 < v1 <= 968
            total += 1
            present += e["value"] in values
    assert present / total > 0.9  # later masks may overwrite an earlier one entirely, rarely


def test_object_points_project_inside_their_masks(synth_scan):
    """GT object surface points, projected with the colour intrinsics and pose, land in a detection's mask."""
    gt = _gt(synth_scan)
    mesh = read_ply(synth_scan / "ground_truth" / "mesh.ply")
    kc, kd = _K(synth_scan, "color"), _K(synth_scan, "depth")
    rng = np.random.default_rng(0)
    hits, pairs = 0, 0
    for i, pose in list(_valid_poses(synth_scan).items())[::3]:
        label_file = synth_scan / "prediction" / f"{i}_label.json"
        if not label_file.exists():
            continue
        mask = read_image(synth_scan / "prediction" / f"{i}_mask.png")
        depth = read_image(synth_scan / "depth" / f"{i}.png").astype(np.float64) / 1000.0
        world_to_cam = np.linalg.inv(pose)
        for obj in gt["objects"]:
            first, count = obj["faces"]
            tri = mesh["vertices"][mesh["faces"][first : first + count]]
            w = rng.dirichlet(np.ones(3), size=(len(tri), 40))
            pts = np.einsum("fsk,fkd->fsd", w, tri).reshape(-1, 3)
            pc = pts @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]
            z = pc[:, 2]
            front = z > 0.3
            ud = np.round(kd[0, 0] * pc[:, 0] / z + kd[0, 2]).astype(int)
            vd = np.round(kd[1, 1] * pc[:, 1] / z + kd[1, 2]).astype(int)
            inside = front & (ud >= 0) & (ud < 640) & (vd >= 0) & (vd < 480)
            visible = np.zeros(len(z), bool)
            visible[inside] = np.abs(depth[vd[inside], ud[inside]] - z[inside]) < 0.03
            if visible.sum() < 80:
                continue
            uc = np.round(kc[0, 0] * pc[visible, 0] / z[visible] + kc[0, 2]).astype(int).clip(0, 1295)
            vc = np.round(kc[1, 1] * pc[visible, 1] / z[visible] + kc[1, 2]).astype(int).clip(0, 967)
            values = mask[vc, uc]
            values = values[values > 0]
            pairs += 1
            if len(values) and np.bincount(values).max() >= 0.7 * visible.sum():
                hits += 1
    assert pairs > 40
    assert hits / pairs > 0.75  # the rest: missed detections, overwritten or eroded masks


def test_labels_are_true_or_known_confusions(synth_scan):
    vocabulary = set(CONFUSIONS) | {p for ps in CONFUSIONS.values() for p in ps}
    vocabulary |= {"floor", "wood floor", "carpet", "wall", "ceiling", "picture", "window", "poster", "rug",
                   "curtain", "door"}  # fmt: skip
    for f in (synth_scan / "prediction").glob("*_label.json"):
        for e in json.loads(f.read_text())["mask"][1:]:
            for phrase in e["labels"]:
                p = phrase.lower()
                assert p in vocabulary or p.rstrip("s") in vocabulary or p[:-2] in vocabulary, phrase


def test_ground_truth_mesh_and_objects(synth_scan):
    gt = _gt(synth_scan)
    mesh = read_ply(synth_scan / "ground_truth" / "mesh.ply")
    labels = [o["label"] for o in gt["objects"]]
    assert {"table", "chair", "box"} <= set(labels)
    assert {"sofa", "bed"} & set(labels) and {"shelf", "cabinet"} & set(labels)
    for obj in gt["objects"]:
        first, count = obj["faces"]
        assert np.all(mesh["instance"][first : first + count] == obj["id"])
    structure_faces = sum(s["faces"][1] for s in gt["structure"])
    assert np.sum(mesh["instance"] == 0) == structure_faces
    # the floor plane passes through the floor's top face, with the normal opposite to gravity
    n, p = np.array(gt["floor"]["normal"]), np.array(gt["floor"]["point"])
    assert np.allclose(n, -np.array(gt["gravity"]))
    floor = next(s for s in gt["structure"] if s["label"] == "floor")
    first, count = floor["faces"]
    heights = (mesh["vertices"][np.unique(mesh["faces"][first : first + count])] - p) @ n
    assert np.isclose(heights.max(), 0.0, atol=1e-4)
    observed = read_ply(synth_scan / "ground_truth" / "observed_points.ply")["vertices"]
    assert len(observed) > 10000


def test_every_true_part_is_a_closed_solid_facing_outwards(synth_scan):
    """Each part of the true mesh (a box, a cylinder) is closed with its faces wound outwards, so that a viewer
    culling back faces shows it and a mesh boolean measures its volume (the boxes were wound inwards: -9.7 L for
    a chair seat of 9.7 L)."""
    from usdanim.commands.evaluation import _parts
    from usdanim.geometry import TriMesh
    from usdanim.proxies.facet_fit import mesh_to_manifold

    mesh = read_ply(synth_scan / "ground_truth" / "mesh.ply")
    parts = _parts(TriMesh(mesh["vertices"], mesh["faces"]))
    volumes = [mesh_to_manifold(p.vertices, p.faces).volume() for p in parts]
    assert len(parts) > 20 and min(volumes) > 0


def test_same_seed_gives_identical_files(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    synthesize(a, SynthOptions(seed=5, frames=3))
    synthesize(b, SynthOptions(seed=5, frames=3))
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert len(files) >= 3 * 3 + 2 + 3
    match, mismatch, errors = filecmp.cmpfiles(a, b, [str(f) for f in files], shallow=False)
    assert not mismatch and not errors


@pytest.mark.parametrize("seed", [0, 1, 2, 7, 11, 19])
def test_every_seed_is_fully_furnished(seed):
    labels = [o.label for o in make_room(seed).objects]
    assert "table" in labels and "chair" in labels and "box" in labels
    assert {"sofa", "bed"} & set(labels) and {"shelf", "cabinet"} & set(labels)


def test_layouts_differ_between_seeds():
    a = make_room(1)
    b = make_room(2)
    assert a.size != b.size
    assert [o.label for o in a.objects] != [o.label for o in b.objects] or not np.allclose(
        a.objects[0].parts[0].vertices, b.objects[0].parts[0].vertices
    )


@pytest.mark.parametrize("seed", range(0, 40, 3))
def test_furniture_stands_inside_the_room_facing_it_and_small_things_stand_on_their_tops(seed):
    """Nothing pokes through a wall; a sofa's or a bed's back is towards the wall it stands against (sides 2 and 3
    of the room used to face theirs); a vase, books or a monitor stand wholly on the table or cabinet top under
    them (a monitor used to hang over a cabinet's edge into the wall)."""
    from scipy.spatial import Delaunay

    room = make_room(seed)
    W, _, D = room.size

    def to_wall(p):
        return min(p[0], W - p[0], p[2], D - p[2])

    for obj in room.objects:
        v = np.vstack([part.vertices for part in obj.parts])
        assert v[:, [0, 2]].min() >= -1e-9 and np.all(v[:, [0, 2]].max(axis=0) <= np.array([W, D]) + 1e-9), obj.label
        if obj.label in ("sofa", "bed"):
            seat, back = obj.parts[0].vertices.mean(axis=0), obj.parts[1 if obj.label == "sofa" else 2].vertices.mean(0)
            assert to_wall(back) < to_wall(seat), obj.label
    for obj in room.objects:
        if obj.label not in ("vase", "book", "monitor"):
            continue
        v = np.vstack([part.vertices for part in obj.parts])
        support = [
            o for o in room.objects if o is not obj and abs(o.parts[0].vertices[:, 1].max() - v[:, 1].min()) < 1e-6
        ]
        assert support, obj.label
        top = support[0].parts[0].vertices
        hull = Delaunay(top[np.isclose(top[:, 1], top[:, 1].max())][:, [0, 2]])
        assert np.all(hull.find_simplex(v[:, [0, 2]]) >= 0), obj.label


@pytest.mark.parametrize("seed", range(0, 12))
def test_a_bedroom_has_a_bed_between_two_nightstands_a_wardrobe_and_pictures_flat_on_the_walls(seed):
    """The bedroom (``--room bedroom``): a bed, a nightstand (cabinet) either side of its head, both alike; a
    wardrobe, also a cabinet, 1.9-2.1 m tall; a picture 2-3 cm deep over the bed's head and another on a wall, each
    with its back on the wall's face; nothing through a wall, no two pieces of furniture overlapping."""
    from usdanim.synth.bedroom import make_bedroom

    room = make_bedroom(seed)
    W, _, D = room.size
    labels = [o.label for o in room.objects]
    assert labels.count("bed") == 1 and labels.count("cabinet") == 3 and labels.count("picture") == 2
    boxes = {id(o): (np.vstack([p.vertices for p in o.parts]).min(0), np.vstack([p.vertices for p in o.parts]).max(0))
             for o in room.objects}  # fmt: skip
    cabinets = sorted((o for o in room.objects if o.label == "cabinet"), key=lambda o: boxes[id(o)][1][1])
    heights = [boxes[id(o)][1][1] for o in cabinets]
    assert abs(heights[0] - heights[1]) < 1e-9 and heights[1] < 0.7 and 1.9 <= heights[2] <= 2.1
    sizes = [np.sort(np.ptp(np.vstack([p.vertices for p in o.parts]), axis=0)) for o in cabinets[:2]]
    assert np.allclose(sizes[0], sizes[1])  # the two nightstands are twins
    for obj in room.objects:
        lo, hi = boxes[id(obj)]
        assert lo[0] >= -1e-9 and lo[2] >= -1e-9 and hi[0] <= W + 1e-9 and hi[2] <= D + 1e-9, obj.label
        if obj.label == "picture":
            depth = min(hi[0] - lo[0], hi[2] - lo[2])
            assert 0.02 - 1e-6 <= depth <= 0.03 + 1e-6
            assert min(lo[0], lo[2], W - hi[0], D - hi[2]) < 1e-6  # its back on a wall's face
            assert 1.0 < lo[1] and hi[1] < 2.1
    furniture = [boxes[id(o)] for o in room.objects if o.label in ("bed", "cabinet")]
    for i, (alo, ahi) in enumerate(furniture):
        for blo, bhi in furniture[i + 1 :]:
            gap = np.maximum(blo - ahi, alo - bhi)[[0, 2]]
            assert gap.max() > 0.0  # footprints apart (boxes of turned things: conservative)


def test_the_room_type_is_chosen_and_recorded(tmp_path):
    """``synth --room bedroom`` renders the bedroom and says so in the ground truth; an unknown type is one line."""
    from click.testing import CliRunner

    from usdanim.cli import cli

    args = ["synth", str(tmp_path / "b"), "--room", "bedroom", "--frames", "2", "--seed", "4"]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    summary = json.loads((tmp_path / "b" / "ground_truth" / "scene.json").read_text())
    assert summary["room"] == "bedroom" and [o["label"] for o in summary["objects"]].count("cabinet") == 3
    result = CliRunner().invoke(cli, ["synth", str(tmp_path / "c"), "--room", "kitchen", "--frames", "2"])
    assert result.exit_code != 0 and "kitchen" in result.output
