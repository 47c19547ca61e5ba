"""Paths up to ``max_bounces`` (Cycles' meaning), traced once at ``p0``, evaluated on duals.

Tracing (:func:`trace_paths`, values only): vertex 1 is the camera-ray hit; at every vertex the
lights are sampled and their shadow rays traced (:meth:`core.lights.LightSet.sample`), and a
bounce direction is drawn from the BSDF (:meth:`core.bsdf.Closures.sample`, density ``pdf_ω``)
and traced to the next vertex.  Every random decision and every visibility is taken here, at
``p0``, and then held fixed.

Evaluation in material form (:func:`contributions`, DESIGN §3): every vertex is a material
point (triangle + barycentrics), so the path's measurement is written in area measure,

    C_k = T_1 ⋯ T_{k−1} R(x_k),    T_i = f_i(ω_{i−1}, ω) ⟨n_s,i, ω⟩ |⟨n_f,i+1, ω⟩| / r² / pdf_A,

with ``pdf_A = pdf_ω |⟨n_f,i+1, ω⟩| / r²`` evaluated at ``p0`` and held fixed (the sample is
fixed; only the integrand moves), so ``T_i`` is the usual throughput ``f cos / pdf_ω`` in value
and carries the derivative of the geometry term.  ``R`` is the reflected direct light of
next-event estimation (:meth:`core.lights.LightSet.reflected`); vertex 1 adds its emission.
Emission met after a bounce is not counted (emitters are seen directly only in this core).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import vec
from .divergence import face_divergence
from .dual import Dual, absolute, dot, normalize, sqrt
from .geometry import Geometry
from .surface import SurfaceVertex, surface_vertex


@dataclass
class SurfacePoints:
    """Ray hits with the normals oriented towards where the ray came from."""

    idx: np.ndarray        # (M,) indices into the ray batch
    prim: np.ndarray       # (M,) triangle ids
    x: np.ndarray          # (M,3) positions (float64, refined)
    bary: np.ndarray       # (M,3)
    ng: np.ndarray         # (M,3) geometric normal, facing the incoming ray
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


@dataclass
class Vertex:
    sp: SurfacePoints       # values at p0; sp.idx indexes the previous vertex's arrays (or rays)
    sample: np.ndarray      # (M,) index of the image sample each path belongs to
    parent: np.ndarray      # (M,) index into the previous vertex's arrays (None for vertex 1)
    d_in: np.ndarray        # (M,3) direction the vertex was reached along
    lights: list            # next-event samples here: [(family, LightSamples), …] (core.lights)
    pdf_w: np.ndarray = None  # (M,) density at p0 of the bounce direction that reached it


def camera_hits(state, o, d):
    """The camera rays' closest hits: only meshes the camera sees (``visible_camera``), only
    between the clipping planes (:meth:`core.camera.PinholeCamera.clip_interval`).  Every
    camera ray of every pass goes through here."""
    tnear, tfar = state.camera.clip_interval(d)
    return state.tracer.intersect(o, d, tnear, tfar, which="camera")


def trace_paths(state, o, d, max_bounces: int, rand) -> tuple:
    """Camera hits (``o``, ``d`` are camera rays: :func:`camera_hits`) and their bounces:
    ``(hits, [Vertex, ...])`` (vertex 1 first).  ``rand`` is the batch's
    :class:`core.streams.PathStreams` (ray ``i`` is path ``i`` of the batch)."""
    hits = camera_hits(state, o, d)
    sp = surface_points(state.geom, o, d, hits)
    lights = state.lights
    verts = [Vertex(sp, sp.idx, None, d[sp.idx],
                    lights.sample(sp.x, sp.ng, sp.ns, sp.prim, _at(lights, rand, 0, sp.idx)))]
    for depth in range(max_bounces):
        v = verts[-1]
        if not len(v.sample):
            break
        u = rand.bounce(depth)[v.sample]
        clo = state.shading.closures(v.sp.prim, Dual(v.sp.ns), Dual(v.sp.ng), Dual(-v.d_in), labels=Dual(v.sp.bary))
        w, pdf = clo.sample(u)
        keep = np.flatnonzero((pdf > 0) & clo.reflective)
        o2 = state.tracer.spawn(v.sp.x[keep], v.sp.ng[keep], v.sp.prim[keep])
        h2 = state.tracer.intersect(o2, w[keep])
        sp2 = surface_points(state.geom, o2, w[keep], h2)
        parent = keep[sp2.idx]
        sample = v.sample[parent]
        verts.append(Vertex(sp2, sample, parent, w[parent],
                            lights.sample(sp2.x, sp2.ng, sp2.ns, sp2.prim, _at(lights, rand, depth + 1, sample)),
                            pdf[parent]))
    return hits, verts


def _at(lights, rand, depth, sample):
    """The light-sampling uniforms of the paths ``sample`` at ``depth`` (None: no light needs any)."""
    return rand.light(depth)[sample] if lights.random_width else None


def dual_vertices(state, verts, kinds_of):
    """``surface_vertex`` of every path vertex; ``kinds_of(i)`` gives vertex i's tangent kinds."""
    return [surface_vertex(state.geom, v.sp.prim, v.sp.bary, v.d_in, kinds_of(i)) for i, v in enumerate(verts)]


