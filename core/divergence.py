"""Velocity and divergence on flat triangles, exact (seed §3, DESIGN §4).

On a flat face with vertices ``a, b, c`` (counter-clockwise, normal ``n_f``, area ``A``) the
barycentric gradients are ``∇φ_v = n_f × e_v / (2A)`` with ``e_v`` the edge opposite ``v``
(``e_a = c − b``, ``e_b = a − c``, ``e_c = b − a``).  A velocity linear in the barycentrics,
``V(x) = Σ_v φ_v(x) V_v``, then has

* path velocity (eq. 7):        ``v = (I − n_f n_fᵀ) V``;
* surface divergence (eq. 10):  ``∇·v = Σ_v ⟨V_v, ∇φ_v⟩`` — exact, frame-independent, and the
  normal part of ``V`` does not change it (``∇φ_v`` lies in the face plane);
* which is the face's relative area growth ``(dA/dp)/A`` = ``J̇``, the material Jacobian's rate.

Path divergence (eq. 13) is the sum over the path's vertices.
"""
from __future__ import annotations

import numpy as np

from . import vec


def grad_phi(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``∇φ_v`` (M, 3 corners, 3) of triangles with corners ``a, b, c`` (M,3)."""
    cr = vec.cross(b - a, c - a)
    two_area = vec.norm(cr)[:, None]
    n = cr / two_area
    out = np.empty(a.shape[:1] + (3, 3))
    out[:, 0] = vec.cross(n, c - b)
    out[:, 1] = vec.cross(n, a - c)
    out[:, 2] = vec.cross(n, b - a)
    out /= two_area[:, None]
    return out


def tangential(V: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Eq. 7: the part of ``V`` in the plane with unit normal ``n``."""
    return V - np.sum(V * n, axis=-1, keepdims=True) * n


def face_divergence(gphi: np.ndarray, Vc: np.ndarray) -> np.ndarray:
    """``∇·v = Σ_v ⟨V_v, ∇φ_v⟩`` (M,) from corner velocities ``Vc`` (M,3,3)."""
    return np.einsum("mkd,mkd->m", gphi, Vc)


def face_frame(n: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Orthonormal tangent frame ``(t1, t2)`` of a face: ``t1`` along edge ``ab``, ``t2 = n × t1``."""
    t1 = b - a
    t1 /= vec.norm(t1)[:, None]
    return t1, vec.cross(n, t1)
