"""Fuzzing the loaders: random bytes and mutated valid files must give a Scene or a SceneError,
never another exception (and never hang). Examples are capped so the whole file runs in seconds."""

from __future__ import annotations

import os
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_loaders import TINY_PBRT, _gltf_doc, _png_bytes, _write_glb, _write_gltf

import clipgi
from clipgi import SceneError

# CLIPGI_FUZZ_EXAMPLES raises the count for a long local hunt; the default keeps the file fast.
FUZZ = settings(
    max_examples=int(os.environ.get("CLIPGI_FUZZ_EXAMPLES", "35")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    database=None,
)


def _seeds() -> dict[str, bytes]:
    """One valid file per format (bytes), built in a scratch folder."""
    out = {}
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        doc, blob = _gltf_doc()
        _write_glb(d / "a.glb", doc, blob)
        _write_gltf(d / "a.gltf", doc, blob)
        out[".glb"] = (d / "a.glb").read_bytes()
        out[".gltf"] = (d / "a.gltf").read_bytes()
    out[".obj"] = (
        b"mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\n"
        b"usemtl a\nf 1/1/1 2/2/1 3/3/1 4/3/1\nf -4 -3 -2\n"
    )
    out[".ply"] = (
        b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
        b"property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
        b"element face 2\nproperty list uchar int vertex_indices\nend_header\n"
        b"0 0 0 255 0 0\n1 0 0 255 0 0\n1 1 0 0 0 255\n0 1 0 0 0 255\n3 0 1 2\n3 0 2 3\n"
    )
    verts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "<f4")
    out[".binply"] = (
        b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
        b"property float y\nproperty float z\nelement face 1\n"
        b"property list uchar int vertex_indices\nend_header\n"
        + verts.tobytes()
        + b"\x03"
        + np.array([0, 1, 2], "<i4").tobytes()
    )
    out[".pbrt"] = TINY_PBRT.encode()
    return out


SEEDS = _seeds()


def _load_or_scene_error(name: str, data: bytes, extra: dict[str, bytes] | None = None):
    ext = ".ply" if name == ".binply" else name
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        for fname, content in (extra or {}).items():
            (d / fname).write_bytes(content)
        p = d / f"fuzz{ext}"
        p.write_bytes(data)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                s = clipgi.load(p)
            except SceneError as e:
                assert str(p) in str(e), f"message does not name the file: {e}"
                return None
        assert isinstance(s, clipgi.Scene)
        lo, hi = s.bounds
        assert np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))
        return s


SIDE_FILES = {
    "m.mtl": b"newmtl a\nKd 0.5 0.5 0.5\nmap_Kd t.png\nKe 1 1 1\n",
    "t.png": _png_bytes([[[10, 20, 30]]]),
}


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
    assert _load_or_scene_error(name, SEEDS[name], SIDE_FILES) is not None  # the seed itself loads

    @FUZZ
    @given(data=mutated(name))
    def run(data):
        _load_or_scene_error(name, data, SIDE_FILES)

    run()
