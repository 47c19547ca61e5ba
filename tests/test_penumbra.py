"""Penumbrae of lights with a size in the boundary term (issue 12, strategy Y) against the exact
soft shadow of a square light (:mod:`core.softshadow`: Lambert's formula over the clipped
polygon, tent cubature): an occluder moving, the light's size changing (as an area light and as
an emitting mesh), the convergence of ``grad_total`` (error halves when samples quadruple) and
the zero-size limit (a shrinking area light tends to the point light's hard shadow edge)."""
import numpy as np
import pytest

from core.pipeline import compute
from core.scene import AreaLight
from core.softshadow import square_scene
from core.analytic import ANALYTIC_SCENES

SPPS = (4, 16, 64)


def _rel(g, ref):
    return float(np.sqrt(np.mean((g - ref) ** 2) / np.mean(ref ** 2)))


@pytest.fixture(scope="module")
def refs():
    return {m: square_scene(m, width=24, height=24).image("dIdp") for m in ("occluder", "light_size")}


def _series(motion, emitter, refs, seed=1):
    sc = square_scene(motion, width=24, height=24)
    rows = []
    for spp in SPPS:
        r = compute(sc.scene(emitter=emitter), estimators=("TOTAL", "INTERIOR"), spp=spp, seed=seed)
        rows.append((_rel(r.passes["grad_total"], refs[motion]), _rel(r.passes["grad_interior"], refs[motion])))
    return rows


@pytest.mark.parametrize("motion,emitter", [("occluder", "area"), ("light_size", "area"), ("light_size", "mesh")])
def test_soft_shadow_total_converges_to_the_exact_gradient(motion, emitter, refs, capsys):
    rows = _series(motion, emitter, refs)
    with capsys.disabled():
        print(f"\n{motion}/{emitter}: " + "  ".join(f"spp {s}: total {t:.4f} interior {i:.4f}"
                                                 for s, (t, i) in zip(SPPS, rows)))
    tot = [t for t, _ in rows]
    assert tot[1] < 0.75 * tot[0] and tot[2] < 0.75 * tot[1] and tot[2] < tot[0] / 3, tot   # ~2x per 4x spp
    if motion == "occluder":
        # the occluder's whole effect is its moving penumbra: the interior term has none of it
        assert tot[2] < 0.13 and rows[2][1] > 0.98
    else:
        # a growing light: the interior term has the brighter light, the boundary the wider penumbra
        assert tot[2] < 0.04 and rows[2][1] > 0.1 and rows[2][1] > 3 * tot[2]


@pytest.mark.parametrize("motion,emitter", [("occluder", "area"), ("light_size", "mesh")])
def test_one_pilot_point_per_edge_keeps_the_penumbra_term_converging(motion, emitter, refs, monkeypatch):
    """Above ``PILOT_POINTS // PILOT`` candidate edges the shadow-edge pilot casts fewer points
    per edge, down to one (a subdivided scene has hundreds of thousands of edges, each a pixel
    or two of shadow).  The pilot only shapes the proposal: forced to one point per edge, the
    penumbra term keeps the tolerances and the convergence of eight."""
    from core import boundary
    monkeypatch.setattr(boundary, "PILOT_POINTS", 1)
    sc = square_scene(motion, width=24, height=24)
    tot = []
    for spp in SPPS[1:]:
        r = compute(sc.scene(emitter=emitter), estimators=("TOTAL",), spp=spp, seed=1)
        assert all(v["pilot_points_per_edge"] == 1 for k, v in r.report["boundary"].items() if k.startswith("shadow_"))
        tot.append(_rel(r.passes["grad_total"], refs[motion]))
    # measured 0.173, 0.098 (occluder) and 0.056, 0.027 (light size): 8 points gave 0.177, 0.101
    # and 0.058, 0.028
    assert tot[1] < 0.75 * tot[0] and tot[1] < (0.13 if motion == "occluder" else 0.04), tot


def test_shrinking_area_light_tends_to_the_point_light_shadow_edge():
    """The zero-size limit: a square light of side 1e-3 (radiance P/(π A) from one side, so the
    intensity straight down is P/π) against a point light of the same intensity: the same
    shadow-edge image to O(size)."""
    a = ANALYTIC_SCENES["shadow_square"]()
    s = a.at(0.0)
    pl = s.point_lights.pop()
    M = np.eye(4)
    M[:3, 3] = pl.position
    side = 1e-3
    s.area_lights = [AreaLight("Tiny", matrix_world=M, size=side, size_y=side, power=pl.power / 4)]
    s.point_lights = []
    tiny = compute(s, estimators=("BOUNDARY",), spp=64, seed=2)
    point = compute(a.at(0.0), estimators=("BOUNDARY",), spp=64, seed=2)
    # a Lambertian emitter is brighter straight down (cos) than the isotropic point light: compare
    # against the exact point-light gradient weighted the same way (I_area = (P/4)/π · cos θ)
    cam_ref = a.exact()
    rel_point = _rel(point.passes["grad_boundary"], cam_ref)
    b_tiny = tiny.passes["grad_boundary"]
    b_point = point.passes["grad_boundary"]
    # the two differ only by the Lambertian cos θ_y of the area light (θ_y ≤ 0.2 rad here)
    ratio = np.sum(b_tiny * b_point) / np.sum(b_point * b_point)
    assert 0.97 < ratio < 1.0, ratio
    assert _rel(b_tiny, ratio * b_point) < 0.1 and rel_point < 0.05


