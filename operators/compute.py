"""``PATHWARP_OT_compute_gradient`` (``pathwarp.compute_gradient``): export, compute, bring back.

Issue 3 §5, DESIGN §1, §5, §8.  Steps, each timed for the report:

1. check the settings (``scene.path_warp``) — bad ones cancel with an error naming the setting,
   before anything is touched;
2. snapshot the user's scene (:mod:`.state`), then in ``try/finally`` (restored after success,
   error or cancel): Blender at ``p0`` (full export), at ``p0 ± h``, ``p0 ± h/2`` (velocities,
   rigid objects by their matrix only) and, if ``FD`` is asked, at ``p0 ± fd_step`` (full
   exports: the true ``H``, not linearised → ``FDStates``);
3. ``core.pipeline.compute``; images ``PathWarp <pass>``; with ``output_dir`` set,
   ``<pass>.exr``, PNG previews and ``report.json`` (``core.imageio.write_outputs``).

Estimators not implemented yet (``PATHWARP``, ``INTERIOR``, ``BOUNDARY``, ``TOTAL``) are
accepted, left out with a warning and listed in the report's ``left_out`` (so scripts written
for the full set keep working as estimators arrive).  Runs synchronously (in background mode
and interactively); :func:`request_cancel` (or ESC-free scripting hooks) stops it at the next
Blender evaluation or core tile.
"""
from __future__ import annotations

import math
import threading
import time

import bpy

from ..core import scene as cs
from ..ui import images
from ..ui.properties import IMPLEMENTED
from . import export, parameter, state

CANCEL = threading.Event()


class Cancelled(Exception):
    pass


def request_cancel():
    """Ask a running computation to stop (checked between evaluations and by the core)."""
    CANCEL.set()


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
    """Blender → core Scene at ``p0`` with velocities and (for FD) the states at ``p0 ± fd_step``."""
    for ob in getattr(context, "objects_in_mode", None) or ():
        if ob.mode == "EDIT":
            ob.update_from_editmode()     # export what the user sees in edit mode
    p0 = float(s.p0)
    h = float(s.velocity_step) or parameter.auto_step(p0, param.kind)
    t = time.perf_counter()
    raw0 = parameter.evaluate(context, param, p0, log)
    seconds["export_p0"] = time.perf_counter() - t
    _check(cancel)
    if param.kind == "FRAME":
        parameter.constant_interpolation_warnings(context, p0, log)
    t = time.perf_counter()
    deriv, err = parameter.velocities(context, param, raw0, h, log)
    seconds["export_velocities"] = time.perf_counter() - t
    _check(cancel)
    rigid = sorted(m.name for m in raw0.meshes.values() if m.rigid)
    deforming = sorted(m.name for m in raw0.meshes.values() if not m.rigid)
    err_summary = parameter.summarize_error(deriv, err)
    info = {"parameter": dict(param.describe(), p0=p0), "velocity_step": h,
            "velocity_method": "central differences D(h), D(h/2) of Blender evaluations, "
                               "Richardson (4D(h/2)-D(h))/3; error estimate |D(h/2)-D(h)|",
            "velocity_error_max": max((v["max_error"] for v in err_summary.values()), default=0.0),
            "velocity_error": err_summary,
            "rigid_objects": rigid, "deforming_objects": deforming}
    scene = export.build_scene(raw0, deriv, info)
    if "FD" in s.estimators:
        t = time.perf_counter()
        fd = float(s.fd_step)
        minus = export.build_scene(parameter.evaluate(context, param, p0 - fd, log), None,
                                   {"p": p0 - fd})
        _check(cancel)
        plus = export.build_scene(parameter.evaluate(context, param, p0 + fd, log), None,
                                  {"p": p0 + fd})
        scene.fd_states = cs.FDStates(fd, minus, plus)
        seconds["export_fd_states"] = time.perf_counter() - t
    return scene


