"""Materials against Cycles through the real bpy module: every lobe of the Principled, Diffuse,
Glossy and Metallic BSDFs, a Mix Shader, image textures (Closest / Linear, sRGB / Non-Color, on
Base Color and Roughness), direct light and one bounce; and the gradients of material
parameters (roughness, metallic, base colour, a texture's Mapping node) against Cycles' own
central finite difference.

Scenes: a large plane seen at an angle with a point light (or a sun) whose highlight is in
view, 32×24 px, direct light only unless said; for the one-bounce case a glossy floor and a
diffuse wall.  Images are compared on the mean (``MEAN_TOL``) and on 8×8-block sums
(``BLOCK_TOL``): Cycles' BOX filter is 1 px whatever filter_width says, the core's is the tent.
"""
import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402

MEAN_TOL = 0.01
BLOCK_TOL = 0.03
RES = (32, 24)
CYCLES_SPP = 128
OUR_SPP = 128
LIGHT = (0.0, 2.0, 1.5)


def new_material(name="m"):
    m = bpy.data.materials.new(name)
    nt = m.node_tree
    for nd in list(nt.nodes):
        nt.nodes.remove(nd)
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    return m, nt, out


def principled(base=(0.8, 0.8, 0.8), metallic=0.0, r=0.5, ior=1.5, level=0.5, tint=(1, 1, 1),
               dist="MULTI_GGX", diffuse_roughness=0.0):
    m, nt, out = new_material("principled")
    p = nt.nodes.new("ShaderNodeBsdfPrincipled")
    p.distribution = dist
    p.inputs["Base Color"].default_value = (*base, 1)
    p.inputs["Metallic"].default_value = metallic
    p.inputs["Roughness"].default_value = r
    p.inputs["IOR"].default_value = ior
    p.inputs["Specular IOR Level"].default_value = level
    p.inputs["Specular Tint"].default_value = (*tint, 1)
    p.inputs["Diffuse Roughness"].default_value = diffuse_roughness
    nt.links.new(p.outputs[0], out.inputs["Surface"])
    return m


def glossy(color=(0.8, 0.7, 0.5), r=0.4, dist="MULTI_GGX"):
    m, nt, out = new_material("glossy")
    g = nt.nodes.new("ShaderNodeBsdfGlossy")
    g.distribution = dist
    g.inputs["Color"].default_value = (*color, 1)
    g.inputs["Roughness"].default_value = r
    nt.links.new(g.outputs[0], out.inputs["Surface"])
    return m


def diffuse(color=(0.8, 0.7, 0.5), sigma=0.5):
    m, nt, out = new_material("diffuse")
    d = nt.nodes.new("ShaderNodeBsdfDiffuse")
    d.inputs["Color"].default_value = (*color, 1)
    d.inputs["Roughness"].default_value = sigma
    nt.links.new(d.outputs[0], out.inputs["Surface"])
    return m


def metallic_node(base=(0.9, 0.6, 0.3), tint=(0.6, 0.8, 1.0), r=0.4, dist="MULTI_GGX"):
    m, nt, out = new_material("metallic")
    g = nt.nodes.new("ShaderNodeBsdfMetallic")
    g.distribution = dist
    g.inputs["Base Color"].default_value = (*base, 1)
    g.inputs["Edge Tint"].default_value = (*tint, 1)
    g.inputs["Roughness"].default_value = r
    nt.links.new(g.outputs[0], out.inputs["Surface"])
    return m


def mix(fac=0.3):
    m, nt, out = new_material("mix")
    d = nt.nodes.new("ShaderNodeBsdfDiffuse")
    d.inputs["Color"].default_value = (0.8, 0.8, 0.8, 1)
    d.inputs["Roughness"].default_value = 0.0
    g = nt.nodes.new("ShaderNodeBsdfGlossy")
    g.inputs["Color"].default_value = (0.8, 0.7, 0.5, 1)
    g.inputs["Roughness"].default_value = 0.4
    inner = nt.nodes.new("ShaderNodeMixShader")       # nested: Mix(Mix(diffuse, glossy), principled)
    inner.inputs["Fac"].default_value = fac
    nt.links.new(d.outputs[0], inner.inputs[1])
    nt.links.new(g.outputs[0], inner.inputs[2])
    p = nt.nodes.new("ShaderNodeBsdfPrincipled")
    p.inputs["Base Color"].default_value = (0.2, 0.4, 0.7, 1)
    p.inputs["Roughness"].default_value = 0.3
    outer = nt.nodes.new("ShaderNodeMixShader")
    outer.inputs["Fac"].default_value = 0.4
    nt.links.new(inner.outputs[0], outer.inputs[1])
    nt.links.new(p.outputs[0], outer.inputs[2])
    nt.links.new(outer.outputs[0], out.inputs["Surface"])
    return m


