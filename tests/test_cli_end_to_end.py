"""Commands end to end through the CLI, as a user runs them: synth, eval (its JSON), sketch with Protractor,
preview as a GIF of the proxies, and (slow) the whole demo with its mp4."""

from __future__ import annotations

import json

import numpy as np
import pytest

from usdanim.cli import main


def test_synth_writes_a_scan_folder_with_ground_truth(tmp_path, capsys):
    out = tmp_path / "room"
    assert main(["synth", str(out), "--seed", "5", "--frames", "4"]) == 0
    for sub in ("color", "depth", "pose", "prediction"):
        assert len(list((out / sub).iterdir())) >= 4, sub
    scene = json.loads((out / "ground_truth" / "scene.json").read_text())
    assert scene["seed"] == 5 and scene["frames"] == 4 and scene["objects"]
    gravity = np.array(scene["gravity"])
    assert abs(np.linalg.norm(gravity) - 1) < 1e-6
    assert "synth: 4 frames of room seed 5" in capsys.readouterr().err


def test_eval_prints_the_metrics_as_json(built_scene, synth_scan, capsys):
    assert main(["eval", str(built_scene), str(synth_scan)]) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert set(metrics) >= {"mesh", "floor", "objects", "proxies"}
    assert 0.9 < metrics["mesh"]["fscore"] <= 1.0  # a 40-frame room: its mesh is good
    assert 0 <= metrics["objects"]["precision"] <= 1 and 0 <= metrics["objects"]["recall"] <= 1
    proxies = metrics["proxies"]
    assert proxies and all(p["watertight"] and p["faces"] <= 500 for p in proxies.values())
    ious = [p["volume_iou"] for p in proxies.values() if p.get("volume_iou") is not None]
    assert ious and all(0 <= v <= 1 for v in ious) and np.median(ious) > 0.7


def test_sketch_with_protractor_and_a_gif_of_the_proxies(built_scene, demo_shot, tmp_path, capsys):
    assert main(["sketch", str(built_scene / "scene.usda"), str(demo_shot[1]), "--name", "protractor",
                 "--recognizer", "protractor"]) == 0  # fmt: skip
    err = capsys.readouterr().err
    assert "6 strokes -> walk" in err and "backflip" in err and "climb" in err
    shot = built_scene / "shots" / "protractor.usda"
    gif = tmp_path / "p.gif"
    assert main(["preview", str(shot), "-o", str(gif), "--proxies", "--every", "40"]) == 0
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames >= 2 and im.size == (960, 540)


@pytest.mark.slow
def test_demo_makes_a_checked_shot_and_its_previews(tmp_path, capsys):
    """``usdanim demo OUT``: the whole pipeline on built-in data; the stage it names passes ``check``, its six
    strokes are the six motions in order, and the mp4 holds every fifth frame of the shot."""
    import imageio.v3 as iio
    from PIL import Image

    from usdanim.usd.read import open_stage

    out = tmp_path / "demo"
    assert main(["demo", str(out), "--frames", "60"]) == 0
    printed = capsys.readouterr().out
    shot = out / "stage" / "shots" / "demo.usda"
    assert f"stage:    {shot.resolve()}" in printed and f"usdview {shot.resolve()}" in printed
    assert main(["check", str(shot)]) == 0
    assert capsys.readouterr().out.strip() == f"{shot}: ok"
    stage = open_stage(shot)
    motions = [p.GetAttribute("usdanim:motion").Get() for p in stage.GetPrimAtPath("/World/Sketch").GetChildren()]
    assert motions == ["walk", "run", "jump", "frontflip", "backflip", "climb"]
    frames = int(stage.GetEndTimeCode()) + 1
    video = iio.imread(out / "preview.mp4", index=None)
    assert video.shape[0] == len(range(0, frames, 5)) and video.shape[1:] == (352, 640, 3)
    with Image.open(out / "preview.png") as im:
        assert im.size == (960, 540)
