"""Blender UI (issue 6) through the real bpy module, without a window: registration leaves
nothing behind, the worker/queue path runs end to end and cancels cleanly, and after a compute the
images (data + view) and the panels' data are there."""
import json
import threading
import time

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402
from test_addon_state import build, state_of  # noqa: E402


def our_load_handlers():
    return [f for f in bpy.app.handlers.load_post if getattr(f, "__name__", "") == "_on_load_post"]


def worker_threads():
    return [t for t in threading.enumerate() if t.name == "PathWarpWorker" and t.is_alive()]


CLASS_NAMES = ("PATHWARP_OT_compute_gradient", "PATHWARP_OT_cancel_compute", "PATHWARP_OT_pick_property",
               "PATHWARP_OT_error_report",
               "VIEW3D_PT_path_warp", "VIEW3D_PT_path_warp_display", "VIEW3D_PT_path_warp_results",
               "VIEW3D_PT_path_warp_messages", "VIEW3D_PT_path_warp_errors", "IMAGE_PT_path_warp",
               "IMAGE_PT_path_warp_display")


def registered(name):
    return hasattr(bpy.types, name)


def test_register_unregister_twice_leaves_nothing():
    bu.reset_scene((16, 12))
    pkg = bu.load_addon()
    from path_warp_gradient.blender import job, preferences
    from path_warp_gradient.ui import overlay, properties
    assert all(registered(n) for n in CLASS_NAMES) and properties.PathWarpSettings.is_registered
    assert len(our_load_handlers()) == 1 and preferences.PathWarpPreferences.is_registered
    n_handlers = len(bpy.app.handlers.load_post)
    try:
        for _ in range(2):
            pkg.unregister()
            assert not hasattr(bpy.types.Scene, "path_warp")
            assert not hasattr(bpy.context.scene, "path_warp")
            assert [n for n in CLASS_NAMES if registered(n)] == []
            assert not preferences.PathWarpPreferences.is_registered
            assert not properties.PathWarpSettings.is_registered
            assert our_load_handlers() == []
            assert len(bpy.app.handlers.load_post) == n_handlers - 1
            assert not overlay.is_active() and job.active() is None
            assert worker_threads() == []
            pkg.register()
            assert all(registered(n) for n in CLASS_NAMES)
            assert len(our_load_handlers()) == 1 and len(bpy.app.handlers.load_post) == n_handlers
            assert bpy.context.scene.path_warp.spp == 16
            assert not overlay.is_active()           # background: never a draw handler
    finally:
        if not registered("PATHWARP_OT_compute_gradient"):
            pkg.register()


def test_unregister_stops_a_running_job():
    sc, ob = build()
    pkg = bu.load_addon()
    from path_warp_gradient.blender import job
    from path_warp_gradient.operators import compute
    s = sc.path_warp
    s.parameter, s.p0, s.fd_step, s.spp = "FRAME", 10.0, 0.5, 4
    runner = compute.start_job(bpy.context, s)
    assert job.active() is runner
    pkg.unregister()
    try:
        assert job.active() is None
        assert not runner.job.thread.is_alive() and worker_threads() == []
    finally:
        pkg.register()


def test_preferences_bl_idname_and_fallbacks(tmp_path):
    import addon_utils
    pkg = bu.load_addon()
    from path_warp_gradient.blender import preferences
    assert preferences.ROOT_PACKAGE == pkg.__name__ == "path_warp_gradient"
    assert preferences.PathWarpPreferences.bl_idname == pkg.__name__
    sc = bu.reset_scene((16, 12))
    s = sc.path_warp
    assert preferences.get() is None                         # not enabled through the add-on manager
    assert preferences.threads(s) is None and preferences.output_dir(s) == ""
    pkg.unregister()
    try:
        addon_utils.enable(pkg.__name__, default_set=True)
        p = preferences.get()
        assert p is not None and p.threads == 0
        p.threads, p.output_dir = 3, str(tmp_path)
        s = bpy.context.scene.path_warp
        assert preferences.threads(s) == 3 and preferences.output_dir(s) == str(tmp_path)
        s.threads, s.output_dir = 2, str(tmp_path / "mine")
        assert preferences.threads(s) == 2 and preferences.output_dir(s) == str(tmp_path / "mine")
    finally:
        addon_utils.disable(pkg.__name__, default_set=True)
        if not registered("PATHWARP_OT_compute_gradient"):
            pkg.register()


