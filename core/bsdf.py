"""BSDFs as weighted sums of lobes, written once on dual numbers (DESIGN §2-3).

A :class:`Closures` is the scattering function of a batch of shading points — what Cycles calls
the closures of a shader: lobes ``l`` with per-point weights ``W_l`` (RGB, dual), so

    f(ω_o, ω_i) ⟨n_s, ω_i⟩⁺ = Σ_l W_l · c_l(ω_o, ω_i)

with ``c_l`` the lobe's cosine-weighted value (scalar or RGB).  A lobe holds its own per-point
parameters (roughness, Fresnel, …) and may cover only some of the batch's points (``idx``):
a batch that mixes materials evaluates each lobe on the points that have it, vectorised.
Everything the integrator needs:

* :meth:`Closures.eval_cos` — ``f·cos`` towards ``ω_i`` on duals (next-event estimation and the
  material-form throughput of a bounce, :mod:`core.paths`);
* :meth:`Closures.sample` / :meth:`Closures.pdf` — values at ``p0`` only: the sample and its
  density are fixed, only the integrand moves (DESIGN §3).  A lobe is chosen with probability
  proportional to its sampling weight (the mean of its weight times its albedo estimate, as
  Cycles' ``sample_weight``), then sampled; ``pdf = Σ_l P_l pdf_l`` (one-sample MIS over lobes).

Surfaces are two-sided (as Cycles renders them): the normals arrive flipped towards ``ω_o``, and
a reflection lobe is zero where ``ω_i`` is below the geometric or the shading surface.

Lobes (Cycles 5.0 closures, ``ω_o`` towards the viewer, ``ω_i`` towards the light):

* :class:`Lambert` — ``⟨n, ω_i⟩⁺/π``, cosine sampled (Diffuse BSDF, Principled diffuse);
* :class:`OrenNayar` — Fujii's improved Oren–Nayar with the energy-preserving multiple-scattering
  term of OpenPBR (Cycles' Diffuse BSDF with roughness ``σ > 0``), cosine sampled;
* :class:`Microfacet` — GGX (visible-normal sampling), Beckmann (``D cos θ_h`` sampling) or
  Ashikhmin–Shirley, each with a Fresnel factor: none (Glossy BSDF), the Principled BSDF's
  dielectric remapped to ``[F0·tint, 1]``, or the F82-tint conductor (metallic); energy
  compensation enters through the weight (:func:`core.microfacet.energy_factor`).

``Diffuse`` is the all-points Lambert lobe (``Closures(ns, ng, wo, [(Diffuse, W)])``).
"""
from __future__ import annotations

import copy

import numpy as np

from . import microfacet as mf
from . import vec
from .dual import _is_identity, Dual, arccos, dot, exp, lift, log, maximum, normalize, positive_part, sqrt, where

INV_PI = 1.0 / np.pi
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


