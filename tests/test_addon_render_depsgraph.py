"""The exporter sees what Cycles renders: the render depsgraph (issue 9 "Exactly what Cycles
renders", issue 10 item 6), through real bpy against Cycles.

* objects hidden in the viewport (eye icon, ``hide_viewport``) are rendered by Cycles and
  exported; ``hide_render`` objects and collections are not (radiance and ``grad_total`` against
  Cycles; main dropped the hidden ones and kept the collection: 9 % / 24 % off);
* a Subdivision Surface at Blender's defaults (viewport 1, render 2) is exported at level 2;
* a collection instance whose source objects are hidden in the viewport;
* the active view layer is the one exported, with the other layers' settings untouched.
"""

import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402

MEAN_TOL, BLOCK_TOL = 0.02, 0.05


def _radiance_vs_cycles(tmp_path, case, spp=256, cycles_spp=1024):
    from path_warp_gradient.blender import images
    ours = images.get_image("radiance")
    ref = bu.render_cycles(str(tmp_path / f"{case}.exr"), spp=cycles_spp)
    mean_rel, worst = bu.compare(ours, ref)
    print(f"\n[cycles] {case}: mean rel diff {mean_rel:.4f}, worst 8x8 block {worst:.4f}")
    bu.record("cycles_radiance", case, {"mean_rel": mean_rel, "worst_block_rel": worst})
    return mean_rel, worst


def _hidden_scene():
    sc = bu.reset_scene((64, 48))
    bu.add_plane("Floor", 8, bu.diffuse_material("floor"))
    mover = bu.add_cube("Mover", 0.8, bu.diffuse_material("red", (0.8, 0.2, 0.1)), (0.25, 0.3, 0.9))
    eye = bu.add_cube("EyeHidden", 0.9, bu.diffuse_material("green", (0.2, 0.7, 0.2)), (-1.5, 0.6, 0.45))
    eye.hide_set(True)
    mon = bu.add_cube("NoViewport", 0.7, bu.diffuse_material("blue", (0.2, 0.3, 0.8)), (1.7, 0.9, 0.35))
    mon.hide_viewport = True
    off = bu.add_cube("NotRendered", 1.0, bu.diffuse_material("white", (0.9, 0.9, 0.9)), (-0.4, -1.2, 0.5))
    off.hide_render = True
    col = bpy.data.collections.new("RenderOff")
    sc.collection.children.link(col)
    col.hide_render = True
    inside = bu.add_cube("InRenderOff", 1.0, bpy.data.materials["white"], (1.0, -1.0, 0.5))
    sc.collection.objects.unlink(inside)
    col.objects.link(inside)
    bu.add_camera()
    bu.add_point_light(location=(0.5, -0.5, 3.5))
    return sc, mover


def test_viewport_hidden_objects_are_exported_and_render_disabled_ones_are_not(tmp_path):
    sc, mover = _hidden_scene()
    scene, log = bu.export(parameter="PROPERTY", target=mover, data_path="location", array_index=0,
                           p0=0.25, fd_step=0.025)
    assert bu.mesh_names(scene) == ["EyeHidden", "Floor", "Mover", "NoViewport"]
    left = {x["name"]: x["reason"] for x in log.left_out}
    assert left["NotRendered"] == "disabled in renders (hide_render)"
    assert "RenderOff" in left["InRenderOff"]
    res, err = bu.run_operator(parameter="PROPERTY", target=mover, data_path="location", array_index=0,
                               p0=0.25, spp=256, estimators={"TOTAL"}, output_dir="")
    assert res == {"FINISHED"}, err
    mean_rel, worst = _radiance_vs_cycles(tmp_path, "viewport_hidden")
    assert mean_rel < MEAN_TOL and worst < BLOCK_TOL
    from path_warp_gradient.blender import images
    total = images.get_image("grad_total")

    def at(x):
        mover.location.x = x
    ref = bu.cycles_central_difference(at, 0.25, 0.025, str(tmp_path / "fd"), spp=2048)
    rel = bu.block_rel(total, ref)
    print(f"[total vs cycles fd] viewport-hidden scene: rel L2 of 8x8 blocks {rel:.4f}")
    bu.record("total_vs_cycles", "viewport_hidden", {"total": rel})
    assert rel < 0.08
    assert not mover.hide_get() and bpy.data.objects["EyeHidden"].hide_get()   # untouched


def test_subdivision_surface_is_exported_at_its_render_levels(tmp_path):
    sc = bu.reset_scene((64, 48))
    bu.add_plane("Floor", 8, bu.diffuse_material("floor"))
    ob = bu.add_cube("Cube", 1.4, bu.diffuse_material("red", (0.8, 0.2, 0.1)), (0.0, 0.3, 0.7))
    md = ob.modifiers.new("Subdivision", "SUBSURF")
    assert (md.levels, md.render_levels) == (1, 2)          # Blender's defaults
    ob.data.shade_smooth()
    bu.add_camera()
    bu.add_point_light(location=(1.0, -1.5, 3.0))
    scene, log = bu.export(parameter="FRAME", p0=1.0, fd_step=0.5)
    assert len(scene.mesh("Cube").triangles) == 6 * 16 * 2            # level 2: 16 quads a face
    assert not any("viewport levels" in w for w in log.warnings)
    res, err = bu.run_operator(parameter="FRAME", p0=1.0, spp=256, estimators={"FD"}, fd_step=0.5,
                               output_dir="")
    assert res == {"FINISHED"}, err
    mean_rel, worst = _radiance_vs_cycles(tmp_path, "subsurf_render_levels")
    assert mean_rel < MEAN_TOL and worst < BLOCK_TOL
    assert md.levels == 1 and sc.frame_current == 1


