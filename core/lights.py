"""The lights of a scene and next-event estimation towards them (DESIGN §2, §3).

Units are Cycles' (DESIGN §2): a point light of power ``P`` and colour ``c`` has radiant
intensity ``I = P c / 4π`` W/sr; a sun of strength ``E`` is irradiance ``E c`` W/m² on a surface
facing it.  Lights of one kind form a *family* that is evaluated vectorised over all its lights.

Next-event estimation is split like every random decision of the core (DESIGN §3): at ``p0``,
:meth:`LightSet.sample` draws light samples for a batch of shading points and traces their shadow
rays (values only); on duals, :meth:`LightSet.incident` evaluates the incident-light estimate of
each kept sample,

    ω_i = direction to the light,    L̂_i = L_e G / pdf     (so that the contribution is
                                                             f(ω_o, ω_i) ⟨n_s, ω_i⟩ · L̂_i),

following the material (the light's own motion and power along the parameter tangents ``pk``),
with the visibility and the pdf held at their ``p0`` values.  For a point light
``L̂_i = I / r²``; for a sun ``L̂_i = E c``: delta lights, one sample per light and point.

Shadow rays see only meshes that cast shadows (``visible_shadow``).  On smooth triangles with
Cycles' shadow terminator offset they start from the smooth surface (:mod:`core.terminator`),
and a light below the flat triangle (but above the shading normal) is left to the shadow ray.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import terminator, vec
from .dual import Dual, dot, param, sqrt
from .scene import Scene


@dataclass
class LightSamples:
    """Kept (unshadowed, above-surface) samples of one family: ``vertex`` (S,) indexes the batch
    of shading points, ``light`` (S,) the family's lights, ``pdf`` (S,) the density at ``p0`` of
    the sample in the family's measure (1 for delta lights)."""

    vertex: np.ndarray
    light: np.ndarray
    pdf: np.ndarray


class PointLights:
    """Isotropic point lights: ``ω_i = (z − x)/r``, ``L̂_i = I / r²`` with ``I = P c / 4π``."""

    kind = "point"

    def __init__(self, lights):
        self.lights = list(lights)
        self.names = [l.name for l in self.lights]
        self.position = np.array([l.position for l in self.lights]).reshape(-1, 3)
        self.d_position = np.array([l.d_position for l in self.lights]).reshape(-1, 3)
        self.intensity = np.array([l.power * l.color for l in self.lights]).reshape(-1, 3) / (4 * np.pi)
        self.d_intensity = np.array([l.d_power * l.color + l.power * l.d_color
                                     for l in self.lights]).reshape(-1, 3) / (4 * np.pi)

    def __len__(self):
        return len(self.lights)

    def direction(self, k: int, x: np.ndarray):
        """Values: unit directions (M,3) from ``x`` to light ``k`` and the distances (M,)."""
        to = self.position[k] - x
        r = vec.norm(to)
        return to / np.where(r > 0, r, 1.0)[:, None], r

    def incident(self, light: np.ndarray, x: Dual, pk=None):
        to = param(self.position[light], self.d_position[light], pk) - x
        r2 = dot(to, to)
        wi = to / sqrt(r2).col()
        return wi, param(self.intensity[light], self.d_intensity[light], pk) / r2.col()


class SunLights:
    """Distant lights travelling along unit ``direction``: ``ω_i = −direction``, ``L̂_i = E c``."""

    kind = "sun"

    def __init__(self, lights):
        self.lights = list(lights)
        self.names = [l.name for l in self.lights]
        self.dir = np.array([l.direction for l in self.lights]).reshape(-1, 3)
        self.d_dir = np.array([l.d_direction for l in self.lights]).reshape(-1, 3)
        self.irradiance = np.array([l.strength * l.color for l in self.lights]).reshape(-1, 3)
        self.d_irradiance = np.array([l.d_strength * l.color + l.strength * l.d_color
                                      for l in self.lights]).reshape(-1, 3)

    def __len__(self):
        return len(self.lights)

    def direction(self, k: int, x: np.ndarray):
        return np.broadcast_to(-self.dir[k], x.shape), np.full(len(x), np.inf)

    def incident(self, light: np.ndarray, x: Dual, pk=None):
        wi = -param(self.dir[light], self.d_dir[light], pk)
        return wi, param(self.irradiance[light], self.d_irradiance[light], pk)


