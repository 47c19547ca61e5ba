"""Error against run time of the estimators (issue 5 §4 proof): a benchmark, not a timed test.

Two scenes:

* the embedded default scene (``examples/default_scene.py``: a cube keyframed over a floor under a
  point light, 160×120, p = frame, p0 = 10, fd_step 0.5), built through bpy and exported by the
  error-report operator's own exporter (states at p0 ± 0.5 for FD, p0 ± 0.05 and p0 ± 0.025 for
  the reference); reference: high-spp fd at the two small steps (auto: finer or Richardson), its
  own error |fd(0.05) − fd(0.025)|;
* one analytic scene (``--analytic``, default ``square_occluder``: a black square moving over an
  emitter, where only the boundary term is non-zero); reference: exact.

For every estimator of the core's table (``core.estimators.TABLE``) and a doubling series of spp
it prints the table, the equal-error speed-ups over fd, and writes ``error_report.{csv,json,png}``
to ``bench/out/<scene>/``.

    python bench/bench_error_time.py [--spp 1..64] [--reference-spp 2048] [--analytic square_occluder]
"""
import argparse
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REFERENCE_STEP = 0.05     # frames: the cube's edges move ~0.15 px over ±0.05 (fd_step 0.5: ~1.5 px)
REPO = os.path.dirname(HERE)
sys.path.insert(0, REPO)

from core import errorreport as er  # noqa: E402
from core import estimators  # noqa: E402
from core.analytic import ANALYTIC_SCENES  # noqa: E402
from core.scene import FDStates  # noqa: E402
from core.streams import REFERENCE_SEED_OFFSET  # noqa: E402


def default_scene(cache):
    """The default scene exported with the states at p0 ± 0.5, ± 0.05 and ± 0.025 (cached as .npz)."""
    from core.scenefile import load_scene, save_scene
    if os.path.exists(cache):
        return load_scene(cache)
    import bpy
    sys.path.insert(0, os.path.join(REPO, "examples"))
    from default_scene import build_default_scene
    sc = build_default_scene()
    from path_warp_gradient.operators import error_report
    s = sc.path_warp
    s.parameter, s.p0, s.fd_step = "FRAME", 10.0, 0.5
    s.estimators = {"FD"}
    scene = error_report.export_for_report(bpy.context, s, reference_step=REFERENCE_STEP)
    save_scene(cache, scene)
    return load_scene(cache)


def bench(name, scene, reference, spps, out_dir, threads, fd_spps):
    est = list(estimators.NAMES)
    print(f"\n## {name}  ({scene.camera.resolution_x}x{scene.camera.resolution_y}, estimators {est})")
    print(f"reference ({reference.kind}, {reference.details.get('seconds', 0):.1f} s): {reference.note}")
    t0 = time.perf_counter()
    rep = er.run(scene, est, {"FD": fd_spps, "*": spps}, reference, seed=0, threads=threads,
                 progress=lambda f, m: print(f"\r  {100 * f:5.1f}% {m:60.60s}", end="", file=sys.stderr))
    print(file=sys.stderr)
    rep.settings["source"] = name
    paths = er.write(rep, out_dir, title=f"{name}: error against time (reference {reference.kind})")
    print(er.table_text(rep))
    print("radiance pass alone: " + ", ".join(f"{r['spp']} spp {r['seconds']:.3f} s" for r in rep.radiance))
    for n in rep.notes:
        print("note:", n)
    print(f"({time.perf_counter() - t0:.1f} s) wrote", ", ".join(p for p in paths.values() if p))
    return rep


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spp", default="1..64", help="series: 1..64 (doubling) or 1,4,16")
    ap.add_argument("--fd-spp", default="1..256", help="FD's series (longer: equal-error interpolation)")
    ap.add_argument("--reference-spp", type=int, default=2048, help="fd reference spp (default scene)")
    ap.add_argument("--analytic", default="square_occluder", choices=sorted(ANALYTIC_SCENES))
    ap.add_argument("--fd-step", type=float, default=0.01, help="fd step of the analytic scene")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--skip-default", action="store_true", help="only the analytic scene (no bpy)")
    a = ap.parse_args(argv)
    spps = er.parse_spps(a.spp)
    out = os.path.join(HERE, "out")
    os.makedirs(out, exist_ok=True)
    print(f"estimators: {list(estimators.NAMES)}; spp {spps}; threads {a.threads or 'all'}")

    an = ANALYTIC_SCENES[a.analytic]()
    scene = an.scene(fd_step=a.fd_step)
    h2 = a.fd_step / 2
    scene.fd_extra = [FDStates(h2, an.at(an.p0 - h2), an.at(an.p0 + h2))]
    fd_spps = er.parse_spps(a.fd_spp)
    bench(an.name, scene, er.exact_reference(an), spps, os.path.join(out, an.name), a.threads,
          er.parse_spps("1..4096"))

    if not a.skip_default:
        scene = default_scene(os.path.join(out, "default_scene.npz"))
        t = time.perf_counter()
        ref = er.auto_reference(scene, "fd", spp=a.reference_spp, seed=REFERENCE_SEED_OFFSET,
                                threads=a.threads)
        ref.details["seconds"] = time.perf_counter() - t
        bench("default scene", scene, ref, spps, os.path.join(out, "default"), a.threads, fd_spps)
    return 0


if __name__ == "__main__":
    sys.exit(main())
