"""``PATHWARP_OT_compute_gradient`` (``pathwarp.compute_gradient``): export, compute, bring back.

Issue 3 §5, issue 6 §1, issue 11 §3, DESIGN §1, §5, §8.  The compute is one
:class:`..blender.job.JobSpec` (:data:`SPEC`):

1. :func:`prepare` (main thread): check the settings (``scene.path_warp``) and the output folder
   — bad ones raise ``ValueError`` naming the setting, before anything is touched — then
   :func:`.prepare.export_run` with the FD estimator's step when ``FD`` is asked (the scene is
   restored before any core work).
2. :func:`core_compute` (any thread, no bpy): ``core.pipeline.compute`` on the exported Scene.
3. :func:`finish` (main thread): images ``PathWarp <pass>`` (data) and ``PathWarp <pass> (view)``
   (colour-mapped), the report for the panels, and with an output folder ``<pass>.exr``, PNG
   previews and ``report.json``.  Nothing is written before the result is complete, so a
   cancel leaves no half-written images or files.

The estimators and their order come from the core's table (``core.estimators.TABLE``); the
pass shown after a run is the asked estimator's with the highest ``shown``
(:func:`..blender.display.default_pass`), unless the user's chosen pass is among the new ones.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

import bpy
import numpy as np

from ..blender import display, images, job, preferences, report as stored
from ..core import estimators as core_estimators
from ..core import pipeline
from ..core.parallel import prestart
from ..core import scene as cs
from ..core.report import dumps as report_dumps
from . import output, parameter
from .prepare import check_settings, compute_fd_steps, export_run, settings_dict

__all__ = ["SPEC", "prepare", "core_compute", "finish", "start_job"]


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
    counts: dict = field(default_factory=dict)    # Settings' sample counts (core.samples)
    parallel: str = "PROCESSES"                   # Settings.parallel: the add-on preference


def prepare(context, s, cancel=None) -> Prepared:
    """Main thread: validate, export (scene restored before returning or raising).
    Raises ``ValueError`` (bad settings), ``ExportError``, ``SceneError``, ``Cancelled``."""
    errs = check_settings(s)
    if errs:
        raise ValueError("; ".join(errs))
    out = output.folder(context, s)               # before anything is exported or replaced
    threads = preferences.threads(s, context)
    parallel = preferences.parallel(context)
    prestart(threads, parallel)                   # worker processes start while the scene exports
    scene, seconds = export_run(context, s, compute_fd_steps(s), cancel)
    asked = tuple(e for e in core_estimators.NAMES if e in s.estimators)
    extra = {"blender": {"file": bpy.data.filepath, "scene": context.scene.name,
                         "version": bpy.app.version_string,
                         "settings": dict(settings_dict(s), threads_used=threads, parallel_used=parallel,
                                          output_dir_used=out),
                         "seconds": seconds}}
    return Prepared(scene, asked, int(s.spp), int(s.seed), int(s.max_bounces), threads, out, extra,
                    sample_counts(s), parallel)


def sample_counts(s) -> dict:
    """``scene.path_warp``'s sample counts as :class:`core.settings.Settings` fields (0 = None:
    chosen by the split)."""
    return {"sample_split": str(s.sample_split),
            **{k: (int(getattr(s, k)) or None) for k in ("image_spp", "primary_spp", "shadow_spp")}}


def core_compute(prep: Prepared, progress=None, cancel=None):
    """Any thread (no bpy): ``core.pipeline.compute`` on the exported Scene."""
    return pipeline.compute(prep.scene, estimators=prep.estimators, spp=prep.spp, seed=prep.seed,
                            max_bounces=prep.max_bounces, threads=prep.threads, parallel=prep.parallel,
                            **prep.counts, progress=progress, cancel=cancel)


def finish(context, s, prep: Prepared, result) -> job.Published:
    """Main thread: files, images, view images, panel data.

    The files go first (one whole run, :mod:`.output`): when they cannot be written the
    ``OSError`` leaves the folder and every image in ``bpy.data`` as they were.  The data
    images are then backed by the run's EXRs, or packed into the .blend without an output
    folder, so they survive save and reopen (:mod:`..blender.images`).  The user's chosen pass
    stays shown when the new run has it."""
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
    had_results = stored.has_passes(s)
    for name, data in result.passes.items():
        if out:
            images.show_file(name, os.path.join(run["folder"], f"{name}.exr"))
        else:
            images.set_image(name, data)
            images.pack(name)
    stored.set_stale(s, [])
    rep = dict(result.report)
    rep.update(extra)
    if run:
        rep["run"] = run
    s.report_json = report_dumps(rep)
    names = list(result.passes)
    if not had_results or s.display_pass_name not in names:   # keep the user's choice when it exists
        s.display_pass_name = display.default_pass(names)
    warnings += display.refresh(context.scene, all_passes=True)
    show_in_image_editors(context, s.display_pass_name)
    extra["blender"]["seconds"]["images"] = time.perf_counter() - t
    rep["blender"] = extra["blender"]
    rep["warnings"] = warnings              # the panel lists every warning the run gave
    s.report_json = report_dumps(rep)
    summary = ", ".join(images.image_name(n) for n in names)
    return job.Published(f"Path Warp: {summary}" + (f" (written to {out})" if out else ""), warnings)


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


SPEC = job.JobSpec(
    kind="COMPUTE", label="Path Warp", prepare=prepare, work=core_compute, publish=finish,
    cancelled="Path Warp: cancelled; the scene is unchanged",
    cannot_write="Path Warp: cannot write the outputs",
    details="listed under Warnings & Left Out and in report.json")


def start_job(context, s) -> job.Runner:
    """Check, export (scene restored) and start the worker; raises like :func:`prepare`."""
    return job.start(SPEC, context, s)


class PATHWARP_OT_compute_gradient(job.JobOperator, bpy.types.Operator):
    """Export the scene and dH/dp, compute the image derivative dI/dp, bring the images back"""

    bl_idname = "pathwarp.compute_gradient"
    bl_label = "Compute Path Warp Gradient"
    bl_options = {"REGISTER"}   # one undo step is pushed after a run that brought results back

    spec = SPEC


CLASSES = (PATHWARP_OT_compute_gradient,)
register, unregister = bpy.utils.register_classes_factory(CLASSES)
