"""Test scenes as functions of p (exact linear or rigid homotopies), shared by the core tests."""
import numpy as np

from core.scene import Camera, FDStates, Material, Mesh, PointLight, Scene, SunLight


def grid(n=6, size=16.0):
    u = np.linspace(-size / 2, size / 2, n + 1)
    X, Y = np.meshgrid(u, u)
    V = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    return V, np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])


def rot_z(a):
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


def lit_grid(kind: str, p: float, size=16.0, width=32, height=24) -> Scene:
    """A diffuse grid under a point light and a sun, seen from above; ``kind`` says what p moves:
    ``rotate`` (rigid spin of the tilted grid), ``deform`` (quadratic displacement, linear in p),
    ``scale``, ``camera`` (camera translates and turns), ``light`` (light position, power and
    albedo), ``static``.  Large ``size``: no silhouette in view, so the interior term is all."""
    V0, T = grid(size=size)
    tilt = np.array([[1, 0, 0], [0, np.cos(0.2), -np.sin(0.2)], [0, np.sin(0.2), np.cos(0.2)]])
    X, Vel = V0 @ tilt.T, np.zeros_like(V0)
    if kind == "rotate":
        w = 0.3
        X = X @ rot_z(w * p).T
        Vel = X @ np.array([[0, -w, 0], [w, 0, 0], [0, 0, 0]]).T
    elif kind == "deform":
        def f(V):
            return np.column_stack([0.05 * V[:, 0] * V[:, 1], 0.02 * V[:, 0] ** 2, 0.03 * V[:, 1] ** 2 - 0.02 * V[:, 0]])
        X, Vel = X + p * f(V0), f(V0)
    elif kind == "scale":
        X, Vel = X * (1 + 0.1 * p), X * 0.1
    m, dm = np.eye(4), np.zeros((4, 4))
    m[:3, 3] = [0.1, -0.2, 5]
    if kind == "camera":
        a = 0.1 * p
        m[:3, :3] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
        m[:3, 3] += p * np.array([0.2, 0.1, -0.3])
        dm[:3, :3] = 0.1 * np.array([[-np.sin(a), 0, np.cos(a)], [0, 0, 0], [-np.cos(a), 0, -np.sin(a)]])
        dm[:3, 3] = [0.2, 0.1, -0.3]
    lp, dlp, P, dP = np.array([0.5, 0.3, 2.0]), np.zeros(3), 300.0, 0.0
    rho, drho = np.array([0.7, 0.5, 0.3]), np.zeros(3)
    if kind == "light":
        dlp, dP, drho = np.array([0.4, -0.2, 0.3]), 50.0, np.array([0.1, 0, 0])
        lp, P, rho = lp + p * dlp, P + p * dP, rho + p * drho
    cam = Camera(resolution_x=width, resolution_y=height, matrix_world=m, d_matrix_world=dm, lens=30)
    sun = np.array([0.3, 0.1, -1]); sun /= np.linalg.norm(sun)
    return Scene(cam, [Mesh("Grid", X, T, velocity=Vel)], [Material("m", albedo=rho, d_albedo=drho)],
                 [PointLight("L", lp, P, d_position=dlp, d_power=dP)], [SunLight("S", sun, 1.0)], p0=p)


def with_fd(make, kind, h, p0=0.0) -> Scene:
    s = make(kind, p0)
    s.fd_states = FDStates(h, make(kind, p0 - h), make(kind, p0 + h))
    return s


