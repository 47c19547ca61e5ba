"""Blender evaluated as Cycles renders it: the *render* depsgraph (issue 9, DESIGN §2, §8).

The viewport depsgraph (``context.evaluated_depsgraph_get()``) is not what Cycles renders:
objects hidden in the viewport (eye icon, ``hide_viewport``) are missing from it, Subdivision
Surface and Multires evaluate at their viewport levels, modifiers switched off for the viewport
but on for renders are skipped, collections disabled for renders are still in it, particles and
geometry-nodes ``Is Viewport`` switch to their viewport variants.  Blender builds a depsgraph in
render mode only inside its render pipeline, so :func:`evaluate` runs the whole export inside
the ``render`` callback of a tiny :class:`bpy.types.RenderEngine` (it draws nothing), called
once through ``bpy.ops.render.render()``: one depsgraph build for the whole run, then
``RenderEngine.frame_set`` (a frame as p) or ``Depsgraph.update`` (a property as p) per
evaluation, the way Cycles evaluates its motion-blur steps.

Cost (``bench/bench_render_depsgraph.py``, 6 subdivided cubes with a Wave modifier, render
levels, 7 evaluations; this machine, others running): the render call itself 1–6 ms a run
(``tests/test_addon_render_depsgraph.py``), the depsgraph build ~30 ms (one evaluation), then
~10 ms per evaluation — about 1.7× the ~6 ms of re-evaluating the viewport depsgraph with its
settings switched to the render ones (which still misses render-only modifiers, ``Is
Viewport`` nodes, particle and curve render resolutions, and writes to many user settings).
Exactness wins; tens of milliseconds are small next to the core's render.

Side effects of a render call, and what is done about each (all restored in ``finally``, after
success, error or cancel):

* ``scene.render.engine`` is set to this engine and back; the engine class is registered only
  for the call (so it never shows in the Render Engine menu).  Unregistering a render engine
  makes Blender free persistent render data (Render > Performance > Persistent Data) and restart
  viewport renders: the next F12 rebuilds it.
* Compositing and the sequencer are switched off for the call (a File Output node would write
  files, a sequencer strip would replace the scene); every view layer but the active one is
  switched off for rendering (the callback then runs once, for the active view layer, which is
  exported even when it is itself disabled for renders).  Persistent Data is off for the call.
* ``render_init/pre/post/complete/cancel/stats/write`` handlers are detached for the call: this
  is not a render, other add-ons must not react to it.  ``frame_change_*`` and
  ``depsgraph_update_*`` handlers run as they do for any frame change.
* The Render Result image: when there is none, the one the call creates is removed; when there
  is one, the call renders into a slot of its own (named :data:`SLOT_NAME`, created once and
  reused), exactly as when a user switches to an empty slot before F12, and the user's active
  slot is selected again — no render the user made is replaced.
* A render job already running (F12 in progress) refuses the export with a clear error: both
  would share the scene's render.
"""
from __future__ import annotations

import bpy

from .export import ExportError

ENGINE_ID = "PATHWARP_EXPORT"
SLOT_NAME = "Path Warp export"
RENDER_HANDLERS = ("render_init", "render_pre", "render_post", "render_complete", "render_cancel",
                   "render_stats", "render_write")

_CALL = {}      # the pending work of this call (the render callback reads it)


class Evaluation:
    """The render depsgraph inside the callback, and how to move it to another ``p``."""

    def __init__(self, engine, depsgraph):
        self.engine = engine
        self.depsgraph = depsgraph

    def frame_set(self, frame: int, subframe: float):
        """Evaluate the render depsgraph at ``frame + subframe`` (also sets the scene's frame,
        which the caller's snapshot restores)."""
        self.engine.frame_set(int(frame), subframe=float(subframe))

    def update(self):
        """Re-evaluate what was tagged (a property written on original data)."""
        self.depsgraph.update()


