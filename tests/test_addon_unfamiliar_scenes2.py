"""More scenes set up the way users set them up (the third exploratory round), through the real
bpy module and the real operator: a render size percentage whose float product rounds down,
Film > Transparent, and custom split normals on faces marked flat.

Each test fails on the code before its fix (the figure it showed is in its docstring); the
radiance is compared with a tent-filtered 4× Cycles reference
(``blender_util.render_cycles_tent``) on the mean and on 8×8-block sums.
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


def base_scene(world=(0.0, 0.0, 0.0)):
    sc = bu.reset_scene(RES)
    sc.world.node_tree.nodes["Background"].inputs["Color"].default_value = (*world, 1.0)
    bu.add_plane("Floor", 8.0, bu.diffuse_material("FloorMat", (0.7, 0.7, 0.7)))
    bu.add_cube("Cube", 1.0, bu.diffuse_material("CubeMat", (0.3, 0.5, 0.8)), (0, 0, 0.5))
    bu.add_camera((0.0, -6.0, 3.5), (0, 0, 0.4), lens=35)
    bu.add_point_light((1.5, -1.5, 3.0), 800.0)
    return sc


def run(tmp_path, estimators=("INTERIOR",), spp=OUR_SPP, **settings):
    """The operator on the scene as it is (:func:`blender_util.run_and_read`)."""
    return bu.run_and_read(tmp_path, estimators, spp, **settings)


def test_the_render_size_percentage_gives_blenders_integer_size(tmp_path):
    """100 × 100 px at 29 %: Blender renders 29 × 29 px (integer ``x * pct // 100``).  Before,
    the exporter took ``int(100 * 0.29)`` = ``int(28.999…)`` = 28: a 28 × 28 image whose pixels
    are not Cycles' (every pixel 3.5 % larger, the grid shifted)."""
    sc = base_scene()
    sc.render.resolution_x, sc.render.resolution_y, sc.render.resolution_percentage = 100, 100, 29
    res, err, report, imgs = run(tmp_path, spp=1)
    assert res == {"FINISHED"}, err
    assert imgs["radiance"].shape[:2] == (29, 29), imgs["radiance"].shape
    assert sc.render.resolution_percentage == 29


def test_film_transparent_leaves_the_background_black_as_cycles(tmp_path):
    """Film > Transparent with a blue world (0.3, 0.4, 0.6): Cycles' colour is 0 where camera
    rays miss (alpha 0, premultiplied) and the world still lights the scene.  Before, the core
    showed the world there, without a word: radiance 22 % over Cycles on the mean (0.824
    against 0.677 here).  Now the sky is black and the radiance is Cycles'."""
    sc = base_scene(world=(0.3, 0.4, 0.6))
    sc.render.film_transparent = True
    res, err, report, imgs = run(tmp_path)
    assert res == {"FINISHED"}, err
    assert sc.render.film_transparent
    ref = bu.render_cycles_tent(str(tmp_path / "cycles.exr"), spp=CYCLES_SPP, film_transparent=True)
    mean_rel, worst = bu.compare(imgs["radiance"], ref)
    print(f"\n[film transparent] radiance vs Cycles: mean {mean_rel:.4f}, worst 8x8 block {worst:.4f}")
    assert imgs["radiance"][0].sum() == 0, imgs["radiance"][0]
    assert mean_rel < MEAN_TOL and worst < BLOCK_TOL, (mean_rel, worst)


def test_custom_normals_on_faces_marked_flat_shade_as_in_cycles(tmp_path):
    """A low-poly UV sphere left shaded flat, given custom split normals (all tilted towards
    the camera): Blender puts them on the flat faces' corners and Cycles shades by them.
    Before, the exporter took the faces' flat flag and the core shaded by the face normal:
    radiance 4.0 % off Cycles on the mean, 21 % in the worst 8×8 block.  Now such faces are
    smooth for the core (0.08 % / 0.6 %); a flat face without custom normals stays flat."""
    import mathutils
    base_scene()
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.6, location=(1.2, -0.5, 0.6), segments=12, ring_count=6)
    s = bpy.context.active_object
    s.data.materials.append(bu.diffuse_material("S", (0.8, 0.8, 0.8)))
    assert not any(p.use_smooth for p in s.data.polygons)
    n = tuple(mathutils.Vector((0.3, -1.0, 0.5)).normalized())
    s.data.normals_split_custom_set([n] * len(s.data.loops))
    res, err, report, imgs = run(tmp_path)
    assert res == {"FINISHED"}, err
    ref = bu.render_cycles_tent(str(tmp_path / "cycles.exr"), spp=CYCLES_SPP)
    mean_rel, worst = bu.compare(imgs["radiance"], ref)
    print(f"\n[custom normals, flat faces] radiance vs Cycles: mean {mean_rel:.4f}, worst 8x8 block {worst:.4f}")
    assert mean_rel < MEAN_TOL and worst < BLOCK_TOL, (mean_rel, worst)


