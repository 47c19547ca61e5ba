"""The curves where surfaces pass through each other while they move relative to each other.

Where a surface ``A`` passes through a surface ``B`` (a ball sunk into a floor, a wheel into a
road), the curve ``A ∩ B`` bounds what the camera and the lights see of both.  It lies on no
mesh edge, so the silhouette and shadow-edge samplers never meet it, and when ``A`` moves
relative to ``B`` it moves relative to both materials: a visibility boundary of its own
(DESIGN §3; :func:`core.boundary.add_crossings` is its primary boundary term).

**Where it is.**  On two triangles ``t`` (of ``A``) and ``h`` (of ``B``) that cross, the curve
is a straight segment whose ends are where an edge of one pierces the other.  The edges of the
triangles near a moving mesh are traced as segments against the other meshes' triangles, hit
after hit; each piercing names a crossing pair, and its neighbours too where it lies on a
corner or an edge; each such pair's segment is the overlap of the two triangles' cuts through
each other's planes (:func:`segments`).

**How it moves.**  A point ``x(p)`` of the curve stays on both planes.  Differentiating
``⟨n(p), x(p) − a(p)⟩ = 0`` for the plane of a triangle with a corner ``a``, and using that the
plane holds its own edges, gives ``⟨n_A, ẋ − V_A(x)⟩ = 0``, ``V_A(x)`` the material velocity of
``A`` at ``x`` (its corners' velocities at ``x``'s barycentrics), and likewise for ``B``.  Only
``ẋ`` across the curve matters (along it the curve maps onto itself), so with
``ẋ = α n_A + β n_B`` and ``c = ⟨n_A, n_B⟩``::

    α = (⟨n_A, V_A⟩ − c ⟨n_B, V_B⟩) / (1 − c²),   β = (⟨n_B, V_B⟩ − c ⟨n_A, V_A⟩) / (1 − c²).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import vec

#: piercing points traced per edge at most (an edge through a closed surface pierces it twice)
MAX_LAYERS = 8
#: |⟨edge direction, pierced normal⟩| below this is an edge lying in (or grazing) the other
#: surface: a coplanar contact (an object resting on a floor), whose boundary is on mesh edges
MIN_SLANT = 1e-3
#: 1 − ⟨n_A, n_B⟩² below this: planes too close to parallel for a crossing curve to be placed
MIN_SIN2 = 1e-6
#: a slant between this and MIN_SLANT is a real crossing at a grazing angle (0.0006°–0.06°),
#: not sampled but named in the report; below it, float32 noise of a contact
GRAZING_SLANT = 1e-5
#: a piercing point's barycentrics in the triangle hit may be this far below 0: Embree hits in
#: float32, so an edge through another mesh's edge or corner (a wall over a floor's grid line,
#: the floor's corners 2e-8 off it) is reported on either triangle there at −2e-8 (dropped at
#: −1e-9, the whole curve along that line was lost); the pairs around it are tried anyway
BARY_TOL = 1e-6


@dataclass
class Piercings:
    """Edges of triangles ``face`` piercing triangles ``hit`` of other meshes at ``x``."""

    face: np.ndarray     # (K,) the triangle whose edge pierces
    hit: np.ndarray      # (K,) the triangle pierced
    x: np.ndarray        # (K,3) where
    rel: np.ndarray      # (K,) bool: the two move relative to each other there
    grazing: np.ndarray = None   # (G,2) triangle pairs crossing at a grazing angle (not sampled)


@dataclass
class Segments:
    """Straight pieces ``a → b`` of crossing curves, on triangles ``fa`` and ``fb``."""

    a: np.ndarray        # (S,3)
    b: np.ndarray        # (S,3)
    fa: np.ndarray       # (S,)
    fb: np.ndarray       # (S,)
    dropped: int = 0     # segments found twice (a curve along an edge shared by two triangles), kept once

    def __len__(self):
        return len(self.a)

    def take(self, idx) -> "Segments":
        return Segments(self.a[idx], self.b[idx], self.fa[idx], self.fb[idx])


def piercings(state, tris: np.ndarray) -> Piercings:
    """Where the edges of the triangles ``tris`` pierce the triangles ``tris`` of other meshes
    at ``p0``, at a slant of at least :data:`MIN_SLANT` (an edge lying in the other surface, as
    an object's bottom edge on a floor, is a touching, not a crossing).  Each mesh's edges are
    traced against the others' triangles only (an edge lies in its own triangles, which would
    stop a closest-hit query at ``t = 0``), hit after hit, up to :data:`MAX_LAYERS` times."""
    g, tracer = state.geom, state.tracer
    tris = np.asarray(tris, np.int64)
    owners = np.unique(g.owner[tris])
    out = []
    key = hash(tris.tobytes())
    for i in owners if len(owners) > 1 else []:
        mine = tris[g.owner[tris] == i]
        which = tracer.with_subset(f"crossings:{key}:{int(i)}", tris[g.owner[tris] != i])
        out.append(_pierce(state, mine, which))
    if not out:
        z = np.zeros(0, np.int64)
        return Piercings(z, z, np.zeros((0, 3)), np.zeros(0, bool), np.zeros((0, 2), np.int64))
    f, hp, x, gf, gh, gx = (np.concatenate([o[k] for o in out]) for k in range(6))
    bary = g.barycentric(hp, x)
    keep = bary.min(axis=1) > -BARY_TOL
    f, hp, x = f[keep], hp[keep], x[keep]
    rel = np.linalg.norm(velocity_at(g, f, x) - velocity_at(g, hp, x), axis=1) > 1e-12
    inside = g.barycentric(gh, gx).min(axis=1) > -BARY_TOL
    moving = np.linalg.norm(velocity_at(g, gf, gx) - velocity_at(g, gh, gx), axis=1) > 1e-12
    return Piercings(f, hp, x, rel, np.column_stack([gf, gh])[inside & moving])


def _pierce(state, tris, which):
    """``(face, hit, x)`` of the edges of ``tris`` traced as segments against the BVH
    ``which``: every hit along each edge at a slant of at least :data:`MIN_SLANT`; and the same
    three of the hits at a grazing slant (:data:`GRAZING_SLANT`)."""
    g, tracer = state.geom, state.tracer
    tri = g.triangles[tris]
    a = np.concatenate([g.vertices[tri[:, k]] for k in range(3)])
    b = np.concatenate([g.vertices[tri[:, (k + 1) % 3]] for k in range(3)])
    face = np.tile(tris, 3)
    d = b - a
    length = np.linalg.norm(d, axis=1)
    ok = length > 0
    a, b, d, length, face = a[ok], b[ok], d[ok] / length[ok, None], length[ok], face[ok]
    margin = tracer.end_margin(b, length) + 1e-6 * length
    tnear = margin.copy()
    live = np.arange(len(a))
    found = []
    for _ in range(MAX_LAYERS):
        if not len(live):
            break
        h = tracer.intersect(a[live], d[live], tnear=tnear[live], tfar=length[live] - margin[live], which=which)
        hit = np.flatnonzero(h.hit & (h.t < length[live] - margin[live]))
        if not len(hit):
            break
        e, prim, t = live[hit], h.prim[hit], h.t[hit]
        slant = np.abs(vec.dot(d[e], g.face_normal[prim]))
        kind = np.where(slant > MIN_SLANT, 0, np.where(slant > GRAZING_SLANT, 1, 2))
        found.append((e, prim, t, kind))
        # on past the pierced (or grazed) triangle: its offset along the edge, at least
        live = e
        tnear[e] = np.maximum(t, tnear[e]) + margin[e] + tracer.face_offset[prim] / np.maximum(slant, MIN_SLANT)
    z = np.zeros(0, np.int64)
    if not found:
        return z, z, np.zeros((0, 3)), z, z, np.zeros((0, 3))
    e, prim, t, kind = (np.concatenate([f[k] for f in found]) for k in range(4))
    x = a[e] + t[:, None] * d[e]
    c, gr = kind == 0, kind == 1
    return face[e[c]], prim[c], x[c], face[e[gr]], prim[gr], x[gr]


def velocity_at(g, prim: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The material velocity (N,3) of triangles ``prim`` at the points ``x`` (their corners'
    velocities at ``x``'s barycentrics)."""
    bary = g.barycentric(prim, x)
    return np.einsum("nk,nkd->nd", bary, g.velocity[g.triangles[prim]])


