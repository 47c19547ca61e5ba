"""The embedded default scene, built in code, and one gradient computation (issue 3 §7).

A red cube keyframed across a grey floor (frames 1 → 21), a point light of radius 0 and a camera;
black world.  Runs ``bpy.ops.pathwarp.compute_gradient()`` with every estimator (FD, PATHWARP, WARP,
INTERIOR, BOUNDARY, TOTAL) at p0 = frame 10 and writes ``<out>/<pass>.exr`` for every pass, PNG
previews and ``report.json``.

    python examples/default_scene.py [--out out]                    # bpy module (pip install bpy)
    blender -b --python examples/default_scene.py -- [--out out]    # Blender itself

The extension is loaded from this repository (linked as ``path_warp_gradient`` in a temp dir)
unless it is already installed and enabled.
"""
import argparse
import os
import sys
import tempfile

import bpy

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def load_extension():
    if hasattr(bpy.types, "PATHWARP_OT_compute_gradient"):
        return
    if "path_warp_gradient" not in sys.modules:
        d = tempfile.mkdtemp(prefix="pwg_addon_")
        os.symlink(REPO, os.path.join(d, "path_warp_gradient"))
        sys.path.insert(0, d)
    import path_warp_gradient
    path_warp_gradient.register()


def material(name, color):
    m = bpy.data.materials.new(name)
    bsdf = m.node_tree.nodes.get("Principled BSDF")
    bsdf.inputs["Base Color"].default_value = (*color, 1.0)
    bsdf.inputs["Specular IOR Level"].default_value = 0.0
    bsdf.inputs["Roughness"].default_value = 1.0
    return m


def build_default_scene(resolution=(160, 120)):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    load_extension()
    sc = bpy.context.scene
    sc.render.resolution_x, sc.render.resolution_y = resolution
    sc.render.resolution_percentage = 100
    sc.frame_start, sc.frame_end = 1, 21
    world = bpy.data.worlds.new("World")
    world.color = (0.0, 0.0, 0.0)
    bg = world.node_tree.nodes.get("Background") if world.node_tree else None
    if bg is not None:
        bg.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    sc.world = world

    bpy.ops.mesh.primitive_plane_add(size=8.0)
    floor = bpy.context.active_object
    floor.name = "Floor"
    floor.data.materials.append(material("Floor", (0.8, 0.8, 0.8)))

    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(-1.5, 0.0, 0.5))
    cube = bpy.context.active_object
    cube.name = "Cube"
    cube.data.materials.append(material("Red", (0.8, 0.15, 0.1)))
    cube.keyframe_insert("location", frame=1)
    cube.location.x = 1.5
    cube.keyframe_insert("location", frame=21)

    bpy.ops.object.light_add(type="POINT", location=(1.5, -1.5, 3.0))
    light = bpy.context.active_object
    light.data.energy = 800.0
    light.data.shadow_soft_size = 0.0

    bpy.ops.object.camera_add(location=(0.0, -6.0, 3.0))
    cam = bpy.context.active_object
    from mathutils import Vector
    cam.rotation_euler = (Vector((0, 0, 0.3)) - cam.location).to_track_quat("-Z", "Y").to_euler()
    sc.camera = cam
    sc.frame_set(1)
    return sc


def main(argv=None):
    if argv is None:
        if "--" in sys.argv:                    # blender -b --python this.py -- --out dir
            argv = sys.argv[sys.argv.index("--") + 1:]
        elif sys.argv and sys.argv[0].endswith(".py"):   # python this.py --out dir
            argv = sys.argv[1:]
        else:                                   # blender's own arguments only
            argv = []
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out", help="output directory (default: out)")
    ap.add_argument("--spp", type=int, default=16)
    args = ap.parse_args(argv)
    sc = build_default_scene()
    s = sc.path_warp
    s.parameter = "FRAME"
    s.p0 = 10.0
    s.fd_step = 0.5
    s.spp = args.spp
    s.estimators = {"FD", "INTERIOR", "PATHWARP", "BOUNDARY", "TOTAL", "WARP"}
    s.output_dir = os.path.abspath(args.out)
    result = bpy.ops.pathwarp.compute_gradient()
    print(f"Path Warp Gradient: {result}, outputs in {s.output_dir}")
    return 0 if result == {"FINISHED"} else 1


if __name__ == "__main__":
    sys.exit(main())
