"""Settings of a computation and of the display: a PropertyGroup at ``scene.path_warp``
(issue 3 §5, issue 6, DESIGN §2, §5).

The names are an interface (scripts depend on them): ``parameter``, ``target``, ``data_path``,
``array_index``, ``p0``, ``fd_step``, ``spp``, ``max_bounces``, ``seed``, ``estimators``,
``output_dir``.  The sample counts (issue 13, :mod:`..core.samples`): ``sample_split`` (AUTO:
a pilot chooses the counts left at 0 when TOTAL is asked; SPP: they are ``spp``), ``image_spp``
(radiance and the image passes), ``primary_spp`` (primary silhouettes), ``shadow_spp`` (shadow
edges), 0 = chosen by the split.  ``velocity_step`` (0 = automatic), ``velocity_side`` (centred / left / right
derivative, issue 10 §4) and ``threads`` (0 = the add-on preference, whose own 0 means all
cores) are extras.

The estimators, their labels and descriptions come from the core's table
(``core.estimators.TABLE``: one source of truth).

Display (issue 6 §2-3): ``show_overlay``, ``display_pass``, ``colormap``, ``range_mode``,
``range_percentile``, ``range_max``, ``overlay_opacity``, ``show_colorbar``.  Changing the pass,
the colour map or the range re-maps the shown pass (its ``PathWarp <pass> (view)`` image and the
overlay texture) on the main loop (:func:`..blender.display.request`: an update callback never
creates datablocks); the switch, the opacity and the colour bar only redraw.

``display_pass`` is presented over ``display_pass_name`` (issue 11 §5): the passes of a run are
a dynamic enum, and Blender stores a dynamic enum as the index of its item, so after a run with
other passes the stored index named another pass.  The name is what is stored; the enum's
``get`` / ``set`` map it to and from the current items.

Results: ``report_json`` holds the last report (JSON) so the panels have their data after a file
is saved and reopened.  ``last_report`` (the short text summary) is derived from it, not stored:
it was once a ``StringProperty`` with ``SKIP_SAVE``, an operator-property option that does
nothing on a scene, so the file saved it anyway, beside the report it repeats.
"""
import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty,
                       StringProperty)

from ..blender import display, report
from ..core import estimators as core_estimators

ESTIMATORS = tuple((e.name, e.label, e.description) for e in core_estimators.TABLE)

COLORMAPS = (
    ("AUTO", "Auto", "Diverging for gradients and divergence, flow wheel for flow, sequential for "
                     "velocity magnitude and radiance luminance"),
    ("DIVERGING", "Diverging", "Blue < 0 < red, symmetric range"),
    ("SEQUENTIAL", "Sequential", "Viridis over [0, max] (magnitude / luminance)"),
    ("FLOW", "Flow Wheel", "Hue = direction on screen, saturation = speed"),
    ("IMAGE", "Image", "Linear RGB shown with the sRGB curve (radiance as a picture)"),
)

# Blender 4.5+ warns on '//' paths unless the property says it supports them (older: no flag).
PATH_OPTIONS = {"PATH_SUPPORTS_BLEND_RELATIVE"} if bpy.app.version >= (4, 5, 0) else set()

# Enum items returned by a callback must stay referenced from Python (Blender keeps pointers).
_pass_items = [("radiance", "radiance", "Pass to show", 0)]


def _pass_names(s) -> list:
    return report.pass_names(s) or ["radiance"]


def _display_pass_items(self, context):
    global _pass_items
    new = [(n, n, f"Show pass {n}", i) for i, n in enumerate(_pass_names(self))]
    if new != _pass_items:
        _pass_items = new
    return _pass_items


def _display_pass_get(self) -> int:
    names = _pass_names(self)
    name = self.display_pass_name
    return names.index(name if name in names else display.default_pass(names))


def _display_pass_set(self, value: int):
    names = _pass_names(self)
    if 0 <= value < len(names):
        self.display_pass_name = names[value]


def _remap(self, context):
    display.request(self.id_data if isinstance(self.id_data, bpy.types.Scene) else None)


