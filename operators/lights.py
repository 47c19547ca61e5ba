"""Exporter of lights and the world: Blender → plain numpy in the :class:`RawState` → core lights
(DESIGN §2, §9; issue 9).

Every Blender light type is exported with Cycles' meaning (``core/lights.py`` has the units):

* POINT → :class:`core.scene.PointLight` (radius = ``shadow_soft_size``, *Soft Falloff*);
* SPOT → :class:`core.scene.SpotLight` (the same, plus ``spot_size``, ``spot_blend`` and the
  object's world 3×3, whose scale shapes the cone as in Cycles);
* AREA → :class:`core.scene.AreaLight` (shape, ``size``/``size_y`` with the object's scale,
  ``spread``);
* SUN → :class:`core.scene.SunLight` (``angle``).

Cycles' Film > Exposure multiplies every emitter (:func:`apply_film_exposure`).

Power is ``energy × 2^exposure`` W (strength in W/m² for a sun), colour ``color`` (×
``temperature_color`` with *Use Temperature*); *Normalize*, *Cast Shadow* and *Multiple
Importance* are honoured.  What Cycles has and the core does not model is warned by name: light
nodes, the diffuse/glossy/… factors, custom cut-off distances, max bounces per light, lights
seen by camera rays or hidden from some ray types, light linking.

The world (its Ray Visibility > Camera honoured: off, camera rays that miss see black while the
world still lights the scene): a Background node's colour × strength (the scene's constant world light), or an
Environment Texture (equirectangular, default mapping) feeding its colour: the image's pixels
(linear RGB; 8-bit sRGB images are decoded) × strength.  Anything else is warned and rendered
black (as before).

Every quantity that can depend on ``p`` is listed by :func:`quantities` (flattened), so the
velocity machinery (``operators/parameter.py``) gives its ``d/dp`` like a mesh vertex's.
"""
from __future__ import annotations

import math

import numpy as np

from ..core import scene as cs
from .constant_nodes import NotConstant, fold_input
from .materials import output_node

EMISSION_SAMPLING = ("AUTO", "NONE", "FRONT", "BACK", "FRONT_BACK")


def _rgb(v) -> np.ndarray:
    return np.array(tuple(v)[:3], dtype=np.float64)


def _color(light) -> np.ndarray:
    c = _rgb(light.color)
    if getattr(light, "use_temperature", False):
        c = c * _rgb(light.temperature_color)
    return c


def _power(light) -> float:
    return float(light.energy) * 2.0 ** float(getattr(light, "exposure", 0.0))


def _flags(light) -> dict:
    cyc = getattr(light, "cycles", None)
    return {"normalize": bool(getattr(light, "normalize", True)),
            "mis": bool(getattr(cyc, "use_multiple_importance_sampling", True)) if cyc is not None else True,
            "shadow": bool(getattr(light, "use_shadow", True))}


def _node_factor(light, name: str, log) -> np.ndarray:
    """The colour factor of a light's node tree (Use Nodes): Cycles multiplies the light's colour
    × power by the Emission shader at its Light Output, Color × Strength, folded as constants
    (:func:`constant_nodes.fold_input`); an unconnected output emits nothing.  Anything else
    is warned about and left out (factor 1)."""
    if not getattr(light, "use_nodes", False) or light.node_tree is None:
        return np.ones(3)
    out = output_node(light.node_tree)
    if out is None:
        log.warn(f"light '{name}': its node tree has no Light Output; light nodes ignored (the light's "
                 f"colour × power is used)", key=("lnodes", name))
        return np.ones(3)
    sock = out.inputs.get("Surface")
    if sock is None or not sock.is_linked:
        return np.zeros(3)
    node = sock.links[0].from_node
    if node.bl_idname == "ShaderNodeEmission" and not node.mute:
        try:
            c = np.asarray(fold_input(node.inputs["Color"]), dtype=np.float64)
            return c * float(fold_input(node.inputs["Strength"]))
        except NotConstant as e:
            why = f"'{e.node.name}' ({e.node.bl_idname}) is not a constant"
    else:
        why = f"its Light Output is fed by '{node.name}' ({node.bl_idname}), not an Emission shader"
    log.warn(f"light '{name}': light nodes ignored ({why}; the light's colour × power is used)",
             key=("lnodes", name))
    return np.ones(3)


