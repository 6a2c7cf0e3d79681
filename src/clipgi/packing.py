"""Compact storage formats for voxels and probes (the seed stores R11G11B10 colour + 8-bit alpha/weight).

- RGB9E5 (shared exponent, as GL's EXT_texture_shared_exponent): three non-negative floats in one uint32,
  9-bit mantissas with a common 5-bit exponent; relative precision 2^-9 of the largest channel, range up to
  65408. Used for lit voxel radiance and ambient-cube faces.
- Alpha / weights in uint8 (value / 255).

``encode_*`` / ``decode_*`` are scalar kernels (for use inside other kernels); the ``*_array`` functions
are the NumPy-facing versions used by tests and Python code.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import jit

RGB9E5_MANTISSA_BITS = 9
RGB9E5_EXP_BIAS = 15
RGB9E5_MAX_EXP = 31
RGB9E5_MAX = (511.0 / 512.0) * 2.0 ** (RGB9E5_MAX_EXP - RGB9E5_EXP_BIAS)  # 65408
# 2^(e - bias - mantissa bits) for every stored exponent e: a table read instead of a libm ldexp call in the
# kernels' hottest decode (powers of two, so exactly the same values)
RGB9E5_SCALE = np.array([2.0 ** (e - RGB9E5_EXP_BIAS - RGB9E5_MANTISSA_BITS) for e in range(RGB9E5_MAX_EXP + 1)])


@jit
def encode_rgb9e5(r, g, b):
    """Pack non-negative (r, g, b) into a uint32 (NaN and negatives become 0; values clamp at 65408)."""
    r = min(max(r, 0.0), RGB9E5_MAX) if r == r else 0.0
    g = min(max(g, 0.0), RGB9E5_MAX) if g == g else 0.0
    b = min(max(b, 0.0), RGB9E5_MAX) if b == b else 0.0
    m = max(r, max(g, b))
    if m < 2.0 ** -24:
        return np.uint32(0)
    # floor(log2(m)) via frexp: m = f * 2^e with f in [0.5, 1)
    f, e = math.frexp(m)
    exp_shared = max(-RGB9E5_EXP_BIAS - 1, e - 1) + 1 + RGB9E5_EXP_BIAS
    scale = math.ldexp(1.0, RGB9E5_EXP_BIAS + RGB9E5_MANTISSA_BITS - exp_shared)  # 1 / 2^(e-B-N)
    if math.floor(m * scale + 0.5) >= 512.0:
        exp_shared += 1
        scale *= 0.5
    rm = np.uint32(math.floor(r * scale + 0.5))
    gm = np.uint32(math.floor(g * scale + 0.5))
    bm = np.uint32(math.floor(b * scale + 0.5))
    return np.uint32(rm | (gm << np.uint32(9)) | (bm << np.uint32(18)) | (np.uint32(exp_shared) << np.uint32(27)))


@jit
def decode_rgb9e5(v):
    """Unpack a uint32 written by encode_rgb9e5 -> (r, g, b) float64."""
    v = np.uint32(v)
    s = RGB9E5_SCALE[int(v >> np.uint32(27))]
    return (float(v & np.uint32(511)) * s, float((v >> np.uint32(9)) & np.uint32(511)) * s,
            float((v >> np.uint32(18)) & np.uint32(511)) * s)


@jit
def encode_unorm8(x):
    return np.uint8(int(min(max(x, 0.0), 1.0) * 255.0 + 0.5))


@jit
def decode_unorm8(v):
    return float(v) / 255.0


# -- array versions -------------------------------------------------------------------------------
@jit
def _encode_rgb9e5_flat(rgb, out):
    for i in range(out.shape[0]):
        out[i] = encode_rgb9e5(rgb[i, 0], rgb[i, 1], rgb[i, 2])


@jit
def _decode_rgb9e5_flat(v, out):
    for i in range(v.shape[0]):
        r, g, b = decode_rgb9e5(v[i])
        out[i, 0], out[i, 1], out[i, 2] = r, g, b


def encode_rgb9e5_array(rgb) -> np.ndarray:
    """(..., 3) float -> (...) uint32."""
    a = np.ascontiguousarray(np.asarray(rgb, dtype=np.float64))
    if a.shape[-1] != 3:
        raise ValueError(f"rgb must have a last axis of 3, got {a.shape}")
    flat = a.reshape(-1, 3)
    out = np.empty(flat.shape[0], np.uint32)
    _encode_rgb9e5_flat(flat, out)
    return out.reshape(a.shape[:-1])


def decode_rgb9e5_array(v) -> np.ndarray:
    """(...) uint32 -> (..., 3) float32."""
    a = np.ascontiguousarray(np.asarray(v, dtype=np.uint32))
    flat = a.reshape(-1)
    out = np.empty((flat.shape[0], 3), np.float64)
    _decode_rgb9e5_flat(flat, out)
    return out.reshape(a.shape + (3,)).astype(np.float32)
