"""Path Warp Gradient: Blender extension entry point (DESIGN §9).

Only ``register``/``unregister`` live here; the bpy-side modules are imported inside them so the
package (and its ``core``) can be imported without Blender.
"""


def register():
    from .ui import properties, panel
    from .operators import compute
    properties.register()
    compute.register()
    panel.register()


def unregister():
    from .ui import properties, panel
    from .operators import compute
    panel.unregister()
    compute.unregister()
    properties.unregister()
