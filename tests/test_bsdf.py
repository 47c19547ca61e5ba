"""The lobes of core/bsdf.py and the Principled / Glossy / Diffuse / Metallic closures of
core/shading.py, without Blender: sampling against the density, the density against quadrature,
reciprocity, energy, and the duals against finite differences.  (Against Cycles: the add-on
test test_addon_materials.py.)"""
import numpy as np
import pytest

from core import microfacet as mf
from core.bsdf import Closures, Lambert, Microfacet, OrenNayar
from core.dual import Dual
from core.scene import Bsdf, Camera, Material, Mesh, Scene
from core.state import SceneState

N = np.array([0.0, 0.0, 1.0])


def view(theta_deg, phi=0.3):
    t = np.deg2rad(theta_deg)
    return np.array([np.sin(t) * np.cos(phi), np.sin(t) * np.sin(phi), np.cos(t)])


def hemisphere(n_mu=500, n_phi=1000):
    """Quadrature of the upper hemisphere: directions (Q,3) and solid-angle weights (Q,)."""
    mu, wmu = np.polynomial.legendre.leggauss(n_mu)
    mu, wmu = 0.5 * (mu + 1), 0.5 * wmu
    phi = (np.arange(n_phi) + 0.5) * 2 * np.pi / n_phi
    s = np.sqrt(1 - mu ** 2)
    D = np.stack([np.outer(s, np.cos(phi)), np.outer(s, np.sin(phi)), np.outer(mu, np.ones(n_phi))], -1)
    return D.reshape(-1, 3), np.outer(wmu, np.full(n_phi, 2 * np.pi / n_phi)).ravel()


def closures(lobe, wo, M, W=None):
    """Closures of one lobe at ``M`` copies of a point with normal +z seen from ``wo``."""
    one = lambda x: Dual(np.tile(x, (M, 1)))
    W = Dual(np.ones((M, 3))) if W is None else W
    return Closures(one(N), one(N), one(wo), [(lobe, W)])


def tiled(lobe, M):
    """The lobe's per-point parameters repeated for ``M`` points."""
    return lobe.take(np.zeros(M, int))


def lobe_cases():
    one = lambda v: Dual(np.array([v]))
    col = lambda c: Dual(np.array([c], float))
    cases = {
        "lambert": Lambert(),
        "oren_nayar_0.5": OrenNayar(one(0.5), col([0.8, 0.5, 0.2])),
        "oren_nayar_1.0": OrenNayar(one(1.0), col([0.9, 0.9, 0.9])),
        "ggx_0.3": Microfacet("GGX", one(0.09)),
        "ggx_0.6": Microfacet("GGX", one(0.36)),
        "beckmann_0.4": Microfacet("BECKMANN", one(0.16)),
        "ashikhmin_shirley_0.5": Microfacet("ASHIKHMIN_SHIRLEY", one(0.25)),
        "ggx_dielectric_0.4": Microfacet("GGX", one(0.16), "dielectric", f0=col([0.04, 0.04, 0.04]), eta=one(1.5)),
        "ggx_f82_0.5": Microfacet("GGX", one(0.25), "f82", f0=col([0.9, 0.6, 0.3]),
                                  B=mf.f82_tint_B(col([0.9, 0.6, 0.3]), col([0.5, 0.8, 1.0]))),
    }
    return cases


CASES = lobe_cases()
Q_DIRS, Q_W = hemisphere(400, 800)


def integrate(clo_of, wo, fn):
    """Quadrature over the hemisphere of ``fn(closures, wi)`` for a lobe built at Q points."""
    clo = clo_of(len(Q_DIRS))
    return np.tensordot(Q_W, fn(clo, Q_DIRS), axes=(0, 0))


