"""Work-item cuts and the in-order thread map (core.parallel)."""
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from core import vec
from core.boundary import primary_boundary, shadow_boundary
from core.parallel import BALANCE, MIN_ITEM, ordered_map, spans
from core.passes import ALL_PASSES, render_passes
from core.scene import Camera, Material, Mesh, PointLight, Scene
from core.settings import Settings
from core.state import SceneState
from scenes import icosphere


def _check_cover(n, item, sp):
    assert sp[0][0] == 0 and sp[-1][1] == n
    assert all(a < b for a, b in sp)
    assert all(sp[i][1] == sp[i + 1][0] for i in range(len(sp) - 1))
    assert max(b - a for a, b in sp) <= item


def test_spans_cover_and_bound():
    for n in (1, 17, 4095, 8192, 9000, 22756, 65536, 71900, 1_000_003):
        for item in (1, 100, 4096, 16384):
            _check_cover(n, item, spans(n, item))
    assert spans(0, 16384) == []


def test_small_batches_balanced():
    # 22 756 primary samples: four equal items instead of 16 384 + 6 372
    sizes = [b - a for a, b in spans(22756, 16384)]
    assert len(sizes) == BALANCE and max(sizes) - min(sizes) <= 1
    # too few samples for four items of MIN_ITEM: two
    sizes = [b - a for a, b in spans(3 * MIN_ITEM, 16384)]
    assert sizes == [3 * MIN_ITEM // 2] * 2
    # below 2 × MIN_ITEM: one item; large batches keep full items
    assert spans(MIN_ITEM, 16384) == [(0, MIN_ITEM)]
    assert [b - a for a, b in spans(5 * 16384 + 7, 16384)] == [16384] * 5 + [7]


def test_ordered_map_in_order_any_threads():
    rng = np.random.default_rng(0)
    delays = rng.random(23)

    def fn(i):
        x = np.full(20000, delays[i])
        return float(np.sqrt(x).sum())
    ref = [fn(i) for i in range(23)]
    for threads in (1, 2, 3):
        assert list(ordered_map(fn, range(23), threads)) == ref


def test_apply_is_matmul_bit_for_bit():
    rng = np.random.default_rng(1)
    R = rng.random((3, 3))
    for shape in ((5, 3), (70_001, 3), (4, 30_000, 3)):
        X = rng.random(shape)
        assert np.array_equal(vec.apply(X, R), X @ R)
    X, D = rng.random((40_000, 3)), rng.random((3, 7))
    assert np.array_equal(vec.apply(X, D), X @ D)
    assert np.array_equal(vec.apply(X[::2], R), X[::2] @ R)      # strided rows


def _foreign_thread_cpu():
    """CPU seconds per OS thread of this process that is not a Python thread (BLAS's own workers,
    started when numpy is imported)."""
    mine = {t.native_id for t in threading.enumerate()}
    cpu = {}
    for tid in os.listdir("/proc/self/task"):
        if int(tid) in mine:
            continue
        try:
            with open(f"/proc/self/task/{tid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:                  # the thread ended
            continue
        cpu[tid] = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")   # utime + stime
    return cpu


def moving_sphere(subdivisions=3, width=64, height=48):
    """A sphere (icosphere of ``subdivisions``) moving and growing over a floor under a point
    light, seen from above at an angle."""
    V, T = icosphere(subdivisions)
    V = V + [0, 0, 1]
    sphere = Mesh("Sphere", V, T, material=np.ones(len(T), np.int32), velocity=(V - [0, 0, 1]) * 0.3 + [0.5, 0.2, 0])
    floor = Mesh("Floor", [[-10, -10, 0], [10, -10, 0], [10, 10, 0], [-10, 10, 0]], [[0, 1, 2], [0, 2, 3]])
    a = np.deg2rad(60)
    m = np.eye(4)
    m[:3, :3] = [[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]
    m[:3, 3] = [0, -6, 4.5]
    return Scene(Camera(resolution_x=width, resolution_y=height, matrix_world=m), [floor, sphere],
                 [Material("floor"), Material("sphere", albedo=[0.8, 0.3, 0.2])], [PointLight("Light", [2, -2, 5], 1000)])


def blas_cpu_of_a_run() -> float:
    """CPU seconds BLAS's own threads take over every image pass and the boundary term
    (silhouettes and shadow edges) of a moving 20k-triangle sphere, in work items of 16k samples
    and on 2 threads."""
    scene = moving_sphere(subdivisions=5, width=96, height=96)
    state = SceneState(scene)                # Embree builds its BVH on threads of its own
    # edge samples enough for full work items: BLAS threads from 3 072 rows of 3 (see core.vec)
    settings = Settings(spp=8, primary_spp=128, shadow_spp=128, seed=0, threads=2, parallel="THREADS")
    before = _foreign_thread_cpu()
    render_passes(state, settings, ALL_PASSES)
    primary_boundary(state, settings)
    shadow_boundary(state, settings)
    after = _foreign_thread_cpu()
    # threads there before and after only: a thread pool's thread that is ending is not Python's
    # any more but is not BLAS's either
    return sum(after[t] - before[t] for t in before.keys() & after.keys())


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="needs Linux's /proc")
def test_no_blas_threads_in_a_run():
    """The per-sample products never reach BLAS's own threads (core.vec): they would spin after
    each call and take the cores from the thread pool.  In a fresh interpreter that imports the
    core only, so that no other library's threads (Blender's, once bpy is imported) are counted."""
    here = os.path.dirname(os.path.abspath(__file__))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.path.dirname(here), here]))
    run = subprocess.run([sys.executable, "-c", "import test_parallel as t; print(t.blas_cpu_of_a_run())"],
                         env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert float(run.stdout.split()[-1]) < 0.05


# ------------------------------------------------------------------ worker processes (core.workers)
#: runs a test makes at most until a worker that is starting takes part
_TRIES = 20


def _passes(state, parallel, threads, **kw):
    st = Settings(spp=8, seed=4, threads=threads, tile_samples=1024, parallel=parallel, **kw)
    return render_passes(state, st, ALL_PASSES)


def test_worker_processes_give_the_same_images_bit_for_bit():
    """Every pass on this process and a worker process equals the 1-thread run exactly (the
    same code on the same inputs for every work item, summed in item order), and the worker
    did compute some of the items."""
    from core import workers
    state = SceneState(moving_sphere())
    ref = _passes(state, "THREADS", 1)
    for _ in range(2):                       # the second run: the worker already has the scene
        got = _passes(state, "PROCESSES", 2)
        assert workers.status() == "processes"
        assert set(got) == set(ref)
        for name in ref:
            assert np.array_equal(got[name], ref[name]), name
    done = workers.last_run()
    assert done["workers"] > 0 and done["here"] > 0 and sum(done.values()) > 8, done


def test_worker_processes_give_the_same_boundary_terms():
    from core import workers
    state = SceneState(moving_sphere())
    for fn in (primary_boundary, shadow_boundary):
        one = fn(state, Settings(spp=32, seed=2, threads=1, tile_samples=512))
        assert np.abs(one).max() > 0
        for _ in range(_TRIES):      # a worker still starting takes no items: the run does not wait
            two = fn(state, Settings(spp=32, seed=2, threads=2, tile_samples=512, parallel="PROCESSES"))
            assert np.array_equal(one, two), fn.__name__
            if workers.last_run()["workers"] > 0:
                break
        assert workers.last_run()["workers"] > 0


def test_a_worker_that_dies_costs_nothing_but_time():
    """A worker process killed between runs (or during one): the run's items it held are
    computed here, the image is the same, and the next run starts a new worker."""
    from core import workers
    state = SceneState(moving_sphere())
    ref = _passes(state, "THREADS", 1)
    _passes(state, "PROCESSES", 2)
    for w in workers._POOL.workers:
        w.proc.kill()
        w.proc.wait()
    got = _passes(state, "PROCESSES", 2)
    for name in ref:
        assert np.array_equal(got[name], ref[name]), name
    assert workers.status() == "processes"
    for _ in range(_TRIES):          # the new worker takes items once it has started
        got = _passes(state, "PROCESSES", 2)
        for name in ref:
            assert np.array_equal(got[name], ref[name]), name
        if workers.last_run()["workers"] > 0:
            break
    assert workers.last_run()["workers"] > 0


def test_an_item_queued_behind_another_is_not_late_for_its_wait():
    """A worker holds items 0 and 1 (0.6 s and 0.42 s) while this process computes 2, 3, 4
    (0.3 s each).  When this process is done (0.9 s) the worker has been on item 1 for 0.3 s,
    less than the two item-times (0.6 s) after which an item counts as late, and it is done at
    1.02 s: this process waits for it rather than computing it again (it did, when the wait was
    counted from the hand-over: 0.9 s late by then)."""
    import worker_probe
    from core import workers
    from core.workers import Job, job_map
    state = SceneState(moving_sphere())
    pauses = (0.6, 0.42, 0.3, 0.3, 0.3)
    for _ in range(_TRIES):          # a worker ready and holding the scene
        list(job_map(Job(worker_probe.paced, state, ((0.2,) * 3,)), range(3), 1))
        if workers.last_run()["workers"] > 0:
            break
    got = list(job_map(Job(worker_probe.paced, state, (pauses,)), range(5), 1))
    assert [i for i, _ in got] == list(range(5))
    here = os.getpid()
    assert [pid != here for _, pid in got] == [True, True, False, False, False], got
    assert workers.last_run() == {"here": 3, "workers": 2}


def test_a_cancelled_run_leaves_nothing_behind_for_the_next():
    """A cancel stops a run on processes; the worker's results still on their way belong to the
    cancelled run and never reach the next one."""
    from core.errors import Cancelled
    state = SceneState(moving_sphere())
    ref = _passes(state, "THREADS", 1)
    calls = [0]

    def cancel():
        calls[0] += 1
        return calls[0] > 5
    with pytest.raises(Cancelled):
        _passes(state, "PROCESSES", 2, cancel=cancel)
    got = _passes(state, "PROCESSES", 2)
    for name in ref:
        assert np.array_equal(got[name], ref[name]), name


def test_parallel_is_checked():
    from core.errors import SceneError
    with pytest.raises(SceneError, match="parallel"):
        Settings(parallel="GPU").checked()


def test_workers_stopped_before_they_are_ready_are_no_failure():
    """Workers stopped while still starting (the add-on disabled right after a compute began,
    say) do not make the next runs fall back to threads."""
    from core import workers
    state = SceneState(moving_sphere())
    workers.shutdown()
    workers.prestart(1)
    w = workers._POOL.workers[0]
    w.stop()                                 # stopped (and gone) before its first message
    w.proc.kill()
    w.proc.wait()
    time.sleep(0.5)                          # its end reaches the pool's results
    for _ in range(_TRIES):
        _passes(state, "PROCESSES", 2)
        assert workers.status() == "processes"
        if workers.last_run()["workers"] > 0:
            break
    assert workers.last_run()["workers"] > 0


def test_a_preloaded_scene_is_built_by_the_worker_once():
    """``workers.preload`` sends the scene ahead (the worker builds its state while this process
    builds its own); a state adopting the key is not sent again and gives the same images."""
    from core import workers
    scene = moving_sphere()
    ref = _passes(SceneState(scene), "THREADS", 1)
    for _ in range(_TRIES):
        key = workers.preload(scene, 1)
        assert key is not None
        state = SceneState(scene)
        workers.adopt(state, key)
        got = _passes(state, "PROCESSES", 2)
        (w,) = [w for w in workers._POOL.workers if w.alive]
        assert key in w.states and state._worker_key == key
        for name in ref:
            assert np.array_equal(got[name], ref[name]), name
        if workers.last_run()["workers"] > 0:
            break
    assert workers.last_run()["workers"] > 0
