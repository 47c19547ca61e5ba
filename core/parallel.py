"""Work items over cores: threads of this process (:func:`ordered_map`), or this process and
worker processes (:func:`map_job`, :mod:`core.workers`).  embreex releases the GIL while
tracing and numpy does in most large array operations, so threads share the scene without
copying it; but a work item of a real scene is thousands of short numpy calls, each handing
the GIL over, so processes scale further (issue 13)."""
from __future__ import annotations

import os
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from itertools import islice

from . import heap, workers


def default_threads() -> int:
    return max(1, os.cpu_count() or 1)


def cores(threads=None) -> int:
    """The cores a run on ``threads`` uses (None: all of them; at least one)."""
    return default_threads() if threads is None else max(1, int(threads))


#: a batch of fewer than this many full work items is cut into this many equal ones (else 2)
#: when each keeps MIN_ITEM samples: 22 756 primary samples were 16 384 + 6 372, one thread
#: busy for 72 % of the run; larger batches keep full items (more, smaller ones cost more
#: per-item set-up than the balance gains)
BALANCE = 4
#: samples below which a work item is not cut further (its per-item set-up would dominate)
MIN_ITEM = 4096


def spans(n: int, item: int) -> list:
    """``[(start, stop), …]`` cutting ``n`` samples into work items of at most ``item`` samples:
    runs of ``item`` (the last one shorter), or, for a batch of fewer than ``BALANCE`` full
    items, ``BALANCE`` (else 2) equal ones when they keep ``MIN_ITEM`` samples each, so that
    two or four threads share a small batch evenly.  The cut depends on ``n`` and ``item``
    only, never on the thread count: results summed in item order are the same on any number
    of threads."""
    n, item = int(n), max(1, int(item))
    if n <= 0:
        return []
    if n < BALANCE * item:
        for k in (BALANCE, 2):
            if n // k >= MIN_ITEM and -(-n // k) <= item:
                edges = [n * i // k for i in range(k + 1)]
                return list(zip(edges[:-1], edges[1:]))
    return [(c, min(c + item, n)) for c in range(0, n, item)]


def worker_processes(threads=None, parallel: str = "PROCESSES") -> int:
    """Worker processes a run on ``threads`` cores (None: all) uses: ``threads − 1`` under
    ``parallel = "PROCESSES"`` where workers can start, else none."""
    return cores(threads) - 1 if parallel == "PROCESSES" and workers.can_start() else 0


def prestart(threads=None, parallel: str = "PROCESSES") -> None:
    """Start the worker processes a run on ``threads`` cores will use, ahead of it (while the
    scene is exported or its state built: a worker takes a few tenths of a second to start)."""
    workers.prestart(worker_processes(threads, parallel))


def map_job(job, items, settings):
    """:class:`core.workers.Job`'s function over ``items``, results yielded in input order, on
    ``settings.threads`` cores as ``settings.parallel`` says: this process and worker processes
    (``"PROCESSES"``, where a worker can start) or threads.  A cancel is checked before every
    item this process starts (the caller checks it after every result).  The C heap keeps the
    items' freed memory for the next ones (:func:`core.heap.keep_freed_memory`)."""
    items = list(items)
    heap.keep_freed_memory()
    processes = worker_processes(settings.threads, settings.parallel)
    if len(items) > 1 and processes:
        return workers.job_map(job, items, processes, settings.check_cancel)
    fn = job.factory(job.state, *job.args)

    def work(item):
        settings.check_cancel()          # in the threads too: a cancel skips the items not started
        return fn(item)
    return ordered_map(work, items, settings.threads)


def ordered_map(fn, items, threads=None, window=None):
    """``fn`` over ``items`` on ``threads`` threads, results yielded in input order.

    Yielding in order keeps reductions over the results deterministic whatever the thread count.
    At most ``window`` items (default ``2 × threads``: every thread busy while the consumer
    reads) are submitted or held at a time, and a result is dropped once yielded, so the memory
    of a run is that of a few work items, not of all of them (a work item's result stays alive
    as long as its future does).
    """
    threads = cores(threads)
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
