"""Scenes set up the way users set them up, not the way the tests built them, through the real
bpy module and the real operator: surfaces sunk into each other, a mesh left in Edit Mode, a
world with an output per render engine, an area light used as a Portal, the world's Ray
Visibility and Film Exposure, objects without a material, NLA strips, lattices, camera markers,
and particle or geometry-nodes instances whose number changes with ``p``.

Each case is something an exploratory run found wrong on the add-on (the figure it showed is in
the test's docstring): what Cycles renders is what the radiance must be (tent-filtered 4× Cycles
reference, ``blender_util.render_cycles_tent``, compared on the mean and on 8×8-block sums), what
the core cannot honour is a warning, the user's scene is as it was after the run, and a refused
run says what changed and what to do.
"""
import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402

RES = (32, 24)
OUR_SPP = 32
CYCLES_SPP = 256
MEAN_TOL = 0.01
BLOCK_TOL = 0.05


def base_scene(light=True):
    """A diffuse floor, a unit cube resting on it, the camera and (``light``) a point light."""
    sc = bu.reset_scene(RES)
    bu.add_plane("Floor", 8.0, bu.diffuse_material("FloorMat", (0.7, 0.7, 0.7)))
    bu.add_cube("Cube", 1.0, bu.diffuse_material("CubeMat", (0.3, 0.5, 0.8)), (0, 0, 0.5))
    bu.add_camera((0.0, -6.0, 3.5), (0, 0, 0.4), lens=35)
    if light:
        bu.add_point_light((1.5, -1.5, 3.0), 800.0)
    return sc


def run(tmp_path, estimators=("INTERIOR",), spp=OUR_SPP, **settings):
    """The operator on the scene as it is (:func:`blender_util.run_and_read`)."""
    return bu.run_and_read(tmp_path, estimators, spp, **settings)


def cycles(tmp_path, name="cycles"):
    return bu.render_cycles_tent(str(tmp_path / f"{name}.exr"), spp=CYCLES_SPP)


def against_cycles(tmp_path, imgs, tag):
    mean_rel, worst = bu.compare(imgs["radiance"], cycles(tmp_path))
    print(f"\n[{tag}] radiance vs Cycles: mean {mean_rel:.4f}, worst 8x8 block {worst:.4f}")
    return mean_rel, worst


# ------------------------------------------------------------------ (1) surfaces crossing
def test_moving_surfaces_that_pass_through_each_other_have_their_crossing_curve_in_the_boundary(tmp_path):
    """A cube sunk 0.2 into the floor and moving up: the curve where the two surfaces cross
    moves with ``p`` and lies on no mesh edge.  Before, ``grad_boundary`` missed it: grad_total
    was 0.45 off grad_fd in 8×8-block L2 at 64 spp (0.05 with the cube clear of the floor: the
    noise).  Now the curve is sampled (``core.crossings``, ``boundary.add_crossings``): 0.075,
    about as close to grad_fd sunk as clear; the pair is named among what is covered, and
    nothing is warned about (no bounce traced)."""
    base_scene()
    cube = bpy.data.objects["Cube"]
    rel, found = {}, {}
    for label, z in (("sunk", 0.3), ("clear", 1.0)):
        cube.location.z = z
        res, err, report, imgs = run(tmp_path / label, ("FD", "TOTAL"), spp=64, parameter="PROPERTY",
                                     target=cube, data_path="location", array_index=2, p0=z, fd_step=0.05,
                                     sample_split="SPP")
        assert res == {"FINISHED"}, err
        cov = report["boundary"]["coverage"]
        warned = [w for w in report["warnings"] if "pass through each other" in w]
        found[label] = (any("'Cube' and 'Floor'" in c for c in cov["covered"]), bool(warned))
        rel[label] = bu.block_rel(imgs["grad_total"], imgs["grad_fd"])
        print(f"\n[crossing, {label}] grad_total vs grad_fd block L2 {rel[label]:.3f}; covered, warned {found[label]}"
              f"; crossing samples {report['boundary'].get('crossing_samples')}")
    assert found == {"sunk": (True, False), "clear": (False, False)}, found
    assert rel["sunk"] < 1.5 * rel["clear"] + 0.03, rel


