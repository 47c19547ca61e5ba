"""Constant node sub-trees, folded as Cycles folds them, through the real bpy module.

A BSDF or world input fed by RGB / Value nodes through Math, Mix, Map Range, Clamp, Invert,
Gamma, Bright/Contrast, Hue/Saturation/Value, Combine / Separate XYZ and Color, reroutes and
muted nodes is a constant: Cycles folds it and renders its value.  Before, the exporter warned
and used the input's unlinked value (radiance 3–4 % off Cycles on such a material).

* Every node and mode folded is checked exactly against Cycles itself: a grid of emission
  quads, each with one constant sub-tree on its Emission Color or Strength, seen head-on, so a
  Cycles pixel inside a quad *is* the folded value (no noise, no light transport);
* a Principled material whose inputs are such sub-trees and a world whose colour is one,
  against Cycles' radiance (tent-filtered 4× reference, ``blender_util.render_cycles_tent``);
* a keyframed RGB node feeding Base Color through a Mix: the exporter's velocity machinery
  differentiates the folded value like any other material quantity.
"""
import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402

A_COL, B_COL = (0.8, 0.3, 0.55), (0.25, 0.6, 0.4)


def _by_id(sockets, key):
    """A socket by identifier (the Mix node's A / B / Factor sockets share names), else name."""
    return next((s for s in sockets if s.identifier == key), None) or sockets[key]


def _rgb(nt, c):
    n = nt.nodes.new("ShaderNodeRGB")
    n.outputs[0].default_value = (*c, 1.0)
    return n.outputs[0]


def _val(nt, v):
    n = nt.nodes.new("ShaderNodeValue")
    n.outputs[0].default_value = v
    return n.outputs[0]


def _mix(nt, blend, fac=0.6, a=A_COL, b=B_COL, clamp_factor=True, clamp_result=False):
    n = nt.nodes.new("ShaderNodeMix")
    n.data_type, n.blend_type, n.clamp_factor, n.clamp_result = "RGBA", blend, clamp_factor, clamp_result
    _by_id(n.inputs, "Factor_Float").default_value = fac
    nt.links.new(_rgb(nt, a), _by_id(n.inputs, "A_Color"))        # A linked to an RGB node, B unlinked
    _by_id(n.inputs, "B_Color").default_value = (*b, 1.0)
    return _by_id(n.outputs, "Result_Color")


def _math(nt, op, a=1.6, b=0.7, c=0.25, clamp=False):
    n = nt.nodes.new("ShaderNodeMath")
    n.operation, n.use_clamp = op, clamp
    nt.links.new(_val(nt, a), n.inputs[0])
    n.inputs[1].default_value, n.inputs[2].default_value = b, c
    return n.outputs[0]


def _map_range(nt, kind, v=0.7, lo=0.2, hi=1.2, to=(0.1, 2.0), clamp=False, steps=3.0):
    n = nt.nodes.new("ShaderNodeMapRange")
    n.interpolation_type, n.clamp = kind, clamp
    nt.links.new(_val(nt, v), n.inputs["Value"])
    for k, x in (("From Min", lo), ("From Max", hi), ("To Min", to[0]), ("To Max", to[1]), ("Steps", steps)):
        _by_id(n.inputs, k).default_value = x
    return n.outputs["Result"]


def _node(nt, kind, inputs, link=None, out=0, **props):
    """A node of ``kind`` with unlinked ``inputs``, ``link`` = {input: output socket}."""
    n = nt.nodes.new(kind)
    for k, v in props.items():
        setattr(n, k, v)
    for k, v in inputs.items():
        _by_id(n.inputs, k).default_value = v
    for k, s in (link or {}).items():
        nt.links.new(s, _by_id(n.inputs, k))
    return n.outputs[out] if isinstance(out, int) else _by_id(n.outputs, out)


def _legacy(nt, blend, fac, clamp):
    n = nt.nodes.new("ShaderNodeMixRGB")
    n.blend_type, n.use_clamp = blend, clamp
    n.inputs["Fac"].default_value = fac
    nt.links.new(_rgb(nt, A_COL), n.inputs["Color1"])
    n.inputs["Color2"].default_value = (*B_COL, 1.0)
    return n.outputs[0]


