"""Shared fixtures: small synthetic scans made once per test session, and the path to ../shared/data."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = ROOT.parent / "shared" / "data"


def shared_data(relative: str) -> Path:
    """Path under ../shared/data, or skip the test with the reason when it is absent."""
    path = SHARED_DATA / relative
    if not path.exists():
        pytest.skip(f"{path} is absent (real data lives in ../shared/data beside the repository)")
    return path


@pytest.fixture(scope="session")
def synth_scan(tmp_path_factory) -> Path:
    """A 40-frame synthetic scan of room seed 3."""
    from usdanim.synth.generate import SynthOptions, synthesize

    out = tmp_path_factory.mktemp("scan_seed3")
    synthesize(out, SynthOptions(seed=3, frames=40))
    return out


@pytest.fixture(scope="session")
def built_scene(synth_scan, tmp_path_factory) -> Path:
    """``usdanim build`` of the 40-frame synthetic scan; returns the output folder."""
    from usdanim.commands.build import build

    out = tmp_path_factory.mktemp("built_seed3")
    build(synth_scan, out)
    return out


def copy_frames(src: Path, dst: Path, count: int, stride: int = 3) -> Path:
    """A small scan folder with ``count`` finite-pose frames of ``src`` (every ``stride``-th, renumbered from 0)."""
    import shutil

    import numpy as np

    for sub in ("color", "depth", "pose", "intrinsic"):
        (dst / sub).mkdir(parents=True, exist_ok=True)
    for f in (src / "intrinsic").iterdir():
        shutil.copy(f, dst / "intrinsic" / f.name)
    valid = [
        p for p in sorted((src / "pose").glob("*.txt"), key=lambda p: int(p.stem)) if np.isfinite(np.loadtxt(p)).all()
    ]
    for k, pose in enumerate(valid[::stride][:count]):
        i = pose.stem
        shutil.copy(src / "color" / f"{i}.jpg", dst / "color" / f"{k}.jpg")
        shutil.copy(src / "depth" / f"{i}.png", dst / "depth" / f"{k}.png")
        shutil.copy(pose, dst / "pose" / f"{k}.txt")
    return dst


@pytest.fixture(scope="session")
def demo_shot(built_scene, tmp_path_factory):
    """The demo strokes (all six motions) sketched over the built synthetic scene; returns (shot, strokes file)."""
    import json

    import numpy as np
    from pxr import UsdGeom

    from usdanim.commands.demo_strokes import demo_strokes
    from usdanim.commands.shot import scene_meshes, sketch
    from usdanim.sketch.strokes import stroke_set_to_json
    from usdanim.sketch.trajectory import SceneRays
    from usdanim.usd.read import open_stage

    stage = open_stage(built_scene / "scene.usda")
    pts = np.asarray(UsdGeom.Mesh(stage.GetPrimAtPath("/World/Room/Floor")).GetPointsAttr().Get())
    strokes = demo_strokes(SceneRays(scene_meshes(stage)), pts[:, [0, 2]].min(0), pts[:, [0, 2]].max(0))
    path = tmp_path_factory.mktemp("strokes") / "strokes.json"
    path.write_text(json.dumps(stroke_set_to_json(strokes)))
    return sketch(built_scene / "scene.usda", path, "demo"), path
