"""bpy side, top: what the user sees (DESIGN §9, issue 6, issue 11 §3).

:mod:`.properties` (``scene.path_warp``), :mod:`.panel` (the 3D view and Image Editor panels,
reading RNA only), :mod:`.overlay` (the viewport overlay, ``gpu`` only with a window) with its
pure placement maths :mod:`.overlay_math`, and :mod:`.pick_property`.  Everything they share
with ``operators/`` lives in the bottom layer ``blender/``; ``ui`` never imports ``operators``.
The package's ``register`` is the root ``__init__``'s business.
"""
