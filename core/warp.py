"""WARP: the primary boundary term as an area integral ``∫ ∇·(f W) ds`` of a constructed warp
(DESIGN §3, §5; the seed's eq. 4 with the velocity its preface asks for; Bangaru et al. 2020,
warped-area sampling, written in material form).

**The identity.**  In the image, pixel ``j`` measures ``I_j = ∫ f ds`` with ``f = h_j(s) L(s)``.
``f`` is smooth on pieces ``Ω_r`` (what one face, or the background, shows) and jumps across
their borders: silhouettes, and the mesh's own edges where the shading jumps (creases, material
changes).  The interior term (:mod:`core.interior`) follows each piece's material with its
image velocity ``ṡ``; what it leaves out is, on every border, the border's velocity relative to
the material of the piece it bounds, ``⟨u_Γ − ṡ_r, n_r⟩`` (``n_r`` the outward normal of
``Ω_r``): zero where the border is a mesh edge of that piece's own surface, the silhouette's
motion over the surface it hides on the other side (DESIGN §5's ``⟨u_e − u_b, n_B⟩``).  For any
field ``W`` that is continuous (Lipschitz) on the closure of every piece and meets the
**boundary condition** ``⟨W, n_r⟩ = ⟨u_Γ − ṡ_r, n_r⟩`` on its border, the divergence theorem on
each piece gives

    Σ_r ∫_{Ω_r} ∇·(f W) ds = Σ_r ∮_{∂Ω_r} f ⟨u_Γ − ṡ_r, n_r⟩ dl = the boundary term,

with ``∇·(f W) = L ⟨∇h_j, W⟩ + h_j (⟨∇L, W⟩ + L ∇·W)`` taken pointwise inside the pieces (``h_j``
vanishes on the border of the extended image).  So ``grad_warp = interior + ∫ ∇·(f W)``, every
term an ordinary image sample: no edge sampling.  The seed took ``W`` = the path velocity, which
is zero relative to the material, so it met the boundary condition only where the border is the
material's own edge; ``warp_field`` shows ``ṡ + W``: the flow of the material, bent near each
moving silhouette to the silhouette's own image velocity.

**The construction.**  Candidate borders are segments in the image: projected mesh edges —
silhouettes seen from the camera (boundary edges and front/back transitions) and creases (faces
not coplanar unless both are smooth, different materials, a smooth face beside a flat one) of
meshes the camera sees, cut at a near plane — and, for every point, spot and sun light, the
hard shadow edges cast on the plane of each receiving face (:class:`ShadowEdges`).  With such
lights every edge between faces of different planes is a candidate, smooth or not (the pieces
are then planar, see below).  At a
sample ``s`` every candidate ``e`` within ``ρ`` (:data:`RADIUS_PX`) in the image has its closest
point ``b_e(s)`` (image parameter ``τ_e``) at distance ``d_e`` and a weight ``κ_e = (ρ/d_e − 1)²``
(C¹, zero from ``ρ`` on, ``~ρ²/d²`` as ``d → 0``).  With ``u_e(τ)`` the image velocity of the
border's own point at ``τ`` (the edge's material point, perspective-correct along the edge; for
a shadow edge the shadow point, moving with the light, the casting edge and the receiver's
plane) and ``ṡ(s)`` that of the sample's own material,

    W(s) = Σ_e κ_e (u_e(b_e(s)) − ṡ(s)) / (w_0 + Σ_e κ_e),     w_0 = 1.

Every term is continuous in ``s`` (closest points and distances are), so ``W`` is continuous on
each piece, zero beyond ``ρ`` of every candidate, and as ``s`` approaches a border point ``b`` of
candidate ``e`` it tends to ``u_e(b) − ṡ_r(b)``: the boundary condition, whichever side ``s`` is
on (on the occluder's side ``u_e(b) = ṡ_r(b)``: the edge is its own material, and ``W → 0``; on
a crease likewise).  No visibility is needed: a candidate that is no border there (an edge
hidden behind a surface, a shadow edge another caster hides) only adds a smooth bump to ``W``,
whose ``∫ ∇·(f W)`` is zero (noise, no bias).  Candidate sets may differ between pieces, never
within one: for a sample on a face of a planar piece (a flat face; any face when shadow edges
are candidates), edges wholly behind the face's plane are left out and shadow edges are those
on its plane (rules of the plane alone, the same on every face of a coplanar piece; between
pieces of different planes the edge is a candidate, ``W → 0`` on it from both sides, so ``W``
stays continuous where ``f`` is, across a smooth mesh's edges).  So the auxiliary rays of warped-area sampling are replaced by the closest
points of the candidates (silhouettes and creases binned in an image grid of cell ``ρ/2``).
Random auxiliary directions (Bangaru et al., Mitsuba 2's ``reparameterize_ray``) make ``W`` a
ratio of Monte Carlo sums that is discontinuous in ``s`` wherever an auxiliary ray crosses an
edge, which is why those estimators are only consistent; here every realisation is a valid warp,
so the estimate is unbiased.  ``∇·W`` is analytic: ``∇κ_e = κ'(d_e) (s − b_e)/d_e``,
``∇u_e = (du_e/dτ) ∇τ_e`` (``du_e/dτ`` on duals along the segment), and ``∇·ṡ = J̇ + D/Dp
log|dπ/dA|`` (the rate of the image area of the material at ``s``; for the background,
directions at unit distance, as :func:`core.interior.background_terms`).  ``∇L`` comes from one
dual pass with the camera vertex sliding along its face frame (``t1``, ``t2``, later vertices
fixed in area measure, as the seed's route, :mod:`core.pathwarp`), mapped to the image by the
inverse of ``∂s/∂t``; the background's by a central difference in the image (zero for a
constant world).  Only samples within ``ρ`` of a candidate, and whose radiance is not exactly
zero, do any of this work: they are traced again with their own random numbers, so they are
the same paths as the radiance's.

**Unbiased** for primary visibility and hard shadows (``max_bounces = 0``; point, spot and sun
lights of zero size), when every jump of ``f`` is on a candidate or farther than ``ρ`` from all
of them.  **Biased** where that fails:

* penumbrae of lights with a size, texture edges, the terminator offset's shadow, a spot cone's
  hard edge: a jump the construction does not know.
  Where it moves its own boundary term is missing (as in ``total`` for penumbrae); and within
  ``ρ`` of a candidate, even if it does not move, ``⟨W, n⟩ ≠ 0`` on it adds ``−∫ [f] ⟨W, n⟩ dl``;
* visibility between bounces (``max_bounces > 0``): the ``∇L`` of a bounce is taken with its
  visibility held (as :mod:`core.pathwarp` does), so occlusion changes along the slide are
  missed, and the borders seen by bounces are not candidates;
* the curve where a clipping plane cuts a surface, and edges cut at the near plane;
* a shadow caster that crosses a receiver's plane (part of its edge in front of the plane, part
  behind) casts no candidate on that plane.
Where two candidates meet or cross (a corner, a T-junction, a crease ending on a silhouette)
``W`` is bounded but has no single limit: a set of measure zero on the borders, no bias, but
``|∇·W| ~ 1/d`` there (noise).  Thin features are not missed (every edge is a candidate), but
a dense mesh puts many candidates in each cell (with hard-shadow lights every edge of a curved
mesh is one), and every receiving face pairs with every shadow-casting silhouette seen from each
light: the cost grows with both.
"""
from __future__ import annotations

