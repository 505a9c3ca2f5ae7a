"""Captured motion out: clips laid along sketched paths with feet that stick, the sketched apex and air time,
blends without pops, gaps walked around furniture or cut, the clip library's commands, and a user's UsdSkel
character (CesiumMan) playing a shot by reference. Each figure is measured beside the procedural clips."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from conftest import shared_data

from usdanim.anim.compose import Segment
from usdanim.anim.mocap.analysis import foot_points
from usdanim.anim.mocap.library import library
from usdanim.anim.motion_metrics import blend_ratios, motion_metrics
from usdanim.anim.sequence import compose
from usdanim.anim.skeleton import skeleton
from usdanim.cli import main
from usdanim.commands.motion_eval import shot_figures
from usdanim.geometry import TriMesh
from usdanim.sketch.bridge import Walkable
from usdanim.sketch.trajectory import H_MAX, T_MAX

CESIUM = "usd/cesium/test_assets/USDZ/CesiumMan/CesiumMan.usdz"


def _jump(start, direction, distance, height):
    """A sketched jump trajectory: the body's ground point per frame, gravity timing (t = sqrt(h / h_max) · t_max)."""
    up = max(2, int(round(np.sqrt(height / H_MAX) * T_MAX)))
    t = np.arange(2 * up + 1)
    y = np.where(t <= up, height - height * ((up - t) / up) ** 2, height - height * ((t - up) / up) ** 2)
    ground = start + np.linspace(0, distance, len(t))[:, None] * direction
    return ground + np.column_stack([0 * y, y, 0 * y]), up


def _course():
    """A walk, a curving run, a jump and a back flip, each starting where the one before ends, then a walk."""
    walk = np.column_stack([np.linspace(-2, 1, 40), np.zeros(40), np.zeros(40)])
    th = np.linspace(-np.pi / 2, np.pi / 2, 60)
    run = np.column_stack([1 + 2 * np.cos(th), np.zeros(60), 2 + 2 * np.sin(th)])
    jump, up = _jump(run[-1], np.array([-1.0, 0, 0]), 1.0, 0.8)
    flip, up2 = _jump(jump[-1], np.array([-1.0, 0, 0]), 0.6, 0.5)
    back = np.column_stack([np.linspace(0, -2, 30), np.zeros(30), np.zeros(30)]) + flip[-1]
    return [Segment("walk", walk), Segment("run", run), Segment("jump", jump, up), Segment("backflip", flip, up2),
            Segment("walk", back)]  # fmt: skip


@pytest.fixture(scope="module")
def course_figures():
    segs = _course()
    out = {}
    for name, clips in (("captured", library()), ("procedural", {})):
        anim = compose(segs, clips=clips)
        out[name] = (anim, motion_metrics(skeleton(), anim, [s.motion for s in segs], [s.path for s in segs]))
    return segs, out


def test_the_default_library_covers_what_the_samples_hold():
    lib = library()
    assert set(lib) == {"walk", "run", "jump", "backflip", "climb"}  # the front flip stays procedural
    assert all(c.source.endswith(".bvh") for c in lib.values())


def test_captured_feet_stick_and_the_body_follows_the_strokes(course_figures):
    _, figures = course_figures
    anim, rows = figures["captured"]
    for row in rows:
        assert row["foot_slide_mps"] <= 0.02, row
        assert row["feet_inside_m"] <= 0.02, row
        assert row["root_to_path_m"] <= 0.05, row
        assert row["start_error_m"] <= 0.10 and row["end_error_m"] <= 0.10, row
    planted = np.vstack(anim.contacts).mean()
    assert planted > 0.3  # feet are held for a good share of the shot, not merely never marked planted


def test_jumps_reach_the_sketched_apex_in_the_formula_s_air_time(course_figures):
    segs, figures = course_figures
    for name in ("captured", "procedural"):
        _, rows = figures[name]
        for seg, row in zip(segs, rows, strict=True):
            if seg.motion in ("jump", "backflip"):
                assert row["apex_error_m"] <= 0.05, (name, row)
                assert row["air_frames"] == row["air_frames_formula"] == 2 * seg.ascent
                assert row["planted_in_air"] == 0


def test_blends_have_no_pop(course_figures):
    _, figures = course_figures
    anim, _ = figures["captured"]
    ratios = blend_ratios(skeleton(), anim)
    assert all(r is not None and r <= 1.5 for r in ratios), ratios


