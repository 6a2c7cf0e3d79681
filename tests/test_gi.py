"""The GI system end to end (GI core acceptance): analytic open-sky cases, a closed thin-walled room in full
sun, multiple bounces from the feedback loop, scene edits, memory, and input checking."""

from __future__ import annotations

import math

import numpy as np
import pytest

import clipgi
from clipgi.fidelity.scenes import COMPACT_CLIPMAPS
from clipgi.scenes import open_ground
from clipgi.scenes.shapes import box

pytestmark = pytest.mark.gl  # GI.update renders its own g-buffer

# Small clipmaps keep these tests fast; the physics does not depend on the resolution.
SMALL = dict(voxel_resolution=(64, 32, 64), probe_resolution=(32, 16, 32))
AXES = np.array([[0, 1, 0], [0, -1, 0], [1, 0, 0], [-1, 0, 0], [0, 0, 1], [0, 0, -1]], float)


def converge(gi, camera, frames):
    for _ in range(frames):
        gi.update(camera)
    return gi


GROUND_CAM = clipgi.Camera((0, 1.7, 0), (5, 0.5, 5))
GROUND_POINTS = np.array([[x, y, z] for x in (1, 3, 5) for z in (2, 4) for y in (1.0, 2.0)])


def test_open_sky_ground_uniform_sky():
    """Uniform sky L, no sun, ground albedo rho: E_up = pi L (2 %), E_down = pi rho L (5 %)."""
    rho, L = 0.5, 1.0
    gi = converge(clipgi.GI(open_ground(rho, L), "low", **SMALL), GROUND_CAM, 8)
    n = len(GROUND_POINTS)
    up = gi.irradiance(GROUND_POINTS, np.tile([0, 1, 0], (n, 1)))
    down = gi.irradiance(GROUND_POINTS, np.tile([0, -1, 0], (n, 1)))
    print("E_up / (pi L):", (up / (math.pi * L)).mean(0), " E_down / (pi rho L):", (down / (math.pi * rho * L)).mean(0))
    np.testing.assert_allclose(up, math.pi * L, rtol=0.02)
    np.testing.assert_allclose(down, math.pi * rho * L, rtol=0.05)


@pytest.mark.parametrize("elevation", [25.0, 60.0])
def test_open_sky_ground_with_sun(elevation):
    """With a sun at elevation theta: E_down = rho (E_sun sin(theta) + pi L) within 5 %; E_up stays pi L
    (the direct sun is excluded from GI.irradiance)."""
    rho, L, E = 0.4, 0.8, 3.0
    gi = converge(clipgi.GI(open_ground(rho, L, elevation, E), "low", **SMALL), GROUND_CAM, 8)
    n = len(GROUND_POINTS)
    down = gi.irradiance(GROUND_POINTS, np.tile([0, -1, 0], (n, 1)))
    up = gi.irradiance(GROUND_POINTS, np.tile([0, 1, 0], (n, 1)))
    want = rho * (E * math.sin(math.radians(elevation)) + math.pi * L)
    print(f"sun {elevation}: E_down / expected = {(down / want).mean(0)}")
    np.testing.assert_allclose(down, want, rtol=0.05)
    np.testing.assert_allclose(up, math.pi * L, rtol=0.02)


def test_closed_thin_wall_room_in_full_sun_does_not_leak():
    """A closed room with 10 cm walls in full sun: interior irradiance <= 1 % of the exterior, every normal."""
    s = clipgi.scenes.thin_wall_room(wall_thickness=0.10)
    m = s.metadata
    gi = converge(clipgi.GI(s, "medium"), s.camera, 3)  # full medium clipmaps: cascade 0 holds the whole room
    ip, ep = m["interior_points"], m["exterior_points"]
    for n in AXES:
        e_in = gi.irradiance(ip, np.tile(n, (len(ip), 1))).max(axis=0)
        e_out = gi.irradiance(ep, np.tile(n, (len(ep), 1))).mean(axis=0)
        print(f"normal {n}: interior max {e_in}, exterior mean {e_out}")
        assert np.all(e_out > 1.0)
        assert np.all(e_in <= 0.01 * e_out)


