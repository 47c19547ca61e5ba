"""Secondary boundaries at the camera vertex: the visibility of the first bounce (issue 12,
strategy X; DESIGN §3, §5).

At a camera hit ``x`` (a material point with velocity ``V_x``) the bounce integrates, over
directions ``ω``, ``F(ω) = f_r(ω_o, ω) cos⁺θ_ω L_o(z(ω) → x)`` with ``z(ω)`` the first surface
along ``ω``.  Where an edge is a silhouette seen from ``x`` the surface seen along ``ω`` jumps
from the occluder to what lies behind it, and that curve of directions moves.  In material form
(only the side behind the edge, ``F_behind``, appears: the occluder is bounded in its own
material by its own mesh edge)

    B(x) = Σ_edges ∫ F_behind(ω) ⟨n_ω, ω̇_e − ω̇_b⟩ dl_ω,
    ⟨n_ω, ω̇_e − ω̇_b⟩ = ⟨n_ω, V_e − V_x⟩ / r_e − ⟨n_ω, V_z − V_x⟩ / r_z

(the boundary notes of issue 12, eqs. 2–3): ``e`` the edge point, ``r_e = |e − x|``, ``z`` the
point behind it along ``ω``, ``r_z = |z − x|`` (∞ for the world: its directions do not move),
``n_ω = ±(a − x) × (b − x)/|…|`` the normal of the plane through ``x`` and the edge, pointing
into the occluder (towards the opposite vertex ``q``).  The measure along the edge:
``dl_ω = |P_⊥ t̂_e| / r_e dl_e``, ``P_⊥ = I − ωωᵀ``, ``t̂_e`` the unit edge direction.

> Correction to DESIGN §5 (read-only): its ``(f_behind − f_front)⟨ω̇_e − ω̇_b, n_ω⟩`` mixes the
> material form (``f_behind ⟨ω̇_e − ω̇_b, n_ω⟩``, used here) with the Eulerian one
> (``(f_behind − f_front) ⟨ω̇_e, n_ω⟩``, valid only with an interior term taken at fixed
> direction); for bounces the mixed form adds a spurious ``f_front⟨ω̇_e − ω̇_b, n_ω⟩``.

**What ``L_o`` holds.**  The radiance along the ray that passes just outside the edge, by one
path estimate from ``z`` with ``max_bounces − 1`` more bounces (:func:`core.paths.trace_paths`:
next-event estimation at ``z`` and beyond), unbiased because ``B`` is linear in ``L_o``.  The
emission of ``z`` itself is left out where next-event estimation samples it (emitting
triangles), and lights with a size met on the way are not counted: that is direct light at
``x``, whose visibility boundary is the penumbra term (:mod:`core.penumbra`).  A ray that meets
no geometry sees the world: its shadows on camera-seen receivers (ambient occlusion of a moving
occluder) are this term too.

**Sampling** (the notes' §7, first version).  One edge sample per camera hit: an edge of the
global candidate table (flat edges dropped) with probability ∝ its length, ×20 for edges that
move (edges whose ends have a velocity: at a static edge ``ω̇_e − ω̇_b`` vanishes unless what is
behind or ``x`` moves, so they get a small share, never zero); a point uniform on it.  Rejected
per sample: not a silhouette from ``x``, below ``x``'s surface, hidden from ``x``.  The value is
multiplied by the path prefix's throughput (1 at the camera vertex) and splatted with
``h_j(s)`` like the radiance.  The shadows on the first bounce vertex are the penumbra term's
(:func:`core.boundary._through_bounce`).  Not covered: the secondary boundaries at vertices
after the first bounce (shadows there, the visibility of later bounces); the report says so.
"""
from __future__ import annotations

import numpy as np

from . import crossings, paths, streams, vec
from .dual import Dual
from .edges import Edges
from .tracer import Hits

#: how much likelier an edge that moves is than one that does not (edge choice)
MOVING_WEIGHT = 20.0
#: the ray behind an edge passes it at this distance (relative to r_e) on the lit side
OUTSIDE_REL = 1e-5


