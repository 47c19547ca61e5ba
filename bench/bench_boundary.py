"""The boundary term everywhere (issue 12): error against run time of FD, INTERIOR and TOTAL on
the new cases, and the equal-error speed-up of TOTAL over FD.  A benchmark, not a timed test.

Scenes (core only, no bpy):

* ``soft_occluder``: a square area light (side 1) over a floor, a square occluder moving
  parallel to it (:func:`core.softshadow.square_scene`, 32×32); reference: exact (Lambert's
  formula over the clipped polygon, tent cubature);
* ``soft_size``: the same light growing about its centre, the occluder still; reference: exact;
* ``bounce``: a floor the camera sees, a wall lit by a point light, a black cube hidden from the
  camera between them, moving in x: its only effect is on the floor's one-bounce light
  (max_bounces = 1, 32×24); reference: high-spp fd at two steps (``core.errorreport``).

Every estimator runs on its own at a doubling series of spp (FD longer, for the equal-error
interpolation); the table, the speed-ups and ``error_report.{csv,json,png}`` go to
``bench/out/boundary_<scene>/``.  The machine is shared (2 cores, other jobs running): seconds
are indicative.

    python bench/bench_boundary.py [--spp 1..64] [--fd-spp 1..512] [--reference-spp 4096] [--only soft_occluder]
"""
import argparse
import json
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from core import errorreport as er  # noqa: E402
from core.scene import Camera, FDStates, Material, Mesh, PointLight, Scene  # noqa: E402
from core.softshadow import square_scene  # noqa: E402


def _cube(c, s):
    v = np.array([[x, y, z] for z in (-s, s) for y in (-s, s) for x in (-s, s)], float) + c
    f = [[0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6], [0, 1, 5], [0, 5, 4], [2, 6, 7], [2, 7, 3], [0, 4, 6],
         [0, 6, 2], [1, 3, 7], [1, 7, 5]]
    return v, np.array(f)


def bounce_scene(p, W=32, H=24):
    """The one-bounce blocker scene at ``p`` (the cube's x offset)."""
    C, tgt = np.array([0.0, -2.0, 2.2]), np.array([0.0, -0.6, 0.0])
    fwd = (tgt - C) / np.linalg.norm(tgt - C)
    right = np.cross(fwd, [0, 0, 1.0])
    right /= np.linalg.norm(right)
    m = np.eye(4)
    m[:3, :3] = np.column_stack([right, np.cross(right, fwd), -fwd])
    m[:3, 3] = C
    v, f = _cube([0.1, 1.0, 0.5], 0.25)
    V = np.zeros_like(v)
    V[:, 0] = 1.0
    floor = Mesh("Floor", [[-3, -3, 0], [3, -3, 0], [3, 1.5, 0], [-3, 1.5, 0]], [[0, 1, 2], [0, 2, 3]])
    wall = Mesh("Wall", [[-3, 1.5, 0], [3, 1.5, 0], [3, 1.5, 3], [-3, 1.5, 3]], [[0, 1, 2], [0, 2, 3]], material=[2, 2])
    blocker = Mesh("Blocker", v + p * V, f, material=np.ones(len(f), int), velocity=V, visible_camera=False)
    mats = [Material("floor", albedo=np.full(3, 0.5)), Material("black", albedo=np.zeros(3)),
            Material("wall", albedo=np.array([0.9, 0.8, 0.7]))]
    return Scene(Camera(lens=45.0, resolution_x=W, resolution_y=H, matrix_world=m), [floor, wall, blocker], mats,
                 point_lights=[PointLight("Light", np.array([0.0, 0.2, 2.5]), 600.0)], p0=p)


def soft(motion, fd_step):
    sc = square_scene(motion)
    t0 = time.perf_counter()
    img = sc.image("dIdp", tol=1e-6, max_level=4)
    ref = er.Reference("exact", img, f"exact dI/dp of core.softshadow.square_scene('{motion}') (Lambert's formula,"
                       " clipped polygons, adaptive tent cubature tol 1e-6, 4 levels)", 0.0,
                       {"method": "analytic", "seconds": time.perf_counter() - t0})
    return sc.scene(fd_step=fd_step), ref, 0


def bounce(fd_step, reference_spp, threads):
    s = bounce_scene(0.0)
    s.fd_states = FDStates(fd_step, bounce_scene(-fd_step), bounce_scene(fd_step))
    h1, h2 = 0.04, 0.02
    ref = er.fd_reference(FDStates(h1, bounce_scene(-h1), bounce_scene(h1)),
                          FDStates(h2, bounce_scene(-h2), bounce_scene(h2)), reference_spp,
                          er.REFERENCE_SEED_OFFSET, threads=threads, max_bounces=1)
    return s, ref, 1


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spp", default="1..64")
    ap.add_argument("--fd-spp", default="1..512")
    ap.add_argument("--reference-spp", type=int, default=4096)
    ap.add_argument("--fd-step", type=float, default=0.02)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--only", default=None, choices=["soft_occluder", "soft_size", "bounce"])
    a = ap.parse_args(argv)
    out = os.path.join(HERE, "out")
    summary = {}
    for name in ("soft_occluder", "soft_size", "bounce"):
        if a.only and name != a.only:
            continue
        t = time.perf_counter()
        if name == "bounce":
            scene, ref, mb = bounce(a.fd_step, a.reference_spp, a.threads)
        else:
            scene, ref, mb = soft("occluder" if name == "soft_occluder" else "light_size", a.fd_step)
        print(f"\n## {name} ({scene.camera.resolution_x}x{scene.camera.resolution_y}, max_bounces {mb}); "
              f"reference {ref.kind} ({time.perf_counter() - t:.1f} s): {ref.note}")
        rep = er.run(scene, ["FD", "INTERIOR", "TOTAL"], {"FD": a.fd_spp, "*": a.spp}, ref, seed=0,
                     threads=a.threads, max_bounces=mb)
        paths = er.write(rep, os.path.join(out, f"boundary_{name}"), title=f"{name}: error against time")
        print(er.table_text(rep))
        for n in rep.notes:
            print("note:", n)
        print("equal-error speed-up over FD:", json.dumps(rep.summary))
        print("wrote", ", ".join(p for p in paths.values() if p))
        summary[name] = {"rows": rep.rows, "speedup": rep.summary, "reference": ref.to_dict()}
    path = os.path.join(out, "boundary_summary.json")
    if os.path.exists(path):              # runs of one scene (--only) add to the others
        with open(path) as f:
            summary = {**json.load(f), **summary}
    with open(path, "w") as f:
        json.dump(summary, f, indent=1, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