import numpy as np

from . import vec
from .dual import Dual, matvec_rows
from .lights import SeedSlots
from .paths import contributions, dual_vertices, jacobian_rates, to_samples, trace_paths

#: band radius ρ in pixels: the warp is zero farther than this from every candidate edge
RADIUS_PX = 2.0
#: the image grid's cell, in units of ρ (smaller cells: fewer candidates tested per sample)
CELL_REL = 0.5
#: the weight of "no border" (W → 0 away from the candidates)
W0 = 1.0
#: near plane of an edge, relative to its larger depth (as core.boundary)
NEAR_REL = 1e-6
#: faces whose unit normals differ by less than this (1 − cos) are coplanar: no crease
COPLANAR = 1e-9
#: smallest distance to an edge, px (the weight is finite; s lies on an edge with probability 0)
D_MIN = 1e-9
#: image step of the background's central difference, px
BG_STEP = 1e-3
#: points along the candidates per run while the cell table is built (bounds its memory: about
#: 3 KB a point, 50 MB a run; the table itself, ~25 entries a candidate, stays)
CELL_POINTS = 1 << 14
#: (sample, candidate) pairs per chunk of :func:`warp_weights` at most (bounds its memory: a few
#: hundred bytes a pair; a dense mesh puts a hundred candidates within ρ of a sample)
PAIRS_MAX = 1 << 17

#: the dual pass's tangents: 0 material (D/Dp: ṡ, D log|dπ/dA|), 1-2 the camera vertex sliding
#: along its face frame, 3 the light vertices' slide (held, :class:`core.lights.SeedSlots`)
SLOTS = SeedSlots(eulerian=0, along=3, n=4)
PK = np.array([1.0, 0.0, 0.0, 0.0])


def borders_move(state) -> bool:
    """Whether any candidate border can move relative to the material beside it: a mesh or the
    camera moves, or a light casting hard shadows moves (otherwise ``W = 0`` everywhere and
    there is no warp work to do: DESIGN §8)."""
    if np.any(state.geom.velocity != 0) or state.camera.cam.moves:
        return True
    for _, _, light in state.lights.delta_lights():
        d = getattr(light, "d_position", None)
        if d is None:
            d = getattr(light, "d_direction", None)
        if d is not None and np.any(np.asarray(d) != 0):
            return True
    return False


def edges_of(state) -> "WarpEdges":
    """The :class:`WarpEdges` of ``state``, built on first use and kept in ``state.tables``
    (every render of the state in this process shares them: the sample-count pilot's and the
    run's; a worker keeps its own with its state)."""
    band = state.tables.get("warp_edges")
    if band is None:
        band = state.tables["warp_edges"] = WarpEdges(state)
    return band


def _kinds(i):
    return ("material", "t1", "t2", "none") if i == 0 else ("material",) + ("none",) * 3