def _reroutes(nt):
    r1, r2 = nt.nodes.new("NodeReroute"), nt.nodes.new("NodeReroute")
    nt.links.new(_math(nt, "MULTIPLY"), r1.inputs[0])
    nt.links.new(r1.outputs[0], r2.inputs[0])
    return r2.outputs[0]


def _muted(nt, linked):
    n = nt.nodes.new("ShaderNodeMath")
    n.operation = "MULTIPLY"
    n.inputs[1].default_value = 3.0
    if linked:
        nt.links.new(_val(nt, 0.45), n.inputs[0])
    else:
        n.inputs[0].default_value = 0.45
    n.mute = True
    return n.outputs[0]


def _nested(nt):
    """A Mix whose B is a Math result (float → colour grey) and whose factor is a Separate XYZ."""
    m = nt.nodes.new("ShaderNodeMix")
    m.data_type, m.blend_type = "RGBA", "MULTIPLY"
    nt.links.new(_rgb(nt, A_COL), _by_id(m.inputs, "A_Color"))
    nt.links.new(_math(nt, "DIVIDE", 1.5, 2.0), _by_id(m.inputs, "B_Color"))
    sep = nt.nodes.new("ShaderNodeSeparateXYZ")
    nt.links.new(_node(nt, "ShaderNodeCombineXYZ", {"X": 0.1, "Y": 0.35, "Z": 0.9}), sep.inputs[0])
    nt.links.new(sep.outputs["Y"], _by_id(m.inputs, "Factor_Float"))
    return _by_id(m.outputs, "Result_Color")


def _hsv_round_trip(nt):
    """Separate Color (HSV) of an RGB node → Combine Color (HSV) with the hue shifted by a Math."""
    sep = _node(nt, "ShaderNodeSeparateColor", {}, {"Color": _rgb(nt, (0.7, 0.4, 0.2))}, mode="HSV").node
    comb = nt.nodes.new("ShaderNodeCombineColor")
    comb.mode = "HSV"
    add = nt.nodes.new("ShaderNodeMath")
    add.operation = "ADD"
    nt.links.new(sep.outputs["Red"], add.inputs[0])
    add.inputs[1].default_value = 0.25
    nt.links.new(add.outputs[0], comb.inputs["Red"])
    nt.links.new(sep.outputs["Green"], comb.inputs["Green"])
    nt.links.new(sep.outputs["Blue"], comb.inputs["Blue"])
    return comb.outputs[0]


def _ramp(nt, interpolation, fac, out="Color"):
    """A Color Ramp of three stops (0.1 red-ish, 0.55 green-ish with alpha 0.4, 0.9 blue-ish) at
    ``fac`` given by a Value node."""
    n = nt.nodes.new("ShaderNodeValToRGB")
    r = n.color_ramp
    r.interpolation = interpolation
    r.elements[0].position, r.elements[0].color = 0.1, (0.9, 0.2, 0.1, 1.0)
    r.elements[1].position, r.elements[1].color = 0.9, (0.1, 0.3, 0.8, 1.0)
    e = r.elements.new(0.55)
    e.color = (0.2, 0.8, 0.3, 0.4)
    nt.links.new(_val(nt, fac), n.inputs["Fac"])
    return n.outputs[out]


def _curves(nt, which, extend="HORIZONTAL", fac=1.0, color=(0.2, 0.5, 1.3)):
    """RGB Curves with a point added on curve ``which`` (3 = C, 0 = R) at (0.4, 0.7), the
    colour an RGB node (blue 1.3: past the curve's range)."""
    n = nt.nodes.new("ShaderNodeRGBCurve")
    cm = n.mapping
    cm.extend = extend
    cm.curves[which].points.new(0.4, 0.7)
    if which == 0:
        cm.curves[3].points[1].location = (1.0, 0.9)
    cm.update()
    n.inputs["Fac"].default_value = fac
    nt.links.new(_rgb(nt, color), n.inputs["Color"])
    return n.outputs[0]


_GROUPS = {}


