"""The batch cutter (gripdesign._batching): chunk plans against brute force, and the map they drive."""

import numpy as np
import pytest

from gripdesign import _batching as B


def _size(n: int) -> int:
    return B.bucket_size(n, cap=B.MAX_BATCH)


@pytest.mark.parametrize("tail", [False, True])
@pytest.mark.parametrize("n", [0, 1, 12, 16, 17, 300, 1024, 1025, 2000, 3072, 3073, 4095, 4096, 4097, 4264, 7168, 7169, 8192, 8528, 9400, 12287])
def test_chunk_plans_cover_the_rows_with_full_chunks_first(n, tail):
    sizes = B.chunk_sizes(n, _size(n), tail)
    full = max(n, 1) // _size(n)
    assert sizes[:full] == [_size(n)] * full  # the full chunks, then the rest
    assert sum(sizes) >= max(n, 1) and sum(sizes[:-1]) < max(n, 1)  # every row, and no chunk without one
    rest = sizes[full:]
    if tail and _size(n) > B.TAIL_CHUNK and rest and rest[0] == B.TAIL_CHUNK:  # a tail: fewer rows than one more chunk
        assert set(rest) == {B.TAIL_CHUNK} and sum(rest) < _size(n)
    else:
        assert set(rest) <= {_size(n)} and len(rest) <= 1
    if not tail:  # without a tail, the plan of old: ceil(n / size) chunks of one size
        assert sizes == [_size(n)] * -(-max(n, 1) // _size(n))


def test_the_study_grid_halves_run_in_one_chunk_and_a_tail():
    assert B.chunk_sizes(4264, 4096, tail=True) == [4096, 1024]
    assert B.chunk_sizes(8528, 4096, tail=True) == [4096, 4096, 1024]
    assert B.chunk_sizes(7169, 4096, tail=True) == [4096, 4096]  # 4 x 1024 would be no fewer rows


@pytest.mark.parametrize("seed", range(6))
def test_sure_chunk_sizes_are_those_of_every_count_between(seed):
    # against brute force: the sizes that every n in [lo, hi] uses
    rng = np.random.default_rng(seed)
    for _ in range(25):
        lo = int(rng.integers(1, 14000))
        hi = lo + int(rng.integers(0, 9000))
        for tail in (False, True):
            brute = set.intersection(*(set(B.chunk_sizes(n, _size(n), tail)) for n in range(lo, hi + 1)))
            assert B.sure_chunk_sizes(lo, hi, _size, tail) == brute, (lo, hi, tail)


@pytest.mark.parametrize("n", [5, 4097, 5000, 7200])  # (n = 0: callers pass one dummy row)
def test_chunked_map_with_a_tail_gives_the_rows_in_order(n):
    rows = np.arange(n, dtype=float)
    seen = []

    def fn(x):
        seen.append(x.shape[0])
        return {"twice": 2 * x, "first": x[:1].repeat(x.shape[0])}

    out = B.chunked_map(fn, n, _size(n), rows, tail=True)
    np.testing.assert_array_equal(out["twice"], 2 * rows)
    assert seen == B.chunk_sizes(n, _size(n), tail=True)
    assert out["twice"].shape == (n,)
