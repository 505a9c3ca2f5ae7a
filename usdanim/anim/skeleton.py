"""The avatar's skeleton (Mixamo joint names) and its procedural skinned body.

Character frame: Y-up, metres, facing +Z, its left side at +X; rest pose is a T-pose standing on y = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# (name, parent, offset from the parent in the rest pose)
_JOINTS: list[tuple[str, str | None, tuple[float, float, float]]] = [
    ("Hips", None, (0.0, 0.95, 0.0)),
    ("Spine", "Hips", (0.0, 0.10, 0.0)),
    ("Spine1", "Spine", (0.0, 0.12, 0.0)),
    ("Spine2", "Spine1", (0.0, 0.12, 0.0)),
    ("Neck", "Spine2", (0.0, 0.15, 0.0)),
    ("Head", "Neck", (0.0, 0.09, 0.02)),
    ("LeftShoulder", "Spine2", (0.05, 0.11, 0.0)),
    ("LeftArm", "LeftShoulder", (0.13, 0.0, 0.0)),
    ("LeftForeArm", "LeftArm", (0.27, 0.0, 0.0)),
    ("LeftHand", "LeftForeArm", (0.25, 0.0, 0.0)),
    ("RightShoulder", "Spine2", (-0.05, 0.11, 0.0)),
    ("RightArm", "RightShoulder", (-0.13, 0.0, 0.0)),
    ("RightForeArm", "RightArm", (-0.27, 0.0, 0.0)),
    ("RightHand", "RightForeArm", (-0.25, 0.0, 0.0)),
    ("LeftUpLeg", "Hips", (0.09, -0.05, 0.0)),
    ("LeftLeg", "LeftUpLeg", (0.0, -0.42, 0.0)),
    ("LeftFoot", "LeftLeg", (0.0, -0.41, 0.0)),
    ("LeftToeBase", "LeftFoot", (0.0, -0.05, 0.13)),
    ("RightUpLeg", "Hips", (-0.09, -0.05, 0.0)),
    ("RightLeg", "RightUpLeg", (0.0, -0.42, 0.0)),
    ("RightFoot", "RightLeg", (0.0, -0.41, 0.0)),
    ("RightToeBase", "RightFoot", (0.0, -0.05, 0.13)),
]

ANKLE_HEIGHT = 0.95 - 0.05 - 0.42 - 0.41  # 0.07 m
HIP_HEIGHT = 0.95
THIGH, SHIN = 0.42, 0.41


@dataclass(frozen=True)
class Skeleton:
    """names: joint names. parents: (n,) index of each joint's parent (-1 root), parents before children.
    offsets: (n, 3) rest-pose translation of each joint in its parent's frame."""

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray

    def index(self, name: str) -> int:
        return self.names.index(name)

    def paths(self) -> list[str]:
        """UsdSkel joint paths (``Hips``, ``Hips/Spine``, ...)."""
        out: list[str] = []
        for i, name in enumerate(self.names):
            p = self.parents[i]
            out.append(name if p < 0 else f"{out[p]}/{name}")
        return out

    def rest_world(self) -> np.ndarray:
        """(n, 3) rest-pose joint positions (no rotations in the rest pose)."""
        pos = np.zeros((len(self.names), 3))
        for i, p in enumerate(self.parents):
            pos[i] = self.offsets[i] + (pos[p] if p >= 0 else 0.0)
        return pos


def skeleton() -> Skeleton:
    names = tuple(j[0] for j in _JOINTS)
    parents = np.array([-1 if j[1] is None else names.index(j[1]) for j in _JOINTS])
    offsets = np.array([j[2] for j in _JOINTS], dtype=np.float64)
    return Skeleton(names, parents, offsets)


@dataclass(frozen=True)
class Body:
    """The skinned mesh in the rest pose. points (v, 3); faces (f, 3); joint_indices / joint_weights (v, 2):
    two distinct joints per vertex, weights summing to 1."""

    points: np.ndarray
    faces: np.ndarray
    joint_indices: np.ndarray
    joint_weights: np.ndarray


