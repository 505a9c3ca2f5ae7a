"""The scan's colour frames as views to draw on: each photo with its exact camera in the stage frame.

A photo's camera is the colour camera's K (``intrinsic_color.txt``, or the depth camera's scaled to the photo)
at the stored image size, and its pose (camera to scan frame, OpenCV axes) carried into the stage by the
build's ``usdanim:scanToStage``: C_stage = M · C_scan.
"""

from __future__ import annotations

import io
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from ..errors import InputError
from ..scan.images import scale_intrinsics
from ..scan.reader import ReadOptions, ScanFolder
from ..sketch.strokes import Camera

MAX_PHOTOS = 240  # filmstrip length: long scans show evenly spaced frames
THUMB_WIDTH = 160


@dataclass(frozen=True)
class Photo:
    """One colour frame: its index in the scan, file, and camera (stage frame, stored image size)."""

    index: int
    path: Path
    camera: Camera


class ScanPhotos:
    """The photos of a scan folder (valid poses only), evenly thinned to ``MAX_PHOTOS``, with cached JPEGs."""

    def __init__(self, scan_dir: str | Path, scan_to_stage: np.ndarray, limit: int = MAX_PHOTOS) -> None:
        scan = ScanFolder(scan_dir, ReadOptions(detections=False))
        frames = scan.frames
        if len(frames) > limit:
            keep = np.unique(np.linspace(0, len(frames) - 1, limit).round().astype(int))
            frames = [frames[k] for k in keep]
        self.root = scan.root
        self.photos: list[Photo] = []
        for index, depth_path, color_path, pose in frames:
            with Image.open(color_path) as image:
                width, height = image.size
            if scan.K_color_file is not None:
                K = scan.K_color_file
            else:
                with Image.open(depth_path) as depth:
                    dw, dh = depth.size
                K = scale_intrinsics(scan.K_depth, width / dw, height / dh)
            c2w = scan_to_stage @ pose
            u, _, vt = np.linalg.svd(c2w[:3, :3])
            c2w[:3, :3] = u @ vt
            self.photos.append(Photo(index, color_path, Camera(np.asarray(K, dtype=np.float64), c2w, (width, height))))
        self._cache: dict[tuple[int, str], bytes] = {}
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self.photos)

    def jpeg(self, k: int, thumbnail: bool) -> bytes:
        """Photo ``k`` (position in ``photos``) as JPEG bytes: full size, or a thumbnail ``THUMB_WIDTH`` wide."""
        key = (k, "thumb" if thumbnail else "full")
        with self._lock:
            if key in self._cache:
                return self._cache[key]
        photo = self.photos[k]
        try:
            with Image.open(photo.path) as image:
                if thumbnail:
                    image.draft("RGB", (THUMB_WIDTH, THUMB_WIDTH))
                rgb = image.convert("RGB")
                if thumbnail:
                    rgb.thumbnail((THUMB_WIDTH, THUMB_WIDTH * 4))
                buf = io.BytesIO()
                rgb.save(buf, "JPEG", quality=80 if thumbnail else 90)
        except (OSError, SyntaxError, ValueError) as exc:
            raise InputError(photo.path, f"cannot read photo ({exc})") from None
        data = buf.getvalue()
        with self._lock:
            if not thumbnail or len(self._cache) < 4 * MAX_PHOTOS:
                self._cache[key] = data
        return data


def find_scan(stage_dir: Path, recorded: dict, given: Path | None) -> Path | None:
    """The scan folder a build came from: ``given`` (``--scan``), else a folder of the scan name the build recorded
    beside OUT or inside it (the scan's path itself is not recorded: a rebuild into another folder must give
    the same bytes); None when none is found."""
    if given is not None:
        return given
    candidates = []
    if recorded.get("scan"):
        candidates += [stage_dir.parent / str(recorded["scan"]), stage_dir / str(recorded["scan"])]
    for c in candidates:
        if (c / "pose").is_dir() and (c / "color").is_dir():
            return c.resolve()
    return None