@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("theta", [15.0, 70.0])
def test_sample_matches_pdf_and_pdf_integrates_to_the_valid_fraction(name, theta):
    """(1) ∫ pdf dω over the upper hemisphere = the fraction of samples that are kept (1 for the
    diffuse lobes; below 1 for microfacets, whose reflected directions can go under the
    horizon); (2) the Monte Carlo estimate of ∫ f cos dω from sample() matches quadrature."""
    wo = view(theta)
    lobe = CASES[name]
    total = integrate(lambda M: closures(tiled(lobe, M), wo, M), wo, lambda c, wi: c.pdf(wi))
    M = 150_000
    rng = np.random.default_rng(7)
    clo = closures(tiled(lobe, M), wo, M)
    wi, pdf = clo.sample(rng.random((M, 3)))
    kept = np.mean(pdf > 0)
    assert total == pytest.approx(kept, abs=4e-3), (total, kept)
    if name in ("lambert",) or name.startswith("oren"):
        assert total == pytest.approx(1.0, abs=2e-3)
    f = clo.eval_cos(Dual(wi)).v
    est = np.where(pdf[:, None] > 0, f / np.where(pdf > 0, pdf, 1)[:, None], 0.0)
    mc, err = est.mean(0), est.std(0) / np.sqrt(M)
    quad = integrate(lambda n: closures(tiled(lobe, n), wo, n), wo, lambda c, w: c.eval_cos(Dual(w)).v)
    assert np.all(np.abs(mc - quad) < 5 * err + 1e-4), (mc, quad, err)
    assert np.all(quad <= 1.0 + 1e-3), quad                     # energy ≤ 1


@pytest.mark.parametrize("name", ["lambert", "oren_nayar_0.5", "oren_nayar_1.0", "ggx_0.3", "beckmann_0.4",
                                  "ggx_dielectric_0.4", "ggx_f82_0.5"])
def test_reciprocity(name, rng):
    """f(ω_o, ω_i) = f(ω_i, ω_o) for the lobes themselves (the energy compensation and the
    Principled layering depend on ω_o and are not reciprocal, in Cycles either)."""
    lobe = CASES[name]
    M = 64
    a = rng.normal(size=(M, 3)); a[:, 2] = np.abs(a[:, 2]) + 0.2; a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = rng.normal(size=(M, 3)); b[:, 2] = np.abs(b[:, 2]) + 0.2; b /= np.linalg.norm(b, axis=1, keepdims=True)
    L = tiled(lobe, M)
    n = Dual(np.tile(N, (M, 1)))
    fab = L.eval_cos(n, Dual(a), Dual(b)).v
    fba = L.eval_cos(n, Dual(b), Dual(a)).v
    fab = fab if fab.ndim == 2 else fab[:, None]
    fba = fba if fba.ndim == 2 else fba[:, None]
    np.testing.assert_allclose(fab / b[:, 2:3], fba / a[:, 2:3], rtol=1e-10, atol=1e-14)


def test_multiscatter_ggx_conserves_energy_where_single_scattering_loses_it():
    """White-furnace: the Glossy BSDF (white) with Multiscatter GGX reflects all the energy (up
    to the tables' interpolation), GGX loses up to ~40 % at roughness 1 — what the energy
    compensation changes."""
    out = {}
    for r in (0.3, 0.6, 1.0):
        for theta in (0.0, 60.0):
            wo = view(theta)
            for multi in (False, True):
                sc = _one_material_scene(Bsdf("glossy", color=np.ones(3), roughness=r,
                                              distribution="MULTI_GGX" if multi else "GGX"))
                st = SceneState(sc)

                def clo_of(M):
                    return st.shading.closures(np.zeros(M, int), Dual(np.tile(N, (M, 1))), Dual(np.tile(N, (M, 1))),
                                               Dual(np.tile(wo, (M, 1))), labels=Dual(np.full((M, 3), 1 / 3)))
                out[(r, theta, multi)] = integrate(clo_of, wo, lambda c, w: c.eval_cos(Dual(w)).v)[0]
    for r in (0.3, 0.6, 1.0):
        for theta in (0.0, 60.0):
            assert out[(r, theta, True)] == pytest.approx(1.0, abs=0.012), (r, theta, out[(r, theta, True)])
            assert out[(r, theta, False)] < out[(r, theta, True)]
    assert out[(1.0, 0.0, False)] < 0.7


