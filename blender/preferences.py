"""Add-on preferences: threads, how they are spread (worker processes or threads, issue 13) and
the default output folder (issue 6 §5).

``bl_idname`` must be the add-on's module name: ``path_warp_gradient`` when loaded as a legacy
add-on or in the tests, ``bl_ext.<repository>.path_warp_gradient`` when installed as an
extension.  It is derived from this module's own package (the root is one level up from
``blender``), never hard-coded.  Read by the operators (threads, parallel, output folder) and
drawn by Blender's preferences window.
"""
import bpy
from bpy.props import EnumProperty, IntProperty, StringProperty

ROOT_PACKAGE = __package__.rpartition(".")[0]     # "<root>.blender" -> "<root>"

#: ``core.settings.PARALLELS`` with their names and descriptions (the default first)
PARALLEL_ITEMS = (
    ("PROCESSES", "Processes", "this Blender and worker processes of its Python: scales with cores"),
    ("THREADS", "Threads",
     "threads of this Blender only: no extra processes, less memory, slower on real scenes"),
)


class PathWarpPreferences(bpy.types.AddonPreferences):
    bl_idname = ROOT_PACKAGE

    threads: IntProperty(name="Threads", default=0, min=0,
                         description="Core threads when the scene setting is 0 (0 = all cores)")
    parallel: EnumProperty(name="Parallel", items=PARALLEL_ITEMS, default="PROCESSES",
                           description="How the threads' work is spread over the cores")
    output_dir: StringProperty(name="Default Output Folder", subtype="DIR_PATH", default="",
                               options={"PATH_SUPPORTS_BLEND_RELATIVE"} if bpy.app.version >= (4, 5, 0) else set(),
                               description="Where results are written when the scene's Output "
                                           "Directory is empty ('' = nowhere)")

    def draw(self, context):
        col = self.layout.column()
        row = col.row()
        row.prop(self, "threads")
        row.prop(self, "parallel", text="")
        col.prop(self, "output_dir")


def get(context=None):
    """This add-on's preferences, or ``None`` when Blender has no entry for it (loaded by
    ``register()`` without the add-on manager, as in the tests)."""
    context = context or bpy.context
    prefs = getattr(context, "preferences", None)
    entry = prefs.addons.get(ROOT_PACKAGE) if prefs is not None else None
    return entry.preferences if entry is not None else None


def threads(s, context=None):
    """Threads for the core: the scene setting, else the preference; ``None`` = all cores."""
    if int(s.threads) > 0:
        return int(s.threads)
    p = get(context)
    return (int(p.threads) or None) if p is not None else None


def parallel(context=None) -> str:
    """How the core spreads its work items (``core.settings.Settings.parallel``): the
    preference, else ``"PROCESSES"`` (no preferences: tests, headless ``register()``)."""
    p = get(context)
    return str(p.parallel) if p is not None else "PROCESSES"


def output_dir(s, context=None) -> str:
    """Absolute output folder: the scene setting, else the preference, else ''."""
    d = s.output_dir
    if not d:
        p = get(context)
        d = p.output_dir if p is not None else ""
    return bpy.path.abspath(d) if d else ""


CLASSES = (PathWarpPreferences,)
register, unregister = bpy.utils.register_classes_factory(CLASSES)
