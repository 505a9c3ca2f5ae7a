"""One stroke → one motion: straightness first (walk), then the template recognizer on the mirrored-to-the-right
stroke, the in-air pick checked against the loop's turning direction (front flip: clockwise loop, back flip:
counter-clockwise, jump: none); a stroke that matches no template well is an error naming the stroke."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import UsdanimError
from ..types import IN_AIR_MOTIONS
from .dollar import Match, Recognizer, path_length, resample
from .templates import as_pairs, load_templates

WALK_RATIO = 1.2
# Below these scores a stroke "matches nothing well" (calibrated on generated strokes and random scribbles).
MIN_SCORE = {"dollar": 0.75, "protractor": 0.90}
# No motion stroke is this much longer than its chord (a tall flip is ~3.5, a dense zigzag ~3): closed shapes.
MAX_RATIO = 5.0


class NoMatchError(UsdanimError, ValueError):
    """A stroke resembles none of the motion templates."""


@dataclass(frozen=True)
class Recognition:
    """motion: walk / run / jump / frontflip / backflip (climb is decided later from the 3D path).
    score: 1 for a walk, else the recognizer's. ratio: arc length / chord. mirrored: the stroke moved left."""

    motion: str
    score: float
    ratio: float
    mirrored: bool
    ranking: tuple[tuple[str, float], ...]


def straightness(points: np.ndarray, samples: int = 32) -> float:
    """Arc length / chord of (n, 2) points, measured on the stroke resampled to ``samples`` points along its path
    (so that pixel staircases and pointer jitter do not count as length); inf for a closed stroke."""
    chord = float(np.linalg.norm(points[-1] - points[0]))
    return path_length(resample(points, samples)) / chord if chord > 1e-9 else float("inf")


def turning(points: np.ndarray, samples: int = 64) -> float:
    """Total signed turning (radians) along the stroke resampled to ``samples`` points, in screen axes (v down):
    positive is clockwise on screen. A ∩ arc drawn rightwards turns about +π/2; a loop adds ±2π."""
    p = resample(points, samples)
    d = np.diff(p, axis=0)
    d = d[np.linalg.norm(d, axis=1) > 1e-9]
    cross = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
    dot = np.einsum("ij,ij->i", d[:-1], d[1:])
    return float(np.arctan2(cross, dot).sum())


def loop_kind(points: np.ndarray) -> str:
    """In-air shape of a rightward stroke by its turning: ``frontflip`` (an extra clockwise loop), ``backflip``
    (an extra counter-clockwise loop) or ``jump`` (no loop)."""
    t = turning(points)
    if t > 1.6 * np.pi:
        return "frontflip"
    if t < -0.5 * np.pi:
        return "backflip"
    return "jump"


class MotionRecognizer:
    """The motion recognizer of ``usdanim sketch``: built-in (and user) templates, $1 or Protractor."""

    def __init__(self, method: str = "dollar", templates: list[tuple[str, np.ndarray]] | None = None,
                 min_score: float | None = None) -> None:  # fmt: skip
        pairs = templates if templates is not None else as_pairs(load_templates())
        self.recognizer = Recognizer(pairs, method)
        self.method = method
        self.min_score = MIN_SCORE[method] if min_score is None else min_score

    def classify(self, points: np.ndarray, name: str = "stroke") -> Recognition:
        """Recognise one stroke of (n, 2) pixels (v down); ``NoMatchError`` names ``name`` when nothing fits."""
        points = np.asarray(points, dtype=np.float64)
        if not np.all(np.isfinite(points)) or np.abs(points).max(initial=0.0) > 1e9:
            raise NoMatchError(f"{name}: its points are not pixels (non-finite, or beyond ±1e9)")
        if len(points) < 2 or path_length(points) < 1e-6:
            raise NoMatchError(f"{name}: a stroke needs at least two distinct points")
        ratio = straightness(points)
        if ratio < WALK_RATIO:
            return Recognition("walk", 1.0, ratio, bool(points[-1, 0] < points[0, 0]), (("walk", 1.0),))
        if ratio > MAX_RATIO:
            raise NoMatchError(
                f"{name}: a closed or coiled shape (arc length {ratio:.1f}× the distance from start to end) is no "
                "motion; draw a straight line (walk), a zigzag (run), an arc (jump) or an arc with a loop (flip)"
            )
        mirrored = bool(points[-1, 0] < points[0, 0])
        candidate = points * np.array([-1.0, 1.0]) if mirrored else points
        match: Match = self.recognizer.recognize(candidate)
        label = match.label
        if label in IN_AIR_MOTIONS:
            # $1 sees the loop as a few of 64 points; its turning direction is what tells the flips apart.
            shape = loop_kind(candidate)
            consistent = [(lb, sc) for lb, sc in match.ranking if lb == shape]
            if consistent:
                label = shape
                match = Match(shape, consistent[0][1], match.ranking)
        if match.score < self.min_score or not match.ranking:
            ranked = ", ".join(f"{label} {score:.2f}" for label, score in match.ranking[:3])
            raise NoMatchError(
                f"{name}: matches no motion well (best: {ranked}; need {self.min_score:.2f}); draw a straight "
                'line (walk), a zigzag (run), an arc (jump) or an arc with a loop (flip), or set "motion"'
            )
        return Recognition(label, match.score, ratio, mirrored, match.ranking)