def test_captured_clips_move_like_their_capture_not_like_the_procedural_ones(course_figures):
    segs, figures = course_figures
    cap, proc = figures["captured"][0], figures["procedural"][0]
    walk = library()["walk"]
    frames = cap.ranges[0][1] - cap.ranges[0][0] + 1
    assert frames == pytest.approx(3.0 / walk.speed * 30, abs=2)  # the clip's own speed along the 3 m walk
    assert not np.allclose(cap.rotations[: len(proc.rotations)][:20], proc.rotations[:20], atol=0.05)


def _box(lo, hi) -> TriMesh:
    v = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])], float)
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],
                  [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])  # fmt: skip
    return TriMesh(v, f)


def _floor(size=3.0) -> TriMesh:
    v = np.array([[-size, 0, -size], [size, 0, -size], [size, 0, size], [-size, 0, size]], float)
    return TriMesh(v, np.array([[0, 2, 1], [0, 3, 2]]))


def test_a_gap_between_strokes_is_walked_around_what_stands_in_it():
    wardrobe = _box((-0.5, 0.0, -0.4), (0.5, 2.0, 0.4))
    ground = Walkable([_floor(), wardrobe])
    first = Segment("walk", np.column_stack([np.linspace(-2.5, -1.2, 20), np.zeros(20), np.zeros(20)]))
    second = Segment("walk", np.column_stack([np.linspace(1.2, 2.5, 20), np.zeros(20), np.zeros(20)]))
    anim = compose([first, second], clips=library(), bridge=ground.bridge)
    (a0, b0), (a1, b1) = anim.ranges
    assert a1 - b0 > 30  # a walk of its own in between: 2.4 m around the wardrobe
    between = anim.root[b0 + 1 : a1]
    inside = (np.abs(between[:, 0]) < 0.5 + 0.15) & (np.abs(between[:, 2]) < 0.4 + 0.15)
    assert not inside.any()  # the hips went round it, a body's width away
    rows = motion_metrics(skeleton(), anim, ["walk", "walk"], [first.path, second.path])
    assert max(r["foot_slide_mps"] for r in rows) <= 0.02
    speed = np.linalg.norm(np.diff(anim.root[:, [0, 2]], axis=0), axis=1) * 30
    assert speed.max() < 3.0  # no sliding across the gap (the old six-frame blend moved at 8-15 m/s)


def test_a_gap_no_walk_can_cross_is_a_cut_with_the_feet_planted():
    table = _box((0.5, 0.0, -0.5), (1.5, 0.8, 0.5))
    ground = Walkable([_floor(), table])
    first = Segment("walk", np.column_stack([np.linspace(-2.0, -1.0, 20), np.zeros(20), np.zeros(20)]))
    on_top = Segment("walk", np.column_stack([np.linspace(0.7, 1.3, 10), np.full(10, 0.8), np.zeros(10)]))
    anim = compose([first, on_top], clips=library(), bridge=ground.bridge)
    assert anim.cuts == [1]
    (_, b0), (a1, _) = anim.ranges
    assert a1 == b0 + 1
    assert anim.contacts[0][-1].any() and anim.contacts[1][0].any()  # planted either side of the cut
    assert blend_ratios(skeleton(), anim) == [None]


def test_a_captured_climb_ends_standing_on_the_top_and_never_goes_into_the_face():
    box = _box((1.0, 0.0, -0.5), (1.8, 0.9, 0.5))  # a wardrobe-like block: its face at x = 1, 0.9 m tall
    walk = Segment("walk", np.column_stack([np.linspace(-1.5, 0.4, 20), np.zeros(20), np.zeros(20)]))
    stroke = np.column_stack([np.full(10, 1.0), np.linspace(0.3, 0.88, 10), np.linspace(-0.1, 0.1, 10)])
    climb = Segment("climb", stroke, wall_normal=np.array([-1.0, 0.0, 0.0]), top=0.9, top_depth=0.8)
    anim = compose([walk, climb], clips=library(), bridge=Walkable([_floor(), box]).bridge)
    a, b = anim.ranges[1]
    feet = foot_points(skeleton(), anim.root, anim.rotations)[a : b + 1].reshape(-1, 3)
    inside = (feet[:, 0] > 1.0 + 0.02) & (np.abs(feet[:, 2]) < 0.5) & (feet[:, 1] < 0.9 - 0.02)
    assert not inside.any()  # no foot inside the block
    end = foot_points(skeleton(), anim.root, anim.rotations)[b]
    assert np.abs(end[..., 1].min(axis=1) - 0.9).max() < 0.02  # both feet on its top
    assert 1.0 < anim.root[b, 0] < 1.8 - 0.1 and abs(anim.root[b, 2]) < 0.05  # on it, where the stroke climbed
    rows = motion_metrics(skeleton(), anim, ["walk", "climb"], [walk.path, climb.path], None, [None, climb.wall_normal])
    assert rows[1]["foot_slide_mps"] <= 0.02 and rows[1]["top_error_m"] < 0.02 and rows[1]["root_to_path_m"] < 0.05
    assert max(blend_ratios(skeleton(), anim)) <= 1.5
    assert anim.root[a : b + 1, 1].max() - anim.root[a, 1] > 0.6  # the hips rose with the climb