def _warn_unmodelled(obj, orig, light, name: str, log) -> None:
    """Warnings for what Cycles does with a light and the core does not."""
    for attr, label in (("diffuse_factor", "Diffuse"), ("specular_factor", "Glossy")):
        v = getattr(light, attr, 1.0)
        if abs(float(v) - 1.0) > 1e-6:
            log.warn(f"light '{name}': {label} factor {float(v):g} ignored (rendered as 1)", key=("lfactor", name, attr))
    if getattr(light, "use_custom_distance", False):
        log.warn(f"light '{name}': custom cut-off distance ignored", key=("lcut", name))
    cyc = getattr(light, "cycles", None)
    if cyc is not None and int(getattr(cyc, "max_bounces", 1024)) < 1024:
        log.warn(f"light '{name}': its max bounces ({cyc.max_bounces}) is ignored (the scene's is used)",
                 key=("lbounce", name))
    if getattr(orig, "visible_camera", False):
        log.warn(f"light '{name}': visible to camera rays in Cycles, not seen directly here", key=("lcam", name))
    for attr, label in (("visible_diffuse", "diffuse"), ("visible_glossy", "glossy")):
        if not getattr(orig, attr, True):
            log.warn(f"light '{name}': hidden from {label} rays in Cycles but lights everything here",
                     key=("lvis", name, attr))
    ll = getattr(orig, "light_linking", None)
    if ll is not None and (getattr(ll, "receiver_collection", None) is not None
                           or getattr(ll, "blocker_collection", None) is not None):
        log.warn(f"light '{name}': light linking ignored", key=("llink", name))


def gather_light(state, obj, orig, name: str, M: np.ndarray, log) -> None:
    """One light instance (evaluated object ``obj``, world matrix ``M``) into ``state``."""
    light = obj.data
    if light.type == "AREA" and getattr(getattr(light, "cycles", None), "is_portal", False):
        # a portal emits nothing in Cycles: it only guides the world light's sampling (noise)
        log.leave_out(name, "portal", "an area light set as a Portal emits nothing (in Cycles it only "
                                      "guides the world's sampling)")
        return
    _warn_unmodelled(obj, orig, light, name, log)
    common = {"power": _power(light), "color": _color(light) * _node_factor(light, name, log), **_flags(light)}
    if light.type in ("POINT", "SPOT"):
        d = {"position": M[:3, 3].copy(), "radius": float(light.shadow_soft_size),
             "soft_falloff": bool(getattr(light, "use_soft_falloff", True)), **common}
        if light.type == "POINT":
            state.points[name] = d
            return
        if getattr(light, "use_square", False):
            log.warn(f"spot light '{name}': square cone rendered round (Cycles' cone)", key=("lsquare", name))
        d.update(matrix=M[:3, :3].copy(), spot_size=float(light.spot_size), spot_blend=float(light.spot_blend))
        state.spots[name] = d
    elif light.type == "AREA":
        if float(light.spread) <= 1e-6:
            log.warn(f"area light '{name}': spread 0 (a collimated beam) rendered with spread 0.01°",
                     key=("lspread", name))
        state.areas[name] = {"matrix": M.copy(), "shape": light.shape, "size": float(light.size),
                             "size_y": float(light.size_y),
                             "spread": min(max(float(light.spread), math.radians(0.01)), math.pi),
                             **common}
        sh = np.linalg.norm(M[:3, :3], axis=0)
        if abs(float(M[:3, 0] @ M[:3, 1])) > 1e-6 * sh[0] * sh[1]:
            log.warn(f"area light '{name}': its object matrix is sheared; the light is the parallelogram it spans",
                     key=("lshear", name))
    elif light.type == "SUN":
        dvec = -M[:3, 2]
        common["strength"] = common.pop("power")
        state.suns[name] = {"direction": dvec / np.linalg.norm(dvec), "angle": float(light.angle), **common}
    else:
        log.warn(f"{light.type.lower()} light '{name}' is not supported and is left out", key=("ltype", name))
        log.leave_out(name, f"{light.type.lower()} light", "light type not supported by the core")


# ---------------------------------------------------------------------------------- the world
def _srgb_to_linear(c):
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def image_pixels(image, log, who: str) -> np.ndarray:
    """(H, W, 3) linear RGB of a Blender image, row 0 at the bottom (Blender's order)."""
    w, h = image.size
    if w == 0 or h == 0:
        raise ValueError(f"{who}: image '{image.name}' has no pixels (missing file?)")
    px = np.empty(w * h * image.channels, dtype=np.float32)
    image.pixels.foreach_get(px)
    px = px.reshape(h, w, image.channels).astype(np.float64)
    rgb = px[..., :3] if image.channels >= 3 else np.repeat(px[..., :1], 3, axis=2)
    cs_name = image.colorspace_settings.name
    if not image.is_float and cs_name == "sRGB":
        rgb = _srgb_to_linear(rgb)
    elif cs_name not in ("sRGB", "Linear Rec.709", "Linear", "Non-Color", "Raw", "Linear CIE-XYZ E", "Scene Linear"):
        log.warn(f"{who}: image '{image.name}' colour space '{cs_name}' read as linear", key=("imgcs", image.name))
    return rgb


def _linked_from(node, socket_name):
    s = node.inputs.get(socket_name)
    if s is None or not s.is_linked:
        return None
    return s.links[0].from_node


