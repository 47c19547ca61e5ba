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


@pytest.mark.parametrize("fit, aspect", [("AUTO", (1.0, 1.0)), ("VERTICAL", (1.0, 2.0))])
def test_a_moving_shift_moves_the_image_as_finite_differences_say(rng, fit, aspect):
    """The shift as ``p`` moves the principal point: ``image_velocity`` and ``project_dual``
    (every image-space derivative) equal finite differences of the projection (both fits,
    non-square pixels); the camera then "turns": what is seen past the geometry moves too."""
    m = np.eye(4)
    m[:3, 3] = [0.2, 0.1, 5]
    kw = dict(matrix_world=m, resolution_x=40, resolution_y=30, sensor_fit=fit,
              pixel_aspect_x=aspect[0], pixel_aspect_y=aspect[1], shift_x=0.1, shift_y=-0.05)
    c0 = PinholeCamera(Camera(d_shift_x=0.3, d_shift_y=-0.7, **kw))
    X = rng.uniform(-1, 1, size=(50, 3))
    V = rng.normal(size=(50, 3))
    h = 1e-6

    def proj(p):
        k = dict(kw, shift_x=kw["shift_x"] + 0.3 * p, shift_y=kw["shift_y"] - 0.7 * p)
        return PinholeCamera(Camera(**k)).project(X + p * V)[0]

    fd = (proj(h) - proj(-h)) / (2 * h)
    np.testing.assert_allclose(c0.image_velocity(X, V), fd, rtol=1e-6, atol=1e-6)
    from core.dual import Dual
    sx, sy = c0.project_dual(Dual(X, V[None]), np.array([1.0]))
    np.testing.assert_allclose(np.column_stack([sx.d[0], sy.d[0]]), fd, rtol=1e-6, atol=1e-6)
    assert c0.turns and not PinholeCamera(Camera(**kw)).turns


def test_a_moving_shift_in_every_estimator():
    """A black square over an emitter, only the camera's shift moving: grad_total (interior,
    the background moving with the shift, and the silhouettes) and grad_warp against the core's
    own finite difference at 1024 spp (relative RMSE; fd is good to ~3 % there), against
    ``grad_total`` 100 % off with the shift held constant."""
    from core.analytic import moving_square
    from core.pipeline import compute
    from core.scene import FDStates
    import copy
    import dataclasses
    a = moving_square("occluder", 32, 24)
    base = a.at(a.p0)
    base.meshes[0].velocity = np.zeros_like(base.meshes[0].velocity)

    def at(p):
        s = copy.copy(base)
        s.camera = dataclasses.replace(base.camera, shift_x=0.02 + 0.3 * p, d_shift_x=0.3,
                                       shift_y=0.01 - 0.2 * p, d_shift_y=-0.2)
        return s
    h = 0.01
    sc = at(0.0)
    sc.fd_states = FDStates(h, at(-h), at(h))
    r = compute(sc, estimators=("TOTAL", "WARP"), spp=256, seed=2)
    fd = compute(sc, estimators=("FD",), spp=1024, seed=4).passes["grad_fd"]
    rel = lambda g: float(np.sqrt(np.mean((g - fd) ** 2) / np.mean(fd ** 2)))
    assert np.abs(fd).max() > 0
    print(f"\nshift moving: grad_total {rel(r.passes['grad_total']):.3f}, grad_warp {rel(r.passes['grad_warp']):.3f} off fd")
    assert rel(r.passes["grad_total"]) < 0.1 and rel(r.passes["grad_warp"]) < 0.1


def test_a_moving_shift_survives_the_scene_file(tmp_path):
    """``Camera.d_shift_x/y`` are stored (scene file version 6, only when non-zero: a scene without
    them keeps its older version)."""
    from core.analytic import moving_square
    from core.scenefile import file_version, load_scene, save_scene
    import dataclasses
    sc = moving_square("occluder", 8, 6).scene()
    v0 = file_version(sc)
    sc.camera = dataclasses.replace(sc.camera, d_shift_x=0.25, d_shift_y=-0.5)
    assert v0 < 6 and file_version(sc) == 6
    save_scene(tmp_path / "s.npz", sc)
    cam = load_scene(tmp_path / "s.npz").camera
    assert (cam.d_shift_x, cam.d_shift_y) == (0.25, -0.5)
