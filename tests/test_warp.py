"""WARP: the primary boundary term as an area integral with a constructed warp (issue 14,
:mod:`core.warp`): converges to the exact ``dI/dp`` of the analytic squares, agrees with the
edge-sampled ``total`` where that is correct, and its warp meets the boundary condition."""
import time

import numpy as np
import pytest

from core import errorreport as er
from core import warp
from core.analytic import ANALYTIC_SCENES
from core.pipeline import compute
from core.scene import Camera, Material, Mesh, PointLight, Scene
from core.state import SceneState
from scenes import grid, icosphere, scaled, vertex_normals

SPPS = (8, 32, 128)


def _rel(g, ref):
    return float(np.sqrt(np.mean((g - ref) ** 2) / np.mean(ref ** 2)))


@pytest.mark.parametrize("name", ["square_occluder", "square_occluder_rotate", "square_occluder_depth",
                                  "square_camera", "square_border", "square_pixel_edges", "square_depth"])
def test_warp_converges_to_the_exact_gradient(name, capsys):
    a = ANALYTIC_SCENES[name]()
    exact = a.exact()
    errs, biases = [], []
    for spp in SPPS:
        t0 = time.perf_counter()
        g = compute(a.scene(), estimators=("WARP",), spp=spp, seed=4).passes["grad_warp"]
        errs.append(_rel(g, exact))
        biases.append(float(np.mean(g - exact) / np.sqrt(np.mean(exact ** 2))))
        with capsys.disabled():
            print(f"\n{name:24s} spp {spp:3d}: rel. error {errs[-1]:.4f}, rel. bias {biases[-1]:+.4f}"
                  f" ({time.perf_counter() - t0:.2f} s)", end="")
    # no floor: the error keeps falling with spp (≥ 4x over 16x spp), and the mean error is noise
    assert errs[-1] < 0.05, errs
    assert errs[1] < errs[0] and errs[2] < errs[1] and errs[2] < errs[0] / 4, errs
    assert abs(biases[-1]) < 0.005, biases


@pytest.mark.parametrize("name", ["shadow_square", "sun_shadow_square"])
def test_warp_converges_to_the_exact_gradient_of_a_moving_shadow(name, capsys):
    """Only the shadow of an occluder out of view moves over a lit floor: the shadow edges are
    the warp's only candidates that matter."""
    a = ANALYTIC_SCENES[name]()
    exact = a.exact()
    errs = []
    for spp in SPPS:
        g = compute(a.scene(), estimators=("WARP",), spp=spp, seed=4).passes["grad_warp"]
        errs.append(_rel(g, exact))
        bias = float(np.mean(g - exact) / np.sqrt(np.mean(exact ** 2)))
        with capsys.disabled():
            print(f"\n{name:24s} spp {spp:3d}: rel. error {errs[-1]:.4f}, rel. bias {bias:+.4f}", end="")
    assert errs[-1] < 0.1 and errs[2] < errs[0] / 4, errs
    assert abs(bias) < 0.005


def test_warp_is_the_interior_term_where_nothing_moves_relative_to_anything():
    """An emitter translating parallel to the image over black: every edge moves with its own
    material and the background is black, so the warp adds exactly nothing."""
    a = ANALYTIC_SCENES["square_x"]()
    r = compute(a.scene(), estimators=("WARP", "INTERIOR"), spp=4, seed=1)
    assert np.array_equal(r.passes["grad_warp"], r.passes["grad_interior"])


def test_no_warp_work_when_no_border_moves(monkeypatch):
    """Only a light's power depends on p (the shadow stays put): no candidate is even built,
    grad_warp is grad_interior exactly and warp_field is the flow (zero)."""
    def no_band(*a, **k):
        raise AssertionError("the warp's candidates were built although no border moves")
    monkeypatch.setattr(warp, "WarpEdges", no_band)
    s = ANALYTIC_SCENES["shadow_square"]().scene()
    s.meshes[1].velocity[:] = 0
    s.point_lights[0].d_power = 50.0
    r = compute(s, estimators=("WARP", "INTERIOR"), spp=4, seed=1)
    assert np.array_equal(r.passes["grad_warp"], r.passes["grad_interior"]) and np.abs(r.passes["grad_warp"]).max() > 0
    assert np.all(r.passes["warp_field"] == 0)