# ------------------------------------------------------------------ (2) Edit Mode
def test_a_mesh_in_edit_mode_is_exported_with_its_unsaved_edits(tmp_path):
    """The cube left in Edit Mode with its top raised 0.4 (not yet flushed to the mesh): before,
    the exporter read its edit-mesh wrapper as empty and dropped it silently (1 mesh and 2
    triangles exported of 2 and 14, radiance 82 % off Cycles in the worst 8×8 block, every
    gradient w.r.t. the cube 0).
    Now it is exported as Cycles renders it, and the object stays in Edit Mode."""
    import bmesh
    base_scene()
    ob = bpy.data.objects["Cube"]
    bpy.context.view_layer.objects.active = ob
    ob.select_set(True)
    bpy.ops.object.mode_set(mode="EDIT")
    bm = bmesh.from_edit_mesh(ob.data)
    for v in bm.verts:
        if v.co.z > 0:
            v.co.z += 0.4
    bmesh.update_edit_mesh(ob.data)
    res, err, report, imgs = run(tmp_path, parameter="PROPERTY", target=ob, data_path="location",
                                 array_index=0, p0=0.0, fd_step=0.05)
    assert res == {"FINISHED"}, err
    assert ob.mode == "EDIT"
    assert (report["scene"]["meshes"], report["scene"]["triangles"]) == (2, 14), report["scene"]
    assert np.abs(imgs["grad_interior"]).max() > 0
    mean_rel, worst = against_cycles(tmp_path, imgs, "edit mode")
    assert mean_rel < MEAN_TOL and worst < BLOCK_TOL, (mean_rel, worst)


# ------------------------------------------------------------------ (3) the world's output node
def test_the_world_output_is_the_one_cycles_uses_not_the_active_eevee_one(tmp_path):
    """Two World Output nodes: one targeted at Cycles (black world), the active one at EEVEE
    (grey 0.5).  Before, the active output was taken whatever its target: the radiance was 79 %
    brighter than Cycles' on the mean (171 % in the worst block).  Now Cycles' rule picks the
    Cycles output."""
    sc = base_scene()
    wn = sc.world.node_tree
    cycles_out = next(n for n in wn.nodes if n.bl_idname == "ShaderNodeOutputWorld")
    grey = wn.nodes.new("ShaderNodeBackground")
    grey.inputs["Color"].default_value = (0.5, 0.5, 0.5, 1.0)
    eevee_out = wn.nodes.new("ShaderNodeOutputWorld")
    wn.links.new(grey.outputs[0], eevee_out.inputs["Surface"])
    cycles_out.target, eevee_out.target = "CYCLES", "EEVEE"
    eevee_out.is_active_output = True
    res, err, report, imgs = run(tmp_path)
    assert res == {"FINISHED"}, err
    mean_rel, worst = against_cycles(tmp_path, imgs, "world outputs")
    assert mean_rel < MEAN_TOL and worst < BLOCK_TOL, (mean_rel, worst)


# ------------------------------------------------------------------ (4) portals
def test_an_area_light_set_as_a_portal_emits_nothing(tmp_path):
    """An area light of 600 W with Cycles' Portal option on, in a sunlit scene: before, it was
    exported as an ordinary emitting area light (radiance 335 % over Cycles' on the mean, no
    warning).  In Cycles a portal only guides the world's sampling: it is left out, and the
    report says why."""
    base_scene(light=False)
    bu.add_sun((0.5, 0.3, 0.0), 3.0)
    li = bpy.data.lights.new("Portal", "AREA")
    li.energy, li.size = 600.0, 1.0
    li.cycles.is_portal = True
    ob = bpy.data.objects.new("Portal", li)
    bpy.context.scene.collection.objects.link(ob)
    ob.location, ob.rotation_euler = (1.5, -1.5, 3.0), (0.4, 0.3, 0.2)
    res, err, report, imgs = run(tmp_path)
    assert res == {"FINISHED"}, err
    assert report["scene"]["area_lights"] == 0, report["scene"]
    left = {x["name"]: x["reason"] for x in report["exporter"]["left_out"]}
    assert "Portal" in left.get("Portal", ""), left
    mean_rel, worst = against_cycles(tmp_path, imgs, "portal")
    assert mean_rel < MEAN_TOL and worst < BLOCK_TOL, (mean_rel, worst)


# ------------------------------------------------------------------ (5) the world's ray visibility
@pytest.mark.parametrize("setting", ["diffuse", "glossy"])
def test_world_ray_visibility_not_modelled_is_warned_about(tmp_path, setting):
    """The world's Ray Visibility > Diffuse or Glossy off changes Cycles' image, and the core
    does not model it: before, it was ignored without a word (radiance 30 % off Cycles on the
    mean with Diffuse off, with a blue world of 0.3, 0.4, 0.6).  Now it is a warning naming the
    setting."""
    sc = base_scene()
    sc.world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.3, 0.4, 0.6, 1.0)
    setattr(sc.world.cycles_visibility, setting, False)
    res, err, report, imgs = run(tmp_path, spp=4)
    assert res == {"FINISHED"}, err
    needle = f"Ray Visibility > {setting.capitalize()} is off"
    assert any(needle in w for w in report["warnings"]), report["warnings"]


