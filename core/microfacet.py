"""Microfacet distributions, Fresnel terms and the GGX albedo tables, as Cycles defines them.

Everything that takes or returns :class:`core.dual.Dual` is written once on dual numbers
(DESIGN §3): a roughness, an IOR or a colour that depends on ``p`` carries its tangent, and so
do the directions.  Conventions (Cycles 5.0, ``kernel/closure/bsdf_microfacet.h``): ``alpha =
roughness²``, height-correlated Smith masking-shadowing ``G2 = 1 / (1 + Λ(ω_o) + Λ(ω_i))``, the
reflection lobe's cosine-weighted value

    f(ω_o, ω_i) ⟨n, ω_i⟩ = F(⟨h, ω_o⟩) D(h) G2 / (4 ⟨n, ω_o⟩),     h = (ω_o + ω_i)/|ω_o + ω_i| .

Energy compensation of "Multiscatter GGX" (Cycles' ``microfacet_ggx_preserve_energy``, after
Kulla & Conty): the single-scattering lobe is scaled by

    1 + F_ms (1 − E(r, μ)) / E(r, μ),     F_ms = F_ss E_avg(r) / (1 − F_ss (1 − E_avg(r))),

with ``E(r, μ)`` the directional albedo of the GGX lobe with ``F = 1`` at roughness ``r`` and
view cosine ``μ``, ``E_avg = ∫ 2μ E dμ`` and ``F_ss`` the lobe's average Fresnel.  The Principled
BSDF's specular layer attenuates the layers below by its albedo estimate
``(E + F_ms (1 − E)) · mix(F0, 1, S(r, μ, η))`` with ``S`` the visible-normal average of the
remapped dielectric Fresnel (:func:`albedo_tables`).

The tables (``E`` 32×32, ``E_avg`` 32, ``S`` 16×16×16, on Cycles' grids and read with its
clamped multilinear interpolation) are computed here by our own numerical integration
(:func:`build_tables`: Gauss–Legendre over the ``D cos θ_h`` measure of half vectors) and stored
in the generated module :mod:`core.ggx_tables`; ``python -m core.microfacet`` rebuilds it.
"""
from __future__ import annotations

import functools

import numpy as np

from . import vec
from .dual import Dual, clip, exp, lift, sqrt, where

E_SIZE = 32          # ggx_E: 32 roughness × 32 cosines; ggx_Eavg: 32 roughness
S_SIZE = 16          # ggx_gen_schlick_ior_s: 16 roughness × 16 cosines × 16 IOR nodes


# ---------------------------------------------------------------- IOR and Fresnel
def F0_from_ior(eta):
    """Normal-incidence reflectance ``((η − 1)/(η + 1))²`` (dual or array)."""
    t = (eta - 1.0) / (eta + 1.0)
    return t * t


def ior_from_F0(f0):
    """The IOR whose normal-incidence reflectance is ``f0`` (``f0`` clamped to [0, 0.99])."""
    s = sqrt(clip(lift(f0), 0.0, 0.99))
    return (1.0 + s) / (1.0 - s)


def fresnel_dielectric(c, eta) -> Dual:
    """Unpolarised Fresnel reflectance at an interface of relative IOR ``η`` for the cosine
    ``c`` of the incident angle (1 under total internal reflection)."""
    c = lift(c)
    c = where(c.v < 0, -c, c)
    g2 = eta * eta - 1.0 + c * c
    tir = lift(g2).v <= 0
    g = sqrt(where(tir, 1.0, g2))
    A = (g - c) / (g + c)
    B = (c * (g + c) - 1.0) / (c * (g - c) + 1.0)
    return where(tir, 1.0, 0.5 * A * A * (1.0 + B * B))


def dielectric_Fss(eta) -> Dual:
    """Average single-scattering Fresnel ``∫ 2μ F(μ, η) dμ`` (Kulla & Conty's fit, as Cycles)."""
    eta = lift(eta)
    below = (eta * (0.1014 - eta * (0.965241 + eta * 0.130607))) + 0.997118
    return where(eta.v < 1.0, below, (eta - 1.0) / (4.08567 + 1.00071 * eta))


def f82_tint_B(F0, tint) -> Dual:
    """The ``B`` of the F82-tint conductor (Kutz et al.): Schlick times ``tint`` at acos(1/7)."""
    f = 6.0 / 7.0
    f5 = f ** 5
    schlick = F0 + (1.0 - F0) * f5
    return schlick * (7.0 / (f5 * f)) * (1.0 - tint)


