"""The one tile driver: every image pass of one scene state from one set of image samples
(DESIGN §1, §3-4).

Per work item (:class:`core.film.Tile`, at most ``Settings.tile_samples`` samples): image
samples → camera rays → paths (:func:`core.paths.trace_paths`) → the per-sample terms of every
asked pass → one splat.  Every pass is a filtered per-pixel sum over the same samples,
normalised by the filter weight (:meth:`core.film.Film.finish`): a pass is a sum of terms
``∂_x h_j·gx + ∂_y h_j·gy + h_j·h`` per sample; value passes (radiance, velocities, divergence)
have only the ``h`` part.  Tiles run on this process and worker processes, or on threads
(:func:`core.parallel.map_job`), and are summed in tile order, so the image depends on the seed
and the tile size only (not on the thread count or how the tiles were spread).

Pass names (the headless interface): ``radiance``, ``grad_interior`` (:mod:`core.interior`),
``grad_boundary_bounce`` (the visibility of the first bounce, :mod:`core.secondary`; a part of
``grad_boundary``),
``grad_pathwarp`` and ``divergence_gv`` (:mod:`core.pathwarp`), ``flow``, ``velocity_world``,
``velocity_path`` (``velocity_path_b2`` … per bounce), ``divergence``, ``grad_warp`` and
``warp_field`` (:mod:`core.warp`).  The plain radiance image
is the pass set ``{"radiance"}`` (:func:`render_radiance`).
"""
from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import numpy as np

from . import interior, paths, pathwarp, secondary, streams, warp
from .film import Film
from .parallel import map_job
from .settings import settings_of
from .state import SceneState
from .workers import Job

GRADIENT_PASSES = ("grad_interior", "grad_pathwarp", "divergence_gv", "grad_warp", "warp_field",
                   "grad_boundary_bounce")
MOTION_PASSES = ("flow", "velocity_world", "velocity_path", "divergence")
ALL_PASSES = ("radiance",) + GRADIENT_PASSES + MOTION_PASSES
#: the timer stage each pass's own work is counted under (shared work: "radiance", "splat")
STAGE_OF = {"radiance": "radiance", "grad_interior": "grad_interior", "grad_pathwarp": "grad_pathwarp",
            "divergence_gv": "grad_pathwarp", "grad_warp": "grad_warp", "warp_field": "grad_warp",
            "grad_boundary_bounce": "boundary_bounce", **{p: "motion" for p in MOTION_PASSES}}
WARP_PASSES = ("grad_warp", "warp_field")


def bounce_passes(max_bounces: int):
    """``velocity_path_b2`` … for the vertices after the first bounce."""
    return tuple(f"velocity_path_b{k}" for k in range(2, max_bounces + 2))


def is_motion(name: str) -> bool:
    return name in MOTION_PASSES or name.startswith("velocity_path_b")


def stage_of(name: str) -> str:
    return "motion" if is_motion(name) else STAGE_OF[name]


@dataclass
class TileWork:
    """One work item's traced paths, shared by every pass's terms."""

    state: SceneState
    s: np.ndarray            # (N,2) image positions
    d: np.ndarray            # (N,3) camera-ray directions
    hits: object
    verts: list
    dual: bool               # some pass needs the material tangent
    rand: object = None      # the batch's random numbers (core.streams.PathStreams)

    @property
    def n(self) -> int:
        return len(self.s)

    @functools.cached_property
    def miss(self) -> np.ndarray:
        return np.flatnonzero(~self.hits.hit)

    @property
    def has_hits(self) -> bool:
        return len(self.verts[0].sample) > 0

    @functools.cached_property
    def mp(self):
        """The paths on duals along the material tangent (None without hits)."""
        return interior.MaterialPaths(self.state, self.verts, self.n) if self.has_hits else None

    def zeros(self, k=3):
        return tuple(np.zeros((self.n, 3)) for _ in range(k))


def radiance_terms(w: TileWork, L=None) -> dict:
    """``L`` per sample: the paths' radiance (``L`` when a pass made it already, else the
    material duals' values when they exist, else the traced values alone), the background where
    the camera ray missed."""
    if L is None:
        mp = w.__dict__.get("mp")          # the material duals, if a pass built them
        if mp is not None and mp.has_contributions:
            L = mp.radiance()
        elif w.has_hits:
            L = paths.path_radiance(w.state, w.verts, w.n)
        else:
            L = np.zeros((w.n, 3))
    L[w.miss] = w.state.lights.camera_background(w.d[w.miss])
    return {"radiance": (None, None, L)}


def _background_moves(state) -> bool:
    """The background seen past the geometry changes in the image: the camera turns, or the
    world's strength or colour depends on p (never when camera rays do not see the world)."""
    lights = state.lights
    if not lights.camera_sees_world:
        return False
    return (state.camera.turns and len(lights.world) > 0) or lights.background_varies


def interior_terms(w: TileWork) -> dict:
    gx, gy, h = w.mp.interior_terms() if w.mp is not None else w.zeros()
    if _background_moves(w.state) and len(w.miss):
        gx[w.miss], gy[w.miss], h[w.miss] = interior.background_terms(w.state, w.d[w.miss])
    return {"grad_interior": (gx, gy, h)}


