"""The main thread's part before a run: check the settings, export the scene, restore it
(issue 3 §4-5, issue 5 §4, issue 11 §3; DESIGN §1, §5, §8).

Both jobs (``compute``, ``error_report``) call :func:`export_run`: snapshot the user's scene
(:mod:`.state`), then in ``try/finally`` (restored after success, error or cancel) Blender at
``p0`` (full export), at ``p0 ± h``, ``p0 ± h/2`` (velocities and normals' derivatives, rigid
objects by their matrix only) and at ``p0 ± k`` for every fd step ``k`` the job asks for (full
exports: the true ``H``, not linearised), every evaluation from Blender's render depsgraph
(:mod:`.render_depsgraph`: what Cycles renders).  The first fd step becomes ``Scene.fd_states``
(the FD estimator), the others ``Scene.fd_extra`` (the error report's reference).  The scene is
restored *here*, before any core work.
"""
from __future__ import annotations

import math
import time

from ..blender.job import CANCEL
from ..core import scene as cs
from ..core.errors import Cancelled
from . import export, parameter, render_depsgraph, state

FD_STEP = "FD Step"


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


def settings_dict(s) -> dict:
    return {"parameter": s.parameter, "target": s.target.name if s.target else None,
            "data_path": s.data_path, "array_index": s.array_index, "p0": s.p0,
            "fd_step": s.fd_step, "velocity_step": s.velocity_step,
            "velocity_side": getattr(s, "velocity_side", "CENTRED"), "spp": s.spp,
            "sample_split": s.sample_split, "image_spp": s.image_spp, "primary_spp": s.primary_spp,
            "shadow_spp": s.shadow_spp,
            "max_bounces": s.max_bounces, "seed": s.seed, "threads": s.threads,
            "estimators": sorted(s.estimators), "output_dir": s.output_dir}


def compute_fd_steps(s) -> list:
    """The compute's fd steps: ``fd_step`` when the FD estimator is asked, else none."""
    return [(FD_STEP, float(s.fd_step))] if "FD" in s.estimators else []


def export_all(context, s, param, cancel, log: export.ExportLog, seconds: dict, fd_steps):
    """Blender → core Scene at ``p0`` with velocities and the states at ``p0 ± k`` for every
    ``(setting label, k)`` of ``fd_steps`` (the first → ``fd_states``, the rest → ``fd_extra``),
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
    parameter.check_steps(param, p0, [(label, k, k) for label, k in fd_steps]
                          + [("Velocity Step" if s.velocity_step else "the automatic velocity step", h, h / 2)])
    export.camera_values(context.scene, export.ExportLog())   # camera errors before the pipeline's

    def work(evaluation):
        param.evaluation = evaluation
        try:
            return _export_states(context, s, param, cancel, log, seconds, p0, auto, h, fd_steps)
        finally:
            param.evaluation = None
    return render_depsgraph.evaluate(context, work)


def _export_states(context, s, param, cancel, log: export.ExportLog, seconds: dict, p0, auto, h, fd_steps):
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
            "rigid_objects": rigid, "deforming_objects": deforming,
            "film_exposure": raw0.film_exposure}      # already in every emitter (lights.apply_film_exposure)
    scene = export.build_scene(raw0, deriv, info, log)
    states = []
    for i, (_label, k) in enumerate(fd_steps):
        t = time.perf_counter()
        raw_m = parameter.evaluate(context, param, p0 - k, log)
        minus = export.build_scene(raw_m, None, {"p": raw_m.p})
        _check(cancel)
        raw_p = parameter.evaluate(context, param, p0 + k, log)
        plus = export.build_scene(raw_p, None, {"p": raw_p.p})
        if i == 0:
            parameter.check_fd_resolved(raw0, deriv, raw_m, raw_p, k)
        _check(cancel)
        # the step Blender took (p0 ± k rounded as it stores p), within 1 % of k
        states.append(cs.FDStates((raw_p.p - raw_m.p) / 2.0, minus, plus))
        seconds["export_fd_states" if i == 0 else f"export_fd_states_{i + 1}"] = time.perf_counter() - t
    if states:
        scene.fd_states = states[0]
        scene.fd_extra = states[1:]
    return scene


def export_run(context, s, fd_steps, cancel=None) -> tuple:
    """Snapshot, :func:`export_all`, restore (always), validate: ``(core Scene, seconds)``.
    Raises ``ExportError``, ``SceneError``, ``Cancelled``; the scene is as it was either way."""
    cancel = cancel or CANCEL.is_set
    param = parameter.Parameter(context, s)       # validates data_path / target before touching
    log = export.ExportLog()
    seconds = {}
    snap = state.Snapshot(context, param)
    t_export = time.perf_counter()
    try:
        scene = export_all(context, s, param, cancel, log, seconds, fd_steps)
    finally:
        t = time.perf_counter()
        snap.restore()
        seconds["restore"] = time.perf_counter() - t
    seconds["export"] = time.perf_counter() - t_export
    scene.info["warnings"] = list(log.warnings)
    scene.info["left_out"] = list(log.left_out)
    scene.validate()
    _check(cancel)
    return scene, seconds
