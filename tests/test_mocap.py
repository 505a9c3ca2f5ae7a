"""Captured motion in: BVH and UsdSkel clips read (both sample sets and hand-made files with other channel
orders, axes, units and roots), bad files refused in one line, retargeted onto the avatar with the feet's path
kept, analysed as a user would judge the clip (speed, stride, flight)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from conftest import shared_data
from scipy.spatial.transform import Rotation as R

from usdanim.anim.mocap.bvh import read_bvh
from usdanim.anim.mocap.library import make_clip, read_capture
from usdanim.anim.mocap.rigmap import CANONICAL, map_joints
from usdanim.anim.mocap.usdskel_clip import read_usd_clip
from usdanim.cli import main
from usdanim.commands.motion_eval import retarget_fidelity
from usdanim.errors import InputError

MASS = "bvh/mass/data/motion"
CMU = "bvh/cmu_iclone"


def _feet_above_hips(cap):
    """Hips height above the lower foot (m) per frame, and the file's up axis found from the motion."""
    _, pos = cap.world()
    j = map_joints(cap.names, cap.parents)
    up = np.mean(pos[:, j["Head"]] - pos[:, j["Hips"]], axis=0)
    axis = int(np.argmax(np.abs(up)))
    feet = np.minimum(pos[:, j["LeftFoot"], axis], pos[:, j["RightFoot"], axis]) * np.sign(up[axis])
    return pos[:, j["Hips"], axis] * np.sign(up[axis]) - feet, axis


@pytest.mark.parametrize("name", ["walk", "run", "backflip"])
def test_mass_clips_read_in_metres_at_120_fps(name):
    cap = read_bvh(shared_data(f"{MASS}/{name}.bvh"))
    assert abs(cap.fps - 120) < 0.01
    assert len([n for n in cap.names if not n.endswith("_End")]) == 37
    hips, axis = _feet_above_hips(cap)
    assert axis == 1  # Y up
    assert 0.7 < np.median(hips) < 1.1  # a person's hips above the ankles: centimetres became metres
    assert set(CANONICAL) - {"Spine2"} <= set(map_joints(cap.names, cap.parents))  # Character1_* names


@pytest.mark.parametrize("name", ["002_01", "002_04", "001_14"])
def test_cmu_iclone_clips_read_with_either_root(name):
    cap = read_capture(shared_data(f"{CMU}/{name}.bvh"))
    assert abs(cap.fps - 60) < 0.01
    hips, _ = _feet_above_hips(cap)
    assert 0.7 < np.median(hips) < 1.1
    joints = map_joints(cap.names, cap.parents)
    assert cap.names[joints["Hips"]] == "CC_Base_Hip"  # under RL_BoneRoot or the root itself


def test_usdskel_character_animation_reads_upright():
    cap = read_usd_clip(shared_data("usd/cesium/test_assets/USDZ/CesiumMan/CesiumMan.usdz"))
    assert (cap.frames, len(cap.names), cap.fps) == (48, 19, 24.0)
    _, pos = cap.world()
    j = map_joints(cap.names, cap.parents)
    assert (pos[:, j["Head"], 1] > pos[:, j["Hips"], 1] + 0.2).all()  # the Z_UP transform was folded in
    assert (pos[:, j["Hips"], 1] > pos[:, j["LeftFoot"], 1]).all()


