"""``PATHWARP_OT_compute_gradient`` (``pathwarp.compute_gradient``): export, compute, bring back.

Issue 3 §5, issue 6 §1, DESIGN §1, §5, §8.  Three steps, each usable on its own:

1. :func:`prepare` (main thread): check the settings (``scene.path_warp``) — bad ones cancel with
   an error naming the setting, before anything is touched; snapshot the user's scene
   (:mod:`.state`), then in ``try/finally`` (restored after success, error or cancel): Blender
   at ``p0`` (full export), at ``p0 ± h``, ``p0 ± h/2`` (velocities and normals' derivatives,
   rigid objects by their matrix only) and, if ``FD`` is asked, at ``p0 ± fd_step`` (full
   exports: the true ``H``, not linearised → ``FDStates``), every evaluation from Blender's
   render depsgraph (:mod:`.render_depsgraph`: what Cycles renders).  The scene is restored
   *here*, before any core work.
2. :func:`core_compute` (any thread, no bpy): ``core.pipeline.compute`` on the exported Scene,
   with ``progress(fraction, message)`` and ``cancel()``.
3. :func:`finish` (main thread): images ``PathWarp <pass>`` (data) and ``PathWarp <pass> (view)``
   (colour-mapped), the report for the panels, and with an output folder ``<pass>.exr``, PNG
   previews and ``report.json``.  Nothing is written before the result is complete, so a
   cancel leaves no half-written images or files.

Interactively (``invoke`` with a window) step 2 runs in a worker thread (:mod:`.worker`) while a
modal operator polls it from a window-manager timer: the interface stays alive, progress shows in
the status bar and the panel, Esc cancels.  In background mode and from ``execute`` (scripts,
``bpy.ops...()`` without ``'INVOKE_DEFAULT'``) everything runs synchronously, as before.

The estimators and their order come from the core's table (``core.estimators.TABLE``).
:func:`request_cancel` stops a run at the next Blender evaluation or core work item.
"""
from __future__ import annotations

import math
import os
import threading
import time
from dataclasses import dataclass, field

import bpy
import numpy as np

from ..core import estimators as core_estimators
from ..core import pipeline
from ..core.report import dumps as report_dumps
from ..core import scene as cs
from ..core.errors import Cancelled
from ..ui import display, images, preferences, results
from . import export, output, parameter, render_depsgraph, state
from .worker import Job

CANCEL = threading.Event()
ACTIVE = {"runner": None}     # the interactive run in progress (one at a time)

__all__ = ["Cancelled", "CANCEL", "request_cancel", "check_settings", "export_all", "prepare",
           "core_compute", "finish", "run", "Runner", "start_job"]


def request_cancel():
    """Ask a running computation to stop (checked between evaluations and by the core)."""
    CANCEL.set()
    r = ACTIVE["runner"]
    if r is not None:
        r.job.cancel()


def _check(cancel):
    if cancel():
        raise Cancelled()


def check_settings(s) -> list[str]:
    """Errors naming the bad setting (empty list = fine)."""
    errs = []
    if s.spp < 1:
        errs.append(f"Samples (spp) must be at least 1, got {s.spp}")
    if not (math.isfinite(s.fd_step) and s.fd_step > 0):
        errs.append(f"FD Step (fd_step) must be > 0, got {s.fd_step}")
    if not math.isfinite(s.p0):
        errs.append(f"p0 must be finite, got {s.p0}")
    if s.velocity_step < 0 or not math.isfinite(s.velocity_step):
        errs.append(f"Velocity Step must be >= 0 (0 = automatic), got {s.velocity_step}")
    if s.max_bounces < 0:
        errs.append(f"Max Bounces must be >= 0, got {s.max_bounces}")
    if not s.estimators:
        errs.append("Estimators: select at least one estimator")
    return errs