def test_report_says_what_the_boundary_term_covers_and_what_not():
    sc = square_scene("occluder", width=8, height=8)
    r = compute(sc.scene(), estimators=("TOTAL",), spp=1)
    cov = r.report["boundary"]["coverage"]
    assert any("penumbrae" in c and "Light" in c for c in cov["covered"])
    assert not any("penumbrae are not" in w or "lights with a size" in w for w in r.warnings)
    assert r.report["boundary"]["shadow_Light"]["penumbra_width_px"] > 1
    r = compute(sc.scene(), estimators=("TOTAL",), spp=1, max_bounces=2)
    cov = r.report["boundary"]["coverage"]
    assert "the visibility of the first bounce at camera hits" in cov["covered"]
    assert any("the visibility of bounces after the first" in c for c in cov["not_covered"])
    assert any("first bounce vertex" in c for c in cov["covered"])
    assert any("between bounces" in w for w in r.warnings)


def test_boundary_image_does_not_depend_on_threads_or_work_items():
    """Penumbrae (direct and on the bounce vertex), the bounce visibility and the silhouettes
    run in work items on the thread pool: the image is the same however the work is cut."""
    sc = square_scene("occluder", width=16, height=16)
    imgs = [compute(sc.scene(), estimators=("BOUNDARY",), spp=8, seed=4, max_bounces=1, threads=t,
                    tile_samples=ts).passes["grad_boundary"] for t, ts in ((1, 1 << 16), (2, 500), (1, 777))]
    assert np.abs(imgs[0]).max() > 0
    for img in imgs[1:]:
        np.testing.assert_allclose(img, imgs[0], rtol=0, atol=1e-5 * np.abs(imgs[0]).max())


def test_bounce_boundary_does_not_depend_on_threads_or_work_items():
    import os
    import sys
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "bench"))
    from bench_boundary import bounce_scene          # the bench's one-bounce blocker scene
    imgs = [compute(bounce_scene(0.0, 16, 12), estimators=("BOUNDARY",), spp=4, seed=4, max_bounces=1, threads=t,
                    tile_samples=ts).passes["grad_boundary"] for t, ts in ((1, 1 << 16), (2, 300))]
    assert np.abs(imgs[0]).max() > 0
    np.testing.assert_allclose(imgs[1], imgs[0], rtol=0, atol=1e-5 * np.abs(imgs[0]).max())



def _blade_through_a_plate():
    """A blade (a 2.4 × 0.3 × 0.06 box, pitched) spinning about z through a plate, a point light."""
    from core.scene import Camera, Material, Mesh, PointLight, Scene

    def rot(axis, a):
        c, s = np.cos(a), np.sin(a)
        m = {"x": [[1, 0, 0], [0, c, -s], [0, s, c]], "y": [[c, 0, s], [0, 1, 0], [-s, 0, c]], "z": [[c, -s, 0], [s, c, 0], [0, 0, 1]]}
        return np.array(m[axis])
    b = np.array([(x, y, z) for z in (-0.03, 0.03) for x, y in ((-1.2, -0.15), (1.2, -0.15), (1.2, 0.15), (-1.2, 0.15))])
    quads = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    bt = [t for a, q, c, d in quads for t in ((a, q, c), (a, c, d))]
    R = rot("z", 0.3) @ rot("y", np.radians(25)) @ rot("x", np.radians(20))
    Vb = (b @ R.T) @ np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 0.0]])       # spinning about z
    xs = np.linspace(-1.5, 1.5, 7)
    X, Y = np.meshgrid(xs, xs)
    pv = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    pt = [t for i in range(6) for j in range(6) for t in ((i * 7 + j, i * 7 + j + 1, i * 7 + j + 8), (i * 7 + j, i * 7 + j + 8, i * 7 + j + 7))]
    eye = np.array([0.3, -3.2, 2.4])
    f = -eye / np.linalg.norm(eye)
    r = np.cross(f, [0, 0, 1])
    r /= np.linalg.norm(r)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = r, np.cross(r, f), -f, eye
    return Scene(Camera(lens=35, resolution_x=48, resolution_y=36, matrix_world=m),
                 [Mesh("Plate", pv, pt, velocity=np.zeros_like(pv)),
                  Mesh("Blade", b @ R.T + [0, 0, -0.1], bt, material=np.ones(12, int), velocity=Vb)],
                 [Material(), Material("blade", albedo=np.array([0.8, 0.3, 0.2]))],
                 point_lights=[PointLight("L", np.array([1.0, -1.0, 3.0]), 600.0)])


def test_a_shadow_in_view_that_the_pilot_steps_over_still_converges_with_the_sample_count():
    """The blade through the plate: its top edge's shadow is in view over the last 5.6 % of its
    2.4 m only (the rest falls on the blade, hidden by it, or under the plate), between two of
    the pilot's 8 points.  Before, such an edge got one sample at any spp: a spike on some seeds
    (grad_total 0.77–3.1 off fd by seed in 4×4-block L2, the same at 128 and at 512 spp).
    Now the edges the pilot did not see also get UNSEEN_SPP samples per spp: 0.11–0.15 at 128
    spp, 0.11–0.12 at 512 (fd good to about 0.07).  Here: the shadow term's 4×4 block sums at
    three seeds, 128 spp, within 0.15 of their mean (measured 0.016–0.035; they were 0.46–1.06 off it)."""
    from core import boundary
    from core.settings import Settings
    from core.state import SceneState
    st = SceneState(_blade_through_a_plate())

    def blocks(g, b=4):
        g = g.mean(2)
        return g[:g.shape[0] // b * b, :g.shape[1] // b * b].reshape(g.shape[0] // b, b, g.shape[1] // b, b).sum((1, 3))
    imgs = [blocks(boundary.shadow_boundary(st, Settings(spp=128, seed=s, threads=1))) for s in (3, 4, 5)]
    mean = np.mean(imgs, axis=0)
    spread = [float(np.linalg.norm(i - mean) / np.linalg.norm(mean)) for i in imgs]
    assert max(spread) < 0.15, spread