def _write_bvh(path, joints, frames, frame_time=1 / 30, extra_root=False):
    """joints: [(name, parent name or None, offset (3,), channels list)] in order; frames: rows of numbers."""
    children: dict = {}
    for name, parent, _, _ in joints:
        children.setdefault(parent, []).append(name)
    spec = {name: (offset, channels) for name, _, offset, channels in joints}
    lines = ["HIERARCHY"]

    def emit(name, depth, root):
        pad = "  " * depth
        offset, channels = spec[name]
        lines.extend([f"{pad}{'ROOT' if root else 'JOINT'} {name}", f"{pad}{{",
                      f"{pad}  OFFSET {' '.join(f'{v:.6f}' for v in offset)}",
                      f"{pad}  CHANNELS {len(channels)} {' '.join(channels)}"])  # fmt: skip
        for child in children.get(name, []):
            emit(child, depth + 1, False)
        if name not in children:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0 0.1 0", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    for root in children[None]:
        emit(root, 0, True)
    if extra_root:
        lines += ["ROOT Prop", "{", "  OFFSET 1 0 1", "  CHANNELS 3 Xposition Yposition Zposition", "}"]
        frames = [list(row) + [1.0, 0.0, 1.0] for row in frames]
    lines += ["MOTION", f"Frames: {len(frames)}", f"Frame Time: {frame_time:.6f}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in frames]
    path.write_text("\n".join(lines) + "\n")
    return path


def _rig_motion(order: str, unit: float, knee_channel: bool, n: int = 12, seed: int = 5):
    """A hips + leg rig and its motion, Euler angles in ``order``, lengths in ``unit`` m."""
    rng = np.random.default_rng(seed)
    rot = [R.from_rotvec(rng.normal(0, 0.4, (n, 3))) for _ in range(3)]
    rots = [" ".join(f"{a}rotation" for a in order).split()]
    joints = [("Hips", None, np.zeros(3), ["Xposition", "Yposition", "Zposition", *rots[0]]),
              ("LeftUpLeg", "Hips", np.array([0.1, -0.05, 0]) / unit, rots[0]),
              ("LeftLeg", "LeftUpLeg", np.array([0, -0.42, 0]) / unit,
               (["Yposition"] if knee_channel else []) + rots[0]),
              ("LeftFoot", "LeftLeg", np.array([0, -0.41, 0]) / unit, rots[0])]  # fmt: skip
    hips = np.column_stack([np.linspace(0, 1, n), np.full(n, 0.9), np.zeros(n)])
    frames = []
    for f in range(n):
        row = list(hips[f] / unit) + list(rot[0][f].as_euler(order, degrees=True))
        row += list(rot[1][f].as_euler(order, degrees=True))
        row += ([-0.42 / unit] if knee_channel else []) + list(rot[2][f].as_euler(order, degrees=True))
        row += [0.0, 0.0, 0.0]
        frames.append(row)
    return joints, frames, hips


VARIANTS = [("XYZ", 1.0, True, True), ("YZX", 0.001, False, False), ("ZYX", 0.0254, True, False)]


@pytest.mark.parametrize(("order", "unit", "knee_channel", "extra_root"), VARIANTS)
def test_any_rotation_order_unit_translation_channel_and_extra_root_give_the_same_motion(
        tmp_path, order, unit, knee_channel, extra_root):  # fmt: skip
    ref_joints, ref_frames, hips = _rig_motion("ZXY", 0.01, False)
    ref = read_bvh(_write_bvh(tmp_path / "ref.bvh", ref_joints, ref_frames), scale=0.01)
    joints, frames, _ = _rig_motion(order, unit, knee_channel)
    cap = read_bvh(_write_bvh(tmp_path / "rig.bvh", joints, frames, extra_root=extra_root), scale=unit)
    _, pos = cap.world()
    _, ref_pos = ref.world()
    for name in ("Hips", "LeftUpLeg", "LeftLeg", "LeftFoot"):
        np.testing.assert_allclose(pos[:, cap.index(name)], ref_pos[:, ref.index(name)], atol=1e-5)
    np.testing.assert_allclose(pos[:, cap.index("Hips")], hips, atol=1e-5)
    assert ("Prop" in cap.names) == extra_root


def test_bones_along_another_axis_and_units_found_from_the_body(tmp_path):
    # legs whose bones run along +X in the rest pose (turned down by the motion), in millimetres, no scale given
    n = 6
    joints = [("Hips", None, np.zeros(3), ["Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation",
                                           "Yrotation"]),
              ("Spine", "Hips", np.array([0, 500.0, 0]), ["Zrotation", "Xrotation", "Yrotation"]),
              ("Head", "Spine", np.array([0, 600.0, 0]), ["Zrotation", "Xrotation", "Yrotation"]),
              ("LeftUpLeg", "Hips", np.array([100.0, 0, 0]), ["Zrotation", "Xrotation", "Yrotation"]),
              ("LeftLeg", "LeftUpLeg", np.array([450.0, 0, 0]), ["Zrotation", "Xrotation", "Yrotation"]),
              ("LeftFoot", "LeftLeg", np.array([430.0, 0, 0]), ["Zrotation", "Xrotation", "Yrotation"])]  # fmt: skip
    twist = np.linspace(0, 80, n)  # about the bone's own axis: moves nothing below it
    frames = [[0, 950.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, -90.0, twist[f], 0, 0, 0, 0, 0, 0, 0] for f in range(n)]
    cap = read_bvh(_write_bvh(tmp_path / "x_bones.bvh", joints, frames))
    _, pos = cap.world()
    np.testing.assert_allclose(pos[:, cap.index("LeftLeg")], np.tile([0.1, 0.5, 0.0], (n, 1)), atol=1e-6)
    np.testing.assert_allclose(pos[:, cap.index("LeftFoot")], np.tile([0.1, 0.07, 0.0], (n, 1)), atol=1e-6)


BAD = {
    "truncated": ("MOTION\nFrames: 5\nFrame Time: 0.01\n0 0 0 0 0 0\n0 0 0 0 0 0\n", "truncated MOTION: 2 of 5"),
    "channels": ("MOTION\nFrames: 1\nFrame Time: 0.01\n0 0 0 0 0\n", "5 values, the hierarchy has 6 channels"),
    "nan": ("MOTION\nFrames: 2\nFrame Time: 0.01\n0 0 0 0 0 0\n0 nan 0 0 0 0\n", "frame 1 (line 15): NaN"),
    "zero": ("MOTION\nFrames: 0\nFrame Time: 0.01\n", "0 frames"),
}
HEADER = ("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation"
          " Yrotation\n  End Site\n  {\n    OFFSET 0 10 0\n  }\n}\n")  # fmt: skip


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_bvh_is_one_line_naming_the_file_and_exit_1(tmp_path, capsys, case):
    body, expected = BAD[case]
    path = tmp_path / f"{case}.bvh"
    path.write_text(HEADER + body)
    with pytest.raises(InputError, match=re.escape(expected)):
        read_bvh(path)
    assert main(["clips", "import", str(path), "--motion", "walk", "--folder", str(tmp_path / "lib")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"usdanim: error: {path}:") and expected in err[0]
    assert not (tmp_path / "lib").exists() or not any((tmp_path / "lib").iterdir())


@pytest.mark.parametrize("source", [f"{MASS}/walk.bvh", f"{MASS}/run.bvh", f"{MASS}/backflip.bvh",
                                    f"{CMU}/002_01.bvh", f"{CMU}/002_04.bvh"])  # fmt: skip
def test_retargeted_feet_follow_the_source_feet_within_5_percent_of_leg_length(source):
    fidelity = retarget_fidelity(shared_data(source))
    assert fidelity["max"] < 0.05


def test_retargeting_another_rig_keeps_its_feet_on_average():
    # CesiumMan's legs straighten past the avatar's reach at full stride: most frames are exact, a few clamp
    fidelity = retarget_fidelity(shared_data("usd/cesium/test_assets/USDZ/CesiumMan/CesiumMan.usdz"))
    assert fidelity["mean"] < 0.05 and fidelity["max"] < 0.12


def _source_speed(cap) -> float:
    """The source clip's own mean speed over the ground (hips travel / duration), m/s."""
    _, pos = cap.world()
    j = map_joints(cap.names, cap.parents)
    hips = pos[:, j["Hips"]]
    _, axis = _feet_above_hips(cap)
    flat = np.delete(hips, axis, axis=1)
    return float(np.linalg.norm(flat[-1] - flat[0]) / ((cap.frames - 1) / cap.fps))


@pytest.mark.parametrize("source", [f"{MASS}/walk.bvh", f"{CMU}/002_01.bvh", f"{CMU}/002_02.bvh"])
def test_a_walk_cycle_keeps_the_source_speed_and_takes_two_steps(source):
    path = shared_data(source)
    clip = make_clip(path, "walk")
    cap = read_capture(path)
    leg_scale = 0.83 / 0.9  # the avatar's legs against these actors' (about 0.9 m): speed scales with them
    assert clip.speed == pytest.approx(_source_speed(cap) * leg_scale, rel=0.25)
    onsets = [int(np.sum(np.diff(np.concatenate([[clip.contacts[-1, k]], clip.contacts[:, k]]).astype(int)) == 1))
              for k in range(2)]  # fmt: skip
    assert onsets == [1, 1]  # one loop = one step of each foot
    assert 0.8 < clip.stride / clip.speed < 1.4  # a walking cycle lasts about a second


def test_a_run_with_one_step_is_completed_by_its_mirror():
    clip = make_clip(shared_data(f"{MASS}/run.bvh"), "run")
    half = len(clip.root) // 2
    np.testing.assert_array_equal(clip.contacts[half:], clip.contacts[:half, ::-1])  # the mirror swaps feet
    assert clip.contacts[:, 0].any() and clip.contacts[:, 1].any()
    airborne = ~clip.contacts.any(axis=1)
    assert 0.3 < airborne.mean() < 0.8  # a run has flight phases
    assert clip.speed > 3.0


@pytest.mark.parametrize(("source", "motion"), [(f"{MASS}/backflip.bvh", "backflip"), (f"{CMU}/002_04.bvh", "jump")])
def test_an_in_air_clip_has_its_flight_between_take_off_and_landing(source, motion):
    clip = make_clip(shared_data(source), motion)
    st = clip.states
    order = ["anticipate", "launch", "ascent", "descent", "landing", "follow_through"]
    for a, b in zip(order, order[1:], strict=False):
        assert st[a][1] + 1 == st[b][0]  # the states tile the clip
    assert not clip.contacts[st["ascent"][0] : st["descent"][1] + 1].any(axis=1).any()
    assert clip.contacts[st["launch"][1]].any() and clip.contacts[st["landing"][0]].any()
    apex = st["ascent"][1]
    assert clip.root[apex, 1] == pytest.approx(clip.root[st["ascent"][0] : st["descent"][1] + 1, 1].max())
    assert 0.2 < clip.apex_height < 1.2
    if motion == "backflip":  # the body turns over backwards in the air
        fwd = R.from_quat(clip.rotations[st["ascent"][0] : st["descent"][1] + 1, 0]).apply([0.0, 0.0, 1.0])
        assert fwd[:, 1].max() > 0.7  # facing up at some point: head back
