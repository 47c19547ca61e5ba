"""Load the extension through the real bpy module, and build small test scenes.

The repository root *is* the extension package (relative imports), and its directory name is
arbitrary, so :func:`load_addon` links it as ``path_warp_gradient`` in a temp dir on
``sys.path``, imports it and calls ``register()`` once.  ``examples/default_scene.py`` carries the
same logic.
"""
from __future__ import annotations

import os
import sys
import tempfile

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PKG = "path_warp_gradient"
_loaded = {}


def load_addon():
    """Import ``path_warp_gradient`` (the repo) and register it; returns the package module."""
    import bpy
    if "pkg" in _loaded and hasattr(bpy.types, "PATHWARP_OT_compute_gradient"):
        return _loaded["pkg"]
    if PKG not in sys.modules:
        d = tempfile.mkdtemp(prefix="pwg_addon_")
        os.symlink(REPO, os.path.join(d, PKG))
        sys.path.insert(0, d)
    import importlib
    pkg = importlib.import_module(PKG)
    if not hasattr(bpy.types, "PATHWARP_OT_compute_gradient"):
        pkg.register()
    _loaded["pkg"] = pkg
    return pkg


def reset_scene(res=(64, 48)):
    """Empty factory scene with a black world, CPU Cycles settings for direct light only."""
    import bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)
    load_addon()
    sc = bpy.context.scene
    sc.render.resolution_x, sc.render.resolution_y = res
    sc.render.resolution_percentage = 100
    w = bpy.data.worlds.new("World")
    w.color = (0, 0, 0)
    sc.world = w
    nt = w.node_tree
    if nt is not None:
        bg = nt.nodes.get("Background")
        if bg is not None:
            bg.inputs["Color"].default_value = (0, 0, 0, 1)
    return sc


def diffuse_material(name, color=(0.8, 0.8, 0.8), emission=None):
    import bpy
    m = bpy.data.materials.new(name)
    nt = m.node_tree
    for n in list(nt.nodes):
        nt.nodes.remove(n)
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    if emission is not None:
        node = nt.nodes.new("ShaderNodeEmission")
        node.inputs["Color"].default_value = (*emission[0], 1)
        node.inputs["Strength"].default_value = emission[1]
    else:
        node = nt.nodes.new("ShaderNodeBsdfDiffuse")
        node.inputs["Color"].default_value = (*color, 1)
        node.inputs["Roughness"].default_value = 0.0
    nt.links.new(node.outputs[0], out.inputs["Surface"])
    return m


def add_mesh(name, verts, faces, mat=None, location=(0, 0, 0)):
    import bpy
    me = bpy.data.meshes.new(name)
    me.from_pydata([tuple(v) for v in verts], [], [tuple(f) for f in faces])
    me.update()
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    ob.location = location
    if mat is not None:
        me.materials.append(mat)
    return ob


def add_plane(name, size=2.0, mat=None, location=(0, 0, 0), subdiv=1):
    n = subdiv + 1
    xs = np.linspace(-size / 2, size / 2, n)
    vx, vy = np.meshgrid(xs, xs)
    verts = np.stack([vx.ravel(), vy.ravel(), np.zeros(n * n)], 1)
    faces = [(i * n + j, i * n + j + 1, (i + 1) * n + j + 1, (i + 1) * n + j)
             for i in range(subdiv) for j in range(subdiv)]
    return add_mesh(name, verts, faces, mat, location)


def add_cube(name, size=1.0, mat=None, location=(0, 0, 0)):
    s = size / 2
    verts = [(-s, -s, -s), (s, -s, -s), (s, s, -s), (-s, s, -s), (-s, -s, s), (s, -s, s), (s, s, s), (-s, s, s)]
    faces = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    return add_mesh(name, verts, faces, mat, location)


