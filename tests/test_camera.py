"""Camera: Blender's view plane for every sensor fit, shift and pixel aspect (core/camera.py)."""
import numpy as np
import pytest

from core.camera import PinholeCamera
from core.scene import Camera


def cam(**kw):
    kw.setdefault("matrix_world", np.eye(4))
    return PinholeCamera(Camera(**kw))


def project_cam_point(c, q):
    """Project a camera-space point (camera at the origin, identity rotation)."""
    s, z = c.project(np.asarray([q], float))
    return s[0]


def test_horizontal_fit_hand_computed():
    c = cam(lens=50, sensor_width=36, resolution_x=64, resolution_y=48)  # AUTO -> horizontal
    f = 50 * 64 / 36                      # px per unit tangent
    assert c.fx == pytest.approx(f) and c.fy == pytest.approx(f)
    s = project_cam_point(c, [0.3, 0.2, -2.0])
    assert s == pytest.approx([32 + f * 0.15, 24 - f * 0.1])


def test_auto_fit_tall_image_uses_sensor_width_vertically():
    # Blender: AUTO picks the larger dimension, but the sensor size stays sensor_width.
    c = cam(lens=35, sensor_width=36, sensor_height=24, resolution_x=40, resolution_y=80)
    assert c.fy == pytest.approx(35 * 80 / 36)
    assert c.fx == pytest.approx(35 * 80 / 36)


def test_vertical_fit_uses_sensor_height():
    c = cam(lens=50, sensor_width=36, sensor_height=24, sensor_fit="VERTICAL",
            resolution_x=64, resolution_y=48)
    assert c.fy == pytest.approx(50 * 48 / 24)
    s = project_cam_point(c, [0.0, 0.24, -1.0])    # top edge of a 24 mm sensor at 50 mm: 0.24
    assert s[1] == pytest.approx(0.0)


def test_horizontal_fit_on_tall_image():
    c = cam(lens=50, sensor_width=36, sensor_fit="HORIZONTAL", resolution_x=40, resolution_y=80)
    s = project_cam_point(c, [0.36, 0.0, -1.0])   # right edge: half-width 18 mm / 50 mm
    assert s == pytest.approx([40.0, 40.0])


def test_shift_moves_the_view_by_shift_times_the_larger_dimension():
    c = cam(lens=50, sensor_width=36, resolution_x=64, resolution_y=48, shift_x=0.25, shift_y=-0.1)
    s = project_cam_point(c, [0.0, 0.0, -1.0])
    assert s == pytest.approx([32 - 0.25 * 64, 24 - 0.1 * 64])


def test_non_square_pixels():
    # pixel aspect 2:1 -> each pixel is twice as wide as tall; x spans the sensor width
    c = cam(lens=50, sensor_width=36, resolution_x=64, resolution_y=48, pixel_aspect_x=2, pixel_aspect_y=1)
    f = 50 * 64 / 36
    assert c.fx == pytest.approx(f) and c.fy == pytest.approx(2 * f)
    # AUTO: 2*64 >= 48 -> horizontal; with aspect 1:3 the fit flips to vertical
    c2 = cam(lens=50, sensor_width=36, resolution_x=64, resolution_y=48, pixel_aspect_x=1, pixel_aspect_y=3)
    assert c2.fy == pytest.approx(50 * 48 / 36) and c2.fx == pytest.approx(3 * 50 * 48 / 36)


@pytest.mark.parametrize("fit", ["AUTO", "HORIZONTAL", "VERTICAL"])
def test_round_trip(fit, rng):
    m = np.eye(4)
    a = 0.4
    m[:3, :3] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
    m[:3, :3] *= 2.5                                  # object scale is ignored, as in Cycles
    m[:3, 3] = [1, -2, 3]
    c = cam(matrix_world=m, sensor_fit=fit, shift_x=0.1, shift_y=0.05, pixel_aspect_x=1.3,
            resolution_x=50, resolution_y=30)
    s = rng.uniform([-1, -1], [51, 31], size=(200, 2))
    d = c.ray_directions(s)
    X = c.C + rng.uniform(0.5, 20, size=(200, 1)) * d
    s2, z = c.project(X)
    assert np.all(z > 0)
    np.testing.assert_allclose(s2, s, atol=1e-9)


def test_image_velocity_matches_finite_differences(rng):
    m = np.eye(4); m[:3, 3] = [0.2, 0.1, 5]
    dm = np.zeros((4, 4)); dm[:3, 3] = [0.3, -0.2, 0.1]
    w = 0.2   # camera spinning about its y axis
    dm[:3, :3] = np.array([[0, 0, w], [0, 0, 0], [-w, 0, 0]])
    cam0 = Camera(matrix_world=m, d_matrix_world=dm, d_lens=2.0, resolution_x=40, resolution_y=30)
    X = rng.uniform(-1, 1, size=(50, 3)); V = rng.normal(size=(50, 3))
    u = PinholeCamera(cam0).image_velocity(X, V)

    def proj(h):
        mh = m.copy()
        ang = w * h
        mh[:3, :3] = [[np.cos(ang), 0, np.sin(ang)], [0, 1, 0], [-np.sin(ang), 0, np.cos(ang)]]
        mh[:3, 3] = m[:3, 3] + h * dm[:3, 3]
        c = PinholeCamera(Camera(matrix_world=mh, lens=50 + 2.0 * h, resolution_x=40, resolution_y=30))
        return c.project(X + h * V)[0]

    h = 1e-5
    fd = (proj(h) - proj(-h)) / (2 * h)
    np.testing.assert_allclose(u, fd, rtol=1e-5, atol=1e-5)


def test_dpi_dA_matches_projected_area(rng):
    """|dπ/dA| equals the image area of a tiny triangle over its surface area."""
    c = cam(lens=35, resolution_x=64, resolution_y=48, shift_x=0.1, pixel_aspect_y=1.5)
    x0 = np.array([0.4, -0.3, -3.0])
    n = np.array([0.3, 0.5, 0.8]); n /= np.linalg.norm(n)
    t1 = np.cross(n, [1, 0, 0]); t1 /= np.linalg.norm(t1); t2 = np.cross(n, t1)
    eps = 1e-5
    tri = np.array([x0, x0 + eps * t1, x0 + eps * t2])
    s, _ = c.project(tri)
    e1, e2 = s[1] - s[0], s[2] - s[0]
    img_area = 0.5 * abs(e1[0] * e2[1] - e1[1] * e2[0])
    surf_area = 0.5 * eps * eps
    assert c.dpi_dA(x0[None], n[None])[0] == pytest.approx(img_area / surf_area, rel=1e-4)
