"""Shared helpers for the exploration repros: base scene, run + checks."""
import json, math, os, sys, tempfile
HERE = os.path.dirname(os.path.abspath(__file__))
# PWG_REPO=/work/main runs the repro against another checkout (default: this one)
sys.path.insert(0, os.path.join(os.environ.get("PWG_REPO", os.path.dirname(HERE)), "tests"))
import numpy as np
import bpy
import blender_util as bu

RES = (32, 24)
TMP = tempfile.mkdtemp(prefix="pwg_explore_")


def principled(name, color=(0.8, 0.8, 0.8), **inputs):
    m = bpy.data.materials.new(name)
    b = m.node_tree.nodes["Principled BSDF"]
    b.inputs["Base Color"].default_value = (*color, 1.0)
    for k, v in inputs.items():
        b.inputs[k].default_value = v
    return m


def base_scene(res=RES, light=True):
    sc = bu.reset_scene(res)
    bu.add_plane("Floor", 8.0, bu.diffuse_material("FloorMat", (0.7, 0.7, 0.7)))
    bu.add_cube("Cube", 1.0, bu.diffuse_material("CubeMat", (0.3, 0.5, 0.8)), (0, 0, 0.5))
    bu.add_camera((0.0, -6.0, 3.5), (0, 0, 0.4), lens=35)
    if light:
        bu.add_point_light((1.5, -1.5, 3.0), 800.0)
    return sc


def snapshot():
    sc = bpy.context.scene
    vl = bpy.context.view_layer
    d = {"frame": (sc.frame_current, round(sc.frame_subframe, 9)),
         "selected": sorted(o.name for o in sc.objects if o.select_get(view_layer=vl)),
         "active": vl.objects.active.name if vl.objects.active else None,
         "camera": sc.camera.name if sc.camera else None}
    for coll in ("objects", "meshes", "materials", "lights", "cameras", "node_groups", "actions",
                 "collections", "textures", "curves", "worlds"):
        d[coll] = sorted(x.name for x in getattr(bpy.data, coll))
    d["images"] = sorted(x.name for x in bpy.data.images if not x.name.startswith("PathWarp"))
    d["locs"] = {o.name: tuple(round(v, 7) for v in (*o.location, *o.rotation_euler, *o.scale)) for o in sc.objects}
    d["hidden"] = sorted(o.name for o in sc.objects if o.hide_get())
    return d


def run(estimators=("INTERIOR",), spp=16, **kw):
    """Run the operator; returns dict(res, err, report, imgs, nan, restored_diff)."""
    before = snapshot()
    kw.setdefault("parameter", "FRAME"); kw.setdefault("p0", 1.0)
    kw.setdefault("output_dir", tempfile.mkdtemp(dir=TMP))
    res, err = bu.run_operator(spp=spp, estimators=set(estimators), **kw)
    after = snapshot()
    diff = {k: (before[k], after[k]) for k in before if before[k] != after[k]}
    rep = {}
    try:
        rep = json.loads(bpy.context.scene.path_warp.report_json or "{}")
    except Exception as e:
        rep = {"_parse_error": str(e)}
    imgs, nan = {}, {}
    if res == {"FINISHED"}:
        for im in bpy.data.images:
            if im.name.startswith("PathWarp ") and "(view)" not in im.name:
                a = np.array(im.pixels[:], dtype=np.float64)
                nan[im.name] = int((~np.isfinite(a)).sum())
        from path_warp_gradient.blender import images
        for n in ["radiance"] + ["grad_" + e.lower() for e in estimators]:
            try:
                imgs[n] = np.asarray(images.get_image(n), float)
            except Exception:
                pass
    return dict(res=res, err=err, report=rep, imgs=imgs, nan={k: v for k, v in nan.items() if v},
                restored_diff=diff, warnings=rep.get("warnings", []) if isinstance(rep, dict) else [])


def cycles(spp=256, bounces=0, glossy=0, transparent=8):
    return bu.render_cycles_tent(os.path.join(TMP, "cyc.exr"), spp=spp, bounces=bounces,
                                 glossy_bounces=glossy, transparent_bounces=transparent)


def show(tag, r, ref=None):
    s = f"[{tag}] res={r['res']} err={r['err'][:300]!r}"
    if r["nan"]:
        s += f" NAN={r['nan']}"
    if r["restored_diff"]:
        s += f" NOT_RESTORED={r['restored_diff']}"
    if ref is not None and "radiance" in r["imgs"]:
        m, w = bu.compare(r["imgs"]["radiance"], ref)
        s += f" cycles mean={m*100:.2f}% worst={w*100:.1f}% (ours mean {r['imgs']['radiance'].mean():.4g}, cyc {ref.mean():.4g})"
    s += f"\n   warnings={r['warnings']}"
    print(s, flush=True)
    return s