def add_camera(location=(0, -6, 3), look_at=(0, 0, 0.3), lens=40.0):
    import bpy
    from mathutils import Vector
    cam = bpy.data.cameras.new("Camera")
    cam.lens = lens
    ob = bpy.data.objects.new("Camera", cam)
    bpy.context.scene.collection.objects.link(ob)
    ob.location = location
    d = Vector(look_at) - Vector(location)
    ob.rotation_euler = d.to_track_quat("-Z", "Y").to_euler()
    bpy.context.scene.camera = ob
    return ob


def add_point_light(location=(1.5, -1.5, 3.0), power=800.0, name="Point"):
    import bpy
    li = bpy.data.lights.new(name, "POINT")
    li.energy = power
    li.shadow_soft_size = 0.0
    ob = bpy.data.objects.new(name, li)
    bpy.context.scene.collection.objects.link(ob)
    ob.location = location
    return ob


def add_sun(rotation=(0.5, 0.3, 0.0), strength=3.0, name="Sun"):
    import bpy
    li = bpy.data.lights.new(name, "SUN")
    li.energy = strength
    li.angle = 0.0
    ob = bpy.data.objects.new(name, li)
    bpy.context.scene.collection.objects.link(ob)
    ob.rotation_euler = rotation
    return ob


def render_cycles(path, spp=256, seed=0, bounces=0, glossy_bounces=0, transparent_bounces=0,
                  film_transparent=False):
    """Raw float Cycles render (``bounces`` diffuse bounces, 0 = direct light only, and
    ``glossy_bounces`` glossy ones — Filter Glossy off, so a glossy lobe is never blurred; BOX
    filter 1 px) → (H, W, 3), top row first.  ``transparent_bounces``: Cycles counts every light
    a ray passes as a transparent bounce and stops the path at the limit (lights are transparent
    to rays there and in the core).  ``film_transparent``: Film > Transparent (the colour of
    camera rays that miss is 0, premultiplied by alpha 0)."""
    import bpy
    import OpenImageIO as oiio
    sc = bpy.context.scene
    sc.render.engine = "CYCLES"
    c = sc.cycles
    c.device = "CPU"
    c.samples = spp
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.seed = seed
    c.max_bounces = bounces
    for k in ("glossy_bounces", "transmission_bounces", "volume_bounces", "transparent_max_bounces"):
        setattr(c, k, 0)
    c.diffuse_bounces = bounces
    c.glossy_bounces = glossy_bounces
    c.blur_glossy = 0.0
    c.transparent_max_bounces = transparent_bounces
    c.sample_clamp_direct = 0.0
    c.sample_clamp_indirect = 0.0
    c.pixel_filter_type = "BOX"
    c.filter_width = 1.0
    sc.render.film_transparent = film_transparent
    sc.view_settings.view_transform = "Standard"
    sc.view_settings.exposure = 0.0
    sc.render.image_settings.file_format = "OPEN_EXR"
    sc.render.image_settings.color_depth = "32"
    sc.render.image_settings.color_mode = "RGB"
    sc.render.filepath = path
    sc.render.use_file_extension = False
    bpy.ops.render.render(write_still=True)
    inp = oiio.ImageInput.open(path)
    try:
        img = np.asarray(inp.read_image("float"))
    finally:
        inp.close()
    return img[:, :, :3].astype(np.float64)


