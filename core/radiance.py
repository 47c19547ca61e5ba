"""Direct lighting at camera-ray hits: Cycles' ``max_bounces = 0`` (DESIGN §2).

For a camera ray ``o + t d`` hitting a surface point ``x`` with shading normal ``N`` (both normals
flipped to face the viewer, as Cycles renders two-sided surfaces):

    L = L_e + (ρ/π) [ Σ_point  (P c / 4π) max(0, ⟨N, ω⟩) V(x, z) / |z − x|²
                     + Σ_sun    E c max(0, ⟨N, ω⟩) V(x, ω) ]

with ``ω`` the unit direction to the light and ``V`` the (hard) shadow visibility.  Lights below
the geometric surface contribute nothing.  Rays that miss see ``background``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import Geometry
from .scene import Scene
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
    flip = np.where(np.sum(ng * d[idx], axis=1) > 0, -1.0, 1.0)[:, None]
    return SurfacePoints(idx, prim, x, bary, ng * flip, ns * flip)


class DirectLighting:
    """Point and sun lights with hard shadows, diffuse ``ρ/π`` reflection and emission."""

    def __init__(self, scene: Scene, geom: Geometry, tracer: Tracer):
        self.scene, self.geom, self.tracer = scene, geom, tracer
        self.albedo = np.array([m.albedo for m in scene.materials])
        self.emission = np.array([m.emission for m in scene.materials])

    def radiance(self, o: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Radiance (N,3) along camera rays ``o + t d``."""
        hits = self.tracer.intersect(o, d)
        L = np.empty((len(o), 3))
        L[:] = self.scene.background
        if not hits.hit.any():
            return L
        sp = surface_points(self.geom, o, d, hits)
        L[sp.idx] = self.emission[self.geom.material[sp.prim]] + self.reflected(sp)
        return L

    def reflected(self, sp: SurfacePoints) -> np.ndarray:
        """``(ρ/π) Σ_lights E_light`` at the surface points (shadow rays included)."""
        rho = self.albedo[self.geom.material[sp.prim]]
        E = np.zeros((len(sp.prim), 3))
        lit = np.any(rho > 0, axis=1)
        if not lit.any():
            return E
        x, ng, ns = sp.x[lit], sp.ng[lit], sp.ns[lit]
        origin = x + self.tracer.offset * ng
        El = np.zeros((len(x), 3))
        for light in self.scene.point_lights:
            to = light.position - x
            r2 = np.sum(to * to, axis=1)
            r = np.sqrt(r2)
            w = to / r[:, None]
            cos = np.sum(ns * w, axis=1)
            ok = (cos > 0) & (np.sum(ng * w, axis=1) > 0) & (r > self.tracer.offset)
            if ok.any():
                vis = ~self.tracer.occluded(origin[ok], w[ok], r[ok] - 2 * self.tracer.offset)
                k = np.flatnonzero(ok)[vis]
                El[k] += (light.power / (4 * np.pi)) * light.color * (cos[k] / r2[k])[:, None]
        for sun in self.scene.sun_lights:
            w = np.broadcast_to(-sun.direction, x.shape)
            cos = ns @ -sun.direction
            ok = (cos > 0) & (ng @ -sun.direction > 0)
            if ok.any():
                vis = ~self.tracer.occluded(origin[ok], np.ascontiguousarray(w[ok]),
                                            np.full(int(ok.sum()), np.inf))
                k = np.flatnonzero(ok)[vis]
                El[k] += sun.strength * sun.color * cos[k, None]
        E[lit] = INV_PI * rho[lit] * El
        return E
