"""Error against run time (issue 5 §4, DESIGN §6): ``core.errorreport`` and ``python -m core report``.

Real renders of the analytic scenes (32×32) against their exact ``dI/dp``; the fd reference against
the exact one; the files and the command line; the missing-matplotlib path in a subprocess."""
import csv
import importlib.util
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from core import errorreport as er
from core import pipeline
from core.analytic import moving_square
from core.scene import FDStates, SceneError
from core.scenefile import load_scene, save_scene

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def two_step_scene(kind="x", h=0.01):
    a = moving_square(kind)
    s = a.scene(fd_step=h)
    s.fd_extra = [FDStates(h / 2, a.at(a.p0 - h / 2), a.at(a.p0 + h / 2))]
    return a, s


@pytest.fixture(scope="module")
def square_x_report():
    a, scene = two_step_scene("x")
    ref = er.exact_reference(a)
    rep = er.run(scene, ("FD", "INTERIOR"), [4, 16, 64], ref, seed=3)
    return a, scene, ref, rep


def series(rep, e, key="rel_rmse"):
    return [r[key] for r in sorted(rep.rows, key=lambda r: r["spp"]) if r["estimator"] == e]


def test_errors_fall_with_spp_for_fd_and_interior(square_x_report):
    _, _, ref, rep = square_x_report
    assert ref.kind == "exact" and ref.error_estimate == 0.0
    assert [(r["estimator"], r["spp"]) for r in rep.rows] == [
        ("FD", 4), ("FD", 16), ("FD", 64), ("INTERIOR", 4), ("INTERIOR", 16), ("INTERIOR", 64)]
    fd, inter = series(rep, "FD"), series(rep, "INTERIOR")
    print("\nrel RMSE fd", fd, "interior", inter)
    for s in (fd, inter):
        for a, b in zip(s, s[1:]):
            assert b < a / 1.5, s                   # 1/sqrt(spp): ~2x per 4x spp
    assert fd[-1] < 0.4 and inter[-1] < 0.08        # README: fd 0.21 at 64 spp, interior 0.05
    assert inter[-1] < fd[-1] / 3                    # no boundary term here: interior is far better
    for r in rep.rows:                              # interior-only scene: no bias beyond noise
        assert abs(r["bias"]) < 5 * r["bias_stderr"] + 1e-6, r
        assert r["seconds"] > 0 and r["seconds_with_radiance"] >= r["seconds"]
    fd_rows = [r for r in rep.rows if r["estimator"] == "FD"]
    # fd does not need the radiance at p0: its seconds leave that render out
    assert all(r["seconds"] < r["seconds_with_radiance"] for r in fd_rows)
    assert [r["spp"] for r in rep.radiance] == [4, 16, 64] and all(r["seconds"] > 0 for r in rep.radiance)


def test_rows_are_the_direct_computation(square_x_report):
    """rmse / rel_rmse / bias recomputed from the estimator's own image (same seed: same image)."""
    a, scene, ref, rep = square_x_report
    img = pipeline.compute(scene, estimators=("INTERIOR",), spp=16, seed=3).passes["grad_interior"]
    err = img.astype(np.float64) - a.exact()
    row = next(r for r in rep.rows if r["estimator"] == "INTERIOR" and r["spp"] == 16)
    assert row["bias"] == pytest.approx(float(np.mean(err)), rel=1e-12, abs=1e-15)
    assert row["rmse"] == pytest.approx(float(np.sqrt(np.mean(err ** 2))), rel=1e-12)
    assert row["rel_rmse"] == pytest.approx(row["rmse"] / float(np.sqrt(np.mean(a.exact() ** 2))), rel=1e-12)
    assert row["bias"] != 0.0


