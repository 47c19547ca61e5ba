"""A core computation in a worker thread, talking to the main thread through a queue (issue 6 §1).

Blender's data (``bpy``) is not thread-safe, so the split is strict: the main thread exports the
scene to a plain-numpy ``core.Scene`` and restores the user's scene *before* the thread starts;
the thread runs only ``fn(progress, cancel)`` (``core.pipeline.compute`` on that Scene) and
sends messages; the main thread drains them with :meth:`Job.poll` (from a modal operator's timer
through :class:`.job.Runner`, or by hand in tests) and creates images and files itself.  No bpy
import here.

Messages: ``("progress", (fraction, text))``, ``("done", result)``, ``("cancelled", None)``,
``("error", (exception, traceback text))``.
"""
from __future__ import annotations

import queue
import threading
import time
import traceback

from ..core.errors import Cancelled


class Job:
    """``fn(progress, cancel)`` run once in a daemon thread.  ``state``: ``new`` → ``running`` →
    ``done`` | ``cancelled`` | ``error`` (updated by :meth:`poll`, on the caller's thread)."""

    def __init__(self, fn, external_cancel=None):
        self.fn = fn
        self.queue = queue.Queue()
        self._cancel = threading.Event()
        self._external = external_cancel or (lambda: False)
        self.thread = None
        self.state = "new"
        self.fraction = 0.0
        self.message = "starting"
        self.result = None
        self.error = None
        self.traceback = ""
        self.t_start = None
        self.seconds = 0.0

    # -- worker side ---------------------------------------------------------------------------
    def cancelled(self) -> bool:
        return self._cancel.is_set() or bool(self._external())

    def _progress(self, fraction, message=""):
        self.queue.put(("progress", (float(fraction), str(message))))

    def _run(self):
        try:
            if self.cancelled():
                raise Cancelled()
            result = self.fn(self._progress, self.cancelled)
            if self.cancelled():          # asked to stop while finishing: honour it
                raise Cancelled()
            self.queue.put(("done", result))
        except Cancelled:
            self.queue.put(("cancelled", None))
        except BaseException as e:        # noqa: BLE001 — handed to the main thread, re-raised there
            self.queue.put(("error", (e, traceback.format_exc())))

    # -- main-thread side ----------------------------------------------------------------------
    def start(self):
        if self.thread is not None:
            raise RuntimeError("a Job runs once")
        self.t_start = time.perf_counter()
        self.state = "running"
        self.thread = threading.Thread(target=self._run, name="PathWarpWorker", daemon=True)
        self.thread.start()
        return self

    def cancel(self):
        self._cancel.set()

    def poll(self) -> str:
        """Take every waiting message; returns the state."""
        while True:
            try:
                kind, payload = self.queue.get_nowait()
            except queue.Empty:
                break
            if kind == "progress":
                self.fraction, self.message = payload
            elif kind == "done":
                self.state, self.result, self.fraction, self.message = "done", payload, 1.0, "done"
            elif kind == "cancelled":
                self.state, self.message = "cancelled", "cancelled"
            elif kind == "error":
                self.state, (self.error, self.traceback) = "error", payload
                self.message = f"error: {self.error}"
        if self.t_start is not None and self.state != "new":
            self.seconds = time.perf_counter() - self.t_start
        return self.state

    @property
    def finished(self) -> bool:
        return self.state in ("done", "cancelled", "error")

    def join(self, timeout=None) -> bool:
        """Wait for the thread (True when it ended)."""
        if self.thread is not None:
            self.thread.join(timeout)
            return not self.thread.is_alive()
        return True

    def wait(self, timeout=60.0, interval=0.01) -> str:
        """Poll until finished (scripts and tests without a window); returns the state."""
        t_end = time.perf_counter() + timeout
        while self.poll() not in ("done", "cancelled", "error"):
            if time.perf_counter() > t_end:
                raise TimeoutError(f"Path Warp worker still running after {timeout} s")
            time.sleep(interval)
        return self.state
