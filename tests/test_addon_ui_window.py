"""The window-only UI, headless (issue 11 §7): every panel's ``poll`` / ``draw_header`` / ``draw``,
the error report's dialog, the modal loop and the viewport overlay, run through
``tests/ui_harness.py`` — whose recording layout, window manager, workspace, events and
``gpu`` / ``blf`` check every call against Blender's own RNA and signatures — in the states a user
reaches: fresh, while running, after compute, after an error report, after a failure, after a
cancel, after save and reopen."""
import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402
import ui_harness as h  # noqa: E402
from test_addon_state import build  # noqa: E402

SETTINGS = dict(parameter="FRAME", p0=10.0, fd_step=0.5, spp=2, seed=1, estimators={"FD", "INTERIOR"})
IDLE_BUTTONS = ["pathwarp.compute_gradient", "pathwarp.error_report"]


def setup(**extra):
    sc, ob = build()
    s = sc.path_warp
    for k, v in dict(SETTINGS, **extra).items():
        setattr(s, k, v)
    with h.space("IMAGE_EDITOR"):          # an Image Editor in the screen, as a user would have
        pass
    return sc, ob, s


def panels():
    from path_warp_gradient.ui import panel
    return h.draw_all_panels(panel.CLASSES)


def body(out, name):
    assert out[name] is not None, f"{name} not drawn (poll said no)"
    return out[name][1]


def job_state():
    return bpy.context.window_manager.path_warp_job


def assert_idle(out):
    for name in ("VIEW3D_PT_path_warp", "IMAGE_PT_path_warp"):
        b = body(out, name)
        ops = [o for o in b.operators() if o != "pathwarp.pick_property"]
        assert ops == IDLE_BUTTONS and b.find("progress") == [], name


def step_until_done(runner, timeout=120.0):
    import time
    t_end = time.perf_counter() + timeout
    while (st := runner.step(bpy.context)) == "RUNNING":
        assert time.perf_counter() < t_end
        time.sleep(0.005)
    return st


def overlay_context(sc, W, H, perspective="CAMERA"):
    """A region looking through the scene camera with its frame filling the region (what camera
    view shows at that zoom): a ``RegionView3D`` / ``Region`` holding those values."""
    cam = sc.camera
    dg = bpy.context.evaluated_depsgraph_get()
    P = cam.calc_matrix_camera(dg, x=W, y=H) @ cam.matrix_world.inverted()
    rv3d = h.RNAStandIn(bpy.types.RegionView3D, view_perspective=perspective, perspective_matrix=P)
    region = h.RNAStandIn(bpy.types.Region, width=W, height=H)
    return h.ContextStandIn(bpy.context, region=region, region_data=rv3d)


def draw_overlay(ctx):
    from path_warp_gradient.ui import overlay
    gpu, blf = h.RecordingGPU(), h.RecordingBLF()
    drawn = overlay.draw(ctx, gpu, blf, h.recording_batch_for_shader(gpu.log))
    return drawn, gpu, blf


# ---------------------------------------------------------------------------------- states
def test_fresh_file():
    setup()
    out = panels()
    assert_idle(out)
    for name in ("VIEW3D_PT_path_warp_results", "VIEW3D_PT_path_warp_messages", "VIEW3D_PT_path_warp_errors"):
        assert out[name] is None, name
    assert body(out, "IMAGE_PT_path_warp").labels() == ["No results yet"]
    header, disp = out["VIEW3D_PT_path_warp_display"]
    assert header.props() == ["show_overlay"] and header.find("prop")[0]["text"] == ""
    assert disp.props()[:2] == ["display_pass", "colormap"]
    assert "Overlay shows in camera view (Numpad 0)" in disp.labels()
    main = body(out, "VIEW3D_PT_path_warp")
    assert {"parameter", "p0", "spp", "estimators", "output_dir"} <= set(main.props())
    assert {"use_property_split": True, "use_property_decorate": False} in main.child_attrs()
    assert not job_state().running and job_state().outcome == "NONE"
    drawn, gpu, blf = draw_overlay(overlay_context(bpy.context.scene, 64, 48))
    assert not drawn and gpu.log == [] and blf.log == []          # nothing mapped yet