def export_all(context, s, param, cancel, log: export.ExportLog, seconds: dict):
    """Blender → core Scene at ``p0`` with velocities and (for FD) the states at ``p0 ± fd_step``,
    every evaluation from the render depsgraph (what Cycles renders: :mod:`.render_depsgraph`).

    Steps Blender cannot take (outside its frame / value range, or below what it resolves at
    ``p0``) are refused first, naming the setting; a step the scene's data do not resolve
    (nothing changes) is refused after the fact instead of giving silent zeros."""
    for ob in getattr(context, "objects_in_mode", None) or ():
        if ob.mode == "EDIT":
            ob.update_from_editmode()     # export what the user sees in edit mode
    p0 = float(s.p0)
    auto = parameter.auto_step(p0, param.kind)
    h = float(s.velocity_step) or auto
    fd_on = "FD" in s.estimators
    parameter.check_steps(param, p0, ([("FD Step", float(s.fd_step), float(s.fd_step))] if fd_on else [])
                          + [("Velocity Step" if s.velocity_step else "the automatic velocity step", h, h / 2)])
    export.camera_values(context.scene, export.ExportLog())   # camera errors before the pipeline's

    def work(evaluation):
        param.evaluation = evaluation
        try:
            return _export_states(context, s, param, cancel, log, seconds, p0, auto, h, fd_on)
        finally:
            param.evaluation = None
    return render_depsgraph.evaluate(context, work)


def _export_states(context, s, param, cancel, log: export.ExportLog, seconds: dict, p0, auto, h, fd_on):
    side = getattr(s, "velocity_side", "CENTRED")
    t = time.perf_counter()
    raw0 = parameter.evaluate(context, param, p0, log)
    seconds["export_p0"] = time.perf_counter() - t
    _check(cancel)
    if param.kind == "FRAME":
        parameter.constant_interpolation_warnings(context, p0, log)
    t = time.perf_counter()
    vel = {}
    deriv, err = parameter.velocities(context, param, raw0, h, log, side=side, out=vel)
    parameter.check_velocity_resolved(context, param, raw0, vel["unchanged"], h, auto, log)
    seconds["export_velocities"] = time.perf_counter() - t
    _check(cancel)
    rigid = sorted(m.name for m in raw0.meshes.values() if m.rigid)
    deforming = sorted(m.name for m in raw0.meshes.values() if not m.rigid)
    err_summary = parameter.summarize_error(deriv, err)
    method = {"CENTRED": "central differences D(h), D(h/2) of Blender evaluations, Richardson "
                         "(4D(h/2)-D(h))/3; error estimate |D(h/2)-D(h)| (|R-L|/2 at a kink)",
              "LEFT": "left differences L(h), L(h/2) of Blender evaluations, Richardson 2L(h/2)-L(h); "
                      "error estimate |L(h/2)-L(h)|",
              "RIGHT": "right differences R(h), R(h/2) of Blender evaluations, Richardson 2R(h/2)-R(h); "
                       "error estimate |R(h/2)-R(h)|"}[side]
    info = {"parameter": dict(param.describe(), p0=p0), "velocity_step": h,
            "velocity_side": side, "velocity_method": method, "velocity_kinks": vel["kinks"],
            "velocity_error_max": max((v["max_error"] for k, v in err_summary.items()
                                       if not k.endswith("/normals")), default=0.0),
            "normal_derivative_error_max": max((v["max_error"] for k, v in err_summary.items()
                                                if k.endswith("/normals")), default=0.0),
            "velocity_error": err_summary,
            "rigid_objects": rigid, "deforming_objects": deforming}
    scene = export.build_scene(raw0, deriv, info, log)
    if fd_on:
        t = time.perf_counter()
        fd = float(s.fd_step)
        raw_m = parameter.evaluate(context, param, p0 - fd, log)
        minus = export.build_scene(raw_m, None, {"p": raw_m.p})
        _check(cancel)
        raw_p = parameter.evaluate(context, param, p0 + fd, log)
        plus = export.build_scene(raw_p, None, {"p": raw_p.p})
        parameter.check_fd_resolved(raw0, deriv, raw_m, raw_p, fd)
        # the step Blender took (p0 ± fd_step rounded as it stores p), within 1 % of fd_step
        scene.fd_states = cs.FDStates((raw_p.p - raw_m.p) / 2.0, minus, plus)
        seconds["export_fd_states"] = time.perf_counter() - t
    return scene


def settings_dict(s) -> dict:
    return {"parameter": s.parameter, "target": s.target.name if s.target else None,
            "data_path": s.data_path, "array_index": s.array_index, "p0": s.p0,
            "fd_step": s.fd_step, "velocity_step": s.velocity_step,
            "velocity_side": getattr(s, "velocity_side", "CENTRED"), "spp": s.spp,
            "max_bounces": s.max_bounces, "seed": s.seed, "threads": s.threads,
            "estimators": sorted(s.estimators), "output_dir": s.output_dir}



