"""Exporter, materials: a Blender material's node tree → core BSDF nodes, image textures, UVs.

DESIGN §2 (Cycles' conventions), §9 (data flows one way).  What the core models
(:mod:`core.shading`):

* the Material Output's Surface (active Cycles output), flattened through **Mix Shader** (factor
  clamped to [0, 1]; the first shader gets ``1 − fac``) and **Add Shader** nodes into BSDF
  nodes with weights: **Principled BSDF** (Base Color, Metallic, Roughness, IOR, Specular IOR
  Level, Specular Tint, Diffuse Roughness, GGX / Multiscatter GGX, Emission Color × Strength),
  **Diffuse BSDF** (Color, Roughness → Oren–Nayar), **Glossy BSDF** (Color, Roughness, every
  distribution), **Metallic BSDF** (F82: Base Color, Edge Tint, Roughness), **Emission**;
* an **Image Texture** on a colour or roughness / metallic input (Color output; a float input
  reads its luminance), with its UV map (the render-active one), an optional **Mapping** node
  (Point / Texture / Vector) and UV Map / Texture Coordinate (UV) node, Closest / Linear /
  Cubic (Smart = Cubic) interpolation, the four extensions and the image's colour space (byte
  sRGB images are decoded after interpolation, as Cycles does; Non-Color data raw; float images
  scene-linear).  Pixels come from ``Image.pixels`` (Blender loads the file).

Everything else is approximated — an unknown shader node by a diffuse BSDF of its Color input
(grey 0.8 without one), an input linked to anything but a constant sub-tree (below) by its
unlinked value, an unmodelled Principled input
(transmission, coat, sheen, subsurface, alpha, anisotropy, thin film, a normal map) left out —
with one warning per material and node, naming both.

**Constant sub-trees are folded** (:func:`fold_input`), as Cycles folds them before rendering:
an input fed by RGB and Value nodes through Math, Mix (Float / Vector / Color, the legacy
MixRGB too), Map Range (Float), Clamp, Invert, Gamma, Bright/Contrast, Hue/Saturation/Value,
Combine / Separate XYZ and Color (RGB, HSV), Color Ramp and RGB Curves (Cycles' 256-entry
tables), node groups,
reroutes and muted nodes gets the value Cycles
computes, with Blender's implicit conversions (colour → float the luminance, float → colour
grey).  Anything else in such a sub-tree keeps the warning and the unlinked value.

Every number that may depend on ``p`` is a *quantity* (:func:`material_quantities`): the
exporter's velocity machinery differentiates it (Mix factors through the node weights, a
Mapping node through the texture's ``uv_matrix``).
"""
from __future__ import annotations

import math

import numpy as np

from ..core import scene as cs
from ..core.texture import RGB_TO_Y   # colour → float: Cycles' linear_rgb_to_gray

DEFAULT_ALBEDO = (0.8, 0.8, 0.8)
#: the Principled inputs the core models (everything else linked or non-default is reported)
_PRINCIPLED_IGNORED = (("Transmission Weight", 0.0, "transmission"), ("Coat Weight", 0.0, "coat"),
                       ("Sheen Weight", 0.0, "sheen"), ("Subsurface Weight", 0.0, "subsurface"),
                       ("Alpha", 1.0, "alpha"), ("Anisotropic", 0.0, "anisotropy"),
                       ("Thin Film Thickness", 0.0, "thin film"))
_TEXTURE_INPUT = {"Base Color": "color", "Color": "color", "Roughness": "roughness", "Metallic": "metallic"}
_BSDF_FIELDS = ("weight", "color", "roughness", "metallic", "ior", "specular_ior_level", "specular_tint",
                "diffuse_roughness")


def _rgb(v) -> np.ndarray:
    return np.array(tuple(v)[:3], dtype=np.float64)


