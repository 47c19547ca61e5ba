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
    """``report["cost"]["peak_bytes_estimate"]``: work items in flight + the finished
    images (what grows with the image), announced before the run (on threads: tracemalloc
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


def test_the_film_holds_a_few_rows_not_a_full_accumulator():
    """The image passes' peak is their finished images and the work items in flight: the film
    finishes rows as the tiles pass them (core.passes.accumulate) and never holds a full-size
    accumulator of every pass beside the images (which doubled the peak at large images)."""
    from core.passes import render_passes
    from core.settings import Settings
    from core.state import SceneState
    sc = scenes.lit_grid("rotate", 0.0, width=400, height=300)
    state = SceneState(sc)
    wanted = ("radiance", "grad_interior", "flow", "velocity_world", "velocity_path", "divergence")
    tracemalloc.start()
    try:
        imgs = render_passes(state, Settings(spp=1, seed=0, threads=1, tile_samples=2048), wanted)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    images = 400 * 300 * 3 * len(wanted) * 8
    accumulator = 404 * 304 * (3 * len(wanted) + 1) * 8
    assert all(np.isfinite(v).all() for v in imgs.values())
    print(f"\n[memory] images {images / 2**20:.1f} MiB, peak {peak / 2**20:.1f} MiB")
    assert peak < images + 0.5 * accumulator, (peak / 2**20, images / 2**20)


def test_a_run_holds_its_results_in_float32_not_float64_beside_them():
    """``compute`` renders the passes no estimator's run reads straight into their float32
    results, and converts the others one pass at a time (core.pipeline.compute): the peak is
    the float32 images and the work items, not a float64 image of every pass (2× the results)
    beside every float32 copy (28.3 MiB here before, 19.6 MiB converting one pass at a time,
    11.4 MiB now)."""
    from core.pipeline import compute
    sc = scenes.lit_grid("rotate", 0.0, width=400, height=300)
    tracemalloc.start()
    try:
        res = compute(sc, estimators=("INTERIOR",), spp=1, threads=1, tile_samples=2048)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    float32 = sum(a.nbytes for a in res.passes.values())
    assert len(res.passes) >= 6 and all(a.dtype == np.float32 for a in res.passes.values())
    print(f"\n[memory] float64 images {2 * float32 / 2**20:.1f} MiB, float32 {float32 / 2**20:.1f} MiB,"
          f" peak {peak / 2**20:.1f} MiB")
    assert peak < 1.6 * float32, (peak / 2**20, float32 / 2**20)


def test_a_float32_pass_is_the_float64_image_rounded():
    """``render_passes(narrow=…)`` finishes those passes row by row into float32: the float64
    quotient rounded, the very values of converting the float64 image, the other passes as
    before."""
    from core.passes import render_passes
    from core.settings import Settings
    from core.state import SceneState
    state = SceneState(scenes.lit_grid("rotate", 0.0, width=64, height=40))
    settings = Settings(spp=4, seed=1, threads=1, tile_samples=1024)
    wanted = ("radiance", "grad_interior", "flow")
    wide = render_passes(state, settings, wanted)
    some = render_passes(state, settings, wanted, narrow=("radiance", "flow"))
    assert some["radiance"].dtype == some["flow"].dtype == np.float32 and some["grad_interior"].dtype == np.float64
    for k in wanted:
        assert np.array_equal(some[k], wide[k].astype(some[k].dtype)), k
    assert np.abs(wide["grad_interior"]).max() > 0 and np.abs(wide["flow"]).max() > 0


def test_work_items_reuse_the_heap_instead_of_faulting_its_pages_in_again():
    """The C heap keeps the memory a work item frees for the next one (core.heap, glibc): a
    render of several work items faults in a few pages, not every temporary's pages anew (73 000
    faults and a tenth of the interior pass's time in the kernel before, bench scene 256²)."""
    from core import heap
    from core.passes import render_passes
    from core.settings import Settings
    from core.state import SceneState
    if not heap.applies():
        pytest.skip("glibc only: elsewhere the C library keeps its own policy")
    import resource                                   # POSIX only
    state = SceneState(scenes.lit_grid("rotate", 0.0, width=96, height=64))
    settings = Settings(spp=8, seed=0, threads=1, tile_samples=8192)
    wanted = ("radiance", "grad_interior", "flow")
    render_passes(state, settings, wanted)              # the heap grown once
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    render_passes(state, settings, wanted)
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
    assert heap.keep_freed_memory()
    items = -(-98 * 66 * 8 // 8192)
    print(f"\n[memory] {faults} page faults in a render of {items} work items")
    assert faults < 200 * items, faults
