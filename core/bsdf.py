"""BSDFs as weighted sums of lobes, written once on dual numbers (DESIGN §2-3).

A :class:`Closures` is the scattering function of a batch of shading points — what Cycles calls
the closures of a shader: lobes ``l`` with per-point weights ``W_l`` (RGB, dual), so

    f(ω_o, ω_i) ⟨n_s, ω_i⟩⁺ = Σ_l W_l · c_l(ω_o, ω_i)

with ``c_l`` the lobe's cosine-weighted value.  Everything the integrator needs:

* :meth:`Closures.eval_cos` — ``f·cos`` towards ``ω_i`` on duals (next-event estimation and the
  material-form throughput of a bounce, :mod:`core.paths`);
* :meth:`Closures.sample` / :meth:`Closures.pdf` — values at ``p0`` only: the sample and its
  density are fixed, only the integrand moves (DESIGN §3).  A lobe is chosen with probability
  proportional to the luminance of its weight, then sampled; ``pdf = Σ_l P_l pdf_l``.

Surfaces are two-sided (as Cycles renders them): the normals arrive flipped towards ``ω_o``, and
a reflection lobe is zero where ``ω_i`` is below the geometric or the shading surface.

Lobes today: :class:`Diffuse` (Lambert, ``1/π``).
"""
from __future__ import annotations

import numpy as np

from . import vec
from .dual import Dual, dot, positive_part, where

INV_PI = 1.0 / np.pi
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


def cosine_directions(ns: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Directions about unit normals ``ns`` with density ``cos θ / π`` from uniforms ``u`` (M,2)."""
    r = np.sqrt(u[:, 0])
    phi = 2 * np.pi * u[:, 1]
    a = np.where(np.abs(ns[:, 0:1]) > 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    t1 = np.cross(ns, a)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(ns, t1)
    z = np.sqrt(np.maximum(0.0, 1.0 - u[:, 0]))
    return (r * np.cos(phi))[:, None] * t1 + (r * np.sin(phi))[:, None] * t2 + z[:, None] * ns


class Diffuse:
    """Lambertian lobe: ``c(ω_o, ω_i) = ⟨n_s, ω_i⟩⁺ / π`` (Cycles' diffuse ``ρ/π``), sampled by
    the cosine about ``n_s``."""

    @staticmethod
    def eval_cos(cl: "Closures", wi: Dual) -> Dual:
        return positive_part(dot(cl.ns, wi)) * INV_PI

    @staticmethod
    def sample(cl: "Closures", u: np.ndarray):
        wi = cosine_directions(cl.ns.v, u)
        return wi, Diffuse.pdf(cl, wi)

    @staticmethod
    def pdf(cl: "Closures", wi: np.ndarray) -> np.ndarray:
        return np.maximum(vec.dot(cl.ns.v, wi), 0.0) * INV_PI


class Closures:
    """The BSDF of ``M`` shading points: ``lobes`` ``[(lobe, W (M,3) dual), …]``, the oriented
    normals ``ns``, ``ng`` (dual, (M,3)) and the outgoing direction ``wo`` (dual or None)."""

    def __init__(self, ns: Dual, ng: Dual, wo, lobes):
        self.ns, self.ng, self.wo, self.lobes = ns, ng, wo, list(lobes)

    def __len__(self):
        return len(self.ns)

    def take(self, idx) -> "Closures":
        """The closures of the points ``idx``."""
        return Closures(self.ns[idx], self.ng[idx], None if self.wo is None else self.wo[idx],
                        [(lobe, W[idx]) for lobe, W in self.lobes])

    @property
    def reflective(self) -> np.ndarray:
        """(M,) True where some lobe has a non-zero weight (a path can continue)."""
        out = np.zeros(len(self), bool)
        for _, W in self.lobes:
            out |= np.any(W.v > 0, axis=1)
        return out

    def eval_cos(self, wi: Dual, geometric: bool = True) -> Dual:
        """``f(ω_o, ω_i) ⟨n_s, ω_i⟩⁺`` (M,3) on duals; 0 where ``ω_i`` is below the geometric
        surface (reflection only) unless ``geometric`` is False (next-event samples, whose
        shadow rays decided that already: :meth:`core.lights.LightSet.sample`)."""
        total = None
        for lobe, W in self.lobes:
            c = W * lobe.eval_cos(self, wi).col()
            total = c if total is None else total + c
        if total is None:
            return Dual(np.zeros((len(self), 3)))
        if not geometric:
            return total
        above = vec.dot(self.ng.v, np.broadcast_to(wi.v if isinstance(wi, Dual) else wi, self.ng.v.shape)) > 0
        return where(above[:, None], total, 0.0)

    def _choice(self) -> np.ndarray:
        """(M, L) probability of choosing each lobe: by the luminance of its weight."""
        w = np.stack([np.maximum(W.v, 0) @ LUMINANCE for _, W in self.lobes], axis=1) if self.lobes \
            else np.zeros((len(self), 0))
        s = w.sum(axis=1, keepdims=True)
        return np.divide(w, s, out=np.zeros_like(w), where=s > 0)

    def sample(self, u: np.ndarray):
        """Directions ``ω_i`` (M,3) and their density ``pdf`` (M,) in solid angle, values at
        ``p0``, from uniforms ``u`` (M,3) (``u[:, 2]`` picks the lobe); ``pdf = 0``: no sample."""
        M = len(self)
        P = self._choice()
        wi = np.zeros((M, 3))
        if not self.lobes:
            return wi, np.zeros(M)
        pick = (u[:, 2:3] >= np.cumsum(P, axis=1)).sum(axis=1)
        pick = np.minimum(pick, len(self.lobes) - 1)
        for k, (lobe, _) in enumerate(self.lobes):
            sel = np.flatnonzero(pick == k)
            if len(sel):
                wi[sel], _ = lobe.sample(self.take(sel), u[sel, :2])
        pdf = self.pdf(wi, P)
        ok = (pdf > 0) & (vec.dot(self.ng.v, wi) > 0) & (P.sum(axis=1) > 0)
        return wi, np.where(ok, pdf, 0.0)

    def pdf(self, wi: np.ndarray, P=None) -> np.ndarray:
        """``Σ_l P_l pdf_l(ω_i)`` (M,), values at ``p0`` (for MIS and the bounce measure)."""
        P = self._choice() if P is None else P
        out = np.zeros(len(self))
        for k, (lobe, _) in enumerate(self.lobes):
            out += P[:, k] * lobe.pdf(self, wi)
        return out
