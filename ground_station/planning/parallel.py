"""The planner's independent pieces of work on a process per core (the same answers as
in one process, in the same order)."""
from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Callable, Iterable, Iterator

MAX_WORKERS = 4
_shared = None                   # a worker's copy of what every call needs


def _keep(shared) -> None:
    global _shared
    _shared = shared


def _call(job: tuple) -> object:
    fn, item = job
    return fn(item, _shared)


def parallel_map(fn: Callable, items: Iterable, shared, serial_below: int, chunksize: int = 8) -> Iterator:
    """``fn(item, shared)`` for each item, in order: here for fewer than ``serial_below``
    items or one core, else in forked processes that get ``shared`` once."""
    items = list(items)
    workers = min(os.cpu_count() or 1, MAX_WORKERS)
    if len(items) < serial_below or workers < 2:
        yield from (fn(item, shared) for item in items)
        return
    with ProcessPoolExecutor(workers, mp_context=get_context("fork"), initializer=_keep, initargs=(shared,)) as pool:
        yield from pool.map(_call, [(fn, item) for item in items], chunksize=chunksize)
