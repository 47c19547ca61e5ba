"""The curves where moving surfaces pass through each other (core.crossings)."""
import numpy as np

from core import crossings
from core.analytic import crossing_quad
from core.scene import Camera, Material, Mesh, Scene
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
    return crossings.segments(st, crossings.piercings(st, near[1])) if near is not None else None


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
