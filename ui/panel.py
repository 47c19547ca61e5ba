"""Panels (issue 3 §6, issue 6 §3-4).

3D Viewport sidebar, tab "Path Warp": ``VIEW3D_PT_path_warp`` (parameter, estimators, sampling,
output, the button / progress and cancel) with sub-panels Display (overlay switch, pass, colour
map, range, opacity), Results (passes, timings), Warnings & Left Out, Error Report.
Image Editor sidebar, tab "Path Warp": ``IMAGE_PT_path_warp`` (per-pass min / max / RMS /
seconds, the warnings) and the display settings.

Panels only draw, and only from RNA: ``scene.path_warp`` (``report_json`` parsed by
:mod:`..blender.report`) and the running job's state ``window_manager.path_warp_job``
(:mod:`..blender.job`).  Every ``draw`` is exercised headless by ``tests/ui_harness.py``.
"""
import textwrap

import bpy

from ..blender import display, job, report

MAX_LINES = 12


def draw_button_or_progress(layout, context):
    st = job.state(context)
    if st is None or not st.running:
        layout.operator("pathwarp.compute_gradient", icon="RENDER_STILL")
        layout.operator("pathwarp.error_report", icon="GRAPH")
        if st is not None and st.outcome in ("ERROR", "CANCELLED") and st.message:
            box = layout.box()
            box.alert = st.outcome == "ERROR"
            label = "Last run failed" if st.outcome == "ERROR" else "Last run cancelled"
            box.label(text=label, icon="ERROR" if st.outcome == "ERROR" else "CANCEL")
            draw_lines(box, _wrap(st.message), limit=6, more="")
        return
    row = layout.row(align=True)
    row.progress(factor=float(st.fraction), text=f"{100 * st.fraction:.0f}% {st.message}", type="BAR")
    row.operator("pathwarp.cancel_compute", text="", icon="CANCEL")


def _wrap(text, width=60) -> list:
    """A long message as panel lines (labels do not wrap)."""
    return textwrap.wrap(str(text), width) or [""]


def draw_lines(layout, lines, icon="NONE", limit=MAX_LINES, more=" (see report.json)"):
    col = layout.column(align=True)
    for line in lines[:limit]:
        col.label(text=line, icon=icon)
    if len(lines) > limit:
        col.label(text=f"… {len(lines) - limit} more{more}")


def draw_stats_table(layout, s, highlight=None):
    rows = report.stats_rows(s)
    if not rows:
        layout.label(text="No results yet")
        return
    grid = layout.grid_flow(row_major=True, columns=5, even_columns=False, align=True)
    for h in ("Pass", "Min", "Max", "RMS", "Seconds"):
        grid.label(text=h)
    for r in rows:
        grid.label(text=r["name"], icon="RIGHTARROW" if r["name"] == highlight else "NONE")
        grid.label(text=report.fmt(r["min"]))
        grid.label(text=report.fmt(r["max"]))
        grid.label(text=report.fmt(r["rms"]))
        sec = report.fmt(r["seconds"])
        grid.label(text=sec + (" (shared)" if r["shared"] else ""))


def draw_stale(layout, s):
    """The stored report lists passes whose images did not come back with the file."""
    missing = report.stale(s)
    if not missing:
        return
    box = layout.box()
    box.alert = True
    box.label(text=f"Results are stale: {len(missing)} pass images are missing", icon="ERROR")
    box.label(text=f"({', '.join(missing[:4])}{'…' if len(missing) > 4 else ''}): "
                   f"output folder moved or deleted? Compute again")


def draw_display(layout, s, context):
    layout.use_property_split = True
    layout.use_property_decorate = False
    col = layout.column()
    col.prop(s, "display_pass")
    col.prop(s, "colormap")
    col.prop(s, "range_mode")
    if s.range_mode == "AUTO":
        col.prop(s, "range_percentile")
    else:
        col.prop(s, "range_max")
    m = display.shown(context.scene)
    if m is not None:
        col.label(text=f"Range {m.vmin:.4g} … {m.vmax:.4g} ({m.mode.lower()}, {m.label})")


class VIEW3D_PT_path_warp(bpy.types.Panel):
    bl_label = "Path Warp Gradient"
    bl_idname = "VIEW3D_PT_path_warp"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Path Warp"

    def draw(self, context):
        s = context.scene.path_warp
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        col = layout.column()
        col.prop(s, "parameter")
        if s.parameter == "PROPERTY":
            col.prop(s, "target")
            row = col.row(align=True)
            row.prop(s, "data_path")
            row.operator("pathwarp.pick_property", text="", icon="ANIM")
            col.prop(s, "array_index")
        col.prop(s, "p0")
        col.prop(s, "fd_step")
        col.prop(s, "velocity_step")
        col.prop(s, "velocity_side")
        col = layout.column()
        col.prop(s, "spp")
        col.prop(s, "sample_split")
        sub = col.column(align=True)
        sub.prop(s, "image_spp")
        sub.prop(s, "primary_spp")
        sub.prop(s, "shadow_spp")
        col.prop(s, "max_bounces")
        col.prop(s, "seed")
        col.prop(s, "threads")
        layout.label(text="Estimators")
        layout.prop(s, "estimators", expand=True)
        layout.prop(s, "output_dir")
        draw_button_or_progress(layout, context)
        draw_stale(layout, s)
        if s.last_report:
            draw_lines(layout.box(), s.last_report.splitlines())


