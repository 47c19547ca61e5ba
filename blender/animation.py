"""What is animated in the file: the f-curves of a datablock and every datablock with animation
data (issue 3 §4, issue 6 §4).

Used by the exporter (kinks, constant interpolation, drivers: :mod:`..operators.parameter`), the
scene snapshot (:mod:`..operators.state`) and the property picker (:mod:`..ui.pick_property`).
"""
from __future__ import annotations

import bpy

#: the ``bpy.data`` collections whose datablocks can carry animation data that moves the render
ANIMATED_COLLECTIONS = ("objects", "meshes", "lights", "cameras", "materials", "worlds", "scenes",
                        "shape_keys", "armatures", "node_groups", "curves", "lattices", "metaballs",
                        "particles", "textures", "hair_curves", "pointclouds", "volumes")


def animated_ids(context=None):
    """Every datablock (and embedded node tree) with animation data, each once."""
    seen = set()
    for name in ANIMATED_COLLECTIONS:
        for idb in getattr(bpy.data, name):
            for i in (idb, getattr(idb, "node_tree", None)):
                if i is not None and i.animation_data is not None and id(i) not in seen:
                    seen.add(id(i))
                    yield i


def fcurves(idb) -> list:
    """The f-curves of ``idb``'s action: the legacy ``action.fcurves`` (< 5.0), or the channel bag
    of the datablock's slot in every strip of a layered action (5.0+)."""
    ad = idb.animation_data
    if ad is None:
        return []
    return _action_fcurves(ad.action, getattr(ad, "action_slot", None))


def _action_fcurves(act, slot) -> list:
    """The f-curves of action ``act`` for ``slot`` (the datablock's slot in it; unused by the
    legacy API), [] without an action: shared by the active action and the NLA strips."""
    if act is None:
        return []
    if hasattr(act, "fcurves"):  # legacy API (< 5.0)
        return list(act.fcurves)
    out = []
    for layer in act.layers:
        for strip in layer.strips:
            cb = strip.channelbag(slot) if slot is not None else None
            if cb is not None:
                out.extend(cb.fcurves)
    return out


def nla_fcurves(idb) -> list:
    """The f-curves of the actions in ``idb``'s NLA strips (not the active action's): a frame
    change overwrites the properties they animate too (for :class:`..operators.state.Snapshot`).
    Their keys are in strip time, so they are not for key/kink lookups."""
    ad = idb.animation_data
    out = []
    for track in getattr(ad, "nla_tracks", ()) if ad is not None else ():
        if track.mute:           # a muted track writes nothing at a frame change
            continue
        for strip in track.strips:
            out.extend(_action_fcurves(getattr(strip, "action", None),
                                       getattr(strip, "action_slot", None)))
    return out
