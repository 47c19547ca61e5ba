"""Tolerances that do not grow with the scene, and the edge table (issue 10 item 3, issue 13).

Ray offsets are local to each triangle (core/tracer.py), the degenerate-triangle test is relative
to each triangle's own size (core/geometry.py), coordinates beyond float32 Embree's range are
refused by name (core/scene.py), and the edge table is one integer-keyed sort (core/edges.py).
"""
import numpy as np
import pytest

from bench.bench_edges import old_mesh_edges, rows
from core.analytic import ANALYTIC_SCENES
from core.camera import PinholeCamera
from core import edges as edges_module
from core.edges import edge_table
from core.geometry import Geometry
from core.pipeline import compute
from core.passes import render_radiance
from core.scene import Camera, Material, Mesh, PointLight, Scene, SceneError


def far_triangle(x, name="Far"):
    return Mesh(name, [[x, 0.0, 0.0], [x + 1.0, 0.0, 0.0], [x, 1.0, 0.0]], [[0, 1, 2]])


@pytest.mark.parametrize("x", [1e4, 1e5, 1e11])
@pytest.mark.parametrize("name", ["shadow_square", "sun_shadow_square"])
def test_a_far_triangle_out_of_view_changes_nothing(name, x):
    """Every pass of TOTAL and PATHWARP, direct light and one bounce: the same images, same seed.
    (On main the offset was 1e-5 × the scene's size: 25–95 % off in radiance, up to 100 % in
    grad_total.)"""
    a = ANALYTIC_SCENES[name]()
    for bounces in (0, 1):
        ref = compute(a.scene(), estimators=("TOTAL", "PATHWARP"), spp=4, seed=3, max_bounces=bounces)
        s = a.scene()
        s.meshes = s.meshes + [far_triangle(x)]
        got = compute(s, estimators=("TOTAL", "PATHWARP"), spp=4, seed=3, max_bounces=bounces)
        assert set(got.passes) == set(ref.passes)
        for k, img in ref.passes.items():
            scale = float(np.abs(img).max())
            assert np.abs(got.passes[k] - img).max() <= 1e-9 * scale, (k, bounces)
        assert np.abs(ref.passes["grad_total"]).max() > 0 and np.abs(ref.passes["radiance"]).max() > 0


def _two_meshes_and(extra):
    a = ANALYTIC_SCENES["shadow_square"]()
    s = a.scene()
    s.meshes = s.meshes + [extra]
    return s


def test_a_vertex_beyond_float32_range_is_refused_naming_its_mesh():
    """Embree's float32 determinants grow as the cube of the coordinates and overflow beyond
    ≈ 7e12: the triangle would vanish (main: the whole image went black, the warning named the
    other meshes).  The error names the mesh and the vertex; loose vertices are not rendered and
    pass."""
    v = np.array([[0.0, 0, 5], [1, 0, 5], [0, 1, 5], [1, 1, 5]])
    v[3] = [1e30, 2.0, 5.0]
    cube = Mesh("Cube", v, [[0, 1, 2], [1, 3, 2]])
    with pytest.raises(SceneError) as e:
        compute(_two_meshes_and(cube), estimators=("TOTAL",), spp=1)
    msg = str(e.value)
    assert "mesh 'Cube'" in msg and "vertex 3" in msg and "1e+30" in msg
    assert "Floor" not in msg and "Occluder" not in msg
    loose = Mesh("Loose", v, [[0, 1, 2]])                       # vertex 3 belongs to no triangle
    r = compute(_two_meshes_and(loose), estimators=("TOTAL",), spp=1)
    assert np.all(np.isfinite(r.passes["radiance"]))
    s = ANALYTIC_SCENES["shadow_square"]().scene()
    s.point_lights[0].position = np.array([0.0, 0.0, -2e13])
    with pytest.raises(SceneError, match="point light 'Light'"):
        compute(s, estimators=("FD",), spp=1)


