"""Threads over tiles.  embreex releases the GIL while tracing and numpy does in most large
array operations, so a thread pool scales with cores without copying the scene."""
from __future__ import annotations

import os
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from itertools import islice


def default_threads() -> int:
    return max(1, os.cpu_count() or 1)


def ordered_map(fn, items, threads=None, window=None):
    """``fn`` over ``items`` on ``threads`` threads, results yielded in input order.

    Yielding in order keeps reductions over the results deterministic whatever the thread count.
    At most ``window`` items (default ``2 × threads``: every thread busy while the consumer
    reads) are submitted or held at a time, and a result is dropped once yielded, so the memory
    of a run is that of a few work items, not of all of them (a work item's result stays alive
    as long as its future does).
    """
    threads = default_threads() if threads is None else max(1, int(threads))
    items = list(items)
    if threads == 1 or len(items) <= 1:
        for it in items:
            yield fn(it)
        return
    window = max(threads, 2 * threads if window is None else int(window))
    todo = iter(items)
    with ThreadPoolExecutor(max_workers=threads) as ex:
        pending = deque(ex.submit(fn, it) for it in islice(todo, window))
        try:
            while pending:
                result = pending.popleft().result()
                nxt = next(todo, _END)
                if nxt is not _END:
                    pending.append(ex.submit(fn, nxt))
                yield result
                del result
        finally:
            for f in pending:
                f.cancel()


_END = object()
