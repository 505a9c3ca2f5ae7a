"""A captured climb: a one-off climb up onto something (a ledge, a box, a wardrobe's top), not a cycle.

Analysis: the ground level (where the feet stand at the start) and the top level (where they stand at the end)
give the clip's rise; the climb runs from the last frame before the hips start to rise to the first after they
settle; the edge (the face climbed) lies where the first foot set above the ground is, along the facing.
The clip is turned to face +Z at the climb's start, its hips there over the origin, the ground at y = 0.
Units: metres, the clip's own frames.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation as R

from ...errors import InputError
from ..skeleton import Skeleton
from .analysis import _local_level, contacts, foot_points, planted_level
from .prepare import heading_to_z, turn

SETTLE = 0.02  # m: the hips within this of their start / end height count as not yet / no longer climbing


def climb_clip(skel: Skeleton, root: np.ndarray, local: np.ndarray, fps: float, source: str):
    """(root, local, contacts, states, rise, edge): states ``approach`` / ``climb`` / ``stand`` (frames, first and
    last), the rise (m) from the ground level to the top level, ``edge`` the distance (m) from the hips at the
    climb's start to the face climbed, along the facing."""
    points = foot_points(skel, root, local)
    planted = contacts(points, fps, _local_level(points, fps), on_ground=False)
    head, tail = slice(0, max(2, int(0.5 * fps))), slice(len(root) - max(2, int(0.5 * fps)), len(root))
    ground = planted_level(points[head], planted[head], float(points[head, ..., 1].min()))
    top = planted_level(points[tail], planted[tail], float(points[tail, ..., 1].min()))
    rise = top - ground
    if rise < 0.2:
        raise InputError(source, f"the feet end {rise:.2f} m above where they start: not a climb up (use --range "
                                 "to pick the frames of one climb)")  # fmt: skip
    y = root[:, 1]
    start_y, end_y = np.median(y[head]), np.median(y[tail])
    s = int(np.flatnonzero(y > start_y + SETTLE)[0]) - 1
    e = int(np.flatnonzero(np.abs(y - end_y) > SETTLE)[-1]) + 1
    s, e = max(s, 0), min(e, len(root) - 1)
    facing = R.from_quat(local[s, 0]).apply([0.0, 0.0, 1.0])
    r, q = turn(root, local, heading_to_z(facing), root[s])
    r[:, 1] -= ground
    turned_points = foot_points(skel, r, q)
    raised = planted & (turned_points[..., 1].min(axis=2) > 0.15)  # (F, 2) feet set on something above the ground
    if not raised.any():
        raise InputError(source, "no foot is ever set above the ground: not a climb up")
    f, k = np.argwhere(raised)[0]
    edge = float(turned_points[f, k, :, 2].max())  # the toe against the face
    states = {"approach": (0, max(0, s - 1)), "climb": (s, e), "stand": (min(e + 1, len(r) - 1), len(r) - 1)}
    return r, q, planted, states, float(rise), edge
