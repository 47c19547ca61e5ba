"""The light families of core/lights.py against closed forms and quadrature (no Blender).

* irradiance ``E`` and ``dE/dp`` at points of a plane from each family's next-event estimator
  (material form, on duals) against Gauss–Legendre quadrature over the light (Lambert's polygon
  formula for an emitting quad; ``E = πB`` under a constant world; exact cones for spheres and
  sun disks), within 4 standard errors;
* the density a sample is drawn with equals the density :meth:`pdf_w` gives the same point when
  a bounce hits it (what makes the MIS weights of a direction sum to 1), and integrates to 1;
* next-event estimation alone, bounces alone and both with MIS give the same image;
* the exact closed form ``dI/dP = I/P`` of a light's power; one light chosen by power per vertex
  and every light per vertex give the same image.
"""
import numpy as np
import pytest

from core.bsdf import Closures, Diffuse
from core.dual import Dual
from core.geometry import Geometry
from core.lights import LightSet, power_heuristic, spherical_rectangle
from core.passes import render_passes, render_radiance
from core.scene import (AreaLight, Camera, Environment, Material, Mesh, PointLight, Scene, SceneError, SpotLight,
                        SunLight)
from core.settings import Settings
from core.shading import Shading
from core.state import SceneState
from core.tracer import Tracer
from scenes import grid

X = np.array([[0.0, 0.0, 0.0], [0.7, -0.4, 0.0], [-1.0, 0.5, 0.0], [1.6, 1.2, 0.0]])
UP = np.array([0.0, 0.0, 1.0])


def gl(n, a, b):
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (b - a) * x + 0.5 * (b + a), 0.5 * (b - a) * w


def frame(n):
    h = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    a = np.cross(n, h)
    a /= np.linalg.norm(a)
    return a, np.cross(n, a)


def rotx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def drotx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[0, 0, 0], [0, -s, -c], [0, c, -s]])


def light_set(scene):
    geom = Geometry(scene)
    return LightSet(scene, Tracer(geom), geom, Shading(scene, geom))


def with_floor(scene):
    """``scene`` with the receiving plane z = 0 as its last mesh (the points' triangle: their ray
    offsets), and the index of its first triangle."""
    floor = Mesh("Floor", [[-20, -20, 0], [20, -20, 0], [20, 20, 0], [-20, 20, 0]], [[0, 1, 2], [0, 2, 3]])
    prim = sum(len(m.triangles) for m in scene.meshes)
    scene.meshes = list(scene.meshes) + [floor]
    return scene, prim


def estimate(scene, pts=X, K=4096, seed=0):
    """E and dE/dp (means over K samples per point, with standard errors) on the plane z = 0."""
    scene, prim = with_floor(scene)
    ls = light_set(scene)
    x = np.repeat(pts, K, 0)
    n = np.tile(UP, (len(x), 1))
    u = np.random.default_rng(seed).random((len(x), max(ls.random_width, 1)))
    S = ls.sample(x, n, n, np.full(len(x), prim), u if ls.random_width else None)
    clo = Closures(Dual(n), Dual(n), None, [(Diffuse, Dual(np.full((len(x), 3), np.pi)))])   # f cos = cos
    R = ls.reflected(S, Dual(x), clo, np.array([1.0]))
    E, dE = R.v[:, 0].reshape(len(pts), K), R.tangent(0)[:, 0].reshape(len(pts), K)
    return E.mean(1), E.std(1) / np.sqrt(K), dE.mean(1), dE.std(1) / np.sqrt(K)


def irradiance(P, Q, nQ, L, wA):
    """E(P) on the plane z = 0 of emitters at Q (normals nQ towards the emission) of radiance L."""
    v = Q[None] - P[:, None]
    r2 = np.sum(v * v, -1)
    w = v / np.sqrt(r2)[..., None]
    return np.sum(L * np.maximum(w[..., 2], 0) * np.maximum(-np.sum(w * nQ, -1), 0) / r2 * wA, -1)