def test_albedo_tables_against_an_independent_estimate():
    """E(r, μ) of the stored tables against a Monte Carlo estimate with our own VNDF sampler
    (G2/G1 averaged over visible normals), and the stored values against a finer quadrature."""
    T = mf.albedo_tables()
    rng = np.random.default_rng(3)
    for x, y in ((8, 20), (20, 5), (31, 31), (14, 12)):
        r, mu = max(x / 31, 1e-4), max(y / 31, 1e-4)
        M = 400_000
        v = np.tile([np.sqrt(1 - mu * mu), 0, mu], (M, 1))
        h = mf.sample_ggx_vndf(v, np.full(M, r * r), rng.random((M, 2)))
        o = 2 * (h @ v[0])[:, None] * h - v
        a2 = r ** 4
        ok = o[:, 2] > 0
        g = (1 + mf.ggx_lambda(a2, mu).v) / (1 + mf.ggx_lambda(a2, mu).v + mf.ggx_lambda(a2, np.where(ok, o[:, 2], 1)).v)
        est = np.where(ok, g, 0.0)
        assert T["E"][y, x] == pytest.approx(est.mean(), abs=4 * est.std() / np.sqrt(M) + 2e-4)
        fine, S = mf._albedo_integrals(r, mu, (1.5,), nxi=320, nphi=160)
        assert T["E"][y, x] == pytest.approx(fine, abs=2e-4)
    E, S = mf._albedo_integrals(7 / 15, 9 / 15, (float(mf.ior_from_F0((6 / 15) ** 4).v),), nxi=320, nphi=160)
    assert T["S"][6, 9, 7] == pytest.approx(S[0], abs=2e-4)


def _one_material_scene(*bsdfs, textures=(), uv=None):
    quad = Mesh("Q", [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2], [0, 2, 3]], uv=uv)
    m = np.eye(4); m[2, 3] = 3
    return Scene(Camera(resolution_x=4, resolution_y=4, matrix_world=m), [quad],
                 [Material("M", bsdfs=list(bsdfs))], textures=list(textures))


def _clo(bsdf, wo, M=1, pk=None, wo_d=None, n_d=None):
    st = SceneState(_one_material_scene(bsdf))
    ns = Dual(np.tile(N, (M, 1)), n_d)
    return st.shading.closures(np.zeros(M, int), ns, Dual(np.tile(N, (M, 1))), Dual(np.tile(wo, (M, 1)), wo_d), pk,
                               labels=Dual(np.full((M, 3), 1 / 3)))


def test_principled_reduces_to_lambert_and_to_metal():
    wo, wi = view(30), view(50, 2.0)
    base = np.array([0.7, 0.4, 0.2])
    lam = _clo(Bsdf("principled", color=base, specular_ior_level=0.0), wo).eval_cos(Dual(wi[None])).v[0]
    np.testing.assert_allclose(lam, base * wi[2] / np.pi, rtol=1e-12)
    metal = _clo(Bsdf("principled", color=base, metallic=1.0, roughness=0.4, distribution="GGX"), wo)
    assert len(metal.lobes) == 1                      # the specular and diffuse layers are gone
    glossy = Microfacet("GGX", Dual(np.array([0.16])), "f82", f0=Dual(base[None]), B=Dual(np.zeros((1, 3))))
    ref = glossy.eval_cos(Dual(N[None]), Dual(wo[None]), Dual(wi[None])).v[0]
    np.testing.assert_allclose(metal.eval_cos(Dual(wi[None])).v[0], ref, rtol=1e-12)


