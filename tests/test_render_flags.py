"""The render fields of issue 9/10 in the core: shading normals' derivative ∂n/∂p, camera
clipping, Cycles' ray visibility (camera, shadow), the shadow terminator offset, and the scene
file that carries them (version 3, old files still load)."""
import numpy as np
import pytest

from core.fd import fd_gradient
from core.passes import render_passes, render_radiance
from core.settings import Settings
from core.state import SceneState
from core.scene import Camera, FDStates, Material, Mesh, PointLight, Scene, SceneError
from core.scenefile import file_version, load_scene, save_scene
from core import terminator
from scenes import icosphere, smooth_wave


# ---------------------------------------------------------------- ∂n/∂p of smooth normals
def _rel(g, ref):
    return float(np.sqrt(np.mean((g - ref) ** 2) / np.mean(ref ** 2)))


def test_normal_derivatives_make_the_interior_term_match_fd_on_a_bending_smooth_surface():
    """A travelling wave on a smooth grid: the interior term with the exported ∂n/∂p matches the
    finite difference; turning the corner normals with their faces (the fallback) does not."""
    hf = 1e-3
    scene = smooth_wave(0.0)
    scene.fd_states = FDStates(hf, smooth_wave(-hf), smooth_wave(hf))
    fd = fd_gradient(scene.fd_states, spp=1024, seed=3)
    with_dn = render_passes(SceneState(scene), Settings(spp=256, seed=5), ["grad_interior"])["grad_interior"]
    old = smooth_wave(0.0, with_dn=False)
    without = render_passes(SceneState(old), Settings(spp=256, seed=5), ["grad_interior"])["grad_interior"]
    e_with, e_without = _rel(with_dn, fd), _rel(without, fd)
    print(f"\n[smooth wave] interior vs fd rel RMSE: with dn/dp {e_with:.4f}, face rotation {e_without:.4f}")
    assert e_with < 0.03
    assert e_without > 3 * e_with


def test_pathwarp_equals_interior_with_normal_derivatives():
    st = SceneState(smooth_wave(0.0, width=24, height=16))
    P = render_passes(st, Settings(spp=9, seed=1), ["grad_interior", "grad_pathwarp"])
    gi, gp = P["grad_interior"], P["grad_pathwarp"]
    assert np.abs(gi).max() > 1e-3
    np.testing.assert_allclose(gp, gi, rtol=0, atol=1e-11 * np.abs(gi).max())


def test_pathwarp_equals_interior_with_normal_derivatives_and_a_bounce():
    v, f = icosphere(2)
    n = v[f].copy()
    w = np.array([0.2, 0.5, 0.1])
    ball = Mesh("Ball", v * 0.7 + [0, 0, 1], f, material=np.ones(len(f), np.int32),
                velocity=np.cross(w, v) + 0.3 * v, corner_normals=n, smooth=np.ones(len(f), bool),
                d_corner_normals=np.cross(w, n) + 0.1 * np.cross([0, 0, 1.0], n))   # not rigid
    floor = Mesh("Floor", [[-4, -4, 0], [4, -4, 0], [4, 4, 0], [-4, 4, 0]], [[0, 1, 2], [0, 2, 3]])
    m = np.eye(4); m[:3, 3] = [0, -0.5, 6]
    scene = Scene(Camera(resolution_x=24, resolution_y=24, matrix_world=m), [floor, ball],
                  [Material("f"), Material("b", albedo=[0.9, 0.2, 0.2])], [PointLight("L", [1, 1, 4], 500)])
    P = render_passes(SceneState(scene), Settings(spp=9, seed=1, max_bounces=1), ["grad_interior", "grad_pathwarp"])
    gi, gp = P["grad_interior"], P["grad_pathwarp"]
    np.testing.assert_allclose(gp, gi, rtol=0, atol=1e-11 * np.abs(gi).max())


def test_rigid_rotation_normal_derivative_equals_the_exact_rotation():
    """For a rigid spin the face rotation misses the twist about the face normal; the exported
    ∂n/∂p = ω × n is exact, and the two differ on smooth faces."""
    v, f = icosphere(1)
    w = np.array([0.0, 0.0, 1.0])
    n = v[f].copy()
    mk = lambda dn: Scene(Camera(resolution_x=16, resolution_y=16, matrix_world=np.array(
        [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 4.0], [0, 0, 0, 1]])),
        [Mesh("Ball", v, f, velocity=np.cross(w, v), corner_normals=n, smooth=np.ones(len(f), bool),
              d_corner_normals=dn)], [Material()], [PointLight("L", [2, 1, 3], 100)])
    exact = render_passes(SceneState(mk(np.cross(w, n))), Settings(spp=16, seed=2), ["grad_interior"])["grad_interior"]
    rotated = render_passes(SceneState(mk(None)), Settings(spp=16, seed=2), ["grad_interior"])["grad_interior"]
    assert np.abs(exact - rotated).max() > 1e-3 * np.abs(exact).max()


