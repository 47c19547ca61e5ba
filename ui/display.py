"""Colour-mapped views of the passes: view images and the overlay's data (issue 6 §2-3).

The shown pass (``scene.path_warp.display_pass``) is mapped with the user's colour map and range;
every other pass's view image uses the automatic map and range (so each view image is readable
on its own).  The mapped result of the shown pass is kept in :data:`SHOWN` (per scene) for the
viewport overlay, which turns it into a GPU texture when it draws.
"""
from __future__ import annotations

import bpy

from . import colormaps, images, results

SHOWN = {}     # scene session_uid -> colormaps.Mapped of the shown pass, with .pass_name
VERSION = [0]  # bumped on every change, the overlay rebuilds its texture when it moves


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
    :data:`SHOWN`; returns warnings (non-finite pixels).  Quietly nothing when there are no
    results yet."""
    if scene is None or not hasattr(scene, "path_warp"):
        return []
    s = scene.path_warp
    names = [n for n in results.pass_names(s) if images.has_pixels(n)]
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
    SHOWN.clear()
    VERSION[0] += 1


def restore(scene) -> list:
    """After a file is opened: rebuild the view images and the overlay from the data images the
    file kept (issue 10 §11) and mark the results stale when some did not come back (a missing
    or moved output folder).  Returns the passes whose images are missing."""
    if scene is None or not hasattr(scene, "path_warp"):
        return []
    s = scene.path_warp
    missing = [n for n in results.pass_names(s) if not images.has_pixels(n)]
    results.set_stale(s, missing)
    refresh(scene, all_passes=True)
    return missing
