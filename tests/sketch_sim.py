"""Simulated hand-drawn motion strokes (screen pixels, v down), made independently of the built-in templates:
random sizes, proportions, rotation, jitter, corner rounding, point density and drawing direction."""

from __future__ import annotations

import numpy as np


def _smooth(p: np.ndarray, k: int) -> np.ndarray:
    if k <= 1:
        return p
    kernel = np.ones(k) / k
    pad = np.pad(p, ((k, k), (0, 0)), mode="edge")
    out = np.stack([np.convolve(pad[:, i], kernel, mode="same") for i in range(2)], 1)[k:-k]
    out[0], out[-1] = p[0], p[-1]
    return out


def _resample_count(p: np.ndarray, n: int) -> np.ndarray:
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0], np.cumsum(seg)])
    t = np.sort(np.random.default_rng(n).uniform(0, s[-1], n))  # uneven spacing, like a real pointer
    t[0], t[-1] = 0, s[-1]
    return np.stack([np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1])], 1)


def _finish(rng, p: np.ndarray, leftwards: bool, max_rotation_deg: float) -> np.ndarray:
    p = p - p[0]
    if leftwards:
        p[:, 0] *= -1
    a = np.deg2rad(rng.uniform(-max_rotation_deg, max_rotation_deg))
    c, s = np.cos(a), np.sin(a)
    p = p @ np.array([[c, -s], [s, c]]).T
    scale = rng.uniform(0.4, 2.5)
    p = p * scale
    p = _resample_count(p, int(rng.integers(30, 301)))
    # hand tremor: smooth noise of 0.5–2 px; pointers report whole pixels
    tremor = _smooth(rng.normal(0, 1, p.shape), 5)
    p += tremor / max(tremor.std(), 1e-9) * rng.uniform(0.3, 1.5)
    return np.round(p + rng.uniform(100, 900, 2))


def walk(rng) -> np.ndarray:
    length = rng.uniform(150, 400)
    t = np.linspace(0, 1, 50)
    wobble = rng.uniform(0, 0.04) * length * np.sin(np.pi * t * rng.uniform(1, 3))
    return np.stack([t * length, wobble], 1)


def run(rng) -> np.ndarray:
    teeth = int(rng.integers(3, 9))
    widths = rng.uniform(0.7, 1.3, teeth)
    widths *= 300 / widths.sum()
    amp = rng.uniform(0.5, 1.4) * 300 / teeth
    saw = rng.random() < 0.4
    pts, x = [(0.0, 0.0)], 0.0
    for w in widths:
        h = amp * rng.uniform(0.8, 1.2)
        if saw:
            pts += [(x + w, -h), (x + w + rng.uniform(-0.1, 0.1) * w, 0)]
        else:
            pts += [(x + w * rng.uniform(0.4, 0.6), -h), (x + w, 0)]
        x += w
    p = np.array(pts)
    dense = np.concatenate(
        [np.linspace(a, b, 12, endpoint=False) for a, b in zip(p[:-1], p[1:], strict=True)] + [p[-1:]]
    )
    return _smooth(dense, int(rng.integers(1, 4)))


def jump(rng) -> np.ndarray:
    width, height = 300.0, 300.0 * rng.uniform(0.32, 1.0)  # flatter arcs are near-straight: walks
    peak = rng.uniform(0.35, 0.65)
    t = np.linspace(0, 1, 80)
    # quadratic Bézier-ish: control point above the peak
    ctrl = np.array([peak * width, -2 * height])
    p0, p2 = np.array([0.0, 0.0]), np.array([width, rng.uniform(-0.1, 0.1) * width])
    return (1 - t)[:, None] ** 2 * p0 + 2 * ((1 - t) * t)[:, None] * ctrl + (t**2)[:, None] * p2


def flip(rng, kind: str) -> np.ndarray:
    arc = jump(rng)
    k = int(len(arc) * rng.uniform(0.4, 0.6))
    top = arc[k]
    r = 300 * rng.uniform(0.07, 0.18)
    aspect = rng.uniform(0.8, 1.8)
    theta = np.linspace(0, 2 * np.pi * rng.uniform(0.95, 1.08), 50)
    sign = 1 if kind == "frontflip" else -1  # frontflip: loop below the path, clockwise on screen
    ring = np.stack([top[0] + r * np.sin(theta), top[1] + sign * aspect * r * (1 - np.cos(theta))], 1)
    tail = arc[k + 1 :] + (ring[-1] - top)
    return np.vstack([arc[: k + 1], ring[1:], tail])


MAKERS = {"walk": walk, "run": run, "jump": jump,
          "frontflip": lambda r: flip(r, "frontflip"), "backflip": lambda r: flip(r, "backflip")}  # fmt: skip


def stroke(rng, motion: str, leftwards: bool, max_rotation_deg: float = 15.0) -> np.ndarray:
    """One simulated stroke of ``motion`` drawn rightwards or leftwards."""
    return _finish(rng, MAKERS[motion](rng), leftwards, max_rotation_deg)


def scribble(rng) -> np.ndarray:
    """Not a motion: a circle, a spiral, a square, a figure eight or a random walk."""
    kind = rng.integers(5)
    t = np.linspace(0, 2 * np.pi, 120)
    if kind == 0:
        p = np.stack([np.cos(t), np.sin(t)], 1) * 100
    elif kind == 1:
        p = np.stack([t * np.cos(2 * t), t * np.sin(2 * t)], 1) * 20
    elif kind == 2:
        p = np.array([[0, 0], [100, 0], [100, 100], [0, 100], [0, 2]], float)
        p = np.concatenate([np.linspace(a, b, 30) for a, b in zip(p[:-1], p[1:], strict=True)])
    elif kind == 3:
        p = np.stack([np.sin(t), np.sin(t) * np.cos(t)], 1) * 120
    else:
        p = np.cumsum(rng.normal(0, 10, (120, 2)), axis=0)
    return _finish(rng, p, False, 180)