def _group(nested=False):
    """A shader node group ``(Value a, Color c) → (Value a·2 + 0.1, Color c × a)``; ``nested``:
    one whose Value output goes through that group again."""
    key = "nested" if nested else "plain"
    if key in _GROUPS and _GROUPS[key].name in bpy.data.node_groups:
        return _GROUPS[key]
    g = bpy.data.node_groups.new(f"fold_{key}", "ShaderNodeTree")
    g.interface.new_socket("A", in_out="INPUT", socket_type="NodeSocketFloat").default_value = 0.35
    g.interface.new_socket("C", in_out="INPUT", socket_type="NodeSocketColor")
    g.interface.new_socket("Out", in_out="OUTPUT", socket_type="NodeSocketFloat")
    g.interface.new_socket("Col", in_out="OUTPUT", socket_type="NodeSocketColor")
    gi, go = g.nodes.new("NodeGroupInput"), g.nodes.new("NodeGroupOutput")
    src = gi.outputs[0]
    if nested:
        inner = g.nodes.new("ShaderNodeGroup")
        inner.node_tree = _group(False)
        g.links.new(gi.outputs[0], inner.inputs[0])
        src = inner.outputs[0]
    m = g.nodes.new("ShaderNodeMath")
    m.operation = "MULTIPLY_ADD"
    m.inputs[1].default_value, m.inputs[2].default_value = 2.0, 0.1
    g.links.new(src, m.inputs[0])
    g.links.new(m.outputs[0], go.inputs[0])
    mix = g.nodes.new("ShaderNodeMix")
    mix.data_type, mix.blend_type = "RGBA", "MULTIPLY"
    _by_id(mix.inputs, "Factor_Float").default_value = 1.0
    g.links.new(gi.outputs[1], _by_id(mix.inputs, "A_Color"))
    g.links.new(gi.outputs[0], _by_id(mix.inputs, "B_Color"))
    g.links.new(_by_id(mix.outputs, "Result_Color"), go.inputs[1])
    _GROUPS[key] = g
    return g


def _grouped(nt, nested=False, linked=True, out=0):
    n = nt.nodes.new("ShaderNodeGroup")
    n.node_tree = _group(nested)
    if linked:
        nt.links.new(_val(nt, 0.6), n.inputs[0])
    n.inputs[1].default_value = (0.5, 0.7, 0.9, 1.0)
    return n.outputs[out]