def test_warp_field_meets_the_boundary_condition_and_vanishes_away_from_edges():
    """Black square translating over an emitter: the samples' warp tends to the silhouette's
    image velocity u_e (the background behind is still) as they approach an edge, is a convex
    blend of it (|W| ≤ |u_e|), and is zero farther than ρ from every edge; the seed's path
    velocity is zero on the background."""
    a = ANALYTIC_SCENES["square_occluder"]()
    st = SceneState(a.scene())
    band = warp.WarpEdges(st)
    sq = st.geom
    u_e = st.camera.image_velocity(sq.vertices[:1], sq.velocity[:1])[0]     # rigid translation: one u_e
    # points on the background just outside each edge, at distances 1e-4 … 3 ρ
    sA, sB = band.sA, band.sB
    mid = 0.5 * (sA + sB)
    centre = mid.mean(axis=0)
    out = mid - centre
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    dist = np.array([1e-4, 0.3, 1.0, 1.9, 2.5, 6.0])
    s = (mid[:, None, :] + dist[None, :, None] * out[:, None, :]).reshape(-1, 2)
    d = st.camera.ray_directions(s)
    from core.streams import PathStreams
    idx, gx, gy, h, W = warp.warp_terms(st, band, s, d, PathStreams(0, 0, len(s)), 0)
    Wfull = np.zeros((len(s), 2))
    Wfull[idx] = W
    Wfull = Wfull.reshape(len(mid), len(dist), 2)
    assert np.allclose(Wfull[:, 0], u_e, rtol=1e-6)                       # W → u_e − ṡ_b, ṡ_b = 0
    mag = np.linalg.norm(Wfull, axis=2)
    assert np.all(mag <= np.linalg.norm(u_e) * (1 + 1e-12))
    assert np.all(np.diff(mag[:, :5], axis=1) < 0)                          # falls off with distance
    assert np.all(mag[:, 4:] < 0.25 * np.linalg.norm(u_e)) and np.all(mag[:, 5] == 0)
    r = compute(a.scene(), estimators=("WARP",), spp=4, seed=1)
    vf, vp, rad = r.passes["warp_field"], r.passes["velocity_path"], r.passes["radiance"]
    bg = np.all(np.abs(rad - [1.0, 0.5, 0.25]) < 1e-6, axis=2)             # pixels that see only the emitter
    near = np.linalg.norm(vf[..., :2], axis=2) > 0
    assert np.all(vp[bg] == 0)                               # the seed's warp: nothing moves there
    assert 0.05 < (near & bg).sum() / bg.sum() < 0.5         # ours: a band outside the square


def test_divergence_of_the_warp_matches_finite_differences():
    """∇·W (analytic: weights, closest points, u_e along the edge, ∇·ṡ of the material) against a
    central difference of W itself, on the square turning over an emitter (u_e varies along each
    edge) and with the camera moving (the background's flow is not zero)."""
    for name in ("square_occluder_rotate", "square_camera"):
        a = ANALYTIC_SCENES[name]()
        st = SceneState(a.scene())
        band = warp.WarpEdges(st)
        rng = np.random.default_rng(3)
        mid = 0.5 * (band.sA + band.sB)
        s = np.repeat(mid, 80, axis=0) + rng.uniform(-1.8, 1.8, (80 * len(mid), 2))
        from core.streams import PathStreams

        def W_at(x):
            idx, *_, W = warp.warp_terms(st, band, x, st.camera.ray_directions(x), PathStreams(0, 0, len(x)), 0)
            out = np.full((len(x), 2), np.nan)
            out[idx] = W
            return out, idx
        eps = 1e-5
        num = sum((W_at(s + eps * e)[0][:, k] - W_at(s - eps * e)[0][:, k]) / (2 * eps)
                  for k, e in enumerate(np.eye(2)))
        # the analytic divergence: h − ⟨W, ∇L⟩ over L (the background is a constant emitter: ∇L = 0)
        idx, gx, gy, h, W = warp.warp_terms(st, band, s, st.camera.ray_directions(s), PathStreams(0, 0, len(s)), 0)
        with np.errstate(invalid="ignore", divide="ignore"):
            L = gx[:, 0] / np.where(W[:, 0] != 0, W[:, 0], np.nan)       # 0 on the black square
            div = h[:, 0] / L
        ok = np.isfinite(num[idx]) & np.isfinite(div)
        assert ok.sum() > 100, name
        np.testing.assert_allclose(div[ok], num[idx][ok], rtol=1e-4, atol=1e-4 * np.abs(num[idx][ok]).max(),
                                   err_msg=name)


def _lit_ball(p, smooth=True, shadow=False):
    """A diffuse ball moving over a lit floor, smooth or flat shaded, casting a shadow or not
    (then nothing but its silhouette moves)."""
    v, f = icosphere(2)
    ball = 0.6 * v + [0.1, 0.0, 0.9]
    V = np.tile([0.5, 0.2, 0.1], (len(ball), 1))
    FV, FT = grid(4, 8.0)
    m = np.eye(4)
    m[2, 3] = 5
    kw = dict(corner_normals=vertex_normals(ball, f), smooth=np.ones(len(f), bool)) if smooth else {}
    return Scene(Camera(resolution_x=32, resolution_y=24, matrix_world=m, lens=40),
                 [Mesh("Floor", FV, FT), Mesh("Ball", ball + p * V, f, material=np.ones(len(f), np.int32),
                                              velocity=V, visible_shadow=shadow, **kw)],
                 [Material("floor", albedo=[0.8, 0.7, 0.5]), Material("ball", albedo=[0.3, 0.5, 0.9])],
                 [PointLight("L", [1.5, 1.0, 3.0], 400.0)], p0=p)