# ------------------------------------------------------------------ quadrature references
def area_E(l, n=64):
    eu, ev = l.extents()
    c = l.matrix_world[:3, 3]
    nrm = np.cross(eu, ev)
    nrm /= np.linalg.norm(nrm)
    nrm *= np.sign(nrm @ -l.matrix_world[:3, 2])
    if l.ellipse:
        s, ws = gl(n, 0, 1)
        ph = (np.arange(2 * n) + 0.5) * np.pi / n
        rr = np.sqrt(s)[:, None] * np.ones(2 * n)
        a, b = (0.5 * rr * np.cos(ph)).ravel(), (0.5 * rr * np.sin(ph)).ravel()
        w = (0.5 * ws[:, None] * (np.pi / n) * np.ones(2 * n)).ravel() / np.pi
    else:
        t, wt = gl(n, -0.5, 0.5)
        A, B = np.meshgrid(t, t, indexing="ij")
        a, b, w = A.ravel(), B.ravel(), (wt[:, None] * wt[None]).ravel()
    Q = c + a[:, None] * eu + b[:, None] * ev
    geo = np.linalg.norm(np.cross(eu, ev)) * (np.pi / 4 if l.ellipse else 1)
    cyc = np.linalg.norm(eu) * np.linalg.norm(ev) * (np.pi / 4 if l.ellipse else 1)
    L = l.power / (np.pi * cyc)
    v = X[:, None] - Q[None]
    cth = np.clip(np.sum(v / np.linalg.norm(v, axis=-1, keepdims=True) * nrm, -1), -1, 1)
    att = 1.0
    if l.spread < np.pi - 1e-9:
        h = l.spread / 2
        tt = np.sqrt(np.maximum(1 - cth ** 2, 0)) / np.maximum(cth, 1e-12)
        att = np.maximum((np.tan(h) - tt) / (np.tan(h) - h), 0) * (cth > 0)
    return irradiance(X, Q, nrm, L * att, w * geo)


def disk_E(c, r, P, att=None, n=48):
    s, ws = gl(n, 0, 1)
    ph = (np.arange(2 * n) + 0.5) * np.pi / n
    rr = np.sqrt(s)[:, None] * np.ones(2 * n)
    xx, yy = (rr * np.cos(ph)).ravel(), (rr * np.sin(ph)).ravel()
    w = (0.5 * ws[:, None] * (np.pi / n) * np.ones(2 * n)).ravel()
    out = []
    for p in X:
        nd = (p - c) / np.linalg.norm(p - c)
        a, b = frame(nd)
        Q = c + r * (xx[:, None] * a + yy[:, None] * b)
        L = P / (4 * np.pi ** 2 * r * r) * np.ones(len(Q))
        if att is not None:
            L = L * att(p[None] - Q)
        out.append(irradiance(p[None], Q, nd, L, w * r * r)[0])
    return np.array(out)


def cone_E(axis_of, cos_max_of, L, n=64):
    """∫ L max(0, ω_z) dω over the cone around axis_of(p) of half-angle acos(cos_max_of(p))."""
    out = []
    for p in X:
        wz, cm = axis_of(p), cos_max_of(p)
        t, wt = gl(n, cm, 1.0)
        ph = (np.arange(2 * n) + 0.5) * np.pi / n
        a, b = frame(wz)
        st = np.sqrt(1 - t ** 2)
        Wd = t[:, None, None] * wz + st[:, None, None] * (np.cos(ph)[None, :, None] * a + np.sin(ph)[None, :, None] * b)
        out.append(L * np.sum(np.maximum(Wd[..., 2], 0) * wt[:, None] * (np.pi / n)))
    return np.array(out)


# ------------------------------------------------------------------ the cases: (scene at p, reference)
def area(shape, what, spread=np.pi, k=0.3):
    def make(p):
        M = np.eye(4)
        M[:3, 3] = [0.4, 0.3, 1.0]
        S = np.diag([1.2, 0.8, 1.0])
        M[:3, :3] = rotx(0.2) @ S
        dM = np.zeros((4, 4))
        size, dsz, sp, dsp = 1.0, 0.0, spread, 0.0
        if what == "size":
            size, dsz = 1 + k * p, k
        elif what == "spread":
            sp, dsp = spread + k * p, k
        elif what == "rotate":
            M[:3, :3], dM[:3, :3] = rotx(0.2 + k * p) @ S, k * drotx(0.2 + k * p) @ S
        elif what == "move":
            M[:3, 3] += p * np.array([0.3, 0.2, 0.1])
            dM[:3, 3] = [0.3, 0.2, 0.1]
        elif what == "scale":
            M[:3, :3] = rotx(0.2) @ np.diag([1.2 + k * p, 0.8, 1])
            dM[:3, :3] = rotx(0.2) @ np.diag([k, 0, 0])
        return {"area_lights": [AreaLight("A", M, dM, shape=shape, size=size, size_y=0.7 * size, d_size=dsz,
                                          d_size_y=0.7 * dsz, power=100.0, spread=sp, d_spread=dsp)]}
    return make, lambda kw: area_E(kw["area_lights"][0])


