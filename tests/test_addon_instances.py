"""Every evaluated object exported exactly once (issue 10 item 1), through real bpy.

Curve, text, surface and metaball objects appear in Blender's depsgraph twice: as themselves and
as the mesh instance of their evaluated geometry.  Main exported both, so edge sampling counted
every silhouette twice: ``grad_boundary`` was 2.0× that of the same curve converted to a mesh.
Instances of *other* objects (collection instances, geometry-nodes instances, particles) must
still be exported, each once.
"""
import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402


def _render_mesh_counts():
    """Triangles per object as Cycles sees them: the render depsgraph's Mesh instances."""
    bu.load_addon()
    from path_warp_gradient.operators import render_depsgraph

    def count(ev):
        n = {}
        for inst in ev.depsgraph.object_instances:
            if isinstance(inst.object.data, bpy.types.Mesh) and inst.show_self:
                me = inst.object.data
                me.calc_loop_triangles()
                n[inst.object.original.name] = n.get(inst.object.original.name, 0) + len(me.loop_triangles)
        return n
    return render_depsgraph.evaluate(bpy.context, count)


def _curve(name="Curve", location=(0.0, 0.3, 0.6)):
    bpy.ops.curve.primitive_bezier_circle_add(radius=0.6, location=location)
    ob = bpy.context.active_object
    ob.name = name
    ob.data.bevel_depth = 0.12
    ob.data.bevel_resolution = 2
    ob.data.materials.append(bu.diffuse_material("curve", (0.8, 0.3, 0.1)))
    return ob


def test_curve_text_surface_and_metaball_are_exported_once(tmp_path):
    sc = bu.reset_scene((64, 48))
    bu.add_plane("Floor", 8, bu.diffuse_material("floor"))
    _curve(location=(-1.3, 0.4, 0.5))
    bpy.ops.object.text_add(location=(-0.2, -1.0, 0.05))
    text = bpy.context.active_object
    text.data.extrude = 0.05
    text.data.size = 0.6
    bpy.ops.object.metaball_add(radius=0.5, location=(1.3, 0.5, 0.5))
    bpy.ops.surface.primitive_nurbs_surface_sphere_add(radius=0.45, location=(0.0, 0.5, 0.45))
    bu.add_camera()
    bu.add_point_light(location=(1.0, -1.0, 3.5))
    scene, _ = bu.export(parameter="FRAME", p0=1.0, fd_step=0.5)
    names = bu.mesh_names(scene)
    assert names == sorted(["Floor", "Curve", "Text", "Mball", "SurfSphere"]), names
    counts = _render_mesh_counts()
    for m in scene.meshes:
        assert len(m.triangles) == counts[m.name], m.name
    res, err = bu.run_operator(parameter="FRAME", p0=1.0, spp=256, estimators={"FD"}, fd_step=0.5,
                               output_dir="")
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images
    ref = bu.render_cycles(str(tmp_path / "c.exr"), spp=1024)
    mean_rel, worst = bu.compare(images.get_image("radiance"), ref)
    print(f"\n[cycles] curve/text/meta/surface: mean rel diff {mean_rel:.4f}, worst 8x8 block {worst:.4f}")
    bu.record("cycles_radiance", "curve_text_meta_surface", {"mean_rel": mean_rel, "worst_block_rel": worst})
    assert mean_rel < 0.02 and worst < 0.05


def _boundary_of_moving(ob, x0):
    res, err = bu.run_operator(parameter="PROPERTY", target=ob, data_path="location", array_index=0,
                               p0=x0, spp=128, estimators={"BOUNDARY", "TOTAL"}, output_dir="")
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images
    return images.get_image("grad_boundary").astype(np.float64), images.get_image("grad_total").astype(np.float64)


def test_a_curve_has_the_boundary_term_of_the_same_curve_converted_to_a_mesh(tmp_path):
    sc = bu.reset_scene((64, 48))
    bu.add_plane("Floor", 8, bu.diffuse_material("floor"))
    ob = _curve()
    bu.add_camera()
    bu.add_point_light(location=(0.5, -0.5, 3.5))
    b_curve, t_curve = _boundary_of_moving(ob, 0.0)

    def at(x):
        ob.location.x = x
    ref = bu.cycles_central_difference(at, 0.0, 0.025, str(tmp_path / "fd"), spp=2048)
    bpy.ops.object.select_all(action="DESELECT")
    ob.select_set(True)
    bpy.context.view_layer.objects.active = ob
    bpy.ops.object.convert(target="MESH")
    mesh_ob = bpy.data.objects["Curve"]
    assert mesh_ob.type == "MESH"
    b_mesh, t_mesh = _boundary_of_moving(mesh_ob, 0.0)
    ratio = float(np.abs(b_curve).sum() / np.abs(b_mesh).sum())
    rel = bu.block_rel(b_curve, b_mesh)
    rel_total = bu.block_rel(t_curve, ref)
    print(f"\n[once] curve vs mesh: |grad_boundary| ratio {ratio:.3f}, 8x8-block rel L2 {rel:.4f}; "
          f"curve grad_total vs Cycles fd {rel_total:.4f}")
    bu.record("exported_once", "curve_vs_mesh", {"ratio": ratio, "block_rel": rel, "total_vs_cycles": rel_total})
    assert ratio == pytest.approx(1.0, abs=0.05)
    assert rel < 0.05
    assert rel_total < 0.08


