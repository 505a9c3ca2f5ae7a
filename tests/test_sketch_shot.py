"""``usdanim sketch``: the shot's files and prims, skinning at every frame, feet on the ground without sliding,
jump apex, flips that turn, and errors for strokes that miss the scene."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom

from usdanim.anim.mocap.analysis import TOE_HEIGHT
from usdanim.anim.skeleton import ANKLE_HEIGHT
from usdanim.cli import main
from usdanim.commands.shot import scene_meshes, sketch
from usdanim.sketch.trajectory import SceneRays
from usdanim.usd.check import check
from usdanim.usd.read import open_stage
from usdanim.usd.skinning import SkinnedBody


def _strokes(stage):
    out = []
    for p in stage.GetPrimAtPath("/World/Sketch").GetChildren():
        out.append({
            "motion": p.GetAttribute("usdanim:motion").Get(),
            "frames": tuple(p.GetAttribute("usdanim:frameRange").Get()),
            "path": np.asarray(UsdGeom.BasisCurves(p).GetPointsAttr().Get(), dtype=np.float64),
        })  # fmt: skip
    return out


def test_shot_files_metadata_and_check(demo_shot):
    shot, _ = demo_shot
    layer = Sdf.Layer.FindOrOpen(str(shot))
    assert list(layer.subLayerPaths) == ["demo/animation.usda", "demo/strokes.usda", "../scene.usda"]
    assert layer.framesPerSecond == 30 and layer.timeCodesPerSecond == 30 and layer.startTimeCode == 0
    stage = open_stage(shot)
    strokes = _strokes(stage)
    assert [s["motion"] for s in strokes] == ["walk", "run", "jump", "frontflip", "backflip", "climb"]
    assert layer.endTimeCode == strokes[-1]["frames"][1]
    assert [p.GetName() for p in stage.GetPrimAtPath("/World/Sketch").GetChildren()] == [
        f"Stroke_{i:02d}" for i in range(6)
    ]
    assert check(stage) == []


def test_every_frame_skins_and_the_body_moves(demo_shot):
    stage = open_stage(demo_shot[0])
    body = SkinnedBody(stage)
    end = int(stage.GetEndTimeCode())
    frames = [body.points_at(f) for f in range(0, end + 1, 7)]
    assert all(np.isfinite(p).all() for p in frames)
    heights = np.ptp(frames[0], axis=0)[1]
    assert 1.5 < heights < 2.0  # person sized, standing
    assert np.abs(frames[1] - frames[0]).max() > 0.1


def _feet(body, frames):
    """(F, 2, 2, 3): per frame, per foot (left, right), its heel and toe on the sole (the joints lowered by
    their rest heights above the ground)."""
    order = list(body.skel_query.GetJointOrder())
    out = []
    for side in ("Left", "Right"):
        ankle = order.index(f"Hips/{side}UpLeg/{side}Leg/{side}Foot")
        toe = order.index(f"Hips/{side}UpLeg/{side}Leg/{side}Foot/{side}ToeBase")
        joints = np.array([body.joint_world(f)[[ankle, toe], 3, :3] for f in frames])
        out.append(joints - [[0.0, ANKLE_HEIGHT, 0.0], [0.0, TOE_HEIGHT, 0.0]])
    return np.stack(out, axis=1)


def test_feet_stay_on_the_surface_and_do_not_slide(demo_shot, built_scene):
    stage = open_stage(demo_shot[0])
    body = SkinnedBody(stage)
    rays = SceneRays(scene_meshes(open_stage(built_scene / "scene.usda")))
    for s in _strokes(stage):
        if s["motion"] not in ("walk", "run"):
            continue
        a, b = s["frames"]
        frames = np.arange(a + 6, b - 1)  # after the blend from the previous motion (its own test: no pop)
        feet = _feet(body, frames)  # (F, 2, 2, 3)
        low = feet[..., 1].min(axis=2)  # each foot's lowest point
        lower = np.argmin(low, axis=1)
        pts = feet[np.arange(len(frames)), lower]  # (F, 2, 3) heel and toe of the lower foot
        down = np.tile([0.0, -1.0, 0.0], (len(frames), 1))
        sole = pts[np.arange(len(frames)), np.argmin(pts[:, :, 1], axis=1)]
        hit, _, ok = rays.cast(sole + [0, 0.5, 0], down)
        gap = np.where(ok, sole[:, 1] - hit[:, 1], np.nan)
        assert ok.mean() > 0.9
        assert np.nanmin(gap) > -0.02  # never more than 2 cm into the floor
        on_ground = np.abs(gap) < 0.03
        # walking always has a foot down; running has flight phases
        assert on_ground[ok].mean() > (0.95 if s["motion"] == "walk" else 0.3), (s["motion"], on_ground.mean())
        # a foot on the ground pivots on its heel or its toe: the slower of the two stays put. Planted: on the
        # floor while the other foot is clear of it (not the moments both touch, one rolling off its toe)
        clear = np.abs(low[:, 0] - low[:, 1]) > 0.02
        planted = (np.abs(gap) < 0.015) & clear
        same = (lower[1:] == lower[:-1]) & planted[1:] & planted[:-1]
        speed = np.linalg.norm(np.diff(pts, axis=0), axis=2).min(axis=1)[same] * 30
        assert same.sum() >= 2 and speed.mean() < 0.02, (s["motion"], speed.mean())
        if len(frames) >= 30:  # the feet take turns
            assert 0.2 < lower.mean() < 0.8


def test_jump_apex_matches_the_sketch_and_flips_turn(demo_shot):
    stage = open_stage(demo_shot[0])
    body = SkinnedBody(stage)
    for s in _strokes(stage):
        if s["motion"] not in ("jump", "frontflip", "backflip"):
            continue
        a, b = s["frames"]
        hips = np.array([body.joint_world(f)[0] for f in range(a, b + 1)])
        sketched = s["path"][:, 1].max() - s["path"][0, 1]
        feet = _feet(body, range(a, b + 1))[..., 1].min(axis=(1, 2)) - s["path"][0, 1]
        take_off = np.flatnonzero(feet > 0.03)[0] - 1  # the last frame with a foot on the ground
        rise = hips[:, 3, 1].max() - hips[take_off, 3, 1]  # the hips rise above their take-off height
        assert abs(rise - sketched) < 0.10, (s["motion"], rise, sketched)
        up = hips[:, 1, :3]  # the hips' local +Y in the world (row-vector matrices)
        side = np.cross(up[:-1], up[1:])
        travel = s["path"][-1] - s["path"][0]
        travel[1] = 0.0
        travel /= np.linalg.norm(travel)
        forward_axis = np.cross([0.0, 1.0, 0.0], travel)  # turning about it takes the head forward: a front flip
        turn = np.degrees(np.sum(np.arctan2(side @ forward_axis, np.einsum("ij,ij->i", up[:-1], up[1:]))))
        if s["motion"] == "jump":
            assert abs(turn) < 30
        elif s["motion"] == "frontflip":
            assert 330 < turn < 390, turn  # head over forwards
        else:
            assert -390 < turn < -330, turn  # head over backwards
    fronts = [s for s in _strokes(stage) if s["motion"] == "frontflip"]
    assert fronts


def test_same_strokes_give_identical_layers(demo_shot, built_scene, tmp_path):
    shot, strokes = demo_shot
    sketch(built_scene / "scene.usda", strokes, "again")
    for a, b in (("demo.usda", "again.usda"), ("demo/strokes.usda", "again/strokes.usda"),
                 ("demo/animation.usda", "again/animation.usda")):  # fmt: skip
        ta = (shot.parent / a).read_text().replace("demo/", "again/")
        assert ta == (shot.parent / b).read_text(), a


def test_a_stroke_that_misses_the_scene_is_named(demo_shot, built_scene, tmp_path, capsys):
    doc = json.loads(demo_shot[1].read_text())
    doc["strokes"][1]["points"] = [[5.0 + i, 2.0] for i in range(40)]  # along the top edge: into the ceiling-less sky
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    code = main(["sketch", str(built_scene / "scene.usda"), str(bad), "--name", "bad"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1
    assert "bad.json: stroke 1" in err[0]
    assert not (built_scene / "shots" / "bad.usda").exists()


@pytest.mark.parametrize("motion", ["walk", "backflip"])
def test_forced_motion_overrides_recognition(demo_shot, built_scene, tmp_path, motion):
    """The demo's jump arc forced to another motion: a walk along it, or a back flip over it."""
    doc = json.loads(demo_shot[1].read_text())
    assert json.loads(demo_shot[1].read_text())["strokes"][2].get("motion") is None
    demo = Usd.Stage.Open(str(demo_shot[0]))
    jump = demo.GetPrimAtPath("/World/Sketch/Stroke_02")
    assert jump.GetAttribute("usdanim:motion").Get() == "jump"  # what the stroke is when not forced
    doc["strokes"] = [dict(doc["strokes"][2], motion=motion)]
    path = tmp_path / "forced.json"
    path.write_text(json.dumps(doc))
    shot = sketch(built_scene / "scene.usda", path, f"forced_{motion}")
    stage = Usd.Stage.Open(str(shot))
    stroke = stage.GetPrimAtPath("/World/Sketch/Stroke_00")
    assert stroke.GetAttribute("usdanim:motion").Get() == motion
    assert stroke.GetAttribute("usdanim:score").Get() == 1.0  # forced, not recognised
    pts = np.asarray(UsdGeom.BasisCurves(stroke).GetPointsAttr().Get())
    apex = np.asarray(UsdGeom.BasisCurves(jump).GetPointsAttr().Get())[:, 1].max()
    if motion == "walk":  # on the surfaces under the arc (the floor, mostly), not up in the air
        assert np.median(np.abs(pts[:, 1])) < 0.05 and pts[:, 1].max() < apex - 0.3
    else:  # over the jump's own arc
        assert abs(pts[:, 1].max() - apex) < 0.05


