"""Measure the viewer's display rate (frames shown per second) and the async GI's update rate, side by side.

    DISPLAY=:99 python tools/viewer_rate.py --size 1280x720 --quality low --seconds 30 --scales 1.0 0.5

The camera flies slowly forward (W held) with the panels drawn, in real time (no fixed time step, the worker
never waited for): what a user would see. The first frames (window, teleport init) are not counted.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import clipgi
from clipgi.viewer import Viewer, ViewerOptions


def measure(size, quality, seconds, scale, pipeline="gpu", warmup=5.0):
    v = Viewer(
        clipgi.scenes.village(),
        ViewerOptions(
            width=size[0],
            height=size[1],
            quality=quality,
            async_gi=True,
            render_scale=scale,
            pipeline=pipeline,
        ),
    )
    try:
        v.fly.speed = 1.0
        t_end = time.perf_counter() + warmup
        while time.perf_counter() < t_end or v.gi.stats.frame < 1:
            v.step(1)
        frames0, updates0, t0 = v.frames, v.gi._async.updates, time.perf_counter()
        render_ms, gi_ms = [], []
        while time.perf_counter() - t0 < seconds:
            v.press("w")
            v.step(1)
            render_ms.append(v.frame.ms)
            gi_ms.append(v.gi.stats.update_ms)
        dt = time.perf_counter() - t0
        return {
            "scale": scale,
            "render": v.render_size(),
            "display_fps": (v.frames - frames0) / dt,
            "gi_updates_per_s": (v.gi._async.updates - updates0) / dt,
            "render_ms_median": float(np.median(render_ms)),
            "gi_update_ms_median": float(np.median(gi_ms)),
        }
    finally:
        v.close()


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--size", default="1280x720")
    p.add_argument("--quality", default="low")
    p.add_argument("--seconds", type=float, default=30.0)
    p.add_argument("--scales", type=float, nargs="+", default=[1.0, 0.5])
    p.add_argument("--pipeline", default="gpu", help="gpu (the shader lighting) or numpy")
    a = p.parse_args()
    size = tuple(int(x) for x in a.size.split("x"))
    for s in a.scales:
        r = measure(size, a.quality, a.seconds, s, a.pipeline)
        print(
            f"{a.pipeline} {a.size} {a.quality} render scale {s:g} ({r['render'][0]}x{r['render'][1]}): "
            f"{r['display_fps']:.2f} frames/s shown, GI {r['gi_updates_per_s']:.2f} updates/s; "
            f"frame render {r['render_ms_median']:.0f} ms, GI update {r['gi_update_ms_median']:.0f} ms (medians)",
            flush=True,
        )


if __name__ == "__main__":
    main()
