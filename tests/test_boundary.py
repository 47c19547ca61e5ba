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
from scenes import icosphere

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


@pytest.mark.parametrize("name", [f"square_{k}" for k in SQUARE_KINDS] + ["shadow_square", "sun_shadow_square"])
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
        assert _rel(last["boundary"], exact) < 0.05 or name == "square_camera"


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
    def scaled(s, k):
        for m in s.meshes:
            m.vertices = m.vertices * k
            m.velocity = m.velocity * k
        s.camera.matrix_world = s.camera.matrix_world.copy()
        s.camera.matrix_world[:3, 3] *= k
        for l in s.point_lights:
            l.position = l.position * k
            l.power *= k * k
        return s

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
