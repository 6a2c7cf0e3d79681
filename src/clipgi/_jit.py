"""The one place that sets numba JIT flags. Kernels import ``jit`` (inner, serial) and ``pjit``
(parallel drivers) from here; ``NUMBA_DISABLE_JIT=1`` turns every kernel into plain Python."""

from __future__ import annotations

import numba

# fastmath without "nnan"/"ninf": NaN and Inf keep their meaning, so kernels can reject or zero them.
FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
FLAGS = dict(cache=True, nogil=True, fastmath=FASTMATH, error_model="numpy")

jit = numba.njit(**FLAGS)
pjit = numba.njit(parallel=True, **FLAGS)
prange = numba.prange

# Note: numba's on-disk cache is keyed by each kernel's source file, not by these flags. After changing
# FLAGS, delete the caches (find src -name '*.nbi' -o -name '*.nbc' | xargs rm) or kernels keep old flags.
