"""The lights of a scene, next-event estimation towards them and the emission bounces meet
(DESIGN §2, §3; issue 9).

Units and conventions are Cycles' (measured against Cycles in tests/test_addon_lights.py):

* point light, radius 0: intensity ``P c/4π`` W/sr (``P c/π`` with *Normalize* off);
* point or spot light of radius ``r``: radiance ``P c/(4π² r²)`` from a disk of radius ``r``
  facing the shading point (Cycles' default *soft falloff*), or from the sphere of radius ``r``;
* spot: the point light times the cone falloff ``smoothstep((cos∠ − cos(size/2)) /
  ((1 − cos(size/2)) blend))``, ``∠`` measured in the light's scaled frame (Cycles' ``itfm``);
* area light: radiance ``P c/(π A)`` from one side, ``A = |e_u||e_v|`` (× π/4 for disks and
  ellipses), times the spread falloff ``max(0, (tan(s/2) − tan θ)/(tan(s/2) − s/2))``;
* sun: irradiance ``E c``; with an angle ``α`` a disk of radiance ``E c/(π sin²(α/2))``;
* emissive triangles: radiance = emission, both sides; the world: its colour × strength (or an
  equirectangular image × strength) from every direction no geometry covers.

Shadow rays see only meshes that cast shadows (``visible_shadow``).  On smooth triangles with
Cycles' shadow terminator offset they start from the smooth surface (:mod:`core.terminator`),
and a light below the flat triangle (but above the shading normal) is left to the shadow ray.

Lights of one kind form a *family*, evaluated vectorised over all its lights.

**Next-event estimation in material form** (DESIGN §3).  At ``p0`` (values only, taken once
by :func:`core.paths.trace_paths`) :meth:`LightSet.sample` chooses lights, draws a point on
each chosen light in the measure Cycles uses — solid angle for spheres (the subtended cone),
rectangles (Ureña et al.'s spherical rectangles) and sun disks (the cone); area for the facing
disk of a soft point light, for disks and ellipses and for emitting triangles — and traces the
shadow rays.  The drawn point is then a *material point of the light*: fixed local coordinates
(position in the light's own frame, barycentrics on a triangle, a direction in the sun's cone)
that move with the light when ``p`` changes.  On duals, :meth:`LightSet.reflected` evaluates

    f(ω_o, ω_i) ⟨n_s, ω_i⟩ · L_e(y→x) G(x, y) / pdf_A(p0) · w_MIS(p0) · (1 + J̇_y dp)

with ``G = |cos_y|/r²`` for lights with area and ``1`` for distant ones (solid-angle measure),
the pdf, the MIS weight and the visibility held at their ``p0`` values, and ``J̇_y`` the rate
of the light's area Jacobian at the sample (``2ṙ/r`` for a sphere or disk of radius ``r``,
``d log|e_u × e_v|/dp`` for an area light, the face divergence for a triangle, ``d log(1 −
cos(α/2))/dp`` for a sun disk): a light whose size changes is a surface whose material
stretches, like a mesh face.  In value this is the usual ``f cos L_e / pdf_ω``.  Delta lights
(radius 0, sun angle 0) keep ``L̂ = I/r²`` or ``E c``, one sample per light.

**Emission found by bounces.**  A bounce leaving ``x`` with BSDF density ``pdf_b`` that meets
a light with a size (lights are transparent to rays, as in Cycles: every light before the next
surface counts) or, past all geometry, a sun disk or the world, contributes the same term with
``pdf_A = pdf_b cos_y / r²`` (:meth:`LightSet.hits`); a bounce that reaches an emitting
triangle is a path vertex and its emission is counted there (:meth:`LightSet.emission_weight`).
Both strategies are weighted by the power heuristic ``w = p²/(p_light² + p_bsdf²)`` (Cycles'
choice), both densities in solid angle at ``p0``; the weights of a direction sum to 1 and are
held at ``p0`` (DESIGN §3), so the derivative stays unbiased.

**Choosing lights.**  With at most :data:`EVERY_LIGHT_MAX` lights (all the emitting triangles
count as one light, the world as one) every light is sampled at every vertex, as before: delta
lights keep their noise (none from the light choice).  With more, one light per vertex is chosen
with probability proportional to an irradiance bound (:meth:`LightSet.importance`: the light's
intensity over the distance to its bounding sphere, above the point's horizon; exact for
unshadowed point lights), so the rays per vertex do not grow with the light count (the bound is
O(lights) arithmetic per vertex; a light tree would make that logarithmic).  The threshold is a
measurement (``bench/bench_lights.py many``: a floor and a box under K lights, half points and
half area lights, 64×48, 16 spp, relative RMSE against 1024 spp): sampling every light gave the
lower error for the same time at every K measured, 11× at K = 2 to 26× at K = 32 in
1/(error²·time), while one light per vertex kept the time per sample flat (0.10 s at K = 1,
0.68 s at K = 32 against 3.0 s) — so every light is sampled up to 32 lights, and above that the
cost per sample is bounded instead.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import terminator, vec
from .divergence import face_divergence
from .dual import _distinct_increasing, Dual, absolute, cross, direction, dot, lift, normalize, param, sqrt, where
from .scene import Scene, SpotLight

LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
#: sample every light at every vertex up to this many lights; above, one light chosen per vertex
#: (the module docstring has the measurement)
EVERY_LIGHT_MAX = 32
#: rows of the (points × lights) importance matrix evaluated at once (bounds its memory)
_CHUNK = 2048
#: half-spread below which Cycles normalises the spread falloff by its Taylor form 3/h³
SPREAD_TAYLOR = 0.05
#: share of a sphere light's samples drawn in its subtended cone (the rest: its visible cap by area)
SPHERE_CONE = 0.9


# ---------------------------------------------------------------------------------- helpers
def _fn(a, f, df) -> Dual:
    """``f(a)`` on duals with derivative ``df``."""
    a = lift(a)
    return Dual(f(a.v), None if a.d is None else a.d * df(a.v))


def _helper(n: np.ndarray) -> np.ndarray:
    """A fixed axis far from ``n`` (values): the frames below are smooth in ``n`` around ``p0``."""
    return np.where(np.abs(n[:, 0:1]) > 0.9, np.array([[0.0, 1.0, 0.0]]), np.array([[1.0, 0.0, 0.0]]))


def frame(n: np.ndarray, helper=None):
    """Orthonormal ``(t1, t2)`` (values) with ``t1 × t2 = n``."""
    h = _helper(n) if helper is None else helper
    t1 = np.cross(n, h)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(n, t1)


def frame_dual(n: Dual, helper: np.ndarray):
    t1 = normalize(cross(n, Dual(helper)))
    return t1, cross(n, t1)


def _matvec(M: Dual, w: Dual) -> Dual:
    """Per-row ``M_s w_s`` for (S,3,3) matrices and (S,3) vectors, either dual."""
    M, w = lift(M), lift(w)
    v = np.einsum("sij,sj->si", M.v, w.v)
    d = None
    if M.d is not None:
        d = np.einsum("ksij,sj->ksi", M.d, w.v)
    if w.d is not None:
        dw = np.einsum("sij,ksj->ksi", M.v, w.d)
        d = dw if d is None else d + dw
    return Dual(v, d)


def _smoothstep(t: Dual) -> Dual:
    s = np.clip(t.v, 0.0, 1.0)
    return Dual(s * s * (3 - 2 * s), None if t.d is None else t.d * (6 * s * (1 - s)))


def _per_light(table: np.ndarray, light: np.ndarray) -> np.ndarray:
    """``table[light]``: a family's per-light rows at its samples, the one row itself (broadcast)
    when the family has a single light."""
    return table[0] if len(table) == 1 else table[light]


def power_heuristic(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a²/(a² + b²)`` (1 where both are 0: the other strategy cannot make the sample)."""
    a2, b2 = a * a, b * b
    s = a2 + b2
    return np.divide(a2, s, out=np.ones_like(s), where=s > 0)


def uniform_cone(axis, t1, t2, cos_max, u):
    """Directions uniform in the cone ``⟨ω, axis⟩ ≥ cos_max`` from uniforms ``u`` (S,2)."""
    c = 1.0 - u[:, 0] * (1.0 - cos_max)
    s = np.sqrt(np.maximum(0.0, 1.0 - c * c))
    phi = 2 * np.pi * u[:, 1]
    return c[:, None] * axis + (s * np.cos(phi))[:, None] * t1 + (s * np.sin(phi))[:, None] * t2


def unit_disk(u):
    """Points uniform on the unit disk (S,2) from uniforms (S,2)."""
    r = np.sqrt(u[:, 0])
    phi = 2 * np.pi * u[:, 1]
    return np.column_stack([r * np.cos(phi), r * np.sin(phi)])


def spherical_rectangle(o, s, ex, ey, lx, ly, u=None):
    """The rectangle ``s + [0, lx]·ex + [0, ly]·ey`` (unit, orthogonal axes) seen from ``o``: its
    solid angle ``S`` and, given uniforms ``u`` (S,2), points on it distributed uniformly in
    solid angle (Ureña, Fajardo and King 2013, "An area-preserving parametrization for
    spherical rectangles").  Returns ``(S, points)`` (points None without ``u``)."""
    ez = np.cross(ex, ey)
    d = s - o
    z0 = vec.dot(d, ez)
    flip = z0 > 0
    ez = np.where(flip[:, None], -ez, ez)
    z0 = np.where(flip, -z0, z0)
    x0, y0 = vec.dot(d, ex), vec.dot(d, ey)
    x1, y1 = x0 + lx, y0 + ly
    z2 = z0 * z0
    # normals of the planes through o and each edge, in the frame (ex, ey, ez)
    n0 = np.stack([np.zeros_like(z0), z0, -y0], 1) / np.sqrt(z2 + y0 * y0)[:, None]
    n1 = np.stack([-z0, np.zeros_like(z0), x1], 1) / np.sqrt(z2 + x1 * x1)[:, None]
    n2 = np.stack([np.zeros_like(z0), -z0, y1], 1) / np.sqrt(z2 + y1 * y1)[:, None]
    n3 = np.stack([z0, np.zeros_like(z0), -x0], 1) / np.sqrt(z2 + x0 * x0)[:, None]
    g0 = np.arccos(np.clip(-vec.dot(n0, n1), -1, 1))
    g1 = np.arccos(np.clip(-vec.dot(n1, n2), -1, 1))
    g2 = np.arccos(np.clip(-vec.dot(n2, n3), -1, 1))
    g3 = np.arccos(np.clip(-vec.dot(n3, n0), -1, 1))
    k = 2 * np.pi - g2 - g3
    S = g0 + g1 - k
    if u is None:
        return S, None
    b0, b1 = n0[:, 2], n2[:, 2]
    au = u[:, 0] * S + k
    with np.errstate(divide="ignore", invalid="ignore"):
        fu = (np.cos(au) * b0 - b1) / np.sin(au)
        cu = np.clip(np.sign(fu) / np.sqrt(fu * fu + b0 * b0), -1.0, 1.0)
        xu = np.clip(-cu * z0 / np.maximum(np.sqrt(1 - cu * cu), 1e-12), x0, x1)
        dd = np.sqrt(xu * xu + z2)
        h0 = y0 / np.sqrt(dd * dd + y0 * y0)
        h1 = y1 / np.sqrt(dd * dd + y1 * y1)
        hv = h0 + u[:, 1] * (h1 - h0)
        yv = np.where(hv * hv < 1 - 1e-12, hv * dd / np.sqrt(np.maximum(1 - hv * hv, 1e-300)), y1)
    xu = np.where(np.isfinite(xu), xu, 0.5 * (x0 + x1))
    yv = np.clip(np.where(np.isfinite(yv), yv, 0.5 * (y0 + y1)), y0, y1)
    return S, o + xu[:, None] * ex + yv[:, None] * ey + z0[:, None] * ez


