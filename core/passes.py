"""All image passes of one scene state from one set of image samples (DESIGN §1, §3-4).

Every pass is a filtered per-pixel sum over the same samples, normalised by the filter weight
(:meth:`core.film.Film.finish`).  A pass is a sum of terms ``∂_x h_j·gx + ∂_y h_j·gy + h_j·h``
per sample; value passes (radiance, velocities, divergence) have only the ``h`` part.

Pass names (the headless interface): ``radiance``, ``grad_interior`` (:mod:`core.interior`),
``grad_pathwarp`` and ``divergence_gv`` (:mod:`core.pathwarp`), ``flow``, ``velocity_world``,
``velocity_path``, ``divergence``.
"""
from __future__ import annotations

import time

import numpy as np

from . import interior, pathwarp
from .dual import Dual
from .film import Film
from .radiance import surface_points
from .render import accumulate

GRADIENT_PASSES = ("grad_interior", "grad_pathwarp", "divergence_gv")
MOTION_PASSES = ("flow", "velocity_world", "velocity_path", "divergence")
ALL_PASSES = ("radiance",) + GRADIENT_PASSES + MOTION_PASSES


def _full(n, idx, vals):
    out = np.zeros((n, 3))
    out[idx] = vals
    return out


def render_passes(state, spp: int, seed: int, wanted, threads=None, cancel=None) -> dict:
    """Images (H, W, 3) of the ``wanted`` passes of ``state`` (a :class:`core.render.SceneState`)."""
    wanted = [p for p in ALL_PASSES if p in set(wanted) | {"radiance"}]
    unknown = set(wanted) - set(ALL_PASSES)
    if unknown:
        raise ValueError(f"unknown pass(es) {sorted(unknown)}")
    film = Film(state.camera.width, state.camera.height, spp, seed)
    nch = 3 * len(wanted) + 1
    needs_dual = any(p in wanted for p in GRADIENT_PASSES + MOTION_PASSES)
    cam = state.camera
    background_moves = cam.turns and bool(np.any(state.scene.background != 0))

    def tile_fn(tile):
        timer = state.timer
        t = time.perf_counter()
        s = film.samples(tile)
        n = len(s)
        o = np.ascontiguousarray(np.broadcast_to(cam.C, (n, 3)))
        d = cam.ray_directions(s)
        hits = state.tracer.intersect(o, d)
        sp = surface_points(state.geom, o, d, hits)
        t = timer.add("trace", t)
        terms = {}
        L = np.empty((n, 3))
        L[:] = state.scene.background
        if needs_dual and len(sp.idx):
            prim = interior.primary(state, sp, d)
            L[sp.idx] = prim[1].v
        elif len(sp.idx):
            L[sp.idx] = state.lighting.shade(Dual(sp.x), Dual(sp.ng), Dual(sp.ns), sp.prim).v
        terms["radiance"] = (None, None, L)
        t = timer.add("shade", t)
        miss = np.flatnonzero(~hits.hit)
        if "grad_interior" in wanted:
            gx, gy, h = (np.zeros((n, 3)) for _ in range(3))
            if len(sp.idx):
                a, b, c = interior.interior_terms(state, sp, d, prim)
                gx[sp.idx], gy[sp.idx], h[sp.idx] = a, b, c
            if background_moves and len(miss):
                a, b, c = interior.background_terms(state, d[miss])
                gx[miss], gy[miss], h[miss] = a, b, c
            terms["grad_interior"] = (gx, gy, h)
            t = timer.add("interior", t)
        if "grad_pathwarp" in wanted or "divergence_gv" in wanted:
            gx, gy, h = (np.zeros((n, 3)) for _ in range(3))
            wx, wy, wh = (np.zeros((n, 3)) for _ in range(3))
            if len(sp.idx):
                a, b, c, warp = pathwarp.pathwarp_terms(state, sp, d)
                gx[sp.idx], gy[sp.idx], h[sp.idx] = a, b, c
                wx[sp.idx], wy[sp.idx], wh[sp.idx] = warp
            if background_moves and len(miss):
                # directions carry no tangential velocity: the seed's form is the interior one
                a, b, c = interior.background_terms(state, d[miss])
                gx[miss], gy[miss], h[miss] = a, b, c
            terms["grad_pathwarp"] = (gx, gy, h)
            terms["divergence_gv"] = (wx, wy, wh)
            t = timer.add("pathwarp", t)
        if any(p in wanted for p in MOTION_PASSES):
            mp = interior.motion_passes(state, sp, d, prim) if len(sp.idx) else {}
            for name in MOTION_PASSES:
                v = _full(n, sp.idx, mp[name]) if name in mp else np.zeros((n, 3))
                if name == "flow" and cam.turns and len(miss):
                    # directions seen past the geometry move with the camera's rotation only
                    v[miss, :2] = cam.image_velocity(cam.C + d[miss], np.broadcast_to(cam.dC, (len(miss), 3)))
                terms[name] = (None, None, v)
        idx, w, fgx, fgy = film.footprint(s)
        r0, r1 = film.tile_rows(tile)
        acc = np.zeros(((r1 - r0) * film.stride, nch))
        off = r0 * film.stride
        for k, name in enumerate(wanted):
            gx, gy, h = terms[name]
            view = acc[:, 3 * k:3 * k + 3]
            film.splat(view, idx, w, h, off)
            if gx is not None:
                film.splat(view, idx, fgx, gx, off)
                film.splat(view, idx, fgy, gy, off)
        film.splat(acc[:, -1:], idx, w, np.ones((n, 1)), off)
        timer.add("splat", t)
        return r0, r1, acc

    img = accumulate(film, tile_fn, nch, threads, cancel)
    return {name: img[..., 3 * k:3 * k + 3] for k, name in enumerate(wanted)}
