"""Velocity kinks (issue 10 §4), through real bpy: where the derivative does not exist (a key of
a linear f-curve, the first / last key, ``abs`` in a driver) the left and right derivatives
disagree; the exporter says so naming the object, the f-curve and the key's frame, gives the
centred value an honest error (|R − L| / 2 instead of 0) and lets the user pick the one-sided
derivative (``scene.path_warp.velocity_side``); smooth animation raises no false alarm."""
import json

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402

L, R = 1.0 / 9.0, 0.2          # slopes per frame of x: keys (1, 0), (10, 1), (20, 3)


def keyed_cube(interpolation="LINEAR"):
    bu.reset_scene((32, 24))
    bu.add_camera()
    bu.add_point_light()
    ob = bu.add_cube("Cube", 1.0, bu.diffuse_material("m"))
    for f, x in ((1, 0.0), (10, 1.0), (20, 3.0)):
        ob.location.x = x
        ob.keyframe_insert("location", index=0, frame=f)
    bu.set_interpolation(ob, interpolation)
    return ob


def vx(scene):
    return scene.mesh("Cube").velocity[:, 0]


def kink_warnings(log):
    return [w for w in log.warnings if "kink" in w]


@pytest.mark.parametrize("side, expect", [("CENTRED", (L + R) / 2), ("LEFT", L), ("RIGHT", R)])
def test_a_linear_key_is_a_kink_named_with_its_frame(side, expect):
    keyed_cube()
    scene, log = bu.export(parameter="FRAME", p0=10.0, fd_step=0.5, velocity_side=side, estimators={"FD"})
    np.testing.assert_allclose(vx(scene), expect, atol=2e-5)
    w = kink_warnings(log)
    assert len(w) == 1, log.warnings
    assert "Object 'Cube' location[0] has a key at frame 10" in w[0]
    assert "from 0.1111 to 0.2 per frame" in w[0] and "object 'Cube'" in w[0]
    info = scene.info
    assert info["velocity_side"] == side
    (k,) = info["velocity_kinks"]
    assert k["object"] == "object 'Cube'" and k["left"] == pytest.approx(L, abs=1e-5)
    assert k["right"] == pytest.approx(R, abs=1e-5)
    assert k["keys"][0]["frame"] == 10.0
    if side == "CENTRED":              # the mean of both sides is not a derivative: error |R-L|/2
        assert info["velocity_error_max"] == pytest.approx((R - L) / 2, rel=1e-3)
    else:                              # a one-sided derivative of linear pieces is exact
        assert info["velocity_error_max"] < 1e-5


@pytest.mark.parametrize("p0, side, expect", [(1.0, "CENTRED", L / 2), (1.0, "RIGHT", L), (1.0, "LEFT", 0.0),
                                              (20.0, "CENTRED", R / 2), (20.0, "LEFT", R), (20.0, "RIGHT", 0.0)])
def test_the_first_and_last_keys_are_kinks(p0, side, expect):
    keyed_cube()
    scene, log = bu.export(parameter="FRAME", p0=p0, fd_step=0.5, velocity_side=side, estimators={"FD"})
    np.testing.assert_allclose(vx(scene), expect, atol=2e-5)
    assert any(f"key at frame {p0:g}" in w for w in kink_warnings(log)), log.warnings


@pytest.mark.parametrize("interpolation, p0", [("LINEAR", 5.0), ("BEZIER", 10.0), ("BEZIER", 4.3)])
def test_smooth_animation_is_not_a_kink(interpolation, p0):
    keyed_cube(interpolation)
    ref = None
    for side in ("CENTRED", "LEFT", "RIGHT"):
        scene, log = bu.export(parameter="FRAME", p0=p0, fd_step=0.5, velocity_side=side, estimators={"FD"})
        assert kink_warnings(log) == [] and scene.info["velocity_kinks"] == []
        ref = vx(scene) if ref is None else ref
        np.testing.assert_allclose(vx(scene), ref, rtol=2e-3, atol=1e-6)   # one-sided: O(h²)
    if interpolation == "LINEAR":
        np.testing.assert_allclose(ref, L, atol=2e-5)


def test_a_kink_in_a_driver_names_the_object():
    """p = scene["p"], x = abs(p) through a driver, at p0 = 0: no f-curve key to name, so the
    warning names the object and both derivatives."""
    bu.reset_scene((32, 24))
    bu.add_camera()
    bu.add_point_light()
    sc = bpy.context.scene
    sc["p"] = 0.5
    ob = bu.add_cube("Vee", 1.0, bu.diffuse_material("m"))
    d = ob.driver_add("location", 0).driver
    d.type = "SCRIPTED"
    v = d.variables.new()
    v.name = "p"
    v.targets[0].id_type = "SCENE"
    v.targets[0].id = sc
    v.targets[0].data_path = '["p"]'
    d.expression = "abs(p)"
    scene, log = bu.export(parameter="PROPERTY", target=None, data_path='["p"]', p0=0.0, fd_step=0.1,
                           velocity_side="RIGHT", estimators={"FD"})
    np.testing.assert_allclose(scene.mesh("Vee").velocity[:, 0], 1.0, atol=1e-5)
    (w,) = kink_warnings(log)
    assert "object 'Vee'" in w and "left derivative -1" in w and "right derivative 1" in w
    assert "using the right derivative" in w
    assert sc["p"] == 0.5


def test_the_choice_and_the_kink_are_in_the_stored_report(tmp_path):
    keyed_cube()
    res, err = bu.run_operator(parameter="FRAME", p0=10.0, fd_step=0.5, spp=1, velocity_side="LEFT",
                               estimators={"INTERIOR"}, output_dir=str(tmp_path))
    assert res == {"FINISHED"}, err
    for rep in (json.loads(bpy.context.scene.path_warp.report_json),
                json.loads((tmp_path / "report.json").read_text())):
        assert rep["exporter"]["velocity_side"] == "LEFT"
        assert rep["exporter"]["velocity_kinks"][0]["keys"][0]["data_path"] == "location"
        assert rep["blender"]["settings"]["velocity_side"] == "LEFT"
        assert any("key at frame 10" in w for w in rep["warnings"])
