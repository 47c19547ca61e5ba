"""The interior term of ``dI/dp`` in material form (DESIGN §3).

Per image sample ``s`` hitting the material point ``x1`` at ``p0``, with visibility held fixed:

    Σ_j [ ∇h_j(s)·ṡ · L  +  h_j(s) · (L̇ + L·(d/dp log|dπ/dA| + Σ_i J̇_i)) ] / spp

``ṡ`` is the image velocity of ``x1`` (camera motion included), ``L̇`` the derivative of the
radiance following the material (lights, albedo, emission and camera derivatives included) and
``J̇ = ∇_f·V`` the area Jacobian's rate at each path vertex (:mod:`core.divergence`).  All of
``ṡ``, ``L̇`` and ``d log|dπ/dA|`` come from one pass on duals with a single ``"material"``
tangent.  Unbiased for the interior part only: moving silhouettes and shadow edges need the
boundary term.
"""
from __future__ import annotations

import numpy as np

from .divergence import face_divergence, tangential
from .dual import Dual
from .surface import surface_vertex

KINDS = ("material",)
PK = np.array([1.0])


def primary(state, sp, d):
    """Dual primary vertex, radiance, image position and camera factor at hits ``sp``."""
    sv = surface_vertex(state.geom, sp.prim, sp.bary, d[sp.idx], KINDS)
    L = state.lighting.shade(sv.x, sv.ng, sv.ns, sp.prim, PK)
    sx, sy = state.camera.project_dual(sv.x, PK)
    dpi = state.camera.dpi_dA_dual(sv.x, sv.ng, PK)
    return sv, L, sx, sy, dpi


def interior_terms(state, sp, d, prim_data=None):
    """``(gx, gy, h)`` per-sample values (M,3) of the interior term at the hits ``sp``:
    the pixel contribution is ``∂_x h_j·gx + ∂_y h_j·gy + h_j·h``."""
    sv, L, sx, sy, dpi = prim_data or primary(state, sp, d)
    Vc = state.geom.velocity[state.geom.triangles[sp.prim]]
    jdot = face_divergence(sv.gphi, Vc)
    sdot = np.stack([sx.d[0], sy.d[0]], axis=1)
    h = L.d[0] + L.v * (dpi.d[0] / dpi.v + jdot)[:, None]
    return sdot[:, 0:1] * L.v, sdot[:, 1:2] * L.v, h


def background_terms(state, d_miss):
    """The background seen along ``d_miss`` is fixed to directions: it moves in the image only
    with the camera's rotation, and its measure is ``|dπ/dω| = f_x f_y / cos³θ_c``.  Modelled as
    points at unit distance that move with the camera centre (``V = Ċ``)."""
    cam = state.camera
    X = Dual(cam.C + d_miss, np.broadcast_to(cam.dC, d_miss.shape)[None])
    sx, sy = cam.project_dual(X, PK)
    dpi = cam.dpi_dA_dual(X, Dual(-d_miss), PK)
    B = np.broadcast_to(state.scene.background, d_miss.shape)
    return (sx.d[0][:, None] * B, sy.d[0][:, None] * B, B * (dpi.d[0] / dpi.v)[:, None])


def motion_passes(state, sp, d, prim_data):
    """``flow`` (px/p; R along columns, G along rows downward), ``velocity_world`` (∂H/∂p),
    ``velocity_path`` (eq. 7) and ``divergence`` (eq. 13) of the primary vertex."""
    sv, L, sx, sy, dpi = prim_data
    Vw = sv.V.v
    nf = state.geom.face_normal[sp.prim]
    Vc = state.geom.velocity[state.geom.triangles[sp.prim]]
    jdot = face_divergence(sv.gphi, Vc)
    flow = np.column_stack([sx.d[0], sy.d[0], np.zeros(len(Vw))])
    return {"flow": flow, "velocity_world": Vw, "velocity_path": tangential(Vw, nf),
            "divergence": np.repeat(jdot[:, None], 3, axis=1)}
