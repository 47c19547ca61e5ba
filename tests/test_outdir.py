"""Whole-run output folders (issue 10 §7-8, ``core/outdir.py``): a folder always holds one whole
run, old or new, and its manifest says which; a write that fails half way (a real failure: a file
name the file system refuses, a read-only folder, a killed process) leaves the previous run
byte for byte; the compute and the error report share a folder without removing each other's
files; a folder holding the user's own files is refused before anything is written."""
import hashlib
import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from core import outdir
from core.pipeline import Result

pytest.importorskip("OpenImageIO", reason="EXR writing needs OpenImageIO")
from core.imageio import read_exr, write_outputs  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def result(names, value, shape=(6, 8)):
    passes = {n: np.full((*shape, 3), value + i, np.float32) for i, n in enumerate(names)}
    return Result(passes=passes, report={"settings": {"spp": 1}, "passes": {n: {} for n in names}})


def snapshot(folder):
    """{name: sha256} of every entry (folders would show as a name without a file)."""
    out = {}
    for n in sorted(os.listdir(folder)):
        p = os.path.join(folder, n)
        out[n] = hashlib.sha256(open(p, "rb").read()).hexdigest() if os.path.isfile(p) else "dir"
    return out


def leftovers(folder):
    parent, name = os.path.split(str(folder))
    return [n for n in os.listdir(parent) if n.startswith(f".{name}{outdir.TAG}")]


def run_id(folder, manifest="report.json"):
    return json.load(open(os.path.join(folder, manifest)))["run"]["id"]


def test_a_folder_holds_exactly_one_whole_run_and_says_which(tmp_path):
    out = tmp_path / "out"
    write_outputs(str(out), result(["radiance", "grad_fd", "grad_interior"], 1.0))
    a = run_id(out)
    assert sorted(os.listdir(out)) == sorted(["report.json"] + [f"{n}.{e}" for n in
                                              ("radiance", "grad_fd", "grad_interior") for e in ("exr", "png")])
    paths = write_outputs(str(out), result(["radiance"], 5.0))
    doc = json.load(open(out / "report.json"))
    assert doc["run"]["id"] != a and doc["run"]["kind"] == "passes"
    assert sorted(doc["run"]["files"]) == ["radiance.exr", "radiance.png", "report.json"]
    assert sorted(os.listdir(out)) == ["radiance.exr", "radiance.png", "report.json"]   # no stale grad_fd
    assert sorted(paths) == sorted(str(out / n) for n in doc["run"]["files"])
    np.testing.assert_array_equal(read_exr(out / "radiance.exr"), 5.0)
    assert leftovers(out) == []


@pytest.mark.parametrize("exchange", [True, False], ids=["renameat2-exchange", "two-renames"])
def test_a_write_that_fails_half_way_leaves_the_previous_run(tmp_path, monkeypatch, exchange):
    """The second run's third file has a name longer than the file system allows (ENAMETOOLONG),
    after two files of it were written: the folder still holds the first run, byte for byte."""
    if not exchange:
        monkeypatch.setattr(outdir, "_exchange", lambda a, b: False)
    out = tmp_path / "out"
    write_outputs(str(out), result(["radiance", "grad_fd"], 1.0))
    before, a = snapshot(out), run_id(out)
    with pytest.raises(OSError):
        write_outputs(str(out), result(["radiance", "x" * 300], 9.0))
    assert snapshot(out) == before and run_id(out) == a
    np.testing.assert_array_equal(read_exr(out / "radiance.exr"), 1.0)
    assert leftovers(out) == []
    write_outputs(str(out), result(["grad_total"], 3.0))          # and the next run still works
    assert sorted(os.listdir(out)) == ["grad_total.exr", "grad_total.png", "report.json"]
    assert leftovers(out) == []


