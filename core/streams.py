"""Named random streams, counter-based: every random number of a job is the ``i``-th number of a
stream keyed by ``(seed, stream, *keys)``, so

* images depend on the seed only — never on the thread count or on how the work is cut into
  work items (:meth:`core.film.Film.samples` reads sample ``i``'s numbers wherever its tile
  starts);
* the ``fd`` renders at ``p0 ± h`` use the same numbers for the same image sample, bounce and
  light sample (common random numbers, DESIGN §5);
* adding a stream never shifts the numbers of another.

The generator is Philox (counter-based: jumping to number ``i`` costs O(1)); its key comes from
numpy's ``SeedSequence`` over the key words.  The stream numbers are part of the output's
identity (changing one changes every image that uses it), so they are fixed here and nowhere
else.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

#: image-plane positions of the samples (:meth:`core.film.Film.samples`)
IMAGE = 0
#: BSDF-sampled bounce directions, per path depth (:mod:`core.paths`)
BOUNCE = 7
#: light choice and the point on the light of next-event estimation, per path depth (:mod:`core.lights`)
LIGHT = 8
#: points on primary silhouette edges (:mod:`core.boundary`)
PRIMARY_EDGE = 11
#: the paths traced just outside primary silhouettes (:mod:`core.boundary`)
PRIMARY_EDGE_PATHS = 12
#: points on the curves where moving surfaces cross, and the paths traced either side of
#: them (:func:`core.boundary.add_crossings`)
CROSSING_EDGE = 13
CROSSING_EDGE_PATHS = 14
#: points on shadow edges, per light and part (1: edges whose shadow the pilot saw, 2: the
#: others; :mod:`core.boundary`)
SHADOW_EDGE = 21
#: the light points of shadow-edge samples of lights with a size, per light and part (0: the
#: pilot; :mod:`core.penumbra`)
SHADOW_LIGHT = 22
#: the edge point of the bounce boundary at each camera hit, and the paths traced behind it
#: (:mod:`core.secondary`)
BOUNCE_EDGE = 23
BOUNCE_EDGE_PATHS = 24
#: the curve point of the first bounce's visibility across crossing surfaces at each camera
#: hit, and the paths traced either side of it (:func:`core.secondary.crossing_boundary`)
CROSSING_BOUNCE = 25
CROSSING_BOUNCE_PATHS = 26           # and 27
#: seed offset of the fd reference of the error report (independent of the estimators' noise)
REFERENCE_SEED_OFFSET = 1_000_003


def _key(seed: int, stream: int, keys) -> np.ndarray:
    return _key_of(int(seed), int(stream), tuple(map(int, keys)))


@functools.lru_cache(maxsize=4096)
def _key_of(seed: int, stream: int, keys: tuple) -> np.ndarray:
    """The Philox key of ``(seed, stream, *keys)``, made once: ``SeedSequence`` costs about 15 µs
    of pure Python under the GIL, and every work item asks for the same few keys."""
    key = np.random.SeedSequence([seed, stream, *keys]).generate_state(2, np.uint64)
    key.flags.writeable = False          # shared by every caller (Philox copies it)
    return key


def uniforms(seed: int, stream: int, first: int, count: int, width: int = 1, keys=()) -> np.ndarray:
    """Rows ``first … first+count−1`` (each ``width`` uniforms in [0, 1)) of the stream."""
    bg = np.random.Philox(key=_key(seed, stream, keys))
    n = int(first) * int(width)
    bg.advance(n // 4)                       # Philox makes four 64-bit words per counter step
    if n % 4:
        bg.random_raw(n % 4)
    return np.random.Generator(bg).random((int(count), int(width)))


def rng(seed: int, stream: int, *keys: int) -> np.random.Generator:
    """A sequential generator of ``stream`` for ``seed`` and the extra ``keys`` (for draws whose
    count does not depend on the work split, e.g. edge samples)."""
    return np.random.Generator(np.random.Philox(key=_key(seed, stream, keys)))


def jitter_grid(spp: int):
    """The ``nx × ny = spp`` grid of a cell's strata, as square as ``spp`` allows (the film's)."""
    nx = max(d for d in range(1, int(np.sqrt(spp)) + 1) if spp % d == 0)
    return nx, spp // nx


def stratified(seed: int, stream: int, first: int, count: int, width: int, spp: int, keys=()) -> np.ndarray:
    """Rows ``first … first+count−1`` of ``stream`` (``width`` uniforms each) stratified over each
    image cell's ``spp`` samples (sample ``g`` is sample ``g mod spp`` of cell ``g div spp``): the
    columns in pairs, each pair jittered in the cell's ``nx × ny`` strata, a lone last column in
    ``spp`` strata, every pair of every cell with its own random permutation of the strata (so
    the pairs are independent of each other and of the image position, as padded stratified
    sampling).  Every row is uniform on [0, 1)^width; the mean over a cell's samples of a smooth
    integrand converges like a stratified one.  Depends on the seed and the global sample index
    only (not on the work split)."""
    g = int(first) + np.arange(int(count))
    if count == 0 or spp <= 1:
        return uniforms(seed, stream, first, count, width, keys)
    c0, c1 = int(first) // spp, (int(first) + int(count) - 1) // spp + 1
    cell, k = g // spp - c0, g % spp
    nx, ny = jitter_grid(spp)
    out = np.empty((int(count), int(width)))
    jit = uniforms(seed, stream, first, count, width, keys)
    for p, j in enumerate(range(0, width, 2)):
        order = uniforms(seed, stream, c0 * spp, (c1 - c0) * spp, 1, tuple(keys) + (1_000 + p,)).reshape(c1 - c0, spp)
        rank = np.argsort(np.argsort(order, axis=1), axis=1)[cell, k]        # the stratum of each sample
        if j + 1 < width:
            out[:, j] = (rank % nx + jit[:, j]) / nx
            out[:, j + 1] = (rank // nx + jit[:, j + 1]) / ny
        else:
            out[:, j] = (rank + jit[:, j]) / spp
    return out


@dataclass(frozen=True)
class PathStreams:
    """The random numbers of a batch of paths: image samples ``first … first+n−1`` of a job.
    Path ``i`` of the batch gets the same numbers at every depth whatever else happened (CRN).
    With ``spp`` (the samples of each image cell) the camera vertex's light and bounce numbers
    are stratified over each cell's samples (:func:`stratified`), as the image positions are."""

    seed: int
    first: int
    n: int
    stream_base: int = 0        # distinguishes independent path batches (e.g. boundary rays)
    spp: int = 0                # samples per image cell (0: no stratification)

    def _draw(self, stream, depth, width):
        keys = (self.stream_base, depth)
        if depth == 0 and self.spp > 1:
            return stratified(self.seed, stream, self.first, self.n, width, self.spp, keys)
        return uniforms(self.seed, stream, self.first, self.n, width, keys)

    def bounce(self, depth: int) -> np.ndarray:
        """(n, 3) uniforms of the bounce leaving depth ``depth`` (2 for the direction, 1 lobe)."""
        return self._draw(BOUNCE, depth, 3)

    def light(self, depth: int, width: int = 3) -> np.ndarray:
        """(n, width) uniforms of next-event estimation at depth ``depth``."""
        return self._draw(LIGHT, depth, width)
