"""The image passes against raw embreex, side by side in one run (issue 13).

    python bench/bench_passes.py [--size 512] [--spp 16] [--repeat 3] [--baseline /path/to/checkout]
    python bench/bench_passes.py --scene bench/scenes/user_scene.npz --size 256x192 --bounces 1

Scene: :func:`bench_radiance.bench_scene` (a floor and a 20k-triangle UV sphere under a point
light) with the sphere moving and growing, so every derivative is non-zero; or ``--scene``, a
core scene file at ``--size`` px (``bench/scenes/user_scene.npz``, written by
``bench/export_user_scene.py``: a user's scene with area, sphere, mesh and world lights, rough
metal, a texture and a moving ball).  In one process, interleaved and repeated (the best of the
repeats quoted: on a shared machine the fastest run is the one least disturbed by others):

* raw embreex on the radiance pass's own rays against the radiance pass, at 1 and 2 threads:
  the pass's rays/s as a share of Embree's.  On the bench scene the rays are rebuilt (camera
  rays + one shadow ray per lit hit, float32, chunks of 65 536 on a thread pool); with
  ``--scene`` every ray batch one render hands to Embree is recorded (camera rays, every
  light's shadow rays, bounces) and replayed on the same BVHs in chunks of 65 536;
* each gradient / motion pass (``grad_interior``, ``grad_pathwarp``, the motion passes) with its
  radiance, as a multiple of the radiance pass alone at the same spp (1 thread);
* 2 cores against 1 (radiance and interior), on this process and a worker process
  (``Settings.parallel = "PROCESSES"``, the default) and on 2 threads; ``--two-cores``: only
  that, and ``TOTAL`` and its boundary term alone (at ``--boundary-spp``), in ``--repeat``
  alternated rounds with each round's ratios and their median;
* ``--total``: ``pipeline.compute`` of ``TOTAL`` (interior + boundary: silhouettes of the moving
  sphere, its shadow on the floor) with every count at spp and with the AUTO split, against
  ``compute`` of the radiance alone (1 thread), and 2 threads against 1 for the radiance,
  ``TOTAL`` and its boundary term alone (also at ``--boundary-spp`` edge samples per px, default
  256, and 1 image sample: at 16 spp the boundary term takes a few hundredths of a second);
* ``--clock cpu``: the timings in the process's CPU seconds (on a machine other jobs load, CPU
  seconds of a 1-thread run are far steadier than wall seconds; the 2-thread figures are then
  not speed-ups);
* memory in flight: the peak traced by ``tracemalloc`` over one render at several
  ``tile_samples`` (1 thread); its slope is the bytes per image sample of a work item.

``--baseline DIR`` (repeatable) also loads ``DIR/core`` (another checkout, e.g. main) as another
package and measures it in the same run, interleaved with this checkout's, for before/after
figures; the subjects are named by the checkouts' directories.
"""
import argparse
import dataclasses
import importlib.util
import os
import sys
import time
import tracemalloc
from concurrent.futures import ThreadPoolExecutor

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
#: image size of the memory measurement
MEMORY_SIZE = 128
sys.path.insert(0, os.path.join(HERE, ".."))
sys.path.insert(0, HERE)

from bench_radiance import bench_scene, raw_embree, raw_scene, rays_of_pass  # noqa: E402


