"""Pick the animated property that is ``p`` instead of typing its data path (issue 6 §4).

:func:`animated_properties` lists what is animated on the target (an object, or the scene when
the target is empty): f-curves of its action (:func:`..blender.animation.fcurves` handles
Blender 5's layered actions) and its drivers, plus those of its data block (a light's
``energy`` is ``data.energy`` seen from the object).  ``PATHWARP_OT_pick_property`` offers them in a search popup and fills
``data_path`` / ``array_index``.
"""
import bpy
from bpy.props import EnumProperty

from ..blender.animation import fcurves


def animated_properties(owner) -> list:
    """``[(data_path, array_index, source)]`` seen from ``owner``, sorted, without duplicates;
    ``source`` is ``"fcurve"`` or ``"driver"``."""
    out = {}
    blocks = [(owner, "")]
    data = getattr(owner, "data", None) if isinstance(owner, bpy.types.Object) else None
    if isinstance(data, bpy.types.ID):
        blocks.append((data, "data."))
    for idb, prefix in blocks:
        ad = getattr(idb, "animation_data", None)
        if ad is None:
            continue
        for fc in fcurves(idb):
            out.setdefault((prefix + fc.data_path, int(fc.array_index)), "fcurve")
        for fc in ad.drivers:
            out.setdefault((prefix + fc.data_path, int(fc.array_index)), "driver")
    return sorted((p, i, src) for (p, i), src in out.items())


def identifier(path: str, index: int) -> str:
    return f"{index}:{path}"


def parse_identifier(ident: str):
    i, _, path = ident.partition(":")
    return path, int(i)


_items = []   # Blender keeps pointers into enum items returned by callbacks


def _items_cb(self, context):
    global _items
    s = context.scene.path_warp
    owner = s.target if s.target is not None else context.scene
    props = animated_properties(owner)
    new = [(identifier(p, i), f"{p}[{i}]", f"{src} on {owner.name}") for p, i, src in props]
    _items = new or [("NONE", "(nothing animated)", "The target has no f-curves or drivers")]
    return _items


class PATHWARP_OT_pick_property(bpy.types.Operator):
    """Choose p among the target's animated properties (f-curves and drivers)"""

    bl_idname = "pathwarp.pick_property"
    bl_label = "Pick Animated Property"
    bl_options = {"REGISTER", "UNDO"}
    bl_property = "prop"

    prop: EnumProperty(name="Property", items=_items_cb)

    @classmethod
    def poll(cls, context):
        return context.scene is not None and hasattr(context.scene, "path_warp")

    def execute(self, context):
        if self.prop in ("", "NONE"):
            self.report({"WARNING"}, "Nothing animated on the target: type the data path")
            return {"CANCELLED"}
        s = context.scene.path_warp
        path, index = parse_identifier(self.prop)
        s.parameter = "PROPERTY"
        s.data_path = path
        s.array_index = index
        return {"FINISHED"}

    def invoke(self, context, event):
        context.window_manager.invoke_search_popup(self)
        return {"RUNNING_MODAL"}


CLASSES = (PATHWARP_OT_pick_property,)
register, unregister = bpy.utils.register_classes_factory(CLASSES)
