"""Worker processes for work items: the second core's share of a run (issue 13).

Threads over tiles (:func:`core.parallel.ordered_map`) scale only as far as the GIL lets them.
A work item of a real scene is some 20 000 numpy calls of a few thousand rows each, and each
call hands the GIL over: two threads ran the user scene's radiance at 1.3–1.4× one thread, the
bench scene's at 1.5–1.7×, while two *processes* rendering side by side each kept 90–100 % of
their solo speed (``bench/bench_passes.py``).  So a run on ``threads = n`` cores
(:attr:`core.settings.Settings.parallel` ``"PROCESSES"``) renders on this process and ``n − 1``
worker processes of the same Python.

A worker gets the plain scene once (:class:`core.scene.Scene`, pickled: numpy arrays) and
builds its own :class:`core.state.SceneState` (BVH, lights, materials; it keeps the last
:data:`KEEP_STATES`), then the job's work function from a module-level factory and picklable
arguments (:class:`Job`), then computes the work items it is handed.  Results come back to the
caller and are yielded in item order, like :func:`core.parallel.ordered_map`: every item is
computed by the same code on the same inputs wherever it runs, so the image is the same bit for
bit on any number of threads or processes.

The caller never waits on a worker it could do without: it renders items itself from the lowest
index, hands a ready worker at most :data:`WINDOW` items at a time, takes back one a worker holds
but has not started once nothing else is left, and computes again any item a worker has not
returned within :data:`PATIENCE` item-times (a worker still starting or building the scene, a
worker that failed, died or raised: the caller's own computation of that item then gives the
result, or the error with its traceback).  Workers start on first use, stay alive for
the next runs (the same scene is not sent or built again) and stop when this process exits
(:func:`shutdown`), or when it dies (their input ends).  Where no worker can start (no Python
executable), the run uses threads; :func:`status` says which.
"""
from __future__ import annotations

import atexit
import itertools
import os
import pickle
import queue
import subprocess
import sys
import threading
import time
import traceback
import uuid
from collections import OrderedDict
from dataclasses import dataclass
from typing import Callable

#: items a worker holds at a time (one computing, one waiting: no idle gap between items)
WINDOW = 2
#: scene states a worker keeps: a compute's at p0 and the fd estimator's at p0 ± h
KEEP_STATES = 3
#: a worker item not back after this many of the caller's longest item-time of the job is
#: computed again (the longest: items differ, a batch's last one is short, and an item computed
#: twice costs a whole item-time when the worker was nearly done)
PATIENCE = 2.0
#: seconds a worker may take to start (import numpy, embreex and the core) before it counts as
#: failed for this process
START_SECONDS = 60.0

#: the child's first lines: private result channel, the caller's import path and package name
_BOOT = r"""
import os, pickle, sys
inp = sys.stdin.buffer
out = os.fdopen(os.dup(1), "wb")
try:
    os.dup2(2, 1)                  # a stray print goes to stderr, never into the results
except OSError:                    # no stderr (a GUI program's child): to nowhere
    os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
version, path, name, pkg_dir = pickle.load(inp)
if tuple(sys.version_info[:2]) != tuple(version):
    sys.exit("path warp gradient worker: %s is Python %d.%d, the caller runs %d.%d"
             % ((sys.executable,) + tuple(sys.version_info[:2]) + tuple(version)))
sys.path[:] = path
import importlib, importlib.util, types
parts = name.split(".")
for i in range(1, len(parts)):     # parent packages as bare namespaces: the add-on's own
    sub = ".".join(parts[:i])      # __init__ (which imports bpy) never runs here
    if sub not in sys.modules:
        m = types.ModuleType(sub)
        m.__path__ = [os.path.dirname(pkg_dir)] if i == len(parts) - 1 else []
        sys.modules[sub] = m
spec = importlib.util.spec_from_file_location(name, os.path.join(pkg_dir, "__init__.py"),
                                              submodule_search_locations=[pkg_dir])
pkg = importlib.util.module_from_spec(spec)
sys.modules[name] = pkg
spec.loader.exec_module(pkg)
importlib.import_module(name + ".workers").serve(inp, out)
"""


