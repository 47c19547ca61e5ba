"""Image textures (core/texture.py): Cycles' sampling conventions on hand-computed values, the
duals of the lookup against finite differences (labels → UV → texels, and a Mapping node as p),
textured BSDF inputs, and the v3 scene file.  (Against Cycles: test_addon_materials.py.)"""
import numpy as np
import pytest

from core import texture as tx
from core.dual import Dual
from core.scene import Bsdf, Camera, Material, Mesh, PointLight, Scene, Texture, TextureMap
from core.scenefile import load_scene, save_scene
from core.state import SceneState

# 2 rows × 3 columns, row 0 at v = 0
PX = np.array([[[0.1, 0.2, 0.3], [0.4, 0.5, 0.6], [0.7, 0.8, 0.9]],
               [[0.9, 0.1, 0.5], [0.3, 0.3, 0.3], [0.0, 1.0, 0.2]]], np.float32).astype(np.float64)
TEX = Texture("t", PX)


def at(u, v, interp="Linear", ext="REPEAT", tex=TEX):
    return tx.sample(tex, Dual(np.atleast_1d(float(u))), Dual(np.atleast_1d(float(v))), interp, ext).v[0]


def test_cycles_sampling_conventions_by_hand():
    W, H = 3, 2
    centre = lambda i, j: ((i + 0.5) / W, (j + 0.5) / H)
    for i in range(W):
        for j in range(H):
            np.testing.assert_allclose(at(*centre(i, j)), PX[j, i], atol=1e-12)            # Linear at texel centres
            np.testing.assert_allclose(at(*centre(i, j), "Closest"), PX[j, i], atol=1e-12)
    np.testing.assert_allclose(at(1 / 3, 0.25), 0.5 * (PX[0, 0] + PX[0, 1]), atol=1e-12)  # between centres
    np.testing.assert_allclose(at(0.0, 0.25), 0.5 * (PX[0, 2] + PX[0, 0]), atol=1e-12)    # REPEAT wraps
    np.testing.assert_allclose(at(0.0, 0.25, ext="EXTEND"), PX[0, 0], atol=1e-12)
    np.testing.assert_allclose(at(0.0, 0.25, ext="CLIP"), 0.5 * PX[0, 0], atol=1e-12)      # zero outside
    np.testing.assert_allclose(at(1.2, 0.25, ext="CLIP"), 0.0, atol=1e-12)
    np.testing.assert_allclose(at(1 + 1 / 12, 0.25, ext="CLIP"), 0.25 * PX[0, 2], atol=1e-12)   # fades out beyond
    np.testing.assert_allclose(at(1.2, 0.25, "Closest"), PX[0, 0], atol=1e-12)             # 1.2 → texel 0
    np.testing.assert_allclose(at(-0.1, 0.25, "Closest", "MIRROR"), PX[0, 0], atol=1e-12)
    # Cubic: uniform B-spline, at a centre (t_{-1} + 4 t_0 + t_1)/6 per axis (separable)
    wx = {0: 4 / 6, 1: 1 / 6, 2: 1 / 6}        # around column 0 (REPEAT: columns 2, 0, 1)
    wy = {0: 4 / 6 + 1 / 6, 1: 1 / 6}          # rows -1 → row 1 (REPEAT), 0, 1
    wy = {0: 4 / 6, 1: 2 / 6}
    ref = sum(wx[i] * wy[j] * PX[j, i] for i in range(3) for j in range(2))
    np.testing.assert_allclose(at(*centre(0, 0), "Cubic"), ref, atol=1e-12)


def test_srgb_byte_images_are_decoded_after_interpolation():
    t = Texture("b", PX, srgb=True)
    mid = 0.5 * (PX[0, 0] + PX[0, 1])
    np.testing.assert_allclose(at(1 / 3, 0.25, tex=t), tx.srgb_to_linear(mid).v, atol=1e-12)
    assert not np.allclose(tx.srgb_to_linear(mid).v, 0.5 * (tx.srgb_to_linear(PX[0, 0]).v + tx.srgb_to_linear(PX[0, 1]).v))
    np.testing.assert_allclose(tx.srgb_to_linear(np.array([0.0, 0.04, 0.5, 1.0])).v,
                               [0.0, 0.04 / 12.92, ((0.5 + 0.055) / 1.055) ** 2.4, 1.0], rtol=1e-12)