def sphere(soft, what):
    def make(p):
        c, dc, r, dr = np.array([0.4, 0.3, 1.2]), np.zeros(3), 0.4, 0.0
        if what == "radius":
            r, dr = 0.4 + 0.2 * p, 0.2
        elif what == "move":
            c, dc = c + p * np.array([0.3, 0.2, 0.1]), np.array([0.3, 0.2, 0.1])
        return {"point_lights": [PointLight("P", c, 200, radius=r, d_radius=dr, soft_falloff=soft, d_position=dc)]}

    def ref(kw):
        l = kw["point_lights"][0]
        if soft:
            return disk_E(l.position, l.radius, l.power)
        return cone_E(lambda p: (l.position - p) / np.linalg.norm(l.position - p),
                      lambda p: np.sqrt(1 - (l.radius / np.linalg.norm(l.position - p)) ** 2),
                      l.power / (4 * np.pi ** 2 * l.radius ** 2))
    return make, ref


def spot(what):
    R = rotx(0.4) @ np.diag([1.3, 0.8, 1.0])

    def make(p):
        size, dsz, bl, dbl = np.radians(70), 0.0, 0.3, 0.0
        if what == "size":
            size, dsz = size + 0.3 * p, 0.3
        elif what == "blend":
            bl, dbl = bl + 0.2 * p, 0.2
        return {"spot_lights": [SpotLight("S", [0.4, 0.3, 1.5], 300, radius=0.3, matrix=R, spot_size=size,
                                          spot_blend=bl, d_spot_size=dsz, d_spot_blend=dbl)]}

    def ref(kw):
        l = kw["spot_lights"][0]
        Mi = np.linalg.inv(l.matrix)
        ch = np.cos(l.spot_size / 2)

        def att(v):
            loc = v @ Mi.T
            z = -loc[..., 2] / np.linalg.norm(loc, axis=-1)
            t = np.clip((z - ch) / ((1 - ch) * l.spot_blend), 0, 1)
            return t * t * (3 - 2 * t)
        return disk_E(l.position, l.radius, l.power, att)
    return make, ref


def sun_disk():
    d = np.array([0.6, 0.2, -0.5])
    d /= np.linalg.norm(d)

    def make(p):           # low enough for the disk to meet the horizon at the larger angles
        return {"sun_lights": [SunLight("S", d, 3.0, angle=np.radians(70) + 0.3 * p, d_angle=0.3)]}

    def ref(kw):
        l = kw["sun_lights"][0]
        h = l.angle / 2
        return cone_E(lambda p: -l.direction, lambda p: np.cos(h), l.strength / (np.pi * np.sin(h) ** 2))
    return make, ref


CASES = {f"{s.lower()}_{w}": area(s, w) for s in ("SQUARE", "RECTANGLE", "DISK", "ELLIPSE")
         for w in ("size", "rotate", "move", "scale")}
CASES.update({f"{s.lower()}_spread60_{w}": area(s, w, np.radians(60)) for s in ("RECTANGLE", "ELLIPSE")
              for w in ("spread", "size", "move")})
CASES.update({"soft_radius": sphere(True, "radius"), "soft_move": sphere(True, "move"),
              "sphere_radius": sphere(False, "radius"), "sphere_move": sphere(False, "move"),
              "spot_size": spot("size"), "spot_blend": spot("blend"), "sun_angle": sun_disk()})