@dataclass
class Prepared:
    """What the main thread hands to the core: the exported Scene and the call's arguments
    (plain Python and numpy only, safe to use from the worker thread)."""
    scene: cs.Scene
    estimators: tuple
    spp: int
    seed: int
    max_bounces: int
    threads: int | None
    out_dir: str
    extra: dict = field(default_factory=dict)


def prepare(context, s, cancel=None) -> Prepared:
    """Main thread: validate, export (scene restored before returning or raising).
    Raises ``ExportError``, ``SceneError``, ``Cancelled``."""
    cancel = cancel or CANCEL.is_set
    out = output.folder(context, s)               # before anything is exported or replaced
    param = parameter.Parameter(context, s)       # validates data_path / target before touching
    log = export.ExportLog()
    seconds = {}
    snap = state.Snapshot(context, param)
    t_export = time.perf_counter()
    try:
        scene = export_all(context, s, param, cancel, log, seconds)
    finally:
        t = time.perf_counter()
        snap.restore()
        seconds["restore"] = time.perf_counter() - t
    seconds["export"] = time.perf_counter() - t_export
    asked = tuple(e for e in core_estimators.NAMES if e in s.estimators)
    left_out = list(log.left_out)
    scene.info["warnings"] = list(log.warnings)
    scene.info["left_out"] = left_out
    scene.info["area_lights"] = list(log.area_lights)
    scene.validate()
    _check(cancel)
    threads = preferences.threads(s, context)
    extra = {"blender": {"file": bpy.data.filepath, "scene": context.scene.name,
                         "version": bpy.app.version_string,
                         "settings": dict(settings_dict(s), threads_used=threads, output_dir_used=out),
                         "seconds": seconds}}
    return Prepared(scene, asked, int(s.spp), int(s.seed), int(s.max_bounces), threads, out, extra)


def core_compute(prep: Prepared, progress=None, cancel=None):
    """Any thread (no bpy): ``core.pipeline.compute`` on the exported Scene."""
    return pipeline.compute(prep.scene, estimators=prep.estimators, spp=prep.spp, seed=prep.seed,
                            max_bounces=prep.max_bounces, threads=prep.threads,
                            progress=progress, cancel=cancel)


def run(context, s, progress=None, cancel=None):
    """The whole computation, synchronously; returns ``(result, extra_report)``.  Raises
    ``ExportError``, ``SceneError``, ``Cancelled``.  The scene is restored before the core runs."""
    cancel = cancel or CANCEL.is_set
    prep = prepare(context, s, cancel)
    return core_compute(prep, progress, cancel), prep.extra


def default_pass(names) -> str:
    """The pass shown after a compute: the asked estimator's pass with the highest ``shown`` in
    the core's table, else radiance."""
    grads = [e for e in core_estimators.TABLE if e.pass_name in names]
    if grads:
        return max(grads, key=lambda e: e.shown).pass_name
    return names[0] if names else "radiance"


def finish(context, s, prep: Prepared, result) -> tuple:
    """Main thread: files, images, view images, panel data.  Returns ``(warnings, summary)``.

    The files go first (one whole run, :mod:`.output`): when they cannot be written the
    ``OSError`` leaves the folder and every image in ``bpy.data`` as they were.  The data
    images are then backed by the run's EXRs, or packed into the .blend without an output
    folder, so they survive save and reopen (:mod:`..ui.images`)."""
    t = time.perf_counter()
    extra = prep.extra
    warnings = list(dict.fromkeys(result.warnings))
    if prep.scene.fd_states is not None:
        w = parameter.fd_zero_warning(result, prep.scene.fd_states.h)
        if w:
            warnings.append(w)
    for name, data in result.passes.items():
        n_bad = int((~np.isfinite(np.asarray(data))).any(axis=-1).sum())
        if n_bad:
            warnings.append(f"pass {name}: {n_bad} non-finite pixels set to 0")
    if len(warnings) != len(result.warnings):
        extra["warnings"] = warnings
    out = prep.out_dir
    run = {}
    if out:
        output.write_passes(out, result, extra, run)
    had_results = bool(results.pass_names(s))
    for name, data in result.passes.items():
        if out:
            images.show_file(name, os.path.join(run["folder"], f"{name}.exr"))
        else:
            images.set_image(name, data)
            images.pack(name)
    results.set_stale(s, [])
    report = dict(result.report)
    report.update(extra)
    if run:
        report["run"] = run
    s.report_json = report_dumps(report)
    names = list(result.passes)
    if not had_results or s.display_pass not in names:   # keep the user's choice when it exists
        s.display_pass = default_pass(names)       # its update re-maps the shown pass
    warnings += display.refresh(context.scene, all_passes=True)
    show_in_image_editors(context, s.display_pass)
    extra["blender"]["seconds"]["images"] = time.perf_counter() - t
    report["blender"] = extra["blender"]
    s.report_json = report_dumps(report)
    summary = ", ".join(images.image_name(n) for n in names)
    s.last_report = f"{len(names)} passes: {summary}\n{len(warnings)} warnings" + \
                    (f"\nwritten to {out}" if out else "")
    return warnings, f"Path Warp: {summary}" + (f" (written to {out})" if out else "")


