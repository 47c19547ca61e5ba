"""Settings of a computation: a PropertyGroup at ``scene.path_warp`` (issue 3 §5, DESIGN §2, §5).

The names are an interface (scripts depend on them): ``parameter``, ``target``, ``data_path``,
``array_index``, ``p0``, ``fd_step``, ``spp``, ``max_bounces``, ``seed``, ``estimators``,
``output_dir``.  ``velocity_step`` (0 = automatic) and ``threads`` (0 = all cores) are extras.
"""
import bpy
from bpy.props import (EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty)

ESTIMATORS = (
    ("FD", "FD", "Central difference of two full renders at p0 ± fd_step (common random numbers)"),
    ("PATHWARP", "Path Warp", "The seed paper's estimator (not implemented yet)"),
    ("INTERIOR", "Interior", "Interior term of the material-form derivative (not implemented yet)"),
    ("BOUNDARY", "Boundary", "Moving visibility boundaries by edge sampling (not implemented yet)"),
    ("TOTAL", "Total", "Interior + boundary (not implemented yet)"),
)
IMPLEMENTED = {"FD"}


class PathWarpSettings(bpy.types.PropertyGroup):
    parameter: EnumProperty(
        name="Parameter", default="FRAME",
        items=(("FRAME", "Frame", "p is the frame (sub-frames allowed)"),
               ("PROPERTY", "Property", "p is a float property of the target (or of the scene)")))
    target: PointerProperty(name="Target", type=bpy.types.Object,
                            description="Object owning the property; empty = the scene")
    data_path: StringProperty(name="Data Path", default='["p"]',
                              description='Property that is p, e.g. ["p"], location, data.energy')
    array_index: IntProperty(name="Array Index", default=0, min=0,
                             description="Index into an array property (location 0 = x)")
    p0: FloatProperty(name="p0", default=1.0, description="Where the gradient is taken")
    fd_step: FloatProperty(name="FD Step", default=0.1, min=0.0, precision=4,
                           description="h of the fd estimator: renders at p0 ± h")
    velocity_step: FloatProperty(name="Velocity Step", default=0.0, min=0.0, precision=5,
                                 description="Step of the velocity differences (0 = automatic)")
    spp: IntProperty(name="Samples", default=16, min=0, soft_min=1, description="Samples per pixel")
    max_bounces: IntProperty(name="Max Bounces", default=0, min=0,
                             description="As in Cycles: 0 = direct light only")
    seed: IntProperty(name="Seed", default=0, min=0)
    threads: IntProperty(name="Threads", default=0, min=0, description="0 = all cores")
    estimators: EnumProperty(name="Estimators", items=ESTIMATORS, options={"ENUM_FLAG"}, default={"FD"})
    output_dir: StringProperty(name="Output Directory", subtype="DIR_PATH", default="",
                               description="Write <pass>.exr, PNG previews and report.json here ('' = nothing)")
    last_report: StringProperty(name="Last Result", default="", options={"SKIP_SAVE"})


def register():
    bpy.utils.register_class(PathWarpSettings)
    bpy.types.Scene.path_warp = PointerProperty(type=PathWarpSettings)


def unregister():
    if hasattr(bpy.types.Scene, "path_warp"):
        del bpy.types.Scene.path_warp
    bpy.utils.unregister_class(PathWarpSettings)
