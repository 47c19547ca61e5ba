"""UI state bugs a user met (issue 11 §5), one test each, through the real bpy module (panels
through ``tests/ui_harness.py``)."""
import json

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402
import ui_harness as h  # noqa: E402
from test_addon_state import build  # noqa: E402

SETTINGS = dict(parameter="FRAME", p0=10.0, fd_step=0.5, spp=1, seed=0)


def panels():
    from path_warp_gradient.ui import panel
    return h.draw_all_panels(panel.CLASSES)


def test_the_chosen_pass_survives_a_second_compute():
    """A dynamic enum is stored as an index: after a run with more passes, the index named
    another pass, and the user's choice silently changed.  The name is stored now."""
    sc, ob = build()
    from path_warp_gradient.blender import display, report
    res, err = bu.run_operator(estimators={"PATHWARP"}, **SETTINGS)
    assert res == {"FINISHED"}, err
    s = sc.path_warp
    first = report.pass_names(s)
    s.display_pass = "divergence_gv"                          # the user's choice, not the default
    display.flush()
    res, err = bu.run_operator(estimators={"FD", "INTERIOR", "PATHWARP"})
    assert res == {"FINISHED"}, err
    second = report.pass_names(s)
    assert first.index("divergence_gv") != second.index("divergence_gv")   # its index moved
    assert s.display_pass == s.display_pass_name == "divergence_gv"
    assert display.shown(sc).pass_name == "divergence_gv"
    assert [c["text"] for c in panels()["VIEW3D_PT_path_warp_results"][1].find("label")
            if c.get("icon") == "RIGHTARROW"] == ["divergence_gv"]
    # a run without that pass falls back to the run's default, and scripts set it by name
    res, err = bu.run_operator(estimators={"FD"})
    assert res == {"FINISHED"}, err
    assert s.display_pass == "grad_fd"
    s.display_pass = "radiance"
    assert s.display_pass_name == "radiance"
    s.display_pass_name = ""                  # a file from before the name was stored
    assert s.display_pass == "grad_fd"        # the run's default, not the first item


def test_last_report_is_derived_from_the_report_not_saved(tmp_path):
    """``SKIP_SAVE`` is an operator-property option: on a Scene property it did nothing and the
    summary was saved beside the report it repeats.  It is derived from the report now."""
    sc, ob = build()
    from path_warp_gradient.ui import properties
    assert "last_report" not in properties.PathWarpSettings.bl_rna.properties
    assert not [p.identifier for p in properties.PathWarpSettings.bl_rna.properties if p.is_skip_save]
    res, err = bu.run_operator(estimators={"FD"}, output_dir=str(tmp_path / "out"), **SETTINGS)
    assert res == {"FINISHED"}, err
    s = sc.path_warp
    rep = json.loads(s.report_json)
    text = s.last_report
    assert text.splitlines() == ["2 passes: PathWarp radiance, PathWarp grad_fd",
                                 f"{len(rep['warnings'])} warnings", f"written to {tmp_path / 'out'}"]
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "a.blend"))
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "a.blend"))
    s = bpy.context.scene.path_warp
    assert s.last_report == text
    s.report_json = ""                                        # it can never disagree with the report
    assert s.last_report == ""


BROKEN = [
    {"seconds": {"wall": {"image passes": "n/a"}, "passes": {"radiance": {"seconds": "fast"}}},
     "blender": {"seconds": {"export": "slow", "images": None}}},
    {"seconds": "n/a", "blender": {"seconds": [1, 2]}},
    {"seconds": {"wall": [3.0], "passes": ["radiance"]}, "blender": "5.0"},
]


@pytest.mark.parametrize("broken", BROKEN)
def test_non_numeric_seconds_do_not_break_any_panel(broken):
    """A report whose seconds are not numbers (hand-edited, older, damaged) raised in the Results
    and Image Editor panels' ``draw()``; every panel draws now and shows "—"."""
    sc = bu.reset_scene((16, 12))
    rep = {"passes": {"radiance": {"min": 0.0, "max": "big", "rms": None}}, "warnings": ["w"]}
    rep.update(broken)
    sc.path_warp.report_json = json.dumps(rep)
    out = panels()
    res = out["VIEW3D_PT_path_warp_results"][1]
    cells = [c["text"] for c in res.find("label")]
    assert cells[:5] == ["Pass", "Min", "Max", "RMS", "Seconds"] and cells[5:10] == ["radiance", "0", "big", "—", "—"]
    assert all(t.endswith(": —") for t in res.labels()[10:] if ": " in t)
    img = out["IMAGE_PT_path_warp"][1]
    assert [c["text"] for c in img.find("label")][5:10] == ["radiance", "0", "big", "—", "—"]


