"""Where the overlay goes: camera frame → region pixels, as pure numpy (issue 6 §2).

No bpy, no window: the draw callback (:func:`.overlay.draw`) feeds :func:`camera_frame_in_region`
the numbers it reads from Blender (``camera.data.view_frame(scene=scene)`` corners,
``matrix_world``, ``rv3d.perspective_matrix``, region size), and the tests call the same
function — on known views, and against ``bpy_extras.view3d_utils.location_3d_to_region_2d``
on a real camera (``tests/test_addon_ui.py``).

Conventions: region pixels have the origin at the bottom-left of the region, x right, y up (as
``bpy_extras.view3d_utils.location_3d_to_region_2d`` and ``POST_PIXEL`` drawing).  The image is
uploaded bottom row first (Blender/GPU order), so texture coordinate (0, 0) is the bottom-left
pixel of the rendered image.
"""
from __future__ import annotations

import numpy as np


def to_world(local_corners, matrix_world):
    """(4, 3) camera-local frame corners → world, with the 4×4 ``matrix_world``."""
    P = np.asarray(local_corners, dtype=np.float64)
    M = np.asarray(matrix_world, dtype=np.float64)
    return P @ M[:3, :3].T + M[:3, 3]


def project_to_region(points_world, perspective_matrix, width, height):
    """``location_3d_to_region_2d`` for many points at once: (N, 3) → (N, 2) region pixels, NaN
    rows for points behind a perspective view (w ≤ 0, where Blender's returns ``None``)."""
    P = np.asarray(points_world, dtype=np.float64)
    M = np.asarray(perspective_matrix, dtype=np.float64)
    h = np.column_stack([P, np.ones(len(P))]) @ M.T
    w = h[:, 3]
    out = np.full((len(P), 2), np.nan)
    ok = w > 0
    out[ok, 0] = width / 2.0 * (1.0 + h[ok, 0] / w[ok])
    out[ok, 1] = height / 2.0 * (1.0 + h[ok, 1] / w[ok])
    return out


def frame_quad(local_corners, region_corners):
    """Order the camera frame as a textured quad.

    ``local_corners`` (4, 3) are the camera-local corners from ``view_frame`` (any order: Blender
    gives top-right, bottom-right, bottom-left, top-left); ``region_corners`` (4, 2) the same
    corners in region pixels.  Returns ``(positions (4, 2), uvs (4, 2))`` in the order
    bottom-left, bottom-right, top-right, top-left (a ``TRI_FAN``), or ``None`` when a corner is
    not on screen (behind the view, non-finite)."""
    L = np.asarray(local_corners, dtype=np.float64)[:, :2]
    R = np.asarray(region_corners, dtype=np.float64)
    if R.shape != (4, 2) or not np.all(np.isfinite(R)):
        return None
    cx, cy = L[:, 0].mean(), L[:, 1].mean()
    right = L[:, 0] > cx
    top = L[:, 1] > cy
    order = []
    for want_right, want_top in ((False, False), (True, False), (True, True), (False, True)):
        idx = np.flatnonzero((right == want_right) & (top == want_top))
        if len(idx) != 1:
            return None                    # degenerate frame
        order.append(idx[0])
    uvs = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    return R[order], uvs


def camera_frame_in_region(local_corners, matrix_world, perspective_matrix, width, height):
    """Everything at once: the overlay quad ``(positions, uvs)`` or ``None``."""
    world = to_world(local_corners, matrix_world)
    return frame_quad(local_corners, project_to_region(world, perspective_matrix, width, height))


#: the narrowest colour bar drawn (px); a frame narrower than this gets a bar as wide as the region
MIN_BAR_WIDTH = 32.0


def colorbar_rect(quad_positions, region_width, region_height, bar_height=12.0, margin=8.0,
                  label_space=18.0):
    """Colour bar rectangle ``(x0, y0, x1, y1)`` in region pixels, or ``None`` when the region
    cannot hold a bar and its labels.

    Under the camera frame, as wide as the frame (clipped to the region minus margins; a frame
    narrower than :data:`MIN_BAR_WIDTH` gets the region's width), kept inside the region with
    room for the labels under it.  Always ``margin ≤ x0 < x1 ≤ W − margin`` and
    ``margin + label_space ≤ y0 < y1 ≤ H − margin`` with ``y1 − y0 = bar_height``."""
    W, H = float(region_width), float(region_height)
    if W < 2 * margin + MIN_BAR_WIDTH or H < 2 * margin + label_space + bar_height:
        return None
    P = np.asarray(quad_positions, dtype=np.float64)
    lo_x, hi_x = margin, W - margin
    x0 = min(max(float(P[:, 0].min()), lo_x), hi_x)
    x1 = min(max(float(P[:, 0].max()), lo_x), hi_x)
    if x1 - x0 < MIN_BAR_WIDTH:
        x0, x1 = lo_x, hi_x
    lo_y, hi_y = margin + label_space, H - margin
    y0 = min(max(float(P[:, 1].min()) - margin - bar_height, lo_y), hi_y - bar_height)
    return x0, y0, x1, y0 + bar_height
