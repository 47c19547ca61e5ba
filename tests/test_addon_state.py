"""Nothing lost (issue 3 §4): the user's scene is exactly as before after a computation —
success, error, cancel and bad settings — through the real operator.  Also the bpy-side outputs:
image datablocks, EXR + report files, registration names."""
import json
import os

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402


def build():
    sc = bu.reset_scene((32, 24))
    bu.add_plane("Floor", 6, bu.diffuse_material("floor"))
    ob = bu.add_cube("Cube", 1.0, bu.diffuse_material("red", (0.8, 0.1, 0.1)), (0, 0, 0.5))
    ob.keyframe_insert("location", frame=1)
    ob.location.x = 2
    ob.keyframe_insert("location", frame=21)
    bu.add_camera()
    bu.add_point_light()
    sc["p"] = 0.25
    sc.frame_set(7, subframe=0.25)
    ob.location.y = 1.5          # edited by hand, not keyed: a frame change would lose it
    other = bpy.data.objects["Floor"]
    other.select_set(True)
    ob.select_set(False)
    bpy.context.view_layer.objects.active = bpy.data.objects["Point"]
    return sc, ob


def state_of(sc, ob):
    vl = bpy.context.view_layer
    return {"frame": sc.frame_current, "subframe": sc.frame_subframe, "p": sc["p"],
            "p_type": type(sc["p"]).__name__, "loc": tuple(ob.location),
            "energy": bpy.data.objects["Point"].data.energy,
            "selected": sorted(o.name for o in sc.objects if o.select_get(view_layer=vl)),
            "active": vl.objects.active.name if vl.objects.active else None}


@pytest.mark.parametrize("settings", [
    dict(parameter="FRAME", p0=10.0, fd_step=0.5),
    dict(parameter="PROPERTY", target=None, data_path='["p"]', p0=1.0, fd_step=0.1),
    dict(parameter="PROPERTY", data_path="data.energy", p0=300.0, fd_step=5.0, target_name="Point"),
])
def test_restored_after_success(settings, tmp_path):
    sc, ob = build()
    before = state_of(sc, ob)
    assert before["subframe"] == pytest.approx(0.25) and before["loc"][1] == 1.5
    settings = dict(settings)
    if "target_name" in settings:
        settings["target"] = bpy.data.objects[settings.pop("target_name")]
    res, err = bu.run_operator(spp=4, output_dir=str(tmp_path), **settings)
    assert res == {"FINISHED"}, err
    assert state_of(sc, ob) == before
    # outputs: datablocks and files
    for name in ("radiance", "grad_fd"):
        img = bpy.data.images["PathWarp " + name]
        assert img.is_float and tuple(img.size) == (32, 24)
        assert img.colorspace_settings.name == ("Linear Rec.709" if name == "radiance" else "Non-Color")
        assert os.path.exists(tmp_path / f"{name}.exr")
    rep = json.loads((tmp_path / "report.json").read_text())
    assert rep["blender"]["seconds"]["export"] > 0
    assert rep["settings"]["estimators"] == ["FD"]
    from path_warp_gradient.core import imageio
    exr = imageio.read_exr(tmp_path / "radiance.exr")
    from path_warp_gradient.blender import images
    np.testing.assert_allclose(exr[..., :3], images.get_image("radiance"), rtol=1e-6, atol=1e-7)


def test_restored_after_error():
    sc, ob = build()
    crumb = bu.add_plane("Crumbling", 1.0, bu.diffuse_material("c"), (0, 1, 0.01), subdiv=60)
    dec = crumb.modifiers.new("Dec", "DECIMATE")
    dec.ratio = 1.0
    dec.keyframe_insert("ratio", frame=1)
    dec.ratio = 0.2
    dec.keyframe_insert("ratio", frame=21)          # topology changes with p
    crumb.select_set(False)
    before = state_of(sc, ob)
    res, err = bu.run_operator(parameter="FRAME", p0=10.0, fd_step=0.5, spp=2)
    assert res == {"CANCELLED"} and "Crumbling" in err and "topology" in err
    assert state_of(sc, ob) == before