@dataclass
class LightSamples:
    """Light terms of one family at a batch of shading points: ``vertex`` (S,) indexes the batch,
    ``light`` (S,) the family's lights, ``pdf`` (S,) the density at ``p0`` of the sample in the
    family's measure (area on the light, solid angle for distant lights; 1 for delta lights),
    the light's selection probability included; ``weight`` (S,) the MIS weight at ``p0`` (None:
    1); ``local`` (S,k) the sample's fixed coordinates on its light (the material point)."""

    vertex: np.ndarray
    light: np.ndarray
    pdf: np.ndarray
    weight: np.ndarray = None
    local: np.ndarray = None

    def __len__(self):
        return len(self.vertex)


@dataclass
class Draw:
    """Light samples drawn at ``p0`` (values), before visibility: usable, direction, distance,
    solid-angle density, density in the family's measure, fixed local coordinates."""

    ok: np.ndarray
    wi: np.ndarray
    dist: np.ndarray
    pdf_w: np.ndarray
    pdf: np.ndarray
    local: np.ndarray = None


@dataclass
class LightVertex:
    """A light sample as a path vertex on duals: ``y`` the point on the light (a unit direction
    for distant lights), ``n`` its normal (None for distant lights), ``jdot`` (S,) its
    Jacobian's rate along the parameter; for the seed's route also ``kappa_vn`` (S,) the
    curvature × normal velocity (the area change of normal motion on a curved light; 0 on flat
    ones)."""

    y: Dual
    n: Dual = None
    jdot: np.ndarray = None
    kappa_vn: np.ndarray = None


@dataclass(frozen=True)
class SeedSlots:
    """Where the seed's route (:mod:`core.pathwarp`) wants a light vertex's terms (tangent slot
    indices): ``eulerian`` (∂/∂p: the vertex moves with the normal part of its velocity only)
    and ``along``, the slot in which every path vertex slides along its own path velocity
    (seed §3.7): the light vertex slides there along its tangential velocity ``v_y`` and adds
    ``c ∇·v_y``, so that slot of a light term ends up holding ``∇_y·(c v_y)`` on top of the
    other vertices' ``⟨v_i, ∇_i c⟩``.  ``n`` is the number of slots."""

    eulerian: int
    along: int
    n: int

    def surface_kinds(self) -> tuple:
        """The :func:`core.surface.surface_vertex` kinds of a light vertex on a mesh."""
        kinds = ["none"] * self.n
        kinds[self.eulerian] = "eulerian"
        kinds[self.along] = "velocity"
        return tuple(kinds)


def _seed_vertex(y: Dual, n0: np.ndarray, seed: SeedSlots):
    """The seed's form of an analytic light vertex: its Eulerian tangent reduced to the normal
    part (``n0``, values), the tangential part ``v`` its slide along ``seed.along``.  Returns
    ``(y, v_n)``."""
    # a light that does not move is a constant (no tangents): it neither moves nor slides
    d = np.zeros((seed.n,) + y.v.shape) if y.d is None else np.array(y.d, copy=True)
    DE = d[seed.eulerian]
    vn = vec.dot(DE, n0)
    normal = vec.scale(n0, vn)
    d[seed.along] += DE - normal
    d[seed.eulerian] = normal
    return Dual(y.v, d), vn


def _flags(lights, name):
    return np.array([bool(getattr(l, name, True)) for l in lights], bool)


# ---------------------------------------------------------------------------------- spot cone
class _SpotCone:
    """Cycles' spot falloff, vectorised over a family's lights (1 for lights that are no spots)."""

    def __init__(self, lights):
        n = len(lights)
        self.is_spot = np.array([isinstance(l, SpotLight) for l in lights], bool)
        self.any = bool(self.is_spot.any())
        self.Minv = np.tile(np.eye(3), (n, 1, 1))
        self.dMinv = np.zeros((n, 3, 3))
        self.half = np.full(n, np.pi / 2)
        self.dhalf = np.zeros(n)
        self.blend = np.ones(n)
        self.dblend = np.zeros(n)
        for i, l in enumerate(lights):
            if isinstance(l, SpotLight):
                Mi = np.linalg.inv(l.matrix)
                self.Minv[i], self.dMinv[i] = Mi, -Mi @ l.d_matrix @ Mi
                self.half[i], self.dhalf[i] = 0.5 * l.spot_size, 0.5 * l.d_spot_size
                self.blend[i], self.dblend[i] = l.spot_blend, l.d_spot_blend

    def att(self, light, w, pk=None):
        """Falloff (S,) dual of directions ``w`` (S,3) from the light towards the shading points;
        None when no light of the family is a spot."""
        if not self.any:
            return None
        sp = self.is_spot[light]
        loc = normalize(_matvec(param(self.Minv[light], self.dMinv[light], pk), w))
        z = -loc[:, 2]
        ch = _fn(param(self.half[light], self.dhalf[light], pk), np.cos, lambda x: -np.sin(x))
        b = param(self.blend[light], self.dblend[light], pk)
        hard = b.v <= 0
        t = (z - ch) / ((1.0 - ch) * where(hard, 1.0, b))
        a = where(hard, (z.v > ch.v).astype(float), _smoothstep(t))
        return where(sp, a, 1.0)


# ---------------------------------------------------------------------------------- delta lights
class PointLights:
    """Point and spot lights of radius 0: ``ω_i = (z − x)/r``, ``L̂_i = I a(ω) / r²`` with
    ``I = P c / 4π`` (``P c/π`` unnormalised) and the spot falloff ``a`` (1 for point lights)."""

    kind = "point"
    delta = True
    distant = False
    width = 0

    def __init__(self, lights):
        self.lights = list(lights)
        self.names = [l.name for l in self.lights]
        self.position = np.array([l.position for l in self.lights]).reshape(-1, 3)
        self.d_position = np.array([l.d_position for l in self.lights]).reshape(-1, 3)
        k = np.array([1 / (4 * np.pi) if l.normalize else 1 / np.pi for l in self.lights])[:, None]
        self.intensity = np.array([l.power * l.color for l in self.lights]).reshape(-1, 3) * k
        self.d_intensity = np.array([l.d_power * l.color + l.power * l.d_color
                                     for l in self.lights]).reshape(-1, 3) * k
        self.cone = _SpotCone(self.lights)
        self.shadow = _flags(self.lights, "shadow")
        self.mis = np.zeros(len(self.lights), bool)

    def __len__(self):
        return len(self.lights)

    def flux(self) -> np.ndarray:
        return np.array([l.power * (l.color @ LUMINANCE) for l in self.lights])

    def bounds(self):
        """Centres and bounding radii of the lights (for choosing one per vertex)."""
        return self.position, np.zeros(len(self))

    def direction(self, k: int, x: np.ndarray):
        """Values: unit directions (M,3) from ``x`` to light ``k`` and the distances (M,)."""
        to = self.position[k] - x
        r = vec.norm(to)
        return to / np.where(r > 0, r, 1.0)[:, None], r

    def draw(self, light, x, ng, ns, u) -> Draw:
        to = _per_light(self.position, light) - x
        r = vec.norm(to)
        ok = r > 0
        wi = vec.scale(to, 1.0 / np.where(ok, r, 1.0))
        if self.cone.any:
            ok &= self.cone.att(light, Dual(-to)).v > 0
        one = np.ones(len(x))
        return Draw(ok, wi, r, one, one)

    def incident(self, light: np.ndarray, x: Dual, pk=None):
        """``(ω_i, L̂_i)`` at ``x`` (duals)."""
        wi, I, f = self.incident_parts(light, x, pk)
        return wi, I * f.col()

    def incident_parts(self, light: np.ndarray, x: Dual, pk=None, scale=None):
        """``(ω_i, I, f)`` with ``L̂_i = I f``: the colour ``I`` (per light) and the scalar falloff
        ``f = a(ω)/r²`` (times the values ``scale`` (S,) when given), so an estimator multiplies
        scalars before it meets a colour."""
        pos = param(_per_light(self.position, light), _per_light(self.d_position, light), pk)
        wi, f = direction(pos, x)
        if scale is not None:
            f = f * scale
        if self.cone.any:
            f = f * self.cone.att(light, x - pos, pk)
        return wi, param(_per_light(self.intensity, light), _per_light(self.d_intensity, light), pk), f


class SunLights:
    """Suns of angle 0, travelling along unit ``direction``: ``ω_i = −direction``, ``L̂_i = E c``."""

    kind = "sun"
    delta = True
    distant = True
    width = 0

    def __init__(self, lights):
        self.lights = list(lights)
        self.names = [l.name for l in self.lights]
        self.dir = np.array([l.direction for l in self.lights]).reshape(-1, 3)
        self.d_dir = np.array([l.d_direction for l in self.lights]).reshape(-1, 3)
        self.irradiance = np.array([l.strength * l.color for l in self.lights]).reshape(-1, 3)
        self.d_irradiance = np.array([l.d_strength * l.color + l.strength * l.d_color
                                      for l in self.lights]).reshape(-1, 3)
        self.shadow = _flags(self.lights, "shadow")
        self.mis = np.zeros(len(self.lights), bool)

    def __len__(self):
        return len(self.lights)

    def irradiance_weight(self) -> np.ndarray:
        return self.irradiance @ LUMINANCE

    def cone(self):
        """Directions to the suns and the sines of their angular radii."""
        return -self.dir, np.zeros(len(self))

    def direction(self, k: int, x: np.ndarray):
        return np.broadcast_to(-self.dir[k], x.shape), np.full(len(x), np.inf)

    def draw(self, light, x, ng, ns, u) -> Draw:
        one = np.ones(len(x))
        return Draw(np.ones(len(x), bool), -self.dir[light], np.full(len(x), np.inf), one, one)

    def incident(self, light: np.ndarray, x: Dual, pk=None):
        wi = -param(self.dir[light], self.d_dir[light], pk)
        return wi, param(self.irradiance[light], self.d_irradiance[light], pk)

    def incident_parts(self, light: np.ndarray, x: Dual, pk=None, scale=None):
        """``(ω_i, E, f)``: :meth:`PointLights.incident_parts` (``f`` = ``scale``, 1 without)."""
        wi, E = self.incident(light, x, pk)
        return wi, E, Dual(np.ones(len(light)) if scale is None else scale)


