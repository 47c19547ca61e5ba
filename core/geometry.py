"""All meshes of a scene as one triangle soup, with the per-face quantities everything uses.

Faces are flat (DESIGN §2): the geometric normal ``n_f = (b−a)×(c−a)/|…|`` (counter-clockwise
winding) carries every geometric quantity; shading normals are for shading only.

A triangle is **degenerate** by its own shape, wherever it is and whatever else is in the scene:
``|(b−a)×(c−a)| ≤ SLIVER · L²`` with ``L`` its longest edge, i.e. its height over the longest
edge is below ``SLIVER·L`` (zero-area triangles, repeated vertices, collinear corners, slivers).
Above that bound the float64 normal is good to ``ε₆₄/SLIVER ≈ 2e-6`` and the barycentrics
(computed by cross products, not by the normal equations whose error grows as ``1/SLIVER²``) as
well, so everything downstream is finite and accurate.  Degenerate triangles have no normal and
no measure: they are dropped here, counted, and reported by mesh name.

Per triangle it also holds what shading and the tracer need: ``smooth`` (interpolates its corner
normals), ``d_corner_normals`` (their ``∂n/∂p``; ``None`` when no mesh has them, zero on meshes
without them, where ``has_dn`` is False), and the render flags ``visible_camera``,
``casts_shadow`` and ``terminator_offset`` of its mesh.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from . import vec
from .divergence import face_frame, grad_phi
from .scene import Scene

#: degenerate when twice the area is at most this times the longest edge squared
SLIVER = 1e-10


@dataclass
class FaceTable:
    """Per-face quantities every hit needs, computed once per scene state (float64, (T,…)):

    * ``gphi`` (T,3,3): ``∇φ_v = n_f × e_v / 2A`` (:func:`core.divergence.grad_phi`), so the
      barycentrics of a point ``X`` in the face's plane are ``b_v = ⟨X − a, ∇φ_v⟩`` (``v = 1, 2``);
    * ``t1``, ``t2`` (T,3): the face frame (:func:`core.divergence.face_frame`);
    * ``ndot`` (T,3): the rate of the unit normal under the corner velocities,
      ``ṅ_f = −Σ_v ⟨n_f, V_v⟩ ∇φ_v`` (the normal turns with the plane; the same under the
      Eulerian motion, which keeps the normal part of ``V``);
    * ``rot`` (T,3): ``n_f × ṅ_f``, the face's rotation rate about its plane's tilt axes;
    * ``jdot`` (T,): ``J̇ = Σ_v ⟨V_v, ∇φ_v⟩`` (DESIGN §3-4);
    * ``plane`` (T,12): ``[a, n_f, ∇φ_1, ∇φ_2]`` packed, so a hit gathers them in one take;
    * ``slide`` (2,3,T,3): what sliding along ``t_j`` (``j`` = 0, 1 for ``t1``, ``t2``) changes,
      constant on a flat face: ``[t_j, ⟨∇φ_v, t_j⟩, (∇V) t_j]`` with ``∇V = Σ_v V_v ∇φ_vᵀ`` (the
      position's, the labels' and the velocity field's directional derivatives,
      :mod:`core.surface`), each a contiguous (T,3) table a hit's rows are taken from straight
      into its tangent.
    """

    gphi: np.ndarray
    t1: np.ndarray
    t2: np.ndarray
    ndot: np.ndarray
    rot: np.ndarray
    jdot: np.ndarray
    plane: np.ndarray
    slide: np.ndarray


class Geometry:
    """Concatenated world-space triangles of ``scene`` (float64)."""

    def __init__(self, scene: Scene):
        verts, tris, owner, mat, vel, cn, uv = [], [], [], [], [], [], []
        smooth_all, dcn, has_dn = [], [], []
        any_dn = any(m.d_corner_normals is not None for m in scene.meshes)
        self.names = [m.name for m in scene.meshes]
        self.warnings = []
        base = 0
        for k, m in enumerate(scene.meshes):
            t = m.triangles.astype(np.int64)
            a, b, c = (m.vertices[t[:, i]] for i in range(3))
            area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
            longest2 = np.maximum(np.maximum(vec.dot(b - a, b - a), vec.dot(c - b, c - b)), vec.dot(a - c, a - c))
            keep = area2 > SLIVER * longest2
            if not keep.all():
                self.warnings.append(f"mesh '{m.name}': {int((~keep).sum())} degenerate (zero-area or sliver)"
                                     " triangle(s) left out")
            t = t[keep]
            verts.append(m.vertices)
            vel.append(m.velocity)
            tris.append(t + base)
            owner.append(np.full(len(t), k, dtype=np.int32))
            mat.append(m.material[keep].astype(np.int32))
            fn = np.cross(b - a, c - a)[keep]
            fn /= np.linalg.norm(fn, axis=1, keepdims=True)
            if m.corner_normals is not None:
                n = m.corner_normals[keep].copy()
                smooth = np.ones(len(t), bool) if m.smooth is None else m.smooth[keep]
                n[~smooth] = fn[~smooth, None, :]
                ln = np.linalg.norm(n, axis=2, keepdims=True)
                bad = ln[..., 0] < 1e-12
                n = np.where(bad[..., None], fn[:, None, :], n / np.maximum(ln, 1e-300))
                good = ~bad.any(axis=1)          # a corner replaced by the face normal has no ∂n/∂p
            else:
                n = np.repeat(fn[:, None, :], 3, axis=1)
                smooth = good = np.zeros(len(t), bool)
            cn.append(n)
            smooth_all.append(smooth)
            if any_dn:
                d = m.d_corner_normals
                dcn.append(np.zeros((len(t), 3, 3)) if d is None else d[keep])
                has_dn.append(good & (d is not None))
            uv.append(m.uv[keep] if m.uv is not None else np.zeros((len(t), 3, 2)))
            base += len(m.vertices)
        self.vertices = np.concatenate(verts) if verts else np.zeros((0, 3))
        self.velocity = np.concatenate(vel) if vel else np.zeros((0, 3))
        self.triangles = np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)
        self.owner = np.concatenate(owner) if owner else np.zeros(0, np.int32)
        self.material = np.concatenate(mat) if mat else np.zeros(0, np.int32)
        self.corner_normals = np.concatenate(cn) if cn else np.zeros((0, 3, 3))
        self.smooth = np.concatenate(smooth_all) if smooth_all else np.zeros(0, bool)
        self.d_corner_normals = np.concatenate(dcn) if any_dn else None
        self.has_dn = np.concatenate(has_dn) if any_dn else np.zeros(len(self.triangles), bool)

        def per_face(attr, dtype):
            return np.array([getattr(m, attr) for m in scene.meshes] + [0], dtype)[self.owner]
        self.visible_camera = per_face("visible_camera", bool)
        self.casts_shadow = per_face("visible_shadow", bool)
        self.terminator_offset = per_face("terminator_offset", np.float64)
        self.uv = np.concatenate(uv) if uv else np.zeros((0, 3, 2))   # per-corner UVs (0 without)
        self.has_uv = np.concatenate([np.full(len(t), m.uv is not None) for t, m in zip(tris, scene.meshes)]) \
            if tris else np.zeros(0, bool)
        self.any_smooth = bool(self.smooth.any())
        a, b, c = self.corners()
        cr = np.cross(b - a, c - a)
        self.area = 0.5 * np.linalg.norm(cr, axis=1)
        self.face_normal = cr / np.maximum(2 * self.area[:, None], 1e-300)

    def __len__(self):
        return len(self.triangles)

    def corners(self, prim=None):
        t = self.triangles if prim is None else np.take(self.triangles, prim, axis=0)
        X = np.take(self.vertices, t, axis=0)
        return X[:, 0], X[:, 1], X[:, 2]

    @functools.cached_property
    def faces(self) -> FaceTable:
        """The :class:`FaceTable` of the triangles (built on first use)."""
        a, b, c = self.corners()
        gphi = grad_phi(a, b, c) if len(self) else np.zeros((0, 3, 3))
        t1, t2 = face_frame(self.face_normal, a, b) if len(self) else (np.zeros((0, 3)),) * 2
        Vc = np.take(self.velocity, self.triangles, axis=0)
        vn = np.einsum("tkd,td->tk", Vc, self.face_normal)
        ndot = -np.einsum("tk,tkd->td", vn, gphi)
        plane = np.concatenate([a, self.face_normal, gphi[:, 1], gphi[:, 2]], axis=1)
        g1, g2 = np.einsum("tkd,td->tk", gphi, t1), np.einsum("tkd,td->tk", gphi, t2)
        slide = np.stack([np.stack([t, g, np.einsum("tk,tkd->td", g, Vc)]) for t, g in ((t1, g1), (t2, g2))])
        return FaceTable(gphi, t1, t2, ndot, vec.cross(self.face_normal, ndot),
                         np.einsum("tkd,tkd->t", gphi, Vc), plane, slide)

    def barycentric(self, prim: np.ndarray, X: np.ndarray, plane: np.ndarray = None):
        """Barycentric ``(b0, b1, b2)`` of points ``X`` (projected on the planes of triangles
        ``prim``): ``b_v = ⟨X − a, ∇φ_v⟩`` for ``v = 1, 2`` (:class:`FaceTable`; ``∇φ_v`` lies in
        the plane, so the part of ``X − a`` along ``n_f`` drops out).  ``plane``: the rows
        ``faces.plane[prim]`` when the caller has them."""
        P = np.take(self.faces.plane, prim, axis=0) if plane is None else plane
        w = X - P[:, 0:3]
        out = np.empty((len(X), 3))
        out[:, 1] = vec.dot(w, P[:, 6:9])
        out[:, 2] = vec.dot(w, P[:, 9:12])
        np.subtract(1.0, out[:, 1], out=out[:, 0])
        out[:, 0] -= out[:, 2]
        return out

    def shading_normal(self, prim: np.ndarray, bary: np.ndarray) -> np.ndarray:
        """The interpolated corner normals, normalised; on flat triangles (all corners the face
        normal) that is the face normal, taken as it is."""
        if not self.any_smooth:
            return np.take(self.face_normal, prim, axis=0)
        n = np.einsum("nk,nkd->nd", bary, np.take(self.corner_normals, prim, axis=0))
        n /= vec.norm(n)[:, None]
        return n
