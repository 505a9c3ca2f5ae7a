"""The $1 paper's user-dependent protocol on its gesture logs (Wobbrock et al. 2007, section 5).

For each subject and speed, for T templates per gesture: pick T random samples of every gesture as templates
and one other sample of every gesture as the candidate; recognise; average over repeats.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .dollar import Recognizer
from .gesture_xml import Gesture, read_folder


def load_logs(root: str | Path) -> dict[tuple[str, str], dict[str, list[np.ndarray]]]:
    """(subject folder, speed) → label → list of point arrays, from ``xml_logs/<subject>/<speed>/*.xml``."""
    out: dict[tuple[str, str], dict[str, list[np.ndarray]]] = {}
    for subject in sorted(p for p in Path(root).iterdir() if p.is_dir()):
        for speed in sorted(p for p in subject.iterdir() if p.is_dir()):
            gestures: list[Gesture] = read_folder(speed)
            by_label: dict[str, list[np.ndarray]] = {}
            for g in gestures:
                by_label.setdefault(g.label, []).append(g.points)
            out[(subject.name, speed.name)] = by_label
    return out


def user_dependent_accuracy(logs: dict[tuple[str, str], dict[str, list[np.ndarray]]], t: int, repeats: int,
                            method: str, seed: int = 0, subjects: Sequence[str] | None = None) -> float:  # fmt: skip
    """Mean accuracy with ``t`` templates per gesture over every (subject, speed) and ``repeats`` draws."""
    rng = np.random.default_rng(seed)
    correct = total = 0
    for (subject, _speed), by_label in sorted(logs.items()):
        if subjects is not None and subject not in subjects:
            continue
        labels = sorted(by_label)
        for _ in range(repeats):
            templates, candidates = [], []
            for label in labels:
                samples = by_label[label]
                order = rng.permutation(len(samples))
                templates += [(label, samples[i]) for i in order[:t]]
                candidates.append((label, samples[order[t]]))
            recognizer = Recognizer(templates, method)
            for label, points in candidates:
                correct += recognizer.recognize(points).label == label
                total += 1
    return correct / max(total, 1)
