"""Ray queries over embreex: one BVH per scene state, batched closest-hit and occlusion.

Embree works in float32; the hit distance is recomputed in float64 against the plane of the hit
triangle, so positions (and everything differentiated from them) are exact to float64 rounding
whatever the scene's scale.  Rays that leave a surface start ``offset`` along its normal, with
``offset`` a fixed fraction of the scene's size (so a scene scaled by 1e-4 or 1e4 renders the
same image).  embreex releases the GIL while it traces, so calls from several threads run in
parallel (:mod:`core.parallel`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import vec
from .geometry import Geometry

#: Self-intersection offset as a fraction of the scene's length scale (float32 has 6e-8).
RELATIVE_OFFSET = 1e-5


@dataclass
class Hits:
    """Closest hits of a ray batch; ``prim = −1`` where the ray missed."""

    prim: np.ndarray      # (N,) int, triangle index into the Geometry
    t: np.ndarray         # (N,) float64 distance along the unit direction (inf on a miss)

    @property
    def hit(self) -> np.ndarray:
        return self.prim >= 0


class Tracer:
    """Closest hit and occlusion queries for one :class:`core.geometry.Geometry`."""

    def __init__(self, geom: Geometry, scale: float):
        self.geom = geom
        scale = max(scale, float(np.abs(geom.vertices).max()) if len(geom.vertices) else 0.0, 1e-300)
        self.offset = RELATIVE_OFFSET * scale
        self._scene = None
        if len(geom):
            from embreex import mesh_construction, rtcore_scene
            self._scene = rtcore_scene.EmbreeScene()
            mesh_construction.TriangleMesh(self._scene, geom.vertices.astype(np.float32),
                                           geom.triangles.astype(np.int32))

    @staticmethod
    def _f32(a):
        return np.ascontiguousarray(a, dtype=np.float32)

    def intersect(self, o: np.ndarray, d: np.ndarray) -> Hits:
        """Closest hit along unit directions ``d`` from origins ``o`` (both (N,3))."""
        n = len(o)
        if self._scene is None or n == 0:
            return Hits(np.full(n, -1, np.int64), np.full(n, np.inf))
        prim = self._scene.run(self._f32(o), self._f32(d)).astype(np.int64)
        t = np.full(n, np.inf)
        h = prim >= 0
        if h.any():
            a = self.geom.vertices[self.geom.triangles[prim[h], 0]]
            nf = self.geom.face_normal[prim[h]]
            den = vec.dot(d[h], nf)
            t_h = vec.dot(a - o[h], nf) / np.where(den == 0, 1e-300, den)
            t[h] = np.maximum(t_h, 0.0)
        return Hits(prim, t)

    def occluded(self, o: np.ndarray, d: np.ndarray, tmax: np.ndarray) -> np.ndarray:
        """True where something lies along ``o + t d`` for ``0 < t < tmax``."""
        n = len(o)
        if self._scene is None or n == 0:
            return np.zeros(n, bool)
        dist = np.minimum(np.asarray(tmax, np.float64), 3.0e38)
        r = self._scene.run(self._f32(o), self._f32(d), dists=self._f32(dist), query="OCCLUDED")
        return np.asarray(r) >= 0

    def raw_intersect(self, o32: np.ndarray, d32: np.ndarray) -> np.ndarray:
        """Embree's answer alone (primitive ids), for benchmarks against the refined query."""
        return self._scene.run(o32, d32)
