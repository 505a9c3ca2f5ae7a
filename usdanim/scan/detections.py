"""Per-frame 2D detections in the RAM-Grounded-SAM format (``../shared/data/DETECTIONS_FORMAT.md``).

``prediction/<stem>_label.json`` lists detections (``value`` = pixel value in the mask, ``labels`` phrase →
score, ``box`` xyxy pixels); ``prediction/<stem>_mask.png`` is uint8 at colour resolution, 0 = background.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np

from ..errors import InputError
from .images import read_image


@dataclass(frozen=True)
class Detection:
    """value: its pixel value in the mask. labels: phrase → score (0..1). box: (u0, v0, u1, v1) pixels."""

    value: int
    labels: dict[str, float]
    box: tuple[float, float, float, float]


@dataclass(frozen=True)
class FrameDetections:
    """mask: (hc, wc) uint8, colour resolution. detections: in file order. areas: (256,) int64, how many of the
    mask's pixels hold each value; counted from the mask where not given (the decoding process counts them while
    the mask it has just decoded is in its cache: the instance step, reading the mask afresh, took 0.2-0.3 ms a
    frame in the build for them)."""

    mask: np.ndarray
    detections: tuple[Detection, ...]
    areas: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.areas is None:
            object.__setattr__(self, "areas", value_counts(self.mask))


def prediction_files(root: Path, stem: str) -> tuple[Path, Path]:
    folder = root / "prediction"
    return folder / f"{stem}_label.json", folder / f"{stem}_mask.png"


def read_detections(label_path: Path, mask_path: Path) -> FrameDetections:
    """Parse one frame's detections; ``InputError`` naming the file for anything malformed."""
    try:
        data = json.loads(label_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(label_path, f"not JSON ({exc})") from None
    entries = data.get("mask") if isinstance(data, dict) else None
    if not isinstance(entries, list) or len(entries) < 1:
        raise InputError(label_path, '"mask" must be a list of detections')
    detections = []
    for i, e in enumerate(entries):
        if not isinstance(e, dict) or not isinstance(e.get("value"), int):
            raise InputError(label_path, f"mask[{i}] has no integer value")
        if e["value"] == 0:
            continue
        labels = e.get("labels")
        box = e.get("box")
        if not isinstance(labels, dict) or not labels:
            raise InputError(label_path, f"mask[{i}] has no labels")
        try:
            scores = {str(k): float(v) for k, v in labels.items()}
            box_t = tuple(float(b) for b in box)  # type: ignore[union-attr]
        except (TypeError, ValueError):
            raise InputError(label_path, f"mask[{i}]: labels must map phrases to numbers, box 4 numbers") from None
        if len(box_t) != 4 or not all(0.0 <= s <= 1.0 for s in scores.values()) or not 0 < e["value"] < 256:
            raise InputError(label_path, f"mask[{i}]: value 1..255, scores 0..1 and a 4-number box are required")
        detections.append(Detection(e["value"], scores, box_t))  # type: ignore[arg-type]
    if not mask_path.exists():
        raise InputError(mask_path, "detection mask is missing")
    mask = read_image(mask_path)
    if mask.ndim != 2 or mask.dtype != np.uint8:
        raise InputError(mask_path, f"mask must be a single-channel 8-bit PNG, got {mask.dtype} {mask.shape}")
    return FrameDetections(mask, tuple(detections))


@numba.njit(cache=True, nogil=True)
def value_counts(image: np.ndarray) -> np.ndarray:
    """(256,) int64: how many pixels of a uint8 image (h, w) hold each value (``np.bincount`` without its copy of
    the image into 64-bit integers). Eight pixels at a time where all eight hold one value, as most of a mask's
    do: a 1296 x 968 mask, 0.15 ms (one at a time, 0.6 ms: each count waits for the last one of its value)."""
    out = np.zeros(256, dtype=np.int64)
    flat = image.ravel()
    whole = len(flat) // 8 * 8
    words = flat[:whole].view(np.uint64)
    spread = np.uint64(0x0101010101010101)
    for w in words:
        v = w & np.uint64(0xFF)
        if w == v * spread:
            out[v] += 8
        else:
            for k in range(8):
                out[(w >> np.uint64(8 * k)) & np.uint64(0xFF)] += 1
    for v in flat[whole:]:
        out[v] += 1
    return out