TEX = np.random.default_rng(3).uniform(0.1, 0.9, (3, 4, 3))          # rows bottom-up


def image(name, px, colorspace, alpha=None):
    img = bpy.data.images.new(name, px.shape[1], px.shape[0], alpha=True, float_buffer=False)
    img.colorspace_settings.name = colorspace
    rgba = np.ones(px.shape[:2] + (4,), np.float32)
    rgba[..., :3] = px
    if alpha is not None:
        rgba[..., 3] = alpha
    img.pixels.foreach_set(rgba.ravel())
    img.pack()
    return img


GREY = np.repeat(np.array([[0.2, 0.6, 0.4, 0.8], [0.7, 0.3, 0.5, 0.25], [0.45, 0.9, 0.15, 0.55]])[..., None], 3, axis=2)


def textured(interp="Linear", on="base", mapping_location=None, extension="REPEAT", alpha=None):
    """Principled BSDF with an sRGB byte texture on Base Color (``on="base"``) or a Non-Color
    one on Roughness / Metallic; UVs span the quad, optionally through a Mapping node."""
    m = principled(base=(0.5, 0.5, 0.5), r=0.35, metallic=0.0 if on != "metallic" else 0.5)
    nt = m.node_tree
    p = nt.nodes["Principled BSDF"]
    t = nt.nodes.new("ShaderNodeTexImage")
    t.interpolation = interp
    t.extension = extension
    if on == "base":
        t.image = image("base", TEX, "sRGB", alpha)
        nt.links.new(t.outputs["Color"], p.inputs["Base Color"])
    else:
        t.image = image(on, GREY, "Non-Color")
        nt.links.new(t.outputs["Color"], p.inputs["Roughness" if on == "roughness" else "Metallic"])
    if mapping_location is not None:
        mp = nt.nodes.new("ShaderNodeMapping")
        mp.inputs["Location"].default_value = mapping_location
        tc = nt.nodes.new("ShaderNodeTexCoord")
        nt.links.new(tc.outputs["UV"], mp.inputs["Vector"])
        nt.links.new(mp.outputs[0], t.inputs["Vector"])
    return m


def plane_scene(make, light="point", size=8.0):
    """The plane z = 0 (``size`` m, UVs 0..1 over it, material ``make()``) under the camera, lit
    by a point light whose highlight is in view (or a sun)."""
    sc = bu.reset_scene(RES)
    ob = bu.add_plane("Plane", size, make())
    ob.data.uv_layers.new(name="UVMap")          # 0..1 over the quad
    bu.add_camera((0, -3, 2), (0, 0, 0), 35.0)
    if light == "point":
        bu.add_point_light(LIGHT, 300.0)
    else:
        bu.add_sun((math.radians(40), 0.0, math.radians(170)), 3.0)
    return sc


def bounce_scene(make):
    """A glossy floor (``make()``) meeting a diffuse wall: the wall seen in the floor, the
    floor's light on the wall — one bounce."""
    sc = bu.reset_scene(RES)
    bu.add_plane("Floor", 8, make())
    wall = bu.add_plane("Wall", 8, bu.diffuse_material("wall", (0.8, 0.5, 0.3)), (0, 2.0, 2.0))
    wall.rotation_euler = (math.radians(90), 0, 0)
    bu.add_camera((0, -4, 1.6), (0, 0.5, 0.6), 30.0)
    bu.add_point_light((0.5, -0.5, 1.2), 150.0)
    return sc


