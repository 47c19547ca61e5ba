"""Pinhole camera that matches Blender's render exactly (DESIGN §2).

Image coordinates ``s = (s_x, s_y)`` are in pixels, ``s_x`` along columns from the left edge,
``s_y`` along rows *downward* from the top edge; pixel (row ``i``, column ``c``) has its centre
at ``(c + 0.5, i + 0.5)``.  Images are stored top row first, as EXR stores them.

Blender's view plane (``BKE_camera_params_compute_viewplane``, and Cycles'
``blender_camera_viewplane``, which agrees): with ``W×H`` pixels of aspect ``a_x:a_y``,

* the fit is HORIZONTAL if ``a_x W ≥ a_y H`` under AUTO, else as set;
* the sensor size is ``sensor_height`` only for an explicit VERTICAL fit, else ``sensor_width``;
* ``ycor = a_y / a_x``; ``viewfac = W`` for a horizontal fit, ``ycor·H`` for a vertical one;
* one pixel spans ``pixsize = sensor / (lens · viewfac)`` in x at unit depth, ``ycor·pixsize``
  in y; the shift moves the plane by ``shift · viewfac`` x-pixels.

So a camera-space direction (camera looks along −Z, +Y up) of pixel position ``s`` is

    q = ( (s_x − W/2 + shift_x·viewfac)·pixsize,  ((H/2 − s_y)·ycor + shift_y·viewfac)·pixsize,  −1 ).

The camera's rotation is ``matrix_world``'s 3×3 part with its scale removed (as Cycles does).
"""
from __future__ import annotations

import numpy as np

from . import vec
from .dual import Dual, lift, param
from .scene import Camera


def _unit_columns(m, dm):
    """Columns of ``m`` normalised, and the derivative of that normalisation along ``dm``."""
    n = np.linalg.norm(m, axis=0)
    u = m / n
    du = dm / n - u * (np.sum(u * dm, axis=0) / n)
    return u, du


