"""The strokes file (``usdanim.strokes`` version 1): load, validate against the JSON Schema, convert.

Pixels: origin top-left, u right, v down. Cameras: OpenCV axes, ``camera_to_world`` maps camera points into the
stage (Y-up, metres) as p_world = C · [p_cam, 1].
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import jsonschema
import numpy as np

from ..errors import InputError

MAX_COORDINATE = 1e9  # pixels and milliseconds beyond this are no drawing (and overflow the recognizer's maths)


@dataclass(frozen=True)
class Camera:
    """K: (3, 3) pixels. camera_to_world: (4, 4) rigid. image_size: (width, height)."""

    K: np.ndarray
    camera_to_world: np.ndarray
    image_size: tuple[int, int]

    def rays(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World-frame ray origin (3,) and unit directions (n, 3) through pixels uv (n, 2)."""
        uv = np.asarray(uv, dtype=np.float64)
        d_cam = np.stack(
            [(uv[:, 0] - self.K[0, 2]) / self.K[0, 0], (uv[:, 1] - self.K[1, 2]) / self.K[1, 1], np.ones(len(uv))], 1
        )
        d = d_cam @ self.camera_to_world[:3, :3].T
        return self.camera_to_world[:3, 3].copy(), d / np.linalg.norm(d, axis=1, keepdims=True)


@dataclass(frozen=True)
class Stroke:
    """points: (n, 2) float64 pixels. times_ms: (n,) or None. camera: the stroke's camera. motion: forced label."""

    index: int
    points: np.ndarray
    times_ms: np.ndarray | None
    camera: Camera
    motion: str | None = None


@dataclass(frozen=True)
class StrokeSet:
    image_size: tuple[int, int]
    camera: Camera
    strokes: tuple[Stroke, ...]


def schema() -> dict:
    """The strokes JSON Schema (``schemas/strokes.schema.json``)."""
    return json.loads(resources.files("usdanim").joinpath("data/strokes.schema.json").read_text())


def _json_path(error: jsonschema.ValidationError) -> str:
    path = "$"
    for part in error.absolute_path:
        path += f"[{part}]" if isinstance(part, int) else f".{part}"
    return path


def camera_from_json(data: dict, image_size: tuple[int, int], where: str, path: str | Path | None) -> Camera:
    """A schema-valid camera object → ``Camera``; ``InputError`` (naming ``path`` and ``where``) unless K is a
    pinhole and camera_to_world rigid. The rotation is made exactly orthonormal."""
    K = np.array(data["intrinsics"], dtype=np.float64)
    C = np.array(data["camera_to_world"], dtype=np.float64)
    size = tuple(data.get("image_size", image_size))
    if K[0, 0] <= 0 or K[1, 1] <= 0 or not np.allclose(K[2], [0, 0, 1]):
        raise InputError(path, f"{where}.intrinsics: not a pinhole K (fx, fy > 0, last row 0 0 1)")
    if not np.allclose(C[3], [0, 0, 0, 1]) or not np.allclose(C[:3, :3] @ C[:3, :3].T, np.eye(3), atol=1e-2):
        raise InputError(path, f"{where}.camera_to_world: not a rigid transform (rotation and translation)")
    if np.linalg.det(C[:3, :3]) < 0:
        raise InputError(path, f"{where}.camera_to_world: a mirroring, not a rotation")
    u, _, vt = np.linalg.svd(C[:3, :3])  # poses from files are orthonormal to ~1e-4 only: make them exactly so
    C = C.copy()
    C[:3, :3] = u @ vt
    return Camera(K, C, (int(size[0]), int(size[1])))


def load_strokes(path: str | Path) -> StrokeSet:
    """Read and validate a strokes file; ``InputError`` names the file and the JSON path of the problem."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(path, "strokes file does not exist") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(path, f"not JSON ({exc})") from None
    return parse_strokes(data, path)


def parse_strokes(data: object, path: str | Path) -> StrokeSet:
    """Validate a strokes document (parsed JSON) and convert it; ``InputError`` names ``path`` and the JSON path
    of the problem. ``load_strokes`` and ``usdanim draw`` both come through here."""
    path = Path(path)
    validator = jsonschema.Draft202012Validator(schema())
    error = jsonschema.exceptions.best_match(validator.iter_errors(data))
    if error is not None:
        raise InputError(path, f"{_json_path(error)}: {error.message}")
    size = (int(data["image_size"][0]), int(data["image_size"][1]))
    camera = camera_from_json(data["camera"], size, "$.camera", path)
    strokes = []
    for i, s in enumerate(data["strokes"]):
        pts = s["points"]
        if len({len(p) for p in pts}) != 1:
            raise InputError(path, f"$.strokes[{i}].points: mix of [u, v] and [u, v, t] points")
        arr = np.array(pts, dtype=np.float64)
        if not np.all(np.isfinite(arr)):
            raise InputError(path, f"$.strokes[{i}].points: non-finite value")
        if np.abs(arr).max() > MAX_COORDINATE:
            raise InputError(path, f"$.strokes[{i}].points: a value beyond ±{MAX_COORDINATE:g} (pixels, ms)")
        times = arr[:, 2] if arr.shape[1] == 3 else None
        cam = camera_from_json(s["camera"], size, f"$.strokes[{i}].camera", path) if "camera" in s else camera
        strokes.append(Stroke(i, arr[:, :2], times, cam, s.get("motion")))
    return StrokeSet(size, camera, tuple(strokes))


def stroke_set_to_json(strokes: StrokeSet) -> dict:
    """The JSON document of a stroke set (inverse of ``load_strokes``)."""

    def cam(c: Camera) -> dict:
        return {"intrinsics": c.K.tolist(), "camera_to_world": c.camera_to_world.tolist()}

    out = []
    for s in strokes.strokes:
        pts = s.points if s.times_ms is None else np.column_stack([s.points, s.times_ms])
        item: dict = {"points": np.round(pts, 3).tolist()}
        if s.camera is not strokes.camera:
            item["camera"] = cam(s.camera)
        if s.motion:
            item["motion"] = s.motion
        out.append(item)
    return {"format": "usdanim.strokes", "version": 1, "image_size": list(strokes.image_size),
            "camera": cam(strokes.camera), "strokes": out}  # fmt: skip
