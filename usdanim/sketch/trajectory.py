"""3D paths from strokes: ray casting onto the scene, in-air paths on a vertical plane, gravity timing.

Stage frame: Y-up, metres. Ground motions (walk, run, climb) cast every resampled stroke point (run: midpoint
smoothing and Douglas–Peucker first); in-air motions cast the end points only and project the other points onto
the vertical plane through them (n = up × (p1 − p2) / |…|, λ = (p1·n − r_o·n) / (r_d·n)). Jumps: ascent and
descent take t = sqrt(h / h_max) · t_max frames (t_max = 25, h_max = 2.5 m) with heights h = ½ g t².
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import UsdanimError
from ..geometry import TriMesh
from ..open3d_lib import open3d
from ..reconstruction.raycast import raycasting_scene
from .dollar import resample
from .strokes import Camera

T_MAX = 25
H_MAX = 2.5
CLIMB_RISE = 0.1
FACE_BAND = 0.15  # m: a climb's points within this of the face it climbs, along the face's normal
UP = np.array([0.0, 1.0, 0.0])


class MissError(UsdanimError, ValueError):
    """A stroke that does not land on the scene."""


class SceneRays:
    """Ray casting against the scene's meshes (scan mesh and collision proxies), stage frame."""

    def __init__(self, meshes: list[TriMesh]) -> None:
        self._o3d = open3d()
        self.scene = raycasting_scene(meshes)

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Hit points (n, 3), unit normals facing the ray (n, 3) and a hit mask (n,) for rays (n, 3) + (n, 3)."""
        rays = np.hstack([origins, directions]).astype(np.float32)
        result = self.scene.cast_rays(self._o3d.core.Tensor(rays))
        t = result["t_hit"].numpy()
        hit = np.isfinite(t)
        points = origins + directions * np.where(hit, t, 0)[:, None]
        normals = result["primitive_normals"].numpy().astype(np.float64)
        flip = np.einsum("ij,ij->i", normals, directions) > 0
        normals[flip] *= -1
        return points, normals, hit


def midpoint_smooth(points: np.ndarray) -> np.ndarray:
    """Midpoints of consecutive points, end points kept: a zigzag's teeth fold toward its centre line."""
    mids = (points[1:] + points[:-1]) / 2
    return np.vstack([points[:1], mids, points[-1:]])


def douglas_peucker(points: np.ndarray, epsilon: float) -> np.ndarray:
    """Polyline simplification keeping points farther than ``epsilon`` from the simplified line."""
    if len(points) < 3:
        return points
    a, b = points[0], points[-1]
    ab = b - a
    n = np.linalg.norm(ab)
    rel = points - a
    d = np.abs(ab[0] * rel[:, 1] - ab[1] * rel[:, 0]) / n if n > 1e-12 else np.linalg.norm(rel, axis=1)
    k = int(np.argmax(d))
    if d[k] <= epsilon:
        return np.vstack([a, b])
    return np.vstack([douglas_peucker(points[: k + 1], epsilon)[:-1], douglas_peucker(points[k:], epsilon)])


def run_centre_line(points: np.ndarray) -> np.ndarray:
    """The path a run stroke stands for: Douglas–Peucker finds the zigzag's corners, the midpoints of the edges
    between corners lie on the centre line (twice, to even out uneven teeth), the end points are kept."""
    p = resample(points, 128)
    size = np.linalg.norm(p.max(axis=0) - p.min(axis=0))
    corners = douglas_peucker(p, 0.03 * size)
    centre = midpoint_smooth(midpoint_smooth(corners))
    return douglas_peucker(centre, 0.01 * size)


@dataclass
class Trajectory:
    """motion: after climb detection. path: (n, 3) stage points (ground: on the surface; in air: the body's
    ground point per frame, take-off to landing). ascent: frames up to the apex (in air). wall_normal: climb.
    apex_height: sketched apex above take-off (in air). top: a climb's top, the height of the surface found behind
    its face's highest point (None: none found; the path's top serves); top_depth: how far that surface runs
    back from the face (m)."""

    motion: str
    path: np.ndarray
    ascent: int = 0
    wall_normal: np.ndarray | None = None
    apex_height: float = 0.0
    top: float | None = None
    top_depth: float = 0.0


def top_behind(rays: SceneRays, point: np.ndarray, wall: np.ndarray, reach: float = 0.5) -> tuple[float | None, float]:
    """(height, depth) of the surface behind a face (``wall`` out of it) at ``point``, its top: cast down from
    ``reach`` m above, 10 cm in, then every 5 cm further back while the surface stays within 6 cm below to
    25 cm above that height (up to 1.5 m). Height None when nothing is there within ``reach`` above or 5 cm
    below the point."""
    steps = np.arange(0.1, 1.51, 0.05)
    origins = point - wall * steps[:, None] + [0.0, reach, 0.0]
    hit_points, _, hit = rays.cast(origins, np.tile([0.0, -1.0, 0.0], (len(steps), 1)))
    if not hit[0] or not (point[1] - 0.05 <= hit_points[0, 1] <= point[1] + reach):
        return None, 0.0
    height = float(hit_points[0, 1])
    rel = hit_points[:, 1] - height
    level = hit & (rel > -0.06) & (rel < 0.25)  # still a top to stand on (a mattress, a cushion, scan noise)
    run = int(np.argmin(level)) if not level.all() else len(level)
    return height, float(steps[run - 1])


