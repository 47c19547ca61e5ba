"""Benchmarks of the lights (issue 9), figures quoted in core/lights.py and the README.

1. ``many``: the light-choice rule.  A floor and a box under K lights (half points of radius 0,
   half area lights), K = 1 … 32: wall seconds and relative RMSE against a 1024-spp render, for
   "every light at every vertex" and "one light per vertex chosen by an irradiance bound", and the efficiency
   1/(error² · seconds) (higher is better; equal-time comparison).
2. ``default``: the default scene (examples/default_scene.py: a cube over a floor, 160×120) with
   its point light, and with an area light of the same power and position instead, at 64 spp
   (radiance + every gradient pass the default run makes), diffuse materials; needs bpy.

    python bench/bench_lights.py many
    python bench/bench_lights.py default
"""
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def many():
    import core.lights as L
    from core.passes import render_radiance
    from core.scene import AreaLight, Camera, Material, Mesh, PointLight, Scene
    from core.state import SceneState
    u = np.linspace(-6, 6, 7)
    X, Y = np.meshgrid(u, u)
    V = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    idx = np.arange(49).reshape(7, 7)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    T = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    box = Mesh("Box", np.array([[-0.5, -0.5, 0.7], [0.5, -0.5, 0.7], [0.5, 0.5, 0.7], [-0.5, 0.5, 0.7]]),
               [[0, 1, 2], [0, 2, 3]], material=[1, 1])
    m = np.eye(4); m[:3, 3] = [0, -0.5, 7]
    cam = Camera(resolution_x=64, resolution_y=48, matrix_world=m, lens=28)
    rows = []
    for K in (1, 2, 4, 8, 16, 32, 64):
        rng = np.random.default_rng(K)
        pts, areas = [], []
        for i in range(K):
            pos = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(1.5, 3)])
            P = 400.0 / K * rng.uniform(0.5, 1.5)
            if i % 2 == 0:
                pts.append(PointLight(f"P{i}", pos, P))
            else:
                M = np.eye(4); M[:3, 3] = pos
                areas.append(AreaLight(f"A{i}", M, size=0.6, power=P))
        sc = Scene(cam, [Mesh("F", V, T), box], [Material(), Material("b", albedo=[0.6, 0.3, 0.2])],
                   point_lights=pts, area_lights=areas)
        old = L.EVERY_LIGHT_MAX
        try:
            L.EVERY_LIGHT_MAX = 10_000
            ref = render_radiance(SceneState(sc), spp=1024, seed=99, threads=1)
            out = {}
            for mode, lim in (("every", 10_000), ("one", 0)):
                L.EVERY_LIGHT_MAX = lim
                st = SceneState(sc)
                t = time.perf_counter()
                img = render_radiance(st, spp=16, seed=1, threads=1)
                dt = time.perf_counter() - t
                err = np.sqrt(np.mean((img - ref) ** 2)) / np.sqrt(np.mean(ref ** 2))
                out[mode] = (dt, err, 1 / (err * err * dt))
        finally:
            L.EVERY_LIGHT_MAX = old
        rows.append((K, out))
        print(f"K={K:3d}  every: {out['every'][0]:.2f} s rel RMSE {out['every'][1]:.4f} eff {out['every'][2]:.0f}   "
              f"one per vertex: {out['one'][0]:.2f} s rel RMSE {out['one'][1]:.4f} eff {out['one'][2]:.0f}   "
              f"ratio one/every {out['one'][2] / out['every'][2]:.2f}", flush=True)
    return rows


def default(threads=1, repeat=3):
    """The default scene with its point light and with an area light (1 m square, the same power
    and place), diffuse or with the cube a rough metal (Principled, metallic 1, roughness 0.4).
    The four runs are interleaved ``repeat`` times and the best of each kept (a shared machine)."""
    import bpy
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    sys.path.insert(0, os.path.join(root, "examples"))
    sys.path.insert(0, os.path.join(root, "tests"))
    import blender_util as bu
    import default_scene as ds
    from core.pipeline import compute
    est = ("FD", "INTERIOR", "PATHWARP", "BOUNDARY", "TOTAL")
    scenes = {}
    for metal in (False, True):
        for kind in ("point", "area"):
            sc = ds.build_default_scene()
            bu.load_addon()
            old = next(o for o in sc.objects if o.type == "LIGHT")
            if kind == "area":
                loc, power = tuple(old.location), old.data.energy
                bpy.data.objects.remove(old)
                li = bpy.data.lights.new("Area", "AREA")
                li.energy, li.size = power, 1.0
                ob = bpy.data.objects.new("Area", li)
                sc.collection.objects.link(ob)
                ob.location = loc
            if metal:
                b = bpy.data.objects["Cube"].data.materials[0].node_tree.nodes["Principled BSDF"]
                b.inputs["Metallic"].default_value = 1.0
                b.inputs["Roughness"].default_value = 0.4
            scenes[(metal, kind)], _ = bu.export(parameter="FRAME", p0=10.0, fd_step=0.5, spp=64,
                                                 estimators=set(est))
    res = {k: np.inf for k in scenes}
    for _ in range(repeat):
        for k, scene in scenes.items():
            t = time.perf_counter()
            compute(scene, estimators=est, spp=64, threads=threads)
            res[k] = min(res[k], time.perf_counter() - t)
    for (metal, kind), best in res.items():
        print(f"default scene, {'rough metal cube' if metal else 'diffuse'}, {kind} light: {best:.2f} s "
              f"(every estimator, 64 spp, {threads} thread(s), best of {repeat} interleaved)", flush=True)
    for metal in (False, True):
        print(f"{'rough metal' if metal else 'diffuse'}: area / point = {res[(metal, 'area')] / res[(metal, 'point')]:.2f}")
    print(f"rough metal + area / diffuse + point = {res[(True, 'area')] / res[(False, 'point')]:.2f}")
    return res


if __name__ == "__main__":
    which = sys.argv[1] if len(sys.argv) > 1 else "many"
    {"many": many, "default": default}[which]()