def test_colour_bar_stays_inside_a_small_region_or_is_not_drawn():
    """The overlay's colour bar in a small region was inverted (y1 < y0) and beyond the region's
    right edge; now it is inside and upright, or (no room) not drawn.  The overlay draw with a
    small region is in test_addon_ui_window."""
    from path_warp_gradient.ui import overlay_math as om
    full = lambda W, H: np.array([[0, 0], [W, 0], [W, H], [0, H]], float)   # noqa: E731
    assert om.colorbar_rect(full(40, 30), 40, 30) is None              # was (8, 26, 40, 22)
    rng = np.random.default_rng(7)
    for _ in range(3000):
        W, H = (int(v) for v in rng.integers(1, 400, 2))
        x0, y0 = rng.uniform(-200, 500, 2)
        quad = np.array([[x0, y0], [x0 + rng.uniform(0, 600), y0], [x0, y0 + rng.uniform(0, 600)]])
        r = om.colorbar_rect(quad, W, H)
        if r is None:
            assert W < 48 or H < 46
            continue
        bx0, by0, bx1, by1 = r
        assert 8 <= bx0 < bx1 <= W - 8 and 26 <= by0 < by1 <= H - 8 and by1 - by0 == 12, (W, H, r)


def test_results_panel_is_not_offered_after_an_error_report_alone(tmp_path):
    """After only an error report, the Results panel showed "No results yet" beside the table."""
    sc, ob = build()
    s = sc.path_warp
    for k, v in dict(SETTINGS, estimators={"INTERIOR"}, output_dir=str(tmp_path)).items():
        setattr(s, k, v)
    assert bpy.ops.pathwarp.error_report(spp_series="1", reference_spp=4) == {"FINISHED"}
    out = panels()
    assert out["VIEW3D_PT_path_warp_results"] is None
    assert out["VIEW3D_PT_path_warp_errors"] is not None
    assert "No results yet" not in [t for v in out.values() if v for t in v[1].labels()
                                    if v is not out["IMAGE_PT_path_warp"]]


def test_display_changes_create_no_datablock_in_the_update_callback():
    """Changing a display setting created and removed Image datablocks inside the RNA update
    callback; the callback now only registers a one-shot timer, which re-maps on the main loop."""
    sc, ob = build()
    from path_warp_gradient.blender import display, images
    res, err = bu.run_operator(estimators={"FD"}, **SETTINGS)
    assert res == {"FINISHED"}, err
    s = sc.path_warp
    view = images.view_image_name("grad_fd")
    bpy.data.images.remove(bpy.data.images[view])             # the user deleted the view image
    names = sorted(i.name for i in bpy.data.images)
    version = display.VERSION[0]
    s.colormap = "SEQUENTIAL"
    s.range_mode = "MANUAL"
    assert sorted(i.name for i in bpy.data.images) == names   # nothing created in the callbacks
    assert display.VERSION[0] == version and display.shown(sc).mode == "DIVERGING"
    assert display.is_pending(sc) and bpy.app.timers.is_registered(display._on_timer)
    assert display._on_timer() is None                        # the timer's run: once, one shot
    assert view in bpy.data.images and display.shown(sc).mode == "SEQUENTIAL"
    assert not display.is_pending(sc)
    from path_warp_gradient.blender import colormaps
    np.testing.assert_allclose(images.get_view_image("grad_fd"),
                               colormaps.colorize("grad_fd", images.get_image("grad_fd"), "SEQUENTIAL",
                                                  vmax=s.range_max).rgb, atol=1 / 255 + 1e-6)
    # switches that change no mapping only redraw
    s.show_overlay, s.overlay_opacity, s.show_colorbar = False, 0.5, False
    assert not display.is_pending(sc)


def warnings_scene():
    """The test scene with two things the run warns about: a point light's Diffuse factor and its
    custom cut-off distance (settings the core does not model, each a warning)."""
    sc, ob = build()
    lamp = bpy.data.objects["Point"].data
    lamp.diffuse_factor = 0.5
    lamp.use_custom_distance = True
    return sc, ob


def report_lines(text):
    return [line for line in text.splitlines() if line.startswith(("Info:", "Warning:", "Error:"))]