def gather_world(state, bscene, depsgraph, log, input_value) -> None:
    """``state.background`` (colour × strength of a Background node) or ``state.environment``
    (an Environment Texture on its colour).  ``input_value`` is the exporter's socket reader."""
    world = bscene.world
    state.background = np.zeros(3)
    state.environment = None
    # Film > Transparent: Cycles' camera rays that miss leave the pixel's colour 0 (alpha 0, the
    # colour premultiplied), while the world still lights the scene — the same as the world's
    # Ray Visibility > Camera off
    state.background_camera = not bool(getattr(bscene.render, "film_transparent", False))
    if world is None:
        return
    vis = getattr(world, "cycles_visibility", None)
    if vis is not None:
        # Camera off: camera rays that miss see black, the world still lights the scene (the
        # core's Scene.background_camera).  Cycles hides the world from the bounce rays of the
        # other kinds switched off too; the core does not
        state.background_camera = state.background_camera and bool(getattr(vis, "camera", True))
        off = [label for attr, label in (("diffuse", "Diffuse"), ("glossy", "Glossy"),
                                          ("transmission", "Transmission"))
               if not getattr(vis, attr, True)]
        if off:
            log.warn(f"world '{world.name}': Ray Visibility > {', '.join(off)} is off in Cycles, but "
                     f"those rays see the world here", key=("worldvis",))
    wt = world.node_tree
    if wt is None:
        state.background = _rgb(world.color)
        return
    out = output_node(wt)                  # the one Cycles renders from
    if out is None or not out.inputs["Surface"].is_linked:
        return
    node = out.inputs["Surface"].links[0].from_node
    if node.bl_idname != "ShaderNodeBackground":
        log.warn(f"world '{world.name}': surface is '{node.name}', not a plain Background node; the world "
                 f"is black", key=("worldnode",))
        return
    we = world.evaluated_get(depsgraph)
    node = we.node_tree.nodes[node.name]
    who = f"world {world.name}"
    strength = float(input_value(node, ("Strength",), log, who, "Strength", 1.0))
    tex = _linked_from(node, "Color")
    if tex is not None and tex.bl_idname == "ShaderNodeTexEnvironment" and tex.image is None and not tex.mute:
        log.warn(f"world '{world.name}': Environment Texture without an image; the world is Cycles' "
                 f"missing-texture magenta (1, 0, 1) × strength", key=("envimg",))
        state.background = np.array([1.0, 0.0, 1.0]) * strength
        return
    if tex is not None and tex.bl_idname == "ShaderNodeTexEnvironment" and tex.image is not None:
        if tex.projection != "EQUIRECTANGULAR":
            log.warn(f"world '{world.name}': environment projection {tex.projection} read as equirectangular",
                     key=("envproj",))
        if tex.interpolation not in ("Linear", "Smart"):
            log.warn(f"world '{world.name}': environment interpolation {tex.interpolation} read as Linear",
                     key=("envinterp",))
        if tex.inputs["Vector"].is_linked:
            log.warn(f"world '{world.name}': the environment's vector input (mapping) is ignored: default "
                     f"world directions are used", key=("envmap",))
        try:
            img = image_pixels(tex.image, log, f"world '{world.name}'")
        except ValueError as e:
            # Cycles renders an image it cannot load as magenta (1, 0, 1): a constant world
            log.warn(str(e) + "; the world is Cycles' missing-texture magenta (1, 0, 1) × strength",
                     key=("envimg",))
            state.background = np.array([1.0, 0.0, 1.0]) * strength
            return
        state.environment = {"name": tex.image.name, "image": img, "strength": strength}
        return
    c = input_value(node, ("Color",), log, who, "Color", np.zeros(3))
    state.background = np.asarray(c, dtype=np.float64) * strength


def apply_film_exposure(state, bscene) -> None:
    """Cycles' Film > Exposure: Cycles multiplies its image by it.  Light transport is linear in
    the emitters, so scaling every emitter — each light's power (a sun's strength), every
    material's emission, the world's colour or image strength — by it scales the radiance and,
    as they are read from these quantities, every derivative of it (each estimator, ``fd``'s
    renders at ``p0 ± h``, an exposure animated as ``p`` itself) and nothing geometric (flow,
    velocities, divergence of the velocity field).  ``state.film_exposure`` records it."""
    fe = float(getattr(getattr(bscene, "cycles", None), "film_exposure", 1.0))
    state.film_exposure = fe
    if fe == 1.0:
        return
    for group in (state.points, state.spots, state.areas):
        for d in group.values():
            d["power"] = d["power"] * fe
    for d in state.suns.values():
        d["strength"] = d["strength"] * fe
    state.background = np.asarray(state.background, dtype=np.float64) * fe
    if state.environment is not None:
        state.environment["strength"] = state.environment["strength"] * fe
    for m in state.materials.values():
        m["emission"] = np.asarray(m["emission"], dtype=np.float64) * fe