CASES = {
    "principled_default": (lambda: principled(), "point", 0),
    "principled_r0.2_ggx": (lambda: principled(r=0.2, ior=1.45, dist="GGX"), "point", 0),
    "principled_r0.4_ior2_level0.8_tint": (lambda: principled(r=0.4, ior=2.0, level=0.8, tint=(1, .5, .5)), "point", 0),
    "principled_r0.7_level0.2": (lambda: principled(base=(0.3, 0.6, 0.4), r=0.7, level=0.2), "point", 0),
    "principled_diffuse_roughness": (lambda: principled(base=(0.7, 0.5, 0.3), diffuse_roughness=0.7), "point", 0),
    "principled_sun": (lambda: principled(base=(0.6, 0.6, 0.3), r=0.4), "sun", 0),
    "metallic_r0.3": (lambda: principled(base=(0.9, 0.6, 0.3), metallic=1.0, r=0.3), "point", 0),
    "metallic_0.5_f82_tint": (lambda: principled(base=(0.95, 0.7, 0.4), metallic=0.5, r=0.6, tint=(.5, .8, 1.)), "point", 0),
    "metallic_bsdf_node": (lambda: metallic_node(), "point", 0),
    "glossy_multi_ggx_r0.3": (lambda: glossy(r=0.3), "point", 0),
    "glossy_ggx_r0.6": (lambda: glossy(r=0.6, dist="GGX"), "point", 0),
    "glossy_beckmann_r0.4": (lambda: glossy(r=0.4, dist="BECKMANN"), "point", 0),
    "glossy_ashikhmin_shirley_r0.4": (lambda: glossy(r=0.4, dist="ASHIKHMIN_SHIRLEY"), "point", 0),
    "oren_nayar_0.5": (lambda: diffuse(sigma=0.5), "point", 0),
    "oren_nayar_1.0_sun": (lambda: diffuse(sigma=1.0), "sun", 0),
    "mix_nested": (lambda: mix(), "point", 0),
    "texture_base_srgb_closest": (lambda: textured("Closest", "base"), "point", 0),
    "texture_base_srgb_linear": (lambda: textured("Linear", "base", (0.1, 0.05, 0.0)), "point", 0),
    "texture_roughness_noncolor_closest": (lambda: textured("Closest", "roughness"), "point", 0),
    "texture_roughness_noncolor_linear": (lambda: textured("Linear", "roughness"), "point", 0),
    "texture_metallic_noncolor_linear": (lambda: textured("Linear", "metallic"), "point", 0),
    "texture_base_cubic_clip_mapping": (lambda: textured("Cubic", "base", (0.3, -0.2, 0.0), "CLIP"), "point", 0),
    "texture_base_srgb_alpha_closest": (lambda: textured("Closest", "base", alpha=np.linspace(0.2, 1, 12).reshape(3, 4)),
                                        "point", 0),
    "bounce_principled_floor": (lambda: principled(base=(0.6, 0.6, 0.6), r=0.3, metallic=0.5), "bounce", 1),
}


def ours(estimators=("PATHWARP",), spp=OUR_SPP, bounces=0, p0=1.0, name="radiance"):
    res, err = bu.run_operator(p0=p0, spp=spp, estimators=set(estimators), output_dir="", max_bounces=bounces)
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images
    return images.get_image(name)


@pytest.mark.parametrize("case", list(CASES))
def test_lobe_radiance_matches_cycles(case, tmp_path):
    make, light, bounces = CASES[case]
    if light == "bounce":
        bounce_scene(make)
    else:
        plane_scene(make, light)
    mine = ours(bounces=bounces, spp=OUR_SPP * (4 if bounces else 1))
    ref = bu.render_cycles_tent(str(tmp_path / "c.exr"), spp=CYCLES_SPP * (8 if bounces else 1), bounces=bounces,
                                glossy_bounces=bounces)
    assert mine.shape == ref.shape and np.all(np.isfinite(mine))
    assert ref.mean() > 0.01
    mean_rel, worst = bu.compare(mine, ref)
    print(f"\n[cycles] {case}: mean rel diff {mean_rel:.4f}, worst 8x8 block rel diff {worst:.4f}")
    bu.record("cycles_materials", case, {"mean_rel": mean_rel, "worst_block_rel": worst})
    assert mean_rel < MEAN_TOL, f"{case}: mean differs by {100 * mean_rel:.2f}%"
    assert worst < BLOCK_TOL, f"{case}: an 8x8 block differs by {100 * worst:.2f}%"


