"""Example strokes for the demo: all six motions drawn over a built stage, from a camera in a room corner.

The strokes are made the way a user would draw them on screen: a straight walk, a zigzag run along a line, a
climb up a wall, and arcs (with a loop for the flips) whose 3D shape is projected to the screen. Points are
chosen by casting rays, so that every stroke lands on the floor or a wall of this particular stage.
"""

from __future__ import annotations

import numpy as np

from ..sketch.strokes import Camera, Stroke, StrokeSet
from ..sketch.trajectory import SceneRays, top_behind

WIDTH, HEIGHT = 1280, 720


def corner_camera(floor_lo: np.ndarray, floor_hi: np.ndarray) -> Camera:
    """A camera 2.4 m up in the floor's (x, z) corner, looking at the floor's centre."""
    eye = np.array([floor_lo[0] + 0.25, 2.4, floor_lo[1] + 0.25])
    target = np.array([(floor_lo[0] + floor_hi[0]) / 2, 0.2, (floor_lo[1] + floor_hi[1]) / 2])
    f = target - eye
    f /= np.linalg.norm(f)
    r = np.cross(f, [0.0, 1.0, 0.0])
    r /= np.linalg.norm(r)
    d = np.cross(f, r)
    c = np.eye(4)
    c[:3, 0], c[:3, 1], c[:3, 2], c[:3, 3] = r, d, f, eye
    k = np.array([[700.0, 0.0, WIDTH / 2], [0.0, 700.0, HEIGHT / 2], [0.0, 0.0, 1.0]])
    return Camera(k, c, (WIDTH, HEIGHT))


def project(camera: Camera, points: np.ndarray) -> np.ndarray:
    w2c = np.linalg.inv(camera.camera_to_world)
    p = points @ w2c[:3, :3].T + w2c[:3, 3]
    return np.stack(
        [camera.K[0, 0] * p[:, 0] / p[:, 2] + camera.K[0, 2], camera.K[1, 1] * p[:, 1] / p[:, 2] + camera.K[1, 2]], 1
    )


class _Caster:
    def __init__(self, rays: SceneRays, camera: Camera) -> None:
        self.rays, self.camera = rays, camera

    def hit(self, uv: np.ndarray):
        o, d = self.camera.rays(np.atleast_2d(uv))
        return self.rays.cast(np.repeat(o[None], len(d), 0), d)

    def on_floor(self, uv: np.ndarray, headroom: float = 0.0) -> bool:
        """Every screen point's ray lands on the floor, with nothing above it lower than ``headroom`` (m): the
        floor seen between a chair's legs is no place to walk."""
        p, n, ok = self.hit(uv)
        if not (np.all(ok) and np.all(np.abs(p[:, 1]) < 0.06) and np.all(n[:, 1] > 0.9)):
            return False
        if headroom <= 0.0:
            return True
        up = np.tile([0.0, 1.0, 0.0], (len(p), 1))
        roof, _, blocked = self.rays.cast(p + [0.0, 0.1, 0.0], up)  # above the floor mesh's noise
        return not np.any(blocked & (roof[:, 1] < headroom))


