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
#: points on shadow edges, per light and part (1: edges whose shadow the pilot saw, 2: the
#: others; :mod:`core.boundary`)
SHADOW_EDGE = 21
#: seed offset of the fd reference of the error report (independent of the estimators' noise)
REFERENCE_SEED_OFFSET = 1_000_003


def _key(seed: int, stream: int, keys) -> np.ndarray:
    return np.random.SeedSequence([int(seed), int(stream), *(int(k) for k in keys)]).generate_state(2, np.uint64)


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


@dataclass(frozen=True)
class PathStreams:
    """The random numbers of a batch of paths: image samples ``first … first+n−1`` of a job.
    Path ``i`` of the batch gets the same numbers at every depth whatever else happened (CRN)."""

    seed: int
    first: int
    n: int
    stream_base: int = 0        # distinguishes independent path batches (e.g. boundary rays)

    def bounce(self, depth: int) -> np.ndarray:
        """(n, 3) uniforms of the bounce leaving depth ``depth`` (2 for the direction, 1 lobe)."""
        return uniforms(self.seed, BOUNCE, self.first, self.n, 3, (self.stream_base, depth))

    def light(self, depth: int, width: int = 3) -> np.ndarray:
        """(n, width) uniforms of next-event estimation at depth ``depth``."""
        return uniforms(self.seed, LIGHT, self.first, self.n, width, (self.stream_base, depth))
