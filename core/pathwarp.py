"""The seed's estimator (eqs. 3-4, 13, summary §3.7), computed the way the manuscript says.

With ``g(x̄) = h_j(π(x1)) C(x̄) |dπ/dA|(x1)`` the measurement integrand of a path in area
measure at ``p0``, the seed writes

    dI_j/dp = ∫ ∂g/∂p dμ + ∫ ∇·(g v) dμ,     ∇·(g v) = Σ_i ∇_{M}·(g v(x_i))      (eq. 13)

with ``∂g/∂p`` Eulerian (corners follow only the normal part of ``V``), ``v = (I − n nᵀ)V`` the
path velocity (eq. 7) and each vertex's divergence by eq. 10 in an orthonormal face frame:

    ∇_M·(g v_i) = ∂_{t1}⟨g v_i, t1⟩ + ∂_{t2}⟨g v_i, t2⟩.

One dual pass with the tangents ``("eulerian", t1 of x1, t2 of x1, t1 of x2, …)`` gives
``∂g/∂p`` and every directional derivative.  Since ``g`` holds ``h_j∘π``, the pixel filter's
part is ``⟨∇(h_j∘π), v_1⟩ = ∇h_j · (∂s/∂t1 v1 + ∂s/∂t2 v2)``.  In image samples (divide by
``|dπ/dA|``), with ``G = C |dπ/dA|``:

    ∇h_j · (∂s/∂p + ∂s/∂t v_1) G/|dπ/dA|  +  h_j (∂G/∂p + Σ_i ∇·(G v_i)) / |dπ/dA|.

On meshes this equals the interior term exactly (Reynolds; DESIGN §4): a separate route to the
same number, so their agreement tests both.  What it lacks is the boundary term: the velocity
that matters on a visibility boundary is the boundary's, not the path's (the seed's preface).

**Light vertices.**  A point sampled on a light with a size (or the light a bounce met) is a path
vertex ``y`` too (:mod:`core.lights`).  It gets three slots of its own (:func:`light_slots`,
shared by all light terms: each has one light vertex): its Eulerian motion is the normal part of
its velocity ``v_n n``, it slides along two directions ``t_1, t_2`` of the light's tangent plane
(a direction's tangent plane for a sun disk), and ``∇_y·(G v_y) = Σ_j ⟨v_y, t_j⟩ ∂_{t_j} G +
G ∇·v_y`` is collected per term into the third slot.  ``∇·v_y`` equals the light's ``J̇`` on
flat lights (area lights, disks, triangles) and on the sphere of directions; on a sphere light
of radius ``r`` it is ``J̇ − (2/r) v_n``, and the area change ``(2/r) v_n G`` of the normal
motion (which the seed's flat-face formula does not have) is added to ``∂g/∂p``.
"""
from __future__ import annotations

import numpy as np

from . import vec
from .interior import on_samples
from .lights import SeedSlots
from .paths import contributions, dual_vertices, index_to


def kinds_for(n_vertices: int, light_vertex: bool = True):
    """Tangent kinds of vertex ``i``: the Eulerian ``∂/∂p``, two slots per vertex, and three
    slots for the light vertices (:func:`light_slots`), which no path vertex moves along (none
    when no light has a size: ``light_vertex`` False)."""
    tail = ("none",) * 3 if light_vertex else ()

    def kinds(i):
        return ("eulerian",) + ("none", "none") * i + ("t1", "t2") + ("none", "none") * (n_vertices - 1 - i) + tail
    return kinds


def light_slots(n_vertices: int, light_vertex: bool = True) -> SeedSlots:
    """The slots of a light vertex (a sampled point on a light, or the light a bounce met): it
    slides along the last-but-one two and its divergence ``∇_y·(G v_y)`` lands in the last.  A
    light term has exactly one light vertex, so all light terms share them.  Without lights
    that have a size (``light_vertex`` False) there is none: ``slide`` and ``div`` are None."""
    if not light_vertex:
        return SeedSlots(eulerian=0, slide=None, div=None, n=1 + 2 * n_vertices)
    n = 1 + 2 * n_vertices + 3
    return SeedSlots(eulerian=0, slide=(n - 3, n - 2), div=n - 1, n=n)


