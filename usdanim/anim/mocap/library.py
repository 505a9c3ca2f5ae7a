"""The clip library: captured clips retargeted onto the avatar's skeleton, analysed once and stored as
``<motion>-<name>.npz`` (arrays + a JSON header). The default library ships in the package (``clips/``, with
the licence and credit of its sources); the user's folder (``$USDANIM_CLIPS``, else
``~/.local/share/usdanim/clips``) holds imported ones and wins over the default for its motion.
"""

from __future__ import annotations

import io
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...atomic import write_bytes
from ...errors import InputError
from ...types import GROUND_MOTIONS, IN_AIR_MOTIONS, MOTIONS
from ..skeleton import Skeleton, skeleton
from .analysis import analyse_cycle, analyse_in_air, contacts, foot_points, planted_level
from .capture import Capture
from .climb import climb_clip
from .prepare import half_cycle, in_air_clip, in_place, loop_clip, root_motion_from_feet
from .retarget import Rig, retarget

FORMAT = "usdanim.clip/1"


@dataclass
class Clip:
    """A clip on the avatar's skeleton. root (F, 3) hips (m), rotations (F, J, 4) local quaternions, contacts
    (F, 2) planted feet, fps. Cycles: the F frames are one loop travelling ``stride`` m along +Z at ``speed``
    m/s. In-air: ``states`` name → (first, last) frame, take-off at the origin, along +Z, ``apex_height`` m.
    A climb (a one-off climb up): ``states`` approach / climb / stand, ``apex_height`` its rise (m), ``stride``
    the distance from the hips at the climb's start to the face climbed (m)."""

    motion: str
    name: str
    fps: float
    root: np.ndarray
    rotations: np.ndarray
    contacts: np.ndarray
    stride: float = 0.0
    speed: float = 0.0
    states: dict[str, tuple[int, int]] = field(default_factory=dict)
    apex_height: float = 0.0
    source: str = ""
    frames_used: tuple[int, int] = (0, 0)

    @property
    def cyclic(self) -> bool:
        return self.motion in GROUND_MOTIONS and self.motion != "climb"

    def to_bytes(self) -> bytes:
        header = {"format": FORMAT, "motion": self.motion, "name": self.name, "fps": self.fps,
                  "stride": self.stride, "speed": self.speed, "states": self.states, "apex_height": self.apex_height,
                  "source": self.source, "frames_used": list(self.frames_used)}  # fmt: skip
        buf = io.BytesIO()
        np.savez_compressed(buf, header=np.frombuffer(json.dumps(header, sort_keys=True).encode(), dtype=np.uint8),
                            root=self.root.astype(np.float32), rotations=self.rotations.astype(np.float32),
                            contacts=self.contacts)  # fmt: skip
        return buf.getvalue()

    @staticmethod
    def load(path: Path) -> Clip:
        try:
            with np.load(path) as z:
                header = json.loads(bytes(z["header"]).decode())
                arrays = {k: z[k] for k in ("root", "rotations", "contacts")}
        except (OSError, ValueError, KeyError) as err:
            raise InputError(path, f"not a usdanim clip ({err.__class__.__name__})") from None
        if header.get("format") != FORMAT:
            raise InputError(path, f"clip format {header.get('format')!r}, expected {FORMAT}")
        states = {k: (int(a), int(b)) for k, (a, b) in header["states"].items()}
        return Clip(header["motion"], header["name"], float(header["fps"]), arrays["root"].astype(np.float64),
                    arrays["rotations"].astype(np.float64), arrays["contacts"].astype(bool), header["stride"],
                    header["speed"], states, header["apex_height"], header["source"],
                    tuple(header["frames_used"]))  # fmt: skip


def builtin_dir() -> Path:
    return Path(__file__).resolve().parent / "clips"


def user_dir() -> Path:
    """``$USDANIM_CLIPS``, else ``$XDG_DATA_HOME/usdanim/clips`` (``~/.local/share/...``)."""
    if os.environ.get("USDANIM_CLIPS"):
        return Path(os.environ["USDANIM_CLIPS"])
    base = Path(os.environ.get("XDG_DATA_HOME", Path.home() / ".local" / "share"))
    return base / "usdanim" / "clips"


