"""The ``lights`` section of ``clipgi bench``: what a thousand lights cost (issue 16, "a thousand lights").

For each count in LIGHT_COUNTS, the village at night (clipgi.scenes.village_night) with that many street lamps and
window lights, the camera walking WALK_STEP_M a frame along the slope in front of the houses (so the clipmaps
scroll and new voxels are lit by every light in their reach), the counts' GIs stepped in turn frame by frame in
one process (a busy host slows them alike): the GI update's median and 95th percentile ms per
frame over the frames after the first (the teleport), and the direct-light pass alone (the GL lighting pass over
the frame's g-buffer, clustered by the light grid, the counts taking turns; and, for the largest count, the same
pass with every light in every pixel's list, the unbinned cost), median ms. The acceptance ratio is the GI update's median at the largest
count over the smallest's (issue 16: at most 3 for 1,000 against 10), and the median of the per-frame ratios
(the same frame of the walk, stepped back to back: less of the host's noise).

Timings only: tests/test_light_grid.py asserts that binned and brute-force light agree.
"""

from __future__ import annotations

import time

import numpy as np

LIGHT_COUNTS = (10, 100, 1000)
WALK_STEP_M = 0.15  # m per frame (4.5 m/s at 30 frames per second)
DIRECT_REPEATS = 7  # lighting passes timed per count (the counts taking turns)
BRUTE_REPEATS = 2  # ... and with every light at every pixel (1,000 lights: seconds on llvmpipe)


def _camera_at(scene, frame: int):
    """The default camera moved ``frame`` walking steps along +x, eye over the terrain."""
    import clipgi

    cam = scene.camera
    hm = scene.heightmaps[scene.metadata["terrain_id"]]
    d = np.array([WALK_STEP_M * frame, 0.0, 0.0])
    p = cam.position + d
    p[1] = float(hm.height_at(p[0], p[2])) + scene.metadata["camera_eye_height"]
    return clipgi.Camera(p, cam.target + d, fov_deg=cam.fov_deg, width=cam.width, height=cam.height, near=cam.near,
                         far=cam.far)


def _direct_pass_ms(runs, brute_repeats: int = BRUTE_REPEATS) -> list:
    """Per (renderer, scene, camera) of ``runs``, the median ms of the GL lighting pass (read back) over that
    camera's g-buffer, the runs taking turns DIRECT_REPEATS times (None without OpenGL); and of the last run the
    same pass with every light in every pixel's list (``brute_repeats`` times)."""
    from ..trace.light_grid import brute_force_grid

    ms = [[] for _ in runs]
    brute = []
    for rep in range(DIRECT_REPEATS):
        for i, (renderer, scene, camera) in enumerate(runs):
            lighting = getattr(renderer, "_lighting", None)
            if lighting is None:
                continue
            renderer.render_gbuffer(scene, camera)  # leaves this frame's g-buffer targets in place
            pls, sls = list(scene.point_lights.values()), list(scene.spot_lights.values())
            passes = [(ms[i], None)]
            if i == len(runs) - 1 and rep < brute_repeats:
                passes.append((brute, brute_force_grid(len(pls) + len(sls))))
            for out, grid in passes:
                t = time.perf_counter()
                lighting.draw(renderer._gbuffer, renderer._shadow, [], None, pls, sls, read=True, grid=grid)
                out.append((time.perf_counter() - t) * 1e3)
    med = [float(np.median(m)) if m else None for m in ms]
    return med, (float(np.median(brute)) if brute else None)


def lights_cost(quality: str = "medium", frames: int = 30, size=(640, 360), counts=LIGHT_COUNTS, overrides=None,
                log=print) -> dict:
    """The section (module docstring) as a JSON-ready dict; ``size``: the frame the direct-light pass is timed at
    (the GI renders its own g-buffer at config.gbuffer_size)."""
    import clipgi

    # every count's GI steps frame by frame in turn, in one process: a busy host slows them alike
    scenes = [clipgi.scenes.village_night(lights=int(n), seed=0, resolution=tuple(size)) for n in counts]
    gis = [clipgi.GI(s, quality, **dict(overrides or {})) for s in scenes]  # g-buffers at config.gbuffer_size
    ms = [[] for _ in counts]
    movement = [[] for _ in counts]
    for f in range(frames):
        for i, (s, gi) in enumerate(zip(scenes, gis)):
            st = gi.update(_camera_at(s, f))
            ms[i].append(st.update_ms)
            movement[i].append(st.ms["movement"])
    cams = [_camera_at(s, frames) for s in scenes]
    direct, unbinned = _direct_pass_ms([(gi.renderer, s, c) for gi, s, c in zip(gis, scenes, cams)])
    rows = []
    for i, (n, gi) in enumerate(zip(counts, gis)):
        grid = gi._lighting(indirect=False).grid
        after = ms[i][1:] or ms[i]  # frame 0 is the teleport
        row = {"lights": int(n), "frames": frames, "update_ms_median": float(np.median(after)),
               "update_ms_p95": float(np.percentile(after, 95)),
               "movement_ms_median": float(np.median(movement[i][1:] or movement[i])),
               "direct_ms": direct[i], "mean_candidates": grid.mean_candidates(),
               "grid_cells": int(np.prod(grid.dims)), "grid_cell_m": float(grid.cell), "update_ms": ms[i]}
        if i == len(counts) - 1:
            row["direct_ms_unbinned"] = unbinned
        gi.close()
        rows.append(row)
        log(f"bench: lights {n}: GI update median {row['update_ms_median']:.1f} ms, direct pass "
            f"{row['direct_ms'] if row['direct_ms'] is not None else float('nan'):.2f} ms")
    lo, hi = rows[0], rows[-1]
    per_frame = np.asarray(hi["update_ms"][1:] or hi["update_ms"]) / np.maximum(
        np.asarray(lo["update_ms"][1:] or lo["update_ms"]), 1e-9)
    return {"quality": quality, "size": list(size), "rows": rows,
            "update_ratio": hi["update_ms_median"] / lo["update_ms_median"] if lo["update_ms_median"] > 0 else None,
            "update_ratio_per_frame_median": float(np.median(per_frame)),
            "counts": [r["lights"] for r in rows]}
