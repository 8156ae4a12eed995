"""Running independent work items (photos, pages, chunks) on several threads.

Threads, not processes: the per-item work is Embree ray casting, OpenCV remapping and large numpy
operations, which release the GIL. Results come back in the order of the items, and every item
is computed the same way whatever the thread count, so the output does not depend on it.
"""

from __future__ import annotations

import os
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Callable, Iterable, Iterator, TypeVar

T = TypeVar("T")
R = TypeVar("R")


def resolve_threads(threads: int | None) -> int:
    """The thread count to use: ``threads``, or all cores this process may run on (None)."""
    if threads is not None:
        return max(1, int(threads))
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def thread_map(fn: Callable[[T], R], items: Iterable[T], threads: int | None = None) -> Iterator[R]:
    """``fn`` over ``items`` on ``threads`` threads; yields the results in the order of the items.

    At most ``2 x threads`` items are in flight at once, so a caller that streams (photos read
    one by one) holds a bounded number of them in memory. With one thread, no pool is made.
    """
    n = resolve_threads(threads)
    if n == 1:
        for item in items:
            yield fn(item)
        return
    with ThreadPoolExecutor(max_workers=n, thread_name_prefix="frontex") as pool:
        pending = []
        for item in items:
            pending.append(pool.submit(fn, item))
            if len(pending) >= 2 * n:
                yield pending.pop(0).result()
        for future in pending:
            yield future.result()


def in_background(fn: Callable[..., R], *args, threads: int | None = None) -> Callable[[], R]:
    """Start ``fn(*args)`` on a thread of its own when ``threads`` allows more than one, so it
    runs while the caller goes on; returns the function that waits for (or, with one thread,
    computes) the result. The result is the same either way."""
    if resolve_threads(threads) == 1:
        return lambda: fn(*args)
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="frontex-bg")
    future: Future = pool.submit(fn, *args)
    pool.shutdown(wait=False)
    return future.result
