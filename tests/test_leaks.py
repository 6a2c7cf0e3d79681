"""No light leaks into closed thin-walled rooms (issue 14, item 5), at ``low`` (50 cm voxels, five times the
wall) and ``medium`` (25 cm): rooms of several sizes, placed off the voxel grid by fractions of a voxel, in
full sun, seen by a camera that starts outside, walks in through a wall and looks around inside.
Leak = worst interior / mean exterior irradiance (clipgi.fidelity.metrics.leak_ratio); the path tracer's is
exactly 0 (no path gets into a closed room).

With the room declared an indoor volume (scene.add_indoor_volume) the leak must stay <= 0.5 %: the sampler
blends only the room's probes inside it, and the feedback lets only the room's own pixels light its walls.
Without a volume they must stay <= 1 % (every room and walk at both presets, in the slow suite)."""

from __future__ import annotations

import numpy as np
import pytest

import clipgi
from clipgi.fidelity.metrics import leak_ratio, luminance
from clipgi.fidelity.scenes import COMPACT_CLIPMAPS

pytestmark = pytest.mark.gl  # GI.update renders its own g-buffer

# the fidelity table's compact clipmaps: at medium 24 x 12 x 24 m of 25 cm voxels, so the walk from 4 m outside
# stays in the finest cascade
SMALL = dict(COMPACT_CLIPMAPS)
AXES = np.array([[0, 1, 0], [0, -1, 0], [1, 0, 0], [-1, 0, 0], [0, 0, 1], [0, 0, -1]], float)
LEAK_MAX = 0.01  # issue 14: <= 1 % at low and medium
LEAK_MAX_INDOOR = 0.005  # ... and <= 0.5 % with an indoor volume declared
ROOMS = [  # (interior size W x H x D, offset in fractions of a 50 cm voxel)
    ((3.0, 2.5, 3.0), (0.0, 0.0, 0.0)),
    ((4.3, 2.7, 5.1), (0.37, 0.21, 0.73)),
    ((6.0, 3.0, 6.0), (0.55, 0.9, 0.12)),
]
# where the walk starts: north of the room (the sun's side, looking at the sunlit wall), or east of it after
# circling from the north-east corner (a side wall in half sun)
PATHS = ("north", "east")


def walk_in(scene, path="north", outside=4, walk=4, around=4, size=(160, 90)):
    """Cameras: ``outside`` frames 4 m outside the room looking at it, ``walk`` frames walking through the wall
    to the room's centre, ``around`` frames turning on the spot inside."""
    m = scene.metadata
    lo, hi = m["interior_lo"], m["interior_hi"]
    c = 0.5 * (lo + hi)
    eye_y = lo[1] + min(1.6, 0.6 * (hi[1] - lo[1]))
    inside = np.array([c[0], eye_y, c[2]])
    w, h = size
    if path == "north":
        starts = [np.array([c[0], eye_y, m["outer_hi"][2] + 4.0])] * outside
    elif path == "east":  # from the north-east corner round to the east wall
        corner = np.array([m["outer_hi"][0] + 4.0, eye_y, m["outer_hi"][2] + 4.0])
        east = np.array([m["outer_hi"][0] + 4.0, eye_y, c[2]])
        starts = [corner + (east - corner) * k / max(outside - 1, 1) for k in range(outside)]
    else:
        raise ValueError(f"path must be one of {PATHS}, got {path!r}")
    cams = [clipgi.Camera(p, inside, width=w, height=h) for p in starts]
    start = starts[-1]
    for k in range(1, walk + 1):
        p = start + (inside - start) * k / walk
        cams.append(clipgi.Camera(p, p + (inside - start) / np.linalg.norm(inside - start) + (0, -0.2, 0),
                                  width=w, height=h))
    for k in range(around):
        a = 2 * np.pi * (k + 1) / around
        cams.append(clipgi.Camera(inside, inside + (np.sin(a), -0.3, -np.cos(a)), width=w, height=h))
    return cams


def room_leak(quality, size, offset_voxels, path="north", indoor=False):
    """(leak ratio, mean exterior luminance) after the walk-in."""
    s = clipgi.scenes.thin_wall_room(wall_thickness=0.10, size=size, offset=np.asarray(offset_voxels) * 0.5)
    m = s.metadata
    if indoor:
        s.add_indoor_volume(m["interior_lo"], m["interior_hi"], name="indoor_room")
    gi = clipgi.GI(s, quality, seed=0, **SMALL)
    for cam in walk_in(s, path):
        gi.update(cam)
    ip, ep = m["interior_points"], m["exterior_points"]
    e_in = np.stack([gi.irradiance(ip, np.tile(n, (len(ip), 1))) for n in AXES])
    e_out = np.stack([gi.irradiance(ep, np.tile(n, (len(ep), 1))) for n in AXES])
    return leak_ratio(e_in, e_out), luminance(e_out).mean()


CASES = [(size, offset, "north") for size, offset in ROOMS] + [(ROOMS[1][0], ROOMS[1][1], "east")]


@pytest.mark.parametrize("quality", ["low", "medium"])
@pytest.mark.parametrize("size,offset,path", CASES)
def test_indoor_rooms_do_not_leak_over_sizes_offsets_and_walks_in(quality, size, offset, path):
    leak, outside = room_leak(quality, size, offset, path, indoor=True)
    print(f"{quality} indoor room {size} offset {offset} voxels, from the {path}: leak {100 * leak:.3f} % "
          f"(exterior mean Y {outside:.2f})")
    assert outside > 1.0  # the sun is out there
    assert leak <= LEAK_MAX_INDOOR


# Without a volume the sheet face keeps them dark (clipgi.packing.encode_albedo: a wall voxel's radiance is its
# sunlit outer face's, seen from outside only, and the feedback blends only samples of that face into it), and the
# sampler gives a hidden probe no weight at all while another probe is visible (clipgi.probes.sampling).
# Measured on the north walk, rooms in ROOMS' order: low 0.000 / 0.000 / 0.000 %, medium 0.000 / 0.000 / 0.000 %;
# before the sheet face 153 / 7.1 / 13.7 % and 106 / 0.1 / 82 %; with the sheet face but hidden probes floored at
# 1e-3 of their weight, 0.033 / 7.1 / 0.30 % and 0.004 / 0.09 / 0.045 % (the second room's corner 30 cm from three
# walls at low: its one visible probe had a trilinear weight of 0.01, the seven outside ones 0.99;
# docs/interiors-log.md).
@pytest.mark.slow
@pytest.mark.parametrize("quality", ["low", "medium"])
@pytest.mark.parametrize("size,offset,path", CASES)
def test_closed_rooms_do_not_leak_without_a_volume(quality, size, offset, path):
    leak, _ = room_leak(quality, size, offset, path)
    print(f"{quality} room {size} offset {offset} voxels, from the {path}: leak {100 * leak:.3f} %")
    assert leak <= LEAK_MAX


def test_a_closed_room_walked_into_does_not_leak_without_a_volume():
    """The fast suite's share of the above: the first room at medium, no volume declared."""
    size, offset = ROOMS[0]
    leak, outside = room_leak("medium", size, offset)
    print(f"medium room {size}, no volume: leak {100 * leak:.3f} % (exterior mean Y {outside:.2f})")
    assert outside > 1.0 and leak <= LEAK_MAX
