"""Viewport overlay: the shown pass drawn over the camera frame in camera view (issue 6 §2).

One ``SpaceView3D`` ``POST_PIXEL`` draw handler, added at register time — only when Blender has
a window (``not bpy.app.background``); ``gpu`` is imported inside the guarded functions, so
background mode never touches it.  Each draw:

1. returns unless the scene's ``show_overlay`` is on, the region looks through the scene camera
   (``view_perspective == 'CAMERA'``) and a pass has been mapped (:data:`.display.SHOWN`);
2. projects ``camera.data.view_frame(scene)`` corners (× ``matrix_world``) to region pixels with
   ``location_3d_to_region_2d`` and orders them with the pure :func:`.overlay_math.frame_quad`;
3. draws the colour-mapped RGBA (display values, alpha = opacity) as a float texture with the
   ``IMAGE`` shader (no colour transform: the values are already what the screen should show),
   then the colour bar and its range labels under the frame.

The texture is rebuilt only when :data:`.display.VERSION` or the opacity changes.
"""
from __future__ import annotations

import bpy
import numpy as np

from . import colormaps, display, overlay_math

_state = {"handle": None, "key": None, "tex": None, "bar": None, "size": None}


def is_active() -> bool:
    return _state["handle"] is not None


def register():
    if bpy.app.background or _state["handle"] is not None:
        return
    _state["handle"] = bpy.types.SpaceView3D.draw_handler_add(_draw, (), "WINDOW", "POST_PIXEL")


def unregister():
    h = _state["handle"]
    if h is not None:
        bpy.types.SpaceView3D.draw_handler_remove(h, "WINDOW")
    _state.update(handle=None, key=None, tex=None, bar=None, size=None)


def sync(on: bool):
    """The switch changed: nothing to add or remove (the draw checks the switch), just redraw."""
    display.tag_redraw(("VIEW_3D",))


def _buffer(gpu, a):
    """float32 array → ``gpu.types.Buffer`` (buffer protocol; a list as the slow fallback)."""
    a = np.ascontiguousarray(a, dtype=np.float32).ravel()
    try:
        return gpu.types.Buffer("FLOAT", a.size, a)
    except (TypeError, ValueError):
        return gpu.types.Buffer("FLOAT", a.size, a.tolist())


def _textures(m, opacity):
    import gpu
    key = (display.VERSION[0], id(m), round(float(opacity), 4))
    if _state["key"] != key:
        rgba = colormaps.rgba(m.rgb[::-1], opacity)           # GPU rows: bottom first
        H, W = rgba.shape[:2]
        buf = _buffer(gpu, rgba)
        _state["tex"] = gpu.types.GPUTexture((W, H), format="RGBA32F", data=buf)
        bar = colormaps.rgba(colormaps.colorbar(m.mode, 256)[None, :, :], 1.0)
        bbuf = _buffer(gpu, bar)
        _state["bar"] = gpu.types.GPUTexture((256, 1), format="RGBA32F", data=bbuf)
        _state["key"], _state["size"] = key, (W, H)
    return _state["tex"], _state["bar"]


def _quad(shader, tex, positions, uvs):
    from gpu_extras.batch import batch_for_shader
    batch = batch_for_shader(shader, "TRIS", {"pos": [tuple(p) for p in positions],
                                              "texCoord": [tuple(u) for u in uvs]},
                             indices=((0, 1, 2), (0, 2, 3)))
    shader.bind()
    shader.uniform_sampler("image", tex)
    batch.draw(shader)


def _draw():
    ctx = bpy.context
    scene = ctx.scene
    s = getattr(scene, "path_warp", None)
    if s is None or not s.show_overlay:
        return
    rv3d, region = ctx.region_data, ctx.region
    cam = scene.camera
    if rv3d is None or region is None or cam is None or rv3d.view_perspective != "CAMERA":
        return
    m = display.shown(scene)
    if m is None:
        return
    import blf
    import gpu
    from bpy_extras.view3d_utils import location_3d_to_region_2d
    local = [tuple(v) for v in cam.data.view_frame(scene=scene)]
    mw = cam.matrix_world
    pts = []
    for v in cam.data.view_frame(scene=scene):
        p = location_3d_to_region_2d(region, rv3d, mw @ v)
        pts.append((np.nan, np.nan) if p is None else (p.x, p.y))
    quad = overlay_math.frame_quad(local, pts)
    if quad is None:
        return
    positions, uvs = quad
    tex, bar = _textures(m, s.overlay_opacity)
    shader = gpu.shader.from_builtin("IMAGE")
    gpu.state.blend_set("ALPHA")
    try:
        _quad(shader, tex, positions, uvs)
        if s.show_colorbar:
            x0, y0, x1, y1 = overlay_math.colorbar_rect(positions, region.width, region.height)
            _quad(shader, bar, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)],
                  [(0, 0), (1, 0), (1, 1), (0, 1)])
            lo, hi = colormaps.format_range(m)
            font = 0
            blf.size(font, 11)
            blf.color(font, 1.0, 1.0, 1.0, 1.0)
            ty = y0 - 14
            blf.position(font, x0, ty, 0)
            blf.draw(font, lo)
            w, _ = blf.dimensions(font, hi)
            blf.position(font, x1 - w, ty, 0)
            blf.draw(font, hi)
            title = f"{m.pass_name} · {m.mode.lower()} · {m.label}"
            w, _ = blf.dimensions(font, title)
            blf.position(font, (x0 + x1 - w) / 2, ty, 0)
            blf.draw(font, title)
    finally:
        gpu.state.blend_set("NONE")
