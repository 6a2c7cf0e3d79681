"""The kernels' on-disk cache is keyed by the whole package's sources (clipgi._jit): numba keys each kernel's cache
by its own file only, so a kernel that inlines a jit function of another file kept that function's old machine
code after the other file changed (an exact-hit rule added to probes/hits.py was missing from the cached kernel of
probes/update.py: closed rooms leaked 2.8 % until the caches were deleted)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numba

import clipgi._jit as jit_mod


def test_the_cache_folder_is_named_by_the_sources_and_flags():
    assert numba.config.CACHE_DIR == str(jit_mod.CACHE_BASE / jit_mod.CACHE_NAME)
    assert jit_mod.CACHE_NAME == f"clipgi-{jit_mod.source_stamp()}"


def test_the_stamp_is_the_same_in_every_process():
    """Not seeded by the string hash (FASTMATH is a set: its repr's order varied, and every process compiled
    every kernel into a new folder)."""
    code = "import clipgi._jit as j; print(j.CACHE_NAME)"
    names = {subprocess.run([sys.executable, "-c", code], env=dict(os.environ, PYTHONHASHSEED=str(seed)),
                            capture_output=True, text=True, check=True).stdout.strip() for seed in (1, 2, 3)}
    assert names == {jit_mod.CACHE_NAME}


def test_changing_any_source_file_changes_the_stamp(tmp_path):
    """A copy of the package: editing one module (a constant only, not a kernel) gives another cache folder."""
    pkg = Path(jit_mod.__file__).resolve().parent
    copy = tmp_path / "clipgi"
    shutil.copytree(pkg, copy, ignore=shutil.ignore_patterns("__pycache__"))
    code = "import clipgi._jit as j; print(j.CACHE_NAME)"
    env = dict(os.environ, PYTHONPATH=str(tmp_path), NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    first = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    with open(copy / "probes" / "hits.py", "a") as f:
        f.write("\nSOME_CONSTANT = 1\n")
    second = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    assert first.strip().startswith("clipgi-") and second.strip().startswith("clipgi-")
    assert first != second


def test_other_builds_stale_folders_are_pruned(tmp_path):
    stale, fresh = tmp_path / "clipgi-old", tmp_path / "clipgi-recent"
    stale.mkdir()
    fresh.mkdir()
    old = time.time() - (jit_mod.STALE_CACHE_DAYS + 1) * 86400
    os.utime(stale, (old, old))
    jit_mod._prune(tmp_path, "clipgi-current")
    assert not stale.exists() and fresh.exists()
