"""What a compiled kernel would give the radiance pass (issue 13): a feasibility bench, not the product.

    python bench/bench_compiled.py [--size 512] [--spp 16]

Needs numba (``pip install numba==0.61.2 "numpy<2" embreex==4.4.0.post1`` in a separate venv):
an optional, bench-only dependency that the core, the add-on and the tests never import.

The bench scene's radiance pass (:func:`bench_radiance.bench_scene`: a floor and a 20k-triangle
sphere under one point light, Lambert, no bounce — only that case) with its per-sample
arithmetic in three numba kernels (``nogil``) around the same two Embree calls per work item
as the core: camera ray directions; the float64 distance to the hit's plane, the hit point,
the light's direction, cosine and inverse square distance and the shadow ray leaving at the
face's spawn offset (:meth:`core.tracer.Tracer.spawn`, :meth:`~core.tracer.Tracer.end_margin`);
then ``ρ/π · I cos/r²`` splatted with the tent filter and its weight
(:meth:`core.film.Film.finish`).  The image is checked against the core's pass (relative RMS
difference printed; float32 directions are the only change), then timed against the core's
pass and raw embreex on the same rays (:func:`bench_radiance.rays_of_pass`), at 1 and 2
threads, with numba's first-call cost (compiling, or loading its on-disk cache).
"""
import argparse
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))
sys.path.insert(0, HERE)

t0 = time.perf_counter()
from numba import njit  # noqa: E402
T_IMPORT = time.perf_counter() - t0

from bench_radiance import bench_scene, raw_embree, raw_scene, rays_of_pass  # noqa: E402
from core.film import Film  # noqa: E402
from core.passes import render_passes  # noqa: E402
from core.settings import Settings  # noqa: E402
from core.state import SceneState  # noqa: E402
from core.tracer import EPS32, OFFSET_ULPS  # noqa: E402


@njit(nogil=True, cache=True)
def camera_rays(s, R, cx, cy, fx, fy, d32):
    """Unit directions ``R q/|q|``, ``q = ((s_x − c_x)/f_x, (c_y − s_y)/f_y, −1)``."""
    for j in range(s.shape[0]):
        qx = (s[j, 0] - cx) / fx
        qy = (cy - s[j, 1]) / fy
        dx = qx * R[0, 0] + qy * R[0, 1] - R[0, 2]
        dy = qx * R[1, 0] + qy * R[1, 1] - R[1, 2]
        dz = qx * R[2, 0] + qy * R[2, 1] - R[2, 2]
        inv = 1.0 / np.sqrt(dx * dx + dy * dy + dz * dz)
        d32[j, 0] = dx * inv
        d32[j, 1] = dy * inv
        d32[j, 2] = dz * inv


@njit(nogil=True, cache=True)
def shadow_rays(prim, d32, C, plane, foff, LP, ulps, o_sh, d_sh, t_sh, row, g):
    """Per hit: ``t = ⟨a − C, n_f⟩/⟨d, n_f⟩``, ``x = C + t d``, the normal towards the camera, and
    where the light is above it, the shadow ray and ``g = cos/r²``; ``row`` its index or −1."""
    m = 0
    mz = max(abs(LP[0]), abs(LP[1]), abs(LP[2]))
    for j in range(prim.shape[0]):
        p = prim[j]
        row[j] = -1
        if p < 0:
            continue
        dx, dy, dz = float(d32[j, 0]), float(d32[j, 1]), float(d32[j, 2])
        nx, ny, nz = plane[p, 3], plane[p, 4], plane[p, 5]
        den = dx * nx + dy * ny + dz * nz
        if den == 0.0:
            den = 1e-300
        t = max(((plane[p, 0] - C[0]) * nx + (plane[p, 1] - C[1]) * ny + (plane[p, 2] - C[2]) * nz) / den, 0.0)
        x0, x1, x2 = C[0] + t * dx, C[1] + t * dy, C[2] + t * dz
        if den > 0:
            nx, ny, nz = -nx, -ny, -nz
        lx, ly, lz = LP[0] - x0, LP[1] - x1, LP[2] - x2
        r = np.sqrt(lx * lx + ly * ly + lz * lz)
        cos = (lx * nx + ly * ny + lz * nz) / r
        if cos <= 0 or r <= foff[p]:
            continue
        ox, oy, oz = x0 + foff[p] * nx, x1 + foff[p] * ny, x2 + foff[p] * nz
        wx, wy, wz = LP[0] - ox, LP[1] - oy, LP[2] - oz
        tm = np.sqrt(wx * wx + wy * wy + wz * wz)
        o_sh[m, 0], o_sh[m, 1], o_sh[m, 2] = ox, oy, oz
        d_sh[m, 0], d_sh[m, 1], d_sh[m, 2] = wx / tm, wy / tm, wz / tm
        t_sh[m] = tm - ulps * (mz + tm)
        g[m] = cos / (r * r)
        row[j] = m
        m += 1
    return m


