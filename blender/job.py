"""One job specification and its runner: prepare → run the core in the worker → publish
(issue 6 §1, issue 11 §3, §5).

Both long operations of the add-on — the compute and the error report — are the same workflow,
so each is a :class:`JobSpec` (``operators.compute.SPEC``, ``operators.error_report.SPEC``)
with three steps:

1. ``prepare(context, settings, **args) → prepared`` on the main thread: check the settings
   (a bad one raises ``ValueError`` naming it), export the scene and restore it exactly; returns
   plain Python / numpy only.
2. ``work(prepared, progress, cancel) → result`` in the worker thread (:mod:`.worker`), no bpy.
3. ``publish(context, settings, prepared, result) → Published`` on the main thread: files,
   images, the stored report.  An ``OSError`` means the outputs could not be written (nothing
   changed).

:func:`run_now` runs the three steps synchronously (background mode, scripts: ``execute``);
:func:`start` starts an interactive run whose :meth:`Runner.step` the modal operator calls on
each timer tick (:class:`JobOperator`).  Either way a run ends in exactly one report — the
summary with the number of warnings (the warnings themselves are in the panels and the
report file), an error, or the cancel — and a run that published pushes one undo step
(:func:`push_undo`), so Ctrl+Z undoes the run and not the user's previous step.

The running job's state is RNA — ``WindowManager.path_warp_job`` (:class:`PathWarpJobState`:
running, kind, fraction, message, seconds, outcome) — so panels and operator polls read RNA,
never this module's globals.  The WindowManager is not saved with the file, so a reopened file
never shows a run in progress.  Only one job runs at a time; the Python side of it (thread,
queue) is :func:`active`.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Callable

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, PointerProperty, StringProperty

from ..core.errors import Cancelled
from . import display
from .worker import Job

#: asks the running job — interactive or synchronous — to stop (checked by the exporter between
#: Blender evaluations and by the core between work items)
CANCEL = threading.Event()
_active = {"runner": None}

KINDS = (("NONE", "None", "No run yet"),
         ("COMPUTE", "Compute", "Compute Path Warp Gradient"),
         ("ERROR_REPORT", "Error Report", "Error against run time"))
OUTCOMES = (("NONE", "None", "No run yet"),
            ("RUNNING", "Running", "A run is in progress"),
            ("FINISHED", "Finished", "The last run brought its results back"),
            ("CANCELLED", "Cancelled", "The last run was cancelled; nothing was written"),
            ("ERROR", "Error", "The last run failed; nothing was written"))


@dataclass(frozen=True)
class JobSpec:
    """What one kind of run does; see the module docstring for the three steps."""
    kind: str                     # an identifier of :data:`KINDS`
    label: str                    # "Path Warp" — the status bar, the messages
    prepare: Callable
    work: Callable
    publish: Callable
    cancelled: str                # the message of a cancelled run
    cannot_write: str             # the message's start when publish raises OSError
    details: str = "see the panel"   # where a run's warnings are listed in full


@dataclass
class Published:
    """What ``publish`` hands back: the one-line summary and the run's warnings."""
    summary: str
    warnings: list = field(default_factory=list)


class PathWarpJobState(bpy.types.PropertyGroup):
    """``WindowManager.path_warp_job``: the running (or last) job, for panels and polls."""
    running: BoolProperty(name="Running", default=False, description="A run is in progress")
    kind: EnumProperty(name="Kind", items=KINDS, default="NONE")
    fraction: FloatProperty(name="Progress", default=0.0, min=0.0, max=1.0, subtype="FACTOR")
    message: StringProperty(name="Message", default="",
                            description="What the run does now, or how the last run ended")
    seconds: FloatProperty(name="Seconds", default=0.0, min=0.0, description="Wall time of the run")
    outcome: EnumProperty(name="Outcome", items=OUTCOMES, default="NONE")


def state(context=None):
    """The job state RNA (``None`` before registration)."""
    wm = getattr(context or bpy.context, "window_manager", None)
    if wm is None:
        wm = next(iter(bpy.data.window_managers), None)
    return getattr(wm, "path_warp_job", None)


def is_running(context=None) -> bool:
    st = state(context)
    return bool(st is not None and st.running)


def _write_state(**values):
    st = state()
    if st is None:
        return
    for k, v in values.items():
        if getattr(st, k) != v:
            setattr(st, k, v)


def active():
    """The interactive run in progress (its thread and queue), or ``None``."""
    return _active["runner"]


def request_cancel():
    """Ask the running job to stop (checked between evaluations and by the core)."""
    CANCEL.set()
    r = _active["runner"]
    if r is not None:
        r.job.cancel()


def has_event_loop(context) -> bool:
    """A window whose event loop will deliver the modal run's timer events.  Background mode
    (and the bpy module) has a window but no event loop: runs there are synchronous."""
    return not bpy.app.background and getattr(context, "window", None) is not None


