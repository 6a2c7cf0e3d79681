"""Regenerate docs/images/cornell_gi_vs_mitsuba.png: clipgi GI on the built-in Cornell box (2.5 cm voxels,
5 cm probes, 60 frames at medium) next to Mitsuba 3 (256 spp, diffuse-only), same exposure.

    python tools/cornell_image.py [OUT.png]
"""

from __future__ import annotations

import sys

import numpy as np

import clipgi
from clipgi.reference import reference_image
from clipgi.render.image_io import write_image

SIZE = 256
FRAMES = 60


def main(out: str = "docs/images/cornell_gi_vs_mitsuba.png") -> None:
    scene = clipgi.scenes.cornell_box()
    cam = scene.camera.with_size(SIZE, SIZE)
    gi = clipgi.GI(scene, "medium", voxel_cell_size=0.025, probe_cell_size=0.05, probe_ray_rotation=True)
    for _ in range(FRAMES):
        gi.update(scene.camera)
    ours = gi.render(cam)
    ref = reference_image(scene, cam, spp=256)
    write_image(out, np.concatenate([ours, ref], axis=1))
    lum = np.array([0.2126, 0.7152, 0.0722])
    print(f"wrote {out}: mean luminance clipgi / Mitsuba = {float((ours @ lum).mean() / (ref @ lum).mean()):.3f}")


if __name__ == "__main__":
    main(*sys.argv[1:])