#: name → (builder of the output socket, "color" or "strength": which Emission input it feeds)
CASES = {
    "rgb": (lambda nt: _rgb(nt, (0.2, 0.5, 0.7)), "color"),
    "value_as_colour": (lambda nt: _val(nt, 0.35), "color"),
    "colour_as_float": (lambda nt: _rgb(nt, (0.9, 0.2, 0.1)), "strength"),
    **{f"mix_{b.lower()}": ((lambda b: lambda nt: _mix(nt, b))(b), "color")
       for b in ("MIX", "ADD", "MULTIPLY", "SUBTRACT", "SCREEN", "DIVIDE", "DIFFERENCE", "EXCLUSION", "DARKEN",
                 "LIGHTEN", "OVERLAY", "SOFT_LIGHT", "LINEAR_LIGHT")},
    "mix_factor_unclamped": (lambda nt: _mix(nt, "MIX", 1.3, clamp_factor=False), "color"),
    "mix_factor_clamped": (lambda nt: _mix(nt, "MIX", 1.3), "color"),
    "mix_add_clamp_result": (lambda nt: _mix(nt, "ADD", 0.9, clamp_result=True), "color"),
    "mix_float": (lambda nt: _node(nt, "ShaderNodeMix", {"Factor_Float": 0.3, "B_Float": 0.9},
                                   {"A_Float": _val(nt, 0.2)}, "Result_Float", data_type="FLOAT"), "strength"),
    "mix_vector_non_uniform": (lambda nt: _node(nt, "ShaderNodeMix", {"B_Vector": (0.9, 0.1, 0.5)},
                                                {"A_Vector": _node(nt, "ShaderNodeCombineXYZ", {"X": 0.2, "Y": 0.7,
                                                                                                "Z": 0.4}),
                                                 "Factor_Vector": _node(nt, "ShaderNodeCombineXYZ",
                                                                        {"X": 0.1, "Y": 0.5, "Z": 0.8})},
                                                "Result_Vector", data_type="VECTOR", factor_mode="NON_UNIFORM"),
                               "color"),
    "legacy_mixrgb_multiply_factor_1.4": (lambda nt: _legacy(nt, "MULTIPLY", 1.4, False), "color"),
    "legacy_mixrgb_add_clamped": (lambda nt: _legacy(nt, "ADD", 0.9, True), "color"),
    **{f"math_{op.lower()}": ((lambda op: lambda nt: _math(nt, op))(op), "strength")
       for op in ("ADD", "SUBTRACT", "MULTIPLY", "DIVIDE", "MULTIPLY_ADD", "POWER", "SQRT", "ABSOLUTE", "MINIMUM",
                  "MAXIMUM", "LESS_THAN", "GREATER_THAN", "SIGN", "ROUND", "FLOOR", "CEIL", "FRACT")},
    "math_add_clamped": (lambda nt: _math(nt, "ADD", clamp=True), "strength"),
    "math_divide_by_zero": (lambda nt: _math(nt, "DIVIDE", b=0.0), "strength"),
    "math_power_negative_base": (lambda nt: _math(nt, "POWER", a=-0.5, b=0.5), "strength"),
    "math_power_negative_base_integer": (lambda nt: _math(nt, "POWER", a=-0.7, b=2.0), "strength"),
    "map_range_linear": (lambda nt: _map_range(nt, "LINEAR"), "strength"),
    "map_range_linear_clamped": (lambda nt: _map_range(nt, "LINEAR", v=1.5, clamp=True), "strength"),
    "map_range_linear_reversed_clamped": (lambda nt: _map_range(nt, "LINEAR", v=1.5, to=(2.0, 0.1), clamp=True),
                                          "strength"),
    # (0.75: off the floor step; at 0.7 float64 and Cycles' float32 land on either side of it)
    "map_range_stepped": (lambda nt: _map_range(nt, "STEPPED", v=0.75), "strength"),
    "map_range_smoothstep": (lambda nt: _map_range(nt, "SMOOTHSTEP"), "strength"),
    "map_range_smootherstep_reversed": (lambda nt: _map_range(nt, "SMOOTHERSTEP", lo=1.2, hi=0.2), "strength"),
    "clamp_minmax": (lambda nt: _node(nt, "ShaderNodeClamp", {"Min": 0.2, "Max": 0.6}, {"Value": _val(nt, 0.9)},
                                      clamp_type="MINMAX"), "strength"),
    "clamp_range_reversed": (lambda nt: _node(nt, "ShaderNodeClamp", {"Min": 0.6, "Max": 0.2},
                                              {"Value": _val(nt, 0.9)}, clamp_type="RANGE"), "strength"),
    "invert": (lambda nt: _node(nt, "ShaderNodeInvert", {"Fac": 0.7}, {"Color": _rgb(nt, A_COL)}), "color"),
    "gamma": (lambda nt: _node(nt, "ShaderNodeGamma", {"Gamma": 2.2}, {"Color": _rgb(nt, A_COL)}), "color"),
    "bright_contrast": (lambda nt: _node(nt, "ShaderNodeBrightContrast", {"Bright": 0.1, "Contrast": 0.4},
                                         {"Color": _rgb(nt, A_COL)}), "color"),
    "hue_saturation_value": (lambda nt: _node(nt, "ShaderNodeHueSaturation", {"Hue": 0.8, "Saturation": 1.5,
                                                                              "Value": 0.8, "Fac": 0.9},
                                              {"Color": _rgb(nt, A_COL)}), "color"),
    "combine_color_rgb": (lambda nt: _node(nt, "ShaderNodeCombineColor", {"Green": 0.6, "Blue": 0.1},
                                           {"Red": _val(nt, 0.3)}), "color"),
    "hsv_round_trip": (_hsv_round_trip, "color"),
    "separate_color_green": (lambda nt: _node(nt, "ShaderNodeSeparateColor", {}, {"Color": _rgb(nt, A_COL)},
                                              out="Green"), "strength"),
    "reroutes": (_reroutes, "strength"),
    "muted_math_linked": (lambda nt: _muted(nt, True), "strength"),
    "muted_math_unlinked": (lambda nt: _muted(nt, False), "strength"),
    "nested": (_nested, "color"),
    **{f"ramp_{i.lower()}_{f}": ((lambda i, f: lambda nt: _ramp(nt, i, f))(i, f), "color")
       for i in ("LINEAR", "EASE", "CONSTANT", "B_SPLINE", "CARDINAL") for f in (0.05, 0.3137, 0.72)},
    "ramp_alpha": (lambda nt: _ramp(nt, "LINEAR", 0.5, "Alpha"), "strength"),
    "curves_c": (lambda nt: _curves(nt, 3), "color"),
    "curves_r_and_c": (lambda nt: _curves(nt, 0), "color"),
    "curves_c_extrapolated": (lambda nt: _curves(nt, 3, "EXTRAPOLATED"), "color"),
    "curves_c_fac_0.6": (lambda nt: _curves(nt, 3, fac=0.6, color=(0.33, 0.61, 0.05)), "color"),
    "group_value_linked": (lambda nt: _grouped(nt), "strength"),
    "group_value_unlinked": (lambda nt: _grouped(nt, linked=False), "strength"),
    "group_colour": (lambda nt: _grouped(nt, out=1), "color"),
    "group_nested": (lambda nt: _grouped(nt, nested=True), "strength"),
}
COLS = 12


