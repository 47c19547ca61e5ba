"""Exporter, constant node sub-trees: the value Cycles uses for a shader input fed by nodes
that only compute constants (DESIGN §2: what Cycles renders).

Cycles folds such sub-trees before rendering (its ``ConstantFolder``); :func:`fold_input` does
the same for an input socket: RGB and Value nodes through Math, Mix (Float / Vector / Color, the
legacy MixRGB too), Map Range (Float), Clamp, Invert, Gamma, Bright/Contrast,
Hue/Saturation/Value, Combine / Separate XYZ and Color (RGB, HSV), Color Ramp and RGB Curves
(Cycles' 256-entry tables), node groups, reroutes and muted nodes, with Blender's implicit
conversions (colour → float the luminance, float → colour grey).  A node it does not fold
raises :class:`NotConstant` naming it; the caller (:mod:`.materials`, :mod:`.export`) then warns
and uses the input's unlinked value.
"""
from __future__ import annotations

import math

import numpy as np

from ..core.texture import RGB_TO_Y   # colour → float: Cycles' linear_rgb_to_gray


def _rgb(v) -> np.ndarray:
    return np.array(tuple(v)[:3], dtype=np.float64)


def _source(socket):
    """``(node, output socket)`` feeding ``socket`` through reroutes, or ``(None, None)``."""
    while socket is not None and socket.is_linked:
        link = socket.links[0]
        if not getattr(link, "is_valid", True) or getattr(link, "is_muted", False):
            return None, None
        node = link.from_node
        if node.bl_idname == "NodeReroute":
            socket = node.inputs[0]
            continue
        return node, link.from_socket
    return None, None


class NotConstant(Exception):
    """The sub-tree feeding a socket holds ``node``, which is not a constant the exporter folds."""

    def __init__(self, node, why: str = ""):
        super().__init__(why)
        self.node, self.why = node, why


_VEC = ("RGBA", "VECTOR")


def _convert(v, frm: str, to: str):
    """Blender/Cycles' implicit conversion of a value of socket type ``frm`` to ``to``: float →
    colour / vector is grey ``(v, v, v)``, colour → float the luminance, vector → float the
    average of its components (Cycles' ``ConvertNode``); colour ↔ vector keep the components."""
    if frm in _VEC and to in _VEC:
        return np.asarray(v, dtype=np.float64)
    if frm in _VEC:
        v = np.asarray(v, dtype=np.float64)
        return float(v @ RGB_TO_Y) if frm == "RGBA" else float(v.mean())
    if to in _VEC:
        return np.full(3, float(v))
    return float(v)


def _default(sock):
    v = sock.default_value
    try:
        return np.array(tuple(v)[:3], dtype=np.float64)
    except TypeError:
        return float(v)


def fold_input(sock, depth=(0, ())):
    """The value Cycles uses for the input socket ``sock`` (float, or (3,) for a colour or a
    vector): its unlinked value, or the constant sub-tree feeding it evaluated as Cycles folds it.
    Raises :class:`NotConstant` naming the first node that is not a constant this exporter folds
    (a texture, a coordinate, ...).  ``depth``: (nodes walked, the group nodes entered) — inside
    a node group its Group Input reads the group node's inputs, as Cycles expands groups."""
    if depth[0] > 64:
        raise NotConstant(sock.node, "the node chain is too deep")
    node, out = _source(sock)
    v = None if node is None else _linked_value(node, out, (depth[0] + 1, depth[1]))
    return _default(sock) if v is None else _convert(v, out.type, sock.type)


def _linked_value(node, out, depth):
    """The value of output ``out`` of ``node`` in ``out``'s type, or None when Cycles sees the
    link as unconnected: a muted node is Cycles' pass-through proxy of its internal link (each
    link converting to the muted output's type), and a muted node whose pass-through input is
    unlinked — or has none for ``out`` — leaves its consumer unconnected, at its own unlinked
    value (measured: a muted Math node of unlinked input 0.45 on an Emission Strength renders
    1, the Strength's own value)."""
    if not node.mute:
        try:
            return _node_output(node, out, depth)
        except (AttributeError, KeyError, TypeError, ValueError, IndexError) as e:
            # a node of another Blender version than the one this was checked on: not folded
            raise NotConstant(node, f"could not be read ({type(e).__name__})") from None
    link = next((l for l in getattr(node, "internal_links", ()) if l.to_socket.identifier == out.identifier), None)
    if link is None:
        return None
    n2, o2 = _source(link.from_socket)
    v = None if n2 is None else _linked_value(n2, o2, (depth[0] + 1, depth[1]))
    return None if v is None else _convert(v, o2.type, out.type)


