"""Worker processes from inside Blender (issue 13, :mod:`core.workers`), through the real bpy
module: the add-on's core is ``path_warp_gradient.core``, so a worker must load the core under
that dotted name without running the add-on's ``__init__``; the Compute operator on two cores
(this Blender and one worker) gives the image of one core bit for bit and leaves the scene as
it was; the preference ``parallel`` reaches the core; disabling the add-on stops the workers."""
import json
import os
import time

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402
import worker_probe  # noqa: E402
from test_addon_state import build, state_of  # noqa: E402

PASSES = ("radiance", "grad_fd")


def pool():
    """The add-on core's worker pool (not the top-level ``core``'s, a separate module here;
    the add-on is loaded already: :func:`blender_util.load_addon` would register it again)."""
    from path_warp_gradient.core import workers
    return workers._POOL


def cpu_seconds(pid):
    """User + system CPU seconds of a process (Linux /proc)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def idle(pids, timeout=20.0):
    """Wait until the processes stop using CPU (a worker may finish items of a run that is
    over); their CPU seconds then."""
    t_end = time.monotonic() + timeout
    last = {p: cpu_seconds(p) for p in pids}
    while time.monotonic() < t_end:
        time.sleep(0.3)
        now = {p: cpu_seconds(p) for p in pids}
        if now == last:
            return now
        last = now
    raise AssertionError(f"workers {pids} still busy after {timeout} s")


def scene_for_items():
    """build()'s scene at 128 × 96 px: 130 · 98 · 12 spp = 152 880 image samples per render,
    10 work items of 16 384 (the operator keeps the default work item), 30 for the three
    renders of FD (p0, p0 ± h)."""
    sc, ob = build()
    sc.render.resolution_x, sc.render.resolution_y = 128, 96
    s = sc.path_warp
    s.parameter, s.p0, s.fd_step, s.spp, s.estimators = "FRAME", 10.0, 0.5, 12, {"FD"}
    return sc, ob


def compute(threads, output_dir=""):
    """The Compute operator on ``threads`` cores; the data images and the stored report."""
    from path_warp_gradient.blender import images
    res, err = bu.run_operator(threads=threads, output_dir=output_dir)
    assert res == {"FINISHED"}, err
    rep = json.loads(bpy.context.scene.path_warp.report_json)
    return {n: images.get_image(n).copy() for n in PASSES}, rep


@pytest.mark.skipif(not os.path.exists("/proc/self/stat"), reason="measures the workers' CPU time in /proc")
def test_compute_on_a_worker_process_gives_the_same_image_and_restores_the_scene():
    sc, ob = scene_for_items()
    before = state_of(sc, ob)
    from path_warp_gradient.core import workers
    assert workers.can_start(), workers.status()
    two, rep = compute(2)                    # starts the worker (it may join late in this run)
    assert state_of(sc, ob) == before
    assert rep["settings"]["parallel"] == "PROCESSES" and rep["settings"]["threads"] == 2
    assert rep["blender"]["settings"]["parallel_used"] == "PROCESSES"
    assert rep["cost"]["work_items"] >= 8
    one, rep1 = compute(1)
    assert rep1["settings"]["threads"] == 1
    for n in PASSES:
        assert np.array_equal(two[n], one[n]), n
        assert np.abs(one[n]).max() > 0, n   # an image worth comparing
    # the worker is up, loaded under the add-on's dotted name (else it ends before it is ready
    # and the pool says why); the next run on two cores hands it work items
    live = [w for w in pool().workers if w.alive]
    assert len(live) == 1 and live[0].proc.poll() is None
    pid = live[0].proc.pid
    cpu0 = idle([pid])[pid]
    again, rep2 = compute(2)
    assert state_of(sc, ob) == before
    assert workers.status() == "processes" and rep2["settings"]["workers"] == "processes"
    assert [w.proc.pid for w in pool().workers if w.alive and w.ready] == [pid]
    worked = idle([pid])[pid] - cpu0
    assert worked > 0.02, f"the worker computed nothing ({worked:.3f} CPU s)"
    for n in PASSES:
        assert np.array_equal(again[n], one[n]), n


def test_worker_loads_the_core_under_the_addon_package_name_without_its_init():
    """A job whose items say where they ran: some ran in a worker, which had the core as
    ``path_warp_gradient.core`` from the linked add-on folder, the parent package a bare
    namespace (the add-on's ``__init__`` and its ``register`` never ran there) and no bpy."""
    bu.load_addon()
    from path_warp_gradient.core import workers
    from path_warp_gradient.core.analytic import moving_square
    from path_warp_gradient.core.state import SceneState
    import path_warp_gradient
    root_dir = os.path.dirname(path_warp_gradient.__file__)
    state = SceneState(moving_square("x").scene())
    job = workers.Job(worker_probe.where, state, (0.1,))
    theirs = []
    t_end = time.monotonic() + 60
    while not theirs:                        # the first job may end before the worker is ready
        out = list(workers.job_map(job, range(12), 1))
        assert [r["item"] for r in out] == list(range(12))
        assert all(r["bpy"] for r in out if r["pid"] == os.getpid())
        theirs = [r for r in out if r["pid"] != os.getpid()]
        assert time.monotonic() < t_end, f"no worker answered: {workers.status()}"
    assert workers.status() == "processes"
    for r in theirs:
        assert r["core"] == "path_warp_gradient.core"
        assert r["core_file"] == os.path.join(root_dir, "core", "__init__.py")
        assert r["root_file"] is None and not r["root_register"]
        assert not r["bpy"]


def test_preference_threads_keeps_the_work_in_blender(tmp_path):
    """``parallel = THREADS`` (add-on preference): the compute and the error report take it;
    no worker is started or handed anything; the image is the same bit for bit."""
    import addon_utils
    pkg = bu.load_addon()
    from path_warp_gradient.blender import preferences
    from path_warp_gradient.core.settings import PARALLELS
    from path_warp_gradient.operators import compute as op_compute, error_report
    assert tuple(k for k, _, _ in preferences.PARALLEL_ITEMS) == PARALLELS
    scene_for_items()
    assert preferences.get() is None and preferences.parallel() == "PROCESSES"
    ref, _ = compute(1)
    pkg.unregister()
    try:
        addon_utils.enable(pkg.__name__, default_set=True)
        p = preferences.get()
        assert p is not None and p.parallel == "PROCESSES" and preferences.parallel() == "PROCESSES"
        p.parallel = "THREADS"
        assert preferences.parallel() == "THREADS"
        s = bpy.context.scene.path_warp
        s.threads, s.output_dir = 2, str(tmp_path)
        assert op_compute.prepare(bpy.context, s).parallel == "THREADS"
        prep = error_report.prepare(bpy.context, s, spp_series="1", reference_spp=2)
        assert prep.parallel == "THREADS"
        assert error_report.core_report(prep).settings["parallel"] == "THREADS"
        before = {w.proc.pid: w for w in pool().workers if w.alive}
        cpu0 = idle(list(before)) if before and os.path.exists("/proc/self/stat") else {}
        img, rep = compute(2, str(tmp_path))
        assert rep["settings"]["parallel"] == "THREADS"
        assert rep["blender"]["settings"]["parallel_used"] == "THREADS"
        assert json.loads((tmp_path / "report.json").read_text())["settings"]["parallel"] == "THREADS"
        assert {w.proc.pid for w in pool().workers if w.alive} == set(before)
        if cpu0:
            assert idle(list(before)) == cpu0             # no worker computed anything
        for n in PASSES:
            assert np.array_equal(img[n], ref[n]), n
    finally:
        addon_utils.disable(pkg.__name__, default_set=True)
        if not hasattr(bpy.types, "PATHWARP_OT_compute_gradient"):
            pkg.register()


def test_unregister_stops_the_worker_processes():
    pkg = bu.load_addon()
    scene_for_items()
    compute(2)
    procs = [w.proc for w in pool().workers]
    assert procs and all(p.poll() is None for p in procs)
    pkg.unregister()
    try:
        assert pool().workers == []
        assert all(p.poll() is not None for p in procs)      # ended (waited for), not orphaned
    finally:
        pkg.register()
    compute(2)                                                # a later run starts workers again
    assert [w for w in pool().workers if w.alive]