def test_while_running_then_after_compute(tmp_path):
    from path_warp_gradient.blender import display, images, report
    from path_warp_gradient.operators import compute
    sc, ob, s = setup(output_dir=str(tmp_path))
    runner = compute.start_job(bpy.context, s)
    assert job_state().running and job_state().message == "starting"    # while running
    out = panels()
    for name in ("VIEW3D_PT_path_warp", "IMAGE_PT_path_warp"):
        b = body(out, name)
        (bar,) = b.find("progress")
        assert bar["factor"] == job_state().fraction == 0.0 and bar["type"] == "BAR"
        assert bar["text"] == "0% starting"
        assert b.operators() == ["pathwarp.cancel_compute"]          # no second run offered
    assert not bpy.types.PATHWARP_OT_compute_gradient.poll(bpy.context)
    assert not bpy.types.PATHWARP_OT_error_report.poll(bpy.context)
    assert bpy.types.PATHWARP_OT_cancel_compute.poll(bpy.context)
    assert step_until_done(runner) == "FINISHED", runner.messages
    out = panels()                                               # after compute
    assert_idle(out)
    names = report.pass_names(s)
    res = body(out, "VIEW3D_PT_path_warp_results")
    grid = res.find("label")
    cells = [c["text"] for c in grid]
    assert cells[:5] == ["Pass", "Min", "Max", "RMS", "Seconds"]
    for n in names:
        assert n in cells
    shown = [c for c in grid if c.get("icon") == "RIGHTARROW"]
    assert [c["text"] for c in shown] == [s.display_pass] == ["grad_interior"]
    assert any(t.startswith("blender export: ") for t in res.labels())
    m = display.shown(sc)
    disp = body(out, "VIEW3D_PT_path_warp_display")
    assert f"Range {m.vmin:.4g} … {m.vmax:.4g} ({m.mode.lower()}, {m.label})" in disp.labels()
    main = body(out, "VIEW3D_PT_path_warp")
    assert main.labels()[-3].startswith(f"{len(names)} passes: PathWarp radiance")
    img_panel = body(out, "IMAGE_PT_path_warp")                   # the editor shows the view image
    assert [c["text"] for c in img_panel.find("label") if c.get("icon") == "RIGHTARROW"] == ["grad_interior"]
    with h.space("IMAGE_EDITOR") as ctx:
        assert ctx.space_data.image.name == images.view_image_name("grad_interior")
    assert job_state().outcome == "FINISHED" and job_state().fraction == 1.0
    # the overlay in camera view: one texture of the render's size over the whole frame, the bar
    # inside the region, the labels, blending set and reset
    W, H = 320, 240
    drawn, gpu, blf = draw_overlay(overlay_context(sc, W, H))
    assert drawn
    tex = gpu.calls("gpu.types.GPUTexture")
    assert [t["size"] for t in tex] == [(32, 24), (256, 1)] and {t["format"] for t in tex} == {"RGBA32F"}
    draws = [b for n, b in gpu.log if n == "GPUBatch.draw"]
    assert len(draws) == 2
    np.testing.assert_allclose(draws[0]["content"]["pos"], [(0, 0), (W, 0), (W, H), (0, H)], atol=1e-3)
    bar = np.array(draws[1]["content"]["pos"])
    assert bar[:, 0].min() >= 0 and bar[:, 0].max() <= W and bar[:, 1].min() >= 0 and bar[:, 1].max() <= H
    assert [b["mode"] for b in gpu.calls("gpu.state.blend_set")] == ["ALPHA", "NONE"]
    assert [b["name"] for b in gpu.calls("GPUShader.uniform_sampler")] == ["image", "image"]
    from path_warp_gradient.blender import colormaps
    texts = [b["text"] for n, b in blf.log if n == "blf.draw"]
    assert list(colormaps.format_range(m)) == texts[:2] and texts[2].startswith("grad_interior · diverging")
    # a region too small for the bar: the pass is drawn, no bar, no labels
    drawn, gpu, blf = draw_overlay(overlay_context(sc, 40, 30))
    assert drawn and len([n for n, _ in gpu.log if n == "GPUBatch.draw"]) == 1 and blf.log == []
    # not looking through the camera: nothing
    drawn, gpu, _ = draw_overlay(overlay_context(sc, W, H, perspective="PERSP"))
    assert not drawn and gpu.log == []


