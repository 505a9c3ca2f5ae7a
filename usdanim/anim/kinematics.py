"""Forward kinematics and two-bone IK on the avatar's skeleton (rotations as scipy ``Rotation``).

Frames of reference: stage (Y-up, metres). Local rotations are in the parent joint's frame; local translations
are the rest offsets, except the root's, which is its position in the stage.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation as R

from .skeleton import Skeleton


def forward(skel: Skeleton, local_rot: R, root_pos: np.ndarray) -> tuple[R, np.ndarray]:
    """World rotations (n joints, as one Rotation) and positions (n, 3) of one pose."""
    n = len(skel.names)
    world_q = np.zeros((n, 4))
    pos = np.zeros((n, 3))
    quats = local_rot.as_quat()
    for i in range(n):
        p = skel.parents[i]
        if p < 0:
            world_q[i] = quats[i]
            pos[i] = root_pos
        else:
            parent = R.from_quat(world_q[p])
            world_q[i] = (parent * R.from_quat(quats[i])).as_quat()
            pos[i] = pos[p] + parent.apply(skel.offsets[i])
    return R.from_quat(world_q), pos


def two_bone_ik(hip: np.ndarray, target: np.ndarray, l1: float, l2: float, pole: np.ndarray) -> tuple:
    """Knee position for a thigh of length l1 from ``hip`` and a shin of length l2 reaching ``target``, the knee
    bending toward ``pole`` (a direction). Returns (knee (3,), reachable target (3,))."""
    d = target - hip
    dist = np.linalg.norm(d)
    dist_c = np.clip(dist, 1e-4, l1 + l2 - 1e-4)
    u = d / max(dist, 1e-9)
    reach = hip + u * dist_c
    a = (l1 * l1 - l2 * l2 + dist_c * dist_c) / (2 * dist_c)
    h = np.sqrt(max(l1 * l1 - a * a, 0.0))
    side = pole - (pole @ u) * u
    side /= max(np.linalg.norm(side), 1e-9)
    return hip + u * a + side * h, reach


def aim(parent_world: R, rest_dir: np.ndarray, world_dir: np.ndarray) -> R:
    """Local rotation that turns a bone with rest direction ``rest_dir`` (parent frame) to ``world_dir``."""
    local_target = parent_world.inv().apply(world_dir)
    a = rest_dir / np.linalg.norm(rest_dir)
    b = local_target / np.linalg.norm(local_target)
    v = np.cross(a, b)
    s, c = np.linalg.norm(v), float(a @ b)
    if s < 1e-9:
        return R.identity() if c > 0 else R.from_rotvec(np.pi * np.array([1.0, 0.0, 0.0]))
    return R.from_rotvec(v / s * np.arctan2(s, c))