@pytest.mark.parametrize("case", list(CASES))
def test_irradiance_and_its_derivative_match_quadrature(case):
    make, ref = CASES[case]
    scene = Scene(Camera(), [], [Material()], **make(0.0))
    E, sE, dE, sdE = estimate(scene)
    Eq = ref(make(0.0))
    h = 1e-4
    dEq = (ref(make(h)) - ref(make(-h))) / (2 * h)
    assert np.all(np.abs(E - Eq) < 4 * sE + 1e-3 * np.abs(Eq).max()), (E, Eq, sE)
    assert np.all(np.abs(dE - dEq) < 4 * sdE + 2e-3 * np.abs(dEq).max() + 1e-6), (dE, dEq, sdE)


def test_emitting_quad_irradiance_is_lamberts_polygon_formula():
    q = np.array([[-0.5, -0.5, 1.0], [0.5, -0.5, 1.0], [0.5, 0.5, 1.0], [-0.5, 0.5, 1.0]])
    for sampling in ("AUTO", "FRONT", "BACK"):
        em = Mesh("E", q, [[0, 1, 2], [0, 2, 3]], material=[0, 0])       # normal +z: its back faces the points
        scene = Scene(Camera(), [em], [Material("e", albedo=np.zeros(3), emission=np.ones(3) * 2.0,
                                                emission_sampling=sampling)])
        E, sE, _, _ = estimate(scene, K=8192)

        def lambert(p):
            v = q - p
            v /= np.linalg.norm(v, axis=1, keepdims=True)
            tot = sum(np.arccos(np.clip(v[i] @ v[(i + 1) % 4], -1, 1)) * np.cross(v[i], v[(i + 1) % 4])[2]
                      / np.linalg.norm(np.cross(v[i], v[(i + 1) % 4])) for i in range(4))
            return abs(0.5 * tot) * 2.0
        ref = np.array([lambert(p) for p in X])
        if sampling == "FRONT":          # the points see the back: next-event estimation never samples it
            assert np.all(E == 0)
        else:
            assert np.all(np.abs(E - ref) < 4 * sE + 1e-3), (sampling, E, ref)


def test_constant_world_lights_a_plane_with_pi_times_its_radiance():
    B = np.array([0.3, 0.5, 0.7])
    scene = Scene(Camera(), [], [Material()], background=B, d_background=0.5 * B)
    E, sE, dE, sdE = estimate(scene)
    np.testing.assert_allclose(E, np.pi * B[0], rtol=1e-12)         # cosine sampling: exact per sample
    np.testing.assert_allclose(dE, 0.5 * np.pi * B[0], rtol=1e-12)


def test_environment_image_is_importance_sampled_without_bias():
    """A linear environment L(ω) = a + b·ω on a plane facing up: E = π a + (2π/3) b_z."""
    W, H = 64, 32
    v = (np.arange(H) + 0.5) / H
    th = np.pi * (1 - v)
    img = np.zeros((H, W, 3))
    img[...] = (1.0 + 0.8 * np.cos(th))[:, None, None]              # a = 1, b = (0, 0, 0.8)
    scene = Scene(Camera(), [], [Material()], environment=Environment(image=img, strength=1.5, d_strength=1.0))
    E, sE, dE, sdE = estimate(scene, K=16384)
    ref = 1.5 * (np.pi * 1.0 + 2 * np.pi / 3 * 0.8)
    assert np.all(np.abs(E - ref) < 4 * sE + 5e-3 * ref), (E, ref)   # the image is piecewise linear in θ
    np.testing.assert_allclose(dE, E / 1.5, rtol=1e-12)              # strength: exact E/S


