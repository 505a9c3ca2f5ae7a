"""Captured clips laid along sketched paths (the report's retiming rules).

Cycles: the loop repeats along the ground path with its phase following distance (distance / stride), so a
planted foot lands where the clip puts it; the clip's sway, bob and surge ride on the path, the body turns with
the path's smoothed heading, and each planted foot is then locked where it touched down (two-bone IK on the
legs, eased in and out over ``EASE`` frames). In-air clips: anticipation and launch at the clip's own speed on
the take-off point, ascent and descent resampled onto the sketched trajectory's frames (the root's arc replaced
by the trajectory), landing and follow-through at the clip's speed on the landing point.
Stage frame: Y-up, metres, 30 frames per second.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation as R

from .compose import arc, at
from .mocap.analysis import TOE_HEIGHT
from .mocap.capture import local_from_world, posed
from .mocap.library import Clip
from .mocap.prepare import sample
from .mocap.retarget import leg_joints, two_bone_legs
from .skeleton import ANKLE_HEIGHT, Skeleton

FPS = 30
EASE = 3
UP = np.array([0.0, 1.0, 0.0])


def path_yaw(path: np.ndarray, s: np.ndarray, look: float = 0.3) -> np.ndarray:
    """(F,) heading (rad, about +Y, 0 = +Z) along ``path`` at arc lengths ``s``, from a ±``look`` m chord,
    unwrapped and smoothed over ±4 frames."""
    s_pts = arc(path)
    total = float(s_pts[-1])
    ahead = at(path, s_pts, np.clip(s + look, 0, total)) - at(path, s_pts, np.clip(s - look, 0, total))
    ahead[:, 1] = 0.0
    for f in range(len(ahead)):
        if np.linalg.norm(ahead[f]) < 1e-6:
            ahead[f] = ahead[f - 1] if f else [0.0, 0.0, 1.0]
    yaw = np.unwrap(np.arctan2(ahead[:, 0], ahead[:, 2]))
    k = 4
    padded = np.pad(yaw, k, mode="edge")
    return np.convolve(padded, np.ones(2 * k + 1) / (2 * k + 1), mode="valid")


def _turned(rotations: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    out = rotations.copy()
    out[:, 0] = (R.from_euler("y", yaw[:, None]) * R.from_quat(rotations[:, 0])).as_quat()
    return out


def cycle(skel: Skeleton, path: np.ndarray, clip: Clip) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(root (F, 3), rotations (F, J, 4), contacts (F, 2), ground level (F,)) of ``clip`` repeated along
    ``path`` (n, 3)."""
    s_pts = arc(path)
    total = float(s_pts[-1])
    frames = max(2, int(round(total / clip.speed * FPS)) + 1)
    s = np.linspace(0.0, total, frames)
    centre = at(path, s_pts, s)
    yaw = path_yaw(path, s)
    n = len(clip.root)
    t = s / clip.stride * n  # fractional clip frame, unwrapped
    lo = np.floor(t).astype(int)
    w = (t - lo)[:, None]
    r0 = clip.root[lo % n] + np.floor_divide(lo, n)[:, None] * [0.0, 0.0, clip.stride]
    r1 = clip.root[(lo + 1) % n] + np.floor_divide(lo + 1, n)[:, None] * [0.0, 0.0, clip.stride]
    offset = r0 * (1 - w) + r1 * w - np.stack([np.zeros(frames), np.zeros(frames), s], axis=1)
    spin = R.from_euler("y", yaw[:, None])
    root = centre + spin.apply(offset * [1.0, 0.0, 1.0]) + UP * offset[:, 1:2]
    rotations = _turned(sample(clip.rotations, t, wrap=True), yaw)
    contacts = clip.contacts[np.round(t).astype(int) % n].copy()
    return root, rotations, contacts, centre[:, 1]


