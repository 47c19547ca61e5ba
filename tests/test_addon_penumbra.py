"""Soft shadows and the first bounce's visibility against Cycles' own central difference, through
the real bpy module (issue 12): every light type with a size (area, soft point, sphere, spot
with a radius, sun with an angle, an emitting panel) with a moving occluder, lights whose size
is animated (area size, point radius, sun angle), a moving emissive panel, and a one-bounce
scene where a blocker is seen only through the bounce (its shadow out of view, or on the wall the
floor sees: a shadow on the bounce vertex).

The occluder is hidden from the camera (Ray Visibility > Camera off) so that only its shadow
(or, in the bounce scene, its silhouette seen from the floor) moves: ``grad_interior`` alone
then misses that effect, and ``grad_total`` is the boundary term plus the light's own change.
Cycles renders at 4× the resolution and is filtered with the core's tent
(``blender_util.render_cycles_tent``), both ends with the same seed; compared as the relative L2
difference of 8×8-block sums (channel mean): ``grad_total`` within 10 % (20 % for the bounce),
``grad_interior`` at least 3× worse.  Measured (this file's print-out): 1–7 % for the direct
cases, 8–12 % for the bounce cases; the interior alone 68–100 %.  The images are small (32×24) to keep
the suite short.
"""
import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402

RES = (32, 24)
CYCLES_SPP = 1024
OUR_SPP = 256
TOL = 0.10


#: a widening penumbra is a ring of gain outside and loss inside that cancels within 8×8 blocks
#: (the block sums are then noise): the sun's angle is compared over 4×4 blocks
BLOCK = {"sun_angle": 4}


def _blocks(img, b=8):
    return bu.block_sums(np.asarray(img, float).mean(2, keepdims=True), b)


def light(kind, location=(0, 0, 0), rotation=(0, 0, 0), name=None, **props):
    li = bpy.data.lights.new(name or kind, kind)
    for k, v in props.items():
        setattr(li, k, v)
    ob = bpy.data.objects.new(name or kind, li)
    bpy.context.scene.collection.objects.link(ob)
    ob.location, ob.rotation_euler = location, rotation
    return ob


def shadow_scene(occluder_visible=False):
    """A diffuse floor and a cube floating over it (hidden from the camera), the camera above."""
    bu.reset_scene(RES)
    bu.add_plane("Floor", 8.0, bu.diffuse_material("floor", (0.8, 0.8, 0.8)))
    cube = bu.add_cube("Blocker", 0.6, bu.diffuse_material("blocker", (0.5, 0.5, 0.5)), (0.2, 0.1, 0.9))
    cube.visible_camera = occluder_visible
    bu.add_camera((0.0, -2.5, 3.5), (0.1, 0.0, 0.0), lens=60.0)
    return cube


def _moving(cube_x=0.2, h=0.05):
    """p = the blocker's location x."""
    def case(builder):
        def build():
            cube = shadow_scene()
            builder()
            return cube, "location", 0, cube_x, h
        return build
    return case


@_moving()
def _area_occluder():
    light("AREA", (0.5, -0.3, 2.6), rotation=(math.radians(10), 0.0, 0.3), energy=250.0, shape="RECTANGLE",
          size=1.2, size_y=0.8)


@_moving()
def _point_soft_occluder():
    light("POINT", (0.5, -0.3, 2.6), energy=300.0, shadow_soft_size=0.4)


@_moving()
def _sphere_occluder():
    light("POINT", (0.5, -0.3, 2.6), energy=300.0, shadow_soft_size=0.4, use_soft_falloff=False)


@_moving()
def _spot_occluder():
    light("SPOT", (0.4, -0.4, 2.8), rotation=(math.radians(8), 0.0, 0.0), energy=600.0, spot_size=math.radians(80),
          spot_blend=0.3, shadow_soft_size=0.3)


@_moving()
def _sun_angle_occluder():
    light("SUN", rotation=(math.radians(15), math.radians(10), 0.0), energy=3.0, angle=math.radians(15))


def _sized(kind, prop, h, **props):
    """p = a light's size property (the blocker still, its penumbra widening)."""
    def build():
        shadow_scene()
        ob = light(kind, **props)
        return ob.data, prop, None, getattr(ob.data, prop), h
    return build


def _emissive_panel():
    """p = the location x of an emitting panel over a still blocker."""
    shadow_scene()
    m = bu.diffuse_material("emit", emission=((1.0, 0.9, 0.8), 40.0))
    panel = bu.add_plane("Panel", 0.4, m, (0.6, -0.2, 2.0))
    panel.rotation_euler = (math.radians(180), 0.0, 0.0)
    return panel, "location", 0, 0.6, 0.05


