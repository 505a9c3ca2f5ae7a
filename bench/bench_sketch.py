"""``usdanim sketch`` speed: 6 strokes (all motions) on the demo scene, wall time with start-up, and its steps.

    python bench/bench_sketch.py [STAGE_DIR]

Without STAGE_DIR a 150-frame demo scene is synthesised and built first. The baseline is the bare Python start-up
with the libraries imported (``python -c 'import pxr, open3d, numpy'``) in the same run. Goal: < 3 s wall.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _machine import describe


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        if len(sys.argv) > 1:
            stage_dir = Path(sys.argv[1])
        else:
            from usdanim.commands.build import build
            from usdanim.synth.generate import SynthOptions, synthesize

            print("making the demo scene (synth 150 frames, build) ...", flush=True)
            synthesize(Path(tmp) / "scan", SynthOptions(seed=3, frames=150))
            stage_dir = build(Path(tmp) / "scan", Path(tmp) / "stage").parent
        from pxr import UsdGeom

        from usdanim.commands.demo_strokes import demo_strokes
        from usdanim.commands.shot import scene_meshes, sketch
        from usdanim.sketch.strokes import stroke_set_to_json
        from usdanim.sketch.trajectory import SceneRays
        from usdanim.usd.read import open_stage

        stage = open_stage(stage_dir / "scene.usda")
        pts = np.asarray(UsdGeom.Mesh(stage.GetPrimAtPath("/World/Room/Floor")).GetPointsAttr().Get())
        strokes = demo_strokes(SceneRays(scene_meshes(stage)), pts[:, [0, 2]].min(0), pts[:, [0, 2]].max(0))
        path = Path(tmp) / "strokes.json"
        path.write_text(json.dumps(stroke_set_to_json(strokes)))
        exe = Path(sys.executable).with_name("usdanim")
        t = time.perf_counter()
        subprocess.run([str(exe), "sketch", str(stage_dir / "scene.usda"), str(path), "--name", "bench"], check=True,
                       capture_output=True)  # fmt: skip
        wall = time.perf_counter() - t
        t = time.perf_counter()
        imports = "import pxr.Usd, numpy, scipy; import usdanim.open3d_lib as o; o.open3d()"
        subprocess.run([sys.executable, "-c", imports], check=True)
        base = time.perf_counter() - t
        steps: dict[str, float] = {}
        t = time.perf_counter()
        sketch(stage_dir / "scene.usda", path, "bench_inproc", timings=steps)
        inproc = time.perf_counter() - t
    print(f"machine: {describe()}")
    print(f"usdanim sketch, 6 strokes, wall with start-up: {wall:.2f} s (goal < 3 s)")
    print(f"baseline, interpreter start-up with pxr + open3d imported: {base:.2f} s (ratio {wall / base:.2f})")
    print(f"in process: {inproc:.2f} s = " + ", ".join(f"{k} {v:.2f} s" for k, v in steps.items()))


if __name__ == "__main__":
    main()
