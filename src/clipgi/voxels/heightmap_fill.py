"""Fill a slab from a Heightmap (seed: "We fill this new voxels with Heightmap data").

Per voxel column (x, z) whose centre lies over the terrain, the bilinear terrain height H is sampled on an
S x S grid of sub-columns (S = HEIGHTMAP_SUBSAMPLES). A voxel [y0, y0 + h) gets

    alpha = fraction of sub-columns with H > y0

i.e. the fraction of its footprint where the terrain reaches into (or above) it: voxels under the surface are
solid (alpha 1), the surface voxel is opaque where the surface crosses it everywhere (the same rule as a
triangle crossing a voxel, clipgi.voxels.voxelize) and partial on steep edges. Every such voxel takes the
terrain albedo (colour map x albedo at the column centre) and the terrain normal n = normalize(-dH/dx, 1,
-dH/dz) (central differences over half a voxel). Results are added into the same slab accumulators as
triangles (weight alpha h^2), so terrain and meshes in one voxel combine.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit, pjit, prange
from .surface import surface_array, weathered_channel
from .voxelize import SlabBuffers

HEIGHTMAP_SUBSAMPLES = 4


@jit
def terrain_height(heights, x0, z0, cs, x, z):
    """Bilinear height at world (x, z), clamped at the edges (as Heightmap.height_at)."""
    rows, cols = heights.shape[0], heights.shape[1]
    gx = min(max((x - x0) / cs, 0.0), cols - 1.0)
    gz = min(max((z - z0) / cs, 0.0), rows - 1.0)
    j = min(int(gx), cols - 2)
    i = min(int(gz), rows - 2)
    fx, fz = gx - j, gz - i
    return ((heights[i, j] * (1.0 - fx) + heights[i, j + 1] * fx) * (1.0 - fz)
            + (heights[i + 1, j] * (1.0 - fx) + heights[i + 1, j + 1] * fx) * fz)


@jit
def fill_column(heights, x0, z0, cs, ex, ez, color, base_r, base_g, base_b, h, wx, wz, slo_y, sy, bi, bk,
                coverage, area, albedo_sum, normal_sum, surface):
    """Fill the voxel column of world cells (wx, [slo_y, slo_y + sy), wz) at buffer index (bi, :, bk); its albedo
    weathered by ``surface`` (clipgi.voxels.surface: wetness, snow where the terrain is flat enough)."""
    cx, cz = (wx + 0.5) * h, (wz + 0.5) * h
    if cx < x0 or cx > x0 + ex or cz < z0 or cz > z0 + ez:
        return
    d = 0.5 * h
    dhdx = (terrain_height(heights, x0, z0, cs, cx + d, cz) - terrain_height(heights, x0, z0, cs, cx - d, cz)) / (2 * d)
    dhdz = (terrain_height(heights, x0, z0, cs, cx, cz + d) - terrain_height(heights, x0, z0, cs, cx, cz - d)) / (2 * d)
    ln = math.sqrt(dhdx * dhdx + 1.0 + dhdz * dhdz)
    nx, ny, nz = -dhdx / ln, 1.0 / ln, -dhdz / ln
    # colour map: u along +X, v = 1 - (z - z0) / ez (clipgi.scene.heightmap); nearest texel
    th, tw = color.shape[0], color.shape[1]
    u = min(max((cx - x0) / ex, 0.0), 0.999999)
    v = min(max(1.0 - (cz - z0) / ez, 0.0), 0.999999)
    px = math.floor(u * tw) % tw
    py = math.floor((1.0 - v) * th) % th
    ar, ag, ab = base_r * color[py, px, 0], base_g * color[py, px, 1], base_b * color[py, px, 2]
    ar = weathered_channel(ar, ny, False, surface, 0)
    ag = weathered_channel(ag, ny, False, surface, 1)
    ab = weathered_channel(ab, ny, False, surface, 2)
    S = HEIGHTMAP_SUBSAMPLES
    hmin = math.inf
    hmax = -math.inf
    for a in range(S):
        for c in range(S):
            hs = terrain_height(heights, x0, z0, cs, (wx + (a + 0.5) / S) * h, (wz + (c + 0.5) / S) * h)
            hmin = min(hmin, hs)
            hmax = max(hmax, hs)
    for j in range(sy):
        y0 = (slo_y + j) * h
        if hmax <= y0:
            continue
        if hmin > y0:
            alpha = 1.0
        else:
            n_in = 0
            for a in range(S):
                for c in range(S):
                    hs = terrain_height(heights, x0, z0, cs, (wx + (a + 0.5) / S) * h, (wz + (c + 0.5) / S) * h)
                    if hs > y0:
                        n_in += 1
            alpha = n_in / (S * S)
        w = alpha * h * h
        coverage[bi, j, bk] += alpha
        area[bi, j, bk] += w
        albedo_sum[bi, j, bk, 0] += w * ar
        albedo_sum[bi, j, bk, 1] += w * ag
        albedo_sum[bi, j, bk, 2] += w * ab
        normal_sum[bi, j, bk, 0] += w * nx
        normal_sum[bi, j, bk, 1] += w * ny
        normal_sum[bi, j, bk, 2] += w * nz
        normal_sum[bi, j, bk, 3] += w * abs(nx)
        normal_sum[bi, j, bk, 4] += w * abs(ny)
        normal_sum[bi, j, bk, 5] += w * abs(nz)


@pjit
def heightmap_kernel(heights, x0, z0, cs, ex, ez, color, base, h, slab_lo, coverage, area, albedo_sum,
                     normal_sum, surface):
    """Parallel over x columns of the slab (each thread owns whole columns: no write races)."""
    sx, sy, sz = coverage.shape[0], coverage.shape[1], coverage.shape[2]
    for i in prange(sx):
        for k in range(sz):
            fill_column(heights, x0, z0, cs, ex, ez, color, base[0], base[1], base[2], h, slab_lo[0] + i,
                        slab_lo[2] + k, slab_lo[1], sy, i, k, coverage, area, albedo_sum, normal_sum, surface)


def fill_heightmap(heightmap, buffers: SlabBuffers, surface=None) -> SlabBuffers:
    """Add a Heightmap's solid terrain to a slab's accumulators (see the module docstring); ``surface``: the
    scene's weathered-surface rule (scene.surface_params, None: none)."""
    from ..scene.heightmap import Heightmap

    if not isinstance(heightmap, Heightmap):
        raise ValueError(f"heightmap must be a clipgi.Heightmap, got {type(heightmap).__name__}")  # noqa: TRY004
    h = buffers.cell_size
    lo_b, hi_b = heightmap.bounds
    slo = np.asarray(buffers.lo, np.int64)
    box_lo = slo * h
    box_hi = (slo + np.asarray(buffers.shape)) * h
    if np.any(hi_b[[0, 2]] < box_lo[[0, 2]]) or np.any(lo_b[[0, 2]] > box_hi[[0, 2]]) or hi_b[1] <= box_lo[1]:
        return buffers  # the terrain misses the slab (wholly beside it, or wholly below its bottom)
    if heightmap.color_map is not None:
        color = np.ascontiguousarray(heightmap.color_map.rgba[:, :, :3], np.float32)
    else:
        color = np.ones((1, 1, 3), np.float32)
    ex, ez = heightmap.extent
    heightmap_kernel(heightmap.heights, float(heightmap.origin[0]), float(heightmap.origin[1]),
                     float(heightmap.cell_size), float(ex), float(ez), color,
                     np.asarray(heightmap.albedo, np.float64), float(h), slo, buffers.coverage, buffers.area,
                     buffers.albedo_sum, buffers.normal_sum, surface_array(surface))
    return buffers
