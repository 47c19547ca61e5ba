"""All meshes of a scene as one triangle soup, with the per-face quantities everything uses.

Faces are flat (DESIGN §2): the geometric normal ``n_f = (b−a)×(c−a)/|…|`` (counter-clockwise
winding) carries every geometric quantity; shading normals are for shading only.  Degenerate
triangles (area below ``1e-14·extent²``, i.e. zero to float64 rounding at the scene's scale) have
no normal and no measure: they are dropped here, counted, and reported by name.
"""
from __future__ import annotations

import numpy as np

from . import vec
from .scene import Scene


class Geometry:
    """Concatenated world-space triangles of ``scene`` (float64)."""

    def __init__(self, scene: Scene):
        verts, tris, owner, mat, vel, cn = [], [], [], [], [], []
        self.names = [m.name for m in scene.meshes]
        self.warnings = []
        base = 0
        ext2 = scene.extent ** 2
        for k, m in enumerate(scene.meshes):
            t = m.triangles.astype(np.int64)
            a, b, c = (m.vertices[t[:, i]] for i in range(3))
            area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
            keep = area2 > 2e-14 * ext2
            if not keep.all():
                self.warnings.append(f"mesh '{m.name}': {int((~keep).sum())} degenerate triangle(s) left out")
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
            else:
                n = np.repeat(fn[:, None, :], 3, axis=1)
            cn.append(n)
            base += len(m.vertices)
        self.vertices = np.concatenate(verts) if verts else np.zeros((0, 3))
        self.velocity = np.concatenate(vel) if vel else np.zeros((0, 3))
        self.triangles = np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)
        self.owner = np.concatenate(owner) if owner else np.zeros(0, np.int32)
        self.material = np.concatenate(mat) if mat else np.zeros(0, np.int32)
        self.corner_normals = np.concatenate(cn) if cn else np.zeros((0, 3, 3))
        a, b, c = self.corners()
        cr = np.cross(b - a, c - a)
        self.area = 0.5 * np.linalg.norm(cr, axis=1)
        self.face_normal = cr / np.maximum(2 * self.area[:, None], 1e-300)

    def __len__(self):
        return len(self.triangles)

    def corners(self, prim=None):
        t = self.triangles if prim is None else self.triangles[prim]
        return self.vertices[t[:, 0]], self.vertices[t[:, 1]], self.vertices[t[:, 2]]

    def barycentric(self, prim: np.ndarray, X: np.ndarray):
        """Barycentric ``(b0, b1, b2)`` of points ``X`` (on the planes of triangles ``prim``)."""
        a, b, c = self.corners(prim)
        e1, e2, w = b - a, c - a, X - a
        d11, d12, d22 = vec.dot(e1, e1), vec.dot(e1, e2), vec.dot(e2, e2)
        w1, w2 = vec.dot(w, e1), vec.dot(w, e2)
        den = d11 * d22 - d12 * d12
        b1 = (d22 * w1 - d12 * w2) / den
        b2 = (d11 * w2 - d12 * w1) / den
        return np.stack([1 - b1 - b2, b1, b2], axis=1)

    def shading_normal(self, prim: np.ndarray, bary: np.ndarray) -> np.ndarray:
        n = np.einsum("nk,nkd->nd", bary, self.corner_normals[prim])
        return n / vec.norm(n)[:, None]