def test_degenerate_warning_names_exactly_the_meshes_that_have_them():
    """Degenerate by a triangle's own shape: a small triangle, a long thin one and a mesh far
    away are fine; a zero-area (collinear) triangle far out, a repeated vertex and a sliver
    (height 1e-12 of its length) are not, wherever they are."""
    ok = [Mesh("Small", [[0, 0, 0], [1e-3, 0, 0], [0, 1e-3, 0]], [[0, 1, 2]]),
          Mesh("Thin", [[0, 0, 1], [1, 0, 1], [0, 1e-6, 1]], [[0, 1, 2]]),
          Mesh("Distant", [[1e5, 0, 0], [1e5 + 50, 0, 0], [1e5, 50, 0]], [[0, 1, 2]])]
    bad = [Mesh("Collinear", [[1e4, 0, 0], [1e4 + 1, 1, 1], [1e4 + 2, 2, 2], [1e4, 5, 0]], [[0, 1, 2], [0, 1, 3]]),
           Mesh("Repeated", [[0, 0, 2], [1, 0, 2], [0, 1, 2]], [[0, 1, 2], [0, 0, 1]]),
           Mesh("Sliver", [[0, 0, 3], [1, 0, 3], [0.5, 1e-12, 3]], [[0, 1, 2]])]
    g = Geometry(Scene(None, ok + bad, [Material()]))
    named = sorted(w.split("'")[1] for w in g.warnings)
    assert named == ["Collinear", "Repeated", "Sliver"], g.warnings
    assert all("1 degenerate" in w for w in g.warnings)
    assert len(g) == 3 + 1 + 1 + 0
    assert np.all(np.isfinite(g.face_normal)) and np.all(g.area > 0)


def _rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_lit_floor_far_from_the_origin_has_no_acne_and_keeps_its_contact_shadow():
    """A floor 1e4 from the origin, tilted at random, seen from 1 m above, lit by a point light
    0.15 m above it, with a black square 5 cm above the floor.  Lit pixels match the closed form
    ``(ρ/π)(P/4π) cos θ / r²`` (no self-shadowing acne), and the square's shadow is there (main:
    its offset of 1e-5 × 1e4 started every shadow ray above the square)."""
    W, H, h_occ = 64, 48, 0.05
    R, shift = _rotation(7), np.array([1e4, -7e3, 3e3])
    zl, P, rho = np.array([0.6, 0.0, 0.15]), 2.0, np.array([0.8, 0.5, 0.2])
    world = lambda p: np.asarray(p, float) @ R.T + shift          # noqa: E731
    m = np.eye(4); m[:3, :3] = R; m[:3, 3] = world([0, 0, 1.0])
    cam_s = Camera(lens=30.0, resolution_x=W, resolution_y=H, matrix_world=m)
    floor = Mesh("Floor", world([[-50, -50, 0], [50, -50, 0], [50, 50, 0], [-50, 50, 0]]), [[0, 1, 2], [0, 2, 3]])
    occ = Mesh("Square", world([[-0.1, -0.1, h_occ], [0.1, -0.1, h_occ], [0.1, 0.1, h_occ], [-0.1, 0.1, h_occ]]),
               [[0, 1, 2], [0, 2, 3]], material=[1, 1])
    scene = Scene(cam_s, [floor, occ], [Material("floor", albedo=rho), Material("black", albedo=np.zeros(3))],
                  [PointLight("Light", world(zl), P)])
    img = render_radiance(scene, spp=64, seed=2)
    cam = PinholeCamera(cam_s)

    def local_hit(s, z=0.0):
        d = cam.ray_directions(s) @ R                                # to the floor's own frame
        return np.array([0, 0, 1.0]) + ((z - 1.0) / d[:, 2])[:, None] * d

    def L(s):
        to = zl - local_hit(s)
        r2 = np.sum(to * to, 1)
        return (rho / np.pi) * (P / (4 * np.pi)) * (to[:, 2] / np.sqrt(r2) / r2)[:, None]

    x, w = np.polynomial.legendre.leggauss(6)
    x, w = 0.5 * (x + 1), 0.5 * w
    cy, cx = np.meshgrid(np.arange(H) + 0.5, np.arange(W) + 0.5, indexing="ij")
    ref = np.zeros((H, W, 3))
    for sx in (-1, 1):
        for sy in (-1, 1):
            for i in range(6):
                for k in range(6):
                    dx, dy = sx * x[i], sy * x[k]
                    s = np.stack([(cx + dx).ravel(), (cy + dy).ravel()], 1)
                    ref += w[i] * w[k] * (1 - abs(dx)) * (1 - abs(dy)) * L(s).reshape(H, W, 3)
    centre = np.stack([cx.ravel(), cy.ravel()], 1)
    xf = local_hit(centre).reshape(H, W, 3)
    xo = local_hit(centre, h_occ).reshape(H, W, 3)
    lam = zl[2] / (zl[2] - h_occ)                                   # shadow = the square from the light
    sh_lo, sh_hi = zl[:2] + lam * (np.array([-0.1, -0.1]) - zl[:2]), zl[:2] + lam * (np.array([0.1, 0.1]) - zl[:2])
    px = 2.5 * 1.2 / W                                              # 2.5 px at the floor, in metres
    in_box = lambda p, lo, hi, d: np.all((p[..., :2] > lo - d) & (p[..., :2] < hi + d), axis=-1)  # noqa: E731
    near_square = in_box(xo, -0.1, 0.1, px)
    deep = in_box(xf, sh_lo, sh_hi, -px) & ~near_square
    clear = ~in_box(xf, sh_lo, sh_hi, px) & ~near_square
    assert deep.sum() >= 12 and clear.sum() > 0.6 * W * H
    assert np.all(img[deep] == 0)
    rel = np.abs(img[clear] - ref[clear]) / ref[clear]
    assert rel.max() < 5e-3, rel.max()
    assert abs(np.mean(img[clear] - ref[clear]) / np.mean(ref[clear])) < 5e-4