class WarpEdges:
    """The candidate borders of one scene state, projected, in an image grid of cell ``ρ/2``."""

    def __init__(self, state, radius: float = RADIUS_PX):
        self.radius = rho = float(radius)
        self.cam = cam = state.camera
        self.geom = geom = state.geom
        self.face_offset = state.tracer.face_offset
        e = state.edges
        n = geom.face_normal
        two = e.f1 >= 0
        f1 = np.where(two, e.f1, e.f0)
        facing = vec.dot(n, geom.vertices[geom.triangles[:, 0]]) < vec.dot(n, cam.C) if len(n) else np.zeros(0, bool)
        sil = ~two | (facing[e.f0] != facing[f1])
        self.shadows = [ShadowEdges(state, fam, light) for fam, _, light in state.lights.delta_lights()]
        self.shadows = [sh for sh in self.shadows if len(sh)]
        #: every piece is a set of coplanar faces: with hard shadows, whose candidates are per
        #: plane, the edges between smooth faces of different planes are candidates too (W → 0
        #: on them, so it stays continuous where the per-face candidates change)
        self.planar = bool(self.shadows)
        # where the shading jumps: faces not coplanar unless both are smooth (their shading normals
        # are continuous across the edge), or another material
        bend = (vec.dot(n[e.f0], n[f1]) < 1.0 - COPLANAR) & (~(geom.smooth[e.f0] & geom.smooth[f1]) | self.planar)
        crease = two & (bend | (geom.material[e.f0] != geom.material[f1]) | (geom.smooth[e.f0] != geom.smooth[f1]))
        keep = np.flatnonzero((sil | crease) & geom.visible_camera[e.f0])
        A, B = geom.vertices[e.a[keep]], geom.vertices[e.b[keep]]
        VA, VB = geom.velocity[e.a[keep]], geom.velocity[e.b[keep]]
        zA, zB = -cam.to_camera(A)[:, 2], -cam.to_camera(B)[:, 2]
        near = np.maximum(NEAR_REL * np.maximum(zA, zB), cam.cam.clip_start)
        front = (zA > near) | (zB > near)
        dz = np.where(zB != zA, zB - zA, 1.0)
        fa = np.where(zA < near, (near - zA) / dz, 0.0)[:, None]
        fb = np.where(zB < near, (near - zA) / dz, 1.0)[:, None]
        self.A, self.B = A + fa * (B - A), A + fb * (B - A)
        self.VA, self.VB = VA + fa * (VB - VA), VA + fb * (VB - VA)
        self.sA, self.zA = cam.project(self.A)
        self.sB, self.zB = cam.project(self.B)
        W, H = cam.width, cam.height
        lo = np.minimum(self.sA, self.sB) - rho
        hi = np.maximum(self.sA, self.sB) + rho
        front &= np.all(np.isfinite(lo) & np.isfinite(hi), axis=1)
        front &= (hi[:, 0] > -1) & (lo[:, 0] < W + 1) & (hi[:, 1] > -1) & (lo[:, 1] < H + 1)
        self.n_candidates = int(front.sum())
        # the grid over the extended image [-1, W+1] × [-1, H+1], cells of c = CELL_REL ρ
        self.cell = c = CELL_REL * rho
        self.nx, self.ny = int(np.ceil((W + 2) / c)), int(np.ceil((H + 2) / c))
        sel = np.flatnonzero(front)
        cells, edges = [], []
        for a, b in self._segment_runs(sel, rho, c):
            cell, edge = self._cells_near(sel[a:b], rho, c)
            cells.append(cell)
            edges.append(edge)
        cell = np.concatenate(cells) if cells else np.zeros(0, np.int64)
        edge = np.concatenate(edges) if edges else np.zeros(0, np.int64)
        del cells, edges
        order = np.argsort(cell, kind="stable")
        self.cell_edge = edge[order]
        del edge
        self.cell_start = np.searchsorted(cell[order], np.arange(self.nx * self.ny + 1))
        if self.shadows:
            self.dnormal = face_normal_rates(geom)

    def _steps(self, sel, rho, c):
        """``(t0, t1, steps)``: the parameter range of segments ``sel`` inside the grid's extent
        widened by ``ρ``, and the points every ``c/2`` along it (at least one)."""
        W, H = self.cam.width, self.cam.height
        sa, sb = self.sA[sel], self.sB[sel]
        box_lo, box_hi = np.array([-1.0 - rho, -1.0 - rho]), np.array([W + 1.0 + rho, H + 1.0 + rho])
        t0, t1, _ = _clip_box(sa, sb, box_lo, box_hi)
        length = np.linalg.norm(sb - sa, axis=1) * np.maximum(t1 - t0, 0.0)
        return t0, t1, np.ceil(length / (0.5 * c)).astype(np.int64) + 1

    def _segment_runs(self, sel, rho, c):
        """Runs ``(a, b)`` of the candidates ``sel`` whose points along them (:meth:`_steps`)
        number at most :data:`CELL_POINTS` a run (one long segment may be a run of its own): the
        table's memory while it is built is a run's, not all the candidates' at once (a million
        creases of a flat-shaded subdivided mesh needed 9.5 GB in one go)."""
        if not len(sel):
            return []
        _, _, steps = self._steps(sel, rho, c)
        ends = np.cumsum(steps)
        cut = np.unique(np.searchsorted(ends, np.arange(CELL_POINTS, int(ends[-1]), CELL_POINTS), side="right"))
        bounds = [0] + [int(x) for x in cut if 0 < x < len(sel)] + [len(sel)]
        return list(zip(bounds[:-1], bounds[1:]))

    def _cells_near(self, sel, rho, c):
        """``(cell, edge)`` of the candidates ``sel``: the cells near each segment, from points
        every ``c/2`` along it (clipped to the grid's extent widened by ρ), the cells within
        ``⌈ρ/c + 1/4⌉`` of each (a point within ρ of the segment is within ρ + c/4 of one of
        them), then only cells whose centre is within ρ + half a diagonal of the segment; in the
        order of the candidates, then of the cells."""
        sa, sb = self.sA[sel], self.sB[sel]
        t0, t1, steps = self._steps(sel, rho, c)
        rep = np.repeat(np.arange(len(sel)), steps)
        j = np.arange(int(steps.sum())) - np.repeat(np.cumsum(steps) - steps, steps)
        frac = t0[rep] + (t1[rep] - t0[rep]) * j / np.maximum(steps[rep] - 1, 1)
        pts = sa[rep] + frac[:, None] * (sb[rep] - sa[rep])
        reach = int(np.ceil(rho / c + 0.25))
        off = np.arange(-reach, reach + 1)
        ox, oy = np.meshgrid(off, off)
        cx = (np.floor((pts[:, 0] + 1) / c).astype(np.int64)[:, None] + ox.ravel()[None]).ravel()
        cy = (np.floor((pts[:, 1] + 1) / c).astype(np.int64)[:, None] + oy.ravel()[None]).ravel()
        rep = np.repeat(rep, ox.size)
        inside = (cx >= 0) & (cx < self.nx) & (cy >= 0) & (cy < self.ny)
        key = np.unique((rep[inside] * self.ny + cy[inside]) * self.nx + cx[inside])
        rep, cy, cx = key // (self.nx * self.ny), (key // self.nx) % self.ny, key % self.nx
        centre = np.column_stack([(cx + 0.5) * c - 1, (cy + 0.5) * c - 1])
        _, d = _closest(centre, self.sA[sel[rep]], self.sB[sel[rep]])
        near_cell = d <= rho + c * np.sqrt(0.5)
        # 32-bit while the table is built (a dense mesh's holds tens of millions of entries)
        small = np.int32 if max(self.nx * self.ny, len(self.sA)) < 2**31 else np.int64
        return (cy * self.nx + cx)[near_cell].astype(small), sel[rep][near_cell].astype(small)

    def cell_counts(self, s: np.ndarray) -> np.ndarray:
        """The candidates in each sample's cell: at least its (sample, candidate) pairs."""
        c = self._cells(s)
        return self.cell_start[c + 1] - self.cell_start[c]

    def _cells(self, s):
        c = self.cell
        cx = np.clip(np.floor((s[:, 0] + 1) / c), 0, self.nx - 1).astype(np.int64)
        cy = np.clip(np.floor((s[:, 1] + 1) / c), 0, self.ny - 1).astype(np.int64)
        return cy * self.nx + cx

    def shadow_pairs(self, s, prim):
        """The shadow-edge candidates' ``(sample, τ, s − b, d, u, du/dτ, ∇τ)`` closer than ρ, for
        the samples on faces (:class:`ShadowEdges`)."""
        rho = self.radius
        out = []
        for sh in self.shadows:
            r = sh.pairs(self, s, prim, rho)
            if r is not None:
                out.append(r)
        if not out:
            return None
        return tuple(np.concatenate([o[k] for o in out]) for k in range(7))

    def pairs(self, s: np.ndarray, prim=None):
        """``(sample, edge, τ, s − b, d)`` of every (sample, candidate) pair closer than ρ.  With
        ``prim`` (the face each sample sees, −1 for none), an edge wholly behind the plane of a
        sample's face is left out for that face: it is no border of what the face shows.  The
        rule depends on the face's plane only, so it is the same on every face of a piece of
        coplanar faces (bounded by candidates), and the warp stays continuous on each piece;
        smooth faces are not pruned unless the pieces are planar (``planar``: their pieces
        otherwise span faces of different planes)."""
        rho = self.radius
        c = self._cells(s)
        start, cnt = self.cell_start[c], self.cell_start[c + 1] - self.cell_start[c]
        smp = np.repeat(np.arange(len(s)), cnt)
        k = self.cell_edge[np.repeat(start, cnt) + np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)]
        tau, dv = _closest(s[smp], self.sA[k], self.sB[k], vector=True)
        d = np.linalg.norm(dv, axis=1)
        m = d < rho
        smp, k, tau, dv, d = smp[m], k[m], tau[m], dv[m], d[m]
        if prim is not None and self.geom is not None:
            f = prim[smp]
            g = self.geom
            j = np.flatnonzero(f >= 0)
            if not self.planar:
                j = j[~g.smooth[f[j]]]
            fj = f[j]
            a = g.vertices[g.triangles[fj, 0]]
            nf = g.face_normal[fj]
            side = np.sign(vec.dot(self.cam.C - a, nf))
            tol = self.face_offset[fj]
            behind = (vec.dot(self.A[k[j]] - a, nf) * side < -tol) & (vec.dot(self.B[k[j]] - a, nf) * side < -tol)
            keep = np.ones(len(smp), bool)
            keep[j[behind]] = False
            smp, k, tau, dv, d = smp[keep], k[keep], tau[keep], dv[keep], d[keep]
        return smp, k, tau, dv, np.maximum(d, D_MIN)

    def edge_velocity(self, k, tau):
        """``u_e`` (M,2) at image parameters ``τ`` of edges ``k`` and ``du_e/dτ`` (M,2)."""
        zA, zB = self.zA[k], self.zB[k]
        den = tau * zA + (1 - tau) * zB
        t = tau * zA / den
        dt = zA * zB / (den * den)
        dX, dV = self.B[k] - self.A[k], self.VB[k] - self.VA[k]
        X = Dual(self.A[k] + t[:, None] * dX, (dt[:, None] * dX)[None])
        V = Dual(self.VA[k] + t[:, None] * dV, (dt[:, None] * dV)[None])
        u = image_velocity_dual(self.cam, X, V)
        return np.column_stack([u[0].v, u[1].v]), np.column_stack([u[0].tangent(0), u[1].tangent(0)])


