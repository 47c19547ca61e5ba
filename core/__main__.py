"""Core command line: render a saved ``.npz`` scene without Blender.

    python -m core render scene.npz --spp 64 --estimators FD --out out/
    python -m core demo out/            # write an analytic test scene as .npz (with fd states)
"""
from __future__ import annotations

import argparse
import sys
import time

from .scene import SceneError


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m core", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("render", help="render radiance and gradient estimators of an .npz scene")
    r.add_argument("scene")
    r.add_argument("--spp", type=int, default=16)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--threads", type=int, default=None)
    r.add_argument("--max-bounces", type=int, default=0)
    r.add_argument("--estimators", default="FD", help="comma-separated: FD,PATHWARP,INTERIOR,BOUNDARY,TOTAL")
    r.add_argument("--out", default="out")
    d = sub.add_parser("demo", help="save an analytic scene (with fd states) as .npz")
    d.add_argument("path")
    d.add_argument("--kind", default="x", choices=["x", "depth", "occluder"])
    d.add_argument("--fd-step", type=float, default=0.01)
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
            res = compute(scene, estimators=est, spp=a.spp, seed=a.seed, max_bounces=a.max_bounces,
                          threads=a.threads)
            paths = write_outputs(a.out, res)
            for w in res.warnings:
                print("warning:", w, file=sys.stderr)
            for lo in res.report["left_out"]:
                print("left out:", lo, file=sys.stderr)
            print(f"wrote {len(paths)} files to {a.out} in {time.perf_counter() - t0:.2f} s")
        elif a.cmd == "demo":
            from .analytic import moving_square
            from .scenefile import save_scene
            save_scene(a.path, moving_square(a.kind).scene(fd_step=a.fd_step))
            print(f"wrote {a.path}")
    except (SceneError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
