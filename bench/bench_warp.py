"""Error against run time of ``fd``, the seed's ``pathwarp``, edge-sampled ``total`` and the area
form ``warp`` (issue 14, :mod:`core.warp`): a benchmark, not a timed test.

Scenes (each estimator timed on its own through ``core.errorreport.run``):

* ``square_occluder``: a black square moving over an emitter (only the boundary term is non-zero);
  reference exact;
* ``shadow_square``: a square occluder out of view moving between a point light and a floor (only
  its shadow moves); reference exact;
* the default scene (``examples/default_scene.py``: a cube keyframed over a floor under a point
  light, 160×120, p = frame, p0 = 10), exported through bpy as ``bench_error_time.py`` does;
  reference: fd at ±0.05 and ±0.025 frames (``--reference-spp``, cached with the scene in
  ``bench/out/``).

For each scene it prints the table, the equal-error speed ratio of ``warp`` against ``total``
(``core.errorreport.equal_error_speedups`` with ``total`` as the baseline: ``total``'s seconds for
``warp``'s RMSE over ``warp``'s seconds; above 1 ``warp`` is faster) and against ``fd``, and writes
``error_report.{csv,json,png}`` to ``bench/out/warp/<scene>/`` (``--docs``: the plots also to
``docs/warp_error_vs_time_<scene>.png``).

    python bench/bench_warp.py [--spp 1..64] [--warp-spp 1..1024] [--reference-spp 2048] [--skip-default] [--docs]
"""
import argparse
import json
import os
import shutil
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path.insert(0, REPO)
sys.path.insert(0, HERE)

from core import errorreport as er  # noqa: E402
from core.analytic import ANALYTIC_SCENES  # noqa: E402
from core.scene import FDStates  # noqa: E402
from core.streams import REFERENCE_SEED_OFFSET  # noqa: E402
from bench_error_time import default_scene  # noqa: E402  (the default scene with its fd states, cached)

ESTIMATORS = ("FD", "PATHWARP", "TOTAL", "WARP")


def cached_reference(scene, path, spp, threads):
    """The default scene's fd reference, cached as .npz (image + the reference's own record)."""
    if os.path.exists(path):
        z = np.load(path, allow_pickle=False)
        d = json.loads(str(z["details"]))
        return er.Reference("fd", z["image"], d.pop("note"), float(d.pop("error_estimate")), d)
    t = time.perf_counter()
    ref = er.auto_reference(scene, "fd", spp=spp, seed=REFERENCE_SEED_OFFSET, threads=threads)
    ref.details["seconds"] = time.perf_counter() - t
    d = dict(ref.details, note=ref.note, error_estimate=ref.error_estimate)
    np.savez(path, image=ref.image, details=json.dumps(d, default=float))
    return ref


def bench(name, scene, reference, spps, fd_spps, warp_spps, out_dir, threads, docs):
    print(f"\n## {name}  ({scene.camera.resolution_x}x{scene.camera.resolution_y})")
    print(f"reference ({reference.kind}): {reference.note}")
    t0 = time.perf_counter()
    rep = er.run(scene, ESTIMATORS, {"FD": fd_spps, "WARP": warp_spps, "*": spps}, reference, seed=0, threads=threads,
                 progress=lambda f, m: print(f"\r  {100 * f:5.1f}% {m:60.60s}", end="", file=sys.stderr))
    print(file=sys.stderr)
    rep.settings["source"] = name
    paths = er.write(rep, out_dir, title=f"{name}: error against time (reference {reference.kind})")
    print(er.table_text(rep))
    for base in ("TOTAL", "FD"):
        s = er.summarize_speedups(er.equal_error_speedups(rep.rows, base)).get("WARP")
        if s:
            print(f"equal-error speed ratio of WARP against {base}: {s['speedup']:.3g}x "
                  f"({s['points']} points, RMSE {s['rmse_range'][0]:.3g}–{s['rmse_range'][1]:.3g}"
                  + (", extrapolated" if s["extrapolated"] else "") + ")")
        else:
            print(f"equal-error speed ratio of WARP against {base}: no common error range")
    s = er.summarize_speedups(er.equal_error_speedups(rep.rows, "WARP")).get("TOTAL")
    if s:
        print(f"(the other way round: TOTAL against WARP {s['speedup']:.3g}x, {s['points']} points)")
    for n in rep.notes:
        print("note:", n)
    if docs and paths.get("png"):
        dst = os.path.join(REPO, "docs", f"warp_error_vs_time_{name.replace(' ', '_')}.png")
        shutil.copyfile(paths["png"], dst)
        print("plot:", dst)
    print(f"({time.perf_counter() - t0:.1f} s)")
    return rep


