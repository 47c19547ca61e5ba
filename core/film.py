"""Image samples and the tent pixel filter (DESIGN §2).

The filter of pixel ``j`` is ``h_j(s) = t(s_x − c_jx) t(s_y − c_jy)`` with ``t(d) = max(0, 1 − |d|)``;
it integrates to 1, so a pixel value is ``I_j = ∫ h_j(s) L(s) ds``.  Samples are stratified over
the image extended by 1 px on every side (each filter support is covered): ``spp`` samples in
every cell of the ``(W+2)×(H+2)`` grid, jittered on an ``nx × ny = spp`` grid as square as the
divisors of ``spp`` allow (``n × n`` for ``spp = n²``, ``2 × 4`` for 8, ``1 × p`` for a prime).  With density ``spp`` per px², ``I_j ≈ Σ_s h_j(s) L(s) / spp``; the film divides by the weight
``Σ_s h_j(s)`` itself instead of its expectation ``spp`` (:meth:`Film.finish`).

Samples are generated in *tiles* (work items) of at most ``tile_samples`` samples, whatever the
image width or ``spp``: a run of whole cells in raster order, or, when one cell holds more than
``tile_samples`` samples, a slice of one cell's samples.  Peak memory per thread is therefore
bounded by ``tile_samples``.  Each tile has its own seeded generator (:mod:`core.streams`), so
the samples do not depend on how tiles are spread over threads: same seed and tile size, same
image.

A film may sample only some *rows* of the extended grid (``rows``: the sample-count pilot of
:mod:`core.samples`).  Its cells are those rows' in order, and it splats each sample moved up or
down by whole pixels so that the rows lie next to each other: the film is then an ordinary film
of ``len(rows) − 2`` pixel rows (a mosaic of the image's), whose every pixel sums the
contributions of independent cells with the tent weights they have in the image.  So its pixel
variances, summed, estimate the image's over the same cells, in a work item of a fraction of the
image's size.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import streams
from .settings import TILE_SAMPLES

#: samples per splat chunk (the splat's temporaries: about 150 bytes a sample)
SPLAT_CHUNK = 1 << 14


@dataclass(frozen=True)
class Tile:
    """Cells ``[cell0, cell1)`` of the extended grid in raster order (cell ``c`` is at column
    ``c % (W+2)``, row ``c // (W+2)``; row 0 is one px above the image), samples ``[k0, k1)`` of
    each cell's ``spp``."""

    index: int
    cell0: int
    cell1: int
    k0: int
    k1: int
    ew: int

    @property
    def row0(self) -> int:
        """First row of cells the tile touches."""
        return self.cell0 // self.ew

    @property
    def row1(self) -> int:
        """One past the last row of cells the tile touches."""
        return (self.cell1 - 1) // self.ew + 1

    @property
    def n_samples(self) -> int:
        return (self.cell1 - self.cell0) * (self.k1 - self.k0)


class Film:
    """Sample layout and splatting for a ``width × height`` image at ``spp`` samples/px²."""

    def __init__(self, width: int, height: int, spp: int, seed: int = 0, tile_samples: int = TILE_SAMPLES,
                 rows=None):
        if spp < 1:
            raise ValueError(f"spp must be at least 1, got {spp}")
        if tile_samples < 1:
            raise ValueError(f"tile_samples must be at least 1, got {tile_samples}")
        #: the extended grid's rows sampled (increasing; None: all) and where each lies
        self.rows = None
        if rows is not None:
            rows = np.asarray(rows, dtype=np.int64)
            if len(rows) < 3 or np.any(np.diff(rows) <= 0) or rows[0] < 0 or rows[-1] >= int(height) + 2:
                raise ValueError(f"rows must be at least 3 increasing rows of the {int(height) + 2}-row extended grid")
            self.rows, height = rows, len(rows) - 2
        self.width, self.height, self.spp, self.seed = int(width), int(height), int(spp), int(seed)
        self.ew, self.eh = self.width + 2, self.height + 2
        cells = self.ew * self.eh
        if self.spp <= tile_samples:
            per = max(1, int(tile_samples) // self.spp)
            spans = [(c, min(c + per, cells), 0, self.spp) for c in range(0, cells, per)]
        else:
            spans = [(c, c + 1, k, min(k + int(tile_samples), self.spp))
                     for c in range(cells) for k in range(0, self.spp, int(tile_samples))]
        self.tiles = [Tile(i, *span, self.ew) for i, span in enumerate(spans)]

    @property
    def grid(self):
        """The jitter grid ``nx × ny = spp`` in each cell, as square as ``spp`` allows."""
        nx = max(d for d in range(1, int(np.sqrt(self.spp)) + 1) if self.spp % d == 0)
        return nx, self.spp // nx

    def first_sample(self, tile: Tile) -> int:
        """Index of the tile's first sample among all of the image's (``cell·spp + k``)."""
        return tile.cell0 * self.spp + tile.k0

    def samples(self, tile: Tile, stream: int = streams.IMAGE) -> np.ndarray:
        """Image positions (N,2) of the tile's samples; ``stream`` selects an independent set:
        sample ``k = j·nx + i`` of a cell is uniform in stratum ``(i, j)`` of the cell."""
        ns, nc = tile.k1 - tile.k0, tile.cell1 - tile.cell0
        cell = np.arange(tile.cell0, tile.cell1)
        nx, ny = self.grid
        u = streams.uniforms(self.seed, stream, self.first_sample(tile), nc * ns, 2).reshape(nc, ns, 2)
        k = np.arange(tile.k0, tile.k1)
        out = np.empty((nc, ns, 2))
        # extended cell (cx, cy) covers image [cx-1, cx] x [cy-1, cy]
        np.add(u[..., 0], k % nx, out=out[..., 0])
        out[..., 0] *= 1.0 / nx
        out[..., 0] += (cell % self.ew - 1.0)[:, None]
        np.add(u[..., 1], k // nx, out=out[..., 1])
        out[..., 1] *= 1.0 / ny
        row = cell // self.ew if self.rows is None else self.rows[cell // self.ew]
        out[..., 1] += (row - 1.0)[:, None]
        return out.reshape(nc * ns, 2)

    def on_film(self, tile: Tile, s: np.ndarray) -> np.ndarray:
        """Where the tile's samples ``s`` (image positions) are splatted: ``s`` itself, or, on a
        film of some ``rows``, moved by whole pixels from grid row ``rows[v]`` to its row ``v``."""
        if self.rows is None:
            return s
        v = np.repeat(np.arange(tile.cell0, tile.cell1) // self.ew, tile.k1 - tile.k0)
        out = np.array(s, dtype=np.float64, copy=True)
        out[:, 1] -= self.rows[v] - v
        return out

    @property
    def stride(self) -> int:
        return self.width + 4

    def new_image(self, channels: int = 3) -> np.ndarray:
        """Accumulator with a 2 px border, so every sample's 2×2 footprint lands inside."""
        return np.zeros(((self.height + 4) * self.stride, channels))

    def tile_rows(self, tile: Tile):
        """Rows ``[r0, r1)`` of the bordered accumulator that the tile's footprints reach."""
        return tile.row0, min(tile.row1 + 2, self.height + 4)

    def footprint(self, s: np.ndarray):
        """The 2×2 pixels each sample touches: flat indices into :meth:`new_image` and weights.

        Returns ``(idx (N,4), w (N,4), gx (N,4), gy (N,4))`` with ``w = h_j(s)`` and
        ``(gx, gy) = ∇_s h_j(s)``.  With ``f = s − c_left`` in [0, 1) the left/right tents are
        ``1 − f`` and ``f`` with slopes −1 and +1 (likewise in y), in the order
        (left, top), (right, top), (left, bottom), (right, bottom).
        """
        idx, w, (fx, fy, ex, ey) = self.taps(s)
        gx = np.stack([-ey, ey, -fy, fy], axis=1)
        gy = np.stack([-ex, -fx, ex, fx], axis=1)
        return idx.T, w.T, gx, gy

    def taps(self, s: np.ndarray):
        """:meth:`footprint` by rows: ``idx`` (4,N), ``w`` (4,N) and the tent parts
        ``(fx, fy, 1 − fx, 1 − fy)`` (N,) each, from which the slopes follow (long contiguous rows:
        numpy is slow on short trailing axes)."""
        sx = s[:, 0] - 0.5
        sy = s[:, 1] - 0.5
        c0x, c0y = np.floor(sx), np.floor(sy)     # left / top pixel whose centre is ≤ s
        fx, fy = sx - c0x, sy - c0y
        ex, ey = 1.0 - fx, 1.0 - fy
        n, st = len(s), self.stride
        idx = np.empty((4, n), np.int64)
        np.add(c0y, 2.0, out=c0y)
        c0y *= st
        c0y += c0x
        c0y += 2.0
        idx[0] = c0y
        np.add(idx[0], 1, out=idx[1])
        np.add(idx[0], st, out=idx[2])
        np.add(idx[0], st + 1, out=idx[3])
        w = np.empty((4, n))
        np.multiply(ex, ey, out=w[0])
        np.multiply(fx, ey, out=w[1])
        np.multiply(ex, fy, out=w[2])
        np.multiply(fx, fy, out=w[3])
        return idx, w, (fx, fy, ex, ey)

    def splat_terms(self, s: np.ndarray, terms, offset: int, rows: int) -> np.ndarray:
        """One accumulator ``(rows, 3·len(terms) + 1)`` for samples ``s``: every pass's
        ``(gx, gy, h)`` (each (N,3) or None) splatted as ``∂_x h_j·gx + ∂_y h_j·gy + h_j·h``, and
        the filter weight ``Σ_s h_j(s)`` in the last channel; row ``r`` is pixel ``r + offset`` of
        :meth:`new_image`.  One bincount per channel over the four taps, whose weights are
        summed first (the slopes are ``∓(1 − f)``, ``∓f`` of the other axis).  Samples go in
        chunks of :data:`SPLAT_CHUNK`, so the temporaries stay in cache and do not grow with the
        work item."""
        acc = np.zeros((rows, 3 * len(terms) + 1))
        for a in range(0, len(s), SPLAT_CHUNK):
            b = min(a + SPLAT_CHUNK, len(s))
            self._splat_chunk(acc, s[a:b], [tuple(None if x is None else x[a:b] for x in t) for t in terms], offset)
        return acc

    def _splat_chunk(self, acc, s, terms, offset):
        rows = len(acc)
        idx, w, (fx, fy, ex, ey) = self.taps(s)
        if offset:
            idx -= offset
        flat = idx.ravel()
        v = np.empty_like(w)
        t, u = np.empty(len(s)), np.empty(len(s))
        for k, (gx, gy, h) in enumerate(terms):
            for c in range(3):
                np.multiply(w, h[:, c], out=v)
                if gx is not None:
                    np.multiply(ey, gx[:, c], out=t)       # ∂_x of the top taps: ∓(1 − fy)
                    np.multiply(fy, gx[:, c], out=u)       # … of the bottom taps: ∓fy
                    v[0] -= t
                    v[1] += t
                    v[2] -= u
                    v[3] += u
                    np.multiply(ex, gy[:, c], out=t)       # ∂_y of the left taps: ∓(1 − fx)
                    np.multiply(fx, gy[:, c], out=u)
                    v[0] -= t
                    v[1] -= u
                    v[2] += t
                    v[3] += u
                acc[:, 3 * k + c] += np.bincount(flat, weights=v.ravel(), minlength=rows)
        acc[:, -1] += np.bincount(flat, weights=w.ravel(), minlength=rows)

    def splat(self, acc: np.ndarray, idx: np.ndarray, weight: np.ndarray, value: np.ndarray,
              offset: int = 0) -> None:
        """``acc[idx − offset] += weight · value`` over every footprint pixel (bincount)."""
        flat = idx.ravel() - offset
        for c in range(acc.shape[1]):
            acc[:, c] += np.bincount(flat, weights=(weight * value[:, c:c + 1]).ravel(),
                                     minlength=acc.shape[0])

    def finish(self, acc: np.ndarray) -> np.ndarray:
        """Drop the border and normalise: (H, W, C−1), top row first.

        The last channel of ``acc`` holds ``W_j = Σ_s h_j(s)``, the filter weight each pixel
        received; dividing by it (rather than by ``spp``, its expectation) makes a constant
        radiance exact and changes nothing else: ``W_j`` depends on the samples only, not on
        ``p``, so it scales every estimator of a pixel alike (as pbrt's film does).
        """
        img = self.inner(acc)
        return img[..., :-1] / img[..., -1:]

    def finish_rows(self, block: np.ndarray, b0: int, b1: int, images) -> None:
        """:meth:`finish` of rows ``[b0, b1)`` of an accumulator (``block``, complete) into their
        image rows of ``images``, (H, W, c) arrays whose channels, in order, are the
        accumulator's C−1 (one image per pass, of its own dtype: a float32 one holds the
        float64 quotient rounded, the same values as rounding the float64 image), the border
        dropped; non-finite values raise."""
        lo, hi = max(b0, 2), min(b1, self.height + 2)
        if hi <= lo:
            return
        rows = block.reshape(b1 - b0, self.stride, -1)[lo - b0:hi - b0, 2:-2]
        c = 0
        for img in images:
            part, num = img[lo - 2:hi - 2], rows[..., c:c + img.shape[-1]]
            c += img.shape[-1]
            if img.dtype == rows.dtype:
                np.divide(num, rows[..., -1:], out=part)
            else:                                  # divided in float64, then rounded
                part[...] = num / rows[..., -1:]
            if not np.all(np.isfinite(part)):
                raise FloatingPointError("non-finite values in the image (a bug: please report the scene)")

    def inner(self, acc: np.ndarray) -> np.ndarray:
        """(H, W, C) view of a :meth:`new_image` accumulator without its 2 px border."""
        return acc.reshape(self.height + 4, self.width + 4, -1)[2:-2, 2:-2]
