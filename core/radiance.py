"""Direct lighting at a path vertex (next-event estimation; with ``max_bounces = 0`` this is all
of Cycles' "direct light only", DESIGN §2).

At a surface point ``x`` reached along a ray, with shading normal ``N`` (both normals flipped to
face the incoming ray, as Cycles renders two-sided surfaces):

    L = L_e + (ρ/π) [ Σ_point  (P c / 4π) max(0, ⟨N, ω⟩) V(x, z) / |z − x|²
                     + Σ_sun    E c max(0, ⟨N, ω⟩) V(x, ω) ]

with ``ω`` the unit direction to the light and ``V`` the (hard) shadow visibility.  Lights below
the geometric surface contribute nothing.  Camera rays that miss see ``background``
(:mod:`core.paths` traces the rays and sums the vertices).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import vec
from .dual import Dual, dot, param, sqrt, where
from .geometry import Geometry
from .scene import PointLight, Scene
from .tracer import Tracer

INV_PI = 1.0 / np.pi


@dataclass
class SurfacePoints:
    """Camera-ray hits with the normals oriented towards the viewer."""

    idx: np.ndarray        # (M,) indices into the ray batch
    prim: np.ndarray       # (M,) triangle ids
    x: np.ndarray          # (M,3) positions (float64, refined)
    bary: np.ndarray       # (M,3)
    ng: np.ndarray         # (M,3) geometric normal, facing the viewer
    ns: np.ndarray         # (M,3) shading normal, flipped like ng


def surface_points(geom: Geometry, o, d, hits) -> SurfacePoints:
    idx = np.flatnonzero(hits.hit)
    prim = hits.prim[idx]
    x = o[idx] + hits.t[idx, None] * d[idx]
    bary = geom.barycentric(prim, x)
    ng = geom.face_normal[prim]
    ns = geom.shading_normal(prim, bary)
    flip = np.where(vec.dot(ng, d[idx]) > 0, -1.0, 1.0)[:, None]
    return SurfacePoints(idx, prim, x, bary, ng * flip, ns * flip)


class DirectLighting:
    """Point and sun lights with hard shadows, diffuse ``ρ/π`` reflection and emission.

    :meth:`shade` is written once on duals: with ``pk = None`` it is the plain radiance, with
    parameter tangents it also differentiates lights, albedo and emission (visibility is
    evaluated at ``p0`` and held fixed, DESIGN §3).
    """

    def __init__(self, scene: Scene, geom: Geometry, tracer: Tracer):
        self.scene, self.geom, self.tracer = scene, geom, tracer
        self.albedo = np.array([m.albedo for m in scene.materials])
        self.emission = np.array([m.emission for m in scene.materials])
        self.d_albedo = np.array([m.d_albedo for m in scene.materials])
        self.d_emission = np.array([m.d_emission for m in scene.materials])

    def emitted(self, prim, pk=None) -> Dual:
        m = self.geom.material[prim]
        return param(self.emission[m], self.d_emission[m], pk)

    def shade(self, x: Dual, ng: Dual, ns: Dual, prim: np.ndarray, pk=None) -> Dual:
        """``L_e + (ρ/π) Σ_lights E_light`` (M,3) at surface points, shadow rays included."""
        return self.emitted(prim, pk) + self.reflected(x, ng, ns, prim, pk)

    def reflected(self, x: Dual, ng: Dual, ns: Dual, prim: np.ndarray, pk=None) -> Dual:
        """``(ρ/π) Σ_lights E_light`` (M,3): the diffuse reflection of point and sun lights."""
        m = self.geom.material[prim]
        rho = param(self.albedo[m], self.d_albedo[m], pk)
        E = Dual(np.zeros((len(prim), 3)))
        for light in self.scene.point_lights + self.scene.sun_lights:
            E = E + self.irradiance(light, x, ng, ns, pk)
        return rho * E * INV_PI

    def irradiance(self, light, x: Dual, ng: Dual, ns: Dual, pk=None, shadows: bool = True) -> Dual:
        """``E`` (M,3) of one point or sun light at ``x``: ``(P c / 4π) ⟨N, ω⟩ / r²`` or
        ``E c ⟨N, ω⟩``, zero where the light is below the shading or the geometric surface, and
        (with ``shadows``) where a shadow ray is blocked."""
        point = isinstance(light, PointLight)
        if point:
            to = param(light.position, light.d_position, pk) - x
            r2 = dot(to, to)
            w = to / sqrt(r2).col()
            cos = dot(ns, w)
            power = param(light.power * light.color, light.d_power * light.color + light.power * light.d_color, pk)
            E = power * (1 / (4 * np.pi)) * (cos / r2).col()
        else:
            w = -param(light.direction, light.d_direction, pk)
            cos = dot(ns, w)
            E = param(light.strength * light.color, light.d_strength * light.color + light.strength * light.d_color,
                      pk) * cos.col()
        wv = np.broadcast_to(w.v, x.v.shape)
        ok = (cos.v > 0) & (vec.dot(ng.v, wv) > 0)
        if point:
            ok &= r2.v > self.tracer.offset ** 2
        if shadows and ok.any():
            origin = x.v[ok] + self.tracer.offset * ng.v[ok]
            dist = np.sqrt(r2.v[ok]) - 2 * self.tracer.offset if point else np.full(int(ok.sum()), np.inf)
            ok[ok] = ~self.tracer.occluded(origin, np.ascontiguousarray(wv[ok]), dist)
        return where(ok[:, None], E, 0.0)
