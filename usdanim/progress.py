"""Progress bars (rich) on stderr, quiet when not attached to a terminal unless asked."""

from __future__ import annotations

import heapq
import os
import sys
from collections.abc import Callable, Hashable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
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
    progress = _bars()
    with progress:
        task = progress.add_task(description, total=total)
        for item in items:
            yield item
            progress.advance(task)


def _bars() -> Progress:
    """A rich progress display on stderr (transient bars on a terminal, none elsewhere)."""
    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                    console=console, disable=not sys.stderr.isatty())  # fmt: skip


def cores() -> int:
    """The cores this process may use: its CPU affinity, or fewer where ``OMP_NUM_THREADS`` says so (a dataset
    worker sets it from the cores it was given)."""
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    asked = os.environ.get("OMP_NUM_THREADS", "")
    return max(1, min(n, int(asked))) if asked.isdigit() else max(1, n)


Task = tuple[tuple, Hashable, Callable[[], object]]  # (priority: lowest first, key, the work)


def track_tasks(tasks: list[Task], then: Callable[[Hashable, dict], list[Task]], description: str) -> dict:
    """Run ``tasks`` on ``cores()`` threads, at most that many at once, each free thread taking the waiting task of
    lowest priority; as each finishes, ``then(its key, the results so far)`` may add tasks (work that waited on
    it). {key: result}, with a progress bar whose total grows with the tasks added. A task's exception is raised
    here. For per-object work that spends its time in compiled code (mesh booleans, decimation, ray casting, k-d
    trees, numba), some of it waiting on other parts."""
    waiting: list = []
    count = 0

    def add(new: list[Task]) -> None:
        nonlocal count
        for priority, key, work in new:
            heapq.heappush(waiting, (priority, count, key, work))
            count += 1

    add(tasks)
    results: dict = {}
    workers = cores()
    progress = _bars()
    with progress, ThreadPoolExecutor(max_workers=workers) as pool:
        bar = progress.add_task(description, total=count)

        def finished(key: Hashable, result: object) -> None:
            results[key] = result
            add(then(key, results))
            progress.update(bar, total=count, advance=1)

        running: dict = {}
        while waiting or running:
            while waiting and len(running) < workers:
                _, _, key, work = heapq.heappop(waiting)
                if workers == 1:  # here, in order (and seen by a profiler)
                    finished(key, work())
                else:
                    running[pool.submit(work)] = key
            if running:
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in done:
                    finished(running.pop(future), future.result())
    return results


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