def _clip_box(sa, sb, lo, hi):
    """Liang–Barsky: the parameter range ``[τ0, τ1]`` of segments ``sa → sb`` inside a box
    (``τ0 > τ1`` where a segment misses it)."""
    d = sb - sa
    t0, t1 = np.zeros(len(sa)), np.ones(len(sa))
    for p, q in ((-d[:, 0], sa[:, 0] - lo[0]), (d[:, 0], hi[0] - sa[:, 0]),
                 (-d[:, 1], sa[:, 1] - lo[1]), (d[:, 1], hi[1] - sa[:, 1])):
        with np.errstate(divide="ignore", invalid="ignore"):
            r = q / p
        t0 = np.where(p < 0, np.maximum(t0, r), t0)
        t1 = np.where(p > 0, np.minimum(t1, r), t1)
        bad = (p == 0) & (q < 0)
        t1 = np.where(bad, -1.0, t1)
    return t0, t1, t0 <= t1


def _grad_tau(sa, sb, tau):
    """``∇_s τ`` of the closest point's parameter on segments ``sa → sb`` (0 where clamped)."""
    e = sb - sa
    ee = np.sum(e * e, axis=1)
    inside = (tau > 0) & (tau < 1) & (ee > 0)
    return np.where(inside[:, None], e / np.where(ee > 0, ee, 1.0)[:, None], 0.0)


