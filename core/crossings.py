"""The curves where surfaces pass through each other while they move relative to each other.

Where a surface ``A`` passes through a surface ``B`` (a ball sunk into a floor, a wheel into a
road), the curve ``A ∩ B`` bounds what the camera and the lights see of both.  It lies on no
mesh edge, so the silhouette and shadow-edge samplers never meet it, and when ``A`` moves
relative to ``B`` it moves relative to both materials: a visibility boundary of its own
(DESIGN §3; :func:`core.boundary.add_crossings` is its primary boundary term).

**Where it is.**  On two triangles ``t`` (of ``A``) and ``h`` (of ``B``) that cross, the curve
is a straight segment whose ends are where an edge of one pierces the other.  Every edge of
the triangles near a moving mesh is traced as a segment against the scene, hit after hit, and
the piercing points of each triangle pair are its segment's two ends.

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


@dataclass
class Piercings:
    """Edges of triangles ``face`` piercing triangles ``hit`` of other meshes at ``x``."""

    face: np.ndarray     # (K,) the triangle whose edge pierces
    hit: np.ndarray      # (K,) the triangle pierced
    x: np.ndarray        # (K,3) where
    rel: np.ndarray      # (K,) bool: the two move relative to each other there


@dataclass
class Segments:
    """Straight pieces ``a → b`` of crossing curves, on triangles ``fa`` and ``fb``."""

    a: np.ndarray        # (S,3)
    b: np.ndarray        # (S,3)
    fa: np.ndarray       # (S,)
    fb: np.ndarray       # (S,)
    dropped: int = 0     # triangle pairs whose piercings did not make one segment (touching, degenerate)

    def __len__(self):
        return len(self.a)


def piercings(state, tris: np.ndarray) -> Piercings:
    """Where the edges of the triangles ``tris`` pierce the triangles ``tris`` of other meshes
    at ``p0``: strictly inside the pierced triangle (an edge running along the other's border,
    e.g. a floor's diagonal under an object's bottom edge, is a touching, not a crossing) and at
    a slant of at least :data:`MIN_SLANT`.  Each mesh's edges are traced against the others'
    triangles only (an edge lies in its own triangles, which would stop a closest-hit query at
    ``t = 0``), hit after hit, up to :data:`MAX_LAYERS` times."""
    g, tracer = state.geom, state.tracer
    tris = np.asarray(tris, np.int64)
    owners = np.unique(g.owner[tris])
    out = []
    for i in owners if len(owners) > 1 else []:
        mine = tris[g.owner[tris] == i]
        which = tracer.with_subset(f"crossings:{len(tris)}:{int(i)}", tris[g.owner[tris] != i])
        out.append(_pierce(state, mine, which))
    if not out:
        z = np.zeros(0, np.int64)
        return Piercings(z, z, np.zeros((0, 3)), np.zeros(0, bool))
    f, hp, x = (np.concatenate([o[k] for o in out]) for k in range(3))
    bary = g.barycentric(hp, x)
    keep = bary.min(axis=1) > 1e-6
    f, hp, x = f[keep], hp[keep], x[keep]
    rel = np.linalg.norm(velocity_at(g, f, x) - velocity_at(g, hp, x), axis=1) > 1e-12
    return Piercings(f, hp, x, rel)


def _pierce(state, tris, which):
    """``(face, hit, x)`` of the edges of ``tris`` traced as segments against the BVH
    ``which``: every hit along each edge at a slant of at least :data:`MIN_SLANT`."""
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
        found.append((e[slant > MIN_SLANT], prim[slant > MIN_SLANT], t[slant > MIN_SLANT]))
        # on past the pierced (or grazed) triangle: its offset along the edge, at least
        live = e
        tnear[e] = np.maximum(t, tnear[e]) + margin[e] + tracer.face_offset[prim] / np.maximum(slant, MIN_SLANT)
    if not found:
        z = np.zeros(0, np.int64)
        return z, z, np.zeros((0, 3))
    e, prim, t = (np.concatenate([f[k] for f in found]) for k in range(3))
    return face[e], prim, a[e] + t[:, None] * d[e]


def velocity_at(g, prim: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The material velocity (N,3) of triangles ``prim`` at the points ``x`` (their corners'
    velocities at ``x``'s barycentrics)."""
    bary = g.barycentric(prim, x)
    return np.einsum("nk,nkd->nd", bary, g.velocity[g.triangles[prim]])


def piercings_of(state) -> Piercings | None:
    """:func:`piercings` of the triangles near a moving mesh (:func:`near_moving`), found once
    per scene state (None when nothing moves or nothing lies near what moves)."""
    if "piercings" not in state.tables:
        near = near_moving(state.geom)
        state.tables["piercings"] = None if near is None else piercings(state, near[1])
    return state.tables["piercings"]


def segments_of(state) -> Segments | None:
    """:func:`segments` of the scene state's piercings, found once per state."""
    if "crossing_segments" not in state.tables:
        pc = piercings_of(state)
        state.tables["crossing_segments"] = None if pc is None else segments(state, pc)
    return state.tables["crossing_segments"]


def segments(state, pc: Piercings, camera_only: bool = True) -> Segments:
    """The crossing segments of the piercings ``pc`` where the two triangles move relative to
    each other (both seen by the camera, with ``camera_only``): each pair's two piercing points,
    whichever triangle's edges they lie on."""
    g = state.geom
    sel = pc.rel
    if camera_only:
        sel &= g.visible_camera[pc.face] & g.visible_camera[pc.hit]
    f, h, x = pc.face[sel], pc.hit[sel], pc.x[sel]
    lo, hi = np.minimum(f, h), np.maximum(f, h)
    key = lo * np.int64(len(g.triangles)) + hi
    # an edge shared by two triangles of the same pair is found from each: one point each
    key_x = np.column_stack([key, np.round(x / max(float(np.ptp(g.vertices, axis=0).max()), 1e-12) * 1e9)])
    _, first = np.unique(key_x, axis=0, return_index=True)
    first = np.sort(first)
    key, lo, hi, x = key[first], lo[first], hi[first], x[first]
    order = np.argsort(key, kind="stable")
    key, lo, hi, x = key[order], lo[order], hi[order], x[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    counts = np.diff(np.r_[starts, len(key)])
    two = starts[counts == 2]
    a, b, fa, fb = x[two], x[two + 1], lo[two], hi[two]
    # planes too close to parallel place no curve (and would divide by ~0 in its velocity)
    c = vec.dot(g.face_normal[fa], g.face_normal[fb])
    ok = (1.0 - c * c > MIN_SIN2) & np.any(a != b, axis=1)
    return Segments(a[ok], b[ok], fa[ok], fb[ok], dropped=int(np.count_nonzero(counts != 2) + np.count_nonzero(~ok)))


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