def emission_grid():
    """One unit emission quad per case on a grid (12 columns), a camera straight above whose
    view is the grid exactly (4 × 4 px a quad); a black world."""
    sc = bu.reset_scene((COLS * 4, 4 * math.ceil(len(CASES) / COLS)))
    rows = math.ceil(len(CASES) / COLS)
    for k, (name, (build, where)) in enumerate(CASES.items()):
        m = bpy.data.materials.new(name)
        nt = m.node_tree
        for nd in list(nt.nodes):
            nt.nodes.remove(nd)
        out = nt.nodes.new("ShaderNodeOutputMaterial")
        em = nt.nodes.new("ShaderNodeEmission")
        em.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
        em.inputs["Strength"].default_value = 1.0
        nt.links.new(build(nt), em.inputs["Color" if where == "color" else "Strength"])
        nt.links.new(em.outputs[0], out.inputs["Surface"])
        i, j = k % COLS, k // COLS
        bu.add_plane(name, 1.0, m, (i + 0.5, rows - j - 0.5, 0.0))
    cam = bu.add_camera((COLS / 2, rows / 2, 10.0), (COLS / 2, rows / 2, 0.0), lens=36.0 * 10.0 / max(COLS, rows))
    cam.rotation_euler = (0.0, 0.0, 0.0)
    return sc, rows


def test_every_folded_node_gives_the_value_cycles_renders(tmp_path):
    """Each constant sub-tree of ``CASES`` folded by the exporter equals what Cycles renders on
    an emission quad (its Color × Strength, seen head-on: the pixel is the value), to float32
    rounding (RGB Curves 3e-6, B-spline and Cardinal Color Ramps 7e-5).  Before, every case but the unlinked ones was warned about and the socket's
    unlinked value (white, strength 1) used: off by 0.68 on the median case, 1.7 on the worst."""
    sc, rows = emission_grid()
    scene, log = bu.export(parameter="FRAME", p0=1.0)
    ref = bu.render_cycles(str(tmp_path / "grid.exr"), spp=4)
    emission = {m.name: np.asarray(m.emission, float) for m in scene.materials}
    errors = {}
    for k, name in enumerate(CASES):
        i, j = k % COLS, k // COLS
        px = ref[4 * j + 1:4 * j + 3, 4 * i + 1:4 * i + 3].reshape(-1, 3)
        assert np.ptp(px, axis=0).max() < 1e-6, (name, px)      # the quad covers those pixels
        errors[name] = float(np.abs(emission[name] - px[0]).max())
    worst = max(errors, key=errors.get)
    print(f"\n[fold] {len(CASES)} cases, worst |ours − Cycles| {errors[worst]:.2e} ({worst}); "
          f"median {np.median(list(errors.values())):.2e}")
    # B-spline and Cardinal ramps: Blender's table for Cycles is 5e-5 … 7e-5 from ramp.evaluate()
    # at some entries (where it comes from is not found); RGB Curves 3e-6 (float32 tables and
    # extrapolation); everything else to float32 rounding
    tol = {k: (1e-4 if k.startswith(("ramp_b_spline", "ramp_cardinal")) else 1e-5 if k.startswith("curves")
               else 2e-6) for k in CASES}
    bad = {k: v for k, v in errors.items() if v > tol[k] * max(1.0, float(np.abs(emission[k]).max()))}
    assert not bad, bad
    assert not [w for w in log.warnings if "is linked" in w], log.warnings


