"""Runs killed half way (SIGKILL at named points, through the ``USDANIM_KILL_AT`` test hook) leave an existing
stage byte-identical and the next run succeeds with nothing left beside it; two runs into one OUT: one wins, the
other gets one line naming the first's pid; a killed run's lock is taken over."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import copy_frames


def _usdanim(*args: str, env: dict | None = None, wait: bool = True):
    command = [sys.executable, "-m", "usdanim", *args]
    full_env = {**os.environ, **(env or {})}
    if wait:
        return subprocess.run(command, capture_output=True, text=True, env=full_env, timeout=600)
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=full_env)


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _beside(out: Path) -> list[str]:
    """What lies beside OUT other than OUT itself and the scan."""
    return sorted(p.name for p in out.parent.iterdir() if p.name not in (out.name, "scan", "strokes.json"))


@pytest.fixture(scope="module")
def small(synth_scan, built_scene, demo_shot, tmp_path_factory):
    """A 6-frame scan and an existing stage (the 40-frame build and its demo shot) in OUT."""
    root = tmp_path_factory.mktemp("killed")
    scan = copy_frames(synth_scan, root / "scan", 6, stride=6)
    shutil.copytree(built_scene, root / "out")
    shutil.copy(demo_shot[1], root / "strokes.json")
    return scan, root / "out", root / "strokes.json"


@pytest.mark.parametrize("point", ["fusion", "proxies", "write"])
def test_build_killed_leaves_the_stage_and_the_next_run_succeeds(small, point):
    scan, out, _ = small
    before = _snapshot(out)
    killed = _usdanim("build", str(scan), "-o", str(out), env={"USDANIM_KILL_AT": point})
    assert killed.returncode == -signal.SIGKILL
    assert _snapshot(out) == before
    time.sleep(5.5)  # the killed run's staging folder is stale from now on
    done = _usdanim("build", str(scan), "-o", str(out))
    assert done.returncode == 0, done.stderr
    assert _beside(out) == []  # no staging folder, no lock file
    assert not list(out.rglob(".*tmp*")) and not list(out.rglob("*.partial"))
    shutil.rmtree(out)
    out.mkdir()
    for rel, data in before.items():
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        (out / rel).write_bytes(data)


def test_sketch_killed_while_writing_leaves_the_shot(small):
    _, out, strokes = small
    before = _snapshot(out)
    killed = _usdanim("sketch", str(out / "scene.usda"), str(strokes), "--name", "demo",
                      env={"USDANIM_KILL_AT": "sketch-write"})  # fmt: skip
    assert killed.returncode == -signal.SIGKILL
    assert _snapshot(out) == before
    time.sleep(5.5)
    done = _usdanim("sketch", str(out / "scene.usda"), str(strokes), "--name", "demo")
    assert done.returncode == 0, done.stderr
    assert _beside(out) == []


def test_two_builds_into_one_out_and_a_stale_lock(small):
    scan, out, _ = small
    first = _usdanim("build", str(scan), "-o", str(out), env={"USDANIM_PAUSE_AT": "proxies", "USDANIM_PAUSE_S": "60"},
                     wait=False)  # fmt: skip
    try:
        lock = out.parent / f".{out.name}.usdanim.lock"
        for _ in range(600):
            if lock.exists() and lock.read_text().strip():
                break
            time.sleep(0.1)
        second = _usdanim("build", str(scan), "-o", str(out))
        assert second.returncode == 1
        lines = second.stderr.strip().splitlines()
        assert lines == [f"usdanim: error: {out} is being written by another usdanim run, pid {first.pid}"]
        sketch = _usdanim("sketch", str(out / "scene.usda"), str(small[2]), "--name", "other")
        assert sketch.returncode == 1 and "being written by another usdanim run" in sketch.stderr
    finally:
        first.kill()
        first.wait()
    assert lock.exists()  # left by the killed run: stale
    third = _usdanim("build", str(scan), "-o", str(out))
    assert third.returncode == 0, third.stderr
    assert not lock.exists()