def _inp(node, ident, depth):
    s = next((x for x in node.inputs if x.identifier == ident), None) or node.inputs.get(ident)
    if s is None:
        raise NotConstant(node, f"it has no input '{ident}'")
    return fold_input(s, depth)


def _node_output(node, out, depth):
    """The constant value of output ``out`` of ``node`` (its own socket type)."""
    kind = node.bl_idname
    if kind == "ShaderNodeGroup":
        tree = node.node_tree
        outs = [n for n in getattr(tree, "nodes", ()) if n.bl_idname == "NodeGroupOutput"]
        gout = next((n for n in outs if getattr(n, "is_active_output", False)), outs[0] if outs else None)
        sock = None if gout is None else next((x for x in gout.inputs if x.identifier == out.identifier), None)
        if sock is None:
            raise NotConstant(node, "a node group without that output")
        return fold_input(sock, (depth[0] + 1, depth[1] + (node,)))
    if kind == "NodeGroupInput":
        if not depth[1]:
            raise NotConstant(node, "a Group Input outside its group")
        outer = depth[1][-1]
        sock = next((x for x in outer.inputs if x.identifier == out.identifier), None)
        if sock is None:
            raise NotConstant(node, "a group input the group node lacks")
        return fold_input(sock, (depth[0] + 1, depth[1][:-1]))
    if kind == "ShaderNodeValToRGB":
        return _color_ramp(node, out, float(_inp(node, "Fac", depth)))
    if kind == "ShaderNodeRGBCurve":
        return _rgb_curves(node, float(_inp(node, "Fac", depth)), _inp(node, "Color", depth))
    if kind == "ShaderNodeValue":
        return float(out.default_value)
    if kind == "ShaderNodeRGB":
        return _default(out)
    if kind == "ShaderNodeMath":
        a, b, c = (float(fold_input(node.inputs[i], depth)) for i in range(3))
        r = _math(node.operation, a, b, c, node)
        return min(max(r, 0.0), 1.0) if node.use_clamp else r
    if kind == "ShaderNodeMix":
        return _mix_node(node, out, depth)
    if kind == "ShaderNodeMixRGB":
        # the legacy node: factor always clamped (Cycles' svm_mix_clamped_factor), Clamp = result
        t = min(max(float(_inp(node, "Fac", depth)), 0.0), 1.0)
        r = _blend(node.blend_type, t, _inp(node, "Color1", depth), _inp(node, "Color2", depth), node)
        return np.clip(r, 0.0, 1.0) if node.use_clamp else r
    if kind == "ShaderNodeMapRange":
        return _map_range(node, depth)
    if kind == "ShaderNodeClamp":
        v, lo, hi = (float(_inp(node, k, depth)) for k in ("Value", "Min", "Max"))
        if node.clamp_type == "RANGE" and lo > hi:
            lo, hi = hi, lo
        return min(max(v, lo), hi)
    if kind == "ShaderNodeInvert":
        f, c = float(_inp(node, "Fac", depth)), _inp(node, "Color", depth)
        return (1.0 - f) * c + f * (1.0 - c)
    if kind == "ShaderNodeGamma":
        c, g = _inp(node, "Color", depth), float(_inp(node, "Gamma", depth))
        if g == 0.0:
            return np.ones(3)
        return np.where(c > 0, np.power(np.maximum(c, 1e-300), g), c)
    if kind == "ShaderNodeBrightContrast":
        c, br, co = _inp(node, "Color", depth), float(_inp(node, "Bright", depth)), float(_inp(node, "Contrast", depth))
        return np.maximum((1.0 + co) * c + (br - 0.5 * co), 0.0)
    if kind == "ShaderNodeHueSaturation":
        c = _inp(node, "Color", depth)
        h, s, v, f = (float(_inp(node, k, depth)) for k in ("Hue", "Saturation", "Value", "Fac"))
        hsv = _rgb_to_hsv(c)
        hsv = np.array([math.fmod(hsv[0] + h + 0.5, 1.0), min(max(hsv[1] * s, 0.0), 1.0), hsv[2] * v])
        return np.maximum(f * _hsv_to_rgb(hsv) + (1.0 - f) * c, 0.0)
    if kind == "ShaderNodeCombineXYZ":
        return np.array([float(_inp(node, k, depth)) for k in ("X", "Y", "Z")])
    if kind == "ShaderNodeSeparateXYZ":
        return float(_inp(node, "Vector", depth)["XYZ".index(out.identifier)])
    if kind == "ShaderNodeCombineColor":
        c = np.array([float(_inp(node, k, depth)) for k in ("Red", "Green", "Blue")])
        if node.mode == "RGB":
            return c
        if node.mode == "HSV":
            return _hsv_to_rgb(c)
        raise NotConstant(node, f"mode {node.mode}")
    if kind == "ShaderNodeSeparateColor":
        c = _inp(node, "Color", depth)
        if node.mode == "HSV":
            c = _rgb_to_hsv(c)
        elif node.mode != "RGB":
            raise NotConstant(node, f"mode {node.mode}")
        return float(c[("Red", "Green", "Blue").index(out.identifier)])
    raise NotConstant(node)


