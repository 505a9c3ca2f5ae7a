"""A retargeted clip made ready for composition: turned to travel along +Z from the origin, standing on y = 0;
a cycle cut to its best loop with the seam closed (a clip holding only one step made whole by its mirror);
an in-air clip trimmed to its states.

Arrays are on the avatar's skeleton: root (F, 3) hips positions, local (F, J, 4) joint quaternions (x, y, z, w).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation as R

from ...errors import InputError
from ..skeleton import Skeleton
from .analysis import Analysis, _pose_distance, _runs, contacts, foot_points
from .capture import slerp


def turn(root: np.ndarray, local: np.ndarray, yaw: float, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotate the clip by ``yaw`` about +Y around ``origin`` (3,) moved to x = z = 0."""
    spin = R.from_euler("y", yaw)
    out_root = spin.apply(root - [origin[0], 0.0, origin[2]])
    out_local = local.copy()
    out_local[:, 0] = (spin * R.from_quat(local[:, 0])).as_quat()
    return out_root, out_local


def heading_to_z(direction: np.ndarray) -> float:
    """The yaw that turns the horizontal ``direction`` (3,) onto +Z."""
    return float(-np.arctan2(direction[0], direction[2]))


def mirror(skel: Skeleton, root: np.ndarray, local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The clip reflected through the x = 0 plane: left and right joints swapped. Needs a left-right symmetric
    skeleton with no rest rotations (the avatar's)."""
    swap = [skel.index(n.replace("Left", "#").replace("Right", "Left").replace("#", "Right")) for n in skel.names]
    out = local[:, swap].copy()
    out[..., 1] *= -1
    out[..., 2] *= -1
    return root * [-1.0, 1.0, 1.0], out


def _close_seam(root: np.ndarray, local: np.ndarray, end_root: np.ndarray, end_local: np.ndarray):
    """Spread over the frames the difference between the frame after the last (end_*) and the first, so the
    clip repeats without a jump: frame k moves by k / n of the residual."""
    n = len(root)
    w = np.arange(n) / n
    residual = R.from_quat(local[0]) * R.from_quat(end_local).inv()  # (J,) end → start
    rv = residual.as_rotvec()
    fixed = np.stack([(R.from_rotvec(rv * wk) * R.from_quat(local[k])).as_quat() for k, wk in enumerate(w)])
    shift = root[0] - end_root
    shift[2] = 0.0  # travel stays
    return root + w[:, None] * shift, fixed


def loop_clip(skel: Skeleton, root: np.ndarray, local: np.ndarray, fps: float, info: Analysis):
    """(root (n, 3), local (n, J, 4), contacts (n, 2)) one cycle of n frames that repeats with root travel
    ``info.stride`` along +Z, from x = z = 0, ground at y = 0."""
    a, b = info.loop
    yaw = heading_to_z(info.direction)
    r, q = turn(root[a : b + 1], local[a : b + 1], yaw, root[a])
    r[:, 1] -= info.ground
    r, q = _close_seam(r[:-1], q[:-1], r[-1] - [0.0, 0.0, info.stride], q[-1])
    return r, q, info.contacts[a:b]


def half_cycle(skel: Skeleton, root: np.ndarray, local: np.ndarray, fps: float, ground: float, source: str):
    """For a clip with one step only: the best half cycle (touchdown of one foot to touchdown of the other,
    the end pose the mirror of the start) completed by its mirror. Returns (root, local, contacts, stride)."""
    planted = contacts(foot_points(skel, root, local), fps, ground)
    onsets = [[a for a, _ in _runs(planted[:, k])] for k in range(2)]
    n = len(root)
    best = None
    for a in range(n):
        for b in range(a + int(0.2 * fps), min(n, a + int(1.0 * fps) + 1)):
            steps = [sum(a < o <= b for o in onsets[k]) for k in range(2)]
            if sorted(steps) != [0, 1]:
                continue
            travel = root[b] - root[a]
            travel[1] = 0.0
            if np.linalg.norm(travel) < 0.05:
                continue
            yaw = heading_to_z(travel)
            r, q = turn(root[[a, b]], local[[a, b]], yaw, root[a])
            mr, mq = mirror(skel, r[:1], q[:1])
            d = _pose_distance(np.concatenate([mq, q[1:]]), np.concatenate([mr, r[1:]]), 0, 1)
            if best is None or d < best[0]:
                best = (d, a, b, yaw)
    if best is None:
        raise InputError(source, "no step found (a touchdown of each foot, or one and its mirror): not a cycle")
    _, a, b, yaw = best
    r, q = turn(root[a : b + 1], local[a : b + 1], yaw, root[a])
    r[:, 1] -= ground
    half = float(r[-1, 2])
    mr, mq = mirror(skel, r, q)
    full_r = np.concatenate([r[:-1], mr + [0.0, 0.0, half]])
    full_q = np.concatenate([q[:-1], mq])
    c = planted[a : b + 1]
    full_c = np.concatenate([c[:-1], c[:-1, ::-1]])
    fr, fq = _close_seam(full_r[:-1], full_q[:-1], full_r[-1] - [0.0, 0.0, 2 * half], full_q[-1])
    return fr, fq, full_c, 2 * half


def in_place(skel: Skeleton, root: np.ndarray, local: np.ndarray) -> bool:
    """Whether a cycle was captured on the spot (a treadmill or game clip): its hips travel less than a tenth
    of what its feet sweep."""
    points = foot_points(skel, root, local)[:, :, 0, [0, 2]]
    feet = np.linalg.norm(np.diff(points, axis=0), axis=-1).sum(axis=0).mean()
    hips = np.linalg.norm(np.diff(root[:, [0, 2]], axis=0), axis=-1).sum()
    return bool(feet > 0.2 and hips < 0.1 * feet)


def root_motion_from_feet(skel: Skeleton, root: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Root positions (F, 3) for an on-the-spot cycle: the hips carried forward by what the lower foot (the one
    on the ground) sweeps backward, frame to frame."""
    points = foot_points(skel, root, local)[:, :, 0]  # heels
    lower = np.argmin(points[:, :, 1], axis=1)
    step = np.diff(points, axis=0)  # (F - 1, 2, 3)
    sweep = -step[np.arange(len(step)), lower[:-1]] * [1.0, 0.0, 1.0]
    return root + np.concatenate([np.zeros((1, 3)), np.cumsum(sweep, axis=0)])


def in_air_clip(root: np.ndarray, local: np.ndarray, info: Analysis):
    """(root, local, contacts, states) trimmed to anticipate..follow-through, turned so that the body faces +Z
    at take-off (a back flip may travel backwards; the sketched trajectory replaces its travel), the take-off
    point at the origin and the take-off ground at y = 0."""
    first, last = info.states["anticipate"][0], info.states["follow_through"][1]
    t0 = info.flight[0]
    facing = R.from_quat(local[t0 - 1, 0]).apply([0.0, 0.0, 1.0])  # the avatar faces along its motion
    yaw = heading_to_z(facing)
    r, q = turn(root[first : last + 1], local[first : last + 1], yaw, root[t0 - 1])
    r[:, 1] -= info.ground
    states = {k: (a - first, b - first) for k, (a, b) in info.states.items()}
    return r, q, info.contacts[first : last + 1], states


def sample(local: np.ndarray, t: float | np.ndarray, wrap: bool) -> np.ndarray:
    """Rotations at fractional frame(s) ``t`` (slerp between neighbours); ``wrap`` for loops."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    n = len(local)
    if wrap:
        t = np.mod(t, n)
        lo = np.floor(t).astype(int) % n
        hi = (lo + 1) % n
    else:
        t = np.clip(t, 0, n - 1)
        lo = np.floor(t).astype(int)
        hi = np.minimum(lo + 1, n - 1)
    w = t - np.floor(t)
    return slerp(local[lo], local[hi], np.repeat(w[:, None], local.shape[1], 1))
