"""Radiance against closed forms: point light, sun, emission, shadows (core/lights.py, core/bsdf.py)."""
import numpy as np
import pytest

from core.camera import PinholeCamera
from core.passes import render_radiance
from core.scene import Camera, Material, Mesh, PointLight, Scene, SunLight

W, H = 40, 30
RHO = np.array([0.8, 0.5, 0.2])


def down_camera(z=3.0, **kw):
    m = np.eye(4); m[2, 3] = z
    return Camera(resolution_x=W, resolution_y=H, matrix_world=m, **kw)


def plane(size=20.0, z=0.0, name="Plane"):
    s = size / 2
    return Mesh(name, [[-s, -s, z], [s, -s, z], [s, s, z], [-s, s, z]], [[0, 1, 2], [0, 2, 3]])


def tent_quadrature(cam, fn, n=6):
    """``∫ h_j(s) fn(s) ds`` per pixel by Gauss–Legendre on the four quadrants of each tent."""
    x, w = np.polynomial.legendre.leggauss(n)
    x, w = 0.5 * (x + 1), 0.5 * w
    out = np.zeros((H, W, 3))
    cy, cx = np.meshgrid(np.arange(H) + 0.5, np.arange(W) + 0.5, indexing="ij")
    for sx in (-1, 1):
        for sy in (-1, 1):
            for i in range(n):
                for k in range(n):
                    dx, dy = sx * x[i], sy * x[k]
                    wt = w[i] * w[k] * (1 - abs(dx)) * (1 - abs(dy))
                    s = np.stack([(cx + dx).ravel(), (cy + dy).ravel()], 1)
                    out += wt * fn(s).reshape(H, W, 3)
    return out


def hit_plane(cam, s, z=0.0):
    d = cam.ray_directions(s)
    t = (z - cam.C[2]) / d[:, 2]
    return cam.C + t[:, None] * d


def test_point_light_on_diffuse_plane_matches_closed_form():
    zl = np.array([0.4, -0.3, 1.2])
    P, col = 150.0, np.array([1.0, 0.9, 0.8])
    scene = Scene(down_camera(), [plane()], [Material("m", albedo=RHO)], [PointLight("L", zl, P, col)])
    img = render_radiance(scene, spp=64, seed=3)
    cam = PinholeCamera(scene.camera)

    def L(s):
        x = hit_plane(cam, s)
        to = zl - x
        r2 = np.sum(to * to, 1)
        cos = to[:, 2] / np.sqrt(r2)
        return (RHO / np.pi) * (P / (4 * np.pi)) * col * (cos / r2)[:, None]

    ref = tent_quadrature(cam, L)
    rel = np.abs(img - ref) / ref
    assert rel.max() < 5e-3, rel.max()
    assert abs(np.mean(img - ref) / np.mean(ref)) < 5e-4


def test_sun_on_diffuse_plane_is_constant_and_exact():
    d = np.array([0.3, 0.2, -1.0]); d /= np.linalg.norm(d)
    scene = Scene(down_camera(), [plane()], [Material("m", albedo=RHO)],
                  sun_lights=[SunLight("Sun", d, 3.0, [1, 1, 0.5])])
    img = render_radiance(scene, spp=4)
    expect = RHO / np.pi * 3.0 * np.array([1, 1, 0.5]) * (-d[2])
    np.testing.assert_allclose(img, np.broadcast_to(expect, img.shape), rtol=1e-12)


def test_emitting_plane_gives_its_emission_exactly():
    E = np.array([2.0, 1.0, 0.5])
    scene = Scene(down_camera(), [plane()], [Material("e", albedo=np.zeros(3), emission=E)])
    for spp in (1, 5, 16):
        img = render_radiance(scene, spp=spp, seed=spp)
        np.testing.assert_allclose(img, np.broadcast_to(E, img.shape), rtol=1e-12)


def test_back_side_is_lit_like_cycles_two_sided():
    # plane facing away from the camera (clockwise winding), light on the camera's side
    p = plane(); p.triangles = p.triangles[:, ::-1].copy()
    zl = [0.0, 0.0, 1.0]
    front = render_radiance(Scene(down_camera(), [plane()], [Material()], [PointLight("L", zl, 100)]), spp=16)
    back = render_radiance(Scene(down_camera(), [p], [Material()], [PointLight("L", zl, 100)]), spp=16)
    np.testing.assert_allclose(back, front, rtol=1e-10)
    # a light below the plane does not shine through it
    below = render_radiance(Scene(down_camera(), [plane()], [Material()], [PointLight("L", [0, 0, -1], 100)]), spp=4)
    assert np.all(below == 0)


