"""The boundary term's set-up at 100 k and 1 M triangles (issue 13): edge table and silhouettes
next to the geometry and BVH build, measured side by side in one run.

    python bench/bench_edges.py [--sizes 100000,1000000] [--repeat 3]

Scene: a closed UV sphere (all edges manifold but the two poles' fans, which are fine too) over
a floor, a camera and a point light, as the boundary term sees it.  For each size it prints the
seconds (best of ``--repeat``) of

* ``Geometry`` (the float64 triangle soup, normals, areas) and ``Tracer`` (Embree's BVH and the
  per-face offsets) — what every pass pays once per scene state;
* the edge table built the old way (``np.unique(axis=0)`` over sorted rows, kept here only for
  this comparison) and the new way (:func:`core.edges.edge_table`, one sort of int64 keys),
  with the peak memory of the build (tracemalloc, numpy's allocations) and the table's size,
  and the new build again on the triangles shuffled (sorts may profit from the mesh's order);
* ``silhouettes`` from the camera and from the light;

and checks that the two tables hold the same entries.
"""
import argparse
import os
import sys
import time
import tracemalloc

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from core.edges import Edges, edge_table, silhouettes  # noqa: E402
from core.geometry import Geometry  # noqa: E402
from core.scene import Camera, Material, Mesh, PointLight, Scene  # noqa: E402
from core.tracer import Tracer  # noqa: E402


