"""Snapshot and restore of the user's scene: nothing is lost by a computation (issue 3 §4).

Evaluating Blender at other values of ``p`` changes the frame/sub-frame or a property, and a
frame change makes the animation system overwrite every animated property with its f-curve
value — including values the user edited by hand without keying them.  :class:`Snapshot`
records, before anything is touched: frame and sub-frame, the parameter property (exact value,
type preserved), the current value of every f-curve-animated property, the selection and the
active object.  :meth:`Snapshot.restore` puts all of it back (used in a ``finally``: after
success, errors and cancels).  Nothing here pushes an undo step: a run that brings results back
pushes exactly one afterwards (:func:`..blender.job.push_undo`), so Ctrl+Z undoes the run and
keeps the user's previous step.
"""
from __future__ import annotations

from ..blender.animation import animated_ids, fcurves, nla_fcurves


class Snapshot:
    def __init__(self, context, param=None):
        self.context = context
        self.scene = context.scene
        self.view_layer = context.view_layer
        self.frame = (self.scene.frame_current, self.scene.frame_subframe)
        self.camera = self.scene.camera      # a frame change switches it at camera markers
        self.param = param
        self.param_raw = param.raw_value() if (param is not None and param.kind == "PROPERTY") else None
        self.selected = {o.name for o in self.scene.objects if o.select_get(view_layer=self.view_layer)}
        act = self.view_layer.objects.active
        self.active = act.name if act is not None else None
        self.animated = []
        for idb in animated_ids(context):
            seen = set()        # an NLA strip may animate what the active action does: once each
            for fc in fcurves(idb) + nla_fcurves(idb):
                if (fc.data_path, fc.array_index) in seen:
                    continue
                seen.add((fc.data_path, fc.array_index))
                try:
                    v = idb.path_resolve(fc.data_path)
                except (ValueError, AttributeError):
                    continue
                try:
                    val = v[fc.array_index]
                except TypeError:
                    val = v
                if isinstance(val, (int, float, bool)):
                    self.animated.append((idb, fc.data_path, fc.array_index, val))

    def restore(self):
        scene = self.scene
        if self.param_raw is not None:
            self.param.restore(self.param_raw)
        scene.frame_set(int(self.frame[0]), subframe=float(self.frame[1]))
        if scene.camera != self.camera:
            try:
                scene.camera = self.camera
            except ReferenceError:       # the camera was deleted meanwhile
                pass
        for idb, path, index, val in self.animated:
            try:
                owner_path, _, attr = path.rpartition(".")
                v = idb.path_resolve(path)
                if hasattr(v, "__setitem__") and not isinstance(v, (str, bytes)):
                    if v[index] != val:
                        v[index] = val
                elif v != val:
                    if path.endswith('"]'):
                        # a custom property ('["k"]', 'pose.bones["B"]["k"]'): an item of its owner
                        i = path.rfind('["')
                        owner = idb.path_resolve(path[:i]) if i > 0 else idb
                        owner[path[i + 2:-2]] = val
                        continue
                    if path.endswith("]"):
                        continue
                    owner = idb.path_resolve(owner_path) if owner_path else idb
                    setattr(owner, attr, val)
            except (ValueError, AttributeError, TypeError):
                continue
        vl = self.view_layer
        for o in scene.objects:
            want = o.name in self.selected
            if o.select_get(view_layer=vl) != want:
                try:
                    o.select_set(want, view_layer=vl)
                except RuntimeError:
                    pass
        act = scene.objects.get(self.active) if self.active else None
        if vl.objects.active != act:
            vl.objects.active = act
        vl.update()