#: Cycles' table size for colour ramps and curves (RAMP_TABLE_SIZE)
RAMP_TABLE_SIZE = 256


def _color_ramp(node, out, f: float):
    """Cycles' Color Ramp: Blender bakes the ramp into a table of ``RAMP_TABLE_SIZE`` entries
    (``evaluate(i / 255)``), and the kernel reads it at ``clamp(f, 0, 1) · 255`` with linear
    interpolation between entries unless the ramp's interpolation is Constant
    (``rgb_ramp_lookup``); Color or Alpha output."""
    ramp = node.color_ramp
    x = min(max(f, 0.0), 1.0) * (RAMP_TABLE_SIZE - 1)
    i = min(max(int(x), 0), RAMP_TABLE_SIZE - 1)
    t = x - i
    a = np.array(ramp.evaluate(i / (RAMP_TABLE_SIZE - 1)), dtype=np.float64)
    if ramp.interpolation != "CONSTANT" and t > 0.0:
        b = np.array(ramp.evaluate((i + 1) / (RAMP_TABLE_SIZE - 1)), dtype=np.float64)
        a = (1.0 - t) * a + t * b
    return float(a[3]) if out.identifier == "Alpha" else a[:3]


def _ramp_lookup(table, f, interpolate: bool, extrapolate: bool):
    """Cycles' ``rgb_ramp_lookup`` of a baked table (N, C) at ``f``."""
    n = len(table)
    if (0.0 <= f <= 1.0) or not extrapolate:
        x = min(max(f, 0.0), 1.0) * (n - 1)
        i = min(max(int(x), 0), n - 1)
        t = x - i
        a = table[i]
        if interpolate and t > 0.0:
            a = (1.0 - t) * a + t * table[min(i + 1, n - 1)]
        return a
    if f < 0.0:
        return table[0] + f * (table[0] - table[1]) * (n - 1)
    return table[-1] + (f - 1.0) * (table[-1] - table[-2]) * (n - 1)


def _rgb_curves(node, fac: float, color):
    """Cycles' RGB Curves: Blender bakes ``R(C(t))``, ``G(C(t))``, ``B(C(t))`` at
    ``RAMP_TABLE_SIZE`` points ``t`` over the curves' x range (the first and last points' x of
    all four curves), and the kernel looks each channel up at ``(c − min_x) / range`` —
    extrapolated linearly past the table when the mapping extends by extrapolation — then mixes
    with the input by Fac."""
    cm = node.mapping
    curves = list(cm.curves)
    if len(curves) < 4:
        raise NotConstant(node, "a curve mapping without its four curves")
    pts = [c.points for c in curves[:4] if len(c.points)]
    lo = min(float(p[0].location[0]) for p in pts)
    hi = max(float(p[len(p) - 1].location[0]) for p in pts)
    if not hi > lo:
        raise NotConstant(node, "an empty curve range")
    try:
        cm.initialize()
    except (AttributeError, RuntimeError):
        pass
    ts = lo + np.arange(RAMP_TABLE_SIZE) / (RAMP_TABLE_SIZE - 1) * (hi - lo)
    table = np.empty((RAMP_TABLE_SIZE, 3))
    for k, t in enumerate(ts):
        ci = cm.evaluate(curves[3], float(t))
        table[k] = [cm.evaluate(curves[j], ci) for j in range(3)]
    extrapolate = getattr(cm, "extend", "EXTRAPOLATED") == "EXTRAPOLATED"
    rel = (np.asarray(color, dtype=np.float64) - lo) / (hi - lo)
    out = np.array([_ramp_lookup(table[:, j], float(rel[j]), True, extrapolate) for j in range(3)])
    return (1.0 - fac) * np.asarray(color, dtype=np.float64) + fac * out