def test_restored_after_cancel():
    sc, ob = build()
    before = state_of(sc, ob)
    bu.load_addon()
    from path_warp_gradient.blender import job
    calls = []

    def handler(scene, *args):
        calls.append(1)
        if len(calls) == 3:
            job.request_cancel()
    bpy.app.handlers.frame_change_post.append(handler)
    try:
        res, err = bu.run_operator(parameter="FRAME", p0=10.0, fd_step=0.5, spp=2)
    finally:
        bpy.app.handlers.frame_change_post.remove(handler)
    assert res == {"CANCELLED"}
    assert len(calls) >= 3
    assert state_of(sc, ob) == before
    assert not job.CANCEL.is_set()


@pytest.mark.parametrize("settings, needle", [
    (dict(spp=0), "spp"),
    (dict(fd_step=0.0), "fd_step"),
    (dict(parameter="PROPERTY", data_path="not a path!"), "Data Path"),
    (dict(parameter="PROPERTY", data_path='["missing"]'), "missing"),
    (dict(parameter="PROPERTY", data_path="location", array_index=7, target_name="Cube"), "Array Index"),
    (dict(parameter="PROPERTY", data_path="no_such_prop", target_name="Cube"), "no_such_prop"),
    (dict(parameter="PROPERTY", data_path="frame_current"), "int"),
])
def test_bad_settings_cancel_with_a_clear_error(settings, needle):
    sc, ob = build()
    before = state_of(sc, ob)
    settings = dict(dict(spp=2, fd_step=0.5, p0=3.0), **settings)
    if "target_name" in settings:
        settings["target"] = bpy.data.objects[settings.pop("target_name")]
    res, err = bu.run_operator(**settings)
    assert res == {"CANCELLED"}
    assert needle in err, err
    assert state_of(sc, ob) == before


def test_camera_errors_are_clear():
    sc, ob = build()
    sc.camera.data.type = "ORTHO"
    res, err = bu.run_operator(parameter="FRAME", p0=3.0, spp=1)
    assert res == {"CANCELLED"} and "Camera" in err and "ORTHO" in err
    sc.camera = None
    res, err = bu.run_operator(parameter="FRAME", p0=3.0, spp=1)
    assert res == {"CANCELLED"} and "no camera" in err


def test_left_out_and_warnings_are_reported(tmp_path):
    sc, ob = build()
    bpy.data.objects["Floor"].hide_render = True
    spot = bpy.data.objects.new("Spot", bpy.data.lights.new("Spot", "SPOT"))
    sc.collection.objects.link(spot)
    bpy.data.objects["Point"].data.shadow_soft_size = 0.3
    res, err = bu.run_operator(parameter="FRAME", p0=3.0, spp=1, output_dir=str(tmp_path),
                               estimators={"FD", "BOUNDARY"})
    assert res == {"FINISHED"}, err
    rep = json.loads((tmp_path / "report.json").read_text())
    lo = rep["exporter"]["left_out"]
    assert {"name": "Floor", "kind": "mesh", "reason": "disabled in renders (hide_render)"} in lo
    assert not any(x["name"] == "Spot" for x in lo)           # spot lights are rendered now
    assert any("velocity, flow and divergence passes" in x for x in rep["left_out"])
    w = " ".join(rep["warnings"])
    assert "rendered as a point" not in w                      # a radius is rendered as a radius
    # penumbrae of lights with a size are in grad_boundary now (issue 12): no warning about them
    assert "penumbrae" not in w and "lights with a size (" not in w
    assert "grad_boundary" in rep["passes"]


