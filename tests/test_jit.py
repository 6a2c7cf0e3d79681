"""The shared JIT helpers (clipgi._jit)."""

import numpy as np

from clipgi._jit import BALANCE_BLOCKS, balanced_index


def test_balanced_index_is_a_bijection_that_spreads_each_thread_share_over_every_block():
    for n in (0, 1, 5, BALANCE_BLOCKS, 8192, 8192 + 7, 230_400):
        got = np.array([balanced_index(j, n) for j in range(n)], np.int64)
        np.testing.assert_array_equal(np.sort(got), np.arange(n))
        m = n // BALANCE_BLOCKS
        if m >= 2:  # either half of the iterations (what each of 2 threads gets) touches every block
            for half in (got[: n // 2], got[n // 2:]):
                blocks = np.unique(half[half < m * BALANCE_BLOCKS] // m)
                np.testing.assert_array_equal(blocks, np.arange(BALANCE_BLOCKS))
