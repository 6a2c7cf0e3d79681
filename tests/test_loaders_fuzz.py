"""Fuzzing (issue 17): random bytes and mutated or truncated valid GLB / glTF / OBJ / PLY / pbrt files must give a
Scene or a SceneError, and random valid scenes built through the API must go through a tiny GI (two frames and
an irradiance query) with finite results or a ValueError -- never another exception, never a hang (a time limit
per case), never a runaway allocation (a tracemalloc peak bound per case). The cases live in fuzz_cases.py,
shared with the long run, ``python tools/fuzz.py``. Examples are capped so the whole file runs in seconds."""

from __future__ import annotations

import json
import os
import time

import fuzz_cases as fc
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

# CLIPGI_FUZZ_EXAMPLES raises the count for a long local hunt; the default keeps the file fast.
FUZZ = settings(
    max_examples=int(os.environ.get("CLIPGI_FUZZ_EXAMPLES", "35")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    database=None,
)


SEEDS = fc.seeds()
SIDE_FILES = fc.side_files()


def _load_or_scene_error(name: str, data: bytes, extra: dict[str, bytes] | None = None, gi_frames: int = 0):
    """Load under the per-case time and memory limits (fuzz_cases.run_case): a Scene with finite bounds or a
    SceneError naming the file; anything else (another exception, a SceneError wrapping an internal error, a
    hang, a runaway allocation) fails with what happened."""
    out = fc.run_case(lambda: fc.load_bytes(name, data, extra, gi_frames=gi_frames))
    assert not out.crashed, f"{name} ({len(data)} bytes): {out.detail}"
    return out


@FUZZ
@given(ext=st.sampled_from(sorted(SEEDS)), data=st.binary(max_size=600))
def test_random_bytes(ext, data):
    _load_or_scene_error(ext, data)


@st.composite
def mutated(draw, name):
    """A seed file with a few byte-level edits: truncate, flip, insert, delete, duplicate a slice."""
    b = bytearray(SEEDS[name])
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["truncate", "flip", "insert", "delete", "dup", "digit"]))
        i = draw(st.integers(0, max(len(b) - 1, 0)))
        if op == "truncate":
            del b[i:]
        elif op == "flip" and b:
            b[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "insert":
            b[i:i] = draw(
                st.sampled_from(
                    [b"[", b"]", b'"', b"-", b"1e308", b"nan", b"\n", b"0", b"{", b",", b"999999999", b"#"]
                )
            )
        elif op == "delete":
            del b[i : i + draw(st.integers(1, 16))]
        elif op == "dup":
            j = draw(st.integers(i, min(len(b), i + 64)))
            b[i:i] = b[i:j]
        elif op == "digit" and b:  # swap a digit for another: indices / counts / lengths change
            digits = [k for k, c in enumerate(b) if 48 <= c <= 57]
            if digits:
                k = digits[draw(st.integers(0, len(digits) - 1))]
                b[k] = 48 + draw(st.integers(0, 9))
        if not b:
            break
    return bytes(b)


@pytest.mark.parametrize("name", sorted(SEEDS))
def test_mutated_valid_files(name):
    assert _load_or_scene_error(name, SEEDS[name], SIDE_FILES).kind == "ok"  # the seed itself loads

    @FUZZ
    @given(data=mutated(name))
    def run(data):
        _load_or_scene_error(name, data, SIDE_FILES)

    run()


@pytest.mark.parametrize("name", sorted(SEEDS))
def test_truncated_files(name):
    """Every format cut at 48 places, from nothing to one byte short of the whole file."""
    data = SEEDS[name]
    for cut in sorted({int(c) for c in np.linspace(0, len(data) - 1, 48)}):
        _load_or_scene_error(name, data[:cut], SIDE_FILES)


@pytest.mark.parametrize("name", [".gltf", ".glb"])
def test_gltf_json_mutations(name):
    """Structural edits of the glTF document (values replaced by other types or extreme numbers, keys deleted,
    items repeated), written as .gltf and as .glb."""

    @FUZZ
    @given(rng=st.randoms(use_true_random=False))
    def run(rng):
        doc, blob = fc.gltf_doc()
        doc = fc.mutate_json(rng, doc)
        data = fc.glb_bytes(doc, blob) if name == ".glb" else json.dumps(doc).encode()
        _load_or_scene_error(name, data, SIDE_FILES)

    run()


@pytest.mark.parametrize("name", [".obj", ".ply", ".pbrt"])
def test_text_token_mutations(name):
    """Numbers of the text formats replaced by NaN, Inf, -1, 1e30, 2^31 ...; tokens and lines deleted, repeated."""

    @FUZZ
    @given(rng=st.randoms(use_true_random=False))
    def run(rng):
        _load_or_scene_error(name, fc.mutate_text(rng, SEEDS[name]), SIDE_FILES)

    run()


@pytest.fixture(scope="module")
def warm_gi():
    """Compile / load the GI kernels once, outside the per-case time limit."""
    fc.warm_up()


@pytest.mark.parametrize("name", sorted(SEEDS))
def test_every_seed_goes_through_the_gi(name, warm_gi):
    assert _load_or_scene_error(name, SEEDS[name], SIDE_FILES, gi_frames=1).kind == "ok"


@settings(max_examples=int(os.environ.get("CLIPGI_FUZZ_SCENES", "6")), deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1))
def test_random_valid_scenes_through_the_gi(seed, warm_gi):
    out = fc.run_case(lambda: fc.scene_case(seed))
    assert not out.crashed, f"random scene {seed}: {out.detail}"


def test_limits_catch_a_hang_and_a_runaway_allocation():
    """The harness itself: a case past its time limit and one past its memory bound are crashes."""
    finished = []

    def sleeper():
        time.sleep(5)
        finished.append(True)  # reached only if the time limit did not interrupt the case

    hang = fc.run_case(sleeper, seconds=0.2)
    assert hang.crashed and "hang" in hang.detail and not finished
    hog = fc.run_case(lambda: np.ones(2**23).sum() and None, memory=32 * 2**20)  # 64 MiB
    assert hog.crashed and "memory" in hog.detail
    assert fc.run_case(lambda: np.ones(2**10).sum() and None).kind == "ok"
    wrapped = fc.run_case(lambda: fc.load_bytes(".gltf", b"{}"))
    assert wrapped.kind == "rejected" and "asset" in wrapped.detail