def _reference_table(t):
    """Edges by a dictionary over (min, max): the half-edges of each, in half-edge order."""
    groups = {}
    T = len(t)
    for k in range(3):
        for f in range(T):
            a, b = int(t[f, k]), int(t[f, (k + 1) % 3])
            groups.setdefault((min(a, b), max(a, b)), []).append((k * T + f, a, b, int(t[f, (k + 2) % 3]), f))
    out = []
    for hs in groups.values():
        hs.sort()
        if len(hs) == 2:
            _, a, b, q, f0 = hs[0]
            out.append((a, b, q, f0, hs[1][4]))
        else:
            out += [(a, b, q, f, -1) for _, a, b, q, f in hs]
    r = np.array(out, np.int64).reshape(-1, 5)
    return r[np.lexsort(r.T[::-1])]


def _random_soup(rng, n_vertices, n_tris):
    """A closed-ish grid patch plus boundary, non-manifold fins, duplicates and degenerate ones."""
    n = 6
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    grid = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])      # open: boundary edges
    extra = np.column_stack([a[:4], b[:4], np.full(4, n * n)])                      # fins: 3 faces on an edge
    dup = grid[rng.choice(len(grid), 5, replace=False)]                             # duplicate triangles
    flipped = dup[:2, ::-1]                                                         # and reversed ones
    degen = np.array([[3, 3, 7], [8, 9, 8], [10, 10, 10]])                          # repeated vertices
    rand = rng.integers(0, n_vertices, size=(n_tris, 3))
    t = np.vstack([grid, extra, dup, flipped, degen, rand])
    return t[rng.permutation(len(t))]


@pytest.mark.parametrize("packed", [True, False])
@pytest.mark.parametrize("seed", range(6))
def test_edge_table_equals_the_old_one_and_a_dictionary(seed, packed, monkeypatch):
    """Both sorts (packed int64 keys, and the stable argsort for meshes too large to pack)."""
    if not packed:
        monkeypatch.setattr(edges_module, "PACK_BITS", 0)
    rng = np.random.default_rng(seed)
    nv = 40 + 10 * seed
    t = _random_soup(rng, nv, 30 * seed)
    new = edge_table(t, nv)
    old = old_mesh_edges(t)
    ref = _reference_table(t)
    assert len(new) == len(old) == len(ref)
    np.testing.assert_array_equal(rows(new), rows(old))
    np.testing.assert_array_equal(rows(new), ref)
    counts = np.bincount(np.minimum(new.a, new.b).astype(np.int64) * nv + np.maximum(new.a, new.b))
    assert counts.max() >= 3                             # the soup has non-manifold edges
    assert np.any(new.f1 < 0) and np.any(new.f1 >= 0)


def test_edge_table_order_puts_appended_faces_last():
    """Faces appended after the others (another mesh) add their entries after the others', so
    samplers that walk the table in order see the same edges first (the far-triangle test)."""
    rng = np.random.default_rng(5)
    t = _random_soup(rng, 50, 40)
    more = np.vstack([t, [[60, 61, 62], [61, 63, 62]]])
    e0, e1 = edge_table(t, 64), edge_table(more, 64)
    n = len(e0)
    for f in ("a", "b", "q", "f0", "f1"):
        np.testing.assert_array_equal(getattr(e1, f)[:n], getattr(e0, f))
    assert len(e1) == n + 5