def run_worker(s, timeout=60.0):
    """What the modal operator does on its timer, by hand: step until the job ends."""
    from path_warp_gradient.operators import compute
    runner = compute.start_job(bpy.context, s)
    t_end = time.perf_counter() + timeout
    while True:
        st = runner.step(bpy.context)
        if st != "RUNNING":
            return runner, st
        assert time.perf_counter() < t_end, "worker did not finish"
        time.sleep(0.005)


def test_worker_end_to_end_images_and_panel_data(tmp_path):
    sc, ob = build()
    before = state_of(sc, ob)
    from path_warp_gradient.blender import colormaps, display, images, job, report as results
    from path_warp_gradient.operators import compute
    s = sc.path_warp
    s.parameter, s.p0, s.fd_step, s.spp, s.estimators = "FRAME", 10.0, 0.5, 2, {"FD"}
    s.output_dir = str(tmp_path)
    runner = compute.start_job(bpy.context, s)
    assert state_of(sc, ob) == before                # restored before the thread works
    assert runner.job.thread.is_alive() or runner.job.queue.qsize() > 0
    t_end = time.perf_counter() + 60
    while (st := runner.step(bpy.context)) == "RUNNING":
        assert time.perf_counter() < t_end
        time.sleep(0.005)
    assert st == "FINISHED", runner.messages
    assert runner.job.fraction == 1.0 and job.active() is None
    assert state_of(sc, ob) == before
    # data images (numbers) and view images (display colours)
    for name, space in (("radiance", "Linear Rec.709"), ("grad_fd", "Non-Color")):
        img = bpy.data.images["PathWarp " + name]
        assert img.is_float and img.colorspace_settings.name == space
        v = bpy.data.images[f"PathWarp {name} (view)"]
        assert not v.is_float and v.colorspace_settings.name == "sRGB" and tuple(v.size) == (32, 24)
        assert (tmp_path / f"{name}.exr").exists()
    g = images.get_image("grad_fd")
    assert np.abs(g).max() > 0                       # the cube moves: a non-zero gradient
    assert s.display_pass == "grad_fd"
    m = display.shown(sc)
    ref = colormaps.colorize("grad_fd", g, "AUTO")
    assert m.mode == "DIVERGING" and m.vmax == pytest.approx(ref.vmax, rel=1e-6) and m.vmin == -m.vmax
    np.testing.assert_allclose(images.get_view_image("grad_fd"), ref.rgb, atol=1 / 255 + 1e-6)
    rad = images.get_image("radiance")
    np.testing.assert_allclose(images.get_view_image("radiance"),
                               colormaps.colorize("radiance", rad, "AUTO").rgb, atol=1 / 255 + 1e-6)
    # panel data: the stored report, per-pass statistics, timings, left out
    rep = json.loads(s.report_json)
    assert set(rep["passes"]) == {"radiance", "grad_fd"}
    rows = {r["name"]: r for r in results.stats_rows(s)}
    assert rows["radiance"]["rms"] == pytest.approx(float(np.sqrt(np.mean(rad.astype(np.float64) ** 2))), rel=1e-5)
    assert rows["grad_fd"]["min"] == pytest.approx(float(g.min()), rel=1e-6)
    assert rows["grad_fd"]["seconds"] > 0 and not rows["grad_fd"]["shared"]
    assert any(k == "blender export" for k, _ in results.timings(s))
    assert len(results.left_out(s)) == len(rep["left_out"]) + len(rep["exporter"]["left_out"])
    assert json.loads((tmp_path / "report.json").read_text())["passes"].keys() == rep["passes"].keys()
    assert bpy.types.VIEW3D_PT_path_warp_results.poll(bpy.context)
    assert not bpy.types.VIEW3D_PT_path_warp_errors.poll(bpy.context)     # no error report yet
    # the synchronous path gives the same numbers (same seed)
    rad_async, g_async = rad.copy(), g.copy()
    res, err = bu.run_operator()
    assert res == {"FINISHED"}, err
    np.testing.assert_array_equal(images.get_image("radiance"), rad_async)
    np.testing.assert_array_equal(images.get_image("grad_fd"), g_async)


