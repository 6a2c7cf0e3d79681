"""Window volumes in the voxels (seed: "Interiors: over-darkening": voxels inflate opaque geometry, so small
windows collapse; "holes/windows volumes ... won't be filled with voxels ever").

A set of V convex volumes comes as plain arrays (clipgi.scene.volumes.volume_arrays, scene.window_planes()):
planes (P, 4) rows (nx, ny, nz, d), spans (V, 2) [first row, count], boxes (V, 6) AABBs (lo, hi). A point x is
inside volume v when it lies in its box and

    n_k . x <= d_k   for k in [spans[v, 0], spans[v, 0] + spans[v, 1])

    inside_windows(points, planes, spans)       (N,) bool: which points lie inside any volume (the feedback
                                                drops g-buffer samples there)
    clear_window_voxels(alpha, emission, ...)   a voxelized slab: every voxel whose centre lies inside a volume
                                                gets coverage 0 and no emission (nor albedo, normal)
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit, pjit, prange
from ..scene.volumes import volume_arrays


# -- inner kernels --------------------------------------------------------------------------------
@jit
def inside_convex(px, py, pz, planes, start, count):
    """True when n_k . p <= d_k for the planes rows [start, start + count) (a NaN point: False)."""
    for r in range(start, start + count):
        if not planes[r, 0] * px + planes[r, 1] * py + planes[r, 2] * pz <= planes[r, 3]:
            return False
    return True


@jit
def inside_any(px, py, pz, planes, spans, boxes):
    """True when p lies inside any of the volumes (its box first, then its planes)."""
    return containing_volume(px, py, pz, planes, spans, boxes) >= 0


@jit
def containing_volume(px, py, pz, planes, spans, boxes):
    """Index of the first volume p lies inside (its box, then its planes), -1 when none (indoor volumes: the
    sampler's region of a point, clipgi.probes.sampling)."""
    for v in range(spans.shape[0]):
        if not (boxes[v, 0] <= px <= boxes[v, 3] and boxes[v, 1] <= py <= boxes[v, 4]
                and boxes[v, 2] <= pz <= boxes[v, 5]):
            continue
        if inside_convex(px, py, pz, planes, spans[v, 0], spans[v, 1]):
            return v
    return -1


# (planes, spans, boxes) of no volumes, for kernels that take a set and have none (read-only, shared)
NO_VOLUMES = volume_arrays(())
NO_PLANES, NO_SPANS, NO_BOXES = NO_VOLUMES  # the same, one by one (jitted code reads them as globals)
for _a in NO_VOLUMES:
    _a.flags.writeable = False


# -- parallel drivers -----------------------------------------------------------------------------
@pjit
def inside_kernel(points, planes, spans, boxes, out):
    """out[i] = inside_any(points[i])."""
    for i in prange(points.shape[0]):
        out[i] = inside_any(points[i, 0], points[i, 1], points[i, 2], planes, spans, boxes)


@pjit
def clear_slab_kernel(alpha, emission, albedo, normal, lo, r0, r1, h, planes, spans, boxes, cleared):
    """Over the slab indices [r0, r1) (a sub-box of the slab), zero every voxel whose centre
    ((lo + (i, j, k) + 0.5) h, world metres) lies inside a volume; cleared[i] counts them per x index."""
    for i in prange(r0[0], r1[0]):
        px = (lo[0] + i + 0.5) * h
        n = 0
        for j in range(r0[1], r1[1]):
            py = (lo[1] + j + 0.5) * h
            for k in range(r0[2], r1[2]):
                pz = (lo[2] + k + 0.5) * h
                if not inside_any(px, py, pz, planes, spans, boxes):
                    continue
                alpha[i, j, k] = 0.0
                for ch in range(3):
                    emission[i, j, k, ch] = 0.0
                    albedo[i, j, k, ch] = 0.0
                    normal[i, j, k, ch] = 0.0
                n += 1
        cleared[i] = n


# -- public functions -----------------------------------------------------------------------------
def _volume_args(planes, spans, boxes):
    """Validated contiguous (planes, spans, boxes). ``planes`` may be (V, 6) boxes alone (spans None)."""
    pl = np.asarray(planes, np.float64)
    if spans is None:
        if pl.ndim != 2 or pl.shape[1] != 6:
            raise ValueError(f"without spans, planes must be (V, 6) boxes (lo, hi), got shape {pl.shape}")
        if not np.all(np.isfinite(pl)):
            raise ValueError("boxes contain NaN or Inf")
        v = len(pl)
        eye = np.eye(3)
        rows = [np.concatenate([np.c_[eye, b[3:]], np.c_[-eye, -b[:3]]]) for b in pl]
        boxes = pl
        pl = np.concatenate(rows) if v else np.zeros((0, 4))
        spans = np.c_[np.arange(v) * 6, np.full(v, 6)]
    sp = np.asarray(spans, np.int64)
    if pl.ndim != 2 or pl.shape[1] != 4:
        raise ValueError(f"planes must have shape (P, 4) rows (nx, ny, nz, d), got {pl.shape}")
    if not np.all(np.isfinite(pl)):
        raise ValueError("planes contain NaN or Inf")
    if sp.ndim != 2 or sp.shape[1] != 2:
        raise ValueError(f"spans must have shape (V, 2) [start, count], got {sp.shape}")
    if len(sp) and (sp.min() < 0 or np.any(sp[:, 0] + sp[:, 1] > len(pl))):
        raise ValueError(f"spans must index rows of planes ({len(pl)} rows)")
    if boxes is None:  # unbounded boxes: the planes decide alone
        bx = np.tile(np.r_[np.full(3, -np.inf), np.full(3, np.inf)], (len(sp), 1))
    else:
        bx = np.asarray(boxes, np.float64)
        if bx.shape != (len(sp), 6):
            raise ValueError(f"boxes must have shape ({len(sp)}, 6) (lo, hi) per volume, got {bx.shape}")
        if np.any(np.isnan(bx)):
            raise ValueError("boxes contain NaN")
    return np.ascontiguousarray(pl), np.ascontiguousarray(sp), np.ascontiguousarray(bx)


def inside_windows(points, planes, spans=None, boxes=None) -> np.ndarray:
    """(N,) bool: which of the (N, 3) world ``points`` lie inside any window volume (boundary included).

    Pass ``scene.window_planes()`` as (planes, spans) (and ``scene.window_boxes()`` as boxes, a quick reject),
    or (V, 6) boxes (lo, hi) as ``planes`` alone."""
    p = np.asarray(points, np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {p.shape}")
    pl, sp, bx = _volume_args(planes, spans, boxes)
    out = np.zeros(len(p), np.bool_)
    if len(sp) == 0 or len(p) == 0:
        return out
    inside_kernel(np.ascontiguousarray(p), pl, sp, bx, out)  # NaN points: outside
    return out


def clear_window_voxels(alpha, emission, albedo, normal, lo_cell, cell_size, planes, spans, boxes) -> int:
    """Empty the voxels of a slab whose centres lie inside a window volume: alpha 0 and emission, albedo,
    normal 0 (finalize's float32 arrays (S), (S, 3) x 3 of the slab of world cells [lo_cell, lo_cell + S),
    cell ``cell_size`` m). Only the cells under the volumes' boxes are visited; nothing when no box touches
    the slab. Returns the number of voxels emptied."""
    pl, sp, bx = _volume_args(planes, spans, boxes)
    if len(sp) == 0:
        return 0
    shape = np.asarray(alpha.shape, np.int64)
    for name, a in (("emission", emission), ("albedo", albedo), ("normal", normal)):
        if a.shape[:3] != alpha.shape or a.shape[3] < 3:
            raise ValueError(f"{name} must have shape {alpha.shape} + (>= 3,), got {a.shape}")
    h = float(cell_size)
    if not (h > 0 and math.isfinite(h)):
        raise ValueError(f"cell_size must be > 0, got {cell_size}")
    lo = np.asarray(lo_cell, np.int64).reshape(3)
    # per volume, the slab indices whose centres can lie in its box: (lo + i + 0.5) h in [box lo, box hi]
    with np.errstate(invalid="ignore"):  # unbounded boxes (+-inf) clip to the slab
        rb0 = np.clip(np.ceil(bx[:, :3] / h - 0.5 - lo), 0, shape)
        rb1 = np.clip(np.floor(bx[:, 3:] / h - 0.5 - lo) + 1, 0, shape)
    touching = np.all(rb1 > rb0, axis=1)
    if not touching.any():  # the usual case: the slab is away from every window
        return 0
    r0 = rb0[touching].min(axis=0).astype(np.int64)
    r1 = rb1[touching].max(axis=0).astype(np.int64)
    cleared = np.zeros(int(shape[0]), np.int64)
    clear_slab_kernel(alpha, emission, albedo, normal, lo, r0, r1, h, pl, np.ascontiguousarray(sp[touching]),
                      np.ascontiguousarray(bx[touching]), cleared)
    return int(cleared.sum())