def needed(state, settings) -> bool:
    """The bounce boundary has something to do: some surface reflects light, and a bounce is
    traced or the world lights the camera hits (its shadows are this term)."""
    if not any(_reflects(m) for m in state.scene.materials):
        return False
    return settings.max_bounces > 0 or len(state.lights.world) > 0


def needed_for(scene, settings) -> bool:
    """:func:`needed` (or :func:`crossing_segments`) from the scene itself (before its state is
    built: the pass planner; DESIGN §8: black surfaces cast no visible shadow of the world and
    send no bounce)."""
    from .lights import WorldLight
    if not any(_reflects(m) for m in scene.materials):
        return False
    # (an emitting surface may cross another as something moves: crossing_segments)
    emitter_moves = any(np.any(m.emission != 0) for m in scene.materials) and any(m.moves for m in scene.meshes)
    return settings.max_bounces > 0 or len(WorldLight(scene)) > 0 or emitter_moves


def _reflects(m) -> bool:
    """A material reflects some light: a BSDF node of non-zero weight, or (without nodes) a
    non-black diffuse colour (or one that changes with p)."""
    if m.bsdfs:
        return any(b.weight != 0 or b.d_weight != 0 for b in m.bsdfs)
    return bool(np.any(m.albedo != 0) or np.any(m.d_albedo != 0))


class BounceEdges:
    """The candidate edges of the bounce boundary and their sampling distribution (built once
    per scene state)."""

    def __init__(self, state):
        geom = state.geom
        e = state.edges
        nf = geom.face_normal
        boundary = e.f1 < 0
        f1 = np.where(boundary, e.f0, e.f1)
        flat = ~boundary & (vec.dot(nf[e.f0], nf[f1]) > 1 - 1e-12)
        self.edges: Edges = e.take(np.flatnonzero(~flat))
        E = self.edges
        A, B = geom.vertices[E.a], geom.vertices[E.b]
        self.length = np.linalg.norm(B - A, axis=1)
        moving = np.any(geom.velocity[E.a] != 0, axis=1) | np.any(geom.velocity[E.b] != 0, axis=1)
        w = self.length * np.where(moving, MOVING_WEIGHT, 1.0)
        self.total = float(w.sum())
        self.prob = w / self.total if self.total > 0 else w
        self.cdf = np.cumsum(self.prob)

    def __len__(self):
        return len(self.edges)


def _velocity(geom, prim, bary):
    """The material velocity (M,3) of triangles ``prim`` at barycentrics ``bary``."""
    return np.einsum("mk,mkd->md", bary, geom.velocity[geom.triangles[prim]])


def _seen_behind(state, o, d, hits, rows, n, settings, first, stream, direct=False):
    """``(L, z, zi)``: the radiance ``L`` (M,3) reaching camera hits along the bounce rays
    ``o + t d`` with first hits ``hits``, by one path estimate with ``max_bounces − 1`` more
    bounces (the paths of image samples ``rows`` of the work item, random numbers of
    ``stream``), without the emission of ``z`` that next-event estimation samples (direct
    light: the penumbra term's) unless ``direct``, the world's where a ray misses; ``z`` the
    vertices hit (None without a bounce) and ``zi`` their rows in ``L``.  With ``direct`` and no
    bounce, ``L`` is the emission of what the rays hit."""
    M = len(rows)
    L = np.zeros((M, 3))
    zi = np.zeros(0, np.int64)
    z = None
    if direct and settings.max_bounces < 1 and hits.hit.any():
        h = np.flatnonzero(hits.hit)
        L[h] = state.shading.emitted(hits.prim[h], None).v
    if settings.max_bounces >= 1:
        of = np.zeros((n, 3))
        df = np.tile([0.0, 0.0, 1.0], (n, 1))
        of[rows], df[rows] = o, d
        hf = Hits(np.full(n, -1, np.int64), np.full(n, np.inf))
        hf.prim[rows], hf.t[rows] = hits.prim, hits.t
        rand = streams.PathStreams(settings.seed, first, n, stream_base=stream)
        _, verts = paths.trace_paths(state, of, df, settings.max_bounces - 1, rand, hits=hf)
        if verts and len(verts[0].sample):
            L = paths.path_radiance(state, verts, n)[rows]
            z = verts[0]
            pos = np.full(n, -1, np.int64)
            pos[rows] = np.arange(M)
            zi = pos[z.sample]
            emitted = state.shading.emitted(z.sp.prim, None).v
            mesh = state.lights.mesh
            if mesh is not None and len(mesh) and not direct:
                nee = mesh.sides[z.sp.prim] > 0          # next-event estimation samples it: direct light
                L[zi] -= emitted * nee[:, None]
    miss = ~hits.hit
    L[miss] = state.lights.background(d[miss])
    return L, z, zi


