"""Radiance pass throughput against raw embreex on the same rays (DESIGN §9 bench).

    python bench/bench_radiance.py [--size 512] [--spp 16]

Scene: a floor and a UV sphere (20k triangles) under a point light.  For 1 and 2 threads it
prints the rays/s of the full radiance pass (camera + shadow rays, with sampling, float64
refinement, shading and tent splatting) next to embreex alone on the same rays, and the
seconds per stage (summed over threads).
"""
import argparse
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from core.film import Film  # noqa: E402
from core.passes import render_radiance  # noqa: E402
from core.state import SceneState, StageTimer  # noqa: E402
from core.scene import Camera, Material, Mesh, PointLight, Scene  # noqa: E402


def uv_sphere(n_u=100, n_v=100, r=1.0, c=(0, 0, 1)):
    u = np.linspace(0, 2 * np.pi, n_u, endpoint=False)
    v = np.linspace(0, np.pi, n_v + 1)[1:-1]
    uu, vv = np.meshgrid(u, v)
    pts = np.column_stack([np.cos(uu.ravel()) * np.sin(vv.ravel()), np.sin(uu.ravel()) * np.sin(vv.ravel()),
                           np.cos(vv.ravel())])
    pts = np.vstack([pts, [[0, 0, 1], [0, 0, -1]]]) * r + c
    tris = []
    idx = np.arange(len(v) * n_u).reshape(len(v), n_u)
    a, b = idx[:-1], np.roll(idx[:-1], -1, axis=1)
    cc, d = idx[1:], np.roll(idx[1:], -1, axis=1)
    tris += [np.stack([a, cc, b], -1).reshape(-1, 3), np.stack([b, cc, d], -1).reshape(-1, 3)]
    top, bot = len(pts) - 2, len(pts) - 1
    tris.append(np.column_stack([np.full(n_u, top), idx[0], np.roll(idx[0], -1)]))
    tris.append(np.column_stack([np.full(n_u, bot), np.roll(idx[-1], -1), idx[-1]]))
    return pts, np.vstack(tris)


def bench_scene(size):
    m = np.eye(4)
    a = np.deg2rad(60)
    m[:3, :3] = [[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]
    m[:3, 3] = [0, -6, 4.5]
    pts, tris = uv_sphere()
    floor = Mesh("Floor", [[-10, -10, 0], [10, -10, 0], [10, 10, 0], [-10, 10, 0]], [[0, 1, 2], [0, 2, 3]])
    sphere = Mesh("Sphere", pts, tris, material=np.ones(len(tris), np.int32))
    return Scene(Camera(resolution_x=size, resolution_y=size, matrix_world=m), [floor, sphere],
                 [Material("floor"), Material("sphere", albedo=[0.8, 0.3, 0.2])],
                 [PointLight("Light", [2, -2, 5], 1000)])


def rays_of_pass(state, film):
    """The radiance pass's own rays in float32 (for raw embreex): camera rays and one shadow ray
    per hit that faces the light (the pass traces exactly these, occluded or not)."""
    cam, tr = state.camera, state.tracer
    z = state.scene.point_lights[0].position
    oc, dc, os_, ds, ts = [], [], [], [], []
    for tile in film.tiles:
        s = film.samples(tile)
        d = cam.ray_directions(s)
        o = np.broadcast_to(cam.C, d.shape)
        h = tr.intersect(o, d)
        x = o[h.hit] + h.t[h.hit, None] * d[h.hit]
        n = state.geom.face_normal[h.prim[h.hit]]
        n = n * np.where(np.sum(n * d[h.hit], axis=1) > 0, -1.0, 1.0)[:, None]
        to = z - x
        r = np.linalg.norm(to, axis=1)
        up = np.sum(to * n, axis=1) > 0
        oc.append(o); dc.append(d)
        os_.append(x[up] + 1e-4 * n[up]); ds.append(to[up] / r[up, None]); ts.append(r[up])
    f = lambda xs: np.ascontiguousarray(np.concatenate(xs), np.float32)  # noqa: E731
    return f(oc), f(dc), f(os_), f(ds), f(ts)


def raw_scene(geom):
    """embreex's own scene of the same triangles (float32), built here, apart from the Tracer."""
    from embreex import mesh_construction, rtcore_scene
    sc = rtcore_scene.EmbreeScene()
    mesh_construction.TriangleMesh(sc, geom.vertices.astype(np.float32), geom.triangles.astype(np.int32))
    return sc


def raw_embree(sc, rays, threads, chunk=1 << 16):
    oc, dc, os_, ds, ts = rays

    def work(i):
        sl = slice(i, i + chunk)
        sc.run(oc[sl], dc[sl])
        if i < len(os_):
            sc.run(os_[sl], ds[sl], dists=ts[sl], query="OCCLUDED")

    t0 = time.perf_counter()
    with ThreadPoolExecutor(threads) as ex:
        list(ex.map(work, range(0, max(len(oc), len(os_)), chunk)))
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--spp", type=int, default=16)
    a = ap.parse_args()
    scene = bench_scene(a.size)
    state = SceneState(scene)
    film = Film(a.size, a.size, a.spp, 0)
    rays = rays_of_pass(state, film)
    sc = raw_scene(state.geom)
    n_rays = len(rays[0]) + len(rays[2])
    print(f"{a.size}x{a.size} px, {a.spp} spp: {len(rays[0]):,} camera + {len(rays[2]):,} shadow rays,"
          f" {sum(len(m.triangles) for m in scene.meshes):,} triangles, {os.cpu_count()} cores")
    print(f"{'threads':>7} {'pass s':>8} {'pass Mrays/s':>13} {'embreex s':>10} {'embreex Mrays/s':>16} {'ratio':>6}")
    for threads in (1, 2):
        state.timer = StageTimer()
        render_radiance(state, spp=1, seed=0, threads=threads)   # warm up
        state.timer = StageTimer()
        t0 = time.perf_counter()
        render_radiance(state, spp=a.spp, seed=0, threads=threads)
        t_pass = time.perf_counter() - t0
        t_raw = min(raw_embree(sc, rays, threads) for _ in range(2))
        print(f"{threads:>7} {t_pass:8.2f} {n_rays / t_pass / 1e6:13.2f} {t_raw:10.2f} {n_rays / t_raw / 1e6:16.2f}"
              f" {t_pass / t_raw:6.2f}")
        print("        stages (s, summed over threads): " +
              ", ".join(f"{k} {v:.2f}" for k, v in state.timer.seconds.items()))


if __name__ == "__main__":
    main()