# ------------------------------------------------------------------ radiance against Cycles
RES = (32, 24)


def _multiply_mix(nt, factor):
    """A Mix node (Color, Multiply) of factor ``factor`` in the tree ``nt``."""
    mix = nt.nodes.new("ShaderNodeMix")
    mix.data_type, mix.blend_type = "RGBA", "MULTIPLY"
    _by_id(mix.inputs, "Factor_Float").default_value = factor
    return mix


def folded_scene():
    """A Principled plane under a point light and a blue world, every colour and float input of
    both a constant sub-tree whose value is far from the socket's unlinked one: Base Color =
    Mix (Multiply, 0.8) of two RGB nodes, Roughness = Value 0.5 × 0.5 (Math), Metallic = Map
    Range of a Value, Specular Tint = Invert of an RGB node; the world's Color a Mix of RGB
    nodes, its Strength a Value through a reroute."""
    sc = bu.reset_scene(RES)
    m = bpy.data.materials.new("folded")
    nt = m.node_tree
    p = nt.nodes["Principled BSDF"]
    mix = _multiply_mix(nt, 0.8)
    nt.links.new(_rgb(nt, (0.9, 0.5, 0.2)), _by_id(mix.inputs, "A_Color"))
    nt.links.new(_rgb(nt, (0.7, 0.9, 0.6)), _by_id(mix.inputs, "B_Color"))
    nt.links.new(_by_id(mix.outputs, "Result_Color"), p.inputs["Base Color"])
    nt.links.new(_math(nt, "MULTIPLY", 0.5, 0.5), p.inputs["Roughness"])
    nt.links.new(_map_range(nt, "LINEAR", v=0.45, lo=0.0, hi=1.0, to=(0.0, 0.6)), p.inputs["Metallic"])
    nt.links.new(_node(nt, "ShaderNodeInvert", {"Fac": 1.0}, {"Color": _rgb(nt, (0.1, 0.4, 0.7))}),
                 p.inputs["Specular Tint"])
    bu.add_plane("Plane", 8.0, m)
    bu.add_camera((0, -3, 2), (0, 0, 0), 35.0)
    bu.add_point_light((0.0, 2.0, 1.5), 300.0)
    wn = sc.world.node_tree
    bg = wn.nodes["Background"]
    wmix = wn.nodes.new("ShaderNodeMix")
    wmix.data_type = "RGBA"
    _by_id(wmix.inputs, "Factor_Float").default_value = 0.5
    nt2 = wn
    nt2.links.new(_rgb(nt2, (0.1, 0.2, 0.5)), _by_id(wmix.inputs, "A_Color"))
    nt2.links.new(_rgb(nt2, (0.3, 0.4, 0.9)), _by_id(wmix.inputs, "B_Color"))
    nt2.links.new(_by_id(wmix.outputs, "Result_Color"), bg.inputs["Color"])
    rr = wn.nodes.new("NodeReroute")
    nt2.links.new(_val(nt2, 0.6), rr.inputs[0])
    nt2.links.new(rr.outputs[0], bg.inputs["Strength"])
    return sc


