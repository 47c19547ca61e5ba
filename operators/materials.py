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

**Constant sub-trees are folded** (:func:`.constant_nodes.fold_input`), as Cycles folds them before rendering:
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
from .constant_nodes import NotConstant, _source, fold_input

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


def output_node(tree):
    """The output node Cycles renders ``tree`` (a material's or the world's) from, or None:
    Blender's own rule (``NodeTree.get_output_node("CYCLES")``: an output of target Cycles before
    one of target All, the active one among equals, never an EEVEE-only one)."""
    return tree.get_output_node("CYCLES")


class MaterialReader:
    """Reads one material; ``images`` is the export's image registry (name → texture dict),
    shared by every material so an image is read once per evaluation."""

    def __init__(self, mat, log, images: dict):
        self.mat, self.log, self.images = mat, log, images
        self._maps = []
        self.name = mat.original.name if getattr(mat, "original", None) is not None else mat.name
        self.bsdfs, self.emission = [], np.zeros(3)
        #: the group nodes entered to reach the node being read (Cycles expands node groups):
        #: inside one, a Group Input reads the group node's inputs
        self._groups = ()

    def warn(self, node, what: str, key):
        where = f"material '{self.name}'" + (f", node '{node.name}'" if node is not None else "")
        self.log.warn(f"{where}: {what}", key=("material", self.name, None if node is None else node.name, key))

    # ------------------------------------------------------------ the tree
    def read(self) -> dict:
        tree = self.mat.node_tree
        if tree is None:
            c = _rgb(self.mat.diffuse_color)
            return self._result([{"kind": "diffuse", "weight": 1.0, "color": c, "roughness": 0.0}], c)
        out = output_node(tree)
        if out is None or not out.inputs["Surface"].is_linked:
            self.warn(None, "no connected Material Output; rendered black", "noout")
            return self._result([], np.zeros(3))
        for sock, what in (("Volume", "volume shader"), ("Displacement", "displacement")):
            s = out.inputs.get(sock)
            if s is not None and s.is_linked:
                self.warn(out, f"{what} ignored", sock)
        node, sock = _source(out.inputs["Surface"])
        if node is not None:
            self._shader(node, 1.0, sock)
        # the reported diffuse colour; no BSDF at all (e.g. an Emission shader) reflects nothing
        albedo = next((b["color"] for b in self.bsdfs if b["kind"] in ("principled", "diffuse")),
                      self.bsdfs[0]["color"] if self.bsdfs else np.zeros(3))
        return self._result(self.bsdfs, albedo)

    def _result(self, bsdfs, albedo):
        return {"albedo": np.asarray(albedo, dtype=np.float64), "emission": self.emission.copy(), "bsdfs": bsdfs}

    def _shader(self, node, w: float, out=None):
        kind = node.bl_idname
        if kind == "ShaderNodeGroup" and not node.mute:
            self._group_shader(node, w, out)
            return
        if kind == "NodeGroupInput" and self._groups:
            # a shader passed into the group: the group node's input of that identifier
            outer = self._groups[-1]
            sock = next((x for x in outer.inputs if out is not None and x.identifier == out.identifier), None)
            nxt, o2 = _source(sock) if sock is not None else (None, None)
            if nxt is not None:
                inner, self._groups = self._groups, self._groups[:-1]
                try:
                    self._shader(nxt, w, o2)
                finally:
                    self._groups = inner
            return
        if node.mute:
            links = list(getattr(node, "internal_links", []))
            if links:
                nxt, o2 = _source(links[0].from_socket)
                if nxt is not None:
                    self._shader(nxt, w, o2)
            return
        if kind == "ShaderNodeMixShader":
            fac = min(max(float(self._value(node, "Fac", "Factor")), 0.0), 1.0)
            for sock, ww in ((node.inputs[1], 1.0 - fac), (node.inputs[2], fac)):
                nxt, o2 = _source(sock)
                if nxt is not None:
                    self._shader(nxt, w * ww, o2)
        elif kind == "ShaderNodeAddShader":
            for sock in (node.inputs[0], node.inputs[1]):
                nxt, o2 = _source(sock)
                if nxt is not None:
                    self._shader(nxt, w, o2)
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

    def _group_shader(self, node, w, out):
        """A node group whose output is a shader: read as Cycles expands it, the shader feeding
        the group's (active) Group Output socket of ``out``'s identifier, its nodes' inputs
        reading the group node's inputs through the Group Input."""
        tree = node.node_tree
        outs = [n for n in getattr(tree, "nodes", ()) if n.bl_idname == "NodeGroupOutput"]
        gout = next((n for n in outs if getattr(n, "is_active_output", False)), outs[0] if outs else None)
        sock = None
        if gout is not None:
            sock = next((x for x in gout.inputs if out is not None and x.identifier == out.identifier), None) or \
                next((x for x in gout.inputs if x.type == "SHADER"), None)
        nxt, o2 = _source(sock) if sock is not None else (None, None)
        if nxt is None:
            self.warn(node, "node group with no shader connected to its output; rendered black", "emptygroup")
            return
        if node in self._groups or len(self._groups) > 16:
            self.warn(node, "node groups nested too deep; rendered black", "deepgroup")
            return
        outer, self._groups = self._groups, self._groups + (node,)
        try:
            self._shader(nxt, w, o2)
        finally:
            self._groups = outer

    def _fold(self, s):
        """:func:`fold_input` of ``s`` in the group context being read."""
        return fold_input(s, (0, self._groups))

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
                v = float(self._fold(s))      # a constant sub-tree at the neutral value is not a warning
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
            return self._fold(s)
        except NotConstant as e:
            by = "" if e.node == src else f", fed by '{e.node.name}' ({e.node.bl_idname})"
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
            # Cycles renders an Image Texture without an image as its missing-texture magenta
            self.warn(tex, "Image Texture without an image; rendered as Cycles renders it, magenta (1, 0, 1)",
                      "noimage")
            key = MISSING_KEY
            self.images.setdefault(key, {"pixels": np.array([[MISSING_RGB]], dtype=np.float32), "srgb": False})
        else:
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


#: Cycles' colour of an image texture whose image cannot be loaded (IMAGE_TEXTURE_MISSING_RGBA)
MISSING_RGB = (1.0, 0.0, 1.0)
#: the image registry's key of that colour for an Image Texture without an image (no image
#: datablock can be named so: Blender names are at most 63 bytes, this is longer)
MISSING_KEY = "(an Image Texture without an image: Cycles' missing-texture magenta, 1, 0, 1)"


def image_entry(img, images: dict, warn):
    """Read ``img`` into the registry ``images`` (once); its key, or None if it has no pixels."""
    key = img.name
    if key in images:
        return key
    w, h = int(img.size[0]), int(img.size[1])
    ch = int(img.channels)
    if w == 0 or h == 0 or ch == 0:
        # Cycles renders an image it cannot load as its missing-texture colour, magenta (1, 0, 1)
        warn(f"image '{img.name}' has no pixels (missing file '{img.filepath}'?); rendered as Cycles "
             f"renders it, magenta (1, 0, 1)", "nopixels")
        images[key] = {"pixels": np.array([[MISSING_RGB]], dtype=np.float32), "srgb": False}
        return key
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