def old_mesh_edges(triangles: np.ndarray) -> Edges:
    """The edge table as main built it before (``np.unique`` over rows), for comparison only."""
    t = np.asarray(triangles)
    T = len(t)
    if T == 0:
        z = np.zeros(0, np.int64)
        return Edges(z, z, z, z, z)
    ends = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    opp = np.concatenate([t[:, 2], t[:, 0], t[:, 1]])
    face = np.tile(np.arange(T), 3)
    key = np.sort(ends, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    order = np.argsort(inv, kind="stable")
    start = np.cumsum(counts) - counts
    manifold = counts == 2
    i0 = order[start[manifold]]
    i1 = order[start[manifold] + 1]
    lone = np.flatnonzero(~manifold[inv])
    return Edges(a=np.concatenate([ends[i0, 0], ends[lone, 0]]),
                 b=np.concatenate([ends[i0, 1], ends[lone, 1]]),
                 q=np.concatenate([opp[i0], opp[lone]]),
                 f0=np.concatenate([face[i0], face[lone]]),
                 f1=np.concatenate([face[i1], np.full(len(lone), -1)]))


def rows(e: Edges) -> np.ndarray:
    """The entries as sorted (a, b, q, f0, f1) rows, to compare tables up to order."""
    r = np.column_stack([e.a, e.b, e.q, e.f0, e.f1]).astype(np.int64)
    return r[np.lexsort(r.T[::-1])]


def uv_sphere(n_u, n_v, r=1.0, c=(0.0, 0.0, 1.0)):
    u = np.linspace(0, 2 * np.pi, n_u, endpoint=False)
    v = np.linspace(0, np.pi, n_v + 1)[1:-1]
    uu, vv = np.meshgrid(u, v)
    pts = np.column_stack([np.cos(uu.ravel()) * np.sin(vv.ravel()), np.sin(uu.ravel()) * np.sin(vv.ravel()),
                           np.cos(vv.ravel())])
    pts = np.vstack([pts, [[0, 0, 1], [0, 0, -1]]]) * r + c
    idx = np.arange(len(v) * n_u).reshape(len(v), n_u)
    a, b = idx[:-1], np.roll(idx[:-1], -1, axis=1)
    cc, d = idx[1:], np.roll(idx[1:], -1, axis=1)
    top, bot = len(pts) - 2, len(pts) - 1
    tris = [np.stack([a, cc, b], -1).reshape(-1, 3), np.stack([b, cc, d], -1).reshape(-1, 3),
            np.column_stack([np.full(n_u, top), idx[0], np.roll(idx[0], -1)]),
            np.column_stack([np.full(n_u, bot), np.roll(idx[-1], -1), idx[-1]])]
    return pts, np.vstack(tris)


def bench_scene(n_triangles):
    n_u = int(np.sqrt(n_triangles))
    n_v = max(3, n_triangles // (2 * n_u) + 1)
    pts, tris = uv_sphere(n_u, n_v)
    m = np.eye(4)
    a = np.deg2rad(60)
    m[:3, :3] = [[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]
    m[:3, 3] = [0, -6, 4.5]
    floor = Mesh("Floor", [[-10, -10, 0], [10, -10, 0], [10, 10, 0], [-10, 10, 0]], [[0, 1, 2], [0, 2, 3]])
    sphere = Mesh("Sphere", pts, tris, material=np.ones(len(tris), np.int32))
    return Scene(Camera(resolution_x=256, resolution_y=256, matrix_world=m), [floor, sphere],
                 [Material("floor"), Material("sphere", albedo=[0.8, 0.3, 0.2])],
                 [PointLight("Light", [2, -2, 5], 1000)])


def best(fn, repeat):
    out, ts = None, []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return min(ts), out


def peak_mb(fn):
    tracemalloc.start()
    tracemalloc.reset_peak()
    out = fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 1e6, out


def nbytes(e: Edges) -> float:
    return sum(x.nbytes for x in (e.a, e.b, e.q, e.f0, e.f1)) / 1e6


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="100000,1000000")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    print(f"{os.cpu_count()} cores; seconds are the best of {a.repeat}")
    for n in (int(x) for x in a.sizes.split(",")):
        scene = bench_scene(n)
        t_geom, geom = best(lambda: Geometry(scene), a.repeat)
        t_bvh, tracer = best(lambda: Tracer(geom), a.repeat)
        t_old, old = best(lambda: old_mesh_edges(geom.triangles), a.repeat)
        t_new, new = best(lambda: edge_table(geom.triangles, len(geom.vertices)), a.repeat)
        m_old, _ = peak_mb(lambda: old_mesh_edges(geom.triangles))
        m_new, _ = peak_mb(lambda: edge_table(geom.triangles, len(geom.vertices)))
        same = len(old) == len(new) and np.array_equal(rows(old), rows(new))
        shuffled = geom.triangles[np.random.default_rng(0).permutation(len(geom))]
        t_shuf, _ = best(lambda: edge_table(shuffled, len(geom.vertices)), a.repeat)
        cam_c = scene.camera.matrix_world[:3, 3]
        light = scene.point_lights[0].position
        t_sc, sc = best(lambda: silhouettes(geom, new, point=cam_c), a.repeat)
        t_sl, sl = best(lambda: silhouettes(geom, new, point=light), a.repeat)
        print(f"\n{len(geom):,} triangles, {len(geom.vertices):,} vertices, {len(new):,} edges"
              f" ({int(np.sum(new.f1 < 0)):,} boundary)")
        print(f"  geometry {t_geom:.3f} s   BVH (Tracer) {t_bvh:.3f} s   together {t_geom + t_bvh:.3f} s")
        print(f"  edge table, old np.unique(axis=0): {t_old:.3f} s, peak {m_old:.0f} MB, table {nbytes(old):.0f} MB")
        print(f"  edge table, new int64 keys:        {t_new:.3f} s, peak {m_new:.0f} MB, table {nbytes(new):.0f} MB"
              f"   ({t_old / t_new:.1f}x faster; {t_new / t_bvh:.2f} of the BVH build)")
        print(f"  new, triangles in random order:    {t_shuf:.3f} s")
        print(f"  tables identical up to order: {same}")
        print(f"  silhouettes from the camera {t_sc * 1e3:.1f} ms ({len(sc):,} edges),"
              f" from the light {t_sl * 1e3:.1f} ms ({len(sl):,} edges)")
        if not same:
            raise SystemExit("the new edge table differs from the old one")


if __name__ == "__main__":
    main()