def test_a_world_hidden_from_camera_rays_is_black_behind_the_scene_and_still_lights_it(tmp_path):
    """The world's Ray Visibility > Camera off, a blue world (0.3, 0.4, 0.6) seen past the floor
    and lighting it: Cycles shows black where camera rays miss and keeps the world's light on
    the floor and the cube.  Before, the core showed the world there (warned about since the
    last exploratory run): radiance 22 % off Cycles on the mean, 10 % in the worst 8×8 block.
    Now the sky pixels are 0, the
    floor still gets the world's light, the radiance matches Cycles (0.03 % / 0.16 %, mean /
    worst block), and with the camera turning as p, grad_total (whose boundary term sees black
    past the floor's edge) is within 3 % of grad_fd."""
    sc = base_scene()
    sc.world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.3, 0.4, 0.6, 1.0)
    sc.world.cycles_visibility.camera = False
    res, err, report, imgs = run(tmp_path, ("FD", "TOTAL"), spp=OUR_SPP, parameter="PROPERTY",
                                 target=bpy.data.objects["Camera"], data_path="rotation_euler",
                                 array_index=2, p0=0.0, fd_step=0.01)
    assert res == {"FINISHED"}, err
    assert not [w for w in report["warnings"] if "Ray Visibility" in w], report["warnings"]
    mean_rel, worst = against_cycles(tmp_path, imgs, "world hidden from the camera")
    rad = imgs["radiance"]
    sky = rad[0].sum(axis=1) == 0                      # the top row looks past the floor
    print(f"[world camera off] black top-row pixels {int(sky.sum())} of {len(sky)}; "
          f"grad_total vs grad_fd, 8x8-block L2 {bu.block_rel(imgs['grad_total'], imgs['grad_fd']):.3f}")
    assert sky.sum() >= len(sky) // 2, rad[0]
    assert mean_rel < MEAN_TOL and worst < BLOCK_TOL, (mean_rel, worst)
    # the camera turns: the floor's far edge moves against black, in the boundary term too
    assert bu.block_rel(imgs["grad_total"], imgs["grad_fd"]) < 0.1
    # the world still lights the floor: brighter than without it
    sc.world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    res, err, _, dark = run(tmp_path / "dark", spp=OUR_SPP)
    assert res == {"FINISHED"}, err
    assert rad.mean() > 1.05 * dark["radiance"].mean(), (rad.mean(), dark["radiance"].mean())


# ------------------------------------------------------------------ (5b) film exposure
def test_film_exposure_scales_the_radiance_and_every_gradient_as_in_cycles(tmp_path):
    """Cycles' Film > Exposure multiplies its image.  Before, it was only warned about: at
    exposure 2 the radiance was 50 % off Cycles on the mean (at 0.5: 100 % over), and every
    gradient was at exposure 1.  Now every emitter is exported × exposure: the radiance matches
    Cycles at 2 and at 0.5, and ``grad_fd`` / ``grad_interior`` at 2 are twice those at 1 (the
    same seed: to rounding)."""
    sc = base_scene()
    sc.world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.3, 0.4, 0.6, 1.0)
    cube = bpy.data.objects["Cube"]
    got = {}
    for fe in (1.0, 2.0, 0.5):
        sc.cycles.film_exposure = fe
        res, err, report, imgs = run(tmp_path / str(fe), ("FD", "INTERIOR"), spp=16, parameter="PROPERTY",
                                     target=cube, data_path="location", array_index=0, p0=0.0, fd_step=0.05)
        assert res == {"FINISHED"}, err
        assert not [w for w in report["warnings"] if "Exposure" in w], report["warnings"]
        got[fe] = imgs
        if fe != 1.0:
            mean_rel, worst = against_cycles(tmp_path, imgs, f"film exposure {fe:g}")
            assert mean_rel < MEAN_TOL and worst < BLOCK_TOL, (fe, mean_rel, worst)
    for name in ("radiance", "grad_fd", "grad_interior"):
        a, b = got[1.0][name], got[2.0][name]
        assert np.abs(a).max() > 0, name
        ratio = float(np.sum(b * a) / np.sum(a * a))
        print(f"\n[film exposure] {name}: exposure 2 / exposure 1 = {ratio:.6f}, "
              f"max |I2 - 2 I1| {np.abs(b - 2 * a).max():.2e} of {np.abs(a).max():.2e}")
        np.testing.assert_allclose(b, 2.0 * a, rtol=1e-4, atol=1e-5 * np.abs(a).max())


