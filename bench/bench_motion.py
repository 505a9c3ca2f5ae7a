"""Captured motion against the procedural clips, in one run, on a built room and its strokes:

- per motion: planted-foot slide (mean, m/s), feet inside the surface they stand on (m), root to the sketched
  path (m), stroke start / end (m), jump apex error (m), air time against the formula's frames;
- the joint-speed ratio at each blend (≤ 1.5: no pop);
- retargeting: the retargeted feet's path relative to the hips, per leg length, against each sample clip's;
- compose time for the shot, captured and procedural (the baseline).

    python bench/bench_motion.py [STAGE.usda STROKES.json]

Without arguments the golden 40-frame room and its demo strokes (``stages/room40``) are used.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from _machine import describe

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ["bvh/mass/data/motion/walk.bvh", "bvh/mass/data/motion/run.bvh", "bvh/mass/data/motion/backflip.bvh",
           "bvh/cmu_iclone/002_01.bvh", "bvh/cmu_iclone/002_03.bvh", "bvh/cmu_iclone/002_04.bvh",
           "usd/cesium/test_assets/USDZ/CesiumMan/CesiumMan.usdz"]  # fmt: skip


def _fmt(v) -> str:
    if v is None:
        return "-"
    return f"{v:.3f}" if isinstance(v, float) else str(v)


def main() -> None:
    from usdanim.commands.motion_eval import retarget_fidelity, shot_figures

    stage = Path(sys.argv[1]) if len(sys.argv) > 2 else ROOT / "stages" / "room40" / "scene.usda"
    strokes = Path(sys.argv[2]) if len(sys.argv) > 2 else ROOT / "stages" / "room40" / "shots" / "demo.strokes.json"
    print(f"machine: {describe()}")
    print(f"stage: {stage}  strokes: {strokes}")
    keys = ["foot_slide_mps", "feet_inside_m", "root_to_path_m", "start_error_m", "end_error_m", "apex_error_m",
            "air_frames", "air_frames_formula"]  # fmt: skip
    seconds = {}
    for clips in ("captured", "procedural"):
        t = time.perf_counter()
        figures = shot_figures(stage, strokes, clips)
        seconds[clips] = time.perf_counter() - t
        print(f"\n{clips} clips: {figures['frames']} frames, blend ratios "
              f"{', '.join(_fmt(r) for r in figures['blend_ratios'])} (None: a cut)")  # fmt: skip
        print("  " + "motion".ljust(10) + "".join(k.removesuffix("_mps").removesuffix("_m").ljust(16) for k in keys))
        for row in figures["motions"]:
            print("  " + row["motion"].ljust(10) + "".join(_fmt(row.get(k)).ljust(16) for k in keys))
    print(f"\nload + recognise + compose + measure: captured {seconds['captured']:.2f} s, procedural (baseline) "
          f"{seconds['procedural']:.2f} s, ratio {seconds['captured'] / seconds['procedural']:.2f}")  # fmt: skip
    print("\nretarget fidelity (feet relative to the hips, per leg length; share of leg length):")
    data = ROOT.parent / "shared" / "data"
    for sample in SAMPLES:
        path = data / sample
        if not path.exists():
            print(f"  {sample}: absent")
            continue
        f = retarget_fidelity(path)
        print(f"  {sample}: mean {100 * f['mean']:.2f} %, max {100 * f['max']:.2f} % over {f['frames']} frames")


if __name__ == "__main__":
    main()