def test_cancel_before_and_inside_the_core_writes_nothing(tmp_path):
    sc, ob = build()
    before = state_of(sc, ob)
    from path_warp_gradient.blender import job as jobs
    from path_warp_gradient.blender.worker import Job
    from path_warp_gradient.operators import compute
    s = sc.path_warp
    s.parameter, s.p0, s.fd_step, s.spp, s.output_dir = "FRAME", 10.0, 0.5, 2, str(tmp_path)
    # 1. Esc right away (what the modal does on ESC: job.cancel())
    runner = compute.start_job(bpy.context, s)
    runner.job.cancel()
    while (st := runner.step(bpy.context)) == "RUNNING":
        time.sleep(0.005)
    assert st == "CANCELLED" and "unchanged" in runner.messages[0][1]
    # 2. cancel from inside the core, after its first progress message (the core raises Cancelled)
    prep = compute.prepare(bpy.context, s)
    seen = []

    def fn(progress, cancel):
        def prog(f, msg):
            seen.append((f, msg))
            progress(f, msg)
            job.cancel()
        return compute.core_compute(prep, prog, cancel)
    job = Job(fn)
    job.start()
    assert job.wait(60) == "cancelled", job.traceback
    assert seen and seen[0][0] == 0.0 and job.result is None
    # nothing half-written: no images, no files, no report, scene as before, no thread left
    assert [i.name for i in bpy.data.images if i.name.startswith("PathWarp")] == []
    assert list(tmp_path.iterdir()) == [] and s.report_json == ""
    assert state_of(sc, ob) == before
    assert jobs.active() is None and not jobs.CANCEL.is_set()
    job.join(5)
    assert worker_threads() == []


def test_errors_in_the_worker_come_back_clearly():
    sc, ob = build()
    from path_warp_gradient.blender import job
    from path_warp_gradient.operators import compute
    s = sc.path_warp
    s.parameter, s.p0, s.fd_step, s.spp = "FRAME", 10.0, 0.5, 2
    prep = compute.prepare(bpy.context, s)
    prep.spp = 0                                        # the core refuses it, in the thread
    runner = job.Runner(compute.SPEC, bpy.context, prep).start()
    while (st := runner.step(bpy.context)) == "RUNNING":
        time.sleep(0.005)
    assert st == "ERROR" and "spp must be a positive integer" in runner.messages[0][1]
    assert job.active() is None
    with pytest.raises(ValueError, match="spp"):
        s.spp = 0
        compute.start_job(bpy.context, s)


def test_display_settings_remap_the_view_image():
    sc, ob = build()
    from path_warp_gradient.blender import colormaps, display, images
    res, err = bu.run_operator(parameter="FRAME", p0=10.0, fd_step=0.5, spp=2, estimators={"FD"})
    assert res == {"FINISHED"}, err
    s = sc.path_warp
    g = images.get_image("grad_fd")
    s.range_mode, s.range_max = "MANUAL", 0.01
    display.flush()                          # the update callbacks only asked the timer to re-map
    m = display.shown(sc)
    assert (m.vmin, m.vmax) == pytest.approx((-0.01, 0.01), rel=1e-6)
    np.testing.assert_allclose(images.get_view_image("grad_fd"),
                               colormaps.colorize("grad_fd", g, "DIVERGING", vmax=0.01).rgb, atol=1 / 255 + 1e-6)
    s.colormap = "SEQUENTIAL"
    display.flush()
    assert display.shown(sc).mode == "SEQUENTIAL"
    s.display_pass = "radiance"
    display.flush()
    assert display.shown(sc).pass_name == "radiance"
    s.colormap, s.range_mode = "IMAGE", "AUTO"
    display.flush()
    rad = images.get_image("radiance")
    np.testing.assert_allclose(images.get_view_image("radiance"), colormaps.srgb_encode(rad), atol=1 / 255 + 1e-6)
    # the non-shown pass keeps its automatic map
    np.testing.assert_allclose(images.get_view_image("grad_fd"),
                               colormaps.colorize("grad_fd", g, "AUTO").rgb, atol=1 / 255 + 1e-6)
    with pytest.raises(ValueError, match="non-finite"):
        images.set_view_image("grad_fd", np.full((2, 2, 3), np.nan))