@njit(nogil=True, cache=True)
def shade_splat(s, prim, row, blocked, g, albedo, I, acc, stride, offset):
    """``L = ρ/π · I g`` where unshadowed, splatted with the tent weights; weight in channel 3."""
    for j in range(s.shape[0]):
        k = row[j]
        L0 = L1 = L2 = 0.0
        if k >= 0 and not blocked[k]:
            f = g[k] / np.pi
            p = prim[j]
            L0, L1, L2 = albedo[p, 0] * I[0] * f, albedo[p, 1] * I[1] * f, albedo[p, 2] * I[2] * f
        sx, sy = s[j, 0] - 0.5, s[j, 1] - 0.5
        cx, cy = np.floor(sx), np.floor(sy)
        fx, fy = sx - cx, sy - cy
        i0 = int((cy + 2.0) * stride + cx + 2.0) - offset
        for t in range(4):
            r = i0 + (t & 1) + (stride if t >= 2 else 0)
            w = (1.0 - fx if (t & 1) == 0 else fx) * (1.0 - fy if t < 2 else fy)
            acc[r, 0] += w * L0
            acc[r, 1] += w * L1
            acc[r, 2] += w * L2
            acc[r, 3] += w


class CompiledPass:
    """The bench scene's radiance pass on the kernels above, tiled like the core's."""

    def __init__(self, state, spp):
        self.st, self.cam, tr, geom = state, state.camera, state.tracer, state.geom
        light = state.scene.point_lights[0]
        self.I = light.power / (4 * np.pi) * np.asarray(light.color, np.float64)
        self.LP = np.asarray(light.position, np.float64)
        self.albedo = np.array([m.albedo for m in state.scene.materials], np.float64)[geom.material]
        self.plane, self.foff = geom.faces.plane, tr.face_offset
        self.cam_scene, self.shadow_scene = tr._subsets["camera"][0], tr._subsets["shadow"][0]
        self.film = Film(self.cam.width, self.cam.height, spp, 0)

    def tile(self, tile):
        film, cam = self.film, self.cam
        s = film.samples(tile)
        n = len(s)
        d32 = np.empty((n, 3), np.float32)
        camera_rays(s, cam.R, cam.cx, cam.cy, cam.fx, cam.fy, d32)
        o32 = np.empty((n, 3), np.float32)
        o32[:] = cam.C
        prim = np.asarray(self.cam_scene.run(o32, d32)).astype(np.int64)
        o_sh, d_sh = np.empty((n, 3), np.float32), np.empty((n, 3), np.float32)
        t_sh, g, row = np.empty(n, np.float32), np.empty(n), np.empty(n, np.int64)
        m = shadow_rays(prim, d32, np.asarray(cam.C, np.float64), self.plane, self.foff, self.LP,
                        OFFSET_ULPS * EPS32, o_sh, d_sh, t_sh, row, g)
        blocked = np.asarray(self.shadow_scene.run(o_sh[:m], d_sh[:m], dists=t_sh[:m], query="OCCLUDED")) >= 0
        r0, r1 = film.tile_rows(tile)
        acc = np.zeros(((r1 - r0) * film.stride, 4))
        shade_splat(s, prim, row, blocked, g, self.albedo, self.I, acc, film.stride, r0 * film.stride)
        return r0, r1, acc

    def render(self, threads):
        film = self.film
        img = film.new_image(4)
        with ThreadPoolExecutor(threads) as ex:
            for r0, r1, acc in ex.map(self.tile, film.tiles):
                img[r0 * film.stride:r1 * film.stride] += acc
        return film.finish(img)


def best(f, n=3):
    out = []
    for _ in range(n):
        t = time.perf_counter()
        f()
        out.append(time.perf_counter() - t)
    return min(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--spp", type=int, default=16)
    a = ap.parse_args()
    st = SceneState(bench_scene(a.size))
    cp = CompiledPass(st, a.spp)
    t = time.perf_counter()
    cp.tile(cp.film.tiles[len(cp.film.tiles) // 2])
    first = time.perf_counter() - t
    ref = render_passes(st, Settings(spp=a.spp, seed=0, threads=1), ("radiance",))["radiance"]
    img = cp.render(1)
    rel = float(np.sqrt(np.mean((img - ref) ** 2) / np.mean(ref ** 2)))
    rays = rays_of_pass(st, cp.film)
    raw = raw_scene(st.geom)
    print(f"numba import {T_IMPORT:.2f} s, first work item (compile, or load numba's cache) {first:.2f} s; "
          f"image against the core's pass: relative RMS difference {rel:.1e}; load {os.getloadavg()[0]:.2f}")
    for th in (1, 2):
        core_t = best(lambda: render_passes(st, Settings(spp=a.spp, seed=0, threads=th), ("radiance",)))
        nb_t = best(lambda: cp.render(th))
        emb_t = best(lambda: raw_embree(raw, rays, th))
        print(f"{a.size}², {a.spp} spp, {th} thread(s): raw embreex {emb_t:.3f} s; core pass {core_t:.3f} s "
              f"({emb_t / core_t:.0%} of embreex's rays/s); compiled pass {nb_t:.3f} s ({emb_t / nb_t:.0%})")


if __name__ == "__main__":
    main()
