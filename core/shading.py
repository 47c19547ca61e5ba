"""Materials at surface points: the closures of :mod:`core.bsdf` and the emitted radiance.

Material form (DESIGN §3): a surface point is a material point (triangle + barycentric labels),
so whatever the material holds at it — colours, roughness, and image textures read at the
labels' UVs (:mod:`core.texture`) — moves with the surface and needs no derivative of its own;
only material parameters that depend on ``p`` (the ``d_`` fields of :class:`core.scene.Bsdf`,
``d_emission``, a texture mapping's ``d_uv_matrix``) carry tangents, along the parameter
directions ``pk``.  The labels' own tangents (the seed's Eulerian and directional derivatives,
:mod:`core.surface`) reach textured inputs through the lookup.

A material is emission plus the BSDF nodes of its flattened node tree (:class:`core.scene.
Bsdf`, each with its Mix Shader weight ``w``).  Vectorised over a batch of points with mixed
materials: the k-th node of a kind across all materials is one *slot*, evaluated on the points
whose material has it.  The nodes, as Cycles 5.0 builds their closures (``svm/closure.h``):

* **Principled BSDF** (metallic, specular, diffuse; transmission, coat, sheen, subsurface are
  not modelled — the exporter warns): with ``r = roughness``, ``α = r²``, ``μ = ⟨n, ω_o⟩``,
  metallic ``m`` and base colour ``c``,

  - metal: ``w m · F82-tint(F0 = min(c, 1), tint = Specular Tint)`` GGX lobe;
  - specular: weight ``w (1 − m)``; ``F0 = F0(IOR) · 2·level`` (level = Specular IOR Level), the
    lobe's IOR ``η = ior_from_F0(F0)``; Fresnel remapped to ``[F0·tint, 1]`` (no lobe when
    ``η = 1``, e.g. level 0);
  - diffuse: ``w (1 − m) (1 − max_c A_spec) · c``, Lambert (or Oren–Nayar at Diffuse Roughness
    > 0), where ``A_spec = darkening · mix(F0·tint, 1, S(r, μ, η))`` is the specular layer's
    albedo estimate (Cycles' ``closure_layering_weight``);
  - Multiscatter GGX (the default ``distribution``) scales each GGX lobe by
    :func:`core.microfacet.energy_factor`; GGX leaves it single-scattering.
* **Diffuse BSDF**: ``w c`` Lambert, Oren–Nayar for roughness ≥ 1e-5.
* **Glossy BSDF**: ``w c`` times a microfacet lobe without Fresnel (GGX, Multiscatter GGX with
  ``F_ss = c``, Beckmann, Ashikhmin–Shirley).
* **Metallic BSDF** (F82): ``w`` times the F82-tint lobe (``F0 = Base Color``, tint = Edge Tint).

Roughness below :data:`ROUGHNESS_MIN` is rendered at it (a mirror needs specular paths, which
this core does not trace); such materials are named in :attr:`Shading.warnings`.
"""
from __future__ import annotations

import numpy as np

from . import microfacet as mf
from . import texture as tx
from . import vec
from .bsdf import Closures, Lambert, Microfacet, OrenNayar
from .dual import Dual, clip, dot, lift, maximum, minimum, param, where
from .geometry import Geometry
from .scene import Bsdf, Material, Scene

#: roughness floor of the microfacet lobes (α = 4e-4): mirrors are not modelled
ROUGHNESS_MIN = 0.02
#: Cycles' CLOSURE_WEIGHT_CUTOFF (a metallic or diffuse roughness below it is off)
CUTOFF = 1e-5

_SCALARS = ("weight", "roughness", "metallic", "ior", "specular_ior_level", "diffuse_roughness")
_VECTORS = ("color", "specular_tint")


def _slot_key(b: Bsdf):
    """Which slot a BSDF node occupies: Principled and Diffuse nodes by kind; Glossy and
    Metallic also by the lobe family their distribution needs."""
    if b.kind in ("glossy", "metallic"):
        fam = "GGX" if b.distribution in ("GGX", "MULTI_GGX") else b.distribution
        return (b.kind, fam)
    return (b.kind,)


def _reflects(b: Bsdf) -> bool:
    """Whether a node can scatter light: a positive weight, and a colour (or a specular layer)."""
    if b.weight <= 0 and b.d_weight == 0:
        return False
    return b.kind == "principled" or bool(b.maps) or bool(np.any(b.color > 0) or np.any(b.d_color != 0))


def _bsdfs(m: Material):
    """A material's BSDF nodes; a material without (older files) is Lambert ``albedo``."""
    if m.bsdfs:
        return m.bsdfs
    return [Bsdf("diffuse", color=m.albedo, d_color=m.d_albedo, roughness=0.0)]


