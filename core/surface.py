"""Path vertices on the mesh as dual numbers (DESIGN §3-4).

A material point is fixed by its triangle and barycentrics ``b``: ``x(p) = Σ_v b_v X_v(p)``.
Each tangent direction of the duals is one of

* ``"material"`` — ``D/Dp``: corners move with their velocities ``V_v`` (the interior term);
* ``"eulerian"`` — ``∂/∂p`` of the seed: corners move with the normal part ``⟨V_v, n_f⟩ n_f``
  only, so points do not slide along the surface (the material slides under them instead);
* ``"t1"``, ``"t2"`` — the point slides along the face frame at fixed geometry (directional
  derivatives of the seed's §3.7, eq. 10): ``∂b_v/∂t = ⟨∇φ_v, t⟩``;
* ``"none"`` — a direction that does not move this vertex (another path vertex's ``t1``/``t2``).

The first two are *parameter* directions (lights, camera and materials move along them too);
the last two are spatial.

Shading normals are fields carried by the material: ``n(x) = normalize(Σ_v b_v n_v)``, the
corner normals ``n_v`` interpolated with the labels.  Where the scene gives their material
derivative ``ṅ_v = ∂n_v/∂p`` (:attr:`core.scene.Mesh.d_corner_normals`, exported from Blender
by central differences like the positions), the ``"material"`` tangent is ``Σ_v b_v ṅ_v``
through the normalisation, and the ``"eulerian"`` one interpolates the same ``ṅ_v`` with the
*sliding* labels: ``Σ_v (−⟨∇φ_v, v⟩) n_v + Σ_v b_v ṅ_v = D n/Dp − v·∇n``, the Eulerian
derivative of a material-carried field, so the seed's route still equals the interior term
(``D/Dp = ∂/∂p + v·∇``).  Without ``ṅ_v`` (core scenes that do not give it, flat faces), a
corner normal turns with its face's plane (see :func:`surface_vertex`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .divergence import face_frame, grad_phi
from .dual import Dual, cross, normalize, where
from .geometry import Geometry

@dataclass
class SurfaceVertex:
    x: Dual            # (M,3) position
    ng: Dual           # (M,3) geometric normal, facing the incoming ray
    ns: Dual           # (M,3) shading normal, flipped like ng
    V: Dual            # (M,3) velocity field V(x) = Σ b_v V_v (dual along t1/t2)
    gphi: np.ndarray   # (M,3,3) ∇φ_v at p0
    t1: np.ndarray     # (M,3) face frame at p0
    t2: np.ndarray
    flip: np.ndarray   # (M,1) ±1: orientation towards the viewer
    labels: Dual = None  # (M,3) barycentric labels of the material point there (textures)


def surface_vertex(geom: Geometry, prim: np.ndarray, bary: np.ndarray, incoming: np.ndarray,
                   kinds=None) -> SurfaceVertex:
    """The dual vertex of the hits ``(prim, bary)`` reached along directions ``incoming``."""
    a0, b0, c0 = geom.corners(prim)
    gphi = grad_phi(a0, b0, c0)
    nf0 = geom.face_normal[prim]
    t1, t2 = face_frame(nf0, a0, b0)
    tri = geom.triangles[prim]
    Vc = geom.velocity[tri]                                   # (M,3 corners,3)
    flip = np.where(np.sum(nf0 * incoming, axis=1) > 0, -1.0, 1.0)[:, None]
    if kinds is None:
        corners = [Dual(a0), Dual(b0), Dual(c0)]
        bd = bl = Dual(bary)
    else:
        Vx = np.einsum("mk,mkd->md", bary, Vc)
        v = Vx - np.sum(Vx * nf0, axis=1, keepdims=True) * nf0   # path velocity (eq. 7)
        tang_c, tang_b, tang_l = [], [], []
        zc, zb = np.zeros_like(Vc), np.zeros_like(bary)
        for k in kinds:
            if k == "material":
                tang_c.append(Vc); tang_b.append(zb); tang_l.append(zb)
            elif k == "eulerian":
                # the point moves with the normal part only; the material under it slides
                # by −v, so fields carried by the material (labels) change by −⟨∇φ_v, v⟩
                tang_c.append(np.sum(Vc * nf0[:, None], axis=2, keepdims=True) * nf0[:, None])
                tang_b.append(zb); tang_l.append(-np.einsum("mkd,md->mk", gphi, v))
            elif k in ("t1", "t2"):
                t = t1 if k == "t1" else t2
                g = np.einsum("mkd,md->mk", gphi, t)
                tang_c.append(zc); tang_b.append(g); tang_l.append(g)
            elif k == "none":                                 # another vertex's direction
                tang_c.append(zc); tang_b.append(zb); tang_l.append(zb)
            else:
                raise ValueError(f"unknown tangent kind {k!r}")
        tc = np.stack(tang_c)                                 # (K,M,3,3)
        corners = [Dual(c, tc[:, :, i]) for i, c in enumerate((a0, b0, c0))]
        bd = Dual(bary, np.stack(tang_b))                     # where the point is in its face
        bl = Dual(bary, np.stack(tang_l))                     # which material point is there
    a, b, c = corners
    x = a * bd[:, 0:1] + b * bd[:, 1:2] + c * bd[:, 2:3]
    nf = normalize(cross(b - a, c - a))
    if kinds is None:
        ns = Dual(geom.shading_normal(prim, bary))
    else:
        # Fallback: corner normals carried by the material (interpolated with the labels ``bl``)
        # and turned by the face's minimal rotation n_f(p0) → n_f(p), to first order
        # u ↦ u + (n_f0 × n_f) × u: that depends on the face's plane only, which moves alike
        # under V and under its normal part, so D/Dp = ∂/∂p + v·∇ holds and the seed's route
        # agrees with the material one.  Exact for flat faces; for smooth faces it leaves out the
        # twist about the face normal and the bending of a deforming surface.
        cn = geom.corner_normals[prim]                        # (M,3,3)
        n_lin = Dual(cn[:, 0]) * bl[:, 0:1] + Dual(cn[:, 1]) * bl[:, 1:2] + Dual(cn[:, 2]) * bl[:, 2:3]
        ns = normalize(n_lin + cross(cross(nf0, nf), n_lin))
        has = geom.has_dn[prim] & geom.smooth[prim]
        if has.any():
            # exported ∂n/∂p (module docstring): along "material" and "eulerian", zero along the
            # spatial directions (the geometry is fixed there; the labels move)
            dcn = np.where(has[:, None, None], geom.d_corner_normals[prim], 0.0)
            tn = np.stack([dcn if k in ("material", "eulerian") else zc for k in kinds])   # (K,M,3,3)
            n_mat = normalize(Dual(cn[:, 0], tn[:, :, 0]) * bl[:, 0:1] + Dual(cn[:, 1], tn[:, :, 1]) * bl[:, 1:2]
                              + Dual(cn[:, 2], tn[:, :, 2]) * bl[:, 2:3])
            ns = where(has[:, None], n_mat, ns)
    V = (Dual(Vc[:, 0]) * bl[:, 0:1] + Dual(Vc[:, 1]) * bl[:, 1:2] + Dual(Vc[:, 2]) * bl[:, 2:3])
    return SurfaceVertex(x, nf * flip, ns * flip, V, gphi, t1, t2, flip, bl)
