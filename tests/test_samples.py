"""Separate sample counts for the image passes and each boundary term (issue 13, core.samples)."""
import dataclasses
import itertools

import numpy as np
import pytest

from core import boundary, samples
from core.analytic import moving_square, shadow_square
from core.errors import SceneError
from core.film import Film
from core.passes import render_passes
from core.pipeline import compute
from core.scene import Mesh
from core.settings import Settings
from core.state import SceneState


def _rel(g, ref):
    return float(np.sqrt(np.mean((g - ref) ** 2) / np.mean(ref ** 2)))


def test_split_minimises_variance_times_time_at_the_variance_of_spp():
    """n_i ∝ σ_i/√c_i scaled to the variance of every count at spp: against every power-of-two
    split of three parts, none has a smaller V·T by more than the rounding allows, its V is that
    of spp (up to rounding) and its T at most spp's."""
    rng = np.random.default_rng(4)
    spp = 32
    for _ in range(20):
        sigma2 = dict(zip("abc", rng.uniform(0.01, 10.0, 3) ** 2))
        cost = dict(zip("abc", rng.uniform(0.1, 10.0, 3)))
        n = samples.split(spp, sigma2, cost)
        VT = lambda m: sum(sigma2[k] / m[k] for k in m) * sum(cost[k] * m[k] for k in m)   # noqa: E731
        grid = [dict(zip("abc", c)) for c in itertools.product([2 ** j for j in range(8)], repeat=3)]
        pr = samples.predicted(spp, n, sigma2, cost)
        if any(v in (1, samples.MAX_FACTOR * spp) for v in n.values()):
            continue                                        # clamped: not the unconstrained optimum
        # rounding to powers of two moves each count by at most √2, V·T at most (Kantorovich)
        # (√2 + 1/√2)²/4 = 1.125 times the continuous optimum, which no grid point beats
        assert VT(n) <= 1.125 * min(VT(m) for m in grid) * (1 + 1e-12)
        assert 2 ** -0.5 <= pr["variance_ratio"] <= 2 ** 0.5
        assert pr["time_ratio"] <= 2 ** 0.5
    # all the variance in one part: it gets spp, the others one sample
    assert samples.split(32, {"image": 0.0, "primary": 5.0, "shadow": 0.0},
                         {"image": 1.0, "primary": 1.0, "shadow": 1.0}) == {"image": 1, "primary": 32, "shadow": 1}
    # equal parts: every count spp
    assert samples.split(16, {"a": 2.0, "b": 2.0}, {"a": 3.0, "b": 3.0}) == {"a": 16, "b": 16}


def test_counts_reach_the_parts_they_name():
    """``image_spp`` is the radiance's (and the interior's) count, ``primary_spp`` the
    silhouettes': a run at spp 16 with image_spp 4 and primary_spp 64 makes exactly the images of
    runs at spp 4 (image passes) and spp 64 (boundary); fd stays at spp."""
    sc = moving_square("occluder", 24, 18).scene(fd_step=0.01)
    r = compute(sc, estimators=("FD", "TOTAL", "BOUNDARY", "INTERIOR"), spp=16, seed=2, image_spp=4, primary_spp=64)
    a = compute(sc, estimators=("FD", "INTERIOR"), spp=4, seed=2)
    b = compute(sc, estimators=("BOUNDARY",), spp=64, seed=2)
    f = compute(sc, estimators=("FD",), spp=16, seed=2)
    np.testing.assert_array_equal(r.passes["radiance"], a.passes["radiance"])
    np.testing.assert_array_equal(r.passes["grad_interior"], a.passes["grad_interior"])
    np.testing.assert_array_equal(r.passes["grad_boundary"], b.passes["grad_boundary"])
    np.testing.assert_array_equal(r.passes["grad_fd"], f.passes["grad_fd"])
    assert np.abs(r.passes["grad_boundary"]).max() > 0
    s = r.report["samples"]
    assert (s["image_spp"], s["primary_spp"], s["shadow_spp"], s["fd_spp"]) == (4, 64, 16, 16)
    assert s["passes"]["radiance"] == 4 and s["passes"]["grad_interior"] == 4 and s["passes"]["grad_fd"] == 16
    assert s["passes"]["grad_boundary"] == {"primary": 64, "shadow": 16}
    assert s["passes"]["grad_total"] == {"image": 4, "primary": 64, "shadow": 16}
    assert r.report["settings"]["image_spp"] == 4 and r.report["settings"]["sample_split"] == "SPP"