def test_a_principled_material_and_a_world_of_constant_nodes_render_as_in_cycles(tmp_path):
    """The scene of :func:`folded_scene`.  Before, each linked input was a warning and its
    unlinked value was rendered (base 0.8 grey, roughness 0.5, metallic 0, white tint, a black
    world of strength 1): radiance 28 % off Cycles on the mean, 105 % in the worst 8×8 block.
    Now the folded values: 0.01 % / 0.26 %, and no warning."""
    folded_scene()
    res, err = bu.run_operator(parameter="FRAME", p0=1.0, spp=64, estimators={"INTERIOR"}, output_dir="",
                               max_bounces=0)
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images, report as results
    mine = np.asarray(images.get_image("radiance"), float)
    ref = bu.render_cycles_tent(str(tmp_path / "c.exr"), spp=256)
    mean_rel, worst = bu.compare(mine, ref)
    print(f"\n[fold] principled + world of constant nodes vs Cycles: mean {mean_rel:.4f}, worst 8x8 block {worst:.4f}")
    assert mean_rel < 0.005 and worst < 0.03, (mean_rel, worst)
    warned = [w for w in results.warnings(bpy.context.scene.path_warp) if "linked" in w]
    assert not warned, warned


# ------------------------------------------------------------------ derivatives
def test_a_keyframed_node_inside_a_constant_sub_tree_has_its_derivative():
    """An RGB node keyframed (frame 1 → 3, linear) feeding Base Color through a Mix (Multiply,
    factor 0.5, B = (0.5, 1, 0.2)), and a keyframed Value node × 0.5 (Math) on Roughness; p =
    the frame, p0 = 2.  The exporter's velocity machinery differentiates the folded values
    like any material quantity: ``d_color`` = dA/dp × (1 − t + t B), ``d_roughness`` = dv/dp ×
    0.5.  Before, both were 0 (the unlinked values do not move) and so was every gradient."""
    sc = bu.reset_scene(RES)
    m = bpy.data.materials.new("keyed")
    nt = m.node_tree
    p = nt.nodes["Principled BSDF"]
    mix = _multiply_mix(nt, 0.5)
    a = _rgb(nt, (0.2, 0.4, 0.6))
    nt.links.new(a, _by_id(mix.inputs, "A_Color"))
    _by_id(mix.inputs, "B_Color").default_value = (0.5, 1.0, 0.2, 1.0)
    nt.links.new(_by_id(mix.outputs, "Result_Color"), p.inputs["Base Color"])
    v = nt.nodes.new("ShaderNodeValue")
    rough = nt.nodes.new("ShaderNodeMath")
    rough.operation = "MULTIPLY"
    rough.inputs[1].default_value = 0.5
    nt.links.new(v.outputs[0], rough.inputs[0])
    nt.links.new(rough.outputs[0], p.inputs["Roughness"])
    for f, col, val in ((1, (0.2, 0.4, 0.6), 0.4), (3, (0.6, 0.5, 0.2), 1.0)):
        a.default_value = (*col, 1.0)
        a.keyframe_insert("default_value", frame=f)
        v.outputs[0].default_value = val
        v.outputs[0].keyframe_insert("default_value", frame=f)
    bu.set_interpolation(nt, "LINEAR")
    bu.add_plane("Plane", 8.0, m)
    bu.add_camera((0, -3, 2), (0, 0, 0), 35.0)
    bu.add_point_light((0.0, 2.0, 1.5), 300.0)
    sc.frame_set(2)
    scene, log = bu.export(parameter="FRAME", p0=2.0)
    b = next(mm for mm in scene.materials if mm.name == "keyed").bsdfs[0]
    dA = (np.array([0.6, 0.5, 0.2]) - np.array([0.2, 0.4, 0.6])) / 2.0
    want = dA * (1.0 - 0.5 + 0.5 * np.array([0.5, 1.0, 0.2]))
    print(f"\n[fold] d_color {np.round(b.d_color, 6)} (want {np.round(want, 6)}), d_roughness {b.d_roughness:.6f} "
          f"(want 0.15)")
    np.testing.assert_allclose(b.color, np.array([0.4, 0.45, 0.4]) * (0.5 + 0.5 * np.array([0.5, 1.0, 0.2])),
                               atol=1e-6)
    np.testing.assert_allclose(b.d_color, want, atol=1e-5)
    assert abs(b.d_roughness - 0.15) < 1e-5, b.d_roughness