def face_normal_rates(geom) -> np.ndarray:
    """``ṅ_f`` (T,3): the rate of every face's unit normal as its corners move with ``V``."""
    a, b, c = geom.corners()
    tri = geom.triangles
    va, vb, vc = (geom.velocity[tri[:, i]] for i in range(3))
    cr = np.cross(b - a, c - a)
    dcr = np.cross(vb - va, c - a) + np.cross(b - a, vc - va)
    ln = np.maximum(np.linalg.norm(cr, axis=1, keepdims=True), 1e-300)
    n = cr / ln
    return (dcr - np.sum(n * dcr, axis=1, keepdims=True) * n) / ln


class ShadowEdges:
    """The hard shadow edges of one point (or spot) or sun light as warp candidates.

    A silhouette edge ``A B`` seen from the light (of a shadow caster) casts, on the plane
    ``(a, n)`` of a flat receiving face, the segment of the points ``x = z + λ (e − z)``,
    ``λ = ⟨a − z, n⟩ / ⟨e − z, n⟩`` (a sun: ``x = e + μ ω``, ``μ = ⟨a − e, n⟩ / ⟨ω, n⟩``); its
    image is a segment, and the border it may be (where the edge is lit and the receiver seen)
    moves over the receiver's material with ``ẋ − V_R(x)``: in the image, ``u_x − ṡ_R``, with
    ``ẋ`` following the light, the edge's material point and the receiver's plane.  As for the
    silhouettes, every candidate is kept whether or not that border is really there (a shadow
    edge that another caster hides, or on a part of the plane outside the face, adds a smooth
    bump), so the warp stays continuous; candidates depend on the receiving face's plane only
    (the same on every face of a coplanar piece; on a curved mesh each face is its own piece,
    bounded by edges that are candidates themselves, :attr:`WarpEdges.planar`, and the shadow
    curve is the per-face segments).  A segment is a candidate for a plane only if both its ends
    are beyond the edge from the light (``λ ≥ 1``, ``μ ≥ 0``) and finite."""

    def __init__(self, state, fam, light):
        from .edges import silhouettes
        from .lights import PointLights
        geom = state.geom
        self.point = isinstance(fam, PointLights)
        if self.point:
            self.z, self.dz = np.asarray(light.position, float), np.asarray(light.d_position, float)
            e = silhouettes(geom, state.edges, point=self.z)
        else:
            self.w, self.dw = np.asarray(light.direction, float), np.asarray(light.d_direction, float)
            e = silhouettes(geom, state.edges, direction=self.w)
        e = e.take(geom.casts_shadow[e.f0])
        self.A, self.B = geom.vertices[e.a], geom.vertices[e.b]
        self.VA, self.VB = geom.velocity[e.a], geom.velocity[e.b]

    def __len__(self):
        return len(self.A)

    def _project(self, E, a, n):
        """Shadow points of world points ``E`` on the planes ``(a, n)`` and their ``λ`` (``μ``)."""
        if self.point:
            den = vec.dot(E - self.z, n)
            lam = vec.dot(a - self.z, n) / np.where(den != 0, den, np.nan)
            return self.z + lam[:, None] * (E - self.z), lam
        den = vec.dot(self.w[None], n)
        mu = vec.dot(a - E, n) / np.where(den != 0, den, np.nan)
        return E + mu[:, None] * self.w, mu

    def pairs(self, band, s, prim, rho):
        """``(sample, τ, s − b, d, u, du/dτ, ∇τ)`` of the samples on faces and the shadow
        segments of their faces' planes closer than ρ; in groups of faces with at most
        :data:`PAIRS_MAX` (face, edge) pairs each (a sample's pairs, all of its own face, come
        in the same order: the sums over them are the same)."""
        geom = band.geom
        on = np.flatnonzero(prim >= 0)
        if not band.planar:
            on = on[~geom.smooth[prim[on]]]
        if not len(on):
            return None
        faces, inv = np.unique(prim[on], return_inverse=True)
        group = max(1, PAIRS_MAX // max(1, len(self)))
        if len(faces) <= group:
            return self._pairs_on(band, s, prim, rho, on)
        out = [self._pairs_on(band, s, prim, rho, on[(inv >= g) & (inv < g + group)])
               for g in range(0, len(faces), group)]
        out = [o for o in out if o is not None]
        if not out:
            return None
        return tuple(np.concatenate([o[k] for o in out]) for k in range(7))

    def _pairs_on(self, band, s, prim, rho, on):
        """:meth:`pairs` of the samples ``on`` (on faces)."""
        geom, cam = band.geom, band.cam
        faces, inv = np.unique(prim[on], return_inverse=True)
        F, E = len(faces), len(self)
        # every (face, edge): its shadow segment on the face's plane, in the image
        fi, ei = np.repeat(np.arange(F), E), np.tile(np.arange(E), F)
        f = faces[fi]
        a = geom.vertices[geom.triangles[f, 0]]
        n = geom.face_normal[f]
        xA, lA = self._project(self.A[ei], a, n)
        xB, lB = self._project(self.B[ei], a, n)
        lo = (1.0 - 1e-9) if self.point else -1e-9
        ok = np.isfinite(lA) & np.isfinite(lB) & (lA >= lo) & (lB >= lo)
        sA, zA = cam.project(np.where(ok[:, None], xA, a))
        sB, zB = cam.project(np.where(ok[:, None], xB, a))
        ok &= (zA > 0) & (zB > 0)
        # the face's samples' image box, widened by ρ, must meet the segment's box
        bx0 = np.full((F, 2), np.inf)
        bx1 = np.full((F, 2), -np.inf)
        np.minimum.at(bx0, inv, s[on])
        np.maximum.at(bx1, inv, s[on])
        lo_s, hi_s = np.minimum(sA, sB), np.maximum(sA, sB)
        ok &= np.all((hi_s > bx0[fi] - rho) & (lo_s < bx1[fi] + rho), axis=1)
        seg = np.flatnonzero(ok)
        if not len(seg):
            return None
        # (sample, segment of its face) pairs
        seg_face = fi[seg]
        order = np.argsort(seg_face, kind="stable")
        seg = seg[order]
        start = np.searchsorted(seg_face[order], np.arange(F + 1))
        cnt = start[inv + 1] - start[inv]
        smp = np.repeat(on, cnt)
        k = seg[np.repeat(start[inv], cnt) + np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)]
        inbox = np.all((s[smp] > lo_s[k] - rho) & (s[smp] < hi_s[k] + rho), axis=1)
        smp, k = smp[inbox], k[inbox]
        tau, dv = _closest(s[smp], sA[k], sB[k], vector=True)
        d = np.linalg.norm(dv, axis=1)
        m = d < rho
        smp, k, tau, dv, d = smp[m], k[m], tau[m], dv[m], d[m]
        if not len(smp):
            return None
        u, du = self.velocity(band, k, ei, f, xA, xB, zA, zB, tau)
        return smp, tau, dv, np.maximum(d, D_MIN), u, du, _grad_tau(sA[k], sB[k], tau)

    def velocity(self, band, k, ei, f, xA, xB, zA, zB, tau):
        """``u_x − 0`` (M,2): the image velocity of the shadow point at image parameter ``τ`` of
        segments ``k`` (the receiver's own velocity is taken off by ``− ṡ(s)`` in the warp), and
        its ``τ``-derivative, on duals along the segment."""
        geom, cam = band.geom, band.cam
        e_, f_ = ei[k], f[k]
        zA, zB = zA[k], zB[k]
        den = tau * zA + (1 - tau) * zB
        ts = Dual(tau * zA / den, (zA * zB / (den * den))[None])     # along the shadow segment
        if self.point:
            lA = vec.norm(xA[k] - self.z) / vec.norm(self.A[e_] - self.z)
            lB = vec.norm(xB[k] - self.z) / vec.norm(self.B[e_] - self.z)
            te = ts * lB / ((1 - ts) * lA + ts * lB)                 # the edge point casting it
        else:
            te = ts                                                   # a parallel projection
        A, B, VA, VB = self.A[e_], self.B[e_], self.VA[e_], self.VB[e_]
        e = Dual(A) + te.col() * (B - A)
        de = Dual(VA) + te.col() * (VB - VA)
        tri = geom.triangles[f_]
        a, da = geom.vertices[tri[:, 0]], geom.velocity[tri[:, 0]]
        n, dn = geom.face_normal[f_], band.dnormal[f_]
        if self.point:
            r = e - self.z
            den = _dot(r, n)
            lam = (vec.dot(a - self.z, n)) / den
            dlam = ((vec.dot(da - self.dz, n) + vec.dot(a - self.z, dn)) - lam * (_dot(de - self.dz, n) + _dot(r, dn))) / den
            x = r * lam.col() + self.z
            dx = r * dlam.col() + (de - self.dz) * lam.col() + self.dz
        else:
            den = float(0) + vec.dot(np.broadcast_to(self.w, n.shape), n)
            mu = _dot(Dual(a) - e, n) / den
            dmu = (_dot(Dual(da) - de, n) + _dot(Dual(a) - e, dn)
                   - mu * (vec.dot(np.broadcast_to(self.dw, n.shape), n) + vec.dot(np.broadcast_to(self.w, n.shape), dn))) / den
            x = e + mu.col() * self.w
            dx = de + dmu.col() * self.w + mu.col() * self.dw
        ux, uy = image_velocity_dual(cam, x, dx)
        return np.column_stack([ux.v, uy.v]), np.column_stack([ux.tangent(0), uy.tangent(0)])


