"""Write files and whole output folders atomically: temporary name first, then rename into place."""

from __future__ import annotations

import contextlib
import ctypes
import errno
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
def staged_directory(target: str | Path, beside: str | Path | None = None) -> Iterator[Path]:
    """Build a whole output folder under a temporary sibling, then put it in place of ``target`` in one step.

    Files already in ``target`` that the build does not write are kept (hard-linked into the new folder); files it
    writes replace the old ones. The new folder and the old one are exchanged by one ``renameat2(RENAME_EXCHANGE)``,
    so a run killed at any moment leaves either the old folder or the new one, never a mix; where the file system
    cannot exchange, two renames (and the next run puts the old folder back if it was killed between them). A run
    started from inside ``target`` renames file by file instead, so that the shell it was started from is not
    left in a removed folder. On error nothing in ``target`` is touched and the staging folder is removed. The
    staging folder lies in ``beside`` (default: ``target``'s parent; the same file system), named after
    ``target``'s path from there (``.out.shots.*.partial`` for ``out/shots``), so runs into other folders beside it
    never take it for theirs.
    """
    target = Path(target).resolve()
    beside = target.parent if beside is None else Path(beside).resolve()
    target.parent.mkdir(parents=True, exist_ok=True)
    beside.mkdir(parents=True, exist_ok=True)
    label = ".".join(target.relative_to(beside).parts)
    _recover(target, beside, label)
    stage = Path(tempfile.mkdtemp(prefix=f".{label}.", suffix=".partial", dir=beside))
    try:
        yield stage
        if target.exists():
            _keep_the_rest(target, stage)
            os.chmod(stage, target.stat().st_mode & 0o7777)
        else:
            os.chmod(stage, 0o777 & ~_umask())
        checkpoint("commit")
        if target == Path.cwd() or target in Path.cwd().parents:
            _move_files(stage, target)
        else:
            _put_in_place(stage, target, beside, label)
        checkpoint("committed")
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _recover(target: Path, beside: Path, label: str) -> None:
    """Under OUT's lock: remove killed runs' staging folders, and put back a folder that a killed two-rename swap
    left aside."""
    for stale in beside.glob(f".{label}.*.partial"):
        if _partial_is_stale(stale):
            shutil.rmtree(stale, ignore_errors=True)
    for old in sorted(beside.glob(f".{label}.*.old")):
        if target.exists():
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(old, target)


def _keep_the_rest(target: Path, stage: Path) -> None:
    """Link every file of ``target`` that the run did not write into ``stage`` (a copy where links fail)."""
    for src in sorted(target.rglob("*")):
        dst = stage / src.relative_to(target)
        if dst.exists() or dst.is_symlink():
            continue
        if src.is_symlink():
            os.symlink(os.readlink(src), dst)
        elif src.is_dir():
            dst.mkdir()
            os.chmod(dst, src.stat().st_mode & 0o7777)
        else:
            try:
                os.link(src, dst)
            except OSError:
                shutil.copy2(src, dst)


def _move_files(stage: Path, target: Path) -> None:
    target.mkdir(parents=True, exist_ok=True)
    for src in sorted(stage.rglob("*")):
        dst = target / src.relative_to(stage)
        if src.is_dir() and not src.is_symlink():
            dst.mkdir(exist_ok=True)
        elif not (dst.exists() and os.path.samefile(src, dst)):  # a kept file links to itself
            os.replace(src, dst)


def _put_in_place(stage: Path, target: Path, beside: Path, label: str) -> None:
    """Rename ``stage`` to ``target``; an existing ``target`` ends up at ``stage``'s name (and is removed)."""
    if not target.exists():
        os.rename(stage, target)
        return
    if _exchange(stage, target):
        return
    aside = Path(tempfile.mkdtemp(prefix=f".{label}.", suffix=".old", dir=beside))
    os.rmdir(aside)
    os.rename(target, aside)
    os.rename(stage, target)
    shutil.rmtree(aside, ignore_errors=True)


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux ``renameat2`` with ``RENAME_EXCHANGE``); False where it is not there."""
    renameat2 = getattr(ctypes.CDLL(None, use_errno=True), "renameat2", None)
    if renameat2 is None:
        return False
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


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