def bounce_boundary(state, edges: BounceEdges, v0, n: int, settings, first: int) -> np.ndarray:
    """``B(x)`` (n,3) per image sample of a work item whose camera hits are ``v0`` (a
    :class:`core.paths.Vertex`); zero where the path has no camera hit.  ``first`` is the work
    item's first image sample (the random numbers are the sample's)."""
    out = np.zeros((n, 3))
    M = len(v0.sample)
    if not M or not len(edges) or edges.total <= 0:
        return out
    geom, tracer = state.geom, state.tracer
    E = edges.edges
    u = streams.uniforms(settings.seed, streams.BOUNCE_EDGE, first, n, 2)[v0.sample]
    k = np.minimum(np.searchsorted(edges.cdf, u[:, 0] * edges.cdf[-1], side="right"), len(E) - 1)
    t = u[:, 1]
    A, B = geom.vertices[E.a[k]], geom.vertices[E.b[k]]
    e = A + t[:, None] * (B - A)
    Ve = (1 - t)[:, None] * geom.velocity[E.a[k]] + t[:, None] * geom.velocity[E.b[k]]
    sp = v0.sp
    x, ng = sp.x, sp.ng
    to_e = e - x
    r_e = vec.norm(to_e)
    w = to_e / np.maximum(r_e, 1e-300)[:, None]
    # a silhouette from x (boundary edge, or its faces face x differently), above x's surface
    nf = geom.face_normal
    f0, f1 = E.f0[k], E.f1[k]
    f1s = np.where(f1 >= 0, f1, f0)
    # the first corners of these faces only (not of every triangle: per work item)
    s0 = vec.dot(nf[f0], x - geom.vertices[geom.triangles[f0, 0]])
    s1 = vec.dot(nf[f1s], x - geom.vertices[geom.triangles[f1s, 0]])
    ok = (f1 < 0) | ((s0 > 0) != (s1 > 0))
    ok &= (vec.dot(ng, w) > 0) & (r_e > tracer.face_offset[sp.prim]) & (np.abs(s0) > 0)
    i = np.flatnonzero(ok)
    if not len(i):
        return out
    from .boundary import _seen_from
    o = tracer.spawn(x[i], ng[i], sp.prim[i])
    seen = _seen_from(tracer, o, e[i], f0[i], f1[i], which="all")
    i = i[seen]
    if not len(i):
        return out
    o = tracer.spawn(x[i], ng[i], sp.prim[i])
    ki = k[i]
    # n_ω: the normal of the plane (x, edge), into the occluder
    m = np.cross(A[i] - x[i], B[i] - x[i])
    m /= np.maximum(vec.norm(m), 1e-300)[:, None]
    m *= np.sign(vec.dot(m, geom.vertices[E.q[ki]] - x[i]))[:, None]
    # the ray behind: just outside the edge on the lit side
    target = e[i] - (OUTSIDE_REL * r_e[i])[:, None] * m
    d = target - o
    d /= vec.norm(d)[:, None]
    hits = state.tracer.intersect(o, d)
    # something between x and the edge hides the ray behind it too: then nothing is seen past it
    front = hits.hit & (hits.t < r_e[i] * (1 - 1e-6) - tracer.face_offset[np.maximum(hits.prim, 0)])
    # the paths behind: path g of the work item is its image sample g (its random numbers do not
    # depend on which samples found an edge, nor on the work split)
    L, z, zi = _seen_behind(state, o, d, hits, v0.sample[i], n, settings, first, streams.BOUNCE_EDGE_PATHS)
    L[front] = 0.0
    # velocities: the edge point, x (material), what is behind (material; a direction: fixed)
    Vx = _velocity(geom, sp.prim[i], sp.bary[i])
    rate = vec.dot(m, Ve[i] - Vx) / r_e[i]
    if z is not None:
        Vz = _velocity(geom, z.sp.prim, z.sp.bary)
        r_z = vec.norm(z.sp.x - x[i][zi])
        rate[zi] -= vec.dot(m[zi], Vz - Vx[zi]) / r_z
    # F = f_r cos⁺ L along the ray; dl_ω/dl_e; 1/pdf per unit edge length
    clo = state.shading.closures(sp.prim[i], Dual(sp.ns[i]), Dual(ng[i]), Dual(-v0.d_in[i]), labels=Dual(sp.bary[i]))
    F = clo.eval_cos(Dual(d)).v * L
    te = (B[i] - A[i]) / edges.length[ki][:, None]
    wi = w[i]
    jac = vec.norm(te - wi * vec.dot(te, wi)[:, None]) / r_e[i]
    inv_pdf = edges.length[ki] / edges.prob[ki]
    val = F * (rate * jac * inv_pdf)[:, None]
    out[v0.sample[i]] = np.where(np.isfinite(val), val, 0.0)
    return out


