"""Compact storage formats for voxels and probes (the seed stores R11G11B10 colour + 8-bit alpha/weight).

- RGB9E5 (shared exponent, as GL's EXT_texture_shared_exponent): three non-negative floats in one uint32,
  9-bit mantissas with a common 5-bit exponent; relative precision 2^-9 of the largest channel, range up to
  65408. Used for lit voxel radiance and ambient-cube faces.
- Albedo on a square-root curve (uint16, 5-5-5 bits, or 4-4-4 plus the face of a sheet voxel): the voxels'
  diffuse albedo (config.bounce_at_hit).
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


# -- albedo (+ the sheet face): 16 bits on a square-root curve ----------------------------------------------
# The voxels' diffuse albedo (config.bounce_at_hit), on the gamma-2 curve that spends the codes where albedo is
# small (linear 5-bit steps 1/31 = 0.032, a 60 % error at albedo 0.05; on the curve 0.05 -> 0.051). Two layouts,
# told apart by the top bit:
#   0 | r5 g5 b5                    a plain voxel;
#   1 | face3 | r4 g4 b4            a SHEET (both faces of a wall thinner than the voxel in it): ``face`` is the
#                                   face its radiance belongs to (outward normal +x, -x, +y, -y, +z, -z: 0..5,
#                                   clipgi.voxels.lighting); rays reaching it from the other side see no radiance.
# The fill and the feedback round with a dither (unbiased on average over voxels), so the coarser steps cost
# precision per voxel only, not mean albedo.
ALBEDO_SHEET_FLAG = 1 << 15
ALBEDO_NO_FACE = -1
ALBEDO_TABLE4 = np.array([(q / 15.0) ** 2 for q in range(16)])
ALBEDO_TABLE5 = np.array([(q / 31.0) ** 2 for q in range(32)])


@jit
def cell_dither(c, wx, wy, wz):
    """A fixed pseudo-random number in [0, 1) for world cell (wx, wy, wz) of cascade c (a 64-bit mix of its
    coordinates, splitmix64's finaliser): the same cell always gets the same value."""
    h = np.uint64((c * 0x9E3779B1 + wx * 0x85EBCA77 + wy * 0xC2B2AE3D + wz * 0x27D4EB2F) & 0xFFFFFFFFFFFF)
    h ^= h >> np.uint64(30)
    h *= np.uint64(0xBF58476D1CE4E5B9)
    h ^= h >> np.uint64(27)
    h *= np.uint64(0x94D049BB133111EB)
    h ^= h >> np.uint64(31)
    return float(h >> np.uint64(40)) * (1.0 / 16777216.0)


@jit
def _albedo_codes(r, g, b, face, u):
    """Quantised sqrt-curve codes of (r, g, b) (clamped to [0, 1]; NaN -> 0), rounded floor(q + u)."""
    r = min(max(r, 0.0), 1.0) if r == r else 0.0
    g = min(max(g, 0.0), 1.0) if g == g else 0.0
    b = min(max(b, 0.0), 1.0) if b == b else 0.0
    top = 31.0 if face < 0 else 15.0
    qmax = int(top)
    return (min(int(math.sqrt(r) * top + u), qmax), min(int(math.sqrt(g) * top + u), qmax),
            min(int(math.sqrt(b) * top + u), qmax))


@jit
def encode_albedo(r, g, b, face):
    """Pack albedo (r, g, b) in [0, 1] into a uint16, rounded to nearest; ``face`` 0..5 marks a sheet whose
    radiance belongs to that face, ALBEDO_NO_FACE (-1) a plain voxel."""
    return encode_albedo_dither(r, g, b, face, 0.5)


@jit
def encode_albedo_dither(r, g, b, face, u):
    """encode_albedo rounding floor(q + u) instead of floor(q + 0.5) (stochastic for u ~ U[0, 1)): the fill's
    fixed per-cell dither, the feedback's moving averages whose small steps would otherwise round away."""
    qr, qg, qb = _albedo_codes(r, g, b, face, u)
    if face < 0:
        return np.uint16((qr << 10) | (qg << 5) | qb)
    return np.uint16(ALBEDO_SHEET_FLAG | ((face & 7) << 12) | (qr << 8) | (qg << 4) | qb)


@jit
def decode_albedo(v):
    """Unpack a uint16 written by encode_albedo -> (r, g, b) float64."""
    v = int(v)
    if v & ALBEDO_SHEET_FLAG:
        return ALBEDO_TABLE4[(v >> 8) & 15], ALBEDO_TABLE4[(v >> 4) & 15], ALBEDO_TABLE4[v & 15]
    return ALBEDO_TABLE5[(v >> 10) & 31], ALBEDO_TABLE5[(v >> 5) & 31], ALBEDO_TABLE5[v & 31]


@jit
def albedo_sheet_face(v):
    """The face (0..5) a sheet voxel's radiance belongs to, or ALBEDO_NO_FACE (-1) for a plain voxel."""
    v = int(v)
    if v & ALBEDO_SHEET_FLAG:
        return (v >> 12) & 7
    return ALBEDO_NO_FACE


@jit
def _encode_albedo_flat(rgb, face, out):
    for i in range(out.shape[0]):
        out[i] = encode_albedo(rgb[i, 0], rgb[i, 1], rgb[i, 2], face[i])


@jit
def _decode_albedo_flat(v, out):
    for i in range(v.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = decode_albedo(v[i])


def encode_albedo_array(rgb, face=None) -> np.ndarray:
    """(..., 3) float albedo [and (...) int faces, ALBEDO_NO_FACE for plain voxels] -> (...) uint16."""
    a = np.ascontiguousarray(np.asarray(rgb, dtype=np.float64))
    if a.shape[-1] != 3:
        raise ValueError(f"rgb must have a last axis of 3, got {a.shape}")
    faces = np.full(a.shape[:-1], ALBEDO_NO_FACE, np.int64) if face is None else np.broadcast_to(
        np.asarray(face, np.int64), a.shape[:-1])
    out = np.empty(a.size // 3, np.uint16)
    _encode_albedo_flat(a.reshape(-1, 3), np.ascontiguousarray(faces).reshape(-1), out)
    return out.reshape(a.shape[:-1])


def decode_albedo_array(v) -> np.ndarray:
    """(...) uint16 -> (..., 3) float32 albedo."""
    return _decode_array(v, _decode_albedo_flat, np.uint16)


@jit
def along_face(face, x, y, z):
    """(x, y, z) . the outward normal of face 0..5 (+x, -x, +y, -y, +z, -z): > 0 on that face's side."""
    v = x if face < 2 else (y if face < 4 else z)
    return v if (face & 1) == 0 else -v


@jit
def sheet_face(nx, ny, nz):
    """The face 0..5 (+x, -x, +y, -y, +z, -z) whose outward normal is nearest to n (its largest axis)."""
    ax, ay, az = abs(nx), abs(ny), abs(nz)
    if ax >= ay and ax >= az:
        return 0 if nx > 0.0 else 1
    if ay >= az:
        return 2 if ny > 0.0 else 3
    return 4 if nz > 0.0 else 5


# -- the sheets' darker faces (clipgi.voxels.volume.VoxelVolume.sheet_dark) --------------------------------------
SHEET_DARK_MIX = 0x9E3779B1  # Fibonacci hashing of a voxel's flat storage index into a slot ...
# ... taking the product's bits from SHEET_DARK_SHIFT up: its low bits depend on the index's low bits only (z and
# y: a ceiling's voxels all fell into a few slots and the table kept 432 of a room's ~1,100 sheets)
SHEET_DARK_SHIFT = 12
# ... and a voxel whose slot is taken goes to the next free one of this many (linear probing): with one slot a
# closed 10 cm-walled lamp room in daylight lost the darker face of 94 of its 1,552 sheets (6.1 %) to collisions,
# and its probes read 0.955x those of the same room at night
SHEET_DARK_PROBES = 8


@jit
def _sheet_dark_slot(flat, n):
    return ((flat * SHEET_DARK_MIX) >> SHEET_DARK_SHIFT) & (n - 1)


@jit
def put_sheet_dark(table, flat, value):
    """Store RGB9E5 ``value`` for the voxel of flat storage index ``flat`` (one 64-bit word: index + 1 high,
    value low) in the first of the SHEET_DARK_PROBES slots from its own that is empty or already its; when all
    hold other voxels, its own slot's entry is replaced."""
    n = table.shape[0]
    home = _sheet_dark_slot(flat, n)
    key = np.uint64(flat + 1)
    slot = home
    for q in range(SHEET_DARK_PROBES):
        k = (home + q) & (n - 1)
        owner = table[k] >> np.uint64(32)
        if owner == key or owner == np.uint64(0):
            slot = k
            break
    table[slot] = (key << np.uint64(32)) | np.uint64(value)


@jit
def get_sheet_dark(table, flat):
    """The RGB9E5 value stored for voxel ``flat``, or -1 when none of its SHEET_DARK_PROBES slots holds it."""
    n = table.shape[0]
    home = _sheet_dark_slot(flat, n)
    key = np.uint64(flat + 1)
    for q in range(SHEET_DARK_PROBES):
        w = table[(home + q) & (n - 1)]
        if (w >> np.uint64(32)) == key:
            return np.int64(w & np.uint64(0xFFFFFFFF))
        if w == np.uint64(0):
            return -1  # an empty slot ends the run: put would have used it
    return -1
