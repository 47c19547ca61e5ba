"""The seed's estimator (eqs. 3-4, summary §3.7), computed the way the manuscript says.

With ``g(x) = h_j(π(x)) L(x) |dπ/dA|(x)`` the measurement integrand on the surface (area
measure at ``p0``), the seed writes

    dI_j/dp = ∫ ∂g/∂p dA + ∫ ∇·(g v) dA,

``∂g/∂p`` Eulerian (corners follow only the normal part of ``V``), ``v = (I − n nᵀ)V`` the path
velocity (eq. 7), and the divergence by eq. 10 in an orthonormal face frame ``(t1, t2)``:

    ∇·(g v) = ∂_{t1}⟨g v, t1⟩ + ∂_{t2}⟨g v, t2⟩.

One dual pass with the tangents ``("eulerian", "t1", "t2")`` gives ``∂g/∂p`` and both
directional derivatives.  Since ``g`` holds ``h_j∘π``, the pixel filter's part is
``⟨∇(h_j∘π), v⟩ = ∇h_j · (∂s/∂t1 v1 + ∂s/∂t2 v2)``.  Converted to image samples (divide by
``|dπ/dA|``) the contribution is

    ∇h_j · (∂s/∂p + ∂s/∂t v) G/|dπ/dA|  +  h_j (∂G/∂p + ∇·(G v)) / |dπ/dA|,    G = L |dπ/dA|.

On meshes this equals the interior term exactly (Reynolds; DESIGN §4) — it is a separate route
to the same number, so their agreement tests both.  What it lacks is the boundary term: the
velocity that matters on a visibility boundary is the boundary's, not the path's (the seed's
preface).
"""
from __future__ import annotations

import numpy as np

from .dual import dot
from .surface import surface_vertex

KINDS = ("eulerian", "t1", "t2")
PK = np.array([1.0, 0.0, 0.0])


def pathwarp_terms(state, sp, d):
    """``(gx, gy, h, warp)`` per-sample values (M,3) of the seed's estimator at hits ``sp``;
    ``warp = (gx_w, gy_w, h_w)`` is the ``∇·(g v)`` part alone (the ``divergence_gv`` pass)."""
    sv = surface_vertex(state.geom, sp.prim, sp.bary, d[sp.idx], KINDS)
    L = state.lighting.shade(sv.x, sv.ng, sv.ns, sp.prim, PK)
    sx, sy = state.camera.project_dual(sv.x, PK)
    dpi = state.camera.dpi_dA_dual(sv.x, sv.ng, PK)
    G = L * dpi.col()
    n0 = state.geom.face_normal[sp.prim]
    v = sv.V - dot(sv.V, n0).col() * n0                    # eq. 7 (the face normal is constant)
    div = 0.0
    vt = []
    for i, t in ((1, sv.t1), (2, sv.t2)):
        vi = dot(v, t)                                      # ⟨v, t_i⟩
        div = div + (G * vi.col()).d[i]                     # ∂_{t_i} ⟨G v, t_i⟩  (eq. 10)
        vt.append(vi.v)
    warp_sx = sx.d[1] * vt[0] + sx.d[2] * vt[1]             # ∂s/∂t · v
    warp_sy = sy.d[1] * vt[0] + sy.d[2] * vt[1]
    inv = (1.0 / dpi.v)[:, None]
    Gi = G.v * inv
    warp = (warp_sx[:, None] * Gi, warp_sy[:, None] * Gi, div * inv)
    gx = (sx.d[0][:, None] + warp_sx[:, None]) * Gi
    gy = (sy.d[0][:, None] + warp_sy[:, None]) * Gi
    h = G.d[0] * inv + warp[2]
    return gx, gy, h, warp
