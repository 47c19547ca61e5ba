"""Image samples and the tent pixel filter (DESIGN §2).

The filter of pixel ``j`` is ``h_j(s) = t(s_x − c_jx) t(s_y − c_jy)`` with ``t(d) = max(0, 1 − |d|)``;
it integrates to 1, so a pixel value is ``I_j = ∫ h_j(s) L(s) ds``.  Samples are stratified over
the image extended by 1 px on every side (each filter support is covered): ``spp`` samples in
every cell of the ``(W+2)×(H+2)`` grid, jittered on an ``nx × ny = spp`` grid as square as the
divisors of ``spp`` allow (``n × n`` for ``spp = n²``, ``2 × 4`` for 8, ``1 × p`` for a prime).  With density ``spp`` per px², ``I_j ≈ Σ_s h_j(s) L(s) / spp``; the film divides by the weight
``Σ_s h_j(s)`` itself instead of its expectation ``spp`` (:meth:`Film.finish`).

Samples are generated in *tiles* of rows, each with its own seeded generator, so the samples do
not depend on how tiles are spread over threads: same seed, same image.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Tile:
    index: int
    row0: int      # first row of cells (in the extended grid, row 0 = one px above the image)
    row1: int


class Film:
    """Sample layout and splatting for a ``width × height`` image at ``spp`` samples/px²."""

    def __init__(self, width: int, height: int, spp: int, seed: int = 0, tile_samples: int = 1 << 16):
        if spp < 1:
            raise ValueError(f"spp must be at least 1, got {spp}")
        self.width, self.height, self.spp, self.seed = int(width), int(height), int(spp), int(seed)
        self.ew, self.eh = self.width + 2, self.height + 2
        rows = max(1, tile_samples // (self.ew * self.spp))
        self.tiles = [Tile(i, r, min(r + rows, self.eh)) for i, r in enumerate(range(0, self.eh, rows))]

    @property
    def grid(self):
        """The jitter grid ``nx × ny = spp`` in each cell, as square as ``spp`` allows."""
        nx = max(d for d in range(1, int(np.sqrt(self.spp)) + 1) if self.spp % d == 0)
        return nx, self.spp // nx

    @property
    def n_samples(self) -> int:
        return self.ew * self.eh * self.spp

    def samples(self, tile: Tile, stream: int = 0) -> np.ndarray:
        """Image positions (N,2) of the tile's samples; ``stream`` selects an independent set."""
        rng = np.random.default_rng([self.seed, stream, tile.index])
        nrow = tile.row1 - tile.row0
        cy, cx = np.meshgrid(np.arange(tile.row0, tile.row1), np.arange(self.ew), indexing="ij")
        cx = np.repeat(cx.ravel(), self.spp)
        cy = np.repeat(cy.ravel(), self.spp)
        nx, ny = self.grid
        u = rng.random((nrow * self.ew * self.spp, 2))
        k = np.tile(np.arange(self.spp), nrow * self.ew)
        u = (np.stack([k % nx, k // nx], axis=1) + u) / [nx, ny]
        # extended cell (cx, cy) covers image [cx-1, cx] x [cy-1, cy]
        return np.stack([cx - 1.0 + u[:, 0], cy - 1.0 + u[:, 1]], axis=1)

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
        c0x = np.floor(s[:, 0] - 0.5)                 # left pixel whose centre is ≤ s_x
        c0y = np.floor(s[:, 1] - 0.5)
        fx = (s[:, 0] - 0.5 - c0x)[:, None]
        fy = (s[:, 1] - 0.5 - c0y)[:, None]
        wx = np.concatenate([1 - fx, fx, 1 - fx, fx], axis=1)
        wy = np.concatenate([1 - fy, 1 - fy, fy, fy], axis=1)
        sx = np.array([-1.0, 1.0, -1.0, 1.0])
        sy = np.array([-1.0, -1.0, 1.0, 1.0])
        base = (c0y.astype(np.int64) + 2) * self.stride + (c0x.astype(np.int64) + 2)
        idx = base[:, None] + np.array([0, 1, self.stride, self.stride + 1])
        return idx, wx * wy, sx * wy, wx * sy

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
        img = acc.reshape(self.height + 4, self.width + 4, -1)[2:-2, 2:-2]
        return img[..., :-1] / img[..., -1:]
