"""Issue 14's acceptance line: "A 30 cm window in a 15 cm wall at `low` (50 cm voxels) lets light in with a
window volume, and stays closed without one" (seed: "Interiors: over-darkening ... small windows can
collapse", so "holes/windows volumes, which won't be filled with voxels ever").

The room: 4 x 3 x 4 m inside, 15 cm walls, in full sun (100 W/m^2, elevation 45 deg) shining at the north
wall; the 30 x 30 cm hole sits inside one 50 cm voxel column (x 0.1-0.4, y 1.1-1.4 m), so without a volume
the wall voxel that holds it is opaque: the voxelizer's coverage counts the wall faces around the hole,
0.16 / 0.25 of the cross-section each, two faces: alpha 1. The volume spans the hole and 15 cm either side
of the wall, which takes in that voxel's centre (0.25, 1.25, 2.25).

The camera stands inside looking away from the window; a second run looks at the window wall, whose pixels
around the hole lie in the emptied voxel: the g-buffer feedback drops them (clipgi.voxels.feedback), so the
voxel stays empty (before it did, it was back at alpha 251 within 20 frames).

gi.irradiance excludes the direct sun: light inside is the sky through the opening and the sun patch's bounce.
"""

from __future__ import annotations

import numpy as np
import pytest

import clipgi
from clipgi.scenes import thin_wall_room

WALL = 0.15  # m
HOLE = 0.30  # m, square
FRAMES = 16
UP = (0.0, 1.0, 0.0)


def window_room(with_volume: bool):
    s = thin_wall_room(wall_thickness=WALL, size=(4.0, 3.0, 4.0), window=True, window_size=(HOLE, HOLE),
                       window_sill=0.95, window_offset=0.25, resolution=(160, 90), window_volume=False)
    lo, hi = s.metadata["window"]
    if with_volume:
        s.add_window_volume(lo - [0, 0, WALL], hi + [0, 0, WALL])
    return s


def floor_points(scene, margin=0.75, n=6):
    """An n x n grid on the interior floor, ``margin`` m from the walls, 1 cm above it."""
    lo, hi = scene.metadata["interior_lo"], scene.metadata["interior_hi"]
    xs, zs = np.linspace(lo[0] + margin, hi[0] - margin, n), np.linspace(lo[2] + margin, hi[2] - margin, n)
    return np.array([[x, lo[1] + 0.01, z] for x in xs for z in zs])


def sky_through_hole(scene, points, n=41):
    """Irradiance (W/m^2, mean over RGB) on upward floor ``points`` from the uniform sky seen through the hole's
    outer face (the reveal's narrower view is ignored, the sun's bounce left out): the small-aperture integral

        E = L  sum_dA  cos(theta_hole) cos(theta_floor) / d^2  dA
    """
    lo, hi = scene.metadata["window"]
    L = float(np.mean(scene.sky.radiance))
    xs, ys = np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n)
    dA = (hi[0] - lo[0]) * (hi[1] - lo[1]) / n**2
    X, Y = np.meshgrid(xs, ys)
    out = []
    for p in points:
        q = np.stack([X, Y, np.full_like(X, hi[2])], -1) - p
        d2 = (q**2).sum(-1)
        out.append(L * np.sum(q[..., 2] * q[..., 1] / d2**2) * dA)
    return float(np.mean(out))


LOOK_AWAY = clipgi.Camera((0.0, 1.6, 1.6), (0.0, 0.3, -1.5), fov_deg=70.0, width=160, height=90)
LOOK_AT_WINDOW = clipgi.Camera((0.0, 1.6, -1.0), (0.2, 1.25, 2.0), fov_deg=70.0, width=160, height=90)


def run(with_volume: bool, cam=LOOK_AWAY, **overrides):
    s = window_room(with_volume)
    gi = clipgi.GI(s, "low", **overrides)
    assert gi.config.voxel_cell_size == 0.5
    for _ in range(FRAMES):
        gi.update(cam)
    y_floor = s.metadata["interior_lo"][1]
    # the floor around where the sun through the opening lands (45 deg down from the hole, toward -x -z)
    patch = np.array([[x, y_floor + 0.01, z] for x in (-0.3, -0.1, 0.1) for z in (0.8, 1.0, 1.2)])
    floor = floor_points(s)
    ext = s.metadata["exterior_points"]
    e = {name: float(gi.irradiance(p, np.tile(UP, (len(p), 1))).mean())
         for name, p in (("patch", patch), ("floor", floor), ("exterior", ext))}
    e["patch_sky_estimate"] = sky_through_hole(s, patch)
    v = gi.voxels
    q = np.mod([0, 2, 4], v.resolution)  # world cell (0, 2, 4) at 0.5 m: the voxel holding the hole
    e["window_alpha"] = int(v.alpha[0, q[0], q[1], q[2]])
    return e


@pytest.fixture(scope="module")
def measured():
    return {False: run(False), True: run(True)}


def test_small_window_lets_light_in_only_with_a_window_volume(measured):
    off, on = measured[False], measured[True]
    print(f"\nwithout volume: {off}\nwith volume:    {on}")
    assert off["window_alpha"] == 255 and on["window_alpha"] == 0  # collapsed / kept open in the voxels
    # closed: a closed room's floor gets a small fraction of what the open ground gets
    assert off["floor"] < 0.005 * off["exterior"]
    # open: the floor near the sun patch gets about what the sky through the real hole gives it (the voxels'
    # opening is 50 cm, the probes 90 cm apart) and many times the closed room's; the whole floor several times
    assert on["patch"] >= 0.4 * on["patch_sky_estimate"] and off["patch"] < 0.1 * off["patch_sky_estimate"]
    assert on["patch"] >= 5.0 * off["patch"]
    assert on["floor"] >= 3.0 * off["floor"]
    # the outdoors is the same either way (the volume only touches the wall)
    assert on["exterior"] == pytest.approx(off["exterior"], rel=0.02)


def test_the_feedback_never_fills_a_window_the_camera_looks_at():
    on = run(True, LOOK_AT_WINDOW)
    print(f"\nlooking at the window: {on}")
    assert on["window_alpha"] == 0
    assert on["patch"] >= 0.4 * on["patch_sky_estimate"]


def test_exact_hits_see_through_the_window_the_voxels_close():
    """trace="triangles" (seed: "Using HW RT caps"): the probe rays hit the real wall, hole and all, so the sky
    comes in through the 30 cm hole at low with no window volume, while the voxels keep it closed."""
    exact = run(False, trace="triangles")
    print(f"\nexact hits, no volume: {exact}")
    assert exact["window_alpha"] == 255  # the voxels still close it
    assert exact["patch"] >= 0.4 * exact["patch_sky_estimate"]
    assert exact["floor"] < 0.01 * exact["exterior"]  # the room is still dark but for the hole's light


def test_trace_mode_is_validated():
    s = window_room(False)
    with pytest.raises(ValueError, match="voxels.*triangles"):
        clipgi.GI(s, "low", trace="embree")
    with pytest.raises(ValueError, match="bounce_at_hit"):
        clipgi.GI(s, "low", trace="triangles", bounce_at_hit=False)


def test_window_offset_moves_the_hole_and_is_validated():
    s = window_room(False)
    lo, hi = s.metadata["window"]
    np.testing.assert_allclose(lo, [0.1, 1.1, 2.0])
    np.testing.assert_allclose(hi, [0.4, 1.4, 2.15])
    with pytest.raises(ValueError, match="does not fit"):
        thin_wall_room(size=(4.0, 3.0, 4.0), window=True, window_size=(1.0, 1.0), window_offset=1.5)
