"""The built-in motion templates, generated: run zigzags, jump arcs, front and back flips (arc + loop).

Shapes are in screen pixels (v down), drawn moving right; a stroke moving left is mirrored before it is
recognised. Front flip: near the top of the arc a loop that turns clockwise on screen and hangs inside the arc.
Back flip: a loop that turns counter-clockwise and rises above the arc, like a cursive "l".

``python -m usdanim.sketch.template_shapes`` rewrites ``usdanim/data/templates``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .gesture_xml import write_gesture

WIDTH = 300.0


def run_zigzag(teeth: int, amplitude: float, saw: bool = False, slope: float = 0.0) -> np.ndarray:
    """A zigzag of ``teeth`` teeth along +u of height ``amplitude`` × tooth width; ``saw``: vertical back edges."""
    w = WIDTH / teeth
    pts = [(0.0, 0.0)]
    for k in range(teeth):
        x0 = k * w
        if saw:
            pts += [(x0 + w, -amplitude * w), (x0 + w, 0.0)]
        else:
            pts += [(x0 + w / 2, -amplitude * w), (x0 + w, 0.0)]
    p = np.array(pts)
    p[:, 1] += slope * p[:, 0]
    return _densify(p)


def jump_arc(height: float, peak: float = 0.5, samples: int = 48) -> np.ndarray:
    """One ∩ arc from (0, 0) to (WIDTH, 0), apex ``height`` × WIDTH above, at ``peak`` of the way."""
    t = np.linspace(0.0, 1.0, samples)
    # two half-parabolas meeting at the apex
    x = t * WIDTH
    left = t <= peak
    y = np.where(left, 1 - ((t - peak) / peak) ** 2, 1 - ((t - peak) / (1 - peak)) ** 2)
    return np.stack([x, -height * WIDTH * y], 1)


def flip(kind: str, height: float, loop: float, aspect: float = 1.0, at: float = 0.5, samples: int = 96) -> np.ndarray:
    """Arc of apex ``height`` × WIDTH with one loop of radius ``loop`` × WIDTH at ``at`` of the arc.

    kind ``frontflip``: clockwise loop below the arc's path (inside); ``backflip``: counter-clockwise above it.
    ``aspect`` stretches the loop vertically.
    """
    arc = jump_arc(height, 0.5, samples)
    k = int(at * (samples - 1))
    top = arc[k]
    r = loop * WIDTH
    theta = np.linspace(0.0, 2 * np.pi, 40)
    if kind == "frontflip":  # centre below: top → right → bottom → left → top (clockwise with v down)
        ring = np.stack([top[0] + r * np.sin(theta), top[1] + aspect * r * (1 - np.cos(theta))], 1)
    elif kind == "backflip":  # centre above: bottom → right → top → left → bottom (counter-clockwise)
        ring = np.stack([top[0] + r * np.sin(theta), top[1] - aspect * r * (1 - np.cos(theta))], 1)
    else:
        raise ValueError(kind)
    return np.vstack([arc[: k + 1], ring[1:], arc[k + 1 :]])


def _densify(p: np.ndarray, step: float = 6.0) -> np.ndarray:
    out = [p[0]]
    for a, b in zip(p[:-1], p[1:], strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        out += [a + (b - a) * (i / n) for i in range(1, n + 1)]
    return np.array(out)


def builtin_templates() -> list[tuple[str, np.ndarray]]:
    """(name, points) of every built-in template, several variants per motion."""
    out: list[tuple[str, np.ndarray]] = []

    def add(label: str, pts: np.ndarray) -> None:
        n = sum(1 for name, _ in out if name.startswith(label + "-")) + 1
        out.append((f"{label}-{n:02d}", pts))

    zigzags = [(3, 1.0, False), (4, 0.8, False), (5, 1.2, False), (6, 0.9, False), (8, 1.0, False),
               (4, 1.0, True), (6, 1.2, True), (3, 0.6, False), (5, 0.6, True), (7, 0.8, False)]  # fmt: skip
    for teeth, amp, saw in zigzags:
        add("run", run_zigzag(teeth, amp, saw))
    for teeth, amp, saw in zigzags[::3]:  # some people draw the teeth below the line
        add("run", run_zigzag(teeth, amp, saw) * np.array([1.0, -1.0]))
    for h, peak in [(0.3, 0.5), (0.5, 0.5), (0.8, 0.5), (0.45, 0.35), (0.45, 0.65), (0.3, 0.4), (1.1, 0.5),
                    (0.6, 0.4), (0.6, 0.6), (0.35, 0.45), (1.0, 0.45)]:  # fmt: skip
        add("jump", jump_arc(h, peak))
    for kind in ("frontflip", "backflip"):
        for h, loop, aspect, at in [(0.45, 0.10, 1.0, 0.5), (0.6, 0.14, 1.0, 0.5), (0.35, 0.08, 1.3, 0.5),
                                    (0.5, 0.12, 1.6, 0.45), (0.5, 0.12, 1.0, 0.55), (0.8, 0.16, 1.2, 0.5),
                                    (0.4, 0.18, 0.9, 0.5), (0.55, 0.09, 2.0, 0.5), (0.3, 0.12, 1.0, 0.4),
                                    (0.7, 0.10, 1.4, 0.6), (1.0, 0.12, 1.2, 0.5), (1.0, 0.15, 1.0, 0.42)]:  # fmt: skip
            add(kind, flip(kind, h, loop, aspect, at))
    return out


def write_builtin(folder: str | Path) -> list[Path]:
    folder = Path(folder)
    paths = []
    for name, pts in builtin_templates():
        path = folder / f"{name}.xml"
        write_gesture(path, name, pts, None, Subject="usdanim", Speed="generated", AppName="usdanim")
        paths.append(path)
    return paths


if __name__ == "__main__":
    target = Path(__file__).resolve().parents[1] / "data" / "templates"
    for p in target.glob("*.xml"):
        p.unlink()
    print(f"wrote {len(write_builtin(target))} templates to {target}")