# ---------------------------------------------------------------- clipping
def _box_scene(**cam):
    m = np.eye(4); m[2, 3] = 5.0
    front = Mesh("Front", [[-1.3, -1.3, 1], [1.3, -1.3, 1], [1.3, 1.3, 1], [-1.3, 1.3, 1]],
                 [[0, 1, 2], [0, 2, 3]], material=[1, 1])
    back = Mesh("Back", [[-3, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0]], [[0, 1, 2], [0, 2, 3]])
    return Scene(Camera(resolution_x=16, resolution_y=16, matrix_world=m, lens=30, **cam), [back, front],
                 [Material("back", emission=[1, 1, 1], albedo=[0, 0, 0]),
                  Material("front", emission=[0, 0, 2], albedo=[0, 0, 0])])


def test_clip_start_skips_nearer_hits_and_clip_end_sees_nothing_beyond():
    centre = lambda img: img[6:10, 6:10].mean(axis=(0, 1))
    plain = render_radiance(_box_scene(), spp=4)
    np.testing.assert_allclose(centre(plain), [0, 0, 2])                 # the front square
    cut = render_radiance(_box_scene(clip_start=4.5), spp=4)                  # the square is at depth 4
    np.testing.assert_allclose(centre(cut), [1, 1, 1])                    # the back plane behind it
    far = render_radiance(_box_scene(clip_start=4.5, clip_end=4.9), spp=4)    # the back plane at depth 5
    np.testing.assert_allclose(far, 0.0)
    # depths are along the axis, not distances: a corner pixel of the back plane (distance > 5)
    # stays inside clip_end = 5.01
    edge = render_radiance(_box_scene(clip_start=4.5, clip_end=5.01), spp=4)
    assert edge[0, 0].mean() > 0.5


def test_bad_clipping_is_refused():
    with pytest.raises(SceneError, match="clip_start"):
        _box_scene(clip_start=2.0, clip_end=1.0).validate()


# ---------------------------------------------------------------- ray visibility
def test_visible_camera_off_hides_from_camera_rays_only():
    s = _box_scene()
    s.meshes[1].visible_camera = False
    img = render_radiance(s, spp=4)
    np.testing.assert_allclose(img[6:10, 6:10].mean(axis=(0, 1)), [1, 1, 1])


def _shadow_scene(casts=True):
    m = np.eye(4); m[2, 3] = 6.0
    floor = Mesh("Floor", [[-3, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0]], [[0, 1, 2], [0, 2, 3]])
    occ = Mesh("Occluder", [[-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]],
               [[0, 1, 2], [0, 2, 3]], visible_shadow=casts, visible_camera=False)
    return Scene(Camera(resolution_x=16, resolution_y=16, matrix_world=m, lens=30), [floor, occ],
                 [Material()], [PointLight("L", [0, 0, 3], 300)])


def test_visible_shadow_off_casts_no_shadow():
    shadowed = render_radiance(_shadow_scene(True), spp=4)
    free = render_radiance(_shadow_scene(False), spp=4)
    assert shadowed[6:10, 6:10].mean() < 1e-12          # under the occluder (which the camera skips)
    gone = _shadow_scene()
    gone.meshes = gone.meshes[:1]
    np.testing.assert_array_equal(free, render_radiance(gone, spp=4))   # as if it were not there
    assert free[6:10, 6:10].mean() > 0.5