def test_a_sub_tree_that_is_not_constant_keeps_the_warning_naming_the_node_that_blocks_it():
    """A Mix (Multiply) on Base Color whose B is a Noise Texture is not a constant: the export
    warns, naming the Mix and the Noise Texture, and uses the unlinked Base Color (as before for
    every linked input); a Principled Coat Weight fed by a Value node of 0 is the neutral value
    and is not reported as coat."""
    bu.reset_scene(RES)
    m = bpy.data.materials.new("noisy")
    nt = m.node_tree
    p = nt.nodes["Principled BSDF"]
    p.inputs["Base Color"].default_value = (0.1, 0.2, 0.3, 1.0)
    mix = nt.nodes.new("ShaderNodeMix")
    mix.data_type, mix.blend_type = "RGBA", "MULTIPLY"
    noise = nt.nodes.new("ShaderNodeTexNoise")
    nt.links.new(noise.outputs["Color"], _by_id(mix.inputs, "B_Color"))
    nt.links.new(_by_id(mix.outputs, "Result_Color"), p.inputs["Base Color"])
    nt.links.new(_val(nt, 0.0), p.inputs["Coat Weight"])
    bu.add_plane("Plane", 8.0, m)
    bu.add_camera((0, -3, 2), (0, 0, 0), 35.0)
    bu.add_point_light((0.0, 2.0, 1.5), 300.0)
    scene, log = bu.export(parameter="FRAME", p0=1.0)
    w = [x for x in log.warnings if "material 'noisy'" in x]
    assert len(w) == 1 and "'Base Color'" in w[0] and "'Mix'" in w[0] and "'Noise Texture'" in w[0], w
    b = next(mm for mm in scene.materials if mm.name == "noisy").bsdfs[0]
    np.testing.assert_allclose(b.color, [0.1, 0.2, 0.3], atol=1e-7)


def test_a_value_node_as_the_data_path_has_its_gradient(tmp_path):
    """p = a Value node's value reached from the object (``active_material.node_tree.nodes
    ["Rough"].outputs[0].default_value``, 0.6), × 0.5 by a Math node on Roughness.  Before,
    the Roughness stayed at its unlinked 0.5 whatever p: grad_fd and grad_interior were exactly
    0.  Now ``d_roughness`` = 0.5 and grad_interior agrees with grad_fd (0.8 % in 8×8-block
    L2 at 16 samples)."""
    bu.reset_scene(RES)
    m = bpy.data.materials.new("vp")
    nt = m.node_tree
    v = nt.nodes.new("ShaderNodeValue")
    v.name = "Rough"
    v.outputs[0].default_value = 0.6
    rough = nt.nodes.new("ShaderNodeMath")
    rough.operation = "MULTIPLY"
    rough.inputs[1].default_value = 0.5
    nt.links.new(v.outputs[0], rough.inputs[0])
    nt.links.new(rough.outputs[0], nt.nodes["Principled BSDF"].inputs["Roughness"])
    ob = bu.add_plane("Plane", 8.0, m)
    bu.add_camera((0, -3, 2), (0, 0, 0), 35.0)
    bu.add_point_light((0.0, 2.0, 1.5), 300.0)
    path = 'active_material.node_tree.nodes["Rough"].outputs[0].default_value'
    scene, log = bu.export(parameter="PROPERTY", target=ob, data_path=path, p0=0.6, fd_step=0.05)
    b = scene.materials[0].bsdfs[0]
    assert abs(b.roughness - 0.3) < 1e-6 and abs(b.d_roughness - 0.5) < 1e-5, (b.roughness, b.d_roughness)
    res, err = bu.run_operator(parameter="PROPERTY", target=ob, data_path=path, p0=0.6, fd_step=0.05, spp=16,
                               estimators={"FD", "INTERIOR"}, output_dir="")
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images
    fd = np.asarray(images.get_image("grad_fd"), float)
    gi = np.asarray(images.get_image("grad_interior"), float)
    rel = bu.block_rel(gi, fd)
    print(f"\n[fold] Value node as p: grad_interior vs grad_fd, 8x8-block L2 {rel:.4f}; max |grad_fd| {np.abs(fd).max():.3g}")
    assert np.abs(fd).max() > 1.0 and rel < 0.03, (np.abs(fd).max(), rel)
