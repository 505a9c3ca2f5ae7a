"""``usdanim sketch``: strokes over a built stage → recognised motions → 3D paths → composed animation → shot.

Writes ``OUT/shots/NAME.usda`` and ``OUT/shots/NAME/{strokes,animation}.usda`` atomically next to the stage.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..anim.compose import Animation, Segment
from ..anim.mocap.character import drive, load_character
from ..anim.mocap.library import library
from ..anim.sequence import compose
from ..anim.skeleton import body, skeleton
from ..atomic import checkpoint, output_lock, staged_directory
from ..errors import InputError
from ..progress import info
from ..sketch.bridge import Bridge, Walkable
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


CLIP_SETS = ("captured", "procedural")


def motion_clips(clips: str = "captured") -> dict:
    """motion → captured clip (the user's clip folder over the default library), or none for ``procedural``."""
    if clips not in CLIP_SETS:
        raise InputError(None, f"--clips {clips!r}: one of {', '.join(CLIP_SETS)}")
    return library() if clips == "captured" else {}


def clips_used(trajectories: list[Trajectory], clips: dict) -> str:
    """``walk=walk-walk.npz run=procedural ...`` for the motions in the shot, in first-use order."""
    seen = dict.fromkeys(tr.motion for tr in trajectories)
    return " ".join(f"{m}={clips[m].motion}-{clips[m].name}" if m in clips else f"{m}=procedural" for m in seen)


def compose_shot(trajectories: list[Trajectory], clips: dict | None = None, scale: float = 1.0,
                 walkable: Walkable | None = None) -> Animation:  # fmt: skip
    """The avatar's animation along the strokes' trajectories, in order (30 fps), captured clips where
    ``clips`` has one; with ``walkable`` the gaps between strokes are walked around obstacles, or cut.
    ``scale``: compose on the paths divided by it (for a character ``scale`` times the avatar's size, the
    result then scaled by it)."""

    def bridge(end: np.ndarray, start: np.ndarray) -> Bridge:
        how = walkable.bridge(end * scale, start * scale)
        return Bridge(how.kind, None if how.path is None else how.path / scale)

    segments = [Segment(tr.motion, tr.path / scale, tr.ascent, tr.wall_normal,
                        None if tr.top is None else tr.top / scale, tr.top_depth / scale)
                for tr in trajectories]  # fmt: skip
    return compose(segments, clips=clips, bridge=bridge if walkable is not None else None)


def walkable_ground(stage) -> Walkable:
    """The stage's collision meshes (room structure and object proxies) as walkable-ground grids."""
    from ..usd.read import collision_meshes

    return Walkable([mesh for _, mesh in collision_meshes(stage)])


def sketch(stage_path: str | Path, strokes_path: str | Path, name: str = "shot", method: str = "dollar",
           timings: dict[str, float] | None = None, clips: str = "captured",
           character: str | Path | None = None) -> Path:  # fmt: skip
    """Make the shot ``name`` from a strokes file over the stage at ``stage_path`` (a build's scene.usda).
    ``timings``, when given, receives the seconds of each step. ``clips``: ``captured`` (the clip library;
    procedural where it has no clip) or ``procedural``. ``character``: a UsdSkel file whose own character
    plays the shot instead of the built-in body."""
    from ..usd.character_layer import write_character_layer
    from ..usd.read import open_stage
    from ..usd.shot_layers import StrokeRecord, write_animation_layer, write_shot_root, write_strokes_layer

    timings = {} if timings is None else timings
    t = time.perf_counter()
    stage_path = Path(stage_path)
    if not name.replace("_", "").replace("-", "").isalnum():
        raise InputError(None, f"--name {name!r}: use letters, digits, - and _")
    strokes = load_strokes(strokes_path)
    motion_set = motion_clips(clips)
    actor = load_character(character) if character is not None else None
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
    anim = compose_shot(trajectories, motion_set, actor.ratio if actor else 1.0, walkable_ground(stage))
    if actor:
        joint_rot, joint_trans = drive(actor, skel, anim.root, anim.rotations)
    timings["compose"] = time.perf_counter() - t
    t = time.perf_counter()
    records = [StrokeRecord(tr.path, s.points, tr.motion, sc, anim.ranges[i])
               for i, (tr, s, sc) in enumerate(zip(trajectories, strokes.strokes, scores, strict=True))]  # fmt: skip
    out = stage_path.parent
    with output_lock(out), staged_directory(out / "shots", beside=out.parent) as shots:
        write_strokes_layer(shots / name / "strokes.usda", records)
        extra = {"usdanim:strokes": Path(strokes_path).name, "usdanim:recognizer": method,
                 "usdanim:clips": clips_used(trajectories, motion_set)}  # fmt: skip
        if actor:
            sk = actor.skeleton
            write_character_layer(shots / name / "animation.usda", actor.path, sk.skel_root_path,
                                  sk.skeleton_path, sk.paths, joint_rot, joint_trans, sk.meters_per_unit,
                                  out / "shots" / name)  # fmt: skip
            extra["usdanim:character"] = actor.path.name
        else:
            write_animation_layer(shots / name / "animation.usda", skel, body(skel), anim)
        checkpoint("sketch-write")
        write_shot_root(shots / f"{name}.usda", anim.frames, f"{name}/strokes.usda", f"{name}/animation.usda", extra)
    timings["write"] = time.perf_counter() - t
    motions = ", ".join(f"{tr.motion} {a}-{b}" for tr, (a, b) in zip(trajectories, anim.ranges, strict=True))
    info(f"sketch: {len(trajectories)} strokes -> {motions}; {anim.frames} frames at 30 fps")
    return out / "shots" / f"{name}.usda"
