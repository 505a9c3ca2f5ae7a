"""How good a composed animation is, in the units an animator checks: planted-foot slide (m/s), feet inside
the ground (m), root distance from the sketched path (m), stroke ends (m), jump apex (m), air time (frames) and
joint speed at the blends between motions. Stage frame: Y-up, metres, 30 frames per second.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .compose import Animation
from .mocap.analysis import foot_points
from .mocap.capture import posed
from .skeleton import Skeleton

FPS = 30
OBSTACLE = 0.1  # a sole deeper than this under the surface above it is inside an object, not in the ground


def _segment_distance(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """(n,) distance of each point (n, 3) to the polyline (m, 3)."""
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    t = np.einsum("nmk,mk->nm", points[:, None] - a[None], ab) / np.maximum(np.sum(ab * ab, axis=1), 1e-12)
    closest = a[None] + np.clip(t, 0, 1)[..., None] * ab[None]
    return np.linalg.norm(points[:, None] - closest, axis=-1).min(axis=1)


def joint_positions(skel: Skeleton, anim: Animation) -> np.ndarray:
    return posed(skel.parents, skel.offsets, anim.root, anim.rotations)[1]


def motion_metrics(skel: Skeleton, anim: Animation, motions: list[str], paths: list[np.ndarray],
                   ground: Callable[[np.ndarray], np.ndarray] | None = None,
                   wall_normals: list[np.ndarray | None] | None = None) -> list[dict]:  # fmt: skip
    """One dict per motion (frames at 30 per second; slides m/s; distances m). ``paths``: each motion's 3D
    path (ground motions) or trajectory (in air, the body's ground point per flight frame).
    ``ground(points (n, 3)) → (n,)``: the surface height under each point (the floor at y = 0 when None).
    ``wall_normals``: per motion the face a climb climbs (out of it); a climb's ``root_to_path_m`` is then how
    far along the face the hips are from the stroke, and ``top_error_m`` how far its feet end from the top."""
    feet = foot_points(skel, anim.root, anim.rotations)  # (F, 2, 2, 3)
    out = []
    for m, (motion, path, (a, b)) in enumerate(zip(motions, paths, anim.ranges, strict=True)):
        contact = anim.contacts[m]
        # a planted foot pivots on its heel or toe: its slide is the slower of the two points' speeds between
        # two frames it is planted in
        step = np.linalg.norm(np.diff(feet[a : b + 1], axis=0), axis=-1).min(axis=2) * FPS  # (F_m - 1, 2)
        both = contact[1:] & contact[:-1]
        planted = step[both]
        soles = feet[a : b + 1].reshape(-1, 3)
        under = ground(soles) if ground is not None else np.zeros(len(soles))
        depth = np.nan_to_num(under - soles[:, 1], nan=0.0)
        inside = np.where(depth <= OBSTACLE, depth, 0.0)  # below the surface the foot is on
        in_obstacle = depth.reshape(-1, 4).max(axis=1) > OBSTACLE  # frames a foot is inside something
        root = anim.root[a : b + 1]
        row = {"motion": motion, "frames": b - a + 1,
               "foot_slide_mps": float(planted.mean()) if len(planted) else 0.0,
               "foot_slide_p95_mps": float(np.percentile(planted, 95)) if len(planted) else 0.0,
               "feet_inside_m": float(max(inside.max(), 0.0)),
               "frames_foot_in_obstacle": int(in_obstacle.sum())}  # fmt: skip
        flat_root, flat_path = root * [1.0, 0.0, 1.0], path * [1.0, 0.0, 1.0]
        if motion in ("jump", "frontflip", "backflip"):
            st = anim.states[m]
            t0, t1 = st["ascent"][0] - a, st["descent"][1] - a
            row["air_frames"] = int(st["descent"][1] - st["ascent"][0] + 1)
            row["air_frames_formula"] = len(path) - 1  # ascent + descent frames of the trajectory
            row["planted_in_air"] = int(contact[t0 : t1 + 1].sum())
            rise = root[t0 : t1 + 1, 1].max() - root[t0 - 1, 1]
            row["apex_error_m"] = float(abs(rise - (path[:, 1].max() - path[0, 1])))
            # over the ground: the hips' height is the apex figure's (they dip below the arc as the legs land)
            row["root_to_path_m"] = float(_segment_distance(flat_root[t0 : t1 + 1], flat_path).max())
        elif motion == "climb" and wall_normals is not None and wall_normals[m] is not None:
            n = wall_normals[m] * [1.0, 0.0, 1.0]
            side = np.cross([0.0, 1.0, 0.0], n / np.linalg.norm(n))
            lateral, span = root @ side, path @ side
            row["root_to_path_m"] = float(np.maximum(np.maximum(span.min() - lateral, lateral - span.max()), 0).max())
            row["top_error_m"] = float(abs(feet[b].reshape(-1, 3)[:, 1].min() - path[:, 1].max()))
        else:
            row["root_to_path_m"] = float(_segment_distance(flat_root, flat_path).max())
        row["start_error_m"] = float(np.linalg.norm(flat_root[0] - flat_path[0]))
        last = anim.states[m]["landing"][0] - a if motion in ("jump", "frontflip", "backflip") else -1
        row["end_error_m"] = float(np.linalg.norm(flat_root[last] - flat_path[-1]))
        out.append(row)
    return out


def blend_ratios(skel: Skeleton, anim: Animation) -> list[float | None]:
    """At each boundary between motions, the largest joint speed over the blend divided by the larger of the
    two motions' own 95th-percentile joint speeds (≤ 1.5 is a blend without a pop); None at a cut."""
    pos = joint_positions(skel, anim)
    speed = np.linalg.norm(np.diff(pos, axis=0), axis=-1) * FPS  # (F-1, J)
    ratios: list[float | None] = []
    for k, ((a0, b0), (a1, b1)) in enumerate(zip(anim.ranges, anim.ranges[1:], strict=False)):
        if k + 1 in anim.cuts:
            ratios.append(None)
            continue
        own = max(np.percentile(speed[a0:b0].max(axis=1), 95), np.percentile(speed[a1:b1].max(axis=1), 95))
        around = speed[max(b0 - 2, 0) : min(a1 + 8, len(speed))].max()
        ratios.append(float(around / max(own, 1e-6)))
    return ratios
