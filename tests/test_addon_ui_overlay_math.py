"""Overlay placement (issue 6 §2): the camera frame in region pixels, by pure functions, on
known views (no window, no GPU)."""
import numpy as np
import pytest

from ui import overlay_math as om

W, H = 800, 600


def perspective_matrix(fov_x, aspect, near=0.1, far=100.0):
    """OpenGL-style projection (camera looking down −Z) with horizontal field of view ``fov_x``
    and ``aspect`` = width / height: known views to place the frame in."""
    sx = 1.0 / np.tan(fov_x / 2.0)
    sy = sx * aspect
    return np.array([[sx, 0, 0, 0],
                     [0, sy, 0, 0],
                     [0, 0, (far + near) / (near - far), 2 * far * near / (near - far)],
                     [0, 0, -1, 0]], dtype=np.float64)


def frame_local(t, aspect, d=1.0):
    """Blender's ``view_frame`` order: top-right, bottom-right, bottom-left, top-left (z = -d)."""
    hx, hy = t * d, t * d / aspect
    return np.array([[hx, hy, -d], [hx, -hy, -d], [-hx, -hy, -d], [-hx, hy, -d]])


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def view_of(matrix_world, P):
    return P @ np.linalg.inv(matrix_world)


def test_project_matches_formula_and_behind():
    I4 = np.eye(4)
    px = om.project_to_region(np.array([[0, 0, 0], [1, 1, 0], [-1, -1, 0.5]]), I4, W, H)
    np.testing.assert_allclose(px, [[W / 2, H / 2], [W, H], [0, 0]])
    P = perspective_matrix(np.radians(60), W / H)
    behind = om.project_to_region(np.array([[0, 0, 1.0]]), P, W, H)      # +z is behind a -Z camera
    assert np.all(np.isnan(behind))


@pytest.mark.parametrize("move", ["identity", "translated", "rotated"])
def test_frame_fills_region_when_view_is_the_camera(move):
    fov = np.radians(50)
    t = np.tan(fov / 2)
    M = np.eye(4)
    if move == "translated":
        M[:3, 3] = (1.0, -2.0, 3.0)
    elif move == "rotated":
        M[:3, :3] = rot_y(0.7)
        M[:3, 3] = (0.5, 0.0, -4.0)
    P = view_of(M, perspective_matrix(fov, W / H))
    quad = om.camera_frame_in_region(frame_local(t, W / H, d=2.5), M, P, W, H)
    assert quad is not None
    pos, uv = quad
    np.testing.assert_allclose(pos, [[0, 0], [W, 0], [W, H], [0, H]], atol=1e-9)
    np.testing.assert_allclose(uv, [[0, 0], [1, 0], [1, 1], [0, 1]])


def test_frame_in_a_wider_view_is_centred_and_scaled():
    # the viewport sees twice the camera's tan(half-angle): the frame is the middle half
    t = 0.4
    P = perspective_matrix(2 * np.arctan(2 * t), W / H)
    pos, _ = om.camera_frame_in_region(frame_local(t, W / H), np.eye(4), P, W, H)
    np.testing.assert_allclose(pos, [[W / 4, H / 4], [3 * W / 4, H / 4], [3 * W / 4, 3 * H / 4],
                                     [W / 4, 3 * H / 4]], atol=1e-9)
    # a render aspect different from the region's: frame is narrower than the region
    pos, _ = om.camera_frame_in_region(frame_local(t, 1.0), np.eye(4), P, W, H)
    assert pos[2, 1] - pos[1, 1] == pytest.approx(0.5 * H * (W / H))     # tan(y) = t, view tan(y) = 2t/aspect


def test_frame_quad_rejects_offscreen_and_orders_any_input():
    L = frame_local(0.5, 1.0)
    R = np.array([[10, 10], [10, 0], [0, 0], [0, 10]], float)     # matches L's order
    perm = [2, 0, 3, 1]
    pos, uv = om.frame_quad(L[perm], R[perm])
    np.testing.assert_allclose(pos, [[0, 0], [10, 0], [10, 10], [0, 10]])
    R2 = R.copy()
    R2[0] = np.nan                                                   # a corner behind the view
    assert om.frame_quad(L, R2) is None


def test_colorbar_stays_inside_the_region():
    pos = np.array([[100, 200], [700, 200], [700, 500], [100, 500]], float)
    x0, y0, x1, y1 = om.colorbar_rect(pos, W, H)
    assert (x0, x1) == (100, 700) and y1 == 200 - 8 and y1 - y0 == 12
    full = np.array([[-50, 0], [900, 0], [900, H], [-50, H]], float)  # frame larger than region
    x0, y0, x1, y1 = om.colorbar_rect(full, W, H)
    assert x0 >= 0 and x1 <= W and y0 >= 8 and y1 <= H