def test_shadow_is_where_the_geometry_says():
    """A small square occluder at z=1 under a light at z=2 shadows a square of twice its size."""
    zl = np.array([0.0, 0.0, 2.0])
    occ = Mesh("Occluder", [[-0.25, -0.25, 1], [0.25, -0.25, 1], [0.25, 0.25, 1], [-0.25, 0.25, 1]],
               [[0, 1, 2], [0, 2, 3]], material=[1, 1])
    mats = [Material("floor", albedo=np.ones(3)), Material("black", albedo=np.zeros(3))]
    cam_z = 6.0
    scene = Scene(down_camera(cam_z), [plane(), occ], mats, [PointLight("L", zl, 100)])
    img = render_radiance(scene, spp=16)
    cam = PinholeCamera(scene.camera)
    cy, cx = np.meshgrid(np.arange(H) + 0.5, np.arange(W) + 0.5, indexing="ij")
    x = hit_plane(cam, np.stack([cx.ravel(), cy.ravel()], 1)).reshape(H, W, 3)
    xo = hit_plane(cam, np.stack([cx.ravel(), cy.ravel()], 1), z=1.0).reshape(H, W, 3)
    seen_occ = (np.abs(xo[..., 0]) < 0.25) & (np.abs(xo[..., 1]) < 0.25)
    in_shadow = (np.abs(x[..., 0]) < 0.5) & (np.abs(x[..., 1]) < 0.5)
    # pixels whose whole tent support (±1 px) is on one side of the shadow/occluder edges
    px = 1.0 / cam.fx * cam_z * 2.2  # two pixels in world units at the floor
    deep = (np.abs(x[..., 0]) < 0.5 - px) & (np.abs(x[..., 1]) < 0.5 - px)
    clear = (np.abs(x[..., 0]) > 0.5 + px) | (np.abs(x[..., 1]) > 0.5 + px)
    assert deep.sum() > 10 and clear.sum() > 100
    assert np.all(img[deep & ~seen_occ] == 0)
    assert np.all(img[clear] > 0)
    assert in_shadow.sum() > deep.sum()


@pytest.mark.parametrize("scale", [1e-4, 1e4])
def test_scene_scale_does_not_change_the_image(scale):
    zl = np.array([0.4, -0.3, 1.2])
    occ = Mesh("Occluder", [[-0.2, -0.2, 0.6], [0.2, -0.2, 0.6], [0.2, 0.2, 0.6]], [[0, 1, 2]], material=[0])

    def make(k):
        m = np.eye(4); m[2, 3] = 3.0 * k
        cam = Camera(resolution_x=W, resolution_y=H, matrix_world=m)
        pl = plane(); pl.vertices = pl.vertices * k
        oc = Mesh(occ.name, occ.vertices * k, occ.triangles)
        # power scales with k² so irradiance P/(4π r²) is unchanged
        return Scene(cam, [pl, oc], [Material()], [PointLight("L", zl * k, 100.0 * k * k)])

    ref = render_radiance(make(1.0), spp=16)
    img = render_radiance(make(scale), spp=16)
    np.testing.assert_allclose(img, ref, rtol=1e-6, atol=1e-9)


def test_smooth_normals_shade_smoothly():
    """A flat plane whose corner normals tilt shades with the interpolated normal."""
    pl = plane()
    n = np.array([0.0, 0.6, 0.8])
    pl.corner_normals = np.broadcast_to(n, (2, 3, 3)).copy()
    pl.smooth = np.array([True, True])
    d = np.array([0.0, 0.0, -1.0])
    scene = Scene(down_camera(), [pl], [Material("m", albedo=RHO)], sun_lights=[SunLight("S", d, 2.0)])
    img = render_radiance(scene, spp=4)
    np.testing.assert_allclose(img, np.broadcast_to(RHO / np.pi * 2.0 * 0.8, img.shape), rtol=1e-12)
    pl.smooth = np.array([False, True])  # flat triangle uses the face normal
    img2 = render_radiance(scene, spp=4)
    assert np.isclose(img2, RHO / np.pi * 2.0).all(axis=2).any()
