"""Velocities ∂H/∂p from Blender evaluations (DESIGN §2, §7; issue 3 §3), through real bpy.

Linear translation is exact; rotation matches its closed form; deforming modifiers and an
armature match an independent central difference of Blender's own evaluations; constant
keyframes warn; a changing topology and a non-finite driver are clear errors naming the culprit.
"""
import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402


def scene_with(obj_fn):
    bu.reset_scene((32, 24))
    bu.add_camera()
    bu.add_point_light()
    return obj_fn()


def test_linear_translation_is_exact_and_rigid():
    ob = scene_with(lambda: bu.add_cube("Mover", 1.0, bu.diffuse_material("m")))
    ob.location = (0, 0, 0)
    ob.keyframe_insert("location", frame=1)
    ob.location = (4, -2, 1)
    ob.keyframe_insert("location", frame=21)
    bu.set_interpolation(ob, "LINEAR")
    scene, log = bu.export(parameter="FRAME", p0=7.3, fd_step=0.5)
    m = scene.mesh("Mover")
    assert "Mover" in scene.info["rigid_objects"]
    np.testing.assert_allclose(m.velocity, np.broadcast_to([0.2, -0.1, 0.05], m.velocity.shape), atol=2e-6)
    # the position at p0 = 7.3 (sub-frame): 6.3/20 of the way
    np.testing.assert_allclose(m.vertices.mean(0), [4 * 0.315, -2 * 0.315, 0.315], atol=1e-5)
    assert scene.info["velocity_error_max"] < 1e-5
    # fd states are Blender's own at p0 ± h
    np.testing.assert_allclose(scene.fd_states.plus.mesh("Mover").vertices.mean(0)[0], 4 * 6.8 / 20, atol=1e-5)
    assert bpy.context.scene.frame_current == 1


def test_rotation_matches_closed_form():
    ob = scene_with(lambda: bu.add_cube("Spinner", 1.0, bu.diffuse_material("m"), (1.0, 0.5, 0.5)))
    ob.rotation_euler = (0, 0, 0)
    ob.keyframe_insert("rotation_euler", frame=0)
    ob.rotation_euler = (0, 0, math.pi)
    ob.keyframe_insert("rotation_euler", frame=10)
    bu.set_interpolation(ob, "LINEAR")
    scene, _ = bu.export(parameter="FRAME", p0=3.0, fd_step=0.25)
    m = scene.mesh("Spinner")
    w = np.array([0, 0, math.pi / 10])  # rad per frame
    expect = np.cross(w, m.vertices - np.array([1.0, 0.5, 0.5]))
    err = np.abs(m.velocity - expect).max() / np.abs(expect).max()
    assert err < 1e-5, err


def test_property_parameter_custom_prop_driver():
    """p = scene["p"] driving an object's x through a driver; velocity = driver slope."""
    def build():
        bpy.context.scene["p"] = 0.0
        ob = bu.add_cube("Driven", 1.0, bu.diffuse_material("m"))
        fc = ob.driver_add("location", 0)
        d = fc.driver
        d.type = "SCRIPTED"
        v = d.variables.new()
        v.name = "p"
        v.targets[0].id_type = "SCENE"
        v.targets[0].id = bpy.context.scene
        v.targets[0].data_path = '["p"]'
        d.expression = "p*p*3"
        return ob
    ob = scene_with(build)
    scene, _ = bu.export(parameter="PROPERTY", target=None, data_path='["p"]', p0=0.5, fd_step=0.1)
    m = scene.mesh("Driven")
    np.testing.assert_allclose(m.velocity[:, 0], 3.0, rtol=1e-4)  # d(3p²)/dp = 6p = 3
    np.testing.assert_allclose(m.vertices.mean(0)[0], 0.75, atol=1e-6)
    np.testing.assert_allclose(scene.fd_states.plus.mesh("Driven").vertices.mean(0)[0], 3 * 0.36, atol=1e-5)
    assert bpy.context.scene["p"] == 0.0


def test_property_parameter_light_energy_and_location():
    def build():
        ob = bu.add_cube("Box", 1.0, bu.diffuse_material("m"))
        return ob
    ob = scene_with(build)
    light = bpy.data.objects["Point"]
    scene, _ = bu.export(parameter="PROPERTY", target=light, data_path="data.energy", p0=500.0, fd_step=10.0)
    assert scene.point_lights[0].power == pytest.approx(500.0)
    assert scene.point_lights[0].d_power == pytest.approx(1.0, rel=1e-6)
    assert light.data.energy == 800.0
    scene, _ = bu.export(parameter="PROPERTY", target=ob, data_path="location", array_index=2, p0=0.25, fd_step=0.1)
    np.testing.assert_allclose(scene.mesh("Box").velocity, np.broadcast_to([0, 0, 1.0], (8, 3)), atol=1e-6)
    assert tuple(ob.location) == (0.0, 0.0, 0.0)


