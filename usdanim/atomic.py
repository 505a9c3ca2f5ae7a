"""Write files and whole output folders atomically: temporary name first, then rename into place."""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import signal
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` via a temporary file in the same folder and an atomic rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes the file private (0600); an output is the user's usual
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text(path: str | Path, text: str) -> Path:
    """Write UTF-8 ``text`` (``\\n`` line ends) atomically."""
    return write_bytes(path, text.encode("utf-8"))


@contextlib.contextmanager
def temporary_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary file name beside ``path``; on success it is renamed onto ``path``.

    For writers that insist on a file name (OpenImageIO, USD). The suffix is kept so that format detection works.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


@contextlib.contextmanager
def staged_directory(target: str | Path) -> Iterator[Path]:
    """Build a whole output folder under a temporary sibling, then move it into ``target``.

    Files already in ``target`` that the build does not write are kept; files it writes replace the old ones
    only once everything succeeded. On error nothing in ``target`` is touched and the staging folder is removed.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    for stale in target.parent.glob(f".{target.name}.*.partial"):  # a killed run's: the caller holds OUT's lock
        if _partial_is_stale(stale):
            shutil.rmtree(stale, ignore_errors=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".partial", dir=target.parent))
    try:
        yield stage
        target.mkdir(parents=True, exist_ok=True)
        for src in sorted(stage.rglob("*")):
            if src.is_dir():
                continue
            dst = target / src.relative_to(stage)
            dst.parent.mkdir(parents=True, exist_ok=True)
            os.replace(src, dst)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


STALE_PARTIAL_S = 5.0  # a staging folder untouched this long under a lock we hold is a killed run's


def _partial_is_stale(path: Path) -> bool:
    try:
        return time.time() - path.stat().st_mtime > STALE_PARTIAL_S
    except FileNotFoundError:
        return False


@contextlib.contextmanager
def output_lock(out: str | Path) -> Iterator[Path]:
    """Hold ``.OUT.usdanim.lock`` beside the folder ``out`` while a run writes into it (``build``, ``sketch``, the
    drawing page's Save): a second run into the same folder gets one line naming the first run's pid
    (``InputError``). The lock is the kernel's (``flock``): a run that was killed holds none, so its lock file is
    taken over; the file is removed when the run ends. Beside OUT, so that a failed first build leaves no OUT."""
    from .errors import InputError

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    path = out.parent / f".{out.resolve().name}.usdanim.lock"
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 64, 0).decode(errors="replace").split()
        os.close(fd)
        pid = holder[0] if holder else "unknown"
        raise InputError(None, f"{out} is being written by another usdanim run, pid {pid}") from None
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield path
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        os.close(fd)


def checkpoint(name: str) -> None:
    """A test hook at a named point of a run: ``USDANIM_KILL_AT=name`` kills the process there (SIGKILL), and
    ``USDANIM_PAUSE_AT=name`` holds it there for ``USDANIM_PAUSE_S`` seconds (default 30)."""
    if os.environ.get("USDANIM_KILL_AT") == name:
        os.kill(os.getpid(), signal.SIGKILL)
    if os.environ.get("USDANIM_PAUSE_AT") == name:
        time.sleep(float(os.environ.get("USDANIM_PAUSE_S", "30")))
