"""The light side of a shadow boundary: every light as the source of the hard shadows of edge
points, one point of the light per sample (issue 12, strategy Y; DESIGN §3, §5).

**The pair integral.**  What a light adds to a receiver point ``x`` seen by the camera is
``∫_L f(x, y) V(x, y) dA_y`` with ``f = f_r cos⁺θ_x L_e(y→x) cos⁺θ_y / r²`` (area measure on the
light; solid angle for distant lights, then ``f = f_r cos⁺θ_x L_e``).  Its visibility boundary in
the pair space ``R × L`` is the 3-D set ``Γ = {(x, y): the segment xy grazes a silhouette
edge}``.  Parametrised by ``(y, e)`` — a light point ``y`` and a point ``e`` of an edge that is a
silhouette from ``y`` — it is the shadow edge of the *point* ``y`` cast through ``e`` onto the
receiver, so the boundary term of the image is

    S_j = ∫_L dA_y ∮_{shadow of y on R} h_j(π(x)) |dπ/dA|(x) f(x, y) ⟨ẋ − V_R(x), n_S⟩ dl_x,

the hard-shadow formula of :mod:`core.boundary` (``_shadow_samples``) with the light point
``y`` *sampled* on the light with density ``pdf_A(y)`` and divided by it.  Here ``ẋ`` is the
velocity of the cast point ``x(p) = y(p) + λ(e(p) − y(p))`` on the moving receiver plane when
``y`` rides with the light's material (``y`` has fixed local coordinates on its light, so a
light that moves, turns or changes size carries ``y`` with it: ``V_L(y)``), ``V_R(x)`` the
receiver's material velocity, ``n_S`` the shadow curve's normal into the shadow.  This is the
material form: only the lit side (``f_behind``) appears, because the occluder is bounded in its
own material by its own mesh edge.

> Correction to DESIGN §5 (read-only).  Its secondary-boundary formula
> ``(f_behind − f_front)⟨ω̇_e − ω̇_b, n_ω⟩`` mixes two correct forms: in material form it is
> ``f_behind ⟨ω̇_e − ω̇_b, n_ω⟩`` (relative velocity, lit side only); in the Eulerian form (the
> interior term taken at fixed direction) it is ``(f_behind − f_front)⟨ω̇_e, n_ω⟩``.  The code
> here and in :mod:`core.secondary` uses the material form, as the interior term follows the
> material (derivation: the boundary notes of issue 12, §1).

**The zero-size limit.**  A point light is ``pdf_A = δ(y − y_L)``: one sample per edge point,
weight 1, ``y`` the light's position — exactly the hard-shadow code it was (same arithmetic,
same random numbers).  A sun of angle 0 is the same with ``y`` at infinity along its direction.

**Per light family** (:class:`LightSide`), the point drawn, its density and what the value
uses:

* point / spot of radius 0 (:class:`core.lights.PointLights`), sun of angle 0: δ;
* area lights (square, rectangle, disk, ellipse): local ``(a, b)`` uniform over the whole
  light, ``pdf_A = 1/|e_u × e_v|`` (× 4/π for disks and ellipses); its spread is in ``L_e``;
* sphere lights with Cycles' soft falloff (a disk of radius ``r`` facing the shading point),
  spots with a radius: a point uniform on the disk of radius ``r`` at the centre facing the edge
  point ``e``, ``pdf_A = 1/(π r²)``.  The receiver point ``x`` is found through ``e``, and the
  disk that lights ``x`` faces ``x``: the two disks differ by a turn of ``O(r/d)`` about their
  common centre, which changes their outline seen from ``x`` at second order (a disk tilted by
  ``α`` is an ellipse of axes ``r``, ``r cos α``).  The value (``L_e``, the spot cone) is
  evaluated with the disk facing ``x``;
* sphere lights without soft falloff: a point uniform on the sphere, ``pdf_A = 1/(4π r²)``,
  zero where it is on the far side from ``x``;
* sun with an angle: a direction uniform in its cone (solid angle, ``pdf = 1/(2π(1 − cos α/2))``),
  the travel direction ``−ω`` as the "light point at infinity"; the angle as ``p`` turns the
  direction's fixed local coordinates with it;
* emitting triangles: a triangle by power, a point uniform on it (``pdf_A = P(tri)/A_tri``);
  the triangle's own edges are coplanar with the point and cast nothing.
* the world (ambient occlusion of a moving occluder): not covered; the report says so.

Candidate edges for a light with a size are those that are a silhouette from *some* point of
it: every edge except where the light's bounding sphere (its cone, for a distant light) is on
one side of both face planes, flat edges (coplanar faces) dropped; each sample is then tested
from its own ``y``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import vec
from .dual import Dual
from .lights import MeshLights, PointLights, SphereLights, SunDisks, SunLights, AreaLights, unit_disk

PK = np.array([1.0])


@dataclass
class Source:
    """Per sample: the light point ``z`` (the unit travel direction for distant lights), its
    velocity ``dz`` along ``p``, ``w = 1/pdf`` (1 for delta lights), which samples are usable,
    the fixed local coordinates and, for emitting triangles, the triangle (a ray from it starts
    past its own offset)."""

    z: np.ndarray
    dz: np.ndarray
    w: np.ndarray
    ok: np.ndarray
    local: np.ndarray = None
    prim: np.ndarray = None


class LightSide:
    """One light of a family as the source of shadow edges (module docstring)."""

    def __init__(self, fam, k: int, light=None):
        self.fam, self.k, self.light = fam, int(k), light
        self.delta = bool(fam.delta)
        self.distant = bool(fam.distant)
        self.point = isinstance(fam, PointLights)
        self.name = fam.names[k]
        self.width = {SphereLights: 2, AreaLights: 2, SunDisks: 2, MeshLights: 3}.get(type(fam), 0)
        if not self.distant and not self.delta:
            c, r = fam.bounds()
            self.centre, self.radius = c[k], float(r[k])

    @property
    def moves(self) -> bool:
        """The light's position, direction, frame or size depends on ``p`` (emitting triangles
        move with their mesh: the caller checks the meshes)."""
        f, k = self.fam, self.k
        if isinstance(f, PointLights):
            return bool(np.any(f.d_position[k] != 0))
        if isinstance(f, SunLights):
            return bool(np.any(f.d_dir[k] != 0))
        if isinstance(f, SphereLights):
            return bool(np.any(f.dc[k] != 0) or f.dr[k] != 0)
        if isinstance(f, AreaLights):
            return bool(np.any(f.dM[k] != 0) or f.dsu[k] != 0 or f.dsv[k] != 0)
        if isinstance(f, SunDisks):
            return bool(np.any(f.ds[k] != 0) or f.dh[k] != 0)
        return False

    # ------------------------------------------------------------------ which edges
    def candidates(self, geom, edges):
        """The edges that can be a silhouette from some point of the light (module docstring)."""
        from .edges import silhouettes
        if self.delta:
            if self.point:
                return silhouettes(geom, edges, point=self.fam.position[self.k])
            return silhouettes(geom, edges, direction=self.fam.dir[self.k])
        nf = geom.face_normal
        boundary = edges.f1 < 0
        f1 = np.where(boundary, edges.f0, edges.f1)
        if self.distant:
            s, sin_h = self.fam.cone()
            s, sin_h = s[self.k], sin_h[self.k]
            d0, d1 = vec.dot(nf[edges.f0], s), vec.dot(nf[f1], s)
            far = ((d0 > sin_h) & (d1 > sin_h)) | ((d0 < -sin_h) & (d1 < -sin_h))
        else:
            p0 = geom.vertices[geom.triangles[:, 0]]
            off = vec.dot(nf, p0)
            d0 = vec.dot(nf[edges.f0], self.centre) - off[edges.f0]
            d1 = vec.dot(nf[f1], self.centre) - off[f1]
            r = self.radius
            far = ((d0 > r) & (d1 > r)) | ((d0 < -r) & (d1 < -r))
        flat = ~boundary & (vec.dot(nf[edges.f0], nf[f1]) > 1 - 1e-12)
        return edges.take(np.flatnonzero(boundary | (~far & ~flat)))

    def silhouette(self, geom, edges, k, src: Source) -> np.ndarray:
        """Which samples' edges ``k`` are silhouettes from their own light point (the faces of
        the edge face it differently, or the edge bounds an open mesh); a point in the plane of
        a face (an emitter's own edges) casts nothing."""
        if self.delta:
            return np.ones(len(k), bool)
        nf = geom.face_normal
        f0 = edges.f0[k]
        f1 = np.where(edges.f1[k] < 0, f0, edges.f1[k])
        if self.distant:
            s0, s1 = vec.dot(nf[f0], -src.z), vec.dot(nf[f1], -src.z)
            eps = 1e-12
        else:
            # the first corners of these faces only (not of every triangle: per work item)
            s0 = vec.dot(nf[f0], src.z - geom.vertices[geom.triangles[f0, 0]])
            s1 = vec.dot(nf[f1], src.z - geom.vertices[geom.triangles[f1, 0]])
            eps = 1e-9 * np.maximum(np.abs(src.z).max(axis=1), 1e-300)
        ok = (np.abs(s0) > eps) & ((edges.f1[k] < 0) | (np.abs(s1) > eps))
        return ok & ((edges.f1[k] < 0) | ((s0 > 0) != (s1 > 0)))

    # ------------------------------------------------------------------ the light point
    def points(self, e: np.ndarray, Ve: np.ndarray, u: np.ndarray | None) -> Source:
        """The light points of samples whose edge points are ``e`` (velocities ``Ve``), from
        uniforms ``u`` (S, width)."""
        fam, S = self.fam, len(e)
        one = np.ones(S)
        ok = np.ones(S, bool)
        if self.delta:
            if self.point:
                return Source(np.broadcast_to(fam.position[self.k], (S, 3)),
                              np.broadcast_to(fam.d_position[self.k], (S, 3)), one, ok)
            return Source(np.broadcast_to(fam.dir[self.k], (S, 3)), np.broadcast_to(fam.d_dir[self.k], (S, 3)), one, ok)
        light = np.full(S, self.k)
        prim = None
        if isinstance(fam, AreaLights):
            ell = fam.ellipse[self.k]
            local = 0.5 * unit_disk(u) if ell else u - 0.5
            w = one * fam.area_geom[self.k] * (np.pi / 4 if ell else 1.0)
            y = fam.vertex(light, local, Dual(e), PK).y
        elif isinstance(fam, SphereLights):
            r = fam.r[self.k]
            if fam.soft[self.k]:
                local = np.column_stack([unit_disk(u), np.zeros(S)])
                w = one * np.pi * r * r
            else:
                zc = 1 - 2 * u[:, 0]
                sn = np.sqrt(np.maximum(0.0, 1 - zc * zc))
                ph = 2 * np.pi * u[:, 1]
                local = np.column_stack([sn * np.cos(ph), sn * np.sin(ph), zc])
                w = one * 4 * np.pi * r * r
            y = fam.vertex(light, local, Dual(e, Ve[None]), PK).y
        elif isinstance(fam, SunDisks):
            local = np.column_stack([u[:, 0], 2 * np.pi * u[:, 1]])
            w = one * 2 * np.pi * (1 - fam.cos_h[self.k])
            s = fam.vertex(light, local, Dual(e), PK).y
            return Source(-s.v, -s.tangent(0), w, ok, local)
        elif isinstance(fam, MeshLights):
            j = np.minimum(np.searchsorted(fam.cdf, u[:, 0], side="right"), len(fam.cdf) - 1)
            prim = fam.prims[j]
            s1 = np.sqrt(u[:, 1])
            bary = np.column_stack([1 - s1, s1 * (1 - u[:, 2]), s1 * u[:, 2]])
            local = np.column_stack([prim.astype(float), bary])
            w = fam.geom.area[prim] / fam.p_tri[prim]
            y = fam.vertex(np.zeros(S, np.int64), local, Dual(e), PK).y
        else:
            raise TypeError(f"no light side for the light family {fam.kind!r}")
        return Source(y.v, y.tangent(0), w, ok, local, prim)

    def incident(self, src: Source, i: np.ndarray, x: np.ndarray):
        """``(ω_i, L̂_i)`` (values, as duals) at the receiver points ``x`` of samples ``i``:
        ``L_e G / pdf`` towards this sample's light point (``I/r²`` or ``E`` for delta lights),
        0 where the point cannot light ``x`` (the far side of a sphere, the back of an area
        light)."""
        fam, M = self.fam, len(i)
        light = np.full(M, self.k) if not isinstance(fam, MeshLights) else np.zeros(M, np.int64)
        xd = Dual(x)
        if self.delta:
            return fam.incident(light, xd)
        local = src.local[i]
        lv = fam.vertex(light, local, xd)
        wi, G = fam.emission(light, local, lv, xd)
        Li = G.v * src.w[i, None]
        if isinstance(fam, SphereLights) and not fam.soft[self.k]:
            Li = Li * (vec.dot(local, x - lv.y.v) > 0)[:, None]
        return wi, Dual(Li)


def light_sides(lights) -> list:
    """:class:`LightSide` of every light that casts shadows whose edges the boundary term
    covers: delta lights, lights with a size, emitting triangles (not the world)."""
    out = []
    for f in lights.families:
        if f is lights.world:
            continue
        for k in range(len(f)):
            if f.shadow[k]:
                out.append(LightSide(f, k, f.lights[k]))
    return out
