"""Paths up to ``max_bounces`` (Cycles' meaning), traced once at ``p0``, evaluated on duals.

Tracing (:func:`trace_paths`, values only): vertex 1 is the camera-ray hit; at every vertex the
lights are sampled and their shadow rays traced (:meth:`core.lights.LightSet.sample`), and a
bounce direction is drawn from the BSDF (:meth:`core.bsdf.Closures.sample`, density ``pdf_ω``)
and traced to the next vertex.  The lights the bounce meets before that vertex (lights with a
size; past all geometry, sun disks and the world) become light terms of the vertex it left
(:meth:`core.lights.LightSet.hits`), and a vertex on an emitting triangle carries the MIS weight
of its emission.  After the last bounce one more bounce is traced when the scene has anything a
bounce can meet (as Cycles does: emission found by BSDF sampling pairs with next-event
estimation by MIS, and emitters not sampled by next-event estimation are found that way); its
vertices are *terminal*: they only emit.  Every random decision, MIS weight and visibility is
taken here, at ``p0``, and then held fixed.

Evaluation in material form (:func:`contributions`, DESIGN §3): every vertex is a material
point (triangle + barycentrics), so the path's measurement is written in area measure,

    C_k = T_1 ⋯ T_{k−1} (w_k L_e(x_k) + R(x_k)),
    T_i = f_i(ω_{i−1}, ω) ⟨n_s,i, ω⟩ |⟨n_f,i+1, ω⟩| / r² / pdf_A,

with ``pdf_A = pdf_ω |⟨n_f,i+1, ω⟩| / r²`` evaluated at ``p0`` and held fixed (the sample is
fixed; only the integrand moves), so ``T_i`` is the usual throughput ``f cos / pdf_ω`` in value
and carries the derivative of the geometry term.  ``R`` is the light terms of the vertex
(:meth:`core.lights.LightSet.reflected`: next-event estimation and the lights its bounce met),
``w_k`` the MIS weight of the emission at ``x_k`` (1 at the camera hit).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import vec
from .divergence import face_divergence
from .dual import Dual, absolute, direction, dot, normalize, where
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
    d: np.ndarray = None   # (M,3) the directions of the rays that hit


def surface_points(geom: Geometry, o, d, hits) -> SurfacePoints:
    """The hits of rays ``o + t d`` as surface points (float64 positions from the refined ``t``),
    from the plane rows the tracer gathered (one gather per hit for all of it)."""
    idx = np.flatnonzero(hits.hit)
    every = len(idx) == len(d)
    prim = hits.prim if every else hits.prim[idx]
    P = np.take(geom.faces.plane, prim, axis=0) if hits.plane is None else hits.plane
    dh = d if every else np.take(d, idx, axis=0)
    x = dh * (hits.t if every else hits.t[idx])[:, None]
    x += o[0] if len(o) and o.strides[0] == 0 else (o if every else np.take(o, idx, axis=0))
    bary = geom.barycentric(prim, x, P)
    flip = np.where(vec.dot(P[:, 3:6], dh) > 0, -1.0, 1.0)[:, None]
    ng = P[:, 3:6] * flip
    ns = ng if not geom.any_smooth else geom.shading_normal(prim, bary) * flip   # (nothing writes into either)
    return SurfacePoints(idx, prim, x, bary, ng, ns, dh)


@dataclass
class Vertex:
    sp: SurfacePoints       # values at p0; sp.idx indexes the previous vertex's arrays (or rays)
    sample: np.ndarray      # (M,) index of the image sample each path belongs to
    parent: np.ndarray      # (M,) index into the previous vertex's arrays (None for vertex 1)
    d_in: np.ndarray        # (M,3) direction the vertex was reached along
    lights: list            # light terms here: [(family, LightSamples), …] (core.lights): next-event
                            # samples and the lights the bounce leaving the vertex met
    pdf_w: np.ndarray = None  # (M,) density at p0 of the bounce direction that reached it
    emission_weight: np.ndarray = None  # (M,) MIS weight of its emission (None: 1, the camera hit)
    terminal: bool = False  # reached by the bounce after the last: it only emits


def camera_hits(state, o, d):
    """The camera rays' closest hits: only meshes the camera sees (``visible_camera``), only
    between the clipping planes (:meth:`core.camera.PinholeCamera.clip_interval`).  Every
    camera ray of every pass goes through here."""
    tnear, tfar = state.camera.clip_interval(d)
    return state.tracer.intersect(o, d, tnear, tfar, which="camera")


def trace_paths(state, o, d, max_bounces: int, rand, hits=None) -> tuple:
    """Camera hits (``o``, ``d`` are camera rays: :func:`camera_hits`) and their bounces:
    ``(hits, [Vertex, ...])`` (vertex 1 first).  ``rand`` is the batch's
    :class:`core.streams.PathStreams` (ray ``i`` is path ``i`` of the batch).  ``hits``: the
    first hits already traced (rays that are no camera rays, e.g. from a surface)."""
    if hits is None:
        hits = camera_hits(state, o, d)
    sp = surface_points(state.geom, o, d, hits)
    hits.plane = hits.t = None          # consumed (13 floats a hit the rest of the work item need not hold)
    lights, tracer = state.lights, state.tracer
    verts = [Vertex(sp, sp.idx, None, sp.d, [])]
    for depth in range(max_bounces + 1):
        v = verts[-1]
        if not len(v.sample):
            break
        last = depth == max_bounces
        wo = Dual(-v.d_in) if state.shading.uses_wo else None
        clo = state.shading.closures(v.sp.prim, Dual(v.sp.ns), Dual(v.sp.ng), wo, labels=Dual(v.sp.bary))
        # where the bounce after the last is traced: everywhere an emitter only bounces find
        # exists, else only at glossy points (at diffuse ones MIS buys little against the
        # light's own sampling: next-event estimation takes weight 1 there)
        if not last:
            bounce = np.ones(len(v.sample), bool)
        elif not lights.hittable:
            bounce = np.zeros(len(v.sample), bool)
        else:
            bounce = np.ones(len(v.sample), bool) if lights.bounce_only else ~_diffuse_only(clo)
        if not bounce.any():
            # no bounce from here: the light samples need no closures (MIS), only where they reflect
            reflective = clo.reflective
            del clo                              # (memory in flight: the shadow rays come next)
            v.lights = _light_samples(lights, v, None, _at(lights, rand, depth, v.sample), bounce, reflective)
            break
        v.lights = _light_samples(lights, v, clo, _at(lights, rand, depth, v.sample), bounce)
        u = rand.bounce(depth)[v.sample]
        w, pdf = clo.sample(u)
        keep = np.flatnonzero((pdf > 0) & clo.reflective & bounce)
        o2 = tracer.spawn(v.sp.x[keep], v.sp.ng[keep], v.sp.prim[keep])
        h2 = tracer.intersect(o2, w[keep])
        if lights.hittable:
            v.lights += lights.hits(v.sp.x[keep], v.sp.ns[keep], w[keep], h2.t, keep, pdf[keep])
        sp2 = surface_points(state.geom, o2, w[keep], h2)
        parent = keep[sp2.idx]
        ew = lights.emission_weight(sp2.prim, v.sp.x[parent], v.sp.ns[parent], sp2.x, pdf[parent])
        if last:                     # the bounce after the last: keep the emitters it found
            e = np.flatnonzero(lights.emits[sp2.prim]) if lights.emits is not None else np.zeros(0, np.int64)
            sp2 = SurfacePoints(sp2.idx[e], sp2.prim[e], sp2.x[e], sp2.bary[e], sp2.ng[e], sp2.ns[e], sp2.d[e])
            parent, ew = parent[e], ew[e]
        verts.append(Vertex(sp2, v.sample[parent], parent, sp2.d, [], pdf[parent], ew, last))
        if last:
            break
    if verts[-1].terminal and not len(verts[-1].sample):
        verts.pop()
    return hits, verts


def _light_samples(lights, v, clo, u, bounce, reflective=None):
    """Next-event samples at the vertices that reflect light (a black surface needs none;
    ``reflective`` (M,) bool, by default the closures ``clo``'s), with MIS weights where a bounce
    is traced (``bounce`` (M,) bool; ``clo`` may be None where none is)."""
    if not len(lights):
        return []
    if reflective is None:
        reflective = clo.reflective
    if np.count_nonzero(reflective) == len(v.sample):
        return lights.sample(v.sp.x, v.sp.ng, v.sp.ns, v.sp.prim, u, clo if bounce.any() else None, bounce)
    r = np.flatnonzero(reflective)
    sp = v.sp
    out = lights.sample(sp.x[r], sp.ng[r], sp.ns[r], sp.prim[r], None if u is None else u[r],
                        clo.take(r) if bounce[r].any() else None, bounce[r])
    for _, s in out:
        s.vertex = r[s.vertex]
    return out


def _diffuse_only(clo) -> np.ndarray:
    """(M,) True where every lobe with a non-zero weight is diffuse (Lambert, Oren–Nayar)."""
    from .bsdf import Lambert, OrenNayar
    out = np.ones(len(clo), bool)
    for lobe, W in clo.lobes:
        if isinstance(lobe, (Lambert, OrenNayar)):
            continue
        nz = vec.any_positive(W.v)
        if lobe.idx is None:
            out &= ~nz
        else:
            out[lobe.idx] &= ~nz
    return out


def _at(lights, rand, depth, sample):
    """The light-sampling uniforms of the paths ``sample`` at ``depth`` (None: no light needs any)."""
    return rand.light(depth, lights.random_width)[sample] if lights.random_width else None


def dual_vertices(state, verts, kinds_of):
    """``surface_vertex`` of every path vertex; ``kinds_of(i)`` gives vertex i's tangent kinds."""
    return [surface_vertex(state.geom, v.sp.prim, v.sp.bary, v.d_in, kinds_of(i), v.sp.x) for i, v in enumerate(verts)]


def outgoing(state, verts, svs, k, pk):
    """``ω_o`` (dual, unit) at vertex ``k``: towards the camera centre or the previous vertex."""
    if k == 0:
        C, _, _ = state.camera.pose(pk)
        return normalize(C - svs[0].x)
    return normalize(svs[k - 1].x[verts[k].parent] - svs[k].x)


def contributions(state, verts, svs, pk, seed=None):
    """``C_k`` (dual, (M_k,3), aligned with vertex k) of every path prefix: the vertex's weighted
    emission and its light terms.  ``seed``: the light-vertex slots of the seed's route
    (:class:`core.lights.SeedSlots`)."""
    shading, lights = state.shading, state.lights
    out, P, prev = [], None, None
    for k, (v, sv) in enumerate(zip(verts, svs)):
        E = shading.emitted(v.sp.prim, pk)
        if v.emission_weight is not None:
            E = E * v.emission_weight[:, None]
        if not v.terminal:
            wo = outgoing(state, verts, svs, k, pk) if shading.uses_wo else None
            clo = shading.closures(v.sp.prim, sv.ns, sv.ng, wo, pk, labels=sv.labels)
            E = E + lights.reflected(v.lights, sv.x, clo, pk, seed)
        if k == 0:
            C = E
        else:
            par = v.parent
            w, inv_r2 = direction(sv.x - svs[k - 1].x[par])
            cos_o = absolute(dot(sv.ng, w))
            pdf_area = v.pdf_w * cos_o.v * inv_r2.v
            # a hit the bounce ray only grazes (cos_o = 0: a ray in the plane of the face it
            # meets, at the corner of two axis-aligned walls) has no area density: f/pdf_w in
            # solid angle, which the area form here cannot carry (0/0); an event of measure
            # zero, dropped (it put a NaN in a room's image at 2048 spp)
            ok = pdf_area > 0
            inv = np.divide(1.0, pdf_area, out=np.zeros_like(pdf_area), where=ok)
            g = cos_o * inv_r2 * inv
            if not ok.all():
                g = where(ok, g, 0.0)
            T = prev.take(par).eval_cos(w) * g.col()
            P = T if P is None else P[par] * T
            C = P * E
        out.append(C)
        prev = None if v.terminal else clo
    return out


def shade(state, prim, x: Dual, ng: Dual, ns: Dual, pk=None, u=None, wo=None, labels=None) -> Dual:
    """``L_e + R`` (M,3) at surface points seen directly (lights sampled at ``x``'s value with
    the uniforms ``u``; next-event estimation alone, no MIS), towards ``wo`` (dual; needed by
    glossy materials), at barycentric ``labels`` (dual; needed by textured ones)."""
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
