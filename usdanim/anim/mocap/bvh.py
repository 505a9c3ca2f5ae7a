"""A BVH reader: HIERARCHY (one or several ROOTs, JOINTs, End Sites, any channel order, rotation order and
translation channels on any joint) and MOTION (frames × channels) into a :class:`Capture`.

Conventions (those of the tools that write BVH): rotation channels compose in the order listed, intrinsically
(``Zrotation Xrotation Yrotation`` is Rz · Rx · Ry), in degrees; a position channel replaces that component of
the joint's OFFSET (the root's position channels are its position). End Sites become leaf joints named
``<parent>_End`` so that the bone to them has a direction. Units are found from the skeleton's size.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation as R

from ...errors import InputError
from .capture import Capture, unit_scale

_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass
class _Joint:
    name: str
    parent: int
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    channels: list[str] = field(default_factory=list)


def read_bvh(path: str | Path, scale: float | None = None) -> Capture:
    """The clip in the BVH file ``path``; ``scale`` metres per file unit (found from the skeleton when None).
    Raises InputError naming the file and what is wrong (truncated MOTION, channel counts, NaN, no frames)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig", errors="strict")
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(path, f"cannot read the BVH file ({err.__class__.__name__}: {err})") from None
    lines = text.splitlines()
    joints, line_no = _hierarchy(path, lines)
    frames, frame_time, data = _motion(path, lines, line_no, sum(len(j.channels) for j in joints))
    return _capture(path, joints, frames, frame_time, data, scale)


def _hierarchy(path: Path, lines: list[str]) -> tuple[list[_Joint], int]:
    joints: list[_Joint] = []
    stack: list[int] = []
    pending: _Joint | None = None
    i = 0
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines) or lines[i].strip().upper() != "HIERARCHY":
        raise InputError(path, "not a BVH file: the first line is not HIERARCHY")
    i += 1
    while i < len(lines):
        words = lines[i].split()
        i += 1
        if not words:
            continue
        key = words[0].upper()
        if key in ("ROOT", "JOINT"):
            if key == "JOINT" and not stack:
                raise InputError(path, f"line {i}: JOINT outside any ROOT")
            name = " ".join(words[1:]) or f"joint{len(joints)}"
            pending = _Joint(name, stack[-1] if key == "JOINT" else -1)
        elif key == "END":
            if not stack:
                raise InputError(path, f"line {i}: End Site outside any joint")
            pending = _Joint(f"{joints[stack[-1]].name}_End", stack[-1])
        elif key == "{":
            if pending is None:
                raise InputError(path, f"line {i}: '{{' with no joint before it")
            joints.append(pending)
            stack.append(len(joints) - 1)
            pending = None
        elif key == "}":
            if not stack:
                raise InputError(path, f"line {i}: '}}' closes nothing")
            stack.pop()
        elif key == "OFFSET":
            if not stack or len(words) != 4:
                raise InputError(path, f"line {i}: OFFSET needs three numbers inside a joint")
            joints[stack[-1]].offset = _numbers(path, i, words[1:])
        elif key == "CHANNELS":
            if not stack:
                raise InputError(path, f"line {i}: CHANNELS outside a joint")
            channels = [w.lower() for w in words[2:]]
            if not words[1].isdigit() or int(words[1]) != len(channels):
                raise InputError(path, f"line {i}: CHANNELS says {words[1]} but lists {len(channels)}")
            bad = [c for c in channels if not re.fullmatch(r"[xyz](position|rotation)", c)]
            if bad:
                raise InputError(path, f"line {i}: unknown channel {bad[0]!r}")
            joints[stack[-1]].channels = channels
        elif key == "MOTION":
            if stack:
                raise InputError(path, f"line {i}: MOTION before the hierarchy's braces close")
            if not joints:
                raise InputError(path, "the HIERARCHY has no joints")
            return joints, i
        else:
            raise InputError(path, f"line {i}: unexpected {words[0]!r} in HIERARCHY")
    raise InputError(path, "no MOTION section (the file ends inside HIERARCHY)")


def _numbers(path: Path, line: int, words: list[str]) -> np.ndarray:
    try:
        values = np.array([float(w) for w in words])
    except ValueError:
        raise InputError(path, f"line {line}: not a number in {' '.join(words)!r}") from None
    if not np.all(np.isfinite(values)):
        raise InputError(path, f"line {line}: NaN or infinite value")
    return values


def _motion(path: Path, lines: list[str], i: int, channels: int) -> tuple[int, float, np.ndarray]:
    header: dict[str, str] = {}
    while i < len(lines) and len(header) < 2:
        line = lines[i].strip()
        i += 1
        if not line:
            continue
        key, _, value = line.partition(":")
        if key.strip().lower() not in ("frames", "frame time"):
            raise InputError(path, f"line {i}: expected 'Frames:' and 'Frame Time:', got {line[:40]!r}")
        header[key.strip().lower()] = value.strip()
    try:
        frames, frame_time = int(header["frames"]), float(header["frame time"])
    except (KeyError, ValueError):
        raise InputError(path, "MOTION needs 'Frames: N' and 'Frame Time: T'") from None
    if frames <= 0:
        raise InputError(path, f"MOTION has {frames} frames: nothing to import")
    if not np.isfinite(frame_time) or frame_time <= 0:
        raise InputError(path, f"Frame Time {header['frame time']} is not a positive number of seconds")
    rows = [(n + 1, line) for n, line in enumerate(lines[i:], start=i) if line.strip()]
    if len(rows) < frames:
        raise InputError(path, f"truncated MOTION: {len(rows)} of {frames} frames present")
    data = np.empty((frames, channels))
    for k, (n, line) in enumerate(rows[:frames]):
        words = line.split()
        if len(words) != channels:
            raise InputError(path, f"line {n} (frame {k}): {len(words)} values, the hierarchy has {channels} channels")
        try:
            data[k] = np.array(words, dtype=float)
        except ValueError:
            raise InputError(path, f"line {n} (frame {k}): not a number") from None
    bad = ~np.isfinite(data)
    if bad.any():
        k = int(np.argwhere(bad)[0, 0])
        raise InputError(path, f"frame {k} (line {rows[k][0]}): NaN or infinite value")
    return frames, frame_time, data


def _capture(path: Path, joints: list[_Joint], frames: int, frame_time: float, data: np.ndarray,
             scale: float | None) -> Capture:  # fmt: skip
    n = len(joints)
    offsets = np.array([j.offset for j in joints])
    parents = np.array([j.parent for j in joints])
    rotations = np.zeros((frames, n, 4))
    rotations[..., 3] = 1.0
    translations = np.repeat(offsets[None], frames, axis=0)
    col = 0
    for k, joint in enumerate(joints):
        order = ""
        rot_cols = []
        for c, name in enumerate(joint.channels):
            axis = name[0]
            if name.endswith("position"):
                translations[:, k, _AXES[axis]] = data[:, col + c]
            else:
                order += axis.upper()
                rot_cols.append(col + c)
        if order:
            rotations[:, k] = R.from_euler(order, data[:, rot_cols], degrees=True).as_quat()
        col += len(joint.channels)
    identity = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    cap = Capture(tuple(j.name for j in joints), parents, offsets, identity, rotations, translations,
                  1.0 / frame_time, str(path))  # fmt: skip
    metres = scale if scale is not None else unit_scale(cap.rest_world()[1])
    cap.offsets = cap.offsets * metres
    cap.translations = cap.translations * metres
    return cap
