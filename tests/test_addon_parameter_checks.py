"""Silent zeros and tracebacks refused (issue 10 §5, §9), through the real operator.

* Steps below what Blender resolves: Blender evaluates frame + sub-frame as one float32 (measured
  below: its spacing is the smallest sub-frame that changes anything), properties are float32;
  an ``fd_step`` / ``velocity_step`` whose ``p0 ± h`` Blender cannot place within 1 % is refused
  with the spacing and the smallest step that works; a step resolved in ``p`` but not by the
  scene's float32 data (nothing changes) is refused after the fact.
* A driven property as ``p`` is named as driven, with the driver's inputs as the suggestion.
* ``p0`` / ``fd_step`` outside what Blender accepts (inf is clamped to 3.4e38 by the property), a
  string custom property, ``matrix_world`` as data path: one clear error, no traceback, the
  scene unchanged.
"""
import json
import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402
from test_addon_state import build, state_of  # noqa: E402


def parameter_module():
    bu.load_addon()
    from path_warp_gradient.operators import parameter
    return parameter


@pytest.mark.parametrize("p", [250 + 1e-5, 250 - 1e-5, 10 + 1e-12, 1e6 + 0.01, -0.3, 7.25, -1e-9])
def test_blender_places_a_frame_at_its_nearest_float32(p):
    sc, ob = build()
    par = parameter_module()
    s = sc.path_warp
    s.parameter = "FRAME"
    param = par.Parameter(bpy.context, s)
    param.set(p)
    assert param.get() == par.blender_value(p)
    if p != -1e-9:                                 # frame -1 + float32(1 - 1e-9) = frame 0
        assert param.get() == float(np.float32(p))


def test_the_smallest_resolved_sub_frame_is_the_float32_spacing_of_the_frame():
    """Measured through the animation: a linear f-curve of slope 1 around each frame."""
    sc, ob = build()
    par = parameter_module()
    sc.path_warp.parameter = "FRAME"
    param = par.Parameter(bpy.context, sc.path_warp)
    figures = {}
    for frame in (1, 250, 10000, 1000000):
        ob.animation_data_clear()
        ob.location.z = -1.0
        ob.keyframe_insert("location", index=2, frame=frame - 1)
        ob.location.z = 1.0
        ob.keyframe_insert("location", index=2, frame=frame + 1)
        bu.set_interpolation(ob, "LINEAR")
        resolved = []
        for k in range(1, 30):
            param.set(frame + 2.0 ** -k)
            if bu.world_vertices(ob)[:, 2].mean() != 0.0:
                resolved.append(2.0 ** -k)
        figures[frame] = min(resolved)
        assert min(resolved) == float(np.spacing(np.float32(frame)))
    bu.record("reliability", "smallest_resolved_subframe", {str(k): v for k, v in figures.items()})


@pytest.mark.parametrize("settings, needle", [
    (dict(p0=10.0, fd_step=1e-12), "FD Step 1e-12 is below what Blender resolves at p0 = 10: the frame"),
    (dict(p0=250.0, fd_step=1e-5), "FD Step 1e-05 is below what Blender resolves at p0 = 250: the frame "
                                   "(Blender evaluates frame + sub-frame as one 32-bit float) has a spacing "
                                   "of 1.53e-05"),
    (dict(p0=10.0, velocity_step=1e-12), "Velocity Step 1e-12 is below what Blender resolves at p0 = 10"),
    (dict(parameter="PROPERTY", target=None, data_path='["p"]', p0=0.25, fd_step=1e-9),
     "FD Step 1e-09 is below what Blender resolves at p0 = 0.25: scene 'Scene' [\"p\"] (a 32-bit float"),
])
def test_steps_below_what_blender_resolves_are_refused(settings, needle):
    sc, ob = build()
    before = state_of(sc, ob)
    res, err = bu.run_operator(**dict(dict(parameter="FRAME", spp=1, estimators={"FD", "INTERIOR"},
                                           velocity_step=0.0, output_dir=""), **settings))
    assert res == {"CANCELLED"} and needle in err, err
    assert "use at least" in err and "or any step of at least" in err
    assert state_of(sc, ob) == before


