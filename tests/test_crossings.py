"""The curves where moving surfaces pass through each other (core.crossings)."""
import numpy as np

from core import crossings
from core.analytic import crossing_quad
from core.scene import Camera, Material, Mesh, PointLight, Scene
from core.state import SceneState


def _cube_on_floor(z, velocity, turn=0.0):
    """A unit cube centred at height ``z`` (turned by ``turn`` about z) over a 4 × 4 floor."""
    s = 0.5
    c, t = np.cos(turn), np.sin(turn)
    v = np.array([(-s, -s, -s), (s, -s, -s), (s, s, -s), (-s, s, -s),
                  (-s, -s, s), (s, -s, s), (s, s, s), (-s, s, s)]) @ np.array([[c, t, 0], [-t, c, 0], [0, 0, 1]])
    v = v + [0.1, 0.05, z]
    quads = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    tri = [t for a, b, cc, d in quads for t in ((a, b, cc), (a, cc, d))]
    cube = Mesh("Cube", v, tri, velocity=np.broadcast_to(np.asarray(velocity, float), (8, 3)).copy())
    floor = Mesh("Floor", [(-2, -2, 0), (2, -2, 0), (2, 2, 0), (-2, 2, 0)], [(0, 1, 2), (0, 2, 3)],
                 velocity=np.zeros((4, 3)))
    cam = Camera(matrix_world=np.array([[1, 0, 0, 0], [0, 0, -1, -6], [0, 1, 0, 1], [0, 0, 0, 1.0]]))
    return SceneState(Scene(camera=cam, meshes=[floor, cube], materials=[Material()]))


def _segments(st):
    near = crossings.near_moving(st.geom)
    return crossings.segments(st, crossings.piercings(st, near[1]), near[1]) if near is not None else None


def test_the_crossing_curve_of_a_cube_sunk_into_a_floor_is_its_outline_at_the_floor():
    """A cube sunk 0.2 into a floor (its walls across the floor's diagonal) and moving: the
    crossing segments lie on the floor, on one Cube and one Floor triangle each, and add up to
    the cube's outline there, 4 m, whatever the cube's turn; a cube clear of the floor, resting
    on it, or not moving has none."""
    for turn in (0.0, 0.4):
        st = _cube_on_floor(0.3, [0.2, 0.1, 0.5], turn)
        seg = _segments(st)
        g = st.geom
        assert len(seg) >= 8 and seg.dropped == 0
        np.testing.assert_allclose(np.r_[seg.a[:, 2], seg.b[:, 2]], 0.0, atol=1e-12)
        assert set(g.owner[seg.fa]) == {0} and set(g.owner[seg.fb]) == {1}
        assert abs(np.linalg.norm(seg.b - seg.a, axis=1).sum() - 4.0) < 1e-9
    for st in (_cube_on_floor(1.0, [0.0, 0.0, 1.0]), _cube_on_floor(0.5, [1.0, 0.0, 0.0]),
               _cube_on_floor(0.3, [0.0, 0.0, 0.0])):
        seg = _segments(st)
        assert seg is None or len(seg) == 0


