"""Per-frame cost of the GI, in the terms of the seed's "Performance breakdown" slide, at low / medium / high.

    python benchmarks/bench_frame.py [--frames 40] [--quality low medium high] [--size 640x360]

Scene: the built-in village, camera on a scripted fly-through (walking pace, 1.5 m/s at 30 fps, so the
clipmaps scroll). Reported per preset, median and 95th percentile over the frames after the first (the
first frame is the teleport init, reported apart):
  movement amortized  scrolling + filling new voxel slabs + new probes (seed: ~0.1 ms on Xbox One)
  scene feedback      relighting random g-buffer pixels into the voxels (seed: ~0.02 ms)
  irradiance update   probe selection + ray casting (seed: 1.2 ms)
  lighting            irradiance for every pixel of a frame (seed: 0.3 ms at Full HD)
plus probe rays traced per second by the irradiance update. Benchmarks are not tests: nothing asserts.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import clipgi

FPS = 30.0
WALK_SPEED = 1.5  # m/s


def fly_through(scene, frames: int, width: int, height: int):
    """Cameras along a slow arc through the village at eye height above the terrain."""
    hm = next(iter(scene.heightmaps.values()))
    for i in range(frames):
        t = i / FPS
        angle = WALK_SPEED * t / 25.0
        x, z = 25.0 * math.sin(angle), 25.0 * math.cos(angle) - 5.0
        y = float(hm.height_at(x, z)) + 1.7
        yield clipgi.Camera((x, y, z), (0.0, y - 0.5, -5.0), fov_deg=60, width=width, height=height)


def run(quality: str, frames: int, size: tuple[int, int]) -> dict:
    scene = clipgi.scenes.village()
    gi = clipgi.GI(scene, quality)
    rows, first = [], None
    for k, cam in enumerate(fly_through(scene, frames, *size)):
        st = gi.update(cam)
        gb = gi.renderer.last_gbuffer
        t = time.perf_counter()
        mask = gb.mask
        gi.irradiance(gb.position[mask], gb.normal[mask])  # the per-pixel lighting cost, at g-buffer size
        lighting = (time.perf_counter() - t) * 1e3 * (size[0] * size[1]) / max(mask.size, 1)
        row = dict(st.ms, lighting=lighting, rays=st.rays)
        if k == 0:
            first = row
        else:
            rows.append(row)
    out = {"quality": quality, "first_frame": first, "memory_bytes": gi.memory_bytes()}
    for key in ("movement", "feedback", "irradiance_update", "lighting", "gbuffer"):
        v = np.array([r[key] for r in rows])
        out[key] = (float(np.median(v)), float(np.percentile(v, 95)))
    rays = np.array([r["rays"] for r in rows], float)
    upd = np.array([r["irradiance_update"] for r in rows]) / 1e3
    out["rays_per_frame"] = float(np.median(rays))
    out["rays_per_second"] = float(rays.sum() / max(upd.sum(), 1e-9))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--quality", nargs="+", default=["low", "medium", "high"])
    ap.add_argument("--size", default="640x360", help="frame size for the lighting cost")
    a = ap.parse_args()
    size = tuple(int(v) for v in a.size.split("x"))
    results = [run(q, a.frames, size) for q in a.quality]
    print(f"\nclipgi per-frame cost, village fly-through, {a.frames} frames, lighting at {a.size} "
          f"(median / 95th percentile, ms; 2-core CPU)")
    head = f"{'pass':<22}" + "".join(f"{r['quality']:>22}" for r in results)
    print(head)
    print("-" * len(head))
    names = {"movement": "movement amortized", "feedback": "scene feedback", "irradiance_update": "irradiance update",
             "lighting": "lighting", "gbuffer": "(g-buffer raster)"}
    for key, label in names.items():
        print(f"{label:<22}" + "".join(f"{r[key][0]:>13.1f} / {r[key][1]:>6.1f}" for r in results))
    print(f"{'GI update total':<22}" + "".join(
        f"{r['movement'][0] + r['feedback'][0] + r['irradiance_update'][0]:>22.1f}" for r in results))
    print(f"{'probe rays / frame':<22}" + "".join(f"{r['rays_per_frame']:>22,.0f}" for r in results))
    print(f"{'probe rays / second':<22}" + "".join(f"{r['rays_per_second'] / 1e6:>19.2f} M" for r in results))
    print(f"{'first frame (teleport)':<22}" + "".join(
        f"{sum(r['first_frame'][k] for k in ('movement', 'feedback', 'irradiance_update')) / 1e3:>20.1f} s"
        for r in results))
    print(f"{'GI memory':<22}" + "".join(f"{r['memory_bytes'] / 2**20:>18.2f} MiB" for r in results))


if __name__ == "__main__":
    main()
