"""The seed's quantities made exact on meshes (DESIGN §4, seed §2-3.7) and the interior term."""
import time

import numpy as np
import pytest

from core.analytic import moving_square
from core.divergence import face_divergence, grad_phi, tangential
from core.dual import Dual
from core.fd import fd_gradient
from core.geometry import Geometry
from core.passes import render_passes, render_radiance
from core.paths import shade
from core.settings import Settings
from core.pipeline import compute
from core.state import SceneState
from core.scene import AreaLight, Camera, Material, Mesh, PointLight, Scene, SpotLight, SunLight
from core.surface import surface_vertex
from scenes import corner, icosphere, lit_grid, with_fd


def corners(V, F):
    return V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]


# ---------------------------------------------------------------- seed §2.2: the 2-D triangle
@pytest.mark.parametrize("p", [0.5, 1.0, 2.0])
def test_2d_triangle_of_height_p(p):
    """I = p²/2 of f = p over the triangle (0,0),(1,0),(0,p) stretching linearly with p:
    dI/dp = p = interior p/2 + boundary p/2, and ∫∇·(f v) = p/2 with v = (0, y/p)."""
    X = np.array([[0, 0, 0], [1, 0, 0], [0, p, 0.0]])
    V = np.array([[0, 0, 0], [0, 0, 0], [0, 1, 0.0]])          # ∂H/∂p: the apex rises
    F = np.array([[0, 1, 2]])
    gphi = grad_phi(*corners(X, F))
    div = face_divergence(gphi, V[F])[0]
    area = 0.5 * p
    # v(x) = Σ φ_v V_v = (0, y/p): check at a few interior points
    b = np.array([[0.2, 0.3, 0.5], [0.6, 0.1, 0.3]])
    x = b @ X
    np.testing.assert_allclose(b @ V, np.column_stack([np.zeros(2), x[:, 1] / p, np.zeros(2)]))
    f = p
    interior = 1.0 * area                       # ∫ ∂f/∂p dA
    warp = f * div * area                       # ∫ ∇·(f v) dA, f constant on the face
    assert div == pytest.approx(1 / p, rel=1e-14)
    assert interior == pytest.approx(p / 2) and warp == pytest.approx(p / 2)
    assert interior + warp == pytest.approx(p)  # = dI/dp


# ---------------------------------------------------------------- seed §3.3: expanding sphere
def test_expanding_icosphere_tangential_velocity_shrinks_divergence_is_area_growth():
    rdot = 0.7
    tang = []
    for k in range(4):
        v, f = icosphere(k)
        V = rdot * v                                        # radius grows: V = ṙ x/r (r = 1)
        a, b, c = corners(v, f)
        n = np.cross(b - a, c - a); n /= np.linalg.norm(n, axis=1, keepdims=True)
        div = face_divergence(grad_phi(a, b, c), V[f])
        np.testing.assert_allclose(div, 2 * rdot, rtol=1e-12)   # (dA/dp)/A = 2ṙ/r, every face
        bary = np.array([0.6, 0.3, 0.1])                    # an off-centre point of each face
        Vx = np.einsum("k,fkd->fd", bary, V[f])
        tang.append(np.abs(np.linalg.norm(tangential(Vx, n), axis=1)).max())
    ratios = np.array(tang[:-1]) / np.array(tang[1:])
    assert ratios[0] > 1.5 and np.all(ratios[1:] > 1.85), tang   # O(face size): halves per subdivision
    assert tang[-1] < 0.05 * rdot


# ---------------------------------------------------------------- seed §3.5 + rigid motion
def test_rigid_motion_has_zero_divergence(rng):
    v, f = icosphere(2)
    v = v * [1.0, 2.0, 0.5] + [3, -1, 2]                     # an ellipsoid off the origin
    w = rng.normal(size=3)
    W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    V = v @ W.T + rng.normal(size=3)                        # rotation + translation
    div = face_divergence(grad_phi(*corners(v, f)), V[f])
    assert np.abs(div).max() < 1e-12 * np.abs(V).max()