# ---------------------------------------------------------------------------------- sphere / disk
class SphereLights:
    """Point and spot lights of radius ``r > 0``, radiance ``L = P c/(4π² r²)``.

    *Soft falloff* (Cycles' default): the disk of radius ``r`` at the centre ``c`` facing the
    shading point ``x`` (normal ``(x − c)/|x − c|``), sampled uniformly by area, local
    coordinates = the point in the disk's frame (unit disk).  Without it, the sphere; local
    coordinates = the unit normal at the sample (world axes), sampled by a defensive mixture:
    :data:`SPHERE_CONE` of the samples uniform in the subtended cone (solid angle, Cycles'
    choice: low radiance noise), the rest uniform by area over the cap ``x`` sees.  The cone
    alone puts ``cos_y`` in the density, so a material-form sample near the cap's rim (where
    ``cos_y → 0`` and changes at first order when the light moves) carries
    ``(d cos_y/dp)/cos_y``; measured on a moving sphere (1.2 m away, r = 0.4, 4096 samples a
    point), the standard error of ``dE/dp`` was 0.38 with the cone alone, 0.09 with the cap
    alone and 0.08 with the 9:1 mixture, whose radiance error (0.26 %) is 1.3× the cone's
    (0.20 %) where the cap alone gave 6×.  From inside the sphere: the cosine hemisphere.  Spots:
    × the cone falloff of the direction from the sample to ``x`` (not inside the sphere, as
    Cycles)."""

    kind = "sphere"
    delta = False
    distant = False
    width = 2

    def __init__(self, lights):
        self.lights = list(lights)
        self.names = [l.name for l in self.lights]
        self.c = np.array([l.position for l in self.lights]).reshape(-1, 3)
        self.dc = np.array([l.d_position for l in self.lights]).reshape(-1, 3)
        self.r = np.array([l.radius for l in self.lights])
        self.dr = np.array([l.d_radius for l in self.lights])
        self.P = np.array([l.power for l in self.lights])
        self.dP = np.array([l.d_power for l in self.lights])
        self.col = np.array([l.color for l in self.lights]).reshape(-1, 3)
        self.dcol = np.array([l.d_color for l in self.lights]).reshape(-1, 3)
        self.normalized = _flags(self.lights, "normalize")
        self.soft = _flags(self.lights, "soft_falloff")
        self.cone = _SpotCone(self.lights)
        self.shadow = _flags(self.lights, "shadow")
        self.mis = _flags(self.lights, "mis")

    def __len__(self):
        return len(self.lights)

    def flux(self) -> np.ndarray:
        return self.P * (self.col @ LUMINANCE)

    def bounds(self):
        return self.c, self.r

    def _cone_of(self, light, x):
        to = self.c[light] - x
        d = vec.norm(to)
        axis = to / np.maximum(d, 1e-300)[:, None]
        r = self.r[light]
        inside = d <= r
        cos_max = np.sqrt(np.maximum(0.0, 1.0 - (r / np.maximum(d, 1e-300)) ** 2))
        return axis, d, inside, cos_max

    def draw(self, light, x, ng, ns, u) -> Draw:
        S = len(x)
        r = self.r[light]
        soft = self.soft[light]
        wi, dist = np.zeros((S, 3)), np.ones(S)
        pdf_w, pdf = np.zeros(S), np.zeros(S)
        local = np.zeros((S, 3))
        ok = np.zeros(S, bool)
        # facing disk, by area
        i = np.flatnonzero(soft)
        if len(i):
            nd = x[i] - self.c[light[i]]
            nd /= np.maximum(vec.norm(nd), 1e-300)[:, None]
            a, b = frame(nd)
            l2 = unit_disk(u[i])
            y = self.c[light[i]] + r[i, None] * (l2[:, :1] * a + l2[:, 1:] * b)
            w = y - x[i]
            t = vec.norm(w)
            wi[i] = w / np.maximum(t, 1e-300)[:, None]
            cos_y = -vec.dot(nd, wi[i])
            pdf[i] = 1.0 / (np.pi * r[i] ** 2)
            pdf_w[i] = pdf[i] * t * t / np.maximum(cos_y, 1e-300)
            dist[i], local[i, :2] = t, l2
            ok[i] = (cos_y > 0) & (t > 0)
        # sphere: a defensive mixture of the subtended cone (solid angle, Cycles' choice) and the
        # visible cap by area (Archimedes: uniform height)
        i = np.flatnonzero(~soft)
        if len(i):
            li = light[i]
            axis, d, inside, cos_max = self._cone_of(li, x[i])
            ri, ui = r[i], u[i].copy()
            cone = (ui[:, 0] < SPHERE_CONE) & ~inside
            ui[:, 0] = np.where(ui[:, 0] < SPHERE_CONE, ui[:, 0] / SPHERE_CONE, (ui[:, 0] - SPHERE_CONE) / (1 - SPHERE_CONE))
            t1, t2 = frame(axis)
            from .bsdf import cosine_directions
            w = np.where(inside[:, None], cosine_directions(ns[i], ui), uniform_cone(axis, t1, t2, cos_max, ui))
            cth = vec.dot(w, axis)
            disc = np.sqrt(np.maximum(0.0, ri ** 2 - d * d + d * d * cth * cth))
            t = np.where(inside, d * cth + disc, d * cth - disc)
            n_cone = (x[i] + t[:, None] * w - self.c[li]) / ri[:, None]
            zc = np.where(inside, -1.0, ri / np.maximum(d, 1e-300))   # the cap {⟨n, −axis⟩ ≥ r/d}
            n_cap = uniform_cone(-axis, -t1, t2, zc, ui)
            n = np.where((cone | inside)[:, None], n_cone, n_cap)
            n /= vec.norm(n)[:, None]
            y = self.c[li] + ri[:, None] * n
            w = y - x[i]
            t = vec.norm(w)
            w = w / np.maximum(t, 1e-300)[:, None]
            cos_y = np.abs(vec.dot(n, w))
            pa = self._pdf_area(li, x[i], ns[i], w, t, cos_y, d, inside, cos_max, ri)
            wi[i], dist[i], local[i], pdf[i] = w, t, n, pa
            pdf_w[i] = pa * t * t / np.maximum(cos_y, 1e-300)
            ok[i] = (t > 0) & (cos_y > 0) & (pa > 0) & np.where(inside, True, vec.dot(n, axis) < 0)
        if self.cone.any:
            y = x + dist[:, None] * wi
            a = self.cone.att(light, Dual(x - y)).v
            a = np.where(~soft & (vec.norm(self.c[light] - x) <= r), 1.0, a)
            ok &= a > 0
        return Draw(ok, wi, dist, pdf_w, pdf, local)

    def pdf_w(self, light, x, ns, wi, dist, local):
        """Solid-angle density of :meth:`draw` for the point ``local`` reached from ``x`` along
        ``wi`` at ``dist`` (MIS of bounces that hit the light)."""
        r = self.r[light]
        out = np.zeros(len(x))
        soft = self.soft[light]
        i = np.flatnonzero(soft)
        if len(i):
            nd = x[i] - self.c[light[i]]
            nd /= np.maximum(vec.norm(nd), 1e-300)[:, None]
            cos_y = -vec.dot(nd, wi[i])
            out[i] = dist[i] ** 2 / (np.pi * r[i] ** 2 * np.maximum(cos_y, 1e-300))
        i = np.flatnonzero(~soft)
        if len(i):
            _, d, inside, cos_max = self._cone_of(light[i], x[i])
            cos_y = np.maximum(np.abs(vec.dot(local[i], wi[i])), 1e-300)
            pa = self._pdf_area(light[i], x[i], ns[i], wi[i], dist[i], cos_y, d, inside, cos_max, r[i])
            out[i] = pa * dist[i] ** 2 / cos_y
        return out

    @staticmethod
    def _pdf_area(light, x, ns, w, t, cos_y, d, inside, cos_max, r):
        """Area density on the sphere of :meth:`draw`'s mixture (cone in solid angle, cap by area;
        from inside: the cosine hemisphere)."""
        t2 = np.maximum(t * t, 1e-300)
        p_cone = cos_y / (2 * np.pi * np.maximum(1 - cos_max, 1e-300) * t2)
        p_cap = 1.0 / (2 * np.pi * r * r * np.maximum(1 - r / np.maximum(d, 1e-300), 1e-300))
        p_in = np.maximum(vec.dot(ns, w), 0) / np.pi * cos_y / t2
        return np.where(inside, p_in, SPHERE_CONE * p_cone + (1 - SPHERE_CONE) * p_cap)

    def intersect(self, x, d, tmax):
        """Every (ray, light) hit with ``0 < t < tmax``: ``(ray, light, t, local, cos_y)``."""
        out = []
        for k in range(len(self)):
            c, r = self.c[k], self.r[k]
            oc = x - c
            if self.soft[k]:
                nd = oc / np.maximum(vec.norm(oc), 1e-300)[:, None]
                den = vec.dot(d, nd)
                with np.errstate(divide="ignore", invalid="ignore"):
                    t = -vec.dot(oc, nd) / den
                p = x + np.where(np.isfinite(t), t, 0)[:, None] * d
                ok = (den < 0) & (t > 0) & (t < tmax) & (vec.norm(p - c) <= r)
                i = np.flatnonzero(ok)
                if not len(i):
                    continue
                a, b = frame(nd[i])
                q = (p[i] - c) / r
                local = np.column_stack([vec.dot(q, a), vec.dot(q, b), np.zeros(len(i))])
                cos_y = -den[i]
            else:
                b = vec.dot(oc, d)
                cc = vec.dot(oc, oc) - r * r
                disc = b * b - cc
                sq = np.sqrt(np.maximum(disc, 0))
                t = np.where(cc > 0, -b - sq, -b + sq)
                ok = (disc > 0) & (t > 0) & (t < tmax)
                if self.cone.is_spot[k]:
                    ok &= b < 0                      # one-sided, as Cycles' spots
                i = np.flatnonzero(ok)
                if not len(i):
                    continue
                n = (x[i] + t[i, None] * d[i] - c) / r
                local = n / vec.norm(n)[:, None]
                cos_y = np.abs(vec.dot(local, d[i]))
            out.append((i, np.full(len(i), k), t[i], local, cos_y))
        return out

    def vertex(self, light, local, x: Dual, pk=None, seed=None) -> LightVertex:
        c = param(self.c[light], self.dc[light], pk)
        r = param(self.r[light], self.dr[light], pk)
        jdot = 2 * self.dr[light] / self.r[light]
        soft = self.soft[light]
        # the facing disk (its frame follows x and c) ...
        nd = normalize(x - c)
        a, b = frame_dual(nd, _helper(nd.v))
        y_disk = c + (a * Dual(local[:, 0:1]) + b * Dual(local[:, 1:2])) * r.col()
        # ... or the sphere (the normal at the sample is fixed in world axes)
        y_sph = c + Dual(local) * r.col()
        y = where(soft[:, None], y_disk, y_sph)
        if seed is None:
            n = where(soft[:, None], nd, (y - c) / r.col())
            return LightVertex(y, n, jdot)
        n0 = np.where(soft[:, None], nd.v, local)
        y, vn = _seed_vertex(y, n0, seed)
        n = where(soft[:, None], nd, (y - c) / r.col())      # on the sphere the normal turns as y slides
        kappa_vn = np.where(soft, 0.0, 2.0 / self.r[light] * vn)
        return LightVertex(y, n, jdot, kappa_vn)

    def emission(self, light, local, lv: LightVertex, x: Dual, pk=None):
        w = lv.y - x
        wi, inv_r2 = direction(w)
        cos_y = absolute(dot(lv.n, wi))
        rad = param(self.r[light], self.dr[light], pk)
        P = param(self.P[light], self.dP[light], pk)
        col = param(self.col[light], self.dcol[light], pk)
        k = where(self.normalized[light], 1.0 / (4 * np.pi ** 2 * rad * rad), 1.0 / np.pi)
        Le = col * (P * k).col()
        a = self.cone.att(light, -w, pk)
        if a is not None:
            inside = ~self.soft[light] & (vec.norm(self.c[light] - x.v) <= self.r[light])
            Le = Le * where(inside, 1.0, a).col()
        return wi, Le * (cos_y * inv_r2).col()


