"""Motion composition: clips laid along 3D paths, one frame per 1/30 s.

Ground cycles place footsteps along the path (stride from the clip), keep each planted foot where it landed and
reach it with two-bone IK, so feet neither slide nor float; the cycle's phase follows distance, not frames.
In-air motions keep the feet at take-off and landing during anticipation and landing and follow the sketched
trajectory in between (ascent and descent resampled to their gravity frame counts). The avatar faces along the
path (walk, run), into the wall (climb) or along the ground direction (in air). Consecutive motions blend over a
few frames. Stage frame: Y-up, metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation as R

from .clips import CLIMB, CycleClip, InAirClip
from .kinematics import aim, two_bone_ik
from .skeleton import ANKLE_HEIGHT, HIP_HEIGHT, SHIN, THIGH, Skeleton, skeleton

BLEND_FRAMES = 6
UP = np.array([0.0, 1.0, 0.0])


@dataclass
class Animation:
    """root: (F, 3) hips position; rotations: (F, J, 4) local joint quaternions (x, y, z, w); ranges: per
    motion (first, last) frame; states: per motion the in-air state frames (absolute) or {}."""

    root: np.ndarray
    rotations: np.ndarray
    ranges: list[tuple[int, int]] = field(default_factory=list)
    states: list[dict[str, tuple[int, int]]] = field(default_factory=list)
    contacts: list[np.ndarray] = field(default_factory=list)  # per motion: (F_m, 2) bool planted left/right
    cuts: list[int] = field(default_factory=list)  # motions the shot cuts to (no walk reached their start)

    @property
    def frames(self) -> int:
        return len(self.root)


class PoseBuilder:
    """Turns a few intuitive controls into joint rotations of the skeleton."""

    def __init__(self, skel: Skeleton | None = None) -> None:
        self.skel = skel or skeleton()
        s = self.skel
        self.j = {name: i for i, name in enumerate(s.names)}

    def pose(self, root: np.ndarray, yaw: float, pitch: float = 0.0, lean: float = 0.0, twist: float = 0.0,
             feet: tuple[np.ndarray, np.ndarray] | None = None, leg_fk: tuple[float, float] | None = None,
             arm_swing: float = 0.0, arms_up: float = 0.0, elbow: float = 0.5) -> np.ndarray:  # fmt: skip
        """(J, 4) local quaternions. feet: world ankle targets (left, right) for IK; else leg_fk = (hip flexion,
        knee bend) in radians for both legs. arm_swing: ±radians (left arm forward for positive)."""
        s, j = self.skel, self.j
        n = len(s.names)
        local = [R.identity() for _ in range(n)]
        facing = R.from_euler("y", yaw)
        hips = facing * R.from_euler("x", pitch) * R.from_euler("y", -0.3 * twist)
        local[j["Hips"]] = hips
        local[j["Spine"]] = R.from_euler("x", lean * 0.4) * R.from_euler("y", 0.3 * twist)
        local[j["Spine1"]] = R.from_euler("x", lean * 0.3) * R.from_euler("y", 0.3 * twist)
        local[j["Spine2"]] = R.from_euler("x", lean * 0.3)
        local[j["Neck"]] = R.from_euler("x", -lean * 0.5)
        lower = np.deg2rad(72) * (1 - arms_up) - np.deg2rad(80) * arms_up
        for side, sign in (("Left", 1.0), ("Right", -1.0)):
            swing = arm_swing * sign
            local[j[f"{side}Arm"]] = R.from_euler("x", -swing - arms_up * 0.4) * R.from_euler("z", -sign * lower)
            local[j[f"{side}ForeArm"]] = R.from_euler("y", -sign * (elbow + max(0.0, swing) * 0.6))
        if feet is not None:
            self._legs_ik(local, root, hips, feet, yaw)
        else:
            flex, knee = leg_fk or (0.0, 0.0)
            for side in ("Left", "Right"):
                local[j[f"{side}UpLeg"]] = R.from_euler("x", -flex)
                local[j[f"{side}Leg"]] = R.from_euler("x", knee)
                local[j[f"{side}Foot"]] = R.from_euler("x", -0.3 * knee)
        return np.stack([r.as_quat() for r in local])

    def _legs_ik(self, local: list, root: np.ndarray, hips: R, feet, yaw: float) -> None:
        s, j = self.skel, self.j
        forward = R.from_euler("y", yaw).apply([0.0, 0.0, 1.0])
        for side, target in zip(("Left", "Right"), feet, strict=True):
            up_leg = j[f"{side}UpLeg"]
            hip = root + hips.apply(s.offsets[up_leg])
            knee, reach = two_bone_ik(hip, target, THIGH, SHIN, forward)
            thigh_rot = aim(hips, s.offsets[j[f"{side}Leg"]], knee - hip)
            local[up_leg] = thigh_rot
            thigh_world = hips * thigh_rot
            shin_rot = aim(thigh_world, s.offsets[j[f"{side}Foot"]], reach - knee)
            local[j[f"{side}Leg"]] = shin_rot
            shin_world = thigh_world * shin_rot
            local[j[f"{side}Foot"]] = shin_world.inv() * R.from_euler("y", yaw)  # foot flat, along the facing


def arc(points: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def at(points: np.ndarray, s_points: np.ndarray, s: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(s, s_points, points[:, a]) for a in range(3)], axis=-1)


def _yaw_of(direction: np.ndarray) -> float:
    return float(np.arctan2(direction[0], direction[2]))


def _smooth(x: np.ndarray) -> np.ndarray:
    return x * x * (3 - 2 * x)


def ground_cycle(builder: PoseBuilder, path: np.ndarray, clip: CycleClip, wall_normal: np.ndarray | None = None):
    """Frames of a cycle along ``path`` (n, 3) on the surface. Returns (root (F, 3), rotations (F, J, 4),
    contacts (F, 2) bool, feet (F, 2, 3) world ankle targets)."""
    s_pts = arc(path)
    total = float(s_pts[-1])
    frames = max(2, int(round(total / clip.speed * 30)) + 1)
    s = np.linspace(0.0, total, frames)
    centre = at(path, s_pts, s)
    climbing = clip is CLIMB and wall_normal is not None
    if climbing:
        n = wall_normal / np.linalg.norm(wall_normal)
        yaw = np.full(frames, _yaw_of(-n))
        lateral = np.cross(UP, -n)
    else:
        ahead = at(path, s_pts, np.clip(s + 0.15, 0, total)) - at(path, s_pts, np.clip(s - 0.15, 0, total))
        ahead[:, 1] = 0.0
        for f in range(frames):  # keep the last good direction where the path is vertical or degenerate
            if np.linalg.norm(ahead[f]) < 1e-6:
                ahead[f] = ahead[f - 1] if f else [0.0, 0.0, 1.0]
        yaw = np.unwrap(np.array([_yaw_of(a) for a in ahead]))
    step = clip.stride / 2
    feet = np.zeros((frames, 2, 3))
    contacts = np.zeros((frames, 2), dtype=bool)
    for foot, start in ((0, 0.0), (1, step)):  # left plants at 0, L, 2L...; right half a stride later
        regular = np.arange(start, total, clip.stride)
        plants_s = np.unique(np.concatenate([[0.0], regular, [total]]))
        plants_s = np.concatenate([plants_s, [total]])  # a last, empty interval: stand at the end
        half = clip.duty * clip.stride / 2
        side = 1.0 if foot == 0 else -1.0
        plant_pos = []
        for ps in plants_s:
            c = at(path, s_pts, np.array([ps]))[0]
            if climbing:
                plant_pos.append(c + lateral * side * 0.12 + n * 0.02 + UP * ANKLE_HEIGHT)
            else:
                k = int(np.clip(np.searchsorted(s, ps), 0, frames - 1))
                lat = np.array([np.cos(yaw[k]), 0.0, -np.sin(yaw[k])])
                plant_pos.append(c + lat * side * 0.1 + UP * ANKLE_HEIGHT)
        plant_pos = np.array(plant_pos)
        for f in range(frames):
            k = int(np.searchsorted(plants_s, s[f], side="right") - 1)
            k = int(np.clip(k, 0, len(plants_s) - 2))
            a, b = plants_s[k], plants_s[k + 1]
            margin = min(half, 0.4 * (b - a))  # short first and last steps keep a swing
            if b - a < 1e-6 or s[f] <= a + margin:
                feet[f, foot] = plant_pos[k]
                contacts[f, foot] = True
            elif s[f] >= b - margin:
                feet[f, foot] = plant_pos[k + 1]
                contacts[f, foot] = True
            else:
                u = (s[f] - (a + margin)) / max(b - a - 2 * margin, 1e-6)
                lift = UP if not climbing else (UP * 0.3 + n)
                feet[f, foot] = (
                    plant_pos[k]
                    + (plant_pos[k + 1] - plant_pos[k]) * _smooth(u)
                    + lift * clip.swing * np.sin(np.pi * u)
                )
    phase = 2 * np.pi * s / clip.stride
    root = np.zeros((frames, 3))
    rotations = []
    for f in range(frames):
        if climbing:
            base = centre[f] + n * 0.32 + UP * (HIP_HEIGHT - clip.hip_drop)
        else:
            ground = min(feet[f, 0, 1], feet[f, 1, 1]) - ANKLE_HEIGHT
            ground = max(ground, centre[f, 1] - 0.02)
            base = np.array([centre[f, 0], ground + HIP_HEIGHT - clip.hip_drop, centre[f, 2]])
            base[1] += clip.bob * np.cos(2 * phase[f])
        root[f] = base
        planted = (feet[f, 0], feet[f, 1])
        if climbing:  # hands reach up alternately
            pose = builder.pose(base, float(yaw[f]), feet=planted, arm_swing=0.5 * np.sin(phase[f]), arms_up=0.85,
                                elbow=0.6)  # fmt: skip
        else:  # arms counter-swing against the legs
            swing = clip.arm_swing * np.sin(phase[f])
            twist = 0.3 * np.sin(phase[f]) * clip.arm_swing
            elbow = 1.1 if clip.name == "run" else 0.35
            pose = builder.pose(base, float(yaw[f]), lean=clip.lean, twist=twist, feet=planted, arm_swing=swing,
                                elbow=elbow)  # fmt: skip
        rotations.append(pose)
    return root, np.stack(rotations), contacts, feet


def in_air(builder: PoseBuilder, trajectory: np.ndarray, ascent: int, clip: InAirClip):
    """Frames of a jump or flip. ``trajectory`` (ascent + descent + 1, 3) is the ground point of the body from
    take-off to landing (the hips fly ``HIP_HEIGHT`` above it); ``ascent`` frames reach the apex."""
    start, end = trajectory[0], trajectory[-1]
    ground_dir = end - start
    ground_dir[1] = 0.0
    yaw = _yaw_of(ground_dir) if np.linalg.norm(ground_dir) > 1e-6 else 0.0
    lat = np.array([np.cos(yaw), 0.0, -np.sin(yaw)])
    feet0 = (start + lat * 0.1 + UP * ANKLE_HEIGHT, start - lat * 0.1 + UP * ANKLE_HEIGHT)
    feet1 = (end + lat * 0.1 + UP * ANKLE_HEIGHT, end - lat * 0.1 + UP * ANKLE_HEIGHT)
    root, rots, contacts = [], [], []
    stand = HIP_HEIGHT - 0.04
    for f in range(clip.anticipate):
        u = _smooth((f + 1) / clip.anticipate)
        base = start + UP * (stand - clip.crouch * u)
        root.append(base)
        rots.append(builder.pose(base, yaw, lean=0.4 * u, feet=feet0, arm_swing=-0.8 * u))
        contacts.append((True, True))
    for f in range(clip.launch):
        u = _smooth((f + 1) / clip.launch)
        base = start + UP * (stand - clip.crouch * (1 - u) + 0.04 * u)
        root.append(base)
        rots.append(builder.pose(base, yaw, lean=0.4 * (1 - u), feet=feet0, arm_swing=0.8 * u, arms_up=0.6 * u))
        contacts.append((True, True))
    flight = len(trajectory) - 1
    for f in range(1, flight + 1):
        u = f / flight
        base = trajectory[f] + UP * HIP_HEIGHT
        pitch = clip.rotation * 2 * np.pi * _smooth(u)
        tuck = clip.tuck * np.sin(np.pi * u)
        root.append(base)
        rots.append(builder.pose(base, yaw, pitch=pitch, leg_fk=(1.5 * tuck, 2.0 * tuck), arms_up=0.8 * (1 - tuck),
                                 arm_swing=0.5 * tuck, elbow=0.4 + tuck))  # fmt: skip
        contacts.append((False, False))
    for f in range(clip.landing):
        u = _smooth((f + 1) / clip.landing)
        base = end + UP * (HIP_HEIGHT - clip.crouch * u)
        root.append(base)
        rots.append(builder.pose(base, yaw, lean=0.35 * u, feet=feet1, arm_swing=0.4 * (1 - u), arms_up=0.3 * (1 - u)))
        contacts.append((True, True))
    for f in range(clip.follow_through):
        u = _smooth((f + 1) / clip.follow_through)
        base = end + UP * (HIP_HEIGHT - clip.crouch * (1 - u) - 0.04 * u)
        root.append(base)
        rots.append(builder.pose(base, yaw, lean=0.35 * (1 - u), feet=feet1))
        contacts.append((True, True))
    states = clip.states(ascent, flight - ascent)
    return np.array(root), np.stack(rots), np.array(contacts), states


@dataclass
class Segment:
    """One motion to compose: motion name and its 3D path (ground motions) or trajectory (in air)."""

    motion: str
    path: np.ndarray
    ascent: int = 0
    wall_normal: np.ndarray | None = None
    top: float | None = None  # a climb's: the height it climbs up to (the path's top when None)
    top_depth: float = 0.0  # ... and how far that top runs back from the face (m; 0: unknown)
