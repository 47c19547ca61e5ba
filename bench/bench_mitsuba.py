"""``TOTAL`` against Mitsuba 3's ``direct_projective`` on the black square (issue 13): error vs time.

    python bench/bench_mitsuba.py --check            # conventions check (images and gradients agree)
    python bench/bench_mitsuba.py [--sizes 64,256] [--threads 1,2] [--seeds 3] [--repeats 2]

An optional, bench-only dependency: Mitsuba 3 (``pip install mitsuba``, 3.9.1 measured, Dr.Jit
1.5) in a separate venv with ``numpy<2`` and ``embreex``; never needed by the core or the tests.
Its ``llvm_ad_rgb`` variant needs a shared LLVM ≥ 16 (Debian: ``apt-get install libllvm19``;
LLVM 15 aborts with "Cannot select: fminimum"); if ``DRJIT_LIBLLVM_PATH`` is unset this script
points it at the newest ``libLLVM`` ≥ 16 it finds in the system's library folders.

**The scene.**  :func:`core.analytic.moving_square` ``("occluder", W, H)`` rebuilt in Mitsuba:
a ``perspective`` sensor at the same place (``look_at`` along the camera's −Z, up its +Y) with
``fov_axis="x"``, ``fov = 2·atan(W/(2 f_x))``; ``hdrfilm`` W×H with a ``tent`` filter of radius 1
(Mitsuba's radius is the support's half-width in pixels, ``max(0, 1 − |x|/r)``: our film's
filter); a ``constant`` emitter of radiance ``E = (1, 0.5, 0.25)`` for the background; the two
triangles as a PLY with a black ``diffuse`` BSDF.  The parameter ``θ`` moves the vertex
positions as ``X0 + θ·V`` (``V = (0.5, 0.2, 0)``, the scene's velocity); the gradient image is
``render_forward`` of the integrator after ``dr.set_grad(θ, 1)``: forward-mode AD, ``dI/dθ``
at ``θ = 0``, like our ``grad_total``.

**Conventions checked** (``--check``): Mitsuba's radiance (``direct``, high spp) against ours is
a match as is and far off flipped in y or x (orientation: both top row first); Mitsuba's
gradient at high ``sppp`` against the exact ``dI/dp``: the least-squares scale ``⟨g, g_exact⟩ /
⟨g_exact, g_exact⟩`` is 1 and the relative RMSE is at the noise (sign and units agree); and
Mitsuba's own finite difference agrees with ours (the same scene).  One finding: with
``hdrfilm``'s ``sample_border=True`` Mitsuba 3.9.1's primary-silhouette term comes out scaled by
exactly ``(W+2)(H+2)/(W·H)`` (1.074 at 64×48, 1.018 at 256×192: its wavefront covers the border
but the estimate is normalised by the crop's pixel count), so the comparison uses
``sample_border=False``: correct here, the square is far from the image border.  Measured
(64×48 / 256×192): radiance relative RMSE 0.0019 / 0.0008 as is, 0.24 / 0.26 flipped in y,
0.28 / 0.30 in x; gradient (``sppp`` 2×4096 / 2×1024) scale 1.0000 / 1.0001, relative RMSE
0.0018 / 0.0015 against the exact (1.35 / 1.40 flipped in y, 2.0 negated); finite differences
(h = 0.02) Mitsuba against ours 0.017 / 0.0065; ``sample_border=True`` scale 1.0746 / 1.0183.

**Measured.**  Relative RMSE of the gradient against the exact reference, ``‖g − g_exact‖ /
‖g_exact‖`` over all pixels and channels (as bench_samples.py), RMS over ``--seeds`` seeds; time:
best wall seconds over the seeds and ``--repeats`` rounds of one whole run (ours: ``compute``
from the core Scene, BVH and edge table included; Mitsuba: the parameter update, its BVH
rebuild, ``render_forward`` and the copy to numpy).  Mitsuba's JIT is excluded: every
configuration is rendered once with another seed before it is timed, and Dr.Jit reuses its
compiled kernels for the same graph (the seed is not baked into the kernels); the script turns
on Dr.Jit's kernel history and prints, for the timed runs, how many JIT kernels were launched,
how many came from the cache, their LLVM (backend) compile time (0 for cached kernels) and
their codegen time (Dr.Jit traces and hashes the graph at every launch, cached or not: that is
part of Mitsuba's running time, kept in it).  Large Mitsuba counts
are split into launches of at most ``--max-wavefront`` samples (memory), averaged.
Counts swept — ours: ``sample_split="AUTO"`` at ``spp = n`` (every count = ``spp`` where its
pilot would cost more than 1/8 of the image samples: below 16 spp at 64×48, below 2 at
256×192), and the explicit split ``image_spp=1, primary_spp=n, shadow_spp=1``; Mitsuba:
``sppc = sppp = sppi = n`` (its default, every count = spp), ``sppc = sppp = n, sppi = 0``, and
``sppc = 1, sppp = n, sppi = 0`` (its ``sppc=0`` fails in ``render_forward``: "tried to
forward-propagate derivatives across edge … outside of the current dr.isolate_grad() scope").
Each renderer's time at an error level is interpolated log–log between the two counts that
bracket it, per configuration; the table gives the fastest configuration of each at every level
and the ratio ours / Mitsuba (the goal: ≤ 0.5).
"""
import argparse
import glob
import os
import re
import resource
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from core.analytic import moving_square  # noqa: E402
from core.camera import PinholeCamera  # noqa: E402
from core.pipeline import compute  # noqa: E402

