"""Path Warp Gradient: Blender extension entry point (DESIGN §9).

Only ``register``/``unregister`` live here; the bpy-side modules are imported inside them so the
package (and its ``core``) can be imported without Blender.
"""


def register():
    from . import ui
    from .operators import compute
    ui.register()
    compute.register()


def unregister():
    from . import ui
    from .operators import compute
    compute.unregister()
    ui.unregister()
