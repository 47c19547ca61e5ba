"""Every light type, emissive meshes and the world against Cycles, through the real bpy module
(issue 9): radiance (direct light, and one diffuse bounce) within 1 % mean and 3 % per 8×8 block,
and light-parameter gradients (power, colour, size, spot angle, sun angle) against Cycles' own
central difference on scenes where the parameter changes no visibility.

Cycles: CPU, raw float EXR.  Its BOX filter is 1 px whatever filter_width says and the core uses
a tent, so the reference is Cycles rendered at 4× the resolution (1 px margin) and filtered with
the core's tent (``blender_util.render_cycles_tent``): the images then differ by noise alone, and
are compared on the mean and on 8×8-block sums (``blender_util.compare``).  Lights are transparent to rays in Cycles and each one a ray passes
counts as a transparent bounce: the one-bounce cases allow 8, Blender's default.
"""
import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402

MEAN_TOL = 0.01
BLOCK_TOL = 0.03
RES = (32, 24)
CYCLES_SPP = 1024
OUR_SPP = 256


def light(kind, location=(0, 0, 0), rotation=(0, 0, 0), scale=(1, 1, 1), name=None, **props):
    li = bpy.data.lights.new(name or kind, kind)
    for k, v in props.items():
        setattr(li, k, v)
    ob = bpy.data.objects.new(name or kind, li)
    bpy.context.scene.collection.objects.link(ob)
    ob.location, ob.rotation_euler, ob.scale = location, rotation, scale
    return ob


def floor_scene(box=True, floor_size=8.0, wall=False):
    """A diffuse floor, a box, the camera; ``wall``: a bright wall behind (indirect light)."""
    sc = bu.reset_scene(RES)
    bu.add_plane("Floor", floor_size, bu.diffuse_material("floor", (0.8, 0.8, 0.8)))
    if box:
        bu.add_cube("Box", 0.8, bu.diffuse_material("box", (0.7, 0.3, 0.2)), (-0.6, 0.4, 0.4))
    if wall:
        w = bu.add_plane("Wall", 8.0, bu.diffuse_material("wall", (0.9, 0.85, 0.8)), (0.0, 1.6, 2.0))
        w.rotation_euler = (math.radians(90), 0.0, 0.0)
    bu.add_camera((0.0, -5.0, 4.0), (0.0, 0.0, 0.2), lens=30.0)
    return sc


# ------------------------------------------------------------------ the cases (scene builders)
def _point_soft(**kw):
    floor_scene(**kw)
    light("POINT", (0.8, -0.6, 2.2), energy=300.0, shadow_soft_size=0.4)


def _point_sphere(**kw):
    floor_scene(**kw)
    light("POINT", (0.8, -0.6, 2.2), energy=300.0, shadow_soft_size=0.5, use_soft_falloff=False)


def _spot(**kw):
    floor_scene(**kw)
    light("SPOT", (0.5, -1.0, 2.6), rotation=(math.radians(20), 0.0, 0.3), energy=600.0,
          spot_size=math.radians(55), spot_blend=0.4, shadow_soft_size=0.3)


def _spot_wall(**kw):
    floor_scene(**kw)
    light("SPOT", (0.3, -1.5, 2.4), rotation=(math.radians(35), 0.0, 0.2), energy=800.0,
          spot_size=math.radians(140), spot_blend=0.6, shadow_soft_size=0.25)


def _spot_scaled(**kw):
    floor_scene(**kw)
    light("SPOT", (0.2, -0.5, 2.5), rotation=(math.radians(10), 0.0, 0.0), scale=(1.6, 0.8, 1.0),
          energy=600.0, spot_size=math.radians(50), spot_blend=0.25, shadow_soft_size=0.0)


def _area(shape, scale=(1.0, 1.0, 1.0), **props):
    def build(**kw):
        floor_scene(**kw)
        light("AREA", (0.6, -0.5, 2.0), rotation=(math.radians(15), math.radians(-10), 0.4),
              scale=scale, energy=150.0, shape=shape, **props)
    return build


