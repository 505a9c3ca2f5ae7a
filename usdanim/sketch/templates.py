"""Where motion templates live: the built-in folder in the package, and the user's folder."""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

import numpy as np

from ..types import RECOGNIZED_MOTIONS
from .gesture_xml import Gesture, read_folder, write_gesture


def builtin_dir() -> Path:
    return Path(str(resources.files("usdanim").joinpath("data/templates")))


def user_dir() -> Path:
    """``$USDANIM_TEMPLATES``, else ``$XDG_DATA_HOME/usdanim/templates`` (``~/.local/share/...``)."""
    if os.environ.get("USDANIM_TEMPLATES"):
        return Path(os.environ["USDANIM_TEMPLATES"])
    base = Path(os.environ.get("XDG_DATA_HOME", Path.home() / ".local" / "share"))
    return base / "usdanim" / "templates"


def load_templates(folders: list[Path] | None = None, motions_only: bool = True) -> list[Gesture]:
    """Templates from the built-in folder and ``folders`` (default: the user folder if it exists).

    With ``motions_only``, gestures whose label is not a recognisable motion are left out.
    """
    if folders is None:
        folders = [user_dir()] if user_dir().is_dir() else []
    gestures = read_folder(builtin_dir())
    for folder in folders:
        gestures += read_folder(folder)
    if motions_only:
        gestures = [g for g in gestures if g.label in RECOGNIZED_MOTIONS]
    return gestures


def as_pairs(gestures: list[Gesture]) -> list[tuple[str, np.ndarray]]:
    return [(g.label, g.points) for g in gestures]


def add_template(folder: Path, motion: str, points: np.ndarray, times: np.ndarray | None = None) -> Path:
    """Write one stroke (n, 2) pixels as the next free ``<motion>-NN.xml`` template in ``folder``; its path."""
    existing = {p.stem for p in folder.glob(f"{motion}-*.xml")} if folder.is_dir() else set()
    k = 1
    while f"{motion}-{k:02d}" in existing:
        k += 1
    path = folder / f"{motion}-{k:02d}.xml"
    write_gesture(path, path.stem, points, times, Subject="user")
    return path