class PinholeCamera:
    """Rays, projection and projection derivatives of a :class:`core.scene.Camera`."""

    def __init__(self, cam: Camera):
        self.cam = cam
        self.width, self.height = int(cam.resolution_x), int(cam.resolution_y)
        W, H = self.width, self.height
        ax, ay = cam.pixel_aspect_x, cam.pixel_aspect_y
        fit = cam.sensor_fit
        if fit == "AUTO":
            fit = "HORIZONTAL" if ax * W >= ay * H else "VERTICAL"
        sensor = cam.sensor_height if cam.sensor_fit == "VERTICAL" else cam.sensor_width
        self.ycor = ay / ax
        self.viewfac = W if fit == "HORIZONTAL" else self.ycor * H
        self.sensor = sensor
        self.R, self.dR = _unit_columns(cam.matrix_world[:3, :3], cam.d_matrix_world[:3, :3])
        self.C = cam.matrix_world[:3, 3].copy()
        self.dC = cam.d_matrix_world[:3, 3].copy()
        # pixsize = sensor / (lens · viewfac); d log pixsize / dp = −lens'/lens
        self.pixsize = sensor / (cam.lens * self.viewfac)
        self.dlog_pixsize = -cam.d_lens / cam.lens
        # principal point (pixel coordinates of the optical axis) and its rate (a shift moving)
        self.cx = 0.5 * W - cam.shift_x * self.viewfac
        self.cy = 0.5 * H + cam.shift_y * self.viewfac / self.ycor
        self.dc = np.array([-cam.d_shift_x * self.viewfac, cam.d_shift_y * self.viewfac / self.ycor])
        self.fx = 1.0 / self.pixsize                     # px per unit tangent, along x
        self.fy = 1.0 / (self.pixsize * self.ycor)       # px per unit tangent, along y
        #: the camera rotates or zooms: directions (the background) move in the image
        self.turns = bool(np.any(self.dR != 0) or cam.d_lens != 0 or np.any(self.dc != 0))

    # ----------------------------------------------------------------- rays
    def ray_directions(self, s: np.ndarray) -> np.ndarray:
        """Unit world-space directions through image points ``s`` (N,2): ``R q / |q|`` with
        ``q = ((s_x − c_x)/f_x, (c_y − s_y)/f_y, −1)``, by components (no (N,3) @ (3,3))."""
        qx = (s[:, 0] - self.cx) * (1.0 / self.fx)
        qy = (self.cy - s[:, 1]) * (1.0 / self.fy)
        d = np.empty((len(s), 3))
        R = self.R
        for j in range(3):
            o = d[:, j]
            np.multiply(qx, R[j, 0], out=o)
            o += qy * R[j, 1]
            o -= R[j, 2]
        inv = vec.norm(d)
        np.divide(1.0, inv, out=inv)
        d *= inv[:, None]
        return d

    def clip_interval(self, d: np.ndarray):
        """``(tnear, tfar)`` (N,) along unit directions ``d`` of the clipping planes, which are
        at depths ``clip_start`` and ``clip_end`` along the optical axis (as in Cycles:
        ``t = depth / cos θ_c``); ``(None, None)`` when the camera does not clip."""
        if not self.cam.clips:
            return None, None
        cos_c = np.maximum(vec.dot(d, self.forward), 1e-300)
        return self.cam.clip_start / cos_c, self.cam.clip_end / cos_c

    # ----------------------------------------------------------------- projection
    def to_camera(self, X: np.ndarray) -> np.ndarray:
        return vec.apply(X - self.C, self.R)

    def project(self, X: np.ndarray):
        """Image points ``s`` (N,2) of world points ``X`` and their depth ``z = −q_z`` (N,)."""
        q = self.to_camera(X)
        z = -q[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.stack([self.cx + self.fx * q[:, 0] / z, self.cy - self.fy * q[:, 1] / z], axis=1)
        return s, z

    def image_velocity(self, X: np.ndarray, V: np.ndarray) -> np.ndarray:
        """``ṡ = d/dp π_p(X(p))`` (N,2) in px per unit p for points moving with velocity ``V``.

        ``q = Rᵀ(X − C)`` gives ``q̇ = Ṙᵀ(X − C) + Rᵀ(V − Ċ)``; with ``f = 1/pixsize``,
        ``s_x = c_x + f_x q_x/z``, so ``ṡ_x = f_x (q̇_x/z + q_x ż/z²) + ḟ_x q_x/z + ċ_x`` (``ż = −q̇_z``)
        and likewise for ``s_y`` (sign flipped, rows go down), ``ċ`` the principal point's rate
        when the shift moves (``c_x = W/2 − shift_x·viewfac``, ``c_y = H/2 + shift_y·viewfac/ycor``).
        """
        Xc = X - self.C
        q = vec.apply(Xc, self.R)
        qd = vec.apply(Xc, self.dR)
        qd += vec.apply(V - self.dC, self.R)
        z, zd = -q[:, 2], -qd[:, 2]
        tx, ty = q[:, 0] / z, q[:, 1] / z
        txd = qd[:, 0] / z - tx * zd / z
        tyd = qd[:, 1] / z - ty * zd / z
        k = -self.dlog_pixsize          # d log f / dp
        return np.stack([self.fx * (txd + k * tx) + self.dc[0], -self.fy * (tyd + k * ty) + self.dc[1]], axis=1)

    def dpi_dA(self, X: np.ndarray, n: np.ndarray) -> np.ndarray:
        """``|dπ/dA|`` in px²/m²: image area per surface area at ``X`` with unit normal ``n``.

        ``f_x f_y |cos θ_s| / (r² cos³ θ_c)`` (DESIGN §3), ``θ_s`` between ``n`` and the ray,
        ``θ_c`` between the ray and the optical axis.
        """
        Xc = X - self.C
        r2 = np.sum(Xc * Xc, axis=1)
        r = np.sqrt(r2)
        cos_s = np.abs(np.sum(Xc * n, axis=1)) / r
        cos_c = -vec.dot(Xc, self.R[:, 2]) / r
        return self.fx * self.fy * cos_s / (r2 * cos_c ** 3)

    # ----------------------------------------------------------------- on duals
    def pose(self, pk):
        """Camera centre, rotation and focal scale as duals along the parameter tangents ``pk``."""
        return (param(self.C, self.dC, pk), param(self.R, self.dR, pk),
                param(1.0, -self.dlog_pixsize, pk))

    def _camera_dual(self, X, pk):
        """``X − C`` (values, (M,3)) and its tangents (K,M,3), and the camera-space ``q`` with its
        tangents: ``q̇ = Ẋ_c R + pk·(X_c Ṙ)``, ``Ẋ_c = Ẋ − pk·Ċ`` (the camera's motion along the
        parameter tangents ``pk``)."""
        X = lift(X)
        Xc = X.v - self.C
        K = len(pk) if pk is not None else (0 if X.d is None else len(X.d))
        dXc = np.zeros((K,) + Xc.shape) if X.d is None else X.d
        if pk is not None and np.any(self.dC):
            dXc = dXc - np.multiply.outer(pk, self.dC)[:, None, :]
        q = vec.apply(Xc, self.R)
        dq = vec.apply(dXc, self.R)
        if pk is not None and np.any(self.dR):
            dq += np.multiply.outer(pk, vec.apply(Xc, self.dR))
        return Xc, dXc, q, dq

    def project_dual(self, X, pk, _cd=None):
        """:meth:`project` on duals: ``s`` (N,2) following ``X`` and the camera's own motion.

        With ``t = q_xy / z`` (``z = −q_z``): ``ṫ = (q̇_xy + t q̇_z)/z`` and ``s_x = c_x + f_x κ t_x``,
        ``s_y = c_y − f_y κ t_y`` with the focal scale ``κ = 1`` at ``p0``, ``κ̇ = −d log pixsize``,
        and the principal point's rate ``ċ`` where the shift moves."""
        _, _, q, dq = self._camera_dual(X, pk) if _cd is None else _cd
        inv_z = -1.0 / q[:, 2]
        tx, ty = q[:, 0] * inv_z, q[:, 1] * inv_z
        dtx = (dq[:, :, 0] + tx * dq[:, :, 2]) * inv_z
        dty = (dq[:, :, 1] + ty * dq[:, :, 2]) * inv_z
        if pk is not None and self.dlog_pixsize != 0:
            kd = -self.dlog_pixsize
            dtx += np.multiply.outer(pk * kd, tx)
            dty += np.multiply.outer(pk * kd, ty)
        dtx *= self.fx
        dty *= -self.fy
        if pk is not None and np.any(self.dc):
            dtx += (pk * self.dc[0])[:, None]
            dty += (pk * self.dc[1])[:, None]
        return Dual(self.cx + self.fx * tx, dtx), Dual(self.cy - self.fy * ty, dty)

    def view_duals(self, X, n, pk):
        """``(s_x, s_y, |dπ/dA|)`` on duals (:meth:`project_dual`, :meth:`dpi_dA_dual`) from one
        camera-space transform of ``X``."""
        cd = self._camera_dual(X, pk)
        return self.project_dual(X, pk, cd) + (self.dpi_dA_dual(X, n, pk, cd),)

    def dpi_dA_dual(self, X, n, pk, _cd=None):
        """:meth:`dpi_dA` on duals (``n`` the face normal, dual as well).

        ``f_x f_y |cos θ_s| / (r² cos³ θ_c) = f_x f_y κ² |⟨X_c, n⟩| / b³`` with ``b = −⟨X_c, R_z⟩``
        the depth (``cos θ_s = |⟨X_c, n⟩|/r``, ``cos θ_c = b/r``), so ``d log|dπ/dA| =
        2κ̇ + ȧ/a − 3ḃ/b`` with ``a = ⟨X_c, n⟩``."""
        n = lift(n)
        Xc, dXc, q, dq = self._camera_dual(X, pk) if _cd is None else _cd
        a = vec.dot(Xc, n.v)
        da = vec.dot_each(dXc, n.v)
        if n.d is not None:
            da += vec.dot_each(n.d, Xc)
        b = -q[:, 2]
        f = (self.fx * self.fy) * np.abs(a) / (b * b * b)
        dlog = np.multiply(da, 1.0 / a, out=da)
        dlog += dq[:, :, 2] * (3.0 / b)               # − 3 ḃ/b with ḃ = −q̇_z
        if pk is not None and self.dlog_pixsize != 0:
            dlog -= np.multiply.outer(pk * (2.0 * self.dlog_pixsize), np.ones(len(a)))
        return Dual(f, dlog * f)

    @property
    def forward(self) -> np.ndarray:
        return -self.R[:, 2]