def test_principled_layering_and_mix_weights():
    """The diffuse layer under the specular one is attenuated by 1 − max(albedo estimate); a
    Mix Shader's weights scale every lobe of each node."""
    wo, wi = view(60), view(40, 2.5)
    p = Bsdf("principled", color=np.full(3, 0.8), roughness=0.5)
    full = _clo(p, wo)
    diffuse = [(l, W) for l, W in full.lobes if isinstance(l, Lambert)][0][1].v[0]
    assert 0.8 * 0.85 < diffuse[0] < 0.8 * 0.99               # attenuated by the layer's albedo
    half = _clo(Bsdf("principled", weight=0.3, color=np.full(3, 0.8), roughness=0.5), wo)
    np.testing.assert_allclose(half.eval_cos(Dual(wi[None])).v, 0.3 * full.eval_cos(Dual(wi[None])).v, rtol=1e-12)
    st = SceneState(_one_material_scene(Bsdf("diffuse", weight=0.7, color=np.full(3, 0.5), roughness=0.0),
                                        Bsdf("glossy", weight=0.3, color=np.ones(3), roughness=0.4)))
    mix = st.shading.closures(np.zeros(1, int), Dual(N[None]), Dual(N[None]), Dual(wo[None]), labels=Dual(np.full((1, 3), 1 / 3)))
    gl = _clo(Bsdf("glossy", color=np.ones(3), roughness=0.4), wo).eval_cos(Dual(wi[None])).v
    np.testing.assert_allclose(mix.eval_cos(Dual(wi[None])).v, 0.7 * 0.5 * wi[2] / np.pi + 0.3 * gl, rtol=1e-12)


FD_CASES = {
    "principled": Bsdf("principled", color=[0.6, 0.4, 0.3], roughness=0.45, metallic=0.3, ior=1.6,
                       specular_ior_level=0.7, specular_tint=[1.0, 0.8, 0.6], d_color=[0.1, -0.2, 0.3], d_roughness=0.2,
                       d_metallic=-0.3, d_ior=0.4, d_specular_ior_level=0.5, d_specular_tint=[0.0, 0.1, 0.2]),
    "principled_oren_nayar": Bsdf("principled", color=[0.6, 0.4, 0.3], roughness=0.3, diffuse_roughness=0.6,
                                  d_roughness=0.1, d_diffuse_roughness=0.3, d_color=[0.2, 0.1, 0.0]),
    "diffuse_oren_nayar": Bsdf("diffuse", color=[0.7, 0.5, 0.3], roughness=0.7, d_roughness=0.4, d_color=[0.1, 0, 0]),
    "glossy_multi": Bsdf("glossy", color=[0.9, 0.7, 0.5], roughness=0.35, d_roughness=0.3, d_color=[0, 0.1, 0.2]),
    "glossy_beckmann": Bsdf("glossy", color=[0.9, 0.7, 0.5], roughness=0.4, distribution="BECKMANN", d_roughness=0.3),
    "glossy_as": Bsdf("glossy", color=[0.9, 0.7, 0.5], roughness=0.4, distribution="ASHIKHMIN_SHIRLEY", d_roughness=0.3),
    "metallic": Bsdf("metallic", color=[0.9, 0.6, 0.3], specular_tint=[0.6, 0.8, 1.0], roughness=0.3,
                     d_roughness=0.2, d_color=[0.1, 0.1, -0.1], d_specular_tint=[0.2, 0, 0]),
}


