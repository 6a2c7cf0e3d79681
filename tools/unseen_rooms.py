"""Rooms the fidelity table has not seen (issue 14), against Mitsuba: the numbers in docs/interiors-log.md,
session 9.

- ``sunlit``: a 4 x 2.8 x 5 m room of 15 cm walls with a 1 x 1.4 m window (offset 0.6 m) in full sun, a 0.8 m
  block on its floor;
- ``lamp``: a closed 5 x 2.7 x 4 m room of 10 cm walls lit by a 40 W/sr lamp 0.3 m under its ceiling, with the
  default sun and sky outside (``--outside dark``: none; ``sun`` / ``sky``: only that one), walls ``--wall`` m.

    python tools/unseen_rooms.py [sunlit|lamp ...] [--frames 300] [--outside both|dark|sun|sky] [--wall 0.10]
        [--offset X Y Z] [--spp N] [--band | --sun-flux]

Prints each room's irradiance error and E / E_ref at the table's kind of points (``compare_scene``, medium, the
presets' clipmaps), per surface for the lamp room; ``--band``: the dark band instead (13 x 13 floor points, the
outer ring 10 cm from the walls, 30 frames, Mitsuba 4,096 spp): band mean / room mean for clipgi and Mitsuba.
``--offset``: the room moved by (X, Y, Z) m, off the voxel grid (docs/interiors-log.md, sessions 10-11: a window
room moved by (0.13, 0, 0.41) read 1.19x Mitsuba). ``--sun-flux``: no Mitsuba; the sun flux that the voxels of the
finest cascade hold on the room's inner surfaces (sum of V cos(n, sun) h^2 over sun_visibility's rows of the voxels
whose centre lies within half a voxel of the room's inside) against the real triangles' lit area inside the room
(sum of A cos over ~1 cm^2 samples with a shadow ray each), per face direction; the window's reveals are left out.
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


def sunlit_room(offset=(0.0, 0.0, 0.0)) -> clipgi.Scene:
    off = np.asarray(offset, float)
    s = thin_wall_room(0.15, size=(4.0, 2.8, 5.0), window=True, window_size=(1.0, 1.4), window_offset=0.6,
                       offset=tuple(off))
    b = shapes.box(np.array([-0.4, 0.15, -0.4]) + off, np.array([0.4, 0.95, 0.4]) + off)
    s.add_mesh(b.vertices, b.faces, albedo=(0.5, 0.4, 0.3))
    return s


def lamp_room(outside: str = "both", wall: float = 0.10, offset=(0.0, 0.0, 0.0)) -> clipgi.Scene:
    off = np.asarray(offset, float)
    s = thin_wall_room(wall, size=(5.0, 2.7, 4.0), offset=tuple(off), **OUTSIDE[outside])
    s.add_point_light(tuple(np.array([0.0, wall + 2.7 - 0.3, 0.0]) + off), (40.0, 40.0, 40.0))
    return s


FACES = ("+x", "-x", "+y", "-y", "+z", "-z")


def _face_class(n) -> np.ndarray:
    """0..5 (FACES) of each row's largest axis and its sign."""
    a = np.argmax(np.abs(n), axis=1)
    return a * 2 + (n[np.arange(len(n)), a] < 0)