class _Sub:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Path Warp"
    bl_parent_id = "VIEW3D_PT_path_warp"


class VIEW3D_PT_path_warp_display(_Sub, bpy.types.Panel):
    bl_label = "Display"
    bl_idname = "VIEW3D_PT_path_warp_display"

    def draw_header(self, context):
        self.layout.prop(context.scene.path_warp, "show_overlay", text="")

    def draw(self, context):
        s = context.scene.path_warp
        draw_display(self.layout, s, context)
        col = self.layout.column()
        col.active = s.show_overlay
        col.prop(s, "overlay_opacity")
        col.prop(s, "show_colorbar")
        rv3d = getattr(context.space_data, "region_3d", None)
        if s.show_overlay and rv3d is not None and rv3d.view_perspective != "CAMERA":
            col.label(text="Overlay shows in camera view (Numpad 0)", icon="INFO")


class VIEW3D_PT_path_warp_results(_Sub, bpy.types.Panel):
    bl_label = "Results"
    bl_idname = "VIEW3D_PT_path_warp_results"

    @classmethod
    def poll(cls, context):
        return report.has_passes(context.scene.path_warp)     # not after an error report alone

    def draw(self, context):
        s = context.scene.path_warp
        draw_stats_table(self.layout, s, s.display_pass)
        line = report.samples_line(report.report(s))
        if line:
            self.layout.label(text=line)
        t = report.timings(s)
        if t:
            box = self.layout.box()
            box.label(text="Timings (s)")
            draw_lines(box, [f"{k}: {'—' if v is None else f'{v:.3f}'}" for k, v in t], limit=20)


class VIEW3D_PT_path_warp_messages(_Sub, bpy.types.Panel):
    bl_label = "Warnings & Left Out"
    bl_idname = "VIEW3D_PT_path_warp_messages"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        s = context.scene.path_warp
        return bool(report.warnings(s) or report.left_out(s))

    def draw(self, context):
        s = context.scene.path_warp
        w, lo = report.warnings(s), report.left_out(s)
        if w:
            self.layout.label(text=f"Warnings ({len(w)})")
            draw_lines(self.layout, w, icon="ERROR")
        if lo:
            self.layout.label(text=f"Left out ({len(lo)})")
            draw_lines(self.layout, lo, icon="REMOVE")


class VIEW3D_PT_path_warp_errors(_Sub, bpy.types.Panel):
    bl_label = "Error Report"
    bl_idname = "VIEW3D_PT_path_warp_errors"

    @classmethod
    def poll(cls, context):
        return report.error_table(context.scene.path_warp) is not None

    def draw(self, context):
        s = context.scene.path_warp
        cols, rows = report.error_table(s)
        cols = cols[:6]
        grid = self.layout.grid_flow(row_major=True, columns=len(cols), even_columns=False, align=True)
        for c in cols:
            grid.label(text=str(c))
        for r in rows[:40]:
            for c in cols:
                grid.label(text=report.fmt(r.get(c)))
        notes = report.error_notes(s)
        if notes:
            box = self.layout.box()
            box.label(text=f"Notes ({len(notes)})")
            draw_lines(box, [line for n in notes for line in _wrap(n)], icon="INFO")


class IMAGE_PT_path_warp(bpy.types.Panel):
    bl_label = "Path Warp"
    bl_idname = "IMAGE_PT_path_warp"
    bl_space_type = "IMAGE_EDITOR"
    bl_region_type = "UI"
    bl_category = "Path Warp"

    @classmethod
    def poll(cls, context):
        return context.scene is not None and hasattr(context.scene, "path_warp")

    def draw(self, context):
        s = context.scene.path_warp
        layout = self.layout
        draw_button_or_progress(layout, context)
        shown = None
        sp = context.space_data
        img = getattr(sp, "image", None)
        if img is not None and img.name.startswith(report.IMAGE_PREFIX):
            shown = img.name[len(report.IMAGE_PREFIX):].removesuffix(" (view)")
        draw_stats_table(layout, s, shown)
        w = report.warnings(s)
        if w:
            box = layout.box()
            box.label(text=f"Warnings ({len(w)})")
            draw_lines(box, w, icon="ERROR")


class IMAGE_PT_path_warp_display(bpy.types.Panel):
    bl_label = "Display"
    bl_idname = "IMAGE_PT_path_warp_display"
    bl_space_type = "IMAGE_EDITOR"
    bl_region_type = "UI"
    bl_category = "Path Warp"
    bl_parent_id = "IMAGE_PT_path_warp"

    def draw(self, context):
        draw_display(self.layout, context.scene.path_warp, context)


CLASSES = (VIEW3D_PT_path_warp, VIEW3D_PT_path_warp_display, VIEW3D_PT_path_warp_results,
           VIEW3D_PT_path_warp_messages, VIEW3D_PT_path_warp_errors,
           IMAGE_PT_path_warp, IMAGE_PT_path_warp_display)


register, unregister = bpy.utils.register_classes_factory(CLASSES)