def piercings_of(state) -> Piercings | None:
    """:func:`piercings` of the triangles near a moving mesh (:func:`near_moving`), found once
    per scene state (None when nothing moves or nothing lies near what moves)."""
    if "piercings" not in state.tables:
        near = near_moving_of(state)
        state.tables["piercings"] = None if near is None else piercings(state, near[1])
    return state.tables["piercings"]


def segments_of(state, camera_only: bool = True) -> Segments | None:
    """:func:`segments` of the scene state's piercings, found once per state (``camera_only``:
    between surfaces the camera sees; else between any)."""
    key = ("crossing_segments", camera_only)
    if key not in state.tables:
        pc = piercings_of(state)
        state.tables[key] = None if pc is None else segments(state, pc, near_moving_of(state)[1], camera_only)
    return state.tables[key]


def segments(state, pc: Piercings, tris: np.ndarray, camera_only: bool = True) -> Segments:
    """The crossing segments where the triangles the piercings ``pc`` found cross triangles of
    another mesh that moves relative to them (both seen by the camera, with ``camera_only``).
    A piercing names the pair it lies on; where it lies on (or next to) a corner or edge of a
    triangle, the crossing also runs through that triangle's neighbours, so every pair of a
    triangle of one with a triangle of ``tris`` around (sharing a corner with) the other is
    tried, and each pair's segment is computed from the two triangles themselves
    (:func:`_pair_segments`)."""
    g = state.geom
    sel = pc.rel.copy()
    if camera_only:
        sel &= g.visible_camera[pc.face] & g.visible_camera[pc.hit]
    f, h = pc.face[sel], pc.hit[sel]
    if not len(f):
        return _no_segments()
    ring = _one_ring(g, tris)
    pairs = np.concatenate([np.column_stack(_around(g, ring, f, h)), np.column_stack(_around(g, ring, h, f))[:, ::-1]])
    pairs = pairs[g.owner[pairs[:, 0]] != g.owner[pairs[:, 1]]]
    if camera_only:
        pairs = pairs[g.visible_camera[pairs[:, 0]] & g.visible_camera[pairs[:, 1]]]
    pairs = np.unique(np.sort(pairs, axis=1), axis=0)
    tol = np.maximum(state.tracer.face_offset[pairs[:, 0]], state.tracer.face_offset[pairs[:, 1]])
    a, b, ok = _pair_segments(g, pairs[:, 0], pairs[:, 1], tol)
    fa, fb, a, b = pairs[ok, 0], pairs[ok, 1], a[ok], b[ok]
    mid = 0.5 * (a + b)
    rel = np.linalg.norm(velocity_at(g, fa, mid) - velocity_at(g, fb, mid), axis=1) > 1e-12
    fa, fb, a, b = fa[rel], fb[rel], a[rel], b[rel]
    # a curve running along an edge of one triangle is found from both triangles of that edge
    scale = max(float(np.ptp(g.vertices, axis=0).max()), 1e-12)
    # (the two ends in lexicographic order: sorting each coordinate on its own took a segment
    # and its mirror image, (x0, y0)–(x1, y1) and (x0, y1)–(x1, y0), for one)
    qa, qb = np.round(a / scale * 1e9), np.round(b / scale * 1e9)
    diff = qb - qa
    first_b = diff[np.arange(len(diff)), np.argmax(diff != 0, axis=1)] < 0     # b before a
    ends = np.where(first_b[:, None], np.column_stack([qb, qa]), np.column_stack([qa, qb]))
    _, first = np.unique(ends, axis=0, return_index=True)
    first = np.sort(first)
    return Segments(a[first], b[first], fa[first], fb[first], dropped=int(len(a) - len(first)))


