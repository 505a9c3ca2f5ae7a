"""Figures of the composed motion on a real stage and strokes (captured and procedural clips side by side), and
of retargeting (the feet's path relative to the hips, per leg length, against the source clip's)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..anim.mocap.capture import posed
from ..anim.mocap.library import avatar_rig, read_capture
from ..anim.mocap.retarget import leg_length, retarget, up_alignment
from ..anim.mocap.rigmap import map_joints
from ..anim.motion_metrics import blend_ratios, motion_metrics
from ..anim.skeleton import skeleton
from ..sketch.recognize import MotionRecognizer
from ..sketch.strokes import load_strokes
from ..sketch.trajectory import SceneRays
from .shot import compose_shot, motion_clips, scene_meshes, stroke_motion, walkable_ground


def surface_below(rays: SceneRays, lift: float = 0.3):
    """``ground(points (n, 3)) → (n,)``: height of the scene's surface under each point (cast down from ``lift``
    m above it); NaN where nothing is below."""

    def ground(points: np.ndarray) -> np.ndarray:
        origins = points + [0.0, lift, 0.0]
        hit_points, _, hit = rays.cast(origins, np.tile([0.0, -1.0, 0.0], (len(points), 1)))
        return np.where(hit, hit_points[:, 1], np.nan)

    return ground


def shot_figures(stage_path: str | Path, strokes_path: str | Path, clips: str = "captured") -> dict:
    """Per motion of the strokes file: foot slide, feet inside surfaces, root to path, stroke ends, apex, air
    time (see ``motion_metrics``), and the joint-speed ratio at each blend."""
    from ..usd.read import open_stage

    stage = open_stage(stage_path)
    rays = SceneRays(scene_meshes(stage))
    recognizer = MotionRecognizer("dollar")
    strokes = load_strokes(strokes_path)
    trajectories = [stroke_motion(recognizer, rays, s, f"stroke {s.index}")[0] for s in strokes.strokes]
    anim = compose_shot(trajectories, motion_clips(clips), walkable=walkable_ground(stage))
    skel = skeleton()
    rows = motion_metrics(skel, anim, [t.motion for t in trajectories], [t.path for t in trajectories],
                          surface_below(rays), [t.wall_normal for t in trajectories])  # fmt: skip
    return {"motions": rows, "blend_ratios": blend_ratios(skel, anim), "frames": anim.frames}


def retarget_fidelity(path: str | Path) -> dict[str, float]:
    """How far the retargeted feet's path relative to the hips, divided by leg length, is from the source's:
    the mean and largest distance over frames and feet, as a share of leg length."""
    cap = read_capture(path)
    _, pos = cap.world()
    skel = skeleton()
    root, local = retarget(cap.names, cap.parents, pos, avatar_rig(skel), str(path), cap.rest_world()[1])
    sj, tj = map_joints(cap.names, cap.parents), map_joints(skel.names, skel.parents)
    align = up_alignment(pos, sj)
    src_leg, dst_leg = leg_length(cap.rest_world()[1], sj), leg_length(skel.rest_world(), tj)
    _, out = posed(skel.parents, skel.offsets, root, local)
    errors = []
    for side in ("Left", "Right"):
        src = align.apply(pos[:, sj[f"{side}Foot"]] - pos[:, sj["Hips"]]) / src_leg
        dst = (out[:, tj[f"{side}Foot"]] - out[:, tj["Hips"]]) / dst_leg
        errors.append(np.linalg.norm(src - dst, axis=1))
    e = np.concatenate(errors)
    return {"mean": float(e.mean()), "max": float(e.max()), "frames": int(len(root))}
