"""Compact storage formats for voxels and probes (the seed stores R11G11B10 colour + 8-bit alpha/weight).

- RGB9E5 (shared exponent, as GL's EXT_texture_shared_exponent): three non-negative floats in one uint32,
  9-bit mantissas with a common 5-bit exponent; relative precision 2^-9 of the largest channel, range up to
  65408. Used for lit voxel radiance and ambient-cube faces.
- Albedo RGB565 on a square-root curve (uint16): the voxels' diffuse albedo (config.bounce_at_hit).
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


def _encode_array(rgb, kernel, dtype) -> np.ndarray:
    """(..., 3) float -> (...) ``dtype`` through a flat encode kernel."""
    a = np.ascontiguousarray(np.asarray(rgb, dtype=np.float64))
    if a.shape[-1] != 3:
        raise ValueError(f"rgb must have a last axis of 3, got {a.shape}")
    flat = a.reshape(-1, 3)
    out = np.empty(flat.shape[0], dtype)
    kernel(flat, out)
    return out.reshape(a.shape[:-1])


def _decode_array(v, kernel, dtype) -> np.ndarray:
    """(...) ``dtype`` -> (..., 3) float32 through a flat decode kernel."""
    a = np.ascontiguousarray(np.asarray(v, dtype=dtype))
    flat = a.reshape(-1)
    out = np.empty((flat.shape[0], 3), np.float64)
    kernel(flat, out)
    return out.reshape(a.shape + (3,)).astype(np.float32)


def encode_rgb9e5_array(rgb) -> np.ndarray:
    """(..., 3) float -> (...) uint32."""
    return _encode_array(rgb, _encode_rgb9e5_flat, np.uint32)


def decode_rgb9e5_array(v) -> np.ndarray:
    """(...) uint32 -> (..., 3) float32."""
    return _decode_array(v, _decode_rgb9e5_flat, np.uint32)


# -- albedo: RGB565 on a square-root curve -------------------------------------------------------------
# The voxels' diffuse albedo (config.bounce_at_hit) in 16 bits: 5-6-5 bits of sqrt(albedo), the gamma-2 curve
# that spends the codes where albedo is small (linear 565 steps 1/31 = 0.032, a 60 % error at albedo 0.05;
# on the curve 0.05 -> 0.051 and 0.8 -> 0.816). Decoding is a table read per channel.
ALBEDO_BITS = (5, 6, 5)
ALBEDO_TABLE5 = np.array([(q / 31.0) ** 2 for q in range(32)])
ALBEDO_TABLE6 = np.array([(q / 63.0) ** 2 for q in range(64)])


@jit
def encode_albedo565(r, g, b):
    """Pack albedo (r, g, b) in [0, 1] (clamped; NaN -> 0) into a uint16: sqrt-curve 5-6-5 bits."""
    r = min(max(r, 0.0), 1.0) if r == r else 0.0
    g = min(max(g, 0.0), 1.0) if g == g else 0.0
    b = min(max(b, 0.0), 1.0) if b == b else 0.0
    qr = int(math.sqrt(r) * 31.0 + 0.5)
    qg = int(math.sqrt(g) * 63.0 + 0.5)
    qb = int(math.sqrt(b) * 31.0 + 0.5)
    return np.uint16((qr << 11) | (qg << 5) | qb)


@jit
def encode_albedo565_dither(r, g, b, u):
    """encode_albedo565 rounding floor(q + u) instead of floor(q + 0.5) (stochastic for u ~ U[0, 1)): the
    feedback's moving averages, whose small steps would otherwise round away (clipgi.voxels.feedback)."""
    r = min(max(r, 0.0), 1.0) if r == r else 0.0
    g = min(max(g, 0.0), 1.0) if g == g else 0.0
    b = min(max(b, 0.0), 1.0) if b == b else 0.0
    qr = min(int(math.sqrt(r) * 31.0 + u), 31)
    qg = min(int(math.sqrt(g) * 63.0 + u), 63)
    qb = min(int(math.sqrt(b) * 31.0 + u), 31)
    return np.uint16((qr << 11) | (qg << 5) | qb)


@jit
def decode_albedo565(v):
    """Unpack a uint16 written by encode_albedo565 -> (r, g, b) float64."""
    v = int(v)
    return ALBEDO_TABLE5[(v >> 11) & 31], ALBEDO_TABLE6[(v >> 5) & 63], ALBEDO_TABLE5[v & 31]


@jit
def _encode_albedo_flat(rgb, out):
    for i in range(out.shape[0]):
        out[i] = encode_albedo565(rgb[i, 0], rgb[i, 1], rgb[i, 2])


@jit
def _decode_albedo_flat(v, out):
    for i in range(v.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = decode_albedo565(v[i])


def encode_albedo565_array(rgb) -> np.ndarray:
    """(..., 3) float albedo -> (...) uint16."""
    return _encode_array(rgb, _encode_albedo_flat, np.uint16)


def decode_albedo565_array(v) -> np.ndarray:
    """(...) uint16 -> (..., 3) float32 albedo."""
    return _decode_array(v, _decode_albedo_flat, np.uint16)