class _Slot:
    """The k-th BSDF node of one slot key across the scene's materials: parameter tables
    (values and derivatives per material) and the texture maps per material."""

    def __init__(self, key, nmat):
        self.key, self.kind = key, key[0]
        self.present = np.zeros(nmat, bool)
        self.multi = np.zeros(nmat, bool)
        self.tab = {k: np.zeros(nmat) for k in _SCALARS}
        self.tab.update({k: np.zeros((nmat, 3)) for k in _VECTORS})
        self.dtab = {k: np.zeros_like(v) for k, v in self.tab.items()}
        self.maps = {}                 # (material, input) -> TextureMap

    def add(self, m: int, b: Bsdf):
        self.present[m] = True
        self.multi[m] = b.distribution == "MULTI_GGX"
        for k in _SCALARS + _VECTORS:
            self.tab[k][m] = getattr(b, k)
            self.dtab[k][m] = getattr(b, "d_" + k)
        for t in b.maps:
            self.maps[(m, t.input)] = t

    def value(self, name, mat, ctx) -> Dual:
        """Input ``name`` at the points of materials ``mat`` (n,): the node's value, or its
        texture where one is connected."""
        v = param(self.tab[name], self.dtab[name], ctx.pk)[mat]
        tex_name = {"color": "color", "roughness": "roughness", "metallic": "metallic"}.get(name)
        for (m, inp), tmap in self.maps.items():
            if inp != tex_name:
                continue
            sub = np.flatnonzero(mat == m)
            if len(sub):
                v = _set_rows(v, sub, ctx.texture(tmap, sub))
        return v


class _Context:
    """What a slot needs about the batch rows it evaluates: parameter tangents, labels, UVs."""

    def __init__(self, shading, prim, labels, pk):
        self.shading, self.prim, self.labels, self.pk = shading, prim, labels, pk

    def take(self, rows) -> "_Context":
        return _Context(self.shading, self.prim[rows], None if self.labels is None else self.labels[rows], self.pk)

    def texture(self, tmap, sub) -> Dual:
        if self.labels is None:
            raise ValueError("textured materials need the surface points' labels (barycentrics)")
        g = self.shading.geom
        return tx.read(self.shading.textures, tmap, g.uv[self.prim[sub]], lift(self.labels)[sub], self.pk)


def _set_rows(x: Dual, rows: np.ndarray, val: Dual) -> Dual:
    """``x`` with rows ``rows`` replaced by ``val`` (broadcast to the row shape)."""
    val = lift(val)
    v = x.v.copy()
    v[rows] = val.v
    if x.d is None and val.d is None:
        return Dual(v)
    K = (x.d if x.d is not None else val.d).shape[0]
    d = np.zeros((K,) + v.shape) if x.d is None else x.d.copy()
    d[:, rows] = 0.0 if val.d is None else val.d
    return Dual(v, d)


def _max_channel(c: Dual) -> Dual:
    return maximum(maximum(c[:, 0], c[:, 1]), c[:, 2])


def _is_zero(W: Dual) -> bool:
    return not np.any(W.v) and (W.d is None or not np.any(W.d))


