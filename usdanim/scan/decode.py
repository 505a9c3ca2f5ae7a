"""Decoding one frame's files: a plain function (``decode_frame``), so that it runs in a worker process, and the
slots of the shared-memory ring that such a worker decodes into (``decode_into``, read back by ``read_slot``)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from multiprocessing import shared_memory
from pathlib import Path
from typing import TYPE_CHECKING

import numba
import numpy as np

from ..errors import InputError
from ..forked import watch_parent
from .detections import FrameDetections, read_detections
from .images import read_color, read_image

if TYPE_CHECKING:
    from .reader import ReadOptions

_ATTACHED: dict[str, shared_memory.SharedMemory] = {}


def start_decoder() -> None:
    """A decoding process's start: it yields the CPU to the integrating process's threads when both want it, and
    ends when that process is gone (``forked.watch_parent``). At nice 10, not 5: a decoder that takes a core from
    one of Open3D's threads holds up its whole parallel integration, and the instance step with it, while the
    ring's frames let the decoders wait (alternating builds on two cores: fusion and instances of a 236-frame
    bedroom 6.8 -> 6.0 s, a living room's 7.2 -> 6.8, medians of 6 and 8; the fusion bench's step 25-28 -> 22
    ms a frame)."""
    os.nice(10)
    watch_parent()


Shapes = tuple  # a ring slot's (depth (h, w), colour (hc, wc, 3), detection mask (hm, wm) or None) shapes


def slot_bytes(shapes: Shapes) -> int:
    """The bytes of one ring slot: uint16 depth, uint8 colour and, where the scan has detections, uint8 mask."""
    depth, color, mask = shapes
    return 2 * int(np.prod(depth)) + int(np.prod(color)) + (int(np.prod(mask)) if mask is not None else 0)


def _slot_views(buf, offset: int, shapes: Shapes) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    depth_shape, color_shape, mask_shape = shapes
    depth = np.ndarray(depth_shape, dtype=np.uint16, buffer=buf, offset=offset)
    color = np.ndarray(color_shape, dtype=np.uint8, buffer=buf, offset=offset + depth.nbytes)
    mask = None
    if mask_shape is not None:
        mask = np.ndarray(mask_shape, dtype=np.uint8, buffer=buf, offset=offset + depth.nbytes + color.nbytes)
    return depth, color, mask


def read_slot(buf, offset: int, shapes: Shapes, file_size, dets) -> tuple:
    """The parent's side: a frame decoded into its slot, as ``decode_frame`` returns it, copied out of the ring
    (its slot is decoded into again ``prefetch`` frames on). ``dets``: as the worker sent them, the mask left in
    the slot where ``decode_into`` put it there."""
    depth, color, mask = _slot_views(buf, offset, shapes)
    if isinstance(dets, _MaskInSlot):
        dets = FrameDetections(mask.copy(), dets.detections, dets.areas)  # type: ignore[union-attr]
    return depth.copy(), color.copy(), file_size, dets


@dataclass(frozen=True)
class _MaskInSlot:
    """A frame's detections sent without their mask, which is in the frame's ring slot: pickling a 1296 × 968 mask
    took the decoder 1 ms a frame, before the pipe carried its 1.25 MB to the integrating process. ``areas``: as
    ``FrameDetections`` counted them."""

    detections: tuple
    areas: np.ndarray


def decode_into(name: str, offset: int, shapes: Shapes, *job):
    """Worker-process side: decode one frame into its ring slot; returns ``("slot", file size, detections)``, a
    corrupt marker, or everything itself when the images' shapes differ from the ring's."""
    decoded = decode_frame(*job)
    if isinstance(decoded, str):
        return decoded
    depth, color, file_size, dets = decoded
    if (depth.shape, color.shape) != shapes[:2]:
        return decoded
    shm = _ATTACHED.get(name)
    if shm is None:  # the parent owns and unlinks the block (a forked child shares its resource tracker)
        shm = _ATTACHED[name] = shared_memory.SharedMemory(name=name)
    d, c, m = _slot_views(shm.buf, offset, shapes)
    d[...] = depth
    c[...] = color
    if m is not None and isinstance(dets, FrameDetections) and dets.mask.shape == m.shape:
        m[...] = dets.mask
        dets = _MaskInSlot(dets.detections, dets.areas)
    return ("slot", file_size, dets)


def read_depth(path: Path) -> np.ndarray:
    """(h, w) uint16 depth image; ``InputError`` naming the file when it is not one."""
    raw = read_image(path)
    if raw.ndim != 2 or raw.dtype != np.uint16:
        raise InputError(path, f"depth must be a single-channel 16-bit PNG, got {raw.dtype} with shape {raw.shape}")
    return raw


def decode_detections(label_path: Path | None, mask_path: Path | None) -> FrameDetections | str | None:
    """The frame's detections, None when it has none, or the one-line problem of a malformed file."""
    if label_path is None or not label_path.exists():
        return None
    try:
        return read_detections(label_path, mask_path)
    except InputError as exc:
        return str(exc)


def decode_frame(depth_path: Path, color_path: Path, label_path: Path | None, mask_path: Path | None,
                 options: ReadOptions, color_size: tuple[int, int] | None = None) -> tuple | str:  # fmt: skip
    """Decode one frame: (depth uint16 with out-of-range values zeroed, colour (h, w, 3) uint8 RGB near
    ``color_size`` (default: the depth image's), the colour file's (width, height), detections:
    ``FrameDetections``, None, or the problem of a malformed file as one line).

    Returns ``"depth"`` or ``"color"`` for a corrupt file when ``options.skip_corrupt``; raises otherwise.
    A plain function, so that it runs in a worker process.
    """
    try:
        raw = read_depth(depth_path)
    except InputError:
        if options.skip_corrupt:
            return "depth"
        raise
    try:
        color, file_size = read_color(color_path, *(color_size or (raw.shape[1], raw.shape[0])))
    except InputError:
        if options.skip_corrupt:
            return "color"
        raise
    depth = in_range(raw, options.depth_min * options.depth_scale, options.depth_max * options.depth_scale)
    return depth, color, file_size, decode_detections(label_path, mask_path)


def in_range(raw: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """(h, w) uint16: the depth image ``raw`` (h, w) uint16 with 0 where it is under ``lo``, over ``hi`` (both in
    its units) or 65535 (the sensor's no-reading value). One compiled pass: numpy's comparisons against floats
    took 2.2 ms a 640 × 480 frame, this 0.04."""
    bottom = max(0, math.ceil(lo))  # an integer is under lo exactly when it is under ceil(lo)
    top = min(65534, math.floor(hi))
    return _in_range(np.ascontiguousarray(raw, dtype=np.uint16), bottom, top)


@numba.njit(cache=True, nogil=True)
def _in_range(raw: np.ndarray, bottom: int, top: int) -> np.ndarray:
    out = np.empty_like(raw)
    flat, kept = raw.ravel(), out.ravel()
    for i in range(flat.size):
        v = flat[i]
        kept[i] = v if bottom <= v <= top else 0
    return out
