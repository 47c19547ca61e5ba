"""The boundary term (edge sampling) and the unbiased total (DESIGN §5; issue 5)."""
import time

import numpy as np
import pytest

from core.analytic import ANALYTIC_SCENES, SQUARE_KINDS
from core.edges import mesh_edges, silhouettes
from core.fd import fd_gradient
from core.geometry import Geometry
from core.pipeline import compute
from core.scene import Camera, FDStates, Material, Mesh, Scene
from scenes import icosphere, scaled

SPPS = (16, 64, 256)


def _rel(g, ref):
    return float(np.sqrt(np.mean((g - ref) ** 2) / np.mean(ref ** 2)))


def _series(name, spps=SPPS, seed=3):
    a = ANALYTIC_SCENES[name]()
    exact = a.exact()
    rows = []
    for spp in spps:
        t0 = time.perf_counter()
        r = compute(a.scene(), estimators=("TOTAL", "BOUNDARY", "INTERIOR"), spp=spp, seed=seed)
        rows.append(dict(spp=spp, seconds=time.perf_counter() - t0, total=_rel(r.passes["grad_total"], exact),
                         boundary=r.passes["grad_boundary"], interior=r.passes["grad_interior"]))
    return a, exact, rows


BOUNDARY_ONLY = [k for k, (emitter, _, _) in SQUARE_KINDS.items() if not emitter] + ["shadow"]


@pytest.mark.parametrize("name", [f"square_{k}" for k in SQUARE_KINDS] + ["shadow_square", "sun_shadow_square",
                                                                        "crossing_quad"])
def test_total_converges_to_the_exact_gradient(name, capsys):
    a, exact, rows = _series(name)
    with capsys.disabled():
        print(f"\n{name:24s} " + "  ".join(f"spp {r['spp']:3d}: {r['total']:.4f} ({r['seconds']:.2f}s)" for r in rows))
    errs = [r["total"] for r in rows]
    assert errs[-1] < 0.05, errs
    assert errs[1] < errs[0] and errs[2] < errs[1] and errs[2] < errs[0] / 4, errs   # ≥ 2x per 4x spp overall
    emitter = name in ("square_x", "square_depth")
    last = rows[-1]
    if emitter:
        # emitter over black: L_b = 0, the boundary term vanishes exactly
        assert np.all(last["boundary"] == 0)
    else:
        # boundary-only scenes: the interior term is (nearly) nothing, grad_boundary is the answer
        # (a square sinking into the floor moves in depth too: there the interior term is part of it)
        assert _rel(last["boundary"], exact) < 0.05 or name in ("square_camera", "crossing_quad")


def test_boundary_alone_matches_the_exact_boundary_part():
    # the camera-moving case splits differently: the background's interior part cancels the
    # u_b part of the boundary term, so there only the total is exact
    for name in ("square_occluder", "square_occluder_rotate", "square_occluder_depth", "shadow_square",
                 "sun_shadow_square"):
        a = ANALYTIC_SCENES[name]()
        r = compute(a.scene(), estimators=("BOUNDARY",), spp=64, seed=5)
        assert _rel(r.passes["grad_boundary"], a.exact()) < 0.02, name


def test_silhouettes_of_open_and_closed_meshes():
    v, f = icosphere(1)
    g = Geometry(Scene(None, [Mesh("Ball", v, f), Mesh("Square", [[0, 0, 3], [1, 0, 3], [1, 1, 3], [0, 1, 3]],
                                                           [[0, 1, 2], [0, 2, 3]])]))
    e = mesh_edges(g)
    assert len(e) == 120 + 5                         # closed icosphere: 3F/2 edges; square: 5
    assert np.sum(e.f1 < 0) == 4                     # only the square's rim is open
    sil = silhouettes(g, e, point=np.array([0.0, 0.0, 10.0]))
    ball = sil.f0 < len(f)
    assert 0 < ball.sum() < 60 and np.sum(~ball) == 4   # the ball's rim, and the square's boundary
    # the opposite vertex marks the occluder side: it is never on the edge itself
    assert np.all((sil.q != sil.a) & (sil.q != sil.b))