class LightSet:
    """Every light of a scene, by family; next-event estimation towards them."""

    def __init__(self, scene: Scene, tracer):
        self.tracer = tracer
        self.families = [f for f in (PointLights(scene.point_lights), SunLights(scene.sun_lights)) if len(f)]

    #: uniforms per shading point that :meth:`sample` needs (0: delta lights only, none drawn)
    random_width = 0

    def __len__(self):
        return sum(len(f) for f in self.families)

    def sample(self, x: np.ndarray, ng: np.ndarray, ns: np.ndarray, prim: np.ndarray, u=None) -> list:
        """``[(family, LightSamples), …]`` for shading points ``x`` on triangles ``prim`` with
        normals ``ng``, ``ns`` oriented towards the viewer, from uniforms ``u`` (M, random_width):
        one sample per delta light and point, kept where the light is above both surfaces
        (above the shading one only, on smooth triangles with a terminator offset), farther
        than the triangle's spawn offset (nearer, it cannot be resolved from the surface), and
        unshadowed at ``p0``.  Shadow rays start at the local offset of
        :meth:`core.tracer.Tracer.spawn` and stop :meth:`core.tracer.Tracer.end_margin` short of
        a point light."""
        tr = self.tracer
        off = tr.face_offset[prim]
        lift = terminator.lift_at(tr.geom, prim, x, ng) if len(prim) else None
        out = []
        for fam in self.families:
            verts, lights = [], []
            for k in range(len(fam)):
                w, r = fam.direction(k, x)
                cos, ngl = vec.dot(ns, w), vec.dot(ng, w)
                amount = None if lift is None else terminator.offset_amount(np.abs(cos), ngl, lift[1])
                ok = (cos > 0) & ((ngl > 0) | (amount is not None and amount > 0)) & (r > off)
                if ok.any():
                    origin = tr.spawn(x[ok], ng[ok], prim[ok])
                    if amount is not None:      # from the smooth surface (Cycles' terminator offset)
                        origin = origin + amount[ok, None] * lift[0][ok]
                    if fam.kind == "point":
                        z = fam.position[k]
                        w_o, r_o = fam.direction(k, origin)
                        ok[ok] = ~tr.occluded(origin, w_o, r_o - tr.end_margin(z, r_o))
                    else:
                        ok[ok] = ~tr.occluded(origin, np.ascontiguousarray(w[ok]), r[ok])
                idx = np.flatnonzero(ok)
                verts.append(idx)
                lights.append(np.full(len(idx), k))
            v = np.concatenate(verts)
            out.append((fam, LightSamples(v, np.concatenate(lights), np.ones(len(v)))))
        return out

    @staticmethod
    def reflected(samples: list, x: Dual, closures, pk=None) -> Dual:
        """``Σ_samples f(ω_o, ω_i) ⟨n_s, ω_i⟩ L̂_i / pdf`` (M,3) at the batch of points ``x``
        (dual) with BSDF ``closures``: the reflected direct light of next-event estimation."""
        M = len(x)
        total = None
        for fam, s in samples:
            if not len(s.vertex):
                continue
            wi, Li = fam.incident(s.light, x[s.vertex], pk)
            # the kept samples are above the geometric surface, but where the terminator offset
            # let the shadow ray decide (Cycles' BSDFs check the shading hemisphere only)
            c = closures.take(s.vertex).eval_cos(wi, geometric=False) * Li * (1.0 / s.pdf)[:, None]
            c = c.scatter(s.vertex, M)
            total = c if total is None else total + c
        return Dual(np.zeros((M, 3))) if total is None else total

    def delta_lights(self):
        """``[(family, k, scene light), …]`` of the lights whose shadows have hard edges (the
        boundary term's shadow edges, :mod:`core.boundary`)."""
        return [(f, k, l) for f in self.families for k, l in enumerate(f.lights)]
