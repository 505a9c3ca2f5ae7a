"""Progress bars (rich) on stderr, quiet when not attached to a terminal unless asked."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

T = TypeVar("T")
R = TypeVar("R")

console = Console(stderr=True, highlight=False)


def track(items: Iterable[T], description: str, total: int | None = None) -> Iterator[T]:
    """Iterate ``items`` with a progress bar named ``description`` (transient bars on a terminal)."""
    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    progress = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        disable=not sys.stderr.isatty(),
    )
    with progress:
        task = progress.add_task(description, total=total)
        for item in items:
            yield item
            progress.advance(task)


def cores() -> int:
    """The cores this process may use: its CPU affinity, or fewer where ``OMP_NUM_THREADS`` says so (a dataset
    worker sets it from the cores it was given)."""
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    asked = os.environ.get("OMP_NUM_THREADS", "")
    return max(1, min(n, int(asked))) if asked.isdigit() else max(1, n)


def track_map(fn: Callable[[T], R], items: list[T], description: str) -> list[R]:
    """``[fn(item) for item in items]`` on ``cores()`` threads, in order, with a progress bar: for per-object work
    that spends its time in compiled code (mesh booleans, decimation, ray casting, k-d trees)."""
    if cores() == 1 or len(items) < 2:
        return [fn(item) for item in track(items, description)]
    with ThreadPoolExecutor(max_workers=min(cores(), len(items))) as pool:
        return list(track(pool.map(fn, items), description, total=len(items)))


def info(message: str) -> None:
    """Print one log line to stderr."""
    console.print(message, soft_wrap=True)


class status:
    """A spinner with a message while a step of unknown length runs (on a terminal)."""

    def __init__(self, message: str) -> None:
        self._status = console.status(message) if sys.stderr.isatty() else None

    def __enter__(self) -> status:
        if self._status is not None:
            self._status.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        if self._status is not None:
            self._status.__exit__(*exc)
