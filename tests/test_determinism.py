"""Determinism (issue 17): the same seed and inputs give bit-identical GI state -- voxels, probes, weights,
nudges, clipmap origins, the irradiance at points -- run after run, process after process, with one numba
thread, and (measured, asserted) with two.

Each run is tests/determinism_scenario.py in a fresh interpreter (the thread count is fixed when numba
starts): the thin-walled room with a window at ``low`` on compact clipmaps, 6 frames walking toward the
window, the sun moved at frame 2, a wall removed at frame 3 and put back at frame 5, g-buffers ray-cast
with Embree (no OpenGL needed). Different PYTHONHASHSEEDs catch any dependence on set / dict-of-str order.

Why two threads give the same bits, not just close ones: every parallel loop (numba ``prange``) writes only
its own iteration's outputs and sums nothing across iterations, so how the iterations are split over the
threads cannot reorder a floating-point sum; the probe tracer's per-thread bounce cache (clipgi.probes.bounce)
stores values that are a function of their key alone; Embree's batches are cut into chunks of whole rays;
and every random draw is made by numpy Generators seeded from ``GI(seed=...)`` on the calling thread, never
inside a kernel (no numba per-thread RNG state). A change that adds a reduction across prange iterations
or a random draw inside a kernel fails the two-thread test here.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import clipgi

SCENARIO = Path(__file__).with_name("determinism_scenario.py")
RUN_TIMEOUT_S = 600  # a fresh worktree compiles the kernels first (minutes); a warm cache takes seconds


def _env(threads: int, hash_seed: int) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(Path(clipgi.__file__).parents[1]) + os.pathsep + env.get("PYTHONPATH", "")
    env["NUMBA_NUM_THREADS"] = str(threads)
    env["PYTHONHASHSEED"] = str(hash_seed)
    env["CLIPGI_QUIET"] = "1"
    return env


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The scenario three times at once: one thread twice over in one process plus once async (hash seed 1),
    one thread in another process (hash seed 2), two threads (hash seed 3)."""
    out = tmp_path_factory.mktemp("determinism")
    specs = {"one": (1, 1, ["--repeats", "2", "--async"]), "one_again": (1, 2, ["--repeats", "1"]),
             "two": (2, 3, ["--repeats", "1"])}
    procs = {k: subprocess.Popen([sys.executable, str(SCENARIO), str(out / f"{k}.npz"), *extra],
                                 env=_env(threads, seed), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for k, (threads, seed, extra) in specs.items()}
    results = {}
    for k, p in procs.items():
        log, _ = p.communicate(timeout=RUN_TIMEOUT_S)
        assert p.returncode == 0, f"{k}: {log}"
        with np.load(out / f"{k}.npz") as z:
            results[k] = {name: z[name] for name in z.files}
        assert int(results[k]["threads"][0]) == specs[k][0]
    return results


def _state(run: dict, prefix: str) -> dict:
    return {k[len(prefix) + 1:]: v for k, v in run.items() if k.startswith(prefix + "/")}


def _assert_identical(a: dict, b: dict, what: str):
    assert set(a) == set(b) and len(a) >= 10, (sorted(a), sorted(b))
    for name in sorted(a):
        assert a[name].dtype == b[name].dtype and a[name].shape == b[name].shape, name
        differ = int(np.count_nonzero(a[name] != b[name]))
        assert differ == 0, f"{what}: {name} differs in {differ} of {a[name].size} values"


def test_the_scenario_does_real_work(runs):
    s = _state(runs["one"], "0")
    e = s["irradiance"]
    print(f"\nirradiance at the 15 points: {e.min():.3g} .. {e.max():.3g} W/m^2; rays last frame {int(s['rays'][0])}")
    assert np.all(np.isfinite(e)) and e.min() > 0
    assert np.count_nonzero(s["voxels.alpha"]) > 1000 and np.count_nonzero(s["probes.weight"]) > 1000
    assert int(s["rays"][0]) > 0


def test_one_thread_is_bit_identical_in_one_process_and_across_processes(runs):
    one = runs["one"]
    _assert_identical(_state(one, "0"), _state(one, "1"), "one thread, second run in the same process")
    _assert_identical(_state(one, "0"), _state(runs["one_again"], "0"), "one thread, another process and hash seed")


def test_async_update_waited_for_is_bit_identical_to_the_synchronous_gi(runs):
    _assert_identical(_state(runs["one"], "0"), _state(runs["one"], "async"), "async (waited for) vs synchronous")


def test_two_threads_are_bit_identical_to_one(runs):
    """Measured bit-identical (the module docstring says why), so asserted so: a tolerance would hide a
    reduction or RNG slipping into a parallel loop."""
    _assert_identical(_state(runs["one"], "0"), _state(runs["two"], "0"), "two threads vs one")