def _bounce_blocker(light_at=(0.0, 0.2, 2.5)):
    """p = the location x of a blocker (hidden from the camera) between a floor the camera sees
    and a wall lit by a point light: it is seen only through the bounce; its own shadow falls
    out of view (on the floor behind it, or, with the light low in front, on the wall: a shadow
    on the bounce vertex)."""
    bu.reset_scene(RES)
    bu.add_plane("Floor", 6.0, bu.diffuse_material("floor", (0.5, 0.5, 0.5)))
    wall = bu.add_plane("Wall", 6.0, bu.diffuse_material("wall", (0.9, 0.8, 0.7)), (0.0, 1.5, 3.0))
    wall.rotation_euler = (math.radians(90), 0.0, 0.0)
    cube = bu.add_cube("Blocker", 0.5, bu.diffuse_material("blocker", (0.0, 0.0, 0.0)), (0.1, 1.0, 0.5))
    cube.visible_camera = False
    bu.add_camera((0.0, -2.0, 2.2), (0.0, -0.6, 0.0), lens=45.0)
    light("POINT", light_at, energy=600.0, shadow_soft_size=0.0)
    return cube, "location", 0, 0.1, 0.05


CASES = {"area_occluder": _area_occluder,
         "point_soft_occluder": _point_soft_occluder, "sphere_occluder": _sphere_occluder,
         "spot_occluder": _spot_occluder, "sun_angle_occluder": _sun_angle_occluder,
         "area_size": _sized("AREA", "size", 0.05, location=(0.5, -0.3, 2.6), energy=250.0, size=1.0),
         "point_radius": _sized("POINT", "shadow_soft_size", 0.04, location=(0.5, -0.3, 2.6), energy=300.0,
                                shadow_soft_size=0.4),
         "sun_angle": _sized("SUN", "angle", math.radians(2.0), rotation=(math.radians(15), math.radians(10), 0.0),
                             energy=3.0, angle=math.radians(15)),
         "emissive_panel": _emissive_panel, "bounce_blocker": _bounce_blocker,
         "bounce_wall_shadow": lambda: _bounce_blocker((0.0, -0.5, 1.0))}
#: one diffuse bounce: Cycles' indirect light is noisy, so more samples on both sides and the
#: issue's 20 % tolerance
BOUNCES = {"bounce_blocker": 1, "bounce_wall_shadow": 1}
#: (ours, Cycles) samples per pixel: half for the cases whose error was below 4 % at the full
#: count (suite time), the full count where the two estimates' noise is larger
SPP = {"bounce_blocker": (256, 1024), "bounce_wall_shadow": (256, 1024), **{c: (128, 512) for c in ("area_occluder", "point_soft_occluder",
                                                                  "spot_occluder", "sun_angle_occluder",
                                                                  "area_size", "emissive_panel")}}
TOLS = {"bounce_blocker": 0.20, "bounce_wall_shadow": 0.20}
#: the bounce cases under the add-on's default AUTO split: its pilot counts the first bounce's
#: visibility with the image samples that carry it
SPLIT = {"bounce_blocker": "AUTO"}


@pytest.mark.parametrize("case", list(CASES))
def test_soft_shadow_gradient_matches_cycles_finite_difference(case, tmp_path):
    target, path, index, v0, h = CASES[case]()
    ob = target if isinstance(target, bpy.types.Object) else next(o for o in bpy.context.scene.objects
                                                                      if o.data == target)
    prefix = "" if isinstance(target, bpy.types.Object) else "data."
    kw = {"array_index": index} if index is not None else {}
    res, err = bu.run_operator(parameter="PROPERTY", target=ob, data_path=prefix + path, p0=float(v0), **kw,
                               spp=SPP.get(case, (OUR_SPP,))[0], estimators={"TOTAL", "INTERIOR"}, output_dir="",
                               max_bounces=BOUNCES.get(case, 0), sample_split=SPLIT.get(case, "SPP"))
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images
    total, interior = images.get_image("grad_total"), images.get_image("grad_interior")
    ob_data = target

    def set_(v):
        if index is None:
            setattr(ob_data, path, v)
            return
        c = list(getattr(ob_data, path))
        c[index] = v
        setattr(ob_data, path, c)
    set_(v0 + h)
    spp, bounces = SPP.get(case, (OUR_SPP, CYCLES_SPP))[1], BOUNCES.get(case, 0)
    plus = bu.render_cycles_tent(str(tmp_path / "plus.exr"), spp=spp, seed=5, bounces=bounces)
    set_(v0 - h)
    minus = bu.render_cycles_tent(str(tmp_path / "minus.exr"), spp=spp, seed=5, bounces=bounces)
    set_(v0)
    b = BLOCK.get(case, 8)
    bf = _blocks((plus - minus) / (2 * h), b)
    rel = {k: float(np.linalg.norm(_blocks(v, b) - bf) / np.linalg.norm(bf)) for k, v in
           (("total", total), ("interior", interior))}
    print(f"\n[cycles penumbra] {case}: {b}x{b}-block rel L2 vs Cycles fd: total {rel['total']:.4f},"
          f" interior alone {rel['interior']:.4f}")
    bu.record("cycles_penumbra", case, rel)
    assert rel["total"] < TOLS.get(case, TOL), rel
    assert rel["interior"] > 3 * rel["total"], rel
