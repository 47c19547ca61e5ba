"""Scene model, .npz files, determinism and bad input (core/scene.py, core/scenefile.py)."""
import subprocess
import sys

import numpy as np
import pytest

from core.analytic import moving_square
from core.pipeline import compute
from core.passes import render_radiance
from core.scene import Camera, Material, Mesh, PointLight, Scene, SceneError, SunLight
from core.scenefile import load_scene, save_scene


def lit_scene():
    m = np.eye(4); m[2, 3] = 3
    floor = Mesh("Floor", [[-3, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0]], [[0, 1, 2], [0, 2, 3]])
    box = Mesh("Box", [[0, 0, 0.5], [0.5, 0, 0.5], [0, 0.5, 0.5]], [[0, 1, 2]], material=[1],
               velocity=[[1, 0, 0]] * 3)
    return Scene(Camera(resolution_x=24, resolution_y=16, matrix_world=m), [floor, box],
                 [Material("a"), Material("b", albedo=[0.2, 0.4, 0.6])],
                 [PointLight("L", [0.5, 0.5, 2], 200)], [SunLight("S", [0, 0, -1], 0.5)])


def test_npz_round_trip_with_fd_states(tmp_path):
    scene = moving_square("x").scene(fd_step=0.02)
    scene.info = {"parameter": "FRAME", "warnings": ["w"]}
    p = tmp_path / "s.npz"
    save_scene(p, scene)
    back = load_scene(p)
    assert back.fd_states.h == 0.02 and back.info == scene.info
    np.testing.assert_array_equal(back.fd_states.plus.meshes[0].vertices, scene.fd_states.plus.meshes[0].vertices)
    np.testing.assert_array_equal(back.meshes[0].velocity, scene.meshes[0].velocity)
    np.testing.assert_array_equal(render_radiance(back, spp=4), render_radiance(scene, spp=4))
    s2 = lit_scene()
    save_scene(p, s2)
    b2 = load_scene(p)
    assert b2.materials[1].name == "b" and b2.sun_lights[0].strength == 0.5
    np.testing.assert_array_equal(render_radiance(b2, spp=4), render_radiance(s2, spp=4))