def icosphere(subdivisions=0):
    """Unit icosphere: vertices (V,3) on the sphere, counter-clockwise (outward) triangles."""
    t = (1 + 5 ** 0.5) / 2
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
                  [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
                  [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(subdivisions):
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        mid = v[uniq].mean(axis=1)
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = inv.reshape(3, -1).T + len(v)          # midpoints of edges 01, 12, 20
        v = np.vstack([v, mid])
        a, b, c = f.T
        f = np.vstack([np.column_stack([a, m[:, 0], m[:, 2]]), np.column_stack([b, m[:, 1], m[:, 0]]),
                       np.column_stack([c, m[:, 2], m[:, 1]]), m])
    return v, f


def corner(kind: str, p: float, n=4, width=32, height=24) -> Scene:
    """A floor (y ≤ 0) meeting a wall (y = 0) along the x axis, seen from the front; light
    between them so light bounces from wall to floor.  ``kind``: ``tilt`` leans the wall back
    about the junction (the junction and every silhouette stay material-fixed, so the interior
    term is all of dI/dp), ``light`` moves the light."""
    u = np.linspace(-10, 10, n + 1)
    w = np.linspace(0, 10, n + 1)
    A, B = np.meshgrid(u, w)
    floor = np.column_stack([A.ravel(), -B.ravel(), np.zeros(A.size)])
    wall = np.column_stack([A.ravel(), np.zeros(A.size), B.ravel()])
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    quads = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    Vw = np.zeros_like(wall)
    if kind == "tilt":
        Vw = np.column_stack([np.zeros(len(wall)), 0.3 * wall[:, 2], np.zeros(len(wall))])
    m = np.eye(4)
    ang = np.deg2rad(75)
    m[:3, :3] = [[1, 0, 0], [0, np.cos(ang), -np.sin(ang)], [0, np.sin(ang), np.cos(ang)]]
    m[:3, 3] = [0.3, -7, 2.5]
    lp, dlp = np.array([0.5, -2.0, 3.0]), np.zeros(3)
    if kind == "light":
        dlp = np.array([0.5, 0.3, -0.2])
        lp = lp + p * dlp
    meshes = [Mesh("Floor", floor, quads[:, ::-1].copy()),
              Mesh("Wall", wall + p * Vw, quads, material=np.ones(len(quads), np.int32), velocity=Vw)]
    cam = Camera(resolution_x=width, resolution_y=height, matrix_world=m, lens=28)
    return Scene(cam, meshes, [Material("floor", albedo=[0.8, 0.8, 0.8]), Material("wall", albedo=[0.9, 0.4, 0.2])],
                 [PointLight("L", lp, 400, d_position=dlp)], p0=p)


def vertex_normals(V, T):
    """Area-weighted vertex normals as corner normals (T,3,3), unit length, like a smooth mesh's."""
    a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    fn = np.cross(b - a, c - a)
    n = np.zeros_like(V)
    for i in range(3):
        np.add.at(n, T[:, i], fn)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n[T]


def smooth_wave(p: float, h: float = 1e-6, with_dn: bool = True, width=32, height=24) -> Scene:
    """A smooth-shaded grid bent by a travelling wave (a Wave modifier's kind of motion) under a
    point light, seen from above with no silhouette in view: the interior term is all of dI/dp,
    and the shading normals bend with the surface.  ``d_corner_normals`` by a float64 central
    difference of the vertex normals at step ``h`` (exact to ~1e-10)."""
    V0, T = grid(n=12, size=8.0)

    def at(q):
        z = 0.35 * np.sin(1.3 * V0[:, 0] - 0.8 * q) * np.cos(0.7 * V0[:, 1])
        return V0 + np.column_stack([np.zeros_like(z), np.zeros_like(z), z])
    X = at(p)
    vel = (at(p + h) - at(p - h)) / (2 * h)
    n = vertex_normals(X, T)
    dn = (vertex_normals(at(p + h), T) - vertex_normals(at(p - h), T)) / (2 * h) if with_dn else None
    m = np.eye(4); m[:3, 3] = [0.2, -0.1, 6.0]
    cam = Camera(resolution_x=width, resolution_y=height, matrix_world=m, lens=45)
    mesh = Mesh("Wave", X, T, velocity=vel, corner_normals=n, smooth=np.ones(len(T), bool),
                d_corner_normals=dn)
    return Scene(cam, [mesh], [Material("m", albedo=[0.7, 0.6, 0.5])],
                 [PointLight("L", [1.5, 0.8, 3.0], 400)], p0=p)


def checker(n=8, m=6, seed=5):
    """A small random RGB image (rows bottom-up), values in [0.1, 0.9]."""
    return np.random.default_rng(seed).uniform(0.1, 0.9, (m, n, 3)).astype(np.float32)


def textured_glossy(kind: str, p: float, size=16.0, width=32, height=24) -> Scene:
    """``lit_grid``'s tilted grid with UVs and a textured Principled BSDF (Linear base colour in
    sRGB, Linear roughness, metallic 0.4) under a point light and a sun; ``kind`` says what p
    moves: ``deform``, ``rotate``, ``camera`` (as in lit_grid), ``mapping`` (the base-colour
    texture slides: a Mapping node's location), ``roughness`` / ``metallic`` (the node's values)."""
    from core.scene import Bsdf, Texture, TextureMap
    base = lit_grid(kind if kind in ("deform", "rotate", "camera") else "static", p, size, width, height)
    grid = base.meshes[0]
    V0, T = globals()["grid"](size=size)
    uv = (V0[:, :2] / size + 0.5)[T]                   # (T,3,2): the grid's own plane coordinates
    A = np.array([[2.0, 0.3, 0.0], [-0.2, 1.5, 0.0]])
    dA = np.zeros((2, 3))
    rough, metal, d_rough, d_metal = 0.35, 0.4, 0.0, 0.0
    if kind == "mapping":
        dA[:, 2] = [0.15, -0.1]
        A = A + p * dA
    elif kind == "roughness":
        d_rough = 0.3
        rough += p * d_rough
    elif kind == "metallic":
        d_metal = 0.5
        metal += p * d_metal
    maps = [TextureMap(0, "color", "Linear", "REPEAT", A, dA), TextureMap(1, "roughness", "Linear", "EXTEND")]
    bsdf = Bsdf("principled", color=[0.5, 0.5, 0.5], roughness=rough, metallic=metal, d_roughness=d_rough,
                d_metallic=d_metal, maps=maps if kind != "roughness" else maps[:1])
    rtex = np.random.default_rng(9).uniform(0.2, 0.7, (4, 5, 1)).astype(np.float32)
    mesh = Mesh("Grid", grid.vertices, grid.triangles, velocity=grid.velocity, uv=uv)
    return Scene(base.camera, [mesh], [Material("textured", bsdfs=[bsdf])], base.point_lights, base.sun_lights,
                 textures=[Texture("base", checker(), srgb=True), Texture("rough", rtex)], p0=p)


def scaled(s: Scene, k: float) -> Scene:
    """``s`` with positions, velocities and the camera scaled by ``k`` and point-light power by
    ``k²`` (the same images: every tolerance of the core is relative or in pixels)."""
    for m in s.meshes:
        m.vertices = m.vertices * k
        m.velocity = m.velocity * k
    s.camera.matrix_world = s.camera.matrix_world.copy()
    s.camera.matrix_world[:3, 3] *= k
    for light in s.point_lights:
        light.position = light.position * k
        light.power *= k * k
    return s