def run(context, s, progress=None, cancel=None):
    """The whole computation; returns ``(result, extra_report)``.  Raises ``ExportError``,
    ``SceneError``, ``Cancelled``.  The scene is restored before returning or raising."""
    cancel = cancel or CANCEL.is_set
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
    order = ("FD", "PATHWARP", "INTERIOR", "BOUNDARY", "TOTAL")
    asked = tuple(e for e in order if e in s.estimators)
    left_out = list(log.left_out)
    for e in asked:
        if e not in IMPLEMENTED:   # the core lists it in report["left_out"]; tell the user too
            log.warn(f"estimator {e} is not implemented yet; left out")
    scene.info["warnings"] = list(log.warnings)
    scene.info["left_out"] = left_out
    scene.validate()
    _check(cancel)
    from ..core import pipeline
    result = pipeline.compute(scene, estimators=asked, spp=int(s.spp), seed=int(s.seed),
                              max_bounces=int(s.max_bounces), threads=(int(s.threads) or None),
                              progress=progress, cancel=cancel)
    extra = {"blender": {"file": bpy.data.filepath, "scene": context.scene.name,
                         "version": bpy.app.version_string,
                         "settings": settings_dict(s),   # exporter info: report["exporter"]
                         "seconds": seconds}}
    return result, extra


def settings_dict(s) -> dict:
    return {"parameter": s.parameter, "target": s.target.name if s.target else None,
            "data_path": s.data_path, "array_index": s.array_index, "p0": s.p0,
            "fd_step": s.fd_step, "velocity_step": s.velocity_step, "spp": s.spp,
            "max_bounces": s.max_bounces, "seed": s.seed, "threads": s.threads,
            "estimators": sorted(s.estimators), "output_dir": s.output_dir}


class PATHWARP_OT_compute_gradient(bpy.types.Operator):
    """Export the scene and dH/dp, compute the image derivative dI/dp, bring the images back"""

    bl_idname = "pathwarp.compute_gradient"
    bl_label = "Compute Path Warp Gradient"
    bl_options = {"REGISTER"}  # no UNDO: the user's undo history is left alone

    @classmethod
    def poll(cls, context):
        return context.scene is not None and hasattr(context.scene, "path_warp")

    def execute(self, context):
        s = context.scene.path_warp
        errs = check_settings(s)
        if errs:
            self.report({"ERROR"}, "; ".join(errs))
            return {"CANCELLED"}
        CANCEL.clear()
        wm = context.window_manager
        interactive = not bpy.app.background and wm is not None

        def progress(frac, msg=""):
            if interactive:
                wm.progress_update(int(100 * max(0.0, min(1.0, frac))))

        if interactive:
            wm.progress_begin(0, 100)
        try:
            result, extra = run(context, s, progress)
        except (export.ExportError, cs.SceneError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        except Cancelled:
            self.report({"WARNING"}, "Path Warp: cancelled; the scene is unchanged")
            return {"CANCELLED"}
        except Exception as e:  # the core may raise its own Cancelled
            if type(e).__name__ == "Cancelled":
                self.report({"WARNING"}, "Path Warp: cancelled; the scene is unchanged")
                return {"CANCELLED"}
            raise
        finally:
            CANCEL.clear()
            if interactive:
                wm.progress_end()
        t = time.perf_counter()
        warnings = list(dict.fromkeys(result.warnings))
        for name, data in result.passes.items():
            _, n_bad = images.set_image(name, data)
            if n_bad:
                warnings.append(f"pass {name}: {n_bad} non-finite pixels set to 0")
        extra["blender"]["seconds"]["images"] = time.perf_counter() - t
        if len(warnings) != len(result.warnings):
            extra["warnings"] = warnings
        out = bpy.path.abspath(s.output_dir) if s.output_dir else ""
        if out:
            from ..core import imageio
            imageio.write_outputs(out, result, extra_report=extra)
        for w in warnings:
            self.report({"WARNING"}, w)
        names = ", ".join(images.image_name(n) for n in result.passes)
        s.last_report = f"{len(result.passes)} passes: {names}\n{len(warnings)} warnings" + \
                        (f"\nwritten to {out}" if out else "")
        self.report({"INFO"}, f"Path Warp: {names}" + (f" (written to {out})" if out else ""))
        return {"FINISHED"}


def register():
    bpy.utils.register_class(PATHWARP_OT_compute_gradient)


def unregister():
    bpy.utils.unregister_class(PATHWARP_OT_compute_gradient)