def _line(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[:, None]
    return a + (b - a) * t


def _zigzag(a: np.ndarray, b: np.ndarray, teeth: int) -> np.ndarray:
    d = b - a
    normal = np.array([-d[1], d[0]]) / np.linalg.norm(d)
    if normal[1] < 0:  # teeth point up the screen, whichever way the stroke goes
        normal = -normal
    amp = 0.9 * np.linalg.norm(d) / teeth
    pts = [a]
    for k in range(teeth):
        pts.append(a + d * (k + 0.5) / teeth - normal * amp)
        pts.append(a + d * (k + 1) / teeth)
    return np.concatenate([_line(p, q, 8)[:-1] for p, q in zip(pts[:-1], pts[1:], strict=True)] + [b[None]])


def _arc3d(a: np.ndarray, b: np.ndarray, apex: float, n: int = 60) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[:, None]
    p = a + (b - a) * t
    p[:, 1] += apex * 4 * t[:, 0] * (1 - t[:, 0])
    return p


def _with_loop(uv: np.ndarray, kind: str) -> np.ndarray:
    """Add a loop near the top of a screen arc: front flip clockwise inside the arc (moving right), back flip
    counter-clockwise above it; mirrored when the stroke moves left."""
    k = int(np.argmin(uv[:, 1]))
    top = uv[k]
    r = 0.12 * np.linalg.norm(uv[-1] - uv[0])
    rightwards = uv[-1, 0] >= uv[0, 0]
    theta = np.linspace(0, 2 * np.pi, 40)
    sx = 1.0 if rightwards else -1.0
    if kind == "frontflip":
        ring = np.stack([top[0] + sx * r * np.sin(theta), top[1] + r * (1 - np.cos(theta))], 1)
    else:
        ring = np.stack([top[0] + sx * r * np.sin(theta), top[1] - 1.3 * r * (1 - np.cos(theta))], 1)
    return np.vstack([uv[: k + 1], ring[1:], uv[k + 1 :]])


def _face_column(cast: _Caster, u: float, height: int):
    """The column of pixels at ``u``: (pixels (90, 2), hits, normals, the foot of a face near the floor and the
    last pixel up the same face), or None."""
    column = np.stack([np.full(90, u), np.linspace(height - 40, 40, 90)], 1)
    p, n, ok = cast.hit(column)
    wall = ok & (np.abs(n[:, 1]) < 0.2)
    if wall.sum() < 8:
        return None
    idx = np.nonzero(wall)[0]
    low = idx[np.argmin(p[idx, 1])]
    if p[low, 1] > 0.3:
        return None
    k = low  # up the face from its foot while the hits stay on it
    while k + 1 < len(column) and wall[k + 1] and abs((p[k + 1] - p[low]) @ n[low]) < 0.05:
        k += 1
    return column, p, n, idx, low, k


def _climb_stroke(cast: _Caster, rng: np.random.Generator, width: int, height: int) -> np.ndarray:
    """A straight stroke up a face the camera looks at: up to the top edge of something with a top to stand on
    (0.4-1.2 m up) where the view shows one, else 0.8-1.5 m up a wall."""
    for _ in range(300):
        found = _face_column(cast, rng.uniform(60, width - 60), height)
        if found is None:
            continue
        column, p, n, _, low, k = found
        normal = n[low] * [1.0, 0.0, 1.0]
        top, depth = top_behind(cast.rays, p[k], normal / max(np.linalg.norm(normal), 1e-9))
        if top is not None and depth >= 0.35 and abs(top - p[k, 1]) < 0.1 and 0.4 < top - p[low, 1] < 1.2:
            return _line(column[low], column[k], 40)
    for _ in range(400):
        found = _face_column(cast, rng.uniform(300, width - 300), height)
        if found is None:
            continue
        column, p, _, idx, low, _ = found
        high = idx[(p[idx, 1] > p[low, 1] + 0.8) & (p[idx, 1] < p[low, 1] + 1.5)]
        if len(high):
            return _line(column[low], column[high[0]], 40)
    raise ValueError("no wall in view for the demo climb stroke")


def demo_strokes(rays: SceneRays, floor_lo: np.ndarray, floor_hi: np.ndarray, seed: int = 0,
                 camera: Camera | None = None) -> StrokeSet:  # fmt: skip
    """Six strokes (walk, run, jump, front flip, back flip, climb) that land on this stage, drawn from ``camera``
    (default: ``corner_camera``). ``ValueError`` when that view shows too little free floor or no wall."""
    rng = np.random.default_rng(seed)
    camera = camera or corner_camera(floor_lo, floor_hi)
    WIDTH, HEIGHT = camera.image_size  # noqa: N806
    cast = _Caster(rays, camera)
    strokes: list[np.ndarray] = []

    def floor_point_near(centre: np.ndarray, radius: float) -> np.ndarray | None:
        for _ in range(400):
            p = centre + np.array([rng.uniform(-radius, radius), 0.0, rng.uniform(-radius, radius)])
            uv = project(camera, p[None])[0]
            if 40 < uv[0] < WIDTH - 40 and 40 < uv[1] < HEIGHT - 40 and cast.on_floor(uv):
                hit = cast.hit(uv)[0][0]
                if np.linalg.norm(hit - p) < 0.05:
                    return p
        return None

    mid = np.array([(floor_lo[0] + floor_hi[0]) / 2, 0.0, (floor_lo[1] + floor_hi[1]) / 2])
    start = floor_point_near(mid, 1.0)
    if start is None:
        raise ValueError("no visible free floor for the demo strokes")

    def next_floor(a: np.ndarray, lo: float, hi: float, drawn, headroom: float) -> np.ndarray:
        """A floor point b at lo..hi m from a such that the stroke ``drawn(ua, ub)`` lands on free floor."""
        for _ in range(600):
            ang = rng.uniform(0, 2 * np.pi)
            b = a + np.array([np.cos(ang), 0.0, np.sin(ang)]) * rng.uniform(lo, hi)
            ua, ub = project(camera, np.vstack([a, b]))
            du, dv = abs(ub[0] - ua[0]), abs(ub[1] - ua[1])
            if not (40 < ub[0] < WIDTH - 40 and 60 < ub[1] < HEIGHT - 40) or du < 140 or du < 1.5 * dv:
                continue  # drawn across the screen, as a person sketches a motion
            if cast.on_floor(drawn(ua, ub), headroom) and np.linalg.norm(cast.hit(ub)[0][0] - b) < 0.05:
                return b
        raise ValueError("no free floor path for the demo strokes")

    def ends(ua: np.ndarray, ub: np.ndarray) -> np.ndarray:  # in-air motions touch the floor at their ends
        return _line(ua, ub, 3)

    a = start
    b = next_floor(a, 1.2, 1.8, lambda ua, ub: _line(ua, ub, 12), 1.9)
    strokes.append(_line(*project(camera, np.vstack([a, b])), 60))  # walk
    a, b = b, next_floor(b, 1.6, 2.4, lambda ua, ub: _zigzag(ua, ub, 5)[::4], 1.9)
    strokes.append(_zigzag(*project(camera, np.vstack([a, b])), 5))  # run
    for motion, apex in (("jump", 0.7), ("frontflip", 1.0), ("backflip", 1.0)):
        a, b = b, next_floor(b, 1.3, 2.0, ends, 0.0)
        uv = project(camera, _arc3d(a, b, apex))
        strokes.append(uv if motion == "jump" else _with_loop(uv, motion))
    strokes.append(_climb_stroke(cast, rng, WIDTH, HEIGHT))
    out = []
    for i, uv in enumerate(strokes):
        times = np.linspace(0.0, 900.0 + 150 * i, len(uv))
        out.append(Stroke(i, np.round(uv, 2), np.round(times, 1), camera))
    return StrokeSet((WIDTH, HEIGHT), camera, tuple(out))