def block_sums(img, b=8):
    H, W = img.shape[:2]
    H2, W2 = H // b * b, W // b * b
    x = img[:H2, :W2].reshape(H2 // b, b, W2 // b, b, -1).sum(axis=(1, 3))
    return x


def compare(ours, ref, b=8):
    """(mean relative difference, worst relative difference of b×b block sums among blocks
    holding at least 10 % of the mean block energy)."""
    ours, ref = np.asarray(ours, float), np.asarray(ref, float)
    mean_rel = abs(ours.mean() - ref.mean()) / max(abs(ref.mean()), 1e-30)
    bo, br = block_sums(ours.mean(axis=2, keepdims=True), b), block_sums(ref.mean(axis=2, keepdims=True), b)
    mask = np.abs(br) > 0.1 * np.abs(br).mean()
    worst = float((np.abs(bo - br)[mask] / np.abs(br)[mask]).max()) if mask.any() else 0.0
    return float(mean_rel), worst


def run_and_read(tmp_path, estimators, spp, **settings):
    """:func:`run_operator` with ``estimators`` at ``spp`` (FRAME p0 = 1 unless told), its output
    under ``tmp_path/out``; returns ``(result, error, report, images)``, the images of the radiance
    and of each estimator's ``grad_*`` pass by name (empty when it did not finish)."""
    import json

    import bpy
    settings.setdefault("parameter", "FRAME")
    settings.setdefault("p0", 1.0)
    res, err = run_operator(spp=spp, estimators=set(estimators), output_dir=str(tmp_path / "out"), **settings)
    report, imgs = {}, {}
    if res == {"FINISHED"}:
        from path_warp_gradient.blender import images
        report = json.loads(bpy.context.scene.path_warp.report_json)
        for name in ["radiance"] + ["grad_" + e.lower() for e in estimators]:
            imgs[name] = np.asarray(images.get_image(name), float)
    return res, err, report, imgs


def run_operator(**settings):
    """Set ``scene.path_warp`` and run the operator; returns ``(result set, error message)``.

    ``bpy.ops`` raises ``RuntimeError`` when an operator reports an ERROR; that is turned back
    into ``({'CANCELLED'}, message)``."""
    import bpy
    s = bpy.context.scene.path_warp
    for k, v in settings.items():
        setattr(s, k, v)
    try:
        return bpy.ops.pathwarp.compute_gradient(), ""
    except RuntimeError as e:
        return {"CANCELLED"}, str(e)


def record(group, case, values):
    """Append measured figures to ``$PWG_FIGURES`` (JSON lines) when set (for the report)."""
    import json
    path = os.environ.get("PWG_FIGURES")
    if path:
        with open(path, "a") as f:
            f.write(json.dumps({"group": group, "case": case, **values}) + "\n")


def export(**settings):
    """Export through the operator's own code path (``export_all``) and restore the scene;
    returns ``(core Scene, ExportLog)``."""
    import bpy
    load_addon()
    from path_warp_gradient.operators import export as ex, parameter, prepare, state
    s = bpy.context.scene.path_warp
    for k, v in settings.items():
        setattr(s, k, v)
    param = parameter.Parameter(bpy.context, s)
    log = ex.ExportLog()
    snap = state.Snapshot(bpy.context, param)
    try:
        scene = prepare.export_all(bpy.context, s, param, lambda: False, log, {},
                                   fd_steps=prepare.compute_fd_steps(s))
    finally:
        snap.restore()
    return scene, log


def fcurves(idb):
    load_addon()
    from path_warp_gradient.blender.animation import fcurves
    return fcurves(idb)


def set_interpolation(idb, kind):
    for fc in fcurves(idb):
        for kp in fc.keyframe_points:
            kp.interpolation = kind


def world_vertices(ob):
    """World-space evaluated vertices (V,3) of ``ob`` right now (independent of the exporter)."""
    import bpy
    dg = bpy.context.evaluated_depsgraph_get()
    ev = ob.evaluated_get(dg)
    me = ev.data
    co = np.empty(len(me.vertices) * 3, dtype=np.float32)
    me.vertices.foreach_get("co", co)
    M = np.array(ev.matrix_world, dtype=np.float64)
    return co.reshape(-1, 3).astype(np.float64) @ M[:3, :3].T + M[:3, 3]


def blender_velocity(ob, p0, d=0.05):
    """Independent reference: plain central difference of Blender's own evaluations, ±d frames."""
    import bpy
    sc = bpy.context.scene
    f0 = (sc.frame_current, sc.frame_subframe)

    def at(p):
        import math
        f = math.floor(p)
        sc.frame_set(int(f), subframe=p - f)
        return world_vertices(ob)
    v = (at(p0 + d) - at(p0 - d)) / (2 * d)
    sc.frame_set(f0[0], subframe=f0[1])
    return v


def cycles_central_difference(set_p, p0, h, path, spp=1024, seed=3, bounces=0):
    """Cycles' own central difference ``(I(p0+h) − I(p0−h)) / 2h`` with ``set_p(p)`` putting the
    scene at ``p`` (common seed); the scene is put back at ``p0``."""
    set_p(p0 + h)
    plus = render_cycles(f"{path}_plus.exr", spp=spp, seed=seed, bounces=bounces)
    set_p(p0 - h)
    minus = render_cycles(f"{path}_minus.exr", spp=spp, seed=seed, bounces=bounces)
    set_p(p0)
    return (plus - minus) / (2 * h)


def block_rel(ours, ref, b=8):
    """Relative L2 difference of b×b block sums (channel mean): the gradient comparison."""
    bo = block_sums(np.asarray(ours, float).mean(2, keepdims=True), b)
    br = block_sums(np.asarray(ref, float).mean(2, keepdims=True), b)
    return float(np.linalg.norm(bo - br) / np.linalg.norm(br))


def set_frame(p):
    import bpy
    import math
    f = math.floor(p)
    bpy.context.scene.frame_set(int(f), subframe=float(p - f))


def mesh_names(scene):
    """Names of the meshes of an exported core Scene (sorted)."""
    return sorted(m.name for m in scene.meshes)


def render_cycles_tent(path, spp=256, seed=0, bounces=0, glossy_bounces=0, k=4, transparent_bounces=0,
                       film_transparent=False):
    """Cycles' image as the core filters it (tent of radius 1 px, DESIGN §2) → (H, W, 3): Cycles
    renders the frame extended by 1 px on every side (the sensor grown with it, so the pixel
    grid is unchanged) at ``k``× resolution with ``spp / k²`` samples (the same sample count),
    and each pixel is the tent-weighted sum of its sub-pixels (exact for a piecewise-linear
    tent on an even ``k``).  The scene's render settings and camera are restored."""
    import bpy
    sc = bpy.context.scene
    cam = sc.camera.data
    r = sc.render
    W, H = r.resolution_x * r.resolution_percentage // 100, r.resolution_y * r.resolution_percentage // 100
    saved = (r.resolution_x, r.resolution_y, r.resolution_percentage, cam.sensor_width, cam.sensor_height,
             cam.shift_x, cam.shift_y)
    fit = cam.sensor_fit
    dim = max(W, H) if fit == "AUTO" else (W if fit == "HORIZONTAL" else H)
    grow = (dim + 2) / dim
    try:
        if fit == "VERTICAL":
            cam.sensor_height *= grow
        else:
            cam.sensor_width *= grow
        cam.shift_x /= grow
        cam.shift_y /= grow
        r.resolution_percentage = 100
        r.resolution_x, r.resolution_y = k * (W + 2), k * (H + 2)
        big = render_cycles(path, spp=max(1, round(spp / (k * k))), seed=seed, bounces=bounces,
                            glossy_bounces=glossy_bounces, transparent_bounces=transparent_bounces,
                            film_transparent=film_transparent)
    finally:
        (r.resolution_x, r.resolution_y, r.resolution_percentage, cam.sensor_width, cam.sensor_height,
         cam.shift_x, cam.shift_y) = saved

    def weights(n):
        sub = (np.arange(k * (n + 2)) + 0.5) / k - 1.0          # sub-pixel centres, pixel units
        d = sub[None, :] - (np.arange(n) + 0.5)[:, None]
        w = np.maximum(0.0, 1.0 - np.abs(d))
        return w / w.sum(axis=1, keepdims=True)
    wy, wx = weights(H), weights(W)
    return np.einsum("ij,jkc,lk->ilc", wy, big, wx)
