"""A fixed workload that says how busy the host was while ``clipgi bench`` ran.

The machines here are shared: one unchanged kernel reads 1.0-1.6x its quiet time from one minute to the next,
and clipgi's own passes are no gauge (they change as clipgi is optimised). ``host_gauge_ms`` times a kernel
that no clipgi change touches -- a random walk of dependent reads over a 4 MB table with some floating point
per step, on every thread, roughly what the voxel march does -- best of a few runs. The bench takes it before,
between and after its sections: the spread within a run says how much the host moved while it ran, and a
run's minimum against another run's says whether the two saw the same machine.
"""

from __future__ import annotations

import time

import numpy as np

from .._jit import pjit, prange

GAUGE_TABLE = 1 << 20  # float32 entries: 4 MB, beyond the L2 of these machines
GAUGE_STEPS = 150_000  # per thread chunk; ~10 ms in all on 2 quiet cores
GAUGE_CHUNKS = 8


@pjit
def gauge_kernel(table, steps, out):
    n = table.shape[0]
    for c in prange(out.shape[0]):
        i = (c * 2654435761) % n
        acc = 0.0
        for _ in range(steps):
            v = table[i]
            acc = acc * 0.999 + v
            i = (i * 1103515245 + 12345 + int(v * 1024.0)) % n
        out[c] = acc


_TABLE = None


def host_gauge_ms(repeats: int = 3, steps: int = GAUGE_STEPS) -> float:
    """Best-of-``repeats`` milliseconds of the fixed workload (the first call also compiles it, untimed)."""
    global _TABLE
    if _TABLE is None:
        _TABLE = np.random.default_rng(0).random(GAUGE_TABLE).astype(np.float32)
    out = np.zeros(GAUGE_CHUNKS)
    gauge_kernel(_TABLE, 10, out)  # compiled (or loaded from the cache) before timing
    best = float("inf")
    for _ in range(max(int(repeats), 1)):
        t = time.perf_counter()
        gauge_kernel(_TABLE, int(steps), out)
        best = min(best, time.perf_counter() - t)
    return best * 1e3
