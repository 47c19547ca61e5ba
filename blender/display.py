"""Colour-mapped views of the passes: view images and the overlay's data (issue 6 §2-3, issue 11 §5).

The shown pass (``scene.path_warp.display_pass``) is mapped with the user's colour map and range;
every other pass's view image uses the automatic map and range (so each view image is readable
on its own).  The mapped result of the shown pass is kept in :data:`SHOWN` (per scene) for the
viewport overlay, which turns it into a GPU texture when it draws.

Display settings change through RNA update callbacks, and an update callback must not create or
remove datablocks (it can run while Blender draws, evaluates drivers or loads an undo step), so
:func:`request` only notes the scene and registers a one-shot ``bpy.app.timers`` timer; the
timer (:func:`flush`) re-maps on the main loop, once for any number of changes in between (a
dragged slider).  A run's publish step calls :func:`refresh` directly: it is an operator.
Background mode has no event loop, so scripts call :func:`flush` themselves after changing
display settings.
"""
from __future__ import annotations

import bpy

from ..core import estimators as core_estimators
from . import colormaps, images, report

SHOWN = {}     # scene session_uid -> colormaps.Mapped of the shown pass, with .pass_name
VERSION = [0]  # bumped on every change, the overlay rebuilds its texture when it moves
_pending = {}  # scene session_uid -> all passes (True) or the shown one (False), for the timer


def default_pass(names) -> str:
    """The pass shown after a compute (and when the stored choice is not among the passes): the
    pass of the estimator with the highest ``shown`` in the core's table, else the first."""
    grads = [e for e in core_estimators.TABLE if e.pass_name in names]
    if grads:
        return max(grads, key=lambda e: e.shown).pass_name
    return names[0] if names else "radiance"


def key(scene):
    return scene.session_uid if scene is not None else None


def map_pass(s, pass_name: str, data, user: bool) -> colormaps.Mapped:
    """Colour-map ``data`` of ``pass_name`` with the user's settings (``user``) or automatically."""
    if not user:
        return colormaps.colorize(pass_name, data, "AUTO")
    vmax = float(s.range_max) if s.range_mode == "MANUAL" else None
    return colormaps.colorize(pass_name, data, s.colormap, vmax=vmax, percentile=float(s.range_percentile))


def refresh(scene, all_passes: bool = False) -> list:
    """Re-map the shown pass (all passes when ``all_passes``) into its view image and
    :data:`SHOWN` now; returns warnings (non-finite pixels).  Quietly nothing when there are no
    results yet.  Creates view images: never call it from an RNA update callback (:func:`request`)."""
    if scene is None or not hasattr(scene, "path_warp"):
        return []
    _pending.pop(key(scene), None)
    s = scene.path_warp
    names = [n for n in report.pass_names(s) if images.has_pixels(n)]
    warnings = []
    shown = s.display_pass if names else None
    prev = getattr(SHOWN.get(key(scene)), "pass_name", None)
    for name in names:
        if not all_passes and name != shown and name != prev:   # prev: back to its automatic map
            continue
        m = map_pass(s, name, images.get_image(name), user=(name == shown))
        images.set_view_image(name, m.rgb)
        if m.n_bad:
            warnings.append(f"view of {name}: {m.n_bad} non-finite pixels drawn magenta")
        if name == shown:
            m.pass_name = name
            SHOWN[key(scene)] = m
    if shown is None:
        SHOWN.pop(key(scene), None)
    VERSION[0] += 1
    tag_redraw()
    return warnings


def request(scene, all_passes: bool = False):
    """A display setting of ``scene`` changed (RNA update callback): re-map on the main loop."""
    if scene is None:
        return
    k = key(scene)
    _pending[k] = _pending.get(k, False) or bool(all_passes)
    if not bpy.app.timers.is_registered(_on_timer):
        bpy.app.timers.register(_on_timer, first_interval=0.0)


def is_pending(scene) -> bool:
    return key(scene) in _pending


def flush() -> list:
    """Carry out every pending :func:`request` now (what the timer does); returns warnings."""
    todo = dict(_pending)
    _pending.clear()
    warnings = []
    for scene in bpy.data.scenes:
        if key(scene) in todo:
            warnings += refresh(scene, all_passes=todo[key(scene)])
    return warnings


def _on_timer():
    try:
        flush()
    except Exception as e:              # noqa: BLE001 — a timer must not raise into Blender's loop
        print(f"Path Warp: could not update the display: {type(e).__name__}: {e}")
    return None                         # one shot


def shown(scene):
    return SHOWN.get(key(scene))


def tag_redraw(types=("VIEW_3D", "IMAGE_EDITOR")):
    wm = getattr(bpy.context, "window_manager", None)
    if wm is None or bpy.app.background:
        return
    for win in wm.windows:
        for area in win.screen.areas:
            if area.type in types:
                area.tag_redraw()


def clear():
    """Forget every mapping and pending request (a file is loaded, the add-on goes away)."""
    SHOWN.clear()
    _pending.clear()
    if bpy.app.timers.is_registered(_on_timer):
        bpy.app.timers.unregister(_on_timer)
    VERSION[0] += 1


def restore(scene) -> list:
    """After a file is opened or an undo step loaded: rebuild the view images and the overlay from
    the data images the file kept (issue 10 §11) and mark the results stale when some did not
    come back (a missing or moved output folder).  Returns the passes whose images are missing."""
    if scene is None or not hasattr(scene, "path_warp"):
        return []
    missing = _mark_stale(scene.path_warp)
    refresh(scene, all_passes=True)
    return missing


def restore_later(scene) -> list:
    """:func:`restore` from a handler that must not create datablocks (``undo_post``): the stale
    marks and the dropped mapping now, the view images on the main loop (:func:`request`)."""
    if scene is None or not hasattr(scene, "path_warp"):
        return []
    SHOWN.pop(key(scene), None)
    missing = _mark_stale(scene.path_warp)
    if report.pass_names(scene.path_warp):
        request(scene, all_passes=True)
    return missing


def _mark_stale(s) -> list:
    missing = [n for n in report.pass_names(s) if not images.has_pixels(n)]
    report.set_stale(s, missing)
    return missing
