"""Exact soft shadows of a polygonal area light: the analytic reference of the penumbra term
(issue 12; DESIGN §6).

Scene (all planes horizontal): a diffuse floor ``z = 0`` of albedo ``ρ``; a convex polygonal
light ``L`` in the plane ``z = z_L`` emitting downwards with uniform radiance ``Le``; a convex
black occluder ``O`` in the plane ``z = z_O`` (``0 < z_O < z_L``), parallel to the light.  The
camera sees only the floor.

**Irradiance (Lambert's formula).**  For a planar polygon ``Q`` with corners ``q_k`` seen from
``x`` with unit normal ``n``,

    Φ(Q) = ∫_Q cosθ_x cosθ_y / r² dA_y = ½ Σ_k γ_k ⟨n, (v_k × v_{k+1}) / |v_k × v_{k+1}|⟩,

``v_k = (q_k − x)/|q_k − x|``, ``γ_k`` the angle between ``v_k`` and ``v_{k+1}``; positive for
corners counter-clockwise about the polygon normal pointing away from ``x``.  Seen from a floor
point ``x`` the occluder covers, in the light's plane, its central projection
``P(x) = x + k (O − x)``, ``k = (z_L − x_z)/(z_O − x_z)``: convex, so

    E(x) = Le [Φ(L) − Φ(L ∩ P(x))]

with ``L ∩ P(x)`` by Sutherland–Hodgman clipping, exact per point.  ``dE/dp`` is a central
difference of the exact ``E`` at fixed ``x`` (step 1e-5; checked against the Reynolds line
integral to 4e-11 in the derivation notes).

**Pixels.**  ``I_j = ∫ h_j(s) (ρ/π) E(x(s)) ds`` with the tent ``h_j``: the image is cut into
the cells between pixel centres (where ``h_j`` is bilinear), each integrated by adaptive 4×4
Gauss–Legendre (a cell is split in four until its children agree with it to ``tol`` per unit
area, up to ``max_level``).  At ``tol = 1e-5``, 3 levels the 32×32 ``dI/dp`` is within 2e-5
(relative RMS) of a 7-level reference.

Motions: the occluder translating (``"occluder"``) and the light scaling about its centre
(``"light_size"``: ``L(p) = c + (1 + (p − p0))(L0 − c)``, an area light whose size is
animated).  :meth:`SoftShadowScene.scene_at` is the same scene as a :class:`core.scene.Scene`
with an :class:`core.scene.AreaLight` of the shape's size (square) or an emitting polygon
mesh (any convex polygon).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .camera import PinholeCamera
from .scene import AreaLight, Camera, FDStates, Material, Mesh, Scene


def projected_solid_angle(x: np.ndarray, n: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """``Φ(Q)`` (M,) of planar polygons ``Q`` (M,K,3) from points ``x`` (M,3) with unit normals
    ``n``; rows with fewer corners repeat their last one (a zero-length edge adds nothing)."""
    v = Q - x[:, None, :]
    v = v / np.linalg.norm(v, axis=2, keepdims=True)
    w = np.roll(v, -1, axis=1)
    c = np.cross(v, w)
    sin = np.linalg.norm(c, axis=2)
    gamma = np.arctan2(sin, np.einsum("mkd,mkd->mk", v, w))
    proj = np.einsum("mkd,md->mk", c, np.broadcast_to(n, x.shape)) / np.where(sin > 0, sin, np.inf)
    return 0.5 * np.sum(gamma * proj, axis=1)


def clip_halfplane(P: np.ndarray, cnt: np.ndarray, a: np.ndarray, b: np.ndarray):
    """The part of polygons ``P`` (M,K,2) with ``cnt`` corners left of the lines ``a → b``
    (Sutherland–Hodgman step), padded by repeating the last corner."""
    M, K, _ = P.shape
    k = np.arange(K)[None, :]
    valid = k < cnt[:, None]
    nxt = np.where(cnt[:, None] > 0, (k + 1) % np.maximum(cnt[:, None], 1), 0)
    Q = np.take_along_axis(P, nxt[..., None], axis=1)
    d = (b - a)[:, None, :]

    def side(X):
        return d[..., 0] * (X[..., 1] - a[:, None, 1]) - d[..., 1] * (X[..., 0] - a[:, None, 0])

    sp, sq = side(P), side(Q)
    inp, inq = sp >= 0, sq >= 0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = sp / (sp - sq)
    X = P + np.where(np.isfinite(t), t, 0.0)[..., None] * (Q - P)
    cand = np.stack([X, Q], axis=2).reshape(M, 2 * K, 2)
    keep = np.stack([(inp != inq) & valid, inq & valid], axis=2).reshape(M, 2 * K)
    cnt2 = keep.sum(axis=1)
    Kmax = max(int(cnt2.max()) if M else 0, 1)
    pos = np.cumsum(keep, axis=1) - 1
    rows = np.broadcast_to(np.arange(M)[:, None], keep.shape)
    out = np.zeros((M, Kmax, 2))
    out[rows[keep], pos[keep]] = cand[keep]
    last = out[np.arange(M), np.maximum(cnt2 - 1, 0)]
    pad = np.arange(Kmax)[None, :] >= cnt2[:, None]
    return np.where(pad[..., None], last[:, None, :], out), cnt2


def polygon(n_sides: int, radius: float, centre=(0.0, 0.0), angle: float = 0.0) -> np.ndarray:
    """A regular counter-clockwise polygon (n,2) of circumradius ``radius``."""
    t = angle + 2 * np.pi * np.arange(n_sides) / n_sides
    return np.column_stack([centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)])


_GX, _GW = np.polynomial.legendre.leggauss(4)
_GX, _GW = 0.5 * (_GX + 1), 0.5 * _GW


def tent_cubature(g, W: int, H: int, tol: float, max_level: int) -> np.ndarray:
    """``∫ h_j(s) g(s) ds`` (H,W) for every pixel with the tent filter, adaptive cubature over
    the cells between pixel centres (module docstring)."""
    ii, rr = np.meshgrid(np.arange(-1, W), np.arange(-1, H))
    bi, br = ii.ravel(), rr.ravel()
    x0, y0 = bi + 0.5, br + 0.5
    size = np.ones(len(x0))

    def quad(x0, y0, size, bi, br):
        px = x0[:, None, None] + size[:, None, None] * _GX[None, :, None]
        py = y0[:, None, None] + size[:, None, None] * _GX[None, None, :]
        px, py = np.broadcast_arrays(px, py)
        ww = (size[:, None, None] ** 2) * _GW[None, :, None] * _GW[None, None, :]
        gv = g(np.column_stack([px.ravel(), py.ravel()])).reshape(px.shape) * ww
        fx, fy = px - (bi[:, None, None] + 0.5), py - (br[:, None, None] + 0.5)
        return np.stack([np.sum(gv * (1 - fx) * (1 - fy), axis=(1, 2)), np.sum(gv * fx * (1 - fy), axis=(1, 2)),
                         np.sum(gv * (1 - fx) * fy, axis=(1, 2)), np.sum(gv * fx * fy, axis=(1, 2))], axis=1)

    acc = np.zeros((H + 2, W + 2))

    def add(vals, bi, br):
        for k, (di, dr) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):
            np.add.at(acc, (br + dr + 1, bi + di + 1), vals[:, k])

    est = quad(x0, y0, size, bi, br)
    level = 0
    while len(x0):
        level += 1
        h = 0.5 * size
        cx = np.concatenate([x0, x0 + h, x0, x0 + h])
        cy = np.concatenate([y0, y0, y0 + h, y0 + h])
        ch, cbi, cbr = np.tile(h, 4), np.tile(bi, 4), np.tile(br, 4)
        child = quad(cx, cy, ch, cbi, cbr)
        n = len(x0)
        csum = child[:n] + child[n:2 * n] + child[2 * n:3 * n] + child[3 * n:]
        done = (np.abs(csum - est).max(axis=1) <= tol * size ** 2) | (level >= max_level)
        add(csum[done], bi[done], br[done])
        keep = np.flatnonzero(~done)
        sel = np.concatenate([keep, keep + n, keep + 2 * n, keep + 3 * n])
        x0, y0, size, bi, br, est = cx[sel], cy[sel], ch[sel], cbi[sel], cbr[sel], child[sel]
    return acc[1:-1, 1:-1]


@dataclass
class SoftShadowScene:
    """Floor, parallel polygonal light and occluder, camera; how they move with ``p``."""

    name: str
    light: np.ndarray                  # (K,2) counter-clockwise, in the plane z = z_light
    z_light: float
    Le: float                          # emitted radiance (white)
    occluder: np.ndarray               # (J,2) counter-clockwise, in the plane z = z_occ
    z_occ: float
    rho: np.ndarray                    # floor albedo (3,)
    motion: str = "occluder"
    V_occ: np.ndarray = field(default_factory=lambda: np.array([0.3, 0.1, 0.1]))
    width: int = 32
    height: int = 32
    floor_half: float = 20.0
    p0: float = 0.0

    def camera(self) -> Camera:
        """Looks down at the shadow; sees neither the occluder nor the light."""
        C = np.array([0.0, -4.5, 2.0])
        fwd = np.array([0.0, 0.2, 0.0]) - C
        fwd /= np.linalg.norm(fwd)
        right = np.cross(fwd, [0, 0, 1.0])
        right /= np.linalg.norm(right)
        m = np.eye(4)
        m[:3, :3] = np.column_stack([right, np.cross(right, fwd), -fwd])
        m[:3, 3] = C
        return Camera(lens=70.0, resolution_x=self.width, resolution_y=self.height, matrix_world=m)

    @property
    def light_centre(self):
        return self.light.mean(axis=0)

    def light_at(self, p) -> np.ndarray:
        if self.motion == "light_size":
            c = self.light_centre
            return c + (1 + (p - self.p0)) * (self.light - c)
        return self.light

    def occluder_at(self, p):
        if self.motion == "occluder":
            return self.occluder + (p - self.p0) * self.V_occ[:2], self.z_occ + (p - self.p0) * self.V_occ[2]
        return self.occluder, self.z_occ

    # -------------------------------------------------------------- exact values
    def irradiance(self, x: np.ndarray, p: float | None = None, chunk: int = 4000) -> np.ndarray:
        """Exact ``E(x)`` (M,) at floor points ``x`` (M,3), normal +z."""
        p = self.p0 if p is None else p
        L = self.light_at(p)
        O, zo = self.occluder_at(p)
        zl = self.z_light
        n = np.array([0.0, 0.0, 1.0])
        out = np.empty(len(x))
        for i0 in range(0, len(x), chunk):
            xs = x[i0:i0 + chunk]
            M = len(xs)
            full = projected_solid_angle(xs, n, np.broadcast_to(np.column_stack([L, np.full(len(L), zl)]),
                                                                  (M, len(L), 3)))
            k = (zl - xs[:, 2]) / (zo - xs[:, 2])
            Px = xs[:, None, :2] + k[:, None, None] * (O[None] - xs[:, None, :2])
            lo, hi = L.min(axis=0), L.max(axis=0)
            miss = np.any((Px.max(axis=1) < lo) | (Px.min(axis=1) > hi), axis=1)
            ins = np.ones((M, len(L)), bool)
            for j in range(len(O)):
                a, b = Px[:, j], Px[:, (j + 1) % len(O)]
                ins &= ((b[:, 0] - a[:, 0])[:, None] * (L[None, :, 1] - a[:, None, 1])
                        - (b[:, 1] - a[:, 1])[:, None] * (L[None, :, 0] - a[:, None, 0])) >= 0
            covered = ins.all(axis=1)
            hidden = np.where(covered, full, 0.0)
            part = np.flatnonzero(~miss & ~covered)
            if len(part):
                Q = np.broadcast_to(L, (len(part),) + L.shape).copy()
                cnt = np.full(len(part), len(L))
                for j in range(len(O)):
                    Q, cnt = clip_halfplane(Q, cnt, Px[part, j], Px[part, (j + 1) % len(O)])
                Q3 = np.concatenate([Q, np.full(Q.shape[:2] + (1,), zl)], axis=2)
                hidden[part] = np.where(cnt >= 3, projected_solid_angle(xs[part], n, Q3), 0.0)
            out[i0:i0 + chunk] = self.Le * (full - hidden)
        return out

    def dE_dp(self, x: np.ndarray, h: float = 1e-5) -> np.ndarray:
        return (self.irradiance(x, self.p0 + h) - self.irradiance(x, self.p0 - h)) / (2 * h)

    def image(self, what: str = "dIdp", tol: float = 1e-5, max_level: int = 3) -> np.ndarray:
        """Per-pixel ``I_j`` (``"I"``) or ``dI_j/dp`` (``"dIdp"``), (H,W,3)."""
        cam = PinholeCamera(self.camera())

        def g(s):
            d = cam.ray_directions(s)
            t = -cam.C[2] / np.where(d[:, 2] < 0, d[:, 2], -np.inf)
            x = cam.C + t[:, None] * d
            hit = (d[:, 2] < 0) & (np.abs(x[:, 0]) < self.floor_half) & (np.abs(x[:, 1]) < self.floor_half)
            out = np.zeros(len(s))
            if hit.any():
                out[hit] = self.irradiance(x[hit]) if what == "I" else self.dE_dp(x[hit])
            return out / np.pi

        return tent_cubature(g, cam.width, cam.height, tol, max_level)[..., None] * self.rho

    # -------------------------------------------------------------- the scene
    def scene_at(self, p: float, emitter: str = "area") -> Scene:
        """The scene at ``p`` with velocities: the light as an area light (``"area"``; a square
        or rectangle light only) or as an emitting polygon mesh (``"mesh"``)."""
        F = self.floor_half
        floor = Mesh("Floor", [[-F, -F, 0], [F, -F, 0], [F, F, 0], [-F, F, 0]], [[0, 1, 2], [0, 2, 3]])
        O, zo = self.occluder_at(p)
        Vo = np.tile(self.V_occ, (len(O), 1)) if self.motion == "occluder" else np.zeros((len(O), 3))
        occ = Mesh("Occluder", np.column_stack([O, np.full(len(O), zo)]),
                   [[0, k, k + 1] for k in range(1, len(O) - 1)], material=np.ones(len(O) - 2, int), velocity=Vo)
        mats = [Material("floor", albedo=self.rho), Material("black", albedo=np.zeros(3))]
        L = self.light_at(p)
        c = self.light_centre
        kw = {}
        if emitter == "area":
            e0, e1 = L[1] - L[0], L[3] - L[0]
            su, sv = np.linalg.norm(e0), np.linalg.norm(e1)
            if len(L) != 4 or abs(e0 @ e1) > 1e-12 * su * sv:
                raise ValueError("an area light needs a rectangular light polygon")
            M = np.eye(4)
            M[:3, 0], M[:3, 1] = np.append(e0 / su, 0), np.append(e1 / sv, 0)
            M[:3, 2] = np.cross(M[:3, 0], M[:3, 1])         # emits along −Z: down when the corners turn CCW
            M[:3, 3] = [c[0], c[1], self.z_light]
            grow = 1.0 if self.motion == "light_size" else 0.0
            kw["area_lights"] = [AreaLight("Light", matrix_world=M, shape="RECTANGLE", size=su, size_y=sv,
                                           d_size=grow * su / (1 + (p - self.p0)),
                                           d_size_y=grow * sv / (1 + (p - self.p0)),
                                           power=self.Le * np.pi, normalize=False)]   # radiance P/π: fixed as it grows
        else:
            V = (L - c) / (1 + (p - self.p0)) if self.motion == "light_size" else np.zeros_like(L)
            Lm = Mesh("Panel", np.column_stack([L, np.full(len(L), self.z_light)]),
                      [[0, k + 1, k] for k in range(1, len(L) - 1)], material=np.full(len(L) - 2, 2),
                      velocity=np.column_stack([V, np.zeros(len(L))]))
            mats.append(Material("emit", albedo=np.zeros(3), emission=np.full(3, self.Le)))
            occ_list = [floor, occ, Lm]
            return Scene(self.camera(), occ_list, mats, p0=p)
        return Scene(self.camera(), [floor, occ], mats, p0=p, **kw)

    def scene(self, fd_step: float | None = None, emitter: str = "area") -> Scene:
        s = self.scene_at(self.p0, emitter)
        if fd_step is not None:
            s.fd_states = FDStates(fd_step, self.scene_at(self.p0 - fd_step, emitter),
                                   self.scene_at(self.p0 + fd_step, emitter))
        return s


def square_scene(motion: str = "occluder", light_side: float = 1.0, width: int = 32, height: int = 32):
    """Square light (side ``light_side``) at z = 3 over a floor; square occluder of side 0.7
    turned by 0.3 rad at z = 1.5 (its corners cross the light's edges generically)."""
    half = light_side / 2
    light = np.array([[-half, -half], [half, -half], [half, half], [-half, half]]) + [0.1, 0.0]
    occ = polygon(4, 0.7 / np.sqrt(2), (0.0, 0.0), 0.3 + np.pi / 4)
    return SoftShadowScene(f"square_{motion}", light, 3.0, 6.0, occ, 1.5, np.array([0.8, 0.6, 0.4]), motion,
                           width=width, height=height)