def _deforming_check(ob, p0, tol=2e-3):
    scene, log = bu.export(parameter="FRAME", p0=p0, fd_step=0.5)
    m = scene.mesh(ob.name)
    assert ob.name in scene.info["deforming_objects"]
    ref = bu.blender_velocity(ob, p0, d=0.01)
    # the exporter's mesh has the loop-triangle vertex order = the mesh's vertex order
    scale = np.abs(ref).max()
    assert scale > 1e-3
    err = np.abs(m.velocity - ref).max() / scale
    print(f"\n[velocity] {ob.name}: max rel diff to Blender's own CD {err:.2e}, "
          f"exporter error estimate {scene.info['velocity_error_max']:.2e}")
    bu.record("velocity", ob.name, {"max_rel_diff": err, "error_estimate": scene.info["velocity_error_max"]})
    return err, scene


def test_deforming_modifier_simple_deform_twist():
    ob = scene_with(lambda: bu.add_plane("Twisted", 2.0, bu.diffuse_material("m"), (0, 0, 0.5), subdiv=6))
    md = ob.modifiers.new("Twist", "SIMPLE_DEFORM")
    md.deform_method = "TWIST"
    md.deform_axis = "X"
    md.angle = 0.0
    md.keyframe_insert("angle", frame=1)
    md.angle = math.radians(120)
    md.keyframe_insert("angle", frame=11)
    err, scene = _deforming_check(ob, 4.5)
    assert err < 5e-4, err


def test_deforming_displace_animated_strength_linear_is_exact():
    ob = scene_with(lambda: bu.add_plane("Bumped", 2.0, bu.diffuse_material("m"), subdiv=3))
    md = ob.modifiers.new("Disp", "DISPLACE")
    md.mid_level = 0.0
    md.direction = "Z"
    md.strength = 0.0
    md.keyframe_insert("strength", frame=1)
    md.strength = 2.0
    md.keyframe_insert("strength", frame=5)
    bu.set_interpolation(ob, "LINEAR")
    scene, _ = bu.export(parameter="FRAME", p0=2.0, fd_step=0.5)
    v = scene.mesh("Bumped").velocity
    np.testing.assert_allclose(v, np.broadcast_to([0, 0, 0.5], v.shape), atol=1e-5)


def test_armature_deform_matches_blender():
    def build():
        plane = bu.add_plane("Skin", 2.0, bu.diffuse_material("m"), (0, 0, 0.1), subdiv=6)
        arm = bpy.data.armatures.new("Rig")
        rig = bpy.data.objects.new("Rig", arm)
        bpy.context.scene.collection.objects.link(rig)
        bpy.context.view_layer.objects.active = rig
        bpy.ops.object.mode_set(mode="EDIT")
        b = arm.edit_bones.new("Bone")
        b.head, b.tail = (-1, 0, 0.1), (1, 0, 0.1)
        bpy.ops.object.mode_set(mode="OBJECT")
        md = plane.modifiers.new("Armature", "ARMATURE")
        md.object = rig
        vg = plane.vertex_groups.new(name="Bone")
        n = len(plane.data.vertices)
        xs = np.array([v.co.x for v in plane.data.vertices])
        for i in range(n):
            vg.add([i], float((xs[i] + 1) / 2), "REPLACE")
        pb = rig.pose.bones["Bone"]
        pb.rotation_mode = "XYZ"
        pb.rotation_euler = (0, 0, 0)
        pb.keyframe_insert("rotation_euler", frame=1)
        pb.rotation_euler = (math.radians(60), 0, math.radians(30))
        pb.keyframe_insert("rotation_euler", frame=9)
        return plane
    ob = scene_with(build)
    err, scene = _deforming_check(ob, 4.0)
    assert err < 5e-4, err