def test_one_summary_report_per_run(tmp_path, capfd):
    """Every warning was its own WARNING report (flooding the Info log) while the error report's
    quality notes were INFO; now a run gives one report: the summary with the number of
    warnings, a WARNING when there are any; the details are in the panel and the report file."""
    sc, ob = warnings_scene()
    capfd.readouterr()
    res, err = bu.run_operator(estimators={"FD"}, **SETTINGS)
    assert res == {"FINISHED"}, err
    lines = report_lines(capfd.readouterr().out)
    warnings = json.loads(sc.path_warp.report_json)["warnings"]
    assert len(warnings) >= 2
    assert lines == [f"Warning: Path Warp: PathWarp radiance, PathWarp grad_fd; {len(warnings)} warnings "
                     f"(listed under Warnings & Left Out and in report.json)"]
    msgs = panels()["VIEW3D_PT_path_warp_messages"][1]
    assert f"Warnings ({len(warnings)})" in msgs.labels() and warnings[0] in msgs.labels()
    # the error report: its notes are warnings of the same kind, counted in the one report
    sc.path_warp.output_dir = str(tmp_path)
    assert bpy.ops.pathwarp.error_report(spp_series="1", reference_spp=2) == {"FINISHED"}
    lines = report_lines(capfd.readouterr().out)
    notes = json.loads(sc.path_warp.report_json)["error_report"]["notes"]
    assert len(lines) == 1
    if notes:
        assert lines[0].startswith("Warning: Path Warp error report:") and \
            lines[0].endswith(f"; {len(notes)} warning{'s' if len(notes) != 1 else ''} "
                              f"(listed in the Error Report panel and error_report.json)")
        assert f"Notes ({len(notes)})" in panels()["VIEW3D_PT_path_warp_errors"][1].labels()
    else:
        assert lines[0].startswith("Info: Path Warp error report:")


def test_ctrl_z_after_a_run_keeps_the_users_previous_step():
    """The run created datablocks without an undo step, so Ctrl+Z after it went back past the
    user's last step as well.  A run pushes one step now: undo takes the run back, the user's
    edit stays; redo brings the run back, its display rebuilt on the main loop."""
    sc, ob = build()
    from path_warp_gradient.blender import display, images
    s = sc.path_warp
    for k, v in dict(SETTINGS, estimators={"FD"}).items():
        setattr(s, k, v)
    bpy.ops.ed.undo_push(message="settings")
    bpy.data.objects["Point"].location.x = 3.25                # the user's step
    bpy.ops.ed.undo_push(message="Move")
    assert bpy.ops.pathwarp.compute_gradient() == {"FINISHED"}
    assert "PathWarp grad_fd" in bpy.data.images and s.report_json
    bpy.ops.ed.undo()                                          # Ctrl+Z
    s = bpy.context.scene.path_warp
    assert bpy.data.objects["Point"].location.x == 3.25       # the user's step is kept
    assert s.report_json == "" and "PathWarp grad_fd" not in bpy.data.images   # the run is undone
    display.flush()
    assert display.shown(bpy.context.scene) is None           # and the overlay has nothing to draw
    bpy.ops.ed.redo()
    s = bpy.context.scene.path_warp
    assert s.report_json and "PathWarp grad_fd" in bpy.data.images
    assert display.shown(bpy.context.scene) is None and display.is_pending(bpy.context.scene)
    display.flush()                                            # what the timer does after redo
    assert display.shown(bpy.context.scene).pass_name == "grad_fd"
    assert np.abs(images.get_view_image("grad_fd")).max() > 0
    bpy.ops.ed.undo()
    bpy.ops.ed.undo()                                          # and once more: before the user's move
    assert bpy.data.objects["Point"].location.x != 3.25


def test_error_report_settings_are_reachable_from_the_ui():
    """The error report's settings (spp series, reference samples and method) had no UI: the
    operator shows them in a dialog now (invoke_props_dialog); the run itself is in
    test_addon_ui_window.test_error_report_dialog_then_modal_run."""
    build()
    op = h.OperatorStandIn(bpy.types.PATHWARP_OT_error_report)
    ctx = h.window_context()
    import path_warp_gradient.blender.job as job
    job_has = job.has_event_loop
    try:
        job.has_event_loop = lambda context: True
        assert op.invoke(ctx, h.EventStandIn("LEFTMOUSE", "PRESS")) == {"RUNNING_MODAL"}
    finally:
        job.has_event_loop = job_has
    assert ctx.window_manager.names() == ["invoke_props_dialog"]
    op.layout = h.RecordingLayout("dialog")
    op.draw(ctx)
    assert op.layout.props() == ["spp_series", "reference_spp", "reference_method"]
    assert "Series: 2, 4, 8, 16" in op.layout.labels()          # the default series of 16 spp
    assert "Output: (none: set the Output Directory)" in op.layout.labels()