# ---------------------------------------------------------------- gradients
def keyed(socket, v1, v3):
    """Animate ``socket`` linearly: ``v1`` at frame 1, ``v3`` at frame 3 (p = frame, p0 = 2)."""
    for f, v in ((1, v1), (3, v3)):
        socket.default_value = v
        socket.keyframe_insert("default_value", frame=f)
    tree = socket.id_data
    for fc in bu.fcurves(tree):
        for kp in fc.keyframe_points:
            kp.interpolation = "LINEAR"


def gradient_scene(param):
    if param == "mapping":
        plane_scene(lambda: textured("Linear", "base", (0.0, 0.0, 0.0)))
        nt = bpy.data.materials["principled"].node_tree
        keyed(nt.nodes["Mapping"].inputs["Location"], (0.0, 0.0, 0.0), (0.02, 0.01, 0.0))
        return
    plane_scene(lambda: principled(base=(0.9, 0.6, 0.3), metallic=0.3, r=0.5))
    p = bpy.data.materials["principled"].node_tree.nodes["Principled BSDF"]
    if param == "roughness":
        keyed(p.inputs["Roughness"], 0.4, 0.6)
    elif param == "metallic":
        keyed(p.inputs["Metallic"], 0.1, 0.5)
    elif param == "base_color":
        keyed(p.inputs["Base Color"], (0.8, 0.5, 0.25, 1.0), (1.0, 0.7, 0.35, 1.0))


GRADIENTS = ["roughness", "metallic", "base_color", "mapping"]


@pytest.mark.parametrize("param", GRADIENTS)
def test_material_parameter_gradient_matches_cycles_central_difference(param, tmp_path):
    """grad_total (= grad_interior here: no visibility changes) of a material parameter as p
    against Cycles' central difference, Richardson-extrapolated from steps of 0.5 and 0.25 frame
    (same seed: the pixel-sample noise is common to the renders)."""
    gradient_scene(param)
    sc = bpy.context.scene
    g = ours(("TOTAL",), spp=OUR_SPP, p0=2.0, name="grad_total")

    def at(f):
        sc.frame_set(int(f), subframe=f - int(f))
        return bu.render_cycles_tent(str(tmp_path / f"c{f}.exr"), spp=CYCLES_SPP)
    d1 = at(2.5) - at(1.5)
    d2 = (at(2.25) - at(1.75)) / 0.5
    sc.frame_set(2)
    fd = (4 * d2 - d1) / 3
    assert np.abs(fd).max() > 1e-3
    bo, br = bu.block_sums(g), bu.block_sums(fd)
    rel_block = float(np.sqrt(np.sum((bo - br) ** 2) / np.sum(br ** 2)))
    rel_pixel = float(np.sqrt(np.sum((g - fd) ** 2) / np.sum(fd ** 2)))
    print(f"\n[cycles fd] {param}: rel RMS of 8x8 blocks {rel_block:.4f}, per pixel {rel_pixel:.4f}")
    bu.record("cycles_material_gradients", param, {"rel_block": rel_block, "rel_pixel": rel_pixel})
    assert rel_block < 0.01 and rel_pixel < 0.02, (rel_block, rel_pixel)