def test_constant_interpolation_warns():
    ob = scene_with(lambda: bu.add_cube("Jumper", 1.0, bu.diffuse_material("m")))
    ob.keyframe_insert("location", frame=1)
    ob.location.x = 3
    ob.keyframe_insert("location", frame=10)
    bu.set_interpolation(ob, "CONSTANT")
    scene, log = bu.export(parameter="FRAME", p0=5.0, fd_step=0.5)
    assert np.all(scene.mesh("Jumper").velocity == 0)
    assert any("constant interpolation" in w and "Jumper" in w for w in log.warnings), log.warnings
    # a jump right inside the velocity stencil is detected numerically as well
    scene, log = bu.export(parameter="FRAME", p0=9.99, fd_step=0.5)
    assert any("jumps" in w for w in log.warnings), log.warnings


def test_topology_change_is_an_error_naming_the_object():
    ob = scene_with(lambda: bu.add_plane("Crumbling", 2.0, bu.diffuse_material("m"), subdiv=30))
    md = ob.modifiers.new("Dec", "DECIMATE")
    md.ratio = 1.0
    md.keyframe_insert("ratio", frame=1)
    md.ratio = 0.1
    md.keyframe_insert("ratio", frame=11)
    with pytest.raises(Exception) as ei:
        bu.export(parameter="FRAME", p0=5.0, fd_step=0.5)
    assert "Crumbling" in str(ei.value) and "topology" in str(ei.value)
    bu.load_addon()
    res, err = bu.run_operator(parameter="FRAME", p0=5.0, fd_step=0.5, spp=1)
    assert res == {"CANCELLED"} and "Crumbling" in err
    assert bpy.context.scene.frame_current == 1


def test_non_finite_driver_is_an_error_naming_the_property():
    def build():
        bpy.context.scene["q"] = 1.0
        ob = bu.add_cube("Fragile", 1.0, bu.diffuse_material("m"))
        fc = ob.driver_add("location", 1)
        v = fc.driver.variables.new()
        v.name = "q"
        v.targets[0].id_type = "SCENE"
        v.targets[0].id = bpy.context.scene
        v.targets[0].data_path = '["q"]'
        fc.driver.expression = "sqrt(q - 2)"   # math domain error: Blender silently gives 0
        return ob
    scene_with(build)
    with pytest.raises(Exception) as ei:
        bu.export(parameter="PROPERTY", data_path='["q"]', p0=1.0, fd_step=0.1)
    msg = str(ei.value)
    assert "Fragile" in msg and "location[1]" in msg and "non-finite" in msg
    assert bpy.context.scene["q"] == 1.0


def test_camera_light_material_derivatives():
    ob = scene_with(lambda: bu.add_cube("Box", 1.0, bu.diffuse_material("paint", (0.2, 0.2, 0.2))))
    sc = bpy.context.scene
    cam, light = sc.camera, bpy.data.objects["Point"]
    for o, attr, a, b in ((cam, "location", (0, -6, 3), (2, -6, 3)), (light, "location", (1, 1, 3), (1, 1, 5))):
        setattr(o, attr, a)
        o.keyframe_insert(attr, frame=1)
        setattr(o, attr, b)
        o.keyframe_insert(attr, frame=11)
        bu.set_interpolation(o, "LINEAR")
    light.data.energy = 100.0
    light.data.keyframe_insert("energy", frame=1)
    light.data.energy = 600.0
    light.data.keyframe_insert("energy", frame=11)
    bu.set_interpolation(light.data, "LINEAR")
    sock = bpy.data.materials["paint"].node_tree.nodes["Diffuse BSDF"].inputs["Color"]
    sock.keyframe_insert("default_value", frame=1)
    sock.default_value = (0.7, 0.2, 0.2, 1)
    sock.keyframe_insert("default_value", frame=11)
    bu.set_interpolation(bpy.data.materials["paint"].node_tree, "LINEAR")
    scene, log = bu.export(parameter="FRAME", p0=4.0, fd_step=0.5)
    np.testing.assert_allclose(scene.camera.d_matrix_world[:3, 3], [0.2, 0, 0], atol=1e-5)  # float32 matrices
    np.testing.assert_allclose(scene.camera.d_matrix_world[:3, :3], 0, atol=1e-5)
    pl = scene.point_lights[0]
    np.testing.assert_allclose(pl.d_position, [0, 0, 0.2], atol=1e-5)
    assert pl.d_power == pytest.approx(50.0, rel=1e-5)
    mat = [m for m in scene.materials if m.name == "paint"][0]
    np.testing.assert_allclose(mat.d_albedo, [0.05, 0, 0], atol=1e-6)
    assert np.all(scene.mesh("Box").velocity == 0)