def _instancing_scene():
    sc = bu.reset_scene((64, 48))
    bu.add_plane("Floor", 8, bu.diffuse_material("floor"))
    proto = bu.add_cube("Proto", 0.3, bu.diffuse_material("proto", (0.2, 0.6, 0.9)), (0, 0, -5))
    proto.hide_render = True                 # only its instances render
    # geometry nodes: a cube instanced on the 4 corners of a small plane
    base = bu.add_plane("GNBase", 1.0, bu.diffuse_material("base", (0.7, 0.7, 0.2)), (-1.5, 0.5, 0.4))
    ng = bpy.data.node_groups.new("Scatter", "GeometryNodeTree")
    ng.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    ng.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    gi, go = ng.nodes.new("NodeGroupInput"), ng.nodes.new("NodeGroupOutput")
    iop, info = ng.nodes.new("GeometryNodeInstanceOnPoints"), ng.nodes.new("GeometryNodeObjectInfo")
    info.inputs["Object"].default_value = proto
    info.inputs["As Instance"].default_value = True
    ng.links.new(gi.outputs[0], iop.inputs["Points"])
    ng.links.new(info.outputs["Geometry"], iop.inputs["Instance"])
    ng.links.new(iop.outputs["Instances"], go.inputs[0])
    base.modifiers.new("GN", "NODES").node_group = ng
    # particles: hair rendered as object instances from a plane's 4 vertices
    emitter = bu.add_plane("Emitter", 1.0, bu.diffuse_material("em", (0.9, 0.5, 0.5)), (1.4, 0.6, 0.2))
    emitter.modifiers.new("P", "PARTICLE_SYSTEM")
    ps = emitter.particle_systems[0].settings
    ps.type, ps.count, ps.emit_from = "HAIR", 4, "VERT"
    ps.use_emit_random = False
    ps.render_type, ps.instance_object, ps.particle_size = "OBJECT", proto, 0.4
    # a collection instance of the prototype's collection
    col = bpy.data.collections.new("Protos")
    sc.collection.children.link(col)
    c2 = bu.add_cube("InCol", 0.5, bpy.data.materials["proto"], (0, 0, 0.25))
    sc.collection.objects.unlink(c2)
    col.objects.link(c2)
    bpy.context.view_layer.layer_collection.children["Protos"].exclude = True
    inst = bpy.data.objects.new("ColInst", None)
    inst.instance_type, inst.instance_collection = "COLLECTION", col
    sc.collection.objects.link(inst)
    inst.location = (0.0, -0.8, 0.0)
    bu.add_camera()
    bu.add_point_light(location=(0.5, -0.5, 3.5))
    return sc


def test_instances_of_other_objects_are_each_exported_once(tmp_path):
    _instancing_scene()
    scene, _ = bu.export(parameter="FRAME", p0=1.0, fd_step=0.5)
    names = bu.mesh_names(scene)
    gn = [n for n in names if n.startswith("Proto (instance") and "GNBase" in n]
    particles = [n for n in names if n.startswith("Proto (instance") and "Emitter" in n]
    assert len(gn) == 4 and len(particles) == 4, names
    assert names.count("InCol (instance 0 of ColInst)") == 1
    assert "Emitter" in names and "Proto" not in names and "GNBase" not in names   # GN output: instances only
    assert len(set(m.name for m in scene.meshes)) == len(scene.meshes)
    res, err = bu.run_operator(parameter="FRAME", p0=1.0, spp=256, estimators={"FD"}, fd_step=0.5,
                               output_dir="")
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images
    ref = bu.render_cycles(str(tmp_path / "c.exr"), spp=1024)
    mean_rel, worst = bu.compare(images.get_image("radiance"), ref)
    print(f"\n[cycles] instances (geometry nodes, particles, collection): mean rel diff {mean_rel:.4f}, "
          f"worst 8x8 block {worst:.4f}")
    bu.record("cycles_radiance", "instances", {"mean_rel": mean_rel, "worst_block_rel": worst})
    assert mean_rel < 0.02 and worst < 0.05