def _redraw(self, context):
    display.tag_redraw(("VIEW_3D",))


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
    velocity_side: EnumProperty(
        name="Velocity Side", default="CENTRED",
        description="Which derivative the velocities are; they differ where the derivative does "
                    "not exist (a kink: a linear key, the first or last key), which is warned about",
        items=(("CENTRED", "Centred", "Central differences, Richardson-extrapolated (at a kink: the "
                                      "mean of both sides)"),
               ("LEFT", "Left", "One-sided differences towards smaller p (p0 - h/2, p0 - h), Richardson"),
               ("RIGHT", "Right", "One-sided differences towards larger p (p0 + h/2, p0 + h), Richardson")))
    spp: IntProperty(name="Samples", default=16, min=0, soft_min=1, description="Samples per pixel")
    sample_split: EnumProperty(
        name="Sample Split", default="AUTO",
        description="How the sample counts left at 0 are chosen",
        items=(("AUTO", "Auto", "With Total asked, a short pilot splits the samples between the image passes "
                                "and the boundary terms where the error is (the same error as all at Samples, "
                                "sooner); the report says what it chose. The pilot is timed, so two runs can choose "
                                "differently: set the counts to repeat one exactly"),
               ("SPP", "Samples", "Every count left at 0 is Samples")))
    image_spp: IntProperty(name="Image Samples", default=0, min=0,
                           description="Samples per pixel of the radiance and the image passes (Interior, "
                                       "Path Warp, motion passes); 0 = by the split")
    primary_spp: IntProperty(name="Silhouette Samples", default=0, min=0,
                             description="Edge samples per pixel of silhouette length (Boundary's primary "
                                         "silhouettes); 0 = by the split")
    shadow_spp: IntProperty(name="Shadow Edge Samples", default=0, min=0,
                            description="Edge samples per pixel of shadow-edge length (Boundary's shadow "
                                        "edges); 0 = by the split")
    max_bounces: IntProperty(name="Max Bounces", default=0, min=0,
                             description="As in Cycles: 0 = direct light only")
    seed: IntProperty(name="Seed", default=0, min=0)
    threads: IntProperty(name="Threads", default=0, min=0,
                         description="0 = the add-on preference (whose 0 = all cores)")
    estimators: EnumProperty(name="Estimators", items=ESTIMATORS, options={"ENUM_FLAG"}, default={"FD"})
    output_dir: StringProperty(name="Output Directory", subtype="DIR_PATH", default="",
                               options=PATH_OPTIONS,
                               description="Write <pass>.exr, PNG previews and report.json here, "
                                           "replacing the folder's last run as a whole "
                                           "('' = the add-on preference; both empty = nothing)")
    report_json: StringProperty(name="Report", default="",
                                description="The last computation's report (JSON), for the panels")

    # display
    show_overlay: BoolProperty(name="Viewport Overlay", default=True, update=_redraw,
                               description="Draw the shown pass over the camera frame in camera view")
    display_pass_name: StringProperty(name="Pass Name", default="", options={"HIDDEN"},
                                      description="The shown pass, by name (what display_pass stores)")
    display_pass: EnumProperty(name="Pass", items=_display_pass_items, get=_display_pass_get,
                               set=_display_pass_set, update=_remap,
                               description="Pass shown in the viewport overlay and its view image")
    colormap: EnumProperty(name="Colour Map", items=COLORMAPS, default="AUTO", update=_remap)
    range_mode: EnumProperty(name="Range", default="AUTO", update=_remap,
                             items=(("AUTO", "Percentile", "Percentile of |value| (symmetric for diverging)"),
                                    ("MANUAL", "Manual", "Fixed maximum |value|")))
    range_percentile: FloatProperty(name="Percentile", default=99.0, min=50.0, max=100.0,
                                    update=_remap)
    range_max: FloatProperty(name="Max", default=1.0, min=0.0, precision=5, update=_remap,
                             description="Manual range: ±max (diverging) or [0, max]")
    overlay_opacity: FloatProperty(name="Opacity", default=0.85, min=0.0, max=1.0, subtype="FACTOR",
                                   update=_redraw)
    show_colorbar: BoolProperty(name="Colour Bar", default=True, update=_redraw)

    @property
    def last_report(self) -> str:
        """The short text of the stored compute: passes, number of warnings, folder."""
        return report.summary(self)


CLASSES = (PathWarpSettings,)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(CLASSES)


def register():
    _register_classes()
    bpy.types.Scene.path_warp = PointerProperty(type=PathWarpSettings)


def unregister():
    if hasattr(bpy.types.Scene, "path_warp"):
        del bpy.types.Scene.path_warp
    _unregister_classes()
