"""``usdanim sketch``: strokes over a built stage → recognised motions → 3D paths → composed animation → shot.

Writes ``OUT/shots/NAME.usda`` and ``OUT/shots/NAME/{strokes,animation}.usda`` atomically next to the stage.
"""

from __future__ import annotations

import time
from pathlib import Path

from ..anim.compose import Animation, Segment, compose
from ..anim.skeleton import body, skeleton
from ..atomic import checkpoint, output_lock, staged_directory
from ..errors import InputError
from ..progress import info
from ..sketch.recognize import MotionRecognizer
from ..sketch.strokes import Stroke, load_strokes
from ..sketch.trajectory import SceneRays, Trajectory, ground_path, in_air_path
from ..types import IN_AIR_MOTIONS


def scene_meshes(stage) -> list:
    """The scan mesh and every collision proxy of the stage, stage frame: what strokes land on."""
    from ..usd.read import collision_meshes, scan_mesh

    return [scan_mesh(stage)] + [mesh for _, mesh in collision_meshes(stage)]


def stroke_motion(
    recognizer: MotionRecognizer, rays: SceneRays, stroke: Stroke, label: str
) -> tuple[Trajectory, float]:
    """One stroke → its motion's 3D trajectory and the recognizer's score (1 for a forced motion).
    Raises ``NoMatchError`` / ``MissError`` naming ``label`` when it matches no motion or misses the scene."""
    if stroke.motion:
        motion, score = stroke.motion, 1.0
    else:
        rec = recognizer.classify(stroke.points, label)
        motion, score = rec.motion, rec.score
    if motion in IN_AIR_MOTIONS:
        return in_air_path(rays, stroke.camera, stroke.points, motion, label), score
    return ground_path(rays, stroke.camera, stroke.points, motion, label), score


def compose_shot(trajectories: list[Trajectory]) -> Animation:
    """The avatar's animation along the strokes' trajectories, in order (30 fps)."""
    return compose([Segment(tr.motion, tr.path, tr.ascent, tr.wall_normal) for tr in trajectories])


def sketch(stage_path: str | Path, strokes_path: str | Path, name: str = "shot", method: str = "dollar",
           timings: dict[str, float] | None = None) -> Path:  # fmt: skip
    """Make the shot ``name`` from a strokes file over the stage at ``stage_path`` (a build's scene.usda).
    ``timings``, when given, receives the seconds of each step."""
    from ..usd.read import open_stage
    from ..usd.shot_layers import StrokeRecord, write_animation_layer, write_shot_root, write_strokes_layer

    timings = {} if timings is None else timings
    t = time.perf_counter()
    stage_path = Path(stage_path)
    if not name.replace("_", "").replace("-", "").isalnum():
        raise InputError(None, f"--name {name!r}: use letters, digits, - and _")
    strokes = load_strokes(strokes_path)
    stage = open_stage(stage_path)
    rays = SceneRays(scene_meshes(stage))
    timings["load"] = time.perf_counter() - t
    t = time.perf_counter()
    recognizer = MotionRecognizer(method)
    trajectories: list[Trajectory] = []
    scores = []
    for stroke in strokes.strokes:
        traj, score = stroke_motion(recognizer, rays, stroke, f"{Path(strokes_path).name}: stroke {stroke.index}")
        trajectories.append(traj)
        scores.append(score)
    timings["recognise+trajectories"] = time.perf_counter() - t
    t = time.perf_counter()
    skel = skeleton()
    anim = compose_shot(trajectories)
    timings["compose"] = time.perf_counter() - t
    t = time.perf_counter()
    records = [StrokeRecord(tr.path, s.points, tr.motion, sc, anim.ranges[i])
               for i, (tr, s, sc) in enumerate(zip(trajectories, strokes.strokes, scores, strict=True))]  # fmt: skip
    out = stage_path.parent
    with output_lock(out), staged_directory(out) as staged:
        shots = staged / "shots"
        write_strokes_layer(shots / name / "strokes.usda", records)
        write_animation_layer(shots / name / "animation.usda", skel, body(skel), anim)
        checkpoint("sketch-write")
        write_shot_root(shots / f"{name}.usda", anim.frames, f"{name}/strokes.usda", f"{name}/animation.usda",
                        {"usdanim:strokes": Path(strokes_path).name, "usdanim:recognizer": method})  # fmt: skip
    timings["write"] = time.perf_counter() - t
    motions = ", ".join(f"{tr.motion} {a}-{b}" for tr, (a, b) in zip(trajectories, anim.ranges, strict=True))
    info(f"sketch: {len(trajectories)} strokes -> {motions}; {anim.frames} frames at 30 fps")
    return out / "shots" / f"{name}.usda"