def _no_segments():
    z = np.zeros(0, np.int64)
    return Segments(np.zeros((0, 3)), np.zeros((0, 3)), z, z)


def _one_ring(g, tris):
    """``(v, t)``: the corners ``v`` of the triangles ``tris`` sorted, ``t`` their triangles."""
    v = g.triangles[tris].ravel()
    t = np.repeat(np.asarray(tris, np.int64), 3)
    order = np.argsort(v, kind="stable")
    return v[order], t[order]


def _around(g, ring, f, h):
    """``(f', h')``: each pair ``(f, h)`` with ``h`` replaced by every triangle of ``ring``
    (:func:`_one_ring`) sharing a corner with it, ``h`` itself among them."""
    v, t = ring
    c = g.triangles[h].ravel()
    lo, hi = np.searchsorted(v, c, "left"), np.searchsorted(v, c, "right")
    n = hi - lo
    idx = np.repeat(lo - np.r_[0, np.cumsum(n)[:-1]], n) + np.arange(int(n.sum()))
    return np.r_[np.repeat(np.repeat(f, 3), n), f], np.r_[t[idx], h]


def _plane_cut(P, s):
    """Where the triangles with corners ``P`` (K,3,3) cross the plane their corners' signed
    distances ``s`` (K,3) are to: ``(x0, x1, ok)``, the two points on their border (corners on
    the plane count as on its positive side), ``ok`` where it crosses."""
    pos = s >= 0
    pts = np.zeros((len(P), 2, 3))
    count = np.zeros(len(P), np.int64)
    for i in range(3):
        j = (i + 1) % 3
        cut = pos[:, i] != pos[:, j]
        w = np.where(cut, s[:, i] / np.where(cut, s[:, i] - s[:, j], 1.0), 0.0)
        x = P[:, i] + w[:, None] * (P[:, j] - P[:, i])
        slot = np.minimum(count, 1)
        k = np.flatnonzero(cut)
        pts[k, slot[k]] = x[k]
        count += cut
    return pts[:, 0], pts[:, 1], count == 2