# ---------------------------------------------------------------- shadow terminator
def test_terminator_lift_is_zero_on_flat_patches_and_bounded_on_a_sphere():
    V = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], float)
    N = np.tile([0, 0, 1.0], (1, 3, 1))
    b = np.array([[0.3, 0.3, 0.4]])
    np.testing.assert_allclose(terminator.surface_lift(V, N, b, np.array([[0, 0, 1.0]])), 0.0, atol=1e-15)
    v, f = icosphere(0)                      # coarse: the flat faces lie well inside the sphere
    tri = f[:5]
    Vt, Nt = v[tri], v[tri]
    bary = np.tile([1 / 3, 1 / 3, 1 / 3], (len(tri), 1))
    P = np.einsum("mk,mkd->md", bary, Vt)
    ng = np.cross(Vt[:, 1] - Vt[:, 0], Vt[:, 2] - Vt[:, 0]); ng /= np.linalg.norm(ng, axis=1, keepdims=True)
    lift = terminator.surface_lift(Vt, Nt, bary, ng)
    # at a face centre of the icosahedron (corner normals = corners) by hand: the parabola gives
    # L²/3 (L the edge), each corner's tangent plane 1 − ⟨P, V_i⟩ = L²/3 too, so h = L²/3 along
    # the unnormalised n = P
    L2 = np.sum((Vt[:, 0] - Vt[:, 1]) ** 2, axis=1)
    np.testing.assert_allclose(lift, (L2 / 3)[:, None] * P, rtol=1e-12)
    assert np.all(np.sum(lift * ng, axis=1) > 0)                 # outwards, towards the smooth surface
    back = terminator.surface_lift(Vt, Nt, bary, -ng)            # seen from inside: inwards
    assert np.all(np.sum(back * ng, axis=1) < 0)
    # the share a light direction gets: 1 at and past the terminator, 0 well inside the lit side
    a = terminator.offset_amount(np.array([0.01, 0.5, 0.05]), np.array([-0.05, 0.6, 0.02]), np.full(3, 0.1))
    np.testing.assert_allclose(a, [1.0, 0.0, 1.0])


def test_terminator_offset_lights_the_faceted_terminator_of_a_smooth_low_poly_sphere():
    v, f = icosphere(1)
    m = np.eye(4); m[:3, 3] = [0, 0, 5]
    mk = lambda off: Scene(Camera(resolution_x=32, resolution_y=32, matrix_world=m, lens=60),
                           [Mesh("Ball", v, f, corner_normals=v[f].copy(), smooth=np.ones(len(f), bool),
                                 terminator_offset=off)], [Material()], [PointLight("L", [5, 0, 0.5], 2000)])
    plain, offset = render_radiance(mk(0.0), spp=16), render_radiance(mk(0.1), spp=16)
    assert np.all(offset >= plain - 1e-12)          # the offset only ever unblocks shadow rays
    assert offset.sum() > 1.002 * plain.sum()        # and here it lights the faceted terminator
    assert np.array_equal(render_radiance(mk(0.0), spp=16), plain)


# ---------------------------------------------------------------- scene file version 3
def test_scene_file_v3_round_trip_and_minimal_versions(tmp_path):
    s = smooth_wave(0.0, width=8, height=6)
    s.camera.clip_start, s.camera.clip_end = 0.5, 50.0
    s.meshes[0].visible_shadow = False
    s.meshes[0].terminator_offset = 0.1
    assert file_version(s) == 3
    p = tmp_path / "s.npz"
    save_scene(p, s)
    b = load_scene(p)
    m0, m1 = s.meshes[0], b.meshes[0]
    np.testing.assert_array_equal(m1.d_corner_normals, m0.d_corner_normals)
    assert (m1.visible_shadow, m1.visible_camera, m1.terminator_offset) == (False, True, 0.1)
    assert (b.camera.clip_start, b.camera.clip_end) == (0.5, 50.0)
    np.testing.assert_array_equal(render_radiance(b, spp=4), render_radiance(s, spp=4))
    plain = _shadow_scene()
    plain.meshes[1].visible_shadow = plain.meshes[1].visible_camera = True
    assert file_version(plain) == 1                  # nothing new used: older cores read it


def test_old_scene_files_still_load(tmp_path):
    """A version-1 file (no clipping, no ∂n/∂p, no flags) loads with the defaults."""
    import json
    s = _shadow_scene()
    s.meshes[1].visible_shadow = s.meshes[1].visible_camera = True
    p = tmp_path / "old.npz"
    save_scene(p, s)
    with np.load(p) as d:
        data = {k: d[k] for k in d.files}
    assert int(data["version"]) == 1
    h = json.loads(str(data["header"]))
    for cam in (h["camera"],):
        cam.pop("clip_start"); cam.pop("clip_end")
    for m in h["meshes"]:
        for k in ("visible_camera", "visible_shadow", "terminator_offset"):
            m.pop(k)
    data["header"] = np.array(json.dumps(h))
    np.savez_compressed(p, **data)
    b = load_scene(p)
    assert b.camera.clip_start == 0 and np.isinf(b.camera.clip_end)
    assert b.meshes[1].visible_shadow and b.meshes[1].terminator_offset == 0.0
    np.testing.assert_array_equal(render_radiance(b, spp=4), render_radiance(s, spp=4))
