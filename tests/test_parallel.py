"""Work-item cuts and the in-order thread map (core.parallel)."""
import numpy as np

from core.parallel import BALANCE, MIN_ITEM, ordered_map, spans


def _check_cover(n, item, sp):
    assert sp[0][0] == 0 and sp[-1][1] == n
    assert all(a < b for a, b in sp)
    assert all(sp[i][1] == sp[i + 1][0] for i in range(len(sp) - 1))
    assert max(b - a for a, b in sp) <= item


def test_spans_cover_and_bound():
    for n in (1, 17, 4095, 8192, 9000, 22756, 65536, 71900, 1_000_003):
        for item in (1, 100, 4096, 16384):
            _check_cover(n, item, spans(n, item))
    assert spans(0, 16384) == []


def test_small_batches_balanced():
    # 22 756 primary samples: four equal items instead of 16 384 + 6 372
    sizes = [b - a for a, b in spans(22756, 16384)]
    assert len(sizes) == BALANCE and max(sizes) - min(sizes) <= 1
    # too few samples for four items of MIN_ITEM: two
    sizes = [b - a for a, b in spans(3 * MIN_ITEM, 16384)]
    assert sizes == [3 * MIN_ITEM // 2] * 2
    # below 2 × MIN_ITEM: one item; large batches keep full items
    assert spans(MIN_ITEM, 16384) == [(0, MIN_ITEM)]
    assert [b - a for a, b in spans(5 * 16384 + 7, 16384)] == [16384] * 5 + [7]


def test_ordered_map_in_order_any_threads():
    rng = np.random.default_rng(0)
    delays = rng.random(23)

    def fn(i):
        x = np.full(20000, delays[i])
        return float(np.sqrt(x).sum())
    ref = [fn(i) for i in range(23)]
    for threads in (1, 2, 3):
        assert list(ordered_map(fn, range(23), threads)) == ref