def f82(c, F0, B) -> Dual:
    """F82-tint reflectance ``clamp(F0 + (1 − F0)(1 − c)⁵ − B c (1 − c)⁶, 0, 1)`` (RGB)."""
    s = clip(1.0 - lift(c), 0.0, 1.0)
    s5 = s * s * s * s * s
    return clip(F0 + (1.0 - F0) * s5.col() - B * (c * s5 * s).col(), 0.0, 1.0)


def f82_Fss(F0, B) -> Dual:
    """Average single-scattering F82-tint reflectance (closed form of ``∫ 2μ F dμ``)."""
    return F0 + (1.0 - F0) * (1.0 / 21.0) - B * (1.0 / 126.0)


# ---------------------------------------------------------------- distributions
def ggx_D(alpha2, c) -> Dual:
    """GGX normal distribution ``α² / (π (1 − c² + α² c²)²)`` at ``c = ⟨n, h⟩``."""
    c2 = clip(lift(c) * c, 0.0, 1.0)
    den = (1.0 - c2) + alpha2 * c2
    return alpha2 / (np.pi * den * den)


def ggx_lambda(alpha2, c) -> Dual:
    """Smith ``Λ`` of GGX: ``(√(1 + α² tan²θ) − 1) / 2`` for ``c = cos θ > 0``."""
    c = lift(c)
    t2 = 1.0 / (c * c) - 1.0
    t2 = where(t2.v > 0, t2, 0.0)
    return 0.5 * (sqrt(1.0 + alpha2 * t2) - 1.0)


def beckmann_D(alpha2, c) -> Dual:
    c2 = clip(lift(c) * c, 1e-100, 1.0)
    return exp(-clip((1.0 - c2) / (c2 * alpha2), 0.0, 700.0)) / ((np.pi * alpha2) * c2 * c2)


def beckmann_lambda(alpha2, c) -> Dual:
    """Smith ``Λ`` of Beckmann in Walter et al.'s rational approximation (as Cycles)."""
    c = lift(c)
    t2 = 1.0 / (c * c) - 1.0
    q = alpha2 * where(t2.v > 0, t2, 0.0)
    small = lift(q).v < 0.39
    a = 1.0 / sqrt(where(small, 1.0, q))
    lam = ((0.396 * a - 1.259) * a + 1.0) / ((2.181 * a + 3.535) * a)
    return where(small, 0.0, lam)