def test_opening_the_room_lets_light_in():
    """Scene edits between frames are picked up: removing a wall floods the room with light."""
    s = clipgi.scenes.thin_wall_room(wall_thickness=0.10)
    m = s.metadata
    gi = converge(clipgi.GI(s, "medium"), s.camera, 2)
    centre = np.array([[0.0, m["interior_lo"][1] + 0.01, 0.5]])  # on the floor: shaded from near-surface probes
    before = gi.irradiance(centre, [[0, 1, 0]])[0]
    s.remove(m["mesh_ids"]["wall_south"])
    s.remove(m["mesh_ids"]["ceiling"])
    converge(gi, s.camera, 6)
    after = gi.irradiance(centre, [[0, 1, 0]])[0]
    sky_up = math.pi * np.asarray(s.sky.radiance)
    print("floor E_up before", before, "after opening", after, "open sky", sky_up)
    assert np.all(before < 0.01 * sky_up) and np.all(after > 0.3 * sky_up)


def emitter_box(size=2.0, emission=5.0, rho=0.7):
    """A closed box room lit only by an emissive patch on its ceiling (no sun, black sky)."""
    s = clipgi.Scene("emitter box")
    t = 0.2
    for lo, hi in [((-size, -t, -size), (size, 0, size)), ((-size, 2 * size, -size), (size, 2 * size + t, size)),
                   ((-size - t, 0, -size), (-size, 2 * size, size)), ((size, 0, -size), (size + t, 2 * size, size)),
                   ((-size, 0, -size - t), (size, 2 * size, -size)), ((-size, 0, size), (size, 2 * size, size + t))]:
        b = box(lo, hi)
        s.add_mesh(b.vertices, b.faces, albedo=rho)
    y = 2 * size - 0.01  # an emissive quad facing down just under the ceiling
    s.add_mesh([[-0.5, y, -0.5], [0.5, y, -0.5], [0.5, y, 0.5], [-0.5, y, 0.5]], [[0, 1, 2], [0, 2, 3]],
               emission=emission, albedo=0.0, double_sided=False)
    s.camera = clipgi.Camera((0, 1.5, -1.8), (0, 1.2, 1.0), fov_deg=90, width=160, height=120)
    return s


def test_feedback_brings_multiple_bounces():
    """Without the bounce at the hit (bounce_at_hit False) and with feedback off, the walls keep fill-time
    light (one bounce of the emitter reaches the probes); with it on, bounces accumulate and the room is
    measurably brighter. (With the bounce at the hit, the default, the probes carry the bounces whether the
    camera sees a wall or not: tests/test_bounce.py.)"""
    s = emitter_box()
    # points on the floor (up) and on the four walls (facing in), where shading happens
    pts = np.array([[-0.8, 0.01, 0.5], [0.6, 0.01, -0.7], [-1.99, 1.2, 0.3], [1.99, 1.0, -0.4], [0.2, 1.4, -1.99],
                    [-0.3, 0.9, 1.99]])
    nrm = np.array([[0, 1, 0], [0, 1, 0], [1, 0, 0], [-1, 0, 0], [0, 0, 1], [0, 0, -1]], float)
    results = {}
    for fb in (False, True):
        gi = converge(clipgi.GI(s, "low", feedback=fb, bounce_at_hit=False, **SMALL), s.camera, 30)
        results[fb] = gi.irradiance(pts, nrm).mean()
    print("mean interior irradiance: feedback off", results[False], "on", results[True])
    assert results[True] > 1.15 * results[False]