@dataclass(frozen=True)
class Job:
    """A work function a worker can rebuild: ``factory(state, *args)`` returns ``fn(item)``.

    ``factory`` is a module-level function of this package (pickled by name); ``args`` are
    picklable (numbers, tuples, numpy arrays, :class:`core.settings.Settings` without its
    callbacks)."""

    factory: Callable
    state: object            # core.state.SceneState
    args: tuple = ()


# ------------------------------------------------------------------ the worker's side
def serve(inp, out) -> None:
    """The worker's loop: build states and work functions, compute items, until input ends.

    A thread reads the input as it comes, so that the caller's ``skip`` (an item it computed
    itself meanwhile) and ``drop`` (a job that is over) reach the loop before the items they
    name are started: those are answered ``skipped`` without being computed."""
    from .heap import keep_freed_memory
    from .state import SceneState
    keep_freed_memory()
    states: OrderedDict = OrderedDict()
    job_id, fn, timer = None, None, None
    inbox: queue.Queue = queue.Queue()
    skipped, dropped = set(), set()

    def read():
        try:
            while True:
                msg = pickle.load(inp)
                if msg[0] == "skip":
                    skipped.add((msg[1], msg[2]))
                elif msg[0] == "drop":
                    dropped.add(msg[1])
                else:
                    inbox.put(msg)
        except Exception:           # EOF: the caller is gone or done with this worker
            inbox.put(None)
    threading.Thread(target=read, daemon=True).start()

    def send(msg):
        pickle.dump(msg, out, protocol=pickle.HIGHEST_PROTOCOL)
        out.flush()
    send(("ready", os.getpid()))
    while True:
        msg = inbox.get()
        if msg is None:
            return
        kind = msg[0]
        if kind == "state":
            _, key, scene = msg
            try:                                 # now: the caller may still be building its own
                states[key] = SceneState(scene)
            except BaseException:
                states[key] = traceback.format_exc()
            while len(states) > KEEP_STATES:
                states.popitem(last=False)
        elif kind == "job":
            _, job_id, key, factory, args = msg
            try:
                st = states[key]
                if isinstance(st, str):
                    raise RuntimeError(st)
                states.move_to_end(key)
                timer = st.timer
                fn = factory(st, *args)
            except BaseException:
                fn = traceback.format_exc()
        elif kind == "item":
            _, jid, index, item = msg
            if jid in dropped or (jid, index) in skipped:
                skipped.discard((jid, index))
                send(("skipped", jid, index))
                continue
            if jid != job_id or isinstance(fn, str):
                send(("error", jid, index, fn if isinstance(fn, str) else "no such job"))
                continue
            before = dict(timer.seconds)
            try:
                result = fn(item)
            except BaseException:
                send(("error", jid, index, traceback.format_exc()))
                continue
            spent = {k: v - before.get(k, 0.0) for k, v in timer.seconds.items() if v != before.get(k, 0.0)}
            send(("done", jid, index, result, spent))


# ------------------------------------------------------------------ the caller's side
#: bytes a pipe to or from a worker holds (Linux; elsewhere the system's size): a result of a
#: full-image work item (the boundary term's splat, 1.2 MB at 256×192) then crosses in one or two
#: reads, not twenty, each of which waits for the GIL while this process computes
PIPE_BYTES = 1 << 20


def _widen(*pipes) -> None:
    if not sys.platform.startswith("linux"):
        return
    import fcntl
    setsize = getattr(fcntl, "F_SETPIPE_SZ", 1031)      # Python 3.10+ names it
    for p in pipes:
        try:
            fcntl.fcntl(p.fileno(), setsize, PIPE_BYTES)
        except OSError:          # above the system's limit (/proc/sys/fs/pipe-max-size): as it is
            pass