def test_the_camera_sensor_and_shift_as_p_have_their_gradients(tmp_path):
    """The camera's Sensor Width as the parameter (a zoom, like the lens): before, only the
    lens's rate reached the core, so every estimator but fd was exactly 0 (grad_total 100 % off
    grad_fd in 8×8-block L2), in silence.  Now the sensor's rate enters as the lens rate it is
    equivalent to (pixel size = sensor / (lens · viewfac)): 4.5 % of fd at 32 spp, as for the
    lens itself.  Shift X as p was the same silent 0 (then warned about); now its rate moves the
    principal point (``core.camera``), and grad_total is as close to fd as the sensor's; a pixel
    aspect that changes with p, which the core holds constant, is warned about by name."""
    base_scene()
    cam = bpy.data.objects["Camera"]
    rel = {}
    for name, path, p0, h in (("sensor", "data.sensor_width", 36.0, 1.0), ("shift", "data.shift_x", 0.0, 0.02)):
        res, err, report, imgs = run(tmp_path / name, ("FD", "TOTAL"), parameter="PROPERTY", target=cam,
                                     data_path=path, p0=p0, fd_step=h)
        assert res == {"FINISHED"}, err
        rel[name] = bu.block_rel(imgs["grad_total"], imgs["grad_fd"])
        print(f"\n[{name}] grad_total vs grad_fd, 8x8-block L2 {rel[name]:.3f}")
        assert np.abs(imgs["grad_fd"]).max() > 0
        assert not any("holds it constant" in w for w in report["warnings"]), report["warnings"]
    assert rel["sensor"] < 0.15 and rel["shift"] < 0.15, rel
    assert cam.data.sensor_width == 36.0 and cam.data.shift_x == 0.0
    res, err, report, imgs = run(tmp_path / "aspect", ("FD", "TOTAL"), spp=4, parameter="PROPERTY", target=None,
                                 data_path="render.pixel_aspect_y", p0=1.5, fd_step=0.02)
    assert res == {"FINISHED"}, err
    assert any("camera 'Camera': pixel_aspect_y" in w and "holds it constant" in w for w in report["warnings"]), \
        report["warnings"]


def _saved_image(path, float_buffer=False):
    """An 8×8 image saved at ``path`` and loaded back (so it has a file to lose)."""
    img = bpy.data.images.new("tmp", 8, 8, float_buffer=float_buffer)
    img.filepath_raw = str(path)
    img.file_format = "OPEN_EXR" if float_buffer else "PNG"
    img.save()
    bpy.data.images.remove(img)
    return bpy.data.images.load(str(path))