@pytest.mark.slow
def test_sketch_over_a_real_scan_from_one_of_its_own_views(tmp_path):
    """7-Scenes redkitchen: build, then a stroke drawn on frame 150's view (its pose in the stage frame)."""
    from conftest import shared_data

    from usdanim.commands.build import build
    from usdanim.usd.read import scan_to_stage

    scan = shared_data("rgbd/7scenes_redkitchen_0-299")
    scene = build(scan, tmp_path / "kitchen")
    m = scan_to_stage(open_stage(scene))
    camera = m @ np.loadtxt(scan / "pose" / "150.txt")
    k = np.loadtxt(scan / "intrinsic" / "intrinsic_depth.txt")[:3, :3]
    arc = [[200 + 3 * i, 420 - 120 * np.sin(np.pi * i / 59)] for i in range(60)]
    doc = {"format": "usdanim.strokes", "version": 1, "image_size": [640, 480],
           "camera": {"intrinsics": k.tolist(), "camera_to_world": camera.tolist()},
           "strokes": [{"points": [[200 + 3 * i, 420] for i in range(60)]}, {"points": arc}]}  # fmt: skip
    strokes = tmp_path / "strokes.json"
    strokes.write_text(json.dumps(doc))
    shot = sketch(scene, strokes, "real")
    stage = open_stage(shot)
    motions = [s["motion"] for s in _strokes(stage)]
    assert motions[0] in ("walk", "climb") and motions[1] == "jump"
    assert check(stage) == []
    body = SkinnedBody(stage)
    assert np.isfinite(body.points_at(int(stage.GetEndTimeCode()))).all()


