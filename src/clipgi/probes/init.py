"""New probes after a scroll, and the sky-change reset (seed: "Irradiance map Initialization").

``init_new_probes(volume, slabs, voxels, sky_map, sky_cube)`` for the clipmap slabs that
``volume.clipmap.recenter`` returned:

1. copy: each new probe of cascade c takes, face by face, the trilinear sample of the next coarser cascade
   that holds it with data (trilinear weight of non-empty probes >= COPY_MIN_WEIGHT;
   probes.sampling.sample_cascade along the face axis with no normal bias: exactly the
   face values, empty and buried probes left out of the filter); when no coarser cascade has data there --
   always for the coarsest cascade -- the open-sky irradiance ``sky_cube`` (nothing in the way). State:
   WEIGHT_COPIED ("not really computed", relit as soon as seen). Slabs are processed coarse to fine, so a
   fine slab copies values its coarser cascade got in the same call;
2. first raycast: the new probes whose cell holds geometry (probes.intersect) and every new probe of the
   coarsest cascade trace config.rays_new_probe (64) rays and take the result -> WEIGHT_FIRST_RAYCAST
   (a buried one -> WEIGHT_BURIED, keeping its copied values).

``reset_after_sky_change(volume)``: every computed probe -> WEIGHT_SKY_CHANGED, values kept (notes), so the
selection soon refreshes them without anything going black; empty, copied and buried probes keep their
state (their meaning does not depend on the sky).
"""

from __future__ import annotations

import numpy as np

from .._jit import pjit, prange
from ..clipmap import Slab
from ..packing import encode_rgb9e5
from .addressing import check_probe_ids, probe_ids_in_box, probe_position, voxel_kernel_args
from .intersect import occupancy_bricks, probes_intersect
from .sampling import sample_cascade
from .update import STATUS_BURIED, trace_probes
from .volume import (
    FACE_COUNT,
    WEIGHT_BURIED,
    WEIGHT_COPIED,
    WEIGHT_EMPTY,
    WEIGHT_FIRST_RAYCAST,
    WEIGHT_SKY_CHANGED,
)

# A coarse cascade "has data" at a point when its non-empty probes carry at least this trilinear weight;
# below it the result would be one far probe's value renormalised from round-off (a point exactly on an
# empty probe gets ~1e-16 weights on its neighbours), so the next coarser cascade / the sky is used.
COPY_MIN_WEIGHT = 1e-3
# face axes in the volume's face order +x, -x, +y, -y, +z, -z
_FACE_AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], np.float64)


@pjit
def copy_from_coarser(ids, faces, weight, origins, cell_sizes, res, sky_cube, face_axes):
    """Fill probes ``ids`` (all of one cascade, which must not be read here) with the faces of the next
    coarser cascade holding data at their centres, else ``sky_cube``; mark them WEIGHT_COPIED."""
    n_c = origins.shape[0]
    for i in prange(ids.shape[0]):
        c, sx, sy, sz = ids[i, 0], ids[i, 1], ids[i, 2], ids[i, 3]
        x, y, z = probe_position(c, sx, sy, sz, origins, cell_sizes, res)
        done = False
        for cc in range(c + 1, n_c):
            h = cell_sizes[cc]
            gx, gy, gz = x / h - origins[cc, 0], y / h - origins[cc, 1], z / h - origins[cc, 2]
            if not (0.0 <= gx < res[0] and 0.0 <= gy < res[1] and 0.0 <= gz < res[2]):
                continue
            # the filter weight of non-empty coarse probes is the same for all faces: test it once
            r0, g0, b0, ws = sample_cascade(x, y, z, face_axes[0, 0], face_axes[0, 1], face_axes[0, 2], cc, faces,
                                            weight, origins, cell_sizes, res, 0.0)
            if ws < COPY_MIN_WEIGHT:
                continue
            faces[c, sx, sy, sz, 0] = encode_rgb9e5(r0, g0, b0)
            for f in range(1, FACE_COUNT):
                r, g, b, _ = sample_cascade(x, y, z, face_axes[f, 0], face_axes[f, 1], face_axes[f, 2], cc, faces,
                                            weight, origins, cell_sizes, res, 0.0)
                faces[c, sx, sy, sz, f] = encode_rgb9e5(r, g, b)
            done = True
            break
        if not done:
            for f in range(FACE_COUNT):
                faces[c, sx, sy, sz, f] = encode_rgb9e5(sky_cube[f, 0], sky_cube[f, 1], sky_cube[f, 2])
        weight[c, sx, sy, sz] = WEIGHT_COPIED