def sun_flux(scene) -> None:
    """Print the finest voxel cascade's sun flux on the room's inner surfaces against the real triangles'
    (module docstring, ``--sun-flux``)."""
    from clipgi.voxels import lighting
    from clipgi.voxels.fill import scene_geometry

    rows = []
    visibility = lighting.sun_visibility

    def recording(io, args, h, *rest):  # the exact sun rows of every lit box, after sun_visibility filled in V
        visibility(io, args, h, *rest)
        r = np.flatnonzero(io[:, 3] > 0.0)
        rows.append((h, io[r, :3].copy(), io[r, 4:7].copy(), io[r, 3].copy()))

    lighting.sun_visibility = recording
    try:
        gi = clipgi.GI(scene, "medium")
        gi.update(scene.camera)
    finally:
        lighting.sun_visibility = visibility
    sun = np.asarray(scene.sun.direction, float)
    sun /= np.linalg.norm(sun)
    lo, hi = np.array(scene.metadata["interior_lo"]), np.array(scene.metadata["interior_hi"])
    box = lo - 1e-3, hi + 1e-3  # the room's inner surfaces (not its window's reveals, nor the walls' outer faces)
    h0 = min(r[0] for r in rows)
    start = np.concatenate([r[1] for r in rows if r[0] == h0])
    n = np.concatenate([r[2] for r in rows if r[0] == h0])
    v = np.concatenate([r[3] for r in rows if r[0] == h0])
    # a voxel lit more than once (the teleport's fill, then a relight of its box) counts once: its last row
    key = np.round(np.c_[start, n] * 1e4).astype(np.int64)
    _, last = np.unique(key[::-1], axis=0, return_index=True)
    last = len(key) - 1 - last
    start, n, v = start[last], n[last], v[last]
    tris = scene_geometry(scene, gi.config).gather(lo - 1.0, hi + 1.0, include_heightmaps=False).vertices
    cross = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    area = 0.5 * np.linalg.norm(cross, axis=1)
    rng = np.random.default_rng(0)
    pts, nrm, w = [], [], []
    for i in np.flatnonzero(area > 1e-9):
        k = int(min(max(4, area[i] / 1e-4), 200_000))  # ~1 cm^2 a sample
        r1, r2 = np.sqrt(rng.random(k)), rng.random(k)
        p = tris[i, 0] * (1 - r1)[:, None] + tris[i, 1] * (r1 * (1 - r2))[:, None] + tris[i, 2] * (r1 * r2)[:, None]
        pts.append(p), nrm.append(np.repeat(cross[i][None] / (2 * area[i]), k, 0)), w.append(np.full(k, area[i] / k))
    p, pn, pw = np.concatenate(pts), np.concatenate(nrm), np.concatenate(w)
    cos = pn @ sun
    keep = np.all((p > box[0]) & (p < box[1]), axis=1) & (cos > 0.0)
    p, pn, pw, cos = p[keep], pn[keep], pw[keep], cos[keep]
    lit = ~gi._triangle_occluder().occluded(p + pn * 1e-3, np.broadcast_to(sun, p.shape).astype(np.float32),
                                              np.full(len(p), 1e5, np.float32))
    vcos = n @ sun
    # the voxel of each row: its start is the centre + n (h / 2 max|n_i| + a bias under h / 2)
    centre = (np.floor((start - n * (0.5 * h0 / np.max(np.abs(n), axis=1))[:, None]) / h0) + 0.5) * h0
    inside = np.all((centre > lo - 0.5 * h0 + 1e-6) & (centre < hi + 0.5 * h0 - 1e-6), axis=1) & (vcos > 0.0)
    cp, cv = _face_class(pn), _face_class(n)
    total_true = total_vox = 0.0
    for f, name in enumerate(FACES):
        true = float(np.sum((pw * cos * lit)[cp == f]))
        sel = inside & (cv == f)
        vox = float(np.sum(v[sel] * vcos[sel])) * h0 * h0
        total_true, total_vox = total_true + true, total_vox + vox
        if true > 0.0 or vox > 0.0:
            print(f"  {name}: the real surfaces' lit A cos {true:.3f} m^2, the voxels' {vox:.3f} m^2 "
                  f"({sel.sum()} voxel faces)")
    print(f"sun flux on the room's inner surfaces: voxels / real {total_vox / max(total_true, 1e-12):.3f} "
          f"({total_vox:.3f} / {total_true:.3f} m^2, {h0:g} m voxels)", flush=True)
    gi.close()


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
    # no choices=: Python 3.11's argparse checks a positional nargs="*" list (its default, or none given) against
    # them as one value and refuses it
    ap.add_argument("rooms", nargs="*", metavar="{sunlit,lamp}", help="the rooms (default: both)")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--outside", default="both", choices=sorted(OUTSIDE))
    ap.add_argument("--wall", type=float, default=0.10, help="the lamp room's wall thickness (m)")
    ap.add_argument("--offset", type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar=("X", "Y", "Z"),
                    help="move the room off the voxel grid by this much (m)")
    ap.add_argument("--spp", type=int, default=None, help="Mitsuba's samples per point (default: the table's)")
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--band", action="store_true")
    mode.add_argument("--sun-flux", action="store_true")
    a = ap.parse_args(argv)
    for name in a.rooms:
        if name not in ("sunlit", "lamp"):
            ap.error(f"unknown room {name!r}: choose from sunlit, lamp")
    for name in a.rooms or ["sunlit", "lamp"]:
        build = (lambda: sunlit_room(a.offset)) if name == "sunlit" else (lambda: lamp_room(a.outside, a.wall,
                                                                                           a.offset))
        if a.band:
            band(name, build())
            continue
        if a.sun_flux:
            sun_flux(build())
            continue
        spp = {} if a.spp is None else {"irradiance_spp": a.spp}
        r = compare.compare_scene(FidelityScene(name, name, build, frames=a.frames, config={}, **spp),
                                  methods=("medium",))
        m = r.method("medium")
        extra = f"; {per_surface(build(), r.positions, m.irradiance.mean(1), r.reference.irradiance.mean(1))}" \
            if name == "lamp" else ""
        print(f"{name}: error {m.irradiance_error * 100:.1f} %, E / E_ref {m.irradiance_ratio:.3f}{extra}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
