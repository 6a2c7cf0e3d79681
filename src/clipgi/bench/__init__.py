"""``clipgi bench``: the performance figures of the seed, measured on this machine in one run.

    clipgi bench [--quality low medium] [--scene village] [--frames 120] [--json FILE] [--plot FILE]
                 [--readme README.md] [--quick]
    clipgi bench --soak [--frames 10000] [--quality low] [--plot PNG] [--json FILE]   (clipgi.bench.soak)

Sections (``--only`` picks some):

- ``breakdown``: per-frame milliseconds along each scene's scripted fly-through, in the seed's terms --
  movement amortized, scene feedback, irradiance update (their sum: the GI update) -- plus the GI's g-buffer
  rasterization, the lighting pass (``gi.irradiance`` for every pixel of the frame) and the rest of shading
  (raster + direct light + compose), median and 95th percentile over the frames after the first;
- ``rays``: rays per second of clipgi's voxel tracer and of Embree on the same probe rays and threads;
- ``memory``: the seed's "Memory footprint" table;
- ``first_frame``: process start to the first rendered frame with a cold and a warm numba cache;
- ``mitsuba``: a converged clipgi frame vs the time Mitsuba 3 needs to reach the same image error;
- ``paired``: on the village, each quality's GI update with the seed's voxel layout (no bounce at probe hits),
  the default and the other probe tracer (exact hits at low, the voxels at medium), frame by frame in one
  process: median ms and the median per-frame ratio;
- ``frame_pipeline``: on the village at the frame size, the displayed frame (g-buffer + lighting + compose) of
  the NumPy pipeline and the GPU one (config.frame_pipeline), both every frame in one process: median ms, the
  median per-frame ratio, the display rate and the GI update rate side by side, and issue 15's ratio (the best
  GPU variant against the NumPy pipeline before culling, LODs and the lean passes) against its 5x target;
- ``dynamics``: frames until the light follows a wall blown out of / built back into a sunlit room and a sun
  moved from 30 to 60 degrees, and the GI update's cost in the edit frames (clipgi.bench.dynamics);
- ``lights``: the village at night with 10, 100 and 1,000 lights: GI update and direct-light pass per frame, and
  the GI update's ratio 1,000 / 10 (clipgi.bench.lights).
- ``world``: the 64 km² Puget Sound world with 1,000,000 objects: build time and peak memory (a fresh process),
  then its 2 km drive at 70 km/h and its walk at 20 km/h at the first quality: movement pass, GI update and
  g-buffer median and p95, GI memory at the start and end, never-computed probes in view (clipgi.bench.world;
  ``--frames`` caps the frames per path; the default is the whole path).

Qualities are the presets, or ``medium_voxels`` / ``low_exact`` (the preset with the other probe tracer:
``trace="voxels"`` / ``trace="triangles"``).

Before, between and after the sections the bench reads a host gauge (clipgi.bench.gauge: a fixed workload
no clipgi change touches), so a report says how busy the shared machine was while it ran.

Benchmarks are not tests: nothing here asserts a time. ``--quick`` (tests) runs a few tiny frames, skips the
cold-cache compile and shrinks the Mitsuba comparison.
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

from . import measure, report, soak
from .gauge import GAUGE_STEPS, host_gauge_ms
from .scenes import SCENES, available

SECTIONS = ("breakdown", "rays", "memory", "first_frame", "mitsuba", "paired", "frame_pipeline", "dynamics",
            "lights", "world")
# the targets
# --quick: clipmaps small enough that a test runs every section in seconds (the numbers mean nothing)
QUICK_OVERRIDES = {"gbuffer_size": (64, 36), "voxel_resolution": (32, 16, 32), "probe_resolution": (16, 8, 16)}
TARGETS = {"update_ms": {"low": 16.0, "medium": 100.0}, "memory_MB_medium": 31.0, "rays_ratio": 2.0,
           "first_frame_warm_s": 5.0, "mitsuba_ratio": 50.0,
           "frame_pipeline_ratio": 5.0}  # issue 15: the displayed frame vs the NumPy pipeline before


def run_bench(qualities=("low", "medium"), scenes=("village", "zdm2", "living_room"), frames: int = 120,
              size=(640, 360), only=SECTIONS, quick: bool = False, threads: int = 2, render_every: int = 1,
              log=print, world_frames: int | None = None) -> dict:
    """Every section, as one JSON-ready dict."""
    only = tuple(only)
    if quick:
        frames = min(frames, 4)
        size = (64, 36)
    out = {"machine": {"platform": platform.platform(), "python": platform.python_version(),
                       "cpus": _cpus()},
           "settings": {"qualities": list(qualities), "scenes": list(scenes), "frames": frames, "size": list(size),
                        "threads": threads, "quick": quick},
           "targets": TARGETS, "breakdown": [], "rays": [], "memory": {}, "skipped": [], "errors": [],
           "host_gauge_ms": [], "paired": [], "frame_pipeline": []}
    gauge_steps = 2_000 if quick else GAUGE_STEPS

    def gauge():
        """The fixed workload's time now (clipgi.bench.gauge), before, between and after the sections."""
        out["host_gauge_ms"].append(host_gauge_ms(steps=gauge_steps))

    def guarded(what, fn, *a, **kw):
        """A failing section is reported in "errors" and the bench goes on (one failure must not cost the
        rest of a long run)."""
        try:
            return fn(*a, **kw)
        except Exception as e:  # noqa: BLE001
            import traceback

            out["errors"].append({"section": what, "error": f"{type(e).__name__}: {e}",
                                  "traceback": traceback.format_exc()[-3000:]})
            log(f"bench: {what} failed: {type(e).__name__}: {e}")
            return None

    t0 = time.perf_counter()
    gauge()
    needs_gi = any(s in only for s in ("breakdown", "rays", "memory"))
    for name in scenes if needs_gi else ():
        ok, why = available(name)
        if not ok:
            out["skipped"].append(f"scene {name}: {why}")
            log(f"bench: skipping {name}: {why}")
            continue
        for q in qualities:
            log(f"bench: {name} / {q}: {frames} frames at {size[0]}x{size[1]}")
            overrides = dict(QUICK_OVERRIDES) if quick else {}
            got = guarded(f"breakdown {name}/{q}", measure.frame_breakdown, name, q, frames, size, render_every,
                          overrides=overrides)
            if got is None:
                continue
            br, gi = got
            if "breakdown" in only:
                out["breakdown"].append(br)
            if "memory" in only:
                out["memory"].setdefault(name, {})[q] = measure.memory(gi)
            if "rays" in only:
                cam = measure.fly_through(gi.scene, name, frames, *size)[-1]
                r = guarded(f"rays {name}/{q}", measure.rays_per_second, gi, cam, threads=threads,
                            probes=8 if quick else 256, ray_count=64 if quick else 1024, repeats=1 if quick else 3)
                if r is not None:
                    out["rays"].append({"scene": name, "quality": q} | r)
            _close(gi)
            gauge()
    if "first_frame" in only:
        q = "low" if quick else ("medium" if "medium" in qualities else qualities[0])
        log(f"bench: first frame ({'warm only' if quick else 'cold + warm'} numba cache, village, {q})")
        out["first_frame"] = guarded("first_frame", measure.first_frame, "village", q, size, cold=not quick,
                                     overrides=QUICK_OVERRIDES if quick else None)
    if "paired" in only and available("village")[0]:
        for q in (qq for qq in qualities if qq in ("low", "medium", "high")):
            log(f"bench: paired GI updates, village / {q}")
            got = guarded(f"paired {q}", measure.paired_updates, "village", q, min(frames, 4) if quick else frames,
                          size, overrides=dict(QUICK_OVERRIDES) if quick else None)
            if got is not None:
                out["paired"].append(got)
        gauge()
    if "frame_pipeline" in only and available("village")[0]:
        for q in qualities:
            log(f"bench: displayed frame, NumPy vs GPU pipeline, village / {q} at {size[0]}x{size[1]}")
            got = guarded(f"frame_pipeline {q}", measure.paired_frame_pipelines, "village", q,
                          min(frames, 4) if quick else frames, size, overrides=dict(QUICK_OVERRIDES) if quick else None)
            if got is not None:
                out["frame_pipeline"].append(got)
        gauge()
    if "dynamics" in only:
        q = "medium" if "medium" in qualities else qualities[0]
        log(f"bench: dynamics (wall removed and rebuilt, sun 30 -> 60 degrees), {q}")
        from .dynamics import dynamics

        out["dynamics"] = guarded("dynamics", dynamics, q, 3 if quick else 30,
                                  overrides=QUICK_OVERRIDES if quick else None)
    if "lights" in only:
        q = "medium" if "medium" in qualities else qualities[0]
        log(f"bench: a thousand lights (village at night, 10 / 100 / 1,000 lights), {q}")
        from .lights import LIGHT_COUNTS, lights_cost

        out["lights"] = guarded("lights", lights_cost, q, 3 if quick else min(frames, 30), size,
                                counts=(10, 100) if quick else LIGHT_COUNTS,
                                overrides=QUICK_OVERRIDES if quick else None, log=log)
    if "world" in only:
        from .world import world

        q = qualities[0]
        log(f"bench: world (Puget Sound, 8 km x 8 km, 1,000,000 objects), {q}")
        out["world"] = guarded("world", world, q, None if world_frames is None else world_frames, quick=quick,
                               log=log, overrides=QUICK_OVERRIDES if quick else None)
    if "mitsuba" in only:
        q = "medium" if "medium" in qualities else qualities[0]
        log("bench: clipgi vs Mitsuba 3 time to the same image error (Cornell box)")
        kw = {"size": (32, 32), "frames": 3, "reference_spp": 16, "max_spp": 4, "timed_frames": 2,
              "overrides": QUICK_OVERRIDES} if quick else {}
        out["mitsuba"] = guarded("mitsuba", measure.mitsuba_ratio, q, **kw)
    gauge()
    out["wall_s"] = time.perf_counter() - t0
    out["summary"] = report.summary(out)
    return out


