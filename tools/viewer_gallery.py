"""The README's viewer gallery: screenshots taken by the viewer itself (clipgi.viewer), village, low quality.

    DISPLAY=:99 python tools/viewer_gallery.py docs/images/viewer

Scripted like tests/test_viewer.py (fixed camera step, the async GI waited for), 640x360; before_blow_up is
also the day shot. PNGs are saved
palette-quantized when that keeps them under 200 KB.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from PIL import Image

import clipgi
from clipgi.viewer import Viewer, ViewerOptions

MAX_BYTES = 200_000


def save(v, out: Path, name: str, ui: bool = False):
    tmp = v.screenshot(out / f"{name}.png", ui=ui)
    if tmp.stat().st_size > MAX_BYTES:
        Image.open(tmp).convert("RGB").quantize(256, dither=Image.Dither.NONE).save(tmp, optimize=True)
    print(f"{tmp} {tmp.stat().st_size // 1024} KB", flush=True)


def main(out="docs/images/viewer"):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    scene = clipgi.scenes.village()
    v = Viewer(
        scene,
        ViewerOptions(width=640, height=360, quality="low", render_scale=1.0, fixed_dt=1 / 30, hour=16.5),
    )
    try:
        v.fly.position = np.array([10.0, 3.2, 14.0])
        v.fly.yaw, v.fly.pitch = -35.0, -8.0
        v.step(12, wait_gi=True)
        walls = scene.metadata["houses"][0]["mesh_ids"]["walls"]
        where = v.frame.gbuffer.object_id == walls
        ys, xs = np.nonzero(where)
        v.auto_exposure = False
        save(v, out, "before_blow_up")
        v.click(xs[len(xs) // 2] + 0.5, ys[len(xs) // 2] + 0.5, tool="blow up")
        v.step(10, wait_gi=True)
        save(v, out, "after_blow_up")
        v.auto_exposure = True
        for view, params, name in (
            ("voxels", {"cascade": 0, "channel": "lit"}, "voxels_cascade0_lit"),
            ("voxels", {"cascade": 1, "channel": "alpha"}, "voxels_cascade1_alpha"),
            ("probes", {"cascade": 0, "colour": "irradiance"}, "probes_irradiance"),
            ("probes", {"cascade": 0, "colour": "weight"}, "probes_weight"),
            ("probes", {"cascade": 0, "colour": "queue"}, "probes_queue"),
            ("gbuffer", {"channel": "normal"}, "gbuffer_normal"),
            ("gbuffer", {"channel": "indirect"}, "gbuffer_indirect"),
            ("feedback", {}, "feedback_samples"),
        ):
            v.set_view(view, **params)
            v.step(1, wait_gi=True)
            save(v, out, name)
        v.set_view("cascades")  # from above: the nested irradiance cascades around the camera
        keep = v.fly.position.copy(), v.fly.yaw, v.fly.pitch
        v.fly.position, v.fly.pitch = np.array([24.0, 13.0, 36.0]), -22.0
        v.step(3, wait_gi=True)
        save(v, out, "cascade_borders")
        v.fly.position, v.fly.yaw, v.fly.pitch = keep
        v.set_view("lit")
        v.step(3, wait_gi=True)
        v.set_hour(22.5)
        for p in ((2.0, 2.2, 4.6), (-3.0, 2.2, 4.6), (7.0, 2.0, 1.0)):  # lanterns by house 0
            v.place_light(p)
        v.step(6, wait_gi=True)
        save(v, out, "night")
    finally:
        v.close()
    # the whole window with its panels, at 1280x720 (the frame rendered at half size), real time
    v = Viewer(
        clipgi.scenes.village(),
        ViewerOptions(width=1280, height=720, quality="low", render_scale=0.5, hour=16.5),
    )
    try:
        v.fly.position = np.array([10.0, 3.2, 14.0])
        v.fly.yaw, v.fly.pitch = -35.0, -8.0
        v.fly.speed = 0.5
        while v.gi.stats.frame < 12:
            v.press("d")
            v.step(1)
        save(v, out, "window_with_panels", ui=True)
    finally:
        v.close()


if __name__ == "__main__":
    main(*sys.argv[1:])