def _output_node(tree, kind):
    """The output node Cycles uses (Blender's ``ntreeShaderOutputNode`` for target CYCLES): an
    output of target Cycles before one of target All, the active one among equals; an output for
    EEVEE only is never used."""
    best = None
    for n in tree.nodes:
        if n.bl_idname != kind:
            continue
        target = getattr(n, "target", "ALL")
        if target not in ("ALL", "CYCLES"):
            continue
        if best is None:
            best = n
            continue
        bt = getattr(best, "target", "ALL")
        if target == "CYCLES" and bt == "ALL":
            best = n
        elif (target == bt and getattr(n, "is_active_output", False)
              and not getattr(best, "is_active_output", False)):
            best = n
    return best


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


# ---------------------------------------------------------------- constant folding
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


class MaterialReader:
    """Reads one material; ``images`` is the export's image registry (name → texture dict),
    shared by every material so an image is read once per evaluation."""

    def __init__(self, mat, log, images: dict):
        self.mat, self.log, self.images = mat, log, images
        self._maps = []
        self.name = mat.original.name if getattr(mat, "original", None) is not None else mat.name
        self.bsdfs, self.emission = [], np.zeros(3)

    def warn(self, node, what: str, key):
        where = f"material '{self.name}'" + (f", node '{node.name}'" if node is not None else "")
        self.log.warn(f"{where}: {what}", key=("material", self.name, None if node is None else node.name, key))

    # ------------------------------------------------------------ the tree
    def read(self) -> dict:
        tree = self.mat.node_tree
        if tree is None:
            c = _rgb(self.mat.diffuse_color)
            return self._result([{"kind": "diffuse", "weight": 1.0, "color": c, "roughness": 0.0}], c)
        out = _output_node(tree, "ShaderNodeOutputMaterial")
        if out is None or not out.inputs["Surface"].is_linked:
            self.warn(None, "no connected Material Output; rendered black", "noout")
            return self._result([], np.zeros(3))
        for sock, what in (("Volume", "volume shader"), ("Displacement", "displacement")):
            s = out.inputs.get(sock)
            if s is not None and s.is_linked:
                self.warn(out, f"{what} ignored", sock)
        node, _ = _source(out.inputs["Surface"])
        if node is not None:
            self._shader(node, 1.0)
        # the reported diffuse colour; no BSDF at all (e.g. an Emission shader) reflects nothing
        albedo = next((b["color"] for b in self.bsdfs if b["kind"] in ("principled", "diffuse")),
                      self.bsdfs[0]["color"] if self.bsdfs else np.zeros(3))
        return self._result(self.bsdfs, albedo)

    def _result(self, bsdfs, albedo):
        return {"albedo": np.asarray(albedo, dtype=np.float64), "emission": self.emission.copy(), "bsdfs": bsdfs}

    def _shader(self, node, w: float):
        kind = node.bl_idname
        if node.mute:
            links = list(getattr(node, "internal_links", []))
            if links:
                nxt, _ = _source(links[0].from_socket)
                if nxt is not None:
                    self._shader(nxt, w)
            return
        if kind == "ShaderNodeMixShader":
            fac = min(max(float(self._value(node, "Fac", "Factor")), 0.0), 1.0)
            for sock, ww in ((node.inputs[1], 1.0 - fac), (node.inputs[2], fac)):
                nxt, _ = _source(sock)
                if nxt is not None:
                    self._shader(nxt, w * ww)
        elif kind == "ShaderNodeAddShader":
            for sock in (node.inputs[0], node.inputs[1]):
                nxt, _ = _source(sock)
                if nxt is not None:
                    self._shader(nxt, w)
        elif kind == "ShaderNodeBsdfPrincipled":
            self._principled(node, w)
        elif kind == "ShaderNodeBsdfDiffuse":
            self._begin(node)
            b = {"kind": "diffuse", "weight": w, "color": self._colour(node, "Color"),
                 "roughness": float(self._value(node, "Roughness"))}
            self.bsdfs.append({**b, "maps": self._maps})
        elif kind in ("ShaderNodeBsdfGlossy", "ShaderNodeBsdfAnisotropic"):   # one node since 4.0
            self._begin(node)
            if abs(float(self._value(node, "Anisotropy"))) > 1e-4:
                self.warn(node, "anisotropy ignored (rendered isotropic)", "aniso")
            b = {"kind": "glossy", "weight": w, "color": self._colour(node, "Color"),
                 "roughness": float(self._value(node, "Roughness")), "distribution": node.distribution}
            self.bsdfs.append({**b, "maps": self._maps})
        elif kind == "ShaderNodeBsdfMetallic":
            self._begin(node)
            if node.fresnel_type != "F82":
                self.warn(node, "Physical Conductor Fresnel rendered as F82 tint of its Base Color", "conductor")
            if abs(float(self._value(node, "Anisotropy"))) > 1e-4:
                self.warn(node, "anisotropy ignored (rendered isotropic)", "aniso")
            if float(self._value(node, "Thin Film Thickness")) > 0:
                self.warn(node, "thin film ignored", "thinfilm")
            b = {"kind": "metallic", "weight": w, "color": self._colour(node, "Base Color"),
                 "specular_tint": self._colour(node, "Edge Tint", texture=False),
                 "roughness": float(self._value(node, "Roughness")), "distribution": node.distribution}
            self.bsdfs.append({**b, "maps": self._maps})
        elif kind == "ShaderNodeEmission":
            self.emission = self.emission + w * self._colour(node, "Color", texture=False) * \
                float(self._value(node, "Strength"))
        else:
            colour = node.inputs.get("Color")
            if colour is not None and colour.type == "RGBA":
                c = self._colour(node, "Color", texture=False)
                self.warn(node, f"{kind} is not modelled; rendered as a diffuse BSDF of its Color", "unsupported")
            else:
                c = np.array(DEFAULT_ALBEDO)
                self.warn(node, f"{kind} is not modelled; rendered as diffuse grey 0.8", "unsupported")
            self.bsdfs.append({"kind": "diffuse", "weight": w, "color": c, "roughness": 0.0, "maps": []})

    def _principled(self, node, w):
        self._begin(node)
        b = {"kind": "principled", "weight": w, "distribution": node.distribution,
             "color": self._colour(node, "Base Color"),
             "metallic": float(self._value(node, "Metallic")),
             "roughness": float(self._value(node, "Roughness")),
             "ior": float(self._value(node, "IOR")),
             "specular_ior_level": float(self._value(node, "Specular IOR Level")),
             "specular_tint": self._colour(node, "Specular Tint", texture=False),
             "diffuse_roughness": float(self._value(node, "Diffuse Roughness"))}
        b["maps"] = self._maps
        ignored = []
        for sock, neutral, label in _PRINCIPLED_IGNORED:
            s = node.inputs.get(sock)
            if s is None:
                continue
            try:
                v = float(fold_input(s))      # a constant sub-tree at the neutral value is not a warning
            except NotConstant:
                v = math.inf
            if abs(v - neutral) > 1e-6:
                ignored.append(label)
        if ignored:
            self.warn(node, f"Principled BSDF inputs not modelled, left out: {', '.join(ignored)}", "principled")
        ec = self._colour(node, "Emission Color", texture=False)
        es = float(self._value(node, "Emission Strength"))
        self.emission = self.emission + w * ec * es
        self.bsdfs.append(b)

    def _begin(self, node):
        """Start reading a BSDF node: its texture maps collect in ``self._maps``."""
        self._maps = []
        n = node.inputs.get("Normal")
        if n is not None and n.is_linked:
            self.warn(node, "normal input (normal / bump map) ignored", "normal")

    # ------------------------------------------------------------ inputs
    def _value(self, node, *names):
        s = next((node.inputs.get(n) for n in names if node.inputs.get(n) is not None), None)
        if s is None:
            return 0.0
        if s.is_linked:
            src, out = _source(s)
            if src is not None and src.bl_idname == "ShaderNodeTexImage" and s.name in _TEXTURE_INPUT \
                    and out is not None and out.name == "Color" and self._texture(node, src, _TEXTURE_INPUT[s.name]):
                pass
            elif src is not None:
                v = self._folded(node, s, src, f"{float(s.default_value):g}")
                if v is not None:
                    return float(v)
        return float(s.default_value)

    def _colour(self, node, name, texture=True):
        s = node.inputs.get(name)
        if s is None:
            return np.array(DEFAULT_ALBEDO)
        if s.is_linked:
            src, out = _source(s)
            ok = texture and src is not None and src.bl_idname == "ShaderNodeTexImage" and out is not None \
                and out.name == "Color" and self._texture(node, src, "color")
            if not ok and src is not None:
                v = self._folded(node, s, src)
                if v is not None:
                    return np.asarray(v, dtype=np.float64)
        return _rgb(s.default_value)

    def _folded(self, node, s, src, unlinked: str = ""):
        """The constant sub-tree on input ``s`` folded as Cycles folds it (:func:`fold_input`),
        or None with the warning that its unlinked value is used instead."""
        try:
            return fold_input(s)
        except NotConstant as e:
            by = "" if e.node is src else f", fed by '{e.node.name}' ({e.node.bl_idname})"
            why = f": {e.why}" if e.why else ""
            self.warn(node, f"input '{s.name}' is linked to '{src.name}' ({src.bl_idname}){by}, which is not "
                            f"modelled{why}; its unlinked value {unlinked + ' ' if unlinked else ''}is used",
                      ("linked", s.name))
            return None

    # ------------------------------------------------------------ image textures
    def _texture(self, node, tex, inp: str) -> bool:
        """Record the Image Texture ``tex`` on input ``inp`` of ``node``; False if it cannot be
        (then the caller uses the unlinked value)."""
        img = tex.image
        if img is None:
            self.warn(tex, "Image Texture without an image; the input's unlinked value is used", "noimage")
            return False
        if tex.projection != "FLAT":
            self.warn(tex, f"projection {tex.projection} rendered as FLAT (UV)", "projection")
        if getattr(img, "source", "FILE") in ("SEQUENCE", "MOVIE", "TILED"):
            self.warn(tex, f"image source {img.source} read as a single still image", "source")
        key = image_entry(img, self.images, lambda msg, k: self.warn(tex, msg, k))
        if key is None:
            return False
        interp = {"Smart": "Cubic"}.get(tex.interpolation, tex.interpolation)
        matrix = self._uv_matrix(tex)
        self._maps.append({"image": key, "input": inp, "interpolation": interp, "extension": tex.extension,
                           "uv_matrix": matrix})
        return True

    def _uv_matrix(self, tex) -> np.ndarray:
        """The affine map (2,3) from the UV map to the texture coordinates, composed from the
        Mapping nodes between the UV source and the Image Texture's Vector input."""
        A = np.eye(3)
        t = np.zeros(3)
        sock = tex.inputs.get("Vector")
        while True:
            src, out = _source(sock)
            if src is None:
                break                                          # unlinked: the default UV map
            kind = src.bl_idname
            if kind == "ShaderNodeMapping" and not src.mute:
                M, m = _mapping_affine(src, lambda what, k: self.warn(src, what, k))
                A, t = A @ M, A @ m + t
                sock = src.inputs.get("Vector")
                continue
            if kind == "ShaderNodeTexCoord" and out is not None and out.name == "UV":
                break
            if kind == "ShaderNodeUVMap":
                if src.uv_map:
                    self.warn(src, f"UV map '{src.uv_map}' requested; the render-active UV map is used", "uvmap")
                break
            self.warn(tex, f"texture coordinates from '{src.name}' ({kind}{'' if out is None else ' ' + out.name}) "
                           f"are not modelled; the UV map is used", "coords")
            break
        return np.column_stack([A[:2, :2], t[:2]])