def pathwarp_terms(w: TileWork, warp_wanted: bool = True) -> dict:
    L = None
    if w.has_hits:
        gx, gy, h, warp, L = pathwarp.pathwarp_terms(w.state, w.verts, w.n, warp_wanted)
    else:
        gx, gy, h = w.zeros()
        warp = w.zeros()
    if _background_moves(w.state) and len(w.miss):
        # directions carry no tangential velocity: the seed's form is the interior one
        gx[w.miss], gy[w.miss], h[w.miss] = interior.background_terms(w.state, w.d[w.miss])
    out = {"grad_pathwarp": (gx, gy, h)}
    if warp_wanted:
        out["divergence_gv"] = warp
    return out, L


def warp_pass_terms(w: TileWork, band, names, terms: dict, max_bounces: int) -> dict:
    """``grad_warp`` (the interior term plus the area form of the boundary term, :mod:`core.warp`;
    the interior term alone when no border moves, ``band`` None) and ``warp_field`` (``ṡ + W`` in
    px per unit p, as ``flow``)."""
    if band is None:
        idx, bgx, bgy, bh, W = np.zeros(0, np.int64), 0.0, 0.0, 0.0, 0.0
    else:
        idx, bgx, bgy, bh, W = warp.warp_terms(w.state, band, w.s, w.d, w.rand, max_bounces, w.hits.prim,
                                                terms["radiance"][2])
    out = {}
    if "grad_warp" in names:
        gx, gy, h = (np.array(a, copy=True) for a in (terms.get("grad_interior") or interior_terms(w)["grad_interior"]))
        gx[idx] += bgx
        gy[idx] += bgy
        h[idx] += bh
        out["grad_warp"] = (gx, gy, h)
    if "warp_field" in names:
        v = np.array(terms["flow"][2] if "flow" in terms else motion_terms(w, ["flow"])["flow"][2], copy=True)
        v[idx, :2] += W
        out["warp_field"] = (None, None, v)
    return out


def motion_terms(w: TileWork, names) -> dict:
    values = w.mp.motion_passes() if w.mp is not None else {}
    cam = w.state.camera
    out = {}
    for name in names:
        v = values.get(name, np.zeros((w.n, 3)))
        if name == "flow" and cam.turns and len(w.miss):
            # directions seen past the geometry move with the camera's rotation only
            v[w.miss, :2] = cam.image_velocity(cam.C + w.d[w.miss], np.broadcast_to(cam.dC, (len(w.miss), 3)))
        out[name] = (None, None, v)
    return out


def render_passes(state: SceneState, settings, wanted, on_tile=None, rows=None, narrow=()) -> dict:
    """Images (H, W, 3), top row first, of the ``wanted`` passes of ``state`` (``radiance``
    always included); ``on_tile(done, total)`` after each work item.  ``rows``: only these rows
    of the extended sample grid, on a film of ``len(rows) − 2`` rows (:class:`core.film.Film`;
    the sample-count pilot).  The passes named in ``narrow`` come as float32 (a run's results:
    the float64 images rounded, row by row, never all of them in float64), the others float64."""
    settings = settings_of(settings)
    known = ALL_PASSES + bounce_passes(settings.max_bounces)
    unknown = set(wanted) - set(known)
    if unknown:
        raise ValueError(f"unknown pass(es) {sorted(unknown)}")
    wanted = tuple(p for p in known if p in set(wanted) | {"radiance"})
    film = Film(state.camera.width, state.camera.height, settings.spp, settings.seed, settings.tile_samples, rows)
    job = Job(tile_function, state, (settings.for_worker(), wanted, rows))
    dtypes = [np.float32 if name in narrow else np.float64 for name in wanted]
    return dict(zip(wanted, accumulate(film, job, [3] * len(wanted), settings, on_tile, dtypes)))