# ---------------------------------------------------------------- GGX visible normals
def sample_ggx_vndf(v: np.ndarray, alpha: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Half vectors (M,3) in the local frame (z = normal) distributed as the visible normals of
    an isotropic GGX surface of roughness ``alpha`` (M,) seen from local directions ``v`` (M,3),
    from uniforms ``u`` (M,2) (Heitz 2018: stretch, sample the projected hemisphere, unstretch).
    Density: ``D_v(h) = G1(v) ⟨v, h⟩⁺ D(h) / ⟨n, v⟩``."""
    a = alpha[:, None]
    vh = np.column_stack([a[:, 0] * v[:, 0], a[:, 0] * v[:, 1], v[:, 2]])
    vh /= np.linalg.norm(vh, axis=1, keepdims=True)
    lensq = vh[:, 0] ** 2 + vh[:, 1] ** 2
    inv = np.where(lensq > 1e-14, 1.0 / np.sqrt(np.maximum(lensq, 1e-300)), 0.0)
    T1 = np.where((lensq > 1e-14)[:, None], np.column_stack([-vh[:, 1] * inv, vh[:, 0] * inv, np.zeros(len(v))]),
                  [[1.0, 0.0, 0.0]])
    T2 = np.cross(vh, T1)
    r = np.sqrt(u[:, 0])
    phi = 2 * np.pi * u[:, 1]
    t1, t2 = r * np.cos(phi), r * np.sin(phi)
    s = 0.5 * (1.0 + vh[:, 2])
    t2 = (1.0 - s) * np.sqrt(np.maximum(1.0 - t1 * t1, 0.0)) + s * t2
    tz = np.sqrt(np.maximum(0.0, 1.0 - t1 * t1 - t2 * t2))
    nh = t1[:, None] * T1 + t2[:, None] * T2 + tz[:, None] * vh
    h = np.column_stack([a[:, 0] * nh[:, 0], a[:, 0] * nh[:, 1], np.maximum(nh[:, 2], 0.0)])
    return h / np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-300)


# ---------------------------------------------------------------- albedo tables
def _half_vector_nodes(alpha: float, nxi: int, nphi: int):
    """Quadrature of the probability measure ``D(h) cos θ_h dω_h`` of GGX: ``tan²θ =
    α² ξ/(1 − ξ)`` maps ``ξ ~ U[0, 1)`` onto it; Gauss–Legendre in ξ, midpoint in φ over the half
    circle (the integrands are mirror-symmetric about the plane of the view direction)."""
    xi, wxi = np.polynomial.legendre.leggauss(nxi)
    xi, wxi = 0.5 * (xi + 1.0), 0.5 * wxi
    phi = (np.arange(nphi) + 0.5) * (np.pi / nphi)
    t2 = alpha * alpha * xi / (1.0 - xi)
    ch = 1.0 / np.sqrt(1.0 + t2)
    sh = np.sqrt(np.maximum(1.0 - ch * ch, 0.0))
    H = np.stack([np.outer(sh, np.cos(phi)), np.outer(sh, np.sin(phi)), np.outer(ch, np.ones(nphi))], axis=-1)
    return H.reshape(-1, 3), np.outer(wxi, np.full(nphi, 1.0 / nphi)).ravel()


def _albedo_integrals(rough: float, mu: float, etas=(), nxi=192, nphi=96):
    """``E(r, μ) = ∫ D_v(h) G2/G1 [ω_i above]`` and ``S(r, μ, η) = ∫ D_v(h) s_η(h) [ω_i above]``
    with ``s_η = clamp((F(⟨h, ω_o⟩, η) − F0(η)) / (1 − F0(η)), 0, 1)``, by quadrature."""
    alpha = max(rough, 1e-4) ** 2
    a2 = alpha * alpha
    H, w = _half_vector_nodes(alpha, nxi, nphi)
    v = np.array([np.sqrt(max(1.0 - mu * mu, 0.0)), 0.0, mu])
    vh = vec.dot(H, v)
    wi = 2.0 * vh[:, None] * H - v
    ok = (vh > 0) & (wi[:, 2] > 0)
    lam_v = float(ggx_lambda(a2, mu).v)
    lam_i = ggx_lambda(a2, np.where(ok, wi[:, 2], 1.0)).v
    ratio = np.where(ok, vh / (mu * H[:, 2]), 0.0)        # D_v / (D cos θ_h), without G1
    E = float(np.sum(w * ratio / (1.0 + lam_v + lam_i)))
    S = []
    for eta in etas:
        F0 = float(F0_from_ior(eta))
        s = np.clip((fresnel_dielectric(vh, eta).v - F0) / (1.0 - F0), 0.0, 1.0)
        S.append(float(np.sum(w * ratio * s)) / (1.0 + lam_v))
    return E, np.array(S)


def _grid(n: int, lo=1e-4, hi=1.0):
    return np.clip(np.arange(n) / (n - 1), lo, hi)


def build_tables(nxi=192, nphi=96, nmu=48) -> dict:
    """``{"E" (32,32) [μ, r], "Eavg" (32,) [r], "S" (16,16,16) [z, μ, r]}`` on Cycles' grids
    (``r, μ = clamp(k/(n−1), 1e-4, 1)``; ``η = ior_from_F0(z⁴)``, ``z = clamp(k/15, 1e-4, 0.99)``)."""
    rs = _grid(E_SIZE)
    E = np.array([[_albedo_integrals(r, mu, (), nxi, nphi)[0] for r in rs] for mu in _grid(E_SIZE)])
    mg, wg = np.polynomial.legendre.leggauss(nmu)
    mg, wg = 0.5 * (mg + 1.0), 0.5 * wg
    Eavg = np.array([sum(2.0 * m * wm * _albedo_integrals(r, m, (), nxi, nphi)[0] for m, wm in zip(mg, wg))
                     for r in rs])
    etas = np.asarray(ior_from_F0(_grid(S_SIZE, 1e-4, 0.99) ** 4).v)
    S = np.zeros((S_SIZE, S_SIZE, S_SIZE))
    for y, mu in enumerate(_grid(S_SIZE)):
        for x, r in enumerate(_grid(S_SIZE)):
            S[:, y, x] = _albedo_integrals(r, mu, etas, nxi, nphi)[1]
    return {"E": np.clip(E, 0, 1), "Eavg": np.clip(Eavg, 0, 1), "S": np.clip(S, 0, 1)}


@functools.lru_cache(maxsize=1)
def albedo_tables() -> dict:
    """The stored tables (:mod:`core.ggx_tables`, generated by :func:`build_tables`)."""
    from . import ggx_tables as t
    return {"E": np.asarray(t.E).reshape(E_SIZE, E_SIZE), "Eavg": np.asarray(t.EAVG),
            "S": np.asarray(t.S).reshape(S_SIZE, S_SIZE, S_SIZE)}


def _axis(x: Dual, n: int):
    """Cycles' ``lookup_table_read`` coordinates: nodes ``i, j = i+1``, weight ``t`` (dual) and
    the slope factor ``n − 1`` where ``x`` is inside [0, 1] (0 where clamped)."""
    xs = np.clip(x.v, 0.0, 1.0) * (n - 1)
    i = np.minimum(xs.astype(np.int64), n - 1)
    j = np.minimum(i + 1, n - 1)
    inside = (x.v > 0) & (x.v < 1)
    t = Dual(xs - i, None if x.d is None else x.d * np.where(inside, n - 1.0, 0.0))
    return i, j, t


def _lerp(a, b, t: Dual) -> Dual:
    return t * (b - a) + a


def lookup_E(rough, mu) -> Dual:
    T = albedo_tables()["E"]
    xi, xj, tx = _axis(lift(rough), E_SIZE)
    yi, yj, ty = _axis(lift(mu), E_SIZE)
    return _lerp(_lerp(T[yi, xi], T[yi, xj], tx), _lerp(T[yj, xi], T[yj, xj], tx), ty)


def lookup_Eavg(rough) -> Dual:
    T = albedo_tables()["Eavg"]
    i, j, t = _axis(lift(rough), E_SIZE)
    return _lerp(T[i], T[j], t)


def lookup_S(rough, mu, eta) -> Dual:
    """``S(r, μ, η)`` with ``z = √|(η − 1)/(η + 1)|``."""
    T = albedo_tables()["S"]
    eta = lift(eta)
    q = (eta - 1.0) / (eta + 1.0)
    z = sqrt(where(q.v < 0, -q, q))
    xi, xj, tx = _axis(lift(rough), S_SIZE)
    yi, yj, ty = _axis(lift(mu), S_SIZE)
    zi, zj, tz = _axis(z, S_SIZE)

    def plane(k):
        return _lerp(_lerp(T[k, yi, xi], T[k, yi, xj], tx), _lerp(T[k, yj, xi], T[k, yj, xj], tx), ty)
    return _lerp(plane(zi), plane(zj), tz)


def energy_factor(rough, mu, Fss) -> tuple:
    """``(scale, darkening)`` of Multiscatter GGX for average Fresnel ``F_ss`` (RGB, dual):
    ``scale = 1 + F_ms (1 − E)/E`` multiplies the single-scattering lobe, ``darkening = E +
    F_ms (1 − E)`` is the factor Cycles folds into the closure weight (for the layering)."""
    E = lookup_E(rough, mu).col()
    Eavg = lookup_Eavg(rough).col()
    Fms = Fss * Eavg / (1.0 - Fss * (1.0 - Eavg))
    return 1.0 + Fms * (1.0 - E) / E, E + Fms * (1.0 - E)


def write_tables(path=None) -> str:
    """Rebuild the tables and write them as the module :mod:`core.ggx_tables`."""
    import os
    T = build_tables()
    path = path or os.path.join(os.path.dirname(os.path.abspath(__file__)), "ggx_tables.py")

    def fmt(a, per_line=8):
        vals = [f"{x:.9g}" for x in np.ravel(a)]
        return ",\n".join("    " + ", ".join(vals[k:k + per_line]) for k in range(0, len(vals), per_line))
    with open(path, "w") as f:
        f.write('"""GGX albedo tables (generated by ``python -m core.microfacet``: numerical integration in\n'
                ':func:`core.microfacet.build_tables`; do not edit).  Row-major: E[μ][r], EAVG[r],\n'
                'S[z][μ][r]."""\n\n')
        for name, key in (("E", "E"), ("EAVG", "Eavg"), ("S", "S")):
            f.write(f"{name} = (\n{fmt(T[key])},\n)\n\n")
    return path


if __name__ == "__main__":
    print("wrote", write_tables())