def _mapping_affine(node, warn):
    """``(M (3,3), m (3,))`` with ``out = M v + m`` for a Mapping node (Blender's XYZ Euler)."""
    from mathutils import Euler

    def vec(name):
        s = node.inputs.get(name)
        if s is None:
            return np.zeros(3) if name != "Scale" else np.ones(3)
        if s.is_linked:
            try:
                return np.asarray(fold_input(s), dtype=np.float64)
            except NotConstant as e:
                warn(f"input '{name}' is linked to '{e.node.name}' ({e.node.bl_idname}), which is not a "
                     f"constant; its unlinked value is used", ("linked", name))
        return np.array(tuple(s.default_value)[:3], dtype=np.float64)
    kind = node.vector_type
    R = np.array(Euler(tuple(vec("Rotation")), "XYZ").to_matrix(), dtype=np.float64) if node.inputs.get("Rotation") \
        is not None else np.eye(3)
    S, L = vec("Scale"), vec("Location")
    if kind == "POINT":
        return R @ np.diag(S), L
    if kind == "VECTOR":
        return R @ np.diag(S), np.zeros(3)
    if kind == "TEXTURE":
        inv = np.diag(np.divide(1.0, S, out=np.zeros(3), where=S != 0))
        return inv @ R.T, -(inv @ R.T @ L)
    warn(f"Mapping type {kind} is not a texture-coordinate mapping; ignored", "maptype")
    return np.eye(3), np.zeros(3)