# ---------------------------------------------------------------- what is approximated
def test_approximations_are_warned_once_per_material_and_node_and_uvs_are_exported():
    """A node tree with what the core does not model: each approximation is one warning naming
    the material and the node (the export evaluates Blender five times), and the report carries
    them.  The textured mesh exports the render-active UV map per corner."""
    sc = bu.reset_scene(RES)
    m = principled(r=0.4)
    nt = m.node_tree
    p = nt.nodes["Principled BSDF"]
    p.inputs["Coat Weight"].default_value = 0.3
    p.inputs["Transmission Weight"].default_value = 0.5
    bump = nt.nodes.new("ShaderNodeBump")
    nt.links.new(bump.outputs["Normal"], p.inputs["Normal"])
    noise = nt.nodes.new("ShaderNodeTexNoise")
    nt.links.new(noise.outputs["Fac"], p.inputs["Metallic"])
    t = nt.nodes.new("ShaderNodeTexImage")
    t.image = image("base", TEX, "sRGB")
    nt.links.new(t.outputs["Color"], p.inputs["Base Color"])
    uvn = nt.nodes.new("ShaderNodeUVMap")
    uvn.uv_map = "Other"
    nt.links.new(uvn.outputs["UV"], t.inputs["Vector"])
    toon = nt.nodes.new("ShaderNodeBsdfToon")
    mixn = nt.nodes.new("ShaderNodeMixShader")
    mixn.inputs["Fac"].default_value = 0.25
    nt.links.new(p.outputs[0], mixn.inputs[1])
    nt.links.new(toon.outputs[0], mixn.inputs[2])
    out = nt.nodes["Material Output"] if "Material Output" in nt.nodes else nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(mixn.outputs[0], out.inputs["Surface"])
    ob = bu.add_plane("Plane", 8.0, m)
    me = ob.data
    a = me.uv_layers.new(name="UVMap")
    b = me.uv_layers.new(name="Other")
    for k, loop in enumerate(me.loops):
        x, y, _ = me.vertices[loop.vertex_index].co
        a.uv[k].vector = (0.1 + 0.2 * x, 0.3 - 0.1 * y)
        b.uv[k].vector = (0.9, 0.9)
    a.active_render = True
    bu.add_camera((0, -3, 2), (0, 0, 0), 35.0)
    bu.add_point_light(LIGHT, 300.0)
    scene, log = bu.export(parameter="FRAME", p0=1.0)
    w = [x for x in log.warnings if "material 'principled'" in x]
    def one(*words):
        hits = [x for x in w if all(s in x for s in words)]
        assert len(hits) == 1, (words, w)
    one("'Principled BSDF'", "coat", "transmission")
    one("'Principled BSDF'", "normal")
    one("'Principled BSDF'", "'Metallic'", "Noise Texture")
    one("'Toon BSDF'", "diffuse")
    one("'UV Map'", "'Other'", "render-active")
    assert len(w) == 5, w
    mat = scene.materials[0]
    kinds = [(b.kind, round(b.weight, 6)) for b in mat.bsdfs]
    assert kinds == [("principled", 0.75), ("diffuse", 0.25)], kinds
    assert mat.bsdfs[0].maps[0].input == "color" and scene.textures[0].srgb
    # per-corner UVs of the render-active map, at the exported triangles' corners
    lt = me.loop_triangles
    uv = np.array([[tuple(a.uv[lt[i].loops[c]].vector) for c in range(3)] for i in range(len(lt))])
    np.testing.assert_allclose(scene.meshes[0].uv, uv, atol=1e-7)
    res, err = bu.run_operator(p0=1.0, spp=4, estimators={"INTERIOR"}, output_dir="")
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import report as results
    assert any("Toon BSDF" in x for x in results.warnings(bpy.context.scene.path_warp))


@pytest.mark.parametrize("case,least", [("principled_default", 0.008), ("metallic_0.5_f82_tint", 0.05)])
def test_energy_compensation_is_what_cycles_renders(case, least, tmp_path):
    """What Multiscatter GGX changes: the same material with single-scattering GGX in the core
    is ``least`` or more off Cycles' (default Multiscatter) render, where the compensated one
    is within MEAN_TOL (the radiance test above)."""
    make, light, _ = CASES[case]
    plane_scene(make, light)
    ref = bu.render_cycles_tent(str(tmp_path / "c.exr"), spp=CYCLES_SPP)
    multi = bu.compare(ours(), ref)[0]
    bpy.data.materials["principled"].node_tree.nodes["Principled BSDF"].distribution = "GGX"
    single = bu.compare(ours(), ref)[0]
    print(f"\n[cycles] {case}: Multiscatter GGX {multi:.4f}, single-scattering GGX {single:.4f} (mean rel diff)")
    bu.record("cycles_energy_compensation", case, {"multiscatter_mean_rel": multi, "single_scatter_mean_rel": single})
    assert multi < MEAN_TOL and single > least, (multi, single)