def emission_sampling(mat) -> str:
    """Cycles' *Emission Sampling* of a material (which sides next-event estimation samples)."""
    v = getattr(getattr(mat, "cycles", None), "emission_sampling", "AUTO")
    return v if v in EMISSION_SAMPLING else "AUTO"


# ---------------------------------------------------------------------------------- quantities
_FIELDS = {"points": ("position", "power", "color", "radius"),
           "spots": ("position", "power", "color", "radius", "matrix", "spot_size", "spot_blend"),
           "areas": ("matrix", "power", "color", "size", "size_y", "spread"),
           "suns": ("direction", "strength", "color", "angle")}
_TAG = {"points": "point", "spots": "spot", "areas": "area", "suns": "sun"}


def quantities(raw) -> dict:
    """``{name: float64 array}`` of every light and world quantity that can depend on ``p``."""
    q = {}
    for attr, fields in _FIELDS.items():
        for n, d in getattr(raw, attr).items():
            for f in fields:
                q[f"{_TAG[attr]}/{n}/{f}"] = np.atleast_1d(np.asarray(d[f], dtype=np.float64))
    q["world/background"] = np.asarray(raw.background, dtype=np.float64)
    if raw.environment is not None:
        q["world/environment_strength"] = np.array([raw.environment["strength"]])
    return q


def build(raw, deriv: dict) -> dict:
    """Keyword arguments of :class:`core.scene.Scene` for the lights and the world of ``raw``,
    with their derivatives from ``deriv`` (quantity name → d/dp; missing → 0)."""
    def d(name, like):
        v = deriv.get(name)
        like = np.asarray(like, dtype=np.float64)
        return np.zeros_like(like) if v is None else np.asarray(v, dtype=np.float64).reshape(like.shape)

    def ds(name):
        return float(d(name, [0.0])[0])

    flags = ("normalize", "mis", "shadow")
    points = [cs.PointLight(name=n, position=v["position"], power=v["power"], color=v["color"],
                            d_position=d(f"point/{n}/position", v["position"]), d_power=ds(f"point/{n}/power"),
                            d_color=d(f"point/{n}/color", v["color"]), radius=v["radius"],
                            d_radius=ds(f"point/{n}/radius"), soft_falloff=v["soft_falloff"],
                            **{k: v[k] for k in flags})
              for n, v in raw.points.items()]
    spots = [cs.SpotLight(name=n, position=v["position"], power=v["power"], color=v["color"],
                          d_position=d(f"spot/{n}/position", v["position"]), d_power=ds(f"spot/{n}/power"),
                          d_color=d(f"spot/{n}/color", v["color"]), radius=v["radius"],
                          d_radius=ds(f"spot/{n}/radius"), soft_falloff=v["soft_falloff"],
                          matrix=v["matrix"], d_matrix=d(f"spot/{n}/matrix", v["matrix"]),
                          spot_size=v["spot_size"], d_spot_size=ds(f"spot/{n}/spot_size"),
                          spot_blend=v["spot_blend"], d_spot_blend=ds(f"spot/{n}/spot_blend"),
                          **{k: v[k] for k in flags})
             for n, v in raw.spots.items()]
    areas = [cs.AreaLight(name=n, matrix_world=v["matrix"], d_matrix_world=d(f"area/{n}/matrix", v["matrix"]),
                          shape=v["shape"], size=v["size"], d_size=ds(f"area/{n}/size"), size_y=v["size_y"],
                          d_size_y=ds(f"area/{n}/size_y"), power=v["power"], d_power=ds(f"area/{n}/power"),
                          color=v["color"], d_color=d(f"area/{n}/color", v["color"]), spread=v["spread"],
                          d_spread=ds(f"area/{n}/spread"), **{k: v[k] for k in flags})
             for n, v in raw.areas.items()]
    suns = [cs.SunLight(name=n, direction=v["direction"], strength=v["strength"], color=v["color"],
                        d_direction=d(f"sun/{n}/direction", v["direction"]), d_strength=ds(f"sun/{n}/strength"),
                        d_color=d(f"sun/{n}/color", v["color"]), angle=v["angle"], d_angle=ds(f"sun/{n}/angle"),
                        **{k: v[k] for k in flags})
            for n, v in raw.suns.items()]
    env = None
    if raw.environment is not None:
        e = raw.environment
        env = cs.Environment(name=e["name"], image=e["image"], strength=e["strength"],
                             d_strength=ds("world/environment_strength"))
    return {"point_lights": points, "spot_lights": spots, "area_lights": areas, "sun_lights": suns,
            "background": raw.background, "d_background": d("world/background", raw.background),
            "environment": env, "background_camera": getattr(raw, "background_camera", True)}
