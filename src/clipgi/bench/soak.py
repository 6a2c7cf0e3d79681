"""``clipgi bench --soak``: a long run of the village fly-through that must stay finite and not leak.

    clipgi bench --soak [--frames 10000] [--quality low] [--plot docs/images/soak_frame_time.png] [--json FILE]

The camera walks the bench's village arc (clipgi.bench.scenes.fly_through) back and forth while the world
changes under it, on fixed schedules (frame numbers, so a run is repeatable):

- the sun moves every SUN_EVERY frames (elevation and azimuth swing, a light change: the voxels are re-lit over
  frames and the probes' weights reset);
- every EDIT_EVERY frames a house's walls are removed (``scene.remove``), and EDIT_GAP frames later the same mesh
  is added back (``scene.add``): re-voxelized, probes around it unsettled;
- every TELEPORT_EVERY frames the camera jumps TELEPORT_DISTANCE metres away (the two-pass teleport init) and
  TELEPORT_STAY frames later jumps back onto the arc.

Every CHECK_EVERY frames (and after the last) the whole GI state is checked (``state_check``): the float buffers
for NaN / Inf, the packed ones for values at their format's ceiling (RGB9E5 turns NaN into 0 and clamps at 65408,
so an overflow shows as saturation, never as NaN), and ``gi.irradiance`` at the camera and a ring of points
around it for NaN / Inf / negatives. The process's resident memory (``/proc/self/statm``) is read at each check;
its growth is measured from the end of the warm-up (WARMUP_FRACTION of the run, and at least past the first
teleport and its return: numba compiles, GL buffers and caches fill first) to the end, and must stay below
MEMORY_GROWTH_LIMIT.

Ctrl-C (SIGINT) ends a run early: the state is checked once more and the frames run so far are reported.

Frame time is ``gi.update`` wall time (g-buffer raster + the GI passes). Nothing here asserts a time; the slow
test (tests/test_soak.py) asserts finiteness and memory growth on a 1,000-frame run.
"""

from __future__ import annotations

import gc
import math
import os
import time
from pathlib import Path

import numpy as np

DEFAULT_FRAMES = 10_000
CHECK_EVERY = 100
SUN_EVERY = 20  # frames between sun steps (each one re-lights the voxels over frames and resets probe weights)
SUN_ELEVATION = (20.0, 60.0)  # degrees, swung through as a sine
SUN_PERIOD = 3_000  # frames per full swing of the sun
EDIT_EVERY = 250  # frames between wall removals
EDIT_GAP = 60  # frames the walls stay away
TELEPORT_EVERY = 500
TELEPORT_STAY = 40
TELEPORT_DISTANCE = 150.0  # metres: beyond any cascade, so the teleport init runs
WARMUP_FRACTION = 0.1  # ... and at least until one teleport there and back is done (its code paths and buffers)
MEMORY_GROWTH_LIMIT = 0.05  # the issue: resident memory grows < 5 % after warm-up
PLOT_PATH = "docs/images/soak_frame_time.png"
RING_POINTS = 32  # irradiance probes of the state check around the camera