class Shading:
    """Per-material parameter tables of a scene, indexed by each triangle's material."""

    def __init__(self, scene: Scene, geom: Geometry):
        self.geom = geom
        self.textures = scene.textures
        mats = scene.materials
        self.emission = np.array([m.emission for m in mats])
        self.d_emission = np.array([m.d_emission for m in mats])
        self.albedo = np.array([m.albedo for m in mats])
        self._emits = bool(np.any(self.emission) or np.any(self.d_emission))
        self.slots, self.warnings = [], []
        index = {}
        for mi, m in enumerate(mats):
            seen = {}
            for b in _bsdfs(m):
                key = _slot_key(b)
                k = seen.get(key, 0)
                seen[key] = k + 1
                if (key, k) not in index:
                    index[(key, k)] = len(self.slots)
                    self.slots.append(_Slot(key, len(mats)))
                self.slots[index[(key, k)]].add(mi, b)
                if b.kind != "diffuse" and b.roughness < ROUGHNESS_MIN:
                    self.warnings.append(f"material '{m.name}': {b.kind} roughness {b.roughness:g} is rendered as "
                                         f"{ROUGHNESS_MIN:g} (mirror reflections are not modelled)")
                if b.maps and not np.all(geom.has_uv[geom.material == mi]):
                    self.warnings.append(f"material '{m.name}' has an image texture but a mesh using it has no "
                                         f"UV map: the texture is read at UV (0, 0) there")
        self._reflects = np.array([any(_reflects(b) for b in _bsdfs(m)) for m in mats], bool)
        #: the closures depend on the outgoing direction: the integrator builds ω_o (on duals)
        self.uses_wo = any(self._slot_needs_wo(s) for s in self.slots)

    @staticmethod
    def _slot_needs_wo(s: _Slot) -> bool:
        p = s.present
        if s.kind == "diffuse":
            return bool(np.any((s.tab["roughness"][p] >= CUTOFF) | (s.dtab["roughness"][p] != 0)))
        if s.kind == "principled":
            level_off = (s.tab["specular_ior_level"][p] == 0) & (s.dtab["specular_ior_level"][p] == 0)
            metal_off = (s.tab["metallic"][p] == 0) & (s.dtab["metallic"][p] == 0)
            textured = any(inp == "metallic" for (_, inp) in s.maps)
            smooth = (s.tab["diffuse_roughness"][p] < CUTOFF) & (s.dtab["diffuse_roughness"][p] == 0)
            return not (np.all(level_off & metal_off & smooth) and not textured)
        return True

    def emitted(self, prim: np.ndarray, pk=None) -> Dual:
        """``L_e`` (M,3): the radiance the surface emits (towards every direction, both sides)."""
        if not self._emits:
            return Dual(np.broadcast_to(0.0, (len(prim), 3)))      # no emitter: no gathers
        m = np.take(self.geom.material, prim)
        return param(np.take(self.emission, m, axis=0), np.take(self.d_emission, m, axis=0), pk)

    def closures(self, prim: np.ndarray, ns: Dual, ng: Dual, wo=None, pk=None, labels=None) -> Closures:
        """The BSDF at the points of triangles ``prim`` with oriented normals ``ns``, ``ng``,
        outgoing direction ``wo`` (dual; needed when :attr:`uses_wo`) and barycentric labels
        ``labels`` (dual (M,3); needed for textured materials)."""
        mat = np.take(self.geom.material, prim)
        M = len(prim)
        lobes = []
        for s in self.slots:
            rows = np.flatnonzero(s.present[mat])
            if not len(rows):
                continue
            ctx = _Context(self, prim[rows], None if labels is None else lift(labels)[rows], pk)
            whole = len(rows) == M
            sns = ns if whole else ns[rows]
            swo = None if wo is None else (wo if whole else wo[rows])
            for lobe, W, *sub in _LOBES[s.kind](s, mat[rows], ctx, sns, swo):
                at = rows if not sub else rows[sub[0]]         # the lobe's points in the batch
                # only the points where the lobe has a weight (or its derivative) evaluate it
                nz = vec.any_nonzero(W.v)
                if W.d is not None:
                    nz |= np.any(W.d != 0, axis=(0, 2))
                if not nz.any():
                    continue
                if not nz.all():
                    keep = np.flatnonzero(nz)
                    lobe, W, at = lobe.take(keep), W[keep], at[keep]
                lobes.append((lobe.at(None if len(at) == M else at), W))
        return Closures(ns, ng, wo, lobes)

    def reflects(self, prim: np.ndarray) -> np.ndarray:
        """(M,) True where the material can scatter light (paths continue only there)."""
        return self._reflects[self.geom.material[prim]]


# ---------------------------------------------------------------- the nodes' closures
def _roughness(s, mat, ctx):
    r = clip(s.value("roughness", mat, ctx), 0.0, 1.0)
    return maximum(r, ROUGHNESS_MIN)


def _mu(ns, wo):
    if wo is None:
        raise ValueError("glossy closures need the outgoing direction ω_o (Shading.uses_wo)")
    return dot(ns, wo)


def _energy(multi, r, mu, Fss):
    """``(scale, darkening)`` (n,3): Multiscatter GGX where ``multi``, 1 elsewhere."""
    if not np.any(multi):
        return 1.0, 1.0
    scale, dark = mf.energy_factor(r, mu, Fss)
    m = multi[:, None]
    return where(m, scale, 1.0), where(m, dark, 1.0)


def _f82_B(f0, tint):
    """F82 ``B``, exactly 0 where the tint is white (Cycles skips it there)."""
    white = np.all(tint.v == 1.0, axis=1, keepdims=True)
    return where(white, 0.0, mf.f82_tint_B(f0, tint))