def load_core(root, name):
    """``root/core`` imported as package ``name`` (its relative imports stay inside it)."""
    init = os.path.join(root, "core", "__init__.py")
    spec = importlib.util.spec_from_file_location(name, init, submodule_search_locations=[os.path.dirname(init)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    for sub in ("scene", "state", "passes", "settings", "film"):
        importlib.import_module(f"{name}.{sub}")
    return mod


def moving_scene(core, size):
    """The bench scene rebuilt with ``core``'s own classes, the sphere moving and growing."""
    ref = bench_scene(size)
    S = sys.modules[core.__name__ + ".scene"]
    cam = S.Camera(resolution_x=size, resolution_y=size, matrix_world=ref.camera.matrix_world)
    meshes = []
    for m in ref.meshes:
        vel = np.zeros_like(m.vertices)
        if m.name == "Sphere":
            vel = (m.vertices - [0, 0, 1]) * 0.3 + [0.5, 0.2, 0.0]
        meshes.append(S.Mesh(m.name, m.vertices, m.triangles, material=m.material, velocity=vel))
    mats = [S.Material(m.name, albedo=m.albedo) for m in ref.materials]
    lights = [S.PointLight(l.name, l.position, l.power) for l in ref.point_lights]
    return S.Scene(cam, meshes, mats, lights)


def file_scene(core, path, size):
    """The scene file ``path`` read by ``core``'s own reader, its camera at ``size`` (w, h) px."""
    scene = importlib.import_module(core.__name__ + ".scenefile").load_scene(path)
    cam = dataclasses.replace(scene.camera, resolution_x=size[0], resolution_y=size[1])
    return dataclasses.replace(scene, camera=cam)


def parse_size(text):
    """``"512"`` → (512, 512), ``"256x192"`` → (256, 192)."""
    w, _, h = text.partition("x")
    return int(w), int(h or w)


#: the scene file (``--scene``) and bounces (``--bounces``) every Subject renders
SCENE = {"path": None, "bounces": None}


class Subject:
    """One checkout's core: its scene state and a timed render of a pass set."""

    def __init__(self, core, size):
        self.core = core
        self.passes = sys.modules[core.__name__ + ".passes"]
        self.Settings = sys.modules[core.__name__ + ".settings"].Settings
        state_mod = sys.modules[core.__name__ + ".state"]
        size = (size, size) if isinstance(size, int) else size
        scene = file_scene(core, SCENE["path"], size) if SCENE["path"] else moving_scene(core, size[0])
        self.state = state_mod.SceneState(scene)
        self.sets = {"radiance": ("radiance",), "interior": ("grad_interior",),
                     "pathwarp": ("grad_pathwarp",), "motion": tuple(self.passes.MOTION_PASSES)}

    @property
    def has_workers(self) -> bool:
        """The checkout spreads work over processes too (``Settings.parallel``)."""
        return "parallel" in {f.name for f in dataclasses.fields(self.Settings)}

    def modes(self, threads):
        """The ways of spreading ``threads`` this checkout has (each timed)."""
        return ("PROCESSES", "THREADS") if threads > 1 and self.has_workers else (None,)

    def render(self, which, spp, threads, tile_samples=None, parallel=None):
        kw = {} if tile_samples is None else {"tile_samples": tile_samples}
        if SCENE["bounces"] is not None:
            kw["max_bounces"] = SCENE["bounces"]
        if parallel is not None:
            kw["parallel"] = parallel
        st = self.Settings(spp=spp, seed=0, threads=threads, **kw)
        t0 = CLOCK[0]()
        out = self.passes.render_passes(self.state, st, self.sets[which])
        return CLOCK[0]() - t0, out


def pass_rays(subject, spp):
    """The radiance pass's own rays in float32 (:func:`bench_radiance.rays_of_pass`) with this
    checkout's film."""
    film_mod = sys.modules[subject.core.__name__ + ".film"]
    cam = subject.state.camera
    return rays_of_pass(subject.state, film_mod.Film(cam.width, cam.height, spp, 0))


class _Recorder:
    """An Embree scene that keeps a float32 copy of every ray batch it is asked to trace."""

    def __init__(self, scene, calls):
        self.scene, self.calls = scene, calls

    def run(self, o, d, dists=None, query="INTERSECT"):
        self.calls.append((self.scene, o.copy(), d.copy(), None if dists is None else dists.copy(), query))
        return self.scene.run(o, d, dists=dists, query=query)


def recorded_rays(subject, spp):
    """Every ray batch one radiance render at ``spp`` (1 thread) hands to Embree, as
    ``(scene, origins, directions, distances, query)``: the pass's own rays on any scene."""
    tracer = subject.state.tracer
    saved = dict(tracer._subsets)
    calls = []
    try:
        for k, (sc, prims) in saved.items():
            tracer._subsets[k] = (None if sc is None else _Recorder(sc, calls), prims)
        subject.render("radiance", spp, 1)
    finally:
        tracer._subsets.clear()
        tracer._subsets.update(saved)
    return calls


def replay(calls, threads, chunk=1 << 16):
    """Raw embreex on recorded ray batches (:func:`recorded_rays`), cut into chunks of at most
    ``chunk`` rays, on ``threads`` threads; wall seconds."""
    jobs = [(sc, o[a:a + chunk], d[a:a + chunk], None if t is None else t[a:a + chunk], q)
            for sc, o, d, t, q in calls for a in range(0, len(o), chunk)]

    def work(job):
        sc, o, d, t, q = job
        sc.run(o, d, dists=t, query=q)

    t0 = time.perf_counter()
    with ThreadPoolExecutor(threads) as ex:
        list(ex.map(work, jobs))
    return time.perf_counter() - t0


def peak_bytes(subject, which, spp, tile_samples):
    """Peak traced memory of one render (1 thread) above what was allocated before it."""
    tracemalloc.start()
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    subject.render(which, spp, 1, tile_samples)
    peak = tracemalloc.get_traced_memory()[1] - base
    tracemalloc.stop()
    return peak


def baselines(a):
    """``[(name, root, module), …]`` of the ``--baseline`` checkouts: named by their directory
    (9 characters, unique), imported as ``core_base<k>``."""
    out, seen = [], {"this"}
    for k, root in enumerate(a.baseline):
        name = os.path.basename(os.path.normpath(root))[:9]
        name = name if name not in seen else f"{name[:7]}#{k}"
        seen.add(name)
        out.append((name, root, f"core_base{k}"))
    return out


#: the clock of every timing (``--clock``)
CLOCK = [time.perf_counter]


def best(xs):
    """The figure quoted for repeated timings: the best (least disturbed) run."""
    return min(xs)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=parse_size, default=(512, 512), help="px: 512 or 256x192")
    ap.add_argument("--scene", default=None, help="a core scene file (.npz) instead of the bench scene")
    ap.add_argument("--bounces", type=int, default=None, help="max_bounces (default: the core's)")
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline", action="append", default=[],
                    help="another checkout whose core/ is measured in the same run (repeatable)")
    ap.add_argument("--skip-memory", action="store_true")
    ap.add_argument("--memory-only", action="store_true")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="cpu: the process's CPU seconds (all threads) instead of wall seconds; robust "
                         "to other jobs at 1 thread, meaningless for the 2-thread speed-up")
    ap.add_argument("--total", action="store_true", help="only the TOTAL / radiance timings of pipeline.compute")
    ap.add_argument("--two-cores", action="store_true",
                    help="only 2 cores against 1 (radiance, interior; worker processes and threads), "
                         "--repeat rounds, each round's ratios and their median")
    ap.add_argument("--boundary-spp", type=int, default=256,
                    help="--total: edge samples per px of the run that times the boundary term's threads")
    a = ap.parse_args()
    CLOCK[0] = time.process_time if a.clock == "cpu" else time.perf_counter
    SCENE.update(path=a.scene, bounces=a.bounces)
    print(f"clock: {a.clock} seconds")

    if a.total:
        return total(a)
    if a.two_cores:
        return two_cores(a)
    subjects = {"this": Subject(load_core(os.path.join(HERE, ".."), "core_this"), a.size)}
    for name, root, module in baselines(a):
        subjects[name] = Subject(load_core(root, module), a.size)
    this = subjects["this"]
    if a.scene:
        calls = recorded_rays(this, a.spp)
        n_rays = sum(len(c[1]) for c in calls)
        what = (f"{n_rays:,} rays in {len(calls)} batches ({n_rays / (a.size[0] * a.size[1] * a.spp):.2f} per sample), "
                f"max_bounces {this.Settings().max_bounces if a.bounces is None else a.bounces}")

        def raw(threads):
            return replay(calls, threads)
    else:
        rays = pass_rays(this, a.spp)
        sc = raw_scene(this.state.geom)
        n_rays = len(rays[0]) + len(rays[2])
        what = f"{len(rays[0]):,} camera + {len(rays[2]):,} shadow rays"

        def raw(threads):
            return raw_embree(sc, rays, threads)
    load0 = os.getloadavg()
    print(f"{a.scene or 'bench scene'}: {a.size[0]}x{a.size[1]} px, {a.spp} spp: {what}, "
          f"{len(this.state.geom):,} triangles, {os.cpu_count()} cores, load average {load0[0]:.2f}")
    for s in subjects.values():                      # warm up (face tables, BVH, caches)
        for w in s.sets:
            s.render(w, 1, 1)

    if a.memory_only:
        return memory(a)
    t = {}                                           # (subject, what, threads) -> [seconds]
    emb = {1: [], 2: []}
    for r in range(a.repeat):
        for threads in (1, 2):
            c0 = CLOCK[0]()
            wall = raw(threads)
            emb[threads].append(wall if CLOCK[0] is time.perf_counter else CLOCK[0]() - c0)
            for name, s in subjects.items():
                for w in (("radiance", "interior") if threads == 2 else s.sets):
                    for mode in s.modes(threads):
                        t.setdefault((name, w, threads, mode), []).append(s.render(w, a.spp, threads, parallel=mode)[0])
    load1 = os.getloadavg()

    print(f"\nraw embreex on the pass's rays: 1 thread {best(emb[1]):.3f} s ({n_rays / best(emb[1]) / 1e6:.2f} Mrays/s), "
          f"2 threads {best(emb[2]):.3f} s ({n_rays / best(emb[2]) / 1e6:.2f} Mrays/s)")
    print(f"{'code':>9} {'threads':>7} {'spread':>9} {'radiance s':>10} {'Mrays/s':>8} {'of embreex':>10}   (goal ≥ 50 %)")
    for name, s in subjects.items():
        for threads in (1, 2):
            for mode in s.modes(threads):
                tr = best(t[(name, "radiance", threads, mode)])
                print(f"{name:>9} {threads:>7} {(mode or '').lower():>9} {tr:10.3f} {n_rays / tr / 1e6:8.2f} "
                      f"{best(emb[threads]) / tr:10.0%}")
    print(f"\n{'code':>9} {'pass (1 thread)':>16} {'seconds':>8} {'× radiance':>10}   (goal ≤ 2×)")
    for name, s in subjects.items():
        tr = best(t[(name, "radiance", 1, None)])
        for w in s.sets:
            tw = best(t[(name, w, 1, None)])
            print(f"{name:>9} {w:>16} {tw:8.3f} {tw / tr:10.2f}")
    print(f"\n{'code':>9} {'pass':>10} {'spread':>9} {'2 threads / 1':>14}   (goal ≥ 1.8×)")
    for name, s in subjects.items():
        for w in ("radiance", "interior"):
            for mode in s.modes(2):
                print(f"{name:>9} {w:>10} {(mode or 'threads').lower():>9} "
                      f"{best(t[(name, w, 1, None)]) / best(t[(name, w, 2, mode)]):14.2f}")
        if s.has_workers:
            first = t[(name, "radiance", 2, "PROCESSES")][0]
            print(f"{name:>9} first 2-core radiance (worker starting, scene sent and built): {first:.3f} s "
                  f"against {best(t[(name, 'radiance', 2, 'PROCESSES')]):.3f} s warm")
    print(f"load average during the timings: {load0[0]:.2f} → {load1[0]:.2f} (2 cores; above ~0.5 others were running)")

    if not a.skip_memory:
        memory(a)