class _Worker:
    """One worker process, a thread writing its input and one reading its results."""

    def __init__(self, results: queue.Queue, core_name: str, core_dir: str):
        env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
        flags = getattr(subprocess, "CREATE_NO_WINDOW", 0) if os.name == "nt" else 0
        self.proc = subprocess.Popen([sys.executable, "-c", _BOOT], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, env=env, creationflags=flags)
        _widen(self.proc.stdin, self.proc.stdout)
        self.started = time.monotonic()
        self.ready = False
        self.alive = True
        self.inflight = 0                    # items sent and not yet answered (any job)
        self.answered = 0.0                  # when its latest answer arrived (it was free then)
        self.states: OrderedDict = OrderedDict()   # scene keys sent, as the worker keeps them
        self._out: queue.Queue = queue.Queue()
        self._out.put((tuple(sys.version_info[:2]), list(sys.path), core_name, core_dir))
        threading.Thread(target=self._write, daemon=True).start()
        threading.Thread(target=self._read, args=(results,), daemon=True).start()

    def _write(self):
        try:
            while True:
                msg = self._out.get()
                if msg is None:
                    break
                pickle.dump(msg, self.proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
                self.proc.stdin.flush()
        except (OSError, ValueError):     # the worker ended
            pass
        except Exception:                 # a message that cannot be pickled (a bug): its half is
            sys.stderr.write(traceback.format_exc())      # in the pipe, so this worker is done
            self.proc.kill()
        finally:
            try:
                self.proc.stdin.close()
            except OSError:
                pass

    def _read(self, results: queue.Queue):
        try:
            while True:
                msg = pickle.load(self.proc.stdout)
                if msg[0] in ("done", "error", "skipped"):
                    self.answered = time.monotonic()
                results.put((self, msg))
        except Exception:       # EOF: the worker ended (or a result could not be read)
            results.put((self, ("gone",)))

    def send(self, msg) -> None:
        self._out.put(msg)

    def send_state(self, key: str, scene) -> None:
        """The scene, unless this worker keeps it already (its own LRU of :data:`KEEP_STATES`,
        mirrored here)."""
        if key not in self.states:
            self.send(("state", key, scene))
            self.states[key] = True
            while len(self.states) > KEEP_STATES:
                self.states.popitem(last=False)
        self.states.move_to_end(key)

    def send_job(self, job_id: int, job: Job) -> None:
        key = _state_key(job.state)
        self.send_state(key, job.state.scene)
        self.send(("job", job_id, key, job.factory, job.args))

    def stop(self) -> None:
        self.alive = False
        self._out.put(None)


class _Pool:
    """The worker processes of this process (one pool: a run uses it alone, see ``lock``)."""

    def __init__(self):
        self.workers: list = []
        self.results: queue.Queue = queue.Queue()
        self.lock = threading.Lock()
        self.failed = None          # why workers could not start (then: threads)
        self.jobs = itertools.count(1)
        self.last = {"here": 0, "workers": 0}    # items of the last run computed where
        self.total = {"here": 0, "workers": 0}   # the same over every run since this process started

    def size(self, n: int, core_name: str, core_dir: str) -> list:
        self.workers = [w for w in self.workers if w.alive]
        while len(self.workers) > n:
            self.workers.pop().stop()
        while len(self.workers) < n and self.failed is None:
            try:
                self.workers.append(_Worker(self.results, core_name, core_dir))
            except OSError as e:
                self.failed = f"worker processes cannot start ({e}): threads instead"
        return self.workers

    def stop(self) -> None:
        for w in self.workers:
            w.stop()
        for w in self.workers:
            try:
                w.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                w.proc.kill()
        self.workers = []


_POOL = _Pool()


def _sized(processes: int) -> list:
    """The pool at ``processes`` workers of this package (its dotted name and folder: a worker
    loads the core exactly as this process did)."""
    return _POOL.size(processes, __name__.rpartition(".")[0], os.path.dirname(os.path.abspath(__file__)))


def _state_key(state) -> str:
    key = getattr(state, "_worker_key", None)
    if key is None:
        key = state._worker_key = uuid.uuid4().hex
    return key


def preload(scene, processes: int):
    """Send ``scene`` to ``processes`` workers (started if need be) to build its state now, while
    this process builds its own: the key to give that :class:`core.state.SceneState`
    (:func:`adopt`), or None when no worker takes part.  At a million triangles the BVH alone
    takes seconds; built one after the other, the workers would start that much later."""
    if processes <= 0 or not can_start() or not _POOL.lock.acquire(blocking=False):
        return None
    try:
        key = uuid.uuid4().hex
        for w in _sized(processes):
            w.send_state(key, scene)
        return key
    finally:
        _POOL.lock.release()


def adopt(state, key) -> None:
    """Give ``state`` (built from the scene :func:`preload` sent) that scene's key."""
    if key is not None:
        state._worker_key = key


def can_start() -> bool:
    """A Python interpreter to start workers with (Blender's ``sys.executable`` is its Python)."""
    exe = os.path.basename(sys.executable or "").lower()
    return _POOL.failed is None and exe.startswith("python")


def status() -> str:
    """Whether runs can use worker processes: ``"processes"``, or why they use threads instead
    (:func:`last_run` and :func:`usage` say how many items the workers did compute)."""
    return "processes" if can_start() else (_POOL.failed or "no Python executable to start workers with: threads instead")


def last_run() -> dict:
    """Work items of the last run on processes whose results were used: ``{"here": …,
    "workers": …}`` (computed in this process / returned by workers)."""
    return dict(_POOL.last)


def items_so_far() -> dict:
    """:func:`last_run`'s counts summed over every run on processes since this process started
    (a caller takes the difference over a job of several runs, :func:`usage`)."""
    return dict(_POOL.total)


def usage(parallel: str, before: dict) -> dict:
    """What a job's runs were spread over, for its report: ``parallel`` as asked, ``workers``
    (:func:`status`, or that threads were asked for) and the work items computed here and by
    workers since ``before`` (:func:`items_so_far`)."""
    now = _POOL.total
    return {"parallel": parallel,
            "workers": status() if parallel == "PROCESSES" else "threads (asked for)",
            "work_items_here": now["here"] - before["here"], "work_items_workers": now["workers"] - before["workers"]}


def prestart(processes: int) -> None:
    """Start ``processes`` workers now (they take a few tenths of a second to import the core)
    so that a run that follows soon finds them ready; nothing when the pool is in use or
    workers cannot start."""
    if processes > 0 and can_start() and _POOL.lock.acquire(blocking=False):
        try:
            _sized(processes)
        finally:
            _POOL.lock.release()


def shutdown() -> None:
    """Stop the worker processes (at exit; the add-on calls it when it is disabled) and forget
    why they could not start, if they could not (the next run tries again)."""
    _POOL.stop()
    _POOL.failed = None


atexit.register(shutdown)


def job_map(job: Job, items, processes: int, check=None):
    """``job``'s function over ``items`` on this process and ``processes`` workers, results
    yielded in item order (a generator, as :func:`core.parallel.ordered_map`); ``check()``
    before every item this process computes (a cancel raises there).

    Falls back to this process alone (the caller's thread) when the pool is in use by another
    run; the caller decides on threads before (see :func:`core.parallel.map_job`).
    """
    items = list(items)
    if not _POOL.lock.acquire(blocking=False):
        fn = job.factory(job.state, *job.args)
        for it in items:
            if check is not None:
                check()
            yield fn(it)
        return
    try:
        yield from _run(job, items, processes, check)
    finally:
        _POOL.lock.release()


def _run(job: Job, items: list, processes: int, check):
    workers = _sized(processes)
    fn = job.factory(job.state, *job.args)
    job_id = next(_POOL.jobs)
    for w in workers:
        w.send_job(job_id, job)
    n = len(items)
    results: dict = {}
    owner: dict = {}            # item index -> (worker, time sent)
    todo = iter(range(n))
    nxt = [next(todo, None)]
    item_time = [None]

    def take():
        i = nxt[0]
        nxt[0] = next(todo, None)
        return i

    def hand_out(w):
        while w.alive and w.ready and w.inflight < WINDOW and nxt[0] is not None:
            i = take()
            owner[i] = (w, time.monotonic())
            w.inflight += 1
            w.send(("item", job_id, i, items[i]))

    redo: set = set()          # items a worker answered with an error: computed here

    def mine():
        """The item this process computes next: one a worker failed, else the next one nobody
        has, else one a worker holds but has not started (it is told to skip it), else the
        oldest one a worker is computing once it has had ``PATIENCE`` item-times since it began
        it (before that, wait for its answer: None).  A worker begins an item when it is sent or
        when its previous answer arrived, whichever is later: an item queued behind another is
        not late for the time it waited."""
        if redo:
            i = min(redo)
            redo.discard(i)
            return i
        if nxt[0] is not None:
            return take()
        held = sorted(i for i in owner if i not in results)
        if not held:
            return None
        first = {}                      # each worker's lowest item: the one it is computing
        for i in held:
            first.setdefault(owner[i][0], i)
        queued = [i for i in held if first[owner[i][0]] != i and owner[i][0].alive]
        if queued:
            i = queued[0]
            owner.pop(i)[0].send(("skip", job_id, i))
            return i
        i = held[0]
        w, sent = owner[i]
        patience = PATIENCE * (item_time[0] if item_time[0] is not None else 1.0)
        late = time.monotonic() - max(sent, w.answered)
        if w.alive and late < patience:
            collect(patience - late)
            return None
        owner.pop(i)
        return i

    def collect(timeout):
        try:
            w, msg = _POOL.results.get(timeout=timeout) if timeout else _POOL.results.get_nowait()
        except queue.Empty:
            return False
        kind = msg[0]
        if kind == "ready":
            w.ready = True
        elif kind == "gone":
            if w.alive and not w.ready:      # not stopped by this process: it could not start
                _POOL.failed = "a worker process ended before it was ready (its error is above): threads instead"
            w.alive, w.inflight = False, 0
        elif kind in ("done", "error", "skipped"):
            w.inflight -= 1
            jid, i = msg[1], msg[2]
            if jid == job_id and kind == "done" and i not in results:
                results[i] = msg[3]
                _POOL.last["workers"] += 1
                _POOL.total["workers"] += 1
                for stage, sec in msg[4].items():
                    with job.state.timer._lock:
                        job.state.timer.seconds[stage] += sec
            elif jid == job_id and kind == "error":
                owner.pop(i, None)
                if i not in results:
                    redo.add(i)             # computed here: its result, or its error raised here
                sys.stderr.write(f"path warp gradient worker {w.proc.pid}, item {i}:\n{msg[3]}")
        for v in workers:
            hand_out(v)
        return True

    done = 0
    _POOL.last = {"here": 0, "workers": 0}
    try:
        while done < n:
            for w in workers:
                hand_out(w)
            while collect(0):
                pass
            for w in workers:
                if w.alive and not w.ready and time.monotonic() - w.started > START_SECONDS:
                    w.stop()
                    _POOL.failed = f"worker process did not start in {START_SECONDS:.0f} s: threads instead"
            while done in results:
                yield results.pop(done)
                owner.pop(done, None)
                redo.discard(done)
                done += 1
            if done >= n:
                break
            i = mine()
            if i is None:
                continue
            if check is not None:
                check()
            t0 = time.monotonic()
            r = fn(items[i])
            dt = time.monotonic() - t0
            item_time[0] = dt if item_time[0] is None else max(item_time[0], dt)
            if i not in results:
                results[i] = r
                _POOL.last["here"] += 1
                _POOL.total["here"] += 1
    finally:
        for w in workers:              # what they still hold of this job is computed already
            if w.alive:
                w.send(("drop", job_id))