def _dG(C, ell, t):
    """``(∂_t G)/|dπ/dA|`` of ``G = C |dπ/dA|`` along tangent ``t``: ``Ċ_t + C ℓ_t`` with
    ``ℓ = d log|dπ/dA|`` (M,) per tangent."""
    return (0.0 if C.d is None else C.d[t]) + vec.scale(C.v, ell[t])


def pathwarp_terms(state, verts, n, warp: bool = True):
    """``(gx, gy, h, warp, L)`` per-sample values (N,3) of the seed's estimator; ``warp`` is the
    ``∇·(g v)`` part alone, ``(gx_w, gy_w, h_w)`` (the ``divergence_gv`` pass; None unless
    ``warp``); ``L`` the radiance of the paths."""
    nv = len(verts)
    lv = state.lights.light_vertices
    seed = light_slots(nv, lv)
    pk = np.zeros(seed.n); pk[0] = 1.0
    svs = dual_vertices(state, verts, kinds_for(nv, lv))
    C = contributions(state, verts, svs, pk, seed)
    x1 = svs[0].x
    sx, sy, dpi = state.camera.view_duals(x1, svs[0].ng, pk)
    # ⟨v_i, t_j⟩ at every vertex, as (value, tangent along the vertex's own t_j): the face frame is
    # in the face plane, so ⟨v, t⟩ = ⟨V, t⟩ (eq. 7 drops the normal part only)
    vt = []
    for i, sv in enumerate(svs):
        vt.append([(vec.dot(sv.V.v, t), vec.dot(sv.V.d[1 + 2 * i + j], t)) for j, t in enumerate((sv.t1, sv.t2))])
    del svs, x1                                   # free the vertices' duals before the sums
    # sums over the path prefixes, per camera hit (each path has one vertex per depth), already
    # divided by |dπ/dA|: with G = C |dπ/dA|, every tangent of G over |dπ/dA| is
    # Ċ + C ℓ, ℓ = d log|dπ/dA| (so G itself is never formed)
    v1 = verts[0]
    M1 = len(v1.sample)
    ell = dpi.d / dpi.v
    L1, Gd, div_all = (np.zeros((M1, 3)) for _ in range(3))
    for k, v in enumerate(verts):
        Ck, C[k] = C[k], None
        r = None if k == 0 else index_to(verts, k, 0)
        lk = ell if r is None else ell[:, r]
        div = np.zeros_like(Ck.v) if seed.div is None else _dG(Ck, lk, seed.div)   # the light vertices' ∇·(G v_y)
        # ∂_{t_j}⟨G v_i, t_j⟩ = ∂_{t_j}G ⟨v_i, t_j⟩ + G ∂_{t_j}⟨v_i, t_j⟩ over |dπ/dA|, with
        # ∂_t G/|dπ/dA| = Ċ_t + C ℓ_t: Σ Ċ_t w + C Σ (ℓ_t w + ẇ), the scalars summed first
        coef = np.zeros(len(Ck.v))
        for i in range(k + 1):
            to_i = None if k == i else index_to(verts, k, i)
            for j in range(2):
                w, dw = vt[i][j] if to_i is None else (vt[i][j][0][to_i], vt[i][j][1][to_i])
                t = 1 + 2 * i + j
                coef += lk[t] * w
                coef += dw
                if Ck.d is not None:
                    div += vec.scale(Ck.d[t], w)
        div += vec.scale(Ck.v, coef)
        for acc, val in ((L1, Ck.v), (Gd, _dG(Ck, lk, 0)), (div_all, div)):
            if r is None:
                acc += val
            else:
                acc[r] += val
        del Ck, div
    w1, w2 = vt[0][0][0], vt[0][1][0]
    wsx = (sx.d[1] * w1 + sx.d[2] * w2)[:, None]        # ∂s/∂t · v_1
    wsy = (sy.d[1] * w1 + sy.d[2] * w2)[:, None]
    Gd += div_all
    out = [(sx.d[0][:, None] + wsx) * L1, (sy.d[0][:, None] + wsy) * L1, Gd, L1]
    gx, gy, h, L = (on_samples(n, v1, a) for a in out)
    return gx, gy, h, (tuple(on_samples(n, v1, a) for a in (wsx * L1, wsy * L1, div_all)) if warp else None), L
