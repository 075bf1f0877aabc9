"""Warp's CPU kernels on every core: one launch runs on one thread, so a batch of independent
particles is split into contiguous slices launched at once from a thread pool (Warp releases the
GIL while a CPU kernel runs). Used where each particle's result depends on that particle alone."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from functools import cache

MIN_PER_SLICE = 4  # particles below which a slice's launch costs more than it saves


def usable_cores() -> int:
    """The cores this process may run on (its affinity where the OS tells it), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def cpu_spans(n: int, threads: int, least: int = MIN_PER_SLICE) -> list[tuple[int, int]]:
    """`n` items as at most `threads` contiguous (start, stop) slices of near-equal size, each of
    at least `least` items (one slice when n is small)."""
    parts = max(1, min(int(threads), n // least))
    bounds = [n * i // parts for i in range(parts + 1)]
    return [(bounds[i], bounds[i + 1]) for i in range(parts)]


def cpu_pool(threads: int) -> ThreadPoolExecutor:
    """A process-wide pool of `threads` launch threads (made once per size and process: a forked
    child, such as the planner's supervised one, has none of its parent's threads)."""
    return _pool(os.getpid(), int(threads))


@cache
def _pool(pid: int, threads: int) -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=threads, thread_name_prefix="warp-cpu")