def test_the_suggested_smallest_step_works():
    sc, ob = build()
    ob.animation_data_clear()
    for f, x in ((240, 0.0), (260, 2.0)):              # moving around frame 250
        ob.location.x = x
        ob.keyframe_insert("location", index=0, frame=f)
    par = parameter_module()
    for p0 in (250.0, 250.3):                 # multiples of the spacing are exact wherever p0 is
        assert par.smallest_step(p0, 1e-5) == 2.0 ** -16
        assert par.step_error(p0, 2e-5) > 0.01 >= par.step_error(p0, 2e-3)   # else: 100 spacings
    from path_warp_gradient.blender import images
    for p0, h in ((250.0, 2.0 ** -16), (250.3, 2e-3)):
        res, err = bu.run_operator(parameter="FRAME", p0=p0, fd_step=h, velocity_step=0.0, spp=4,
                                   estimators={"FD", "INTERIOR"}, output_dir="")
        assert res == {"FINISHED"}, err
        rep = json.loads(sc.path_warp.report_json)
        assert rep["exporter"]["velocity_error_max"] < 1e-4
        assert rep["depends_on_p"]["meshes"] == ["Cube"]
        # the states differ, but the edges move ~1e-5 px: grad_fd may be exactly 0, never silently
        if not np.any(images.get_image("grad_fd")):
            assert any("grad_fd is exactly 0 everywhere although mesh 'Cube' moves" in w
                       for w in rep["warnings"]), rep["warnings"]


def far_mover():
    """A cube at x = 10⁴ moving 1 unit per frame: float32 positions there have a spacing of
    1e-3, so a step of 2e-5 frames (resolved as a frame at p0 = 0.25) moves nothing."""
    sc, ob = build()
    ob.animation_data_clear()
    ob.location.x = 1e4
    ob.keyframe_insert("location", index=0, frame=0)
    ob.location.x = 1e4 + 100
    ob.keyframe_insert("location", index=0, frame=100)
    bu.set_interpolation(ob, "LINEAR")
    return sc, ob


def test_a_velocity_step_the_data_do_not_resolve_is_refused():
    sc, ob = far_mover()
    res, err = bu.run_operator(parameter="FRAME", p0=0.25, fd_step=0.5, velocity_step=2e-5, spp=1,
                               estimators={"INTERIOR"}, output_dir="")
    assert res == {"CANCELLED"}
    assert "Velocity Step 2e-05: nothing in the scene changes between p0 - h and p0 + h, but object 'Cube'" in err
    res, err = bu.run_operator(velocity_step=0.0)              # automatic: it moves
    assert res == {"FINISHED"}, err
    assert "moves nothing" not in " ".join(json.loads(sc.path_warp.report_json)["left_out"])


def test_an_fd_step_the_data_do_not_resolve_is_refused():
    sc, ob = far_mover()
    res, err = bu.run_operator(parameter="FRAME", p0=0.25, fd_step=2e-5, velocity_step=0.0, spp=1,
                               estimators={"FD"}, output_dir="")
    assert res == {"CANCELLED"}
    assert "FD Step 2e-05: the scene at p0 - h, p0 and p0 + h is exactly the same" in err
    assert "object 'Cube' moves" in err


def driven_cube(kind):
    sc, ob = build()
    ob.animation_data_clear()
    d = ob.driver_add("location", 0).driver
    v = d.variables.new()
    v.name = "a"
    if kind == "property":
        sc["q"] = 0.5
        v.targets[0].id_type = "SCENE"
        v.targets[0].id = sc
        v.targets[0].data_path = '["q"]'
        d.expression = "2*a"
    else:
        other = bu.add_cube("Handle", 0.2, None, (0, 0, 2))
        v.type = "TRANSFORMS"
        v.targets[0].id = other
        v.targets[0].transform_type = "LOC_Z"
        d.expression = "a - 1"
    bpy.context.view_layer.update()                 # the driver has set x
    return sc, ob


