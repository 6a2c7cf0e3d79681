"""Rooms the fidelity table has not seen (issue 14), against Mitsuba: the numbers in docs/interiors-log.md,
session 9.

- ``sunlit``: a 4 x 2.8 x 5 m room of 15 cm walls with a 1 x 1.4 m window (offset 0.6 m) in full sun, a 0.8 m
  block on its floor;
- ``lamp``: a closed 5 x 2.7 x 4 m room of 10 cm walls lit by a 40 W/sr lamp 0.3 m under its ceiling, with the
  default sun and sky outside (``--outside dark``: none; ``sun`` / ``sky``: only that one), walls ``--wall`` m.

    python tools/unseen_rooms.py [sunlit|lamp ...] [--frames 300] [--outside both|dark|sun|sky] [--wall 0.10]
        [--band]

Prints each room's irradiance error and E / E_ref at the table's kind of points (``compare_scene``, medium, the
presets' clipmaps), per surface for the lamp room; ``--band``: the dark band instead (13 x 13 floor points, the
outer ring 10 cm from the walls, 30 frames, Mitsuba 4,096 spp): band mean / room mean for clipgi and Mitsuba.
"""

from __future__ import annotations

import argparse

import numpy as np

import clipgi
from clipgi.fidelity import compare
from clipgi.fidelity.scenes import FidelityScene
from clipgi.scenes import shapes
from clipgi.scenes.thin_wall_room import thin_wall_room

OUTSIDE = {"both": {}, "dark": dict(sun_irradiance=(0, 0, 0), sky_radiance=(0, 0, 0)),
           "sun": dict(sky_radiance=(0, 0, 0)), "sky": dict(sun_irradiance=(0, 0, 0))}


def sunlit_room() -> clipgi.Scene:
    s = thin_wall_room(0.15, size=(4.0, 2.8, 5.0), window=True, window_size=(1.0, 1.4), window_offset=0.6)
    b = shapes.box((-0.4, 0.15, -0.4), (0.4, 0.95, 0.4))
    s.add_mesh(b.vertices, b.faces, albedo=(0.5, 0.4, 0.3))
    return s


def lamp_room(outside: str = "both", wall: float = 0.10) -> clipgi.Scene:
    s = thin_wall_room(wall, size=(5.0, 2.7, 4.0), **OUTSIDE[outside])
    s.add_point_light((0.0, wall + 2.7 - 0.3, 0.0), (40.0, 40.0, 40.0))
    return s


def per_surface(scene, points, e, ref) -> str:
    lo, hi = np.array(scene.metadata["interior_lo"]), np.array(scene.metadata["interior_hi"])
    face = np.argmin(np.abs(np.c_[points - lo, hi - points]), axis=1)
    names = ["-x wall", "floor", "-z wall", "+x wall", "ceiling", "+z wall"]
    return ", ".join(f"{names[f]} {e[face == f].mean() / ref[face == f].mean():.3f} (n {np.sum(face == f)})"
                     for f in range(6) if np.any(face == f))


def band(name, scene) -> None:
    from clipgi.reference import reference_irradiance

    lo, hi = np.array(scene.metadata["interior_lo"]), np.array(scene.metadata["interior_hi"])
    xs, zs = np.linspace(lo[0] + 0.1, hi[0] - 0.1, 13), np.linspace(lo[2] + 0.1, hi[2] - 0.1, 13)
    x, z = np.meshgrid(xs, zs, indexing="ij")
    pts = np.c_[x.ravel(), np.full(x.size, lo[1] + 1e-3), z.ravel()]
    if name == "sunlit":  # not under the block
        pts = pts[~((np.abs(pts[:, 0]) < 0.45) & (np.abs(pts[:, 2]) < 0.45))]
    ring = np.isin(pts[:, 0], xs[[0, -1]]) | np.isin(pts[:, 2], zs[[0, -1]])
    nrm = np.tile([0.0, 1.0, 0.0], (len(pts), 1))
    ref = reference_irradiance(scene, pts, nrm, spp=4096).mean(1)
    gi = clipgi.GI(scene, "medium")
    for _ in range(30):
        gi.update(scene.camera)
    e = gi.irradiance(pts, nrm).mean(1)
    print(f"{name}: band / mean clipgi {e[ring].mean() / e.mean():.3f}, Mitsuba {ref[ring].mean() / ref.mean():.3f}; "
          f"band / Mitsuba's band {e[ring].mean() / ref[ring].mean():.3f} (interior {e[~ring].mean() / ref[~ring].mean():.3f}); "
          f"worst band point {np.min(e[ring] / ref[ring]):.2f}", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("rooms", nargs="*", default=["sunlit", "lamp"], choices=["sunlit", "lamp"])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--outside", default="both", choices=sorted(OUTSIDE))
    ap.add_argument("--wall", type=float, default=0.10, help="the lamp room's wall thickness (m)")
    ap.add_argument("--band", action="store_true")
    a = ap.parse_args(argv)
    for name in a.rooms:
        build = sunlit_room if name == "sunlit" else (lambda: lamp_room(a.outside, a.wall))
        if a.band:
            band(name, build())
            continue
        r = compare.compare_scene(FidelityScene(name, name, build, frames=a.frames, config={}), methods=("medium",))
        m = r.method("medium")
        extra = f"; {per_surface(build(), r.positions, m.irradiance.mean(1), r.reference.irradiance.mean(1))}" \
            if name == "lamp" else ""
        print(f"{name}: error {m.irradiance_error * 100:.1f} %, E / E_ref {m.irradiance_ratio:.3f}{extra}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
