"""Long scans in bounded memory: ``usdanim synth --frames N`` and ``usdanim build`` of one synth room at several
lengths, each in its own process, with wall seconds, seconds per frame and peak resident memory (the child's
ru_maxrss). Baseline in the same run: the shortest length (time should grow linearly, memory should not grow).

    python bench/bench_scale.py [FRAMES ...] [--scans DIR]     (default: 300 1000 3000)

Scans and stages go to a temporary folder (3,000 frames take about 2 GB on disk); with ``--scans DIR`` the scans are
kept there and reused by the next run (the synth columns then read "kept").
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _machine import describe

ROOT = Path(__file__).resolve().parents[1]
USDANIM = [sys.executable, "-m", "usdanim"]


def _run(args: list[str]) -> tuple[float, float]:
    """(seconds, peak RSS MiB) of one child process."""
    start = time.perf_counter()
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(proc.pid, 0)
    seconds = time.perf_counter() - start
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(args)} failed: {proc.stderr.read()[-2000:]}")
    return seconds, usage.ru_maxrss / 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("frames", type=int, nargs="*", default=[300, 1000, 3000])
    parser.add_argument("--scans", type=Path, default=None, help="keep the synth scans here and reuse them")
    args = parser.parse_args()
    print(f"machine: {describe()}")
    print(f"{'frames':>7} {'synth s':>8} {'synth MiB':>10} {'build s':>8} {'s/frame':>8} {'build MiB':>10}")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.frames:
            scan, out = (args.scans or Path(tmp)) / f"seed5-{n}", Path(tmp) / f"out{n}"
            if (scan / "ground_truth" / "scene.json").is_file():
                synth = f"{'kept':>8} {'kept':>10}"
            else:
                synth_s, synth_mib = _run([*USDANIM, "synth", str(scan), "--seed", "5", "--frames", str(n)])
                synth = f"{synth_s:>8.1f} {synth_mib:>10.0f}"
            build_s, build_mib = _run([*USDANIM, "build", str(scan), "-o", str(out)])
            rows.append((n, build_s, build_mib))
            print(f"{n:>7} {synth} {build_s:>8.1f} {build_s / n:>8.3f} {build_mib:>10.0f}", flush=True)
            subprocess.run(["rm", "-rf", str(out)] + ([] if args.scans else [str(scan)]), check=False)
    n0, b0, m0 = rows[0]
    for n, b, m in rows[1:]:
        print(f"{n} frames against {n0}: time ×{b / b0:.2f} for ×{n / n0:.2f} the frames; peak memory ×{m / m0:.2f}")


if __name__ == "__main__":
    main()
