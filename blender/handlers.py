"""Application handlers: the display caches follow the file and the undo history (issue 10 §11,
issue 11 §5).

* ``load_pre``: the running job (if any) belongs to the file going away: stop it, so it never
  publishes into the next file.
* ``load_post``: drop the previous file's caches, then rebuild the display of every scene's
  stored results from the images the file kept (or mark them stale) — now, so a script that
  opens a file sees the view images at once.
* ``undo_post`` / ``redo_post``: an undo step restored other results (or none): drop the
  mappings now (the overlay must not draw the undone run) and rebuild them on the main loop
  (:func:`.display.request`), never inside the handler.

Handlers are ``persistent`` (they survive loading files) and found again by name on unregister.
"""
import bpy

from . import display, job, report

NAMES = ("_on_load_pre", "_on_load_post", "_on_undo_post")


def _on_load_pre(*_args):
    job.abandon()


def _on_load_post(*_args):
    display.clear()
    report.clear()
    for scene in bpy.data.scenes:
        try:
            display.restore(scene)
        except Exception as e:          # noqa: BLE001 — a handler must never break file loading
            print(f"Path Warp: could not restore the results of scene '{scene.name}': {e}")


def _on_undo_post(*_args):
    display.clear()
    for scene in bpy.data.scenes:
        display.restore_later(scene)


def _lists():
    h = bpy.app.handlers
    return ((h.load_pre, _on_load_pre), (h.load_post, _on_load_post),
            (h.undo_post, _on_undo_post), (h.redo_post, _on_undo_post))


def register():
    for handlers, fn in _lists():
        fn = bpy.app.handlers.persistent(fn)
        if fn not in handlers:
            handlers.append(fn)


def unregister():
    for handlers, _fn in _lists():
        for fn in list(handlers):
            if getattr(fn, "__name__", "") in NAMES and getattr(fn, "__module__", "") == __name__:
                handlers.remove(fn)
