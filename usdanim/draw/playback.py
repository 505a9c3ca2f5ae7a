"""An animation as the page plays it: per frame, each joint's world rotation and position, and the skinned body
in its bind pose. The page skins the body itself (linear blend: v' = Σ w_j (R_j (v − b_j) + p_j), b_j the joint's
bind position, since the bind pose has no rotations), so a shot of N frames costs N × J × 7 numbers, not N × V × 3.
Stage frame, metres, 30 fps.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation as R

from ..anim.compose import Animation
from ..anim.skeleton import Body, Skeleton


def world_poses(skel: Skeleton, anim: Animation) -> tuple[np.ndarray, np.ndarray]:
    """World quaternions (F, J, 4) (x, y, z, w) and positions (F, J, 3) of every joint at every frame."""
    frames, joints = anim.rotations.shape[:2]
    quats = np.zeros((frames, joints, 4))
    pos = np.zeros((frames, joints, 3))
    world: list[R] = []
    for j in range(joints):
        local = R.from_quat(anim.rotations[:, j])
        p = skel.parents[j]
        if p < 0:
            rot = local
            pos[:, j] = anim.root
        else:
            rot = world[p] * local
            pos[:, j] = pos[:, p] + world[p].apply(skel.offsets[j])
        world.append(rot)
        quats[:, j] = rot.as_quat()
    return quats, pos


def body_payload(skel: Skeleton, body: Body) -> dict:
    """The skinned body for the page: bind-pose points, faces, two joints and weights per vertex, joint bind
    positions."""
    return {
        "points": np.round(body.points, 5).ravel().tolist(),
        "faces": body.faces.ravel().tolist(),
        "joints": body.joint_indices.ravel().tolist(),
        "weights": np.round(body.joint_weights, 5).ravel().tolist(),
        "bind": np.round(skel.rest_world(), 5).ravel().tolist(),
        "names": list(skel.names),
    }


def animation_payload(skel: Skeleton, anim: Animation, motions: list[str]) -> dict:
    """Per frame [qx, qy, qz, qw, px, py, pz] for each joint (flattened), the motions' frame ranges, 30 fps."""
    quats, pos = world_poses(skel, anim)
    poses = np.concatenate([quats, pos], axis=2)  # (F, J, 7)
    return {
        "fps": 30,
        "frames": int(anim.frames),
        "joints": len(skel.names),
        "poses": np.round(poses, 5).ravel().tolist(),
        "ranges": [[int(a), int(b)] for a, b in anim.ranges],
        "motions": motions,
    }
