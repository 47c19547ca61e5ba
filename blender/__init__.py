"""The bottom bpy layer: what ``operators/`` and ``ui/`` both use (DESIGN §9, issue 11 §3).

Data flows one way — Blender → ``operators/`` (export) → ``core/`` → results → Blender — and the
bpy code sits in three layers:

* ``blender/`` (this package) talks to bpy for both sides and imports neither of them:
  the result store (:mod:`.images` the ``PathWarp <pass>`` datablocks, :mod:`.report` the stored
  report as the panels read it, :mod:`.display` the colour-mapped views, deferred out of RNA
  update callbacks, with :mod:`.colormaps`), the animation helpers (:mod:`.animation`), the job
  runner (:mod:`.job`: one job specification, the worker thread of :mod:`.worker`, the running
  job's state as WindowManager RNA, the modal loop), the add-on preferences
  (:mod:`.preferences`) and the file/undo handlers (:mod:`.handlers`).
* ``operators/`` turns the scene into a core Scene and defines the two jobs (compute, error
  report) as instances of :class:`.job.JobSpec`.
* ``ui/`` draws: settings (``scene.path_warp``), panels (reading RNA only), the overlay.

``colormaps``, ``report`` and ``worker`` import no bpy (``colormaps`` and ``report`` not even
the core, so they import on their own anywhere).  Importing this package imports nothing.
"""
