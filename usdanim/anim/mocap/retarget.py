"""Retargeting by joint positions: each target bone takes the direction of the source's bone and a twist from
the body's own reference lines (pelvis, shoulder line, knee and elbow bend planes), so neither rig's rest pose
(T-pose, A-pose), bone axes nor joint orientations enter; lengths are the target's, and the root's motion is
the source's scaled by the ratio of leg lengths.

Frames of reference: source positions in its file's world (any up axis, found from the motion: the axis the
head is above the hips along); target in the avatar's convention, Y-up, metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation as R

from .capture import local_from_world, posed, world_pose
from .rigmap import map_joints


@dataclass
class Rig:
    """A target skeleton: names (J,), parents (J,), rest local rotations (J, 4) and translations (J, 3), m."""

    names: tuple[str, ...]
    parents: np.ndarray
    rest_rotations: np.ndarray
    offsets: np.ndarray

    def rest_world(self) -> tuple[np.ndarray, np.ndarray]:
        rot, pos = world_pose(self.parents, self.rest_rotations[None], self.offsets[None])
        return rot[0], pos[0]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def up_alignment(pos: np.ndarray, joints: dict[str, int]) -> R:
    """The rotation taking the source's up axis (the coordinate axis nearest the mean hips → head direction
    over the clip) to +Y. pos: (F, J, 3)."""
    up = np.mean(_unit(pos[:, joints["Head"]] - pos[:, joints["Hips"]]), axis=0)
    axis = int(np.argmax(np.abs(up)))
    src = np.zeros(3)
    src[axis] = np.sign(up[axis]) or 1.0
    target = np.array([0.0, 1.0, 0.0])
    if src @ target > 0.5:
        return R.identity()
    if src @ target < -0.5:
        return R.from_rotvec([np.pi, 0.0, 0.0])
    v = np.cross(src, target)
    return R.from_rotvec(v / np.linalg.norm(v) * np.pi / 2)


def _frame(primary: np.ndarray, secondary: np.ndarray) -> np.ndarray:
    """(F, 3, 3) orthonormal bases whose columns are primary, secondary made orthogonal, their cross."""
    e1 = _unit(primary)
    e2 = _unit(secondary - np.sum(secondary * e1, axis=-1, keepdims=True) * e1)
    return np.stack([e1, e2, np.cross(e1, e2)], axis=-1)


def _references(p: dict[str, np.ndarray]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """For each canonical joint present, (primary, secondary) world directions (F, 3) from positions ``p``
    (canonical name → (F, 3)). The same construction serves the source's frames and the target's rest."""
    hip_mid = (p["LeftUpLeg"] + p["RightUpLeg"]) / 2
    chest = next(p[k] for k in ("Spine2", "Spine1", "Spine", "Neck") if k in p)
    neck = p.get("Neck", p["Head"])
    left_hips = p["LeftUpLeg"] - p["RightUpLeg"]
    left_chest = p["LeftArm"] - p["RightArm"]
    up_hips = chest - hip_mid
    fwd_hips = np.cross(left_hips, up_hips)
    fwd_chest = np.cross(left_chest, neck - chest)
    refs: dict[str, tuple[np.ndarray, np.ndarray]] = {"Hips": (up_hips, left_hips)}
    spine = [k for k in ("Spine", "Spine1", "Spine2", "Neck", "Head") if k in p]
    for a, b in zip(spine, spine[1:], strict=False):
        w = 0.0 if a == "Spine" else 1.0
        refs[a] = (p[b] - p[a], left_hips * (1 - w) + left_chest * w)
    for side in ("Left", "Right"):
        up_leg, leg, foot = p[f"{side}UpLeg"], p[f"{side}Leg"], p[f"{side}Foot"]
        thigh, shin = leg - up_leg, foot - leg
        scale = np.linalg.norm(thigh, axis=-1, keepdims=True) * np.linalg.norm(shin, axis=-1, keepdims=True)
        bend = np.cross(thigh, shin) + 0.1 * scale * _unit(np.cross(_unit(thigh), -_unit(fwd_hips)))
        refs[f"{side}UpLeg"] = (thigh, bend)
        refs[f"{side}Leg"] = (shin, bend)
        if f"{side}ToeBase" in p:
            refs[f"{side}Foot"] = (p[f"{side}ToeBase"] - foot, left_hips)
        arm, fore, hand = p[f"{side}Arm"], p[f"{side}ForeArm"], p[f"{side}Hand"]
        upper, lower = fore - arm, hand - fore
        scale = np.linalg.norm(upper, axis=-1, keepdims=True) * np.linalg.norm(lower, axis=-1, keepdims=True)
        bend = np.cross(upper, lower) + 0.1 * scale * _unit(np.cross(_unit(upper), _unit(fwd_chest)))
        refs[f"{side}Arm"] = (upper, bend)
        refs[f"{side}ForeArm"] = (lower, bend)
        if f"{side}Shoulder" in p:
            refs[f"{side}Shoulder"] = (arm - p[f"{side}Shoulder"], neck - chest)
    return refs


def leg_length(pos: np.ndarray, joints: dict[str, int]) -> float:
    """Mean hip-joint → knee → ankle length of the two legs; pos (J, 3)."""
    total = 0.0
    for side in ("Left", "Right"):
        a, b, c = (pos[joints[f"{side}{k}"]] for k in ("UpLeg", "Leg", "Foot"))
        total += np.linalg.norm(b - a) + np.linalg.norm(c - b)
    return total / 2


def retarget(src_names: tuple[str, ...], src_parents: np.ndarray, src_pos: np.ndarray, target: Rig,
             source: str = "", src_rest: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Source world joint positions (F, J_s, 3) → the target's root position (F, 3) and local rotations
    (F, J_t, 4). ``src_rest`` (J_s, 3): the source's rest positions, for its leg length (the first frame's
    otherwise)."""
    sj = map_joints(src_names, src_parents, source)
    tj = map_joints(target.names, target.parents, "the target skeleton")
    align = up_alignment(src_pos, sj)
    frames = len(src_pos)
    src = {k: align.apply(src_pos[:, i].reshape(-1, 3)).reshape(frames, 3) for k, i in sj.items() if k in tj}
    rest_rot, rest_pos = target.rest_world()
    rest = {k: rest_pos[i][None] for k, i in tj.items() if k in sj}
    src_refs, rest_refs = _references(src), _references(rest)
    scale = leg_length(rest_pos, tj) / leg_length(src_rest if src_rest is not None else src_pos[0], sj)
    n = len(target.names)
    world = np.zeros((frames, n, 4))
    for i, p in enumerate(target.parents):
        canon = next((k for k, v in tj.items() if v == i), None)
        if canon in src_refs and canon in rest_refs:
            cur = _frame(*src_refs[canon])
            base = _frame(*rest_refs[canon])[0]
            delta = R.from_matrix(cur @ base.T)
            world[:, i] = (delta * R.from_quat(np.repeat(rest_rot[i][None], frames, 0))).as_quat()
        elif p >= 0:
            world[:, i] = (R.from_quat(world[:, p]) * R.from_quat(np.repeat(target.rest_rotations[i][None],
                                                                            frames, 0))).as_quat()  # fmt: skip
        else:
            world[:, i] = target.rest_rotations[i]
    hips = src["Hips"] * scale
    # the target's hips joint sits where the source's does; its root joint (if above the hips) follows
    root = hips - (rest_pos[tj["Hips"]] - rest_pos[0]) if tj["Hips"] != 0 else hips
    # each leg bent so the ankle sits where the source's does relative to the hips, scaled; knee toward the source's
    _, pos = posed(target.parents, target.offsets, root, local_from_world(target.parents, world))
    sides = ("Left", "Right")
    goals = np.stack([pos[:, tj["Hips"]] + (src[f"{s}Foot"] - src["Hips"]) * scale for s in sides], axis=1)
    poles = np.stack([src[f"{s}Leg"] - src[f"{s}UpLeg"] for s in sides], axis=1)
    world = two_bone_legs(target.parents, target.offsets, leg_joints(tj), world, pos, goals, poles)
    return root, local_from_world(target.parents, world)


