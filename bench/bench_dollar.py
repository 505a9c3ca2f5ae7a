"""$1 and Protractor on the $1 gesture logs (user-dependent protocol), and recognition speed.

    python bench/bench_dollar.py [--logs ../shared/data/dollar1/xml_logs] [--repeats 20] [--out table.md]

Prints a markdown table for T = 1, 2, 3, 5, 9 beside the paper's figures (> 97% at T = 1, > 99% at T >= 3), then
the time to recognise one stroke against 4 motions × 10 templates, with a plain-Python $1 loop as the baseline.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from _machine import describe

from usdanim.sketch.dollar import HALF_DIAGONAL, Recognizer, normalize_dollar
from usdanim.sketch.dollar_eval import load_logs, user_dependent_accuracy
from usdanim.sketch.template_shapes import builtin_templates

PAPER = {1: "> 97 %", 2: "", 3: "> 99 %", 5: "> 99 %", 9: "99.5 %"}


def python_dollar(candidate: np.ndarray, templates: list[np.ndarray]) -> float:
    """The paper's pseudocode as a plain loop (golden-section search per template), for the speed baseline."""
    phi = 0.5 * (-1 + 5**0.5)
    c = normalize_dollar(candidate)
    best = float("inf")
    for t in templates:

        def dist(a, c=c, t=t):
            cos, sin = np.cos(a), np.sin(a)
            x = c[:, 0] * cos - c[:, 1] * sin
            y = c[:, 0] * sin + c[:, 1] * cos
            return float(np.mean(np.hypot(x - t[:, 0], y - t[:, 1])))

        a, b = -np.pi / 4, np.pi / 4
        x1, x2 = phi * a + (1 - phi) * b, (1 - phi) * a + phi * b
        f1, f2 = dist(x1), dist(x2)
        while abs(b - a) > np.deg2rad(2):
            if f1 < f2:
                b, x2, f2 = x2, x1, f1
                x1 = phi * a + (1 - phi) * b
                f1 = dist(x1)
            else:
                a, x1, f1 = x1, x2, f2
                x2 = (1 - phi) * a + phi * b
                f2 = dist(x2)
        best = min(best, f1, f2)
    return 1 - best / HALF_DIAGONAL


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    root = Path(__file__).resolve().parents[1]
    parser.add_argument("--logs", type=Path, default=root.parent / "shared" / "data" / "dollar1" / "xml_logs")
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    print(f"machine: {describe()}")
    lines = []
    if args.logs.is_dir():
        logs = load_logs(args.logs)
        subjects = sorted({s for s, _ in logs})
        title = f"User-dependent accuracy on the $1 logs ({len(subjects)} subjects × 3 speeds × 16 gestures, "
        lines += [
            title + f"{args.repeats} draws each):",
            "",
            "| T | $1 | Protractor | paper ($1) |",
            "|---|---|---|---|",
        ]
        for t in (1, 2, 3, 5, 9):
            d = user_dependent_accuracy(logs, t, args.repeats, "dollar")
            p = user_dependent_accuracy(logs, t, args.repeats, "protractor")
            lines.append(f"| {t} | {100 * d:.2f} % | {100 * p:.2f} % | {PAPER[t]} |")
            print(lines[-1], flush=True)
    else:
        lines.append(f"(no $1 logs at {args.logs}: accuracy table skipped)")
    templates = [(label.split("-")[0], pts) for label, pts in builtin_templates()]
    by_motion: dict[str, list] = {}
    for label, pts in templates:
        by_motion.setdefault(label, []).append(pts)
    forty = [(label, p) for label, ps in sorted(by_motion.items()) for p in ps[:10]]
    candidate = forty[5][1] + np.random.default_rng(0).normal(0, 2, forty[5][1].shape)
    lines += ["", f"Speed, one stroke against {len(forty)} templates (4 motions × 10):", ""]
    for method in ("dollar", "protractor"):
        rec = Recognizer(forty, method)
        n = 300
        start = time.perf_counter()
        for _ in range(n):
            rec.recognize(candidate)
        ms = (time.perf_counter() - start) / n * 1000
        lines.append(f"- {method}: {ms:.3f} ms per stroke (goal < {2 if method == 'dollar' else 0.3} ms)")
    prepared = [normalize_dollar(p) for _, p in forty]
    start = time.perf_counter()
    for _ in range(20):
        python_dollar(candidate, prepared)
    base = (time.perf_counter() - start) / 20 * 1000
    lines.append(f"- baseline, the paper's per-template loop in Python: {base:.3f} ms per stroke")
    ours = float(lines[-3].split(":")[1].split()[0])
    lines.append(f"- ratio baseline / ours ($1): {base / ours:.1f}×")
    lines.append(f"\nmachine: {describe()}")
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
