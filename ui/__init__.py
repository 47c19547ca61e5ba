"""bpy side: settings, preferences, panels, viewport overlay, colour maps, image datablocks
(DESIGN §9, issue 6).

:func:`register` / :func:`unregister` install and remove everything this package adds to
Blender: classes, ``Scene.path_warp``, the overlay draw handler (only with a window) and a
``load_post`` handler that drops the display caches of the previous file and rebuilds the
display of the results the opened file kept (or marks them stale).  ``colormaps``,
``overlay_math`` and ``results`` import no bpy and can be used anywhere.
"""


def _modules():
    from . import overlay, panel, pick_property, preferences, properties
    return (properties, preferences, pick_property, panel, overlay)


def _on_load_post(*_args):
    """A file was opened: drop the previous file's caches, then rebuild the display of every
    scene's stored results from the images the file kept (or mark them stale)."""
    import bpy
    from . import display, results
    display.clear()
    results.clear()
    for scene in bpy.data.scenes:
        try:
            display.restore(scene)
        except Exception as e:          # noqa: BLE001 — a handler must never break file loading
            print(f"Path Warp: could not restore the results of scene '{scene.name}': {e}")


def register():
    import bpy
    for m in _modules():
        m.register()
    fn = bpy.app.handlers.persistent(_on_load_post)
    if fn not in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.append(fn)


def unregister():
    import bpy
    for fn in list(bpy.app.handlers.load_post):
        if getattr(fn, "__name__", "") == "_on_load_post" and \
                getattr(fn, "__module__", "") == __name__:
            bpy.app.handlers.load_post.remove(fn)
    from . import display, results
    display.clear()
    results.clear()
    for m in reversed(_modules()):
        m.unregister()