@pytest.mark.parametrize("kind, suggestion", [
    ("property", "Target empty (the scene), Data Path '[\"q\"]' (variable a)"),
    ("transform", "Target 'Handle', Data Path 'location', Array Index 2 (variable a)"),
])
def test_a_driven_property_is_named_as_driven_with_its_inputs(kind, suggestion):
    sc, ob = driven_cube(kind)
    before = state_of(sc, ob)
    res, err = bu.run_operator(parameter="PROPERTY", target=ob, data_path="location", array_index=0,
                               p0=0.5, fd_step=0.1, spp=1, estimators={"INTERIOR"}, output_dir="")
    assert res == {"CANCELLED"}
    assert "object 'Cube' location is driven (driver '" in err and "would move nothing" in err
    assert suggestion in err, err
    assert state_of(sc, ob) == before


def test_the_driver_input_works_as_the_parameter():
    sc, ob = driven_cube("property")
    scene, _ = bu.export(parameter="PROPERTY", target=None, data_path='["q"]', p0=0.5, fd_step=0.1,
                         velocity_step=0.0, estimators={"FD"})
    np.testing.assert_allclose(scene.mesh("Cube").velocity[:, 0], 2.0, rtol=1e-5)


@pytest.mark.parametrize("settings, needle", [
    (dict(p0=math.inf), "p0 = 3.402823466e+38 is outside the frame range Blender accepts [-1048574, 1048574]"),
    (dict(p0=-1e7), "p0 = -10000000 is outside the frame range Blender accepts"),
    (dict(p0=1048574.0), "FD Step 0.5 at p0 = 1048574: p0 + h = 1048574.5 is outside the frame range"),
    (dict(fd_step=math.inf), "FD Step 3.40282e+38 at p0 = 3: p0 - h = -3.402823466e+38 is outside"),
    (dict(fd_step=1e7), "FD Step 1e+07 at p0 = 3: p0 - h = -9999997 is outside the frame range"),
    (dict(parameter="PROPERTY", data_path="data.shadow_soft_size", p0=0.0, target_name="Point"),
     "p0 - h = -0.5 is outside the value range Blender accepts [0, 3.402823466e+38]"),
    (dict(parameter="PROPERTY", data_path='["s"]'), "scene 'Scene' [\"s\"] is a string custom property ('abc')"),
    (dict(parameter="PROPERTY", data_path='["ints"]'), "is a IDPropertyArray custom property, not a float"),
    (dict(parameter="PROPERTY", data_path="matrix_world", target_name="Cube"),
     "object 'Cube' matrix_world is a 4 x 4 matrix; p must be one float"),
])
def test_out_of_range_and_wrong_type_are_one_clear_error(settings, needle):
    sc, ob = build()
    sc["s"] = "abc"
    sc["ints"] = [1, 2, 3]
    before = state_of(sc, ob)
    settings = dict(dict(parameter="FRAME", p0=3.0, fd_step=0.5, spp=1, velocity_step=0.0,
                         estimators={"FD"}, output_dir=""), **settings)
    if "target_name" in settings:
        settings["target"] = bpy.data.objects[settings.pop("target_name")]
    res, err = bu.run_operator(**settings)
    assert res == {"CANCELLED"}
    assert "Traceback" not in err and needle in err, err
    assert state_of(sc, ob) == before


def test_a_black_image_is_named_as_such_not_as_a_too_small_step():
    """No light and a black world: grad_fd is 0 because nothing is lit, and the warning says so
    (not "use a larger FD Step"); motion blur, which Cycles would apply, is warned about."""
    sc, ob = build()
    for o in [o for o in sc.objects if o.type == "LIGHT"]:
        bpy.data.objects.remove(o)
    sc.render.use_motion_blur = True
    res, err = bu.run_operator(parameter="FRAME", p0=1.0, fd_step=0.1, spp=2, estimators={"FD"}, output_dir="")
    assert res == {"FINISHED"}, err
    w = json.loads(sc.path_warp.report_json)["warnings"]
    assert any(x.startswith("the image is black (no light reaches the camera") for x in w), w
    assert not any("use a larger FD Step" in x for x in w), w
    assert any(x.startswith("motion blur ignored") for x in w), w
