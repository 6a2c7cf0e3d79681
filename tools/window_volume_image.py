"""Regenerate docs/images/window_volume_on.png / _off.png: a 30 cm window in a 15 cm wall at `low` (50 cm
voxels), with and without a window volume over it (tests/test_window_gi.py's room), seen from inside.

Both images are rendered from a camera inside looking at the window wall, at one exposure (the "on" image's
auto exposure), after FRAMES GI updates from a camera looking away from the window: the g-buffer feedback does
not yet drop samples inside window volumes, and would blend the wall around the hole back into the emptied
voxel. The direct sun (the rasterizer's shadow maps see the real hole) is in both; the difference is the
indirect light, sky and bounce, that the voxels let in.

    python tools/window_volume_image.py [OUT_DIR]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import clipgi
from clipgi.render.image_io import write_image
from clipgi.render.tonemap import auto_exposure
from clipgi.scenes import thin_wall_room

WALL = 0.15  # m
HOLE = 0.30  # m
FRAMES = 20
SIZE = (480, 270)
VIEW = clipgi.Camera((-1.4, 1.5, -1.7), (0.1, 0.9, 2.0), fov_deg=70.0, width=SIZE[0], height=SIZE[1], near=0.02)
UPDATE_VIEW = clipgi.Camera((0.0, 1.6, 1.6), (0.0, 0.3, -1.5), fov_deg=70.0, width=160, height=90, near=0.02)


def render(with_volume: bool) -> tuple[np.ndarray, float]:
    scene = thin_wall_room(wall_thickness=WALL, size=(4.0, 3.0, 4.0), window=True, window_size=(HOLE, HOLE),
                           window_sill=0.95, window_offset=0.25, window_volume=False)
    lo, hi = scene.metadata["window"]
    if with_volume:
        scene.add_window_volume(lo - [0, 0, WALL], hi + [0, 0, WALL])
    gi = clipgi.GI(scene, "low")
    for _ in range(FRAMES):
        gi.update(UPDATE_VIEW)
    image = gi.render(VIEW)
    lo_f, hi_f = scene.metadata["interior_lo"], scene.metadata["interior_hi"]
    xs, zs = np.linspace(lo_f[0] + 0.75, hi_f[0] - 0.75, 6), np.linspace(lo_f[2] + 0.75, hi_f[2] - 0.75, 6)
    floor = np.array([[x, lo_f[1] + 0.01, z] for x in xs for z in zs])
    e = float(gi.irradiance(floor, np.tile([0.0, 1.0, 0.0], (len(floor), 1))).mean())
    return image, e


def main(out_dir: str = "docs/images") -> None:
    out = Path(out_dir)
    on, e_on = render(True)
    off, e_off = render(False)
    exposure = auto_exposure(on)
    write_image(out / "window_volume_on.png", on, exposure=exposure)
    write_image(out / "window_volume_off.png", off, exposure=exposure)
    lum = np.array([0.2126, 0.7152, 0.0722])
    print(f"wrote {out}/window_volume_on.png, _off.png (exposure {exposure:+.2f} stops): mean image luminance "
          f"on {float((on @ lum).mean()):.4f} / off {float((off @ lum).mean()):.4f}; floor irradiance "
          f"(indirect) on {e_on:.4f} / off {e_off:.4f} W/m^2")


if __name__ == "__main__":
    main(*sys.argv[1:])
