"""Render frames of the Puget Sound drive to PNG (clipgi.scenes.puget_sound; issue 16, item 6).

    python tools/world_frame.py OUT.png [--instances 1000000] [--frame 0] [--gi-frames 0] [--quality low]
                                [--size 960 540]

--gi-frames N: run N GI frames along the drive up to --frame first and render with the GI's irradiance;
0: the renderer's ambient fallback. Prints what it drew (triangles, draws, chunk records streamed).
"""

from __future__ import annotations

import argparse
import time

import clipgi
from clipgi.render.image_io import write_image


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--instances", type=int, default=1_000_000)
    ap.add_argument("--frame", type=int, default=0)
    ap.add_argument("--gi-frames", type=int, default=0)
    ap.add_argument("--quality", default="low")
    ap.add_argument("--size", type=int, nargs=2, default=(960, 540))
    a = ap.parse_args(argv)
    t = time.perf_counter()
    scene = clipgi.scenes.puget_sound(instances=a.instances)
    print(f"built in {time.perf_counter() - t:.1f} s: {scene}")
    path = clipgi.scenes.puget_sound_path("drive", scene=scene)
    cam = path[a.frame].with_size(*a.size)
    r = clipgi.Renderer()
    if a.gi_frames > 0:
        gi = clipgi.GI(scene, a.quality, renderer=r)
        for k in range(max(0, a.frame - a.gi_frames + 1), a.frame + 1):
            gi.update(path[k])
        t = time.perf_counter()
        image = gi.render(cam)
    else:
        t = time.perf_counter()
        image = r.render(scene, cam)
    ds = r.last_drawset
    streamed = sum(b.chunks.records_written for b in r.gpu_scene(scene).batches.values() if b.chunks is not None)
    print(f"rendered in {time.perf_counter() - t:.2f} s: {ds.triangles} triangles, {ds.draws} draws, "
          f"{streamed} instance records streamed")
    write_image(a.out, image)


if __name__ == "__main__":
    main()