# ---------------------------------------------------------------------------------- area lights
class AreaLights:
    """Blender's area lights (see :class:`core.scene.AreaLight`): the point ``c + a e_u + b e_v``
    with fixed local ``(a, b)``.  Rectangles are sampled uniformly in solid angle (spherical
    rectangles), disks and ellipses uniformly by area, as Cycles; with a spread below π, over the
    part of the light the spread lets light reach ``x`` from (Cycles' clamp to the square around
    the spread circle)."""

    kind = "area"
    delta = False
    distant = False
    width = 2

    def __init__(self, lights):
        self.lights = list(lights)
        self.names = [l.name for l in self.lights]
        n = len(self.lights)
        self.M = np.array([l.matrix_world for l in self.lights]).reshape(n, 4, 4)
        self.dM = np.array([l.d_matrix_world for l in self.lights]).reshape(n, 4, 4)
        self.su = np.array([l.size for l in self.lights])
        self.dsu = np.array([l.d_size for l in self.lights])
        sq = np.array([l.shape in ("SQUARE", "DISK") for l in self.lights], bool)
        self.sv = np.where(sq, self.su, [l.size_y for l in self.lights])
        self.dsv = np.where(sq, self.dsu, [l.d_size_y for l in self.lights])
        self.ellipse = np.array([l.ellipse for l in self.lights], bool)
        self.P = np.array([l.power for l in self.lights])
        self.dP = np.array([l.d_power for l in self.lights])
        self.col = np.array([l.color for l in self.lights]).reshape(-1, 3)
        self.dcol = np.array([l.d_color for l in self.lights]).reshape(-1, 3)
        self.spread = np.array([l.spread for l in self.lights])
        self.dspread = np.array([l.d_spread for l in self.lights])
        self.normalized = _flags(self.lights, "normalize")
        self.shadow = _flags(self.lights, "shadow")
        self.mis = _flags(self.lights, "mis")
        self.c = self.M[:, :3, 3]
        self.eu = self.M[:, :3, 0] * self.su[:, None]
        self.ev = self.M[:, :3, 1] * self.sv[:, None]
        cr = np.cross(self.eu, self.ev)
        self.n = cr / np.linalg.norm(cr, axis=1, keepdims=True)
        self.n *= np.where(vec.dot(self.n, -self.M[:, :3, 2]) < 0, -1.0, 1.0)[:, None]   # emits along −Z
        self.lu, self.lv = np.linalg.norm(self.eu, axis=1), np.linalg.norm(self.ev, axis=1)
        self.ortho = np.abs(vec.dot(self.eu, self.ev)) < 1e-9 * self.lu * self.lv
        self.area_geom = np.linalg.norm(cr, axis=1)          # |e_u × e_v|: the material measure
        G = np.stack([np.stack([vec.dot(self.eu, self.eu), vec.dot(self.eu, self.ev)], 1),
                      np.stack([vec.dot(self.eu, self.ev), vec.dot(self.ev, self.ev)], 1)], 1)
        self.gram_inv = np.linalg.inv(G)
        self.spreads = self.spread < np.pi - 1e-9
        # d/dp of the frame, the normal and Cycles' area, per light (duals are built from these)
        self.dc = self.dM[:, :3, 3]
        self.deu = self.dM[:, :3, 0] * self.su[:, None] + self.M[:, :3, 0] * self.dsu[:, None]
        self.dev = self.dM[:, :3, 1] * self.sv[:, None] + self.M[:, :3, 1] * self.dsv[:, None]
        dcr = np.cross(self.deu, self.ev) + np.cross(self.eu, self.dev)
        s_ = np.where(vec.dot(cr, self.n) < 0, -1.0, 1.0)[:, None]
        self.dn = s_ * (dcr - (cr / self.area_geom[:, None]) * vec.dot(cr / self.area_geom[:, None], dcr)[:, None]) \
            / self.area_geom[:, None]
        self.jdot = vec.dot(cr, dcr) / self.area_geom ** 2                   # d log|e_u × e_v| / dp
        c0, c1 = self.M[:, :3, 0], self.M[:, :3, 1]
        dc0, dc1 = self.dM[:, :3, 0], self.dM[:, :3, 1]
        self.area_cyc = np.linalg.norm(c0, axis=1) * np.linalg.norm(c1, axis=1) * self.su * self.sv \
            * np.where(self.ellipse, np.pi / 4, 1.0)
        self.darea_cyc = self.area_cyc * (vec.dot(c0, dc0) / vec.dot(c0, c0) + vec.dot(c1, dc1) / vec.dot(c1, c1)
                                          + self.dsu / self.su + self.dsv / self.sv)

    def __len__(self):
        return len(self.lights)

    def flux(self) -> np.ndarray:
        return self.P * (self.col @ LUMINANCE)

    def bounds(self):
        return self.c, 0.5 * np.sqrt(self.lu ** 2 + self.lv ** 2)

    def emit_normal(self):
        """One-sided emitters: the side they emit to (their intensity is ``Φ cos/π`` there)."""
        return self.n

    def _local(self, light, p):
        q = p - self.c[light]
        g = np.stack([vec.dot(q, self.eu[light]), vec.dot(q, self.ev[light])], 1)
        return np.einsum("sij,sj->si", self.gram_inv[light], g)

    def _inside(self, light, ab):
        return np.where(self.ellipse[light], ab[:, 0] ** 2 + ab[:, 1] ** 2 <= 0.25,
                        (np.abs(ab[:, 0]) <= 0.5) & (np.abs(ab[:, 1]) <= 0.5))

    def _domain(self, light, x):
        """The sampled part of each light seen from ``x``, in local units: ``(a0, a1, b0, b1)``,
        whether it is empty, and whether it is sampled as a rectangle (else: the whole
        ellipse)."""
        S = len(x)
        a0, a1 = np.full(S, -0.5), np.full(S, 0.5)
        b0, b1 = np.full(S, -0.5), np.full(S, 0.5)
        rect = ~self.ellipse[light]
        sp = self.spreads[light]
        if sp.any():
            i = np.flatnonzero(sp)
            li = light[i]
            h = 0.5 * self.spread[li]
            t = vec.dot(x[i] - self.c[li], self.n[li])
            rs = np.maximum(t, 0) * np.tan(h)
            ab = self._local(li, x[i] - t[:, None] * self.n[li])
            ra, rb = rs / self.lu[li], rs / self.lv[li]
            a0[i], a1[i] = np.maximum(ab[:, 0] - ra, -0.5), np.minimum(ab[:, 0] + ra, 0.5)
            b0[i], b1[i] = np.maximum(ab[:, 1] - rb, -0.5), np.minimum(ab[:, 1] + rb, 0.5)
            ell = self.ellipse[li]
            # an ellipse is sampled over its clamp square when that is smaller than it
            rect[i] = ~ell | ((a1[i] - a0[i]) * (b1[i] - b0[i]) < np.pi / 4)
        empty = (a1 <= a0) | (b1 <= b0)
        a0 = np.where(rect, a0, -0.5); a1 = np.where(rect, a1, 0.5)
        b0 = np.where(rect, b0, -0.5); b1 = np.where(rect, b1, 0.5)
        return a0, a1, b0, b1, empty, rect

    def _solid_angle_rect(self, light, x, a0, a1, b0, b1):
        eu, ev = self.eu[light], self.ev[light]
        s = self.c[light] + a0[:, None] * eu + b0[:, None] * ev
        ex, ey = eu / self.lu[light, None], ev / self.lv[light, None]
        return s, ex, ey, (a1 - a0) * self.lu[light], (b1 - b0) * self.lv[light]

    def draw(self, light, x, ng, ns, u) -> Draw:
        S = len(x)
        a0, a1, b0, b1, empty, rect = self._domain(light, x)
        front = vec.dot(x - self.c[light], self.n[light]) > 0
        ok = front & ~empty
        ab = np.zeros((S, 2))
        pdf_w = np.zeros(S)
        y = np.zeros((S, 3))
        pdfA = np.zeros(S)
        sph = rect & self.ortho[light] & ok
        i = np.flatnonzero(sph)
        if len(i):
            s, ex, ey, lx, ly = self._solid_angle_rect(light[i], x[i], a0[i], a1[i], b0[i], b1[i])
            Sa, p = spherical_rectangle(x[i], s, ex, ey, lx, ly, u[i])
            y[i] = p
            ab[i] = self._local(light[i], p)
            pdf_w[i] = np.where(Sa > 0, 1 / np.maximum(Sa, 1e-300), 0.0)
        i = np.flatnonzero(~sph & ok)
        if len(i):
            li = light[i]
            uni = np.column_stack([a0[i] + u[i, 0] * (a1[i] - a0[i]), b0[i] + u[i, 1] * (b1[i] - b0[i])])
            ab[i] = np.where(rect[i, None], uni, 0.5 * unit_disk(u[i]))
            frac = np.where(rect[i], (a1[i] - a0[i]) * (b1[i] - b0[i]), np.pi / 4)
            pdfA[i] = 1.0 / (frac * self.area_geom[li])
            y[i] = self.c[li] + ab[i, :1] * self.eu[li] + ab[i, 1:] * self.ev[li]
        w = y - x
        t = vec.norm(w)
        wi = w / np.maximum(t, 1e-300)[:, None]
        cos_y = -vec.dot(wi, self.n[light])
        ok &= (t > 0) & (cos_y > 0) & self._inside(light, ab)
        pdf_w = np.where(sph, pdf_w, pdfA * t * t / np.maximum(cos_y, 1e-300))
        pdf = np.where(sph, pdf_w * np.maximum(cos_y, 0) / np.maximum(t * t, 1e-300), pdfA)
        ok &= pdf > 0
        if self.spreads[light].any():
            ok &= self._spread_att(light, Dual(cos_y)).v > 0
        return Draw(ok, wi, t, pdf_w, pdf, ab)

    def pdf_w(self, light, x, ns, wi, dist, local):
        a0, a1, b0, b1, empty, rect = self._domain(light, x)
        cos_y = np.maximum(-vec.dot(wi, self.n[light]), 1e-300)
        within = (local[:, 0] >= a0) & (local[:, 0] <= a1) & (local[:, 1] >= b0) & (local[:, 1] <= b1)
        out = np.zeros(len(x))
        sph = rect & self.ortho[light] & ~empty
        i = np.flatnonzero(sph)
        if len(i):
            s, ex, ey, lx, ly = self._solid_angle_rect(light[i], x[i], a0[i], a1[i], b0[i], b1[i])
            Sa, _ = spherical_rectangle(x[i], s, ex, ey, lx, ly)
            out[i] = np.where(Sa > 0, 1 / np.maximum(Sa, 1e-300), 0.0)
        i = np.flatnonzero(~sph & ~empty)
        if len(i):
            frac = np.where(rect[i], (a1[i] - a0[i]) * (b1[i] - b0[i]), np.pi / 4)
            out[i] = dist[i] ** 2 / (frac * self.area_geom[light[i]] * cos_y[i])
        return np.where(within & ~empty, out, 0.0)

    def intersect(self, x, d, tmax):
        out = []
        for k in range(len(self)):
            n = self.n[k]
            den = vec.dot(d, n)
            with np.errstate(divide="ignore", invalid="ignore"):
                t = vec.dot(self.c[k] - x, n) / den
            ok = (den < 0) & (t > 0) & (t < tmax)            # one-sided: towards its emitting side
            i = np.flatnonzero(ok)
            if not len(i):
                continue
            kk = np.full(len(i), k)
            ab = self._local(kk, x[i] + t[i, None] * d[i])
            inside = self._inside(kk, ab)
            i, ab = i[inside], ab[inside]
            if len(i):
                out.append((i, np.full(len(i), k), t[i], ab, -den[i]))
        return out

    def _spread_att(self, light, cos_a: Dual, pk=None) -> Dual:
        """Cycles' spread falloff (1 at spread π) of emission at angle ``acos(cos_a)``."""
        h = param(0.5 * self.spread[light], 0.5 * self.dspread[light], pk)
        tan_h = _fn(h, np.tan, lambda v: 1 / np.cos(v) ** 2)
        taylor = h.v <= SPREAD_TAYLOR
        norm_ = where(taylor, 3.0 / (h * h * h), 1.0 / (tan_h - h))
        c = where(cos_a.v > 1e-12, cos_a, 1e-12)
        tan_a = sqrt(where(1 - c.v * c.v > 0, 1.0 - c * c, 0.0)) / c
        att = (tan_h - tan_a) * norm_
        att = where(att.v > 0, att, 0.0)
        return where(self.spreads[light] & (cos_a.v > 0), att, where(cos_a.v > 0, 1.0, 0.0))

    def vertex(self, light, local, x: Dual, pk=None, seed=None) -> LightVertex:
        eu = param(self.eu[light], self.deu[light], pk)
        ev = param(self.ev[light], self.dev[light], pk)
        y = param(self.c[light], self.dc[light], pk) + eu * Dual(local[:, 0:1]) + ev * Dual(local[:, 1:2])
        n = param(self.n[light], self.dn[light], pk)
        jdot = self.jdot[light]
        if seed is None:
            return LightVertex(y, n, jdot)
        y, _ = _seed_vertex(y, n.v, seed)
        return LightVertex(y, n, jdot, np.zeros(len(light)))

    def emission(self, light, local, lv: LightVertex, x: Dual, pk=None):
        wi, inv_r2 = direction(lv.y, x)
        cos_y = -dot(lv.n, wi)
        P = param(self.P[light], self.dP[light], pk)
        col = param(self.col[light], self.dcol[light], pk)
        k = where(self.normalized[light], 1.0 / (np.pi * param(self.area_cyc[light], self.darea_cyc[light], pk)),
                  1.0 / np.pi)
        a = P * k
        if self.spreads[light].any():
            a = a * self._spread_att(light, cos_y, pk)
        Le = col * a.col()
        return wi, Le * (where(cos_y.v > 0, cos_y, 0.0) * inv_r2).col()


