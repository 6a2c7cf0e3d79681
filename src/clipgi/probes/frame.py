"""The per-frame probe step the GI calls (seed: "Irradiance map - computation loop"):

    stats = update_probes(irr_volume, voxels, camera, depth, sky_map, sky_cube, config, rng, state)

selects probes per queue (probes.selection) and traces each queue at its ray count (probes.update), blending
into ``irr_volume`` in place. ``state`` is a SelectionState kept by the caller across frames; ``rng`` a seeded
numpy Generator. New probes after a scroll are NOT handled here: call probes.init.init_new_probes with the
slabs of ``irr_volume.clipmap.recenter`` first. sky_cube is unused by the per-frame trace (misses use
sky_map inside march_ray) and accepted so the call matches init_new_probes.
"""

from __future__ import annotations

import time

import numpy as np

from ..trace.directions import random_rotation
from ..trace.voxel_march import occupied_bounds
from .addressing import voxel_kernel_args
from .selection import QUEUE_NAMES, select_probes
from .update import STATUS_BURIED, trace_probes


def update_probes(irr_volume, voxels, camera, depth, sky_map, sky_cube, config, rng, state, occupied=None,
                  triangles=None) -> dict:
    """One frame of probe updates. Returns {"probes": {queue: n}, "rays": total rays traced,
    "buried": probes found buried, "ms": {"select": ., "trace_<queue>": .}, "selection": selection stats,
    "traced": {queue: (N, 4) storage ids traced}}.
    occupied: the voxels' clipgi.trace.voxel_march.occupied_bounds when the caller has them (found here
    otherwise); triangles: a TriangleOccluder for exact hits (config.trace "triangles", probes.update.trace_probes)."""
    if state is None:
        raise ValueError("state must be a SelectionState kept across frames (probes.SelectionState())")
    t0 = time.perf_counter()
    sel = select_probes(irr_volume, voxels, camera, depth, config, rng, state)
    ms = {"select": (time.perf_counter() - t0) * 1e3}
    rotation = random_rotation(rng) if config.probe_ray_rotation else None
    rays, buried, probes, traced = 0, 0, {}, {}
    if occupied is None:  # the voxels do not change while the queues trace: once for all of them
        _, alpha, v_origins, _, v_res = voxel_kernel_args(voxels)
        occupied = occupied_bounds(alpha, v_origins, v_res)
    for name, ids, n_rays in zip(QUEUE_NAMES, sel.queues, sel.rays):
        t = time.perf_counter()
        probes[name] = len(ids)
        traced[name] = ids
        if len(ids):
            out = trace_probes(irr_volume, voxels, ids, n_rays, sky_map, config, rotation, occupied=occupied,
                               sky_cube=sky_cube, triangles=triangles)
            rays += out["rays"]
            buried += int(np.count_nonzero(out["status"] == STATUS_BURIED))
        ms["trace_" + name] = (time.perf_counter() - t) * 1e3
    return {"probes": probes, "rays": rays, "buried": buried, "ms": ms, "selection": sel.stats, "traced": traced}
