"""Gravity from the planes: the up axis, the floor, and the rigid map from the scan's pose frame to the stage.

The stage is Y-up, metres, with the floor at y = 0, the dominant wall direction along X and the room centred
on the origin in X and Z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import UsdanimError
from ..geometry import TriMesh
from .planes import Plane, PlaneSegmentation

HORIZONTAL_DEG = 10.0
CLOSE = 0.6  # proposals scoring at least this share of the best are told apart by the cameras


@dataclass
class Alignment:
    """scan_to_stage: (4, 4) rigid, p_stage = M · [p_scan, 1]. up_scan: (3,) the up axis in the scan frame.
    floor_height_scan: up_scan · p of the floor in the scan frame. floor_found: False when no floor plane."""

    scan_to_stage: np.ndarray
    up_scan: np.ndarray
    floor_height_scan: float
    floor_found: bool


def estimate_up(planes: list[Plane], camera_poses: np.ndarray, min_area: float = 0.15) -> np.ndarray:
    """(3,) unit up vector in the scan frame.

    Each large plane proposes its normal as the vertical; a proposal is scored by the area of planes parallel
    (horizontal surfaces) plus half that of planes perpendicular (walls) to it. Of the proposals scoring within
    ``CLOSE`` of the best, the one most along the cameras' mean up axis (−y in OpenCV) wins, and is refined by
    least squares over its parallel and perpendicular planes; its sign makes the cameras' up axes point up on
    average, as a handheld scan holds the camera upright.
    """
    big = [p for p in planes if p.area >= min_area] or planes
    if not big:
        raise UsdanimError("no planar surface found to estimate gravity from")
    normals = np.array([p.normal for p in big])
    areas = np.array([p.area for p in big])
    dots = np.abs(normals @ normals.T)  # (candidate, plane)
    parallel, perpendicular = dots > np.cos(np.deg2rad(HORIZONTAL_DEG)), dots < np.sin(np.deg2rad(HORIZONTAL_DEG))
    scores = parallel @ areas + 0.5 * (perpendicular @ areas)
    # A room's three axes can score alike (walls seen up high outweigh a floor half hidden by furniture): among
    # the axes scoring within CLOSE of the best, the one the cameras' up axes lean along, as a handheld scan holds
    # the camera upright (a loop pitched 10-45 degrees down: about 0.9 on up, 0-0.5 on a horizontal axis).
    camera_up = -camera_poses[:, :3, 1]  # OpenCV y is down
    lean = np.abs(normals @ camera_up.mean(axis=0))
    close = scores >= CLOSE * scores.max()
    best = np.flatnonzero(close)[np.argmax(lean[close])]
    par, perp = parallel[best], perpendicular[best]
    matrix = np.zeros((3, 3))
    for nrm, area in zip(normals[perp], areas[perp], strict=True):
        matrix += 0.5 * area * np.outer(nrm, nrm)  # a wall pins one degree of freedom of up; weigh it half
    for nrm, area in zip(normals[par], areas[par], strict=True):
        matrix += area * (np.eye(3) - np.outer(nrm, nrm))
    _, vecs = np.linalg.eigh(matrix)
    up = vecs[:, 0]
    if np.sum(camera_up @ up) < 0:
        up = -up
    return up / np.linalg.norm(up)


def _rotation_to_y(up: np.ndarray) -> np.ndarray:
    """(3, 3) rotation taking ``up`` to +Y (shortest arc)."""
    y = np.array([0.0, 1.0, 0.0])
    v = np.cross(up, y)
    s, c = np.linalg.norm(v), float(up @ y)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]]) / s
    angle = np.arctan2(s, c)
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def align(mesh: TriMesh, seg: PlaneSegmentation, camera_poses: np.ndarray) -> Alignment:
    """Up axis, floor and stage transform of a scan mesh (scan frame) and its camera poses (n, 4, 4)."""
    up = estimate_up(seg.planes, camera_poses)
    cos_h = np.cos(np.deg2rad(HORIZONTAL_DEG))
    camera_heights = camera_poses[:, :3, 3] @ up
    upward = [p for p in seg.planes if p.normal @ up > cos_h]
    floor_found = False
    floor_height = float(np.percentile(mesh.vertices @ up, 1.0)) if len(mesh.vertices) else 0.0
    if upward:
        largest = max(p.area for p in upward)
        below = np.median(camera_heights) - 0.3
        candidates = [p for p in upward if p.area >= max(0.25, 0.1 * largest) and p.centroid @ up < below]
        if candidates:
            lowest = min(candidates, key=lambda p: p.centroid @ up)
            h0 = float(lowest.centroid @ up)
            # all upward planes at the floor's height form the floor; their area-weighted height refines it
            same = [p for p in upward if abs(p.centroid @ up - h0) < 0.04]
            floor_height = float(sum(p.area * (p.centroid @ up) for p in same) / sum(p.area for p in same))
            floor_found = True
    r = _rotation_to_y(up)
    # Yaw: the dominant vertical-plane direction (mod 90°) along X.
    vertical = [p for p in seg.planes if abs(p.normal @ up) < np.sin(np.deg2rad(HORIZONTAL_DEG))]
    if vertical:
        angles = np.array([np.arctan2(*(r @ p.normal)[[2, 0]]) for p in vertical])
        weights = np.array([p.area for p in vertical])
        vec = np.sum(weights[:, None] * np.stack([np.cos(4 * angles), np.sin(4 * angles)], 1), axis=0)
        yaw = np.arctan2(vec[1], vec[0]) / 4.0
        c, s = np.cos(yaw), np.sin(yaw)
        # rotate about Y by -yaw so that that direction maps onto +X
        r = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) @ r
    m = np.eye(4)
    m[:3, :3] = r
    rotated = mesh.vertices @ r.T
    lo, hi = np.percentile(rotated, 0.5, axis=0), np.percentile(rotated, 99.5, axis=0)
    m[:3, 3] = [-(lo[0] + hi[0]) / 2, -floor_height, -(lo[2] + hi[2]) / 2]
    return Alignment(m, up, floor_height, floor_found)
