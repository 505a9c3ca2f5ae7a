"""Image file I/O: colour JPEG/PNG, 16-bit depth PNG, 8-bit mask PNG. Plain PNGs (grey or RGB, 8 or 16 bits)
are decoded by imagecodecs (its libpng, over the system zlib): a 640 x 480 depth PNG of 340 KB in 4.4 ms where
OpenImageIO took 6-9. The rest goes through OpenImageIO, JPEG colour through Pillow (``read_color``)."""

from __future__ import annotations

import threading
import zlib
from pathlib import Path

import imagecodecs
import numpy as np
import OpenImageIO as oiio
from PIL import Image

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
    try:
        with open(path, "rb") as file:  # the rest of a PNG only: OpenImageIO reads other files itself
            data = _PNG + file.read() if file.read(8) == _PNG else None
    except OSError as exc:
        raise InputError(path, f"cannot read image ({exc.strerror or type(exc).__name__})") from None
    if data is not None:
        if problem := _png_problem(data):
            raise InputError(path, f"corrupt image ({problem})")
        if _plain_png(data):
            try:
                return imagecodecs.png_decode(data)
            except (RuntimeError, ValueError) as exc:  # imagecodecs.PngError (a RuntimeError): libpng's reason
                raise InputError(path, f"corrupt image ({str(exc).strip() or type(exc).__name__})") from None
    with _OIIO_LOCK:
        return _read_image(path)


_PNG = b"\x89PNG\r\n\x1a\n"


def _png_problem(data: bytes) -> str | None:
    """Why a PNG's chunks are broken (cut short, a checksum wrong, no end), None when they are whole: checked here,
    as libpng (under both decoders) prints its own complaint to stderr beside the one line we give."""
    view, at = memoryview(data), 8
    while at + 12 <= len(data):
        length, kind = int.from_bytes(view[at : at + 4], "big"), bytes(view[at + 4 : at + 8])
        end = at + 12 + length
        name = kind.decode("latin-1")
        if end > len(data):
            return f"cut short in its {name!r} chunk at byte {at}"
        if zlib.crc32(view[at + 4 : end - 4]) != int.from_bytes(view[end - 4 : end], "big"):
            return f"its {name!r} chunk at byte {at} fails its checksum"
        if kind == b"IEND":
            return None
        at = end
    return f"cut short at byte {len(data)}, before its end chunk"


def _plain_png(data: bytes) -> bool:
    """Whether a whole PNG's ``data`` holds grey or RGB pixels of 8 or 16 bits (its header: bit depth at byte 24,
    colour type at 25), which libpng gives as they are stored. Not with alpha: OpenImageIO premultiplies colour by
    it, and the rest of the reader was written against that."""
    return data[12:16] == b"IHDR" and len(data) > 26 and data[24] in (8, 16) and data[25] in (0, 2)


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
    """Resize (h, w[, c]) uint8 pixels to (height, width[, c]).

    Pixel centres map as (u + 0.5) · w / width − 0.5, so the image edges stay aligned. Bilinear (Pillow,
    antialiased when shrinking), except for a near-identity change of at most 2 % (e.g. a 648×484 scaled JPEG
    decode to 640×480): there bilinear would only blur, and each output pixel takes the input pixel under its
    centre (off by < 0.5 px, a tenth of the time).
    """
    h, w = pixels.shape[:2]
    if (w, h) == (width, height):
        return pixels
    if max(abs(w / width - 1), abs(h / height - 1)) <= 0.02:
        rows = np.minimum(((np.arange(height) + 0.5) * (h / height)).astype(np.intp), h - 1)
        cols = np.minimum(((np.arange(width) + 0.5) * (w / width)).astype(np.intp), w - 1)
        return np.take(np.take(pixels, rows, axis=0), cols, axis=1)  # 5× faster than one 2-D fancy index
    return np.asarray(Image.fromarray(pixels).resize((width, height), Image.Resampling.BILINEAR))


def read_color(path: str | Path, width: int, height: int) -> tuple[np.ndarray, tuple[int, int]]:
    """Read a colour image as (h, w, 3) uint8 RGB near (width, height), and its stored (width, height).

    JPEGs are decoded by libjpeg-turbo's scaled inverse DCT (through Pillow: OpenImageIO has no reduced-size
    JPEG decode) at the smallest 1/2^k of the stored size not below the target, and kept at that size: a ScanNet
    1296×968 frame decodes at 648×484 in 8 ms where a full decode takes 19 and resizing it to 640×480 7 more; the
    caller samples it with its own K (``scale_intrinsics``). Other formats are read by OpenImageIO and resized to
    (width, height). Grey images are repeated to RGB, 16-bit ones shifted to 8 bits, alpha dropped.
    ``InputError`` names a missing or corrupt file.
    """
    path = Path(path)
    if path.suffix.lower() in (".jpg", ".jpeg"):
        try:
            with Image.open(path) as image:
                size = image.size
                image.draft("RGB", (width, height))
                pixels = np.asarray(image if image.mode == "RGB" else image.convert("RGB"))
        except (OSError, SyntaxError, ValueError) as exc:
            raise InputError(path, f"corrupt image ({str(exc).strip() or type(exc).__name__})") from None
        return pixels, size
    pixels = read_image(path)
    size = (pixels.shape[1], pixels.shape[0])
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    if pixels.shape[2] < 3:
        pixels = np.repeat(pixels[..., :1], 3, axis=2)
    pixels = pixels[..., :3]
    if pixels.dtype != np.uint8:
        pixels = (pixels >> 8).astype(np.uint8)
    return resize(np.ascontiguousarray(pixels), width, height), size


def scale_intrinsics(K: np.ndarray, sx: float, sy: float) -> np.ndarray:
    """(3, 3) intrinsics of an image resized by (sx, sy), pixel centres kept aligned (see ``resize``)."""
    k = np.array(K, dtype=np.float64)
    k[0, 0], k[0, 1], k[0, 2] = k[0, 0] * sx, k[0, 1] * sx, (k[0, 2] + 0.5) * sx - 0.5
    k[1, 1], k[1, 2] = k[1, 1] * sy, (k[1, 2] + 0.5) * sy - 0.5
    return k
