"""``PATHWARP_OT_error_report`` (``pathwarp.error_report``): error against run time (issue 5 §4).

For every chosen estimator (``scene.path_warp.estimators``) and a doubling series of spp, the wall
seconds, RMSE, relative RMSE and bias against a high-spp ``fd`` reference at two steps
(``fd_step`` and ``fd_step/2``, common random numbers; the finer step or Richardson, whichever
has the smaller estimated error) — :mod:`core.errorreport`.
A Blender scene has no analytic reference; the report says which reference it used.

The same job as the compute (:class:`..blender.job.JobSpec`, :data:`SPEC`), with its own steps:

1. :func:`prepare` (main thread): check the settings (bad ones, and an empty output folder, raise
   with the setting's name before anything is touched); :func:`.prepare.export_run` with the fd
   steps the reference needs — ``fd_step`` (the FD estimator, and the reference's coarse step)
   and ``fd_step/2`` — whatever the user's estimators are.
2. :func:`core_report` (any thread, no bpy): the reference, then :func:`core.errorreport.run`.
3. :func:`finish` (main thread): ``error_report.csv/.json/.png`` into the output folder (all or
   nothing), the plot as the image datablock ``PathWarp error_report``, the rows and notes in
   ``scene.path_warp.report_json["error_report"]`` for the panel's Error Report section.

Invoked from the UI, the operator first shows its settings in a dialog (``invoke_props_dialog``):
``spp_series`` ("" = doubling up to the scene's spp from an eighth of it, e.g. 2,4,8,16; or
"4,8,16" or "4..64"), ``reference_spp`` (0 = 16 × the largest spp), ``reference_method`` (AUTO,
FINER or RICHARDSON); *OK* starts the run in the worker thread.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field

import bpy
from bpy.props import BoolProperty, EnumProperty, IntProperty, StringProperty

from ..blender import images, job, preferences
from ..core import errorreport as er
from ..core import estimators as core_estimators
from ..core import scene as cs
from ..core.parallel import prestart
from ..core.report import dumps as report_dumps
from ..core.streams import REFERENCE_SEED_OFFSET
from . import output
from .prepare import FD_STEP, check_settings, export_run, settings_dict

IMAGE_NAME = images.PREFIX + "error_report"      # "PathWarp error_report"
REFERENCE_STEP = "FD Step (the reference's step)"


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


def reference_fd_steps(s, reference_step=0.0) -> list:
    """``fd_step`` first (``fd_states``: the FD estimator), then the reference's steps ``k`` and
    ``k/2`` (``k = reference_step``, 0 = ``fd_step``, which is then not repeated)."""
    fd = float(s.fd_step)
    k = float(reference_step) or fd
    steps = [(FD_STEP, fd)]
    if k != fd:
        steps.append((REFERENCE_STEP, k))
    return steps + [(REFERENCE_STEP, k / 2.0)]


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
    extra: dict = field(default_factory=dict)
    sample_split: str = "SPP"
    parallel: str = "PROCESSES"             # Settings.parallel: the add-on preference


def check(context, s, spp_series="", reference_spp=0) -> tuple:
    """``(errors, spps, out_dir)``: errors name the setting (empty list = fine)."""
    errs = check_settings(s)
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


def export_for_report(context, s, cancel=None, reference_step=0.0) -> cs.Scene:
    """The scene the report needs (:func:`reference_fd_steps`), the user's scene restored."""
    scene, seconds = export_run(context, s, reference_fd_steps(s, reference_step), cancel)
    scene.info["blender_seconds"] = seconds
    return scene


def prepare(context, s, spp_series="", reference_spp=0, reference_method="AUTO",
            cancel=None) -> Prepared:
    """Main thread: check, export (scene restored).  Raises ``ValueError`` (bad settings),
    ``ExportError``, ``SceneError``, ``Cancelled``."""
    errs, spps, out = check(context, s, spp_series, reference_spp)
    if errs:
        raise ValueError("; ".join(errs))
    prestart(preferences.threads(s, context), preferences.parallel(context))   # while the scene exports
    scene = export_for_report(context, s, cancel)
    asked = tuple(e for e in core_estimators.NAMES if e in s.estimators)
    ref_spp = int(reference_spp) or 16 * max(spps)
    extra = {"file": bpy.data.filepath, "scene": context.scene.name, "version": bpy.app.version_string,
             "settings": dict(settings_dict(s), spp_series=spps, reference_spp=ref_spp)}
    return Prepared(scene, asked, spps, ref_spp, reference_method.lower(), int(s.seed), int(s.max_bounces),
                    preferences.threads(s, context), out, extra, str(s.sample_split),
                    preferences.parallel(context))


