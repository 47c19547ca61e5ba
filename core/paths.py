"""Paths up to ``max_bounces`` (Cycles' meaning), traced once at ``p0``, evaluated on duals.

Tracing (values only): vertex 1 is the camera-ray hit; from vertex ``k`` a direction is drawn
from the cosine distribution about the shading normal, ``pdf_ω = ⟨n_s, ω⟩/π``, and traced to
vertex ``k+1``.  Next-event estimation at every vertex (:class:`core.radiance.DirectLighting`).

Evaluation in material form (DESIGN §3): every vertex is a material point (triangle +
barycentrics), so the path's measurement is written in area measure,

    C_k = T_1 ⋯ T_{k−1} R(x_k),    T_i = (ρ_i/π) ⟨n_s,i, ω⟩ |⟨n_f,i+1, ω⟩| / r² / pdf_A,

with ``pdf_A = pdf_ω |⟨n_f,i+1, ω⟩| / r²`` evaluated at ``p0`` and held fixed (the sample is
fixed; only the integrand moves), so ``T_i = ρ_i`` in value and carries the derivative of the
geometry term.  ``R`` is the reflected direct light; vertex 1 adds its emission.  Emission met
after a bounce is not counted (emissive meshes light nothing in this core).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .divergence import face_divergence
from .dual import Dual, absolute, dot, param, sqrt
from .radiance import INV_PI, SurfacePoints, surface_points
from .surface import SurfaceVertex, surface_vertex


@dataclass
class Vertex:
    sp: SurfacePoints       # values at p0; sp.idx indexes the previous vertex's arrays (or rays)
    sample: np.ndarray      # (M,) index of the image sample each path belongs to
    parent: np.ndarray      # (M,) index into the previous vertex's arrays (None for vertex 1)
    d_in: np.ndarray        # (M,3) direction the vertex was reached along


def cosine_directions(ns: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Directions about unit normals ``ns`` with density ``cos θ / π`` from uniforms ``u`` (M,2)."""
    r = np.sqrt(u[:, 0])
    phi = 2 * np.pi * u[:, 1]
    a = np.where(np.abs(ns[:, 0:1]) > 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    t1 = np.cross(ns, a)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(ns, t1)
    z = np.sqrt(np.maximum(0.0, 1.0 - u[:, 0]))
    return (r * np.cos(phi))[:, None] * t1 + (r * np.sin(phi))[:, None] * t2 + z[:, None] * ns


def trace_paths(state, o, d, max_bounces: int, rng) -> tuple:
    """Camera hits and their bounces: ``(hits, [Vertex, ...])`` (vertex 1 first)."""
    hits = state.tracer.intersect(o, d)
    sp = surface_points(state.geom, o, d, hits)
    verts = [Vertex(sp, sp.idx, None, d[sp.idx])]
    albedo = state.lighting.albedo
    for _ in range(max_bounces):
        v = verts[-1]
        u = rng.random((len(v.sample), 2))
        if not len(v.sample):
            break
        w = cosine_directions(v.sp.ns, u)
        alive = (np.sum(w * v.sp.ng, axis=1) > 0) & (np.sum(w * v.sp.ns, axis=1) > 0) \
            & np.any(albedo[state.geom.material[v.sp.prim]] > 0, axis=1)
        keep = np.flatnonzero(alive)
        o2 = v.sp.x[keep] + state.tracer.offset * v.sp.ng[keep]
        h2 = state.tracer.intersect(o2, w[keep])
        sp2 = surface_points(state.geom, o2, w[keep], h2)
        parent = keep[sp2.idx]
        verts.append(Vertex(sp2, v.sample[parent], parent, w[parent]))
    return hits, verts


def dual_vertices(state, verts, kinds_of):
    """``surface_vertex`` of every path vertex; ``kinds_of(i)`` gives vertex i's tangent kinds."""
    return [surface_vertex(state.geom, v.sp.prim, v.sp.bary, v.d_in, kinds_of(i)) for i, v in enumerate(verts)]


def contributions(state, verts, svs, pk):
    """``C_k`` (dual, (M_k,3), aligned with vertex k) of every path prefix, NEE at each vertex."""
    light = state.lighting
    out, P = [], None
    for k, (v, sv) in enumerate(zip(verts, svs)):
        if k == 0:
            C = light.shade(sv.x, sv.ng, sv.ns, v.sp.prim, pk)
        else:
            pv, ps, par = verts[k - 1], svs[k - 1], v.parent
            w = sv.x - ps.x[par]
            r2 = dot(w, w)
            w = w / sqrt(r2).col()
            cos_i = dot(ps.ns[par], w)
            cos_o = absolute(dot(sv.ng, w))
            pdf_area = (cos_i.v * INV_PI) * cos_o.v / r2.v
            m = state.geom.material[pv.sp.prim[par]]
            rho = param(light.albedo[m], light.d_albedo[m], pk)
            T = rho * ((cos_i * cos_o / r2) * (INV_PI / pdf_area)).col()
            P = T if P is None else P[par] * T
            C = P * light.reflected(sv.x, sv.ng, sv.ns, v.sp.prim, pk)
        out.append(C)
    return out


def to_samples(n, vert, values):
    """Scatter per-vertex values (M,C) onto the ``n`` samples (zeros where the path ended)."""
    out = np.zeros((n,) + values.shape[1:])
    out[vert.sample] = values
    return out


def index_to(verts, k, i):
    """Indices into vertex ``i``'s arrays of the ancestors of vertex ``k``'s entries (i ≤ k)."""
    idx = np.arange(len(verts[k].sample))
    for j in range(k, i, -1):
        idx = verts[j].parent[idx]
    return idx


def jacobian_rates(state, verts, svs):
    """``J̇`` (M_k,) at every vertex: the face's ``∇·V`` (eq. 10), ``(dA/dp)/A``."""
    g = state.geom
    return [face_divergence(sv.gphi, g.velocity[g.triangles[v.sp.prim]]) for v, sv in zip(verts, svs)]


def path_radiance(state, verts, n) -> np.ndarray:
    """Plain radiance (N,3) of traced paths (no tangents); zero for rays that missed.  The
    traced values are the vertices: no dual work, no surface frames."""
    svs = [SurfaceVertex(Dual(v.sp.x), Dual(v.sp.ng), Dual(v.sp.ns), None, None, None, None, None)
           for v in verts]
    return sum(to_samples(n, v, C.v) for v, C in zip(verts, contributions(state, verts, svs, None)))
