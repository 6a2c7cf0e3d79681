"""Bounce iterations over recorded probe rays (clipgi.probes.gather, config.teleport_gather_passes): the gather
kernel against a plain-NumPy twin of the same name, the face-key round trip it relies on, bad input. The physics
(each pass adds one bounce) is in tests/test_bounce.py beside the recurrence it iterates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clipgi.packing import decode_rgb9e5_array
from clipgi.probes import bounce as bounce_mod
from clipgi.probes import gather as gather_mod
from clipgi.probes.update import STATUS_BLENDED, STATUS_BURIED

from test_bounce import random_world


def gather_probes_kernel(ids, face_index, albedo, bweights, face_e, const, status, faces_shape):
    """NumPy twin: faces = const + sum_r Wb[r, f] A_r / pi E[face_index[r]] for the probes not buried (the rays
    with index -1 or a non-positive weight carry no bounce). Returns {probe index: (6, 3)}."""
    out = {}
    for i in range(len(ids)):
        if status[i] == STATUS_BURIED:
            continue
        k = face_index[i]
        carry = k >= 0
        w = np.where(carry[:, None] & (bweights > 0), bweights, 0.0)  # (R, 6)
        e = np.where(carry[:, None], face_e[np.maximum(k, 0)], 0.0)  # (R, 3)
        out[i] = const[i] + np.einsum("rf,rc->fc", w, albedo[i] * e) / math.pi
    return out


@pytest.mark.parametrize("seed", range(3))
def test_gather_probes_kernel_matches_numpy_twin(seed):
    rng = np.random.default_rng(seed)
    shape = (2, 4, 3, 4)
    n, r, k = 12, 16, 7
    flat = rng.choice(int(np.prod(shape)), n, replace=False)
    ids = np.stack(np.unravel_index(flat, shape), axis=1).astype(np.int64)
    face_index = rng.integers(-1, k, (n, r)).astype(np.int32)
    albedo = rng.uniform(0, 1, (n, r, 3)).astype(np.float32)
    bweights = rng.uniform(-0.2, 1.0, (r, 6))  # negative rows: rays without the bounce
    face_e = rng.uniform(0, 5, (k, 3))
    const = rng.uniform(0, 2, (n, 6, 3))
    status = rng.choice([STATUS_BLENDED, STATUS_BURIED], n, p=[0.8, 0.2]).astype(np.int8)
    status[0] = STATUS_BLENDED
    faces = np.zeros(shape + (6,), np.uint32)
    gather_mod.gather_probes_kernel(ids, face_index, albedo, bweights, face_e, const, status, faces)
    want = gather_probes_kernel(ids, face_index, albedo, bweights, face_e, const, status, faces.shape)
    for i, (c, x, y, z) in enumerate(ids):
        got = decode_rgb9e5_array(faces[c, x, y, z])
        if i in want:
            # RGB9E5: 9-bit mantissas under one shared exponent, so a channel is within half a step of the largest
            step = want[i].max(axis=1, keepdims=True) * 2.0 ** -8
            assert np.all(np.abs(got - want[i]) <= step + 1e-9)
        else:
            assert np.all(got == 0)  # a buried probe is left as it was


def test_bounce_key_face_inverts_bounce_face():
    """The gather reads E where the trace read it: bounce_key_face(key) gives back the face and the face centre
    bounce_face found, on rays from random points to random voxel faces of a scrolled (toroidal) clipmap."""
    wd, rng = random_world(5, 0.5, 0.25)
    _, _, _, _, _, _, _, _, _, vo, vh, vr, _, _ = wd.args()
    lo, hi = wd.vcm.bounds(0)
    checked = 0
    for _ in range(300):
        o = rng.uniform(lo, hi)
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        t = rng.uniform(0.0, 4.0)
        face = int(rng.integers(0, 6))
        key, cx, cy, cz = bounce_mod.bounce_face(*o, *d, t, face, 0, vo, vh, vr)
        if key < 0:
            continue
        f2, x2, y2, z2 = bounce_mod.bounce_key_face(key, vo, vh, vr)
        assert f2 == face
        np.testing.assert_allclose((x2, y2, z2), (cx, cy, cz), atol=1e-9)
        checked += 1
    assert checked > 100


def test_gather_bounces_rejects_negative_passes():
    rec = gather_mod.BounceRecord(64)
    with pytest.raises(ValueError, match="passes"):
        gather_mod.gather_bounces(None, None, rec, -1, np.zeros((6, 3)))
    assert gather_mod.gather_bounces(None, None, rec, 3, np.zeros((6, 3)))["passes"] == 0  # nothing recorded


def test_config_checks_the_gather_and_sun_shadow_knobs():
    import clipgi

    with pytest.raises(ValueError, match="teleport_gather_passes"):
        clipgi.GIConfig(teleport_gather_passes=-1)
    with pytest.raises(ValueError, match="voxel_sun_shadows must be one of"):
        clipgi.GIConfig(voxel_sun_shadows="exact")
    with pytest.raises(ValueError, match="voxel_sun_shadow_samples"):
        clipgi.GIConfig(voxel_sun_shadow_samples=3)