def field_figure(path, spp=64):
    """``radiance``, the seed's ``velocity_path`` and ``warp_field`` of the black square moving
    over an emitter, side by side (magnitudes; the warp in px per unit p, the path velocity in
    world units per unit p)."""
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure
    from core.pipeline import compute
    a = ANALYTIC_SCENES["square_occluder"]()
    r = compute(a.scene(), estimators=("WARP",), spp=spp, seed=0)
    fig = Figure(figsize=(9.6, 3.4), dpi=110)
    panels = (("radiance", r.passes["radiance"][..., 0], "radiance (R)"),
              ("velocity_path", np.linalg.norm(r.passes["velocity_path"], axis=2), "|velocity_path| (seed eq. 7), m/p"),
              ("warp_field", np.linalg.norm(r.passes["warp_field"][..., :2], axis=2), "|warp_field| (ṡ + W), px/p"))
    for k, (_, img, title) in enumerate(panels):
        ax = fig.add_subplot(1, 3, k + 1)
        im = ax.imshow(img, cmap="magma")
        ax.set_title(title, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    fig.suptitle("black square translating over an emitter: the seed's warp is zero where the silhouette moves;"
                 " the constructed one is the silhouette's velocity there", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, format="png")
    print("plot:", path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spp", default="1..64", help="series of pathwarp, total, warp: 1..64 or 1,4,16")
    ap.add_argument("--fd-spp", default="1..1024", help="fd's series on the default scene (longer: its error falls slowly)")
    ap.add_argument("--warp-spp", default="1..1024", help="warp's series on the analytic scenes (longer: it needs more"
                    " samples than total for the same error)")
    ap.add_argument("--warp-spp-default", default="1..256", help="warp's series on the default scene")
    ap.add_argument("--reference-spp", type=int, default=2048, help="fd reference spp (default scene)")
    ap.add_argument("--fd-step", type=float, default=0.01, help="fd step of the analytic scenes")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--scenes", default="square_occluder,shadow_square,default")
    ap.add_argument("--skip-default", action="store_true", help="only the analytic scenes (no bpy)")
    ap.add_argument("--docs", action="store_true", help="copy the plots to docs/")
    a = ap.parse_args(argv)
    if a.docs:
        field_figure(os.path.join(REPO, "docs", "warp_field_square_occluder.png"))
    spps, fd_spps = er.parse_spps(a.spp), er.parse_spps(a.fd_spp)
    out = os.path.join(HERE, "out", "warp")
    os.makedirs(out, exist_ok=True)
    for name in a.scenes.split(","):
        if name == "default":
            if a.skip_default:
                continue
            scene = default_scene(os.path.join(out, "default_scene.npz"))
            ref = cached_reference(scene, os.path.join(out, f"default_reference_{a.reference_spp}.npz"),
                                   a.reference_spp, a.threads)
            bench("default scene", scene, ref, spps, fd_spps, er.parse_spps(a.warp_spp_default),
                  os.path.join(out, "default"), a.threads, a.docs)
            continue
        an = ANALYTIC_SCENES[name]()
        scene = an.scene(fd_step=a.fd_step)
        h2 = a.fd_step / 2
        scene.fd_extra = [FDStates(h2, an.at(an.p0 - h2), an.at(an.p0 + h2))]
        bench(an.name, scene, er.exact_reference(an), spps, er.parse_spps("1..4096"), er.parse_spps(a.warp_spp),
              os.path.join(out, an.name), a.threads, a.docs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
