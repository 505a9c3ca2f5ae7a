"""The task a Dask worker runs: one ``usdanim build`` of one scan, with the worker's cores for Open3D, its peak
memory measured, and every failure turned into a reason rather than a lost scan."""

from __future__ import annotations

import io
import os
import time
import traceback
from pathlib import Path

KILL_ENV = "USDANIM_BUILD_ALL_KILL"  # test hook: "<scan name>" kills its worker mid-build; ":<marker file>" once


def _reset_peak() -> None:
    try:
        Path("/proc/self/clear_refs").write_text("5")  # Linux: VmHWM starts again from the current RSS
    except OSError:
        pass


def _peak_mib() -> float:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _test_hooks(name: str) -> None:
    scan, _, marker = os.environ.get(KILL_ENV, "").partition(":")
    if scan == name and not (marker and Path(marker).exists()):
        if marker:
            Path(marker).write_text(str(os.getpid()))
        os.environ["USDANIM_KILL_AT"] = "fusion"  # the worker process dies there (SIGKILL)


def _threads() -> int:
    try:
        from distributed import get_worker

        return max(1, int(get_worker().state.nthreads))
    except (ImportError, ValueError, AttributeError):  # not on a Dask worker
        return os.cpu_count() or 1


THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def use_worker_threads() -> int:
    """This process's builds use the worker's threads (``progress.cores`` reads ``OMP_NUM_THREADS``): set, not
    defaulted, since Dask's nanny starts every worker with them at 1, which left the proxies and the decoding on one
    core of a worker given many. Returns that count."""
    threads = max(1, _threads())
    for var in THREAD_VARS:
        os.environ[var] = str(threads)
    return threads


def build_one(scan: str, out: str, options: dict) -> dict:
    """Build ``scan`` into ``out`` with the worker's threads; returns the summary row (status ok, or failed with
    its reason)."""
    use_worker_threads()
    from ..atomic import output_lock
    from ..commands.build import BuildOptions, reconstruct, write_scene
    from ..errors import UsdanimError
    from ..progress import console

    name = Path(scan).name
    _test_hooks(name)
    _reset_peak()
    start = time.perf_counter()
    row = {"scan": name, "frames": 0, "faces": 0, "objects": 0, "proxies": 0}
    log, console.file = console.file, io.StringIO()  # the build's own lines go to OUTS/<name>/build.log
    try:
        opts = BuildOptions(**options)
        with output_lock(out):
            model = reconstruct(scan, opts)
            write_scene(out, model, opts, name)
        row.update(frames=len(model.camera_poses_stage), faces=len(model.mesh.faces),
                   objects=len(model.objects or []), proxies=len(model.proxies), status="ok", reason="")  # fmt: skip
    except UsdanimError as exc:
        row.update(status="failed", reason=str(exc))
    except MemoryError:
        row.update(status="failed", reason="out of memory")
    except Exception as exc:  # a crash of ours: recorded with where it happened, the other scans go on
        where = traceback.extract_tb(exc.__traceback__)[-1]
        row.update(status="failed", reason=f"{type(exc).__name__}: {exc} ({Path(where.filename).name}:{where.lineno})")
    finally:
        lines, console.file = console.file.getvalue(), log
    row["seconds"] = round(time.perf_counter() - start, 2)
    row["peak_mib"] = round(_peak_mib(), 1)
    if Path(out).is_dir():
        from ..atomic import write_bytes

        write_bytes(Path(out) / "build.log", lines.encode())
    return row
