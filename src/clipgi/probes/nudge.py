"""Moving a probe's ray origin out of solid voxels (notes "Ray marching": "A probe that starts inside opaque
voxels is nudged out 0.25-1.25 voxels, limited by the nearest walls").

A probe centre is *inside* when the voxel holding it (finest voxel cascade >= the probe's, see
addressing.voxel_cascade_at) has alpha >= ``probe_nudge_alpha``. Then offsets of d = 0.25, 0.5, ..., 1.25
voxels are tried along the 26 neighbour directions (6 axes first, +y before -y, then the 12 edge and 8 corner
diagonals, unit length), shortest d first: the first offset point whose voxel is not inside is the new ray
origin -- the shortest way out, so the probe never crosses a far wall. When none is free the probe is
*buried* (nothing it could trace would describe light at its cell).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit
from .addressing import voxel_alpha_at, voxel_cascade_at

NUDGE_STEP_VOXELS = 0.25  # the notes' 0.25-voxel granularity
NUDGE_MAX_STEPS = 8  # distances tried per direction at most (codes fit a uint8: 1 + 26 * 8 + 7 < 255)


def _neighbour_directions() -> np.ndarray:
    axes = [(0, 1, 0), (0, -1, 0), (1, 0, 0), (-1, 0, 0), (0, 0, 1), (0, 0, -1)]
    rest = [(x, y, z) for x in (-1, 0, 1) for y in (1, -1, 0) for z in (-1, 0, 1)
            if (x, y, z) != (0, 0, 0) and (x, y, z) not in axes]
    rest.sort(key=lambda v: abs(v[0]) + abs(v[1]) + abs(v[2]))  # edges (2 non-zero) before corners (3)
    d = np.array(axes + rest, np.float64)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


NUDGE_DIRECTIONS = _neighbour_directions()  # (26, 3)


@jit
def _inside(x, y, z, start, alpha, v_origins, v_cell_sizes, v_res, alpha_threshold8):
    vc = voxel_cascade_at(x, y, z, start, v_origins, v_cell_sizes, v_res)
    if vc < 0:
        return False
    return voxel_alpha_at(x, y, z, vc, alpha, v_origins, v_cell_sizes, v_res) >= alpha_threshold8


@jit
def nudge_origin(x, y, z, start, alpha, v_origins, v_cell_sizes, v_res, alpha_threshold8, min_voxels,
                 max_voxels, directions):
    """(ok, ox, oy, oz): the ray origin for a probe at (x, y, z) whose rays start in voxel cascade >= start.
    ok is False when the probe is buried (no free point within max_voxels)."""
    ok, ox, oy, oz, _ = nudge_origin_code(x, y, z, start, alpha, v_origins, v_cell_sizes, v_res, alpha_threshold8,
                                          min_voxels, max_voxels, directions)
    return ok, ox, oy, oz


@jit
def nudge_origin_code(x, y, z, start, alpha, v_origins, v_cell_sizes, v_res, alpha_threshold8, min_voxels,
                      max_voxels, directions):
    """As nudge_origin, plus the nudge code: 0 = not moved, else 1 + direction * NUDGE_MAX_STEPS + step
    (the origin is x + directions[direction] * (min_voxels + step * NUDGE_STEP_VOXELS) * h_voxel)."""
    if not _inside(x, y, z, start, alpha, v_origins, v_cell_sizes, v_res, alpha_threshold8):
        return True, x, y, z, 0
    vc = voxel_cascade_at(x, y, z, start, v_origins, v_cell_sizes, v_res)
    hv = v_cell_sizes[vc]
    steps = min(math.floor((max_voxels - min_voxels) / NUDGE_STEP_VOXELS + 1e-9) + 1, NUDGE_MAX_STEPS)
    for k in range(steps):
        d = (min_voxels + k * NUDGE_STEP_VOXELS) * hv
        for j in range(directions.shape[0]):
            qx = x + directions[j, 0] * d
            qy = y + directions[j, 1] * d
            qz = z + directions[j, 2] * d
            if not _inside(qx, qy, qz, start, alpha, v_origins, v_cell_sizes, v_res, alpha_threshold8):
                return True, qx, qy, qz, 1 + j * NUDGE_MAX_STEPS + k
    return False, x, y, z, 0


@jit
def nudged_position(x, y, z, code, start, v_origins, v_cell_sizes, v_res, min_voxels, directions):
    """The ray origin of a probe at (x, y, z) with nudge ``code`` (see nudge_origin_code)."""
    if code == 0:
        return x, y, z
    vc = voxel_cascade_at(x, y, z, start, v_origins, v_cell_sizes, v_res)
    if vc < 0:
        return x, y, z
    j = (code - 1) // NUDGE_MAX_STEPS
    k = (code - 1) % NUDGE_MAX_STEPS
    d = (min_voxels + k * NUDGE_STEP_VOXELS) * v_cell_sizes[vc]
    return x + directions[j, 0] * d, y + directions[j, 1] * d, z + directions[j, 2] * d


def alpha_threshold8(nudge_alpha: float) -> int:
    """config.probe_nudge_alpha (0..1] -> the uint8 alpha at and above which a voxel counts as solid."""
    if not 0.0 < nudge_alpha <= 1.0:
        raise ValueError(f"probe_nudge_alpha must be in (0, 1], got {nudge_alpha}")
    return math.ceil(nudge_alpha * 255.0 - 1e-9)
