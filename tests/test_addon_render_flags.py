"""Cycles' render settings the core honours, through real bpy against Cycles (issue 9 shadow
terminator, issue 10 item 6 render flags):

* the shadow terminator geometry offset (0.1 per object by default) on a low-poly smooth sphere;
* the camera's ``clip_start`` cutting an object and ``clip_end`` cutting the floor;
* ``visible_shadow`` off (casts no shadow) and ``visible_camera`` off (camera rays pass);
* holdout, shadow catcher, diffuse ray visibility and the shading terminator offset are warned
  about by object name.
"""
import json

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402


def _radiance_case(tmp_path, case, estimators=frozenset({"FD"}), **settings):
    settings = dict(dict(parameter="FRAME", p0=1.0, fd_step=0.5), **settings)
    res, err = bu.run_operator(spp=256, estimators=set(estimators), output_dir="", **settings)
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images
    ours = images.get_image("radiance")
    ref = bu.render_cycles(str(tmp_path / f"{case}.exr"), spp=1024)
    mean_rel, worst = bu.compare(ours, ref)
    print(f"\n[cycles] {case}: mean rel diff {mean_rel:.4f}, worst 8x8 block {worst:.4f}")
    bu.record("cycles_radiance", case, {"mean_rel": mean_rel, "worst_block_rel": worst})
    return ours, ref, mean_rel, worst


def test_shadow_terminator_offset_on_a_low_poly_smooth_sphere_matches_cycles(tmp_path):
    bu.reset_scene((64, 48))
    bu.add_plane("Floor", 8, bu.diffuse_material("floor"))
    bpy.ops.mesh.primitive_uv_sphere_add(segments=12, ring_count=6, radius=0.9, location=(0.0, 0.3, 1.0))
    ball = bpy.context.active_object
    ball.data.materials.append(bu.diffuse_material("ball", (0.8, 0.8, 0.8)))
    ball.data.shade_smooth()
    assert ball.shadow_terminator_geometry_offset == pytest.approx(0.1)      # Blender's default
    bu.add_camera()
    bu.add_point_light(location=(3.5, 0.5, 1.6), power=1500)                  # terminator in view
    ours, ref, mean_rel, worst = _radiance_case(tmp_path, "terminator_low_poly")
    scene, _ = bu.export(parameter="FRAME", p0=1.0, fd_step=0.5)
    assert scene.mesh("Sphere").terminator_offset == pytest.approx(0.1)
    from path_warp_gradient.core.passes import render_radiance
    for m in scene.meshes:
        m.terminator_offset = 0.0                                            # main: not modelled
    plain_mean, plain_worst = bu.compare(render_radiance(scene, spp=256), ref)
    print(f"[cycles] terminator not modelled: mean rel diff {plain_mean:.4f}, worst block {plain_worst:.4f}")
    bu.record("cycles_radiance", "terminator_not_modelled", {"mean_rel": plain_mean, "worst_block_rel": plain_worst})
    assert mean_rel < 0.002 and worst < 0.04
    assert plain_worst > 2.5 * worst and plain_mean > 10 * mean_rel


def _clip_scene():
    sc = bu.reset_scene((64, 48))
    bu.add_plane("Floor", 30, bu.diffuse_material("floor"))
    bu.add_cube("Near", 1.6, bu.diffuse_material("red", (0.8, 0.2, 0.1)), (0.2, -2.5, 0.8))
    bu.add_cube("Behind", 1.0, bu.diffuse_material("blue", (0.2, 0.3, 0.8)), (0.0, 1.0, 0.5))
    cam = bu.add_camera()
    bu.add_point_light(location=(1.5, -1.5, 4.0), power=1500)
    return sc, cam


def test_clip_start_and_clip_end_match_cycles(tmp_path):
    sc, cam = _clip_scene()
    cam.data.clip_start = 3.2            # cuts into the near cube (depths ≈ 2.4 … 4.4)
    cam.data.clip_end = 12.0             # cuts off the far floor
    ours, ref, mean_rel, worst = _radiance_case(tmp_path, "clipping")
    assert mean_rel < 0.02 and worst < 0.05
    scene, log = bu.export(parameter="FRAME", p0=1.0, fd_step=0.5)
    assert (scene.camera.clip_start, scene.camera.clip_end) == pytest.approx((3.2, 12.0))
    # the cut shows: against the same scene unclipped, the image differs a lot
    from path_warp_gradient.core.passes import render_radiance
    scene.camera.clip_start, scene.camera.clip_end = 0.0, np.inf
    unclipped_mean, unclipped_worst = bu.compare(render_radiance(scene, spp=256), ref)
    print(f"[cycles] clipping ignored: mean rel diff {unclipped_mean:.4f}, worst block {unclipped_worst:.4f}")
    bu.record("cycles_radiance", "clipping_ignored", {"mean_rel": unclipped_mean, "worst_block_rel": unclipped_worst})
    assert unclipped_worst > 0.2