def _dot(a: Dual, b: np.ndarray) -> Dual:
    """``⟨a, b⟩`` (M,) of a dual (M,3) and a plain (M,3)."""
    return Dual(vec.dot(a.v, b), None if a.d is None else np.einsum("kmi,mi->km", a.d, b))


def _closest(p, a, b, vector=False):
    """Image parameter ``τ`` of the closest point of segments ``a → b`` to points ``p`` and the
    distance (or the vector ``p − b(τ)``)."""
    e = b - a
    ee = np.sum(e * e, axis=1)
    tau = np.clip(np.sum((p - a) * e, axis=1) / np.where(ee > 0, ee, 1.0), 0.0, 1.0)
    dv = p - a - tau[:, None] * e
    return (tau, dv) if vector else (tau, np.linalg.norm(dv, axis=1))


def image_velocity_dual(cam, X: Dual, V: Dual):
    """:meth:`core.camera.PinholeCamera.image_velocity` on duals (X, V (M,3) with any tangents):
    ``(u_x, u_y)``."""
    Xc = X - cam.C
    q = matvec_rows(Xc, cam.R)
    qd = matvec_rows(Xc, cam.dR) + matvec_rows(V - cam.dC, cam.R)
    z, zd = -q[:, 2], -qd[:, 2]
    tx, ty = q[:, 0] / z, q[:, 1] / z
    txd = qd[:, 0] / z - tx * zd / z
    tyd = qd[:, 1] / z - ty * zd / z
    k = -cam.dlog_pixsize
    return (txd + tx * k) * cam.fx + cam.dc[0], (tyd + ty * k) * (-cam.fy) + cam.dc[1]