def core_report(prep: Prepared, progress=None, cancel=None) -> er.Report:
    """Any thread (no bpy): the fd reference (its own seed) and the series."""
    progress = progress or (lambda f, m: None)
    cost_ref = 4 * prep.reference_spp
    cost_run = 3 * len(prep.estimators) * sum(prep.spps)
    share = cost_ref / max(cost_ref + cost_run, 1)
    ref = er.auto_reference(prep.scene, "fd", spp=prep.reference_spp,
                            seed=prep.seed + REFERENCE_SEED_OFFSET, threads=prep.threads,
                            parallel=prep.parallel, max_bounces=prep.max_bounces,
                            method=prep.reference_method, cancel=cancel,
                            progress=lambda f, m: progress(share * f, m))
    rep = er.run(prep.scene, prep.estimators, prep.spps, ref, seed=prep.seed, threads=prep.threads,
                 parallel=prep.parallel, max_bounces=prep.max_bounces, cancel=cancel,
                 sample_split=prep.sample_split,
                 progress=lambda f, m: progress(share + (1 - share) * f, m))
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


def finish(context, s, prep: Prepared, rep: er.Report) -> job.Published:
    """Main thread: files, plot image, panel rows and notes."""
    paths = er.write(rep, prep.out_dir, title=f"{context.scene.name}: error against time "
                                              f"(reference {rep.reference.kind})")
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
    return job.Published(summary, list(rep.notes))


SPEC = job.JobSpec(
    kind="ERROR_REPORT", label="Path Warp error report", prepare=prepare, work=core_report,
    publish=finish, cancelled="Path Warp error report: cancelled; nothing written",
    cannot_write="Path Warp: cannot write the error report",
    details="listed in the Error Report panel and error_report.json")


def start_job(context, s, spp_series="", reference_spp=0, reference_method="AUTO") -> job.Runner:
    return job.start(SPEC, context, s, spp_series=spp_series, reference_spp=reference_spp,
                     reference_method=reference_method)


class PATHWARP_OT_error_report(job.JobOperator, bpy.types.Operator):
    """Error against run time of the chosen estimators (RMSE, relative RMSE, bias) against a
    high-sample fd reference; CSV, JSON and a log-log plot into the output folder"""

    bl_idname = "pathwarp.error_report"
    bl_label = "Path Warp Error Report"
    bl_options = {"REGISTER"}   # one undo step is pushed after a run that brought results back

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
    # set by invoke when the dialog is shown: its OK runs the job in the worker (not remembered)
    from_dialog: BoolProperty(default=False, options={"HIDDEN", "SKIP_SAVE"})

    spec = SPEC
    poll_seconds = 0.2

    def job_args(self) -> dict:
        return {"spp_series": self.spp_series, "reference_spp": int(self.reference_spp),
                "reference_method": self.reference_method}

    def invoke(self, context, event):
        if not job.has_event_loop(context):
            return self.execute(context)
        self.from_dialog = True
        return context.window_manager.invoke_props_dialog(self, width=420, title="Path Warp Error Report",
                                                          confirm_text="Run")

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        s = context.scene.path_warp
        col = layout.column()
        col.prop(self, "spp_series")
        series = self.spp_series.strip() or ", ".join(str(x) for x in default_series(s.spp))
        col.label(text=f"Series: {series}")
        col.prop(self, "reference_spp")
        col.prop(self, "reference_method")
        col.label(text=f"Estimators: {', '.join(e for e in core_estimators.NAMES if e in s.estimators) or '—'}")
        raw, _where = output.raw_setting(context, s)
        col.label(text=f"Output: {raw or '(none: set the Output Directory)'}",
                     icon="NONE" if raw else "ERROR")

    def execute(self, context):
        if self.from_dialog and job.has_event_loop(context):
            return self.start_modal(context)
        return job.JobOperator.execute(self, context)


CLASSES = (PATHWARP_OT_error_report,)
register, unregister = bpy.utils.register_classes_factory(CLASSES)