def show_in_image_editors(context, pass_name):
    """Put the shown pass's view image in every Image Editor that shows nothing or a Path Warp
    image (never replaces the user's own image)."""
    wm = getattr(context, "window_manager", None)
    img = bpy.data.images.get(images.view_image_name(pass_name))
    if wm is None or img is None:
        return
    for win in wm.windows:
        for area in win.screen.areas:
            if area.type == "IMAGE_EDITOR":
                sp = area.spaces.active
                if sp.image is None or sp.image.name.startswith(images.PREFIX):
                    sp.image = img


class Runner:
    """An interactive run: the worker :class:`Job` plus the main-thread side.  :meth:`step` is
    what the modal operator calls on each timer tick (tests call it by hand).  Subclasses (the
    error report) change what the worker does (:meth:`work`) and how it comes back
    (:meth:`bring_back`), and the words."""

    label = "Path Warp"
    cancelled = "Path Warp: cancelled; the scene is unchanged"
    cannot_write = "Path Warp: cannot write the outputs"
    warning_level = "WARNING"

    def __init__(self, context, prep: Prepared):
        self.prep = prep
        self.scene_name = context.scene.name
        self.job = Job(lambda progress, cancel: self.work(prep, progress, cancel), CANCEL.is_set)
        self.messages = []        # (level, text) for the operator to report
        self.last_shown = None

    def work(self, prep, progress, cancel):
        """In the worker thread, no bpy."""
        return core_compute(prep, progress, cancel)

    def bring_back(self, context, s, result) -> tuple:
        """On the main thread: ``(warnings, summary)``."""
        return finish(context, s, self.prep, result)

    def start(self):
        ACTIVE["runner"] = self
        self.job.start()
        return self

    def status_text(self) -> str:
        n = 20
        k = int(round(self.job.fraction * n))
        return (f"{self.label} {100 * self.job.fraction:3.0f}%  [{'#' * k}{'·' * (n - k)}]  "
                f"{self.job.message}  ({self.job.seconds:.1f} s)   Esc: cancel")

    def step(self, context) -> str:
        """Drain the queue; on completion bring the result back.  Returns ``RUNNING``,
        ``FINISHED``, ``CANCELLED`` or ``ERROR`` (messages in :attr:`messages`)."""
        st = self.job.poll()
        if st in ("running", "new"):
            shown = (round(self.job.fraction, 3), self.job.message)
            if shown != self.last_shown:
                self.last_shown = shown
                display.tag_redraw(("VIEW_3D", "IMAGE_EDITOR"))
            return "RUNNING"
        self.end()
        if st == "cancelled":
            self.messages.append(("WARNING", self.cancelled))
            return "CANCELLED"
        if st == "error":
            e = self.job.error
            if isinstance(e, (export.ExportError, cs.SceneError, ValueError)):
                self.messages.append(("ERROR", str(e)))
            else:
                print(self.job.traceback)
                self.messages.append(("ERROR", f"{self.label} failed: {type(e).__name__}: {e}"))
            return "ERROR"
        scene = bpy.data.scenes.get(self.scene_name)
        if scene is None or not hasattr(scene, "path_warp"):
            self.messages.append(("ERROR", f"Path Warp: scene '{self.scene_name}' is gone"))
            return "ERROR"
        try:
            warnings, summary = self.bring_back(context, scene.path_warp, self.job.result)
        except OSError as e:
            self.messages.append(("ERROR", f"{self.cannot_write}: {e}"))
            return "ERROR"
        self.messages += [(self.warning_level, w) for w in warnings] + [("INFO", summary)]
        return "FINISHED"

    def end(self):
        if ACTIVE["runner"] is self:
            ACTIVE["runner"] = None
        CANCEL.clear()
        display.tag_redraw(("VIEW_3D", "IMAGE_EDITOR"))


