"""Cancel latency of an interactive run (issue 10, README "Reliability"): the time from the cancel
request (what Esc / the cancel button do: ``job.request_cancel()``) to the worker thread of
:mod:`blender.worker` having stopped, on a real run through the bpy module.

    python bench/bench_cancel.py [--size 160 120] [--spp 64] [--threads 1 2] [--at 0.1 0.3 0.5 0.7 0.9]

Scene: the embedded default scene (examples/default_scene.py), every implemented estimator.  For
each thread count it runs once to completion (the run's length T), then starts the same run again
and cancels it at each fraction of T (every stage: passes, boundary, fd), printing the latency
and where the run was (its progress message); it checks that the folder keeps the last whole run.
"""
import argparse
import os
import statistics
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "examples"))

import bpy  # noqa: E402
from default_scene import build_default_scene  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, nargs=2, default=(160, 120))
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--threads", type=int, nargs="+", default=(1, 2))
    ap.add_argument("--at", type=float, nargs="+", default=(0.1, 0.3, 0.5, 0.7, 0.9),
                    help="cancel at these fractions of the full run's length")
    ap.add_argument("--repeat", type=int, default=2)
    a = ap.parse_args()
    sc = build_default_scene(tuple(a.size))
    from path_warp_gradient.blender import job
    from path_warp_gradient.operators import compute
    s = sc.path_warp
    s.parameter, s.p0, s.fd_step, s.spp = "FRAME", 10.0, 0.5, a.spp
    s.estimators = {"FD", "INTERIOR", "PATHWARP", "BOUNDARY", "TOTAL"}
    s.output_dir = tempfile.mkdtemp(prefix="pwg_cancel_")
    print(f"default scene {a.size[0]}x{a.size[1]}, {a.spp} spp, estimators {sorted(s.estimators)}")
    print(f"{'threads':>7} {'run s':>7} {'delay s':>7} {'latency s':>10}  at")
    for threads in a.threads:
        s.threads = threads
        t0 = time.perf_counter()
        r = compute.start_job(bpy.context, s)
        while r.step(bpy.context) == "RUNNING":
            time.sleep(0.01)
        full = time.perf_counter() - t0
        files = sorted(os.listdir(s.output_dir))
        lat = []
        for delay in (f * full for f in a.at):
            for _ in range(a.repeat):
                r = compute.start_job(bpy.context, s)
                t_end = time.perf_counter() + delay
                while time.perf_counter() < t_end:
                    r.job.poll()
                    time.sleep(0.01)
                if r.job.finished:              # too late: it finished first
                    while r.step(bpy.context) == "RUNNING":
                        time.sleep(0.001)
                    continue
                where = r.job.message
                t = time.perf_counter()
                job.request_cancel()
                r.job.join()
                dt = time.perf_counter() - t
                while (st := r.step(bpy.context)) == "RUNNING":
                    time.sleep(0.001)
                assert st == "CANCELLED", (st, r.messages)
                assert sorted(os.listdir(s.output_dir)) == files       # the last whole run stays
                lat.append(dt)
                print(f"{threads:7d} {full:7.2f} {delay:7.2f} {dt:10.3f}  {where}")
        if lat:
            print(f"threads {threads}: latency median {statistics.median(lat):.3f} s, "
                  f"max {max(lat):.3f} s over {len(lat)} cancels (run {full:.2f} s)")


if __name__ == "__main__":
    main()
