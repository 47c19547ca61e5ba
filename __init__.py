"""Path Warp Gradient: Blender extension entry point (DESIGN §9).

Only ``register``/``unregister`` live here; the bpy-side modules are imported inside them so the
package (and its ``core``) can be imported without Blender.
"""


def register():
    from . import ui
    from .operators import compute, error_report
    ui.register()
    compute.register()
    error_report.register()


def unregister():
    from . import ui
    from .operators import compute, error_report
    error_report.unregister()
    compute.unregister()
    ui.unregister()