LEVELS = (0.03, 0.01, 0.005)


def find_libllvm():
    """Point Dr.Jit at a libLLVM ≥ 16 unless DRJIT_LIBLLVM_PATH says where one is."""
    if os.environ.get("DRJIT_LIBLLVM_PATH"):
        return os.environ["DRJIT_LIBLLVM_PATH"]
    found = []
    for d in ("/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", "/usr/lib", "/usr/local/lib"):
        for f in glob.glob(os.path.join(d, "libLLVM*.so*")) + glob.glob("/usr/lib/llvm-*/lib/libLLVM*.so*"):
            m = re.search(r"libLLVM[-.]?(?:so\.)?(\d+)", os.path.basename(f))
            if m and int(m.group(1)) >= 16:
                found.append((int(m.group(1)), f))
    if found:
        os.environ["DRJIT_LIBLLVM_PATH"] = max(found)[1]
    return os.environ.get("DRJIT_LIBLLVM_PATH")


def import_mitsuba():
    llvm = find_libllvm()
    try:
        import drjit as dr
        import mitsuba as mi
    except ImportError as e:
        sys.exit(f"bench_mitsuba.py needs Mitsuba 3 (pip install mitsuba, in a separate venv): {e}")
    mi.set_variant("llvm_ad_rgb")
    return mi, dr, llvm


def rel_rmse(g, exact):
    return float(np.sqrt(np.mean((g - exact) ** 2)) / np.sqrt(np.mean(exact ** 2)))


