"""bpy side: settings, preferences, panels, viewport overlay, colour maps, image datablocks
(DESIGN §9, issue 6).

:func:`register` / :func:`unregister` install and remove everything this package adds to
Blender: classes, ``Scene.path_warp``, the overlay draw handler (only with a window) and a
``load_post`` handler that drops the display caches of the previous file.  ``colormaps``,
``overlay_math`` and ``results`` import no bpy and can be used anywhere.
"""


def _modules():
    from . import overlay, panel, pick_property, preferences, properties
    return (properties, preferences, pick_property, panel, overlay)


def _on_load_post(*_args):
    from . import display, results
    display.clear()
    results.clear()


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
