"""``PATHWARP_OT_error_report`` (``pathwarp.error_report``): error against run time (issue 5 §4).

For every chosen estimator (``scene.path_warp.estimators``) and a doubling series of spp, the wall
seconds, RMSE, relative RMSE and bias against a high-spp ``fd`` reference at two steps
(``fd_step`` and ``fd_step/2``, common random numbers; the finer step or Richardson, whichever
has the smaller estimated error) — :mod:`core.errorreport`.
A Blender scene has no analytic reference; the report says which reference it used.

Three steps, as in :mod:`.compute`:

1. :func:`prepare` (main thread): check the settings (bad ones, and an empty output folder, cancel
   with an error naming the setting before anything is touched); snapshot the scene; export at
   ``p0`` (with velocities), ``p0 ± h`` and ``p0 ± h/2`` (full exports); restore the scene
   exactly, in ``finally``, before any core work.
2. :func:`core_report` (any thread, no bpy): the reference, then :func:`core.errorreport.run`.
3. :func:`finish` (main thread): ``error_report.csv/.json/.png`` into the output folder (all or
   nothing), the plot as the image datablock ``PathWarp error_report``, the rows in
   ``scene.path_warp.report_json["error_report"]`` for the panel's Error Report table.

In background mode and from ``execute`` everything runs synchronously.  Interactively the core
runs in a worker thread (:class:`.worker.Job`), registered as ``compute.ACTIVE["runner"]`` so the
panel shows its progress and its cancel button, one run at a time; progress in the status bar,
Esc cancels, and nothing is written before the report is complete.

Operator properties: ``spp_series`` ("" = doubling up to the scene's spp from an eighth of it,
e.g. 2,4,8,16; or "4,8,16" or "4..64"), ``reference_spp`` (0 = 16 × the largest spp),
``reference_method`` (AUTO, FINER or RICHARDSON).
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field

import bpy
from bpy.props import EnumProperty, IntProperty, StringProperty

from ..core import errorreport as er
from ..core import estimators as core_estimators
from ..core.report import dumps as report_dumps
from ..core import scene as cs
from ..core.errors import Cancelled
from ..core.streams import REFERENCE_SEED_OFFSET
from ..ui import images, preferences
from . import compute, export, output, parameter, state

IMAGE_NAME = images.PREFIX + "error_report"      # "PathWarp error_report"


def default_series(spp: int) -> list:
    """Doubling series ending at ``spp`` from about an eighth of it (at least 1)."""
    spp = max(int(spp), 1)
    lo = spp
    while lo > 1 and lo * 8 > spp:
        lo //= 2
    lo = max(lo, 1)
    out = []
    s = spp
    while s >= lo:
        out.append(s)
        if s == 1:
            break
        s //= 2
    return sorted(out)


class _WithFD:
    """The settings as :func:`compute.export_all` reads them, with FD always on (the reference
    needs the states at ``p0 ± fd_step`` whatever the user's estimators are)."""

    def __init__(self, s):
        self._s = s
        self.estimators = set(s.estimators) | {"FD"}

    def __getattr__(self, name):
        return getattr(self._s, name)


@dataclass
class Prepared:
    scene: cs.Scene
    estimators: tuple
    spps: list
    reference_spp: int
    reference_method: str
    seed: int
    max_bounces: int
    threads: int | None
    out_dir: str
    notes: list = field(default_factory=list)
    extra: dict = field(default_factory=dict)


def check(context, s, spp_series="", reference_spp=0) -> tuple:
    """``(errors, spps, out_dir)``: errors name the setting (empty list = fine)."""
    errs = compute.check_settings(s)
    try:
        out = output.folder(context, s)
    except output.OutputFolderError as e:
        errs.append(str(e))
        out = None
    if out == "":
        errs.append("Output Directory (scene.path_warp.output_dir) is empty: the error report writes "
                    "error_report.csv, .json and .png there; set it (or the add-on preference "
                    "Default Output Folder)")
    spps = []
    try:
        spps = er.parse_spps(spp_series) if str(spp_series).strip() else default_series(s.spp)
    except cs.SceneError as e:
        errs.append(f"SPP Series (spp_series): {e}")
    if reference_spp < 0:
        errs.append(f"Reference Samples (reference_spp) must be >= 0 (0 = automatic), got {reference_spp}")
    return errs, spps, out


def export_for_report(context, s, cancel=None, log=None, reference_step=0.0) -> cs.Scene:
    """Export at ``p0`` (velocities), ``p0 ± fd_step`` (``fd_states``, the FD estimator) and, for
    the fd reference, ``p0 ± k`` and ``p0 ± k/2`` (``fd_extra``), ``k = reference_step`` (0 =
    fd_step); the scene is restored exactly before returning or raising."""
    cancel = cancel or compute.CANCEL.is_set
    param = parameter.Parameter(context, s)
    log = log or export.ExportLog()
    seconds = {}
    snap = state.Snapshot(context, param)
    t0 = time.perf_counter()
    k = float(reference_step) or float(s.fd_step)
    p0 = float(s.p0)
    steps = [k, k / 2.0] if k != float(s.fd_step) else [k / 2.0]
    parameter.check_steps(param, p0, [("FD Step (the reference's step)", h, h) for h in steps])
    try:
        scene = compute.export_all(context, _WithFD(s), param, cancel, log, seconds)
        if cancel():
            raise Cancelled()
        scene.fd_extra = []
        for h in steps:
            raw_m = parameter.evaluate(context, param, p0 - h, log)
            minus = export.build_scene(raw_m, None, {"p": raw_m.p})
            if cancel():
                raise Cancelled()
            raw_p = parameter.evaluate(context, param, p0 + h, log)
            plus = export.build_scene(raw_p, None, {"p": raw_p.p})
            scene.fd_extra.append(cs.FDStates((raw_p.p - raw_m.p) / 2.0, minus, plus))
    finally:
        t = time.perf_counter()
        snap.restore()
        seconds["restore"] = time.perf_counter() - t
    seconds["export"] = time.perf_counter() - t0
    scene.info["warnings"] = list(log.warnings)
    scene.info["left_out"] = list(log.left_out)
    scene.info["blender_seconds"] = seconds
    return scene.validate()


def prepare(context, s, spp_series="", reference_spp=0, reference_method="AUTO",
            cancel=None) -> Prepared:
    """Main thread: check, export (scene restored).  Raises ``ValueError`` (bad settings),
    ``ExportError``, ``SceneError``, ``Cancelled``."""
    errs, spps, out = check(context, s, spp_series, reference_spp)
    if errs:
        raise ValueError("; ".join(errs))
    scene = export_for_report(context, s, cancel)
    asked = tuple(e for e in core_estimators.NAMES if e in s.estimators)
    notes = []
    ref_spp = int(reference_spp) or 16 * max(spps)
    extra = {"file": bpy.data.filepath, "scene": context.scene.name, "version": bpy.app.version_string,
             "settings": dict(compute.settings_dict(s), spp_series=spps, reference_spp=ref_spp)}
    return Prepared(scene, asked, spps, ref_spp, reference_method.lower(), int(s.seed), int(s.max_bounces),
                    preferences.threads(s, context), out, notes, extra)


def core_report(prep: Prepared, progress=None, cancel=None) -> er.Report:
    """Any thread (no bpy): the fd reference (its own seed) and the series."""
    progress = progress or (lambda f, m: None)
    cost_ref = 4 * prep.reference_spp
    cost_run = 3 * len(prep.estimators) * sum(prep.spps)
    share = cost_ref / max(cost_ref + cost_run, 1)
    ref = er.auto_reference(prep.scene, "fd", spp=prep.reference_spp,
                            seed=prep.seed + REFERENCE_SEED_OFFSET, threads=prep.threads,
                            max_bounces=prep.max_bounces, method=prep.reference_method, cancel=cancel,
                            progress=lambda f, m: progress(share * f, m))
    rep = er.run(prep.scene, prep.estimators, prep.spps, ref, seed=prep.seed, threads=prep.threads,
                 max_bounces=prep.max_bounces, cancel=cancel,
                 progress=lambda f, m: progress(share + (1 - share) * f, m))
    rep.notes = list(prep.notes) + rep.notes
    rep.settings["blender"] = prep.extra
    return rep


def load_plot(path: str):
    """The PNG as ``PathWarp error_report`` (reloaded in place when it exists)."""
    img = bpy.data.images.get(IMAGE_NAME)
    if img is not None and bpy.path.abspath(img.filepath) == path:
        img.reload()
        return img
    if img is not None:
        bpy.data.images.remove(img)
    img = bpy.data.images.load(path, check_existing=False)
    img.name = IMAGE_NAME
    img.use_fake_user = True                # kept by a saved file (it is the run's PNG)
    return img


def finish(context, s, prep: Prepared, rep: er.Report) -> tuple:
    """Main thread: files, plot image, panel rows.  Returns ``(notes, summary)``."""
    paths = er.write(rep, prep.out_dir, title=f"{context.scene.name}: error against time "
                                              f"(reference {rep.reference.kind})")
    warnings = list(rep.notes)
    if paths["png"]:
        load_plot(paths["png"])
    try:
        doc = json.loads(s.report_json) if s.report_json else {}
        if not isinstance(doc, dict):
            doc = {}
    except ValueError:
        doc = {}
    doc["error_report"] = {"rows": rep.panel_rows(), "reference": rep.reference.to_dict(),
                           "equal_error_speedup": rep.summary, "notes": rep.notes,
                           "files": paths, "image": IMAGE_NAME if paths["png"] else None}
    s.report_json = report_dumps(doc)
    sp = ", ".join(f"{e} {v['speedup']:.3g}x" for e, v in rep.summary.items())
    base = next(iter(rep.summary.values()))["baseline"] if rep.summary else ""
    summary = (f"Path Warp error report: {len(rep.rows)} rows, reference {rep.reference.kind}, "
               f"written to {prep.out_dir}" + (f"; equal-error speed-up over {base}: {sp}" if sp else ""))
    return warnings, summary


def run(context, s, spp_series="", reference_spp=0, reference_method="AUTO", progress=None,
        cancel=None):
    """Synchronously: prepare, core, finish.  Returns ``(report, warnings, summary)``."""
    cancel = cancel or compute.CANCEL.is_set
    prep = prepare(context, s, spp_series, reference_spp, reference_method, cancel)
    rep = core_report(prep, progress, cancel)
    warnings, summary = finish(context, s, prep, rep)
    return rep, warnings, summary


class Runner(compute.Runner):
    """An interactive error report: a :class:`compute.Runner` whose worker runs the report, so
    the panel's progress bar and ``pathwarp.cancel_compute`` treat it like a compute run."""

    label = "Path Warp error report"
    cancelled = "Path Warp error report: cancelled; nothing written"
    cannot_write = "Path Warp: cannot write the error report"
    warning_level = "INFO"

    def work(self, prep, progress, cancel):
        return core_report(prep, progress, cancel)

    def bring_back(self, context, s, result) -> tuple:
        return finish(context, s, self.prep, result)


def start_job(context, s, spp_series="", reference_spp=0, reference_method="AUTO") -> Runner:
    if compute.ACTIVE["runner"] is not None:
        raise RuntimeError("Path Warp: a computation is already running")
    compute.CANCEL.clear()
    return Runner(context, prepare(context, s, spp_series, reference_spp, reference_method)).start()


class PATHWARP_OT_error_report(compute.ModalRun, bpy.types.Operator):
    """Error against run time of the chosen estimators (RMSE, relative RMSE, bias) against a
    high-sample fd reference; CSV, JSON and a log-log plot into the output folder"""

    bl_idname = "pathwarp.error_report"
    bl_label = "Path Warp Error Report"
    bl_options = {"REGISTER"}

    spp_series: StringProperty(
        name="SPP Series", default="",
        description="Samples per pixel of the series: '4,8,16', '4..64' (doubling), "
                    "or empty = doubling up to the scene's Samples from an eighth of it")
    reference_spp: IntProperty(name="Reference Samples", default=0, min=0,
                               description="Samples of the fd reference (0 = 16 x the largest of the series)")
    reference_method: EnumProperty(
        name="Reference", default="AUTO",
        items=(("AUTO", "Automatic", "Finer step or Richardson, whichever has the smaller estimated error"),
               ("FINER", "Finer Step", "fd at fd_step/2 (fd at fd_step gives its error estimate)"),
               ("RICHARDSON", "Richardson", "fd at fd_step and fd_step/2, Richardson-extrapolated "
                                            "(removes O(h²), amplifies noise)")))

    poll_seconds = 0.2

    @classmethod
    def poll(cls, context):
        return (context.scene is not None and hasattr(context.scene, "path_warp")
                and compute.ACTIVE["runner"] is None)

    def _args(self):
        return self.spp_series, int(self.reference_spp), self.reference_method

    def execute(self, context):
        s = context.scene.path_warp
        compute.CANCEL.clear()
        try:
            rep, warnings, summary = run(context, s, *self._args(), cancel=compute.CANCEL.is_set)
        except (ValueError, export.ExportError, cs.SceneError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        except Cancelled:
            self.report({"WARNING"}, "Path Warp error report: cancelled; nothing written")
            return {"CANCELLED"}
        except OSError as e:
            self.report({"ERROR"}, f"Path Warp: cannot write the error report: {e}")
            return {"CANCELLED"}
        finally:
            compute.CANCEL.clear()
        for w in warnings:
            self.report({"INFO"}, w)
        self.report({"INFO"}, summary)
        return {"FINISHED"}

    def start_runner(self, context):
        return start_job(context, context.scene.path_warp, *self._args())


CLASSES = (PATHWARP_OT_error_report,)


def register():
    for c in CLASSES:
        if not c.is_registered:
            bpy.utils.register_class(c)


def unregister():
    r = compute.ACTIVE["runner"]
    if isinstance(r, Runner):           # never leave a thread running into unloaded code
        r.job.cancel()
        r.job.join(10.0)
        r.end()
    for c in reversed(CLASSES):
        if c.is_registered:
            bpy.utils.unregister_class(c)