class _Rows:
    """The random numbers of some rows of a batch's :class:`core.streams.PathStreams`."""

    def __init__(self, rand, rows):
        self.rand, self.rows = rand, rows

    def bounce(self, depth):
        return self.rand.bounce(depth)[self.rows]

    def light(self, depth, width=3):
        return self.rand.light(depth, width)[self.rows]


def warp_weights(band: WarpEdges, s: np.ndarray, prim=None):
    """The construction's sums at the samples ``s`` within ρ of a candidate: ``(idx, S, K, KU,
    GK, GKU, KDU)`` with ``S = w_0 + Σκ``, ``K = Σκ``, ``KU = Σκ u_e`` (·,2), ``GK = Σ∇κ``
    (·,2), ``GKU = Σ⟨∇κ, u_e⟩``, ``KDU = Σ κ ⟨du_e/dτ, ∇τ⟩`` (the samples' rows ``idx``).

    In runs of samples with at most :data:`PAIRS_MAX` candidates in their cells (a run is one
    sample at least): each sample's sums are over its own pairs in the same order, so the runs
    change nothing but the memory."""
    ends = np.cumsum(band.cell_counts(s))
    if not len(s) or ends[-1] <= PAIRS_MAX:
        return _warp_weights(band, s, prim)
    cut = np.unique(np.searchsorted(ends, np.arange(PAIRS_MAX, int(ends[-1]), PAIRS_MAX), side="right"))
    bounds = [0] + [int(x) for x in cut if 0 < x < len(s)] + [len(s)]
    parts = [_warp_weights(band, s[a:b], None if prim is None else prim[a:b]) for a, b in zip(bounds[:-1], bounds[1:])]
    return (np.concatenate([p[0] + a for p, a in zip(parts, bounds)]),) + \
        tuple(np.concatenate([p[i] for p in parts]) for i in range(1, 7))


def _warp_weights(band: WarpEdges, s: np.ndarray, prim=None):
    """:func:`warp_weights` of one run of samples."""
    rho = band.radius
    smp, k, tau, dv, d = band.pairs(s, prim)
    u, du = band.edge_velocity(k, tau)
    gtau = _grad_tau(band.sA[k], band.sB[k], tau)
    if band.shadows and prim is not None:
        sh = band.shadow_pairs(s, prim)
        if sh is not None:
            smp, dv, d, u, du, gtau = (np.concatenate([a, b]) for a, b in
                                       zip((smp, dv, d, u, du, gtau), (sh[0], sh[2], sh[3], sh[4], sh[5], sh[6])))
    idx, inv = np.unique(smp, return_inverse=True)
    m = len(idx)
    r = rho / d - 1.0
    kap = r * r
    gk = (-2.0 * r * rho / (d * d) / d)[:, None] * dv            # κ'(d) (s − b)/d

    def total(w):
        return np.bincount(inv, weights=w, minlength=m)
    K = total(kap)
    KU = np.column_stack([total(kap * u[:, 0]), total(kap * u[:, 1])])
    GK = np.column_stack([total(gk[:, 0]), total(gk[:, 1])])
    GKU = total(np.sum(gk * u, axis=1))
    KDU = total(kap * np.sum(du * gtau, axis=1))
    return idx, W0 + K, K, KU, GK, GKU, KDU