def in_air(skel: Skeleton, trajectory: np.ndarray, ascent: int, clip: Clip):
    """(root, rotations, contacts, states) of a jump or flip over ``trajectory`` (ascent + descent + 1, 3):
    the body's ground point from take-off to landing."""
    st = clip.states
    fps = clip.fps
    a0, t0 = st["anticipate"][0], st["ascent"][0]
    apex, land, last = st["ascent"][1], st["landing"][0], st["follow_through"][1]
    flight = len(trajectory) - 1
    descent = flight - ascent
    n_pre = max(2, int(round((t0 - 1 - a0) / fps * FPS)) + 1)
    n_post = max(1, int(round((last - land) / fps * FPS)))
    k = np.arange(1, flight + 1)  # trajectory points after take-off; the last is the landing point
    flight_t = np.where(k <= ascent, (t0 - 1) + (apex - (t0 - 1)) * k / max(ascent, 1),
                        apex + (land - apex) * (k - ascent) / max(descent, 1))  # fmt: skip
    post_t = land + (last - land) * np.arange(1, n_post + 1) / n_post
    times = np.concatenate([np.linspace(a0, t0 - 1, n_pre), flight_t, post_t])
    ground_dir = trajectory[-1] - trajectory[0]
    ground_dir[1] = 0.0
    yaw = float(np.arctan2(ground_dir[0], ground_dir[2])) if np.linalg.norm(ground_dir) > 1e-6 else 0.0
    spin = R.from_euler("y", yaw)
    clip_root = np.stack([np.interp(times, np.arange(len(clip.root)), clip.root[:, a]) for a in range(3)], axis=1)
    landing = clip.root[land] * [1.0, 0.0, 1.0]  # hips over the landing point (landing on the take-off level)
    root = np.zeros((len(times), 3))
    # the clip's origin is the take-off point (hips over it, its ground at y = 0)
    root[:n_pre] = trajectory[0] + spin.apply(clip_root[:n_pre])
    h0, h1 = clip.root[t0 - 1], clip.root[land] - landing
    # the hips ride the sketched arc at their take-off height, easing to their landing height on the way down
    down = np.clip((k - ascent) / max(descent, 1), 0.0, 1.0)
    u = (down * down * (3 - 2 * down))[:, None]
    root[n_pre : n_pre + flight] = trajectory[1:] + spin.apply(h0 * (1 - u) + h1 * u)
    # after landing the hips stay over the landing point (the clip's own drift would undo the sketched landing)
    root[n_pre + flight :] = trajectory[-1] + spin.apply((clip_root[n_pre + flight :] - landing) * [0.0, 1.0, 0.0])
    rotations = _turned(sample(clip.rotations, times, wrap=False), np.full(len(times), yaw))
    near = np.clip(np.round(times).astype(int), 0, len(clip.contacts) - 1)
    contacts = clip.contacts[near].copy()
    contacts[n_pre : n_pre + flight] = False
    pre_launch = n_pre - 1 - int(round((t0 - 1 - st["launch"][0]) / fps * FPS))
    settle = n_pre + flight + int(round((st["landing"][1] - land) / fps * FPS))
    end = len(times) - 1
    states = {"anticipate": (0, max(0, pre_launch - 1)), "launch": (max(0, pre_launch), n_pre - 1),
              "ascent": (n_pre, n_pre + ascent - 1), "descent": (n_pre + ascent, n_pre + flight - 1),
              "landing": (min(n_pre + flight, end), min(settle, end)), "follow_through": (min(settle + 1, end), end),
              "apex": (n_pre + ascent - 1, n_pre + ascent - 1)}  # fmt: skip
    return root, rotations, contacts, states