def test_the_curve_moves_as_the_two_planes_make_it():
    """On a square tilted 50° sinking into (and sliding over) a floor, the curve's velocity
    across itself is the finite difference of where the crossing line is at p ± h; a cube moving
    straight up leaves its crossing curve where it is (its walls slide along themselves)."""
    a = crossing_quad()
    st = SceneState(a.scene())
    seg = _segments(st)
    g = st.geom
    x = 0.5 * (seg.a + seg.b)
    xdot = crossings.curve_velocity(g, seg.fa, seg.fb, x)
    h = 1e-6
    line = []
    for p in (-h, h):
        q = SceneState(a.at(p)).geom
        quad = q.vertices[q.triangles[q.owner == 1]].reshape(-1, 3)
        # the crossing line of the moved square with z = 0: its points x with ⟨n, x − c⟩ = 0, z = 0
        n = q.face_normal[np.flatnonzero(q.owner == 1)[0]]
        c = quad.mean(axis=0)
        line.append((n, c))
    (n0, c0), (n1, c1) = line
    # the moved line's offset along the square's normal at x (within the floor): the normal speed
    speed = (np.dot(n1, x.T - c1[:, None]) - np.dot(n0, x.T - c0[:, None])) / (2 * h)
    np.testing.assert_allclose(-speed, xdot @ n0, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(xdot[:, 2], 0.0, atol=1e-12)          # it stays on the floor
    st = _cube_on_floor(0.3, [0.0, 0.0, 0.5])
    seg = _segments(st)
    xdot = crossings.curve_velocity(st.geom, seg.fa, seg.fb, 0.5 * (seg.a + seg.b))
    np.testing.assert_allclose(xdot, 0.0, atol=1e-12)


def _square_through_a_wall(p, width=20, height=15):
    """A diffuse square turned 35° about z, sinking (+y) into a diffuse wall at y = 1, both hidden
    from the camera and casting no shadow, over a diffuse floor the camera sees, a point light
    in front: the crossing is seen only through the floor's bounce."""
    a = np.radians(35.0)
    sq = np.array([[-0.6, 0.0, -0.6], [0.6, 0.0, -0.6], [0.6, 0.0, 0.6], [-0.6, 0.0, 0.6]])
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    V = np.tile([0.0, 0.5, 0.0], (4, 1))
    X = sq @ R.T + [0.0, 1.0, 0.9] + p * V
    m = np.eye(4)
    m[:3, 3] = [0.0, -0.3, 3.5]
    hidden = dict(visible_camera=False, visible_shadow=False)
    floor = Mesh("Floor", [[-3, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0]], [[0, 1, 2], [0, 2, 3]], velocity=np.zeros((4, 3)))
    wall = Mesh("Wall", [[-3, 1, 0], [3, 1, 0], [3, 1, 3], [-3, 1, 3]], [[0, 1, 2], [0, 2, 3]], material=[1, 1],
                velocity=np.zeros((4, 3)), **hidden)
    square = Mesh("Square", X, [[0, 1, 2], [0, 2, 3]], material=[2, 2], velocity=V, **hidden)
    return Scene(Camera(lens=30.0, resolution_x=width, resolution_y=height, matrix_world=m), [floor, wall, square],
                 [Material("floor", albedo=np.full(3, 0.8)), Material("wall", albedo=np.array([0.2, 0.4, 0.7])),
                  Material("square", albedo=np.array([0.9, 0.5, 0.1]))],
                 point_lights=[PointLight("Light", np.array([0.3, -1.5, 2.5]), 300.0)], p0=p)


def test_the_crossing_seen_through_a_bounce_is_in_the_bounce_boundary(monkeypatch):
    """The square sinking into the wall, seen only through the floor's bounce
    (:func:`core.secondary.crossing_boundary`): grad_total at 512 spp against the mean of two
    finite differences of 4096 spp (5×5-block relative L2; the two are 0.22 apart, so their mean
    is good to about 0.11) is 0.09, and 0.83 without the crossing term; the report lists the
    curve as covered.  (The square's top corner lies on the wall's diagonal: segments found from
    the piercing points alone missed the piece through the corner's other triangle.)"""
    from core import secondary
    from core.pipeline import compute
    from core.scene import FDStates

    def blocks(g, b=5):
        H, W = g.shape[:2]
        return g[:H // b * b, :W // b * b].reshape(H // b, b, W // b, b, 3).sum((1, 3))

    def rel(g, r):
        return float(np.sqrt(np.sum((blocks(g) - blocks(r)) ** 2) / np.sum(blocks(r) ** 2)))

    h = 0.01
    fd = []
    for seed in (11, 12):
        sc = _square_through_a_wall(0.0)
        sc.fd_states = FDStates(h, _square_through_a_wall(-h), _square_through_a_wall(h))
        fd.append(compute(sc, estimators=("FD",), spp=4096, seed=seed, max_bounces=1).passes["grad_fd"])
    ref = 0.5 * (fd[0] + fd[1])
    # one thread: the term monkeypatched away below must be away in every process
    r = compute(_square_through_a_wall(0.0), estimators=("TOTAL",), spp=512, seed=3, max_bounces=1, sample_split="SPP",
                threads=1)
    with_term = rel(r.passes["grad_total"], ref)
    assert any("'Square' and 'Wall'" in c and "first bounce" in c for c in r.report["boundary"]["coverage"]["covered"])
    monkeypatch.setattr(secondary, "crossing_boundary", lambda state, segs, v0, n, *a: np.zeros((n, 3)))
    without = rel(compute(_square_through_a_wall(0.0), estimators=("TOTAL",), spp=512, seed=3, max_bounces=1,
                          sample_split="SPP", threads=1).passes["grad_total"], ref)
    print(f"\ncrossing through a bounce: grad_total vs fd {with_term:.3f}, without the term {without:.3f}, "
          f"fd seed-to-seed {rel(fd[0], fd[1]):.3f}")
    assert with_term < 0.2 and without > 2.5 * with_term, (with_term, without)


def test_a_subset_bvh_finds_what_the_whole_one_finds_on_its_triangles():
    """:meth:`core.tracer.Tracer.with_subset` (the crossings' BVH of the other meshes) builds a
    small subset on its own vertices: its hits are the subset's triangles, at the distances the
    whole scene's BVH gives where it hits them first."""
    rng = np.random.default_rng(4)
    st = _cube_on_floor(0.3, [0.0, 0.0, 0.5])
    g, tr = st.geom, st.tracer
    sub = np.flatnonzero(g.owner == 1)[:5]                 # 5 of the cube's 12 triangles
    which = tr.with_subset("test:cube5", sub)
    o = rng.uniform(-3, 3, (4000, 3)) + [0.0, 0.0, 3.0]
    d = rng.normal(size=(4000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    hs, ha = tr.intersect(o, d, which=which), tr.intersect(o, d)
    assert hs.hit.any() and set(hs.prim[hs.hit]) <= set(sub)
    both = ha.hit & np.isin(ha.prim, sub)
    np.testing.assert_array_equal(hs.prim[both], ha.prim[both])
    np.testing.assert_allclose(hs.t[both], ha.t[both], rtol=0, atol=1e-12)


def _glowing_square_through_a_wall(p, wall_shadow=True):
    """The square of :func:`_square_through_a_wall` an emitter, the point light gone; the wall
    casting shadows (or not: then next-event estimation sees the square through it)."""
    sc = _square_through_a_wall(p)
    sc.materials[2] = Material("square", albedo=np.zeros(3), emission=np.array([2.0, 1.0, 0.5]))
    sc.meshes[1].visible_shadow = wall_shadow
    sc.point_lights = []
    return sc


def test_the_direct_light_of_an_emitter_passing_through_a_surface_is_in_the_boundary(monkeypatch):
    """A glowing square sinking into a wall that casts shadows, no bounce: the floor's direct
    light from it ends at the crossing (:func:`core.secondary.crossing_boundary` with the
    emission met, which no penumbra term samples).  grad_total at 512 spp against the mean of two
    2048-spp finite differences (5×5 blocks): 0.04, and 0.91 without the term (0.026 against two
    of 4096 spp, which are 0.025 apart).  With the wall casting no shadow the square lights the
    floor through it: no crossing is sampled, and grad_total is as close (0.016).  (With a point light beside, whose shadows
    both cast, 0.30 remains near the wall's base: the shadows at a crossing are not covered.)"""
    from core import secondary
    from core.pipeline import compute
    from core.scene import FDStates
    from core.settings import Settings

    def blocks(g, b=5):
        H, W = g.shape[:2]
        return g[:H // b * b, :W // b * b].reshape(H // b, b, W // b, b, 3).sum((1, 3))

    def rel(g, r):
        return float(np.sqrt(np.sum((blocks(g) - blocks(r)) ** 2) / np.sum(blocks(r) ** 2)))

    h, out = 0.01, {}
    for shadow in (True, False):
        def at(p):
            return _glowing_square_through_a_wall(p, shadow)
        fd = []
        for seed in (11, 12):
            sc = at(0.0)
            sc.fd_states = FDStates(h, at(-h), at(h))
            fd.append(compute(sc, estimators=("FD",), spp=2048, seed=seed).passes["grad_fd"])
        ref = 0.5 * (fd[0] + fd[1])
        r = compute(at(0.0), estimators=("TOTAL",), spp=512, seed=3, sample_split="SPP", threads=1)
        out[shadow] = rel(r.passes["grad_total"], ref)
        segs = secondary.crossing_segments(SceneState(at(0.0)), Settings())
        assert (segs is not None) == shadow
        if shadow:
            assert any("emitting surface" in c for c in r.report["boundary"]["coverage"]["covered"])
    monkeypatch.setattr(secondary, "crossing_boundary", lambda state, segs, v0, n, *a: np.zeros((n, 3)))
    sc = _glowing_square_through_a_wall(0.0)
    fd = []
    for seed in (11, 12):
        sc.fd_states = FDStates(h, _glowing_square_through_a_wall(-h), _glowing_square_through_a_wall(h))
        fd.append(compute(sc, estimators=("FD",), spp=2048, seed=seed).passes["grad_fd"])
    without = rel(compute(_glowing_square_through_a_wall(0.0), estimators=("TOTAL",), spp=512, seed=3,
                          sample_split="SPP", threads=1).passes["grad_total"], 0.5 * (fd[0] + fd[1]))
    print(f"\nglowing square through a wall: grad_total vs fd {out[True]:.3f} (without the term {without:.3f});"
          f" the wall casting no shadow {out[False]:.3f}")
    assert out[True] < 0.1 and out[False] < 0.1 and without > 0.5, (out, without)


def test_warp_says_it_leaves_the_crossing_curve_out():
    """grad_warp's area form is built on mesh edges: on the square sinking into the floor it
    leaves the crossing out (0.64 off the exact gradient at 64 spp, grad_total 0.02), and a
    warning says so."""
    from core.pipeline import compute
    a = crossing_quad()
    r = compute(a.scene(), estimators=("TOTAL", "WARP"), spp=64, seed=3)
    exact = a.exact()
    rel = {k: float(np.sqrt(np.mean((r.passes[k] - exact) ** 2) / np.mean(exact ** 2))) for k in ("grad_total", "grad_warp")}
    print(f"\ncrossing_quad: {rel}")
    assert any("not in grad_warp" in w and "'Floor' and 'Square'" in w for w in r.report["warnings"])
    assert rel["grad_total"] < 0.05 and rel["grad_warp"] > 0.1, rel


def test_a_box_resting_on_the_floor_within_float32_noise_only_touches_it():
    """A box rotated 90° about x resting on the floor (an imported Y-up model): float32's
    cos 90° = −4.4e-8 puts two bottom corners 2.2e-8 under the floor.  Before, that made 5
    crossing segments along the bottom outline, which the silhouette sampler already covers:
    grad_total was 0.79 off grad_fd in 8×8-block L2 on the add-on (0.12 unrotated, the noise).
    Now a triangle reaching less than its face offset through the other's plane only touches it;
    a box really sunk by 1e-5 still crosses."""
    for noise, crossing in ((2.2e-8, False), (-2.2e-8, False), (1e-5, True)):
        st = _cube_on_floor(0.5, [0.5, 0.0, 0.0], turn=0.4)
        v = st.scene.meshes[1].vertices.copy()
        v[:4, 2] = [noise, noise, -noise, -noise]
        st = SceneState(Scene(camera=st.scene.camera, meshes=[st.scene.meshes[0],
                              Mesh("Cube", v, st.scene.meshes[1].triangles, velocity=st.scene.meshes[1].velocity)],
                              materials=[Material()]))
        seg = _segments(st)
        found = seg is not None and len(seg) > 0
        assert found == crossing, (noise, None if seg is None else len(seg))


def test_with_a_bounce_the_report_warns_that_the_interior_term_is_heavy_tailed_at_a_crossing():
    """Two spheres passing through each other, both moving, one bounce: a bounce between the two
    surfaces near their crossing curve makes the interior term's derivative of the geometry
    factor grow as 1/r (r to the curve), as at a sliding contact.  Measured: grad_interior's
    seed-to-seed spread 0.87 of the gradient at 64 spp and 0.50 at 256 (0.021 and 0.015 with the
    spheres 2 m apart), grad_total 0.20–0.60 off fd.  Before, no warning said so; now the pair is
    named.  No bounce, or the spheres apart: no such warning."""
    from core.pipeline import compute

    def scene(gap):
        v, t = _sphere()
        ms = [Mesh("A", 0.7 * v + [-0.45 - gap, 0, 0.8], t, velocity=np.tile([-0.4, 0.0, 0.2], (len(v), 1))),
              Mesh("B", 0.6 * v + [0.45 + gap, 0, 0.8], t, velocity=np.tile([0.4, 0.1, 0.0], (len(v), 1)))]
        cam = Camera(resolution_x=16, resolution_y=12,
                     matrix_world=np.array([[1, 0, 0, 0], [0, 0, -1, -6], [0, 1, 0, 0.8], [0, 0, 0, 1.0]]))
        return Scene(camera=cam, meshes=ms, materials=[Material()],
                     point_lights=[PointLight("L", np.array([1.5, -1.5, 3.0]), 800.0)])

    def warned(gap, bounces):
        r = compute(scene(gap), estimators=("TOTAL",), spp=2, seed=1, max_bounces=bounces, sample_split="SPP", threads=1)
        return [w for w in r.report["warnings"] if "heavy-tailed" in w and "pass through each other" in w]
    w = warned(0.0, 1)
    assert len(w) == 1 and "'A' and 'B'" in w[0], w
    assert not warned(0.0, 0) and not warned(1.0, 1)


def _sphere(n_u=16, n_v=8):
    """A closed UV sphere of radius 1: vertices, triangles."""
    v = [(0, 0, 1)] + [(np.sin(np.pi * i / n_v) * np.cos(2 * np.pi * j / n_u), np.sin(np.pi * i / n_v) * np.sin(2 * np.pi * j / n_u),
                        np.cos(np.pi * i / n_v)) for i in range(1, n_v) for j in range(n_u)] + [(0, 0, -1)]
    t = [(0, 1 + j, 1 + (j + 1) % n_u) for j in range(n_u)]
    for i in range(n_v - 2):
        for j in range(n_u):
            a, b = 1 + i * n_u + j, 1 + i * n_u + (j + 1) % n_u
            t += [(a, a + n_u, b + n_u), (a, b + n_u, b)]
    last, base = len(v) - 1, 1 + (n_v - 2) * n_u
    t += [(base + j, last, base + (j + 1) % n_u) for j in range(n_u)]
    return np.array(v, float), np.array(t)


def test_a_crossing_along_the_floors_mesh_edges_is_found_once_even_with_float32_noise():
    """A 2 m cube sunk 0.7 into a floor whose grid lines lie exactly under its walls: the curve
    runs along floor edges (of the floor triangles either side of each, the one inside has it).
    Its length is the outline, 8 m, exactly once, also with the floor's corners on those lines
    moved ±2e-8 across them.  Before, Embree's float32 hits there were −2e-8 outside the triangle
    reported and dropped (barycentrics ≥ −1e-9 were kept): 1.7–7.0 m of the 8 over 20 draws, and
    grad_total 0.72 off fd with the cube sliding (0.03 without the noise; 0.03 now).  (A first
    version of the touching tolerance, dropping triangles that reach less than it through the
    other's plane, lost the whole curve even without the noise.)"""
    xs = np.linspace(-2, 2, 5)
    X, Y = np.meshgrid(xs, xs)
    fv = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    ft = [t for i in range(4) for j in range(4)
          for t in ((i * 5 + j, i * 5 + j + 1, i * 5 + j + 6), (i * 5 + j, i * 5 + j + 6, i * 5 + j + 5))]
    s = 1.0
    v = np.array([(-s, -s, -s), (s, -s, -s), (s, s, -s), (-s, s, -s), (-s, -s, s), (s, -s, s), (s, s, s), (-s, s, s)]) + [0, 0, 0.3]
    quads = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    ct = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    cam = Camera(matrix_world=np.array([[1, 0, 0, 0], [0, 0, -1, -6], [0, 1, 0, 1], [0, 0, 0, 1.0]]))
    for noise, draw in [(0.0, 0)] + [(2e-8, k) for k in range(5)]:
        f = fv.copy()
        f[:, :2] += noise * np.random.default_rng(draw).choice([-1.0, 1.0], size=(len(f), 2)) * (np.abs(np.abs(f[:, :2]) - 1) < 1e-12)
        for vel in ([0.0, 0.0, 0.5], [0.3, 0.4, 0.0]):
            st = SceneState(Scene(camera=cam, meshes=[Mesh("Floor", f, ft, velocity=np.zeros_like(f)),
                                                      Mesh("Cube", v, ct, velocity=np.tile(vel, (8, 1)))],
                                  materials=[Material()]))
            seg = _segments(st)
            assert abs(np.linalg.norm(seg.b - seg.a, axis=1).sum() - 8.0) < 1e-6, (noise, vel)


def test_the_report_does_not_say_the_camera_sees_a_crossing_of_a_mesh_hidden_from_it():
    """A cube sunk into a floor and moving, hidden from the camera (Ray Visibility > Camera off)
    but casting shadows: the camera's crossing term has nothing (both sides must be seen).
    Before, the report listed "the moving curve … as the camera sees it ('Cube' and 'Floor')"
    as covered all the same (a sphere so hidden, sunk above its equator under a point light:
    grad_total 0.90 off fd, the shadow the curve casts on the floor); now it is not listed, and
    the shadow the curve casts is still among what is not covered."""
    from core.pipeline import compute
    for hidden in (False, True):
        st = _cube_on_floor(0.3, [0.2, 0.1, 0.5])
        sc = st.scene
        sc.meshes[1].visible_camera = not hidden
        sc.point_lights = [PointLight("L", np.array([0.5, -0.5, 3.0]), 800.0)]
        sc.camera.resolution_x, sc.camera.resolution_y = 16, 12
        cov = compute(sc, estimators=("TOTAL",), spp=2, seed=1, sample_split="SPP", threads=1).report["boundary"]["coverage"]
        said = any("as the camera sees it ('Cube' and 'Floor')" in c for c in cov["covered"])
        assert said == (not hidden), (hidden, cov["covered"])
        assert any("the shadow cast by the curve" in c for c in cov["not_covered"])


def test_mirror_image_crossings_are_not_taken_for_duplicates():
    """Two single-triangle plates (two meshes) sunk into a one-triangle floor along its
    diagonals, an X: each crosses the floor in one segment, the mirror image of the other's.
    The duplicate check (of a curve found from both triangles of an edge) sorted each coordinate
    of the two ends on its own, which maps (x0, y0)–(x1, y1) and (x0, y1)–(x1, y0) to one key: the
    second plate's whole crossing was dropped (1.8 m of 3.6).  Now the ends are ordered as points."""
    def plate(name, d):
        d = np.asarray(d, float) / np.linalg.norm(d)
        return Mesh(name, np.array([-1.2 * d + [0, 0, -0.3], 1.2 * d + [0, 0, -0.3], [0, 0, 0.9]]), [[0, 1, 2]],
                    velocity=np.tile([0.0, 0.0, 0.3], (3, 1)))
    floor = Mesh("Floor", [[-5, -3, 0], [5, -3, 0], [0, 5, 0]], [[0, 1, 2]], velocity=np.zeros((3, 3)))
    cam = Camera(matrix_world=np.array([[1, 0, 0, 0], [0, 0, -1, -6], [0, 1, 0, 1], [0, 0, 0, 1.0]]))
    st = SceneState(Scene(camera=cam, meshes=[floor, plate("P1", [1, 1, 0]), plate("P2", [1, -1, 0])], materials=[Material()]))
    seg = _segments(st)
    assert seg.dropped == 0 and len(seg) == 2
    assert abs(np.linalg.norm(seg.b - seg.a, axis=1).sum() - 3.6) < 1e-9


def _tilted_square(degrees, p=0.0):
    """A 2 m square tilted ``degrees`` about x through a floor, sinking."""
    th = np.radians(degrees)
    sq = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0.0]])
    R = np.array([[1, 0, 0], [0, np.cos(th), -np.sin(th)], [0, np.sin(th), np.cos(th)]])
    V = np.tile([0.0, 0.0, -0.02], (4, 1))
    square = Mesh("Square", sq @ R.T + [0.05, 0.3, 0.0] + p * V, [[0, 1, 2], [0, 2, 3]], velocity=V)
    floor = Mesh("Floor", [(-3, -3, 0), (3, -3, 0), (3, 3, 0), (-3, 3, 0)], [(0, 1, 2), (0, 2, 3)],
                 velocity=np.zeros((4, 3)))
    cam = Camera(matrix_world=np.array([[1, 0, 0, 0], [0, 0, -1, -6], [0, 1, 0, 1], [0, 0, 0, 1.0]]))
    return Scene(camera=cam, meshes=[floor, square], materials=[Material()])


def test_a_crossing_at_a_grazing_angle_is_named_as_not_sampled():
    """A square tilted 0.05° through a floor: the planes are too close to parallel for the curve
    to be placed (a review measured grad_total 0.998 off fd there), so the report names the pair
    as not covered and warns; at 1° the curve is sampled and nothing is said."""
    from core.pipeline import compute
    for degrees, named in ((0.05, True), (1.0, False)):
        r = compute(_tilted_square(degrees), estimators=("TOTAL",), spp=1, seed=1, sample_split="SPP")
        cov = r.report["boundary"]["coverage"]
        said = any("grazing angle" in c and "'Floor' and 'Square'" in c for c in cov["not_covered"])
        assert said == named and any("grazing angle" in w for w in r.report["warnings"]) == named, (degrees, cov)
        assert any("as the camera sees it" in c for c in cov["covered"]) != named
