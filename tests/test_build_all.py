"""``usdanim build-all`` on a Dask LocalCluster of 2 workers: three small synth scans and a broken one built side by
side, the broken one failed with its reason, a re-run doing nothing, a touched pose file rebuilding only its scan,
and a worker killed mid-build retried (once) or failed with the reason (every time)."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import pytest

from usdanim.cli import main

OPTS = ["--workers", "2", "--voxel-size", "0.04"]


@pytest.fixture(scope="module")
def scans(tmp_path_factory) -> Path:
    from usdanim.synth.generate import SynthOptions, synthesize

    root = tmp_path_factory.mktemp("scans")
    for seed in (1, 2, 3):
        synthesize(root / f"scene000{seed}_00", SynthOptions(seed=seed, frames=10))
    (root / "scene0009_00" / "pose").mkdir(parents=True)  # broken: no intrinsics, no frames
    (root / "scene0009_00" / "depth").mkdir()
    (root / "notes").mkdir()  # not a scan: left alone
    return root


def _summary(outs: Path) -> dict[str, dict]:
    rows = json.loads((outs / "summary.json").read_text())
    with open(outs / "summary.csv", newline="") as f:
        assert [r["scan"] for r in csv.DictReader(f)] == [r["scan"] for r in rows]
    return {r["scan"]: r for r in rows}


def _mtimes(outs: Path) -> dict[str, int]:
    return {p.name: (p / "scene.usda").stat().st_mtime_ns for p in outs.iterdir() if (p / "scene.usda").exists()}


def test_build_all_builds_fails_resumes_and_survives_a_killed_worker(scans, tmp_path, capsys, monkeypatch):
    outs = tmp_path / "outs"
    marker = tmp_path / "killed-once"
    monkeypatch.setenv("USDANIM_BUILD_ALL_KILL", f"scene0002_00:{marker}")  # its first worker dies in fusion
    threads = os.environ.get("OMP_NUM_THREADS")
    assert main(["build-all", str(scans), "-o", str(outs), *OPTS]) == 1  # one scan failed
    assert os.environ.get("OMP_NUM_THREADS") == threads  # not left at the nannies' 1 (restarted worker included)
    err = capsys.readouterr().err
    assert marker.exists()  # the kill happened ...
    rows = _summary(outs)
    assert set(rows) == {"scene0001_00", "scene0002_00", "scene0003_00", "scene0009_00"}
    for name in ("scene0001_00", "scene0002_00", "scene0003_00"):  # ... and the scan was retried, not lost
        r = rows[name]
        assert r["status"] == "ok" and r["frames"] == 9 and r["faces"] > 1000 and r["objects"] >= 3, r
        assert r["proxies"] == r["objects"] and r["seconds"] > 0 and 100 < r["peak_mib"] < 3072, r
        assert (outs / name / "scene.usda").is_file() and (outs / name / "build.json").is_file()
        assert "objects from" in (outs / name / "build.log").read_text()  # the build's own lines, kept
    assert rows["scene0009_00"]["status"] == "failed"
    assert "intrinsic" in rows["scene0009_00"]["reason"] and not (outs / "scene0009_00").exists()
    assert "notes" in err and "not scans" in err

    before = _mtimes(outs)
    monkeypatch.delenv("USDANIM_BUILD_ALL_KILL")
    assert main(["build-all", str(scans), "-o", str(outs), *OPTS]) == 1
    assert "3 up to date, 1 to build" in capsys.readouterr().err  # only the failed one is tried again
    assert _mtimes(outs) == before

    pose = scans / "scene0003_00" / "pose" / "2.txt"
    os.utime(pose, ns=(pose.stat().st_atime_ns, pose.stat().st_mtime_ns + 10**9))
    assert main(["build-all", str(scans), "-o", str(outs), *OPTS]) == 1
    after = _mtimes(outs)
    assert after["scene0003_00"] > before["scene0003_00"]
    assert {k: v for k, v in after.items() if k != "scene0003_00"} == {
        k: v for k, v in before.items() if k != "scene0003_00"}  # fmt: skip
    rows = _summary(outs)
    assert rows["scene0001_00"]["status"] == "up to date" and rows["scene0003_00"]["status"] == "ok"

    # other build options are other outputs: everything is rebuilt
    assert main(["build-all", str(scans), "-o", str(outs), "--workers", "2", "--voxel-size", "0.05"]) == 1
    assert "0 up to date, 4 to build" in capsys.readouterr().err


def test_a_worker_that_dies_every_time_fails_its_scan_with_the_reason(scans, tmp_path, monkeypatch, capsys):
    one = tmp_path / "one"
    one.mkdir()
    (one / "scene0001_00").symlink_to(scans / "scene0001_00", target_is_directory=True)
    monkeypatch.setenv("USDANIM_BUILD_ALL_KILL", "scene0001_00")
    outs = tmp_path / "outs"
    assert main(["build-all", str(one), "-o", str(outs), *OPTS]) == 1
    row = _summary(outs)["scene0001_00"]
    assert row["status"] == "failed" and "died 3 times" in row["reason"], row
    assert not (outs / "scene0001_00" / "scene.usda").exists()


def test_build_all_refuses_a_folder_without_scans(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["build-all", str(tmp_path / "empty"), "-o", str(tmp_path / "outs")]) == 1
    assert "no scan folders" in capsys.readouterr().err


def test_build_all_on_a_running_dask_scheduler(scans, tmp_path, capsys):
    """The README's way to use other machines: ``dask scheduler``, ``dask worker ... --resources build=1``, then
    ``--scheduler``; here all on this machine."""
    import shutil
    import socket
    import subprocess
    import sys
    import time

    dask = Path(sys.executable).parent / "dask"
    if not dask.exists():
        dask = Path(shutil.which("dask") or "dask")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    one = tmp_path / "one"
    one.mkdir()
    (one / "scene0002_00").symlink_to(scans / "scene0002_00", target_is_directory=True)
    scheduler = subprocess.Popen([str(dask), "scheduler", "--port", str(port), "--no-dashboard"],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    worker = None
    try:
        time.sleep(3)
        worker = subprocess.Popen([str(dask), "worker", address, "--nthreads", "2", "--resources", "build=1",
                                   "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
        time.sleep(5)
        outs = tmp_path / "outs"
        assert main(["build-all", str(one), "-o", str(outs), "--scheduler", address, "--voxel-size", "0.04"]) == 0
        assert "1 workers (scheduler" in capsys.readouterr().err
        assert _summary(outs)["scene0002_00"]["status"] == "ok"
    finally:
        for p in (worker, scheduler):
            if p is not None:
                p.terminate()
                p.wait(timeout=30)


def test_a_workers_builds_use_its_threads():
    """Dask's nanny starts each worker with OMP_NUM_THREADS=1: a build on a worker must still use the worker's
    threads, which the proxies' threads and the decoding processes are counted from."""
    from usdanim.dataset.runner import THREAD_VARS, _cluster, _restore

    kept = {var: os.environ.get(var) for var in THREAD_VARS}
    client, cluster, _ = _cluster(None, 1)

    def probe():
        import os

        from usdanim.dataset.worker import use_worker_threads
        from usdanim.progress import cores

        given = os.environ.get("OMP_NUM_THREADS")
        return given, use_worker_threads(), cores()

    try:
        given, threads, seen = client.submit(probe, resources={"build": 1}).result(timeout=60)
    finally:
        client.close()
        cluster.close()
        _restore(kept)
    assert given == "1"  # as the nanny starts it
    assert threads == seen == (os.cpu_count() or 1)  # the one worker has every core