def test_a_lamp_lit_closed_room_is_lit_for_its_own_probes():
    """A closed room of 10 cm walls (thinner than medium's 25 cm voxels) lit only by a lamp under its ceiling,
    the camera in a corner: after the teleport alone every interior point reads light on all six faces, and the
    ceiling (up, lit straight from below) reads more than the floor's down side. The walls' sheet voxels keep
    their lit inner face (clipgi.packing.encode_albedo); with the darker face kept, 75 % of the room's probes
    read exactly 0 here and the room stood at 50 % of the path tracer's irradiance after 60 frames."""
    s = clipgi.scenes.thin_wall_room(wall_thickness=0.10, size=(5.0, 2.7, 4.0), sun_irradiance=(0.0, 0.0, 0.0),
                                     sky_radiance=(0.0, 0.0, 0.0), resolution=(160, 90))
    m = s.metadata
    c = 0.5 * (m["interior_lo"] + m["interior_hi"])
    s.add_point_light((c[0], m["interior_hi"][1] - 0.3, c[2]), intensity=(40.0, 38.0, 34.0))
    gi = converge(clipgi.GI(s, "medium", seed=0, **COMPACT_CLIPMAPS), s.camera, 1)
    pts = m["interior_points"]
    e = np.stack([gi.irradiance(pts, np.tile(n, (len(pts), 1))).mean(axis=1) for n in AXES])  # (6, points)
    print("interior irradiance per face (rows +y -y +x -x +z -z):\n", np.round(e, 3))
    assert np.all(e > 0.02 * e.mean())
    assert e[0].mean() > e[1].mean()  # facing up sees the lit ceiling


def test_user_gbuffer_without_direct_light():
    """Users with their own renderer hand in a g-buffer (no direct light known): GI computes direct light with
    voxel shadow rays and still converges to the analytic answer."""
    rho, L = 0.5, 1.0
    s = open_ground(rho, L, 40.0, 3.0)
    gi = clipgi.GI(s, "low", **SMALL)
    gb = clipgi.Renderer().render_gbuffer(s, GROUND_CAM.with_size(160, 90))
    mine = clipgi.GBuffer(position=gb.position, normal=gb.normal, albedo=gb.albedo, object_id=gb.object_id,
                          depth=gb.depth)
    for _ in range(8):
        gi.update(GROUND_CAM, gbuffer=mine)
    n = len(GROUND_POINTS)
    down = gi.irradiance(GROUND_POINTS, np.tile([0, -1, 0], (n, 1)))
    np.testing.assert_allclose(down, rho * (3.0 * math.sin(math.radians(40)) + math.pi * L), rtol=0.05)


def test_far_points_get_the_sky():
    gi = converge(clipgi.GI(open_ground(0.5, 1.0), "low", **SMALL), GROUND_CAM, 1)
    e = gi.irradiance([[1e6, 5, 0], [0, 1e5, 0]], [[0, 1, 0], [0, -1, 0]])
    np.testing.assert_allclose(e, math.pi, rtol=1e-3)


def test_memory_within_the_seeds_31_mb():
    """medium: 3 x 128x64x128 voxels + 3 x 64x32x64 probes <= 31 MiB, and the same for a world 10x larger."""
    small = clipgi.scenes.village()
    big = clipgi.Scene("ten times larger")
    big.add_heightmap(np.zeros((257, 257)), cell_size=10.0, origin=(-1280.0, -1280.0))
    mb = [clipgi.GI(sc, "medium").memory_bytes() for sc in (small, big)]
    print("GI memory at medium:", [b / 2**20 for b in mb], "MiB")
    assert mb[0] == mb[1] <= 31 * 2**20
    table = clipgi.GI(small, "medium").memory_table()
    assert table["total"] == table["irradiance map"] + table["scene representation"] + table["temporal buffers"]


def test_teleport_on_a_jump():
    s = open_ground()
    gi = clipgi.GI(s, "low", **SMALL)
    assert gi.update(GROUND_CAM).teleported
    assert not gi.update(GROUND_CAM.moved_to((0.5, 1.7, 0), (5, 0.5, 5))).teleported
    assert gi.update(GROUND_CAM.moved_to((500, 1.7, 0), (505, 0.5, 5))).teleported


