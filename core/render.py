"""The radiance image: image samples → camera rays → paths → tent splat (DESIGN §2-3).

``I_j = ∫ h_j(s) L(s) ds ≈ Σ_s h_j(s) L(s) / spp`` over stratified samples of the image extended
by 1 px.  Work is split in row tiles (:class:`core.film.Film`) traced on a thread pool; each tile
has its own seeded samples and its own accumulator, summed in tile order, so the image depends
on the seed only (not on the thread count).
"""
from __future__ import annotations

import functools
import threading
import time
from collections import defaultdict

import numpy as np

from .camera import PinholeCamera
from .film import Film
from .geometry import Geometry
from .parallel import ordered_map
from .radiance import DirectLighting
from .scene import Scene
from .tracer import Tracer


class StageTimer:
    """Seconds per named stage, summed over threads (thread-safe)."""

    def __init__(self):
        self.seconds = defaultdict(float)
        self._lock = threading.Lock()

    def add(self, name: str, t0: float) -> float:
        t1 = time.perf_counter()
        with self._lock:
            self.seconds[name] += t1 - t0
        return t1


class SceneState:
    """Everything built once per scene state: geometry, BVH, camera, lighting."""

    def __init__(self, scene: Scene, timer: StageTimer | None = None):
        scene.validate()
        self.timer = timer or StageTimer()
        t0 = time.perf_counter()
        self.scene = scene
        self.geom = Geometry(scene)
        self.tracer = Tracer(self.geom, scene.extent)
        self.camera = PinholeCamera(scene.camera)
        self.lighting = DirectLighting(scene, self.geom, self.tracer)
        self.timer.add("build_bvh", t0)

    @functools.cached_property
    def edges(self):
        """Mesh edges with their faces (built on first use: only the boundary term needs them)."""
        from .edges import mesh_edges
        return mesh_edges(self.geom)

    @property
    def warnings(self):
        return self.geom.warnings

    def radiance_tile(self, film: Film, tile, max_bounces: int = 0):
        """Accumulate one tile of the radiance image; returns (rows, accumulator)."""
        from .passes import bounce_rng
        from .paths import path_radiance, trace_paths
        timer = self.timer
        t = time.perf_counter()
        s = film.samples(tile)
        o = np.ascontiguousarray(np.broadcast_to(self.camera.C, (len(s), 3)))
        d = self.camera.ray_directions(s)
        t = timer.add("camera_rays", t)
        hits, verts = trace_paths(self, o, d, max_bounces, bounce_rng(film.seed, tile))
        L = path_radiance(self, verts, len(s)) if len(verts[0].sample) else np.zeros((len(s), 3))
        L[~hits.hit] = self.scene.background
        t = timer.add("trace_and_shade", t)
        r0, r1 = film.tile_rows(tile)
        acc = np.zeros(((r1 - r0) * film.stride, 4))
        idx, w, _, _ = film.footprint(s)
        film.splat(acc, idx, w, np.column_stack([L, np.ones(len(L))]), offset=r0 * film.stride)
        timer.add("splat", t)
        return r0, r1, acc

    def render(self, spp: int, seed: int = 0, threads=None, cancel=None, max_bounces: int = 0) -> np.ndarray:
        """Radiance image (H, W, 3), top row first."""
        film = Film(self.camera.width, self.camera.height, spp, seed)
        return accumulate(film, lambda tile: self.radiance_tile(film, tile, max_bounces), 4, threads, cancel)


class Cancelled(Exception):
    """Raised when a ``cancel()`` callback asked to stop."""


def accumulate(film: Film, tile_fn, channels: int, threads=None, cancel=None) -> np.ndarray:
    """Sum the per-tile accumulators of ``tile_fn`` in tile order and finish the image.

    Each accumulator's last channel is the filter weight (see :meth:`core.film.Film.finish`).
    """
    img = film.new_image(channels)
    for r0, r1, acc in ordered_map(tile_fn, film.tiles, threads):
        if cancel is not None and cancel():
            raise Cancelled()
        img[r0 * film.stride:r1 * film.stride] += acc
    out = film.finish(img)
    if not np.all(np.isfinite(out)):
        raise FloatingPointError("non-finite values in the image (a bug: please report the scene)")
    return out


def render_radiance(scene: Scene, spp: int, seed: int = 0, threads=None, max_bounces: int = 0) -> np.ndarray:
    """Radiance image of ``scene`` (H, W, 3), tent filter, top row first; ``max_bounces`` as in
    Cycles (0 = direct light only)."""
    return SceneState(scene).render(spp, seed, threads, max_bounces=max_bounces)
