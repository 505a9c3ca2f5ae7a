"""A handheld-like camera walk through the room: smooth loop, looking around, small jitter.

Poses are camera-to-room 4×4 matrices in OpenCV axes (x right, y down, z forward), room frame Y-up.
"""

from __future__ import annotations

import numpy as np

from .layout import camera_region

UP = np.array([0.0, 1.0, 0.0])


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = UP) -> np.ndarray:
    """(4, 4) camera-to-world matrix (OpenCV axes) of a camera at ``eye`` looking at ``target``."""
    f = target - eye
    f = f / np.linalg.norm(f)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    d = np.cross(f, r)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = r, d, f, eye
    return pose


def _smooth_noise(rng: np.random.Generator, n: int, knots: int) -> np.ndarray:
    """(n,) smooth noise in about [-1, 1]: random knots, periodic cubic-ish interpolation."""
    values = rng.uniform(-1.0, 1.0, knots)
    x = np.linspace(0.0, knots, n, endpoint=False)
    i0 = np.floor(x).astype(int)
    t = x - i0
    t = t * t * (3 - 2 * t)
    return values[i0 % knots] * (1 - t) + values[(i0 + 1) % knots] * t


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def camera_walk(size: tuple[float, float, float], frames: int, seed: int) -> np.ndarray:
    """(frames, 4, 4) camera-to-room poses: one loop around the room centre, looking across it with sweeps."""
    rng = np.random.default_rng(seed + 7919)
    centre, axes = camera_region(size)
    W, H, D = size
    s = np.linspace(0.0, 2.0 * np.pi, frames, endpoint=False) + rng.uniform(0, 2 * np.pi)
    wobble = 1.0 + 0.25 * _smooth_noise(rng, frames, 7)
    x = centre[0] + axes[0] * wobble * np.cos(s)
    z = centre[1] + axes[1] * wobble * np.sin(s)
    y = 1.6 + 0.1 * _smooth_noise(rng, frames, 5)
    yaw_sweep = 1.2 * _smooth_noise(rng, frames, 9)
    # looking down at the floor and up at the tops of walls and furniture, sweeping several times a loop
    pitch = -0.45 + 0.3 * _smooth_noise(rng, frames, 30)
    poses = np.empty((frames, 4, 4))
    for i in range(frames):
        heading = s[i] + np.pi + yaw_sweep[i]  # across the room, swept left and right
        direction = np.array([np.cos(heading) * np.cos(pitch[i]), np.sin(pitch[i]),
                              np.sin(heading) * np.cos(pitch[i])])  # fmt: skip
        eye = np.array([x[i], y[i], z[i]])
        pose = look_at(eye, eye + direction)
        # Hand jitter: a small random roll/pitch/yaw per frame.
        jitter = _rotation(rng.normal(size=3), float(rng.normal(0.0, 0.004)))
        roll = _rotation(pose[:3, 2], float(0.04 * np.sin(3 * s[i]) + rng.normal(0.0, 0.003)))
        pose[:3, :3] = roll @ jitter @ pose[:3, :3]
        poses[i] = pose
    return poses