def test_an_image_texture_whose_file_is_missing_is_cycles_magenta(tmp_path):
    """A Principled floor whose Base Color image's file has gone (moved on disk, not packed):
    Cycles renders it in its missing-texture magenta (1, 0, 1).  Before, the base colour's
    unlinked value was used (radiance 18 % off Cycles on the mean), with a second warning
    calling the Image Texture node not modelled.  Now it is magenta, as in Cycles, and one
    warning names the image and the file."""
    base_scene()
    img = _saved_image(tmp_path / "t.png")
    m = bpy.data.materials.new("TexMat")
    t = m.node_tree.nodes.new("ShaderNodeTexImage")
    t.image = img
    m.node_tree.links.new(t.outputs["Color"], m.node_tree.nodes["Principled BSDF"].inputs["Base Color"])
    floor = bpy.data.objects["Floor"]
    floor.data.uv_layers.new()
    floor.data.materials[0] = m
    img.filepath = str(tmp_path / "gone.png")
    img.reload()
    res, err, report, imgs = run(tmp_path)
    assert res == {"FINISHED"}, err
    warned = [w for w in report["warnings"] if "'t.png'" in w or "Image Texture" in w]
    assert len(warned) == 1 and "gone.png" in warned[0] and "magenta" in warned[0], report["warnings"]
    ref = bu.render_cycles_tent(str(tmp_path / "cycles.exr"), spp=CYCLES_SPP)
    mean_rel, worst = bu.compare(imgs["radiance"], ref)
    print(f"\n[missing texture] radiance vs Cycles: mean {mean_rel:.4f}, worst 8x8 block {worst:.4f}")
    assert mean_rel < MEAN_TOL and worst < BLOCK_TOL, (mean_rel, worst)


def test_a_world_environment_whose_file_is_missing_is_cycles_magenta(tmp_path):
    """The world an Environment Texture (strength 0.5) whose EXR has gone: Cycles' world is
    magenta × 0.5, seen and lighting the scene.  Before, the world was black (radiance 35 % off
    Cycles on the mean, 99 % in the worst 8×8 block), warned as black."""
    sc = base_scene()
    wn = sc.world.node_tree
    env = wn.nodes.new("ShaderNodeTexEnvironment")
    env.image = _saved_image(tmp_path / "env.exr", float_buffer=True)
    wn.links.new(env.outputs["Color"], wn.nodes["Background"].inputs["Color"])
    wn.nodes["Background"].inputs["Strength"].default_value = 0.5
    env.image.filepath = str(tmp_path / "gone.exr")
    env.image.reload()
    res, err, report, imgs = run(tmp_path)
    assert res == {"FINISHED"}, err
    assert any("magenta" in w for w in report["warnings"]), report["warnings"]
    ref = bu.render_cycles_tent(str(tmp_path / "cycles.exr"), spp=CYCLES_SPP)
    mean_rel, worst = bu.compare(imgs["radiance"], ref)
    print(f"\n[missing environment] radiance vs Cycles: mean {mean_rel:.4f}, worst 8x8 block {worst:.4f}")
    assert mean_rel < MEAN_TOL and worst < BLOCK_TOL, (mean_rel, worst)


def _shader_group(name, build):
    """A shader node group with one Shader output, its inside made by ``build(ng, group_in)``
    (returns the shader output socket)."""
    ng = bpy.data.node_groups.new(name, "ShaderNodeTree")
    ng.interface.new_socket("Shader", in_out="OUTPUT", socket_type="NodeSocketShader")
    gi, go = ng.nodes.new("NodeGroupInput"), ng.nodes.new("NodeGroupOutput")
    ng.links.new(build(ng, gi), go.inputs[0])
    return ng


def _keyed(socket, at_1, at_11):
    """Key a socket's value ``at_1`` at frame 1 and ``at_11`` at frame 11."""
    for frame, v in ((1, at_1), (11, at_11)):
        socket.default_value = v
        socket.keyframe_insert("default_value", frame=frame)


def _keyed_at_frame_5(tmp_path):
    """FD and INTERIOR at frame 5 (a keyframed value as p): ``(report, images, mean and worst-block
    radiance difference against Cycles, grad_interior against grad_fd in 8×8-block L2)``."""
    bpy.context.scene.frame_set(5)
    res, err, report, imgs = run(tmp_path, ("FD", "INTERIOR"), p0=5.0, fd_step=0.5)
    assert res == {"FINISHED"}, err
    ref = bu.render_cycles_tent(str(tmp_path / "cycles.exr"), spp=CYCLES_SPP)
    mean_rel, worst = bu.compare(imgs["radiance"], ref)
    return report, imgs, mean_rel, worst, bu.block_rel(imgs["grad_interior"], imgs["grad_fd"])