def _close(gi):
    close = getattr(gi, "close", None)
    if callable(close):
        close()


def _cpus() -> int:
    import os

    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def add_arguments(p) -> None:
    p.add_argument("--quality", nargs="+", default=["low", "medium"], help="presets (default: low medium)")
    p.add_argument("--scene", nargs="+", default=list(SCENES), choices=list(SCENES),
                   help="fly-through scenes (default: all three)")
    p.add_argument("--frames", type=int, default=None,
                   help=f"frames per fly-through (default 120; with --soak {soak.DEFAULT_FRAMES})")
    p.add_argument("--size", default="640x360", help="frame size of the lighting / shading passes")
    p.add_argument("--only", nargs="+", choices=list(SECTIONS), default=list(SECTIONS), help="sections to run")
    p.add_argument("--world-frames", type=int, default=None,
                   help="world section: frames of each path (default: the whole 2 km drive and 500 m walk)")
    p.add_argument("--threads", type=int, default=2, help="threads for the voxel-vs-Embree rays/s (default 2)")
    p.add_argument("--render-every", type=int, default=1, help="render (lighting + shading) every N-th frame")
    p.add_argument("--json", metavar="FILE", help="write the whole report as JSON")
    p.add_argument("--plot", metavar="FILE", help="write a PNG of frame time along the fly-through")
    p.add_argument("--readme", metavar="FILE", help="rewrite FILE's performance section (and its plot)")
    p.add_argument("--quick", action="store_true", help="a few tiny frames (tests; numbers meaningless)")
    p.add_argument("--from-json", metavar="FILE", help="no run: report (and --readme / --plot) a saved --json")
    p.add_argument("--soak", action="store_true",
                   help="the soak instead: the village fly-through for --frames frames (default "
                        f"{soak.DEFAULT_FRAMES}) at the first --quality (default low) with sun moves, wall edits and "
                        "teleports; NaN/Inf checks, memory growth, frame-time plot (--plot, default "
                        f"{soak.PLOT_PATH})")