@pytest.mark.parametrize("smooth", [True, False])
def test_warp_agrees_with_total_on_a_lit_ball_over_a_lit_floor(smooth):
    """Where edge sampling is correct, the area form agrees with it within noise: the floor's
    radiance varies (∇L ≠ 0 in the band), the ball is shaded; smooth or flat (every edge a
    crease, the warp is pinned to zero on each); the ball casts no shadow."""
    tol = 0.06
    scene = _lit_ball(0.0, smooth)
    r = compute(scene, estimators=("WARP", "TOTAL", "INTERIOR"), spp=96, seed=2)
    w, t, i = r.passes["grad_warp"], r.passes["grad_total"], r.passes["grad_interior"]
    assert _rel(i, t) > 0.3                                  # the silhouette matters here
    assert _rel(w, t) < tol, _rel(w, t)
    assert abs(float(np.mean(w - t))) < 0.01 * float(np.sqrt(np.mean(t ** 2)))


def test_warp_matches_fd_on_a_lit_ball_with_its_moving_shadow():
    """The smooth ball casts its shadow on the floor, partly hidden behind it in the image:
    silhouette and shadow edges together (on the floor, and per face on the ball, whose edges
    are candidates then).  Reference: fd with
    common random numbers (h = 0.02, 1024 spp; its own error ≈ 0.017 rel. RMSE against 4096 spp
    at h = 0.01), independent of the edge sampling (before 76aca6c, grad_total was 3.7 % off here
    where the shadow meets the silhouette; grad_warp agreed with fd)."""
    from core.fd import fd_gradient
    from core.scene import FDStates
    h = 0.02
    ref = fd_gradient(FDStates(h, _lit_ball(-h, True, True), _lit_ball(h, True, True)), spp=1024, seed=12)
    r = compute(_lit_ball(0.0, True, True), estimators=("WARP", "INTERIOR"), spp=96, seed=2)
    assert _rel(r.passes["grad_interior"], ref) > 0.3
    assert _rel(r.passes["grad_warp"], ref) < 0.07, _rel(r.passes["grad_warp"], ref)


def test_warp_agrees_with_total_on_a_closed_mesh_hidden_behind_itself():
    """The two-ball mesh of test_boundary (a black closed mesh, part of the rear ball's rim hidden
    by the front one) over an emitter: the hidden rim adds only a smooth bump to the warp."""
    v, f = icosphere(2)
    verts = np.vstack([0.5 * v + [0.25, 0.1, 0.8], 0.7 * v + [-0.3, 0.0, -0.5]])
    tris = np.vstack([f, f + len(v)])
    V = np.tile([0.4, 0.1, 0.0], (len(verts), 1)) + 0.2 * (verts - verts.mean(0))
    m = np.eye(4)
    m[2, 3] = 4
    scene = Scene(Camera(resolution_x=24, resolution_y=24, matrix_world=m), [Mesh("Balls", verts, tris, velocity=V)],
                  [Material("black", albedo=np.zeros(3))], background=[1.0, 0.5, 0.2], p0=0.0)
    r = compute(scene, estimators=("WARP", "TOTAL", "INTERIOR"), spp=96, seed=2)
    w, t = r.passes["grad_warp"], r.passes["grad_total"]
    assert _rel(r.passes["grad_interior"], t) > 0.9
    assert _rel(w, t) < 0.08, _rel(w, t)


def test_error_report_has_the_warp_row_and_the_report_says_what_warp_leaves_out():
    a = ANALYTIC_SCENES["square_occluder"]()
    rep = er.run(a.scene(), ("WARP", "TOTAL"), [4, 16], er.exact_reference(a), seed=1)
    rows = [r for r in rep.rows if r["estimator"] == "WARP"]
    assert [r["spp"] for r in rows] == [4, 16] and rows[1]["rel_rmse"] < rows[0]["rel_rmse"] < 1
    assert "| WARP | 16 |" in er.table_text(rep)
    s = ANALYTIC_SCENES["shadow_square"]().scene()
    s.point_lights[0].radius = 0.2
    r = compute(s, estimators=("WARP",), spp=1)
    assert any("grad_warp" in w and "penumbrae" in w for w in r.warnings)


