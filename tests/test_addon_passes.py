"""The seed's passes come out of the Blender operator (issue 4) and bounces match Cycles."""
import json
import os

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402

SEED_PASSES = ("radiance", "grad_fd", "grad_interior", "grad_pathwarp", "divergence_gv", "flow",
               "velocity_world", "velocity_path", "divergence")


def moving_cube_scene():
    sc = bu.reset_scene((32, 24))
    bu.add_plane("Floor", 8, bu.diffuse_material("floor"))
    ob = bu.add_cube("Mover", 1.0, bu.diffuse_material("red", (0.8, 0.2, 0.1)), (-1.0, 0, 0.5))
    ob.keyframe_insert("location", frame=1)
    ob.location.x = 1.5
    ob.rotation_euler.z = 0.8
    ob.keyframe_insert("location", frame=11)
    ob.keyframe_insert("rotation_euler", frame=11)
    bu.set_interpolation(ob, "LINEAR")
    bu.add_camera()
    light = bu.add_point_light()
    return sc, ob, light


def test_seed_passes_come_out_as_images_and_exrs(tmp_path):
    sc, ob, _ = moving_cube_scene()
    out = str(tmp_path / "out")
    res, err = bu.run_operator(parameter="FRAME", p0=6.0, fd_step=0.5, spp=4, max_bounces=0,
                               estimators={"FD", "INTERIOR", "PATHWARP"}, output_dir=out)
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images
    for name in SEED_PASSES:
        assert os.path.exists(os.path.join(out, f"{name}.exr")), name
        img = bpy.data.images.get(f"PathWarp {name}")
        assert img is not None, name
        if name != "radiance":
            assert img.colorspace_settings.name == "Non-Color", name
    gi, gp = images.get_image("grad_interior"), images.get_image("grad_pathwarp")
    assert np.abs(gi).max() > 0
    np.testing.assert_allclose(gp, gi, rtol=0, atol=1e-5 * np.abs(gi).max())   # float32 images
    flow = images.get_image("flow")
    assert np.abs(flow[..., 0]).max() > 0.05          # the cube moves along x in the image
    rep = json.load(open(os.path.join(out, "report.json")))
    assert "grad_interior" in rep["passes"] and rep["depends_on_p"]["meshes"] == ["Mover"]
    assert sc.frame_current == 1


def test_light_power_parameter_gives_the_shading_term_exactly(tmp_path):
    sc, ob, light = moving_cube_scene()
    res, err = bu.run_operator(parameter="PROPERTY", target=light, data_path="data.energy", array_index=0,
                               p0=800.0, fd_step=10.0, spp=4, estimators={"FD", "INTERIOR"}, output_dir="")
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images
    gi, gfd = images.get_image("grad_interior"), images.get_image("grad_fd")
    assert np.abs(gfd).max() > 0
    # radiance is linear in the power: the interior term is the whole derivative, exactly
    np.testing.assert_allclose(gi, gfd, rtol=2e-3, atol=1e-4 * np.abs(gfd).max())
    assert light.data.energy == 800.0


def test_radiance_with_one_bounce_matches_cycles(tmp_path):
    sc = bu.reset_scene((48, 32))
    bu.add_plane("Floor", 10, bu.diffuse_material("floor", (0.8, 0.8, 0.8)))
    wall = bu.add_plane("Wall", 10, bu.diffuse_material("wall", (0.9, 0.4, 0.2)), (0, 2, 0))
    wall.rotation_euler.x = np.pi / 2
    bu.add_camera(location=(0, -6, 2.5), look_at=(0, 1, 1))
    bu.add_point_light(location=(0.5, 0.5, 2.0), power=600)
    res, err = bu.run_operator(parameter="FRAME", p0=1.0, spp=256, max_bounces=1, estimators={"FD"},
                               fd_step=0.5, output_dir="")
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images
    ours = images.get_image("radiance").astype(np.float64)
    ref = bu.render_cycles(str(tmp_path / "b1.exr"), spp=1024, seed=1, bounces=1)
    direct = bu.render_cycles(str(tmp_path / "b0.exr"), spp=256, seed=1, bounces=0)
    mean_rel, worst = bu.compare(ours, ref)
    print(f"\n[bounce vs cycles] mean rel {mean_rel:.4f}, worst 8x8 block {worst:.4f}, "
          f"indirect share {1 - direct.mean() / ref.mean():.3f}")
    bu.record("radiance_vs_cycles", "one_bounce", {"mean_rel": mean_rel, "worst_block": worst})
    assert ref.mean() > 1.05 * direct.mean()          # the bounce matters in this scene
    assert mean_rel < 0.02 and worst < 0.06
