"""Compact formats: RGB9E5 radiance/irradiance, the voxels' sqrt-curve albedo with a sheet's face."""

import math

import numpy as np
import pytest

from clipgi.packing import (
    RGB9E5_MAX,
    decode_rgb9e5_array,
    encode_rgb9e5_array,
)


def test_rgb9e5_relative_precision():
    rng = np.random.default_rng(0)
    x = np.exp(rng.uniform(-12, 10, (5000, 3)))
    d = decode_rgb9e5_array(encode_rgb9e5_array(x))
    err = np.abs(d - x) / x.max(axis=1, keepdims=True)
    assert err.max() <= 2.0 ** -9 * 1.01  # half a mantissa step of the largest channel (rounding)


def test_rgb9e5_edge_values():
    v = np.array([[0, 0, 0], [1, 1, 1], [RGB9E5_MAX, 0, 0], [1e12, 0, 0], [-1, 2, 0], [np.nan, 1, 0],
                  [np.inf, 0, 0]])
    d = decode_rgb9e5_array(encode_rgb9e5_array(v))
    np.testing.assert_allclose(d[0], 0)
    np.testing.assert_allclose(d[1], 1)
    assert d[2, 0] == pytest.approx(RGB9E5_MAX) and d[3, 0] == pytest.approx(RGB9E5_MAX)
    np.testing.assert_allclose(d[4], [0, 2, 0])
    np.testing.assert_allclose(d[5], [0, 1, 0])  # NaN is stored as 0, not spread to the other channels
    assert np.all(np.isfinite(d))


# -- albedo and the sheet face ---------------------------------------------------------------------------
def test_albedo_round_trips_on_its_sqrt_curve_and_keeps_a_sheets_face():
    """Plain voxels: 5-5-5 bits of sqrt(albedo), so |sqrt(decoded) - sqrt(a)| <= 0.5 / 31; sheets (face 0..5):
    4-4-4 bits (0.5 / 15) and the face read back exactly; out-of-range and NaN albedo clamp to [0, 1]."""
    from clipgi.packing import ALBEDO_NO_FACE, albedo_sheet_face, decode_albedo_array, encode_albedo_array

    rng = np.random.default_rng(0)
    a = rng.uniform(0, 1, (2000, 3))
    faces = rng.integers(-1, 6, 2000)
    v = encode_albedo_array(a, faces)
    got = decode_albedo_array(v).astype(np.float64)
    step = np.where(faces >= 0, 0.5 / 15, 0.5 / 31)[:, None] + 1e-9
    assert np.all(np.abs(np.sqrt(got) - np.sqrt(a)) <= step)
    assert [albedo_sheet_face(x) for x in v] == [f if f >= 0 else ALBEDO_NO_FACE for f in faces]
    edge = decode_albedo_array(encode_albedo_array([[-1.0, 2.0, np.nan], [0.0, 1.0, 1.0]], [3, -1]))
    np.testing.assert_allclose(edge, [[0.0, 1.0, 0.0], [0.0, 1.0, 1.0]])


def test_albedo_dither_is_unbiased():
    """encode_albedo_dither with u ~ U[0, 1) stores sqrt(a) unbiased on average (the fill's per-cell dither, the
    feedback's blends): the mean of sqrt(decoded) over many draws is within 4 sigma of sqrt(a)."""
    from clipgi.packing import decode_albedo, encode_albedo_dither

    rng = np.random.default_rng(1)
    for face, q in ((-1, 31.0), (2, 15.0)):
        for a in (0.05, 0.37, 0.8):
            s = np.array([math.sqrt(decode_albedo(encode_albedo_dither(a, a, a, face, u))[1])
                          for u in rng.random(4000)])
            sigma = 0.5 / q / math.sqrt(len(s))  # a rounding step's spread is <= 1 / q, std <= 0.5 / q
            assert abs(s.mean() - math.sqrt(a)) <= 4 * sigma, (face, a, s.mean())