def push_undo(label: str):
    """One undo step after a run that published: Ctrl+Z then undoes the run (its images and
    report) and keeps the step the user made before it.  The scene itself was restored before
    the run, so the step holds exactly what the run added."""
    try:
        bpy.ops.ed.undo_push(message=label)
    except RuntimeError as e:           # no undo system in this context: nothing to keep apart
        print(f"Path Warp: no undo step pushed ({e})")


def _finished_message(spec: JobSpec, pub: Published) -> tuple:
    n = len(pub.warnings)
    if not n:
        return "INFO", pub.summary
    return "WARNING", f"{pub.summary}; {n} warning{'s' if n != 1 else ''} ({spec.details})"


def _failure_message(spec: JobSpec, e: BaseException, traceback_text: str = "") -> str:
    if isinstance(e, ValueError):       # SceneError, ExportError, bad settings: the message says it
        return str(e)
    if isinstance(e, OSError):
        return f"{spec.cannot_write}: {e}"
    if traceback_text:
        print(traceback_text)
    return f"{spec.label} failed: {type(e).__name__}: {e}"


def run_now(spec: JobSpec, context, settings, **args) -> tuple:
    """Prepare, work and publish synchronously.  Returns ``(status, (level, message))`` with
    status ``FINISHED``, ``CANCELLED`` or ``ERROR``.  Bugs (anything but ``ValueError``,
    ``OSError`` or a cancel) propagate with their traceback."""
    if _active["runner"] is not None:
        return "ERROR", ("ERROR", "Path Warp: a computation is already running")
    CANCEL.clear()
    _write_state(running=False, kind=spec.kind, fraction=0.0, message="", seconds=0.0, outcome="NONE")
    t0 = time.perf_counter()
    try:
        prepared = spec.prepare(context, settings, **args)
        result = spec.work(prepared, None, CANCEL.is_set)
        pub = spec.publish(context, settings, prepared, result)
    except Cancelled:
        return _ended("CANCELLED", ("WARNING", spec.cancelled), t0)
    except (ValueError, OSError) as e:
        return _ended("ERROR", ("ERROR", _failure_message(spec, e)), t0)
    finally:
        CANCEL.clear()
    push_undo(spec.label)
    return _ended("FINISHED", _finished_message(spec, pub), t0, fraction=1.0)


def _ended(status, message, t0, **values):
    _write_state(running=False, outcome=status, message=message[1],
                 seconds=time.perf_counter() - t0, **values)
    return status, message


class Runner:
    """An interactive run: the worker :class:`.worker.Job` plus the main-thread side.
    :meth:`step` is what the modal operator calls on each timer tick (tests call it by hand)."""

    def __init__(self, spec: JobSpec, context, prepared):
        self.spec = spec
        self.prepared = prepared
        self.scene_name = context.scene.name
        self.job = Job(lambda progress, cancel: spec.work(prepared, progress, cancel), CANCEL.is_set)
        self.messages = []        # (level, text) for the operator to report: exactly one per run
        self._shown = None

    def start(self):
        if _active["runner"] is not None:
            raise RuntimeError("Path Warp: a computation is already running")
        _active["runner"] = self
        _write_state(running=True, kind=self.spec.kind, fraction=0.0, message="starting",
                     seconds=0.0, outcome="RUNNING")
        self.job.start()
        return self

    def status_text(self) -> str:
        n = 20
        k = int(round(self.job.fraction * n))
        return (f"{self.spec.label} {100 * self.job.fraction:3.0f}%  [{'#' * k}{'·' * (n - k)}]  "
                f"{self.job.message}  ({self.job.seconds:.1f} s)   Esc: cancel")

    def step(self, context) -> str:
        """Drain the queue, mirror the progress into RNA; on completion publish.  Returns
        ``RUNNING``, ``FINISHED``, ``CANCELLED`` or ``ERROR`` (the message in :attr:`messages`)."""
        st = self.job.poll()
        if st in ("running", "new"):
            shown = (round(self.job.fraction, 3), self.job.message)
            _write_state(fraction=min(max(float(self.job.fraction), 0.0), 1.0),
                         message=self.job.message, seconds=float(self.job.seconds))
            if shown != self._shown:
                self._shown = shown
                _tag_redraw()
            return "RUNNING"
        if st == "cancelled":
            return self.end("CANCELLED", ("WARNING", self.spec.cancelled))
        if st == "error":
            return self.end("ERROR", ("ERROR", _failure_message(self.spec, self.job.error,
                                                                 self.job.traceback)))
        scene = bpy.data.scenes.get(self.scene_name)
        if scene is None or not hasattr(scene, "path_warp"):
            return self.end("ERROR", ("ERROR", f"Path Warp: scene '{self.scene_name}' is gone"))
        try:
            pub = self.spec.publish(context, scene.path_warp, self.prepared, self.job.result)
        except OSError as e:
            return self.end("ERROR", ("ERROR", _failure_message(self.spec, e)))
        push_undo(self.spec.label)
        return self.end("FINISHED", _finished_message(self.spec, pub))

    def end(self, status="CANCELLED", message=None) -> str:
        """The run is over (or abandoned): free the slot, clear the cancel, mirror into RNA."""
        if _active["runner"] is self:
            _active["runner"] = None
        CANCEL.clear()
        if message is not None:
            self.messages.append(message)
        _write_state(running=False, outcome=status, seconds=float(self.job.seconds),
                     message=message[1] if message else self.spec.cancelled,
                     **({"fraction": 1.0} if status == "FINISHED" else {}))
        _tag_redraw()
        return status


