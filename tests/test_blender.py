"""The shot in a real Blender (bpy 5.0.1, in its own virtual environment since it needs numpy < 2).

``make test`` creates ``.venv-blender``; where bpy cannot be installed the test is skipped with the reason.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _blender_python() -> Path:
    venv = Path(os.environ.get("USDANIM_BLENDER_VENV", ROOT / ".venv-blender"))
    python = venv / "bin" / "python"
    if not python.exists():
        pytest.skip(f"no Blender Python at {python} (make test installs bpy==5.0.1 there when it can)")
    check = subprocess.run([str(python), "-c", "import bpy"], capture_output=True, text=True)
    if check.returncode != 0:
        pytest.skip(f"bpy does not import in {venv}: {check.stderr.strip().splitlines()[-1:]}")
    return python


@pytest.mark.slow
def test_shot_imports_into_blender_with_an_action_and_a_moving_body(demo_shot):
    python = _blender_python()
    shot, _ = demo_shot
    result = subprocess.run([str(python), str(ROOT / "tests" / "blender_check.py"), str(shot)],
                            capture_output=True, text=True, timeout=600)  # fmt: skip
    line = next((ln for ln in result.stdout.splitlines() if ln.startswith("BLENDER_REPORT ")), None)
    assert line, result.stdout[-2000:] + result.stderr[-2000:]
    report = json.loads(line.split(" ", 1)[1])
    from pxr import Sdf

    end = Sdf.Layer.FindOrOpen(str(shot)).endTimeCode
    assert report["armatures"] == 1 and report["action"], report
    assert report["action_range"][0] <= 0 + 1 and report["action_range"][1] >= end - 1, report
    assert report["skinned_body"] and report["body_moves"] > 0.05, report