def copy_probes_from_coarser(volume, ids, sky_cube) -> None:
    """Public copy step for probe ids (N, 4) of ONE cascade (validated)."""
    ids = check_probe_ids(ids, volume)
    if not len(ids):
        return
    if np.any(ids[:, 0] != ids[0, 0]):
        raise ValueError("copy_probes_from_coarser: ids must all belong to one cascade")
    cube = _check_sky_cube(sky_cube)
    faces, weight, origins, cell_sizes, res = volume.kernel_args()
    copy_from_coarser(ids, faces, weight, origins, cell_sizes, res, cube, _FACE_AXES)
    volume.changes.mark_ids(ids)


def init_new_probes(volume, slabs, voxels, sky_map, sky_cube, config=None, triangles=None) -> dict:
    """Initialise the probes of ``slabs`` (list of clipmap Slab of ``volume``): copy, then a first raycast
    of config.rays_new_probe rays for scene-intersecting and coarsest-cascade probes (``triangles``: exact hits,
    probes.update.trace_probes). Returns stats:
    {"copied": n, "traced": n, "buried": n, "rays": n}."""
    cfg = volume.config if config is None else config
    voxel_kernel_args(voxels)  # validate early
    cube = _check_sky_cube(sky_cube)
    slabs = list(slabs)
    for s in slabs:
        if not isinstance(s, Slab) or not 0 <= s.cascade < volume.clipmap.cascades:
            raise ValueError(f"slabs must be clipmap Slabs of this volume's cascades, got {s!r}")
    res = volume.clipmap.resolution
    coarsest = volume.clipmap.cascades - 1
    stats = {"copied": 0, "traced": 0, "buried": 0, "rays": 0}
    bricks = None  # the voxels' occupancy, built once for every slab (tracing does not change the voxels)
    for s in sorted(slabs, key=lambda s: -s.cascade):  # coarse first: finer slabs copy fresh coarse data
        if s.cell_count == 0:
            continue
        ids = probe_ids_in_box(s.cascade, s.lo, s.hi, res)
        copy_probes_from_coarser(volume, ids, cube)
        stats["copied"] += len(ids)
        if s.cascade == coarsest:
            trace = ids
        else:
            if bricks is None:
                bricks = occupancy_bricks(voxel_kernel_args(voxels)[1])
            trace = ids[probes_intersect(volume, voxels, ids, bricks)]
        if len(trace):
            out = trace_probes(volume, voxels, trace, cfg.rays_new_probe, sky_map, cfg,
                               fixed_weight=WEIGHT_FIRST_RAYCAST, sky_cube=cube, triangles=triangles)
            stats["traced"] += len(trace)
            stats["buried"] += int(np.count_nonzero(out["status"] == STATUS_BURIED))
            stats["rays"] += out["rays"]
    return stats


def reset_after_sky_change(volume) -> int:
    """Computed probes -> WEIGHT_SKY_CHANGED (values kept); returns how many were reset."""
    w = volume.weight
    keep = (w == WEIGHT_EMPTY) | (w == WEIGHT_COPIED) | (w == WEIGHT_BURIED)
    n = int(np.count_nonzero(~keep))
    w[~keep] = WEIGHT_SKY_CHANGED
    volume.changes.mark_all()  # every weight: rare (a sky change), one full upload
    return n


def _check_sky_cube(sky_cube) -> np.ndarray:
    cube = np.ascontiguousarray(sky_cube, dtype=np.float64)
    if cube.shape != (FACE_COUNT, 3) or not np.all(np.isfinite(cube)) or np.any(cube < 0):
        raise ValueError(f"sky_cube must be (6, 3) finite non-negative irradiances, got shape {cube.shape}")
    return cube