def start(spec: JobSpec, context, settings, **args) -> Runner:
    """Prepare (scene restored) and start the worker; raises like ``spec.prepare`` (and
    ``RuntimeError`` when a run is already going)."""
    if _active["runner"] is not None:
        raise RuntimeError("Path Warp: a computation is already running")
    CANCEL.clear()
    try:
        prepared = spec.prepare(context, settings, **args)
    finally:
        CANCEL.clear()
    return Runner(spec, context, prepared).start()


def abandon(timeout: float = 10.0):
    """Stop the running job and wait for its thread (unregister, a file is being loaded): never
    leave a thread running into unloaded code or publishing into another file."""
    r = _active["runner"]
    if r is not None:
        r.job.cancel()
        r.job.join(timeout)
        r.end("CANCELLED", None)
    CANCEL.clear()


def _tag_redraw():
    display.tag_redraw(("VIEW_3D", "IMAGE_EDITOR"))


def _set_status(context, text):
    ws = getattr(context, "workspace", None)
    if ws is not None:
        ws.status_text_set(text)


class JobOperator:
    """The operator side of a job, mixed into ``bpy.types.Operator`` subclasses that set
    :attr:`spec` (and may override :meth:`job_args`).  With an event loop, ``invoke`` exports now,
    runs the core in a worker thread polled from a window-manager timer, lets every other event
    through, Esc cancels; without one (background, scripts) ``invoke`` is ``execute``, which runs
    everything synchronously."""

    spec: JobSpec = None
    poll_seconds = 0.1
    _timer = None
    _runner = None

    @classmethod
    def poll(cls, context):
        return (context.scene is not None and hasattr(context.scene, "path_warp")
                and not is_running(context))

    def job_args(self) -> dict:
        return {}

    def invoke(self, context, event):
        if not has_event_loop(context):
            return self.execute(context)
        return self.start_modal(context)

    def execute(self, context):
        status, (level, text) = run_now(self.spec, context, context.scene.path_warp, **self.job_args())
        self.report({level}, text)
        return {"FINISHED"} if status == "FINISHED" else {"CANCELLED"}

    def start_modal(self, context):
        try:
            runner = start(self.spec, context, context.scene.path_warp, **self.job_args())
        except (ValueError, RuntimeError) as e:
            _write_state(running=False, kind=self.spec.kind, outcome="ERROR", message=str(e))
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        except Cancelled:
            _write_state(running=False, kind=self.spec.kind, outcome="CANCELLED",
                         message=self.spec.cancelled)
            self.report({"WARNING"}, self.spec.cancelled)
            return {"CANCELLED"}
        self._runner = runner
        wm = context.window_manager
        self._timer = wm.event_timer_add(self.poll_seconds, window=context.window)
        wm.modal_handler_add(self)
        _set_status(context, runner.status_text())
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        runner = self._runner
        if runner is None:
            self._cleanup(context)
            return {"CANCELLED"}
        if event.type == "ESC" and event.value == "PRESS":
            runner.job.cancel()
            _set_status(context, f"{self.spec.label}: cancelling…")
            return {"RUNNING_MODAL"}
        if event.type != "TIMER":           # the interface stays alive: every other event passes
            return {"PASS_THROUGH"}
        st = runner.step(context)
        if st == "RUNNING":
            _set_status(context, runner.status_text())
            return {"PASS_THROUGH"}
        self._cleanup(context)
        for level, text in runner.messages:
            self.report({level}, text)
        return {"FINISHED"} if st == "FINISHED" else {"CANCELLED"}

    def cancel(self, context):
        """Blender ends the operator (window closed, file loaded): stop the worker."""
        if self._runner is not None:
            self._runner.job.cancel()
            self._runner.job.join(5.0)
            self._runner.end("CANCELLED", None)
        self._cleanup(context)

    def _cleanup(self, context):
        if self._timer is not None:
            context.window_manager.event_timer_remove(self._timer)
            self._timer = None
        self._runner = None
        _set_status(context, None)


class PATHWARP_OT_cancel_compute(bpy.types.Operator):
    """Stop the running Path Warp computation (same as Esc); the scene is unchanged"""

    bl_idname = "pathwarp.cancel_compute"
    bl_label = "Cancel Path Warp"
    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        return is_running(context)

    def execute(self, context):
        request_cancel()
        return {"FINISHED"}


CLASSES = (PathWarpJobState, PATHWARP_OT_cancel_compute)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(CLASSES)


def register():
    _register_classes()
    bpy.types.WindowManager.path_warp_job = PointerProperty(type=PathWarpJobState)


def unregister():
    abandon()
    if hasattr(bpy.types.WindowManager, "path_warp_job"):
        del bpy.types.WindowManager.path_warp_job
    _unregister_classes()
