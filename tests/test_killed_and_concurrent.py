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


def _restore(out: Path, snapshot: dict[str, bytes]) -> None:
    shutil.rmtree(out)
    out.mkdir()
    for rel, data in snapshot.items():
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        (out / rel).write_bytes(data)


@pytest.mark.parametrize("point", ["fusion", "proxies", "write", "commit"])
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
    after = _snapshot(out)
    assert after["scene.usda"] != before["scene.usda"]  # rebuilt from the 6 frames
    assert {k: v for k, v in after.items() if k.startswith("shots")} == {
        k: v for k, v in before.items() if k.startswith("shots")
    }  # the shots a build does not write are kept
    _restore(out, before)


def test_build_killed_just_after_the_swap_leaves_the_new_stage(small):
    """Killed once the new folder is in place (before the old one is removed): OUT is the new stage whole, and
    the next run removes what the killed one left beside it."""
    scan, out, _ = small
    before = _snapshot(out)
    killed = _usdanim("build", str(scan), "-o", str(out), env={"USDANIM_KILL_AT": "committed"})
    assert killed.returncode == -signal.SIGKILL
    new = _snapshot(out)
    time.sleep(5.5)
    done = _usdanim("build", str(scan), "-o", str(out))
    assert done.returncode == 0, done.stderr
    assert _snapshot(out) == new != before  # the same inputs: the same bytes
    assert _beside(out) == []
    _restore(out, before)


def test_a_build_started_inside_out_keeps_that_folder(small):
    """A shell whose working folder is OUT keeps a live folder: the run started there moves files, not OUT."""
    scan, out, _ = small
    before, inode = _snapshot(out), out.stat().st_ino
    command = [sys.executable, "-m", "usdanim", "build", str(scan.resolve()), "-o", "."]
    done = subprocess.run(command, capture_output=True, text=True, cwd=out, timeout=600)
    assert done.returncode == 0, done.stderr
    assert out.stat().st_ino == inode and (out / "shots").is_dir()
    assert _snapshot(out)["scene.usda"] != before["scene.usda"] and _beside(out) == []
    _restore(out, before)


def test_the_swap_without_renameat2_gives_the_same_folder(tmp_path, monkeypatch):
    """Where the file system cannot exchange two folders: two renames, the same result; a folder left aside by a
    run killed between them is put back by the next run."""
    from usdanim import atomic

    for exchange in (True, False):
        out = tmp_path / f"out_{exchange}"
        (out / "keep").mkdir(parents=True)
        (out / "keep" / "a.txt").write_text("kept")
        (out / "b.txt").write_text("old")
        monkeypatch.setattr(atomic, "_exchange", lambda a, b, real=atomic._exchange, e=exchange: e and real(a, b))
        with atomic.staged_directory(out) as staged:
            (staged / "b.txt").write_text("new")
            (staged / "c.txt").write_text("added")
        assert _snapshot(out) == {"b.txt": b"new", "c.txt": b"added", "keep/a.txt": b"kept"}
        assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"out_{e}" for e in (True, False)[: 2 - exchange])
    out = tmp_path / "out_False"
    os.rename(out, tmp_path / ".out_False.x1.old")  # killed between the two renames
    with atomic.staged_directory(out) as staged:
        (staged / "c.txt").write_text("again")
    assert _snapshot(out) == {"b.txt": b"new", "c.txt": b"again", "keep/a.txt": b"kept"}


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


def test_staging_beside_out_is_named_for_that_out_only(tmp_path):
    """Two stages in one folder: what a killed sketch into one left beside them (its staging folder, its old shots
    set aside) is never taken for the other's."""
    from usdanim import atomic

    (tmp_path / "a").mkdir()
    other_old = tmp_path / ".b.shots.k1.old"
    (other_old / "demo").mkdir(parents=True)
    (other_old / "demo.usda").write_text("b's")
    with atomic.staged_directory(tmp_path / "a" / "shots", beside=tmp_path) as staged:
        (staged / "mine.usda").write_text("a's")
    assert _snapshot(tmp_path / "a") == {"shots/mine.usda": b"a's"}
    assert (other_old / "demo.usda").read_text() == "b's"
