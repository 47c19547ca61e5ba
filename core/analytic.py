"""Analytic test scenes with exact per-pixel ``dI/dp`` (DESIGN §6).

A planar polygon ``Q(p)`` of constant radiance ``E`` over a background of radiance ``B`` gives
``I_j(p) = B + (E − B) ∫_{π(Q(p))} h_j(s) ds``.  By Reynolds' theorem in the image plane,

    dI_j/dp = (E − B) ∮_{∂π(Q)} h_j(s) ⟨u(s), n(s)⟩ dl,

with ``u`` the image velocity of the material point of the edge at ``s`` and ``n`` the outward
image normal.  A projected edge is a straight segment; the integrand is smooth between the
half-integer lines ``s_x, s_y ∈ ℤ + ½`` where the tent has its kinks, so the segment is cut
there and each piece is integrated by 5-point Gauss–Legendre (exact to ~1e-12 per piece).

The scenes: an emitting square moving in x and moving in depth over black (interior term only),
and a black square moving over an emitting background (boundary term only).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .camera import PinholeCamera
from .film import Film
from .scene import Camera, FDStates, Material, Mesh, PointLight, Scene, SunLight

_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W


def polygon_flux(cam: PinholeCamera, X: np.ndarray, V: np.ndarray, weight=None) -> np.ndarray:
    """``∮ h_j ⟨u, n⟩ f dl`` for the planar world polygon with corners ``X`` (K,3) moving with
    corner velocities ``V`` (K,3), seen by ``cam`` (the polygon must be in front of it); ``f`` is
    ``weight(points) → (N, C)`` at the world points of the edges (1 if None).  (H, W, C)."""
    C = 1 if weight is None else np.shape(weight(X[:1]))[1]
    film = Film(cam.width, cam.height, 1)
    acc = film.new_image(C + 1)
    acc[:, C] = 1.0                       # exact quadrature: the weight is 1
    s, z = cam.project(X)
    if np.any(z <= 0):
        raise ValueError("the polygon must lie in front of the camera")
    area2 = np.sum(s[:, 0] * np.roll(s[:, 1], -1) - np.roll(s[:, 0], -1) * s[:, 1])
    orient = 1.0 if area2 > 0 else -1.0
    K = len(X)
    for k in range(K):
        a, b = k, (k + 1) % K
        e = s[b] - s[a]
        length = float(np.hypot(*e))
        if length == 0:
            continue
        n = orient * np.array([e[1], -e[0]]) / length
        # cut the image segment where it crosses the tent's kink lines (half-integers)
        cuts = [0.0, 1.0]
        for c in (0, 1):
            if e[c] != 0:
                lo, hi = sorted((s[a, c], s[b, c]))
                ks = np.arange(np.ceil(lo - 0.5), np.floor(hi - 0.5) + 1) + 0.5
                cuts.extend(((ks - s[a, c]) / e[c]).tolist())
        cuts = np.unique(np.clip(cuts, 0, 1))
        t0, dt = cuts[:-1], np.diff(cuts)
        tau = (t0[:, None] + dt[:, None] * _GL_X[None]).ravel()
        wq = (dt[:, None] * _GL_W[None]).ravel() * length
        # image parameter τ -> material parameter t on the world edge (perspective division)
        t = tau * z[a] / (tau * z[a] + (1 - tau) * z[b])
        Xt = (1 - t)[:, None] * X[a] + t[:, None] * X[b]
        Vt = (1 - t)[:, None] * V[a] + t[:, None] * V[b]
        st = (1 - tau)[:, None] * s[a] + tau[:, None] * s[b]
        un = cam.image_velocity(Xt, Vt) @ n
        inside = (st[:, 0] > -1) & (st[:, 0] < cam.width + 1) & (st[:, 1] > -1) & (st[:, 1] < cam.height + 1)
        idx, w, _, _ = film.footprint(st[inside])
        f = np.ones((int(inside.sum()), 1)) if weight is None else weight(Xt[inside])
        film.splat(acc[:, :C], idx, w, (wq * un)[inside, None] * f)
    return film.finish(acc)


@dataclass
class AnalyticScene:
    """A scene as a function of ``p`` with its exact ``dI/dp`` at ``p0``."""

    name: str
    at: Callable[[float], Scene]          # the scene state at p (velocities filled in)
    p0: float
    exact: Callable[[], np.ndarray]       # (H, W, 3) exact dI/dp at p0
    what: str = ""

    def scene(self, fd_step: float | None = None) -> Scene:
        """The state at ``p0``; with ``fd_step``, the ``fd`` states at ``p0 ± h`` attached."""
        s = self.at(self.p0)
        if fd_step is not None:
            s.fd_states = FDStates(fd_step, self.at(self.p0 - fd_step), self.at(self.p0 + fd_step))
        return s


def _look_down_camera(width, height, height_above=4.0, lens=50.0):
    m = np.eye(4)
    m[2, 3] = height_above
    return Camera(lens=lens, resolution_x=width, resolution_y=height, matrix_world=m, name="Camera")


SQUARE_KINDS = {
    # kind: (emitting square?, velocity, what)
    "x": (True, "translate", "emitting square moving in x over black (interior term only)"),
    "depth": (True, "depth", "emitting square moving in depth over black (interior term only)"),
    "occluder": (False, "translate", "black square moving over an emitting background (boundary term only)"),
    "occluder_rotate": (False, "rotate", "black square turning about its centre over an emitter (boundary only)"),
    "occluder_depth": (False, "depth", "black square moving towards the camera over an emitter (boundary only)"),
    "camera": (False, "camera", "black square, still, over an emitter; the camera moves and rolls (boundary only)"),
    "border": (False, "translate", "black square crossing the image border, moving, over an emitter"),
    "pixel_edges": (False, "translate", "black square with its edges on pixel borders, moving, over an emitter"),
}


def moving_square(kind: str = "x", width: int = 32, height: int = 32) -> AnalyticScene:
    """A unit square in the plane z = 0 under a camera at z = 4 looking down (see
    :data:`SQUARE_KINDS`): an emitter over black, or a black square over an emitting background,
    moving as the kind says (translation, depth, rotation, or the camera itself)."""
    emitter, motion, what = SQUARE_KINDS[kind]
    E = np.array([1.0, 0.5, 0.25])
    cam0 = _look_down_camera(width, height)
    if kind == "pixel_edges":
        # corners on pixel borders: s = 10 and 20 px (at z = 0, 4 m below the camera)
        pc = PinholeCamera(cam0)
        xs = (np.array([10.0, 20.0]) - pc.cx) / pc.fx * 4.0
        ys = (pc.cy - np.array([10.0, 20.0])) / pc.fy * 4.0
        corners = np.array([[xs[0], ys[1]], [xs[1], ys[1]], [xs[1], ys[0]], [xs[0], ys[0]]])
    else:
        a = 0.3
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        centre = [-1.3, 0.2] if kind == "border" else [0.1, 0.05]
        corners = (np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]) @ R.T) + centre
    X0 = np.column_stack([corners, np.zeros(4)])
    V = np.zeros((4, 3))
    if motion == "translate":
        V[:] = [0.5, 0.2, 0.0] if not emitter else [0.5, 0.0, 0.0]
    elif motion == "depth":
        V[:] = [0.0, 0.0, 1.0]
    elif motion == "rotate":
        w = 0.7
        V = np.cross([0, 0, w], X0 - X0.mean(axis=0))
    dC = np.array([0.3, -0.2, 0.4]) if motion == "camera" else np.zeros(3)
    roll = 0.25 if motion == "camera" else 0.0
    p0 = 0.0

    def camera(p):
        m = cam0.matrix_world.copy()
        a = roll * (p - p0)
        m[:3, :3] = [[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]
        m[:3, 3] += (p - p0) * dC
        dm = np.zeros((4, 4))
        dm[:3, :3] = roll * np.array([[-np.sin(a), -np.cos(a), 0], [np.cos(a), -np.sin(a), 0], [0, 0, 0]])
        dm[:3, 3] = dC
        return Camera(lens=cam0.lens, resolution_x=width, resolution_y=height, matrix_world=m, d_matrix_world=dm)

    def at(p):
        mesh = Mesh("Square", X0 + (p - p0) * V, [[0, 1, 2], [0, 2, 3]], velocity=V)
        mat = Material("Emitter" if emitter else "Black", albedo=np.zeros(3),
                       emission=E if emitter else np.zeros(3))
        return Scene(camera(p), [mesh], [mat], background=np.zeros(3) if emitter else E, p0=p)

    def exact():
        flux = polygon_flux(PinholeCamera(camera(p0)), X0, V)
        return flux * (E if emitter else -E)

    return AnalyticScene(f"square_{kind}", at, p0, exact, what)


def shadow_square(width: int = 32, height: int = 32, light: str = "point") -> AnalyticScene:
    """A black square occluder moving parallel to a diffuse floor under a point light (or a
    sun), out of the camera's view: only its shadow moves (shadow-edge term only).

    Point light: the shadow is the occluder's central projection from the light onto the floor,
    scaled by ``λ = z_l / (z_l − z_o)`` and moving with ``λ V``; so
    ``dI_j/dp = −∮ h_j L_lit ⟨u, n⟩ dl`` along the shadow's projected outline,
    ``L_lit = (ρ/π)(P/4π) cos θ / r²``.  Sun of direction ``d``: the parallel projection
    ``x + d (−z_o/d_z)``, moving with ``V``, and the constant ``L_lit = (ρ/π) E cos θ``.
    """
    rho, P = np.array([0.8, 0.6, 0.4]), 300.0
    sun_d = np.array([0.15, 0.05, -1.0]); sun_d /= np.linalg.norm(sun_d)
    E_sun = 3.0
    zl = np.array([0.2, 0.1, 4.0])
    zo = 1.5
    c, s_ = np.cos(0.3), np.sin(0.3)
    R = np.array([[c, -s_], [s_, c]])
    sq = (np.array([[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]]) @ R.T)
    X0 = np.column_stack([sq, np.full(4, zo)])
    V = np.tile([0.3, 0.1, 0.0], (4, 1))
    p0 = 0.0
    m = np.eye(4)
    fwd = np.array([0.0, 5.5, -0.8]); fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0, 0, 1.0]); right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    m[:3, :3] = np.column_stack([right, up, -fwd])
    m[:3, 3] = [0.0, -5.0, 0.8]

    def camera():
        return Camera(lens=80.0, resolution_x=width, resolution_y=height, matrix_world=m)

    def at(p):
        floor = Mesh("Floor", [[-20, -20, 0], [20, -20, 0], [20, 20, 0], [-20, 20, 0]], [[0, 1, 2], [0, 2, 3]])
        occ = Mesh("Occluder", X0 + (p - p0) * V, [[0, 1, 2], [0, 2, 3]], material=[1, 1], velocity=V)
        lights = {"point_lights": [PointLight("Light", zl, P)]} if light == "point" else \
            {"sun_lights": [SunLight("Sun", sun_d, E_sun)]}
        return Scene(camera(), [floor, occ], [Material("floor", albedo=rho), Material("black", albedo=np.zeros(3))],
                     p0=p, **lights)

    def exact():
        cam = PinholeCamera(camera())
        if light == "sun":
            S = X0 + sun_d * (-zo / sun_d[2])
            L = (rho / np.pi) * E_sun * -sun_d[2]
            return -polygon_flux(cam, S, V, lambda x: np.broadcast_to(L, (len(x), 3)))
        lam = zl[2] / (zl[2] - zo)
        S = zl + (X0 - zl) * lam

        def L_lit(x):
            to = zl - x
            r2 = np.sum(to * to, axis=1)
            return (rho / np.pi) * (P / (4 * np.pi)) * (to[:, 2] / np.sqrt(r2) / r2)[:, None]

        return -polygon_flux(cam, S, lam * V, L_lit)

    return AnalyticScene("shadow_square" if light == "point" else "sun_shadow_square", at, p0, exact,
                         f"square occluder moving over a floor lit by a {light} light, out of view "
                         "(shadow-edge term only)")


def _clip_above(X: np.ndarray) -> np.ndarray:
    """The polygon ``X`` (K,3) cut to ``z ≥ 0`` (Sutherland–Hodgman), corners in order."""
    out = []
    for k in range(len(X)):
        a, b = X[k], X[(k + 1) % len(X)]
        if a[2] >= 0:
            out.append(a)
        if (a[2] >= 0) != (b[2] >= 0):
            out.append(a + a[2] / (a[2] - b[2]) * (b - a))
    return np.array(out)


def crossing_quad(width: int = 32, height: int = 32) -> AnalyticScene:
    """An emitting square tilted 50° about x, sinking into (and sliding over) an emitting floor
    of another radiance, under a camera looking down: the curve where the two cross moves over
    both materials and lies on no mesh edge (:mod:`core.crossings`).  The image is the floor's
    radiance ``L_B`` but where the square's part above the floor, ``Q(p) = A(p) ∩ {z ≥ 0}``, is
    seen, so ``dI_j/dp = (L_A − L_B) ∮_{∂π(Q)} h_j ⟨u, n⟩ dl`` (:func:`polygon_flux`) with the
    corners of ``Q`` moving as they do: the square's own with it, the two on the floor along
    the square's edges (their velocities by a central difference of the exact corners, to
    ~1e-9)."""
    L_A, L_B = np.array([1.0, 0.5, 0.25]), np.array([0.1, 0.3, 0.6])
    a = np.radians(50.0)
    sq = np.array([[-0.5, -0.5, 0.0], [0.5, -0.5, 0.0], [0.5, 0.5, 0.0], [-0.5, 0.5, 0.0]])
    R = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    X0 = sq @ R.T + [0.05, 0.1, 0.12]
    V = np.tile([0.25, 0.1, -0.4], (4, 1))
    p0 = 0.0
    cam = _look_down_camera(width, height, lens=35.0)

    def at(p):
        quad = Mesh("Square", X0 + (p - p0) * V, [[0, 1, 2], [0, 2, 3]], material=[1, 1], velocity=V)
        floor = Mesh("Floor", [[-3, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0]], [[0, 1, 2], [0, 2, 3]],
                     velocity=np.zeros((4, 3)))
        mats = [Material("Floor", albedo=np.zeros(3), emission=L_B), Material("Square", albedo=np.zeros(3), emission=L_A)]
        return Scene(cam, [floor, quad], mats, background=np.zeros(3), p0=p)

    def exact():
        h = 1e-6
        Q = _clip_above(X0)
        VQ = (_clip_above(X0 + h * V) - _clip_above(X0 - h * V)) / (2 * h)
        return polygon_flux(PinholeCamera(cam), Q, VQ) * (L_A - L_B)

    return AnalyticScene("crossing_quad", at, p0, exact,
                         "emitting square sinking into an emitting floor: the crossing curve moves")


ANALYTIC_SCENES = {f"square_{k}": (lambda k=k: moving_square(k)) for k in SQUARE_KINDS}
ANALYTIC_SCENES["shadow_square"] = shadow_square
ANALYTIC_SCENES["sun_shadow_square"] = lambda: shadow_square(light="sun")
ANALYTIC_SCENES["crossing_quad"] = crossing_quad