def tile_function(state: SceneState, settings, wanted: tuple, rows=None):
    """The work function of :func:`render_passes`: tile → its accumulator ``(r0, r1, acc)``
    (built where the tile is computed: this process or a worker, :mod:`core.workers`)."""
    motion = [p for p in wanted if is_motion(p)]
    film = Film(state.camera.width, state.camera.height, settings.spp, settings.seed, settings.tile_samples, rows)
    cam, timer, seed = state.camera, state.timer, settings.seed
    warped = [p for p in wanted if p in WARP_PASSES]
    band = None
    if warped and warp.borders_move(state):
        t = time.perf_counter()
        band = warp.edges_of(state)
        timer.add("grad_warp", t)
    bounce_edges = bounce_crossings = None
    if "grad_boundary_bounce" in wanted:
        if secondary.needed(state, settings):
            bounce_edges = secondary.BounceEdges(state)
        bounce_crossings = secondary.crossing_segments(state, settings)
    dual = any(p not in ("radiance", "grad_boundary_bounce") for p in wanted)

    def tile_fn(tile):
        t = time.perf_counter()
        s = film.samples(tile)
        o = np.broadcast_to(cam.C, (len(s), 3))     # one origin: the tracer copies it to float32 once
        d = cam.ray_directions(s)
        rand = streams.PathStreams(seed, film.first_sample(tile), len(s), spp=film.spp)
        hits, verts = paths.trace_paths(state, o, d, settings.max_bounces, rand)
        w = TileWork(state, s, d, hits, verts, dual=dual, rand=rand)
        t = timer.add("radiance", t)         # tracing is the radiance pass's
        terms, L = {}, None
        if "grad_interior" in wanted:
            terms.update(interior_terms(w))
            t = timer.add("grad_interior", t)
        if "grad_pathwarp" in wanted or "divergence_gv" in wanted:
            pw, L = pathwarp_terms(w, "divergence_gv" in wanted)
            terms.update(pw)
            t = timer.add("grad_pathwarp", t)
        if motion:
            terms.update(motion_terms(w, motion))
            t = timer.add("motion", t)
        terms.update(radiance_terms(w, L))
        t = timer.add("radiance", t)
        if warped:                           # reads the radiance of the samples it re-traces
            terms.update(warp_pass_terms(w, band, warped, terms, settings.max_bounces))
            t = timer.add("grad_warp", t)
        if "grad_boundary_bounce" in wanted:
            b = (secondary.bounce_boundary(state, bounce_edges, verts[0], w.n, settings, film.first_sample(tile))
                 if bounce_edges is not None and w.has_hits else np.zeros((w.n, 3)))
            if bounce_crossings is not None and w.has_hits:
                b += secondary.crossing_boundary(state, bounce_crossings, verts[0], w.n, settings,
                                                 film.first_sample(tile))
            terms["grad_boundary_bounce"] = (None, None, b)
            t = timer.add("boundary_bounce", t)
        acc = splat_terms(film, tile, s, [terms[name] for name in wanted])
        timer.add("splat", t)
        return acc
    return tile_fn


def splat_terms(film: Film, tile, s: np.ndarray, terms: list):
    """One tile's accumulator ``(r0, r1, acc)``: every pass's ``(gx, gy, h)`` splatted with the
    tent weights and their gradients, and the filter weight in the last channel
    (:meth:`core.film.Film.splat_terms`)."""
    r0, r1 = film.tile_rows(tile)
    return r0, r1, film.splat_terms(film.on_film(tile, s), terms, r0 * film.stride, (r1 - r0) * film.stride)


def accumulate(film: Film, job: Job, channels: list, settings, on_tile=None, dtypes=None) -> list:
    """Sum the per-tile accumulators of ``job``'s work function in tile order and finish its
    images, one (H, W, c) array of ``dtypes`` (default float64) for each ``c`` of ``channels``
    (a pass each: the caller can convert and drop them one at a time,
    :func:`core.pipeline.compute`).

    Each accumulator's last channel is the filter weight (see :meth:`core.film.Film.finish`).
    Tiles come in raster order and a tile's footprints reach no row above its own first, so once
    a tile is added every row above the next tile's first is complete: it is finished then and
    dropped, and only the rows between are held (a few), never a full-size accumulator of every
    pass (at 1920×1080 the six image passes of ``TOTAL`` held 317 MB, and dividing it whole at
    the end took 0.5 s).  The same sums and divisions as finishing a full accumulator: the same
    image bit for bit.  Cancelling is checked after every work item.
    """
    dtypes = dtypes or [np.float64] * len(channels)
    out = [np.empty((film.height, film.width, c), dtype) for c, dtype in zip(channels, dtypes)]
    st, tiles = film.stride, film.tiles
    channels = sum(channels) + 1             # and the filter weight
    lo = hi = 0                              # bordered rows [lo, hi) are held
    held = np.zeros((0, channels))
    for k, (r0, r1, acc) in enumerate(map_job(job, tiles, settings)):
        settings.check_cancel()
        # complete once this tile is in: the rows above the next tile's first (after the last
        # tile, every row: each image row is finished exactly once, none left unwritten)
        done = film.tile_rows(tiles[k + 1])[0] if k + 1 < len(tiles) else film.height + 4
        if max(r1, done) > hi:
            held = np.concatenate([held, np.zeros(((max(r1, done) - hi) * st, channels))])
            hi = max(r1, done)
        held[(r0 - lo) * st:(r1 - lo) * st] += acc
        if done > lo:
            film.finish_rows(held[:(done - lo) * st], lo, done, out)
            held, lo = held[(done - lo) * st:], done
        if on_tile is not None:
            on_tile(k + 1, len(tiles))
    return out


def render_radiance(scene, settings=None, **fields) -> np.ndarray:
    """Radiance image (H, W, 3) of a :class:`core.scene.Scene` or :class:`SceneState`, tent
    filter, top row first; ``max_bounces`` as in Cycles (0 = direct light only)."""
    state = scene if isinstance(scene, SceneState) else SceneState(scene)
    return render_passes(state, settings_of(settings, **fields), ("radiance",))["radiance"]
