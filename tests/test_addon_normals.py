"""Shading normals as Cycles has them, and their derivative (issue 10 item 2, issue 9), through
real bpy against Cycles.

* A mirrored (negative-scale) smooth mesh: its corner normals follow the mirrored winding
  (main rendered it black).
* A smooth mesh bent by a Wave modifier: ``grad_interior`` = ``grad_total`` (no visibility
  changes in view) against Cycles' central difference, with the exported ``∂n/∂p``; turning the
  normals with their faces (main's rule, still the fallback) is several times further off.
* A rigid spinning smooth mesh: ``∂n/∂p`` from ``d(matrix_world)/dp`` alone, ``ω × n`` exactly.
"""
import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402


def _smooth_sphere(name, location, scale=(1, 1, 1), color=(0.1, 0.3, 0.8)):
    bpy.ops.mesh.primitive_uv_sphere_add(segments=32, ring_count=16, radius=0.7, location=location)
    ob = bpy.context.active_object
    ob.name = name
    ob.scale = scale
    ob.data.materials.append(bu.diffuse_material(name + "_m", color))
    ob.data.shade_smooth()
    return ob


@pytest.mark.parametrize("scale", [(-1, 1, 1), (-1, -1, -1), (1.3, -0.8, 1.0)])
def test_mirrored_smooth_mesh_is_lit_like_cycles(scale, tmp_path):
    bu.reset_scene((64, 48))
    bu.add_plane("Floor", 8, bu.diffuse_material("floor"))
    ob = _smooth_sphere("Mirrored", (0.3, 0.2, 0.8), scale)
    bu.add_camera()
    bu.add_point_light(location=(1.5, -1.5, 3.0))
    scene, _ = bu.export(parameter="FRAME", p0=1.0, fd_step=0.5)
    m = scene.mesh("Mirrored")
    a, b, c = (m.vertices[m.triangles[:, i]] for i in range(3))
    fn = np.cross(b - a, c - a)
    assert np.all(np.einsum("td,tkd->tk", fn, m.corner_normals) > 0)   # normals follow the winding
    res, err = bu.run_operator(parameter="FRAME", p0=1.0, spp=256, estimators={"FD"}, fd_step=0.5,
                               output_dir="")
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images
    ours = images.get_image("radiance")
    ref = bu.render_cycles(str(tmp_path / "c.exr"), spp=1024)
    mean_rel, worst = bu.compare(ours, ref)
    case = "mirrored_smooth_" + "_".join(f"{s:g}" for s in scale)
    print(f"\n[cycles] {case}: mean rel diff {mean_rel:.4f}, worst 8x8 block {worst:.4f}")
    bu.record("cycles_radiance", case, {"mean_rel": mean_rel, "worst_block_rel": worst})
    assert mean_rel < 0.02 and worst < 0.05


def _wave_sheet():
    bu.reset_scene((64, 48))
    ob = bu.add_plane("Sheet", 6.0, bu.diffuse_material("sheet", (0.8, 0.8, 0.8)), subdiv=48)
    ob.data.shade_smooth()
    md = ob.modifiers.new("Wave", "WAVE")
    # gentle, smooth bumps (the cut of each Gaussian bump at ±width is a kink in Blender's wave:
    # narrowness 2 puts it at exp(−9)), travelling past every visible point by frame 40
    md.height, md.width, md.speed, md.narrowness = 0.12, 1.5, 0.2, 2.0
    bu.add_camera(location=(0, -2.2, 2.6), look_at=(0, 0.2, 0), lens=35)
    bu.add_point_light(location=(0.8, -0.6, 3.0), power=600)
    return ob


def test_smooth_wave_gradient_matches_cycles_finite_difference(tmp_path):
    ob = _wave_sheet()
    p0, h = 40.0, 0.1
    res, err = bu.run_operator(parameter="FRAME", p0=p0, spp=256, fd_step=h,
                               estimators={"TOTAL", "INTERIOR"}, output_dir="")
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images
    gi, gt = images.get_image("grad_interior"), images.get_image("grad_total")
    ref = bu.cycles_central_difference(bu.set_frame, p0, h, str(tmp_path / "fd"), spp=1024)
    scene, _ = bu.export(parameter="FRAME", p0=p0, fd_step=h)
    assert scene.mesh("Sheet").d_corner_normals is not None
    from path_warp_gradient.core.passes import render_passes
    from path_warp_gradient.core.settings import Settings
    from path_warp_gradient.core.state import SceneState
    scene.mesh("Sheet").d_corner_normals = None           # main's rule: normals turn with faces
    fallback = render_passes(SceneState(scene), Settings(spp=256, seed=0), ["grad_interior"])["grad_interior"]
    rel = {"interior": bu.block_rel(gi, ref), "total": bu.block_rel(gt, ref),
           "face_rotation": bu.block_rel(fallback, ref)}
    print(f"\n[normals] smooth wave vs Cycles fd (8x8 blocks): interior {rel['interior']:.4f}, "
          f"total {rel['total']:.4f}; normals turned with faces only {rel['face_rotation']:.4f}")
    bu.record("normals_vs_cycles", "smooth_wave", rel)
    assert rel["interior"] < 0.02 and rel["total"] < 0.02
    assert rel["face_rotation"] > 3 * rel["interior"]


def test_rigid_smooth_spin_normal_derivative_is_omega_cross_n():
    bu.reset_scene((32, 24))
    bu.add_camera()
    bu.add_point_light()
    ob = _smooth_sphere("Spinner", (0.5, 0.0, 0.8))
    ob.rotation_euler = (0.3, 0.0, 0.0)
    ob.keyframe_insert("rotation_euler", frame=1)
    ob.rotation_euler = (0.3, 0.0, math.pi / 2)
    ob.keyframe_insert("rotation_euler", frame=11)
    bu.set_interpolation(ob, "LINEAR")
    scene, _ = bu.export(parameter="FRAME", p0=4.0, fd_step=0.5)
    assert "Spinner" in scene.info["rigid_objects"]
    m = scene.mesh("Spinner")
    w = np.array([0.0, 0.0, (math.pi / 2) / 10])          # world z: Euler XYZ applies Z last
    expect = np.cross(w, m.corner_normals)
    np.testing.assert_allclose(m.d_corner_normals, expect, atol=2e-5 * np.abs(expect).max())