def test_a_float32_world_image_stays_float32_and_lights_as_its_float64_copy():
    """An environment image from Blender (float32 pixels) is kept float32 and its lookups widen
    what they read: the light it gives is the float64 image's to rounding, and building its
    sampling tables holds no shifted copies of the image (a 4096×2048 world: 1127 → 615 MB
    resident, 1.24 → 0.86 s a state; each worker builds its own)."""
    import tracemalloc
    rng = np.random.default_rng(3)
    img = rng.random((512, 1024, 3), dtype=np.float32)
    M = np.eye(4)
    M[:3, 3] = [0.0, 0.0, 3.0]
    floor = Mesh("F", [[-2, -2, 0], [2, -2, 0], [2, 2, 0], [-2, 2, 0]], [[0, 1, 2], [0, 2, 3]])
    out = {}
    for dtype in (np.float32, np.float64):
        env = Environment("Env", image=img.astype(dtype), strength=1.5, d_strength=1.0)
        assert env.image.dtype == dtype
        scene = Scene(Camera(resolution_x=12, resolution_y=8, matrix_world=M), [floor], [Material()], environment=env)
        tracemalloc.start()
        try:
            from core.state import SceneState
            state = SceneState(scene)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        if dtype is np.float32:
            assert peak < 30e6, peak                 # the float64 image alone is 12.6 MB, nine copies 38 MB
        out[dtype] = render_passes(state, Settings(spp=4, seed=0, threads=1, max_bounces=1), ("radiance", "grad_interior"))
    for name in out[np.float64]:
        assert np.abs(out[np.float64][name]).max() > 0
        # to rounding (float32 arithmetic would be ~1e-7 off; the same sums can differ in
        # their last bit with where the arrays lie in memory: the test failed once in the suite)
        np.testing.assert_allclose(out[np.float32][name], out[np.float64][name], rtol=1e-12, atol=0, err_msg=name)


# ------------------------------------------------------------------ densities and MIS
def _families_scene():
    M = np.eye(4)
    M[:3, 3] = [0.4, 0.3, 1.0]
    M[:3, :3] = rotx(0.3)
    M2 = M.copy()
    M2[:3, 3] = [-0.4, -0.6, 1.1]
    d = np.array([0.3, 0.2, -1.0]) / np.linalg.norm([0.3, 0.2, -1.0])
    q = np.array([[-1.5, -0.5, 1.2], [-0.7, -0.5, 1.2], [-0.7, 0.3, 1.4], [-1.5, 0.3, 1.4]])
    return Scene(Camera(), [Mesh("E", q, [[0, 1, 2], [0, 2, 3]], material=[1, 1])],
                 [Material(), Material("e", albedo=np.zeros(3), emission=np.ones(3))],
                 point_lights=[PointLight("soft", [1.2, -0.8, 1.1], 100, radius=0.3),
                               PointLight("ball", [-0.2, 1.1, 0.9], 100, radius=0.4, soft_falloff=False)],
                 spot_lights=[SpotLight("spot", [0.0, -1.0, 1.5], 100, radius=0.2, spot_size=np.radians(90))],
                 area_lights=[AreaLight("rect", M, shape="RECTANGLE", size=0.8, size_y=0.5),
                              AreaLight("ell", M2, shape="ELLIPSE", size=0.9, size_y=0.5, spread=np.radians(70))],
                 sun_lights=[SunLight("sun", d, 2.0, angle=np.radians(15))],
                 background=np.array([0.1, 0.1, 0.1]))


def test_drawn_density_equals_the_density_at_the_hit_and_mis_weights_sum_to_one():
    scene, prim = with_floor(_families_scene())
    ls = light_set(scene)
    assert ls.every and {f.kind for f in ls.families} == {"sphere", "area", "sun_disk", "mesh", "world"}
    rng = np.random.default_rng(1)
    x = rng.uniform([-1.5, -1.5, 0], [1.5, 1.5, 0], (512, 3))
    n = np.tile(UP, (len(x), 1))
    clo = Closures(Dual(n), Dual(n), None, [(Diffuse, Dual(np.full((len(x), 3), 0.8)))])
    S = ls.sample(x, n, n, np.full(len(x), prim), rng.random((len(x), ls.random_width)), clo)
    t_far = np.full(len(x), np.inf)
    checked = 0
    for fam, s in S:
        if not len(s) or fam is ls.mesh:
            continue
        # the same points, reached by a bounce along the sampled direction
        xs = x[s.vertex]
        lv = fam.vertex(s.light, s.local, Dual(xs))
        wi = lv.y.v if fam.distant else (lv.y.v - xs) / np.linalg.norm(lv.y.v - xs, axis=1, keepdims=True)
        pb = clo.take(s.vertex).pdf(wi)
        hits = ls.hits(xs, n[s.vertex], wi, t_far[s.vertex], np.arange(len(xs)), pb)
        for f2, h in hits:
            if f2 is not fam:
                continue
            same = s.light[h.vertex] == h.light
            close = np.linalg.norm(np.atleast_2d(s.local[h.vertex] - h.local), axis=1) < 1e-6
            sel = same & close
            if not sel.any():
                continue
            w_nee = s.weight[h.vertex[sel]]
            np.testing.assert_allclose(w_nee + h.weight[sel], 1.0, rtol=1e-9, atol=1e-12)
            checked += int(sel.sum())
    assert checked > 500


