"""What composition needs to know of a clip on the avatar's skeleton, found once at import.

Every clip: the ground (the level the planted feet stand on) and per frame which foot is planted (its sole
within ``CONTACT_HEIGHT`` of the ground and moving slower than ``CONTACT_SPEED``). A cycle (walk, run, climb):
the best loop (the pair of frames, one full cycle apart, whose poses match best), its stride (root travel over
the loop) and speed. An in-air clip (jump, flips): take-off, apex and landing frames, the state boundaries
(anticipate, launch, ascent, descent, landing, follow-through) and the apex height of the hips above take-off.
Units: metres, seconds, frames of the clip's own rate. Frame: the avatar's, Y-up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ..skeleton import ANKLE_HEIGHT, Skeleton
from .capture import posed

CONTACT_HEIGHT = 0.05
CONTACT_SPEED = 0.6
ON_GROUND = 0.015  # a heel or toe this close to the ground is on it, however the capture lets it skate
TOE_HEIGHT = 0.02  # the avatar's toe joint above its sole in the rest pose
MAX_HOLD = 0.7  # seconds of anticipation / follow-through kept around a flight


@dataclass
class Analysis:
    """ground: height of the ground (m); contacts (F, 2) bool left/right planted; for cycles loop = (a, b)
    frames (b one cycle after a), stride (m), speed (m/s), direction (3,) unit travel direction; for in-air
    clips states: name → (first, last) frame, apex_height (m above take-off hips), flight (take-off frame,
    apex frame, landing frame)."""

    ground: float
    contacts: np.ndarray
    loop: tuple[int, int] | None = None
    stride: float = 0.0
    speed: float = 0.0
    direction: np.ndarray | None = None
    states: dict[str, tuple[int, int]] | None = None
    apex_height: float = 0.0
    flight: tuple[int, int, int] | None = None


def foot_points(skel: Skeleton, root: np.ndarray, local: np.ndarray) -> np.ndarray:
    """(F, 2, 2, 3) per frame, per foot (left, right), the heel (sole under the ankle) and the toe (sole under
    the toe joint)."""
    _, pos = posed(skel.parents, skel.offsets, root, local)
    out = np.zeros((len(root), 2, 2, 3))
    for k, side in enumerate(("Left", "Right")):
        out[:, k, 0] = pos[:, skel.index(f"{side}Foot")] - [0.0, ANKLE_HEIGHT, 0.0]
        out[:, k, 1] = pos[:, skel.index(f"{side}ToeBase")] - [0.0, TOE_HEIGHT, 0.0]
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) of each run of True."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def planted_points(points: np.ndarray, fps: float, ground: np.ndarray | float, on_ground: bool = True) -> np.ndarray:
    """(F, 2, 2) which heel / toe points (F, 2, 2, 3) are planted: within CONTACT_HEIGHT of ``ground`` (a
    height, or (F, 2) per foot) and slower than CONTACT_SPEED, or (``on_ground``) within ON_GROUND of it."""
    vel = np.gradient(points, axis=0) * fps
    speed = np.linalg.norm(vel, axis=-1)
    level = np.asarray(ground, dtype=float)
    level = level[..., None] if level.ndim == 2 else level
    height = points[..., 1] - level
    return ((height < CONTACT_HEIGHT) & (speed < CONTACT_SPEED)) | ((height < ON_GROUND) & on_ground)


def contacts(points: np.ndarray, fps: float, ground: np.ndarray | float, on_ground: bool = True) -> np.ndarray:
    """(F, 2) planted feet (heel or toe planted) from heel / toe points (F, 2, 2, 3); gaps and runs shorter
    than 0.05 s are closed and dropped. ``on_ground``: a point on a fixed ground counts however it moves (not
    for levels that follow the feet, as in the air)."""
    mask = planted_points(points, fps, ground, on_ground).any(axis=2)
    shortest = max(1, int(round(0.05 * fps)))
    for k in range(2):
        for a, b in _runs(~mask[:, k]):
            if b - a + 1 < shortest and a > 0 and b < len(mask) - 1:
                mask[a : b + 1, k] = True
        for a, b in _runs(mask[:, k]):
            if b - a + 1 < shortest:
                mask[a : b + 1, k] = False
    return mask


def planted_level(points: np.ndarray, planted: np.ndarray, fallback: float) -> float:
    """The height the planted feet stand at: the median of the lower of heel and toe over planted frames."""
    low = points[..., 1].min(axis=2)[planted]
    return float(np.median(low)) if len(low) else fallback


def _pose_distance(local: np.ndarray, root: np.ndarray, a: int, b: int) -> float:
    """How far pose b is from pose a: joint rotation angles (the root's heading left out) + root height."""
    qa, qb = local[a, 1:], local[b, 1:]
    angle = 2 * np.arccos(np.clip(np.abs(np.sum(qa * qb, axis=-1)), 0.0, 1.0))
    return float(angle.sum() + 10.0 * abs(root[a, 1] - root[b, 1]))


def analyse_cycle(skel: Skeleton, root: np.ndarray, local: np.ndarray, fps: float, source: str) -> Analysis:
    points = foot_points(skel, root, local)
    ground = float(np.percentile(points[..., 1].min(axis=(1, 2)), 5))
    planted = contacts(points, fps, ground)
    ground = planted_level(points, planted, ground)
    onsets = [[a for a, _ in _runs(planted[:, k])] for k in range(2)]
    n = len(root)
    shortest, longest = int(0.4 * fps), int(2.0 * fps)
    best: tuple[float, int, int] | None = None
    for a in range(n):
        for b in range(a + shortest, min(n, a + longest + 1)):
            steps = [sum(a < o <= b for o in onsets[k]) for k in range(2)]
            if steps != [1, 1]:
                continue
            d = _pose_distance(local, root, a, b)
            if best is None or d < best[0]:
                best = (d, a, b)
    if best is None:
        raise InputError(source, "no full cycle (one step of each foot) found: not a walk/run/climb cycle, or "
                                 "use --range to pick one")  # fmt: skip
    _, a, b = best
    travel = root[b] - root[a]
    travel[1] = 0.0
    stride = float(np.linalg.norm(travel))
    if stride < 0.05:
        raise InputError(source, f"the cycle found moves {stride:.2f} m: a cycle must travel (walking on the spot?)")
    return Analysis(ground, planted, (a, b), stride, stride / ((b - a) / fps), travel / stride)


def analyse_in_air(skel: Skeleton, root: np.ndarray, local: np.ndarray, fps: float, source: str) -> Analysis:
    points = foot_points(skel, root, local)
    ground = float(np.percentile(points[..., 1].min(axis=(1, 2)), 2))
    # take-off may be from higher or lower ground than landing: each foot's level is its lowest nearby
    planted = contacts(points, fps, _local_level(points, fps), on_ground=False)
    air = ~planted.any(axis=1)
    flights = [r for r in _runs(air) if r[0] > 0 and r[1] < len(root) - 1]
    if not flights:
        raise InputError(source, "no flight (a moment with both feet off the ground) found: not a jump or flip")
    t0, t1 = max(flights, key=lambda r: r[1] - r[0])
    land = t1 + 1
    apex = t0 + int(np.argmax(root[t0 : land + 1, 1]))
    hold = int(MAX_HOLD * fps)
    first = max(0, t0 - 1 - hold)
    launch = first + int(np.argmin(root[first:t0, 1]))
    last = min(len(root) - 1, land + hold)
    settle = land + int(np.argmin(root[land : last + 1, 1]))
    ground = planted_level(points[first:t0], planted[first:t0], ground)  # the take-off level
    states = {"anticipate": (first, max(first, launch - 1)), "launch": (launch, t0 - 1), "ascent": (t0, apex),
              "descent": (apex + 1, land - 1), "landing": (land, settle),
              "follow_through": (settle + 1, last)}  # fmt: skip
    return Analysis(ground, planted, states=states, apex_height=float(root[apex, 1] - root[t0 - 1, 1]),
                    flight=(t0, apex, land))  # fmt: skip


def _local_level(points: np.ndarray, fps: float) -> np.ndarray:
    """(F, 2) each foot's lowest height over the surrounding 0.3 s: the level it stands on when planted (a box
    jumped from, the floor landed on)."""
    y = points[..., 1].min(axis=2)
    w = max(1, int(0.3 * fps))
    padded = np.pad(y, ((w, w), (0, 0)), mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(padded, 2 * w + 1, axis=0)
    return windows.min(axis=-1)
