"""The seed's estimator (eqs. 3-4, 13, summary §3.7), computed the way the manuscript says.

With ``g(x̄) = h_j(π(x1)) C(x̄) |dπ/dA|(x1)`` the measurement integrand of a path in area
measure at ``p0``, the seed writes

    dI_j/dp = ∫ ∂g/∂p dμ + ∫ ∇·(g v) dμ,     ∇·(g v) = Σ_i ∇_{M}·(g v(x_i))      (eq. 13)

with ``∂g/∂p`` Eulerian (corners follow only the normal part of ``V``), ``v = (I − n nᵀ)V`` the
path velocity (eq. 7) and each vertex's divergence by eq. 10 in an orthonormal face frame:

    ∇_M·(g v_i) = ∂_{t1}⟨g v_i, t1⟩ + ∂_{t2}⟨g v_i, t2⟩.

The divergence of each vertex is taken as ``∇_M·(g v_i) = ⟨v_i, ∇_i g⟩ + g ∇_M·v_i`` (eq. 10
by the product rule), and the sum of the first parts over the vertices is one directional
derivative: that of ``g`` when every vertex slides along its own path velocity at once.  So one
dual pass with two tangents gives all of it: ``"eulerian"`` (``∂g/∂p``) and ``"velocity"``
(every path vertex, the light vertex too, sliding along its ``v_i``: ``Σ_i ⟨v_i, ∇_i g⟩``),
with ``∇_M·v_i`` the face's ``J̇`` (on a flat face the divergence of ``v = (I − n nᵀ)V`` is
that of ``V``).  Since ``g`` holds ``h_j∘π``, the pixel filter's part is
``⟨∇(h_j∘π), v_1⟩ = ∇h_j · ∂s/∂v_1``.  In image samples (divide by ``|dπ/dA|``), with
``G = C |dπ/dA|``:

    ∇h_j · (∂s/∂p + ∂s/∂v_1) G/|dπ/dA|  +  h_j (∂G/∂p + Σ_i ∇·(G v_i)) / |dπ/dA|.

(A tangent per vertex and face-frame direction, ``t1`` and ``t2`` of eq. 10 as the seed writes
it, gives the same sums; the directions' weights ``⟨v_i, t_j⟩`` are known before ``g`` is
evaluated, so they are put into the seeds: two tangents instead of ``1 + 2·vertices + 3``.)

On meshes this equals the interior term exactly (Reynolds; DESIGN §4): a separate route to the
same number, so their agreement tests both.  What it lacks is the boundary term: the velocity
that matters on a visibility boundary is the boundary's, not the path's (the seed's preface).

**Light vertices.**  A point sampled on a light with a size (or the light a bounce met) is a path
vertex ``y`` too (:mod:`core.lights`): its Eulerian motion is the normal part of its velocity
``v_n n``, it slides along its tangential velocity ``v_y`` in the same ``"velocity"`` slot, and
``G ∇·v_y`` is added there per term (:class:`core.lights.SeedSlots`).  ``∇·v_y`` equals the
light's ``J̇`` on flat lights (area lights, disks, triangles) and on the sphere of directions; on
a sphere light of radius ``r`` it is ``J̇ − (2/r) v_n``, and the area change ``(2/r) v_n G`` of
the normal motion (which the seed's flat-face formula does not have) is added to ``∂g/∂p``.
"""
from __future__ import annotations

import numpy as np

from . import vec
from .interior import on_samples
from .lights import SeedSlots
from .paths import contributions, dual_vertices, index_to


#: the dual pass's tangents: 0 the Eulerian ∂/∂p, 1 every vertex sliding along its own path
#: velocity (:class:`core.lights.SeedSlots` for the light vertices)
SEED = SeedSlots(eulerian=0, along=1, n=2)
PK = np.array([1.0, 0.0])
KINDS = ("eulerian", "velocity")


def _dG(C, ell, t):
    """``(∂_t G)/|dπ/dA|`` of ``G = C |dπ/dA|`` along tangent ``t``: ``Ċ_t + C ℓ_t`` with
    ``ℓ = d log|dπ/dA|`` (M,) per tangent."""
    return (0.0 if C.d is None else C.d[t]) + vec.scale(C.v, ell[t])


def pathwarp_terms(state, verts, n, warp: bool = True):
    """``(gx, gy, h, warp, L)`` per-sample values (N,3) of the seed's estimator; ``warp`` is the
    ``∇·(g v)`` part alone, ``(gx_w, gy_w, h_w)`` (the ``divergence_gv`` pass; None unless
    ``warp``); ``L`` the radiance of the paths."""
    svs = dual_vertices(state, verts, lambda i: KINDS)
    C = contributions(state, verts, svs, PK, SEED)
    sx, sy, dpi = state.camera.view_duals(svs[0].x, svs[0].ng, PK)
    del svs                                       # free the vertices' duals before the sums
    jdot = state.geom.faces.jdot
    div_v = [np.take(jdot, v.sp.prim) for v in verts]      # ∇_M·v_i at every vertex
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
        # Σ_i ∇·(G v_i)/|dπ/dA| = Ċ_v + C (ℓ_v + Σ_i ∇·v_i), over the path's vertices up to k
        coef = lk[SEED.along] + div_v[k]
        for i in range(k):
            coef += div_v[i][index_to(verts, k, i)]
        div = vec.scale(Ck.v, coef)
        if Ck.d is not None:
            div += Ck.d[SEED.along]
        for acc, val in ((L1, Ck.v), (Gd, _dG(Ck, lk, SEED.eulerian)), (div_all, div)):
            if r is None:
                acc += val
            else:
                acc[r] += val
        del Ck, div
    wsx = sx.d[SEED.along][:, None]                      # ∂s/∂v_1
    wsy = sy.d[SEED.along][:, None]
    Gd += div_all
    out = [(sx.d[SEED.eulerian][:, None] + wsx) * L1, (sy.d[SEED.eulerian][:, None] + wsy) * L1, Gd, L1]
    gx, gy, h, L = (on_samples(n, v1, a) for a in out)
    return gx, gy, h, (tuple(on_samples(n, v1, a) for a in (wsx * L1, wsy * L1, div_all)) if warp else None), L
