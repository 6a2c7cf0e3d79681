"""The one place that sets numba JIT flags. Kernels import ``jit`` (inner, serial) and ``pjit``
(parallel drivers) from here; ``NUMBA_DISABLE_JIT=1`` turns every kernel into plain Python."""

from __future__ import annotations

import numba
import numpy as np

# fastmath without "nnan"/"ninf": NaN and Inf keep their meaning, so kernels can reject or zero them.
FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
FLAGS = dict(cache=True, nogil=True, fastmath=FASTMATH, error_model="numpy")

jit = numba.njit(**FLAGS)
pjit = numba.njit(parallel=True, **FLAGS)
prange = numba.prange

# Note: numba's on-disk cache is keyed by each kernel's source file, not by these flags. After changing
# FLAGS, delete the caches (find src -name '*.nbi' -o -name '*.nbc' | xargs rm) or kernels keep old flags.

# prange hands each thread one contiguous share of the iterations (a static split). Work given in image
# order costs unevenly along it (the top rows of a frame see far, coarse, faded cascades; the bottom rows the
# ground nearby): 8,192 feedback samples in scanline order took 5.6 ms on one thread for the first half, 3.2
# ms for the second, so two threads waited on the first. Drivers over such work iterate j and process
# item balanced_index(j, n): BALANCE_BLOCKS interleaved blocks, every thread's share takes a slice of each.
BALANCE_BLOCKS = 16


@jit
def balanced_index(j, n):
    """The item for prange iteration j of n: a bijection of 0..n-1 mapping each contiguous run of
    iterations onto every one of BALANCE_BLOCKS equal blocks of the items (the remainder maps to itself)."""
    j, n = np.int64(j), np.int64(n)  # a prange index may be unsigned: mixed with signed, numba goes float
    m = n // BALANCE_BLOCKS
    if j >= m * BALANCE_BLOCKS:
        return j
    return (j % BALANCE_BLOCKS) * m + j // BALANCE_BLOCKS