# ---------------------------------------------------------------------------------- sun disks
class SunDisks:
    """Suns with an angle ``α``: a disk of radiance ``E c/(π sin²(α/2))`` (``E c`` unnormalised)
    around the direction to the sun ``s = −direction``, sampled uniformly in its cone.  Local
    coordinates ``(q, φ)`` with ``cos θ = 1 − q(1 − cos(α/2))``: a direction fixed in the sun's
    cone, so its solid-angle Jacobian ``2π(1 − cos(α/2))`` is the same everywhere on the disk."""

    kind = "sun_disk"
    delta = False
    distant = True
    width = 2

    def __init__(self, lights):
        self.lights = list(lights)
        self.names = [l.name for l in self.lights]
        self.s = -np.array([l.direction for l in self.lights]).reshape(-1, 3)
        self.ds = -np.array([l.d_direction for l in self.lights]).reshape(-1, 3)
        self.h = 0.5 * np.array([l.angle for l in self.lights])
        self.dh = 0.5 * np.array([l.d_angle for l in self.lights])
        self.E = np.array([l.strength for l in self.lights])
        self.dE = np.array([l.d_strength for l in self.lights])
        self.col = np.array([l.color for l in self.lights]).reshape(-1, 3)
        self.dcol = np.array([l.d_color for l in self.lights]).reshape(-1, 3)
        self.normalized = _flags(self.lights, "normalize")
        self.shadow = _flags(self.lights, "shadow")
        self.mis = _flags(self.lights, "mis")
        self.cos_h = np.cos(self.h)
        self.t1, self.t2 = frame(self.s) if len(self.lights) else (np.zeros((0, 3)), np.zeros((0, 3)))

    def __len__(self):
        return len(self.lights)

    def irradiance_weight(self) -> np.ndarray:
        return self.E * (self.col @ LUMINANCE)

    def cone(self):
        return self.s, np.sin(self.h)

    def draw(self, light, x, ng, ns, u) -> Draw:
        cm = self.cos_h[light]
        w = uniform_cone(self.s[light], self.t1[light], self.t2[light], cm, u)
        pw = 1.0 / (2 * np.pi * (1 - cm))
        local = np.column_stack([u[:, 0], 2 * np.pi * u[:, 1]])
        return Draw(np.ones(len(x), bool), w, np.full(len(x), np.inf), pw, pw, local)

    def pdf_w(self, light, x, ns, wi, dist, local):
        return 1.0 / (2 * np.pi * (1 - self.cos_h[light]))

    def intersect_directions(self, d):
        out = []
        for k in range(len(self)):
            c = vec.dot(d, self.s[k])
            i = np.flatnonzero(c >= self.cos_h[k])
            if len(i):
                q = (1 - c[i]) / (1 - self.cos_h[k])
                phi = np.arctan2(vec.dot(d[i], self.t2[k]), vec.dot(d[i], self.t1[k]))
                out.append((i, np.full(len(i), k), np.column_stack([q, phi])))
        return out

    def vertex(self, light, local, x: Dual, pk=None, seed=None) -> LightVertex:
        s = param(self.s[light], self.ds[light], pk)
        h = param(self.h[light], self.dh[light], pk)
        t1, t2 = frame_dual(s, _helper(self.s[light]))
        ch = _fn(h, np.cos, lambda v: -np.sin(v))
        c = 1.0 - Dual(local[:, 0]) * (1.0 - ch)
        sn = sqrt(where(1 - c.v * c.v > 0, 1.0 - c * c, 0.0))
        phi = local[:, 1]
        w = s * c.col() + (t1 * Dual(np.cos(phi)[:, None]) + t2 * Dual(np.sin(phi)[:, None])) * sn.col()
        jdot = np.sin(self.h[light]) * self.dh[light] / (1 - self.cos_h[light])
        if seed is None:
            return LightVertex(w, None, jdot)
        w, _ = _seed_vertex(w, w.v, seed)
        return LightVertex(w, None, jdot, np.zeros(len(light)))

    def emission(self, light, local, lv: LightVertex, x: Dual, pk=None):
        h = param(self.h[light], self.dh[light], pk)
        sh = _fn(h, np.sin, np.cos)
        E = param(self.E[light], self.dE[light], pk)
        col = param(self.col[light], self.dcol[light], pk)
        k = where(self.normalized[light], 1.0 / (np.pi * sh * sh), 1.0)
        return lv.y, col * (E * k).col()


# ---------------------------------------------------------------------------------- mesh emitters
_SIDES = {"AUTO": 3, "FRONT_BACK": 3, "FRONT": 1, "BACK": 2, "NONE": 0}


