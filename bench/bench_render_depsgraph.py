"""What evaluating Blender the way Cycles renders it costs, two ways (issue 9, "Exactly what
Cycles renders").

    python bench/bench_render_depsgraph.py [--objects 6] [--evaluations 7]

Scene: ``--objects`` smooth cubes with a Subdivision Surface (viewport level 1, render level 3)
and a Wave modifier (time-dependent: every frame re-evaluates them), half of them hidden in the
viewport.  An export evaluates Blender at p0, p0 ± h, p0 ± h/2 and p0 ± fd_step (7 times).

* ``render depsgraph``: one ``bpy.ops.render.render()`` with a do-nothing engine whose callback
  calls ``RenderEngine.frame_set`` per evaluation (what :mod:`operators.render_depsgraph` does);
* ``switch settings``: set every modifier's viewport levels to its render levels and unhide the
  hidden objects, evaluate the viewport depsgraph per frame, switch back (the alternative the
  issue names; it still misses render-only modifiers, ``Is Viewport`` nodes, particles, ...).

Both evaluate the same geometry (render levels), so the difference is the overhead of each way.
"""
import argparse
import time

import bpy


def build(n):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    for i in range(n):
        bpy.ops.mesh.primitive_cube_add(location=(2.5 * i, 0, 0))
        ob = bpy.context.active_object
        ob.data.shade_smooth()
        md = ob.modifiers.new("Subdivision", "SUBSURF")
        md.levels, md.render_levels = 1, 3
        ob.modifiers.new("Wave", "WAVE")
        if i % 2:
            ob.hide_set(True)
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    sc.collection.objects.link(cam)
    sc.camera = cam
    return sc


def vertices(dg):
    return sum(len(o.data.vertices) for o in dg.objects if o.type == "MESH")


def render_depsgraph(sc, frames):
    out = {}

    class Engine(bpy.types.RenderEngine):
        bl_idname = "PWG_BENCH"
        bl_label = "bench"

        def render(self, depsgraph):
            out["enter"] = time.perf_counter()
            out["verts"] = vertices(depsgraph)
            for f in frames:
                self.frame_set(f, subframe=0.5)
            out["evaluated"] = time.perf_counter()
    bpy.utils.register_class(Engine)
    engine = sc.render.engine
    sc.render.engine = "PWG_BENCH"
    t0 = time.perf_counter()
    bpy.ops.render.render()
    t1 = time.perf_counter()
    sc.render.engine = engine
    bpy.utils.unregister_class(Engine)
    return {"total": t1 - t0, "build": out["enter"] - t0, "evaluations": out["evaluated"] - out["enter"],
            "after": t1 - out["evaluated"], "verts": out["verts"]}


def switch_settings(sc, frames):
    vl = bpy.context.view_layer
    t0 = time.perf_counter()
    saved = []
    for ob in sc.objects:
        saved.append((ob, ob.hide_get()))
        ob.hide_set(False)
        for md in ob.modifiers:
            if md.type == "SUBSURF":
                saved.append((md, md.levels))
                md.levels = md.render_levels
    vl.update()
    t1 = time.perf_counter()
    for f in frames:
        sc.frame_set(f, subframe=0.5)
        dg = bpy.context.evaluated_depsgraph_get()
    t2 = time.perf_counter()
    verts = vertices(dg)
    for owner, v in saved:
        if isinstance(owner, bpy.types.Object):
            owner.hide_set(v)
        else:
            owner.levels = v
    sc.frame_set(1)
    vl.update()
    t3 = time.perf_counter()
    return {"total": t3 - t0, "switch": t1 - t0, "evaluations": t2 - t1, "restore": t3 - t2, "verts": verts}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--objects", type=int, default=6)
    ap.add_argument("--evaluations", type=int, default=7)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    frames = list(range(2, 2 + a.evaluations))
    sc = build(a.objects)
    best = {}
    for _ in range(a.repeat):
        for name, fn in (("render depsgraph", render_depsgraph), ("switch settings", switch_settings)):
            r = fn(sc, frames)
            if name not in best or r["total"] < best[name]["total"]:
                best[name] = r
    for name, r in best.items():
        parts = ", ".join(f"{k} {1e3 * v:.1f} ms" for k, v in r.items() if k not in ("total", "verts"))
        print(f"{name:17s}: {1e3 * r['total']:7.1f} ms for {a.evaluations} evaluations "
              f"({1e3 * r['evaluations'] / a.evaluations:.1f} ms each; {parts}; {r['verts']} vertices)")


if __name__ == "__main__":
    main()