def test_huge_velocities_and_grazing_views_give_finite_passes():
    a = ANALYTIC_SCENES["square_occluder"]()
    s = a.at(0.0)
    s.meshes[0].velocity = np.array([[1e12, 0, 0], [0, 0, 0], [1e12, 1e12, 0], [0, 0, 0.0]])
    r = compute(s, estimators=("WARP",), spp=2)
    for name, img in r.passes.items():
        assert np.all(np.isfinite(img)), name
    # the square seen edge-on (it projects to a line): finite, and nothing blows up
    s = a.at(0.0)
    s.meshes[0].vertices = s.meshes[0].vertices[:, [0, 2, 1]] + [0, 0, 0.5]
    r = compute(s, estimators=("WARP",), spp=2)
    assert all(np.all(np.isfinite(img)) for img in r.passes.values())


@pytest.mark.parametrize("k", [1e-4, 1e4])
def test_scene_scale_does_not_change_the_warp(k):
    """Positions, velocities and the camera scaled by k, light power by k²: the same images (every
    tolerance of the construction is in pixels or relative)."""
    a = ANALYTIC_SCENES["shadow_square"]()
    ref = compute(a.at(0.0), estimators=("WARP",), spp=4, seed=1)
    got = compute(scaled(a.at(0.0), k), estimators=("WARP",), spp=4, seed=1)
    for name in ("grad_warp", "warp_field"):
        scale = np.abs(ref.passes[name]).max()
        assert scale > 0
        np.testing.assert_allclose(got.passes[name], ref.passes[name], rtol=0, atol=1e-4 * scale, err_msg=name)


def test_warp_does_not_depend_on_threads_or_work_items():
    """The same image for 1 and 2 threads, and to rounding for small work items (the band's
    samples are re-traced per work item with the numbers of their own image samples)."""
    a = ANALYTIC_SCENES["shadow_square"]()
    one = compute(a.scene(), estimators=("WARP",), spp=4, seed=2, threads=1).passes["grad_warp"]
    two = compute(a.scene(), estimators=("WARP",), spp=4, seed=2, threads=2).passes["grad_warp"]
    assert np.array_equal(one, two)
    small = compute(a.scene(), estimators=("WARP",), spp=4, seed=2, tile_samples=500).passes["grad_warp"]
    assert np.abs(small - one).max() < 1e-5 * np.abs(one).max()


def _dense_ball(subdivisions=5, size=48):
    """A flat-shaded icosphere filling a small image under a point light, moving: every edge is
    a crease (a warp candidate), and the light's silhouettes cast shadow candidates."""
    v, f = icosphere(subdivisions)
    m = np.eye(4)
    m[:3, 3] = [0.0, 0.0, 3.2]
    cam = Camera(lens=50.0, resolution_x=size, resolution_y=size, matrix_world=m)
    ball = Mesh("Ball", v, f, velocity=np.tile([0.2, 0.0, 0.0], (len(v), 1)))
    return Scene(cam, [ball], [Material("m", albedo=np.array([0.7, 0.7, 0.7]))],
                 point_lights=[PointLight("L", np.array([1.0, 1.0, 4.0]), 300.0)])


def test_the_warp_built_and_summed_in_runs_is_the_same_warp(monkeypatch):
    """The candidates' cell table is built in runs of candidates and the sums over (sample,
    candidate) pairs taken in runs of samples (and of faces for the shadow candidates), so that
    a dense mesh's memory stays bounded: the runs change nothing, bit for bit."""
    from core.passes import render_passes
    from core.settings import Settings
    scene = _dense_ball(4, 32)
    whole = render_passes(SceneState(scene), Settings(spp=4, seed=0, threads=1), ("grad_warp", "warp_field"))
    monkeypatch.setattr(warp, "PAIRS_MAX", 64)
    monkeypatch.setattr(warp, "CELL_POINTS", 100)
    state = SceneState(scene)
    band = warp.edges_of(state)
    assert len(band._segment_runs(np.flatnonzero(np.ones(len(band.sA), bool)), band.radius, band.cell)) > 10
    runs = render_passes(state, Settings(spp=4, seed=0, threads=1), ("grad_warp", "warp_field"))
    assert np.abs(whole["grad_warp"]).max() > 0
    for name in whole:
        assert np.array_equal(whole[name], runs[name]), name


def test_the_warp_of_a_dense_mesh_keeps_its_memory_bounded():
    """A 20 480-triangle flat-shaded ball on 48×48 px: ~50 candidates within reach of a sample.
    All pairs at once and the cell table in one go peaked at 373 MB (tracemalloc); in runs,
    67 MB."""
    import tracemalloc
    from core.passes import render_passes
    from core.settings import Settings
    state = SceneState(_dense_ball(5, 48))
    tracemalloc.start()
    try:
        g = render_passes(state, Settings(spp=4, seed=0, threads=1), ("grad_warp",))["grad_warp"]
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert np.isfinite(g).all() and np.abs(g).max() > 0
    assert peak < 120e6, peak / 1e6
