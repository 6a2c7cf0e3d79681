"""Naming probes and reading the voxel scene from probe code.

A probe is named by its storage index (cascade, sx, sy, sz) -- an (N, 4) int64 array row. Its world cell
is the unique w in the cascade's box [origin, origin + res) with w mod res = s, i.e.

    w = origin + wrap(s - origin, res)            probe position = (w + 0.5) * h_c

so a probe id stays meaningful only until its cascade scrolls (ids are per-frame values).

The voxel scene is handed to probe code as the five arrays of gi_common.md: radiance (C,nx,ny,nz) uint32
RGB9E5 premultiplied, alpha (C,nx,ny,nz) uint8, origins (C,3) int64, cell_sizes (C,), res (3,).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit
from ..clipmap import wrap


@jit
def probe_world_cell(c, sx, sy, sz, origins, res):
    """World cell (wx, wy, wz) of the probe stored at (sx, sy, sz) of cascade c."""
    return (origins[c, 0] + wrap(sx - origins[c, 0], res[0]),
            origins[c, 1] + wrap(sy - origins[c, 1], res[1]),
            origins[c, 2] + wrap(sz - origins[c, 2], res[2]))


@jit
def probe_position(c, sx, sy, sz, origins, cell_sizes, res):
    """World position (x, y, z) of the centre of probe (c, sx, sy, sz)."""
    wx, wy, wz = probe_world_cell(c, sx, sy, sz, origins, res)
    h = cell_sizes[c]
    return (wx + 0.5) * h, (wy + 0.5) * h, (wz + 0.5) * h


@jit
def voxel_alpha_at(x, y, z, vc, alpha, v_origins, v_cell_sizes, v_res):
    """Alpha 0..255 of the voxel holding world point (x, y, z) in voxel cascade vc; -1 outside its box."""
    h = v_cell_sizes[vc]
    ix = math.floor(x / h) - v_origins[vc, 0]
    iy = math.floor(y / h) - v_origins[vc, 1]
    iz = math.floor(z / h) - v_origins[vc, 2]
    if ix < 0 or iy < 0 or iz < 0 or ix >= v_res[0] or iy >= v_res[1] or iz >= v_res[2]:
        return -1
    return int(alpha[vc, wrap(ix + v_origins[vc, 0], v_res[0]), wrap(iy + v_origins[vc, 1], v_res[1]),
                     wrap(iz + v_origins[vc, 2], v_res[2])])


@jit
def voxel_cascade_at(x, y, z, start, v_origins, v_cell_sizes, v_res):
    """Finest voxel cascade >= start whose box holds world point (x, y, z); -1 when none does."""
    for vc in range(max(start, 0), v_origins.shape[0]):
        h = v_cell_sizes[vc]
        gx = x / h - v_origins[vc, 0]
        gy = y / h - v_origins[vc, 1]
        gz = z / h - v_origins[vc, 2]
        if 0.0 <= gx < v_res[0] and 0.0 <= gy < v_res[1] and 0.0 <= gz < v_res[2]:
            return vc
    return -1


def voxel_kernel_args(voxels):
    """(radiance, alpha, origins, cell_sizes, res) from a VoxelVolume-like object (``radiance``, ``alpha``,
    ``clipmap``) or from that 5-tuple itself; validated."""
    if isinstance(voxels, (tuple, list)):
        if len(voxels) != 5:
            raise ValueError("voxels must be a VoxelVolume or (radiance, alpha, origins, cell_sizes, res)")
        radiance, alpha, origins, cell_sizes, res = voxels
    else:
        try:
            radiance, alpha = voxels.radiance, voxels.alpha
            origins, cell_sizes, res = voxels.clipmap.kernel_args()
        except AttributeError:
            raise ValueError("voxels must be a VoxelVolume (radiance, alpha, clipmap) or a 5-tuple") from None
    radiance = np.asarray(radiance)
    alpha = np.asarray(alpha)
    origins = np.ascontiguousarray(origins, dtype=np.int64)
    cell_sizes = np.ascontiguousarray(cell_sizes, dtype=np.float64)
    res = np.ascontiguousarray(res, dtype=np.int64)
    if radiance.dtype != np.uint32 or radiance.ndim != 4:
        raise ValueError(f"voxels radiance must be (C,nx,ny,nz) uint32, got {radiance.dtype} {radiance.shape}")
    if alpha.dtype != np.uint8 or alpha.shape != radiance.shape:
        raise ValueError(f"voxels alpha must be uint8 of shape {radiance.shape}, got {alpha.dtype} {alpha.shape}")
    c = radiance.shape[0]
    if origins.shape != (c, 3) or cell_sizes.shape != (c,) or res.shape != (3,) \
            or tuple(res.tolist()) != radiance.shape[1:]:
        raise ValueError("voxels origins/cell_sizes/res do not match the radiance array")
    return radiance, alpha, origins, cell_sizes, res


def check_probe_ids(ids, volume) -> np.ndarray:
    """Validate probe ids against an IrradianceVolume: (N, 4) int64 (cascade, sx, sy, sz) in range."""
    a = np.asarray(ids)
    if a.size == 0:
        return np.zeros((0, 4), np.int64)
    if a.ndim != 2 or a.shape[1] != 4 or not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"probe ids must be an (N, 4) integer array (cascade, sx, sy, sz), got "
                         f"{a.dtype} {a.shape}")
    a = np.ascontiguousarray(a, dtype=np.int64)
    limits = (volume.weight.shape[0],) + tuple(volume.weight.shape[1:])
    for k, (name, n) in enumerate(zip(("cascade", "sx", "sy", "sz"), limits)):
        if a[:, k].min() < 0 or a[:, k].max() >= n:
            raise ValueError(f"probe ids: {name} out of range [0, {n})")
    return a


def probe_ids_in_box(cascade: int, lo, hi, res) -> np.ndarray:
    """Storage ids (N, 4) of the probes of world cells [lo, hi) of a cascade (e.g. a clipmap Slab)."""
    lo, hi, res = (np.asarray(v, np.int64).reshape(3) for v in (lo, hi, res))
    axes = [np.mod(np.arange(lo[a], hi[a]), res[a]) for a in range(3)]
    g = np.meshgrid(*axes, indexing="ij")
    out = np.empty((g[0].size, 4), np.int64)
    out[:, 0] = cascade
    for a in range(3):
        out[:, a + 1] = g[a].reshape(-1)
    return out
