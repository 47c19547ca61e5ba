"""All image passes of one scene state from one set of image samples (DESIGN §1, §3-4).

Every pass is a filtered per-pixel sum over the same samples, normalised by the filter weight
(:meth:`core.film.Film.finish`).  A pass is a sum of terms ``∂_x h_j·gx + ∂_y h_j·gy + h_j·h``
per sample; value passes (radiance, velocities, divergence) have only the ``h`` part.

Pass names (the headless interface): ``radiance``, ``grad_interior`` (:mod:`core.interior`),
``grad_pathwarp`` and ``divergence_gv`` (:mod:`core.pathwarp`), ``flow``, ``velocity_world``,
``velocity_path`` (``velocity_path_b2`` … per bounce), ``divergence``.
"""
from __future__ import annotations

import time

import numpy as np

from . import interior, paths, pathwarp
from .film import Film
from .render import accumulate

GRADIENT_PASSES = ("grad_interior", "grad_pathwarp", "divergence_gv")
MOTION_PASSES = ("flow", "velocity_world", "velocity_path", "divergence")
ALL_PASSES = ("radiance",) + GRADIENT_PASSES + MOTION_PASSES


def bounce_passes(max_bounces: int):
    """``velocity_path_b2`` … for the vertices after the first bounce."""
    return tuple(f"velocity_path_b{k}" for k in range(2, max_bounces + 2))


def render_passes(state, spp: int, seed: int, wanted, threads=None, cancel=None, max_bounces: int = 0) -> dict:
    """Images (H, W, 3) of the ``wanted`` passes of ``state`` (a :class:`core.render.SceneState`)."""
    known = ALL_PASSES + bounce_passes(max_bounces)
    unknown = set(wanted) - set(known)
    if unknown:
        raise ValueError(f"unknown pass(es) {sorted(unknown)}")
    wanted = [p for p in known if p in set(wanted) | {"radiance"}]
    film = Film(state.camera.width, state.camera.height, spp, seed)
    nch = 3 * len(wanted) + 1
    needs_dual = len(wanted) > 1
    cam = state.camera
    background_moves = cam.turns and bool(np.any(state.scene.background != 0))

    def tile_fn(tile):
        timer = state.timer
        t = time.perf_counter()
        s = film.samples(tile)
        n = len(s)
        o = np.ascontiguousarray(np.broadcast_to(cam.C, (n, 3)))
        d = cam.ray_directions(s)
        hits, verts = paths.trace_paths(state, o, d, max_bounces, bounce_rng(seed, tile))
        t = timer.add("trace", t)
        miss = np.flatnonzero(~hits.hit)
        has_hits = len(verts[0].sample) > 0
        terms = {}
        mp = None
        if needs_dual and has_hits:
            mp = interior.MaterialPaths(state, verts, n)
            L = mp.radiance()
        elif has_hits:
            L = paths.path_radiance(state, verts, n)
        else:
            L = np.zeros((n, 3))
        L[miss] = state.scene.background
        terms["radiance"] = (None, None, L)
        t = timer.add("shade", t)
        if "grad_interior" in wanted:
            gx, gy, h = mp.interior_terms() if mp else tuple(np.zeros((n, 3)) for _ in range(3))
            if background_moves and len(miss):
                gx[miss], gy[miss], h[miss] = interior.background_terms(state, d[miss])
            terms["grad_interior"] = (gx, gy, h)
            t = timer.add("interior", t)
        if "grad_pathwarp" in wanted or "divergence_gv" in wanted:
            if has_hits:
                gx, gy, h, warp = pathwarp.pathwarp_terms(state, verts, n)
            else:
                gx, gy, h = (np.zeros((n, 3)) for _ in range(3))
                warp = tuple(np.zeros((n, 3)) for _ in range(3))
            if background_moves and len(miss):
                # directions carry no tangential velocity: the seed's form is the interior one
                gx[miss], gy[miss], h[miss] = interior.background_terms(state, d[miss])
            terms["grad_pathwarp"] = (gx, gy, h)
            terms["divergence_gv"] = warp
            t = timer.add("pathwarp", t)
        motion = [p for p in wanted if p in MOTION_PASSES or p.startswith("velocity_path_b")]
        if motion:
            values = mp.motion_passes() if mp else {}
            for name in motion:
                v = values.get(name, np.zeros((n, 3)))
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


def bounce_rng(seed: int, tile) -> np.random.Generator:
    """Bounce directions: their own stream per tile, the same for every scene state (CRN)."""
    return np.random.default_rng([seed, 7, tile.index])