def swing(a: np.ndarray, b: np.ndarray) -> R:
    """Per row, the shortest rotation turning direction a (F, 3) into b (F, 3)."""
    a, b = _unit(a), _unit(b)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1)
    angle = np.arctan2(s, np.sum(a * b, axis=-1))
    fallback = np.cross(a, np.where(np.abs(a[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]]))
    axis = np.where((s < 1e-9)[:, None], fallback, axis)
    return R.from_rotvec(_unit(axis) * angle[:, None])


def two_bone_legs(parents: np.ndarray, offsets: np.ndarray, legs: list[tuple[int, int, int]], world: np.ndarray,
                  pos: np.ndarray, goals: np.ndarray, poles: np.ndarray) -> np.ndarray:  # fmt: skip
    """World rotations (F, J, 4) with each leg (hip, knee, ankle joint indices) bent by two-bone IK so that its
    ankle reaches ``goals[:, k]`` (F, 2, 3), the knee toward ``poles[:, k]``; ``pos`` (F, J, 3) the pose before.
    Thighs and shins turn; every other joint keeps its world rotation (the feet theirs)."""
    world = world.copy()
    for k, (a, b, c) in enumerate(legs):
        hip, knee, ankle = pos[:, a], pos[:, b], pos[:, c]
        l1, l2 = np.linalg.norm(offsets[b]), np.linalg.norm(offsets[c])
        d = goals[:, k] - hip
        dist = np.clip(np.linalg.norm(d, axis=1), 1e-4, (l1 + l2) * 0.9999)
        u = _unit(d)
        pole = poles[:, k]
        side_dir = _unit(pole - np.sum(pole * u, axis=1, keepdims=True) * u)
        along = (l1 * l1 - l2 * l2 + dist * dist) / (2 * dist)
        height = np.sqrt(np.maximum(l1 * l1 - along * along, 0.0))
        new_knee = hip + u * along[:, None] + side_dir * height[:, None]
        new_ankle = hip + u * dist[:, None]
        turn_thigh = swing(knee - hip, new_knee - hip)
        world[:, a] = (turn_thigh * R.from_quat(world[:, a])).as_quat()
        turn_shin = swing(turn_thigh.apply(ankle - knee), new_ankle - new_knee) * turn_thigh
        world[:, b] = (turn_shin * R.from_quat(world[:, b])).as_quat()
    return world


def leg_joints(joints: dict[str, int]) -> list[tuple[int, int, int]]:
    """(hip, knee, ankle) joint indices of the left and the right leg."""
    return [tuple(joints[f"{side}{j}"] for j in ("UpLeg", "Leg", "Foot")) for side in ("Left", "Right")]
