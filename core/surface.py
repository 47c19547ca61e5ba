"""Path vertices on the mesh as dual numbers (DESIGN §3-4).

A material point is fixed by its triangle and barycentrics ``b``: ``x(p) = Σ_v b_v X_v(p)``.
Each tangent direction of the duals is one of

* ``"material"`` — ``D/Dp``: corners move with their velocities ``V_v`` (the interior term);
* ``"eulerian"`` — ``∂/∂p`` of the seed: corners move with the normal part ``⟨V_v, n_f⟩ n_f``
  only, so points do not slide along the surface (the material slides under them instead);
* ``"t1"``, ``"t2"`` — the point slides along the face frame at fixed geometry (directional
  derivatives of the seed's §3.7, eq. 10): ``∂b_v/∂t = ⟨∇φ_v, t⟩``;
* ``"velocity"`` — the point slides along its own path velocity ``v = V − ⟨V, n_f⟩ n_f``
  (eq. 7) at fixed geometry: ``Σ_j ⟨V, t_j⟩`` times the ``t_j`` slides (the seed's route gives
  every path vertex this one direction, :mod:`core.pathwarp`);
* ``"none"`` — a direction that does not move this vertex (another path vertex's ``t1``/``t2``).

The first two are *parameter* directions (lights, camera and materials move along them too);
the others are spatial.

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

import numpy as np

from . import vec
from .dual import Dual, normalize, where
from .geometry import Geometry

class SurfaceVertex:
    """A batch of path vertices on duals.

    ``x`` (M,3) position, ``ng`` geometric normal facing the incoming ray, ``ns`` shading normal
    flipped like ``ng``, ``V`` the velocity field ``Σ b_v V_v`` (dual along t1/t2), ``gphi``
    (M,3,3) ``∇φ_v`` at p0, ``t1``, ``t2`` (M,3) the face frame at p0, ``flip`` (M,1) ±1 the
    orientation towards the viewer, ``labels`` (M,3) the barycentric labels of the material
    point there (textures).  ``gphi``, ``t1`` and ``t2`` may be given as None with the
    ``faces`` table and ``prim``: they are then gathered on first use (most passes never read
    them)."""

    __slots__ = ("x", "ng", "ns", "V", "_gphi", "_t1", "_t2", "flip", "labels", "_faces", "_prim")

    def __init__(self, x, ng, ns, V, gphi, t1, t2, flip, labels=None, faces=None, prim=None):
        self.x, self.ng, self.ns, self.V, self.flip, self.labels = x, ng, ns, V, flip, labels
        self._gphi, self._t1, self._t2, self._faces, self._prim = gphi, t1, t2, faces, prim

    def _lazy(self, name, table):
        if getattr(self, name) is None and self._faces is not None:
            setattr(self, name, np.take(getattr(self._faces, table), self._prim, axis=0))
        return getattr(self, name)

    @property
    def gphi(self):
        return self._lazy("_gphi", "gphi")

    @property
    def t1(self):
        return self._lazy("_t1", "t1")

    @property
    def t2(self):
        return self._lazy("_t2", "t2")


def surface_vertex(geom: Geometry, prim: np.ndarray, bary: np.ndarray, incoming: np.ndarray,
                   kinds=None, x: np.ndarray = None) -> SurfaceVertex:
    """The dual vertex of the hits ``(prim, bary)`` reached along directions ``incoming``, at
    ``x = Σ_v b_v X_v`` (or the caller's ``x``: the hit point ``bary`` was computed from).

    The tangents are written out per kind from the per-face quantities of
    :class:`core.geometry.FaceTable` (built once per scene state), with ``V_x = Σ_v b_v V_v``
    the velocity at the point and ``v`` its tangential part (eq. 7):

    * position: ``V_x`` (material), ``⟨V_x, n_f⟩ n_f`` (Eulerian), ``t`` (sliding along
      ``t = t1, t2``: ``Σ_v X_v ⟨∇φ_v, t⟩ = t`` in the plane; ``t = v`` for ``"velocity"``),
      0 (none);
    * face normal: ``ṅ_f`` along both parameter kinds (the corners' normal motion is the same),
      0 along the spatial ones;
    * labels: ``−⟨∇φ_v, v⟩`` (Eulerian), ``⟨∇φ_v, t⟩`` (sliding, ``t = v`` too), 0 otherwise; the velocity
      field ``V = Σ_v b_v V_v`` and the interpolated corner normals follow the labels;
    * shading normal: corner normals carried by the material and turned with the face's plane
      (module docstring): ``normalize(n_lin)`` with ``ṅ_lin = Σ_v ḃ_v n_v + (n_f × ṅ_f) × n_lin``
      along the parameter kinds, or the exported ``∂n/∂p`` where the mesh has it.  On a flat
      face ``n_lin = n_f`` and this is ``ṅ_f`` (``ṅ_f ⊥ n_f``): flat faces share the face
      normal's dual.
    """
    M = len(prim)
    tri = np.take(geom.triangles, prim, axis=0)
    Vc = np.take(geom.velocity, tri, axis=0)                  # (M,3 corners,3)
    ft = geom.faces
    nf0 = np.take(geom.face_normal, prim, axis=0)
    flip = np.where(vec.dot(nf0, incoming) > 0, -1.0, 1.0)[:, None]
    if x is None:
        x = np.einsum("mk,mkd->md", bary, np.take(geom.vertices, tri, axis=0))
    Vx = np.einsum("mk,mkd->md", bary, Vc)
    if kinds is None:
        ns = geom.shading_normal(prim, bary)
        return SurfaceVertex(Dual(x), Dual(nf0 * flip), Dual(ns * flip), Dual(Vx), None, None, None, flip, Dual(bary),
                             ft, prim)
    K = len(kinds)
    dx = np.zeros((K, M, 3))
    dn = np.zeros((K, M, 3))
    # the labels and the velocity field move only along the Eulerian and the sliding kinds
    slides = any(k not in ("material", "none") for k in kinds)
    dl = np.zeros((K, M, 3)) if slides else None
    dV = np.zeros((K, M, 3)) if slides else None
    param_k = []
    ndot = gphi = None
    for k, kind in enumerate(kinds):
        if kind in ("material", "eulerian"):
            param_k.append(k)
            if ndot is None:
                ndot = np.take(ft.ndot, prim, axis=0)
                ndot *= flip                                  # oriented like ng (below)
            dn[k] = ndot
            if kind == "material":
                dx[k] = Vx
            else:
                # the point moves with the normal part only; the material under it slides
                # by −v, so fields carried by the material (labels) change by −⟨∇φ_v, v⟩
                vn = vec.dot(Vx, nf0)
                np.multiply(vn[:, None], nf0, out=dx[k])
                v = Vx - dx[k]
                if gphi is None:
                    gphi = np.take(ft.gphi, prim, axis=0)
                np.negative(np.einsum("mkd,md->mk", gphi, v), out=dl[k])
                dV[k] = np.einsum("mk,mkd->md", dl[k], Vc)
        elif kind == "velocity":
            # the Eulerian kind's slide of the material under the point, the other way round
            vn = vec.dot(Vx, nf0)
            np.subtract(Vx, vec.scale(nf0, vn), out=dx[k])
            if gphi is None:
                gphi = np.take(ft.gphi, prim, axis=0)
            np.einsum("mkd,md->mk", gphi, dx[k], out=dl[k])
            dV[k] = np.einsum("mk,mkd->md", dl[k], Vc)
        elif kind in ("t1", "t2"):
            table = ft.slide[0 if kind == "t1" else 1]
            for q, out in enumerate((dx, dl, dV)):
                np.take(table[q], prim, axis=0, out=out[k], mode="clip")   # prim is valid: no check
        elif kind != "none":                                  # "none": another vertex's direction
            raise ValueError(f"unknown tangent kind {kind!r}")
    bl = Dual(bary, dl)
    V = Dual(Vx, dV)
    ng = Dual(nf0 * flip, dn)
    smooth = np.take(geom.smooth, prim)
    if not smooth.any():
        ns = ng
    else:
        ns = _shading_normal(geom, prim, bary, dl, smooth, nf0, param_k, kinds) * flip
        ns = where(smooth[:, None], ns, ng)
    return SurfaceVertex(Dual(x, dx), ng, ns, V, gphi, None, None, flip, bl, ft, prim)


def _shading_normal(geom, prim, bary, dl, smooth, nf0, param_k, kinds) -> Dual:
    """The shading normal's dual (not yet flipped) at every point (used where ``smooth``)."""
    cn = np.take(geom.corner_normals, prim, axis=0)           # (M,3,3)
    n_lin = np.einsum("mk,mkd->md", bary, cn)
    dlin = np.zeros((len(kinds),) + n_lin.shape) if dl is None else np.matmul(dl[:, :, None, :], cn)[:, :, 0]
    if param_k:
        # Fallback: corner normals carried by the material (interpolated with the labels) and
        # turned by the face's minimal rotation n_f(p0) → n_f(p), to first order
        # u ↦ u + (n_f0 × n_f) × u: that depends on the face's plane only, which moves alike
        # under V and under its normal part, so D/Dp = ∂/∂p + v·∇ holds and the seed's route
        # agrees with the material one.  Exact for flat faces; for smooth faces it leaves out the
        # twist about the face normal and the bending of a deforming surface.
        turn = vec.cross(np.take(geom.faces.rot, prim, axis=0), n_lin)
        for k in param_k:
            dlin[k] += turn
    ns = normalize(Dual(n_lin, dlin))
    has = np.take(geom.has_dn, prim) & smooth
    if param_k and has.any():
        # exported ∂n/∂p (module docstring): along "material" and "eulerian", zero along the
        # spatial directions (the geometry is fixed there; the labels move)
        dcn = np.where(has[:, None, None], np.take(geom.d_corner_normals, prim, axis=0), 0.0)
        dmat = np.zeros((len(kinds),) + n_lin.shape) if dl is None else np.matmul(dl[:, :, None, :], cn)[:, :, 0]
        dn_p = np.einsum("mk,mkd->md", bary, dcn)
        for k in param_k:
            dmat[k] += dn_p
        ns = where(has[:, None], normalize(Dual(n_lin, dmat)), ns)
    return ns
