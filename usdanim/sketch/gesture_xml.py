"""Gesture files in the XML format of the $1 gesture logs: ``<Gesture Name=..><Point X= Y= T= />...``."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic import write_text
from ..errors import InputError


@dataclass(frozen=True)
class Gesture:
    """name: the Name attribute; label: name without trailing digits/separators ("arrow01" → "arrow").
    points: (n, 2) float64 (X, Y; Y down). times: (n,) milliseconds or None. attributes: the rest."""

    name: str
    label: str
    points: np.ndarray
    times: np.ndarray | None
    attributes: dict[str, str]


def label_of(name: str) -> str:
    return re.sub(r"[-_ ]*\d+$", "", name).strip() or name


def read_gesture(path: str | Path) -> Gesture:
    path = Path(path)
    try:
        root = ET.fromstring(path.read_text(encoding="utf-8-sig"))
    except (ET.ParseError, UnicodeDecodeError) as exc:
        raise InputError(path, f"not a gesture XML file ({exc})") from None
    if root.tag != "Gesture" or not root.get("Name"):
        raise InputError(path, "root element must be <Gesture Name=...>")
    rows = []
    for p in root.iter("Point"):
        try:
            rows.append([float(p.get("X")), float(p.get("Y")), float(p.get("T", "nan"))])
        except (TypeError, ValueError):
            raise InputError(path, "a <Point> lacks numeric X and Y") from None
    if len(rows) < 2:
        raise InputError(path, "a gesture needs at least 2 points")
    arr = np.array(rows)
    times = None if np.isnan(arr[:, 2]).any() else arr[:, 2]
    attrs = {k: v for k, v in root.attrib.items() if k != "Name"}
    return Gesture(root.get("Name"), label_of(root.get("Name")), arr[:, :2], times, attrs)


def write_gesture(
    path: str | Path, name: str, points: np.ndarray, times: np.ndarray | None = None, **attributes: str
) -> None:
    """Write one gesture (UTF-8, no BOM), coordinates with 2 decimals, times as integers."""
    attrs = {"Name": name, **attributes, "NumPts": str(len(points))}
    head = " ".join(f'{k}="{v}"' for k, v in attrs.items())
    lines = ['<?xml version="1.0" encoding="utf-8" standalone="yes"?>', f"<Gesture {head}>"]
    for i, (x, y) in enumerate(np.asarray(points, dtype=np.float64)):
        t = int(round(times[i])) if times is not None else i * 10
        lines.append(f'  <Point X="{x:.2f}" Y="{y:.2f}" T="{t}" />')
    lines.append("</Gesture>")
    write_text(path, "\n".join(lines) + "\n")


def read_folder(folder: str | Path) -> list[Gesture]:
    """Every ``*.xml`` gesture under ``folder`` (recursively), in sorted path order."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "template folder does not exist")
    return [read_gesture(p) for p in sorted(folder.rglob("*.xml"))]
