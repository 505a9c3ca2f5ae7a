"""Image file I/O through OpenImageIO: colour JPEG/PNG, 16-bit depth PNG, 8-bit mask PNG."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from ..atomic import temporary_path
from ..errors import InputError

# OpenImageIO's Python image input/output objects crash when used from two threads at once (seen with
# concurrent PNG writes): every call into them holds this lock. Decoding itself is short next to our work.
_OIIO_LOCK = threading.Lock()


def read_image(path: str | Path) -> np.ndarray:
    """Read an image in its native type: (h, w) or (h, w, c) uint8 / uint16.

    Raises ``InputError`` naming the file when it is missing, truncated or not an image.
    """
    path = Path(path)
    with _OIIO_LOCK:
        return _read_image(path)


def _read_image(path: Path) -> np.ndarray:
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise InputError(path, f"cannot read image ({oiio.geterror().strip() or 'unknown format'})")
    try:
        spec = inp.spec()
        fmt = oiio.UINT16 if spec.format == oiio.TypeDesc("uint16") else oiio.UINT8
        pixels = inp.read_image(0, 0, 0, spec.nchannels, fmt)
        if pixels is None or inp.has_error:
            raise InputError(path, f"corrupt image ({inp.geterror().strip() or 'read failed'})")
    finally:
        inp.close()
    pixels = np.asarray(pixels)
    if pixels.ndim == 3 and pixels.shape[2] == 1:
        pixels = pixels[..., 0]
    return pixels


def write_image(path: str | Path, pixels: np.ndarray, quality: int = 92) -> None:
    """Write uint8/uint16 pixels (h, w) or (h, w, c) atomically; format from the suffix (JPEG quality given)."""
    path = Path(path)
    if pixels.ndim == 2:  # OpenImageIO misreads 2-D arrays (strides of a 3-D one): always pass (h, w, c)
        pixels = pixels[..., None]
    pixels = np.ascontiguousarray(pixels)
    channels = pixels.shape[2]
    fmt = oiio.UINT16 if pixels.dtype == np.uint16 else oiio.UINT8
    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], channels, fmt)
    if path.suffix.lower() in (".jpg", ".jpeg"):
        spec.attribute("Compression", f"jpeg:{quality}")
    with temporary_path(path) as tmp, _OIIO_LOCK:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None or not out.open(str(tmp), spec):
            raise OSError(f"{path}: cannot write image ({oiio.geterror()})")
        try:
            if not out.write_image(pixels):
                raise OSError(f"{path}: cannot write image ({out.geterror()})")
        finally:
            out.close()


def resize(pixels: np.ndarray, width: int, height: int) -> np.ndarray:
    """Resize (h, w[, c]) uint8 pixels to (height, width[, c]) by bilinear sampling at output pixel centres.

    Pixel centres map as (u + 0.5) · w / width − 0.5, so the image edges stay aligned (OpenCV ``INTER_LINEAR``).
    Fast enough to run per frame (~10 ms for 1296×968 → 640×480).
    """
    h, w = pixels.shape[:2]
    if (w, h) == (width, height):
        return pixels

    def axis(n_out: int, n_in: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x = (np.arange(n_out) + 0.5) * (n_in / n_out) - 0.5
        x = np.clip(x, 0, n_in - 1)
        i0 = np.floor(x).astype(np.intp)
        i1 = np.minimum(i0 + 1, n_in - 1)
        return i0, i1, (x - i0).astype(np.float32)

    y0, y1, fy = axis(height, h)
    x0, x1, fx = axis(width, w)
    src = pixels.astype(np.float32)
    if src.ndim == 2:
        src = src[..., None]
    fx = fx[None, :, None]
    top = src[y0][:, x0] * (1 - fx) + src[y0][:, x1] * fx
    bottom = src[y1][:, x0] * (1 - fx) + src[y1][:, x1] * fx
    out = top * (1 - fy[:, None, None]) + bottom * fy[:, None, None]
    out = np.clip(out + 0.5, 0, 255).astype(np.uint8)
    return out[..., 0] if pixels.ndim == 2 else out