def _pair_segments(g, t1, t2, tol=None):
    """``(a, b, ok)``: the segments where triangles ``t1`` and ``t2`` cross (``ok`` where they
    do, their planes not near parallel, :data:`MIN_SIN2`).  Each triangle meets the other's
    plane in a segment of the planes' common line; the crossing is the overlap of the two.

    ``tol`` (K,): corners nearer the other's plane than this are on it (float32 noise: a box
    resting on a floor, rotated 90° about x, has its bottom corners ±2e-8 off it, cos 90° being
    −4e-8 in float32), and on its positive side like the corners exactly on it: a triangle that
    only touches the plane along an edge then crosses nothing (a box's contact outline is its
    own mesh edge, which the silhouette sampler has, counting an edge as seen within the face
    offset), while of two triangles of a surface whose common edge lies in the plane, one on
    either side, exactly one has the crossing along that edge."""
    n1, n2 = g.face_normal[t1], g.face_normal[t2]
    P1, P2 = g.vertices[g.triangles[t1]], g.vertices[g.triangles[t2]]
    u = np.cross(n1, n2)
    ok = vec.dot(u, u) > MIN_SIN2
    s1 = np.einsum("kij,kj->ki", P1 - P2[:, :1], n2)       # t1's corners against t2's plane
    s2 = np.einsum("kij,kj->ki", P2 - P1[:, :1], n1)
    if tol is not None:
        s1 = np.where(np.abs(s1) < tol[:, None], 0.0, s1)
        s2 = np.where(np.abs(s2) < tol[:, None], 0.0, s2)
    a1, b1, ok1 = _plane_cut(P1, s1)
    a2, b2, ok2 = _plane_cut(P2, s2)
    ok &= ok1 & ok2
    # the four points on the common line, by their parameter along u
    pa1, pb1, pa2, pb2 = (vec.dot(x, u) for x in (a1, b1, a2, b2))
    lo1, hi1 = np.where((pa1 <= pb1)[:, None], a1, b1), np.where((pa1 <= pb1)[:, None], b1, a1)
    lo2, hi2 = np.where((pa2 <= pb2)[:, None], a2, b2), np.where((pa2 <= pb2)[:, None], b2, a2)
    plo1, phi1 = np.minimum(pa1, pb1), np.maximum(pa1, pb1)
    plo2, phi2 = np.minimum(pa2, pb2), np.maximum(pa2, pb2)
    a = np.where((plo1 >= plo2)[:, None], lo1, lo2)
    b = np.where((phi1 <= phi2)[:, None], hi1, hi2)
    ok &= np.maximum(plo1, plo2) < np.minimum(phi1, phi2)
    return a, b, ok


