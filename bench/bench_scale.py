"""Long scans in bounded memory: ``usdanim synth --frames N`` and ``usdanim build`` of one synth room at several
lengths, each in its own process, with wall seconds, seconds per frame and peak resident memory (the child's
ru_maxrss). Baseline in the same run: the shortest length (time should grow linearly, memory should not grow).

    python bench/bench_scale.py [FRAMES ...]      (default: 300 1000 3000)

Scans and stages go to a temporary folder (3,000 frames take about 2 GB on disk).
"""

from __future__ import annotations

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
    lengths = [int(a) for a in sys.argv[1:]] or [300, 1000, 3000]
    print(f"machine: {describe()}")
    print(f"{'frames':>7} {'synth s':>8} {'synth MiB':>10} {'build s':>8} {'s/frame':>8} {'build MiB':>10}")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in lengths:
            scan, out = Path(tmp) / f"scan{n}", Path(tmp) / f"out{n}"
            synth_s, synth_mib = _run([*USDANIM, "synth", str(scan), "--seed", "5", "--frames", str(n)])
            build_s, build_mib = _run([*USDANIM, "build", str(scan), "-o", str(out)])
            rows.append((n, synth_s, synth_mib, build_s, build_mib))
            print(f"{n:>7} {synth_s:>8.1f} {synth_mib:>10.0f} {build_s:>8.1f} {build_s / n:>8.3f} {build_mib:>10.0f}",
                  flush=True)  # fmt: skip
            subprocess.run(["rm", "-rf", str(scan), str(out)], check=False)
    n0, _, _, b0, m0 = rows[0]
    for n, _, _, b, m in rows[1:]:
        print(f"{n} frames against {n0}: time ×{b / b0:.2f} for ×{n / n0:.2f} the frames; peak memory ×{m / m0:.2f}")


if __name__ == "__main__":
    main()