def _math(op, a, b, c, node):
    """Cycles' ``svm_math`` (kernel/svm/math_util.h: safe division, power and roots)."""
    if op == "ADD":
        return a + b
    if op == "SUBTRACT":
        return a - b
    if op == "MULTIPLY":
        return a * b
    if op == "DIVIDE":
        return a / b if b != 0.0 else 0.0
    if op == "MULTIPLY_ADD":
        return a * b + c
    if op == "POWER":
        if a < 0.0 and b != float(int(b)):
            return 0.0
        try:
            return float(a ** b)
        except (ZeroDivisionError, OverflowError):
            raise NotConstant(node, f"power {a:g} ** {b:g} is not finite") from None
    if op == "SQRT":
        return math.sqrt(a) if a > 0.0 else 0.0
    if op == "ABSOLUTE":
        return abs(a)
    if op == "MINIMUM":
        return min(a, b)
    if op == "MAXIMUM":
        return max(a, b)
    if op == "LESS_THAN":
        return 1.0 if a < b else 0.0
    if op == "GREATER_THAN":
        return 1.0 if a > b else 0.0
    if op == "SIGN":
        return float(np.sign(a))
    if op == "ROUND":
        return math.floor(a + 0.5)
    if op == "FLOOR":
        return float(math.floor(a))
    if op == "CEIL":
        return float(math.ceil(a))
    if op == "FRACT":
        return a - math.floor(a)
    raise NotConstant(node, f"Math operation {op}")


def _mix_node(node, out, depth):
    """The Mix node (Blender ≥ 3.4): Float / Vector (uniform or per-component factor) / Color
    with its blend mode, Clamp Factor and (colour) Clamp Result, as Cycles' MixFloat,
    MixVector(NonUniform) and MixColor nodes."""
    dt = node.data_type
    if dt == "RGBA":
        t = float(_inp(node, "Factor_Float", depth))
        if node.clamp_factor:
            t = min(max(t, 0.0), 1.0)
        r = _blend(node.blend_type, t, _inp(node, "A_Color", depth), _inp(node, "B_Color", depth), node)
        return np.clip(r, 0.0, 1.0) if node.clamp_result else r
    if dt == "FLOAT":
        t = float(_inp(node, "Factor_Float", depth))
        if node.clamp_factor:
            t = min(max(t, 0.0), 1.0)
        a, b = float(_inp(node, "A_Float", depth)), float(_inp(node, "B_Float", depth))
        return a * (1.0 - t) + b * t
    if dt == "VECTOR":
        t = _inp(node, "Factor_Vector" if node.factor_mode == "NON_UNIFORM" else "Factor_Float", depth)
        if node.clamp_factor:
            t = np.clip(t, 0.0, 1.0)
        a, b = _inp(node, "A_Vector", depth), _inp(node, "B_Vector", depth)
        return a * (1.0 - t) + b * t
    raise NotConstant(node, f"Mix data type {dt}")