# ---------------------------------------------------------------- seed §3.6 (corrected)
def test_hemisphere_field_divergence_is_2cos_theta_and_integrates_to_2pi():
    v, f = icosphere(5)
    keep = np.all(v[f][:, :, 2] >= -1e-12, axis=1)           # upper hemisphere (z up)
    f = f[keep]
    theta = np.arccos(np.clip(v[:, 2], -1, 1))
    phi = np.arctan2(v[:, 1], v[:, 0])
    e_theta = np.column_stack([np.cos(theta) * np.cos(phi), np.cos(theta) * np.sin(phi), -np.sin(theta)])
    W = np.sin(theta)[:, None] * e_theta                     # W = sinθ e_θ
    a, b, c = corners(v, f)
    div = face_divergence(grad_phi(a, b, c), W[f])
    cen = (a + b + c) / 3
    cos_t = cen[:, 2] / np.linalg.norm(cen, axis=1)
    assert np.abs(div - 2 * cos_t).max() < 0.02              # pointwise 2 cos θ (not 1)
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    assert np.sum(div * area) == pytest.approx(2 * np.pi, rel=2e-3)   # = flux through the equator


# ---------------------------------------------------------------- seed §3.2: two spheres
def test_two_spheres_path_velocity():
    """S2 rotates, S1 is still: the path (x1 ∈ S1, x2 ∈ S2) has velocity (0, 0, v), v ⟂ n(x2)."""
    v1, f1 = icosphere(3)
    v2, f2 = icosphere(3)
    c2 = np.array([2.0, 0, 0])
    v2 = v2 + c2
    w = np.array([0, 0, 1.5])
    V1 = np.zeros_like(v1)
    V2 = np.cross(w, v2 - c2)
    scene = Scene(None, [Mesh("S1", v1, f1, velocity=V1), Mesh("S2", v2, f2, velocity=V2)])
    geom = Geometry(scene)
    i1, i2 = 7, len(f1) + 11
    bary = np.array([[0.3, 0.3, 0.4]])
    for prim, expect_zero in ((i1, True), (i2, False)):
        sv = surface_vertex(geom, np.array([prim]), bary, -geom.face_normal[[prim]], ("material",))
        v = tangential(sv.V.v, geom.face_normal[[prim]])
        if expect_zero:
            assert np.all(v == 0)
        else:
            assert np.linalg.norm(v) > 0.1
            assert abs(np.dot(v[0], geom.face_normal[prim])) < 1e-12
            # on the mesh the rigid velocity is tangent up to O(face size)
            np.testing.assert_allclose(v[0], sv.V.v[0], atol=0.05 * np.linalg.norm(sv.V.v[0]))


# ---------------------------------------------------------------- the two routes agree
PW_SCENES = ["rotate", "deform", "scale", "camera", "light"]


@pytest.mark.parametrize("kind", PW_SCENES)
def test_pathwarp_equals_interior_per_pixel(kind):
    st = SceneState(lit_grid(kind, 0.0, size=6.0))          # small grid: silhouettes in view too
    P = render_passes(st, Settings(spp=16, seed=2), ["grad_interior", "grad_pathwarp"])
    gi, gp = P["grad_interior"], P["grad_pathwarp"]
    assert np.abs(gi).max() > 1e-3
    np.testing.assert_allclose(gp, gi, rtol=0, atol=1e-12 * np.abs(gi).max())


@pytest.mark.parametrize("kind", ["deform", "rotate", "camera", "mapping"])
@pytest.mark.parametrize("bounces", [0, 1])
def test_pathwarp_equals_interior_on_a_textured_glossy_surface(kind, bounces):
    """Textured Principled BSDF (metal + specular + diffuse, textured base colour and
    roughness): the seed's route slides the labels (Eulerian and directional derivatives reach
    the texels through the lookup), and still equals the material-form interior term."""
    from scenes import textured_glossy
    st = SceneState(textured_glossy(kind, 0.0, size=6.0))
    assert st.shading.uses_wo
    P = render_passes(st, Settings(spp=9, seed=2, max_bounces=bounces), ["grad_interior", "grad_pathwarp", "divergence_gv"])
    gi, gp = P["grad_interior"], P["grad_pathwarp"]
    assert np.abs(gi).max() > 1e-3
    np.testing.assert_allclose(gp, gi, rtol=0, atol=1e-11 * np.abs(gi).max())


