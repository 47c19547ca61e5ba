"""The boundary term by edge sampling: moving silhouettes and shadow edges (DESIGN §3, §5).

Boundaries fixed to the material (mesh edges, creases) need nothing in material form; what moves
relative to the material behind it is

* a **primary silhouette** over the surface it hides.  In image space, background side:

      B_j = ∫ h_j(s) L_b(s) ⟨u_e(s) − u_b(s), n_B(s)⟩ dl

  over visible silhouette edges, ``n_B`` the image normal into the occluder, ``u_e`` the image
  velocity of the edge's material point, ``u_b`` that of the surface seen just outside, ``L_b``
  its radiance (all bounces).  Edges are sampled by clipped image length, a point uniformly on
  the edge (stratified), one ray just outside it.
* a **shadow edge** of a point or sun light on its receiver.  For a point ``e`` on a silhouette
  edge seen from the light, the receiver point is ``x(p) = z + λ(e − z)``, ``λ = ⟨a − z, n⟩ /
  ⟨e − z, n⟩`` on the moving receiver plane ``(a, n)``; ``V_rel = ẋ − V_R(x)`` (the receiver's
  material velocity), ``n_S`` the receiver-plane normal of the shadow curve pointing into the
  shadow, ``∂x/∂l`` the shadow curve's tangent per unit edge length:

      S_j = ∫ h_j(π(x)) |dπ/dA|(x) L_lit(x) ⟨V_rel, n_S⟩ |∂x/∂l| dl.

  Edges are sampled by world length; skipped where ``e`` is itself in shadow or ``x`` is not
  seen by the camera.  A sun is the same with ``z`` at infinity along its direction.

Cycles' ray visibility and clipping: only meshes the camera sees have primary silhouettes, only
shadow casters have shadow edges (and block the light), and "seen by the camera" means between
the clipping planes with nothing the camera sees in front.

Issue 12 extends the shadow edges to every light with a size (strategy Y, :mod:`core.penumbra`:
the same code with the light point sampled; point and sun lights are its δ limit) and adds the
visibility of the first bounce at camera hits (strategy X, :mod:`core.secondary`, a pass of the
image driver: ``grad_boundary_bounce``), which also holds the world light's shadows, and the
shadow edges on the first bounce vertex (:func:`_through_bounce`: a shadow-edge sample
connected to a camera-seen point).  Not covered: shadows on later bounce vertices and the
visibility of bounces after the first, the moving
curve where a clipping plane cuts a moving surface, the cone edge of a spot of blend 0, and the
shadow-edge shift of the terminator offset; the report says so.  The estimates are integrals over edges: they are splatted with the tent
weights unnormalised (no film weight), at ``Λ/N`` per sample for ``N`` samples over length ``Λ``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from . import crossings, paths, secondary, streams
from .dual import Dual, cross, dot, normalize
from .vec import dot as vec_dot
from .edges import silhouettes
from .film import Film
from .interior import MaterialPaths
from .parallel import map_job, spans
from .penumbra import LightSide, light_sides
from .report import boundary_coverage
from .workers import Job

PK = np.array([1.0])
#: how far outside a silhouette the background ray passes, in pixels
OUTSIDE_PX = 1e-3
#: how far off the occluder (in face offsets) the rays past a shadow edge start
OUTSIDE_OFFSETS = 8.0
#: camera-space near plane of an edge, relative to the edge's larger depth
NEAR_REL = 1e-6


def _clip_box(sa, sb, lo, hi):
    """Liang–Barsky: parameter range ``[τ0, τ1]`` of segments ``sa → sb`` inside the box."""
    d = sb - sa
    t0 = np.zeros(len(sa))
    t1 = np.ones(len(sa))
    ok = np.ones(len(sa), bool)
    for p, q in ((-d[:, 0], sa[:, 0] - lo[0]), (d[:, 0], hi[0] - sa[:, 0]),
                 (-d[:, 1], sa[:, 1] - lo[1]), (d[:, 1], hi[1] - sa[:, 1])):
        with np.errstate(divide="ignore", invalid="ignore"):
            r = q / p
        ok &= ~((p == 0) & (q < 0))
        t0 = np.where(p < 0, np.maximum(t0, r), t0)
        t1 = np.where(p > 0, np.minimum(t1, r), t1)
    return t0, t1, ok & (t0 < t1)


def _stratified_on_lengths(lengths, n, rng):
    """``n`` stratified points over segments of the given lengths: (segment index, fraction)."""
    cum = np.cumsum(lengths)
    u = (np.arange(n) + rng.random(n)) / n * cum[-1]
    k = np.minimum(np.searchsorted(cum, u, side="right"), len(lengths) - 1)
    frac = (u - (cum[k] - lengths[k])) / lengths[k]
    return k, np.clip(frac, 0.0, 1.0)


def _seen_from(tracer, z, x, f0, f1, which="shadow", tnear=None):
    """True where the segment from the point ``z`` to the surface points ``x`` (on the faces
    ``f0``, and ``f1`` where ≥ 0: an edge's two faces, or a receiver) is clear of what ``which``
    rays see (shadow casters; ``"camera"``: what the camera sees, from ``tnear`` on).  A
    closest-hit query towards ``x``: clear where it misses, or first meets one of ``x``'s own
    faces (even a grazing one, which a shortened segment would not clear), or anything no nearer
    than ``x`` less the faces' local offset.  Nothing is shortened by a fraction of the
    segment's length."""
    to = x - z
    dist = np.linalg.norm(to, axis=1)
    h = tracer.intersect(np.ascontiguousarray(np.broadcast_to(z, x.shape)), to / dist[:, None],
                         tnear=tnear, which=which)
    tol = np.maximum(tracer.face_offset[f0], np.where(f1 >= 0, tracer.face_offset[np.maximum(f1, 0)], 0.0))
    return ~h.hit | (h.prim == f0) | (h.prim == f1) | (h.t >= dist - tol)


def _seen_from_camera(state, x, f0, f1):
    """:func:`_seen_from` the camera centre, as camera rays see: only between the clipping
    planes, through what the camera does not see, and past occluders nearer than ``clip_start``."""
    cam = state.camera
    to = x - cam.C
    d = to / np.linalg.norm(to, axis=1, keepdims=True)
    depth = vec_dot(to, cam.forward)
    seen = (depth >= cam.cam.clip_start) & (depth <= cam.cam.clip_end)
    tnear, _ = cam.clip_interval(d)
    j = np.flatnonzero(seen)
    seen[j] = _seen_from(state.tracer, cam.C, x[j], f0[j], f1[j], which="camera",
                         tnear=None if tnear is None else tnear[j])
    return seen


def _first_hit_past(tracer, o, d, f0, f1, which="all", outside=None):
    """Closest hits from points ``o`` on an edge along ``d``, skipping the edge's own faces
    ``f0``/``f1``: a line through a point of a face's edge meets the face's plane there only,
    so any later hit on them is float32 noise of a grazing ray.  Each such hit is passed by the
    distance along ``d`` that takes the ray its face's local offset off the face's plane,
    ``δ_f / |⟨d, n_f⟩|`` (``δ_f`` is a normal offset; at a silhouette ``|⟨d, n_f⟩|`` is small), but
    no further than the face's longest edge (the ray has left the face by then), and the ray
    traced on (at most twice).  ``t`` is measured from ``o``.

    ``outside`` (N,3): unit vectors ⟂ ``d`` pointing off the occluder.  The rays then start
    :data:`OUTSIDE_OFFSETS` face offsets that way, so a ray that leaves a silhouette edge almost
    in the plane of one of its faces (a light point near that plane) starts off that face
    (measured before either fix: 3 % of the samples of a cube under an area light whose edge is
    1 cm from a face's plane were lost to that face, a 10 % bias of the penumbra term)."""
    if outside is not None:
        f1s = np.where(f1 >= 0, f1, f0)
        delta = OUTSIDE_OFFSETS * np.maximum(tracer.face_offset[f0], tracer.face_offset[f1s])
        o = o + delta[:, None] * outside
    h = tracer.intersect(o, d, which=which)
    for _ in range(2):
        own = np.flatnonzero(h.hit & ((h.prim == f0) | (h.prim == f1)))
        if not len(own):
            break
        pf = h.prim[own]
        a, b, c = (tracer.geom.vertices[tracer.geom.triangles[pf, i]] for i in range(3))
        size = np.sqrt(np.maximum.reduce([np.sum((b - a) ** 2, 1), np.sum((c - b) ** 2, 1), np.sum((a - c) ** 2, 1)]))
        cos = np.abs(np.sum(d[own] * tracer.geom.face_normal[pf], axis=1))
        t0 = h.t[own] + np.minimum(tracer.face_offset[pf] / np.maximum(cos, 1e-300), size) + tracer.face_offset[pf]
        h2 = tracer.intersect(o[own] + t0[:, None] * d[own], d[own], which=which)
        h.prim[own] = h2.prim
        h.t[own] = h2.t + t0
    return h


def _splat(film: Film, s, values):
    """The tent splat of edge samples at image points ``s`` with ``values`` (unnormalised), as
    a window of :meth:`core.film.Film.new_image`: ``(first, block)``, ``block`` (k, 3) being
    its pixels ``first … first + k − 1``, the span the footprints reach; None when no sample
    lands on the image.  A work item's samples lie along a few edges, a few rows of the image:
    with a full-size accumulator per item (which also crossed the pipe from a worker whole) the
    term took 0.29 s at 1024² and 16 edge samples per px, 0.17 s without."""
    inside = (s[:, 0] > -1) & (s[:, 0] < film.width + 1) & (s[:, 1] > -1) & (s[:, 1] < film.height + 1)
    if not inside.any():
        return None
    idx, w, _, _ = film.footprint(s[inside])
    first = int(idx.min())
    block = np.zeros((int(idx.max()) - first + 1, 3))
    film.splat(block, idx, w, values[inside], offset=first)
    return first, block


def _add(acc, part) -> None:
    """``acc`` (a :meth:`core.film.Film.new_image`) ``+=`` a :func:`_splat` window: the same
    sums as adding the full-size image, which is zero outside the window."""
    if part is not None:
        first, block = part
        acc[first:first + len(block)] += block


# ------------------------------------------------------------------ primary silhouettes
def primary_boundary(state, settings, stats=None) -> np.ndarray:
    """``B_j`` (H, W, 3) of the moving primary silhouettes, ``settings.primary`` samples per
    pixel of silhouette length, traced in work items of at most ``settings.tile_samples`` on the
    cores (:func:`core.parallel.spans`, :func:`core.parallel.map_job`)."""
    return _alone(add_primary, state, settings, stats)


def _alone(add, state, settings, stats) -> np.ndarray:
    """The (H, W, 3) image of one boundary term ``add(state, settings, acc, stats)`` (its own
    accumulator, the border dropped)."""
    film = Film(state.camera.width, state.camera.height, 1)
    acc = film.new_image(3)
    add(state, settings, acc, stats)
    return film.inner(acc).copy()


def add_primary(state, settings, acc, stats=None) -> None:
    """:func:`primary_boundary` added into ``acc``, a :meth:`core.film.Film.new_image`
    accumulator (the estimator sums its terms in one: no full-size image per term): the
    silhouettes, and the curves where moving surfaces cross (:func:`add_crossings`)."""
    t_start = time.perf_counter()
    _add_silhouettes(state, settings, acc, stats)
    add_crossings(state, settings, acc, stats)
    state.timer.add("boundary_primary", t_start)


def _add_silhouettes(state, settings, acc, stats) -> None:
    spp, seed, max_bounces = settings.primary, settings.seed, settings.max_bounces
    cam, geom = state.camera, state.geom
    edges = silhouettes(geom, state.edges, point=cam.C)
    edges = edges.take(geom.visible_camera[edges.f0])       # meshes camera rays skip have none
    if len(edges) == 0:
        return
    A, B = geom.vertices[edges.a], geom.vertices[edges.b]
    seg = image_segments(cam, A, B)
    if seg is None:
        return
    sel = seg.sel
    lengths = seg.length[sel]
    total = float(lengths.sum())
    n = max(1, int(np.ceil(spp * total)))
    t_sampling = time.perf_counter()         # from here on, seconds ∝ n (core.samples' cost model)
    rng = streams.rng(seed, streams.PRIMARY_EDGE)
    k, frac = _stratified_on_lengths(lengths, n, rng)

    # the visible samples in drawing order (their index numbers their paths below: the same
    # random numbers however the work is cut)
    geo = (sel[k], frac, seg, A, B, edges)
    parts = list(map_job(Job(_edge_points, state, geo), spans(n, settings.tile_samples), settings))
    s, nB, Xe, Ve = (np.concatenate([p[q] for p in parts]) for q in range(4))
    del parts
    if stats is not None:
        stats.update(primary_edges=int(len(sel)), primary_samples=int(n), primary_visible=int(len(s)),
                     silhouette_length_px=total)
    if len(s):
        scale = total / n
        # work items of at most tile_samples edge samples on the cores, summed in order
        job = Job(_silhouette_paths, state, (s, nB, Xe, Ve, scale, max_bounces, seed))
        for part in map_job(job, spans(len(s), settings.tile_samples), settings):
            settings.check_cancel()
            _add(acc, part)
    if stats is not None:
        _add_sampling_seconds(stats, "primary_sampling_seconds", t_sampling)


def _add_sampling_seconds(stats, key, t0) -> None:
    """``stats[key] +=`` the seconds since ``t0``: the samples' share of a term's time
    (:func:`sampling_seconds`)."""
    stats[key] = stats.get(key, 0.0) + time.perf_counter() - t0


def add_crossings(state, settings, acc, stats=None) -> None:
    """The primary boundary term on the curves where moving surfaces cross
    (:mod:`core.crossings`), added into ``acc``:

        X_j = ∫_C h_j(s) [L_1 ⟨u_c − u_1, n⟩ − L_2 ⟨u_c − u_2, n⟩] dl,

    ``n`` the curve's image normal from side 1 to side 2, ``L_k`` and ``u_k`` the radiance (all
    bounces) and image velocity of the material point seen just on side ``k`` (a ray
    :data:`OUTSIDE_PX` off the curve on each side), ``u_c`` the image velocity of the curve point
    moving with ``ẋ`` (:func:`core.crossings.curve_velocity`).  It is Reynolds' theorem on each
    side's image region in its own material, which the interior term moves with that material:
    the region's border moves at ``u_c``, its material at ``u_k``.  (A silhouette is the case
    ``u_c = u_2``, the curve being the occluder's own edge: the background-side formula of the
    module docstring.)  ``settings.primary`` samples per px of curve in the image, stratified by
    image length; only curve points the camera sees."""
    cr = crossings.segments_of(state)
    if cr is None or not len(cr):
        return
    spp, seed = settings.primary, settings.seed
    cam = state.camera
    seg = image_segments(cam, cr.a, cr.b)
    if seg is None:
        return
    lengths = seg.length[seg.sel]
    total = float(lengths.sum())
    n = max(1, int(np.ceil(spp * total)))
    t_sampling = time.perf_counter()
    k, frac = _stratified_on_lengths(lengths, n, streams.rng(seed, streams.CROSSING_EDGE))
    e = seg.sel[k]
    s, X = seg.at(e, frac)
    seen = np.flatnonzero(_seen_from_camera(state, X, cr.fa[e], cr.fb[e]))
    e, s, X = e[seen], s[seen], X[seen]
    u_c = cam.image_velocity(X, crossings.curve_velocity(state.geom, cr.fa[e], cr.fb[e], X))
    job = Job(_crossing_paths, state, (s, seg.normal(e), u_c, total / n, settings.max_bounces, seed))
    for part in map_job(job, spans(len(s), settings.tile_samples), settings):
        settings.check_cancel()
        _add(acc, part)
    if stats is not None:
        _add_sampling_seconds(stats, "primary_sampling_seconds", t_sampling)
        stats.update(crossing_segments=int(len(cr)), crossing_samples=int(n), crossing_visible=int(len(s)),
                     crossing_length_px=total)


def _crossing_paths(state, s, nrm, u_c, scale, max_bounces, seed):
    """Work function of the visible crossing samples: span → their splat of
    ``L_1 ⟨u_c − u_1, n⟩ − L_2 ⟨u_c − u_2, n⟩`` (:func:`add_crossings`)."""
    cam = state.camera
    film = Film(cam.width, cam.height, 1)

    def work(span):
        c, sl = span[0], slice(*span)
        m = len(s[sl])
        # side 1 and side 2 of sample i are paths 2i and 2i + 1 (the same random numbers however
        # the work is cut)
        pts = np.empty((2 * m, 2))
        pts[0::2] = s[sl] - OUTSIDE_PX * nrm[sl]
        pts[1::2] = s[sl] + OUTSIDE_PX * nrm[sl]
        rand = streams.PathStreams(seed, 2 * c, 2 * m, streams.CROSSING_EDGE_PATHS)
        L, u = _seen_through(state, pts, max_bounces, rand)
        un = np.sum((u_c[sl] - u[0::2]) * nrm[sl], axis=1)
        un2 = np.sum((u_c[sl] - u[1::2]) * nrm[sl], axis=1)
        return _splat(film, s[sl], scale * (L[0::2] * un[:, None] - L[1::2] * un2[:, None]))
    return work


def _seen_through(state, pts, max_bounces, rand):
    """``(L, u)``: the radiance (all bounces, (N,3)) and the image velocity of the material point
    ((N,2)) seen through the image points ``pts``, the background's where the ray misses."""
    cam = state.camera
    d = cam.ray_directions(pts)
    o = np.ascontiguousarray(np.broadcast_to(cam.C, d.shape))
    hits, verts = paths.trace_paths(state, o, d, max_bounces, rand)
    n = len(d)
    L, u = np.zeros((n, 3)), np.zeros((n, 2))
    if len(verts[0].sample):
        mp = MaterialPaths(state, verts, n)
        L = mp.radiance()
        u[verts[0].sample] = np.column_stack([mp.sx.tangent(0), mp.sy.tangent(0)])
    miss = ~hits.hit
    L[miss] = state.lights.camera_background(d[miss])
    if cam.turns and miss.any():
        u[miss] = cam.image_velocity(cam.C + d[miss], np.broadcast_to(cam.dC, (int(miss.sum()), 3)))
    return L, u


@dataclass
class ImageSegments:
    """World segments ``A → B`` as the camera sees them: cut at the near and far planes
    (``A2 → B2``), projected (``sA → sB``, depths ``zA2``, ``zB2``), the part inside the image
    grown by 1 px at image parameters ``[t0, t1]``, of ``length`` px; ``sel`` the segments with
    some length."""

    sel: np.ndarray
    length: np.ndarray
    t0: np.ndarray
    t1: np.ndarray
    sA: np.ndarray
    sB: np.ndarray
    zA2: np.ndarray
    zB2: np.ndarray
    A2: np.ndarray
    B2: np.ndarray

    def at(self, e, fr):
        """``(s, X)``: the image point at ``fr`` of segment ``e``'s part in the image and the
        world point it shows (the image parameter taken to the world segment's by the
        perspective division)."""
        tau = self.t0[e] + fr * (self.t1[e] - self.t0[e])
        s = self.sA[e] + tau[:, None] * (self.sB[e] - self.sA[e])
        ta = tau * self.zA2[e] / (tau * self.zA2[e] + (1 - tau) * self.zB2[e])
        return s, self.A2[e] + ta[:, None] * (self.B2[e] - self.A2[e])

    def normal(self, e):
        """Unit image normals (N,2) of segments ``e``, ``sB − sA`` turned by +90°."""
        d = self.sB[e] - self.sA[e]
        return np.column_stack([-d[:, 1], d[:, 0]]) / np.linalg.norm(d, axis=1, keepdims=True)


def image_segments(cam, A, B) -> ImageSegments | None:
    """:class:`ImageSegments` of the world segments ``A → B`` (N,3) seen by ``cam`` (None when
    none has a length in the image)."""
    zA, zB = -cam.to_camera(A)[:, 2], -cam.to_camera(B)[:, 2]
    # near plane per edge, relative to its own depth: what is clipped lies within NEAR_REL of
    # the pinhole at the edge's scale, and the clipped end projects to ≤ 1/NEAR_REL × its size;
    # the camera's own clipping planes cut too
    near = np.maximum(NEAR_REL * np.maximum(zA, zB), cam.cam.clip_start)
    far = cam.cam.clip_end
    keep = (near > 0) & ((zA > near) | (zB > near)) & ((zA < far) | (zB < far))
    # clip at the near (and far) plane in world space so the projection stays valid
    dz = np.where(zB != zA, zB - zA, 1.0)
    za, zb = np.clip(zA, near, far), np.clip(zB, near, far)
    fa = np.where(za != zA, (za - zA) / dz, 0.0)[:, None]          # fractions along A → B
    fb = np.where(zb != zB, (zb - zA) / dz, 1.0)[:, None]
    A2, B2 = A + fa * (B - A), A + fb * (B - A)
    sA, zA2 = cam.project(A2)
    sB, zB2 = cam.project(B2)
    t0, t1, ok = _clip_box(sA, sB, (-1.0, -1.0), (cam.width + 1.0, cam.height + 1.0))
    ok &= keep
    length = np.linalg.norm(sB - sA, axis=1) * np.where(ok, t1 - t0, 0.0)
    ok &= length > 0
    if not ok.any():
        return None
    return ImageSegments(np.flatnonzero(ok), length, t0, t1, sA, sB, zA2, zB2, A2, B2)


def _edge_points(state, e_of, frac, seg, A, B, edges):
    """Work function of the drawn silhouette samples (edge ``e_of[i]`` at ``frac[i]`` of its
    clipped image segment, :class:`ImageSegments` ``seg``): span → image point, outward image
    normal, material point and velocity of those the camera sees (:func:`primary_boundary`)."""
    cam, geom = state.camera, state.geom

    def edge_points(span):
        sl = slice(*span)
        e, fr = e_of[sl], frac[sl]
        s, Xe = seg.at(e, fr)
        tw = np.linalg.norm(Xe - A[e], axis=1) / np.maximum(np.linalg.norm(B[e] - A[e], axis=1), 1e-300)
        Ve = (1 - tw)[:, None] * geom.velocity[edges.a[e]] + tw[:, None] * geom.velocity[edges.b[e]]
        nB = seg.normal(e)
        # image normal into the occluder: towards the projection of the opposite vertex
        sq, zq = cam.project(geom.vertices[edges.q[e]])
        side = np.sum((sq - s) * nB, axis=1)
        valid = (np.abs(side) > 1e-9) & (zq > 0)
        nB *= np.sign(side)[:, None]
        # the edge point must be seen by the camera
        valid &= _seen_from_camera(state, Xe, edges.f0[e], edges.f1[e])
        i = np.flatnonzero(valid)
        return s[i], nB[i], Xe[i], Ve[i]
    return edge_points


def _silhouette_paths(state, s, nB, Xe, Ve, scale, max_bounces, seed):
    """Work function of the visible silhouette samples: span → their splat of ``L_b`` times the
    normal speed ``(u_e − u_b)·n_B`` (:func:`primary_boundary`)."""
    cam = state.camera
    film = Film(cam.width, cam.height, 1)

    def work(span):
        # one ray just outside the edge: radiance and image velocity of what it sees (path c + i
        # of the visible samples: the same random numbers however the work is cut)
        c = span[0]
        sl = slice(*span)
        ss, nb = s[sl], nB[sl]
        u_e = cam.image_velocity(Xe[sl], Ve[sl])
        L_b, u_b = _seen_through(state, ss - OUTSIDE_PX * nb, max_bounces,
                                 streams.PathStreams(seed, c, len(ss), streams.PRIMARY_EDGE_PATHS))
        w = scale * np.sum((u_e - u_b) * nb, axis=1)
        return _splat(film, ss, L_b * w[:, None])
    return work


# ------------------------------------------------------------------ shadow edges
def shadow_boundary(state, settings, stats=None) -> np.ndarray:
    """``S_j`` (H, W, 3) of the moving shadow edges and penumbrae of every light that casts
    shadows (point, spot and sun lights of any size, area lights, emitting triangles;
    :mod:`core.penumbra`) on camera-seen receivers, ``settings.shadow`` samples per pixel of
    shadow-edge length (per px² of penumbra for lights with a size)."""
    return _alone(add_shadow, state, settings, stats)


def add_shadow(state, settings, acc, stats=None) -> None:
    """:func:`shadow_boundary` added into ``acc``, a :meth:`core.film.Film.new_image`
    accumulator."""
    t_start = time.perf_counter()
    for li, side in enumerate(light_sides(state.lights)):
        _add_shadow_of_light(state, side, settings, li, acc, stats)
    state.timer.add("boundary_shadow", t_start)


#: pilot points per edge (evenly spaced: no random numbers for delta lights) …
PILOT = 8
#: shadow-edge samples per spp over the edges whose shadow the pilot did not see (by length, on
#: top of one each).  With one each only, a stretch of shadow in view between two pilot points
#: was a spike that no sample count shrank: a blade spinning through a plate, its 2.4 m top
#: edge's shadow in view over its last 5.6 % only, grad_total 0.77–3.1 off fd by seed, the same
#: at 128 and 512 spp
UNSEEN_SPP = 8
#: … for up to ``PILOT_POINTS // PILOT`` candidate edges; above, ``PILOT_POINTS // edges`` (at
#: least one): a subdivided scene's hundreds of thousands of short edges, each a pixel or two of
#: shadow, need no eight (800 k triangles under three lights: 6.6 M pilot samples, 94 % of the
#: term's, and a minute of a 92 s run)
PILOT_POINTS = 1 << 17
#: the pilots' seed: a pilot only shapes the proposal, so one per scene state serves every run
#: and every seed (the sample-count pilot's renders and the run's, :mod:`core.samples`)
PILOT_SEED = 0
#: shadow-edge samples per spp of an edge whose shadow is seen only through a bounce (each
#: sample is connected to one camera-seen point: noisier than a direct sample)
BOUNCE_SHADOW_SPP = 16
#: the bounce pilot's points over all edges at most (4 × PILOT per edge below that)
BOUNCE_PILOT_MAX = 1 << 16


def _add_shadow_of_light(state, side: LightSide, settings, li, acc, stats) -> None:
    """One light's shadow edges, added into ``acc`` (a :meth:`core.film.Film.new_image`
    accumulator), as two independent stratified estimates that together cover every candidate
    edge once (so nothing is biased), on the proposal of :func:`_shadow_pilot`:

    * edges whose shadow the pilot saw are sampled by a mixture of that length (90 %) and their
      world length (10 %), ``spp`` samples per pixel of shadow curve — for a light with a size,
      per px² of penumbra: × the penumbra's width in pixels;
    * the others (a floor's rim, geometry far out of view) by world length, one sample per edge
      on average, in case the pilot stepped over a short stretch of shadow in view; with a
      bounce, by a mixture with the bounce pilot's contributions (90 %), and ``BOUNCE_SHADOW_SPP
      · spp`` more samples per edge it saw.

    Each estimate has its own random stream, so edges the pilot does not see (another object far
    away, say) change nothing in the first, and nothing at all where their shadows are not in
    view.  For a light with a size each sample draws its own light point (its own stream).  The
    samples are cut into work items of at most ``tile_samples`` (:func:`core.parallel.spans`) on
    the cores, summed in order (the image does not depend on the thread count)."""
    cam = state.camera
    spp, seed = settings.shadow, settings.seed
    bounce = settings.max_bounces >= 1
    edges, lw, img_len, width_px, mass = _shadow_pilot(state, side, li, bounce, settings)
    if len(edges) == 0:
        return
    seen = np.flatnonzero(img_len > 0)
    unseen = np.flatnonzero(img_len == 0)
    parts = []
    if len(seen):
        prob = 0.1 * lw[seen] / lw[seen].sum() + 0.9 * img_len[seen] / img_len[seen].sum()
        parts.append((seen, prob, max(len(seen), int(np.ceil(spp * img_len.sum() * width_px))), 1))
    fixed = len(unseen)              # samples at any spp (what the sample-count pilot must not scale)
    if len(unseen):
        prob = lw[unseen] / lw[unseen].sum()
        # one each at any count, and UNSEEN_SPP per spp more (by length): a stretch of shadow in
        # view that fell between two pilot points is then an estimate that converges
        n_unseen = len(unseen) + UNSEEN_SPP * max(1, spp)
        if mass is not None and mass[unseen].sum() > 0:
            m_unseen = mass[unseen]
            prob = 0.1 * prob + 0.9 * m_unseen / m_unseen.sum()
            # bounded by the image's own sample count (spp per px² of the extended image)
            n_unseen += min(BOUNCE_SHADOW_SPP * max(1, spp) * int(np.count_nonzero(m_unseen)),
                            max(1, spp) * (cam.width + 2) * (cam.height + 2))
        parts.append((unseen, prob, n_unseen, 2))
    items = [(q, span) for q, (_, _, n, _) in enumerate(parts) for span in spans(n, settings.tile_samples)]
    n_all = sum(p[2] for p in parts)
    used = 0
    t_sampling = time.perf_counter()
    # both estimates in one job (no core waits for the other between them); each core draws the
    # samples from the seeds itself: the same numbers, and no need to send them (56 bytes a
    # sample, a few hundred MB at 256 spp on the user scene)
    job = Job(_shadow_edge_points, state, (li, edges, tuple(parts), seed, bounce))
    for r in map_job(job, items, settings):
        settings.check_cancel()
        if r is not None:
            used += r[0]
            _add(acc, r[1])
    if stats is not None:
        # the samples' seconds, the share of them that scales with spp (core.samples' cost model)
        sampling = (time.perf_counter() - t_sampling) * (1.0 - fixed / n_all)
        stats[f"shadow_{side.name}"] = {"edges": int(len(edges)), "samples": int(n_all), "used": int(used),
                                        "fixed_samples": int(fixed), "sampling_seconds": sampling,
                                        "pilot_points_per_edge": _pilot_points(len(edges)),
                                        "shadow_length_px": float(img_len.sum()),
                                        "penumbra_width_px": None if side.delta else width_px}


def sampling_seconds(stats: dict) -> float:
    """The seconds of a run of the boundary terms (its ``stats``) that scale with their sample
    counts: the silhouette samples' and the shadow-edge samples' work, without each term's
    set-up (silhouette and candidate edges, pilots, proposals) and without the samples that do
    not scale — the shadow edges the pilot did not see in the image get one each at any count
    (:func:`_add_shadow_of_light`), which on a dense scene out of view are most of them."""
    return stats.get("primary_sampling_seconds", 0.0) + sum(
        v["sampling_seconds"] for k, v in stats.items() if k.startswith("shadow_"))


def _pilot_points(n_edges: int) -> int:
    """Pilot points per candidate edge: :data:`PILOT`, fewer above ``PILOT_POINTS // PILOT``
    edges (at least one)."""
    return int(np.clip(PILOT_POINTS // max(1, n_edges), 1, PILOT))


def _shadow_pilot(state, side: LightSide, li, bounce, settings) -> tuple:
    """``(edges, world length, image length of the shadow curve in view, penumbra width in px,
    bounce mass or None)``: the candidate edges of the ``li``-th light (those of meshes that cast
    shadows) and per edge the proposal of :func:`_add_shadow_of_light`, built once per scene
    state (``state.tables``) from the :data:`PILOT_SEED` streams, whatever the run's seed and
    counts.

    ``m`` evenly spaced points per edge (:func:`_pilot_points`) are cast from the light (for a
    light with a size, from a random light point each) and the image length of each edge's
    shadow in view is their mean ``|ds/dl|`` times the edge's length; for a light with a size a
    second light point per pilot point gives the penumbra's width (twice the mean image distance
    of its two casts: the mean distance of two uniform points is about half the width) and a
    second estimate of the length, averaged in.  With a bounce, the edges whose shadow is not in
    view get a second pilot (random light points, bounce connections) measuring each edge's
    ``|contribution|`` seen through the bounce: its ``mass``."""
    key = ("shadow_pilot", li, bool(bounce))
    if key in state.tables:
        return state.tables[key]
    geom = state.geom
    edges = side.candidates(geom, state.edges)
    edges = edges.take(geom.casts_shadow[edges.f0])         # meshes that cast no shadow have none
    if len(edges) == 0:
        state.tables[key] = out = (edges, None, None, 1.0, None)
        return out
    A, B = geom.vertices[edges.a], geom.vertices[edges.b]
    lw = np.linalg.norm(B - A, axis=1)
    m = _pilot_points(len(edges))
    k0 = np.repeat(np.arange(len(edges)), m)
    f0 = (np.tile(np.arange(m), len(edges)) + 0.5) / m
    pilot_rng = streams.rng(PILOT_SEED, streams.SHADOW_LIGHT, li, 0)
    u0 = pilot_rng.random((len(k0), side.width)) if side.width else None
    pilot = _shadow_samples_on_cores(state, li, edges, k0, f0, u0, None, settings)
    img_len = np.zeros(len(edges))
    width_px = 1.0
    if pilot is not None:
        np.add.at(img_len, k0[pilot["used"]], pilot["ds_dl"])
        if not side.delta:
            u1 = pilot_rng.random((len(k0), side.width))
            other = _shadow_samples_on_cores(state, li, edges, k0, f0, u1, None, settings)
            if other is not None:
                np.add.at(img_len, k0[other["used"]], other["ds_dl"])
                img_len *= 0.5
                both, ia, ib = np.intersect1d(pilot["used"], other["used"], return_indices=True)
                if len(both):
                    width_px = max(1.0, 2.0 * float(np.mean(np.linalg.norm(pilot["s"][ia] - other["s"][ib], axis=1))))
    img_len = img_len / m * lw                       # px of shadow curve in view, per edge
    mass = None
    unseen = np.flatnonzero(img_len == 0)
    if bounce and len(unseen):
        mb = int(np.clip(BOUNCE_PILOT_MAX // len(unseen), 1, 4 * PILOT))
        kb = np.repeat(unseen, mb)
        fb = (np.tile(np.arange(mb), len(unseen)) + 0.5) / mb
        rb = streams.rng(PILOT_SEED, streams.SHADOW_LIGHT, li, 3)
        res = _shadow_samples_on_cores(state, li, edges, kb, fb,
                                       rb.random((len(kb), side.width)) if side.width else None,
                                       rb.random((len(kb), 2)), settings)
        mass = np.zeros(len(edges))
        if res is not None:
            np.add.at(mass, kb[res["used"]], np.abs(res["value"]).sum(axis=1))
    state.tables[key] = out = (edges, lw, img_len, width_px, mass)
    return out


def _shadow_edge_points(state, li, edges, parts, seed, bounce):
    """Work function of one light's shadow-edge samples, drawn here for every estimate of
    ``parts`` ``(edges sampled, their pdf, samples, stream)``: edge ``k[i]`` at ``frac[i]``
    (stratified on the pdf), light point from ``u[i]``, bounce from ``ub[i]`` (``bounce``),
    weight ``1 / (N pdf)`` per unit edge length; item ``(estimate, span)`` → (samples used,
    their splat) or None (:func:`_add_shadow_of_light`; the light is the ``li``-th of
    :func:`core.penumbra.light_sides`)."""
    side = light_sides(state.lights)[li]
    cam, geom = state.camera, state.geom
    film = Film(cam.width, cam.height, 1)
    lw = np.linalg.norm(geom.vertices[edges.b] - geom.vertices[edges.a], axis=1)
    draws = []
    for sub, prob, n, part in parts:
        j, frac = _stratified_on_lengths(prob, n, streams.rng(seed, streams.SHADOW_EDGE, li, part))
        u = streams.rng(seed, streams.SHADOW_LIGHT, li, part).random((n, side.width)) if side.width else None
        ub = streams.rng(seed, streams.SHADOW_LIGHT, li, part + 10).random((n, 2)) if bounce else None
        k = sub[j]
        draws.append((k, frac, u, ub, lw[k] / (n * prob[j])))

    def work(item):
        q, span = item
        k, frac, u, ub, weight = draws[q]
        sl = slice(*span)
        res = _shadow_rows(state, side, edges, sl, k, frac, u, ub)
        if res is None:
            return None
        return len(res["s"]), _splat(film, res["s"], res["value"] * weight[sl][res["used"]][:, None])
    return work


def _shadow_samples_on_cores(state, li, edges, k, frac, u, ub, settings):
    """:func:`_shadow_samples` of a large batch (a pilot) in work items on the cores: the same
    per-sample values, the rows of each item in turn (its camera rows, then its bounce rows);
    ``used`` indexes the whole batch.  None when no sample was usable."""
    job = Job(_shadow_sample_rows, state, (li, edges, k, frac, u, ub))
    got = [r for r in map_job(job, spans(len(k), settings.tile_samples), settings) if r is not None]
    if not got:
        return None
    return {key: np.concatenate([r[key] for r in got]) for key in got[0]}


def _shadow_sample_rows(state, li, edges, k, frac, u, ub):
    """Work function of :func:`_shadow_samples_on_cores`: span → :func:`_shadow_samples` of its
    rows, ``used`` shifted to the batch's numbering."""
    side = light_sides(state.lights)[li]

    def rows(span):
        sl = slice(*span)
        res = _shadow_rows(state, side, edges, sl, k, frac, u, ub)
        if res is not None:
            res["used"] = res["used"] + span[0]
        return res
    return rows


def _shadow_rows(state, side: LightSide, edges, sl, k, frac, u, ub):
    """:func:`_shadow_samples` of the rows ``sl`` of a batch (``u``, ``ub`` may be None)."""
    return _shadow_samples(state, side, edges, k[sl], frac[sl], None if u is None else u[sl],
                           None if ub is None else ub[sl])


def _shadow_samples(state, side: LightSide, edges, k, frac, u=None, ub=None):
    """Shadow-edge integrand at points ``frac`` along edges ``k``, each cast from its own light
    point (:meth:`core.penumbra.LightSide.points`, from uniforms ``u``): image positions, the
    ``h``-free integrand ``|dπ/dA| L_lit ⟨V_rel, n_S⟩ |∂x/∂l| / pdf`` (per unit edge length),
    the shadow curve's image length per unit edge length, and which samples were usable.  With
    ``ub`` (uniforms (S,2) of a cosine direction at the receiver) the receivers are also seen
    through one bounce (:func:`_through_bounce`; the bounce rows follow the camera rows)."""
    cam, geom, tracer = state.camera, state.geom, state.tracer
    A, B = geom.vertices[edges.a[k]], geom.vertices[edges.b[k]]      # the samples' edges only
    e_pt = A + frac[:, None] * (B - A)
    f0, f1 = edges.f0[k], edges.f1[k]
    Va, Vb = geom.velocity[edges.a[k]], geom.velocity[edges.b[k]]
    Ve = (1 - frac)[:, None] * Va + frac[:, None] * Vb
    src = side.points(e_pt, Ve, u)
    point = not side.distant
    if point:
        dirs = e_pt - src.z
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    else:
        dirs = np.array(src.z, copy=True)
    # rays past the edge start just off the occluder (⟂ the ray and the edge, away from the
    # opposite vertex q of f0: both faces of a silhouette lie on that side)
    off = np.cross(dirs, B - A)
    off /= np.maximum(np.linalg.norm(off, axis=1), 1e-300)[:, None]
    off *= -np.sign(np.sum((geom.vertices[edges.q[k]] - e_pt) * off, axis=1))[:, None]
    # rays only where they can count (each ray's hit is its own, whatever else is traced): the
    # light's ray to an edge point that is a silhouette from it, and past the lit ones
    c = np.flatnonzero(src.ok & side.silhouette(geom, edges, k, src))
    lit = np.zeros(len(k), bool)
    if point:
        tnear = None if src.prim is None else tracer.face_offset[src.prim[c]]
        lit[c] = _seen_from(tracer, src.z[c], e_pt[c], f0[c], f1[c], tnear=tnear)
    else:
        lit[c] = ~_first_hit_past(tracer, e_pt[c], -dirs[c], f0[c], f1[c], which="shadow", outside=off[c]).hit
    # the receiver: continue the ray past the edge
    c = np.flatnonzero(lit)
    past = _first_hit_past(tracer, e_pt[c], dirs[c], f0[c], f1[c], outside=off[c])
    rec = np.zeros(len(k), bool)
    rec[c] = past.hit
    h_t, h_prim = np.zeros(len(k)), np.full(len(k), -1, past.prim.dtype)
    h_t[c], h_prim[c] = past.t, past.prim
    x = e_pt + np.where(rec, h_t, 0.0)[:, None] * dirs     # misses stay finite; masked out below
    s, depth = cam.project(x)
    ok = rec & (depth > 0) & _in_image(cam, s)
    j = np.flatnonzero(ok)
    ok[j] = _seen_from_camera(state, x[j], h_prim[j], np.full(len(j), -1))
    # with a bounce traced, every receiver counts: seen by the camera or through a bounce
    i = np.flatnonzero(ok | rec) if ub is not None else np.flatnonzero(ok)
    if not len(i):
        return None
    seen = ok[i]
    s_used = s[i]
    k, e_pt, x, prim = k[i], e_pt[i], x[i], h_prim[i]
    ea, eb, eq = edges.a[k], edges.b[k], edges.q[k]
    # duals along the material tangent: light point, edge point and receiver plane all move
    e_d = Dual(e_pt, Ve[i][None])
    tri = geom.triangles[prim]
    Ra = Dual(geom.vertices[tri[:, 0]], geom.velocity[tri[:, 0]][None])
    Rb = Dual(geom.vertices[tri[:, 1]], geom.velocity[tri[:, 1]][None])
    Rc = Dual(geom.vertices[tri[:, 2]], geom.velocity[tri[:, 2]][None])
    nR = normalize(cross(Rb - Ra, Rc - Ra))
    z0 = src.z[i]
    if point:
        z = Dual(z0, src.dz[i][None])
        ray = e_d - z
        lam = dot(Ra - z, nR) / dot(ray, nR)
        xd = z + ray * lam.col()
    else:
        ray = Dual(z0, src.dz[i][None])
        mu = dot(Ra - e_d, nR) / dot(ray, nR)
        xd = e_d + ray * mu.col()
    bary = geom.barycentric(prim, x)
    VR = np.einsum("mk,mkd->md", bary, geom.velocity[tri])
    V_rel = xd.tangent(0) - VR
    # the shadow curve on the receiver plane: tangent per unit edge length, normal into shadow
    n0, ray0 = nR.v, ray.v
    de = (geom.vertices[eb] - geom.vertices[ea])
    de /= np.linalg.norm(de, axis=1, keepdims=True)
    tau = de - ray0 * (np.sum(de * n0, 1) / np.sum(ray0 * n0, 1))[:, None]   # ∂x/∂e along the edge
    if point:
        tau *= lam.v[:, None]
    dl = np.linalg.norm(tau, axis=1)
    nS = np.cross(n0, tau) / np.maximum(dl, 1e-300)[:, None]
    q = geom.vertices[eq]
    if point:
        rq = q - z0
        xq = z0 + rq * (np.sum((Ra.v - z0) * n0, 1) / np.sum(rq * n0, 1))[:, None]
    else:
        xq = q + ray0 * (np.sum((Ra.v - q) * n0, 1) / np.sum(ray0 * n0, 1))[:, None]
    side_q = np.sum((xq - x) * nS, axis=1)
    nS *= np.sign(side_q)[:, None]
    # L_lit: this light point's reflected radiance at x towards the camera (0 if it lights the
    # far side), over the light point's density
    ng = geom.face_normal[prim]
    flip = np.where(np.sum(ng * (x - cam.C), 1) > 0, -1.0, 1.0)[:, None]
    ng = ng * flip
    ns = geom.shading_normal(prim, bary) * flip
    wi, Li = side.incident(src, i, x)                        # x is lit
    rate = np.sum(V_rel * nS, axis=1) * dl * (np.abs(side_q) > 0)
    c = np.flatnonzero(seen)
    wo = (cam.C - x[c]) / np.linalg.norm(cam.C - x[c], axis=1, keepdims=True)
    clo = state.shading.closures(prim[c], Dual(ns[c]), Dual(ng[c]), Dual(wo), labels=Dual(bary[c]))
    L_lit = (clo.eval_cos(wi[c]) * Li[c]).v
    dpi = cam.dpi_dA(x[c], ng[c])
    ds_dl = np.linalg.norm(cam.image_velocity(x[c], tau[c]), axis=1)
    out = {"s": s_used[c], "value": L_lit * (dpi * rate[c])[:, None], "used": i[c], "ds_dl": ds_dl}
    if ub is not None:
        b = _through_bounce(state, x, prim, bary, -dirs[i] if point else -z0, wi, Li, rate, ub[i])
        if b is not None:
            out["s"] = np.concatenate([out["s"], b[0]])
            out["value"] = np.concatenate([out["value"], b[1]])
            out["used"] = np.concatenate([out["used"], i[b[2]]])
    return out


def _in_image(cam, s):
    return (s[:, 0] > -1) & (s[:, 0] < cam.width + 1) & (s[:, 1] > -1) & (s[:, 1] < cam.height + 1)


def _through_bounce(state, x2, prim2, bary2, to_light, wi, Li, rate, u):
    """The shadow edge at receivers ``x2`` as seen through one bounce from a camera-seen point
    ``x1`` (shadows on the first bounce vertex).  The receiver's boundary value ``B_2`` (its BSDF
    towards ``x1`` instead of the camera) reaches pixel ``j`` as

        ∫ dA_x1 h_j(π(x1)) |dπ/dA|(x1) f_1⟨n_s1, ω⟩ |cos_f2| / r² V(x1, x2) B_2(x2 → x1)
          = ∫ ds h_j(s) f_1⟨n_s1, ω⟩ |cos_f2| / r² V B_2                (s = π(x1)),

    estimated with one image point ``s`` uniform over the extended image (area ``A``) per
    sample, its camera ray's hit ``x1`` connected to ``x2``: ``A f_1⟨n_s1, ω⟩ |cos_f2|/r² B_2``
    splatted at ``s``.  Returns image positions, values and which of the rows were used (None
    if none)."""
    cam, geom, tracer = state.camera, state.geom, state.tracer
    n2 = geom.face_normal[prim2]
    n2 = n2 * np.where(vec_dot(n2, to_light) < 0, -1.0, 1.0)[:, None]       # the lit side
    W, H = cam.width + 2, cam.height + 2
    s1 = np.column_stack([u[:, 0] * W - 1.0, u[:, 1] * H - 1.0])
    d = cam.ray_directions(s1)
    o = np.ascontiguousarray(np.broadcast_to(cam.C, d.shape))
    h = paths.camera_hits(state, o, d)
    ok = h.hit
    x1 = o + np.where(ok, h.t, 0.0)[:, None] * d
    to = x1 - x2
    r2 = vec_dot(to, to)
    ok &= (vec_dot(n2, to) > 0) & (r2 > 0)
    j = np.flatnonzero(ok)
    o2 = tracer.spawn(x2[j], n2[j], prim2[j])
    ok[j] = _seen_from(tracer, o2, x1[j], h.prim[j], np.full(len(j), -1), which="all")
    r = np.flatnonzero(ok)
    if not len(r):
        return None
    p1, X1 = h.prim[r], x1[r]
    b1 = geom.barycentric(p1, X1)
    ng1 = geom.face_normal[p1]
    flip = np.where(vec_dot(ng1, d[r]) > 0, -1.0, 1.0)[:, None]
    ng1 = ng1 * flip
    ns1 = geom.shading_normal(p1, b1) * flip
    w = -to[r] / np.sqrt(r2[r])[:, None]                                       # x1 → x2
    clo1 = state.shading.closures(p1, Dual(ns1), Dual(ng1), Dual(-d[r]), labels=Dual(b1))
    f1 = clo1.eval_cos(Dual(w)).v * (vec_dot(ng1, w) > 0)[:, None]
    # x2's BSDF towards x1
    ng2 = n2[r]
    ns2 = geom.shading_normal(prim2[r], bary2[r])
    ns2 = ns2 * np.where(vec_dot(ns2, ng2) < 0, -1.0, 1.0)[:, None]
    clo2 = state.shading.closures(prim2[r], Dual(ns2), Dual(ng2), Dual(-w), labels=Dual(bary2[r]))
    L2 = (clo2.eval_cos(wi[r]) * Li[r]).v
    G = np.abs(vec_dot(ng2, w)) / r2[r]
    val = (W * H) * f1 * L2 * (G * rate[r])[:, None]
    return s1[r], np.where(np.isfinite(val), val, 0.0), r


# ------------------------------------------------------------------ the estimator
def boundary_term(job) -> np.ndarray:
    """``grad_boundary``: primary silhouettes + shadow edges and penumbrae + the first bounce's
    visibility (its pass, made by the image driver), each only when something can move relative
    to something (DESIGN §8); says in the report what it does not cover."""
    state, settings, moves = job.state, job.settings, job.moves
    film = Film(state.camera.width, state.camera.height, 1)
    acc = film.new_image(3)                 # every term summed in it, its border dropped at the end
    img = film.inner(acc)
    stats = {}
    geometry_moves = bool(moves["meshes"]) or moves["camera"]
    if geometry_moves:
        add_primary(state, settings, acc, stats)
    else:
        job.left_out.append("primary silhouettes: no mesh and no camera moves")
    sides = light_sides(state.lights)
    if not sides:
        job.left_out.append("shadow edges: no point or sun light nor any other light casts shadows")
    elif not (moves["meshes"] or any(side.moves for side in sides)):
        job.left_out.append("shadow edges: no mesh and no light moves")
    else:
        add_shadow(state, settings, acc, stats)
    bounce = job.passes.get("grad_boundary_bounce")
    if bounce is not None:
        img += bounce
    if not secondary.needed(state, settings):
        job.left_out.append("bounce boundary: max_bounces = 0 and no world light")
    if settings.max_bounces > 1:
        job.warnings.append("grad_boundary covers the first bounce only (its visibility and the shadows on its"
                            " vertex): visibility changes between bounces after it (shadows on later bounce"
                            " vertices, the visibility of later bounces) are not in it (fd shows the gap)")
    stats["coverage"] = boundary_coverage(state, settings)
    for c in stats["coverage"]["not_covered"]:
        # the gaps that depend on the scene's geometry, not on its settings: said as warnings
        if "pushed into each other" in c or "grazing angle" in c:
            job.warnings.append(f"grad_boundary leaves out {c}: fd shows the gap")
    job.sections["boundary"] = stats
    return img