def _cast_points(rays: SceneRays, camera: Camera, uv: np.ndarray, name: str):
    origin, dirs = camera.rays(uv)
    points, normals, hit = rays.cast(np.repeat(origin[None], len(uv), 0), dirs)
    if not hit.any():
        raise MissError(f"{name}: misses the scene (no point of it lands on a surface)")
    return points, normals, hit


def ground_path(rays: SceneRays, camera: Camera, uv: np.ndarray, motion: str, name: str) -> Trajectory:
    """Walk / run / climb path on the surfaces under the stroke."""
    pts2d = run_centre_line(uv) if motion == "run" else resample(uv, 64)
    if motion == "run":
        pts2d = resample(pts2d, 64)
    points, normals, hit = _cast_points(rays, camera, pts2d, name)
    points, normals = points[hit], normals[hit]
    if len(points) < 2:
        raise MissError(f"{name}: only one point of it lands on a surface")
    rise = points[-1, 1] - points[0, 1]
    if motion in ("walk", "climb") and (abs(rise) > CLIMB_RISE or motion == "climb"):
        vertical = np.abs(normals[:, 1]) < 0.5
        if vertical.sum() >= 2 or motion == "climb":
            wall = normals[vertical].mean(axis=0) if vertical.any() else normals.mean(axis=0)
            wall[1] = 0.0
            wall /= max(np.linalg.norm(wall), 1e-9)
            # keep the points on the face being climbed, the vertical face most of the stroke lands on (rays that
            # slip onto other surfaces would zigzag; the stroke's foot may land on something standing before it)
            offsets = points @ wall
            vertical_offsets = offsets[vertical] if vertical.any() else offsets
            support = (np.abs(vertical_offsets[:, None] - vertical_offsets[None]) < FACE_BAND).sum(axis=1)
            face = vertical_offsets[int(np.argmax(support))]
            on_face = vertical & (np.abs(offsets - face) < FACE_BAND)
            path = points[on_face] if on_face.sum() >= 2 else points
            path = path[np.argsort(path[:, 1], kind="stable")]
            top, depth = top_behind(rays, path[-1], wall)
            return Trajectory("climb", path, wall_normal=wall, top=top, top_depth=depth)
    return Trajectory(motion, points)


def in_air_path(rays: SceneRays, camera: Camera, uv: np.ndarray, motion: str, name: str) -> Trajectory:
    """Jump / flip trajectory: end points cast onto the scene, the rest projected onto their vertical plane."""
    ends, _, hit = _cast_points(rays, camera, uv[[0, -1]], name)
    if not hit.all():
        which = "start" if not hit[0] else "end"
        raise MissError(f"{name}: its {which} point misses the scene (take-off and landing must be on a surface)")
    p1, p2 = ends
    horizontal = p2 - p1
    horizontal[1] = 0.0
    if np.linalg.norm(horizontal) < 1e-3:
        raise MissError(f"{name}: take-off and landing are the same spot; draw the arc from one place to another")
    n = np.cross(UP, p1 - p2)
    n /= np.linalg.norm(n)
    origin, dirs = camera.rays(resample(uv, 64))
    denom = dirs @ n
    lam = (p1 @ n - origin @ n) / np.where(np.abs(denom) < 1e-9, np.nan, denom)
    projected = origin + dirs * lam[:, None]
    projected = projected[np.isfinite(projected).all(axis=1) & (lam > 0)]
    apex = float(max(projected[:, 1].max(), p1[1], p2[1]))
    h_up, h_down = apex - p1[1], apex - p2[1]
    ascent = max(2, int(round(np.sqrt(max(h_up, 0.0) / H_MAX) * T_MAX)))
    descent = max(2, int(round(np.sqrt(max(h_down, 0.0) / H_MAX) * T_MAX)))
    # heights: fall ½ g t² from the apex, g chosen per side so that the side takes its frame count
    t_up = np.arange(ascent + 1)
    y_up = apex - h_up * ((ascent - t_up) / ascent) ** 2
    t_down = np.arange(1, descent + 1)
    y_down = apex - h_down * (t_down / descent) ** 2
    heights = np.concatenate([y_up, y_down])
    direction = p2 - p1
    direction[1] = 0.0
    if motion == "jump":
        # the report: each height takes the sketch point of closest height on its side of the apex
        k_apex = int(np.argmax(projected[:, 1]))
        rising, falling = projected[: k_apex + 1], projected[k_apex:]
        xs = []
        for i, y in enumerate(heights):
            side = rising if i <= ascent else falling
            xs.append(side[int(np.argmin(np.abs(side[:, 1] - y)))])
        xs = np.array(xs)
        xs[0], xs[-1] = p1, p2
        ground = xs.copy()
    else:  # flips: evenly along the ground direction
        u = np.linspace(0.0, 1.0, len(heights))
        ground = p1 + np.outer(u, direction)
    ground[:, 1] = heights
    ground[0], ground[-1] = p1, p2
    return Trajectory(motion, ground, ascent=ascent, apex_height=h_up)