def test_closed_mesh_in_front_of_itself_matches_fd():
    """One closed mesh of two balls, one partly behind the other, moving and growing over an
    emitter: the rear ball's silhouette is partly hidden by the front one."""
    v, f = icosphere(2)
    verts = np.vstack([0.5 * v + [0.25, 0.1, 0.8], 0.7 * v + [-0.3, 0.0, -0.5]])
    tris = np.vstack([f, f + len(v)])
    V = np.tile([0.4, 0.1, 0.0], (len(verts), 1)) + 0.2 * (verts - verts.mean(0))

    def at(p):
        m = np.eye(4); m[2, 3] = 4
        return Scene(Camera(resolution_x=24, resolution_y=24, matrix_world=m),
                     [Mesh("Balls", verts + p * V, tris, velocity=V)],
                     [Material("black", albedo=np.zeros(3))], background=[1.0, 0.5, 0.2], p0=p)

    h = 0.015                                   # fd: O(h²) bias vs 1/sqrt(h spp) noise, checked
    scene = at(0.0)
    scene.fd_states = FDStates(h, at(-h), at(h))
    ref = fd_gradient(scene.fd_states, spp=4096, seed=9)
    errs = [_rel(compute(scene, estimators=("TOTAL",), spp=spp, seed=2).passes["grad_total"], ref)
            for spp in (4, 256)]
    assert errs[-1] < 0.06 and errs[-1] < errs[0] / 2, errs
    r = compute(scene, estimators=("BOUNDARY",), spp=4)
    b = r.report["boundary"]
    assert 0 < b["primary_visible"] < b["primary_samples"]    # part of the rear rim is hidden


def test_nothing_moving_relative_to_anything_skips_boundary_work():
    a = ANALYTIC_SCENES["shadow_square"]()
    s = a.at(0.0)
    for m in s.meshes:
        m.velocity[:] = 0
    r = compute(s, estimators=("BOUNDARY",), spp=4)
    assert np.all(r.passes["grad_boundary"] == 0)
    lo = " ".join(r.report["left_out"])
    assert "primary silhouettes: no mesh and no camera moves" in lo and "shadow edges: no mesh and no light" in lo


def test_report_says_what_boundary_does_not_cover():
    r = compute(ANALYTIC_SCENES["shadow_square"]().scene(), estimators=("TOTAL",), spp=2, max_bounces=1)
    assert any("between bounces" in w for w in r.warnings)


@pytest.mark.parametrize("k", [1e-4, 1e4])
def test_scene_scale_does_not_change_the_gradient(k):
    """Positions, velocities and the camera scaled by k, light power by k²: the same images."""
    a = ANALYTIC_SCENES["shadow_square"]()
    est = ("TOTAL", "BOUNDARY", "PATHWARP")
    ref = compute(a.at(0.0), estimators=est, spp=4, seed=1)
    got = compute(scaled(a.at(0.0), k), estimators=est, spp=4, seed=1)
    for name in ("radiance", "grad_total", "grad_boundary", "grad_pathwarp"):
        scale = np.abs(ref.passes[name]).max()
        np.testing.assert_allclose(got.passes[name], ref.passes[name], rtol=0, atol=1e-4 * scale, err_msg=name)


def test_huge_and_zero_velocities_give_finite_passes():
    a = ANALYTIC_SCENES["square_occluder"]()
    s = a.at(0.0)
    s.meshes[0].velocity = np.array([[1e12, 0, 0], [0, 0, 0], [1e12, 1e12, 0], [0, 0, 0.0]])
    r = compute(s, estimators=("TOTAL", "PATHWARP"), spp=2)
    for name, img in r.passes.items():
        assert np.all(np.isfinite(img)), name


def _hull(P):
    """Counter-clockwise convex hull of 2D points (monotone chain): indices."""
    order = np.lexsort((P[:, 1], P[:, 0]))
    cross2 = lambda o, a, b: (P[a, 0] - P[o, 0]) * (P[b, 1] - P[o, 1]) - (P[a, 1] - P[o, 1]) * (P[b, 0] - P[o, 0])
    lower, upper = [], []
    for i in order:
        while len(lower) >= 2 and cross2(lower[-2], lower[-1], i) <= 0:
            lower.pop()
        lower.append(i)
    for i in order[::-1]:
        while len(upper) >= 2 and cross2(upper[-2], upper[-1], i) <= 0:
            upper.pop()
        upper.append(i)
    return np.array(lower[:-1] + upper[:-1])


