"""Compact formats: RGB9E5 radiance/irradiance, 565 albedo."""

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