def two_cores(a):
    """2 cores against 1 on this checkout, in ``--repeat`` rounds of 1 thread, this process + a
    worker process, 2 threads: the radiance and interior passes (``render_passes`` on one state),
    ``TOTAL`` through ``pipeline.compute`` (every count at spp) and its boundary term alone at
    ``--boundary-spp`` edge samples and 1 image sample (the seconds the report gives
    ``grad_boundary``); each round's ratios printed and their median: on a shared machine one
    round's ratio can be off by a third either way."""
    s = Subject(load_core(os.path.join(HERE, ".."), "core_this"), a.size)
    pipeline = importlib.import_module("core_this.pipeline")
    scene = s.state.scene
    bounces = {} if a.bounces is None else {"max_bounces": a.bounces}
    runs = ((1, None), (2, "PROCESSES"), (2, "THREADS"))

    def timed(w, threads, mode):
        if w in ("radiance", "interior"):
            return s.render(w, a.spp, threads, parallel=mode)[0]
        kw = dict(estimators=("TOTAL",), **bounces, **({} if mode is None else {"parallel": mode}))
        if w == "boundary":
            kw.update(image_spp=1, primary_spp=a.boundary_spp, shadow_spp=a.boundary_spp)
        t0 = CLOCK[0]()
        r = pipeline.compute(scene, spp=a.spp, seed=0, threads=threads, **kw)
        return r.report["seconds"]["wall"]["grad_boundary"] if w == "boundary" else CLOCK[0]() - t0
    whats = ("radiance", "interior", "TOTAL", "boundary")
    for w in whats:
        timed(w, 1, None)
        timed(w, 2, "PROCESSES")                 # the worker started and holding the scene
    print(f"{a.scene or 'bench scene'}: {a.size[0]}x{a.size[1]} px, {a.spp} spp (boundary: {a.boundary_spp} edge "
          f"spp, 1 image spp), {a.repeat} rounds, load {os.getloadavg()[0]:.2f}")
    for w in whats:
        ratios = {m: [] for _, m in runs[1:]}
        for r in range(a.repeat):
            secs = {m: timed(w, th, m) for th, m in runs}
            for m in ratios:
                ratios[m].append(secs[None] / secs[m])
            print(f"{w:>9} round {r + 1}: 1 thread {secs[None]:.3f} s, "
                  + ", ".join(f"2 {m.lower()} {secs[m]:.3f} s ({ratios[m][-1]:.2f}×)" for m in ratios), flush=True)
        print(f"{w:>9} median 2 cores / 1: " + ", ".join(f"{m.lower()} {np.median(ratios[m]):.2f}× "
                                                      f"({min(ratios[m]):.2f}–{max(ratios[m]):.2f})" for m in ratios))
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


