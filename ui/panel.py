"""Panels (issue 3 §6, issue 6 §3-4).

3D Viewport sidebar, tab "Path Warp": ``VIEW3D_PT_path_warp`` (parameter, estimators, sampling,
output, the button / progress and cancel) with sub-panels Display (overlay switch, pass, colour
map, range, opacity), Results (passes, timings), Warnings & Left Out, Error Report.
Image Editor sidebar, tab "Path Warp": ``IMAGE_PT_path_warp`` (per-pass min / max / RMS /
seconds, the warnings) and the display settings.

Panels only draw: everything shown comes from ``scene.path_warp`` (``report_json`` parsed by
:mod:`.results`) and the running job (``operators.compute.ACTIVE``).
"""
import bpy

from . import results

MAX_LINES = 12


def _runner():
    from ..operators import compute
    return compute.ACTIVE["runner"]


def draw_button_or_progress(layout):
    r = _runner()
    if r is None:
        layout.operator("pathwarp.compute_gradient", icon="RENDER_STILL")
        layout.operator("pathwarp.error_report", icon="GRAPH")
        return
    row = layout.row(align=True)
    row.progress(factor=float(r.job.fraction),
                 text=f"{100 * r.job.fraction:.0f}% {r.job.message}", type="BAR")
    row.operator("pathwarp.cancel_compute", text="", icon="CANCEL")


def draw_lines(layout, lines, icon="NONE", limit=MAX_LINES):
    col = layout.column(align=True)
    for line in lines[:limit]:
        col.label(text=line, icon=icon)
    if len(lines) > limit:
        col.label(text=f"… {len(lines) - limit} more (see report.json)")


def draw_stats_table(layout, s, highlight=None):
    rows = results.stats_rows(s)
    if not rows:
        layout.label(text="No results yet")
        return
    grid = layout.grid_flow(row_major=True, columns=5, even_columns=False, align=True)
    for h in ("Pass", "Min", "Max", "RMS", "Seconds"):
        grid.label(text=h)
    for r in rows:
        grid.label(text=r["name"], icon="RIGHTARROW" if r["name"] == highlight else "NONE")
        grid.label(text=results.fmt(r["min"]))
        grid.label(text=results.fmt(r["max"]))
        grid.label(text=results.fmt(r["rms"]))
        sec = results.fmt(r["seconds"])
        grid.label(text=sec + (" (shared)" if r["shared"] else ""))


def draw_stale(layout, s):
    """The stored report lists passes whose images did not come back with the file."""
    missing = results.stale(s)
    if not missing:
        return
    box = layout.box()
    box.alert = True
    box.label(text=f"Results are stale: {len(missing)} pass images are missing", icon="ERROR")
    box.label(text=f"({', '.join(missing[:4])}{'…' if len(missing) > 4 else ''}): "
                   f"output folder moved or deleted? Compute again")


def draw_display(layout, s):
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
    from . import display
    m = display.shown(bpy.context.scene)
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
        col.prop(s, "max_bounces")
        col.prop(s, "seed")
        col.prop(s, "threads")
        layout.label(text="Estimators")
        layout.prop(s, "estimators", expand=True)
        layout.prop(s, "output_dir")
        draw_button_or_progress(layout)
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
        draw_display(self.layout, s)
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
        return bool(context.scene.path_warp.report_json)

    def draw(self, context):
        s = context.scene.path_warp
        draw_stats_table(self.layout, s, s.display_pass)
        t = results.timings(s)
        if t:
            box = self.layout.box()
            box.label(text="Timings (s)")
            draw_lines(box, [f"{k}: {v:.3f}" for k, v in t], limit=20)


class VIEW3D_PT_path_warp_messages(_Sub, bpy.types.Panel):
    bl_label = "Warnings & Left Out"
    bl_idname = "VIEW3D_PT_path_warp_messages"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        s = context.scene.path_warp
        return bool(results.warnings(s) or results.left_out(s))

    def draw(self, context):
        s = context.scene.path_warp
        w, lo = results.warnings(s), results.left_out(s)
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
        return results.error_table(context.scene.path_warp) is not None

    def draw(self, context):
        cols, rows = results.error_table(context.scene.path_warp)
        cols = cols[:6]
        grid = self.layout.grid_flow(row_major=True, columns=len(cols), even_columns=False, align=True)
        for c in cols:
            grid.label(text=str(c))
        for r in rows[:40]:
            for c in cols:
                grid.label(text=results.fmt(r.get(c)))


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
        draw_button_or_progress(layout)
        shown = None
        sp = context.space_data
        img = getattr(sp, "image", None)
        if img is not None and img.name.startswith("PathWarp "):
            shown = img.name[len("PathWarp "):].removesuffix(" (view)")
        draw_stats_table(layout, s, shown)
        w = results.warnings(s)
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
        draw_display(self.layout, context.scene.path_warp)


CLASSES = (VIEW3D_PT_path_warp, VIEW3D_PT_path_warp_display, VIEW3D_PT_path_warp_results,
           VIEW3D_PT_path_warp_messages, VIEW3D_PT_path_warp_errors,
           IMAGE_PT_path_warp, IMAGE_PT_path_warp_display)


def register():
    for c in CLASSES:
        bpy.utils.register_class(c)


def unregister():
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)
