"""Sampling the irradiance volume (seed: "Rendering with Irradiance map").

One implementation serves shading, g-buffer feedback, voxel lighting and ``GI.irradiance``:

1. choose the finest cascade that holds the point (with a one-cell margin for trilinear filtering);
2. in it, take the 3 of 6 ambient-cube faces picked by the signs of the normal, weighted by n_a^2
   (HL2 ambient cube: E(n) = n_x^2 E_{+-x} + n_y^2 E_{+-y} + n_z^2 E_{+-z}), filtered trilinearly between
   the 8 surrounding probes, with the sample point pushed ``normal_bias`` cells along the normal
   (notes: normal-biased trilinear) and empty probes left out of the filter;
3. near the cascade's border (``fade_xz`` / ``fade_y`` cells) blend with the next coarser cascade;
   outside every cascade use the open-sky irradiance ``sky_cube`` (clipgi.trace.sky).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit, pjit, prange
from ..clipmap import wrap
from ..packing import decode_rgb9e5
from ..trace.sky import sky_irradiance
from .volume import WEIGHT_BURIED, WEIGHT_EMPTY

FADE_DONE = 0.9999  # notes: cascade 0 alone when its border fade weight is above 0.9999


@jit
def sample_cascade(x, y, z, nx, ny, nz, c, faces, weight, origins, cell_sizes, res, normal_bias):
    """Trilinear ambient-cube irradiance of cascade c at world (x, y, z) for unit normal n.
    Returns (r, g, b, w_sum); w_sum is the trilinear weight of the non-empty probes (0: nothing there)."""
    h = cell_sizes[c]
    gx = (x + nx * normal_bias * h) / h - origins[c, 0] - 0.5
    gy = (y + ny * normal_bias * h) / h - origins[c, 1] - 0.5
    gz = (z + nz * normal_bias * h) / h - origins[c, 2] - 0.5
    gx = min(max(gx, 0.0), res[0] - 1.0)
    gy = min(max(gy, 0.0), res[1] - 1.0)
    gz = min(max(gz, 0.0), res[2] - 1.0)
    ix, iy, iz = min(int(gx), res[0] - 2), min(int(gy), res[1] - 2), min(int(gz), res[2] - 2)
    fx, fy, fz = gx - ix, gy - iy, gz - iz
    face_x = 0 if nx >= 0.0 else 1
    face_y = 2 if ny >= 0.0 else 3
    face_z = 4 if nz >= 0.0 else 5
    wx, wy, wz = nx * nx, ny * ny, nz * nz
    r = g = b = 0.0
    wsum = 0.0
    for corner in range(8):
        dx, dy, dz = corner & 1, (corner >> 1) & 1, (corner >> 2) & 1
        w = (fx if dx else 1.0 - fx) * (fy if dy else 1.0 - fy) * (fz if dz else 1.0 - fz)
        if w <= 0.0:
            continue
        sx = wrap(origins[c, 0] + ix + dx, res[0])
        sy = wrap(origins[c, 1] + iy + dy, res[1])
        sz = wrap(origins[c, 2] + iz + dz, res[2])
        w8 = weight[c, sx, sy, sz]
        if w8 == WEIGHT_EMPTY or w8 == WEIGHT_BURIED:  # nothing there / buried in a wall
            continue
        ax, ay, az = decode_rgb9e5(faces[c, sx, sy, sz, face_x])
        bx, by, bz = decode_rgb9e5(faces[c, sx, sy, sz, face_y])
        cx, cy, cz = decode_rgb9e5(faces[c, sx, sy, sz, face_z])
        r += w * (wx * ax + wy * bx + wz * cx)
        g += w * (wx * ay + wy * by + wz * cy)
        b += w * (wx * az + wy * bz + wz * cz)
        wsum += w
    if wsum > 0.0:
        r, g, b = r / wsum, g / wsum, b / wsum
    return r, g, b, wsum


@jit
def border_fade(x, y, z, c, origins, cell_sizes, res, fade_xz, fade_y):
    """1 deep inside cascade c, falling linearly to 0 at its border (in cells; one cell kept for filtering);
    negative when outside."""
    h = cell_sizes[c]
    gx = x / h - origins[c, 0]
    gy = y / h - origins[c, 1]
    gz = z / h - origins[c, 2]
    dxz = min(min(gx, res[0] - gx), min(gz, res[2] - gz)) - 1.0
    dy = min(gy, res[1] - gy) - 1.0
    return min(dxz / max(fade_xz, 1e-6), dy / max(fade_y, 1e-6), 1.0)


@jit
def sample_irradiance(x, y, z, nx, ny, nz, faces, weight, origins, cell_sizes, res, sky_cube,
                      normal_bias, fade_xz, fade_y):
    """Irradiance (W/m^2, RGB) at world point (x, y, z) on a surface with unit normal n: finest cascade,
    blended toward coarser ones near borders, sky outside all cascades."""
    r = g = b = 0.0
    remaining = 1.0  # weight still to distribute to coarser cascades / the sky
    for c in range(origins.shape[0]):
        f = border_fade(x, y, z, c, origins, cell_sizes, res, fade_xz, fade_y)
        if f <= 0.0:
            continue
        cr, cg, cb, ws = sample_cascade(x, y, z, nx, ny, nz, c, faces, weight, origins, cell_sizes, res,
                                        normal_bias)
        if ws <= 0.0:
            continue
        take = remaining * (1.0 if f >= FADE_DONE else f)
        r += take * cr
        g += take * cg
        b += take * cb
        remaining -= take
        if remaining <= 1e-6:
            return r, g, b
    sr, sg, sb = sky_irradiance(nx, ny, nz, sky_cube)
    return r + remaining * sr, g + remaining * sg, b + remaining * sb


@pjit
def sample_irradiance_many(points, normals, faces, weight, origins, cell_sizes, res, sky_cube, normal_bias,
                           fade_xz, fade_y, out):
    for i in prange(points.shape[0]):
        nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
        ln = math.sqrt(nx * nx + ny * ny + nz * nz)
        if ln > 0.0:
            nx, ny, nz = nx / ln, ny / ln, nz / ln
        r, g, b = sample_irradiance(points[i, 0], points[i, 1], points[i, 2], nx, ny, nz, faces, weight,
                                    origins, cell_sizes, res, sky_cube, normal_bias, fade_xz, fade_y)
        out[i, 0], out[i, 1], out[i, 2] = r, g, b


def check_points_normals(points, normals) -> tuple[np.ndarray, np.ndarray]:
    """Validate (N,3) finite points and non-zero finite normals; ValueError naming the argument."""
    p = np.asarray(points, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {p.shape}")
    if n.shape != p.shape:
        raise ValueError(f"normals must have the same shape as points {p.shape}, got {n.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points contain NaN or Inf")
    if not np.all(np.isfinite(n)):
        raise ValueError("normals contain NaN or Inf")
    if np.any(np.linalg.norm(n, axis=1) < 1e-12):
        raise ValueError("normals contain a zero vector")
    return np.ascontiguousarray(p), np.ascontiguousarray(n)


def irradiance_at(volume, points, normals, sky_cube) -> np.ndarray:
    """Public sampler: (N,3) points and normals -> (N,3) float32 irradiance from the volume."""
    p, n = check_points_normals(points, normals)
    cfg = volume.config
    faces, weight, origins, cell_sizes, res = volume.kernel_args()
    out = np.zeros((len(p), 3), np.float64)
    if len(p):
        sample_irradiance_many(p, n, faces, weight, origins, cell_sizes, res, np.asarray(sky_cube, np.float64),
                               cfg.normal_bias_cells, cfg.border_fade_cells_xz, cfg.border_fade_cells_y, out)
    return out.astype(np.float32)
