"""Peak memory is bounded by the work-item size, not by image size × spp (issue 10 §10, issue 13):
with threads, results are held for a window of work items only."""
import tracemalloc

import numpy as np
import pytest

from core.parallel import ordered_map
from core.passes import render_radiance

import scenes


def test_ordered_map_holds_a_window_of_results_in_order():
    held = []

    def fn(k):
        held.append(k)
        return np.full(1 << 16, k, dtype=np.float64)     # 512 KiB each
    tracemalloc.start()
    try:
        out = [r[0] for r in ordered_map(fn, range(64), threads=2)]
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert out == list(range(64)) and sorted(held) == list(range(64))
    assert peak < 12 * (1 << 19), peak / 2**20          # a window of 4 (+ in flight), not 64 × 512 KiB


@pytest.mark.parametrize("threads", [1, 2])
def test_radiance_peak_does_not_grow_with_spp(threads):
    sc = scenes.lit_grid("static", 0.0, width=48, height=32)
    peaks = []
    for spp in (16, 256):          # both many work items: the window is full in each
        tracemalloc.start()
        try:
            render_radiance(sc, spp=spp, threads=threads, tile_samples=2048)
            peaks.append(tracemalloc.get_traced_memory()[1])
        finally:
            tracemalloc.stop()
    assert peaks[1] < 1.5 * peaks[0], [p / 2**20 for p in peaks]


@pytest.mark.parametrize("size", [(48, 32), (320, 240)])
def test_the_announced_memory_is_the_measured_one_within_a_factor_three(size):
    """``report["cost"]["peak_bytes_estimate"]``: work items in flight + the film's accumulators
    and images (what grows with the image), announced before the run (on threads: tracemalloc
    sees this process only, and worker processes hold their work items themselves)."""
    from core.pipeline import compute
    sc = scenes.lit_grid("rotate", 0.0, width=size[0], height=size[1])
    tracemalloc.start()
    try:
        res = compute(sc, estimators=("INTERIOR",), spp=4, threads=2, tile_samples=4096, parallel="THREADS")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    est = res.report["cost"]["peak_bytes_estimate"]
    print(f"\n[memory] {size}: measured {peak / 2**20:.1f} MiB, announced {est / 2**20:.1f} MiB")
    assert 1 / 3 < peak / est < 3.0, (peak / 2**20, est / 2**20)