def _distance_to_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """(n,) distance of each point (n, d) to the polyline (m, d)."""
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.clip(np.einsum("nmd,md->nm", points[:, None] - a[None], ab) / np.maximum((ab * ab).sum(-1), 1e-12), 0, 1)
    nearest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None] - nearest, axis=-1).min(axis=1)


def _hips_in(body, frames: tuple[int, int]) -> np.ndarray:
    a, b = frames
    margin = min(6, (b - a) // 4)  # past the blends
    return np.array([body.joint_world(f)[0, 3, :3] for f in range(a + margin, b - margin + 1)])


def test_the_hips_follow_each_ground_path(demo_shot):
    """Walk and run: the hips stay over the stroke's 3D path (X-Z) between the blends."""
    stage = open_stage(demo_shot[0])
    body = SkinnedBody(stage)
    ground = [s for s in _strokes(stage) if s["motion"] in ("walk", "run")]
    assert len(ground) == 2
    for s in ground:
        off = _distance_to_polyline(_hips_in(body, s["frames"])[:, [0, 2]], s["path"][:, [0, 2]])
        assert off.max() < 0.15, (s["motion"], off.max())


def test_a_climb_rises_along_its_wall(demo_shot):
    """The demo's climb stroke runs 0.8-1.5 m up a wall, its foot on something standing before it: the path rises
    so on the wall (the face most of the stroke lands on), and the hips with it, at the wall."""
    stage = open_stage(demo_shot[0])
    body = SkinnedBody(stage)
    (climb,) = [s for s in _strokes(stage) if s["motion"] == "climb"]
    hips = _hips_in(body, climb["frames"])
    rise = climb["path"][:, 1].max() - climb["path"][:, 1].min()
    assert rise > 0.7, rise
    assert np.ptp(hips[:, 1]) > 0.5 * rise, (rise, np.ptp(hips[:, 1]))
    assert np.median(_distance_to_polyline(hips[:, [0, 2]], climb["path"][:, [0, 2]])) < 0.5
