"""Threads over tiles.  embreex releases the GIL while tracing and numpy does in most large
array operations, so a thread pool scales with cores without copying the scene."""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor


def default_threads() -> int:
    return max(1, os.cpu_count() or 1)


def ordered_map(fn, items, threads=None):
    """``fn`` over ``items`` on ``threads`` threads, results yielded in input order.

    Yielding in order keeps reductions over the results deterministic whatever the thread count.
    """
    threads = default_threads() if threads is None else max(1, int(threads))
    items = list(items)
    if threads == 1 or len(items) <= 1:
        for it in items:
            yield fn(it)
        return
    with ThreadPoolExecutor(max_workers=threads) as ex:
        futures = [ex.submit(fn, it) for it in items]
        try:
            for f in futures:
                yield f.result()
        finally:
            for f in futures:
                f.cancel()