def climb_up(skel: Skeleton, path: np.ndarray, wall_normal: np.ndarray, floor: float, clip: Clip,
             top: float | None = None, depth: float = 0.0):  # fmt: skip
    """(root, rotations, contacts, states, level (F,), faces (F, 7)) of a captured climb up the face that the path
    (n, 3) climbs (``wall_normal`` out of it), from the ``floor`` height to the path's top, facing into the face.
    The clip's rise is stretched to the sketched one (to ``top`` when given) as the climb goes, its timing kept;
    the hips keep to the vertical plane through the stroke (the capture's sideways drift left out), and past the
    edge they go no further than ``depth`` (how far the top runs back) less 15 cm."""
    n = wall_normal * [1.0, 0.0, 1.0]
    n = n / max(np.linalg.norm(n), 1e-9)
    yaw = float(np.arctan2(-n[0], -n[2]))
    spin = R.from_euler("y", yaw)
    face = path.mean(axis=0) * [1.0, 0.0, 1.0]  # where the stroke climbs the face, on the ground plane
    start = face + n * clip.stride  # the hips at the climb's start stand this far out from it
    top = float(path[:, 1].max()) if top is None else top
    a, b = clip.states["climb"]
    y = clip.root[:, 1]
    progress = np.clip((y - y[a]) / max(y[b] - y[a], 1e-6), 0.0, 1.0)
    progress[b:] = 1.0
    extra = (top - floor) - clip.apex_height  # how much higher (or lower) the sketched top is than the clip's
    times = np.linspace(0, len(clip.root) - 1, max(2, int(round((len(clip.root) - 1) / clip.fps * FPS)) + 1))
    idx = np.arange(len(clip.root))
    r = np.stack([np.interp(times, idx, clip.root[:, k]) for k in range(3)], axis=1)
    r[:, 0] = 0.0  # no sideways drift: the clip climbed its own playground, this climbs the stroke's face
    past = r[:, 2] - clip.stride  # ahead of the face
    room = max(depth - 0.15, 0.0) if depth > 0 else np.inf
    if past.max() > room:
        r[:, 2] = np.where(past > 0, clip.stride + past * room / past.max(), r[:, 2])
    p = np.interp(times, idx, progress)
    root = start + spin.apply(r * [1.0, 0.0, 1.0]) + UP * (floor + r[:, 1:2] + extra * p[:, None])
    rotations = _turned(sample(clip.rotations, times, wrap=False), np.full(len(times), yaw))
    contacts = clip.contacts[np.clip(np.round(times).astype(int), 0, len(clip.contacts) - 1)].copy()
    k0 = int(np.searchsorted(times, a))
    k1 = int(np.searchsorted(times, b))
    last = len(times) - 1
    states = {"approach": (0, max(0, k0 - 1)), "climb": (k0, k1), "stand": (min(k1 + 1, last), last)}
    level = np.where(p >= 0.8, top, np.where(p <= 0.05, floor, -np.inf))  # feet set on the top as the hips rise
    faces = np.tile(np.concatenate([face + [0.0, floor, 0.0], n, [top]]), (len(times), 1))
    return root, rotations, contacts, states, level, faces