def image_entry(img, images: dict, warn):
    """Read ``img`` into the registry ``images`` (once); its key, or None if it has no pixels."""
    key = img.name
    if key in images:
        return key
    w, h = int(img.size[0]), int(img.size[1])
    ch = int(img.channels)
    if w == 0 or h == 0 or ch == 0:
        warn(f"image '{img.name}' has no pixels (missing file?); the input's unlinked value is used", "nopixels")
        return None
    px = np.empty(w * h * ch, dtype=np.float32)
    img.pixels.foreach_get(px)
    px = px.reshape(h, w, ch)
    cs_name = img.colorspace_settings.name
    is_data = bool(getattr(img.colorspace_settings, "is_data", False)) or cs_name in ("Non-Color", "Raw")
    srgb = (not img.is_float) and (not is_data) and cs_name == "sRGB"
    if not img.is_float and not is_data and cs_name not in ("sRGB", "Linear Rec.709", "Linear", "Linear CIE-XYZ D65"):
        warn(f"image '{img.name}': colour space '{cs_name}' read as sRGB", ("colorspace", img.name))
        srgb = True
    if ch == 4 and not img.is_float and np.any(px[..., 3] < 1.0):
        # Cycles stores byte colour textures with associated alpha, premultiplied in 8 bits
        # (integer division), and un-associates only for a linked Alpha output (not modelled):
        # the Color output is the premultiplied colour (measured: 0.2 % on a Closest texture)
        c8, a8 = np.round(px[..., :3] * 255.0), np.round(px[..., 3:] * 255.0)
        px = np.concatenate([np.floor(c8 * a8 / 255.0) / 255.0, px[..., 3:]], axis=-1).astype(np.float32)
    images[key] = {"pixels": px[..., :3] if ch >= 3 else px[..., :1], "srgb": srgb}
    return key


