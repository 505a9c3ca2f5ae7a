"""Read a ScanNet-layout scan folder: frame discovery, intrinsics, poses and decoded RGB-D frames.

Camera axes are OpenCV (x right, y down, z forward); poses are camera-to-world 4×4 in the scan's pose frame,
metres. Depth images are uint16 in units of 1/``depth_scale`` metres; 0 and 65535 mean no depth.
"""

from __future__ import annotations

import math
import multiprocessing
import re
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import shared_memory
from pathlib import Path

import numpy as np
from PIL import Image

from ..errors import InputError
from ..forked import children_allowed
from ..progress import cores
from .decode import decode_frame, decode_into, read_depth, read_slot, slot_bytes, start_decoder
from .detections import FrameDetections, prediction_files
from .images import scale_intrinsics

_INDEX = re.compile(r"^(?:frame-)?(\d+)$")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


@dataclass(frozen=True)
class ReadOptions:
    """How to read a scan: every ``frame_step``-th frame, depth units and range, strictness."""

    frame_step: int = 1
    depth_scale: float = 1000.0
    depth_max: float = 5.0
    depth_min: float = 0.1
    skip_corrupt: bool = False
    detections: bool = True  # read prediction/ when the scan has it
    # The colour detail wanted (m) at depth_max: fusion's voxel size, which no finer colour survives. Colour is then
    # decoded at the smallest size whose pixel at depth_max is no larger (a ScanNet frame at 2 cm voxels: 1/4,
    # 324×242); 0: at about the depth image's size.
    color_pixel: float = 0.0


@dataclass
class Frame:
    """One decoded RGB-D frame.

    depth_raw: (h, w) uint16 in units of 1/depth_scale metres, 0 = none (also outside [depth_min, depth_max]).
    color: (hc, wc, 3) uint8 RGB near ``ScanFolder.color_size`` (the voxel's detail; by default the depth image's
    size): a JPEG at the smallest 1/2^k of its stored size not below it, unresampled, other formats resized to it
    (``read_color``). K_color: (3, 3) of ``color``.
    K_color_file: (3, 3) of the colour file at its stored size, the pixel frame of the detections: the colour
    intrinsics, or the depth intrinsics scaled to that size when the scan has none. pose: (4, 4) float64
    camera-to-world (both cameras share it, as in ScanNet exports).
    """

    index: int
    stem: str
    depth_raw: np.ndarray
    depth_scale: float
    color: np.ndarray
    K_color: np.ndarray
    K_color_file: np.ndarray
    pose: np.ndarray
    detections: FrameDetections | None = None

    @property
    def depth(self) -> np.ndarray:
        """(h, w) float32 metres, 0 = none (``instances._frame_cells`` converts each pixel it reads alone as this
        does)."""
        return self.depth_raw.astype(np.float32) / np.float32(self.depth_scale)


@dataclass
class SkipLog:
    """What was skipped and why, for the one summary line."""

    reasons: dict[str, list[str]] = field(default_factory=dict)

    def add(self, reason: str, item: str) -> None:
        self.reasons.setdefault(reason, []).append(item)

    @property
    def count(self) -> int:
        return sum(len(v) for v in self.reasons.values())

    def summary(self, what: str = "frames") -> str:
        """``"skipped 3 frames: 2 non-finite pose (pose/4.txt, pose/9.txt), 1 missing depth (17)"``."""
        if not self.reasons:
            return f"skipped 0 {what}"
        parts = []
        for reason, items in sorted(self.reasons.items()):
            shown = ", ".join(items[:4]) + (", ..." if len(items) > 4 else "")
            parts.append(f"{len(items)} {reason} ({shown})")
        return f"skipped {self.count} {what}: " + "; ".join(parts)


def _index_files(folder: Path, suffixes: tuple[str, ...]) -> dict[int, Path]:
    out: dict[int, Path] = {}
    if not folder.is_dir():
        return out
    for p in folder.iterdir():
        if p.suffix.lower() in suffixes:
            m = _INDEX.match(p.stem)
            if m:
                out.setdefault(int(m.group(1)), p)
    return out