def lock_feet(skel: Skeleton, root: np.ndarray, rotations: np.ndarray, contacts: np.ndarray, level: np.ndarray,
              airborne: np.ndarray, faces: np.ndarray | None = None) -> tuple:  # fmt: skip
    """(root, rotations, contacts) with each planted foot held still. The foot pivots on its heel or its toe,
    whichever is lower (the point set down on the ground ``level`` (F,) when the contact starts); two-bone IK
    on the legs, eased over ``EASE`` frames either side; the hips lowered where a held foot is out of reach
    (not next to a flight: there the foot leaves the ground, and ``contacts`` says so); no sole below
    ``level`` (``-inf``: no floor) at any frame. ``airborne`` (F,): frames in flight. ``faces`` (F, 7): per frame a
    face being climbed (a point on it, its outward normal, its top height; NaN: none) that no foot goes into."""
    frames = len(root)
    world, pos = posed(skel.parents, skel.offsets, root, rotations)
    goals = np.zeros((frames, 2, 3))
    for k, side in enumerate(("Left", "Right")):
        ankle = pos[:, skel.index(f"{side}Foot")]
        toe = pos[:, skel.index(f"{side}ToeBase")]
        points = np.stack([ankle - [0.0, ANKLE_HEIGHT, 0.0], toe - [0.0, TOE_HEIGHT, 0.0]], 1)
        corr = np.zeros((frames, 3))
        weight = np.zeros(frames)
        foot_level = level.copy()  # a planted foot keeps the level it was set down on
        edges = np.flatnonzero(np.diff(np.concatenate([[0], contacts[:, k].astype(int), [0]])))
        for a, b in zip(edges[::2], edges[1::2] - 1, strict=True):
            kind = int(np.argmin(points[a, :, 1]))
            anchor = points[a, kind].copy()
            anchor[1] = max(anchor[1], level[a])
            foot_level[a : b + 1] = level[a]
            run = np.zeros((b - a + 1, 3))
            for f in range(a, b + 1):
                other = 1 - kind
                if f > a and points[f, other, 1] < points[f, kind, 1] - 0.005:  # it rolls onto its other end,
                    anchor = points[f - 1, other] + run[f - a - 1]  # held where that end was a frame before
                    kind = other
                run[f - a] = anchor - points[f, kind]
            for f in range(max(0, a - EASE), min(frames, b + EASE + 1)):
                wf = 1.0 if a <= f <= b else 1.0 - (a - f if f < a else f - b) / (EASE + 1)
                if wf > weight[f]:
                    weight[f] = wf
                    corr[f] = run[int(np.clip(f - a, 0, b - a))] * wf
        goal = ankle + corr
        if faces is not None:  # out of the face being climbed, below its top
            inside = np.einsum("fpk,fk->fp", points + corr[:, None] - faces[:, None, :3], faces[:, 3:6])
            below = (points[:, :, 1] + corr[:, None, 1]) < faces[:, 6:7] - 0.02
            push = np.nan_to_num(np.where(below, np.maximum(-inside, 0.0), 0.0)).max(axis=1)
            goal += np.nan_to_num(faces[:, 3:6]) * push[:, None]
        lowest = points[:, :, 1].min(axis=1) + corr[:, 1]
        below = np.where(np.isfinite(foot_level), foot_level - lowest, 0.0)
        goal[:, 1] += np.maximum(below, 0.0)
        goals[:, k] = goal
    drop = _reach_drop(skel, pos, goals)
    if airborne.any():  # take-off and landing keep the clip's hips: a stretched foot there leaves the ground
        near = np.convolve(airborne.astype(float), np.ones(2 * EASE + 3), mode="same") > 0
        drop[near] = 0.0
    if drop.any():  # hips lowered where a held foot is out of the leg's reach
        root = root - UP * drop[:, None]
        world, pos = posed(skel.parents, skel.offsets, root, rotations)
    contacts = contacts.copy()
    for k, side in enumerate(("Left", "Right")):
        hip = pos[:, skel.index(f"{side}UpLeg")]
        reach = np.linalg.norm(skel.offsets[skel.index(f"{side}Leg")]) + np.linalg.norm(
            skel.offsets[skel.index(f"{side}Foot")])  # fmt: skip
        contacts[:, k] &= np.linalg.norm(goals[:, k] - hip, axis=1) < reach * 0.999
    legs = leg_joints({n: i for i, n in enumerate(skel.names)})
    poles = np.stack([pos[:, b] - pos[:, a] for a, b, _ in legs], axis=1)  # knees bend the way they point now
    world = two_bone_legs(skel.parents, skel.offsets, legs, world, pos, goals, poles)
    return root, local_from_world(skel.parents, world), contacts


def _reach_drop(skel: Skeleton, pos: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """(F,) how far to lower the hips so that both legs reach their ankle goals (F, 2, 3), smoothed."""
    need = np.zeros(len(pos))
    for k, side in enumerate(("Left", "Right")):
        hip = pos[:, skel.index(f"{side}UpLeg")]
        reach = 0.995 * (np.linalg.norm(skel.offsets[skel.index(f"{side}Leg")])
                         + np.linalg.norm(skel.offsets[skel.index(f"{side}Foot")]))  # fmt: skip
        d = goals[:, k] - hip
        horizontal = np.minimum(np.linalg.norm(d[:, [0, 2]], axis=1), reach)
        vertical = np.sqrt(reach * reach - horizontal * horizontal)
        need = np.maximum(need, np.maximum(-d[:, 1] - vertical, 0.0) * (np.linalg.norm(d, axis=1) > reach))
    if not need.any():
        return need
    w = 4
    padded = np.pad(need, w, mode="edge")
    held = np.lib.stride_tricks.sliding_window_view(padded, 2 * w + 1).max(axis=1)  # no less than needed
    kernel = np.hanning(2 * w + 3)[1:-1]
    smooth = np.convolve(np.pad(held, w, mode="edge"), kernel / kernel.sum(), mode="valid")
    return np.maximum(smooth, need)