@pytest.mark.parametrize("name, where", [("occluder", "primary"), ("shadow", "shadow")])
def test_auto_puts_the_samples_where_the_error_is(name, where):
    """On the black square (all the error in the silhouettes) and the shadow of an occluder (all
    in the shadow edges) the pilot gives the image passes few samples and the boundary part spp;
    the error of grad_total against the exact gradient stays that of every count at spp (within
    10 %) and the report records the pilot and the counts."""
    a = shadow_square(32, 24) if name == "shadow" else moving_square(name, 32, 24)
    exact = a.exact()
    spp = 32
    errs = {}
    for split in ("SPP", "AUTO"):
        e = []
        for seed in range(3):
            r = compute(a.scene(), estimators=("TOTAL",), spp=spp, seed=seed, sample_split=split)
            e.append(_rel(r.passes["grad_total"], exact))
        errs[split] = float(np.sqrt(np.mean(np.square(e))))
        if split == "AUTO":
            s = r.report["samples"]
    assert s["split"] == "AUTO" and s["pilot"]["spp"] == spp // 16
    assert s["image_spp"] <= spp // 8 and s[f"{where}_spp"] >= spp // 2
    assert s["pilot"]["time_ratio"] < 1.0           # the image passes at fewer samples, the boundary at spp
    assert s["passes"]["radiance"] == s["image_spp"]
    assert errs["AUTO"] <= 1.1 * errs["SPP"]


def test_a_film_of_some_rows():
    """A film of every row is the image's film (the same passes bit for bit); of some rows, its
    samples lie in those rows of the image, its images have ``len(rows) − 2`` rows, and bad rows
    are refused."""
    st = SceneState(moving_square("x", 40, 30).scene())
    full = render_passes(st, Settings(spp=2, seed=3), ("grad_interior",))
    every = render_passes(st, Settings(spp=2, seed=3), ("grad_interior",), rows=np.arange(32))
    for k in full:
        np.testing.assert_array_equal(every[k], full[k])
    rows = np.array([1, 5, 9, 13, 31])
    f = Film(40, 30, 4, rows=rows, tile_samples=100)
    s = np.concatenate([f.samples(t) for t in f.tiles])
    assert len(s) == 4 * 42 * len(rows) and f.height == len(rows) - 2
    assert set(np.floor(s[:, 1]).astype(int) + 1) == set(rows)      # grid row r holds image y in [r − 1, r)
    moved = np.concatenate([f.on_film(t, f.samples(t)) for t in f.tiles])
    assert set(np.floor(moved[:, 1]).astype(int) + 1) == set(range(len(rows)))
    np.testing.assert_allclose(moved[:, 1] - np.floor(moved[:, 1]), s[:, 1] - np.floor(s[:, 1]), atol=1e-12)
    np.testing.assert_array_equal(moved[:, 0], s[:, 0])
    assert render_passes(st, Settings(spp=1), ("grad_interior",), rows=rows)["grad_interior"].shape == (3, 40, 3)
    for bad in ([1, 2], [3, 2, 5], [0, 4, 32]):
        with pytest.raises(ValueError, match="rows"):
            Film(40, 30, 1, rows=bad)


def test_the_pilot_on_some_rows_measures_the_whole_image():
    """The image pilot on every 8th row of the sample grid (an eighth of the samples) estimates
    the summed pixel variance of the whole image: over 6 seeds its mean is within 15 % of the
    pilot on every row, on an emitter moving in x and one moving in depth (the interior term)."""
    for a in (moving_square("x", 256, 192), moving_square("depth", 256, 192)):
        st = SceneState(a.scene())
        rows = samples.pilot_rows(256, 192, 1)
        assert len(rows) == 24 and rows[0] == 4 and np.all(np.diff(rows) == 8)
        def part(r):
            return lambda s: render_passes(st, s, ("grad_interior",), rows=r)["grad_interior"]
        parts = {"every": (part(None), (1.0, 1.0)), "some": (part(rows), samples.row_shares(rows, 192))}
        est = {"every": [], "some": []}
        for seed in range(6):
            sigma2, _ = samples._pilot(st, Settings(spp=16, seed=seed), parts, 1)
            for k in est:
                est[k].append(sigma2[k])
        ratio = np.mean(est["some"]) / np.mean(est["every"])
        assert np.mean(est["every"]) > 0 and abs(ratio - 1) < 0.15, ratio


def test_auto_at_low_spp_on_a_large_image():
    """At 256×192 the pilot renders an eighth of the image's rows, so it runs from 2 spp: on the
    black square at 4 spp it gives the image passes one sample and the silhouettes spp, at the
    error of every count at spp (within 10 %)."""
    a = moving_square("occluder", 256, 192)
    exact = a.exact()
    errs = {}
    for split in ("SPP", "AUTO"):
        r = compute(a.scene(), estimators=("TOTAL",), spp=4, seed=5, sample_split=split)
        errs[split] = _rel(r.passes["grad_total"], exact)
    s = r.report["samples"]
    assert s["pilot"]["spp"] == 1 and s["pilot"]["image_rows"] == [24, 194]
    assert (s["image_spp"], s["primary_spp"]) == (1, 4)
    assert errs["AUTO"] <= 1.1 * errs["SPP"]
    s = compute(a.scene(), estimators=("TOTAL",), spp=1, sample_split="AUTO").report["samples"]
    assert "pilot" not in s and "25%" in s["why"]