def read_matrix(path: Path, what: str) -> np.ndarray:
    """Parse a whitespace-separated matrix file; ``InputError`` naming the file when it is not numbers."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputError(path, f"{what} file is missing") from None
    except OSError as exc:
        raise InputError(path, f"cannot read {what} file ({exc.strerror})") from None
    rows = [line.split() for line in text.splitlines() if line.strip()]
    try:
        values = np.array([[float(v) for v in row] for row in rows], dtype=np.float64)
    except ValueError:
        raise InputError(path, f"{what} file is not a matrix of numbers") from None
    if values.ndim != 2 or len({len(r) for r in rows}) != 1:
        raise InputError(path, f"{what} file has rows of different lengths")
    return values


def read_intrinsics(path: Path) -> np.ndarray:
    """(3, 3) K from a 4×4 (ScanNet) or 3×3 intrinsic file, checked for plausibility."""
    m = read_matrix(path, "intrinsic")
    if m.shape not in ((4, 4), (3, 3), (3, 4)):
        raise InputError(path, f"intrinsic matrix must be 4x4 or 3x3, got {m.shape[0]}x{m.shape[1]}")
    k = m[:3, :3]
    if not np.all(np.isfinite(k)) or k[0, 0] <= 0 or k[1, 1] <= 0 or k[0, 1] != 0 or np.any(k[2] != [0, 0, 1]):
        raise InputError(path, "intrinsic matrix is not a pinhole K (fx, fy > 0, last row 0 0 1)")
    return k


class ScanFolder:
    """A scan folder: the list of frames with colour, depth and pose, and the depth camera's intrinsics."""

    def __init__(self, root: str | Path, options: ReadOptions = ReadOptions()) -> None:
        root = Path(root)
        if not root.exists():
            raise InputError(root, "scan folder does not exist")
        if not root.is_dir():
            raise InputError(root, "scan folder is not a folder")
        for sub in ("depth", "pose"):
            if not (root / sub).is_dir():
                raise InputError(root / sub, "missing: a ScanNet-layout scan needs color/, depth/, pose/, intrinsic/")
        if options.frame_step < 1:
            raise InputError(None, "--frame-step must be at least 1")
        if not options.depth_scale > 0:
            raise InputError(None, "--depth-scale must be positive")
        self.root = root
        self.options = options
        self.K_depth = read_intrinsics(root / "intrinsic" / "intrinsic_depth.txt")
        color_k = root / "intrinsic" / "intrinsic_color.txt"
        self.K_color_file = read_intrinsics(color_k) if color_k.exists() else None  # stored colour's K, or None
        self.skipped = SkipLog()
        self.detection_problems = SkipLog()
        self.has_predictions = options.detections and (root / "prediction").is_dir()
        depth = _index_files(root / "depth", (".png",))
        color = _index_files(root / "color", IMAGE_SUFFIXES)
        pose = _index_files(root / "pose", (".txt",))
        indices = sorted(set(depth) | set(color) | set(pose))[:: options.frame_step]
        self.frames: list[tuple[int, Path, Path, np.ndarray]] = []
        for i in indices:
            if i not in pose:
                self.skipped.add("missing pose", str(i))
                continue
            if i not in depth:
                self.skipped.add("missing depth", str(i))
                continue
            if i not in color:
                self.skipped.add("missing colour", str(i))
                continue
            m = read_matrix(pose[i], "pose")
            if m.shape != (4, 4):
                raise InputError(pose[i], f"pose must be a 4x4 matrix, got {m.shape[0]}x{m.shape[1]}")
            if not np.all(np.isfinite(m)):
                self.skipped.add("non-finite pose", f"pose/{pose[i].name}")
                continue
            if not np.allclose(m[3], [0, 0, 0, 1], atol=1e-6) or abs(np.linalg.det(m[:3, :3]) - 1) > 1e-3:
                raise InputError(pose[i], "pose is not a rigid camera-to-world transform")
            self.frames.append((i, depth[i], color[i], m))
        if not self.frames:
            raise InputError(root, f"no valid frame ({self.skipped.summary()})")
        self._color_size: tuple[tuple[int, int] | None] | None = None  # (the size,) once asked

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def poses(self) -> np.ndarray:
        """(n, 4, 4) camera-to-world poses of the valid frames, in order."""
        return np.stack([f[3] for f in self.frames])

    def check_depth_units(self, samples: int = 5) -> None:
        """Fail early when the depth images' units do not match ``depth_scale`` (e.g. metres stored as uint16)."""
        picks = np.linspace(0, len(self.frames) - 1, min(samples, len(self.frames))).astype(int)
        medians = []
        for k in picks:
            path = self.frames[k][1]
            raw = self._read_depth_raw(path)
            if raw is None:
                continue
            valid = raw[(raw > 0) & (raw < 65535)]
            if valid.size > 100:
                medians.append(float(np.median(valid)) / self.options.depth_scale)
        if not medians:
            return
        median = float(np.median(medians))
        if median < 0.1:
            raise InputError(
                self.frames[picks[0]][1],
                f"depth looks like the wrong unit: median {median * 1000:.1f} mm at depth scale "
                f"{self.options.depth_scale:g} (metres stored as uint16?); pass --depth-scale",
            )
        if median > 20.0:
            raise InputError(
                self.frames[picks[0]][1],
                f"depth looks like the wrong unit: median {median:.1f} m at depth scale "
                f"{self.options.depth_scale:g}; pass --depth-scale",
            )

    def _read_depth_raw(self, path: Path) -> np.ndarray | None:
        try:
            return read_depth(path)
        except InputError:
            if self.options.skip_corrupt:
                return None
            raise

    def _frame(self, k: int, decoded: tuple | str) -> Frame | None:
        index, depth_path, color_path, pose = self.frames[k]
        if isinstance(decoded, str):
            path = depth_path if decoded == "depth" else color_path
            self.skipped.add(f"corrupt {'depth' if decoded == 'depth' else 'colour'}", str(path.relative_to(self.root)))
            return None
        depth, color, file_size, dets = decoded
        if isinstance(dets, str):
            self.detection_problems.add("malformed detections", dets)
            dets = None
        k_file = self._file_intrinsics(depth.shape, file_size)
        (h, w), (wc, hc) = color.shape[:2], file_size
        k_color = scale_intrinsics(k_file, w / wc, h / hc)
        return Frame(index, depth_path.stem, depth, self.options.depth_scale, color, k_color, k_file, pose, dets)

    def _file_intrinsics(self, depth_shape: tuple[int, ...], file_size: tuple[int, int]) -> np.ndarray:
        if self.K_color_file is not None:
            return self.K_color_file
        # No colour intrinsics: the colour image spans the depth camera's view, scaled to its size.
        return scale_intrinsics(self.K_depth, file_size[0] / depth_shape[1], file_size[1] / depth_shape[0])

    def iter_frames(self, prefetch: int = 6, processes: bool | None = None, decoders: int | None = None
                    ) -> Iterator[Frame]:  # fmt: skip
        """Decode frames ahead of the consumer, yielding them in order.

        Longer scans decode in worker processes (``decoders``: by default two, one on a single core) that write
        into a shared-memory ring: Open3D keeps Python's GIL while it integrates, so a decoding thread would wait
        for it instead of overlapping (measured: no overlap at all). Two decoders, not one: while the consumer
        integrates on every core, one decoder falls behind, and the consumer then waits for it with a core idle
        (on two cores, 4.5–5 s of a 14–17 s fusion loop over 295 frames; with two decoders 2.2 s of 12–14 s, the
        loop's and its decoding's CPU time over the two cores). Short scans, ``processes=False`` and platforms
        without ``fork`` decode on a worker thread.
        Corrupt images raise ``InputError`` naming the file unless ``skip_corrupt`` is set; then they are skipped
        and counted in ``skipped``.
        """
        if not self.frames:
            return
        if processes is None:
            processes = len(self.frames) > 40
        if processes and "fork" not in multiprocessing.get_all_start_methods():
            processes = False
        if processes:
            yield from self._iter_process(prefetch, min(2, cores()) if decoders is None else decoders)
            return
        with ThreadPoolExecutor(max_workers=1) as pool:
            jobs = [pool.submit(decode_frame, *self._job(k)) for k in range(min(prefetch, len(self.frames)))]
            for k in range(len(self.frames)):
                decoded = jobs.pop(0).result()
                if k + len(jobs) + 1 < len(self.frames):
                    jobs.append(pool.submit(decode_frame, *self._job(k + len(jobs) + 1)))
                frame = self._frame(k, decoded)
                if frame is not None:
                    yield frame

    def _job(self, k: int) -> tuple[Path, Path, Path | None, Path | None, ReadOptions, tuple[int, int] | None]:
        _, depth_path, color_path, _ = self.frames[k]
        label, mask = prediction_files(self.root, color_path.stem) if self.has_predictions else (None, None)
        return depth_path, color_path, label, mask, self.options, self.color_size()

    def color_size(self) -> tuple[int, int] | None:
        """The (width, height) colour is decoded near (``read_color``): where a pixel of the first frame's colour
        file at ``depth_max`` spans ``color_pixel`` metres; None (the depth image's size) when ``color_pixel`` is
        0 or the first frame's images cannot be opened (their frame is then skipped or reported as corrupt)."""
        if self._color_size is None:
            self._color_size = (self._detail_size(),) if self.options.color_pixel > 0 else (None,)
        return self._color_size[0]

    def _detail_size(self) -> tuple[int, int] | None:
        _, depth_path, color_path, _ = self.frames[0]
        try:
            with Image.open(color_path) as color, Image.open(depth_path) as depth:
                file_size, depth_size = color.size, depth.size
        except (OSError, SyntaxError, ValueError):
            return None
        fx = self._file_intrinsics((depth_size[1], depth_size[0]), file_size)[0, 0]
        scale = min(1.0, self.options.depth_max / self.options.color_pixel / fx)
        return max(1, math.ceil(file_size[0] * scale)), max(1, math.ceil(file_size[1] * scale))

    def _iter_process(self, prefetch: int, decoders: int) -> Iterator[Frame]:
        first = decode_frame(*self._job(0))
        if isinstance(first, str):  # corrupt first frame: size unknown, keep it simple
            yield from self.iter_frames(prefetch, processes=False)
            return
        mask = first[3].mask.shape if isinstance(first[3], FrameDetections) else None
        shapes = (first[0].shape, first[1].shape, mask)  # depth, colour and mask sizes of the ring's slots
        size = slot_bytes(shapes)
        ring = shared_memory.SharedMemory(create=True, size=size * prefetch)
        try:
            context = multiprocessing.get_context("fork")
            pool = ProcessPoolExecutor(max_workers=decoders, mp_context=context, initializer=start_decoder)
            with children_allowed(), pool:

                def submit(k: int):  # frame k's slot was last read as frame k - prefetch, before this is asked
                    return pool.submit(decode_into, ring.name, (k % prefetch) * size, shapes, *self._job(k))

                jobs = [submit(k) for k in range(1, min(prefetch, len(self.frames)))]
                frame = self._frame(0, first)
                if frame is not None:
                    yield frame
                for k in range(1, len(self.frames)):
                    decoded = jobs.pop(0).result()
                    if isinstance(decoded, tuple) and decoded[0] == "slot":
                        decoded = read_slot(ring.buf, (k % prefetch) * size, shapes, *decoded[1:])
                    nxt = k + len(jobs) + 1
                    if nxt < len(self.frames):
                        jobs.append(submit(nxt))
                    frame = self._frame(k, decoded)
                    if frame is not None:
                        yield frame
        finally:
            ring.close()
            ring.unlink()
