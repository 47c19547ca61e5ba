"""What a worker process costs (issue 13, :mod:`core.workers`): its start, its memory, a cold run.

    python bench/bench_workers.py [--repeat 5]

* start: from starting the process to its first message (Python, numpy, embreex and the core
  imported), over ``--repeat`` fresh workers;
* memory: the resident set of a worker once it holds a scene state (bench scene: 19 802
  triangles; the user scene ``bench/scenes/user_scene.npz``: 1 960 triangles, a texture), next to
  this process's own;
* a cold run: the user scene's radiance (256×192, 16 spp, 1 bounce) on 2 cores with no worker
  started, against the same run with the worker warm (started, the scene sent and built).
Linux (reads ``/proc``).
"""
import argparse
import dataclasses
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))
sys.path.insert(0, HERE)

import core  # noqa: E402
from bench_passes import moving_scene  # noqa: E402
from core import workers  # noqa: E402
from core.passes import render_passes  # noqa: E402
from core.scenefile import load_scene  # noqa: E402
from core.settings import Settings  # noqa: E402
from core.state import SceneState  # noqa: E402


def rss_mb(pid) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def start_seconds() -> float:
    workers.shutdown()
    t0 = time.perf_counter()
    w = workers._POOL.size(1, "core", os.path.dirname(core.__file__))[0]
    while True:
        who, msg = workers._POOL.results.get(timeout=120)
        if who is w and msg[0] == "ready":
            return time.perf_counter() - t0


def user_scene():
    sc = load_scene(os.path.join(HERE, "scenes", "user_scene.npz"))
    return dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, resolution_x=256, resolution_y=192))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    starts = [start_seconds() for _ in range(a.repeat)]
    print(f"worker start (process to first message): {min(starts):.3f}–{max(starts):.3f} s over {a.repeat}, "
          f"load {os.getloadavg()[0]:.2f}")
    for name, scene, bounces in (("bench scene", moving_scene(core, 128), 0), ("user scene", user_scene(), 1)):
        workers.shutdown()
        state = SceneState(scene)
        st = Settings(spp=4, threads=2, max_bounces=bounces)
        while True:                          # until the worker holds the scene and took items
            render_passes(state, st, ("radiance",))
            if workers.last_run()["workers"]:
                break
        w = workers._POOL.workers[0]
        print(f"{name}: worker resident {rss_mb(w.proc.pid):.0f} MB holding its state; "
              f"this process {rss_mb(os.getpid()):.0f} MB")
    state = SceneState(user_scene())
    st = Settings(spp=16, threads=2, max_bounces=1)
    cold, warm = [], []
    for _ in range(2):
        workers.shutdown()
        t0 = time.perf_counter()
        render_passes(state, st, ("radiance",))
        cold.append(time.perf_counter() - t0)
        items = workers.last_run()
        t0 = time.perf_counter()
        render_passes(state, st, ("radiance",))
        warm.append(time.perf_counter() - t0)
    print(f"user scene radiance, 2 cores: cold worker {min(cold):.2f} s (worker items {items['workers']} of "
          f"{sum(items.values())}), warm {min(warm):.2f} s")


if __name__ == "__main__":
    main()