def test_a_shader_node_group_is_read_as_cycles_expands_it(tmp_path):
    """Materials built of shader node groups (as asset libraries make them): the cube's surface
    a group holding a Principled BSDF whose Base Color is the group's input (set on the group
    node) mixed with an Emission whose Strength is keyed, and a floor whose group holds a
    Diffuse BSDF.  Before, a group was "not modelled; rendered as diffuse grey 0.8": radiance
    17 % off Cycles on the mean here, 23 % in the worst 8×8 block, and the keyed strength
    inside had no gradient in any estimator (grad_fd 0 too).  Now the group is expanded as
    Cycles does: 0.02 % / 0.6 %, and grad_interior is grad_fd to 0.4 % (8×8-block L2)."""
    base_scene()

    def cube_inside(ng, gi):
        ng.interface.new_socket("Base", in_out="INPUT", socket_type="NodeSocketColor")
        pr = ng.nodes.new("ShaderNodeBsdfPrincipled")
        pr.inputs["Roughness"].default_value = 0.35
        ng.links.new(gi.outputs["Base"], pr.inputs["Base Color"])
        em = ng.nodes.new("ShaderNodeEmission")
        em.inputs["Color"].default_value = (1.0, 0.5, 0.2, 1.0)
        _keyed(em.inputs["Strength"], 0.5, 2.5)
        add = ng.nodes.new("ShaderNodeAddShader")
        ng.links.new(pr.outputs[0], add.inputs[0])
        ng.links.new(em.outputs[0], add.inputs[1])
        return add.outputs[0]

    def floor_inside(ng, gi):
        d = ng.nodes.new("ShaderNodeBsdfDiffuse")
        d.inputs["Color"].default_value = (0.6, 0.65, 0.7, 1.0)
        return d.outputs[0]

    for ob_name, inside in (("Cube", cube_inside), ("Floor", floor_inside)):
        ng = _shader_group(f"{ob_name}Group", inside)
        m = bpy.data.materials.new(f"{ob_name}GroupMat")
        nt = m.node_tree
        for n in list(nt.nodes):
            nt.nodes.remove(n)
        out, g = nt.nodes.new("ShaderNodeOutputMaterial"), nt.nodes.new("ShaderNodeGroup")
        g.node_tree = ng
        if ob_name == "Cube":
            g.inputs["Base"].default_value = (0.2, 0.6, 0.3, 1.0)
        nt.links.new(g.outputs[0], out.inputs["Surface"])
        bpy.data.objects[ob_name].data.materials[0] = m
    report, imgs, mean_rel, worst, rel = _keyed_at_frame_5(tmp_path)
    print(f"\n[shader groups] radiance vs Cycles: mean {mean_rel:.4f}, worst 8x8 block {worst:.4f}; "
          f"grad_interior vs grad_fd 8x8-block L2 {rel:.4f}, max |grad_fd| {np.abs(imgs['grad_fd']).max():.3g}")
    assert not [w for w in report["warnings"] if "not modelled" in w], report["warnings"]
    assert mean_rel < MEAN_TOL and worst < BLOCK_TOL, (mean_rel, worst)
    assert np.abs(imgs["grad_fd"]).max() > 0
    assert rel < 0.05, rel


def test_a_lights_node_tree_emission_scales_it_as_in_cycles(tmp_path):
    """A point light with Use Nodes, its Emission shader of Color (1, 0.6, 0.3) and Strength
    keyed 0.3 → 0.9: Cycles multiplies the light by Color × Strength.  Before, light nodes were
    warned about and ignored: radiance 211 % over Cycles on the mean (3.1×), and the keyed
    strength had no gradient (grad_fd 0 too).  Now the factor is folded in: the radiance is
    Cycles' and grad_interior follows grad_fd."""
    base_scene()
    li = bpy.data.objects["Point"].data
    li.use_nodes = True
    em = next(n for n in li.node_tree.nodes if n.bl_idname == "ShaderNodeEmission")
    em.inputs["Color"].default_value = (1.0, 0.6, 0.3, 1.0)
    _keyed(em.inputs["Strength"], 0.3, 0.9)
    report, imgs, mean_rel, worst, rel = _keyed_at_frame_5(tmp_path)
    print(f"\n[light nodes] radiance vs Cycles: mean {mean_rel:.4f}, worst 8x8 block {worst:.4f}; "
          f"grad_interior vs grad_fd 8x8-block L2 {rel:.4f}")
    assert mean_rel < MEAN_TOL and worst < BLOCK_TOL, (mean_rel, worst)
    assert np.abs(imgs["grad_fd"]).max() > 0 and rel < 0.05, rel
    assert not [w for w in report["warnings"] if "light nodes" in w], report["warnings"]