class MeshLights:
    """Emitting triangles (both sides emit, as Cycles' emission shader), as one light: a triangle
    is chosen with probability proportional to its power ``A·lum(L_e)·sides``, then a point
    uniformly by area (local coordinates = triangle and barycentrics).  ``emission_sampling``
    (Cycles' material setting) says which sides next-event estimation samples; the other sides
    are found by bounces alone (MIS weight 1)."""

    kind = "mesh"
    delta = False
    distant = False
    width = 3

    def __init__(self, geom, shading, materials):
        self.geom, self.shading = geom, shading
        sides = np.array([_SIDES.get(getattr(m, "emission_sampling", "AUTO"), 3) for m in materials], np.int64)
        em = shading.emission[geom.material] if len(geom) else np.zeros((0, 3))
        lum = vec.dot(np.maximum(em, 0), LUMINANCE)
        self.emits = lum > 0                                   # (T,) every emitting triangle
        tri_sides = sides[geom.material] if len(geom) else np.zeros(0, np.int64)
        self.prims = np.flatnonzero(self.emits & (tri_sides > 0))
        self.sides = np.zeros(len(geom), np.int64)
        self.sides[self.prims] = tri_sides[self.prims]
        w = geom.area[self.prims] * lum[self.prims] * np.where(self.sides[self.prims] == 3, 2.0, 1.0)
        self.total = float(w.sum())
        self.cdf = np.cumsum(w) / self.total if len(w) else np.zeros(0)
        self.p_tri = np.zeros(len(geom))
        if len(w):
            self.p_tri[self.prims] = w / self.total
        names = sorted({geom.names[o] for o in geom.owner[self.prims]}) if len(self.prims) else []
        self.lights = [None] if len(self.prims) else []
        self.names = [", ".join(names)] if names else []
        self.shadow = np.ones(len(self.lights), bool)
        self.mis = np.ones(len(self.lights), bool)

    def __len__(self):
        return len(self.lights)

    def flux(self) -> np.ndarray:
        return np.array([np.pi * self.total]) if len(self.lights) else np.zeros(0)

    def bounds(self):
        if not len(self.lights):
            return np.zeros((0, 3)), np.zeros(0)
        v = self.geom.vertices[self.geom.triangles[self.prims]].reshape(-1, 3)
        lo, hi = v.min(0), v.max(0)
        return (0.5 * (lo + hi))[None], np.array([0.5 * np.linalg.norm(hi - lo)])

    def draw(self, light, x, ng, ns, u) -> Draw:
        j = np.minimum(np.searchsorted(self.cdf, u[:, 0], side="right"), len(self.cdf) - 1)
        prim = self.prims[j]
        s1 = np.sqrt(u[:, 1])
        bary = np.column_stack([1 - s1, s1 * (1 - u[:, 2]), s1 * u[:, 2]])
        a, b, c = self.geom.corners(prim)
        y = bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c
        w = y - x
        t = vec.norm(w)
        wi = w / np.maximum(t, 1e-300)[:, None]
        nf = self.geom.face_normal[prim]
        side = vec.dot(x - y, nf)
        ok = (t > 0) & np.where(side > 0, (self.sides[prim] & 1) > 0, (self.sides[prim] & 2) > 0) & (side != 0)
        cos_y = np.abs(vec.dot(wi, nf))
        pdf = self.p_tri[prim] / self.geom.area[prim]
        pdf_w = pdf * t * t / np.maximum(cos_y, 1e-300)
        return Draw(ok & (cos_y > 0), wi, t, pdf_w, pdf, np.column_stack([prim.astype(float), bary]))

    def pdf_w_prim(self, prim, x, y):
        """Solid-angle density of :meth:`draw` at the point ``y`` of triangle ``prim`` from ``x``."""
        w = y - x
        t2 = vec.dot(w, w)
        nf = self.geom.face_normal[prim]
        cos_y = np.abs(vec.dot(w, nf)) / np.sqrt(np.maximum(t2, 1e-300))
        side = vec.dot(x - y, nf)
        ok = np.where(side > 0, (self.sides[prim] & 1) > 0, (self.sides[prim] & 2) > 0)
        p = self.p_tri[prim] / self.geom.area[prim] * t2 / np.maximum(cos_y, 1e-300)
        return np.where(ok & (cos_y > 0), p, 0.0)

    def vertex(self, light, local, x: Dual, pk=None, seed=None) -> LightVertex:
        from .surface import surface_vertex
        prim = local[:, 0].astype(np.int64)
        bary = local[:, 1:]
        if pk is None:
            kinds = None
        elif seed is None:
            kinds = ("material",) * len(pk)
        else:
            kinds = seed.surface_kinds()
        a, b, c = self.geom.corners(prim)
        y0 = bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c
        sv = surface_vertex(self.geom, prim, bary, y0 - x.v, kinds)
        g = self.geom
        jdot = face_divergence(sv.gphi, g.velocity[g.triangles[prim]]) if kinds is not None else np.zeros(len(prim))
        if seed is None:
            return LightVertex(sv.x, sv.ng, jdot)
        return LightVertex(sv.x, sv.ng, jdot, np.zeros(len(prim)))

    def emission(self, light, local, lv: LightVertex, x: Dual, pk=None):
        prim = local[:, 0].astype(np.int64)
        wi, inv_r2 = direction(lv.y, x)
        cos_y = absolute(dot(lv.n, wi))
        return wi, self.shading.emitted(prim, pk) * (cos_y * inv_r2).col()


# ---------------------------------------------------------------------------------- the world
def equirect_uv(d):
    """Cycles' equirectangular mapping of unit directions: ``u = (π − atan2(y, x))/2π``,
    ``v = 1 − acos(z)/π``."""
    u = (np.pi - np.arctan2(d[:, 1], d[:, 0])) / (2 * np.pi)
    v = 1 - np.arccos(np.clip(d[:, 2], -1, 1)) / np.pi
    return u % 1.0, v


def equirect_dir(u, v):
    phi = np.pi - 2 * np.pi * u
    th = np.pi * (1 - v)
    return np.column_stack([np.sin(th) * np.cos(phi), np.sin(th) * np.sin(phi), np.cos(th)])


class WorldLight:
    """The world as a light: its constant radiance ``B`` (``Scene.background``, colour ×
    strength) sampled by the cosine about the shading normal, or an equirectangular image ×
    strength (``Scene.environment``) importance-sampled by luminance × sin θ over its pixels
    (the weights dilated by one pixel, so their support covers the bilinear lookup's).  Fixed to
    directions: its samples do not move with ``p`` (only its strength can change)."""

    kind = "world"
    delta = False
    distant = True
    width = 2

    def __init__(self, scene: Scene):
        self.env = scene.environment
        self.B, self.dB = scene.background, scene.d_background
        on = self.env is not None or bool(np.any(self.B != 0)) or bool(np.any(self.dB != 0))
        self.lights = [None] if on else []
        self.names = ["World"] if on else []
        self.shadow = np.ones(len(self.lights), bool)
        self.mis = np.ones(len(self.lights), bool)
        if self.env is not None:
            img = self.env.image
            self.H, self.W = img.shape[:2]
            lum = LUMINANCE[0] * np.maximum(img[..., 0], 0, dtype=np.float64)
            for c in (1, 2):
                lum += LUMINANCE[c] * np.maximum(img[..., c], 0, dtype=np.float64)
            pad = np.pad(lum, ((1, 1), (0, 0)), mode="edge")
            pad = np.concatenate([pad[:, -1:], pad, pad[:, :1]], axis=1)
            # the 3×3 maximum as a running one (not nine shifted copies at once: 600 MB for 4K)
            dil = pad[0:self.H, 0:self.W].copy()
            for i in range(3):
                for j in range(3):
                    np.maximum(dil, pad[i:i + self.H, j:j + self.W], out=dil)
            sin_t = np.sin(np.pi * (np.arange(self.H) + 0.5) / self.H)
            w = dil * sin_t[:, None]
            if w.sum() <= 0:
                w = np.ones_like(w) * sin_t[:, None]
            self.p_pix = w / w.sum()
            self.cdf = np.cumsum(self.p_pix.ravel())
            self.mean_lum = float(np.sum(lum * sin_t[:, None]) / np.sum(sin_t) / self.W)

    def __len__(self):
        return len(self.lights)

    def cone(self):
        return np.zeros((len(self), 3)), np.full(len(self), 2.0)      # every direction

    def irradiance_weight(self) -> np.ndarray:
        if not self.lights:
            return np.zeros(0)
        if self.env is not None:
            return np.array([np.pi * self.env.strength * self.mean_lum])
        return np.array([np.pi * max(float(self.B @ LUMINANCE), 0.0)])

    def texture(self, d):
        """``image`` looked up bilinearly along unit directions ``d`` (values, before strength)."""
        u, v = equirect_uv(d)
        fx, fy = u * self.W - 0.5, v * self.H - 0.5
        x0, y0 = np.floor(fx).astype(np.int64), np.floor(fy).astype(np.int64)
        tx, ty = (fx - x0)[:, None], (fy - y0)[:, None]
        xa, xb = x0 % self.W, (x0 + 1) % self.W
        ya, yb = np.clip(y0, 0, self.H - 1), np.clip(y0 + 1, 0, self.H - 1)
        I = self.env.image
        return ((1 - ty) * ((1 - tx) * I[ya, xa] + tx * I[ya, xb]) + ty * ((1 - tx) * I[yb, xa] + tx * I[yb, xb]))

    def radiance(self, d, pk=None) -> Dual:
        """``L`` (N,3) seen along unit directions ``d`` (dual along ``pk`` in the strength)."""
        if self.env is None:
            return param(np.broadcast_to(self.B, d.shape), np.broadcast_to(self.dB, d.shape), pk)
        T = self.texture(d)
        return Dual(T) * param(self.env.strength, self.env.d_strength, pk)

    def draw(self, light, x, ng, ns, u) -> Draw:
        S = len(x)
        if self.env is None:
            from .bsdf import cosine_directions
            w = cosine_directions(ns, u)
            pw = np.maximum(vec.dot(ns, w), 0) / np.pi
        else:
            k = np.minimum(np.searchsorted(self.cdf, u[:, 0], side="right"), self.cdf.size - 1)
            row, col = k // self.W, k % self.W
            lo = self.cdf[k] - self.p_pix.ravel()[k]
            fu = np.clip((u[:, 0] - lo) / np.maximum(self.p_pix.ravel()[k], 1e-300), 0, 1)
            w = equirect_dir((col + fu) / self.W, (row + u[:, 1]) / self.H)
            pw = self._pdf_env(w)
        return Draw(pw > 0, w, np.full(S, np.inf), pw, pw, w)

    def _pdf_env(self, w):
        u, v = equirect_uv(w)
        col = np.minimum((u * self.W).astype(np.int64), self.W - 1)
        row = np.clip((v * self.H).astype(np.int64), 0, self.H - 1)
        sin_t = np.sqrt(np.maximum(0, 1 - w[:, 2] ** 2))
        return self.p_pix[row, col] * self.W * self.H / (2 * np.pi ** 2 * np.maximum(sin_t, 1e-12))

    def pdf_w(self, light, x, ns, wi, dist, local):
        if self.env is None:
            return np.maximum(vec.dot(ns, wi), 0) / np.pi
        return self._pdf_env(wi)

    def vertex(self, light, local, x: Dual, pk=None, seed=None) -> LightVertex:
        return LightVertex(Dual(local), None, np.zeros(len(light)))

    def emission(self, light, local, lv: LightVertex, x: Dual, pk=None):
        return lv.y, self.radiance(local, pk)


# ---------------------------------------------------------------------------------- the set
#: a family's light terms are evaluated at every point of the batch (and zeroed where there is
#: no sample) when at least this share of the points has one: no gathers of the points and
#: their closures and no scatter back, the same numbers row for row; 28 (radiance) to 150
#: (pathwarp) bytes a sample less memory in flight for delta lights (bench/bench_passes.py
#: --memory-only), and on a user's scene of sized lights the seed's route ~8 % less CPU (the
#: radiance the same)
DENSE_SHARE = 0.75


def _terms(fam, light, local, x, closures, pk, seed, scale) -> Dual:
    """The light terms ``f ⟨n_s, ω_i⟩ L_e G · scale`` of lights ``light`` (with their sample
    coordinates ``local``) at points ``x`` with BSDF ``closures`` (:meth:`LightSet.reflected`).
    The kept samples are above the geometric surface, but where the terminator offset let the
    shadow ray decide (Cycles' BSDFs check the shading hemisphere only): no geometric test."""
    if fam.delta:
        wi, Le, f = fam.incident_parts(light, x, pk, scale)
        return closures.eval_cos(wi, geometric=False, weight=f) * Le
    lv = fam.vertex(light, local, x, pk, seed)
    wi, G = fam.emission(light, local, lv, x, pk)
    return _with_jacobian(closures.eval_cos(wi, geometric=False) * G * scale[:, None], lv, pk, seed)