def test_densities_integrate_to_one():
    """∫ pdf_ω dω = 1 over the directions that reach each light, from points that see it whole:
    directions uniform in a cone around the light (its bounding sphere)."""
    scene = _families_scene()
    ls = light_set(scene)
    rng = np.random.default_rng(2)
    N = 200_000
    for p in (np.array([0.1, 0.0, 0.0]), np.array([-0.5, 0.6, 0.0])):
        for fam in ls.families:
            if fam.delta or fam is ls.mesh or fam.distant:
                continue
            for k in range(len(fam)):
                if fam.kind == "area":
                    if fam.spreads[k]:
                        continue          # sampled over its spread's clamp: integrates to 1 over less
                    c, rb = fam.c[k], 0.5 * np.hypot(fam.lu[k], fam.lv[k])
                else:
                    c, rb = fam.c[k], fam.r[k]
                axis = (c - p) / np.linalg.norm(c - p)
                cos_a = np.sqrt(1 - (rb / np.linalg.norm(c - p)) ** 2) - 1e-3
                a, b = frame(axis)
                z = 1 - rng.random(N) * (1 - cos_a)
                ph = rng.uniform(0, 2 * np.pi, N)
                sz = np.sqrt(1 - z * z)
                d = z[:, None] * axis + (sz * np.cos(ph))[:, None] * a + (sz * np.sin(ph))[:, None] * b
                x = np.tile(p, (N, 1))
                total = 0.0
                for r, li, t, local, cos_y in fam.intersect(x, d, np.full(N, np.inf)):
                    m = li == k
                    total += fam.pdf_w(li[m], x[r[m]], np.tile(UP, (int(m.sum()), 1)), d[r[m]], t[m], local[m]).sum()
                total *= 2 * np.pi * (1 - cos_a) / N
                assert total == pytest.approx(1.0, rel=0.01), (fam.kind, fam.names[k], total)


def test_power_heuristic():
    a, b = np.array([1.0, 2.0, 0.0, 0.0]), np.array([1.0, 1.0, 3.0, 0.0])
    np.testing.assert_allclose(power_heuristic(a, b) + power_heuristic(b, a), [1, 1, 1, 2])
    np.testing.assert_allclose(power_heuristic(a, b)[:3], [0.5, 0.8, 0.0])


def test_spherical_rectangle_solid_angle_and_uniformity():
    rng = np.random.default_rng(3)
    o = np.array([[0.3, -0.2, 0.0]])
    s, ex, ey = np.array([[-0.5, -0.4, 1.0]]), np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]])
    S, _ = spherical_rectangle(o, s, ex, ey, np.array([1.2]), np.array([0.9]))
    # solid angle by quadrature
    t, w = gl(200, 0, 1)
    A, B = np.meshgrid(t, t, indexing="ij")
    P = s[0] + 1.2 * A.ravel()[:, None] * ex[0] + 0.9 * B.ravel()[:, None] * ey[0]
    v = P - o[0]
    r = np.linalg.norm(v, axis=1)
    ref = np.sum((w[:, None] * w[None]).ravel() * 1.08 * v[:, 2] / r ** 3)
    assert S[0] == pytest.approx(ref, rel=1e-9)
    # uniform in solid angle: the mean of ω_z over samples is (1/S) ∫ ω_z dω
    u = rng.random((200_000, 2))
    _, pts = spherical_rectangle(np.repeat(o, len(u), 0), np.repeat(s, len(u), 0), np.repeat(ex, len(u), 0),
                                 np.repeat(ey, len(u), 0), np.full(len(u), 1.2), np.full(len(u), 0.9), u)
    assert np.all((pts[:, 0] >= -0.5 - 1e-9) & (pts[:, 0] <= 0.7 + 1e-9) & (np.abs(pts[:, 2] - 1) < 1e-12))
    wz = (pts - o)[:, 2] / np.linalg.norm(pts - o, axis=1)
    ref_wz = np.sum((w[:, None] * w[None]).ravel() * 1.08 * v[:, 2] ** 2 / r ** 4) / S[0]
    assert wz.mean() == pytest.approx(ref_wz, abs=4 * wz.std() / np.sqrt(len(wz)))