def start_job(context, s) -> Runner:
    """Check, export (scene restored) and start the worker; raises like :func:`prepare` and
    ``ValueError`` for bad settings."""
    if ACTIVE["runner"] is not None:
        raise RuntimeError("Path Warp: a computation is already running")
    errs = check_settings(s)
    if errs:
        raise ValueError("; ".join(errs))
    CANCEL.clear()
    try:
        prep = prepare(context, s)
    finally:
        if ACTIVE["runner"] is None:
            CANCEL.clear()
    return Runner(context, prep).start()


def _set_status(context, text):
    ws = getattr(context, "workspace", None)
    if ws is not None:
        ws.status_text_set(text)


class ModalRun:
    """The window side of a run, shared by the compute and error-report operators: export now,
    run the core in a worker thread, poll it from a timer, let every other event through, Esc
    cancels.  Without a window (background, scripts) ``invoke`` is ``execute``.  The operator
    supplies ``start_runner(context) → Runner``."""

    _timer = None
    _runner = None
    poll_seconds = 0.1

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        try:
            runner = self.start_runner(context)
        except (export.ExportError, cs.SceneError, ValueError, RuntimeError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        except Cancelled:
            self.report({"WARNING"}, Runner.cancelled)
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
            _set_status(context, f"{runner.label}: cancelling…")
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
            self._runner.end()
        self._cleanup(context)

    def _cleanup(self, context):
        if self._timer is not None:
            context.window_manager.event_timer_remove(self._timer)
            self._timer = None
        self._runner = None
        _set_status(context, None)


class PATHWARP_OT_compute_gradient(ModalRun, bpy.types.Operator):
    """Export the scene and dH/dp, compute the image derivative dI/dp, bring the images back"""

    bl_idname = "pathwarp.compute_gradient"
    bl_label = "Compute Path Warp Gradient"
    bl_options = {"REGISTER"}  # no UNDO: the user's undo history is left alone

    @classmethod
    def poll(cls, context):
        return (context.scene is not None and hasattr(context.scene, "path_warp")
                and ACTIVE["runner"] is None)

    def execute(self, context):
        """Synchronous run (background mode, scripts)."""
        s = context.scene.path_warp
        errs = check_settings(s)
        if errs:
            self.report({"ERROR"}, "; ".join(errs))
            return {"CANCELLED"}
        CANCEL.clear()
        try:
            prep = prepare(context, s)
            result = core_compute(prep, None, CANCEL.is_set)
        except (export.ExportError, cs.SceneError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        except Cancelled:
            self.report({"WARNING"}, "Path Warp: cancelled; the scene is unchanged")
            return {"CANCELLED"}
        finally:
            CANCEL.clear()
        warnings, summary = finish(context, s, prep, result)
        for w in warnings:
            self.report({"WARNING"}, w)
        self.report({"INFO"}, summary)
        return {"FINISHED"}

    def start_runner(self, context):
        return start_job(context, context.scene.path_warp)


class PATHWARP_OT_cancel_compute(bpy.types.Operator):
    """Stop the running Path Warp computation (same as Esc); the scene is unchanged"""

    bl_idname = "pathwarp.cancel_compute"
    bl_label = "Cancel Path Warp"
    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        return ACTIVE["runner"] is not None

    def execute(self, context):
        request_cancel()
        return {"FINISHED"}


CLASSES = (PATHWARP_OT_compute_gradient, PATHWARP_OT_cancel_compute)


def register():
    for c in CLASSES:
        bpy.utils.register_class(c)


def unregister():
    r = ACTIVE["runner"]
    if r is not None:               # never leave a thread running into unloaded code
        r.job.cancel()
        r.job.join(10.0)
        r.end()
    CANCEL.clear()
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)