def _blend(mode, t, c1, c2, node):
    """Cycles' ``svm_mix`` blend modes (kernel/svm/color_util.h) of colours ``c1`` (A) and
    ``c2`` (B) at factor ``t``."""
    c1, c2 = np.asarray(c1, dtype=np.float64), np.asarray(c2, dtype=np.float64)
    tm = 1.0 - t

    def lerp(x):
        return tm * c1 + t * x
    if mode == "MIX":
        return lerp(c2)
    if mode == "ADD":
        return lerp(c1 + c2)
    if mode == "MULTIPLY":
        return lerp(c1 * c2)
    if mode == "SUBTRACT":
        return lerp(c1 - c2)
    if mode == "SCREEN":
        return 1.0 - (tm + t * (1.0 - c2)) * (1.0 - c1)
    if mode == "DIVIDE":
        return np.where(c2 != 0.0, tm * c1 + t * c1 / np.where(c2 != 0.0, c2, 1.0), c1)
    if mode == "DIFFERENCE":
        return lerp(np.abs(c1 - c2))
    if mode == "EXCLUSION":
        return np.maximum(lerp(c1 + c2 - 2.0 * c1 * c2), 0.0)
    if mode == "DARKEN":
        return lerp(np.minimum(c1, c2))
    if mode == "LIGHTEN":
        return lerp(np.maximum(c1, c2))
    if mode == "OVERLAY":
        return np.where(c1 < 0.5, c1 * (tm + 2.0 * t * c2), 1.0 - (tm + 2.0 * t * (1.0 - c2)) * (1.0 - c1))
    if mode == "SOFT_LIGHT":
        scr = 1.0 - (1.0 - c2) * (1.0 - c1)
        return tm * c1 + t * ((1.0 - c1) * c2 * c1 + c1 * scr)
    if mode == "LINEAR_LIGHT":
        return c1 + t * (2.0 * c2 - 1.0)
    raise NotConstant(node, f"blend mode {mode}")


def _map_range(node, depth):
    """Cycles' ``svm_map_range`` (Float): Linear / Stepped / Smooth Step / Smoother Step, and
    Clamp (Linear and Stepped only) to the To range, either order."""
    if node.data_type != "FLOAT":
        raise NotConstant(node, f"Map Range data type {node.data_type}")
    v, f0, f1, t0, t1 = (float(_inp(node, k, depth)) for k in ("Value", "From Min", "From Max", "To Min", "To Max"))
    it = node.interpolation_type
    d = f1 - f0
    if it in ("LINEAR", "STEPPED"):
        x = (v - f0) / d if d != 0.0 else 0.0
        if it == "STEPPED":
            steps = float(_inp(node, "Steps", depth))
            x = math.floor(x * (steps + 1.0)) / steps if steps > 0.0 else 0.0
    elif it in ("SMOOTHSTEP", "SMOOTHERSTEP"):
        lo, hi, flip = (f1, f0, True) if f0 > f1 else (f0, f1, False)
        if v <= lo:
            x = 0.0
        elif v >= hi:
            x = 1.0
        else:
            u = (v - lo) / (hi - lo)
            x = u * u * (3.0 - 2.0 * u) if it == "SMOOTHSTEP" else u * u * u * (u * (u * 6.0 - 15.0) + 10.0)
        x = 1.0 - x if flip else x
    else:
        raise NotConstant(node, f"Map Range interpolation {it}")
    r = t0 + x * (t1 - t0)
    if node.clamp and it in ("LINEAR", "STEPPED"):
        lo, hi = min(t0, t1), max(t0, t1)
        r = min(max(r, lo), hi)
    return r


def _rgb_to_hsv(c):
    """Cycles' ``rgb_to_hsv`` (kernel/svm/color_util.h)."""
    r, g, b = (float(x) for x in c)
    cmax, cmin = max(r, g, b), min(r, g, b)
    cd = cmax - cmin
    s = cd / cmax if cmax != 0.0 else 0.0
    h = 0.0
    if s != 0.0:
        cr, cg, cb = (cmax - r) / cd, (cmax - g) / cd, (cmax - b) / cd
        h = (cb - cg) if r == cmax else (2.0 + cr - cb) if g == cmax else (4.0 + cg - cr)
        h /= 6.0
        if h < 0.0:
            h += 1.0
    return np.array([h, s, cmax])


def _hsv_to_rgb(hsv):
    """Cycles' ``hsv_to_rgb``."""
    h, s, v = (float(x) for x in hsv)
    if s == 0.0:
        return np.array([v, v, v])
    if h == 1.0:
        h = 0.0
    h *= 6.0
    i = math.floor(h)
    f = h - i
    p, q, t = v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f))
    return np.array([(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][min(int(i), 5)])