def test_collection_instance_with_hidden_sources_matches_cycles(tmp_path):
    """The usual way to instance: objects in a collection, the collection instanced by an empty,
    the sources hidden in the viewport.  Cycles renders sources and instance; main exported the
    instance only."""
    sc = bu.reset_scene((64, 48))
    bu.add_plane("Floor", 8, bu.diffuse_material("floor"))
    col = bpy.data.collections.new("Props")
    sc.collection.children.link(col)
    cube = bu.add_cube("Prop", 0.8, bu.diffuse_material("red", (0.8, 0.2, 0.1)), (-1.4, 0.8, 0.4))
    bpy.ops.mesh.primitive_uv_sphere_add(segments=24, ring_count=12, radius=0.35, location=(-0.6, 0.9, 0.35))
    ball = bpy.context.active_object
    ball.data.materials.append(bu.diffuse_material("blue", (0.1, 0.3, 0.8)))
    ball.data.shade_smooth()
    for o in (cube, ball):
        for c in list(o.users_collection):
            c.objects.unlink(o)
        col.objects.link(o)
        o.hide_set(True)
    inst = bpy.data.objects.new("Instance", None)
    inst.instance_type, inst.instance_collection = "COLLECTION", col
    sc.collection.objects.link(inst)
    inst.location = (1.65, -0.5, 0.5)
    bu.add_camera()
    bu.add_point_light(location=(0.5, -0.5, 3.5))
    scene, _ = bu.export(parameter="PROPERTY", target=inst, data_path="location", array_index=0,
                         p0=1.65, fd_step=0.025)
    names = bu.mesh_names(scene)
    assert names == ["Floor", "Prop", "Prop (instance 0 of Instance)", "Sphere",
                     "Sphere (instance 1 of Instance)"], names
    res, err = bu.run_operator(parameter="PROPERTY", target=inst, data_path="location", array_index=0,
                               p0=1.65, spp=256, estimators={"TOTAL"}, output_dir="")
    assert res == {"FINISHED"}, err
    mean_rel, worst = _radiance_vs_cycles(tmp_path, "collection_instance")
    assert mean_rel < MEAN_TOL and worst < BLOCK_TOL
    from path_warp_gradient.blender import images
    total = images.get_image("grad_total")

    def at(x):
        inst.location.x = x
    ref = bu.cycles_central_difference(at, 1.65, 0.025, str(tmp_path / "fd"), spp=2048)
    rel = bu.block_rel(total, ref)
    print(f"[total vs cycles fd] collection instance: rel L2 of 8x8 blocks {rel:.4f}")
    bu.record("total_vs_cycles", "collection_instance", {"total": rel})
    assert rel < 0.08


def test_the_active_view_layer_is_exported_and_the_others_are_untouched():
    sc = bu.reset_scene((32, 24))
    bu.add_plane("Floor", 8, bu.diffuse_material("floor"))
    col = bpy.data.collections.new("OnlyInFirst")
    sc.collection.children.link(col)
    ob = bu.add_cube("Box", 1.0, bu.diffuse_material("m"), (0, 0, 0.5))
    sc.collection.objects.unlink(ob)
    col.objects.link(ob)
    bu.add_camera()
    bu.add_point_light()
    first = bpy.context.view_layer
    second = sc.view_layers.new("Second")
    second.layer_collection.children["OnlyInFirst"].exclude = True
    second.use = False                                   # disabled for renders, still exportable
    scene, _ = bu.export(parameter="FRAME", p0=1.0, fd_step=0.5)
    assert bu.mesh_names(scene) == ["Box", "Floor"]
    with bpy.context.temp_override(view_layer=second):
        assert bpy.context.view_layer == second
        scene, _ = bu.export(parameter="FRAME", p0=1.0, fd_step=0.5)
    assert bu.mesh_names(scene) == ["Floor"]             # the active layer, though not rendered
    assert (first.use, second.use) == (True, False)
    assert second.layer_collection.children["OnlyInFirst"].exclude


def test_render_depsgraph_costs_no_more_than_the_evaluations(tmp_path):
    """The render pipeline around the export costs milliseconds; evaluations dominate."""
    import time
    sc, mover = _hidden_scene()
    t = time.perf_counter()
    bu.export(parameter="FRAME", p0=1.0, fd_step=0.5)
    whole = time.perf_counter() - t
    bu.load_addon()
    from path_warp_gradient.operators import render_depsgraph
    t = time.perf_counter()
    render_depsgraph.evaluate(bpy.context, lambda ev: None)
    empty = time.perf_counter() - t
    print(f"\n[render depsgraph] a run's render call with no evaluation {1e3 * empty:.1f} ms; "
          f"a whole export (7 evaluations) {1e3 * whole:.1f} ms")
    bu.record("render_depsgraph", "overhead", {"empty_call_ms": 1e3 * empty, "export_ms": 1e3 * whole})
    assert empty < 0.25 * whole + 0.05