def test_after_an_error_report_alone(tmp_path):
    setup(output_dir=str(tmp_path), estimators={"INTERIOR"})
    assert bpy.ops.pathwarp.error_report(spp_series="1,2", reference_spp=8) == {"FINISHED"}
    out = panels()
    assert_idle(out)
    assert out["VIEW3D_PT_path_warp_results"] is None                 # no "No results yet"
    err = body(out, "VIEW3D_PT_path_warp_errors")
    labels = err.labels()
    assert labels[:2] == ["estimator", "spp"] and "INTERIOR" in labels
    from path_warp_gradient.blender import report
    notes = report.error_notes(bpy.context.scene.path_warp)
    if notes:
        assert f"Notes ({len(notes)})" in labels
    assert job_state().outcome == "FINISHED" and job_state().kind == "ERROR_REPORT"


def test_after_a_failure_and_after_a_cancel():
    sc, ob, s = setup(parameter="PROPERTY", data_path='["nope"]')
    s.target = ob
    with pytest.raises(RuntimeError, match="nope"):
        bpy.ops.pathwarp.compute_gradient()
    out = panels()
    assert_idle(out)                                               # the buttons are back
    main = body(out, "VIEW3D_PT_path_warp")
    assert "Last run failed" in main.labels() and any("nope" in t for t in main.labels())
    (box,) = [a for a in main.child_attrs() if a.get("alert")]
    assert job_state().outcome == "ERROR" and not job_state().running
    # a cancelled run says so (not as an error)
    from path_warp_gradient.blender import job
    from path_warp_gradient.operators import compute
    s.parameter = "FRAME"
    r = compute.start_job(bpy.context, s)
    job.request_cancel()
    assert step_until_done(r) == "CANCELLED"
    main = body(panels(), "VIEW3D_PT_path_warp")
    assert "Last run cancelled" in main.labels() and not [a for a in main.child_attrs() if a.get("alert")]


def test_after_save_and_reopen(tmp_path):
    sc, ob, s = setup(output_dir=str(tmp_path / "out"))
    res, err = bu.run_operator()
    assert res == {"FINISHED"}, err
    before = {k: v for k, v in panels().items()}
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "a.blend"))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "a.blend"))
    assert not job_state().running and job_state().outcome == "NONE"     # the WM is not saved
    out = panels()
    assert_idle(out)
    for name in ("VIEW3D_PT_path_warp_results", "VIEW3D_PT_path_warp_display", "VIEW3D_PT_path_warp"):
        assert body(out, name).labels() == body(before, name).labels(), name
    assert not any(a.get("alert") for a in body(out, "VIEW3D_PT_path_warp").child_attrs())
    drawn, gpu, _ = draw_overlay(overlay_context(bpy.context.scene, 64, 48))
    assert drawn and [t["size"] for t in gpu.calls("gpu.types.GPUTexture")][0] == (32, 24)


# ---------------------------------------------------------------------------------- modal loop
def test_modal_loop_with_a_recording_window_manager(monkeypatch, tmp_path):
    sc, ob, s = setup(output_dir=str(tmp_path))
    op = h.OperatorStandIn(bpy.types.PATHWARP_OT_compute_gradient)
    ctx = h.window_context()
    wm, ws = ctx.window_manager, ctx.workspace
    with h.event_loop(monkeypatch):
        assert op.invoke(ctx, h.EventStandIn("LEFTMOUSE", "PRESS")) == {"RUNNING_MODAL"}
    assert wm.names() == ["event_timer_add", "modal_handler_add"]
    assert wm.calls[0][1] == {"time_step": op.poll_seconds, "window": bpy.context.window}
    assert wm.handlers == [op] and len(wm.timers) == 1
    assert ws.status[-1].startswith("Path Warp ") and ws.status[-1].endswith("Esc: cancel")
    assert job_state().running and job_state().kind == "COMPUTE"
    out = panels()                                      # the panels see the run through RNA
    assert body(out, "VIEW3D_PT_path_warp").operators() == ["pathwarp.cancel_compute"]
    assert op.modal(ctx, h.EventStandIn("MOUSEMOVE")) == {"PASS_THROUGH"}     # the UI stays alive
    for _ in range(20000):
        r = op.modal(ctx, h.EventStandIn("TIMER"))
        if r != {"PASS_THROUGH"}:
            break
        import time
        time.sleep(0.005)
    assert r == {"FINISHED"}, op.reports
    assert wm.timers == [] and wm.names()[-1] == "event_timer_remove" and ws.status[-1] is None
    assert len(op.reports) == 1 and op.reports[0][1].startswith("Path Warp: PathWarp radiance")
    assert not job_state().running and job_state().outcome == "FINISHED"
    assert_idle(panels())
    # Esc: the run stops, one warning, the timer removed, the panel says it was cancelled
    op = h.OperatorStandIn(bpy.types.PATHWARP_OT_compute_gradient)
    ctx = h.window_context()
    with h.event_loop(monkeypatch):
        assert op.invoke(ctx, h.EventStandIn("LEFTMOUSE", "PRESS")) == {"RUNNING_MODAL"}
    assert op.modal(ctx, h.EventStandIn("ESC", "PRESS")) == {"RUNNING_MODAL"}
    assert ctx.workspace.status[-1] == "Path Warp: cancelling…"
    while (r := op.modal(ctx, h.EventStandIn("TIMER"))) == {"PASS_THROUGH"}:
        pass
    assert r == {"CANCELLED"} and op.reports == [("WARNING", "Path Warp: cancelled; the scene is unchanged")]
    assert ctx.window_manager.timers == [] and ctx.workspace.status[-1] is None
    assert "Last run cancelled" in body(panels(), "VIEW3D_PT_path_warp").labels()


