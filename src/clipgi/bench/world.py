"""The ``world`` section of ``clipgi bench``: the 64 km² Puget Sound world (clipgi.scenes.puget_sound).

- ``build``: ``puget_sound(instances)`` built in a fresh Python process (so its peak resident memory is the
  build's, not the bench's): seconds to build (the import of clipgi not counted, and said apart) and the
  process's peak resident set (``resource.getrusage``, ru_maxrss), against the issue's 60 s and 4 GB;
- ``drive`` (and ``walk``): the GI at ``quality`` along the scripted path, one frame per camera. Per frame the
  g-buffer is rasterized by the bench (timed apart) and handed to ``gi.update``; the table takes the median and
  95th percentile of the movement pass (the clipmaps' scroll and slab fill through the chunk index), the GI
  update and the g-buffer over the frames after the first (frame 0 is the teleport's full fill), the GI's memory
  (``gi.memory_table()``, bytes) at the start and end, and **never-computed probes in view**: after each
  update, the probes the selection classifies as in view (frustum, depth occlusion, not hidden by the finer
  cascade: clipgi.probes.selection's candidates) and never computed in the GI's own sense -- its initial queue:
  weight WEIGHT_EMPTY, or WEIGHT_COPIED (values only copied from the coarser cascade) in a cell that intersects
  geometry; the longest run of consecutive frames one probe slot spent so (a scrolled-in probe continues its
  slot's run: conservative) and how many slots ran longer than NEVER_COMPUTED_FRAMES. Copied probes in free
  space are the seed's design (they hold the coarser cascade's light and are refined by the slow free queue):
  ``copied_free_*`` reports the same run for them apart, not against the limit.

Benchmarks are not tests: nothing here asserts a time (tests/test_world.py checks the probes over a stretch).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np

from .measure import _stats

NEVER_COMPUTED_FRAMES = 5  # the issue: no probe in view is "never computed" for more than 5 frames
BUILD_TARGET_S = 60.0
BUILD_TARGET_MB = 4096.0
_BUILD_CODE = r"""
import json, resource, sys, time
t = time.perf_counter()
import clipgi
t_import = time.perf_counter() - t
rss_import = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
t = time.perf_counter()
scene = clipgi.scenes.puget_sound(instances=int(sys.argv[1]), seed=int(sys.argv[2]))
build = time.perf_counter() - t
s = scene.summary()
print(json.dumps({"build_s": build, "import_s": t_import, "peak_rss_MB": resource.getrusage(
    resource.RUSAGE_SELF).ru_maxrss / 1024, "rss_after_import_MB": rss_import, "instances": s["set_instances"],
    "objects": sum(scene.metadata["counts"].values()), "instance_sets": s["instance_sets"],
    "set_bytes": sum(x.nbytes for x in scene.instance_sets.values())}))
