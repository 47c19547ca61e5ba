"""Radiance of the core against Cycles on the same Blender scene (DESIGN §2: "check every unit
against a Cycles render of the same scene — a test, not an assumption").

Cycles: CPU, direct light only (all bounces 0), point lights radius 0, sun angle 0, BOX filter
1 px, black world, raw float EXR.  The core uses a tent filter (radius 1 px), so images are
compared on the mean (within 2 %) and on 8×8-block sums (within ``BLOCK_TOL``) where the filter
difference averages out.  Cases: camera shift, each sensor fit with non-square resolutions,
non-square pixels, sun, emission, smooth shading.
"""
import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402

MEAN_TOL = 0.02
BLOCK_TOL = 0.05
CYCLES_SPP = 1024
OUR_SPP = 256


def base_scene(res=(64, 48), smooth=False, sun=False, point=True, emission=False):
    sc = bu.reset_scene(res)
    bu.add_plane("Floor", 8, bu.diffuse_material("floor", (0.8, 0.8, 0.8)))
    bu.add_cube("Cube", 1.0, bu.diffuse_material("red", (0.8, 0.2, 0.1)), (-0.8, 0.3, 0.5))
    if smooth:
        bpy.ops.mesh.primitive_uv_sphere_add(segments=16, ring_count=8, radius=0.7, location=(0.9, -0.2, 0.7))
        s = bpy.context.active_object
        s.data.materials.append(bu.diffuse_material("blue", (0.1, 0.3, 0.8)))
        s.data.shade_smooth()
        # Cycles reads Object.shadow_terminator_geometry_offset (0.1 here), which the core models
        # (core/terminator.py); the former ob.cycles setting of the same name is dead
    if emission:
        m = bu.diffuse_material("emit", emission=((1.0, 0.6, 0.2), 2.0))
        e = bu.add_plane("Emitter", 0.8, m, (0.8, -0.5, 1.2))
        e.rotation_euler = (math.radians(70), 0, math.radians(20))   # seen directly, and lights the floor
    bu.add_camera()
    if point:
        bu.add_point_light()
    if sun:
        bu.add_sun((math.radians(35), math.radians(20), 0.3), 2.5)
    return sc


def _case(name):
    if name == "base":
        return base_scene()
    if name == "shift":
        sc = base_scene()
        sc.camera.data.shift_x, sc.camera.data.shift_y = 0.12, -0.07
        return sc
    if name == "fit_auto_portrait":
        return base_scene(res=(40, 64))
    if name == "fit_horizontal_portrait":
        sc = base_scene(res=(40, 64))
        sc.camera.data.sensor_fit = "HORIZONTAL"
        return sc
    if name == "fit_vertical":
        sc = base_scene(res=(64, 40))
        sc.camera.data.sensor_fit = "VERTICAL"
        sc.camera.data.sensor_height = 30.0
        return sc
    if name == "pixel_aspect":
        sc = base_scene(res=(48, 48))
        sc.render.pixel_aspect_x = 2.0
        return sc
    if name == "pixel_aspect_y_vertical":
        sc = base_scene(res=(64, 40))
        sc.render.pixel_aspect_y = 1.5
        sc.camera.data.sensor_fit = "VERTICAL"
        return sc
    if name == "sun":
        return base_scene(sun=True, point=False)
    if name == "emission":
        return base_scene(emission=True)
    if name == "smooth":
        return base_scene(smooth=True)
    if name == "principled":   # Principled BSDF, Specular IOR Level 0: Lambertian Base Color
        sc = base_scene()
        for ob in sc.objects:
            if ob.type == "MESH":
                m = bpy.data.materials.new(ob.name + "P")
                b = m.node_tree.nodes["Principled BSDF"]
                b.inputs["Base Color"].default_value = (0.3, 0.7, 0.4, 1)
                b.inputs["Specular IOR Level"].default_value = 0.0
                ob.data.materials[0] = m
        return sc
    raise KeyError(name)


CASES = ["base", "shift", "fit_auto_portrait", "fit_horizontal_portrait", "fit_vertical",
         "pixel_aspect", "pixel_aspect_y_vertical", "sun", "emission", "smooth", "principled"]


@pytest.mark.parametrize("case", CASES)
def test_radiance_matches_cycles(case, tmp_path):
    sc = _case(case)
    res, err = bu.run_operator(p0=1.0, spp=OUR_SPP, estimators={"PATHWARP"}, output_dir="")
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images
    ours = images.get_image("radiance")
    ref = bu.render_cycles(str(tmp_path / "cycles.exr"), spp=CYCLES_SPP)
    assert ours.shape == ref.shape
    assert np.all(np.isfinite(ours))
    assert ref.mean() > 0.01  # the scene is lit
    if case == "emission":     # the emitter (radiance (2, 1.2, 0.4)) is in view in both
        assert ours[..., 0].max() > 1.9 and ref[..., 0].max() > 1.9
    mean_rel, worst = bu.compare(ours, ref)
    print(f"\n[cycles] {case}: mean rel diff {mean_rel:.4f}, worst 8x8 block rel diff {worst:.4f}")
    bu.record("cycles_radiance", case, {"mean_rel": mean_rel, "worst_block_rel": worst})
    assert mean_rel < MEAN_TOL, f"{case}: mean differs by {100 * mean_rel:.2f}%"
    assert worst < BLOCK_TOL, f"{case}: an 8x8 block differs by {100 * worst:.2f}%"