def material_values(mat, log, images: dict | None = None) -> dict:
    """``{"albedo", "emission", "bsdfs"}`` of a (possibly evaluated) material, warning about
    what is approximated; textures are read into ``images``."""
    return MaterialReader(mat, log, {} if images is None else images).read()


def default_material() -> dict:
    """What Cycles renders on an empty slot or a mesh without material: Blender's default
    surface, a Principled BSDF at its defaults (base 0.8, roughness 0.5, IOR 1.5), not a
    plain diffuse (measured: identical to a new material's Principled in Cycles 5.0)."""
    return {"albedo": np.array(DEFAULT_ALBEDO), "emission": np.zeros(3),
            "bsdfs": [{"kind": "principled", "weight": 1.0, "distribution": "MULTI_GGX",
                       "color": np.array(DEFAULT_ALBEDO), "metallic": 0.0, "roughness": 0.5,
                       "ior": 1.5, "specular_ior_level": 0.5, "specular_tint": np.ones(3),
                       "diffuse_roughness": 0.0, "maps": []}]}


def textured(values: dict) -> bool:
    return any(b.get("maps") for b in values.get("bsdfs", []))


# ---------------------------------------------------------------- quantities, core objects
def material_quantities(name: str, values: dict) -> dict:
    """The material's numbers that may depend on ``p`` (for the velocity machinery)."""
    q = {f"material/{name}/albedo": np.asarray(values["albedo"], dtype=np.float64),
         f"material/{name}/emission": np.asarray(values["emission"], dtype=np.float64)}
    for k, b in enumerate(values.get("bsdfs", [])):
        for f in _BSDF_FIELDS:
            if f in b:
                q[f"material/{name}/bsdf/{k}/{f}"] = np.atleast_1d(np.asarray(b[f], dtype=np.float64))
        for j, m in enumerate(b.get("maps", [])):
            q[f"material/{name}/bsdf/{k}/map/{j}/uv_matrix"] = np.asarray(m["uv_matrix"], dtype=np.float64)
    return q


