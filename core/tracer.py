"""Ray queries over embreex: one BVH per scene state, batched closest-hit and occlusion.

Embree works in float32; the hit distance is recomputed in float64 against the plane of the hit
triangle, so positions (and everything differentiated from them) are exact to float64 rounding
whatever the scene's scale.

**Offsets are local** (as pbrt-v4's spawned rays, *Physically Based Rendering* 4th ed. §6.8.6):
what Embree knows of a surface point is its float32 rounding, so a ray that leaves triangle
``f`` starts ``δ_f`` along the face's geometric normal (on the side it leaves to), with

    δ_f = OFFSET_ULPS · 2⁻²⁴ · ( Σ_axis |n_f,axis| · max_vertex |v_axis|  +  L_f ),

``2⁻²⁴`` the float32 unit roundoff, ``max_vertex |v_axis|`` the largest coordinate of the
triangle's own vertices on each axis (the rounding of the hit point and of the vertices, seen
along the normal: an axis the plane does not lean on adds nothing) and ``L_f`` its longest edge
(Embree's own arithmetic, relative to the triangle's size).  It depends on the triangle alone:
another object anywhere else changes nothing, and a scene scaled by any factor within float32's
range gets offsets scaled alike.  A ray that ends at a point ``z`` (a light) stops
:meth:`Tracer.end_margin` short of it, the float32 rounding of ``z`` and of the ray's length.

Cycles' ray visibility: meshes with ``visible_shadow`` off are left out of the BVH that shadow
rays query, meshes with ``visible_camera`` off out of the one camera rays query (a second and
third BVH over the same vertices, built only when a flag is off); every other ray sees all.
Camera rays may carry an interval ``tnear ≤ t ≤ tfar`` (the clipping planes).

embreex releases the GIL while it traces, so calls from several threads run in parallel
(:mod:`core.parallel`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import vec
from .geometry import Geometry

#: float32 unit roundoff: Embree holds vertices, origins and directions in float32
EPS32 = 2.0 ** -24
#: spawn offset in float32 roundings of the triangle's own coordinates.  Measured on lit planes
#: at 1e3…3e5 from the origin and of sizes 1e3…1e5, tilted at random: acne below 1 (0.5 for the
#: size term alone), none from 1 on; 4 leaves a margin for Embree's own arithmetic.
OFFSET_ULPS = 4.0
#: shadow rays per Embree call (the float32 copies of a batch's rays are made a chunk at a time)
SHADOW_CHUNK = 1 << 12


def face_offsets(geom: Geometry) -> np.ndarray:
    """``δ_f`` (T,) of every triangle (module docstring)."""
    if len(geom) == 0:
        return np.zeros(0)
    a, b, c = geom.corners()
    m = np.maximum(np.maximum(np.abs(a), np.abs(b)), np.abs(c))          # (T,3) per axis
    longest = np.sqrt(np.maximum(np.maximum(vec.dot(b - a, b - a), vec.dot(c - b, c - b)), vec.dot(a - c, a - c)))
    return OFFSET_ULPS * EPS32 * (vec.dot(np.abs(geom.face_normal), m) + longest)


@dataclass
class Hits:
    """Closest hits of a ray batch; ``prim = −1`` where the ray missed."""

    prim: np.ndarray      # (N,) int, triangle index into the Geometry
    t: np.ndarray         # (N,) float64 distance along the unit direction (inf on a miss; None once
                          # core.paths.trace_paths made the hits surface points)
    plane: np.ndarray = None  # (H,12) the hit triangles' ``Geometry.faces.plane`` rows, in ray order

    @property
    def hit(self) -> np.ndarray:
        return self.prim >= 0


class Tracer:
    """Closest hit and occlusion queries for one :class:`core.geometry.Geometry`."""

    def __init__(self, geom: Geometry):
        self.geom = geom
        self.face_offset = face_offsets(geom)
        self._scene = self._build(np.arange(len(geom)))
        self._subsets = {"all": (self._scene, None)}
        for which, keep in (("shadow", geom.casts_shadow), ("camera", geom.visible_camera)):
            if keep.all():
                self._subsets[which] = (self._scene, None)
            else:
                prims = np.flatnonzero(keep)
                self._subsets[which] = (self._build(prims), prims)

    def with_subset(self, which: str, prims: np.ndarray) -> str:
        """Register the triangles ``prims`` as a BVH that ``which`` rays query (built once per
        name; e.g. only the other meshes near a moving one, :mod:`core.crossings`)."""
        if which not in self._subsets:
            prims = np.asarray(prims, np.int64)
            self._subsets[which] = (self._build(prims), prims)
        return which

    def _build(self, prims):
        """An Embree scene of the triangles ``prims`` (None when there are none)."""
        if not len(prims):
            return None
        from embreex import mesh_construction, rtcore_scene
        scene = rtcore_scene.EmbreeScene()
        tri = self.geom.triangles[prims]
        if len(prims) < len(self.geom) // 2:
            # a subset gets its own vertices: embreex's build takes time with every vertex it
            # is given (0.4 s for 11 k triangles among 1 M, 3 ms with their own 17 k vertices)
            used, tri = np.unique(tri, return_inverse=True)
            scene_vertices = self.geom.vertices[used]
        else:
            scene_vertices = self.geom.vertices
        mesh_construction.TriangleMesh(scene, scene_vertices.astype(np.float32),
                                       tri.reshape(-1, 3).astype(np.int32))
        return scene

    @staticmethod
    def _f32(a):
        return np.ascontiguousarray(a, dtype=np.float32)

    def spawn(self, x: np.ndarray, n: np.ndarray, prim: np.ndarray) -> np.ndarray:
        """Origins for rays leaving triangles ``prim`` at ``x`` to the side of the unit normals
        ``n`` (± the face normal): ``x + δ_f n``."""
        o = vec.scale(n, self.face_offset[prim])
        o += x
        return o

    @staticmethod
    def end_margin(z: np.ndarray, length: np.ndarray) -> np.ndarray:
        """How far short of an end point ``z`` (N,3) a ray of ``length`` (N,) stops: the float32
        rounding of ``z`` and of the ray's own length, in :data:`OFFSET_ULPS`."""
        return OFFSET_ULPS * EPS32 * (vec.max_abs(z) + length)

    def intersect(self, o: np.ndarray, d: np.ndarray, tnear=None, tfar=None, which: str = "all") -> Hits:
        """Closest hit along unit directions ``d`` from origins ``o`` (both (N,3)), among the
        triangles ``which`` rays see (``"all"``, ``"camera"``, ``"shadow"``), at distances
        ``tnear ≤ t ≤ tfar`` when given ((N,) arrays; the BVH query starts at ``tnear``)."""
        n = len(o)
        scene, prims = self._subsets[which]
        if scene is None or n == 0:
            return Hits(np.full(n, -1, np.int64), np.full(n, np.inf))
        oq, dist = o, None
        if tnear is not None:
            oq = o + np.asarray(tnear, np.float64)[:, None] * d
        if tfar is not None:
            dist = self._f32(np.minimum(np.asarray(tfar, np.float64) - (0 if tnear is None else tnear), 3.0e38))
        prim = np.asarray(scene.run(self._f32(oq), self._f32(d), dists=dist))
        if prims is not None:
            prim = np.where(prim >= 0, np.take(prims, np.maximum(prim, 0)), -1)
        prim = prim.astype(np.int64)
        t = np.full(n, np.inf)
        h = np.flatnonzero(prim >= 0)
        if len(h):
            # float64 distance to the hit triangle's plane: t = ⟨a − o, n_f⟩ / ⟨d, n_f⟩
            every = len(h) == n
            P = np.take(self.geom.faces.plane, prim if every else np.take(prim, h), axis=0)
            nf = P[:, 3:6]
            dh = d if every else np.take(d, h, axis=0)
            den = vec.dot(dh, nf)
            den[den == 0] = 1e-300
            ao = P[:, 0:3] - (o[0] if o.strides[0] == 0 else (o if every else np.take(o, h, axis=0)))
            t_h = vec.dot(ao, nf)
            t_h /= den
            np.maximum(t_h, 0.0, out=t_h)
            if every:
                t = t_h
            else:
                t[h] = t_h
            return Hits(prim, t, P)
        return Hits(prim, t)

    def occluded(self, o: np.ndarray, d: np.ndarray, tmax: np.ndarray, which: str = "shadow") -> np.ndarray:
        """True where something ``which`` rays see (shadow casters by default) lies along
        ``o + t d`` for ``0 < t < tmax``."""
        n = len(o)
        scene = self._subsets[which][0]
        if scene is None or n == 0:
            return np.zeros(n, bool)
        out = np.empty(n, bool)
        tmax = np.broadcast_to(np.asarray(tmax, np.float64), (n,))
        # in chunks: the float32 copies Embree needs stay a fixed size, not the batch's
        for a in range(0, n, SHADOW_CHUNK):
            b = min(a + SHADOW_CHUNK, n)
            dist = np.minimum(tmax[a:b], 3.0e38)
            r = scene.run(self._f32(o[a:b]), self._f32(d[a:b]), dists=self._f32(dist), query="OCCLUDED")
            np.greater_equal(np.asarray(r), 0, out=out[a:b])
        return out