def crossing_segments(state, settings):
    """The crossing segments (:mod:`core.crossings`, as any ray sees them) whose visibility from
    the camera hits :func:`crossing_boundary` samples, or None: with a bounce traced, every one;
    without, those on an emitting surface (their direct light, which no penumbra term holds)."""
    if not any(_reflects(m) for m in state.scene.materials):
        return None
    segs = crossings.segments_of(state, camera_only=False)
    if segs is None or not len(segs) or settings.max_bounces >= 1:
        return segs if segs is not None and len(segs) else None
    keep = _lit_across(state, segs.fa, segs.fb) | _lit_across(state, segs.fb, segs.fa)
    return segs.take(np.flatnonzero(keep)) if keep.any() else None


def _lit_across(state, emitter, other) -> np.ndarray:
    """Where triangle ``emitter`` emits and the ``other`` one casts shadows: the direct light of
    the first ends at their crossing (a surface that casts no shadow lets next-event estimation
    see the emitter through it, Cycles' Ray Visibility > Shadow)."""
    emits = state.lights.emits
    if emits is None:
        return np.zeros(len(emitter), bool)
    return emits[emitter] & state.geom.casts_shadow[other]


def crossing_boundary(state, segs, v0, n: int, settings, first: int) -> np.ndarray:
    """The visibility from the camera hits ``v0`` across the curves where moving surfaces cross
    (``segs``: :func:`crossing_segments`), per image sample (n,3) of a work item: the first
    bounce's, and the direct light of an emitting surface on one side.  At a camera hit ``x``,
    over the curve points ``c`` seen from it,

        B(x) = ∫_C [F_1 ⟨n_ω, ω̇_c − ω̇_1⟩ − F_2 ⟨n_ω, ω̇_c − ω̇_2⟩] dl_ω,
        ⟨n_ω, ω̇_c − ω̇_k⟩ = ⟨n_ω, ẋ_c − V_x⟩ / r_c − ⟨n_ω, V_k − V_x⟩ / r_k,

    ``n_ω`` the normal of the plane through ``x`` and the curve's tangent at ``c``, from side 1 to
    side 2; ``F_k = f_r cos⁺ L_o`` along the ray just on side ``k`` (``L_o`` all of it: the
    emission of what the ray meets too, whose visibility boundary here no penumbra term samples)
    and ``V_k``, ``r_k`` the material velocity and distance of what it meets (the two surfaces,
    at the curve); ``ẋ_c`` the curve point's velocity (:func:`core.crossings.curve_velocity`).
    It is the two-sided form of :func:`bounce_boundary` (a silhouette is its case ``ẋ_c = V_2``,
    ``r_2 = r_c``), as :func:`core.boundary.add_crossings` is of the primary silhouettes.  One
    curve point per camera hit, uniform on the curves' world length, ``dl_ω = |P_⊥ t̂| / r_c dl``."""
    out = np.zeros((n, 3))
    M = len(v0.sample)
    if not M or segs is None or not len(segs):
        return out
    geom, tracer = state.geom, state.tracer
    length = np.linalg.norm(segs.b - segs.a, axis=1)
    cdf = np.cumsum(length)
    u = streams.uniforms(settings.seed, streams.CROSSING_BOUNCE, first, n, 2)[v0.sample]
    k = np.minimum(np.searchsorted(cdf, u[:, 0] * cdf[-1], side="right"), len(segs) - 1)
    c = segs.a[k] + u[:, 1:2] * (segs.b[k] - segs.a[k])
    sp = v0.sp
    x, ng = sp.x, sp.ng
    to_c = c - x
    r_c = vec.norm(to_c)
    w = to_c / np.maximum(r_c, 1e-300)[:, None]
    ok = (vec.dot(ng, w) > 0) & (r_c > tracer.face_offset[sp.prim])
    i = np.flatnonzero(ok)
    if not len(i):
        return out
    from .boundary import _seen_from
    o = tracer.spawn(x[i], ng[i], sp.prim[i])
    seen = _seen_from(tracer, o, c[i], segs.fa[k[i]], segs.fb[k[i]], which="all")
    i, o = i[seen], o[seen]
    if not len(i):
        return out
    ki, ci, ri, wi = k[i], c[i], r_c[i], w[i]
    te = (segs.b[ki] - segs.a[ki]) / length[ki][:, None]
    m = np.cross(wi, te)
    m /= np.maximum(vec.norm(m), 1e-300)[:, None]
    Vx = _velocity(geom, sp.prim[i], sp.bary[i])
    xdot = crossings.curve_velocity(geom, segs.fa[ki], segs.fb[ki], ci)
    rate_c = vec.dot(m, xdot - Vx) / ri
    clo = state.shading.closures(sp.prim[i], Dual(sp.ns[i]), Dual(ng[i]), Dual(-v0.d_in[i]), labels=Dual(sp.bary[i]))
    val = np.zeros((len(i), 3))
    for side, stream in ((-1.0, streams.CROSSING_BOUNCE_PATHS), (1.0, streams.CROSSING_BOUNCE_PATHS + 1)):
        d = ci + (side * OUTSIDE_REL * ri)[:, None] * m - o
        d /= vec.norm(d)[:, None]
        hits = tracer.intersect(o, d)
        z = paths.surface_points(geom, o, d, hits)          # what the ray meets just on this side
        L, _, _ = _seen_behind(state, o, d, hits, v0.sample[i], n, settings, first, stream, direct=True)
        # the emission met is direct light across the crossing where the other surface casts
        # shadows; else next-event estimation sees through it (left out: only its BSDF-sampled,
        # MIS-weighted part would change there)
        other = np.where(z.prim == segs.fa[ki][z.idx], segs.fb[ki][z.idx], segs.fa[ki][z.idx])
        dark = ~_lit_across(state, z.prim, other)
        if dark.any():
            L[z.idx[dark]] -= state.shading.emitted(z.prim[dark], None).v
        rate = rate_c.copy()
        rate[z.idx] -= vec.dot(m[z.idx], _velocity(geom, z.prim, z.bary) - Vx[z.idx]) / vec.norm(z.x - x[i][z.idx])
        # side 1 (−n_ω) adds its flux, side 2 takes its own away
        val -= side * clo.eval_cos(Dual(d)).v * L * rate[:, None]
    jac = vec.norm(te - wi * vec.dot(te, wi)[:, None]) / ri
    val *= (jac * cdf[-1])[:, None]
    out[v0.sample[i]] = np.where(np.isfinite(val), val, 0.0)
    return out
