"""Scenes the speed work was not tuned on: dense geometry and a large texture (issue 13).

    python bench/bench_dense.py [--spheres 50] [--level 5] [--size 480x270] [--spp 16]
                                [--baseline DIR ...] [--repeat 1]

Every case runs in a fresh process per checkout (this one and each ``--baseline DIR``, another
checkout's ``DIR/core``), alternated over ``--repeat`` rounds; each prints its wall seconds and
the process's peak resident memory (``ru_maxrss``), and the report's stage seconds:

* ``total``: ``pipeline.compute`` of ``TOTAL`` under ``AUTO`` on 2 cores (the add-on's click
  without the export) on ``--spheres`` flat-shaded icospheres of ``20·4^level`` triangles each
  (50 × 20 480 ≈ 1 M triangles, every edge a crease) on a floor, under an area light, a sun of
  0.05 rad and a sphere light (radius 0.2), one sphere moving;
* ``warp``: ``WARP`` (the seed's warp made correct) at 2 spp on 1 core, the camera moving: its
  candidate table and (sample, candidate) pairs on a dense mesh;
* ``texture``: the user scene (``bench/scenes/user_scene.npz``) at 128×96, 8 spp, one bounce,
  with its image texture replaced by a 4096² float32 image: the radiance on 1 core.
"""
import argparse
import dataclasses
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
CASES = ("total", "warp", "texture")


def _look_at(eye, target):
    fwd = np.asarray(target, float) - eye
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0, 0, 1.0])
    right /= np.linalg.norm(right)
    m = np.eye(4)
    m[:3, :3] = np.column_stack([right, np.cross(right, fwd), -fwd])
    m[:3, 3] = eye
    return m


def dense_scene(S, spheres, level, size, camera_moves=False):
    """The dense scene with the core classes ``S`` (a checkout's ``core.scene``)."""
    sys.path.insert(1, os.path.join(ROOT, "tests"))
    from scenes import icosphere
    v, f = icosphere(level)
    rng = np.random.default_rng(1)
    meshes = [S.Mesh("Floor", [[-30, -30, 0], [30, -30, 0], [30, 30, 0], [-30, 30, 0]], [[0, 1, 2], [0, 2, 3]])]
    for i in range(spheres):
        c = [rng.uniform(-6, 6), rng.uniform(-2, 10), 0.45] if i else [0.0, 0.0, 0.5]
        vel = np.tile([0.1, 0.0, 0.0], (len(v), 1)) if i == 0 else None
        meshes.append(S.Mesh(f"Ball{i}", 0.45 * v + c, f, material=np.ones(len(f), np.int32), velocity=vel))
    d_cam = np.zeros((4, 4))
    if camera_moves:
        d_cam[0, 3] = 0.05
    cam = S.Camera(lens=35.0, resolution_x=size[0], resolution_y=size[1], matrix_world=_look_at(np.array([0, -8.0, 3]), [0, 2, 0.5]),
                   d_matrix_world=d_cam)
    sun = np.array([0.3, 0.2, -1.0])
    return S.Scene(cam, meshes, [S.Material("floor", albedo=np.full(3, 0.6)), S.Material("ball", albedo=np.array([0.7, 0.5, 0.3]))],
                   point_lights=[S.PointLight("Fill", np.array([-3.0, -2, 3]), 300.0, radius=0.2)],
                   sun_lights=[S.SunLight("Sun", sun / np.linalg.norm(sun), 2.0, angle=0.05)],
                   area_lights=[S.AreaLight("Key", _look_at(np.array([3.0, -3, 5]), [0, 2, 0]), size=2.0, size_y=2.0, power=800.0)])


def child(root, case, a):
    """One case on the checkout at ``root``: a JSON line."""
    sys.path.insert(0, root)
    from core import scene as S
    from core.pipeline import compute
    t0 = time.perf_counter()
    out = {}
    if case == "texture":
        from core.passes import render_passes
        from core.scenefile import load_scene
        from core.settings import Settings
        from core.state import SceneState
        sc = load_scene(os.path.join(HERE, "scenes", "user_scene.npz"))
        big = np.random.default_rng(0).random((4096, 4096, 3), dtype=np.float32)
        sc = dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, resolution_x=128, resolution_y=96),
                                 textures=[S.Texture(t.name, big, t.srgb) for t in sc.textures])
        st = SceneState(sc)
        t0 = time.perf_counter()
        render_passes(st, Settings(spp=8, seed=0, threads=1, max_bounces=1), ("radiance",))
    else:
        sc = dense_scene(S, a.spheres, a.level, a.size, camera_moves=(case == "warp"))
        t0 = time.perf_counter()
        if case == "total":
            r = compute(sc, estimators=("TOTAL",), spp=a.spp, seed=0, threads=2, sample_split="AUTO")
        else:
            r = compute(sc, estimators=("WARP",), spp=2, seed=0, threads=1)
        out["wall"] = {k: round(v, 2) for k, v in r.report["seconds"]["wall"].items()}
        out["triangles"] = r.report["scene"]["triangles"]
    out["seconds"] = round(time.perf_counter() - t0, 2)
    out["rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    print(json.dumps(out), flush=True)


def size_of(text):
    w, _, h = text.partition("x")
    return int(w), int(h or w)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--spheres", type=int, default=50)
    ap.add_argument("--level", type=int, default=5)
    ap.add_argument("--size", type=size_of, default=(480, 270))
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--baseline", action="append", default=[])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--child", nargs=2, metavar=("ROOT", "CASE"), help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        return child(a.child[0], a.child[1], a)
    roots = [ROOT] + [os.path.abspath(b) for b in a.baseline]
    for rnd in range(a.repeat):
        for case in a.cases.split(","):
            for root in roots:
                cmd = [sys.executable, os.path.abspath(__file__), "--child", root, case, "--spheres", str(a.spheres),
                       "--level", str(a.level), "--size", f"{a.size[0]}x{a.size[1]}", "--spp", str(a.spp)]
                res = subprocess.run(cmd, capture_output=True, text=True)
                line = res.stdout.strip().splitlines()[-1] if res.returncode == 0 else f"failed: {res.stderr[-400:]}"
                print(f"round {rnd + 1} {case:8s} {os.path.basename(root) or root:12s} {line}", flush=True)


if __name__ == "__main__":
    main()
