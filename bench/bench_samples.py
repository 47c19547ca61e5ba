"""Separate sample counts (issue 13): ``TOTAL`` with every count at spp against the AUTO split.

    python bench/bench_samples.py [--size 64] [--spp 8,32] [--seeds 3] [--threads 1]
        [--scenes square_occluder,shadow_square,square_x,square_camera]

For each analytic scene (exact reference, :mod:`core.analytic`), spp and split ("SPP", "AUTO"),
interleaved: the relative RMSE of ``grad_total`` over ``--seeds`` seeds (RMS), the best wall
seconds (or CPU seconds, ``--clock cpu``) of one run (the pilot included), the counts AUTO chose, and the efficiency ratio
``(err² · s)_SPP / (err² · s)_AUTO`` (> 1: AUTO reaches the same error sooner).  Best-of timings
because the machine is shared.
"""
import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from core.analytic import moving_square, shadow_square  # noqa: E402
from core.pipeline import compute  # noqa: E402


def make(name, w, h):
    if name == "shadow_square":
        return shadow_square(w, h)
    if name == "sun_shadow_square":
        return shadow_square(w, h, light="sun")
    return moving_square(name.split("_", 1)[1], w, h)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--spp", default="8,32")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="cpu: process CPU seconds (steadier on a loaded machine at 1 thread)")
    ap.add_argument("--scenes", default="square_occluder,shadow_square,square_x,square_camera")
    a = ap.parse_args()
    clock = time.process_time if a.clock == "cpu" else time.perf_counter
    w, h = a.size, a.size * 3 // 4
    print(f"{w}x{h} px, {a.threads} thread(s), {a.seeds} seeds, {a.clock} seconds; load average {os.getloadavg()[0]:.2f}")
    print(f"{'scene':18s} {'spp':>4s} {'split':5s} {'rel RMSE':>9s} {'best s':>7s}  counts (image / silhouettes / shadow edges)")
    for name in a.scenes.split(","):
        sc = make(name, w, h)
        exact = sc.exact()
        ref_norm = np.sqrt(np.mean(exact ** 2))
        for spp in [int(x) for x in a.spp.split(",")]:
            res = {"SPP": ([], []), "AUTO": ([], [])}
            counts = {}
            for seed in range(a.seeds):
                for split in ("SPP", "AUTO"):           # interleaved
                    t = clock()
                    r = compute(sc.scene(), estimators=("TOTAL",), spp=spp, seed=seed, sample_split=split,
                                threads=a.threads)
                    res[split][1].append(clock() - t)
                    res[split][0].append(np.sqrt(np.mean((r.passes["grad_total"] - exact) ** 2)) / ref_norm)
                    s = r.report["samples"]
                    counts[split] = (s["image_spp"], s["primary_spp"], s["shadow_spp"])
            eff = {}
            for split, (errs, secs) in res.items():
                e = float(np.sqrt(np.mean(np.square(errs))))
                eff[split] = e * e * min(secs)
                print(f"{name:18s} {spp:4d} {split:5s} {e:9.4f} {min(secs):7.3f}  {counts[split]}", flush=True)
            print(f"{'':18s} {'':4s} efficiency AUTO / SPP = {eff['SPP'] / eff['AUTO']:.2f}", flush=True)


if __name__ == "__main__":
    main()
