"""Viewport overlay: the shown pass drawn over the camera frame in camera view (issue 6 §2).

One ``SpaceView3D`` ``POST_PIXEL`` draw handler, added at register time — only when Blender has
a window (``not bpy.app.background``); ``gpu`` is imported only by the handler, so background
mode never touches it.  Each :func:`draw`:

1. returns unless the scene's ``show_overlay`` is on, the region looks through the scene camera
   (``view_perspective == 'CAMERA'``) and a pass has been mapped (:func:`..blender.display.shown`);
2. places the camera frame (``camera.data.view_frame(scene)`` corners × ``matrix_world``,
   through ``rv3d.perspective_matrix``) in region pixels with
   :func:`.overlay_math.camera_frame_in_region`, the function the tests check against
   ``location_3d_to_region_2d``;
3. draws the colour-mapped RGBA (display values, alpha = opacity) as a float texture with the
   ``IMAGE`` shader (no colour transform: the values are already what the screen should show),
   then, when the region can hold it, the colour bar and its range labels under the frame.

:func:`draw` takes the ``gpu`` and ``blf`` modules and ``batch_for_shader`` as arguments: the
handler passes Blender's, ``tests/ui_harness.py`` passes recorders that check every call against
those modules' own signatures.  The texture is rebuilt only when :data:`..blender.display.VERSION`
or the opacity changes.
"""
from __future__ import annotations

import bpy
import numpy as np

from ..blender import colormaps, display
from . import overlay_math

_state = {"handle": None, "key": None, "tex": None, "bar": None}


def is_active() -> bool:
    return _state["handle"] is not None


def register():
    if bpy.app.background or _state["handle"] is not None:
        return
    _state["handle"] = bpy.types.SpaceView3D.draw_handler_add(_draw_handler, (), "WINDOW", "POST_PIXEL")


def unregister():
    h = _state["handle"]
    if h is not None:
        bpy.types.SpaceView3D.draw_handler_remove(h, "WINDOW")
    _state.update(handle=None, key=None, tex=None, bar=None)


def _buffer(gpu, a):
    """float32 array → ``gpu.types.Buffer`` (buffer protocol; a list as the slow fallback)."""
    a = np.ascontiguousarray(a, dtype=np.float32).ravel()
    try:
        return gpu.types.Buffer("FLOAT", a.size, a)
    except (TypeError, ValueError):
        return gpu.types.Buffer("FLOAT", a.size, a.tolist())


def _textures(gpu, m, opacity):
    key = (display.VERSION[0], id(m), round(float(opacity), 4), id(gpu))
    if _state["key"] != key:
        rgba = colormaps.rgba(m.rgb[::-1], opacity)           # GPU rows: bottom first
        H, W = rgba.shape[:2]
        _state["tex"] = gpu.types.GPUTexture((W, H), format="RGBA32F", data=_buffer(gpu, rgba))
        bar = colormaps.rgba(colormaps.colorbar(m.mode, 256)[None, :, :], 1.0)
        _state["bar"] = gpu.types.GPUTexture((256, 1), format="RGBA32F", data=_buffer(gpu, bar))
        _state["key"] = key
    return _state["tex"], _state["bar"]


def _quad(batch_for_shader, shader, tex, positions, uvs):
    batch = batch_for_shader(shader, "TRIS", {"pos": [tuple(map(float, p)) for p in positions],
                                              "texCoord": [tuple(map(float, u)) for u in uvs]},
                             indices=((0, 1, 2), (0, 2, 3)))
    shader.bind()
    shader.uniform_sampler("image", tex)
    batch.draw(shader)


def frame_in_region(context):
    """The overlay quad ``(positions, uvs)`` of the scene camera's frame in ``context.region``,
    or ``None`` when nothing is to be drawn (overlay off, not in camera view, nothing mapped,
    a corner off screen)."""
    scene = context.scene
    s = getattr(scene, "path_warp", None)
    if s is None or not s.show_overlay:
        return None
    rv3d, region = context.region_data, context.region
    cam = scene.camera
    if rv3d is None or region is None or cam is None or rv3d.view_perspective != "CAMERA":
        return None
    if display.shown(scene) is None:
        return None
    local = np.array([tuple(v) for v in cam.data.view_frame(scene=scene)])
    return overlay_math.camera_frame_in_region(local, np.array(cam.matrix_world),
                                               np.array(rv3d.perspective_matrix),
                                               region.width, region.height)


def draw(context, gpu, blf, batch_for_shader) -> bool:
    """One draw of the overlay into ``context.region``; True when something was drawn."""
    quad = frame_in_region(context)
    if quad is None:
        return False
    scene, region = context.scene, context.region
    s, m = scene.path_warp, display.shown(scene)
    positions, uvs = quad
    tex, bar = _textures(gpu, m, s.overlay_opacity)
    shader = gpu.shader.from_builtin("IMAGE")
    gpu.state.blend_set("ALPHA")
    try:
        _quad(batch_for_shader, shader, tex, positions, uvs)
        rect = overlay_math.colorbar_rect(positions, region.width, region.height) if s.show_colorbar else None
        if rect is not None:
            x0, y0, x1, y1 = rect
            _quad(batch_for_shader, shader, bar, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)],
                  [(0, 0), (1, 0), (1, 1), (0, 1)])
            lo, hi = colormaps.format_range(m)
            font = 0
            blf.size(font, 11.0)
            blf.color(font, 1.0, 1.0, 1.0, 1.0)
            ty = y0 - 14.0
            blf.position(font, x0, ty, 0.0)
            blf.draw(font, lo)
            w, _ = blf.dimensions(font, hi)
            blf.position(font, x1 - w, ty, 0.0)
            blf.draw(font, hi)
            title = f"{m.pass_name} · {m.mode.lower()} · {m.label}"
            w, _ = blf.dimensions(font, title)
            blf.position(font, (x0 + x1 - w) / 2, ty, 0.0)
            blf.draw(font, title)
    finally:
        gpu.state.blend_set("NONE")
    return True


def _draw_handler():
    import blf
    import gpu
    from gpu_extras.batch import batch_for_shader
    draw(bpy.context, gpu, blf, batch_for_shader)