def avatar_rig(skel: Skeleton | None = None) -> Rig:
    skel = skel or skeleton()
    return Rig(skel.names, skel.parents, np.tile([0.0, 0.0, 0.0, 1.0], (len(skel.names), 1)), skel.offsets)


def read_capture(path: str | Path) -> Capture:
    """A BVH or UsdSkel file as a Capture, a first frame that jumps from the rest (a T-pose put first) left out."""
    from .bvh import read_bvh
    from .usdskel_clip import read_usd_clip

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        cap = read_bvh(path)
    elif suffix in (".usd", ".usda", ".usdc", ".usdz"):
        cap = read_usd_clip(path)
    else:
        raise InputError(path, "a clip is a .bvh or a .usd/.usda/.usdc/.usdz file")
    if cap.frames >= 3:
        _, pos = cap.trimmed(0, 2).world()
        jumps = np.linalg.norm(np.diff(pos, axis=0), axis=-1).max(axis=1)
        if jumps[0] > 0.05 and jumps[0] > 8 * jumps[1]:
            cap = cap.trimmed(1, cap.frames - 1)
    return cap


def make_clip(path: str | Path, motion: str, frames: tuple[int, int] | None = None, name: str | None = None) -> Clip:
    """Read, retarget onto the avatar, analyse and prepare the clip in ``path`` for ``motion``.
    ``frames``: the source's first and last frame to use (inclusive)."""
    path = Path(path)
    if motion not in MOTIONS:
        raise InputError(None, f"--motion {motion!r}: one of {', '.join(MOTIONS)}")
    cap = read_capture(path)
    first, last = frames if frames else (0, cap.frames - 1)
    if not (0 <= first < last < cap.frames):
        raise InputError(path, f"--range {first}:{last} is outside its {cap.frames} frames (0:{cap.frames - 1})")
    cap = cap.trimmed(first, last)
    skel = skeleton()
    _, pos = cap.world()
    root, local = retarget(cap.names, cap.parents, pos, avatar_rig(skel), str(path), cap.rest_world()[1])
    name = name or re.sub(r"[^A-Za-z0-9_-]+", "_", path.stem)
    common = dict(motion=motion, name=name, fps=cap.fps, source=path.name, frames_used=(first, last))
    if motion == "climb":
        r, q, c, states, rise, edge = climb_clip(skel, root, local, cap.fps, str(path))
        return Clip(root=r, rotations=q, contacts=c, states=states, apex_height=rise, stride=edge, **common)
    if motion in IN_AIR_MOTIONS:
        info = analyse_in_air(skel, root, local, cap.fps, str(path))
        r, q, c, states = in_air_clip(root, local, info)
        return Clip(root=r, rotations=q, contacts=c, states=states, apex_height=info.apex_height, **common)
    if in_place(skel, root, local):
        root = root_motion_from_feet(skel, root, local)
    try:
        info = analyse_cycle(skel, root, local, cap.fps, str(path))
        r, q, c = loop_clip(skel, root, local, cap.fps, info)
        stride = info.stride
    except InputError:
        points = foot_points(skel, root, local)
        low = float(np.percentile(points[..., 1].min(axis=(1, 2)), 5))
        ground = planted_level(points, contacts(points, cap.fps, low), low)
        r, q, c, stride = half_cycle(skel, root, local, cap.fps, ground, str(path))
    return Clip(root=r, rotations=q, contacts=c, stride=stride, speed=stride / (len(r) / cap.fps), **common)


def save_clip(clip: Clip, folder: Path) -> Path:
    out = folder / f"{clip.motion}-{clip.name}.npz"
    write_bytes(out, clip.to_bytes())
    return out


def library(folders: list[Path] | None = None) -> dict[str, Clip]:
    """motion → clip: the default library, then each folder's clips (later folders win; within a folder the
    first name in sorted order)."""
    folders = [builtin_dir(), user_dir()] if folders is None else folders
    out: dict[str, Clip] = {}
    for folder in folders:
        chosen: dict[str, Clip] = {}
        for path in sorted(folder.glob("*.npz")) if folder.is_dir() else []:
            clip = Clip.load(path)
            chosen.setdefault(clip.motion, clip)
        out.update(chosen)
    return out
