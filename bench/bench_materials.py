"""What glossy materials cost: the default scene with a rough metal cube against the same scene
with its diffuse cube, under the point light (issue 9's speed goal, materials part).

    python bench/bench_materials.py [--spp 64] [--repeat 3] [--threads 2]

Builds examples/default_scene.py (160×120, p = frame, p0 = 10), exports it through the add-on
(bpy), sets the cube's Principled BSDF to (a) the default scene's diffuse red and (b) a rough
metal (Metallic 1, Roughness 0.5, Multiscatter GGX), and times in the core, best of
``--repeat`` (interleaved): the radiance pass, and the gradient job ``pipeline.compute`` with INTERIOR and
TOTAL (boundary included), both at ``--spp``.  Prints the seconds and the ratio metal / diffuse.
"""
import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))


def export_default(metal: bool):
    import bpy
    import blender_util as bu
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "examples"))
    import default_scene
    sc = default_scene.build_default_scene()
    p = bpy.data.materials["Red"].node_tree.nodes["Principled BSDF"]
    if metal:
        p.inputs["Metallic"].default_value = 1.0
        p.inputs["Roughness"].default_value = 0.5
        p.inputs["Specular IOR Level"].default_value = 0.5
        p.inputs["Base Color"].default_value = (0.9, 0.6, 0.3, 1.0)
    sc.frame_set(10)
    scene, _ = bu.export(parameter="FRAME", p0=10.0, spp=16)
    return scene


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    from core.passes import render_radiance
    from core.pipeline import compute
    from core.state import SceneState
    states = {metal: SceneState(export_default(metal)) for metal in (False, True)}
    times = {metal: ([], []) for metal in states}
    for _ in range(args.repeat):            # interleaved: both see the same machine load
        for metal, st in states.items():
            t = time.perf_counter()
            render_radiance(st, spp=args.spp, seed=1, threads=args.threads)
            times[metal][0].append(time.perf_counter() - t)
            t = time.perf_counter()
            compute(st.scene, estimators=("INTERIOR", "TOTAL"), spp=args.spp, seed=1, threads=args.threads)
            times[metal][1].append(time.perf_counter() - t)
    rows = {("metal" if metal else "diffuse"): (min(a), min(b)) for metal, (a, b) in times.items()}
    for k, (a, b) in rows.items():
        print(f"{'rough metal' if k == 'metal' else 'diffuse'} cube: radiance {a:.2f} s, "
              f"INTERIOR+TOTAL job {b:.2f} s  (spp {args.spp}, {args.threads} threads, best of {args.repeat})", flush=True)
    d, m = rows["diffuse"], rows["metal"]
    print(f"ratio metal / diffuse: radiance {m[0] / d[0]:.2f}x, gradient job {m[1] / d[1]:.2f}x")


if __name__ == "__main__":
    main()
