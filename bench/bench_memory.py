"""Peak memory of a run against image size × spp: bounded by ``Settings.tile_samples`` (issue 10 §10).

    python bench/bench_memory.py [--quick]

The default scene (examples/default_scene.py, exported once through real bpy at frame 10 with
every velocity) is run by the core in a fresh process per case, so each case's peaks are its own:
numpy's peak during the run (``tracemalloc``, which sees every numpy buffer; Embree's BVH, built
before, is not in it) and the process's resident peak (``ru_maxrss``).  A first process loads
the scene and builds its state but renders nothing: its resident peak is printed first.  A work item holds at most
``tile_samples`` image samples, so the memory in flight is ``tile_samples × threads × bytes per
sample`` however large the image or the spp; the images themselves (a few float32/float64
planes per pass) grow with the pixel count only.  Printed per case: image samples, seconds,
numpy's peak, the part the result images account for, the resident peak, and the run's own cost
estimate (``report["cost"]``: work items in flight and the film's accumulators and images) beside it.
"""
import argparse
import importlib
import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

CHILD = r"""
import json, resource, sys, time, tracemalloc
sys.path.insert(0, {root!r})
from core.scenefile import load_scene
from core.pipeline import compute
scene = load_scene({path!r})
scene.camera.resolution_x, scene.camera.resolution_y = {w}, {h}
est = {est!r}
t = time.perf_counter()
out = {{}}
if est is not None:
    tracemalloc.start()
    res = compute(scene, estimators=est, spp={spp}, threads={threads}, tile_samples={tile})
    out["cost"] = res.report["cost"]
    out["pixels_bytes"] = int(sum(a.nbytes for a in res.passes.values()))
    out["traced"] = tracemalloc.get_traced_memory()[1]
else:
    from core.state import SceneState
    SceneState(scene)
out["seconds"] = time.perf_counter() - t
out["peak"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print("RESULT " + json.dumps(out))
"""


def export_default(path):
    sys.path.insert(0, os.path.join(ROOT, "examples"))
    sys.path.insert(0, os.path.join(ROOT, "tests"))
    import default_scene as ds
    import blender_util as bu
    ds.build_default_scene()
    scene, _ = bu.export(parameter="FRAME", p0=10.0, fd_step=0.5, spp=1,
                         estimators={"INTERIOR", "BOUNDARY", "TOTAL"})
    # the scene file module of the package the exporter ran in (its own dataclasses)
    pkg = type(scene).__module__.rsplit(".", 1)[0]
    importlib.import_module(pkg + ".scenefile").save_scene(path, scene)


def run(path, w, h, spp, est, threads, tile):
    code = CHILD.format(root=ROOT, path=path, w=w, h=h, spp=spp, est=None if est is None else tuple(est),
                        threads=threads, tile=tile)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(out.stderr)
    out = out.stdout
    return json.loads(next(l for l in out.splitlines() if l.startswith("RESULT "))[7:])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small images only (a check of the script)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--tile", type=int, default=None, help="Settings.tile_samples (default: the setting's)")
    a = ap.parse_args()
    from core.settings import Settings
    tile = a.tile or Settings().tile_samples
    path = os.path.join(tempfile.mkdtemp(prefix="pwg_mem_"), "default.npz")
    export_default(path)
    base = run(path, 160, 120, 1, None, 1, tile)["peak"]
    cases = [((480, 270), 4, ("INTERIOR", "TOTAL")), ((480, 270), 64, ("INTERIOR", "TOTAL")),
             ((1920, 1080), 4, ("INTERIOR", "TOTAL")), ((1920, 1080), 64, ())]
    if a.quick:
        cases = [((160, 120), 4, ("INTERIOR",)), ((320, 240), 4, ("INTERIOR",))]
    print(f"process peak before any sample (imports, scene, state): {base / 2**20:.0f} MiB; "
          f"tile_samples {tile:,}, {a.threads} thread(s)")
    print("| image | spp | estimators | image samples | seconds | numpy peak | of it: result images | "
          "process peak | the run's estimate |")
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|")
    for (w, h), spp, est in cases:
        r = run(path, w, h, spp, est, a.threads, tile)       # no estimator: the radiance pass alone
        print(f"| {w}×{h} | {spp} | {', '.join(est) or 'radiance'} | {r['cost']['image_samples']:,} | "
              f"{r['seconds']:.1f} | {r['traced'] / 2**20:.0f} MiB | {r['pixels_bytes'] / 2**20:.0f} MiB | "
              f"{r['peak'] / 2**20:.0f} MiB | "
              f"{r['cost']['peak_bytes_estimate'] / 2**20:.0f} MiB, {r['cost']['estimated_seconds']:.0f} s |",
              flush=True)


if __name__ == "__main__":
    main()