def _units(**kw):
    """Colour, exposure, Normalize off, a non-uniform scale, colour temperature."""
    floor_scene(**kw)
    light("AREA", (0.5, -0.4, 1.8), rotation=(0.2, -0.1, 0.3), scale=(0.6, 1.8, 1.0), energy=25.0,
          shape="RECTANGLE", size=1.0, size_y=0.7, color=(1.0, 0.5, 0.25), exposure=1.5, normalize=False)
    light("POINT", (-0.8, 0.2, 1.6), energy=120.0, shadow_soft_size=0.2, use_temperature=True,
          temperature=3200.0, name="Warm")


def _sun_angle(**kw):
    floor_scene(**kw)
    light("SUN", rotation=(math.radians(40), math.radians(15), 0.4), energy=2.5, angle=math.radians(12))


def _mesh_emitter(**kw):
    floor_scene(**kw)
    m = bu.diffuse_material("emit", emission=((1.0, 0.7, 0.4), 6.0))
    e = bu.add_plane("Emitter", 0.9, m, (0.7, -0.3, 1.6))
    e.rotation_euler = (math.radians(160), math.radians(20), 0.0)


def _world(**kw):
    sc = floor_scene(floor_size=40.0, **kw)
    bg = sc.world.node_tree.nodes["Background"]
    bg.inputs["Color"].default_value = (0.3, 0.45, 0.6, 1.0)
    bg.inputs["Strength"].default_value = 1.5


def _world_env(**kw):
    sc = floor_scene(floor_size=40.0, **kw)
    W, H = 64, 32
    v = (np.arange(H) + 0.5) / H
    u = (np.arange(W) + 0.5) / W
    U, V = np.meshgrid(u, v)
    val = 0.4 + 0.6 * V + 0.3 * np.cos(2 * np.pi * U)      # brighter towards the zenith, varies in φ
    img = bpy.data.images.new("env", W, H, float_buffer=True, alpha=True)
    px = np.ones((H, W, 4), np.float32)
    px[..., 0], px[..., 1], px[..., 2] = val, 0.8 * val, 0.6 * val
    img.pixels.foreach_set(px.ravel())
    img.pack()
    nt = sc.world.node_tree
    tex = nt.nodes.new("ShaderNodeTexEnvironment")
    tex.image = img
    nt.links.new(tex.outputs["Color"], nt.nodes["Background"].inputs["Color"])
    nt.nodes["Background"].inputs["Strength"].default_value = 1.2


CASES = {
    "point_soft_radius": _point_soft,
    "point_sphere": _point_sphere,
    "spot_blend_radius": _spot,
    "spot_scaled_cone": _spot_scaled,
    "spot_onto_wall": _spot_wall,
    "area_square": _area("SQUARE", size=1.0),
    "area_rectangle_scaled": _area("RECTANGLE", size=1.2, size_y=0.5, scale=(1.4, 0.8, 1.0)),
    "area_disk": _area("DISK", size=1.0),
    "area_ellipse_scaled": _area("ELLIPSE", size=1.2, size_y=0.6, scale=(1.0, 1.5, 2.0)),
    "area_square_spread": _area("SQUARE", size=1.0, spread=math.radians(50)),
    "area_disk_spread": _area("DISK", size=1.2, spread=math.radians(80)),
    "sun_angle": _sun_angle,
    "units_exposure_normalize_temperature": _units,
    "mesh_emitter": _mesh_emitter,
    "world_constant": _world,
    "world_environment": _world_env,
}
BOUNCE_CASES = ["point_soft_radius", "spot_onto_wall", "area_rectangle_scaled", "sun_angle", "mesh_emitter",
                "world_constant"]


