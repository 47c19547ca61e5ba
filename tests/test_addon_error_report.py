"""``pathwarp.error_report`` through the real bpy module (issue 5 §4): headless on a tiny scene,
the scene restored exactly, the files and the plot image, the panel's rows; an empty output folder
is a clear error; the worker path finishes or cancels with nothing written."""
import csv
import json
import os

import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402
from test_addon_state import build, state_of  # noqa: E402

SETTINGS = dict(parameter="FRAME", p0=10.0, fd_step=1.0, spp=4, seed=2)


def setup(tmp_path, **extra):
    sc, ob = build()
    bu.load_addon()
    s = sc.path_warp
    values = dict(SETTINGS, estimators={"FD", "INTERIOR"}, output_dir=str(tmp_path))
    values.update(extra)
    for k, v in values.items():
        setattr(s, k, v)
    return sc, ob, s


def test_error_report_headless_restores_the_scene_and_writes_everything(tmp_path):
    sc, ob, s = setup(tmp_path)
    before = state_of(sc, ob)
    assert bpy.ops.pathwarp.error_report(spp_series="1,2,4", reference_spp=16) == {"FINISHED"}
    assert state_of(sc, ob) == before
    assert sorted(os.listdir(tmp_path)) == ["error_report.csv", "error_report.json", "error_report.png"]
    doc = json.load(open(tmp_path / "error_report.json"))
    ref = doc["reference"]
    assert ref["kind"] == "fd" and ref["steps"] == [1.0, 0.5] and ref["spp"] == 16
    assert ref["seed"] != 2 and ref["rms"] > 0            # independent noise, a moving cube
    with open(tmp_path / "error_report.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(r["estimator"], int(r["spp"])) for r in rows] == [
        ("FD", 1), ("FD", 2), ("FD", 4), ("INTERIOR", 1), ("INTERIOR", 2), ("INTERIOR", 4)]
    assert [float(r["rmse"]) for r in rows] == [r["rmse"] for r in doc["rows"]]
    fd = [r["rmse"] for r in doc["rows"] if r["estimator"] == "FD"]
    assert fd[-1] < fd[0]                                  # more samples, less error
    # the rows run with the scene's Sample Split (the add-on's default Auto; no TOTAL here, so
    # every count is the row's spp) and say which counts made them
    assert doc["settings"]["sample_split"] == s.sample_split == "AUTO"
    assert [r["samples"].split("/")[0] for r in rows] == ["1", "2", "4"] * 2
    img = bpy.data.images["PathWarp error_report"]
    assert tuple(img.size) == (704, 506) and img.has_data
    panel = json.loads(s.report_json)["error_report"]
    assert [list(r) for r in panel["rows"]][0] == ["estimator", "spp", "seconds", "rmse", "rel_rmse", "bias"]
    assert [r["rmse"] for r in panel["rows"]] == [r["rmse"] for r in doc["rows"]]
    from path_warp_gradient.blender import report as results
    cols, table = results.error_table(s)                  # what the Error Report panel draws
    assert cols[:2] == ["estimator", "spp"] and len(table) == 6


def test_empty_output_dir_is_a_clear_error_and_touches_nothing(tmp_path):
    sc, ob, s = setup(tmp_path, output_dir="")
    before = state_of(sc, ob)
    n_images = len(bpy.data.images)
    with pytest.raises(RuntimeError, match=r"Output Directory \(scene.path_warp.output_dir\) is empty"):
        bpy.ops.pathwarp.error_report(spp_series="1")
    with pytest.raises(RuntimeError, match="SPP Series"):
        s.output_dir = str(tmp_path)
        bpy.ops.pathwarp.error_report(spp_series="0,2")
    assert state_of(sc, ob) == before and len(bpy.data.images) == n_images
    assert os.listdir(tmp_path) == []


def test_worker_path_finishes_and_cancel_writes_nothing(tmp_path):
    sc, ob, s = setup(tmp_path, estimators={"INTERIOR"})
    from path_warp_gradient.blender import job
    from path_warp_gradient.operators import error_report
    before = state_of(sc, ob)
    r = error_report.start_job(bpy.context, s, "1,2", 8)
    assert job.active() is r and bpy.context.window_manager.path_warp_job.running   # the panel shows it
    assert state_of(sc, ob) == before                      # restored before the thread runs
    r.job.cancel()
    r.job.wait(120)
    assert r.step(bpy.context) == "CANCELLED"
    assert job.active() is None and os.listdir(tmp_path) == []
    r = error_report.start_job(bpy.context, s, "1,2", 8)
    r.job.wait(120)
    assert r.step(bpy.context) == "FINISHED", r.messages
    assert sorted(os.listdir(tmp_path)) == ["error_report.csv", "error_report.json", "error_report.png"]
    assert job.active() is None and state_of(sc, ob) == before


def test_default_series():
    bu.load_addon()
    from path_warp_gradient.operators.error_report import default_series
    assert default_series(16) == [2, 4, 8, 16]
    assert default_series(1) == [1] and default_series(3) == [1, 3]