@pytest.mark.parametrize("interp", ["Linear", "Cubic", "Closest"])
@pytest.mark.parametrize("srgb", [False, True])
def test_lookup_duals_match_finite_differences(interp, srgb, rng):
    t = Texture("t", PX, srgb=srgb)
    u0, v0 = rng.uniform(-0.4, 1.4, 50), rng.uniform(-0.4, 1.4, 50)
    du, dv = rng.normal(size=50), rng.normal(size=50)
    out = tx.sample(t, Dual(u0, du[None]), Dual(v0, dv[None]), interp)
    h = 1e-7
    fd = (tx.sample(t, Dual(u0 + h * du), Dual(v0 + h * dv), interp).v -
          tx.sample(t, Dual(u0 - h * du), Dual(v0 - h * dv), interp).v) / (2 * h)
    # away from texel boundaries (where Closest jumps and Linear/Cubic kink)
    x, y = u0 * 3 - (0.0 if interp == "Closest" else 0.5), v0 * 2 - (0.0 if interp == "Closest" else 0.5)
    away = (np.abs(x - np.round(x)) > 1e-4) & (np.abs(y - np.round(y)) > 1e-4)
    np.testing.assert_allclose(out.tangent(0)[away], fd[away], rtol=1e-5, atol=1e-6)
    if interp == "Closest":
        assert np.all(out.tangent(0) == 0)
    else:
        assert np.abs(out.d[0]).max() > 0.1


def test_read_through_labels_and_a_mapping_node_matches_finite_differences(rng):
    """The chain labels → UV (per-corner) → Mapping (as p) → texels, on duals (two tangents: a
    slide of the labels and the mapping's derivative)."""
    corner_uv = np.array([[[0.1, 0.2], [0.9, 0.3], [0.4, 0.8]]] * 20)
    b = rng.dirichlet([2, 2, 2], 20)
    db = rng.normal(size=(20, 3)); db -= db.mean(1, keepdims=True)          # a slide within the face
    tm = TextureMap(0, "color", "Linear", "REPEAT", uv_matrix=[[1.3, 0.2, 0.05], [-0.1, 0.8, 0.3]],
                    d_uv_matrix=[[0.2, 0.0, 0.1], [0.0, -0.3, 0.05]])
    labels = Dual(b, np.stack([db, np.zeros_like(db)]))
    out = tx.read([TEX], tm, corner_uv, labels, pk=np.array([0.0, 1.0]))
    h = 1e-7

    def val(e_b, e_p):
        t2 = TextureMap(0, "color", "Linear", "REPEAT", tm.uv_matrix + e_p * tm.d_uv_matrix)
        return tx.read([TEX], t2, corner_uv, Dual(b + e_b * db)).v
    np.testing.assert_allclose(out.d[0], (val(h, 0) - val(-h, 0)) / (2 * h), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(out.d[1], (val(0, h) - val(0, -h)) / (2 * h), rtol=1e-5, atol=1e-7)
    lum = tx.read([TEX], TextureMap(0, "roughness"), corner_uv, Dual(b)).v
    np.testing.assert_allclose(lum, tx.read([TEX], TextureMap(0, "color"), corner_uv, Dual(b)).v @ tx.RGB_TO_Y)


def textured_scene(interp="Closest", extra_map=None):
    quad = Mesh("Q", [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2], [0, 2, 3]],
                uv=[[[0, 0], [1, 0], [1, 1]], [[0, 0], [1, 1], [0, 1]]])
    maps = [TextureMap(0, "color", interp), TextureMap(1, "roughness", interp)] + ([extra_map] if extra_map else [])
    m = np.eye(4); m[2, 3] = 3
    rough = np.array([[[0.2], [0.6]], [[0.9], [0.4]]], np.float32)
    return Scene(Camera(resolution_x=8, resolution_y=8, matrix_world=m), [quad],
                 [Material("T", bsdfs=[Bsdf("principled", roughness=0.5, maps=maps)])],
                 [PointLight("L", [0.3, 0.2, 2.0], 100)], textures=[Texture("base", PX, srgb=True), Texture("r", rough)])