class MitsubaSquare:
    """The analytic black square as a Mitsuba scene, with ``θ`` moving its vertices."""

    def __init__(self, mi, dr, sc, sample_border=False):
        self.mi, self.dr = mi, dr
        s = sc.scene()
        cam = PinholeCamera(s.camera)
        self.w, self.h = cam.width, cam.height
        m = s.meshes[0]
        self.X0 = np.asarray(m.vertices, dtype=np.float32).ravel()
        self.V = np.asarray(m.velocity, dtype=np.float32).ravel()
        F = np.asarray(m.triangles, dtype=np.uint32)
        mesh = mi.Mesh("square", len(m.vertices), len(F), has_vertex_normals=False, has_vertex_texcoords=False)
        mp = mi.traverse(mesh)
        mp["vertex_positions"] = mi.Float(self.X0)
        mp["faces"] = mi.UInt32(F.ravel())
        mp.update()
        self.tmp = tempfile.TemporaryDirectory()
        ply = os.path.join(self.tmp.name, "square.ply")
        mesh.write_ply(ply)
        fwd, up = -cam.R[:, 2], cam.R[:, 1]
        if np.any(s.materials[0].albedo != 0) or np.any(s.materials[0].emission != 0):
            raise ValueError("the square must be black")
        self.fov = float(np.degrees(2 * np.arctan(0.5 * self.w / cam.fx)))
        self.scene = mi.load_dict({
            "type": "scene",
            "sensor": {"type": "perspective", "fov_axis": "x", "fov": self.fov,
                       "to_world": mi.ScalarTransform4f().look_at(origin=cam.C.tolist(), target=(cam.C + fwd).tolist(),
                                                                  up=up.tolist()),
                       "film": {"type": "hdrfilm", "width": self.w, "height": self.h, "pixel_format": "rgb",
                                "rfilter": {"type": "tent", "radius": 1.0}, "sample_border": bool(sample_border)},
                       "sampler": {"type": "independent", "sample_count": 1}},
            "background": {"type": "constant", "radiance": {"type": "rgb", "value": np.asarray(s.background).tolist()}},
            "square": {"type": "ply", "filename": ply,
                       "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.0}}},
        })
        self.params = mi.traverse(self.scene)
        self.key = "square.vertex_positions"

    def integrator(self, sppc, sppp, sppi):
        return self.mi.load_dict({"type": "direct_projective", "sppc": int(sppc), "sppp": int(sppp), "sppi": int(sppi)})

    def set_theta(self, theta):
        self.params[self.key] = self.mi.Float(self.X0 + theta * self.V)
        self.params.update()

    def radiance(self, spp, seed=0):
        self.set_theta(0.0)
        return np.array(self.mi.render(self.scene, integrator=self.mi.load_dict({"type": "direct"}), spp=spp, seed=seed))

    def gradient(self, counts, seed, max_wavefront):
        """``dI/dθ`` at θ = 0 (H, W, 3) with ``counts = (sppc, sppp, sppi)``; counts whose
        wavefront exceeds ``max_wavefront`` samples run as several launches, averaged."""
        mi, dr = self.mi, self.dr
        launches = max(1, int(np.ceil(max(counts) * self.w * self.h / max_wavefront)))
        integ = self._integ(tuple(max(0, -(-c // launches)) if c > 1 else c for c in counts))
        out = 0.0
        for k in range(launches):
            theta = mi.Float(0.0)
            dr.enable_grad(theta)
            self.params[self.key] = mi.Float(self.X0) + theta * mi.Float(self.V)
            self.params.update()
            dr.set_grad(theta, 1.0)
            out = out + np.array(integ.render_forward(self.scene, self.params, seed=seed * 1000 + k, spp=0))
        return out / launches

    _cache = {}

    def _integ(self, counts):
        if counts not in self._cache:
            self._cache[counts] = self.integrator(*counts)
        return self._cache[counts]


def check(mi, dr, sizes, max_wavefront):
    for w in sizes:
        h = w * 3 // 4
        sc = moving_square("occluder", w, h)
        exact = sc.exact()
        ms = MitsubaSquare(mi, dr, sc)
        ours = compute(sc.scene(), estimators=("TOTAL",), spp=256, primary_spp=256, shadow_spp=1).passes["radiance"]
        rad = ms.radiance(1024)
        print(f"{w}x{h} radiance, Mitsuba direct 1024 spp vs ours 256 spp: rel RMSE as is {rel_rmse(rad, ours):.4f},"
              f" flipped in y {rel_rmse(rad[::-1], ours):.3f}, in x {rel_rmse(rad[:, ::-1], ours):.3f};"
              f" means {np.round(rad.mean((0, 1)), 4)} / {np.round(ours.mean((0, 1)), 4)}")
        sppp = 4096 if w <= 64 else 1024
        g = np.mean([ms.gradient((1, sppp, 0), s, max_wavefront) for s in range(2)], axis=0)
        scale = float(np.sum(g * exact) / np.sum(exact * exact))
        print(f"{w}x{h} gradient, Mitsuba direct_projective sppc=1 sppp={sppp}x2 seeds vs exact: rel RMSE"
              f" {rel_rmse(g, exact):.4f}, scale {scale:.4f}; flipped in y {rel_rmse(g[::-1], exact):.3f},"
              f" negated {rel_rmse(-g, exact):.3f}")
        ours_g = compute(sc.scene(), estimators=("TOTAL",), spp=64, image_spp=1, primary_spp=64, shadow_spp=1).passes["grad_total"]
        print(f"{w}x{h} gradient, ours TOTAL (1, 64, 1) vs exact: rel RMSE {rel_rmse(ours_g, exact):.4f},"
              f" vs Mitsuba's {rel_rmse(ours_g, g):.4f}")
        msb = MitsubaSquare(mi, dr, sc, sample_border=True)
        gb = np.mean([msb.gradient((1, sppp // 4, 0), s, max_wavefront) for s in range(2)], axis=0)
        print(f"{w}x{h} with sample_border=True: scale {np.sum(gb * exact) / np.sum(exact * exact):.4f}"
              f" (W+2)(H+2)/(WH) = {(w + 2) * (h + 2) / (w * h):.4f}")
        h_fd = 0.02
        imgs = []
        for sgn in (-1, 1):
            ms.set_theta(sgn * h_fd)
            imgs.append(np.mean([np.array(mi.render(ms.scene, integrator=mi.load_dict({"type": "direct"}), spp=2048,
                                                    seed=s)) for s in range(2)], axis=0))
        fd_m = (imgs[1] - imgs[0]) / (2 * h_fd)
        fd_o = compute(sc.scene(fd_step=h_fd), estimators=("FD",), spp=1024).passes["grad_fd"]
        print(f"{w}x{h} finite differences h={h_fd}: Mitsuba vs ours rel RMSE {rel_rmse(fd_m, fd_o):.4f}"
              f" (each vs exact {rel_rmse(fd_m, exact):.4f} / {rel_rmse(fd_o, exact):.4f}: the O(h²) of the kinks)",
              flush=True)


def at_level(points, level):
    """Seconds at ``level`` interpolated log–log on ``points`` [(count, err, s)] by count;
    ``(s, mark)``: mark "<" when the smallest count is already below the level, None if unreached."""
    pts = sorted(points)
    if not pts:
        return None, ""
    if pts[0][1] <= level:
        return pts[0][2], "<"
    for (_, e0, t0), (_, e1, t1) in zip(pts, pts[1:]):
        if e0 > level >= e1:
            f = np.log(e0 / level) / np.log(e0 / e1)
            return float(np.exp(np.log(t0) + f * np.log(t1 / t0))), ""
    return None, ""


def sweep(run, counts, seeds, repeats, stop):
    """[(n, rms error, best s)] for ``run(n, seed) -> (gradient error, seconds)``; stops after
    the first count whose error is below ``stop`` or whose run took longer than 20 s (runs over
    10 s are timed in one round: their best-of is steady)."""
    out = []
    for n in counts:
        errs, secs = [], []
        for r in range(repeats):
            if r and min(secs) > 10:
                break
            for s in range(seeds):
                e, t = run(n, s)
                secs.append(t)
                if r == 0:
                    errs.append(e)
        e = float(np.sqrt(np.mean(np.square(errs))))
        out.append((n, e, min(secs)))
        yield out[-1]
        if e < stop or min(secs) > 20:
            break


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--check", action="store_true", help="the conventions check only")
    ap.add_argument("--sizes", default="64,256")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=2, help="timing rounds over the seeds (best of all)")
    ap.add_argument("--ours", default="1,2,4,8,16,32,64,128")
    ap.add_argument("--mitsuba", default="1,4,16,64,256,1024,4096,16384")
    ap.add_argument("--mitsuba-default", default="1,4,16,64,256,1024",
                    help="counts of Mitsuba's default split (sppi = n: the octree guiding makes it slow)")
    ap.add_argument("--max-wavefront", type=int, default=1 << 24, help="Mitsuba samples per launch")
    ap.add_argument("--stop", type=float, default=0.0035, help="stop a sweep below this error")
    a = ap.parse_args()
    mi, dr, llvm = import_mitsuba()
    sizes = [int(x) for x in a.sizes.split(",")]
    print(f"Mitsuba {mi.__version__}, Dr.Jit {dr.__version__}, variant llvm_ad_rgb, LLVM {llvm}")
    if a.check:
        check(mi, dr, sizes, a.max_wavefront)
        return
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    for w in sizes:
        h = w * 3 // 4
        sc = moving_square("occluder", w, h)
        exact = sc.exact()
        ms = MitsubaSquare(mi, dr, sc)
        for threads in [int(x) for x in a.threads.split(",")]:
            dr.set_thread_count(threads)
            print(f"\n== {w}x{h}, {threads} thread(s), {a.seeds} seeds x {a.repeats} rounds;"
                  f" load average at start {os.getloadavg()[0]:.2f}", flush=True)
            curves = {}

            def ours(kw):
                def run(n, seed):
                    t = time.perf_counter()
                    r = compute(sc.scene(), estimators=("TOTAL",), spp=n, seed=seed, threads=threads, **kw(n))
                    return rel_rmse(r.passes["grad_total"], exact), time.perf_counter() - t
                return run

            warmed = set()
            jit = {"launched": 0, "cached": 0, "backend_ms": 0.0, "codegen_ms": 0.0}

            def mitsuba(cfg):
                def run(n, seed):
                    counts = cfg(n)
                    if counts not in warmed:      # warm-up: compile this configuration's kernels
                        ms.gradient(counts, 9999, a.max_wavefront)
                        warmed.add(counts)
                    dr.kernel_history()           # clear
                    t = time.perf_counter()
                    g = ms.gradient(counts, seed, a.max_wavefront)
                    dt = time.perf_counter() - t
                    for k in dr.kernel_history():
                        if str(k.get("type")).endswith("JIT"):
                            jit["launched"] += 1
                            jit["cached"] += int(bool(k.get("cache_hit")))
                            jit["backend_ms"] += k.get("backend_time", 0.0)
                            jit["codegen_ms"] += k.get("codegen_time", 0.0)
                    return rel_rmse(g, exact), dt
                return run

            configs = [
                ("ours AUTO (spp=n)", ours(lambda n: dict(sample_split="AUTO")), a.ours),
                ("ours (1, n, 1)", ours(lambda n: dict(image_spp=1, primary_spp=n, shadow_spp=1)), a.ours),
                ("mitsuba sppc=1 sppp=n sppi=0", mitsuba(lambda n: (1, n, 0)), a.mitsuba),
                ("mitsuba sppc=sppp=n sppi=0", mitsuba(lambda n: (n, n, 0)), a.mitsuba),
                ("mitsuba sppc=sppp=sppi=n", mitsuba(lambda n: (n, n, n)), a.mitsuba_default),
            ]
            for name, run, counts in configs:
                curves[name] = []
                for n, e, t in sweep(run, [int(x) for x in counts.split(",")], a.seeds, a.repeats, a.stop):
                    curves[name].append((n, e, t))
                    print(f"  {name:30s} n={n:6d}  rel RMSE {e:.4f}  best {t:8.3f} s   load {os.getloadavg()[0]:.2f}",
                          flush=True)
            print(f"  Mitsuba timed runs: {jit['launched']} JIT kernels launched, {jit['cached']} from the cache,"
                  f" {jit['backend_ms']:.1f} ms in LLVM compilation, {jit['codegen_ms']:.0f} ms tracing/IR generation"
                  f" (Dr.Jit's per-launch cost, kept in the time); max RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6:.2f} GB")
            print(f"  {'error':>6s} {'ours AUTO s':>12s} {'ours best s':>12s} {'Mitsuba best s':>15s}"
                  f" {'AUTO/Mi':>8s} {'best/Mi':>8s}  (fastest configuration)")
            for lv in LEVELS:
                got = {k: at_level(v, lv) for k, v in curves.items()}
                auto = got["ours AUTO (spp=n)"]
                best = min(((t, m, k) for k, (t, m) in got.items() if k.startswith("ours") and t is not None),
                           default=(None, "", ""))
                mit = min(((t, m, k) for k, (t, m) in got.items() if k.startswith("mitsuba") and t is not None),
                          default=(None, "", ""))

                def fmt(t, m):
                    return "not reached" if t is None else f"{m}{t:.3f}"

                def ratio(x, y):
                    return "-" if x is None or y is None else f"{x / y:.2f}"
                print(f"  {lv * 100:5.1f}% {fmt(*auto):>12s} {fmt(best[0], best[1]):>12s} {fmt(mit[0], mit[1]):>15s}"
                      f" {ratio(auto[0], mit[0]):>8s} {ratio(best[0], mit[0]):>8s}  ({best[2]}; {mit[2]})",
                      flush=True)
            print(f"  load average at end {os.getloadavg()[0]:.2f}", flush=True)


if __name__ == "__main__":
    main()