@pytest.mark.parametrize("light", ["point", "sun"])
def test_shadow_of_a_finely_tessellated_ball_is_unbiased(light):
    """The shadow of a 5120-triangle icosphere (hidden from the camera) translating over a floor:
    every ray continued past a silhouette edge grazes the edge's own faces, and skipping them by
    a normal offset taken along the ray (too short at grazing angles) let ~18 % of the samples
    land back on them (receiver moving with the occluder: ⟨V_rel, n_S⟩ = 0) — a bias growing with
    tessellation.  Exact reference: the shadow is the convex hull of the vertices' projections
    from the light (point: ``λ_i = z_l / (z_l − z_i)``, moving with ``λ_i V``; sun: parallel),
    its flux −∮ h_j L_lit ⟨u, n⟩ dl as in :func:`core.analytic.shadow_square`."""
    from core.analytic import polygon_flux
    from core.camera import PinholeCamera
    from core.scene import PointLight, SunLight
    rho, P, E_sun = np.array([0.8, 0.6, 0.4]), 300.0, 3.0
    zl = np.array([0.4, -0.3, 3.0])
    sun_d = np.array([0.25, 0.1, -1.0]); sun_d /= np.linalg.norm(sun_d)
    v, f = icosphere(4)
    X0 = 0.45 * v + [0.0, 0.3, 1.0]
    V = np.tile([0.3, 0.1, 0.0], (len(X0), 1))
    m = np.eye(4)
    fwd = np.array([0.0, 5.5, -2.0]); fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0, 0, 1.0]); right /= np.linalg.norm(right)
    m[:3, :3] = np.column_stack([right, np.cross(right, fwd), -fwd])
    m[:3, 3] = [0.0, -4.5, 2.0]
    cam = Camera(lens=60.0, resolution_x=24, resolution_y=24, matrix_world=m)
    floor = Mesh("Floor", [[-20, -20, 0], [20, -20, 0], [20, 20, 0], [-20, 20, 0]], [[0, 1, 2], [0, 2, 3]])
    ball = Mesh("Ball", X0, f, material=np.ones(len(f), np.int32), velocity=V, visible_camera=False)
    lights = {"point_lights": [PointLight("Light", zl, P)]} if light == "point" else \
        {"sun_lights": [SunLight("Sun", sun_d, E_sun)]}
    scene = Scene(cam, [floor, ball], [Material("floor", albedo=rho), Material("black", albedo=np.zeros(3))],
                  **lights)
    if light == "point":
        lam = zl[2] / (zl[2] - X0[:, 2])
        S, US = zl + (X0 - zl) * lam[:, None], lam[:, None] * V

        def L_lit(x):
            to = zl - x
            r2 = np.sum(to * to, axis=1)
            return (rho / np.pi) * (P / (4 * np.pi)) * (to[:, 2] / np.sqrt(r2) / r2)[:, None]
    else:
        S, US = X0 + sun_d * (-X0[:, 2:] / sun_d[2]), V

        def L_lit(x):
            return np.broadcast_to((rho / np.pi) * E_sun * -sun_d[2], (len(x), 3))
    k = _hull(S[:, :2])
    exact = -polygon_flux(PinholeCamera(cam), S[k], US[k], L_lit)
    r = compute(scene, estimators=("TOTAL",), spp=64, seed=4)
    err = _rel(r.passes["grad_total"], exact)
    assert err < 0.04, err                  # measured 0.012 (point), 0.019 (sun); before the fix 0.18, 0.27


def test_the_shadow_pilot_is_built_once_per_state_and_no_run_depends_on_another(monkeypatch):
    """The pilot of each light is kept in the scene state (the sample-count pilot's two renders
    and the run share it) and drawn from its own seed, so a run's image is the same whether or
    not another run (another seed) built the pilot first.  An area light: its pilot draws light
    points, so a pilot kept from the first run's seed would change the second run's image."""
    from core import boundary
    from core.settings import Settings
    from core.softshadow import square_scene
    from core.state import SceneState
    scene = square_scene("occluder", width=24, height=24).scene(emitter="area")
    calls = []
    real = boundary._shadow_samples_on_cores
    monkeypatch.setattr(boundary, "_shadow_samples_on_cores", lambda *args, **kw: calls.append(1) or real(*args, **kw))
    fresh = boundary.shadow_boundary(SceneState(scene), Settings(spp=16, seed=5, threads=1))
    one = len(calls)
    state = SceneState(scene)
    boundary.shadow_boundary(state, Settings(spp=16, seed=0, threads=1))
    assert len(calls) == 2 * one > 0
    after = boundary.shadow_boundary(state, Settings(spp=16, seed=5, threads=1))
    assert len(calls) == 2 * one                    # this state's pilot was not cast again
    assert np.abs(fresh).max() > 0 and np.array_equal(after, fresh)