def soak_main(args) -> int:
    """``clipgi bench --soak`` (clipgi.bench.soak)."""
    frames = soak.DEFAULT_FRAMES if args.frames is None else int(args.frames)
    quality = "low" if args.quality == ["low", "medium"] else args.quality[0]  # the bench default: low
    if args.from_json:
        res = json.loads(Path(args.from_json).read_text())
        res["summary"] = soak.summary(res)
    else:
        import sys

        res = soak.run_soak(frames, quality, overrides=dict(QUICK_OVERRIDES) if args.quick else None,
                            log_every=0 if sys.stderr.isatty() else 10)
    print(soak.text(res))
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1, default=float))
        print(f"wrote {args.json}")
    plot = args.plot or soak.PLOT_PATH
    soak.plot(res, plot)
    print(f"wrote {plot}")
    return 0


def main(args) -> int:
    if getattr(args, "soak", False):
        return soak_main(args)
    if args.frames is None:
        args.frames = 120
    w, h = (int(v) for v in str(args.size).lower().split("x"))
    if args.from_json:
        res = json.loads(Path(args.from_json).read_text())
        res["summary"] = report.summary(res)
    else:
        res = run_bench(tuple(args.quality), tuple(args.scene), args.frames, (w, h), tuple(args.only), args.quick,
                        args.threads, args.render_every, world_frames=args.world_frames)
    print(report.text(res))
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1, default=float))
        print(f"wrote {args.json}")
    plot = args.plot
    if args.readme and not plot:
        plot = str(Path(args.readme).resolve().parent / report.README_PLOT)
    if plot and res["breakdown"]:
        report.plot(res, plot)
        print(f"wrote {plot}")
    if args.readme:
        report.update_readme(args.readme, res)
        print(f"updated {args.readme}")
    return 0


__all__ = ["SECTIONS", "TARGETS", "add_arguments", "main", "run_bench"]