def test_operator_names_and_no_undo():
    bu.reset_scene()
    cls = bpy.types.PATHWARP_OT_compute_gradient
    assert cls.bl_idname == "pathwarp.compute_gradient"
    assert cls.bl_label == "Compute Path Warp Gradient"
    assert "UNDO" not in cls.bl_options
    s = bpy.context.scene.path_warp
    for k in ("parameter", "target", "data_path", "array_index", "p0", "fd_step", "spp",
              "max_bounces", "seed", "estimators", "output_dir"):
        assert hasattr(s, k), k
    assert bpy.types.VIEW3D_PT_path_warp.bl_category == "Path Warp"


def _render_result_mean(path):
    img = bpy.data.images.get("Render Result")
    if img is None:
        return None
    try:
        img.save_render(str(path))
    except RuntimeError:          # the active slot holds no render
        return None
    from path_warp_gradient.core import imageio
    return float(imageio.read_exr(path)[..., :3].mean())


def _pipeline_state(sc):
    r = sc.render
    return {"engine": r.engine, "compositing": r.use_compositing, "sequencer": r.use_sequencer,
            "persistent": r.use_persistent_data, "layers": [(vl.name, vl.use) for vl in sc.view_layers],
            "results": sorted(im.name for im in bpy.data.images if im.type == "RENDER_RESULT"),
            "slot": (bpy.data.images["Render Result"].render_slots.active_index
                     if "Render Result" in bpy.data.images else None),
            "engine_registered": hasattr(bpy.types, "PATHWARP_RE_export")}


def test_the_render_depsgraph_leaves_no_trace(tmp_path):
    """The export runs inside a render call (operators/render_depsgraph.py): afterwards the
    engine, compositing/sequencer/persistent-data switches, view layers' render flags, render
    handlers and the user's last render are as they were — after success and after an error."""
    sc, ob = build()
    sc.render.engine = "CYCLES"
    sc.cycles.samples, sc.cycles.device = 1, "CPU"
    sc.render.use_persistent_data = True
    sc.view_layers.new("Other").use = False
    assert not bpy.data.images.get("Render Result")
    res, err = bu.run_operator(parameter="FRAME", p0=10.0, fd_step=0.5, spp=2, output_dir="")
    assert res == {"FINISHED"}, err
    assert not bpy.data.images.get("Render Result")          # created by the call, removed again
    bpy.ops.render.render()                                   # the user's own render
    mean = _render_result_mean(tmp_path / "before.exr")
    assert mean is not None and mean > 0
    calls = []
    handler = lambda *a: calls.append(1)                      # noqa: E731
    for name in ("render_pre", "render_post", "render_init", "render_complete"):
        getattr(bpy.app.handlers, name).append(handler)
    try:
        before, snap = _pipeline_state(sc), state_of(sc, ob)
        res, err = bu.run_operator(parameter="FRAME", p0=10.0, fd_step=0.5, spp=2, output_dir="")
        assert res == {"FINISHED"}, err
        after = _pipeline_state(sc)
        assert after == before and state_of(sc, ob) == snap
        assert _render_result_mean(tmp_path / "after.exr") == pytest.approx(mean, rel=1e-6)
        crumb = bu.add_plane("Crumbling", 1.0, bu.diffuse_material("c"), (0, 1, 0.01), subdiv=20)
        dec = crumb.modifiers.new("Dec", "DECIMATE")
        dec.ratio = 1.0
        dec.keyframe_insert("ratio", frame=1)
        dec.ratio = 0.2
        dec.keyframe_insert("ratio", frame=21)                # topology changes with p: an error
        crumb.select_set(False)
        snap = state_of(sc, ob)
        res, err = bu.run_operator(parameter="FRAME", p0=10.0, fd_step=0.5, spp=2, output_dir="")
        assert res == {"CANCELLED"} and "topology" in err
        assert _pipeline_state(sc) == before and state_of(sc, ob) == snap
        assert _render_result_mean(tmp_path / "after2.exr") == pytest.approx(mean, rel=1e-6)
    finally:
        for name in ("render_pre", "render_post", "render_init", "render_complete"):
            getattr(bpy.app.handlers, name).remove(handler)
    assert calls == []                                        # other add-ons saw no render