def test_error_report_table_and_messages_from_the_report():
    sc = bu.reset_scene((16, 12))
    from path_warp_gradient.blender import report as results
    s = sc.path_warp
    assert results.error_table(s) is None and not bpy.types.VIEW3D_PT_path_warp_errors.poll(bpy.context)
    rep = {"passes": {"radiance": {"min": 0.0, "max": 2.0, "rms": 1.0}},
           "seconds": {"wall": {"image passes": 1.5},
                       "passes": {"radiance": {"seconds": 1.5, "steps": ["image passes"],
                                               "shared_with": ["grad_interior"]}}},
           "warnings": ["w1"], "left_out": ["fd renders: FD not asked"],
           "exporter": {"left_out": [{"name": "Spot", "kind": "light", "reason": "spot lights"}]},
           "error_report": [{"estimator": "interior", "spp": 4, "rmse": 0.125},
                            {"estimator": "fd", "spp": 4, "rmse": 0.5, "bias": -0.01}]}
    s.report_json = json.dumps(rep)
    cols, rows = results.error_table(s)
    assert cols == ["estimator", "spp", "rmse", "bias"] and rows[1]["rmse"] == 0.5
    assert bpy.types.VIEW3D_PT_path_warp_errors.poll(bpy.context)
    assert results.stats_rows(s) == [{"name": "radiance", "min": 0.0, "max": 2.0, "rms": 1.0,
                                      "seconds": 1.5, "shared": True}]
    assert results.left_out(s) == ["fd renders: FD not asked", "light Spot: spot lights"]
    assert results.warnings(s) == ["w1"] and results.fmt(None) == "—" and results.fmt(0.123456) == "0.1235"
    s.report_json = "{broken"
    assert "not valid JSON" in results.warnings(s)[0]


def test_pick_animated_property_fills_the_data_path():
    sc, ob = build()
    from path_warp_gradient.operators import parameter
    from path_warp_gradient.ui.pick_property import animated_properties
    light = bpy.data.objects["Point"]
    light.data.energy = 500.0
    light.data.keyframe_insert("energy", frame=1)
    light.data.energy = 900.0
    light.data.keyframe_insert("energy", frame=21)
    fc = ob.driver_add("rotation_euler", 1)
    fc.driver.expression = "0.5"
    assert animated_properties(ob) == [("location", 0, "fcurve"), ("location", 1, "fcurve"),
                                       ("location", 2, "fcurve"), ("rotation_euler", 1, "driver")]
    assert ("data.energy", 0, "fcurve") in animated_properties(light)
    s = sc.path_warp
    s.parameter, s.target, s.data_path = "FRAME", light, "typo"
    assert bpy.ops.pathwarp.pick_property(prop="0:data.energy") == {"FINISHED"}
    assert (s.parameter, s.data_path, s.array_index) == ("PROPERTY", "data.energy", 0)
    assert parameter.Parameter(bpy.context, s).get() == pytest.approx(light.data.energy)
    s.target = ob
    assert bpy.ops.pathwarp.pick_property(prop="2:location") == {"FINISHED"}
    assert (s.data_path, s.array_index) == ("location", 2)


def test_estimator_list_comes_from_the_core():
    bu.reset_scene((16, 12))
    from path_warp_gradient.core import estimators
    from path_warp_gradient.ui import properties
    items = {i.identifier: (i.name, i.description) for i in
             properties.PathWarpSettings.bl_rna.properties["estimators"].enum_items}
    assert set(items) == set(estimators.NAMES)
    for e in estimators.TABLE:
        assert items[e.name] == (e.label, e.description)
        assert "not implemented yet" not in e.description


