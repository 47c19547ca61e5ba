"""Cycles' shadow terminator geometry offset: shadow rays leave smooth triangles from the smooth
surface, not from the flat one (issue 9; Cycles' per-object ``shadow_terminator_geometry_offset``,
0.1 by default).

A low-poly mesh shaded smooth has shading normals that light points whose flat triangle already
faces away from the light, or lies in the shadow of its neighbour: the shadow terminator shows as
faceted dark steps.  Cycles hides them by starting the shadow ray of such points above the flat
triangle, on a surface that interpolates the corner normals.  The model, per hit point ``P =
Σ b_i V_i`` of a smooth triangle with corners ``V_i`` and unit corner normals ``N_i`` (world
space, as Cycles has them for meshes whose transform it applies):

* the lift ``h``: a parabolic patch through the corners, ``h_p = a b0(b0−1) + (a+b+c) b0 b1 +
  b b1(b1−1)`` with ``a = ⟨N2−N0, V0−V2⟩``, ``b = ⟨N2−N1, V1−V2⟩``, ``c = ⟨N1−N0, V1−V0⟩``,
  bounded by the local linear envelope of the tangent planes at the corners: on the side the
  normals point to (``⟨n, n_g⟩ > 0``, ``n_g`` the geometric normal facing the viewer)
  ``h = max(min_i h_i, h_p/2)``, ``h_i = max(⟨V_i − P, N_i⟩ + max_{j≠i}⟨V_j − V_i, N_i⟩⁺, 0)``;
  on the other side the mirror image, ``h = min(−min_i h_i', h_p/2)`` with ``V`` and ``P``
  swapped in the dot products;
* the offset vector ``n h`` along the *unnormalised* interpolated normal ``n = Σ b_i N_i``;
* how much of it a light direction ``L`` gets, with ``c`` the object's offset (the cutoff),
  ``NL = |⟨N, L⟩|`` (``N`` the shading normal) and ``NgL = ⟨n_g, L⟩``:
  ``clamp(2 − (NgL + NL)/c, 0, 1)`` when ``NL < c``, else ``clamp(1 − NgL/c, 0, 1)`` — only rays
  close to the terminator move, with a smooth transition.

Only the shadow ray's origin moves (the light's direction, distance and the shading stay those of
``P``); where the origin moved the shadow ray may hit its own triangle (it is not skipped), so a
point whose flat triangle faces away from the light (``NgL ≤ 0``) is lit when the ray from the
lifted origin escapes.  The boundary term does not move shadow edges by the offset (it is
``O(h)``, below the triangle size); ``fd`` includes it.  Measured against Cycles on a low-poly
smooth sphere in ``tests/test_addon_render_flags.py``.
"""
from __future__ import annotations

import numpy as np

from . import vec


def surface_lift(V: np.ndarray, N: np.ndarray, bary: np.ndarray, ng: np.ndarray) -> np.ndarray:
    """The offset vector ``n h`` (M,3) of points ``bary`` (M,3) of triangles with corners ``V``
    and unit corner normals ``N`` (both (M,3,3)); ``ng`` (M,3) the geometric normal facing the
    incoming ray."""
    V0, V1, V2 = V[:, 0], V[:, 1], V[:, 2]
    N0, N1, N2 = N[:, 0], N[:, 1], N[:, 2]
    u, v = bary[:, 0], bary[:, 1]
    P = np.einsum("mk,mkd->md", bary, V)
    n = np.einsum("mk,mkd->md", bary, N)
    a = vec.dot(N2 - N0, V0 - V2)
    b = vec.dot(N2 - N1, V1 - V2)
    c = vec.dot(N1 - N0, V1 - V0)
    hp = a * u * (u - 1) + (a + b + c) * u * v + b * v * (v - 1)
    front = vec.dot(n, ng) > 0
    s = np.where(front, 1.0, -1.0)[:, None]         # the back side is the mirror image
    hs = []
    for i, (j, k) in enumerate(((1, 2), (0, 2), (0, 1))):
        Vi, Ni = V[:, i], N[:, i]
        env = np.maximum(np.maximum(vec.dot(s * (V[:, j] - Vi), Ni), vec.dot(s * (V[:, k] - Vi), Ni)), 0.0)
        hs.append(np.maximum(vec.dot(s * (Vi - P), Ni) + env, 0.0))
    hmin = np.minimum(np.minimum(hs[0], hs[1]), hs[2])
    h = np.where(front, np.maximum(hmin, 0.5 * hp), np.minimum(-hmin, 0.5 * hp))
    return n * h[:, None]


def lift_at(geom, prim: np.ndarray, x: np.ndarray, ng: np.ndarray):
    """``(lift (M,3), cutoff (M,))`` at the hits ``x`` on triangles ``prim`` of a
    :class:`core.geometry.Geometry`, or ``None`` when none is on a smooth triangle with an
    offset (``ng`` facing the incoming ray)."""
    cutoff = np.where(geom.smooth[prim], geom.terminator_offset[prim], 0.0)
    if not np.any(cutoff > 0):
        return None
    lift = np.zeros((len(prim), 3))
    on = np.flatnonzero(cutoff > 0)
    p = prim[on]
    lift[on] = surface_lift(geom.vertices[geom.triangles[p]], geom.corner_normals[p],
                            geom.barycentric(p, x[on]), ng[on])
    return lift, cutoff


def offset_amount(NL: np.ndarray, NgL: np.ndarray, cutoff: np.ndarray) -> np.ndarray:
    """The share (M,) of the lift a shadow ray towards ``L`` gets (module docstring); 0 where
    ``cutoff`` is 0."""
    c = np.where(cutoff > 0, cutoff, 1.0)
    near = np.clip(2.0 - (NgL + NL) / c, 0.0, 1.0)
    far = np.clip(1.0 - NgL / c, 0.0, 1.0)
    return np.where(cutoff > 0, np.where(NL < cutoff, near, far), 0.0)