def test_pathwarp_equals_interior_with_shadows_and_smooth_normals():
    v, f = icosphere(2)
    V = np.cross([0.2, 0.5, 0.1], v) + 0.3 * v + [0.1, 0, 0]   # rotating, growing, drifting
    n = v[f] / np.linalg.norm(v[f], axis=2, keepdims=True)
    sphere = Mesh("Ball", v * 0.7 + [0, 0, 1], f, material=np.ones(len(f), np.int32), velocity=V,
                  corner_normals=n, smooth=np.ones(len(f), bool))
    floor = Mesh("Floor", [[-4, -4, 0], [4, -4, 0], [4, 4, 0], [-4, 4, 0]], [[0, 1, 2], [0, 2, 3]])
    m = np.eye(4); m[:3, 3] = [0, -0.5, 6]
    scene = Scene(Camera(resolution_x=32, resolution_y=32, matrix_world=m),
                  [floor, sphere], [Material("f"), Material("b", albedo=[0.9, 0.2, 0.2])],
                  [PointLight("L", [1, 1, 4], 500, d_position=[0.2, 0, 0])])
    P = render_passes(SceneState(scene), Settings(spp=9, seed=1), ["grad_interior", "grad_pathwarp"])
    gi, gp = P["grad_interior"], P["grad_pathwarp"]
    np.testing.assert_allclose(gp, gi, rtol=0, atol=1e-11 * np.abs(gi).max())


def test_directional_derivatives_match_finite_differences_on_the_surface():
    """∂/∂t1, ∂/∂t2 of the shaded radiance (dual) against moving the point along the face."""
    v, f = icosphere(1)
    n = v[f] / np.linalg.norm(v[f], axis=2, keepdims=True)
    ball = Mesh("Ball", v, f, corner_normals=n, smooth=np.ones(len(f), bool))
    m = np.eye(4); m[2, 3] = 4
    scene = Scene(Camera(resolution_x=8, resolution_y=8, matrix_world=m), [ball], [Material()],
                  [PointLight("L", [1, 2, 3], 100)])
    st = SceneState(scene)
    prim = np.array([3, 7, 15]); prim = prim[st.geom.face_normal[prim, 2] > -2]
    bary = np.tile([0.3, 0.3, 0.4], (len(prim), 1))
    inc = -st.geom.face_normal[prim]
    sv = surface_vertex(st.geom, prim, bary, inc, ("eulerian", "t1", "t2"))
    L = shade(st, prim, sv.x, sv.ng, sv.ns, np.array([1.0, 0, 0]))
    for k, t in ((1, sv.t1), (2, sv.t2)):
        np.testing.assert_allclose(L.d[k], _shade_moved_along(st, prim, sv, t), rtol=1e-6, atol=1e-9)


def _shade_moved_along(st, prim, sv, t, eps=1e-6):
    """The central difference of the shaded radiance when the points of ``sv`` move along ``t``
    on their faces (the shading normal read again at the moved barycentrics)."""
    vals = []
    for sgn in (1, -1):
        x = sv.x.v + sgn * eps * t
        b = st.geom.barycentric(prim, x)
        ns = st.geom.shading_normal(prim, b) * sv.flip
        vals.append(shade(st, prim, Dual(x), Dual(sv.ng.v), Dual(ns)).v)
    return (vals[0] - vals[1]) / (2 * eps)