def _capsule(a: np.ndarray, b: np.ndarray, ra: float, rb: float, rings: int = 8, segments: int = 12):
    """Tapered closed tube from a to b (radii ra, rb) with rounded ends; returns points, faces, t along a→b."""
    axis = b - a
    length = np.linalg.norm(axis)
    z = axis / length
    x = np.cross(z, [0.0, 0.0, 1.0] if abs(z[2]) < 0.9 else [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pts, ts = [], []
    profile = []  # (t along axis, radius)
    for k in range(1, 4):  # cap at a
        ang = np.pi / 2 * (1 - k / 4)
        profile.append((-np.sin(ang) * ra / length, np.cos(ang) * ra))
    for k in range(rings + 1):
        t = k / rings
        profile.append((t, ra + (rb - ra) * t))
    for k in range(1, 4):  # cap at b
        ang = np.pi / 2 * k / 4
        profile.append((1 + np.sin(ang) * rb / length, np.cos(ang) * rb))
    theta = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    for t, r in profile:
        c = a + axis * t
        for th in theta:
            pts.append(c + r * (np.cos(th) * x + np.sin(th) * y))
            ts.append(t)
    pts.append(a - z * ra)
    ts.append(-ra / length)
    pts.append(b + z * rb)
    ts.append(1 + rb / length)
    n_rings = len(profile)
    faces = []
    for i in range(n_rings - 1):
        for j in range(segments):
            p0, p1 = i * segments + j, i * segments + (j + 1) % segments
            q0, q1 = p0 + segments, p1 + segments
            faces += [[p0, p1, q1], [p0, q1, q0]]
    bottom, top = n_rings * segments, n_rings * segments + 1
    for j in range(segments):
        faces.append([bottom, (j + 1) % segments, j])
        last = (n_rings - 1) * segments
        faces.append([top, last + j, last + (j + 1) % segments])
    return np.array(pts), np.array(faces), np.array(ts)


# (joint whose bone it is, child joint the bone points to, radius at the joint, radius at the child)
_LIMBS = [
    ("Hips", "Spine", 0.13, 0.12), ("Spine", "Spine1", 0.12, 0.125), ("Spine1", "Spine2", 0.125, 0.14),
    ("Spine2", "Neck", 0.14, 0.06), ("Neck", "Head", 0.05, 0.05), ("Head", None, 0.10, 0.09),
    ("LeftShoulder", "LeftArm", 0.05, 0.05), ("LeftArm", "LeftForeArm", 0.05, 0.04),
    ("LeftForeArm", "LeftHand", 0.04, 0.033), ("LeftHand", None, 0.035, 0.03),
    ("RightShoulder", "RightArm", 0.05, 0.05), ("RightArm", "RightForeArm", 0.05, 0.04),
    ("RightForeArm", "RightHand", 0.04, 0.033), ("RightHand", None, 0.035, 0.03),
    ("LeftUpLeg", "LeftLeg", 0.075, 0.055), ("LeftLeg", "LeftFoot", 0.05, 0.04),
    ("LeftFoot", "LeftToeBase", 0.04, 0.035),
    ("RightUpLeg", "RightLeg", 0.075, 0.055), ("RightLeg", "RightFoot", 0.05, 0.04),
    ("RightFoot", "RightToeBase", 0.04, 0.035),
]  # fmt: skip
_END_OFFSETS = {"Head": (0.0, 0.20, 0.01), "LeftHand": (0.12, 0.0, 0.0), "RightHand": (-0.12, 0.0, 0.0)}


def body(skel: Skeleton | None = None) -> Body:
    """A person-shaped mesh: tapered capsules per bone (torso, head, arms, legs, feet), skinned to its bone and,
    near the joints, blended with the neighbouring bone."""
    skel = skel or skeleton()
    rest = skel.rest_world()
    points, faces, ji, jw = [], [], [], []
    offset = 0
    for joint, child, ra, rb in _LIMBS:
        i = skel.index(joint)
        a = rest[i]
        b = rest[skel.index(child)] if child else a + np.array(_END_OFFSETS[joint])
        if joint == "Hips":
            a = a + np.array([0.0, -0.08, 0.0])
        p, f, t = _capsule(a, b, ra, rb)
        parent = skel.parents[i]
        c = skel.index(child) if child else (parent if parent >= 0 else i)
        # blend: toward the child joint near b, toward the parent near a
        w_child = np.clip((t - 0.75) / 0.5, 0.0, 0.5) if child else np.zeros_like(t)
        w_parent = np.clip((0.25 - t) / 0.5, 0.0, 0.5) if parent >= 0 else np.zeros_like(t)
        other = np.where(w_child >= w_parent, c, parent if parent >= 0 else c)
        w_other = np.maximum(w_child, w_parent)
        if child is None and parent >= 0:
            other = np.full(len(t), parent)
        same = other == i
        other = np.where(same, skel.parents[i] if skel.parents[i] >= 0 else skel.index("Spine"), other)
        w_other = np.where(same, 0.0, w_other)
        points.append(p)
        faces.append(f + offset)
        ji.append(np.stack([np.full(len(t), i), other], 1))
        jw.append(np.stack([1 - w_other, w_other], 1))
        offset += len(p)
    return Body(np.vstack(points), np.vstack(faces), np.vstack(ji).astype(np.int32), np.vstack(jw).astype(np.float32))
