"""``distinct`` and ``distinct_rows`` give what ``np.unique`` gives (values, order, inverse, counts, dtypes), by
the faster sort of one key per row."""

from __future__ import annotations

import numpy as np
import pytest

from usdanim.geometry import distinct, distinct_rows


@pytest.mark.parametrize("seed", range(40))
def test_distinct_rows_is_np_unique_along_rows(seed):
    rng = np.random.default_rng(seed)
    n, k = int(rng.integers(0, 2000)), int(rng.integers(1, 4))
    high = int(rng.choice([2, 40, 10**6]))
    rows = rng.integers(-high, high, (n, k)).astype(rng.choice([np.int64, np.int32]))
    for inverse in (False, True):
        for counts in (False, True):
            expected = np.unique(rows, axis=0, return_inverse=inverse, return_counts=counts)
            got = distinct_rows(rows, inverse, counts)
            expected, got = (expected, got) if inverse or counts else ((expected,), (got,))
            assert len(got) == len(expected)
            for e, g in zip(expected, got, strict=True):
                assert g.dtype == e.dtype and g.shape == e.shape and np.array_equal(g, e)
    assert np.array_equal(distinct(rows[:, 0]), np.unique(rows[:, 0]))


def test_rows_too_wide_for_one_key_and_float_rows_still_come_out_right():
    wide = np.array([[0, 0, 0], [2**40, 2**40, 1], [0, 0, 0], [-(2**40), 5, 2**40]])
    assert np.array_equal(distinct_rows(wide), np.unique(wide, axis=0))
    floats = np.array([[0.5, 1.0], [0.5, 1.0], [-1.0, 2.0]])
    assert np.array_equal(distinct_rows(floats, return_counts=True)[1], [1, 2])