def test_sliding_along_the_path_velocity_is_the_weighted_face_frame_slides():
    """The ``"velocity"`` kind (the seed's route slides every vertex along its own path velocity
    in one tangent) is ``Σ_j ⟨V, t_j⟩`` times the ``t_j`` slides in every field of the vertex
    and in the shaded radiance, and matches moving the point along ``v`` on the surface."""
    v, f = icosphere(1)
    n = v[f] / np.linalg.norm(v[f], axis=2, keepdims=True)
    vel = np.cross(v, [0.2, 0.5, 1.0]) + 0.3 * v                 # turning and growing
    ball = Mesh("Ball", v, f, corner_normals=n, smooth=np.ones(len(f), bool), velocity=vel)
    m = np.eye(4); m[2, 3] = 4
    scene = Scene(Camera(resolution_x=8, resolution_y=8, matrix_world=m), [ball], [Material()],
                  [PointLight("L", [1, 2, 3], 100)])
    st = SceneState(scene)
    prim = np.array([3, 7, 15])
    bary = np.array([[0.3, 0.3, 0.4], [0.6, 0.1, 0.3], [0.2, 0.5, 0.3]])
    inc = -st.geom.face_normal[prim]
    sv = surface_vertex(st.geom, prim, bary, inc, ("eulerian", "t1", "t2", "velocity"))
    w1, w2 = (np.einsum("md,md->m", sv.V.v, t)[:, None] for t in (sv.t1, sv.t2))
    assert np.abs(w1).min() > 0.05 and np.abs(w2).min() > 0.05    # a slide with both directions
    for field in (sv.x, sv.labels, sv.V, sv.ns):
        np.testing.assert_allclose(field.d[3], w1 * field.d[1] + w2 * field.d[2], rtol=0, atol=1e-14)
    L = shade(st, prim, sv.x, sv.ng, sv.ns, np.array([1.0, 0, 0, 0]))
    np.testing.assert_allclose(L.d[3], w1 * L.d[1] + w2 * L.d[2], rtol=1e-12, atol=1e-14)
    vt = tangential(sv.V.v, st.geom.face_normal[prim])
    np.testing.assert_allclose(L.d[3], _shade_moved_along(st, prim, sv, vt), rtol=1e-6, atol=1e-9)


# ---------------------------------------------------------------- interior vs exact and fd
def _rel(g, ref):
    return float(np.sqrt(np.mean((g - ref) ** 2) / np.mean(ref ** 2)))


def test_interior_converges_on_emitting_squares_and_misses_the_boundary_term(capsys):
    rows = []
    for kind in ("x", "depth", "occluder"):
        a = moving_square(kind)
        exact = a.exact()
        st = SceneState(a.scene(fd_step=0.01))
        for spp in (4, 16, 64, 256):
            t0 = time.perf_counter()
            P = render_passes(st, Settings(spp=spp, seed=11), ["grad_interior", "grad_pathwarp"])
            t_int = time.perf_counter() - t0
            t0 = time.perf_counter()
            g_fd = fd_gradient(st.scene.fd_states, spp=spp, seed=11)
            t_fd = time.perf_counter() - t0
            rows.append((kind, spp, _rel(P["grad_interior"], exact), _rel(P["grad_pathwarp"], exact),
                         _rel(g_fd, exact), t_int, t_fd))
    with capsys.disabled():
        print("\nscene            spp  interior  pathwarp   fd      (rel. RMSE vs exact)  s(int+pw)  s(fd)")
        for r in rows:
            print(f"square_{r[0]:9s} {r[1]:4d}  {r[2]:8.4f}  {r[3]:8.4f}  {r[4]:7.4f}  {r[5]:21.3f}  {r[6]:.3f}")
    by = {(r[0], r[1]): r for r in rows}
    for kind in ("x", "depth"):
        errs = [by[(kind, s)][2] for s in (4, 16, 64, 256)]
        assert all(b < a / 2 for a, b in zip(errs, errs[1:])), errs
        assert errs[-1] < 0.03
    occ = [by[("occluder", s)] for s in (4, 16, 64, 256)]
    assert all(r[2] == pytest.approx(1.0) for r in occ)        # interior term: exactly 0 there
    assert occ[-1][4] < 0.15 and occ[-1][4] < occ[0][4] / 4     # while fd converges


@pytest.mark.parametrize("kind", ["rotate", "deform", "scale", "camera", "light"])
def test_interior_matches_fd_without_visibility_changes(kind):
    """With no silhouette or shadow edge in view the interior term is all of dI/dp."""
    scene = with_fd(lit_grid, kind, 1e-3)
    fd = fd_gradient(scene.fd_states, spp=1024, seed=3)
    st = SceneState(scene)
    errs = [np.sqrt(np.mean((render_passes(st, Settings(spp=spp, seed=5), ["grad_interior"])["grad_interior"] - fd) ** 2))
            for spp in (16, 64, 256)]
    scale = max(np.sqrt(np.mean(fd ** 2)), 0.05)  # "scale": dI/dp = 0 exactly (the plane slides in itself)
    assert errs[1] < errs[0] / 2 and errs[2] < errs[1] / 2, errs
    assert errs[2] < 0.1 * scale


