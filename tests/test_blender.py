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


def _plays_in_blender(shot: Path) -> dict:
    """Blender's report on ``shot`` (tests/blender_check.py), checked for an animated armature over the shot's
    frames and a skinned body that moves."""
    from pxr import Sdf

    result = subprocess.run([str(_blender_python()), str(ROOT / "tests" / "blender_check.py"), str(shot)],
                            capture_output=True, text=True, timeout=600)  # fmt: skip
    line = next((ln for ln in result.stdout.splitlines() if ln.startswith("BLENDER_REPORT ")), None)
    assert line, result.stdout[-2000:] + result.stderr[-2000:]
    report = json.loads(line.split(" ", 1)[1])
    end = Sdf.Layer.FindOrOpen(str(shot)).endTimeCode
    assert report["armatures"] == 1 and report["action"], report
    assert report["action_range"][0] <= 1 and report["action_range"][1] >= end - 1, report
    assert report["skinned_body"] and report["body_moves"] > 0.05, report
    return report


@pytest.mark.slow
def test_shot_imports_into_blender_with_an_action_and_a_moving_body(demo_shot):
    _plays_in_blender(demo_shot[0])


@pytest.mark.slow
def test_a_shot_on_cesium_man_imports_and_plays_in_blender(demo_shot, built_scene):
    """The user's own character (referenced, not copied) as Blender 5.0.1 opens it: its armature animated over
    the shot, its skinned mesh where usdanim's own skinning puts it."""
    import numpy as np
    from conftest import shared_data

    from usdanim.commands.shot import sketch
    from usdanim.usd.read import open_stage
    from usdanim.usd.skinning import SkinnedBody

    _blender_python()
    _, strokes = demo_shot
    shot = sketch(built_scene / "scene.usda", strokes, "cesium_blender",
                  character=shared_data("usd/cesium/test_assets/USDZ/CesiumMan/CesiumMan.usdz"))  # fmt: skip
    report = _plays_in_blender(shot)
    points = SkinnedBody(open_stage(shot)).points_at(0)
    np.testing.assert_allclose(report["bounds_first_frame"], [points.min(axis=0), points.max(axis=0)], atol=0.02)


@pytest.mark.slow
def test_usdanim_blender_opens_the_shot_as_a_user_should(demo_shot, tmp_path, monkeypatch):
    """``usdanim blender``: objects and their proxies by name with their labels, the room in its colours, 30 fps
    over the shot's frames, a .blend saved, and a rendered frame that shows the room's colours and the avatar where
    the stage puts it."""
    import numpy as np

    from usdanim.cli import main
    from usdanim.commands.blender import open_in_blender
    from usdanim.scan.images import read_image
    from usdanim.usd.read import objects, open_stage

    monkeypatch.setenv("USDANIM_BLENDER", str(_blender_python()))
    shot, _ = demo_shot
    stage = open_stage(shot)
    report = open_in_blender(shot, tmp_path / "shot.blend", tmp_path / "frame.png", size=(640, 360))
    expected = objects(stage)
    assert expected
    for name, (label, _) in expected.items():
        assert name in report["objects"] and f"{name}_proxy" in report["objects"], name
        assert report["labels"][name] == label
    assert report["fps"] == 30
    assert report["frame_range"] == [0, int(stage.GetEndTimeCode())]
    assert {"ScanColour", "Body"} <= set(report["materials"])
    assert (tmp_path / "shot.blend").stat().st_size > 100_000
    image = read_image(tmp_path / "frame.png")[..., :3].astype(np.float64) / 255
    saturation = image.max(axis=2) - image.min(axis=2)
    assert (saturation > 0.08).mean() > 0.03  # colours: a uniform grey render has none (this one about 0.1)
    u, v, depth = report["hips_in_view"]
    assert 0 < u < 1 and 0 < v < 1 and depth > 0
    h, w = image.shape[:2]
    x, y = int(u * w), int(v * h)
    patch = image[max(0, y - 12) : y + 12, max(0, x - 12) : x + 12].reshape(-1, 3)
    orange = (patch[:, 0] - patch[:, 2] > 0.2) & (patch[:, 0] > patch[:, 1])
    assert orange.mean() > 0.3  # the avatar's body is at its hips' place in the picture
    (Path(__file__).resolve().parents[1] / "test-artifacts").mkdir(exist_ok=True)
    (Path(__file__).resolve().parents[1] / "test-artifacts" / "blender_frame.png").write_bytes(
        (tmp_path / "frame.png").read_bytes())  # fmt: skip
    # the command line: one line and exit 1 for what is not a stage
    (tmp_path / "bad.usda").write_text("not usd")
    assert main(["blender", str(tmp_path / "bad.usda")]) == 1


def test_usdanim_blender_without_blender_says_how_to_get_it(built_scene, monkeypatch, capsys):
    import usdanim.commands.blender as blender_module
    from usdanim.cli import main

    monkeypatch.setattr(blender_module, "find_blender", lambda: None)
    assert main(["blender", str(built_scene / "scene.usda")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bpy==5.0.1" in err[0]
