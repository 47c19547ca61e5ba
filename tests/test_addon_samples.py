"""scene.path_warp's sample counts reach the core and the report (issue 13, core.samples)."""
import json

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402


def _scene():
    sc = bu.reset_scene((32, 24))
    bu.add_plane("Floor", 8, bu.diffuse_material("floor"))
    ob = bu.add_cube("Mover", 0.8, bu.diffuse_material("red", (0.8, 0.2, 0.1)), (0.25, 0.3, 0.9))
    bu.add_camera()
    bu.add_point_light(location=(0.5, -0.5, 3.5))
    return sc, ob


SETTINGS = dict(parameter="PROPERTY", data_path="location", array_index=0, p0=0.25, spp=16, seed=4,
                max_bounces=0, output_dir="")


def _panel_lines(sc):
    """The labels of the Results panel, drawn headless (tests/ui_harness.py)."""
    import ui_harness as h
    from path_warp_gradient.ui import panel
    out = h.draw_all_panels(panel.CLASSES)
    assert out["VIEW3D_PT_path_warp_results"] is not None
    return out["VIEW3D_PT_path_warp_results"][1].labels()


def test_counts_set_in_the_panel_are_what_the_core_renders():
    """Image Samples 2, Silhouette Samples 32, Shadow Edge Samples 8 (split SPP): the radiance and
    grad_interior the add-on brings back are the core's at 2 spp on the exported scene, the
    boundary the core's at 32 / 8; the report and the Results panel say so."""
    sc, ob = _scene()
    counts = dict(sample_split="SPP", image_spp=2, primary_spp=32, shadow_spp=8)
    res, err = bu.run_operator(target=ob, estimators={"TOTAL", "INTERIOR", "BOUNDARY"}, **SETTINGS, **counts)
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images
    from path_warp_gradient.core.pipeline import compute
    rep = json.loads(sc.path_warp.report_json)
    s = rep["samples"]
    assert (s["image_spp"], s["primary_spp"], s["shadow_spp"], s["split"]) == (2, 32, 8, "SPP")
    assert s["passes"]["grad_total"] == {"image": 2, "primary": 32, "shadow": 8}
    assert rep["blender"]["settings"]["image_spp"] == 2 and rep["blender"]["settings"]["sample_split"] == "SPP"
    assert "samples: image 2, silhouettes 32, shadow edges 8 (spp)" in _panel_lines(sc)
    scene, _ = bu.export(target=ob, estimators={"TOTAL"}, **SETTINGS)
    core = compute(scene, estimators=("TOTAL", "INTERIOR", "BOUNDARY"), spp=2, seed=4, threads=1)
    np.testing.assert_allclose(images.get_image("radiance"), core.passes["radiance"], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(images.get_image("grad_interior"), core.passes["grad_interior"], rtol=1e-6, atol=1e-6)
    edges = compute(scene, estimators=("BOUNDARY",), spp=16, seed=4, primary_spp=32, shadow_spp=8, threads=1)
    b = edges.passes["grad_boundary"]
    assert np.abs(b).max() > 0
    np.testing.assert_allclose(images.get_image("grad_boundary"), b, rtol=1e-6, atol=1e-6 * np.abs(b).max())
    # a different Image Samples is a different radiance
    assert not np.allclose(images.get_image("radiance"),
                           compute(scene, estimators=(), spp=16, seed=4, threads=1).passes["radiance"])


def test_auto_is_the_default_and_the_report_says_what_the_pilot_chose():
    sc, ob = _scene()
    s = sc.path_warp
    assert s.sample_split == "AUTO" and (s.image_spp, s.primary_spp, s.shadow_spp) == (0, 0, 0)
    res, err = bu.run_operator(target=ob, estimators={"TOTAL"}, **SETTINGS)
    assert res == {"FINISHED"}, err
    rep = json.loads(sc.path_warp.report_json)
    smp = rep["samples"]
    assert smp["split"] == "AUTO" and smp["pilot"]["spp"] == 1
    assert set(smp["pilot"]["sigma2"]) == {"image", "primary", "shadow"}
    assert all(1 <= smp[k] <= 64 for k in ("image_spp", "primary_spp", "shadow_spp"))
    assert smp["passes"]["radiance"] == smp["image_spp"]
    assert "pilot" in rep["seconds"]["wall"]
    line = next(x for x in _panel_lines(sc) if x.startswith("samples:"))
    assert line == (f"samples: image {smp['image_spp']}, silhouettes {smp['primary_spp']}, "
                    f"shadow edges {smp['shadow_spp']} (auto pilot)")
    # the scene as it was
    assert ob.location.x == pytest.approx(0.25)
