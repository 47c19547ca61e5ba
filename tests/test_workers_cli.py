"""``--parallel`` on the core command line (issue 13, :mod:`core.workers`): ``render`` and
``report`` on two cores give the same images whether the second core is a worker process or a
thread, the reports record which (``settings.parallel``, ``settings.workers``), and a bad value
is one clear error."""
import json
import subprocess
import sys

import numpy as np
import pytest

from core.analytic import moving_square
from core.errorreport import exact_reference, run as error_report
from core.imageio import read_exr
from core.scene import SceneError
from core.scenefile import save_scene
from core.settings import PARALLELS

PASSES = ("radiance", "grad_fd", "grad_interior")


def cli(*args, timeout=300):
    r = subprocess.run([sys.executable, "-m", "core", *map(str, args)], capture_output=True, text=True,
                       timeout=timeout)
    return r


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("scene") / "sq.npz"
    save_scene(p, moving_square("x").scene(fd_step=0.05))
    return p


def render_args(scene_file, out, how):
    """32 × 32 px at 256 spp, default work items: 34 · 34 · 256 = 295 936 samples, 19 work items
    of 16 384 per render (radiance with the interior passes, then fd's two), long enough for a
    worker started by the run to join it."""
    return ["render", scene_file, "--spp", 256, "--threads", 2, "--parallel", how,
            "--estimators", "FD,INTERIOR", "--out", out]


def images_of(out):
    return {n: read_exr(out / f"{n}.exr") for n in PASSES}


def test_render_same_images_on_processes_and_threads(scene_file, tmp_path):
    out = {}
    for how in ("threads", "processes"):          # either case: the parser upper-cases it
        r = cli(*render_args(scene_file, tmp_path / how, how))
        assert r.returncode == 0, r.stderr
        rep = json.loads((tmp_path / how / "report.json").read_text())
        assert rep["settings"]["parallel"] == how.upper() and rep["settings"]["threads"] == 2
        assert rep["cost"]["work_items"] >= 8
        out[how] = rep, images_of(tmp_path / how)
    assert out["processes"][0]["settings"]["workers"] == "processes"
    # prestarted while the scene is read and built, the worker computes part of the run
    assert out["processes"][0]["settings"]["work_items_workers"] > 0, out["processes"][0]["settings"]
    assert out["threads"][0]["settings"]["workers"] == "threads (asked for)"
    assert out["threads"][0]["settings"]["work_items_workers"] == 0
    for n in PASSES:
        a, b = out["processes"][1][n], out["threads"][1][n]
        assert np.abs(a).max() > 0, n
        assert np.array_equal(a, b), n
    # the same command in this process, its workers up from a first run: the last render's
    # results came partly from a worker, and the images are still those of the threads
    from core import workers
    from core.__main__ import main
    try:
        for k in range(2):
            assert main([str(a) for a in render_args(scene_file, tmp_path / f"here{k}", "PROCESSES")]) == 0
        assert workers.last_run()["workers"] > 0, workers.last_run()
        here = images_of(tmp_path / "here1")
        for n in PASSES:
            assert np.array_equal(here[n], out["threads"][1][n]), n
    finally:
        workers.shutdown()


def test_report_records_parallel_and_workers(tmp_path):
    """``report`` on the exact reference: every row's run took ``--parallel``; the JSON says so.
    128 and 256 spp: 34 · 34 · 256 = 295 936 samples, 19 work items (a worker started by the
    first rows can take part in the later ones)."""
    rows = {}
    for how in PARALLELS:
        r = cli("report", "--analytic", "square_x", "--spp", "128,256", "--estimators", "INTERIOR",
                "--threads", 2, "--parallel", how, "--out", tmp_path / how)
        assert r.returncode == 0, r.stderr
        doc = json.loads((tmp_path / how / "error_report.json").read_text())
        assert doc["settings"]["parallel"] == how and doc["settings"]["threads"] == 2
        assert isinstance(doc["settings"]["workers"], str)
        rows[how] = doc["rows"]
    doc = json.loads((tmp_path / "PROCESSES" / "error_report.json").read_text())
    assert doc["settings"]["workers"] == "processes"
    # the same samples, so the same errors (the seconds differ)
    assert [(r["estimator"], r["spp"], r["rmse"], r["bias"]) for r in rows["PROCESSES"]] == \
           [(r["estimator"], r["spp"], r["rmse"], r["bias"]) for r in rows["THREADS"]]


@pytest.mark.parametrize("cmd", ["render", "report"])
def test_bad_parallel_is_a_clear_error(scene_file, tmp_path, cmd):
    r = cli(cmd, scene_file, "--parallel", "FOO", "--out", tmp_path / "out", timeout=60)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert "--parallel" in last and "'FOO'" in last and "PROCESSES" in last and "THREADS" in last, r.stderr
    assert not (tmp_path / "out").exists()


def test_bad_parallel_in_the_api_names_the_setting():
    """The same check without the command line: the error report's runs and its fd reference
    refuse it before any work (core.settings.Settings.checked)."""
    a = moving_square("x")
    scene = a.scene(fd_step=0.05)
    with pytest.raises(SceneError, match=r"parallel must be one of \['PROCESSES', 'THREADS'\], got 'FOO'"):
        error_report(scene, ("INTERIOR",), [1], exact_reference(a), parallel="FOO")