# ------------------------------------------------------------------ the whole integrator
def floor_scene(**lights):
    V, T = grid(4, 12.0)
    m = np.eye(4)
    m[:3, 3] = [0.2, -0.3, 6.0]
    cam = Camera(resolution_x=24, resolution_y=16, matrix_world=m, lens=30)
    box = Mesh("Box", np.array([[-0.5, -0.5, 0.6], [0.5, -0.5, 0.6], [0.5, 0.5, 0.6], [-0.5, 0.5, 0.6]]) + [0.6, 0, 0],
               [[0, 1, 2], [0, 2, 3]], material=[1, 1])
    return Scene(cam, [Mesh("Floor", V, T), box], [Material("f"), Material("b", albedo=[0.6, 0.3, 0.2])], **lights)


def test_mis_bounces_alone_and_next_event_alone_agree():
    """The same light found by next-event estimation only (MIS off), and by both with MIS: one
    expectation (the images agree within noise; MIS lowers the noise of a large close light)."""
    M = np.eye(4)
    M[:3, 3] = [0.3, 0.2, 1.4]
    imgs = {}
    for mis in (True, False):       # one bounce: MIS at the camera vertex, whose bounce continues
        sc = floor_scene(area_lights=[AreaLight("A", M, size=2.0, power=300, mis=mis)])
        imgs[mis] = render_radiance(sc, spp=256, seed=4, max_bounces=1)
    rel = np.abs(imgs[True].mean() / imgs[False].mean() - 1)
    assert rel < 0.005, rel
    # emissive quad: only bounces find it (emission_sampling NONE) vs both
    q = np.array([[-0.6, -0.6, 1.5], [0.6, -0.6, 1.5], [0.6, 0.6, 1.5], [-0.6, 0.6, 1.5]])
    out = {}
    for mode in ("NONE", "AUTO"):
        sc = floor_scene()
        sc.meshes.append(Mesh("E", q, [[0, 1, 2], [0, 2, 3]], material=[2, 2]))
        sc.materials.append(Material("e", albedo=np.zeros(3), emission=np.full(3, 3.0), emission_sampling=mode))
        out[mode] = render_radiance(sc, spp=256, seed=4)
    assert abs(out["NONE"].mean() / out["AUTO"].mean() - 1) < 0.02