def test_auto_keeps_the_image_samples_where_the_interior_is_the_error():
    """An emitting square moving in x over black: the error is the interior term's; the pilot
    keeps the image passes at spp (or more)."""
    a = moving_square("x", 32, 24)
    r = compute(a.scene(), estimators=("TOTAL",), spp=16, seed=1, sample_split="AUTO")
    assert r.report["samples"]["image_spp"] >= 16


def test_auto_without_total_and_given_counts():
    """AUTO splits only what a sum needs: INTERIOR alone keeps spp; BOUNDARY alone renders its
    radiance (a preview) at spp/8; a count that is set is kept; below the pilot's minimum spp
    every count is spp."""
    sc = moving_square("occluder", 16, 12).scene()
    s = compute(sc, estimators=("INTERIOR",), spp=16, sample_split="AUTO").report["samples"]
    assert (s["image_spp"], s["primary_spp"]) == (16, 16) and "no TOTAL" in s["why"]
    s = compute(sc, estimators=("BOUNDARY",), spp=16, sample_split="AUTO").report["samples"]
    assert (s["image_spp"], s["primary_spp"]) == (2, 16)
    s = compute(sc, estimators=("TOTAL",), spp=16, image_spp=8, sample_split="AUTO").report["samples"]
    assert s["image_spp"] == 8 and s["pilot"]["spp"] == 1 and "image" not in s["pilot"]["sigma2"]
    s = compute(sc, estimators=("TOTAL",), spp=4, sample_split="AUTO").report["samples"]
    assert (s["image_spp"], s["primary_spp"], s["shadow_spp"]) == (4, 4, 4) and "pilot" not in s


def test_bad_counts_are_named():
    for kw, name in ((dict(image_spp=0), "image_spp"), (dict(shadow_spp=2.5), "shadow_spp"),
                     (dict(sample_split="HALF"), "sample_split")):
        with pytest.raises(SceneError, match=name):
            Settings(**kw).checked()


def _crumpled_grid(n, corner):
    """A moving n×n grid of triangles, every edge a crease (so every edge is a shadow-edge
    candidate), its lower corner at ``corner``."""
    u = np.linspace(0.0, 2.0, n + 1)
    X, Y = np.meshgrid(u, u)
    v = np.column_stack([X.ravel() + corner[0], Y.ravel() + corner[1], np.full(X.size, corner[2])])
    v[:, 2] += 0.05 * np.sin(37 * v[:, 0]) * np.cos(29 * v[:, 1])
    i = np.arange(n * (n + 1)).reshape(n, n + 1)[:, :n].ravel()
    f = np.concatenate([np.column_stack([i, i + 1, i + n + 2]), np.column_stack([i, i + n + 2, i + n + 1])])
    return Mesh("Far", v, f, material=np.ones(len(f), np.int32), velocity=np.tile([0.3, 0.0, 0.0], (len(v), 1)))


def test_shadow_edges_out_of_view_are_a_fixed_cost_not_a_cost_per_sample():
    """A dense moving grid far out of view, its shadow too, beside the shadow of a square: its
    ~7 000 candidate edges get one shadow-edge sample each at any count, and the pilot must not
    take them for a cost of the shadow term's count (that made AUTO give the shadow edges of a
    dense scene one sample per pixel).  The stats say which samples are fixed; the pilot's
    seconds per count with the grid stay those without it (they were 3.5× with it), the rest
    is in its fixed seconds; and the image is the same with or without the grid."""
    a = shadow_square(64, 48)
    plain = a.scene()
    crowded = dataclasses.replace(plain, meshes=list(plain.meshes) + [_crumpled_grid(150, (14.0, 14.0, 1.0))])
    cost, fixed, imgs = {}, {}, {}
    for name, sc in (("plain", plain), ("crowded", crowded)):
        st = SceneState(sc)
        stats = {}
        imgs[name] = boundary.shadow_boundary(st, Settings(spp=8, seed=2), stats)
        s = stats["shadow_Light"]
        assert s["fixed_samples"] == (s["edges"] - 4 if name == "crowded" else 4)   # the square's 4 are seen
        runs = [compute(sc, estimators=("TOTAL",), spp=32, seed=k, sample_split="AUTO").report["samples"]["pilot"]
                for k in range(3)]
        cost[name] = min(r["seconds_per_count"]["shadow"] for r in runs)
        fixed[name] = min(r["fixed_seconds"]["shadow"] for r in runs)
    assert stats["shadow_Light"]["edges"] > 6000
    assert cost["crowded"] < 1.5 * cost["plain"], cost
    assert fixed["crowded"] > fixed["plain"] > 0, fixed
    np.testing.assert_allclose(imgs["crowded"], imgs["plain"], rtol=0, atol=1e-12)
