"""The $1 unistroke recognizer (Wobbrock, Wilson & Li, UIST 2007) and Protractor (Li, CHI 2010).

Points are (n, 2) float arrays in any 2D frame (here: screen pixels, v down). Both recognizers compare one
candidate against many templates at once with numpy: $1 by golden-section search over ±45° of rotation after
resampling, rotating to the indicative angle, scaling to a square and translating to the origin; Protractor by
the closed-form best rotation of normalised vectors.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

N_POINTS = 64
SQUARE = 250.0
HALF_DIAGONAL = 0.5 * np.sqrt(2 * SQUARE**2)
ANGLE_RANGE = np.deg2rad(45.0)
ANGLE_PRECISION = np.deg2rad(2.0)
PHI = 0.5 * (-1.0 + np.sqrt(5.0))


def path_length(points: np.ndarray) -> float:
    """Sum of segment lengths of (n, 2) points."""
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum()) if len(points) > 1 else 0.0


def resample(points: np.ndarray, n: int = N_POINTS) -> np.ndarray:
    """(n, 2) points equally spaced along the path (the path's start and end kept)."""
    points = np.asarray(points, dtype=np.float64)
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 0])
    points, seg = points[keep], seg[seg > 0]
    if len(points) < 2:
        return np.repeat(points[:1], n, axis=0)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, points[:, 0]), np.interp(t, s, points[:, 1])], axis=1)


def _rotate(points: np.ndarray, angle: np.ndarray | float) -> np.ndarray:
    """Rotate (..., n, 2) points about their centroid by ``angle`` (broadcast over leading axes)."""
    c = points.mean(axis=-2, keepdims=True)
    d = points - c
    cos, sin = np.cos(angle), np.sin(angle)
    cos = np.asarray(cos)[..., None]
    sin = np.asarray(sin)[..., None]
    x = d[..., 0] * cos - d[..., 1] * sin
    y = d[..., 0] * sin + d[..., 1] * cos
    return np.stack([x, y], axis=-1) + c


def indicative_angle(points: np.ndarray) -> float:
    c = points.mean(axis=0)
    return float(np.arctan2(c[1] - points[0, 1], c[0] - points[0, 0]))


def normalize_dollar(points: np.ndarray) -> np.ndarray:
    """$1 steps 1–3: resample to 64, rotate to the indicative angle, scale to a square, centroid to the origin."""
    p = resample(points)
    p = _rotate(p, -indicative_angle(p))
    lo, hi = p.min(axis=0), p.max(axis=0)
    size = np.maximum(hi - lo, 1e-9)
    p = (p - lo) * (SQUARE / size)
    return p - p.mean(axis=0)


def vectorize_protractor(points: np.ndarray) -> np.ndarray:
    """Protractor's (128,) unit vector: resampled, centred, rotated to the indicative angle."""
    p = resample(points)
    p = p - p.mean(axis=0)
    p = _rotate(p, -indicative_angle(p))
    v = p.ravel()
    return v / max(np.linalg.norm(v), 1e-12)


def distances_at_best_angle(candidate: np.ndarray, templates: np.ndarray) -> np.ndarray:
    """$1 step 4: (k,) path distance of ``candidate`` (n, 2) to each template (k, n, 2) at the best rotation
    within ±45°, by golden-section search to 2° (vectorised over templates: every interval shrinks alike)."""
    k = len(templates)
    cx, cy = candidate[:, 0] - candidate[:, 0].mean(), candidate[:, 1] - candidate[:, 1].mean()
    tx, ty = templates[..., 0], templates[..., 1]  # templates are centred at the origin already

    def dist(angles: np.ndarray) -> np.ndarray:
        cos, sin = np.cos(angles)[:, None], np.sin(angles)[:, None]
        dx = cos * cx - sin * cy - tx
        dy = sin * cx + cos * cy - ty
        return np.sqrt(dx * dx + dy * dy).mean(axis=1)

    a, b = np.full(k, -ANGLE_RANGE), np.full(k, ANGLE_RANGE)
    x1, x2 = PHI * a + (1 - PHI) * b, (1 - PHI) * a + PHI * b
    f1, f2 = dist(x1), dist(x2)
    width = 2 * ANGLE_RANGE
    while width > ANGLE_PRECISION:
        left = f1 < f2  # the minimum lies in [a, x2]; else in [x1, b]
        a, b = np.where(left, a, x1), np.where(left, x2, b)
        xn = np.where(left, PHI * a + (1 - PHI) * b, (1 - PHI) * a + PHI * b)
        fn = dist(xn)
        x1, x2, f1, f2 = (
            np.where(left, xn, x2), np.where(left, x1, xn), np.where(left, fn, f2), np.where(left, f1, fn)
        )  # fmt: skip
        width *= PHI
    return np.minimum(f1, f2)


@dataclass(frozen=True)
class Match:
    """The best template's label and score, and every label's best score, best first.

    score: $1: 1 − d / (½·√2·250), in [0, 1]; Protractor: the best cosine similarity, in [−1, 1].
    """

    label: str
    score: float
    ranking: tuple[tuple[str, float], ...]


class Recognizer:
    """Templates prepared once; ``recognize`` compares a candidate against all of them."""

    def __init__(self, templates: Sequence[tuple[str, np.ndarray]], method: str = "dollar") -> None:
        if method not in ("dollar", "protractor"):
            raise ValueError(f"unknown recognizer {method!r} (dollar or protractor)")
        if not templates:
            raise ValueError("no templates")
        self.method = method
        self.labels = [label for label, _ in templates]
        if method == "dollar":
            self.prepared = np.stack([normalize_dollar(p) for _, p in templates])
        else:
            self.prepared = np.stack([vectorize_protractor(p) for _, p in templates])

    def scores(self, points: np.ndarray) -> np.ndarray:
        """(k,) score of the candidate against each template (higher is better)."""
        if self.method == "dollar":
            d = distances_at_best_angle(normalize_dollar(points), self.prepared)
            return 1.0 - d / HALF_DIAGONAL
        v = vectorize_protractor(points)
        t = self.prepared
        a = t @ v
        b = t[:, 0::2] @ v[1::2] - t[:, 1::2] @ v[0::2]
        angle = np.arctan2(b, a)
        return np.clip(a * np.cos(angle) + b * np.sin(angle), -1.0, 1.0)

    def recognize(self, points: np.ndarray) -> Match:
        s = self.scores(np.asarray(points, dtype=np.float64))
        best: dict[str, float] = {}
        for label, score in zip(self.labels, s, strict=True):
            if np.isfinite(score) and score > best.get(label, -np.inf):
                best[label] = float(score)
        if not best:  # a degenerate stroke (no extent after normalising): it matches nothing
            return Match("", 0.0, ())
        ranking = tuple(sorted(best.items(), key=lambda kv: (-kv[1], kv[0])))
        return Match(ranking[0][0], ranking[0][1], ranking)