def resident_bytes() -> int:
    """Resident set size of this process (Linux /proc/self/statm; 0 where there is none)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def state_check(gi, camera_position=None) -> dict:
    """Counts of bad values in the whole GI state (module docstring): ``nonfinite`` (NaN / Inf in float buffers
    and in gi.irradiance around ``camera_position``), ``negative`` (irradiance below 0), ``saturated`` (packed
    radiance / irradiance at the RGB9E5 ceiling), and ``bad`` their sum."""
    from ..packing import RGB9E5_MAX, decode_rgb9e5_array

    nonfinite = negative = saturated = 0
    v, p = gi.voxels, gi.probes
    for packed in (v.radiance, p.faces):
        dec = decode_rgb9e5_array(packed)  # counted per stored value (voxel, probe face), not per channel
        nonfinite += int(np.count_nonzero(~np.isfinite(dec).all(-1)))
        saturated += int(np.count_nonzero((dec >= RGB9E5_MAX).any(-1)))
    for a in (v.emissive_radiance, gi._sky_map, gi._sky_cube):
        a = np.asarray(a)
        if a.dtype.kind == "f":
            nonfinite += int(np.count_nonzero(~np.isfinite(a)))
    # alpha, weights, nudge codes and albedo are integers: any bit pattern is a valid value
    if camera_position is not None:
        c = np.asarray(camera_position, np.float64)
        k = np.arange(RING_POINTS)
        ring = c + np.stack([3.0 * np.cos(k), 0.5 * np.sin(3 * k), 3.0 * np.sin(k)], axis=1)
        normals = np.stack([np.cos(2 * k), np.sin(k) + 0.1, np.sin(2 * k)], axis=1)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        e = gi.irradiance(ring, normals)
        nonfinite += int(np.count_nonzero(~np.isfinite(e)))
        negative += int(np.count_nonzero(e < 0))
    return {"nonfinite": nonfinite, "negative": negative, "saturated": saturated,
            "bad": nonfinite + negative + saturated}


class _World:
    """The scheduled changes of the soak (module docstring) applied to the village, frame by frame."""

    def __init__(self, scene):
        self.scene = scene
        self.houses = [h["mesh_ids"]["walls"] for h in scene.metadata["houses"] if "walls" in h["mesh_ids"]]
        self.removed = None  # (frame added back, slot, Mesh)
        self.base_sun = scene.sun
        self.events = {"sun": 0, "walls_removed": 0, "walls_rebuilt": 0, "teleports": 0}

    def step(self, k: int) -> None:
        import clipgi

        s = self.scene
        if k % SUN_EVERY == 0 and k:
            lo, hi = SUN_ELEVATION
            elev = lo + (hi - lo) * 0.5 * (1 + math.sin(2 * math.pi * k / SUN_PERIOD))
            az = 30.0 + 90.0 * math.sin(2 * math.pi * k / (2 * SUN_PERIOD))
            s.sun = clipgi.Sun.from_angles(elev, az, self.base_sun.irradiance)
            self.events["sun"] += 1
        if self.removed is not None and k >= self.removed[0]:
            _, slot, mesh = self.removed
            self.houses[slot] = s.add(mesh)  # the same Mesh object back, under a new id
            self.removed = None
            self.events["walls_rebuilt"] += 1
        if k % EDIT_EVERY == 0 and k and self.removed is None and self.houses:
            slot = (k // EDIT_EVERY) % len(self.houses)
            mid = self.houses[slot]
            mesh = s.meshes[mid]
            s.remove(mid)
            self.removed = (k + EDIT_GAP, slot, mesh)
            self.events["walls_removed"] += 1


def soak_cameras(scene, frames: int, width: int, height: int) -> list:
    """The village arc walked back and forth, with the teleports spliced in (module docstring)."""
    import clipgi

    from .scenes import fly_through

    period = 600  # frames of one pass along the arc, then back
    arc = fly_through(scene, "village", period, width, height)
    cams = []
    for k in range(frames):
        i = k % (2 * period)
        cam = arc[i if i < period else 2 * period - 1 - i]
        if k >= TELEPORT_EVERY and k % TELEPORT_EVERY < TELEPORT_STAY:
            side = 1.0 if (k // TELEPORT_EVERY) % 2 else -1.0
            off = np.array([side * TELEPORT_DISTANCE, 0.0, 0.5 * TELEPORT_DISTANCE])
            cam = clipgi.Camera(cam.position + off, cam.target + off, fov_deg=cam.fov_deg, width=width, height=height,
                                near=cam.near, far=cam.far)
        cams.append(cam)
    return cams


def warmup_frame(frames: int, check_every: int = CHECK_EVERY) -> int:
    """The check the memory growth is measured from (module docstring): a multiple of check_every, before the
    last check."""
    want = max(frames * WARMUP_FRACTION, TELEPORT_EVERY + TELEPORT_STAY + 1)
    k = math.ceil(want / check_every) * check_every
    return int(max(check_every, min(k, (frames - 1) // check_every * check_every)))


def run_soak(frames: int = DEFAULT_FRAMES, quality: str = "low", check_every: int = CHECK_EVERY,
             overrides: dict | None = None, log=print, show_progress: bool | None = None,
             log_every: int = 0) -> dict:
    """Run the soak; returns a JSON-ready dict (frames, per-frame ms, checks, memory, events, summary).
    log_every: a progress line every this many checks (0: none; the rich bar shows on a terminal anyway)."""
    from ..progress import progress
    from .measure import make_gi
    from .scenes import load_scene

    frames = int(frames)
    if frames < 1:
        raise ValueError(f"--frames must be >= 1 for the soak, got {frames}")
    if int(check_every) < 1:
        raise ValueError(f"check_every must be >= 1, got {check_every}")
    scene = load_scene("village")
    gi = make_gi(scene, quality, **(overrides or {}))
    w, h = gi.config.gbuffer_size
    cams = soak_cameras(scene, frames, w, h)
    world = _World(scene)
    ms = np.zeros(frames)
    checks = []
    warm_frame = warmup_frame(frames, check_every)
    t_start = time.perf_counter()
    done, interrupted = 0, False
    try:
        try:
            with progress(f"Soak: village / {quality}, {frames} frames", total=frames, enabled=show_progress) as advance:
                for k, cam in enumerate(cams):
                    done = k
                    world.step(k)
                    t = time.perf_counter()
                    st = gi.update(cam)
                    ms[k] = (time.perf_counter() - t) * 1e3
                    if st.teleported and k:
                        world.events["teleports"] += 1
                    if (k + 1) % check_every == 0 or k + 1 == frames:
                        gc.collect()
                        c = state_check(gi, cam.position) | {"frame": k + 1, "rss": resident_bytes(),
                                                             "elapsed_s": time.perf_counter() - t_start}
                        checks.append(c)
                        if c["bad"]:
                            log(f"soak: frame {k + 1}: {c['bad']} bad values in the GI state "
                                f"({c['nonfinite']} NaN/Inf, {c['negative']} negative, {c['saturated']} saturated)")
                        elif log_every and len(checks) % log_every == 0:
                            log(f"soak: frame {k + 1}/{frames}: state finite, resident {c['rss'] / 2**20:.0f} MB, "
                                f"median {np.median(ms[max(0, k - check_every):k + 1]):.0f} ms over the last "
                                f"{check_every} frames, {c['elapsed_s'] / 60:.1f} min")
                    advance()
                    done = k + 1
        except KeyboardInterrupt:  # Ctrl-C: stop early, check the state once more and report the frames run
            interrupted = True
        if interrupted:  # out of the except block: the traceback, and the interrupted frame's temporaries, are gone
            log(f"soak: interrupted after {done} frames")
            if done and (not checks or checks[-1]["frame"] != done):
                gc.collect()
                checks.append(state_check(gi, cams[done - 1].position) | {"frame": done, "rss": resident_bytes(),
                                                                          "elapsed_s": time.perf_counter() - t_start})
    finally:
        gi.close()
    if interrupted:
        frames, ms = done, ms[:done]
        warm_frame = warmup_frame(frames, check_every)
    out = {"frames": frames, "frames_planned": len(cams), "interrupted": interrupted, "quality": quality,
           "check_every": int(check_every), "warmup_frame": warm_frame,
           "ms": ms.tolist(), "checks": checks, "events": world.events, "wall_s": time.perf_counter() - t_start}
    out["summary"] = summary(out)
    return out


def summary(res: dict) -> dict:
    """frames, NaN / Inf count, memory growth after warm-up, median and p95 frame time."""
    ms = np.asarray(res["ms"], float)
    checks = res["checks"]
    warm = [c for c in checks if c["frame"] >= res["warmup_frame"]] or checks[-1:]
    rss0 = warm[0]["rss"] if warm else 0
    rss1 = checks[-1]["rss"] if checks else 0
    peak = max((c["rss"] for c in warm), default=0)
    steady = ms[1:] if len(ms) > 1 else ms
    return {"frames": int(res["frames"]), "checks": len(checks),
            "nonfinite": int(sum(c["nonfinite"] for c in checks)),
            "negative": int(sum(c["negative"] for c in checks)),
            "saturated": int(sum(c["saturated"] for c in checks)),
            "rss_warm_MB": rss0 / 2**20, "rss_end_MB": rss1 / 2**20, "rss_peak_MB": peak / 2**20,
            "memory_growth": (rss1 - rss0) / rss0 if rss0 else float("nan"),
            "memory_growth_peak": (peak - rss0) / rss0 if rss0 else float("nan"),
            "median_ms": float(np.median(steady)), "p95_ms": float(np.percentile(steady, 95)),
            "max_ms": float(steady.max()), "events": dict(res["events"]), "wall_s": float(res.get("wall_s", 0.0))}


def text(res: dict) -> str:
    s = res["summary"]
    ev = s["events"]
    stopped = f" (interrupted, of {res['frames_planned']} planned)" if res.get("interrupted") else ""
    lines = [
        (f"soak: village / {res['quality']}: {s['frames']} frames{stopped} in {s['wall_s'] / 60:.1f} min, "
         f"{s['checks']} state checks (every {res['check_every']} frames)"),
        (f"  events: {ev['sun']} sun moves, {ev['walls_removed']} walls removed / {ev['walls_rebuilt']} rebuilt, "
         f"{ev['teleports']} teleports"),
        f"  NaN/Inf values: {s['nonfinite']}   negative irradiance: {s['negative']}   saturated: {s['saturated']}",
        (f"  resident memory: {s['rss_warm_MB']:.0f} MB after warm-up (frame {res['warmup_frame']}) -> "
         f"{s['rss_end_MB']:.0f} MB at the end: {s['memory_growth'] * 100:+.2f} % "
         f"(peak {s['memory_growth_peak'] * 100:+.2f} %; limit {MEMORY_GROWTH_LIMIT * 100:.0f} %)"),
        (f"  frame time (gi.update): median {s['median_ms']:.1f} ms, p95 {s['p95_ms']:.1f} ms, "
         f"max {s['max_ms']:.0f} ms"),
    ]
    return "\n".join(lines)


def plot(res: dict, path) -> None:
    """Frame time along the run (each frame, and a rolling median) with resident memory on a second axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ms = np.asarray(res["ms"], float)
    x = np.arange(1, len(ms) + 1)
    win = max(1, min(101, len(ms) // 20 * 2 + 1))
    pad = np.pad(ms, win // 2, mode="edge")
    rolling = np.array([np.median(pad[i:i + win]) for i in range(len(ms))])
    fig, ax = plt.subplots(figsize=(7.0, 3.2), dpi=100)
    ax.plot(x, ms, lw=0.4, color="0.7", label="gi.update per frame")
    ax.plot(x, rolling, lw=1.4, color="C0", label=f"rolling median ({win} frames)")
    ax.set_yscale("log")
    ax.set_xlabel("frame")
    ax.set_ylabel("ms")
    ax.grid(alpha=0.3, which="both")
    ax2 = ax.twinx()
    ch = res["checks"]
    ax2.plot([c["frame"] for c in ch], [c["rss"] / 2**20 for c in ch], color="C3", lw=1.2, label="resident MB")
    ax2.axvline(res["warmup_frame"], color="C3", ls=":", lw=0.8)
    ax2.set_ylabel("resident memory, MB", color="C3")
    s = res["summary"]
    ax.set_title(f"clipgi soak, village / {res['quality']}: {s['frames']} frames, {s['nonfinite']} NaN/Inf, "
                 f"memory {s['memory_growth'] * 100:+.1f} % after warm-up", fontsize=9)
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=7, loc="upper right")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


__all__ = ["DEFAULT_FRAMES", "MEMORY_GROWTH_LIMIT", "plot", "resident_bytes", "run_soak", "state_check", "summary",
           "text"]