def warp_terms(state, band: WarpEdges, s: np.ndarray, d: np.ndarray, rand, max_bounces: int, prim=None,
               radiance=None):
    """The area form of the boundary term (primary silhouettes, hard shadow edges on flat faces)
    at image samples ``s`` (camera-ray directions
    ``d``, the batch's random numbers ``rand``, the faces they see ``prim``): ``(idx, gx, gy, h, W)`` for the samples ``idx``
    within ρ of a candidate (others contribute nothing); the pixel contribution is
    ``∂_x h_j·gx + ∂_y h_j·gy + h_j·h`` and ``W`` (·,2) is the warp in px per unit p.

    With ``radiance`` (the samples' ``L`` from the same random numbers), samples whose ``L`` is
    exactly zero are skipped: there ``∇L`` is zero too (a black or unlit surface, a blocked
    shadow ray: the estimate and its derivative vanish together), so ``∇·(f W) = 0`` whatever
    ``W`` is.  ``W`` is then not reported for them (``warp_field`` shows the flow there)."""
    if radiance is not None:
        some = np.flatnonzero(np.any(radiance != 0, axis=1))
        idx, gx, gy, h, Wv = warp_terms(state, band, s[some], d[some], _Rows(rand, some), max_bounces,
                                        None if prim is None else prim[some])
        return some[idx], gx, gy, h, Wv
    idx, S, K, KU, GK, GKU, KDU = warp_weights(band, s, prim)
    m = len(idx)
    cam = state.camera
    L = np.zeros((m, 3))
    dL = np.zeros((m, 2, 3))                # ∇_s L: rows ∂/∂s_x, ∂/∂s_y
    sdot = np.zeros((m, 2))
    div_sdot = np.zeros(m)
    if m:
        dd = d[idx]
        o = np.ascontiguousarray(np.broadcast_to(cam.C, (m, 3)))
        hits, verts = trace_paths(state, o, dd, max_bounces, _Rows(rand, idx))
        if len(verts[0].sample):
            v1 = verts[0]
            svs = dual_vertices(state, verts, _kinds)
            C = contributions(state, verts, svs, PK, SLOTS)
            x1 = svs[0].x
            sx, sy = cam.project_dual(x1, PK)
            dpi = cam.dpi_dA_dual(x1, svs[0].ng, PK)
            jd = jacobian_rates(state, verts[:1], svs[:1])[0]
            Lt = np.zeros((m, 2, 3))
            for v, Ck in zip(verts, C):
                L += to_samples(m, v, Ck.v)
                Lt[:, 0] += to_samples(m, v, Ck.tangent(1))
                Lt[:, 1] += to_samples(m, v, Ck.tangent(2))
            # ∇_s L = J^{-T} ∇_t L, J = ∂s/∂t (px per unit length along t1, t2)
            a, b, c, e = sx.tangent(1), sx.tangent(2), sy.tangent(1), sy.tangent(2)
            det = a * e - b * c
            det = np.where(np.abs(det) > 1e-300, det, 1e-300)
            i = v1.sample
            dL[i, 0] = (e[:, None] * Lt[i, 0] - c[:, None] * Lt[i, 1]) / det[:, None]
            dL[i, 1] = (-b[:, None] * Lt[i, 0] + a[:, None] * Lt[i, 1]) / det[:, None]
            sdot[i] = np.column_stack([sx.tangent(0), sy.tangent(0)])
            div_sdot[i] = jd + dpi.tangent(0) / dpi.v
        miss = np.flatnonzero(~hits.hit)
        if len(miss):
            L[miss], dL[miss], sdot[miss], div_sdot[miss] = _background(state, s[idx[miss]], dd[miss])
    # W = A − β ṡ with A = Σκ u / S, β = Σκ / S; ∇·W = ∇·A − β ∇·ṡ − ⟨ṡ, ∇β⟩
    A = KU / S[:, None]
    beta = K / S
    divA = (GKU - np.sum(A * GK, axis=1) + KDU) / S
    gbeta = W0 * GK / (S * S)[:, None]
    Wv = A - beta[:, None] * sdot
    divW = divA - beta * div_sdot - np.sum(sdot * gbeta, axis=1)
    gx = Wv[:, 0:1] * L
    gy = Wv[:, 1:2] * L
    h = Wv[:, 0:1] * dL[:, 0] + Wv[:, 1:2] * dL[:, 1] + divW[:, None] * L
    return idx, gx, gy, h, Wv


def _background(state, s, d):
    """``(L, ∇_s L, ṡ, ∇·ṡ)`` of the background seen along ``d`` through image points ``s``:
    directions at unit distance moving with the camera centre (:func:`core.interior.background_terms`)."""
    cam, lights = state.camera, state.lights
    n = len(d)
    L = lights.camera_background(d)
    dL = np.zeros((n, 2, 3))
    if len(lights.world) and lights.world.env is not None and lights.camera_sees_world:
        for k in range(2):
            step = np.zeros(2)
            step[k] = BG_STEP
            dL[:, k] = (lights.camera_background(cam.ray_directions(s + step))
                        - lights.camera_background(cam.ray_directions(s - step))) / (2 * BG_STEP)
    X = Dual(cam.C + d, np.broadcast_to(cam.dC, d.shape)[None])
    sx, sy = cam.project_dual(X, PK[:1])
    dpi = cam.dpi_dA_dual(X, Dual(-d), PK[:1])
    return L, dL, np.column_stack([sx.tangent(0), sy.tangent(0)]), dpi.tangent(0) / dpi.v