def test_textured_principled_equals_the_untextured_one_at_the_texel_value():
    st = SceneState(textured_scene())
    # points in each of the quad's two triangles, at known UVs
    prim = np.array([0, 0, 1, 1])
    bary = np.array([[0.7, 0.2, 0.1], [0.1, 0.5, 0.4], [0.6, 0.1, 0.3], [0.2, 0.2, 0.6]])
    uv = np.einsum("mk,mkd->md", bary, st.geom.uv[prim])
    n = Dual(np.tile([0.0, 0, 1], (4, 1)))
    wo, wi = Dual(np.tile([0.3, 0.1, 0.95], (4, 1)) / 1.0), Dual(np.tile([-0.2, 0.4, 0.89], (4, 1)))
    got = st.shading.closures(prim, n, n, wo, labels=Dual(bary)).eval_cos(wi).v
    for k in range(4):
        ix, iy = int(uv[k, 0] * 3), int(uv[k, 1] * 2)
        jx, jy = int(uv[k, 0] * 2), int(uv[k, 1] * 2)
        col = tx.srgb_to_linear(PX[iy, ix]).v
        r = float(np.array([[0.2, 0.6], [0.9, 0.4]], np.float32)[jy, jx])
        ref_scene = Scene(st.scene.camera, st.scene.meshes, [Material("U", bsdfs=[Bsdf("principled", color=col, roughness=r)])])
        ref = SceneState(ref_scene).shading.closures(prim[k:k + 1], n[k:k + 1], n[k:k + 1], wo[k:k + 1],
                                                     labels=Dual(bary[k:k + 1])).eval_cos(wi[k:k + 1]).v
        np.testing.assert_allclose(got[k], ref[0], rtol=1e-12)


def test_scene_file_v3_round_trip_and_older_versions_still_load(tmp_path):
    sc = textured_scene("Linear", TextureMap(0, "metallic", "Cubic", "CLIP", d_uv_matrix=[[0.1, 0, 0], [0, 0, 0.2]]))
    sc.materials[0].bsdfs.append(Bsdf("glossy", weight=0.25, color=[0.9, 0.8, 0.7], roughness=0.3, d_roughness=0.5,
                                      distribution="BECKMANN"))
    p = tmp_path / "s.npz"
    save_scene(p, sc)
    with np.load(p) as d:
        assert int(d["version"]) == 3
    back = load_scene(p)
    b0, b1 = back.materials[0].bsdfs
    assert b1.kind == "glossy" and b1.distribution == "BECKMANN" and b1.d_roughness == 0.5 and b1.weight == 0.25
    assert [m.input for m in b0.maps] == ["color", "roughness", "metallic"]
    assert b0.maps[2].interpolation == "Cubic" and b0.maps[2].extension == "CLIP"
    np.testing.assert_array_equal(b0.maps[2].d_uv_matrix, sc.materials[0].bsdfs[0].maps[2].d_uv_matrix)
    np.testing.assert_array_equal(back.textures[0].pixels, sc.textures[0].pixels)
    assert back.textures[0].srgb and not back.textures[1].srgb
    np.testing.assert_array_equal(back.meshes[0].uv, sc.meshes[0].uv)
    img = lambda s: __import__("core.passes", fromlist=["x"]).render_radiance(s, spp=4, seed=1)
    np.testing.assert_array_equal(img(back), img(sc))
    # a scene without the new content is still written as version 1 and reads back the same
    plain = Scene(sc.camera, [Mesh("Q", sc.meshes[0].vertices, sc.meshes[0].triangles)], [Material("m", albedo=[0.3, 0.4, 0.5])],
                  sc.point_lights)
    save_scene(tmp_path / "v1.npz", plain)
    with np.load(tmp_path / "v1.npz") as d:
        assert int(d["version"]) == 1
    np.testing.assert_array_equal(img(load_scene(tmp_path / "v1.npz")), img(plain))


@pytest.mark.parametrize("channels", [3, 1])
def test_a_lookup_reads_its_texels_without_widening_the_whole_image(channels):
    """A lookup gathers its texels from the stored float32 image: it used to convert the whole
    image to float64 at every call (a 4K image: 400 MB a work item, and 2.8 s against 1.0 s for
    the user scene's radiance at 128×96 × 8 spp).  The values are the float64 image's, exactly."""
    import tracemalloc
    rng = np.random.default_rng(5)
    px = rng.random((1024, 1024, channels), dtype=np.float32)
    tex = Texture("big", px)
    u, v = Dual(rng.random(2000)), Dual(rng.random(2000))
    tracemalloc.start()
    try:
        out = {k: tx.sample(tex, u, v, k).v for k in ("Closest", "Linear", "Cubic")}
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 2e6, peak                          # the float64 image alone is 25 MB (3 channels)
    wide = Texture("wide", px.astype(np.float64))     # stored float32 again: the same values
    full = np.repeat(px, 3, axis=2).astype(np.float64) if channels == 1 else px.astype(np.float64)
    for k, got in out.items():
        ix = np.floor(u.v * 1024).astype(np.int64) % 1024
        iy = np.floor(v.v * 1024).astype(np.int64) % 1024
        if k == "Closest":
            assert np.array_equal(got, full[iy, ix])
        assert np.array_equal(got, tx.sample(wide, u, v, k).v)
