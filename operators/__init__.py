"""bpy side, middle: export the scene and H = ∂/∂p, and the two jobs (DESIGN §9, issue 11 §3).

:mod:`.export` (scene → core), :mod:`.parameter` (H, velocities, step checks), :mod:`.state`
(snapshot / restore), :mod:`.output` (the output folder), :mod:`.prepare` (what both jobs do on
the main thread before the worker: check, export, restore), and the jobs themselves —
:mod:`.compute` and :mod:`.error_report`, each one :class:`..blender.job.JobSpec` and its
operator.  Uses the bottom layer ``blender/``; never imports ``ui``.
"""
