"""The golden reference stages in ``stages/``: a 40-frame synth room (seed 3) built at 4 cm voxels, and the demo's
six strokes sketched over it. ``make golden`` writes them; ``tests/test_golden.py`` rebuilds them and diffs.

    python tests/golden_stages.py [OUT]      (default: stages/ of the repository)

On x86-64 they are made with numpy's AVX-512 loops off and OpenBLAS held to its AVX2 kernels (``portable_env``):
numpy's float sin, power and the like, and the matrix products, differ in the last bit between those paths, so that
stages made on an AVX-512 machine differed from the same code's on an AVX2 one (colours and joint rotations).
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NAME = "room40"
SEED, FRAMES, VOXEL = 3, 40, 0.04  # 4 cm voxels: the whole stage stays under 5 MB in git


NUMPY_OFF = "X86_V4 AVX512_ICL AVX512_SPR"  # numpy's dispatch targets beyond AVX2; naming absent ones is harmless


def portable_env(env: dict[str, str]) -> dict[str, str]:
    """``env`` with the variables that make the stages the same on every x86-64 machine with AVX2: numpy's AVX-512
    loops off, OpenBLAS's kernels the Haswell ones (only where the CPU has AVX2: on one without, they would not
    run). Elsewhere (arm64) ``env`` as it is: the stages are those of that architecture."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return dict(env)
    out = dict(env, NPY_DISABLE_CPU_FEATURES=NUMPY_OFF)
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        flags = ""
    if " avx2" in flags:
        out["OPENBLAS_CORETYPE"] = "Haswell"
    return out


def synth_scan(out: Path) -> Path:
    from usdanim.synth.generate import SynthOptions, synthesize

    synthesize(out, SynthOptions(seed=SEED, frames=FRAMES))
    return out


def make_stage(scan: Path, out: Path) -> Path:
    """Build ``scan`` into ``out`` and sketch the demo strokes over it as shot ``demo``; returns ``out``."""
    import numpy as np
    from pxr import UsdGeom

    from usdanim.atomic import write_text
    from usdanim.commands.build import BuildOptions, build
    from usdanim.commands.demo_strokes import demo_strokes
    from usdanim.commands.shot import scene_meshes, sketch
    from usdanim.sketch.strokes import stroke_set_to_json
    from usdanim.sketch.trajectory import SceneRays
    from usdanim.usd.read import open_stage

    scene = build(scan, out, BuildOptions(voxel_size=VOXEL))
    stage = open_stage(scene)
    pts = np.asarray(UsdGeom.Mesh(stage.GetPrimAtPath("/World/Room/Floor")).GetPointsAttr().Get())
    strokes = demo_strokes(SceneRays(scene_meshes(stage)), pts[:, [0, 2]].min(0), pts[:, [0, 2]].max(0))
    strokes_file = write_text(out / "shots" / "demo.strokes.json", json.dumps(stroke_set_to_json(strokes), indent=1))
    sketch(scene, strokes_file, "demo")
    return out


def main(argv: list[str]) -> None:
    target = Path(argv[0]) if argv else ROOT / "stages"
    with tempfile.TemporaryDirectory() as tmp:
        made = make_stage(synth_scan(Path(tmp) / "scan"), Path(tmp) / NAME)
        shutil.rmtree(target / NAME, ignore_errors=True)
        shutil.copytree(made, target / NAME)
    size = sum(p.stat().st_size for p in (target / NAME).rglob("*") if p.is_file())
    print(f"golden stage written: {target / NAME} ({size / 2**20:.2f} MiB)")


if __name__ == "__main__":
    wanted = portable_env(dict(os.environ))
    if wanted != dict(os.environ):  # numpy reads it at import: run again with it set
        os.execve(sys.executable, [sys.executable, __file__, *sys.argv[1:]], wanted)
    main(sys.argv[1:])