def core_material(name: str, values: dict, d, texture_index: dict) -> cs.Material:
    """:class:`core.scene.Material` from exported values; ``d(key, like)`` gives derivatives."""
    bsdfs = []
    for k, b in enumerate(values.get("bsdfs", [])):
        kw = {"kind": b["kind"], "distribution": b.get("distribution", "MULTI_GGX")}
        for f in _BSDF_FIELDS:
            if f in b:
                v = np.asarray(b[f], dtype=np.float64)
                dv = np.asarray(d(f"material/{name}/bsdf/{k}/{f}", np.atleast_1d(v)), dtype=np.float64)
                kw[f], kw["d_" + f] = (v, dv.reshape(v.shape)) if v.ndim else (float(v), float(dv.ravel()[0]))
        kw["maps"] = [cs.TextureMap(texture_index[m["image"]], m["input"], m["interpolation"], m["extension"],
                                    m["uv_matrix"], d(f"material/{name}/bsdf/{k}/map/{j}/uv_matrix", m["uv_matrix"]))
                      for j, m in enumerate(b.get("maps", []))]
        bsdfs.append(cs.Bsdf(**kw))
    return cs.Material(name=name, albedo=values["albedo"], emission=values["emission"],
                       d_albedo=d(f"material/{name}/albedo", values["albedo"]),
                       d_emission=d(f"material/{name}/emission", values["emission"]), bsdfs=bsdfs)


def core_textures(images: dict):
    """``([core.scene.Texture], {image name: index})``."""
    names = list(images)
    return [cs.Texture(n, images[n]["pixels"], images[n]["srgb"]) for n in names], {n: i for i, n in enumerate(names)}


def corner_uvs(me) -> np.ndarray | None:
    """(T,3,2) UVs of the render-active UV map at the corners of ``me.loop_triangles`` (None
    without a UV map)."""
    layers = me.uv_layers
    if not len(layers):
        return None
    layer = next((l for l in layers if l.active_render), layers.active or layers[0])
    uv = np.empty(len(me.loops) * 2, dtype=np.float32)
    layer.uv.foreach_get("vector", uv) if hasattr(layer, "uv") else layer.data.foreach_get("uv", uv)
    lt = me.loop_triangles
    loops = np.empty(len(lt) * 3, dtype=np.int32)
    lt.foreach_get("loops", loops)
    return uv.reshape(-1, 2)[loops].reshape(len(lt), 3, 2).astype(np.float64)