"""


def build_cost(instances: int = 1_000_000, seed: int = 0, timeout: float = 900.0) -> dict:
    """Build time and peak resident memory of puget_sound(instances) in a fresh process (module docstring)."""
    env = dict(os.environ)
    src = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    out = subprocess.run([sys.executable, "-c", _BUILD_CODE, str(int(instances)), str(int(seed))], env=env,
                         capture_output=True, text=True, timeout=timeout, check=True)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    res["targets"] = {"build_s": BUILD_TARGET_S, "peak_rss_MB": BUILD_TARGET_MB}
    return res


def never_computed_in_view(gi, camera, depth) -> tuple[np.ndarray, np.ndarray]:
    """(C, px, py, pz) bool twice: probes in view (the selection's candidates) never computed (the initial
    queue), and those in view only copied in free space (module docstring)."""
    from ..probes.selection import QUEUE_FREE, QUEUE_INITIAL, _classify
    from ..probes.volume import WEIGHT_COPIED

    queue = _classify(gi.probes, gi.voxels, camera, depth, gi.config, None)[0]
    return queue == QUEUE_INITIAL, (queue == QUEUE_FREE) & (gi.probes.weight == WEIGHT_COPIED)


def drive(quality: str = "low", frames: int | None = None, instances: int = 1_000_000, path: str = "drive",
          seed: int = 0, scene=None, overrides=None, log=None) -> dict:
    """The GI along ``path`` of the Puget Sound world (module docstring). frames: the first ones (None: all)."""
    import clipgi

    if scene is None:
        scene = clipgi.scenes.puget_sound(instances=instances, seed=seed)
    cams = clipgi.scenes.puget_sound_path(path, scene=scene, frames=frames)
    gi = clipgi.GI(scene, quality, **dict(overrides or {}))
    w, h = gi.config.gbuffer_size
    streak = copied = None
    longest, longest_copied, over = 0, 0, np.zeros(0, bool)
    ms = {"movement": [], "update": [], "gbuffer": [], "irradiance_update": [], "feedback": []}
    never_now, mem_start = [], None
    t0 = time.perf_counter()
    for k, cam in enumerate(cams):
        small = cam.with_size(w, h)
        t = time.perf_counter()
        gb = gi.renderer.render_gbuffer(scene, small)
        ms["gbuffer"].append((time.perf_counter() - t) * 1e3)
        st = gi.update(small, gb)
        for p in ("movement", "feedback", "irradiance_update"):
            ms[p].append(st.ms[p])
        ms["update"].append(st.update_ms)
        if k == 0:
            mem_start = gi.memory_table()
        bad, free = never_computed_in_view(gi, small, gb.depth)
        if streak is None:
            streak, copied, over = np.zeros(bad.shape, np.int32), np.zeros(bad.shape, np.int32), np.zeros(bad.shape, bool)
        streak = np.where(bad, streak + 1, 0)
        copied = np.where(free, copied + 1, 0)
        longest = max(longest, int(streak.max()))
        longest_copied = max(longest_copied, int(copied.max()))
        over |= streak > NEVER_COMPUTED_FRAMES
        never_now.append(int(bad.sum()))
        if log is not None and k % 100 == 0:
            log(f"bench: world {path} frame {k}/{len(cams)}: update {st.update_ms:.0f} ms, movement "
                f"{st.ms['movement']:.0f} ms, never computed in view {never_now[-1]}, longest run {longest}")
    mem_end = gi.memory_table()
    gi.close()
    from ..scenes.puget_sound import PATHS

    speed = PATHS[path]["speed_kmh"]
    return {"path": path, "quality": quality, "frames": len(cams), "speed_kmh": speed,
            "metres": float(np.linalg.norm(cams[-1].position[[0, 2]] - cams[0].position[[0, 2]])),
            "instances": sum(len(s) for s in scene.instance_sets.values()),
            "objects": sum(scene.metadata["counts"].values()),
            "ms": {p: _stats(v[1:]) for p, v in ms.items()}, "first_frame_update_ms": ms["update"][0],
            "memory_start": mem_start, "memory_end": mem_end,
            "memory_same": mem_start["total"] == mem_end["total"],
            "never_computed_longest_run": longest, "never_computed_over_limit": int(over.sum()),
            "never_computed_limit": NEVER_COMPUTED_FRAMES, "never_computed_in_view_max": max(never_now),
            "never_computed_in_view_median": float(np.median(never_now)),
            "copied_free_longest_run": longest_copied,
            "wall_s": time.perf_counter() - t0}


def world(quality: str = "low", frames: int | None = None, instances: int = 1_000_000, quick: bool = False,
          log=print, overrides=None) -> dict:
    """The section: build cost, then the drive and the walk (``frames`` each; quick: 10,000 objects, 3 frames)."""
    from ..scenes.puget_sound import heightmap_path

    if not heightmap_path().exists():
        return {"skipped": f"{heightmap_path()} not found (set CLIPGI_SHARED)"}
    if quick:
        instances, frames = 10_000, min(frames or 3, 3)
    log(f"bench: world build, {instances} objects (fresh process)")
    out = {"build": build_cost(instances)}
    import clipgi

    scene = clipgi.scenes.puget_sound(instances=instances)
    for path in ("drive", "walk"):
        log(f"bench: world {path}, {quality}, {'all' if frames is None else frames} frames")
        out[path] = drive(quality, frames, path=path, scene=scene, overrides=overrides, log=log)
    return out
