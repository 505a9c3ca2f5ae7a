"""A captured motion as read from a file, before retargeting: any skeleton, any units, any frame rate.

Frames of reference: each joint's local rotation and translation are in its parent's frame (the file's own
axes); ``rest_rotations`` / ``offsets`` are the skeleton's rest (bind) pose, which a BVH gives as offsets with no
rotation and a UsdSkel skeleton as rest transforms. Positions are in metres once ``scale`` is applied.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation as R


@dataclass
class Capture:
    """names (J,); parents (J,) with parents before children, -1 for a root (a file may hold several roots);
    offsets (J, 3) rest local translations (m); rest_rotations (J, 4) rest local quaternions (x, y, z, w);
    rotations (F, J, 4) local quaternions per frame; translations (F, J, 3) local translations per frame (m);
    fps: samples per second; source: the file it came from."""

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    rest_rotations: np.ndarray
    rotations: np.ndarray
    translations: np.ndarray
    fps: float
    source: str

    @property
    def frames(self) -> int:
        return len(self.rotations)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def rest_world(self) -> tuple[np.ndarray, np.ndarray]:
        """World rest pose: rotations (J, 4) and positions (J, 3)."""
        rot, pos = world_pose(self.parents, self.rest_rotations[None], self.offsets[None])
        return rot[0], pos[0]

    def world(self) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (F, J, 4) and positions (F, J, 3) of every frame."""
        return world_pose(self.parents, self.rotations, self.translations)

    def trimmed(self, first: int, last: int) -> Capture:
        """Frames first..last (inclusive)."""
        keep = slice(first, last + 1)
        return Capture(self.names, self.parents, self.offsets, self.rest_rotations, self.rotations[keep],
                       self.translations[keep], self.fps, self.source)  # fmt: skip

    def resampled(self, fps: float) -> Capture:
        """The same motion sampled at ``fps`` (rotations slerped, translations interpolated linearly)."""
        duration = (self.frames - 1) / self.fps
        n = int(np.floor(duration * fps + 1e-6)) + 1
        t = np.arange(n) / fps * self.fps  # in source frames
        lo = np.clip(np.floor(t).astype(int), 0, self.frames - 1)
        hi = np.clip(lo + 1, 0, self.frames - 1)
        w = (t - lo)[:, None, None]
        trans = self.translations[lo] * (1 - w) + self.translations[hi] * w
        rots = slerp(self.rotations[lo], self.rotations[hi], w[..., 0])
        return Capture(self.names, self.parents, self.offsets, self.rest_rotations, rots, trans, fps, self.source)


def slerp(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Element-wise slerp of quaternion arrays a, b (..., 4) by weights w (...) in [0, 1], shortest arc."""
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    dot = np.sum(a * b, axis=-1)
    b = np.where(dot[..., None] < 0, -b, b)
    dot = np.abs(dot).clip(-1.0, 1.0)
    theta = np.arccos(dot)
    sin = np.sin(theta)
    small = sin < 1e-6
    wa = np.where(small, 1 - w, np.sin((1 - w) * theta) / np.where(small, 1.0, sin))
    wb = np.where(small, w, np.sin(w * theta) / np.where(small, 1.0, sin))
    out = a * wa[..., None] + b * wb[..., None]
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def world_pose(parents: np.ndarray, local_rot: np.ndarray, local_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics over frames: local (F, J, 4) quaternions and (F, J, 3) translations → world
    rotations (F, J, 4) and positions (F, J, 3). Roots' locals are world."""
    f, j = local_rot.shape[:2]
    wrot = np.zeros((f, j, 4))
    wpos = np.zeros((f, j, 3))
    for i, p in enumerate(parents):
        if p < 0:
            wrot[:, i] = local_rot[:, i]
            wpos[:, i] = local_pos[:, i]
            continue
        parent = R.from_quat(wrot[:, p])
        wrot[:, i] = (parent * R.from_quat(local_rot[:, i])).as_quat()
        wpos[:, i] = wpos[:, p] + parent.apply(local_pos[:, i])
    return wrot, wpos


def local_from_world(parents: np.ndarray, world: np.ndarray) -> np.ndarray:
    """World rotations (F, J, 4) → local ones (each in its parent's frame; roots' stay world)."""
    local = np.zeros_like(world)
    for i, p in enumerate(parents):
        local[:, i] = world[:, i] if p < 0 else (R.from_quat(world[:, p]).inv() * R.from_quat(world[:, i])).as_quat()
    return local


def posed(parents: np.ndarray, offsets: np.ndarray, root: np.ndarray, local: np.ndarray):
    """``world_pose`` of a skeleton whose joints sit at their rest ``offsets`` (J, 3) but for the root, at
    ``root`` (F, 3): world rotations (F, J, 4) and positions (F, J, 3)."""
    trans = np.repeat(offsets[None], len(root), 0)
    trans[:, 0] = root
    return world_pose(parents, local, trans)


def unit_scale(rest_positions: np.ndarray) -> float:
    """Metres per file unit, from the rest skeleton's size: a person is 1–2.2 m across, so the unit (m, cm, mm,
    inch or foot) that puts the skeleton's largest extent nearest 1.7 m is taken."""
    extent = float(np.ptp(rest_positions, axis=0).max())
    if extent <= 0:
        return 1.0
    units = np.array([1.0, 0.01, 0.001, 0.0254, 0.3048])
    return float(units[np.argmin(np.abs(np.log(extent * units / 1.7)))])