@pytest.mark.parametrize("points,normals,arg", [
    ([[np.nan, 0, 0]], [[0, 1, 0]], "points"), ([[0, 0, 0]], [[0, np.inf, 0]], "normals"),
    ([[0, 0]], [[0, 1]], "points"), ([[0, 0, 0]], [[0, 1, 0], [0, 1, 0]], "normals"),
    ([[0, 0, 0]], [[0, 0, 0]], "normals")])
def test_bad_query_input_names_the_argument(points, normals, arg):
    gi = clipgi.GI(open_ground(), "low", **SMALL)
    with pytest.raises(ValueError, match=arg):
        gi.irradiance(points, normals)


def test_unknown_quality_lists_presets():
    with pytest.raises(ValueError, match="low, medium, high"):
        clipgi.GI(open_ground(), "ultra")
    with pytest.raises(ValueError, match="unknown GI setting"):
        clipgi.GI(open_ground(), "low", voxel_size=1.0)
    with pytest.raises(ValueError, match="feedback_visibility must be one of"):
        clipgi.GI(open_ground(), "low", feedback_visibility=False)
    with pytest.raises(ValueError, match="camera"):
        clipgi.GI(open_ground(), "low", **SMALL).update("not a camera")


def test_time_of_day_change_relights_over_a_few_frames():
    """A new sun re-voxelizes the clipmaps spread over frames (bounded cost per frame), after which the ground
    voxels carry the new sun. The voxels keep direct light and albedo apart (config.bounce_at_hit): their
    radiance is rho / pi E sin(theta_new), exact up to RGB9E5 rounding, and rho their albedo (one sqrt-curve code);
    the sky comes with the bounce at each probe ray's hit. Without bounce_at_hit the voxel radiance is the whole
    lit colour, rho / pi (E sin(theta_new) + pi L_sky)."""
    from clipgi.packing import decode_albedo_array, decode_rgb9e5_array

    rho, L, E = 0.4, 0.8, 3.0
    s = open_ground(rho, L, 60.0, E)
    gis = [converge(clipgi.GI(s, "low", **SMALL, bounce_at_hit=b), GROUND_CAM, 4) for b in (True, False)]

    def check(gi, elevation):
        o, h, r = gi.voxels.clipmap.kernel_args()
        w = np.floor(np.array([2.0, -0.1, 3.0]) / h[0]).astype(int)  # the ground's surface voxel
        q = (0, *np.mod(w, r))
        got = decode_rgb9e5_array(gi.voxels.radiance[q]).ravel()
        direct = E * math.sin(math.radians(elevation))
        if gi.voxels.has_albedo:
            np.testing.assert_allclose(got, rho / math.pi * direct, rtol=5e-3)
            np.testing.assert_allclose(np.sqrt(decode_albedo_array(gi.voxels.albedo[q])), math.sqrt(rho),
                                       atol=1.01 / 31)
        else:
            np.testing.assert_allclose(got, rho / math.pi * (direct + math.pi * L), rtol=5e-3)

    for gi in gis:
        check(gi, 60.0)
    s.sun = clipgi.Sun.from_angles(20.0, 30.0, E)
    for gi in gis:
        refilled = [gi.update(GROUND_CAM).voxels_refilled for _ in range(10)]
        cfg = gi.config
        total = cfg.voxel_cascades * int(np.prod(cfg.voxel_resolution))
        frames = -(-cfg.voxel_cascades * cfg.refill_chunks_per_cascade // cfg.refill_chunks_per_frame)
        print("voxels re-voxelized per frame after the sun moved:", refilled)
        assert sum(refilled) == total and all(r > 0 for r in refilled[:frames]) and not any(refilled[frames:])
        assert max(refilled) < total  # spread over frames, not all at once
        check(gi, 20.0)