def test_error_report_dialog_then_modal_run(monkeypatch, tmp_path):
    import json
    sc, ob, s = setup(output_dir=str(tmp_path), estimators={"INTERIOR"})
    op = h.OperatorStandIn(bpy.types.PATHWARP_OT_error_report, spp_series="1,2", reference_spp=8)
    ctx = h.window_context()
    wm = ctx.window_manager
    with h.event_loop(monkeypatch):
        assert op.invoke(ctx, h.EventStandIn("LEFTMOUSE", "PRESS")) == {"RUNNING_MODAL"}
    ((name, args),) = wm.calls
    assert name == "invoke_props_dialog" and args["operator"] is op and args["confirm_text"] == "Run"
    assert op.from_dialog and not job_state().running            # nothing runs before OK
    op.layout = h.RecordingLayout("dialog")
    op.draw(ctx)
    assert op.layout.props() == ["spp_series", "reference_spp", "reference_method"]
    labels = op.layout.labels()
    assert "Series: 1,2" in labels and "Estimators: INTERIOR" in labels
    assert f"Output: {tmp_path}" in labels
    with h.event_loop(monkeypatch):
        assert op.execute(ctx) == {"RUNNING_MODAL"}              # OK: the worker runs it
    assert wm.names()[1:] == ["event_timer_add", "modal_handler_add"]
    assert job_state().running and job_state().kind == "ERROR_REPORT"
    while (r := op.modal(ctx, h.EventStandIn("TIMER"))) == {"PASS_THROUGH"}:
        import time
        time.sleep(0.005)
    assert r == {"FINISHED"} and len(op.reports) == 1
    rows = json.loads(s.report_json)["error_report"]["rows"]
    assert sorted({r["spp"] for r in rows}) == [1, 2]             # the dialog's series was used
    assert json.load(open(tmp_path / "error_report.json"))["reference"]["spp"] == 8


def test_the_harness_refuses_what_blender_would():
    """The stand-ins are checks, not sinks: each wrong call here is one Blender refuses."""
    setup()
    s = bpy.context.scene.path_warp
    lay = h.RecordingLayout()
    for bad in (lambda: lay.prop(s, "no_such_setting"),
                lambda: lay.label(text="x", icon="NO_SUCH_ICON"),
                lambda: lay.operator("pathwarp.no_such_operator"),
                lambda: lay.progress(factor=1.5),
                lambda: lay.label(txt="typo"),
                lambda: lay.prop_enum(s, "colormap", "PLASMA"),
                lambda: setattr(lay, "use_property_splitt", True),
                lambda: lay.no_such_function()):
        with pytest.raises(h.UICheckError):
            bad()
    props = lay.operator("pathwarp.error_report")
    with pytest.raises(h.UICheckError):
        props.spp_serie = "1"
    props.spp_series = "1,2"
    gpu = h.RecordingGPU()
    with pytest.raises(h.UICheckError):
        gpu.state.blend_set("TRANSLUCENT")
    with pytest.raises(h.UICheckError):
        gpu.shader.from_builtin("2D_IMAGE")
    with pytest.raises(h.UICheckError):
        h.RecordingBLF().position(0, 1.0, 2.0)                  # blf.position takes x, y and z
    with pytest.raises(h.UICheckError):
        h.EventStandIn("TIMERR")
    wm = h.RecordingWindowManager(bpy.context.window_manager)
    with pytest.raises(h.UICheckError):
        wm.event_timer_add(0.1, windw=None)