def _compare(case, bounces, tmp_path):
    CASES[case](wall=bounces > 0)
    res, err = bu.run_operator(p0=1.0, spp=OUR_SPP, estimators={"INTERIOR"}, output_dir="",
                               max_bounces=bounces)
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images
    ours = images.get_image("radiance")
    ref = bu.render_cycles_tent(str(tmp_path / "cycles.exr"), spp=CYCLES_SPP, bounces=bounces,
                                transparent_bounces=8)
    assert ours.shape == ref.shape and np.all(np.isfinite(ours))
    assert ref.mean() > 0.01
    if bounces:      # the case has indirect light worth the name
        direct = bu.render_cycles_tent(str(tmp_path / "direct.exr"), spp=CYCLES_SPP // 4, transparent_bounces=8)
        assert ref.mean() > 1.1 * direct.mean(), (ref.mean(), direct.mean())
    mean_rel, worst = bu.compare(ours, ref)
    print(f"\n[cycles lights] {case} bounces={bounces}: mean {mean_rel:.4f}, worst 8x8 block {worst:.4f}")
    bu.record("cycles_lights", f"{case}/b{bounces}", {"mean_rel": mean_rel, "worst_block_rel": worst})
    assert mean_rel < MEAN_TOL, f"{case}: mean differs by {100 * mean_rel:.2f}%"
    assert worst < BLOCK_TOL, f"{case}: an 8x8 block differs by {100 * worst:.2f}%"


@pytest.mark.parametrize("case", list(CASES))
def test_light_radiance_matches_cycles(case, tmp_path):
    _compare(case, 0, tmp_path)


@pytest.mark.parametrize("case", BOUNCE_CASES)
def test_light_radiance_one_bounce_matches_cycles(case, tmp_path):
    _compare(case, 1, tmp_path)


# ------------------------------------------------------------------ gradients of light parameters
def _blocks(img):
    return bu.block_sums(np.asarray(img, float).mean(2, keepdims=True))


def _grad_floor():
    """A floor alone (plus a wall for the sun): no light parameter changes any visibility."""
    floor_scene(box=False)


def _g_area_power():
    _grad_floor()
    return light("AREA", (0.5, -0.4, 1.8), rotation=(0.2, -0.1, 0.3), energy=120.0, shape="RECTANGLE",
                 size=1.2, size_y=0.6).data, "energy", None, 12.0


def _g_point_color():
    _grad_floor()
    return light("POINT", (0.6, -0.5, 1.6), energy=250.0, shadow_soft_size=0.4, color=(0.9, 0.7, 0.5)).data, \
        "color", 1, 0.1


def _g_area_size():
    _grad_floor()
    return light("AREA", (0.4, -0.6, 0.9), rotation=(0.3, 0.0, 0.2), energy=120.0, shape="SQUARE",
                 size=1.4).data, "size", None, 0.1


def _g_disk_size():
    _grad_floor()
    return light("AREA", (0.4, -0.6, 0.9), rotation=(0.3, 0.0, 0.2), energy=120.0, shape="DISK",
                 size=1.4).data, "size", None, 0.1


def _g_spot_size():
    _grad_floor()
    return light("SPOT", (0.3, -0.6, 2.2), rotation=(math.radians(15), 0.0, 0.0), energy=500.0,
                 spot_size=math.radians(50), spot_blend=0.5, shadow_soft_size=0.2).data, "spot_size", None, 0.04


def _g_spot_blend():
    _grad_floor()
    return light("SPOT", (0.3, -0.6, 2.2), rotation=(math.radians(15), 0.0, 0.0), energy=500.0,
                 spot_size=math.radians(50), spot_blend=0.5, shadow_soft_size=0.0).data, "spot_blend", None, 0.05


def _g_sun_angle():
    _grad_floor()
    # a low sun: part of its disk is below the floor's horizon, so the angle changes the light
    return light("SUN", rotation=(math.radians(84), 0.0, 0.6), energy=4.0, angle=math.radians(16)).data, \
        "angle", None, math.radians(2)


GRAD_CASES = {"area_power": _g_area_power, "point_color": _g_point_color, "area_size": _g_area_size,
              "disk_size": _g_disk_size, "spot_size": _g_spot_size, "spot_blend": _g_spot_blend,
              "sun_angle": _g_sun_angle}
#: 8×8-block relative L2 of grad_total against Cycles' central difference, about 3× the measured
#: noise of the two (two seeds each): size ≈ 1.2 % + 1.2 % (ours at 256 spp + Cycles' fd), sun
#: angle ≈ 2.5 % + 0.4 % (ours at 1024 spp: the disk's angle changes the light only where the disk
#: meets the horizon, a small difference of per-sample terms as large as the light itself)
GRAD_TOL = {"area_power": 0.01, "point_color": 0.01, "area_size": 0.05, "disk_size": 0.05, "spot_size": 0.05,
            "spot_blend": 0.05, "sun_angle": 0.08}
GRAD_SPP = {"sun_angle": 1024}


@pytest.mark.parametrize("case", list(GRAD_CASES))
def test_light_parameter_gradient_matches_cycles_finite_difference(case, tmp_path):
    data, prop, index, h = GRAD_CASES[case]()
    ob = next(o for o in bpy.context.scene.objects if o.data == data)
    kw = {"array_index": index} if index is not None else {}
    v0 = getattr(data, prop)[index] if index is not None else getattr(data, prop)
    res, err = bu.run_operator(parameter="PROPERTY", target=ob, data_path=f"data.{prop}", p0=float(v0),
                               spp=GRAD_SPP.get(case, OUR_SPP), estimators={"TOTAL"}, output_dir="",
                               max_bounces=0, **kw)
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images
    total, radiance = images.get_image("grad_total"), images.get_image("radiance")

    def set_(v):
        if index is None:
            setattr(data, prop, v)
        else:
            c = list(getattr(data, prop))
            c[index] = v
            setattr(data, prop, c)
    set_(v0 + h)
    plus = bu.render_cycles_tent(str(tmp_path / "plus.exr"), spp=CYCLES_SPP, seed=5)
    set_(v0 - h)
    minus = bu.render_cycles_tent(str(tmp_path / "minus.exr"), spp=CYCLES_SPP, seed=5)
    set_(v0)
    fd = (plus - minus) / (2 * h)
    bf = _blocks(fd)
    rel = float(np.linalg.norm(_blocks(total) - bf) / np.linalg.norm(bf))
    print(f"\n[cycles lights] gradient {case}: 8x8-block rel L2 of grad_total vs Cycles fd {rel:.4f}")
    bu.record("cycles_light_gradients", case, {"rel_l2_blocks": rel})
    assert np.abs(total).max() > 0
    if case == "area_power":           # dI/dP = I/P exactly
        np.testing.assert_allclose(total * v0, radiance, rtol=1e-5, atol=1e-6 * np.abs(radiance).max())
    assert rel < GRAD_TOL[case], f"{case}: grad_total differs from Cycles' fd by {100 * rel:.2f}% (8x8 blocks)"


def test_unmodelled_light_settings_are_warned_by_name():
    floor_scene(box=False)
    ob = light("POINT", (0.5, -0.5, 2.0), energy=100.0, name="Lamp")
    ob.visible_camera = True
    ob.data.diffuse_factor = 0.5
    ob.data.use_custom_distance = True
    sp = light("SPOT", (0.0, 0.0, 2.0), energy=100.0, name="Cone")
    sp.data.use_square = True
    scene, log = bu.export(parameter="FRAME", p0=1.0, estimators={"INTERIOR"})
    w = " ".join(log.warnings)
    assert "light 'Lamp': visible to camera rays" in w and "light 'Lamp': Diffuse factor 0.5" in w
    assert "light 'Lamp': custom cut-off distance" in w and "spot light 'Cone': square cone" in w
    assert [l.name for l in scene.lights] == ["Lamp", "Cone"] and not log.left_out