def _cube_on_floor(z, velocity):
    """A unit cube centred at height ``z`` over a 4 × 4 floor (two triangles); ``velocity`` (8,3)
    of the cube's vertices (the floor stays)."""
    s = 0.5
    v = np.array([(-s, -s, -s), (s, -s, -s), (s, s, -s), (-s, s, -s),
                  (-s, -s, s), (s, -s, s), (s, s, s), (-s, s, s)]) + [0.0, 0.0, z]
    quads = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    tri = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    cube = Mesh("Cube", v, tri, velocity=np.asarray(velocity, float))
    floor = Mesh("Floor", [(-2, -2, 0), (2, -2, 0), (2, 2, 0), (-2, 2, 0)], [(0, 1, 2), (0, 2, 3)],
                 velocity=np.zeros((4, 3)))
    far = Mesh("Far", [(20, 0, 0), (21, 0, 0), (20, 1, 0)], [(0, 1, 2)], velocity=np.zeros((3, 3)))
    cam = Camera(matrix_world=np.array([[1, 0, 0, 0], [0, 0, -1, -6], [0, 1, 0, 1], [0, 0, 0, 1.0]]))
    return Scene(camera=cam, meshes=[floor, cube, far], materials=[Material()])


def test_intersecting_meshes_lists_a_moving_cube_sunk_into_the_floor_only():
    """``report.intersecting_meshes`` (the boundary coverage's "surfaces pass through each
    other"): a cube sunk 0.2 into the floor and moving up is listed, and so is a cube resting
    on the floor and scaled into it (its bottom vertices pushed through); the same cube resting
    on the floor and sliding along it, or nothing moving, gives [] (a coplanar contact's
    boundary lies on mesh edges, which the estimators sample)."""
    from core.report import intersecting_meshes
    from core.state import SceneState
    up = np.tile([0.0, 0.0, 1.0], (8, 1))
    along = np.tile([1.0, 0.0, 0.0], (8, 1))
    scale_z = np.zeros((8, 3))
    scale_z[:4, 2], scale_z[4:, 2] = -0.5, 0.5       # d/ds of the corners of a cube scaled about its centre
    assert intersecting_meshes(SceneState(_cube_on_floor(0.3, up))) == [("Cube", "Floor")]
    assert intersecting_meshes(SceneState(_cube_on_floor(0.5, scale_z))) == [("Cube", "Floor")]
    assert intersecting_meshes(SceneState(_cube_on_floor(0.5, along))) == []
    assert intersecting_meshes(SceneState(_cube_on_floor(0.3, np.zeros((8, 3))))) == []
    assert intersecting_meshes(SceneState(_cube_on_floor(1.0, up))) == []       # clear of the floor


def test_a_box_sliding_on_the_floor_is_named_where_a_bounce_makes_the_interior_term_heavy_tailed():
    """``report.sliding_contacts``: faces lying on each other while one slides along the other.
    With a bounce, the interior term's geometry factor between a floor vertex and a box vertex
    has a ``1/r`` derivative at the contact line, which is not square-integrable (a room with a
    box sliding on its floor, one bounce: ``grad_total`` 146 % off a finite difference at 256
    spp, 3.9 % with the box 5 cm up).  The run says so, only where it applies."""
    from core.report import sliding_contacts
    from core.state import SceneState
    along = np.tile([1.0, 0.0, 0.0], (8, 1))
    up = np.tile([0.0, 0.0, 1.0], (8, 1))
    assert sliding_contacts(SceneState(_cube_on_floor(0.5, along))) == [("Cube", "Floor")]
    assert sliding_contacts(SceneState(_cube_on_floor(0.55, along))) == []      # 5 cm above the floor
    assert sliding_contacts(SceneState(_cube_on_floor(0.5, up))) == []          # lifted off: no sliding
    assert sliding_contacts(SceneState(_cube_on_floor(0.5, np.zeros((8, 3))))) == []

    def said(scene, bounces):
        r = compute(scene, estimators=("TOTAL",), spp=1, seed=0, threads=1, max_bounces=bounces)
        return any("'Cube' and 'Floor'" in w and "heavy-tailed" in w for w in r.warnings)
    assert said(_cube_on_floor(0.5, along), 1)
    assert not said(_cube_on_floor(0.5, along), 0)
    assert not said(_cube_on_floor(0.55, along), 1)