# ---------------------------------------------------------------- leave out, stiff cases
def test_a_parameter_that_moves_nothing_gives_exact_zero_without_dual_work():
    scene = lit_grid("static", 0.0)
    res = compute(scene, estimators=("INTERIOR", "PATHWARP"), spp=4)
    assert np.all(res.passes["grad_interior"] == 0) and np.all(res.passes["grad_pathwarp"] == 0)
    assert any("moves nothing" in s for s in res.report["left_out"])
    assert "interior" not in res.report["seconds"]["stages_thread_sum"]


def test_shading_only_parameter_gives_the_shading_term_exactly():
    scene = with_fd(lit_grid, "light", 1e-3)
    res = compute(scene, estimators=("INTERIOR", "FD"), spp=16)
    np.testing.assert_allclose(res.passes["grad_interior"], res.passes["grad_fd"], rtol=1e-4, atol=1e-6)
    assert np.all(res.passes["flow"] == 0) and np.all(res.passes["divergence"] == 0)


def test_grazing_surfaces_and_slivers_give_finite_passes():
    # a plane seen almost edge-on, plus sliver triangles, all moving
    m = np.eye(4)
    a = np.deg2rad(89.9)
    m[:3, :3] = [[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]
    m[:3, 3] = [0, -5, 0.01]
    plane = Mesh("Grazed", [[-5, -5, 0], [5, -5, 0], [5, 50, 0], [-5, 50, 0]], [[0, 1, 2], [0, 2, 3]],
                 velocity=[[0.1, 0.2, 0.05]] * 4)
    sliver = Mesh("Sliver", [[-1, 2, 0.001], [1, 2, 0.001], [0, 2 + 1e-7, 0.002]], [[0, 1, 2]],
                  velocity=[[0, 0, 1], [0, 1, 0], [1, 0, 0]])
    scene = Scene(Camera(resolution_x=24, resolution_y=16, matrix_world=m), [plane, sliver], [Material()],
                  [PointLight("L", [0, 3, 1], 100)])
    res = compute(scene, estimators=("INTERIOR", "PATHWARP"), spp=4)
    for name, img in res.passes.items():
        assert np.all(np.isfinite(img)), name


# ---------------------------------------------------------------- bounces
def _ball_on_floor(smooth=True):
    v, f = icosphere(2)
    V = np.cross([0.2, 0.5, 0.1], v) + 0.3 * v + [0.1, 0, 0]
    n = v[f] / np.linalg.norm(v[f], axis=2, keepdims=True)
    ball = Mesh("Ball", v * 0.7 + [0, 0, 1], f, material=np.ones(len(f), np.int32), velocity=V,
                corner_normals=n if smooth else None, smooth=np.ones(len(f), bool) if smooth else None)
    floor = Mesh("Floor", [[-4, -4, 0], [4, -4, 0], [4, 4, 0], [-4, 4, 0]], [[0, 1, 2], [0, 2, 3]])
    m = np.eye(4); m[:3, 3] = [0, -0.5, 6]
    return Scene(Camera(resolution_x=32, resolution_y=32, matrix_world=m), [floor, ball],
                 [Material("f"), Material("b", albedo=[0.9, 0.2, 0.2])],
                 [PointLight("L", [1, 1, 4], 500, d_position=[0.1, 0.2, 0])])


@pytest.mark.parametrize("bounces", [1, 2])
def test_pathwarp_equals_interior_with_bounces(bounces):
    st = SceneState(_ball_on_floor())
    P = render_passes(st, Settings(spp=9, seed=1, max_bounces=bounces), ["grad_interior", "grad_pathwarp", "velocity_path_b2"])
    gi, gp = P["grad_interior"], P["grad_pathwarp"]
    np.testing.assert_allclose(gp, gi, rtol=0, atol=1e-11 * np.abs(gi).max())
    assert np.abs(P["velocity_path_b2"]).max() > 0       # second vertices on the moving ball
    direct = render_passes(st, Settings(spp=9, seed=1), ["grad_interior"])["grad_interior"]
    assert np.abs(gi - direct).max() > 1e-3 * np.abs(gi).max()   # the bounce changes the answer


@pytest.mark.parametrize("kind", ["tilt", "light"])
def test_interior_with_a_bounce_matches_fd(kind):
    """Wall-to-floor interreflection, nothing changing visibility: interior = dI/dp, bounce included."""
    from scenes import corner
    scene = with_fd(corner, kind, 1e-3)
    fd = fd_gradient(scene.fd_states, spp=1024, seed=3, max_bounces=1)
    fd_direct = fd_gradient(scene.fd_states, spp=256, seed=3, max_bounces=0)
    bounce_part = np.sqrt(np.mean((fd - fd_direct) ** 2))
    st = SceneState(scene)
    errs = [np.sqrt(np.mean((render_passes(st, Settings(spp=spp, seed=5, max_bounces=1), ["grad_interior"])["grad_interior"] - fd) ** 2))
            for spp in (16, 64, 256)]
    assert errs[2] < errs[0] / 2.5, errs
    assert errs[2] < 0.3 * bounce_part, (errs, bounce_part)


@pytest.mark.parametrize("kind,spp,tol", [("roughness", 16, 1e-4), ("metallic", 16, 1e-9), ("mapping", 16, 0.01),
                                          ("deform", 64, 0.02)])
def test_interior_matches_fd_on_a_textured_glossy_surface(kind, spp, tol):
    """Material parameters as p (roughness, metallic, a Mapping node's location) and a deforming
    textured surface: no visibility change, so grad_interior is all of dI/dp.  With common
    random numbers and nothing moving but a material parameter, fd differentiates the same
    per-sample estimate: agreement to O(h²) (and the kinks of the tables / of Linear texel
    interpolation: 0.4 % for the sliding texture); the deforming surface needs samples."""
    from scenes import textured_glossy
    scene = with_fd(textured_glossy, kind, 1e-3)
    fd = fd_gradient(scene.fd_states, spp=spp, seed=3)
    gi = render_passes(SceneState(scene), Settings(spp=spp, seed=3), ["grad_interior"])["grad_interior"]
    scale = np.sqrt(np.mean(fd ** 2))
    assert scale > 0.1
    assert np.sqrt(np.mean((gi - fd) ** 2)) < tol * scale, (np.sqrt(np.mean((gi - fd) ** 2)), scale)


def test_radiance_with_bounces_is_brighter_and_deterministic():
    from scenes import corner
    st = SceneState(corner("light", 0.0))
    a = render_radiance(st, spp=16, seed=2, max_bounces=1)
    b = render_radiance(st, spp=16, seed=2, threads=1, max_bounces=1)
    np.testing.assert_array_equal(a, b)
    assert a.mean() > 1.05 * render_radiance(st, spp=16, seed=2).mean()


# ---------------------------------------------------------------- light vertices (issue 9)
def _lit_corner(p):
    """The corner scene (a wall tilting back: material-fixed boundaries) under every light family
    with a size, each moving or changing size with p, plus an emissive quad and the world."""
    sc = corner("tilt", p)
    a = 0.3 + 0.1 * p
    R = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    dR = 0.1 * np.array([[0, 0, 0], [0, -np.sin(a), -np.cos(a)], [0, np.cos(a), -np.sin(a)]])
    M, dM = np.eye(4), np.zeros((4, 4))
    M[:3, :3], dM[:3, :3] = R, dR
    M[:3, 3], dM[:3, 3] = [1.5 + 0.2 * p, -2.5, 3.0], [0.2, 0, 0]
    M2 = M.copy()
    M2[:3, 3] = [-1.8, -3.0, 2.5]
    dM2 = dM.copy()
    dM2[:3, 3] = 0
    sc.area_lights = [AreaLight("Rect", M, dM, shape="RECTANGLE", size=1.0 + 0.2 * p, size_y=0.6, d_size=0.2,
                                power=300),
                      AreaLight("Ell", M2, dM2, shape="ELLIPSE", size=0.8, size_y=0.5, spread=np.radians(80) + 0.1 * p,
                                d_spread=0.1, power=200)]
    sc.point_lights = [PointLight("Soft", [0.5, -2.0, 3.0], 300, radius=0.3 + 0.1 * p, d_radius=0.1,
                                  d_position=[0.1, 0.2, 0]),
                       PointLight("Ball", [-0.5, -1.5, 2.0], 200, radius=0.4, soft_falloff=False,
                                  d_position=[0.2, -0.1, 0.1])]
    sc.spot_lights = [SpotLight("Spot", [0.0, -4.0, 3.5], 400, radius=0.2, matrix=R, d_matrix=dR,
                                spot_size=1.2 + 0.1 * p, d_spot_size=0.1, spot_blend=0.3)]
    d = np.array([0.2, 0.5, -1.0]) / np.linalg.norm([0.2, 0.5, -1.0])
    sc.sun_lights = [SunLight("Sun", d, 1.0, angle=0.2 + 0.05 * p, d_angle=0.05)]
    sc.background = np.array([0.05, 0.06, 0.08])
    q = np.array([[-3, -1, 2.5], [-2, -1, 2.5], [-2, -1.2, 3.3], [-3, -1.2, 3.3]])
    sc.meshes.append(Mesh("Emitter", q, [[0, 1, 2], [0, 2, 3]], material=np.full(2, len(sc.materials)),
                          velocity=np.tile([0.1, 0.0, 0.05], (4, 1))))
    sc.materials.append(Material("emit", albedo=np.zeros(3), emission=np.full(3, 4.0)))
    return sc


@pytest.mark.parametrize("bounces", [0, 1, 2])
def test_pathwarp_equals_interior_with_light_vertices(bounces):
    """Every sampled light point is a path vertex: the seed's route moves it with the normal part
    of its velocity and slides it along the light (seed §3.7), and must equal the material form."""
    st = SceneState(_lit_corner(0.0))
    P = render_passes(st, Settings(spp=4, seed=3, max_bounces=bounces), ["grad_interior", "grad_pathwarp"])
    gi, gp = P["grad_interior"], P["grad_pathwarp"]
    assert np.abs(gi).max() > 1e-3
    np.testing.assert_allclose(gp, gi, rtol=0, atol=1e-11 * np.abs(gi).max())


def test_face_table_rates_match_finite_differences_of_the_moved_mesh(rng):
    """The per-face quantities the material tangent uses (core.geometry.FaceTable), built once per
    scene state: ṅ_f = −Σ_v ⟨n_f, V_v⟩ ∇φ_v and J̇ = Σ_v ⟨V_v, ∇φ_v⟩ against central differences
    of the face normal and the area of the mesh moved by ±h V (float64 throughout: ∇φ is the
    barycentric map of every hit, and ṅ_f, J̇ are first derivatives computed exactly)."""
    v, f = icosphere(1)
    v = v * [1.0, 1.6, 0.7] + [0.3, -0.2, 2.0]
    V = rng.normal(size=v.shape)
    def geom(X):
        return Geometry(Scene(Camera(), [Mesh("Ball", X, f, velocity=V)], [Material()], []))
    g = geom(v)
    h = 1e-6
    gp, gm = geom(v + h * V), geom(v - h * V)
    np.testing.assert_allclose(g.faces.ndot, (gp.face_normal - gm.face_normal) / (2 * h), rtol=0, atol=1e-7)
    np.testing.assert_allclose(g.faces.jdot, (gp.area - gm.area) / (2 * h) / g.area, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(g.faces.rot, np.cross(g.face_normal, g.faces.ndot), atol=1e-15)
    # barycentrics by ∇φ: points built from known labels come back to 1e-14
    prim = rng.integers(0, len(g), 50)
    b = rng.random((50, 3)); b /= b.sum(1, keepdims=True)
    a0, b0, c0 = g.corners(prim)
    X = b[:, :1] * a0 + b[:, 1:2] * b0 + b[:, 2:3] * c0 + 0.3 * g.face_normal[prim]   # off the plane
    np.testing.assert_allclose(g.barycentric(prim, X), b, atol=1e-14)