def curve_velocity(g, fa: np.ndarray, fb: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``ẋ`` (N,3) across the crossing curve of triangles ``fa`` and ``fb`` at its points ``x``
    (the module docstring): the velocity in the span of the two normals that keeps ``x`` on
    both moving planes."""
    na, nb = g.face_normal[fa], g.face_normal[fb]
    ra = vec.dot(na, velocity_at(g, fa, x))
    rb = vec.dot(nb, velocity_at(g, fb, x))
    c = vec.dot(na, nb)
    det = 1.0 - c * c
    alpha = (ra - c * rb) / det
    beta = (rb - c * ra) / det
    return alpha[:, None] * na + beta[:, None] * nb


def near_moving_of(state):
    """:func:`near_moving` of the scene state's geometry, found once per state (the crossings,
    the report's coverage and its sliding contacts all start from it)."""
    if "near_moving" not in state.tables:
        state.tables["near_moving"] = near_moving(state.geom)
    return state.tables["near_moving"]


def near_moving(g):
    """``(eps, triangles, meshes)`` of :func:`_near_moving` with the touching tolerance ``eps``
    (1e-5 of the scene's extent) and boxes grown by ``2 eps``, or None when nothing moves or no
    mesh lies near a moving one."""
    if len(g.triangles) == 0 or not np.any(g.velocity):
        return None
    eps = 1e-5 * max(float(np.ptp(g.vertices, axis=0).max()), 1e-12)
    tris, meshes = _near_moving(g, pad=2 * eps)
    return (eps, tris, meshes) if len(tris) else None


def _near_moving(g, pad: float):
    """The triangles (indices) that lie in the box of another mesh where one of the two moves,
    and the meshes (bool (M,)) that have such a partner; boxes grown by ``pad``.  The meshes'
    boxes come from their vertices; triangle boxes are made for the partners' triangles only."""
    tri, M = g.triangles, len(g.names)
    vowner = np.full(len(g.vertices), -1, np.int64)
    vowner[tri.ravel()] = np.repeat(g.owner, 3)
    vorder, vstarts = _groups(vowner, M)
    lo, hi = np.full((M, 3), np.inf), np.full((M, 3), -np.inf)
    moves = np.zeros(M, bool)
    have = vstarts[1:] > vstarts[:-1]
    if have.any():
        s = vstarts[:-1][have]
        lo[have] = np.minimum.reduceat(g.vertices[vorder], s) - pad
        hi[have] = np.maximum.reduceat(g.vertices[vorder], s) + pad
        moves[have] = np.logical_or.reduceat(np.any(g.velocity[vorder] != 0, axis=1), s)
    partners = [set() for _ in range(M)]
    for i in np.flatnonzero(moves):
        near = np.flatnonzero(np.all((lo[i] <= hi) & (lo <= hi[i]), axis=1))
        for j in near[near != i]:
            partners[i].add(int(j))
            partners[j].add(int(i))
    torder, tstarts = _groups(g.owner, M)
    picked = []
    for i in range(M):
        if not partners[i]:
            continue
        idx = torder[tstarts[i]:tstarts[i + 1]]
        c = g.vertices[tri[idx]]                       # (n, 3 corners, 3)
        tlo, thi = c.min(axis=1) - pad, c.max(axis=1) + pad
        keep = np.zeros(len(idx), bool)
        for j in partners[i]:
            keep |= np.all((tlo <= hi[j]) & (lo[j] <= thi), axis=1)
        picked.append(idx[keep])
    tris = np.concatenate(picked) if picked else np.zeros(0, np.int64)
    return tris, np.array([bool(p) for p in partners], bool)


def _groups(keys: np.ndarray, M: int):
    """``order, starts``: ``keys[order]`` sorted, group ``k`` (of ``0..M-1``) at
    ``order[starts[k]:starts[k + 1]]``; negative keys come first and belong to no group.  The
    geometry stores each mesh's vertices and triangles together, so the sort is usually skipped."""
    keys = np.asarray(keys)
    order = np.arange(len(keys)) if np.all(keys[1:] >= keys[:-1]) else np.argsort(keys, kind="stable")
    return order, np.searchsorted(keys[order], np.arange(M + 1))