def test_bias_of_a_biased_estimator_is_its_mean_signed_error():
    """Black square over an emitter: the interior term is exactly 0, so its error is −exact:
    rmse = RMS(exact), rel RMSE 1, bias −mean(exact).  Sign: raising the reference by c lowers
    the bias by exactly c."""
    a, scene = two_step_scene("occluder")
    ref = er.exact_reference(a)
    r = er.run(scene, ("INTERIOR",), [4], ref).rows[0]
    assert r["bias"] == pytest.approx(-float(np.mean(a.exact())), abs=1e-12)
    assert r["rmse"] == pytest.approx(ref.rms, rel=1e-9) and r["rel_rmse"] == pytest.approx(1.0, abs=1e-9)
    c = 0.3
    shifted = er.Reference("exact", ref.image + c, "exact + 0.3")
    r2 = er.run(scene, ("INTERIOR",), [4], shifted).rows[0]
    assert r2["bias"] == pytest.approx(r["bias"] - c, abs=1e-12)
    assert abs(r2["bias"]) > 10 * r2["bias_stderr"]


def test_fd_reference_error_estimate_is_small_and_honest():
    """fd at h and h/2 (CRN, two half batches) against the exact reference: the reference's own
    error estimate RMS |fd(h) − fd(h/2)| is small and not below the true error by more than 2×."""
    a, scene = two_step_scene("x", h=0.05)
    ref = er.auto_reference(scene, "fd", spp=256, seed=11)
    assert ref.kind == "fd" and ref.details["steps"] == [0.05, 0.025] and ref.details["spp"] == 256
    true_rel = er.errors(ref.image, a.exact())["rel_rmse"]
    est_rel = ref.to_dict()["error_estimate_rel"]
    print(f"\nfd reference ({ref.details['method']}): estimated rel error {est_rel:.4f}, true {true_rel:.4f}")
    assert est_rel < 0.15 and true_rel < 0.15
    assert true_rel < 2 * est_rel
    # finer and Richardson from the same renders: g(h) = 4 g(h/2) − 3 richardson
    fine = er.fd_reference(scene.fd_states, scene.fd_extra[0], 256, 11, method="finer")
    rich = er.fd_reference(scene.fd_states, scene.fd_extra[0], 256, 11, method="richardson")
    g1 = 4 * fine.image - 3 * rich.image
    assert rich.error_estimate == fine.error_estimate == ref.error_estimate
    assert fine.error_estimate == pytest.approx(float(np.sqrt(np.mean((g1 - fine.image) ** 2))), rel=1e-6)


def test_fd_reference_picks_richardson_when_truncation_dominates():
    """h = 0.2: the square's edges move ~1 px over ±h, truncation dominates; auto picks
    Richardson, which is truly better, and the conservative estimate bounds both true errors."""
    a, scene = two_step_scene("x", h=0.2)
    ex = a.exact()
    auto = er.fd_reference(scene.fd_states, scene.fd_extra[0], 64, 5)
    fine = er.fd_reference(scene.fd_states, scene.fd_extra[0], 64, 5, method="finer")
    d = auto.details
    assert d["method"] == "richardson" and d["truncation_estimate"] > 3 * d["noise_finer"]
    e_auto, e_fine = er.errors(auto.image, ex)["rmse"], er.errors(fine.image, ex)["rmse"]
    assert e_auto < 0.8 * e_fine
    assert auto.error_estimate > max(e_auto, e_fine)


def test_auto_reference_prefers_exact_and_errors_clearly():
    a, scene = two_step_scene("x")
    scene.info["analytic"] = {"name": "square_x"}
    assert er.auto_reference(scene).kind == "exact"
    scene.info["analytic"] = {"name": "square_depth"}          # wrong tag: geometry differs
    with pytest.raises(SceneError, match="differs"):
        er.auto_reference(scene)
    del scene.info["analytic"]
    assert er.auto_reference(scene, spp=4).kind == "fd"
    scene.fd_extra = []
    with pytest.raises(SceneError, match="two steps"):
        er.auto_reference(scene)
    with pytest.raises(SceneError, match="analytic"):
        er.auto_reference(scene, "exact")


