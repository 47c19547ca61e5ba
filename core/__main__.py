"""Core command line: render a saved ``.npz`` scene without Blender.

    python -m core render scene.npz --spp 64 --estimators FD --out out/
    python -m core demo sq.npz --kind x  # write an analytic test scene as .npz (fd states at h, h/2)
    python -m core report sq.npz --estimators FD,INTERIOR,PATHWARP --spp 4,8,16,32 --out out/
    python -m core report --analytic square_occluder --spp 4..64 --out out/
"""
from __future__ import annotations

import argparse
import sys
import time

from .scene import SceneError
from .settings import PARALLELS


def _parallel_arg(p) -> None:
    p.add_argument("--parallel", default="PROCESSES", choices=PARALLELS, type=str.upper,
                   help="how --threads cores share the work: PROCESSES = this process and worker "
                        "processes (scales with cores), THREADS = threads of this process only")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m core", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("render", help="render radiance and gradient estimators of an .npz scene")
    r.add_argument("scene")
    r.add_argument("--spp", type=int, default=16)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--threads", type=int, default=None)
    _parallel_arg(r)
    r.add_argument("--max-bounces", type=int, default=0)
    r.add_argument("--estimators", default="FD", help="comma-separated: " + ",".join(_implemented()))
    r.add_argument("--tile-samples", type=int, default=None,
                   help="image samples per work item (bounds memory per thread; default 16384)")
    r.add_argument("--sample-split", default="SPP", choices=("SPP", "AUTO"), type=str.upper,
                   help="counts not given: SPP = --spp; AUTO = a pilot splits them when TOTAL is asked")
    r.add_argument("--image-spp", type=int, default=None, help="samples per pixel of the radiance and image passes")
    r.add_argument("--primary-spp", type=int, default=None, help="edge samples per pixel of silhouette length")
    r.add_argument("--shadow-spp", type=int, default=None, help="edge samples per pixel of shadow-edge length")
    r.add_argument("--out", default="out")
    d = sub.add_parser("demo", help="save an analytic scene (with fd states) as .npz")
    d.add_argument("path")
    d.add_argument("--kind", default="x", choices=["x", "depth", "occluder"])
    d.add_argument("--fd-step", type=float, default=0.01)
    e = sub.add_parser("report", help="error against run time of the estimators (CSV, JSON, PNG)")
    e.add_argument("scene", nargs="?", help=".npz scene (or use --analytic NAME)")
    e.add_argument("--analytic", default=None,
                   help="an analytic scene of core.analytic instead of an .npz (e.g. square_occluder)")
    e.add_argument("--estimators", default=None,
                   help="comma-separated (default: every implemented one: "
                        + ",".join(_implemented()) + ")")
    e.add_argument("--spp", default="4,8,16,32", help="spp series: 4,8,16,32 or 4..64 (doubling)")
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--threads", type=int, default=None)
    _parallel_arg(e)
    e.add_argument("--max-bounces", type=int, default=0)
    e.add_argument("--reference", default="auto", choices=["auto", "exact", "fd"],
                   help="auto: exact for analytic scenes, else fd at two steps")
    e.add_argument("--reference-spp", type=int, default=0, help="fd reference spp (0: 16 x the largest spp)")
    e.add_argument("--reference-method", default="auto", choices=["auto", "finer", "richardson"],
                   help="fd reference: the finer step h/2, Richardson from h and h/2, or auto (the one"
                        " with the smaller estimated error)")
    e.add_argument("--fd-step", type=float, default=0.01, help="fd step h for --analytic scenes")
    e.add_argument("--sample-split", default="SPP", choices=("SPP", "AUTO"), type=str.upper,
                   help="each row's counts: SPP = every count at the row's spp; AUTO = the pilot's split "
                        "(TOTAL, where the pilot costs ≤ 1/8 of the image samples; the rows say which counts it chose)")
    e.add_argument("--out", default="out")
    a = ap.parse_args(argv)
    try:
        if a.cmd == "render":
            from .imageio import write_outputs
            from .pipeline import compute
            from .scenefile import load_scene
            t0 = time.perf_counter()
            scene = load_scene(a.scene)
            est = tuple(e.strip().upper() for e in a.estimators.split(",") if e.strip())
            if "FD" in est and scene.fd_states is None:
                print(f"note: {a.scene} has no fd states; FD left out", file=sys.stderr)
                est = tuple(e for e in est if e != "FD")
            extra = {} if a.tile_samples is None else {"tile_samples": a.tile_samples}
            extra.update(sample_split=a.sample_split, image_spp=a.image_spp, primary_spp=a.primary_spp,
                         shadow_spp=a.shadow_spp)
            res = compute(scene, estimators=est, spp=a.spp, seed=a.seed, max_bounces=a.max_bounces,
                          threads=a.threads, parallel=a.parallel, **extra)
            run = {}
            paths = write_outputs(a.out, res, run_info=run)
            for w in res.warnings:
                print("warning:", w, file=sys.stderr)
            for name, n in run["nonfinite_pixels"].items():
                print(f"warning: pass {name}: {n} non-finite pixels written as 0", file=sys.stderr)
            for lo in res.report["left_out"]:
                print("left out:", lo, file=sys.stderr)
            print(f"wrote {len(paths)} files to {a.out} in {time.perf_counter() - t0:.2f} s")
        elif a.cmd == "demo":
            from .analytic import moving_square
            from .scene import FDStates
            from .scenefile import save_scene
            an = moving_square(a.kind)
            scene = an.scene(fd_step=a.fd_step)
            h2 = a.fd_step / 2       # a second step: the two-step fd reference of `report`
            scene.fd_extra = [FDStates(h2, an.at(an.p0 - h2), an.at(an.p0 + h2))]
            scene.info["analytic"] = {"name": an.name, "what": an.what}
            save_scene(a.path, scene)
            print(f"wrote {a.path}")
        elif a.cmd == "report":
            return _report(a)
    except (SceneError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except MemoryError:
        # validate() refuses images that cannot fit; this is what is left (many samples, passes)
        what = getattr(a, "scene", None) or getattr(a, "analytic", None) or a.cmd
        print(f"error: {what}: out of memory (lower the resolution, --spp or --threads)", file=sys.stderr)
        return 3
    return 0


def _implemented():
    from .estimators import NAMES
    return NAMES


def _report(a) -> int:
    from . import errorreport as er
    from .streams import REFERENCE_SEED_OFFSET
    from .scene import FDStates
    t0 = time.perf_counter()
    if (a.scene is None) == (a.analytic is None):
        raise SceneError("report: give either an .npz scene or --analytic NAME (not both)")
    if a.analytic is not None:
        from .analytic import ANALYTIC_SCENES
        if a.analytic not in ANALYTIC_SCENES:
            raise SceneError(f"--analytic: unknown scene '{a.analytic}'; choose from {sorted(ANALYTIC_SCENES)}")
        an = ANALYTIC_SCENES[a.analytic]()
        scene = an.scene(fd_step=a.fd_step)
        h2 = a.fd_step / 2
        scene.fd_extra = [FDStates(h2, an.at(an.p0 - h2), an.at(an.p0 + h2))]
        scene.info["analytic"] = {"name": an.name, "what": an.what}
        source = f"analytic scene {an.name}"
    else:
        from .scenefile import load_scene
        scene = load_scene(a.scene)
        source = a.scene
    est = (tuple(x.strip().upper() for x in a.estimators.split(",") if x.strip())
           if a.estimators else tuple(_implemented()))
    if "FD" in est and scene.fd_states is None:
        print(f"note: {source} has no fd states; FD left out", file=sys.stderr)
        est = tuple(x for x in est if x != "FD")
    spps = er.parse_spps(a.spp)
    ref_spp = a.reference_spp or 16 * max(spps)

    def progress(f, m, _last=[-1]):
        k = int(f * 20)
        if k != _last[0]:
            _last[0] = k
            print(f"  {100 * f:3.0f}%  {m}", file=sys.stderr)
    ref = er.auto_reference(scene, a.reference, spp=ref_spp, seed=a.seed + REFERENCE_SEED_OFFSET,
                            threads=a.threads, max_bounces=a.max_bounces, method=a.reference_method,
                            progress=progress, parallel=a.parallel)
    print(f"reference ({ref.kind}): {ref.note}")
    rep = er.run(scene, est, spps, ref, seed=a.seed, threads=a.threads, max_bounces=a.max_bounces,
                 progress=progress, sample_split=a.sample_split, parallel=a.parallel)
    rep.settings["source"] = source
    paths = er.write(rep, a.out, title=f"{source}: error against time (reference {ref.kind})")
    print(er.table_text(rep))
    for n in rep.notes:
        print("note:", n, file=sys.stderr)
    print(f"wrote {', '.join(p for p in paths.values() if p)} in {time.perf_counter() - t0:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