# ------------------------------------------------------------------ (6) no material
def test_no_material_and_an_empty_slot_render_as_blenders_default_surface(tmp_path):
    """A floor without material and a cube whose only slot is empty, lit from behind so their
    specular shows: Cycles renders Blender's default surface (a Principled BSDF at its
    defaults: roughness 0.5, IOR 1.5).  Before, both were diffuse grey 0.8 (radiance 3.6 % off
    Cycles' on the mean here, 14 % in the worst 8×8 block).  Now they are the default Principled
    (0.2 % and 5 %: the block figure is our 64 samples' noise on the highlights; 2 % at 1024)."""
    bu.reset_scene(RES)
    bu.add_plane("Floor", 8.0)
    cube = bu.add_cube("Cube", 1.0, None, (0, 0, 0.5))
    cube.data.materials.append(None)
    bu.add_camera((0.0, -6.0, 3.5), (0, 0, 0.4), lens=35)
    bu.add_point_light((0.0, 5.0, 2.5), 3000.0)
    bu.add_point_light((2.5, -2.0, 3.0), 300.0, name="Fill")
    res, err, report, imgs = run(tmp_path, spp=64)
    assert res == {"FINISHED"}, err
    mean_rel, worst = against_cycles(tmp_path, imgs, "no material")
    assert mean_rel < MEAN_TOL and worst < 0.09, (mean_rel, worst)


# ------------------------------------------------------------------ (7) NLA, lattices
def test_hand_edits_of_nla_animated_properties_and_of_a_keyed_lattice_are_restored(tmp_path):
    """The run changes frames, which overwrites every animated property.  The snapshot put back
    the active action's properties of objects, meshes, lights, ... only: a hand edit (not keyed)
    of a location animated through an NLA strip came back 0.156 instead of the user's −0.7, and
    one of a keyed lattice point 0.562 instead of 2.0.  Now both are as the user left them."""
    sc = base_scene()
    ob = bpy.data.objects["Cube"]
    ob.keyframe_insert("location", frame=1)
    ob.location.x = 1.5
    ob.keyframe_insert("location", frame=11)
    ad = ob.animation_data
    act = ad.action
    ad.nla_tracks.new().strips.new("push", 1, act)      # "Push Down" to the NLA
    ad.action = None
    lat = bpy.data.lattices.new("Lat")
    lo = bpy.data.objects.new("Lat", lat)
    sc.collection.objects.link(lo)
    lo.location, lo.scale = (0, 0, 0.5), (1.2, 1.2, 1.2)
    ob.modifiers.new("L", "LATTICE").object = lo
    pt = lat.points[-1]
    pt.keyframe_insert("co_deform", frame=1)
    pt.co_deform.z += 0.6
    pt.keyframe_insert("co_deform", frame=11)
    sc.frame_set(3)
    ob.location.x = -0.7                                   # hand edits at frame 3
    pt.co_deform.z = 2.0
    res, err, report, imgs = run(tmp_path, spp=4, p0=5.0)
    assert res == {"FINISHED"}, err
    got = (ob.location.x, lat.points[-1].co_deform.z, sc.frame_current)
    print(f"\n[nla, lattice] after the run: location.x {got[0]:.4f}, co_deform.z {got[1]:.4f}")
    assert got == (pytest.approx(-0.7, abs=1e-6), pytest.approx(2.0, abs=1e-6), 3), got


# ------------------------------------------------------------------ (8) camera markers
def test_the_scene_camera_the_user_chose_is_restored_after_camera_markers(tmp_path):
    """A timeline marker at frame 5 bound to a second camera, the user's camera picked by hand
    at frame 1: the run's frame changes switch ``scene.camera`` at the marker, and before the
    run left 'Cam2' as the scene camera.  Now the user's 'Camera' is back."""
    sc = base_scene()
    user_cam = bpy.data.objects["Camera"]
    cam2 = bu.add_camera((3, -5, 3), (0, 0, 0.3))
    cam2.name = "Cam2"
    sc.timeline_markers.new("M", frame=5).camera = cam2
    sc.camera = user_cam
    res, err, report, imgs = run(tmp_path, spp=4, p0=6.0, fd_step=0.5)
    assert res == {"FINISHED"}, err
    assert sc.camera.name == "Camera", sc.camera.name