def _principled(s, mat, ctx, ns, wo):
    """The Principled BSDF's lobes; the metal and specular layers are built on the points that
    have them only (``(lobe, W, rows)``, rows within the slot's points)."""
    w = s.value("weight", mat, ctx)
    base = maximum(s.value("color", mat, ctx), 0.0)
    metallic = clip(s.value("metallic", mat, ctx), 0.0, 1.0)
    multi = s.multi[mat]
    out = []
    tint = maximum(s.value("specular_tint", mat, ctx), 0.0)
    level = maximum(s.value("specular_ior_level", mat, ctx), 0.0)
    ior = maximum(s.value("ior", mat, ctx), 1e-5)
    f0 = mf.F0_from_ior(ior)
    f0 = where(level.v != 0.5, f0 * 2.0 * level, f0)
    eta = where(level.v != 0.5, mf.ior_from_F0(f0), ior)
    eta = where(ior.v < 1.0, 1.0 / eta, eta)
    m_rows = np.flatnonzero(metallic.v > CUTOFF)
    if len(m_rows):
        sub, c = ctx.take(m_rows), minimum(base[m_rows], 1.0)
        r = _roughness(s, mat[m_rows], sub)
        B = _f82_B(c, minimum(tint[m_rows], 1.0))
        Fss = mf.f82_Fss(c, B)
        scale, _ = _energy(multi[m_rows], r, _mu(ns[m_rows], _rows(wo, m_rows)), Fss)
        wm, mm = w[m_rows], metallic[m_rows]
        out.append((Microfacet("GGX", r * r, "f82", f0=c, B=B, sample_albedo=np.clip(Fss.v.mean(axis=1), 1e-3, 1)),
                    (wm * mm).col() * scale, m_rows))
        w = _set_rows(w, m_rows, wm * (1.0 - mm))
    s_rows = np.flatnonzero((eta.v != 1.0) & ((w.v != 0) | (np.any(w.d != 0, axis=0) if w.d is not None else False)))
    if len(s_rows):
        sub, e = ctx.take(s_rows), eta[s_rows]
        r = _roughness(s, mat[s_rows], sub)
        mu = _mu(ns[s_rows], _rows(wo, s_rows))
        f0t = clip(f0[s_rows].col() * tint[s_rows], 0.0, 1.0)
        F0r = mf.F0_from_ior(e)
        s_avg = clip((mf.dielectric_Fss(e) - F0r) / (1.0 - F0r), 0.0, 1.0)
        Fss = f0t + (1.0 - f0t) * s_avg.col()
        scale, dark = _energy(multi[s_rows], r, mu, Fss)
        A = dark * (f0t + (1.0 - f0t) * mf.lookup_S(r, mu, e).col())
        ws = w[s_rows]
        out.append((Microfacet("GGX", r * r, "dielectric", f0=f0t, eta=e,
                               sample_albedo=np.clip(lift(A).v.mean(axis=1), 1e-3, 1)), ws.col() * scale, s_rows))
        w = _set_rows(w, s_rows, ws * clip(1.0 - _max_channel(A), 0.0, 1.0))
    out.append(_diffuse_lobe(s.value("diffuse_roughness", mat, ctx), base, w.col() * base))
    return out


def _rows(x, rows):
    return None if x is None else x[rows]


def _diffuse_lobe(sigma: Dual, color: Dual, W: Dual):
    if np.all(sigma.v < CUTOFF):
        return Lambert(), W
    return OrenNayar(sigma, color), W


def _diffuse(s, mat, ctx, ns, wo):
    color = s.value("color", mat, ctx)
    W = s.value("weight", mat, ctx).col() * color
    return [_diffuse_lobe(s.value("roughness", mat, ctx), color, W)]


def _glossy(s, mat, ctx, ns, wo):
    color = s.value("color", mat, ctx)
    r = _roughness(s, mat, ctx)
    dist = s.key[1]
    W = s.value("weight", mat, ctx).col() * color
    if dist == "GGX":
        scale, _ = _energy(s.multi[mat], r, _mu(ns, wo), maximum(color, 0.0))
        W = W * scale
    alpha = r * r if dist != "ASHIKHMIN_SHIRLEY" else clip(r * r, 1e-4, 1.0)
    return [(Microfacet(dist, alpha), W)]


def _metallic(s, mat, ctx, ns, wo):
    f0 = clip(s.value("color", mat, ctx), 0.0, 1.0)
    B = _f82_B(f0, clip(s.value("specular_tint", mat, ctx), 0.0, 1.0))
    r = _roughness(s, mat, ctx)
    dist = s.key[1]
    W = s.value("weight", mat, ctx).col() * np.ones(3)
    Fss = mf.f82_Fss(f0, B)
    if dist == "GGX":
        scale, _ = _energy(s.multi[mat], r, _mu(ns, wo), Fss)
        W = W * scale
    return [(Microfacet(dist, r * r, "f82", f0=f0, B=B, sample_albedo=np.clip(Fss.v.mean(axis=1), 1e-3, 1)), W)]


_LOBES = {"principled": _principled, "diffuse": _diffuse, "glossy": _glossy, "metallic": _metallic}