@pytest.mark.parametrize("name", list(FD_CASES))
def test_eval_on_duals_matches_finite_differences(name):
    """Tangents along p (every parameter at once), along the normal, ω_o and ω_i, against
    central differences of the values."""
    b = FD_CASES[name]
    wo0, wi0 = view(35, 0.4), view(55, 2.2)
    dwo, dwi, dn = np.array([0.2, -0.1, 0.05]), np.array([-0.1, 0.3, 0.02]), np.array([0.05, 0.1, 0.0])

    def at(e, pk=None, d=False):
        bb = Bsdf(**{**b.__dict__, **{k: getattr(b, k) + e * getattr(b, "d_" + k) for k in Bsdf.SCALARS + ("color", "specular_tint")}})
        wo = wo0 + e * dwo; wi = wi0 + e * dwi; n = N + e * dn
        nl = np.linalg.norm(n)
        if d:       # the tangent of the normalised vectors, by hand
            def tan(x, dx):
                u = x / np.linalg.norm(x)
                return ((dx - u * (u @ dx)) / np.linalg.norm(x))[None, None]
            st = SceneState(_one_material_scene(b))
            clo = st.shading.closures(np.zeros(1, int), Dual((n / nl)[None], tan(n, dn)), Dual(N[None]),
                                      Dual((wo / np.linalg.norm(wo))[None], tan(wo, dwo)), np.array([1.0]),
                                      labels=Dual(np.full((1, 3), 1 / 3)))
            return clo.eval_cos(Dual((wi / np.linalg.norm(wi))[None], tan(wi, dwi)))
        st = SceneState(_one_material_scene(bb))
        clo = st.shading.closures(np.zeros(1, int), Dual((n / nl)[None]), Dual(N[None]), Dual((wo / np.linalg.norm(wo))[None]),
                                  labels=Dual(np.full((1, 3), 1 / 3)))
        return clo.eval_cos(Dual((wi / np.linalg.norm(wi))[None])).v
    h = 1e-6
    fd = (at(h) - at(-h)) / (2 * h)
    dual = at(0.0, d=True)
    assert np.abs(dual.v).max() > 0
    np.testing.assert_allclose(dual.d[0], fd, rtol=2e-5, atol=1e-8)


def test_mixed_materials_in_one_batch_sample_consistently():
    """One batch, three materials (Lambert, Principled, Glossy): each point's Monte Carlo ∫ f cos
    from Closures.sample equals its quadrature, and the lobes only cover their own points."""
    quad = Mesh("Q", [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2], [0, 2, 3]], material=[1, 2])
    extra = Mesh("R", [[-1, -1, 1], [1, -1, 1], [1, 1, 1]], [[0, 1, 2]])
    m = np.eye(4); m[2, 3] = 3
    sc = Scene(Camera(matrix_world=m), [quad, extra],
               [Material("lambert", albedo=[0.5, 0.5, 0.5]),
                Material("p", bsdfs=[Bsdf("principled", color=[0.8, 0.3, 0.2], roughness=0.4, metallic=0.4)]),
                Material("g", bsdfs=[Bsdf("glossy", color=[0.9, 0.9, 0.9], roughness=0.5, weight=0.6),
                                     Bsdf("diffuse", color=[0.2, 0.4, 0.8], weight=0.4, roughness=0.5)])])
    st = SceneState(sc)
    wo = view(40)
    prims = np.array([2, 0, 1])                      # lambert, principled, glossy+diffuse
    for k, prim in enumerate(prims):
        def clo_of(M):
            return st.shading.closures(np.full(M, prim), Dual(np.tile(N, (M, 1))), Dual(np.tile(N, (M, 1))),
                                       Dual(np.tile(wo, (M, 1))), labels=Dual(np.full((M, 3), 1 / 3)))
        quadv = integrate(clo_of, wo, lambda c, w: c.eval_cos(Dual(w)).v)
        M = 150_000
        rng = np.random.default_rng(k)
        batch = np.tile(prims, M // 3)
        clo = st.shading.closures(batch, Dual(np.tile(N, (len(batch), 1))), Dual(np.tile(N, (len(batch), 1))),
                                  Dual(np.tile(wo, (len(batch), 1))), labels=Dual(np.full((len(batch), 3), 1 / 3)))
        wi, pdf = clo.sample(rng.random((len(batch), 3)))
        f = clo.eval_cos(Dual(wi)).v
        sel = batch == prim
        est = np.where(pdf[sel, None] > 0, f[sel] / np.where(pdf[sel] > 0, pdf[sel], 1)[:, None], 0)
        err = est.std(0) / np.sqrt(sel.sum())
        assert np.all(np.abs(est.mean(0) - quadv) < 5 * err + 1e-4), (prim, est.mean(0), quadv)
        sub = clo.take(np.flatnonzero(sel)[:5])
        np.testing.assert_allclose(sub.eval_cos(Dual(wi[sel][:5])).v, f[sel][:5], rtol=1e-12)