def test_smooth_faces_with_every_edge_sharp_shade_as_cycles_does(tmp_path):
    """The cube shaded smooth with every edge marked sharp (Blender's normals domain is then
    FACE: its corner normals are the face normals, the viewport shows it flat).  Cycles 5.0
    shades such faces by the vertex normals: its image equals the smooth cube's without sharp
    edges, bit for bit (measured).  Before, the exporter took Blender's corner normals, so the
    cube was flat: radiance 15 % off Cycles in the worst 8×8 block (0.1 % on the mean).  Now
    0.00 % / 0.06 %."""
    base_scene()
    cube = bpy.data.objects["Cube"]
    for p in cube.data.polygons:
        p.use_smooth = True
    for e in cube.data.edges:
        e.use_edge_sharp = True
    cube.data.update()
    assert cube.data.normals_domain == "FACE"
    res, err, report, imgs = run(tmp_path, spp=64)
    assert res == {"FINISHED"}, err
    ref = bu.render_cycles_tent(str(tmp_path / "cycles.exr"), spp=1024)
    mean_rel, worst = bu.compare(imgs["radiance"], ref)
    print(f"\n[smooth, every edge sharp] radiance vs Cycles: mean {mean_rel:.4f}, worst 8x8 block {worst:.4f}")
    assert mean_rel < MEAN_TOL and worst < 0.02, (mean_rel, worst)


def test_a_node_not_modelled_is_named_once(tmp_path):
    """Base Color linked straight to an Object Info node (not modelled): before, the warning
    read "linked to 'Object Info' (ShaderNodeObjectInfo), fed by 'Object Info'
    (ShaderNodeObjectInfo)" — the same node twice (two Python wrappers of one node compared by
    identity).  Now it is named once."""
    base_scene()
    m = bpy.data.materials.new("OI")
    nt = m.node_tree
    oi = nt.nodes.new("ShaderNodeObjectInfo")
    nt.links.new(oi.outputs["Color"], nt.nodes["Principled BSDF"].inputs["Base Color"])
    bpy.data.objects["Cube"].data.materials[0] = m
    res, err, report, imgs = run(tmp_path, spp=1)
    assert res == {"FINISHED"}, err
    w = [x for x in report["warnings"] if "Object Info" in x]
    assert len(w) == 1 and w[0].count("Object Info") == 1, w


def test_an_object_whose_render_visibility_is_keyed_at_p0_is_refused_with_that_cause(tmp_path):
    """The cube's Disable in Renders keyed on at frame 5, p0 = 5: refused (it vanishes within the
    steps).  Before, the message's only suggested cause was geometry-nodes or particle
    instances; now it names a keyed Disable in Renders too."""
    sc = base_scene()
    cube = bpy.data.objects["Cube"]
    cube.hide_render = False
    cube.keyframe_insert("hide_render", frame=1)
    cube.hide_render = True
    cube.keyframe_insert("hide_render", frame=5)
    sc.frame_set(3)
    res, err, report, imgs = run(tmp_path, spp=1, p0=5.0, fd_step=0.5)
    assert res == {"CANCELLED"}
    assert "object 'Cube' appears at p = 4.96875 but not at p = 5" in err, err
    assert "a keyed Disable in Renders" in err and "choose a p0" in err, err
    assert sc.frame_current == 3 and cube.hide_render is False