def test_power_gradient_is_exactly_I_over_P_for_every_family():
    M = np.eye(4)
    M[:3, 3] = [0.3, 0.2, 1.4]
    d = np.array([0.3, 0.2, -1.0]) / np.linalg.norm([0.3, 0.2, -1.0])
    sc = floor_scene(area_lights=[AreaLight("A", M, power=100, d_power=100)],
                     point_lights=[PointLight("P", [1, -1, 2], 100, radius=0.3, d_power=100)],
                     spot_lights=[SpotLight("S", [-1, 0, 2], 100, radius=0.2, d_power=100)],
                     sun_lights=[SunLight("U", d, 1.0, angle=0.1, d_strength=1.0)],
                     background=np.full(3, 0.2), d_background=np.full(3, 0.2))
    P = render_passes(SceneState(sc), Settings(spp=16, seed=1, max_bounces=1), ["grad_interior", "grad_pathwarp"])
    np.testing.assert_allclose(P["grad_interior"], P["radiance"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(P["grad_pathwarp"], P["radiance"], rtol=1e-9, atol=1e-12)


def test_one_light_chosen_per_vertex_matches_every_light(monkeypatch):
    import core.lights as L
    lights = [PointLight(f"P{i}", [np.cos(i) * 2, np.sin(i) * 2, 1.5 + 0.1 * i], 50.0 + 20 * i, radius=0.1 * (i % 3))
              for i in range(8)]
    many = floor_scene(point_lights=lights)
    monkeypatch.setattr(L, "EVERY_LIGHT_MAX", 4)
    st = SceneState(many)
    assert not st.lights.every and st.lights.random_width == 1 + 2
    img = render_radiance(st, spp=256, seed=2)
    monkeypatch.setattr(L, "EVERY_LIGHT_MAX", 100)
    st_all = SceneState(many)
    assert st_all.lights.every
    ref = render_radiance(st_all, spp=64, seed=2)
    assert abs(img.mean() / ref.mean() - 1) < 0.01


def test_delta_lights_at_every_point_equal_the_gathered_terms(monkeypatch):
    """Where most points have a delta light's sample, :meth:`LightSet.reflected` evaluates the
    terms at every point and zeroes the others (``DENSE_SHARE``): every pass is the same bit for
    bit as with the points gathered, on delta lights some points do not see (a spot's cone, the
    box's shadow, a light below a tilted floor part) and with a bounce; and a point with no
    sample where the terms are not finite (at the light itself) gets 0."""
    import core.lights as L
    d = np.array([0.3, 0.2, -1.0]) / np.linalg.norm([0.3, 0.2, -1.0])
    sc = floor_scene(point_lights=[PointLight("P", [1, -1, 2], 100, d_power=30), PointLight("Q", [-1, 1, 0.4], 60)],
                     spot_lights=[SpotLight("S", [-1, 0, 2], 100, spot_size=0.6)], sun_lights=[SunLight("U", d, 1.0)])
    sc.meshes[1].velocity = np.tile([0.3, 0.1, 0.05], (4, 1))
    wanted = ["grad_interior", "grad_pathwarp", "flow", "velocity_path"]
    out = {}
    for share in (2.0, 0.0):                          # never dense, always dense
        monkeypatch.setattr(L, "DENSE_SHARE", share)
        out[share] = render_passes(SceneState(sc), Settings(spp=4, seed=3, max_bounces=1), wanted)
    for k in out[0.0]:
        np.testing.assert_array_equal(out[0.0][k], out[2.0][k], err_msg=k)
    assert np.abs(out[0.0]["grad_interior"]).max() > 0
    # the terms at a point on the light are inf/nan; it has no sample: 0, and the others as gathered
    sc, prim = with_floor(Scene(Camera(), [], [Material("m")], point_lights=[PointLight("P", [0.0, 0.0, 1e-300], 10)]))
    ls = light_set(sc)
    x = np.array([[0.0, 0.0, 1e-300], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [1.0, 1.0, 0.0]])
    n = np.tile(UP, (4, 1))
    S = ls.sample(x, n, n, np.full(4, prim))
    assert list(S[0][1].vertex) == [1, 2, 3]
    clo = Closures(Dual(n), Dual(n), None, [(Diffuse, Dual(np.full((4, 3), np.pi)))])
    monkeypatch.setattr(L, "DENSE_SHARE", 0.0)
    dense = ls.reflected(S, Dual(x), clo, np.array([1.0]))
    monkeypatch.setattr(L, "DENSE_SHARE", 2.0)
    gathered = ls.reflected(S, Dual(x), clo, np.array([1.0]))
    assert np.all(np.isfinite(dense.v)) and np.all(dense.v[0] == 0)
    np.testing.assert_array_equal(dense.v, gathered.v)
    np.testing.assert_array_equal(dense.d, gathered.d)


def test_bad_lights_are_named():
    def bad(**kw):
        return Scene(Camera(), [], [Material()], **kw)
    cases = [
        (dict(point_lights=[PointLight("L1", radius=-1.0)]), "point light 'L1': radius"),
        (dict(spot_lights=[SpotLight("S1", spot_size=4.0)]), "spot light 'S1': spot_size"),
        (dict(spot_lights=[SpotLight("S2", spot_blend=1.5)]), "spot light 'S2': spot_blend"),
        (dict(area_lights=[AreaLight("A1", shape="TRIANGLE")]), "area light 'A1': shape"),
        (dict(area_lights=[AreaLight("A2", size=0.0)]), "area light 'A2': zero size"),
        (dict(area_lights=[AreaLight("A3", spread=0.0)]), "area light 'A3': spread"),
        (dict(area_lights=[AreaLight("A4", power=np.nan)]), "area light 'A4': power is not finite"),
        (dict(sun_lights=[SunLight("U1", angle=4.0)]), "sun light 'U1': angle"),
        (dict(environment=Environment("Env", image=np.full((4, 8, 3), np.inf))), "environment 'Env'"),
    ]
    for kw, msg in cases:
        with pytest.raises(SceneError, match=msg.replace("(", r"\(")):
            bad(**kw).validate()