def outgoing(state, verts, svs, k, pk):
    """``ω_o`` (dual, unit) at vertex ``k``: towards the camera centre or the previous vertex."""
    if k == 0:
        C, _, _ = state.camera.pose(pk)
        return normalize(C - svs[0].x)
    return normalize(svs[k - 1].x[verts[k].parent] - svs[k].x)


def contributions(state, verts, svs, pk):
    """``C_k`` (dual, (M_k,3), aligned with vertex k) of every path prefix, NEE at each vertex."""
    shading, lights = state.shading, state.lights
    out, P, prev = [], None, None
    for k, (v, sv) in enumerate(zip(verts, svs)):
        wo = outgoing(state, verts, svs, k, pk) if shading.uses_wo else None
        clo = shading.closures(v.sp.prim, sv.ns, sv.ng, wo, pk, labels=sv.labels)
        R = lights.reflected(v.lights, sv.x, clo, pk)
        if k == 0:
            C = shading.emitted(v.sp.prim, pk) + R
        else:
            par = v.parent
            w = sv.x - svs[k - 1].x[par]
            r2 = dot(w, w)
            w = w / sqrt(r2).col()
            cos_o = absolute(dot(sv.ng, w))
            pdf_area = v.pdf_w * cos_o.v / r2.v
            T = prev.take(par).eval_cos(w) * (cos_o / r2 * (1.0 / pdf_area)).col()
            P = T if P is None else P[par] * T
            C = P * R
        out.append(C)
        prev = clo
    return out


def shade(state, prim, x: Dual, ng: Dual, ns: Dual, pk=None, u=None, wo=None, labels=None) -> Dual:
    """``L_e + R`` (M,3) at surface points seen directly (lights sampled at ``x``'s value with
    the uniforms ``u``), towards ``wo`` (dual; needed by glossy materials), at barycentric
    ``labels`` (dual; needed by textured ones)."""
    clo = state.shading.closures(prim, ns, ng, wo, pk, labels=labels)
    samples = state.lights.sample(x.v, ng.v, ns.v, prim, u)
    return state.shading.emitted(prim, pk) + state.lights.reflected(samples, x, clo, pk)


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
    svs = [SurfaceVertex(Dual(v.sp.x), Dual(v.sp.ng), Dual(v.sp.ns), None, None, None, None, None,
                         Dual(v.sp.bary)) for v in verts]
    return sum(to_samples(n, v, C.v) for v, C in zip(verts, contributions(state, verts, svs, None)))