def test_hand_edits_of_keyed_custom_properties_are_restored(tmp_path):
    """Keyed custom properties (the cube's ``["k"]``, the scene's ``["s"]``, as drivers and
    rigs use them) edited by hand at frame 3 without keying: the run's frame changes overwrite
    them, and before the restore skipped every data path ending in ``]``: the cube's −5 came
    back 1.208 and the scene's −1 came back 1.04.  Now both are as the user left them."""
    sc = base_scene()
    cube = bpy.data.objects["Cube"]
    for idb, key, a, b in ((cube, "k", 1.0, 3.0), (sc, "s", 0.0, 10.0)):
        idb[key] = a
        idb.keyframe_insert(f'["{key}"]', frame=1)
        idb[key] = b
        idb.keyframe_insert(f'["{key}"]', frame=11)
    sc.frame_set(3)
    cube["k"], sc["s"] = -5.0, -1.0
    res, err, report, imgs = run(tmp_path, spp=1, p0=6.0, fd_step=0.5)
    assert res == {"FINISHED"}, err
    got = (cube["k"], sc["s"], sc.frame_current)
    print(f"\n[keyed custom properties] after the run: {got}")
    assert got == (pytest.approx(-5.0), pytest.approx(-1.0), 3), got


def test_a_simulated_mesh_at_a_whole_frame_is_named_as_simulated_with_the_remedy(tmp_path):
    """A cloth plane simulated over frames 1–5, p0 = 5: Blender steps a simulation on whole
    frames and reads it in between from its cache (nothing after the last simulated frame), so
    the cloth's motion jumps at p0.  Before, the warning asked about "constant keyframes, a
    switch or a driver step?" — none of which the scene has — and its gradients (grad_total
    44× grad_fd in 8×8-block L2) came with no cause.  Now the warning names the simulation and
    a p0 between simulated frames."""
    sc = base_scene()
    bpy.ops.mesh.primitive_plane_add(size=1.5, location=(1.2, -0.5, 1.5))
    pl = bpy.context.active_object
    s = pl.modifiers.new("Sub", "SUBSURF")
    s.levels = s.render_levels = 2
    pl.modifiers.new("Cloth", "CLOTH")
    for f in range(1, 6):
        sc.frame_set(f)
    res, err, report, imgs = run(tmp_path, spp=4, p0=5.0, fd_step=0.5)
    assert res == {"FINISHED"}, err
    w = [x for x in report["warnings"] if "Plane" in x and ("jumps" in x or "kink" in x)]
    assert w and "object 'Plane' is simulated (Cloth)" in w[0] and "e.g. 5.5" in w[0], report["warnings"]


@pytest.mark.parametrize("where", ["material", "world"])
def test_an_image_texture_node_without_an_image_is_cycles_magenta(tmp_path, where):
    """An Image Texture node on the floor's Base Color, or an Environment Texture on the world's
    Color (strength 0.5), left without an image: Cycles renders its missing-texture magenta.
    Before, the unlinked value was used (the floor: 18 % off Cycles on the mean, with a second
    warning calling the node not modelled; the world: its unlinked colour).  Now magenta."""
    sc = base_scene()
    if where == "material":
        m = bpy.data.materials.new("TexMat")
        t = m.node_tree.nodes.new("ShaderNodeTexImage")
        m.node_tree.links.new(t.outputs["Color"], m.node_tree.nodes["Principled BSDF"].inputs["Base Color"])
        floor = bpy.data.objects["Floor"]
        floor.data.uv_layers.new()
        floor.data.materials[0] = m
    else:
        wn = sc.world.node_tree
        env = wn.nodes.new("ShaderNodeTexEnvironment")
        wn.links.new(env.outputs["Color"], wn.nodes["Background"].inputs["Color"])
        wn.nodes["Background"].inputs["Strength"].default_value = 0.5
    res, err, report, imgs = run(tmp_path)
    assert res == {"FINISHED"}, err
    warned = [w for w in report["warnings"] if "without an image" in w or "not modelled" in w]
    assert len(warned) == 1 and "magenta" in warned[0], report["warnings"]
    ref = bu.render_cycles_tent(str(tmp_path / "cycles.exr"), spp=CYCLES_SPP)
    mean_rel, worst = bu.compare(imgs["radiance"], ref)
    print(f"\n[no image, {where}] radiance vs Cycles: mean {mean_rel:.4f}, worst 8x8 block {worst:.4f}")
    assert mean_rel < MEAN_TOL and worst < BLOCK_TOL, (mean_rel, worst)