class PATHWARP_RE_export(bpy.types.RenderEngine):
    """Internal: gives the exporter Blender's render depsgraph; renders nothing."""

    bl_idname = ENGINE_ID
    bl_label = "Path Warp (export)"
    bl_use_preview = False
    bl_use_postprocess = False

    def render(self, depsgraph):
        call = _CALL.get("work")
        if call is None or depsgraph.view_layer.name != call["view_layer"] or "done" in call:
            return
        call["done"] = True
        try:
            # The pipeline hands the depsgraph over with its build's update flags still set
            # (engines may read what changed); tagging an object then re-evaluating it crashes
            # Blender 5.0.  A frame change to the current frame clears them first (and
            # evaluates nothing new), as engines do before their motion-blur steps.
            scene = depsgraph.scene
            self.frame_set(scene.frame_current, subframe=scene.frame_subframe)
            call["result"] = call["fn"](Evaluation(self, depsgraph))
        except BaseException as e:          # re-raised by evaluate() outside the pipeline
            call["error"] = e


class _Settings:
    """Attribute values changed for the call, restored in reverse order (only if they differ)."""

    def __init__(self):
        self.saved = []

    def set(self, owner, attr, value):
        old = getattr(owner, attr)
        self.saved.append((owner, attr, old))
        if old != value:
            setattr(owner, attr, value)

    def restore(self):
        while self.saved:
            owner, attr, old = self.saved.pop()
            try:
                if getattr(owner, attr) != old:
                    setattr(owner, attr, old)
            except (ReferenceError, AttributeError, TypeError):
                pass


def _render_results():
    return [im for im in bpy.data.images if im.type == "RENDER_RESULT"]


def evaluate(context, fn):
    """``fn(Evaluation)`` run with Blender's render depsgraph of ``context``'s scene and active
    view layer; returns what ``fn`` returns and re-raises what it raises."""
    if bpy.app.is_job_running("RENDER"):
        raise ExportError("a render is in progress: wait for it to finish (or cancel it) before "
                          "computing the gradient")
    scene, view_layer = context.scene, context.view_layer
    settings = _Settings()
    handlers = {}
    had_results = {im.name for im in _render_results()}
    registered = False
    _CALL["work"] = call = {"fn": fn, "view_layer": view_layer.name}
    try:
        bpy.utils.register_class(PATHWARP_RE_export)
        registered = True
        for name in RENDER_HANDLERS:
            lst = getattr(bpy.app.handlers, name)
            handlers[name] = list(lst)
            lst.clear()
        r = scene.render
        settings.set(r, "engine", ENGINE_ID)
        settings.set(r, "use_compositing", False)
        settings.set(r, "use_sequencer", False)
        settings.set(r, "use_persistent_data", False)
        for vl in scene.view_layers:
            settings.set(vl, "use", vl == view_layer)
        for im in _render_results():
            slots = im.render_slots
            settings.set(slots, "active_index", slots.active_index)
            idx = next((i for i, sl in enumerate(slots) if sl.name == SLOT_NAME), None)
            if idx is None:
                slots.new(name=SLOT_NAME)
                idx = len(slots) - 1
            slots.active_index = idx
        try:
            bpy.ops.render.render()
        except RuntimeError as e:        # the pipeline refused before our callback ran
            if "error" not in call:
                raise ExportError(f"Blender could not set up the render of scene '{scene.name}': "
                                  f"{str(e).strip()}") from None
    finally:
        settings.restore()
        for name, lst in handlers.items():
            cur = getattr(bpy.app.handlers, name)
            extra = [h for h in cur if h not in lst]
            cur.clear()
            cur.extend(lst + extra)
        for im in _render_results():
            if im.name not in had_results:
                bpy.data.images.remove(im)
        if registered:
            bpy.utils.unregister_class(PATHWARP_RE_export)
        _CALL.pop("work", None)
    if "error" in call:
        raise call["error"]
    if "done" not in call:
        raise ExportError(f"Blender did not evaluate the render depsgraph of view layer "
                          f"'{view_layer.name}' (scene '{scene.name}'); nothing was exported")
    return call.get("result")