def _terms_dense(fam, s: LightSamples, M: int, x, closures, pk, seed, scale) -> Dual:
    """:func:`_terms` of the samples ``s`` at all ``M`` points: the same numbers, row for row,
    at the points with a sample (``s.vertex``, increasing), and 0 at the others (evaluated there
    for the first sample's light and coordinates at scale 0 and thrown away: they may be
    anything)."""
    light = np.full(M, s.light[0])
    light[s.vertex] = s.light
    local = None
    if s.local is not None:
        local = np.repeat(s.local[:1], M, axis=0)
        local[s.vertex] = s.local
    sc = np.zeros(M)
    sc[s.vertex] = scale
    with np.errstate(all="ignore"):
        c = _terms(fam, light, local, x, closures, pk, seed, sc)
    none = np.ones(M, bool)
    none[s.vertex] = False
    none = np.flatnonzero(none)
    if len(none):
        # c is this function's own product (fresh arrays): zeroing its rows mutates nothing shared
        c.v[none] = 0.0
        if c.d is not None:
            c.d[:, none] = 0.0
    return c


class LightSet:
    """Every light of a scene, by family; next-event estimation and the lights bounces meet."""

    def __init__(self, scene: Scene, tracer, geom=None, shading=None):
        self.tracer = tracer
        local = list(scene.point_lights) + list(scene.spot_lights)
        fams = [PointLights([l for l in local if l.delta]), SunLights([l for l in scene.sun_lights if l.delta]),
                SphereLights([l for l in local if not l.delta]), AreaLights(scene.area_lights),
                SunDisks([l for l in scene.sun_lights if not l.delta])]
        self.mesh = MeshLights(geom, shading, scene.materials) if geom is not None and shading is not None else None
        self.world = WorldLight(scene)
        self.camera_sees_world = bool(getattr(scene, "background_camera", True))
        fams += [f for f in (self.mesh, self.world) if f is not None]
        self.families = [f for f in fams if len(f)]
        self.slots = [(f, k) for f in self.families for k in range(len(f))]
        self.every = len(self.slots) <= EVERY_LIGHT_MAX
        self._slot_of = {(id(f), k): i for i, (f, k) in enumerate(self.slots)}
        self._build_importance()
        if self.every:
            self.random_width = sum(f.width for f, _ in self.slots)
        else:
            self.random_width = 1 + max((f.width for f in self.families), default=0)
        #: a bounce can meet emission (lights with a size, emitting triangles, the world): trace
        #: one after the last vertex too, for MIS and for emitters only bounces find
        mesh_emits = self.mesh is not None and bool(np.any(self.mesh.emits))
        #: some emission only a bounce can find (emitting triangles next-event estimation does not
        #: sample, lights without MIS are not hit): the bounce after the last is traced everywhere
        self.bounce_only = self.mesh is not None and bool(np.any(self.mesh.emits & (self.mesh.sides < 3)))
        #: (T,) which triangles emit (None without geometry): what a bounce after the last keeps
        self.emits = self.mesh.emits if self.mesh is not None else None
        self.hittable = mesh_emits or any((not f.delta) and bool(np.any(f.mis))
                                          for f in self.families if f is not self.mesh)

    def __len__(self):
        return sum(len(f) for f in self.families)

    # ------------------------------------------------------------------ choosing lights
    def _build_importance(self):
        """Per-slot arrays for :meth:`importance`: centres, bounding radii and intensities
        ``Φ/4π`` of the local lights, directions and irradiances of the distant ones."""
        n = len(self.slots)
        self._c = np.zeros((n, 3))
        self._r = np.zeros(n)
        self._phi = np.zeros(n)
        self._nl = np.zeros((n, 3))            # one-sided emitters' normal (0: isotropic)
        self._far = np.zeros(n, bool)
        self._dir = np.zeros((n, 3))
        self._sin = np.zeros(n)
        for f in self.families:
            base = self._slot_of[(id(f), 0)]
            sl = slice(base, base + len(f))
            if f.distant:
                self._far[sl] = True
                self._dir[sl], self._sin[sl] = f.cone()
                self._phi[sl] = np.maximum(f.irradiance_weight(), 0)
            else:
                self._c[sl], self._r[sl] = f.bounds()
                self._phi[sl] = np.maximum(f.flux(), 0) / (4 * np.pi)
                if hasattr(f, "emit_normal"):
                    self._nl[sl] = f.emit_normal()
                    self._phi[sl] *= 4              # Φ cos/π along the normal: 4× the isotropic Φ/4π

    def importance(self, x: np.ndarray, ns: np.ndarray) -> np.ndarray:
        """(M, lights) unnormalised probabilities of choosing each light at points ``x`` with
        shading normals ``ns``: the irradiance bound ``I cos⁺ / d²`` of a local light (its
        bounding sphere's distance and horizon; ``I = Φ/4π``, or ``Φ cos_L/π`` towards the
        emitting side of an area light), the irradiance of a distant one above the horizon; plus
        0.1 % of each row's mean, so no light that can contribute has probability 0 (and a black
        light whose power changes with p is still sampled).  Exact for unshadowed point lights."""
        far = self._far
        W = np.empty((len(x), len(self.slots)))
        d = self._c[None, :, :] - x[:, None, :]
        dist = np.sqrt(np.einsum("mki,mki->mk", d, d))
        r = self._r[None, :]
        facing = np.clip(np.einsum("mki,mi->mk", d, ns) / np.maximum(dist, 1e-300) + r / np.maximum(dist, 1e-300), 0, 1)
        facing = np.where(dist <= r, 1.0, facing)
        # one-sided emitters: their cosine towards x, bounded over their size
        emit = np.where(np.any(self._nl != 0, axis=1)[None, :],
                        np.clip(-np.einsum("mki,ki->mk", d, self._nl) / np.maximum(dist, 1e-300)
                                + r / np.maximum(dist, 1e-300), 0, 1), 1.0)
        W[:] = self._phi[None, :] * facing * emit / np.maximum(np.maximum(dist * dist, r * r), 1e-300)
        if far.any():
            up = np.clip(vec.apply(ns, self._dir[far].T) + self._sin[far][None, :], 0, 1)
            W[:, far] = self._phi[far][None, :] * up
        W += 1e-3 * W.mean(axis=1, keepdims=True) + 1e-300
        return W

    def _p_select(self, fam, light, x=None, ns=None):
        """Probability that ``light`` of ``fam`` was the one chosen at points ``x`` (1 when every
        light is sampled)."""
        if self.every:
            return np.ones(len(light))
        base = self._slot_of[(id(fam), 0)]
        out = np.empty(len(light))
        for a in range(0, len(light), _CHUNK):
            b = a + _CHUNK
            W = self.importance(x[a:b], ns[a:b])
            out[a:b] = W[np.arange(len(W)), base + light[a:b]] / W.sum(axis=1)
        return out

    def _choose(self, x, ns, u0):
        """The light chosen at each point by :meth:`importance` from uniforms ``u0`` (M,)."""
        pick = np.empty(len(x), np.int64)
        for a in range(0, len(x), _CHUNK):
            b = a + _CHUNK
            C = np.cumsum(self.importance(x[a:b], ns[a:b]), axis=1)
            pick[a:b] = (C < (u0[a:b] * C[:, -1])[:, None]).sum(axis=1)
        return np.minimum(pick, len(self.slots) - 1)

    # ------------------------------------------------------------------ next-event estimation
    def sample(self, x: np.ndarray, ng: np.ndarray, ns: np.ndarray, prim: np.ndarray, u=None,
               closures=None, mis=None) -> list:
        """``[(family, LightSamples), …]`` for shading points ``x`` on triangles ``prim`` with
        normals ``ng``, ``ns`` oriented towards the viewer, from uniforms ``u`` (M, random_width):
        every light once per point (or one light chosen per point, see the module docstring),
        kept where the light is above both surfaces (above the shading one only, on smooth
        triangles with a terminator offset), farther than the triangle's spawn offset, and
        unshadowed at ``p0``.  Shadow rays start at the local offset of
        :meth:`core.tracer.Tracer.spawn` (lifted to the smooth surface by Cycles' terminator
        offset, :mod:`core.terminator`) and stop short of the light point by
        :meth:`core.tracer.Tracer.end_margin` (and, for an emitting triangle, by its own spawn
        offset: it is geometry).  With ``closures`` (the BSDF at the points, values) a bounce is
        traced from these points (from those of the mask ``mis`` (M,) if given), and the
        samples of lights it can hit carry their MIS weight."""
        M = len(x)
        groups = []                                  # (fam, vertex (None: every point), light, uniforms)
        if self.every:
            col = 0
            for fam, k in self.slots:
                uu = u[:, col:col + fam.width] if fam.width else None
                col += fam.width
                groups.append((fam, None, np.full(M, k), uu))
        elif M:
            pick = self._choose(x, ns, u[:, 0])
            for fam in self.families:
                base = self._slot_of[(id(fam), 0)]
                sel = np.flatnonzero((pick >= base) & (pick < base + len(fam)))
                if len(sel):
                    groups.append((fam, sel, pick[sel] - base, u[sel, 1:1 + fam.width] if fam.width else None))
        tr = self.tracer
        off = tr.face_offset[prim] if M else np.zeros(0)
        lift = terminator.lift_at(tr.geom, prim, x, ng) if M else None
        out = []
        for fam, vi, li, uu in groups:
            nsv = vec.rows(ns, vi)
            d = fam.draw(li, vec.rows(x, vi), vec.rows(ng, vi), nsv, uu)
            cos, ngl = vec.dot(nsv, d.wi), vec.dot(vec.rows(ng, vi), d.wi)
            amount = None if lift is None else terminator.offset_amount(np.abs(cos), ngl, vec.rows(lift[1], vi))
            ok = d.ok & (cos > 0) & ((ngl > 0) | (amount is not None and amount > 0)) & (d.dist > vec.rows(off, vi))
            del cos, ngl, nsv                        # (memory in flight: the shadow rays come next)
            # each family on its own, its draw dropped once its samples are kept: one family's
            # rays and draw in flight, not every family's
            i = np.flatnonzero(ok & fam.shadow[li])
            if len(i):
                ok[i] &= ~self._occluded(x, ng, prim, lift, fam, vi, d, amount, i)
            j = np.flatnonzero(ok)
            vj = j if vi is None else vi[j]
            ps = 1.0 if self.every else self._p_select(fam, li[j], x[vj], ns[vj])
            weight = None
            if not fam.delta:
                weight = np.ones(len(j))
                if closures is not None and len(j):
                    on = fam.mis[li[j]] if mis is None else fam.mis[li[j]] & mis[vj]
                    if vi is None and len(j) >= DENSE_SHARE * M:
                        # the BSDF's density at every point (no gathers of the closures), kept at j
                        # (the rows without a sample may hold anything: their warnings are theirs)
                        with np.errstate(all="ignore"):
                            pb = closures.pdf(d.wi)[j]
                    else:
                        pb = closures.take(vj).pdf(d.wi[j])
                    weight = np.where(on, power_heuristic(d.pdf_w[j] * ps, pb), 1.0)
            out.append((fam, LightSamples(vj, li[j], d.pdf[j] * ps, weight,
                                          None if d.local is None else d.local[j])))
        return out

    def _occluded(self, x, ng, prim, lift, fam, vi, d, amount, i) -> np.ndarray:
        """Whether the shadow rays of the samples ``i`` of ``fam``'s draw ``d`` (at the points
        ``vi[i]``, every point for ``vi`` None) are blocked: from the local offset of
        :meth:`core.tracer.Tracer.spawn` (lifted by the terminator ``amount`` along ``lift``) to
        the light point, short of it by :meth:`core.tracer.Tracer.end_margin` and, for an
        emitting triangle, by its own spawn offset; the whole ray towards distant lights."""
        tr = self.tracer
        vv = i if vi is None else vi[i]
        xv = np.take(x, vv, axis=0)
        o = tr.spawn(xv, np.take(ng, vv, axis=0), prim[vv])
        if lift is not None:      # from the smooth surface (Cycles' terminator offset)
            o += amount[i][:, None] * lift[0][vv]
        w = np.take(d.wi, i, axis=0)
        dist = d.dist[i]
        extra = tr.face_offset[d.local[i, 0].astype(np.int64)] if fam is self.mesh else 0.0
        # towards a point at a finite distance: from the origin to that point
        fin = np.isfinite(dist)
        tm = dist                                # distant lights: the whole ray
        if fin.all():
            w *= dist[:, None]
            z = np.add(xv, w, out=xv)
            np.subtract(z, o, out=w)
            tm = vec.norm(w)
            vec.scale(w, 1.0 / tm, out=w)
            tm -= tr.end_margin(z, tm) + extra
            del z, xv                            # (memory in flight: the shadow rays come next)
        elif fin.any():
            tm = dist.copy()
            z = xv[fin] + w[fin] * dist[fin, None]
            to = z - o[fin]
            tm[fin] = vec.norm(to)
            w[fin] = to / tm[fin, None]
            tm[fin] -= tr.end_margin(z, tm[fin]) + (extra[fin] if np.ndim(extra) else extra)
        return tr.occluded(o, w, tm)

    # ------------------------------------------------------------------ bounces meeting lights
    def hits(self, x, ns, d, t_surf, vertex, pdf_b) -> list:
        """Lights met by bounces leaving ``x`` (values, (R,3), shading normals ``ns``) along unit
        ``d`` with BSDF density ``pdf_b`` before the next surface at ``t_surf`` (inf: none):
        every light with a size in front of the surface (lights are transparent, as in Cycles),
        and past all geometry the sun disks and the world.  ``[(family, LightSamples)]`` with
        ``vertex`` = ``vertex[ray]``, ``pdf`` = the bounce's density in the light's measure,
        ``weight`` = its MIS weight against next-event estimation."""
        out = []
        miss = ~np.isfinite(t_surf)
        for fam in self.families:
            if fam.delta or fam is self.mesh or not np.any(fam.mis):
                continue
            if fam.distant:
                m = np.flatnonzero(miss)
                if not len(m):
                    continue
                if fam is self.world:
                    found = [(np.arange(len(m)), np.zeros(len(m), np.int64), d[m])]
                else:
                    found = fam.intersect_directions(d[m])
                for i, li, local in found:
                    r = m[i]
                    keep = fam.mis[li]
                    r, li, local = r[keep], li[keep], local[keep]
                    pl = fam.pdf_w(li, x[r], ns[r], d[r], np.full(len(r), np.inf), local) * \
                        self._p_select(fam, li, x[r], ns[r])
                    out.append((fam, LightSamples(vertex[r], li, pdf_b[r], power_heuristic(pdf_b[r], pl), local)))
            else:
                for r, li, t, local, cos_y in fam.intersect(x, d, t_surf):
                    keep = fam.mis[li]
                    r, li, t, local, cos_y = r[keep], li[keep], t[keep], local[keep], cos_y[keep]
                    pl = fam.pdf_w(li, x[r], ns[r], d[r], t, local) * self._p_select(fam, li, x[r], ns[r])
                    pdf = pdf_b[r] * cos_y / (t * t)
                    out.append((fam, LightSamples(vertex[r], li, pdf, power_heuristic(pdf_b[r], pl), local)))
        return [(f, s) for f, s in out if len(s)]

    def emission_weight(self, prim, x_prev, ns_prev, y, pdf_b) -> np.ndarray:
        """MIS weight (values) of the emission of triangles ``prim`` at ``y`` reached by bounces
        from ``x_prev`` (shading normals ``ns_prev``) with density ``pdf_b`` (1 where next-event
        estimation cannot sample it)."""
        if self.mesh is None or not len(self.mesh):
            return np.ones(len(prim))
        pl = self.mesh.pdf_w_prim(prim, x_prev, y)
        m = pl > 0
        if m.any():
            pl[m] *= self._p_select(self.mesh, np.zeros(int(m.sum()), np.int64), x_prev[m], ns_prev[m])
        return power_heuristic(pdf_b, pl)

    def background(self, d: np.ndarray) -> np.ndarray:
        """Radiance (N,3) seen along unit directions ``d`` that meet no geometry (values)."""
        return self.world.radiance(d).v if len(self.world) else np.zeros((len(d), 3))

    def background_dual(self, d: np.ndarray, pk) -> Dual:
        return self.world.radiance(d, pk) if len(self.world) else Dual(np.zeros((len(d), 3)))

    def camera_background(self, d: np.ndarray) -> np.ndarray:
        """What *camera* rays along ``d`` that meet no geometry see: the background, or black
        when the world is hidden from camera rays (``Scene.background_camera``, Cycles' world
        Ray Visibility > Camera) — it still lights the scene through :meth:`background`."""
        return self.background(d) if self.camera_sees_world else np.zeros((len(d), 3))

    def camera_background_dual(self, d: np.ndarray, pk) -> Dual:
        """:meth:`camera_background` on duals."""
        return self.background_dual(d, pk) if self.camera_sees_world else Dual(np.zeros((len(d), 3)))

    @property
    def background_varies(self) -> bool:
        """The background changes with ``p`` (its strength or colour is animated)."""
        w = self.world
        if not len(w):
            return False
        return bool(w.env.d_strength != 0) if w.env is not None else bool(np.any(w.dB != 0))

    # ------------------------------------------------------------------ evaluation on duals
    @staticmethod
    def reflected(samples: list, x: Dual, closures, pk=None, seed: SeedSlots | None = None) -> Dual:
        """``Σ f(ω_o, ω_i) ⟨n_s, ω_i⟩ L_e G / pdf · w`` (M,3) at the batch of points ``x`` (dual)
        with BSDF ``closures``: the light terms of the points (next-event estimation and lights
        met by their bounce), each sample a material point of its light (module docstring).
        ``seed``: the slots of the seed's route (:class:`SeedSlots`); otherwise the light
        vertex's Jacobian rate enters along the parameter directions ``pk``."""
        M = len(x)
        total = None
        for fam, s in samples:
            if not len(s.vertex):
                continue
            scale = (1.0 if s.weight is None else s.weight) / s.pdf
            if len(s.vertex) >= DENSE_SHARE * M and _distinct_increasing(s.vertex):
                c = _terms_dense(fam, s, M, x, closures, pk, seed, scale)
            else:
                c = _terms(fam, s.light, s.local, x[s.vertex], closures.take(s.vertex), pk, seed, scale)
                c = c.scatter(s.vertex, M)
            total = c if total is None else total + c
        return Dual(np.zeros((M, 3))) if total is None else total

    def delta_lights(self):
        """``[(family, k, scene light), …]`` of the lights whose shadows have hard edges (the
        boundary term's shadow edges, :mod:`core.boundary`)."""
        return [(f, k, l) for f in self.families if f.delta for k, l in enumerate(f.lights) if f.shadow[k]]

    def sized_lights(self) -> list:
        """Names of the lights with a size (their penumbrae: :mod:`core.penumbra`)."""
        return [n for f in self.families if not f.delta and f is not self.world and f is not self.mesh
                for n in f.names]

    def summary(self) -> dict:
        """For the report: the families, how lights are chosen, which are found by bounces, and
        what of the scene's lights is approximated (and why)."""
        notes = []
        if self.hittable:
            notes.append("lights are transparent to rays: a bounce counts every light it passes before the next "
                         "surface (Cycles stops a path after Transparent Max Bounces lights, 8 by default)")
        if not self.every:
            notes.append(f"more than {EVERY_LIGHT_MAX} lights: one light per vertex, chosen by an irradiance bound "
                         "(Cycles uses a light tree; the expected image is the same, the noise differs)")
        kinds = {f.kind for f in self.families}
        if "sphere" in kinds and not np.all(self._family("sphere").soft):
            notes.append("sphere lights are sampled by a mixture of their cone and their visible cap (noise only)")
        if self.world.env is not None:
            notes.append("the environment image is read equirectangular with the default mapping and bilinear "
                         "interpolation (other projections, mappings and interpolations are warned by the exporter)")
        return {"families": {f.kind: list(f.names) for f in self.families},
                "choice": ("every light at every vertex" if self.every else
                           "one light per vertex, chosen by an irradiance bound"),
                "every_light_max": EVERY_LIGHT_MAX,
                "bounces_meet_emission": bool(self.hittable),
                "mis": "power heuristic between next-event estimation and BSDF sampling",
                "approximations": notes}

    def _family(self, kind):
        return next(f for f in self.families if f.kind == kind)