def test_same_seed_same_image_whatever_the_threads():
    s = lit_scene()
    a = render_radiance(s, spp=9, seed=5, threads=1)
    b = render_radiance(s, spp=9, seed=5, threads=2)
    c = render_radiance(s, spp=9, seed=6, threads=2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize("mutate, message", [
    (lambda s: s.meshes[0].vertices.__setitem__((2, 1), np.nan), "mesh 'Floor': vertex 2 is not finite"),
    (lambda s: setattr(s, "camera", None), "no camera"),
    (lambda s: setattr(s.meshes[0], "triangles", np.array([[0, 1]])), "mesh 'Floor': triangles must have shape"),
    (lambda s: setattr(s.meshes[0], "triangles", np.array([[0, 1, 7]])), "mesh 'Floor': triangle indices out of range"),
    (lambda s: setattr(s.meshes[1], "velocity", np.zeros((2, 3))), "mesh 'Box': velocity must have shape"),
    (lambda s: s.meshes[1].velocity.__setitem__((0, 0), np.inf), "mesh 'Box': velocity of vertex 0"),
    (lambda s: setattr(s.camera, "lens", 0.0), "camera 'Camera': lens"),
    (lambda s: setattr(s.camera, "sensor_fit", "FOO"), "sensor_fit"),
    (lambda s: setattr(s.point_lights[0], "power", float("nan")), "point light 'L': power"),
    (lambda s: setattr(s.sun_lights[0], "direction", np.array([0, 0, -2.0])), "sun light 'S': direction"),
    (lambda s: setattr(s.meshes[1], "material", np.array([5])), "mesh 'Box': material index"),
])
def test_bad_input_names_what_is_wrong(mutate, message):
    s = lit_scene()
    mutate(s)
    with pytest.raises(SceneError, match=message.replace("(", r"\(").replace(")", r"\)")):
        render_radiance(s, spp=1)


def test_empty_scene_renders_the_background():
    m = np.eye(4)
    s = Scene(Camera(resolution_x=8, resolution_y=8, matrix_world=m), [], background=[0.1, 0.2, 0.3])
    img = render_radiance(s, spp=4)
    np.testing.assert_allclose(img, np.broadcast_to([0.1, 0.2, 0.3], img.shape))


def test_degenerate_triangles_are_left_out_with_a_warning():
    s = lit_scene()
    f = s.meshes[0]
    f.vertices = np.vstack([f.vertices, [[1, 1, 0], [1, 1, 0], [2, 2, 0]]])
    f.triangles = np.vstack([f.triangles, [[4, 5, 6], [4, 4, 4]]])
    f.material = np.zeros(4, np.int32)
    f.velocity = np.zeros_like(f.vertices)
    res = compute(s, estimators=(), spp=4)
    assert np.all(np.isfinite(res.passes["radiance"]))
    assert any("Floor': 2 degenerate" in w for w in res.warnings)


def test_fd_without_states_is_a_clear_error():
    with pytest.raises(SceneError, match="FD needs the scene states"):
        compute(lit_scene(), estimators=("FD",), spp=1)


def test_compute_reports_what_was_left_out():
    res = compute(moving_square("x").scene(fd_step=0.01), estimators=("FD", "BOUNDARY"), spp=4,
                  max_bounces=2)
    assert set(res.passes) == {"radiance", "grad_fd", "grad_boundary"}
    lo = " ".join(res.report["left_out"])
    # the emitting square is a light (issue 12: emitting triangles cast penumbrae), but nothing is
    # there to cast a shadow of it: its own edges lie in its plane
    assert res.report["boundary"]["shadow_Square"]["used"] == 0 and "velocity, flow and divergence passes" in lo
    assert any("between bounces" in w for w in res.warnings)
    assert res.report["seconds"]["wall"]["grad_fd"] > 0


def test_cli_renders_a_saved_scene(tmp_path):
    p = tmp_path / "sq.npz"
    r = subprocess.run([sys.executable, "-m", "core", "demo", str(p), "--kind", "occluder"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "core", "render", str(p), "--spp", "4", "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    pytest.importorskip("OpenImageIO", reason="EXR writing needs OpenImageIO")
    from core.imageio import read_exr
    g = read_exr(out / "grad_fd.exr")
    assert g.shape == (32, 32, 3) and np.abs(g).max() > 0
    assert (out / "radiance.png").exists() and (out / "report.json").exists()
    r = subprocess.run([sys.executable, "-m", "core", "render", str(tmp_path / "nope.npz")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "not a readable .npz" in r.stderr


def _every_light_scene():
    from core.scene import AreaLight, Environment, SpotLight
    s = lit_scene()
    M = np.eye(4); M[:3, 3] = [0.2, 0.1, 2.0]
    s.point_lights.append(PointLight("R", [0.4, -0.2, 1.5], 100, radius=0.3, d_radius=0.1, soft_falloff=False))
    s.spot_lights = [SpotLight("Sp", [0, 0, 2], 200, radius=0.1, matrix=np.diag([1.5, 1, 1]), spot_size=0.9,
                               spot_blend=0.3, d_spot_size=0.2, mis=False)]
    s.area_lights = [AreaLight("Ar", M, np.diag([0.1, 0, 0, 0]), shape="ELLIPSE", size=0.5, size_y=0.3,
                               spread=1.2, d_size=0.05, normalize=False)]
    s.sun_lights[0].angle, s.sun_lights[0].d_angle = 0.1, 0.01
    s.materials[1].emission_sampling = "FRONT"
    s.environment = Environment("env", np.random.default_rng(0).random((4, 8, 3)), strength=2.0, d_strength=0.5)
    s.d_background = np.array([0.1, 0.2, 0.3])
    return s


def test_npz_round_trip_with_every_light(tmp_path):
    from core.scenefile import file_version
    s = _every_light_scene()
    assert file_version(lit_scene()) == 1 and file_version(s) == 4
    p = tmp_path / "lights.npz"
    save_scene(p, s)
    b = load_scene(p)
    assert int(np.load(p)["version"]) == 4
    for a, c in zip(s.lights, b.lights):
        assert type(a) is type(c) and a.name == c.name
        for k, v in vars(a).items():
            np.testing.assert_array_equal(getattr(c, k), v, err_msg=f"{a.name}.{k}")
    assert b.materials[1].emission_sampling == "FRONT"
    np.testing.assert_array_equal(b.environment.image, s.environment.image)
    assert b.environment.d_strength == 0.5
    np.testing.assert_array_equal(b.d_background, s.d_background)
    np.testing.assert_array_equal(render_radiance(b, spp=4), render_radiance(s, spp=4))


def test_files_written_before_the_new_lights_still_load(tmp_path):
    """A file of an older core: no spot/area lists, no radius/angle/flags, no emission sampling."""
    import json
    s = lit_scene()
    p = tmp_path / "old.npz"
    save_scene(p, s)
    data = dict(np.load(p))
    header = json.loads(str(data["header"]))
    for l in header["point_lights"] + header["sun_lights"]:
        for k in ("radius", "d_radius", "soft_falloff", "angle", "d_angle", "normalize", "mis", "shadow"):
            l.pop(k, None)
    for m in header["materials"]:
        m.pop("emission_sampling", None)
    data["header"] = np.array(json.dumps(header))
    data["version"] = np.array(1)
    np.savez_compressed(p, **data)
    b = load_scene(p)
    assert b.point_lights[0].radius == 0.0 and b.sun_lights[0].angle == 0.0 and not b.spot_lights
    assert b.materials[0].emission_sampling == "AUTO" and b.environment is None
    np.testing.assert_array_equal(render_radiance(b, spp=4), render_radiance(s, spp=4))


def test_a_scene_from_another_import_of_the_package_saves(tmp_path):
    """The add-on imports this package as ``path_warp_gradient.core``, scripts of a checkout as
    ``core``: equal classes, distinct objects.  A scene built by one is saved by the other with
    its nested BSDFs and texture maps as arrays and fields, not as the text of their repr."""
    import importlib
    import importlib.util
    import os
    import scenes
    root = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "core")
    spec = importlib.util.spec_from_file_location("core_copy", os.path.join(root, "__init__.py"),
                                                  submodule_search_locations=[root])
    pkg = importlib.util.module_from_spec(spec)
    sys.modules["core_copy"] = pkg
    try:
        spec.loader.exec_module(pkg)
        other = importlib.import_module("core_copy.scene")
        s = scenes.lit_grid("static", 0.0)
        mat = other.Material("m", albedo=[0.5, 0.5, 0.5], bsdfs=[other.Bsdf(
            kind="principled", color=np.array([0.7, 0.2, 0.1]), roughness=0.4,
            maps=[other.TextureMap(texture=0, input="color")])])
        s.materials = [mat]
        s.textures = [other.Texture("t", pixels=np.full((2, 2, 3), 0.5))]
        path = str(tmp_path / "s.npz")
        save_scene(path, s)
        b = load_scene(path).materials[0].bsdfs[0]
        assert b.kind == "principled" and b.roughness == 0.4 and b.maps[0].input == "color"
        np.testing.assert_array_equal(b.color, [0.7, 0.2, 0.1])
    finally:
        for k in [k for k in sys.modules if k == "core_copy" or k.startswith("core_copy.")]:
            del sys.modules[k]


def test_world_hidden_from_camera_rays_is_black_where_they_miss_and_still_lights(tmp_path):
    """``Scene.background_camera=False`` (Cycles' world Ray Visibility > Camera off): a pixel
    loses exactly the world's colour × the filter weight of its camera rays that miss (0 where
    all miss), and keeps every bit of the light on the floor (the world still lights it: the
    same samples, the same values); the flag survives the ``.npz`` (version 5; a scene with the
    world visible stays at its version)."""
    from core.scenefile import file_version
    s = lit_scene()
    s.meshes[0].vertices[:] *= 0.15                     # a small floor: the world around it
    s.background = np.array([0.3, 0.4, 0.6])
    seen = render_radiance(s, spp=4)
    s.background_camera = False
    hidden = render_radiance(s, spp=4)
    alpha = (seen - hidden) / s.background               # the missing rays' weight, per channel
    assert np.abs(alpha - alpha[..., :1]).max() < 1e-9 and alpha.min() > -1e-12 and alpha.max() < 1 + 1e-9
    assert (alpha[..., 0] > 1 - 1e-9).sum() > 50 and np.all(hidden[alpha[..., 0] > 1 - 1e-9] == 0)
    assert ((alpha[..., 0] < 1e-12) & (hidden.sum(axis=2) > 0)).sum() > 4      # floor-only pixels unchanged
    assert file_version(s) == 5 and file_version(lit_scene()) == 1
    p = tmp_path / "hidden.npz"
    save_scene(p, s)
    b = load_scene(p)
    assert b.background_camera is False and int(np.load(p)["version"]) == 5
    np.testing.assert_array_equal(render_radiance(b, spp=4), hidden)