@pytest.fixture(scope="module")
def room_figures(demo_shot, built_scene):
    _, strokes = demo_shot
    return {c: shot_figures(built_scene / "scene.usda", strokes, c) for c in ("captured", "procedural")}


def test_on_the_demo_room_captured_motion_meets_the_figures(room_figures):
    rows = room_figures["captured"]["motions"]
    for row in rows:
        assert row["foot_slide_mps"] <= 0.02, row
        if row["motion"] != "climb":  # the climb's hips hang off its wall; its feet stand on the wall
            assert row["feet_inside_m"] <= 0.02, row
            assert row["end_error_m"] <= 0.10, row
        if row["motion"] in ("jump", "frontflip", "backflip"):
            assert row["apex_error_m"] <= 0.05 and row["air_frames"] == row["air_frames_formula"], row
    ratios = [r for r in room_figures["captured"]["blend_ratios"] if r is not None]
    assert ratios and max(ratios) <= 1.5


def test_clips_import_and_list_and_a_shot_plays_the_imported_clip(tmp_path, capsys, demo_shot, built_scene,
                                                                  monkeypatch):  # fmt: skip
    monkeypatch.setenv("USDANIM_CLIPS", str(tmp_path / "clips"))
    source = shared_data("bvh/cmu_iclone/002_02.bvh")
    assert main(["clips", "import", str(source), "--motion", "walk", "--range", "10:140"]) == 0
    out = capsys.readouterr().out
    assert "walk: 002_02 (002_02.bvh frames 10-140)" in out and "stride" in out
    assert main(["clips", "list"]) == 0
    listing = capsys.readouterr().out.splitlines()
    assert any(line.startswith("walk: 002_02") and "[user:" in line for line in listing)
    assert any(line.startswith("run: run") and "[default library]" in line for line in listing)
    assert any(line.startswith("frontflip: procedural") for line in listing)
    _, strokes = demo_shot
    assert main(["sketch", str(built_scene / "scene.usda"), str(strokes), "--name", "mine"]) == 0
    from pxr import Sdf

    data = Sdf.Layer.FindOrOpen(str(built_scene / "shots" / "mine.usda")).customLayerData
    assert "walk=walk-002_02" in data["usdanim:clips"] and "frontflip=procedural" in data["usdanim:clips"]


def test_a_usdskel_character_plays_the_shot_by_reference(tmp_path, demo_shot, built_scene):
    from usdanim.commands.shot import sketch
    from usdanim.usd.check import check_split
    from usdanim.usd.read import open_stage
    from usdanim.usd.skinning import SkinnedBody

    character = shared_data(CESIUM)
    _, strokes = demo_shot
    shot = sketch(built_scene / "scene.usda", strokes, "cesium", character=character)
    layer = shot.parent / "cesium" / "animation.usda"
    text = layer.read_text()
    assert f"{os.path.relpath(character.resolve(), layer.parent.resolve())}@</CesiumMan>" in text  # referenced
    assert "point3f[] points" not in text  # its mesh is not copied
    stage = open_stage(shot)
    ours, theirs = check_split(stage)
    assert ours == [], ours
    skel = next(p for p in stage.Traverse() if p.GetTypeName() == "Skeleton")
    assert "leg_joint_L_1" in " ".join(skel.GetAttribute("joints").Get())  # its own joint names kept
    body = SkinnedBody(stage)
    lows = np.array([body.points_at(f)[:, 1].min() for f in range(0, 40, 2)])  # the walk: on the floor
    assert np.abs(lows).max() < 0.04
    highs = [body.points_at(f)[:, 1].max() for f in range(0, 40, 10)]
    assert 1.2 < np.median(highs) < 1.6  # CesiumMan's own height, standing up


def test_the_demo_strokes_file_round_trips_with_captured_clips(demo_shot):
    shot, strokes = demo_shot
    from pxr import Sdf

    data = Sdf.Layer.FindOrOpen(str(shot)).customLayerData
    assert data["usdanim:clips"].startswith("walk=walk-walk run=run-run jump=jump-002_04")
    assert json.loads(strokes.read_text())["strokes"]
