"""The one place that sets numba JIT flags. Kernels import ``jit`` (inner, serial) and ``pjit``
(parallel drivers) from here; ``NUMBA_DISABLE_JIT=1`` turns every kernel into plain Python."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba
import numpy as np

# fastmath without "nnan"/"ninf": NaN and Inf keep their meaning, so kernels can reject or zero them.
FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
FLAGS = dict(cache=True, nogil=True, fastmath=FASTMATH, error_model="numpy")


def source_stamp() -> str:
    """A hash of every source file of the package and of FLAGS: the name of this build's kernel cache."""
    # sets sorted: a set's repr follows the process's string-hash seed, which would name a new folder every run
    flags = sorted((k, sorted(v) if isinstance(v, (set, frozenset)) else v) for k, v in FLAGS.items())
    h = hashlib.sha1(repr(flags).encode())
    root = Path(__file__).resolve().parent
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


# numba keys its on-disk cache by each kernel's own source file only: a kernel that inlines a jit function of
# another file kept the old one's machine code after that file changed (an exact-hit rule of probes/hits.py
# missing from probes/update.py's cached kernel: 2.8 % leaks that a fresh build does not have). So every build
# of the sources gets its own cache folder, under NUMBA_CACHE_DIR when set, else the package's __pycache__ (old
# builds' folders, ~20 MB each, go after STALE_CACHE_DAYS; a read-only install uses ~/.cache/clipgi/numba).


def _cache_base() -> Path:
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given:
        return Path(given)
    for base in (Path(__file__).resolve().parent / "__pycache__" / "numba", Path.home() / ".cache" / "clipgi" / "numba"):
        try:
            base.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(base, os.W_OK):
            return base
    import tempfile

    return Path(tempfile.gettempdir()) / "clipgi-numba"


STALE_CACHE_DAYS = 2.0  # other builds' cache folders untouched this long are deleted at import


def _prune(base: Path, keep: str) -> None:
    import shutil
    import time

    try:
        old = [d for d in base.iterdir() if d.is_dir() and d.name.startswith("clipgi-") and d.name != keep
               and time.time() - d.stat().st_mtime > STALE_CACHE_DAYS * 86400]
    except OSError:
        return
    for d in old:
        shutil.rmtree(d, ignore_errors=True)


CACHE_BASE = _cache_base()
CACHE_NAME = f"clipgi-{source_stamp()}"
numba.config.CACHE_DIR = str(CACHE_BASE / CACHE_NAME)
_prune(CACHE_BASE, CACHE_NAME)

jit = numba.njit(**FLAGS)
pjit = numba.njit(parallel=True, **FLAGS)
prange = numba.prange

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