def tangent_frame(n: np.ndarray):
    """Unit tangents ``(t1, t2)`` (M,3) completing unit normals ``n`` to a right-handed frame."""
    a = np.where(np.abs(n[:, 0:1]) > 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(n, t1)


def cosine_directions(ns: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Directions about unit normals ``ns`` with density ``cos θ / π`` from uniforms ``u`` (M,2)."""
    r = np.sqrt(u[:, 0])
    phi = 2 * np.pi * u[:, 1]
    t1, t2 = tangent_frame(ns)
    z = np.sqrt(np.maximum(0.0, 1.0 - u[:, 0]))
    return (r * np.cos(phi))[:, None] * t1 + (r * np.sin(phi))[:, None] * t2 + z[:, None] * ns


class Lobe:
    """A lobe over some points of a batch: ``idx`` (positions in the :class:`Closures`) or None
    (all of them).  Per-point parameters are the attributes named in ``fields`` (rows aligned
    with ``idx``).  ``sample_albedo`` (values, per point or scalar) estimates the lobe's albedo
    for the lobe choice.  Subclasses define ``eval_cos(ns, wo, wi) -> Dual`` (on duals),
    ``sample(ns, wo, u) -> wi`` and ``pdf(ns, wo, wi)`` (values at ``p0``)."""

    fields: tuple = ()
    needs_wo = False
    idx = None
    sample_albedo = 1.0

    def take(self, j) -> "Lobe":
        """The lobe at its own points ``j`` (its ``idx`` reset to all)."""
        out = copy.copy(self)
        for f in self.fields + ("sample_albedo",):
            v = getattr(self, f)
            if isinstance(v, (Dual, np.ndarray)) and np.ndim(v.v if isinstance(v, Dual) else v):
                setattr(out, f, v[j])
        out.idx = None
        return out

    def at(self, idx) -> "Lobe":
        out = copy.copy(self)
        out.idx = None if idx is None else np.asarray(idx)
        return out


class Lambert(Lobe):
    """``c = ⟨n_s, ω_i⟩⁺ / π`` (Cycles' diffuse ``ρ/π``), sampled by the cosine about ``n_s``."""

    def eval_cos(self, ns, wo, wi):
        return positive_part(dot(ns, wi)) * INV_PI

    def sample(self, ns, wo, u):
        return cosine_directions(ns, u)

    def pdf(self, ns, wo, wi):
        return np.maximum(vec.dot(ns, wi), 0.0) * INV_PI


Diffuse = Lambert()


def _oren_nayar_G(c: Dual) -> Dual:
    """Fujii's ``G(cos θ) = sin θ (θ − 2/3 − sin θ cos θ) + 2/3 tan θ (1 − sin³θ)``; its Taylor
    expansion at grazing angles (Cycles: below 1e-6)."""
    small = c.v < 1e-6
    cs = where(small, 0.5, c)
    s = sqrt(1.0 - cs * cs)
    th = arccos(cs)
    g = s * (th - 2.0 / 3.0 - s * cs) + (2.0 / 3.0) * (s / cs) * (1.0 - s * s * s)
    return where(small, (np.pi / 2 - 2.0 / 3.0) - c, g)


class OrenNayar(Lobe):
    """Cycles' Oren–Nayar (``bsdf_oren_nayar.h``) for roughness ``σ`` (M,) and colour ``ρ``
    (M,3; its clamp to [0, 1] sets the multiple-scattering term)::

        a = 1/(π + σ(π/2 − 2/3)),  b = σ a,  t = ⟨ω_i, ω_o⟩ − μ_i μ_o  (÷ max(μ_i, μ_o) if > 0)
        c = μ_i (a + b t + E_ms (1 − E(μ_o)) (1 − E(μ_i))),   E(μ) = aπ + b G(μ),
        E_ms = ρ² E_avg / (π (1 − E_avg) (1 − ρ (1 − E_avg))),   E_avg = aπ + (2π − 5.6) b / 3.

    Points with ``σ < 1e-5`` are Lambertian (Cycles switches there)."""

    fields = ("a", "b", "Ems", "lambert")
    needs_wo = True

    def __init__(self, sigma, albedo):
        sigma = lift(sigma)
        lam = sigma.v < 1e-5
        s = where(lam, 0.0, where(sigma.v > 1, 1.0, sigma))
        self.lambert = lam
        self.a = 1.0 / (np.pi + s * (np.pi / 2 - 2.0 / 3.0))
        self.b = s * self.a
        Eavg = self.a * np.pi + ((2 * np.pi - 5.6) / 3.0) * self.b
        Eavg = where(lam, 0.5, Eavg)                 # any value: unused where Lambertian
        rho = lift(albedo)
        rho = where(rho.v < 0, 0.0, where(rho.v > 1, 1.0, rho))
        k = (Eavg / (1.0 - Eavg)).col()
        self.Ems = where(lam[:, None], 0.0, INV_PI * rho * rho * k / (1.0 - rho * (1.0 - Eavg).col()))

    def eval_cos(self, ns, wo, wi):
        nl = positive_part(dot(ns, wi))
        nv = positive_part(dot(ns, wo))
        t = dot(wi, wo) - nl * nv
        t = where(t.v > 0, t / (maximum(nl, nv) + 1e-300), t)
        El = self.a * np.pi + self.b * _oren_nayar_G(nl)
        Ev = self.a * np.pi + self.b * _oren_nayar_G(nv)
        single = self.a + self.b * t
        c = nl.col() * (single.col() + self.Ems * ((1.0 - Ev) * (1.0 - El)).col())
        return where(self.lambert[:, None], (nl * INV_PI).col() * np.ones(3), c)

    def sample(self, ns, wo, u):
        return cosine_directions(ns, u)

    def pdf(self, ns, wo, wi):
        return np.maximum(vec.dot(ns, wi), 0.0) * INV_PI


class Microfacet(Lobe):
    """A reflection microfacet lobe: distribution ``dist`` (``GGX``, ``BECKMANN``,
    ``ASHIKHMIN_SHIRLEY``) of roughness ``alpha`` (M,) (= roughness²) and a Fresnel factor

    * ``None`` — 1 (Glossy BSDF: the colour is in the weight);
    * ``"dielectric"`` — ``F0t + (1 − F0t) s``, ``s = clamp((F(⟨h, ω_o⟩, η) − F0(η)) / (1 − F0(η)),
      0, 1)`` with ``f0`` = ``F0t`` (M,3) and ``eta`` (M,) (Principled specular);
    * ``"f82"`` — the F82-tint conductor with ``f0`` (M,3) and ``B`` (M,3) (metallic).

    GGX and Beckmann: ``c = F D G2 / (4 ⟨n, ω_o⟩)``; Ashikhmin–Shirley (Cycles' variant):
    ``c = ⟨n, ω_i⟩ (e+1)/(8π) ⟨n, h⟩^e / (⟨h, ω_o⟩ max(⟨n, ω_o⟩, ⟨n, ω_i⟩))``, ``e = 2/α² − 2``.
    """

    fields = ("alpha", "f0", "eta", "B")
    needs_wo = True

    def __init__(self, dist, alpha, fresnel=None, f0=None, eta=None, B=None, sample_albedo=1.0):
        if dist not in ("GGX", "BECKMANN", "ASHIKHMIN_SHIRLEY"):
            raise ValueError(f"unknown microfacet distribution {dist!r}")
        self.dist, self.fresnel = dist, fresnel
        self.alpha = lift(alpha)
        self.f0, self.eta, self.B = f0, eta, B
        self.sample_albedo = sample_albedo

    # ------------------------------------------------------------ on duals
    def _F(self, c):
        if self.fresnel == "dielectric":
            F0r = mf.F0_from_ior(self.eta)
            s = (mf.fresnel_dielectric(c, self.eta) - F0r) / (1.0 - F0r)
            s = where(s.v < 0, 0.0, where(s.v > 1, 1.0, s))
            return self.f0 + (1.0 - self.f0) * s.col()
        if self.fresnel == "f82":
            return mf.f82(c, self.f0, self.B)
        return None

    def eval_cos(self, ns, wo, wi):
        cv, cl = dot(ns, wo), dot(ns, wi)
        h = normalize(wo + wi)
        cvh = dot(h, wo)
        ok = (cv.v > 0) & (cl.v > 0) & (cvh.v > 0)
        cv, cl, cvh = where(ok, cv, 1.0), where(ok, cl, 1.0), where(ok, cvh, 1.0)
        ch = where(ok, dot(ns, h), 1.0)
        a2 = self.alpha * self.alpha
        if self.dist == "ASHIKHMIN_SHIRLEY":
            e = 2.0 / a2 - 2.0
            lobe = exp(e * log(maximum(ch, 1e-6)))
            c = cl * ((e + 1.0) * (1.0 / (8 * np.pi))) * lobe / (cvh * maximum(cv, cl))
        else:
            D, lam = (mf.ggx_D, mf.ggx_lambda) if self.dist == "GGX" else (mf.beckmann_D, mf.beckmann_lambda)
            c = D(a2, ch) / (4.0 * cv * (1.0 + lam(a2, cv) + lam(a2, cl)))
        F = self._F(cvh)
        c = c if F is None else F * c.col()
        return where(ok if F is None else ok[:, None], c, 0.0)

    # ------------------------------------------------------------ values at p0
    def _h_pdf(self, ns, wo, h):
        """Density of the half vector ``h`` (per solid angle of ``h``)."""
        a = self.alpha.v
        a2 = a * a
        ch = np.clip(vec.dot(ns, h), 0.0, 1.0)
        if self.dist == "GGX":
            cv = np.maximum(vec.dot(ns, wo), 1e-150)      # c² stays a normal float in Λ
            G1 = 1.0 / (1.0 + mf.ggx_lambda(a2, cv).v)
            return G1 * mf.ggx_D(a2, ch).v * np.maximum(vec.dot(wo, h), 0.0) / cv
        if self.dist == "BECKMANN":
            return mf.beckmann_D(a2, ch).v * ch
        e = 2.0 / a2 - 2.0
        return (e + 1.0) / (2 * np.pi) * np.power(np.maximum(ch, 1e-300), e)

    def sample(self, ns, wo, u):
        t1, t2 = tangent_frame(ns)
        a = self.alpha.v
        if self.dist == "GGX":
            v = np.column_stack([vec.dot(wo, t1), vec.dot(wo, t2), vec.dot(wo, ns)])
            hl = mf.sample_ggx_vndf(v, a, u)
        else:
            if self.dist == "BECKMANN":
                tan2 = -(a * a) * np.log1p(-np.minimum(u[:, 0], 1 - 1e-16))
                ct = 1.0 / np.sqrt(1.0 + tan2)
            else:
                e = 2.0 / (a * a) - 2.0
                ct = np.power(u[:, 0], 1.0 / (e + 1.0))
            st = np.sqrt(np.maximum(1.0 - ct * ct, 0.0))
            phi = 2 * np.pi * u[:, 1]
            hl = np.column_stack([st * np.cos(phi), st * np.sin(phi), ct])
        h = hl[:, 0:1] * t1 + hl[:, 1:2] * t2 + hl[:, 2:3] * ns
        return 2.0 * vec.dot(wo, h)[:, None] * h - wo

    def pdf(self, ns, wo, wi):
        h = wo + wi
        ln = np.linalg.norm(h, axis=1)
        h = h / np.maximum(ln, 1e-300)[:, None]
        vh = vec.dot(wo, h)
        ok = (vec.dot(ns, wo) > 0) & (vec.dot(ns, wi) > 0) & (vh > 0) & (ln > 0)
        p = self._h_pdf(ns, wo, h) / (4.0 * np.where(ok, vh, 1.0))
        return np.where(ok, p, 0.0)


class Closures:
    """The BSDF of ``M`` shading points: ``lobes`` ``[(lobe, W), …]`` (``W`` (n,3) dual, rows
    aligned with the lobe's points ``lobe.idx``, all ``M`` points when ``idx`` is None), the
    oriented normals ``ns``, ``ng`` (dual, (M,3)) and the outgoing direction ``wo`` (dual or
    None: only lobes that do not need it)."""

    def __init__(self, ns: Dual, ng: Dual, wo, lobes):
        self.ns, self.ng, self.wo, self.lobes = ns, ng, wo, list(lobes)
        self._P = None                            # the lobe choice, made once (closures are not mutated)
        for lobe, _ in self.lobes:
            if lobe.needs_wo and wo is None:
                raise ValueError(f"{type(lobe).__name__} lobe needs the outgoing direction ω_o")

    def __len__(self):
        return len(self.ns)

    def take(self, idx) -> "Closures":
        """The closures of the points ``idx`` (integer positions, repeats allowed)."""
        idx = np.asarray(idx)
        if idx.dtype == bool:
            idx = np.flatnonzero(idx)
        if _is_identity(idx, len(self)):
            return self                           # every point in order (closures are not mutated)
        lobes = []
        for lobe, W in self.lobes:
            if lobe.idx is None:
                lobes.append((lobe.take(idx), W[idx]))
                continue
            inv = np.full(len(self), -1)
            inv[lobe.idx] = np.arange(len(lobe.idx))
            j = inv[idx]
            keep = np.flatnonzero(j >= 0)
            if len(keep):
                lobes.append((lobe.take(j[keep]).at(keep), W[j[keep]]))
        return Closures(self.ns[idx], self.ng[idx], None if self.wo is None else self.wo[idx], lobes)

    @property
    def reflective(self) -> np.ndarray:
        """(M,) True where some lobe has a non-zero weight (a path can continue)."""
        out = np.zeros(len(self), bool)
        for lobe, W in self.lobes:
            nz = vec.any_positive(W.v)
            if lobe.idx is None:
                out |= nz
            else:
                out[lobe.idx] |= nz
        return out

    def _frame(self, lobe, values=False):
        ns, wo = vec.rows(self.ns, lobe.idx), vec.rows(self.wo, lobe.idx)
        if values:
            return ns.v, None if wo is None else wo.v
        return ns, wo

    def eval_cos(self, wi, geometric: bool = True, weight=None) -> Dual:
        """``f(ω_o, ω_i) ⟨n_s, ω_i⟩⁺`` (M,3) on duals; 0 where ``ω_i`` is below the geometric
        surface (reflection only) unless ``geometric`` is False (next-event samples, whose
        shadow rays decided that already: :meth:`core.lights.LightSet.sample`).  ``weight``: a
        scalar field (M,) dual the result is multiplied by, applied to each lobe's scalar part
        before its colour (one vector-field product fewer)."""
        M = len(self)
        wi = lift(wi)
        total = None
        for lobe, W in self.lobes:
            ns, wo = self._frame(lobe)
            c = lobe.eval_cos(ns, wo, vec.rows(wi, lobe.idx))
            if weight is not None:
                wl = weight if lobe.idx is None else weight[lobe.idx]
                c = c * (wl if c.ndim == 1 else wl.col())
            c = W * (c.col() if c.ndim == 1 else c)
            if lobe.idx is None:
                total = c if total is None else total + c
            else:
                total = _place(Dual(np.zeros((M, 3))) if total is None else total, c, lobe.idx)
        if total is None:
            total = Dual(np.zeros((M, 3)))
        if not geometric:
            return total
        above = vec.dot(self.ng.v, np.broadcast_to(wi.v, self.ng.v.shape)) > 0
        return where(above[:, None], total, 0.0)

    def _choice(self) -> np.ndarray:
        """(M, L) probability of choosing each lobe: by its sampling weight (computed once:
        every light family's MIS weights and the bounce read it)."""
        if self._P is None:
            self._P = self._lobe_weights()
        return self._P

    def _lobe_weights(self) -> np.ndarray:
        M, L = len(self), len(self.lobes)
        w = np.zeros((M, L))
        for k, (lobe, W) in enumerate(self.lobes):
            sw = np.maximum(W.v, 0).mean(axis=1) * lobe.sample_albedo
            if lobe.idx is None:
                w[:, k] = sw
            else:
                w[lobe.idx, k] = sw
        s = w.sum(axis=1, keepdims=True)
        return np.divide(w, s, out=np.zeros_like(w), where=s > 0)

    def sample(self, u: np.ndarray):
        """Directions ``ω_i`` (M,3) and their density ``pdf`` (M,) in solid angle, values at
        ``p0``, from uniforms ``u`` (M,3) (``u[:, 2]`` picks the lobe); ``pdf = 0``: no sample."""
        M = len(self)
        wi = np.zeros((M, 3))
        if not self.lobes:
            return wi, np.zeros(M)
        P = self._choice()
        pick = np.minimum((u[:, 2:3] >= np.cumsum(P, axis=1)).sum(axis=1), len(self.lobes) - 1)
        for k, (lobe, _) in enumerate(self.lobes):
            mine = np.arange(M) if lobe.idx is None else lobe.idx
            j = np.flatnonzero(pick[mine] == k)
            if len(j):
                ns, wo = self._frame(lobe, values=True)
                rows = mine[j]
                wi[rows] = lobe.take(j).sample(ns[j], None if wo is None else wo[j], u[rows, :2])
        wi /= np.maximum(np.linalg.norm(wi, axis=1, keepdims=True), 1e-300)
        pdf = self.pdf(wi, P)
        ok = (pdf > 0) & (vec.dot(self.ng.v, wi) > 0) & (P.sum(axis=1) > 0)
        return wi, np.where(ok, pdf, 0.0)

    def pdf(self, wi: np.ndarray, P=None) -> np.ndarray:
        """``Σ_l P_l pdf_l(ω_i)`` (M,), values at ``p0`` (for MIS and the bounce measure)."""
        P = self._choice() if P is None else P
        wi = wi.v if isinstance(wi, Dual) else np.asarray(wi)
        out = np.zeros(len(self))
        for k, (lobe, _) in enumerate(self.lobes):
            ns, wo = self._frame(lobe, values=True)
            if lobe.idx is None:
                out += P[:, k] * lobe.pdf(ns, wo, wi)
            else:
                out[lobe.idx] += P[lobe.idx, k] * lobe.pdf(ns, wo, wi[lobe.idx])
        return out


def _place(total: Dual, c: Dual, idx: np.ndarray) -> Dual:
    """``total`` with ``c`` added at the (distinct) rows ``idx``."""
    v = total.v.copy()
    v[idx] += c.v
    if c.d is None:
        return Dual(v, total.d)
    d = np.zeros(c.d.shape[:1] + v.shape) if total.d is None else total.d.copy()
    d[:, idx] += c.d
    return Dual(v, d)