def test_invoke_in_background_is_synchronous():
    sc, ob = build()
    before = state_of(sc, ob)
    from path_warp_gradient.blender import job
    s = sc.path_warp
    s.parameter, s.p0, s.fd_step, s.spp = "FRAME", 10.0, 0.5, 1
    assert bpy.app.background
    assert bpy.ops.pathwarp.compute_gradient("INVOKE_DEFAULT") == {"FINISHED"}
    assert job.active() is None and worker_threads() == []
    assert "PathWarp grad_fd (view)" in bpy.data.images and state_of(sc, ob) == before


@pytest.mark.parametrize("res, shift", [((32, 24), (0.0, 0.0)), ((20, 40), (0.1, -0.05))])
def test_overlay_placement_on_a_real_camera(res, shift):
    """Looking through a real Blender camera (its own projection × inverse matrix_world, as the
    viewport does in camera view with the frame filling the region), ``view_frame`` lands exactly
    on the region corners; and our projection is ``location_3d_to_region_2d``'s formula."""
    from types import SimpleNamespace

    from bpy_extras.view3d_utils import location_3d_to_region_2d
    from mathutils import Vector
    from path_warp_gradient.ui import overlay_math as om
    sc = bu.reset_scene(res)
    cam = bu.add_camera(location=(1.0, -5.0, 2.0), look_at=(0.3, 0.0, 0.5), lens=35.0)
    cam.data.shift_x, cam.data.shift_y = shift
    dg = bpy.context.evaluated_depsgraph_get()
    W, H = res
    P = np.array(cam.calc_matrix_camera(dg, x=W, y=H)) @ np.array(cam.matrix_world.inverted())
    local = np.array([tuple(v) for v in cam.data.view_frame(scene=sc)])
    pos, uv = om.camera_frame_in_region(local, np.array(cam.matrix_world), P, W, H)
    np.testing.assert_allclose(pos, [[0, 0], [W, 0], [W, H], [0, H]], atol=1e-3)
    region = SimpleNamespace(width=W, height=H)
    rv3d = SimpleNamespace(perspective_matrix=cam.calc_matrix_camera(dg, x=W, y=H) @ cam.matrix_world.inverted())
    world = om.to_world(local, np.array(cam.matrix_world))
    theirs = np.array([tuple(location_3d_to_region_2d(region, rv3d, Vector(p))) for p in world])
    np.testing.assert_allclose(om.project_to_region(world, np.array(rv3d.perspective_matrix), W, H), theirs,
                               atol=1e-4)


def test_motion_passes_get_their_maps():
    """With the interior / path-warp estimators the core adds flow, velocity and divergence
    passes: each gets a data image and a view image with its automatic map."""
    sc, ob = build()
    from path_warp_gradient.blender import colormaps, display, images
    res, err = bu.run_operator(parameter="FRAME", p0=10.0, fd_step=0.5, spp=1,
                               estimators={"INTERIOR", "PATHWARP"})
    assert res == {"FINISHED"}, err
    s = sc.path_warp
    assert s.display_pass == "grad_interior" and display.shown(sc).mode == "DIVERGING"
    rep = json.loads(s.report_json)
    for name in rep["passes"]:
        assert bpy.data.images[f"PathWarp {name}"].colorspace_settings.name == \
            ("Linear Rec.709" if name == "radiance" else "Non-Color")
        ref = colormaps.colorize(name, images.get_image(name), "AUTO")
        np.testing.assert_allclose(images.get_view_image(name), ref.rgb, atol=1 / 255 + 1e-6, err_msg=name)
    if "flow" in rep["passes"]:
        s.display_pass = "flow"
        display.flush()
        m = display.shown(sc)
        assert m.mode == "FLOW" and m.vmax > 0        # the cube moves on screen
    if "velocity_world" in rep["passes"]:
        s.display_pass = "velocity_world"
        display.flush()
        assert display.shown(sc).mode == "SEQUENTIAL" and display.shown(sc).label == "|v|"
