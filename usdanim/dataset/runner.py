"""``usdanim build-all``: every scan folder under SCANS built into ``OUTS/<name>/`` on Dask distributed.

A ``LocalCluster`` of worker processes on this machine by default (one build at a time per worker, Open3D's
threads set from the worker's share of the cores), or a running cluster at ``--scheduler tcp://…`` (whose
workers see the same paths). A scan whose output is complete and whose inputs and options are unchanged is
skipped; a scan that fails (bad input, a crash, a worker killed or out of memory, after Dask's retries) is
recorded with its reason and the others go on. The run ends with a table, also written as
``OUTS/summary.json`` and ``OUTS/summary.csv``.
"""

from __future__ import annotations

import csv
import io
import json
import os
from dataclasses import asdict
from pathlib import Path

from ..atomic import write_bytes
from ..commands.build import BuildOptions
from ..errors import InputError
from ..progress import console, info
from .manifest import find_scans, inputs_hash, options_hash, up_to_date, write_manifest
from .worker import THREAD_VARS

COLUMNS = ("scan", "frames", "faces", "objects", "proxies", "seconds", "peak_mib", "status", "reason")
ALLOWED_FAILURES = 2  # a scan whose worker dies this many times more is failed, not retried forever


def _cluster(scheduler: str | None, workers: int | None):
    """(client, cluster or None, the workers offering the ``build`` resource). Each offers one: one build at a
    time per worker, with the worker's threads for Open3D."""
    import dask
    from distributed import Client, LocalCluster

    dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES,
                     "distributed.worker.daemon": False, "logging.distributed": "error"})  # fmt: skip
    cluster = None
    if scheduler:
        client = Client(scheduler, timeout=30)
    else:
        cores = os.cpu_count() or 1
        n = workers or max(1, cores // 2)
        cluster = LocalCluster(n_workers=n, threads_per_worker=max(1, cores // n), processes=True,
                               dashboard_address=None, memory_limit=0, silence_logs=40,
                               resources={"build": 1})  # fmt: skip
        client = Client(cluster)
    able = [w for w in client.scheduler_info()["workers"].values() if w.get("resources", {}).get("build")]
    if not able:
        client.close()
        raise InputError(None, f"--scheduler {scheduler}: no worker offers the build resource (start them with "
                               "dask worker ADDRESS --nthreads N --resources build=1)")  # fmt: skip
    return client, cluster, able


def build_all(scans_root: str | Path, outs: str | Path, options: BuildOptions | None = None,
              scheduler: str | None = None, workers: int | None = None) -> list[dict]:  # fmt: skip
    """Build every scan under ``scans_root``; returns the summary rows (one per scan, in name order)."""
    options = options or BuildOptions()
    from distributed import as_completed
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from .worker import build_one

    scans_root, outs = Path(scans_root), Path(outs)
    if not scans_root.is_dir():
        raise InputError(scans_root, "no such folder of scans")
    scans, others = find_scans(scans_root)
    if not scans:
        raise InputError(scans_root, "no scan folders in it (a scan folder holds color/, depth/, pose/, intrinsic/)")
    if others:
        info(f"build-all: skipped {len(others)} folders that are not scans: {', '.join(p.name for p in others)}")
    outs.mkdir(parents=True, exist_ok=True)
    opt_hash = options_hash(options)
    rows: dict[str, dict] = {}
    todo = []
    for scan in scans:
        h = inputs_hash(scan)
        if up_to_date(outs / scan.name, h, opt_hash):
            previous = json.loads((outs / scan.name / "build.json").read_text())["row"]
            rows[scan.name] = {**previous, "status": "up to date"}
        else:
            todo.append((scan, h))
    info(f"build-all: {len(scans)} scans, {len(scans) - len(todo)} up to date, {len(todo)} to build")
    if todo:
        kept = {var: os.environ.get(var) for var in THREAD_VARS}  # a nanny sets them to 1 here too
        client, cluster, able = _cluster(scheduler, workers)
        try:
            n_workers = len(able)
            threads = ", ".join(sorted({str(w["nthreads"]) for w in able}))
            info(f"build-all: {n_workers} workers ({'scheduler ' + scheduler if scheduler else 'local cluster'}), "
                 f"{threads} threads per build")  # fmt: skip
            futures = {client.submit(build_one, str(scan), str(outs / scan.name), asdict(options),
                                     key=f"build-{scan.name}-{h[:12]}", pure=False, resources={"build": 1}): (scan, h)
                       for scan, h in todo}  # fmt: skip
            columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
            with Progress(*columns, console=console, disable=not console.is_terminal) as progress:
                bar = progress.add_task("build-all", total=len(futures))
                done = failed = 0
                for future in as_completed(futures):
                    scan, h = futures[future]
                    row = rows[scan.name] = _result(future, scan)
                    done += row["status"] == "ok"
                    failed += row["status"] != "ok"
                    if row["status"] == "ok":
                        write_manifest(outs / scan.name, {"inputs": h, "options": opt_hash, "status": "ok",
                                                          "build_options": asdict(options), "row": row})  # fmt: skip
                    running = min(n_workers, len(futures) - done - failed)
                    progress.update(bar, advance=1, description=f"build-all: {done} done, {running} running, "
                                                                f"{failed} failed")  # fmt: skip
                    ok = row["status"] == "ok"
                    info(f"build-all: {scan.name}: {row['status']}: "
                         + (f"{row['frames']} frames, {row['seconds']:.1f} s" if ok else row["reason"]))  # fmt: skip
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
            _restore(kept)
    ordered = [rows[s.name] for s in scans]
    write_summary(outs, ordered)
    return ordered


def _restore(kept: dict[str, str | None]) -> None:
    """This process's thread settings as they were before the cluster: each nanny of a ``LocalCluster`` sets
    them to 1 in the process that starts it as it starts (and restarts) its worker."""
    for var, value in kept.items():
        if value is None:
            os.environ.pop(var, None)
        else:
            os.environ[var] = value


def _result(future, scan: Path) -> dict:
    """The task's summary row, or a failed one with the reason the task never returned."""
    from distributed.client import FutureCancelledError

    try:
        return future.result()
    except FutureCancelledError:
        return _failed(scan, "cancelled")
    except Exception as exc:  # KilledWorker: the worker running it died every time it was tried
        if type(exc).__name__ == "KilledWorker":
            return _failed(scan, f"the worker building it died {ALLOWED_FAILURES + 1} times (killed, or out of memory)")
        return _failed(scan, f"{type(exc).__name__}: {exc}")


def _failed(scan: Path, reason: str) -> dict:
    return {"scan": scan.name, "frames": 0, "faces": 0, "objects": 0, "proxies": 0, "seconds": 0.0,
            "peak_mib": 0.0, "status": "failed", "reason": reason}  # fmt: skip


def write_summary(outs: Path, rows: list[dict]) -> None:
    """``summary.json`` and ``summary.csv`` (columns ``COLUMNS``) in ``outs``, and the table on the console."""
    from rich.table import Table

    write_bytes(outs / "summary.json", (json.dumps(rows, indent=1) + "\n").encode())
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_bytes(outs / "summary.csv", buf.getvalue().encode())
    if not console.is_terminal:  # a log: plain columns, the reasons whole
        widths = [max(len(c), *(len(str(r.get(c, ""))) for r in rows)) for c in COLUMNS[:-1]]
        lines = ["  ".join(c.ljust(w) for c, w in zip(COLUMNS, widths, strict=False)) + "  reason"]
        lines += ["  ".join(str(r.get(c, "")).ljust(w) for c, w in zip(COLUMNS, widths, strict=False))
                  + "  " + str(r.get("reason", "")) for r in rows]  # fmt: skip
        info(f"build-all: summary of {outs}\n" + "\n".join(lines))
        return
    table = Table(title=f"build-all: {outs}")
    for c in COLUMNS:
        table.add_column(c, justify="right" if c not in ("scan", "status", "reason") else "left")
    for r in rows:
        table.add_row(*(f"{r.get(c, '')}" for c in COLUMNS))
    console.print(table)


def all_ok(rows: list[dict]) -> bool:
    return all(r["status"] in ("ok", "up to date") for r in rows)
