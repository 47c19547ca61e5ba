"""Path Warp Gradient: Blender extension entry point (DESIGN §9).

Only ``register``/``unregister`` live here.  The bpy side is three layers — ``blender/`` (the
bottom: result store, job runner, handlers), ``operators/`` and ``ui/`` on top of it — and each
module registers what it adds (its classes through ``bpy.utils.register_classes_factory``, plus
its RNA pointers, handlers or draw handler).  The modules are imported inside the functions so
the package (and its ``core``) can be imported without Blender.
"""


def _modules():
    from .blender import handlers, job, preferences
    from .operators import compute, error_report
    from .ui import overlay, panel, pick_property, properties
    # the settings before what reads them; the job last, so that unregistering stops a running
    # job before anything else goes away
    return (preferences, properties, compute, error_report, pick_property, panel, overlay,
            handlers, job)


def register():
    for m in _modules():
        m.register()


def unregister():
    from .blender import display, report
    from .core import workers
    for m in reversed(_modules()):
        m.unregister()
    display.clear()
    report.clear()
    workers.shutdown()          # the core's worker processes end with the add-on (issue 13)