def _with_jacobian(c: Dual, lv: LightVertex, pk, seed) -> Dual:
    """Add the light vertex's Jacobian: ``c·J̇`` along the parameter directions (material form),
    or, on the seed's route, ``c ∇·v_y`` with ``∇·v_y = J̇ − κ v_n`` to the ``along`` slot,
    which already holds ``⟨v_y, ∇_y c⟩`` (the vertex slid along ``v_y`` there:
    :func:`_seed_vertex`), so that it holds ``∇_y·(c v_y)`` (the area change of normal motion
    on a curved light, ``κ v_n``, goes to ∂/∂p: the seed's formula is for flat faces)."""
    if pk is None:
        return c
    jd = lv.jdot[:, None]
    if c.d is None:                           # a constant contribution (dual.param): J̇ may still move it
        if not (np.any(jd) or (lv.kappa_vn is not None and np.any(lv.kappa_vn))):
            return c
        d = np.zeros((len(pk),) + c.v.shape)
    else:
        d = np.array(c.d, copy=True)
    if seed is None:
        d += np.asarray(pk, float)[:, None, None] * (c.v * jd)[None]
        return Dual(c.v, d)
    kv = (lv.kappa_vn if lv.kappa_vn is not None else np.zeros(len(lv.jdot)))[:, None]
    d[seed.along] += c.v * (jd - kv)
    d[seed.eulerian] += c.v * kv
    return Dual(c.v, d)
    kv = (lv.kappa_vn if lv.kappa_vn is not None else np.zeros(len(lv.jdot)))[:, None]
    div = c.v * (jd - kv)
    if lv.v is not None:
        for j in range(2):
            div = div + vec.dot(lv.v, lv.t[j])[:, None] * d[seed.slide[j]]
    d[seed.eulerian] += c.v * kv
    d[seed.div] = div
    d[seed.slide[0]] = 0.0
    d[seed.slide[1]] = 0.0
    return Dual(c.v, d)
