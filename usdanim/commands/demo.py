"""``usdanim demo``: synth → build → sketch (built-in strokes using all six motions) → check → preview."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ..atomic import write_text
from ..errors import UsdanimError
from ..progress import info


def run_demo(out: str | Path = "demo", seed: int = 3, frames: int = 150) -> dict[str, Path]:
    from pxr import UsdGeom

    from ..sketch.strokes import stroke_set_to_json
    from ..sketch.trajectory import SceneRays
    from ..synth.generate import SynthOptions, synthesize
    from ..usd.check import check
    from ..usd.read import open_stage
    from .build import BuildOptions, build
    from .demo_strokes import demo_strokes
    from .preview import preview
    from .shot import scene_meshes, sketch

    out = Path(out)
    start = time.perf_counter()
    scan = out / "scan"
    info(f"demo: 1/5 synth: room seed {seed}, {frames} frames -> {scan}")
    synthesize(scan, SynthOptions(seed=seed, frames=frames))
    info("demo: 2/5 build")
    scene = build(scan, out / "stage", BuildOptions())
    info("demo: 3/5 sketch: walk, run, jump, front flip, back flip, climb (captured clips: usdanim clips list)")
    stage = open_stage(scene)
    floor = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Room/Floor"))
    pts = np.asarray(floor.GetPointsAttr().Get())
    try:
        strokes = demo_strokes(SceneRays(scene_meshes(stage)), pts[:, [0, 2]].min(0), pts[:, [0, 2]].max(0))
    except ValueError as exc:
        raise UsdanimError(f"{scene}: {exc} ({frames} frames saw too little of the room; try --frames 150)") from None
    strokes_file = scene.parent / "shots" / "demo.strokes.json"  # where usdanim draw --shot demo reopens it
    write_text(strokes_file, json.dumps(stroke_set_to_json(strokes), indent=1) + "\n")
    shot = sketch(scene, strokes_file, "demo")
    info("demo: 4/5 check")
    problems = check(open_stage(shot))
    if problems:
        raise UsdanimError(f"{shot}: the demo shot fails its check: {problems[0]} (+{len(problems) - 1} more)")
    info("demo: 5/5 preview")
    png = preview(shot, out / "preview.png")
    video = preview(shot, out / "preview.mp4", size=(640, 352), every=5, max_faces=30000)
    info(f"demo: done in {time.perf_counter() - start:.0f} s")
    return {"scan": scan, "scene": scene, "strokes": strokes_file, "shot": shot, "png": png, "video": video}