def test_files_exist_and_agree(square_x_report, tmp_path):
    *_, rep = square_x_report
    paths = er.write(rep, str(tmp_path / "out"))
    doc = json.load(open(paths["json"]))
    if importlib.util.find_spec("matplotlib") is None:      # optional: no plot, and a note says so
        assert sorted(os.listdir(tmp_path / "out")) == ["error_report.csv", "error_report.json"]
        assert "matplotlib" in json.dumps(doc)
    else:
        assert sorted(os.listdir(tmp_path / "out")) == ["error_report.csv", "error_report.json", "error_report.png"]
        with open(paths["png"], "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    with open(paths["csv"]) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(doc["rows"]) == 6
    for c, j in zip(rows, doc["rows"]):
        assert c["estimator"] == j["estimator"] and int(c["spp"]) == j["spp"]
        for k in ("seconds", "rmse", "rel_rmse", "bias", "seconds_with_radiance", "bias_stderr"):
            assert float(c[k]) == j[k]                      # repr floats: exactly the same numbers
    assert doc["reference"]["kind"] == "exact"
    assert doc["plot"] == (None if importlib.util.find_spec("matplotlib") is None else "error_report.png")
    assert doc["settings"]["estimators"] == ["FD", "INTERIOR"]
    assert list(rep.panel_rows()[0]) == list(er.ROW_KEYS)
    # the file's speed-ups are those of its own rows (wall seconds: on a loaded machine a series
    # may not be monotonic enough to give one, so the claim below counts work, not seconds)
    again = er.summarize_speedups(er.equal_error_speedups(doc["rows"]))
    assert sorted(doc["equal_error_speedup"]) == sorted(again)
    for e, v in again.items():
        assert doc["equal_error_speedup"][e]["speedup"] == pytest.approx(v["speedup"], rel=1e-12)
    by_work = [dict(r, seconds=float(r["spp"])) for r in doc["rows"]]
    sp = er.summarize_speedups(er.equal_error_speedups(by_work))["INTERIOR"]
    assert sp["baseline"] == "FD" and sp["speedup"] > 1     # interior beats fd on this scene


def test_equal_error_speedup_by_loglog_interpolation():
    """Baseline error = 1/√t; an estimator with half the error at the same time needs 1/4 of the
    time for equal error: speed-up 4 (interpolated); beyond the baseline's range: extrapolated."""
    base = [{"estimator": "FD", "spp": s, "seconds": t, "rmse": t ** -0.5} for s, t in ((1, 1.0), (2, 2.0), (4, 4.0), (8, 8.0), (16, 16.0))]
    other = [{"estimator": "TOTAL", "spp": s, "seconds": t, "rmse": 0.5 * t ** -0.5} for s, t in ((1, 1.0), (2, 2.0), (4, 4.0), (8, 8.0))]
    sp = er.equal_error_speedups(base + other)
    assert [s["extrapolated"] for s in sp] == [False, False, False, True]
    for s in sp:
        assert s["speedup"] == pytest.approx(4.0, rel=1e-9)
    summ = er.summarize_speedups(sp)["TOTAL"]
    assert summ["speedup"] == pytest.approx(4.0) and summ["points"] == 3 and not summ["extrapolated"]


def test_only_the_asked_estimators_run_and_bad_names_are_refused():
    a, scene = two_step_scene("x")
    rep = er.run(scene, ("INTERIOR",), [2], er.exact_reference(a))
    assert {r["estimator"] for r in rep.rows} == {"INTERIOR"}
    with pytest.raises(SceneError, match="unknown estimator"):
        er.run(scene, ("NOPE",), [2], er.exact_reference(a))
    with pytest.raises(SceneError, match="spp series"):
        er.parse_spps("4,x")
    assert er.parse_spps("4..32") == [4, 8, 16, 32]


def test_zero_reference_gives_undefined_relative_error(tmp_path):
    a, scene = two_step_scene("x")
    zero = er.Reference("exact", np.zeros((32, 32, 3)), "zero")
    rep = er.run(scene, ("INTERIOR",), [2], zero)
    assert rep.rows[0]["rel_rmse"] is None and rep.rows[0]["rmse"] > 0
    doc = json.load(open(er.write(rep, str(tmp_path))["json"]))
    assert doc["rows"][0]["rel_rmse"] is None


def test_scene_file_keeps_fd_extra_and_stays_version_1_without_it(tmp_path):
    a, scene = two_step_scene("x")
    save_scene(tmp_path / "two.npz", scene)
    back = load_scene(tmp_path / "two.npz")
    assert int(np.load(tmp_path / "two.npz")["version"]) == 2
    assert [f.h for f in back.fd_extra] == [0.005]
    np.testing.assert_array_equal(back.fd_extra[0].plus.meshes[0].vertices, scene.fd_extra[0].plus.meshes[0].vertices)
    scene.fd_extra = []
    save_scene(tmp_path / "one.npz", scene)
    assert int(np.load(tmp_path / "one.npz")["version"]) == 1
    assert load_scene(tmp_path / "one.npz").fd_extra == []


def _cli(*args, cwd, env_extra=None, pre=""):
    env = dict(os.environ, PYTHONPATH=REPO)
    code = pre + "import sys; from core.__main__ import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


def test_cli_report_on_a_demo_npz(tmp_path):
    r = _cli("demo", "sq.npz", "--kind", "occluder", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = _cli("report", "sq.npz", "--estimators", "FD,INTERIOR,PATHWARP", "--spp", "2,4", "--out", "out",
             cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    doc = json.load(open(tmp_path / "out" / "error_report.json"))
    assert doc["reference"]["kind"] == "exact" and doc["reference"]["scene"] == "square_occluder"
    assert len(doc["rows"]) == 6 and (tmp_path / "out" / "error_report.csv").exists()
    inter = [row for row in doc["rows"] if row["estimator"] in ("INTERIOR", "PATHWARP")]
    assert all(row["rel_rmse"] == pytest.approx(1.0, abs=1e-6) for row in inter)  # the missing boundary term
    assert "| FD | 2 |" in r.stdout
    # the same scene without its analytic tag: the fd reference at the two stored steps
    s = load_scene(tmp_path / "sq.npz")
    del s.info["analytic"]
    save_scene(tmp_path / "plain.npz", s)
    r = _cli("report", "plain.npz", "--estimators", "INTERIOR", "--spp", "2", "--reference-spp", "8",
             "--out", "out2", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    doc = json.load(open(tmp_path / "out2" / "error_report.json"))
    assert doc["reference"]["kind"] == "fd" and doc["reference"]["steps"] == [0.01, 0.005]
    # one step only, no tag: a clear error
    s.fd_extra = []
    save_scene(tmp_path / "one.npz", s)
    r = _cli("report", "one.npz", "--spp", "2", "--out", "out3", cwd=tmp_path)
    assert r.returncode == 2 and "two steps" in r.stderr
    assert not (tmp_path / "out3").exists()


def test_cli_report_analytic_without_matplotlib(tmp_path):
    """``--analytic NAME`` and the no-matplotlib path: no PNG (a stale one is removed), a note."""
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "error_report.png").write_bytes(b"stale")
    r = _cli("report", "--analytic", "square_x", "--estimators", "INTERIOR", "--spp", "2,4", "--out", "out",
             cwd=tmp_path, pre="import sys; sys.modules['matplotlib'] = None; ")
    assert r.returncode == 0, r.stderr
    doc = json.load(open(tmp_path / "out" / "error_report.json"))
    assert doc["plot"] is None and doc["files"]["png"] is None
    assert any("matplotlib is not available" in n for n in doc["notes"])
    assert sorted(os.listdir(tmp_path / "out")) == ["error_report.csv", "error_report.json"]
    assert doc["reference"]["kind"] == "exact" and len(doc["rows"]) == 2


def test_rows_follow_the_sample_split():
    """``sample_split="AUTO"``: a TOTAL row is the run a click would make — the pilot's counts
    (the black square: the silhouettes are all of the error, so the image passes get far fewer
    samples), said in the row; the error is that of all counts at spp within noise, the work is
    less.  ``"SPP"``: every count at the row's spp."""
    a = moving_square("occluder", 64, 48)
    ref = er.exact_reference(a)
    rows = {}
    for split in ("SPP", "AUTO"):
        rep = er.run(a.scene(), ("TOTAL",), [32], ref, seed=2, sample_split=split)
        rows[split] = rep.rows[0]
        assert rep.settings["sample_split"] == split
    assert rows["SPP"]["samples"] == "32/32/32"
    image, primary, shadow = (int(x) for x in rows["AUTO"]["samples"].split("/"))
    assert image < 32 and primary >= 32, rows["AUTO"]
    assert rows["AUTO"]["rel_rmse"] < 1.5 * rows["SPP"]["rel_rmse"], rows
    assert "samples" in er.table_text(rep) and rows["AUTO"]["samples"] in er.table_text(rep)
