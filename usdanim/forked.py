"""Forked worker processes (the frame decoders, CoACD's isolated runs) wherever a build runs: also inside a
daemonic process, which a ``dask worker`` is by default, and never outliving the process that forked them."""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def children_allowed() -> Iterator[None]:
    """While inside, this process may start child processes even when it is daemonic. multiprocessing refuses a
    daemonic process children ("daemonic processes are not allowed to have children"), lest they outlive it; ours
    end with their pool, and with ``watch_parent`` when the process is killed."""
    me = multiprocessing.current_process()
    daemonic = me.daemon
    me._config["daemon"] = False
    try:
        yield
    finally:
        me._config["daemon"] = daemonic


def watch_parent() -> None:
    """In a forked child (a pool's initializer): end it when the process that forked it is gone. A process killed
    mid-build (out of memory, a Dask worker stopped) leaves its pool's children waiting on a queue whose other end
    their siblings, forked from it, still hold open: without the watch they would wait for ever."""
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="usdanim-parent-watch", daemon=True).start()