def test_a_clipping_plane_cutting_a_moving_mesh_is_warned_about():
    sc, cam = _clip_scene()
    cam.data.clip_start = 3.2
    near = bpy.data.objects["Near"]
    res, err = bu.run_operator(parameter="PROPERTY", target=near, data_path="location", array_index=0,
                               p0=0.2, fd_step=0.05, spp=4, estimators={"TOTAL"}, output_dir="")
    assert res == {"FINISHED"}, err
    w = " ".join(json.loads(sc.path_warp.report_json)["warnings"])
    assert "clip_start 3.2 cuts mesh 'Near'" in w and "Behind" not in w


def test_shadow_and_camera_ray_visibility_match_cycles(tmp_path):
    bu.reset_scene((64, 48))
    bu.add_plane("Floor", 8, bu.diffuse_material("floor"))
    ghost = bu.add_cube("NoShadow", 0.9, bu.diffuse_material("red", (0.8, 0.2, 0.1)), (-0.9, 0.3, 0.8))
    ghost.visible_shadow = False
    hidden = bu.add_cube("NotSeen", 0.9, bu.diffuse_material("blue", (0.2, 0.3, 0.8)), (0.9, 0.0, 0.9))
    hidden.visible_camera = False
    bu.add_camera()
    bu.add_point_light(location=(0.3, -0.8, 3.5), power=1200)
    ours, ref, mean_rel, worst = _radiance_case(tmp_path, "ray_visibility")
    assert mean_rel < 0.02 and worst < 0.05
    scene, log = bu.export(parameter="FRAME", p0=1.0, fd_step=0.5)
    assert not scene.mesh("NoShadow").visible_shadow and scene.mesh("NoShadow").visible_camera
    assert not scene.mesh("NotSeen").visible_camera and scene.mesh("NotSeen").visible_shadow
    from path_warp_gradient.core.passes import render_radiance
    for m in scene.meshes:
        m.visible_shadow = m.visible_camera = True                         # main: flags ignored
    ignored_mean, ignored_worst = bu.compare(render_radiance(scene, spp=256), ref)
    print(f"[cycles] ray visibility ignored: mean rel diff {ignored_mean:.4f}, worst block {ignored_worst:.4f}")
    assert ignored_worst > 0.2


def test_ray_visibility_in_the_gradient_matches_cycles(tmp_path):
    """A moving cube that casts no shadow and a shadow caster the camera does not see: their
    boundary terms are only what Cycles' finite difference shows."""
    bu.reset_scene((64, 48))
    bu.add_plane("Floor", 8, bu.diffuse_material("floor"))
    mover = bu.add_cube("Mover", 0.8, bu.diffuse_material("red", (0.8, 0.2, 0.1)), (0.25, 0.3, 0.9))
    mover.visible_shadow = False
    caster = bu.add_cube("Caster", 0.7, bu.diffuse_material("blue", (0.2, 0.3, 0.8)), (-1.2, 0.2, 1.4))
    caster.visible_camera = False
    bu.add_camera()
    bu.add_point_light(location=(0.5, -0.5, 3.5))
    res, err = bu.run_operator(parameter="PROPERTY", target=mover, data_path="location", array_index=0,
                               p0=0.25, spp=256, estimators={"TOTAL"}, output_dir="")
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images
    total = images.get_image("grad_total")

    def at(x):
        mover.location.x = x
    ref = bu.cycles_central_difference(at, 0.25, 0.025, str(tmp_path / "fd"), spp=2048)
    rel = bu.block_rel(total, ref)
    print(f"\n[total vs cycles fd] ray visibility: rel L2 of 8x8 blocks {rel:.4f}")
    bu.record("total_vs_cycles", "ray_visibility", {"total": rel})
    assert rel < 0.08


def test_unmodelled_flags_are_warned_about_by_name(tmp_path):
    bu.reset_scene((32, 24))
    bu.add_plane("Floor", 8, bu.diffuse_material("floor"))
    bu.add_cube("Hold", 0.5, bu.diffuse_material("a"), (-1, 0, 0.3)).is_holdout = True
    bu.add_cube("Catcher", 0.5, bu.diffuse_material("b"), (0, 0, 0.3)).is_shadow_catcher = True
    bu.add_cube("NoDiffuse", 0.5, bu.diffuse_material("c"), (1, 0, 0.3)).visible_diffuse = False
    bu.add_cube("Shading", 0.5, bu.diffuse_material("d"), (0, 1, 0.3)).shadow_terminator_shading_offset = 0.2
    bu.add_camera()
    bu.add_point_light()
    res, err = bu.run_operator(parameter="FRAME", p0=1.0, fd_step=0.5, spp=2, estimators={"FD"},
                               output_dir=str(tmp_path))
    assert res == {"FINISHED"}, err
    w = json.loads((tmp_path / "report.json").read_text())["warnings"]
    text = " ".join(w)
    assert "object 'Hold': holdout is not modelled" in text
    assert "object 'Catcher': shadow catcher is not modelled" in text
    assert "object 'NoDiffuse': Ray Visibility > Diffuse is off" in text
    assert "object 'Shading': Shadow Terminator > Shading Offset 0.2" in text
    assert not any("'Floor'" in x for x in w)
