"""A shot's motions one after the other: each segment's clip (captured where the library has one, procedural
otherwise), the gap to the next stroke bridged (blended when close, a walk around obstacles when a path exists,
a cut otherwise), blends of ``BLEND_FRAMES`` where motions meet, and planted feet held over the whole shot.
Stage frame: Y-up, metres, 30 frames per second.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.spatial.transform import Rotation as R
from scipy.spatial.transform import Slerp

from . import captured
from .clips import CYCLES, IN_AIR
from .compose import Animation, PoseBuilder, Segment, ground_cycle, in_air

BLEND_FRAMES = 6
WALL_STAND = 0.35  # m in front of a wall where a climb begins
CLIMB_TOP_DEPTH = 0.3  # m of top behind the face that a climb up onto it needs to stand on


def _climbable(seg: Segment, clip, floor: float) -> bool:
    """A captured climb up serves a climb onto a top at least ``CLIMB_TOP_DEPTH`` deep whose rise is within
    reach of the clip's own (half to 1.6 times it); other climbs hang on their wall (the procedural clip)."""
    if clip is None or seg.wall_normal is None or seg.top is None or seg.top_depth < CLIMB_TOP_DEPTH:
        return False
    rise = seg.top - floor
    return 0.5 * clip.apex_height <= rise <= 1.6 * clip.apex_height


def _segment_frames(builder: PoseBuilder, seg: Segment, clip, floor: float = 0.0) -> tuple:
    """(root, rotations, contacts, states, ground level (F,), airborne (F,), faces climbed (F, 7), NaN where none)
    of one segment; ``floor``: the height it starts from (a climb's)."""
    if seg.motion == "climb" and _climbable(seg, clip, floor):
        root, rot, contact, st, level, faces = captured.climb_up(builder.skel, seg.path, seg.wall_normal, floor,
                                                                 clip, seg.top, seg.top_depth)  # fmt: skip
        return root, rot, contact, st, level, np.zeros(len(root), dtype=bool), faces
    if clip is not None and seg.motion in IN_AIR:
        root, rot, contact, st = captured.in_air(builder.skel, seg.path, seg.ascent, clip)
        level = np.full(len(root), seg.path[0, 1])
        level[st["descent"][0] :] = seg.path[-1, 1]
    elif clip is not None and seg.wall_normal is None and seg.motion != "climb":
        root, rot, contact, level = captured.cycle(builder.skel, seg.path, clip)
        st = {}
    elif seg.motion in IN_AIR:
        root, rot, contact, st = in_air(builder, seg.path, seg.ascent, IN_AIR[seg.motion])
        level = np.full(len(root), -np.inf)
    else:
        root, rot, contact, _ = ground_cycle(builder, seg.path, CYCLES[seg.motion], seg.wall_normal)
        level, st = np.full(len(root), -np.inf), {}
    air = np.zeros(len(root), dtype=bool)
    if "ascent" in st:
        air[st["ascent"][0] : st["descent"][1] + 1] = True
    return root, rot, contact, st, level, air, np.full((len(root), 7), np.nan)


def _ends(seg: Segment) -> tuple[np.ndarray, np.ndarray]:
    """Where a segment starts and ends on the ground; a climb starts standing in front of its wall."""
    if seg.wall_normal is not None:
        n = seg.wall_normal * [1.0, 0.0, 1.0]
        n = n / max(np.linalg.norm(n), 1e-9)
        return seg.path[0] + n * WALL_STAND, seg.path[-1]
    return seg.path[0], seg.path[-1]


def _blend_in(root: np.ndarray, rot: np.ndarray, prev_root: np.ndarray, prev_rot: np.ndarray) -> None:
    """The first ``BLEND_FRAMES`` frames eased from the previous motion's last pose: the root's jump decays
    (the motion keeps its own course), the joints slerp from the last pose."""
    n = min(BLEND_FRAMES, len(root))
    jump = prev_root - root[0]
    for k in range(n):
        w = (k + 1) / (n + 1)
        root[k] = root[k] + jump * (1 - w)
        for jnt in range(rot.shape[1]):
            pair = R.from_quat(np.stack([prev_rot[jnt], rot[k, jnt]]))
            rot[k, jnt] = Slerp([0.0, 1.0], pair)([w]).as_quat()[0]


def compose(segments: list[Segment], builder: PoseBuilder | None = None, clips: dict | None = None,
            bridge: Callable | None = None) -> Animation:  # fmt: skip
    """All segments one after the other. ``clips``: motion → captured clip (a motion without one keeps its
    procedural clip). ``bridge(end, start)`` → :class:`~usdanim.sketch.bridge.Bridge` decides how to get from
    one segment's end to the next one's start (None: always blend). The Animation's ranges, states and contacts
    are the segments'; bridging walks lie between their ranges."""
    builder = builder or PoseBuilder()
    clips = clips or {}
    pieces: list[tuple[int | None, Segment, bool]] = []  # (segment index or None for a bridge, segment, cut before)
    for i, seg in enumerate(segments):
        cut = False
        if i and bridge is not None:
            end, start = _ends(segments[i - 1])[1], _ends(seg)[0]
            if seg.wall_normal is not None:  # a climb may begin up its wall: walk to its foot, on this level
                start = np.array([start[0], end[1], start[2]])
            how = bridge(end, start)
            if how.kind == "walk" and segments[i - 1].wall_normal is None:
                pieces.append((None, Segment("walk", how.path), False))
            elif how.kind != "blend":
                cut = True
        pieces.append((i, seg, cut))
    chunks: list[list[tuple]] = []  # runs of pieces between cuts
    frame = 0
    ranges: list[tuple[int, int]] = [(0, 0)] * len(segments)
    states: list[dict] = [{}] * len(segments)
    floor = 0.0  # the stage's floor; then wherever the last motion ended
    for index, seg, cut in pieces:
        root, rot, contact, st, level, air, faces = _segment_frames(builder, seg, clips.get(seg.motion), floor)
        floor = float(_ends(seg)[1][1]) if seg.wall_normal is None else float(
            seg.path[:, 1].max() if seg.top is None else seg.top)  # fmt: skip
        if chunks and not cut:
            prev = chunks[-1][-1]
            _blend_in(root, rot, prev[0][-1], prev[1][-1])
        if cut or not chunks:
            chunks.append([])
        chunks[-1].append((root, rot, contact, level, air, faces))
        if index is not None:
            ranges[index] = (frame, frame + len(root) - 1)
            states[index] = {k: (a + frame, b + frame) for k, (a, b) in st.items()}
        frame += len(root)
    roots, rots, held = [], [], []
    for chunk in chunks:  # feet are held within a chunk; a cut starts afresh
        root, rot = np.vstack([c[0] for c in chunk]), np.vstack([c[1] for c in chunk])
        contact = np.vstack([c[2] for c in chunk])
        root, rot, contact = captured.lock_feet(builder.skel, root, rot, contact, np.concatenate([c[3] for c in chunk]),
                                                np.concatenate([c[4] for c in chunk]),
                                                np.concatenate([c[5] for c in chunk]))  # fmt: skip
        roots.append(root)
        rots.append(rot)
        held.append(contact)
    root, rot, contact = np.vstack(roots), np.vstack(rots), np.vstack(held)
    cuts = [index for index, _, cut in pieces if cut and index is not None]
    return Animation(root, rot, ranges, states, [contact[a : b + 1] for a, b in ranges], cuts)