# ------------------------------------------------------------------ (9) lights appearing
def test_lights_appearing_within_the_steps_are_named_with_the_remedy(tmp_path):
    """Five point lights instanced by a particle system whose particles are born at frame 1,
    p0 = 1: the run must be refused (no velocity for a light that does not exist a step
    before).  Before, it said "the set of points changes between p = 1 and p = 0.96875" (the
    internal table's name, no light, no remedy).  Now it names the lights, says they vanish at
    the step before, and what to do; and p0 = 5 runs."""
    sc = base_scene()
    src = bpy.data.collections.new("LS")
    sc.collection.children.link(src)
    li = bpy.data.lights.new("PL", "POINT")
    li.energy = 50.0
    lo = bpy.data.objects.new("PL", li)
    src.objects.link(lo)
    bpy.context.view_layer.layer_collection.children["LS"].exclude = True
    em = bu.add_plane("Emitter", 2.0, None, (0, 0, 2.0))
    ps = em.modifiers.new("P", "PARTICLE_SYSTEM").particle_system
    ps.settings.count = 5
    ps.settings.frame_start = ps.settings.frame_end = 1
    ps.settings.render_type, ps.settings.instance_object = "OBJECT", lo
    ps.settings.physics_type = "NO"
    em.show_instancer_for_render = False
    res, err, report, imgs = run(tmp_path / "p1", spp=4, p0=1.0, fd_step=0.5)
    print(f"\n[lights appear] {err.strip()}")
    assert res == {"CANCELLED"}
    assert "the set of point lights changes" in err, err
    assert "'PL (instance 0,0 of Emitter)'" in err and "vanish at p = 0.96875" in err, err
    assert "choose a p0" in err, err
    res, err, report, imgs = run(tmp_path / "p5", spp=4, p0=5.0, fd_step=0.5)
    assert res == {"FINISHED"}, err


# ------------------------------------------------------------------ (10) instances appearing
def test_a_geometry_nodes_instance_appearing_is_named_as_an_instance(tmp_path):
    """Geometry-nodes instances whose count is the scene's frame (Mesh Line of Count = Frame,
    Instance on Points), p0 = 6: the 6th instance does not exist at the step before.  Before,
    the message said "object 'Cube' appears at p = 6 but not at p = 5.96875: the scene's
    topology changes with p" — the object 'Cube' exists at both.  Now it names the instance,
    the cause and the remedy."""
    base_scene()
    cube = bpy.data.objects["Cube"]
    cube.location.z = 1.0
    ng = bpy.data.node_groups.new("GN", "GeometryNodeTree")
    ng.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    ng.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    gi, go = ng.nodes.new("NodeGroupInput"), ng.nodes.new("NodeGroupOutput")
    t = ng.nodes.new("GeometryNodeInputSceneTime")
    line = ng.nodes.new("GeometryNodeMeshLine")
    iop = ng.nodes.new("GeometryNodeInstanceOnPoints")
    box = ng.nodes.new("GeometryNodeMeshCube")
    box.inputs["Size"].default_value = (0.2, 0.2, 0.2)
    join = ng.nodes.new("GeometryNodeJoinGeometry")
    ng.links.new(t.outputs["Frame"], line.inputs["Count"])
    ng.links.new(line.outputs[0], iop.inputs["Points"])
    ng.links.new(box.outputs[0], iop.inputs["Instance"])
    ng.links.new(iop.outputs[0], join.inputs[0])
    ng.links.new(gi.outputs[0], join.inputs[0])
    ng.links.new(join.outputs[0], go.inputs[0])
    cube.modifiers.new("GN", "NODES").node_group = ng
    res, err, report, imgs = run(tmp_path, spp=4, p0=6.0, fd_step=0.25)
    print(f"\n[instance appears] {err.strip()}")
    assert res == {"CANCELLED"}
    assert "'Cube' (instance Cube/0,5) appears at p = 6 but not at p = 5.96875" in err, err
    assert "geometry-nodes or particle instances" in err and "choose a p0" in err, err


def test_an_int_property_as_p_is_refused_with_an_int(tmp_path):
    """The object's Pass Index (an int) as the parameter: refused, and before the message read
    "is a int property"; now "is an int property"."""
    base_scene()
    res, err, report, imgs = run(tmp_path, spp=4, parameter="PROPERTY", target=bpy.data.objects["Cube"],
                                 data_path="pass_index", p0=0.0, fd_step=1.0)
    assert res == {"CANCELLED"}
    assert "object 'Cube' pass_index is an int property; p must be a float property" in err, err