def total(a):
    """``TOTAL`` through the pipeline (every count at spp, and AUTO) against the radiance alone
    (1 thread), and 2 threads against 1 for the radiance, ``TOTAL`` and its boundary term alone
    (the wall seconds the report gives ``grad_boundary``), the latter also at ``--boundary-spp``
    edge samples (1 image sample per pixel), where the boundary term is not a few hundredths of
    a second."""
    core = load_core(os.path.join(HERE, ".."), "core_this")
    pipeline = importlib.import_module(f"{core.__name__}.pipeline")
    scene = file_scene(core, a.scene, a.size) if a.scene else moving_scene(core, a.size[0])
    runs = {"radiance": dict(estimators=()), "TOTAL (SPP)": dict(estimators=("TOTAL",)),
            "TOTAL (AUTO)": dict(estimators=("TOTAL",), sample_split="AUTO"),
            # the boundary term where it is most of the run: 1 image sample per pixel
            "boundary run": dict(estimators=("TOTAL",), image_spp=1, primary_spp=a.boundary_spp,
                                 shadow_spp=a.boundary_spp)}
    pipeline.compute(scene, spp=1, threads=1, estimators=("TOTAL",))       # warm-up
    spreads = {1: (None,), 2: ("PROCESSES", "THREADS")}
    t, counts, bnd = {}, {}, {}
    for _ in range(a.repeat):
        for threads in (1, 2):
            for k, kw in runs.items():
                if threads == 2 and k == "TOTAL (AUTO)":
                    continue
                if a.bounces is not None:
                    kw = dict(kw, max_bounces=a.bounces)
                for mode in spreads[threads]:
                    extra = {} if mode is None else {"parallel": mode}
                    t0 = CLOCK[0]()
                    r = pipeline.compute(scene, spp=a.spp, seed=0, threads=threads, **kw, **extra)
                    t.setdefault((k, threads, mode), []).append(CLOCK[0]() - t0)
                    bnd.setdefault((k, threads, mode), []).append(r.report["seconds"]["wall"].get("grad_boundary", 0.0))
                s = r.report["samples"]
                counts[k] = (s["image_spp"], s["primary_spp"], s["shadow_spp"])
    print(f"{a.scene or 'bench scene'}: {a.size[0]}x{a.size[1]} px, {a.spp} spp, best of {a.repeat} interleaved; "
          f"load {os.getloadavg()[0]:.2f}")
    for k in runs:
        if k == "boundary run":
            continue
        tk = best(t[(k, 1, None)])
        print(f"{k:>14}: {tk:7.3f} s  {tk / best(t[('radiance', 1, None)]):5.2f}× radiance (1 thread)   "
              f"counts image / silhouettes / shadow edges {counts[k]}")
    print("2 threads / 1 (goal ≥ 1.8×; the wall clock), on this process and a worker process / on threads:")
    for k in ("radiance", "TOTAL (SPP)"):
        print(f"{k:>14}: " + " / ".join(f"{best(t[(k, 1, None)]) / best(t[(k, 2, m)]):5.2f}×" for m in spreads[2]))
    for k, what in (("TOTAL (SPP)", f"{a.spp} spp"), ("boundary run", f"{a.boundary_spp} spp, image 1 spp")):
        b1 = best(bnd[(k, 1, None)])
        print(f"{'boundary term':>14}: " + " / ".join(f"{b1 / best(bnd[(k, 2, m)]):5.2f}× ({b1:.3f} s → "
                                                     f"{best(bnd[(k, 2, m)]):.3f} s)" for m in spreads[2])
              + f"; edge samples at {what}")


def memory(a):
    """Peak traced memory over work-item sizes on a 128×128 image (its accumulators and output
    images are small and fixed; the slope over the sizes is what a work item's samples cost)."""
    subjects = {"this": Subject(sys.modules["core_this"], MEMORY_SIZE)}
    for name, _, module in baselines(a):
        subjects[name] = Subject(sys.modules[module], MEMORY_SIZE)
    spp = a.spp
    sizes = (8192, 16384, 32768, 65536)
    print(f"\nmemory in flight ({MEMORY_SIZE}x{MEMORY_SIZE} px, {spp} spp, tracemalloc peak of one render, 1 thread; "
          f"goal ≤ 300 B/sample)")
    for name, s in subjects.items():
        for w in s.sets:
            s.render(w, 1, 1)                        # per-state tables are built once, not measured
            peaks = [peak_bytes(s, w, spp, ts) for ts in sizes]
            slope = np.polyfit(sizes, peaks, 1)[0]
            print(f"{name:>9} {w:>10}: " + ", ".join(f"{ts // 1024}k {p / 1e6:.1f} MB" for ts, p in zip(sizes, peaks))
                  + f"  → {slope:.0f} B/sample")


if __name__ == "__main__":
    main()