def test_the_compute_and_the_error_report_keep_each_others_files(tmp_path):
    pytest.importorskip("matplotlib")
    from core import analytic, errorreport as er
    out = tmp_path / "out"
    write_outputs(str(out), result(["radiance", "grad_fd"], 1.0))
    passes = {n: h for n, h in snapshot(out).items()}
    an = analytic.moving_square("x")
    rep = er.run(an.scene(fd_step=0.01), ("INTERIOR",), [1], er.exact_reference(an))
    er.write(rep, str(out))
    snap = snapshot(out)
    assert {n: snap[n] for n in passes} == passes                 # the compute's run, untouched
    assert {"error_report.csv", "error_report.json", "error_report.png"} <= set(snap)
    assert run_id(out, "error_report.json") != run_id(out)
    write_outputs(str(out), result(["radiance"], 2.0))            # the compute again
    snap2 = snapshot(out)
    for n in ("error_report.csv", "error_report.json", "error_report.png"):
        assert snap2[n] == snap[n]
    assert "grad_fd.exr" not in snap2
    assert leftovers(out) == []


def test_check_refuses_what_cannot_hold_a_run(tmp_path):
    (tmp_path / "a_file").write_text("x")
    with pytest.raises(outdir.OutputFolderError, match="is under .*a_file', which is a file"):
        outdir.check(str(tmp_path / "a_file" / "out"))
    with pytest.raises(outdir.OutputFolderError, match="is a file, not a folder"):
        outdir.check(str(tmp_path / "a_file"))
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "scene.blend").write_text("the user's")
    (mine / "report.json").write_text('{"not": "ours"}')           # a stranger's report.json
    with pytest.raises(outdir.OutputFolderError, match=r"not Path Warp outputs \(report.json, scene.blend\)"):
        write_outputs(str(mine), result(["radiance"], 1.0))
    assert sorted(os.listdir(mine)) == ["report.json", "scene.blend"]
    with pytest.raises(outdir.OutputFolderError, match="mount point or the root"):
        outdir.check("/")
    assert outdir.check(str(tmp_path / "new" / "deeper")) == os.path.realpath(tmp_path / "new" / "deeper")
    assert not (tmp_path / "new").exists()                          # check creates nothing


def test_a_read_only_folder_is_refused_before_anything_is_written(tmp_path, read_only_dir):
    out = tmp_path / "out"
    write_outputs(str(out), result(["radiance"], 1.0))
    before = snapshot(out)
    read_only_dir(out)
    with pytest.raises(outdir.OutputFolderError, match="is not writable"):
        write_outputs(str(out), result(["radiance"], 2.0))
    assert snapshot(out) == before and leftovers(out) == []


def test_an_interrupted_two_rename_swap_is_put_back(tmp_path):
    """The state a crash between the two renames leaves: the old run under its -old name, no
    target.  The next check puts it back whole."""
    out = tmp_path / "out"
    write_outputs(str(out), result(["radiance"], 1.0))
    before = snapshot(out)
    os.rename(out, tmp_path / f".out{outdir.TAG}old-20000101T000000Z-deadbeef")
    outdir.check(str(out))
    assert snapshot(out) == before and leftovers(out) == []


KILLED = r"""
import sys, time
import numpy as np
sys.path.insert(0, sys.argv[1])
from core import imageio
from core.pipeline import Result
real = imageio.write_exr
def slow(path, img):
    real(path, img)
    print("wrote", path, flush=True)
    time.sleep(0.2)
imageio.write_exr = slow
names = [f"p{i:02d}" for i in range(40)]
imageio.write_outputs(sys.argv[2], Result(passes={n: np.full((64, 64, 3), 7.0, np.float32) for n in names},
                                          report={"passes": {n: {} for n in names}, "settings": {}}))
"""


@pytest.mark.skipif(os.name != "posix", reason="SIGKILL")
def test_a_run_killed_mid_write_leaves_the_previous_run(tmp_path):
    out = tmp_path / "out"
    write_outputs(str(out), result(["radiance", "grad_fd"], 1.0))
    before = snapshot(out)
    proc = subprocess.Popen([sys.executable, "-c", KILLED, REPO, str(out)], stdout=subprocess.PIPE, text=True)
    written = [proc.stdout.readline() for _ in range(3)]          # three EXRs into the staging folder
    assert all(w.startswith("wrote") for w in written), written
    assert len(leftovers(out)) == 1
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    assert snapshot(out) == before
    write_outputs(str(out), result(["grad_total"], 2.0))          # the next run removes the debris
    assert leftovers(out) == [] and sorted(os.listdir(out)) == ["grad_total.exr", "grad_total.png", "report.json"]
