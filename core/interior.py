"""The interior term of ``dI/dp`` in material form (DESIGN §3).

Per image sample ``s`` whose path ``(x1 … xk)`` is fixed in material coordinates at ``p0``
(visibility held fixed):

    Σ_j [ ∇h_j(s)·ṡ · L  +  h_j(s) · (L̇ + L·d/dp log|dπ/dA|(x1) + Σ_k C_k Σ_{i≤k} J̇_i) ] / spp

``ṡ`` is the image velocity of ``x1`` (camera motion included), ``C_k`` the contribution of the
path prefix ending at ``x_k`` (:mod:`core.paths`), ``L = Σ_k C_k``, ``L̇`` its derivative
following the material (lights, albedo, emission and camera derivatives included) and
``J̇ = ∇_f·V`` the area Jacobian's rate at each vertex (:mod:`core.divergence`).  All of ``ṡ``,
``L̇`` and ``d log|dπ/dA|`` come from one pass on duals with a single ``"material"`` tangent.
Unbiased for the interior part only: moving silhouettes and shadow edges need the boundary term.
"""
from __future__ import annotations

import functools

import numpy as np

from .divergence import tangential
from .dual import Dual
from .paths import contributions, dual_vertices, index_to, to_samples

def on_samples(n, vert, values):
    """:func:`core.paths.to_samples` that hands back ``values`` itself (a fresh array of the
    caller's) when the vertices are exactly the ``n`` samples in order (every camera ray hit)."""
    s = vert.sample
    if len(s) == n and (n == 0 or (s[0] == 0 and s[-1] == n - 1)):
        return values
    return to_samples(n, vert, values)


KINDS = ("material",)
PK = np.array([1.0])


class MaterialPaths:
    """The paths of a sample batch on duals with the ``"material"`` tangent."""

    def __init__(self, state, verts, n):
        self.state, self.verts, self.n = state, verts, n
        self._sxy = None
        self.svs = dual_vertices(state, verts, lambda i: KINDS)
        jdot = state.geom.faces.jdot                 # J̇ = ∇_f·V per face (core.geometry.FaceTable)
        self.jdot = [np.take(jdot, v.sp.prim) for v in verts]

    @property
    def sx(self):
        """Image position (dual) of the camera hits along x (and :attr:`sy`): projected once."""
        if self._sxy is None:
            self._sxy = self.state.camera.project_dual(self.svs[0].x, PK)
        return self._sxy[0]

    @property
    def sy(self):
        self.sx
        return self._sxy[1]

    @functools.cached_property
    def C(self):
        """``C_k`` on duals (:func:`core.paths.contributions`; built when a pass needs them)."""
        return contributions(self.state, self.verts, self.svs, PK)

    @property
    def has_contributions(self) -> bool:
        return "C" in self.__dict__

    @functools.cached_property
    def dpi(self):
        """``|dπ/dA|`` (dual) at the camera hits; the projection comes from the same transform."""
        sv = self.svs[0]
        if self._sxy is not None:
            return self.state.camera.dpi_dA_dual(sv.x, sv.ng, PK)
        sx, sy, dpi = self.state.camera.view_duals(sv.x, sv.ng, PK)
        self._sxy = (sx, sy)
        return dpi

    def radiance(self) -> np.ndarray:
        return sum(to_samples(self.n, v, C.v) for v, C in zip(self.verts, self.C))

    def interior_terms(self):
        """``(gx, gy, h)`` per-sample values (N,3): the pixel contribution is
        ``∂_x h_j·gx + ∂_y h_j·gy + h_j·h``.  Summed per camera hit first (each path has one
        vertex per depth), then placed on the samples once."""
        verts, v1 = self.verts, self.verts[0]
        dpi = self.dpi
        L1 = np.zeros((len(v1.sample), 3))
        h1 = np.zeros_like(L1)
        S = None
        for k, (v, C, jd) in enumerate(zip(verts, self.C, self.jdot)):
            S = jd if k == 0 else S[v.parent] + jd        # Σ_{i≤k} J̇_i along each path
            hk = C.v * S[:, None]
            hk += C.tangent(0)
            if k == 0:
                L1 += C.v
                h1 += hk
            else:
                r = index_to(verts, k, 0)
                L1[r] += C.v
                h1[r] += hk
        h1 += L1 * (dpi.d[0] / dpi.v)[:, None]
        return (on_samples(self.n, v1, L1 * self.sx.d[0][:, None]),
                on_samples(self.n, v1, L1 * self.sy.d[0][:, None]), on_samples(self.n, v1, h1))

    def motion_passes(self) -> dict:
        """``flow`` (px/p; R along columns, G along rows downward), ``velocity_world`` (∂H/∂p),
        ``velocity_path`` (eq. 7; ``velocity_path_b2``… per bounce) and ``divergence``
        (eq. 13, ``Σ_i ∇·v(x_i)`` over the path)."""
        n, v1 = self.n, self.verts[0]
        g = self.state.geom
        out = {"flow": to_samples(n, v1, np.column_stack([self.sx.d[0], self.sy.d[0], np.zeros(len(v1.sample))])),
               "velocity_world": to_samples(n, v1, self.svs[0].V.v)}
        div = np.zeros(n)
        for k, (v, sv, jd) in enumerate(zip(self.verts, self.svs, self.jdot)):
            name = "velocity_path" if k == 0 else f"velocity_path_b{k + 1}"
            out[name] = to_samples(n, v, tangential(sv.V.v, g.face_normal[v.sp.prim]))
            div[v.sample] += jd
        out["divergence"] = np.repeat(div[:, None], 3, axis=1)
        return out


def background_terms(state, d_miss):
    """The background seen along ``d_miss`` is fixed to directions: it moves in the image only
    with the camera's rotation, and its measure is ``|dπ/dω| = f_x f_y / cos³θ_c``.  Modelled as
    points at unit distance that move with the camera centre (``V = Ċ``).  Its radiance
    ``B(ω)`` (the world's colour × strength, or its image) changes with ``p`` only through its
    strength or colour (``Ḃ``)."""
    cam = state.camera
    X = Dual(cam.C + d_miss, np.broadcast_to(cam.dC, d_miss.shape)[None])
    sx, sy = cam.project_dual(X, PK)
    dpi = cam.dpi_dA_dual(X, Dual(-d_miss), PK)
    Bd = state.lights.camera_background_dual(d_miss, PK)
    B, dB = Bd.v, Bd.tangent(0)
    return (sx.d[0][:, None] * B, sy.d[0][:, None] * B, B * (dpi.d[0] / dpi.v)[:, None] + dB)
