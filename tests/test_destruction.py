"""Destruction and construction at frame rate (issue 16, item 4), and the GI's response time to edits and to a
moving sun.

An edit (scene.remove / add_mesh / add_instance / move) is a geometry change over the boxes it touches: the
next update re-voxelizes every cascade's voxels in those boxes and in their sun shadow
(config.edit_shadow_reach), and sends the probes around them to the initial ("fast") queue
(GI._unsettle_probes). The fast tests check that machinery on the village's scripted demolition and
construction; the measurements of how many frames the light takes (the issue's acceptance: 90 % of the new
converged value within 30 frames at medium) are slow tests, their curves printed.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import clipgi
from clipgi.bench.dynamics import frames_to
from clipgi.fidelity.scenes import COMPACT_CLIPMAPS
from clipgi.probes import WEIGHT_COPIED
from clipgi.scenes.shapes import box
from clipgi.voxels.fill import box_slabs, shadow_box

SIZE = (160, 90)  # camera and g-buffer: the response time does not depend on the pixel count
FRAMES = 30  # the acceptance's budget: frames after the edit to reach 90 % of the new value




# -- the scene side -------------------------------------------------------------------------------------------
def test_move_records_the_old_and_new_boxes():
    s = clipgi.Scene()
    b = box((0, 0, 0), (1, 1, 1))
    m = s.add_mesh(b.vertices, b.faces)
    i = s.add_instance(m, np.eye(4))
    rev = s.revision
    t = np.eye(4)
    t[:3, 3] = (10.0, 0.0, 0.0)
    s.move(i, t)
    ch = s.changes_since(rev)
    assert [c.kind for c in ch] == ["geometry", "geometry"] and all(c.object_id == i for c in ch)
    np.testing.assert_allclose(ch[0].bounds[0], (0, 0, 0))
    np.testing.assert_allclose(ch[1].bounds[0], (10, 0, 0))
    np.testing.assert_array_equal(s.instances[i].transform, t)
    s.move(m, t)  # the mesh itself moves too
    np.testing.assert_array_equal(s.meshes[m].transform, t)
    with pytest.raises(KeyError):
        s.move(999, t)
    with pytest.raises(clipgi.SceneError, match="4x4"):
        s.move(i, np.eye(3))


def test_shadow_box_sweeps_away_from_the_sun_to_the_floor():
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([1.0, 3.0, 0.1])
    d = np.array([0.0, math.sin(math.radians(45)), math.cos(math.radians(45))])  # sun in +z, 45 degrees up
    slo, shi = shadow_box((lo, hi), d, 0.0, 100.0)
    np.testing.assert_allclose(slo, [0.0, -3.0, -3.0], atol=1e-9)  # the top edge's shadow reaches z = -3 at y = 0
    np.testing.assert_allclose(shi, hi)
    slo, _ = shadow_box((lo, hi), d, 0.0, 1.0)  # at most reach metres
    np.testing.assert_allclose(slo[2], -math.sqrt(0.5), atol=1e-9)
    for down in (np.array([0.0, -1.0, 0.0]), np.zeros(3)):  # no sun: the box only
        slo, shi = shadow_box((lo, hi), down, 0.0, 100.0)
        np.testing.assert_array_equal(slo, lo)
        np.testing.assert_array_equal(shi, hi)


def test_village_scripts_are_edits():
    s = clipgi.scenes.village(tree_count=0, resolution=SIZE)
    walls = s.metadata["houses"][0]["mesh_ids"]["side_wall"]
    rev = s.revision
    d = clipgi.scenes.village_demolition(s)
    assert d["removed"] == walls and walls not in s.meshes and d["added"] in s.meshes
    assert s.metadata["houses"][0]["mesh_ids"]["side_wall"] == d["added"]
    assert s.meshes[d["added"]].name == "house0_side_wall_breached"
    assert np.all(d["box"][1] - d["box"][0] < 8.0)  # the edit is one wall, not the house
    assert [c.kind for c in s.changes_since(rev)] == ["geometry", "geometry"]
    lo, hi = d["box"]
    assert np.all(lo <= d["breach_centre"]) and np.all(d["breach_centre"] <= hi)
    with pytest.raises(ValueError, match="already breached"):
        clipgi.scenes.village_demolition(s)
    c = clipgi.scenes.village_construction(s)
    assert c["added"] in s.meshes and s.metadata["built"] == [c["added"]]
    with pytest.raises(ValueError, match="village"):
        clipgi.scenes.village_demolition(clipgi.scenes.thin_wall_room())


def occupancy(gi, box_, cascade) -> int:
    """Sum of voxel alpha over the cells of ``box_`` in ``cascade`` (world cells wrap into storage)."""
    cm = gi.voxels.clipmap
    h = cm.cell_sizes[cascade]
    a = np.maximum(np.floor(np.asarray(box_[0]) / h).astype(np.int64), cm.origins[cascade])
    b = np.minimum(np.floor(np.asarray(box_[1]) / h).astype(np.int64) + 1, cm.origins[cascade] + cm.resolution)
    idx = np.ix_(*[np.mod(np.arange(a[k], b[k]), cm.resolution[k]) for k in range(3)])
    return int(gi.voxels.alpha[cascade][idx].astype(np.int64).sum())


@pytest.mark.gl
def test_village_demolition_and_construction_revoxelize_every_cascade_and_retrace_probes():
    """The demolition's hole empties voxels in every cascade fine enough to resolve it, the built wall fills
    them; both edits re-voxelize their box in every cascade and unsettle probes, which the initial (fast) queue
    re-traces in the next frames (they leave WEIGHT_COPIED)."""
    s = clipgi.scenes.village(tree_count=0, resolution=SIZE)
    house = s.metadata["houses"][0]
    west = -house["world_from_house"][:3, 0]  # the demolished wall faces the house's local -x: look at it
    centre = np.array([house["centre"][0], house["base_y"] + 1.5, house["centre"][1]]) - 0.5 * house["length"] * west
    cam = clipgi.Camera(centre + 6.0 * west, centre - 2.0 * west, width=SIZE[0], height=SIZE[1])
    gi = clipgi.GI(s, "low", gbuffer_size=SIZE, **COMPACT_CLIPMAPS)
    for _ in range(2):
        gi.update(cam)
    cascades = gi.voxels.cascades

    d = clipgi.scenes.village_demolition(s)
    across = np.abs(d["outward"])  # the hole's box: 0.3 m across the wall, 1.4 m along it, 1 m up and down
    half = 0.3 * across + 1.4 * (1.0 - across)
    half[1] = 1.0
    hole = (d["breach_centre"] - half, d["breach_centre"] + half)
    assert len(box_slabs(gi.voxels, d["box"])) == cascades  # the box lies in every cascade
    before = [occupancy(gi, hole, c) for c in range(cascades)]
    st = gi.update(cam)
    after = [occupancy(gi, hole, c) for c in range(cascades)]
    print("demolition: hole occupancy per cascade before", before, "after", after, "stats", st.edits,
          st.voxels_edited, st.probes_unsettled, st.probes)
    assert st.edits == 2 and st.voxels_edited > 0 and st.probes_unsettled > 0
    assert after[0] < 0.5 * before[0]  # the finest cascade sees the hole
    assert all(a <= b for a, b in zip(after, before))  # no cascade gained voxels there
    assert st.probes["initial"] > 0

    # the fast queue: what the initial queue traces in the frames after the edit are the unsettled probes, and
    # the edit's own re-trace (config.edit_retrace_passes) goes over them too
    copied = [int(np.count_nonzero(gi.probes.weight == WEIGHT_COPIED))]
    for _ in range(3):
        w_before = gi.probes.weight.copy()
        st = gi.update(cam)
        ids = st.traced["initial"]
        was = w_before[ids[:, 0], ids[:, 1], ids[:, 2], ids[:, 3]] == WEIGHT_COPIED
        copied.append(int(np.count_nonzero(gi.probes.weight == WEIGHT_COPIED)))
        print(f"initial queue traced {len(ids)}, {was.mean() if len(ids) else 1.0:.1%} of them unsettled, edit "
              f"re-trace {st.probes['edit']}; WEIGHT_COPIED left {copied}")
        assert len(ids) == 0 or was.mean() >= 0.9
        assert st.probes["edit"] > 0
    assert all(b < a or b == 0 for a, b in itertools.pairwise(copied)) and copied[-1] < 0.5 * copied[0]

    c = clipgi.scenes.village_construction(s)
    before = [occupancy(gi, c["box"], k) for k in range(cascades)]
    st = gi.update(cam)
    after = [occupancy(gi, c["box"], k) for k in range(cascades)]
    print("construction: wall box occupancy before", before, "after", after)
    assert st.edits == 1 and st.voxels_edited > 0 and st.probes_unsettled > 0
    assert after[0] > before[0] and after[1] > before[1]
    assert all(a >= b for a, b in zip(after, before))


# -- the measurements (slow) ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def wall_edit():
    """The closed sunlit thin-wall room (10 cm walls, camera inside, medium at compact clipmaps): FRAMES frames,
    the sun-facing wall removed for FRAMES frames, put back for FRAMES frames; the mean interior irradiance
    (interior points x 5 normals) after each frame. The open room's converged value: a GI built on the open
    room and run 2 x FRAMES frames (clipgi.bench.dynamics measures the same, with its update times)."""
    from clipgi.bench.dynamics import wall_edit as measure

    r = measure("medium", FRAMES, SIZE)
    print(f"closed {r['closed_E']:.3f}, open converged {r['open_E']:.3f} W/m^2")
    print("opening:", np.round(r["opening"], 3).tolist(), "-> frames to 90 %:", r["frames_to_open"])
    print("closing:", np.round(r["closing"], 3).tolist(), "-> frames to 90 %:", r["frames_to_closed"])
    return r


@pytest.mark.slow
@pytest.mark.gl
def test_blown_out_wall_lights_the_room_within_30_frames(wall_edit):
    """The sun-facing wall removed: the interior reaches 90 % of the open room's converged irradiance within
    FRAMES frames. Measured (medium, compact clipmaps, 160 x 90): 90 % at frame 12, 93.8 % at 30 -- the room's
    probes under cover join the edit re-trace list (GI._under_cover) and each pass replaces their values
    (config.edit_retrace_replace); before: 81.4 % at 30, the far corners out of view holding the closed room's 0."""
    n = wall_edit["frames_to_open"]
    assert n is not None and n <= FRAMES


@pytest.mark.slow
@pytest.mark.gl
def test_rebuilt_wall_darkens_the_room_within_30_frames(wall_edit):
    """The wall put back: the interior comes back within 10 % of the step to the closed room's value within
    FRAMES frames (measured: 20 frames)."""
    n = wall_edit["frames_to_closed"]
    assert n is not None and n <= FRAMES


@pytest.mark.slow
@pytest.mark.gl
def test_sun_from_30_to_60_degrees_ground_follows_within_30_frames():
    """Open ground of albedo rho under sun and uniform sky: the downward irradiance above it (the light the
    ground bounces, rho (E sin(elevation) + pi L)) reaches 90 % of its new value within 30 frames after the sun
    moves from 30 to 60 degrees; the value it settles at is within 5 % of the analytic one. Measured (medium,
    compact clipmaps): 1.609 -> 2.031 W/m^2 toward the analytic 2.045, 90 % after 6 frames (config.
    light_change_retrace_passes; the queues alone: 9 % of the step in 30 frames)."""
    rho, L, E = 0.4, 0.8, 3.0
    s = clipgi.scenes.open_ground(rho, L, 30.0, E)
    cam = clipgi.Camera((0, 1.7, 0), (5, 0.5, 5), width=SIZE[0], height=SIZE[1])
    pts = np.array([[x, y, z] for x in (1, 3, 5) for z in (2, 4) for y in (1.0, 2.0)])
    down = np.tile([0.0, -1.0, 0.0], (len(pts), 1))
    gi = clipgi.GI(s, "medium", gbuffer_size=SIZE, **COMPACT_CLIPMAPS)
    for _ in range(10):
        gi.update(cam)
    before = float(gi.irradiance(pts, down).mean())
    s.sun = clipgi.Sun.from_angles(60.0, 30.0, E)
    curve = [float(gi.irradiance(pts, down).mean()) for _ in range(FRAMES) if gi.update(cam) is not None]
    want = rho * (E * math.sin(math.radians(60.0)) + math.pi * L)
    n = frames_to(curve, before, want)
    print(f"E_down at 30 deg {before:.3f}, analytic at 60 deg {want:.3f}; curve", np.round(curve, 3).tolist(),
          "-> frames to 90 %:", n)
    assert n is not None and n <= FRAMES
    assert abs(curve[-1] - want) <= 0.05 * want


@pytest.mark.gl
def test_light_change_rescale_carries_the_probes_to_the_new_light_level_at_once():
    """config.light_change_rescale: open ground of albedo rho under sun and sky, where the downward irradiance
    above it is rho x the horizontal irradiance -- the rescale is exact there: one frame after the sun moves
    from 30 to 60 degrees (and after it sets) E_down is within 5 % of the analytic value, where without the
    rescale it is still near the old one."""
    rho, L, E = 0.4, 0.8, 3.0
    pts = np.array([[x, y, z] for x in (1, 3, 5) for z in (2, 4) for y in (1.0, 2.0)])
    down = np.tile([0.0, -1.0, 0.0], (len(pts), 1))
    cam = clipgi.Camera((0, 1.7, 0), (5, 0.5, 5), width=SIZE[0], height=SIZE[1])
    got = {}
    for rescale in (False, True):
        s = clipgi.scenes.open_ground(rho, L, 30.0, E)
        gi = clipgi.GI(s, "low", gbuffer_size=SIZE, light_change_rescale=rescale, **COMPACT_CLIPMAPS)
        for _ in range(6):
            gi.update(cam)
        s.sun = clipgi.Sun.from_angles(60.0, 30.0, E)
        gi.update(cam)
        got[rescale] = float(gi.irradiance(pts, down).mean())
        if rescale:  # the sun gone: the sky alone
            s.sun = None
            gi.update(cam)
            assert float(gi.irradiance(pts, down).mean()) == pytest.approx(rho * math.pi * L, rel=0.05)
        gi.close()
    want, was = rho * (E * math.sin(math.radians(60.0)) + math.pi * L), rho * (E * 0.5 + math.pi * L)
    print(f"E_down one frame after the move: {got[False]:.3f} (values kept), {got[True]:.3f} (rescaled); "
          f"analytic {was:.3f} -> {want:.3f}")
    assert got[True] == pytest.approx(want, rel=0.05)
    assert abs(got[False] - want) > abs(got[True] - want)


@pytest.mark.gl
def test_the_probes_under_cover_are_a_rooms_air_not_the_open_air():
    """GI._under_cover, which decides the edit re-trace list beyond config.edit_fast_reach: a probe in a closed
    room's air (roof above, floor below) is under cover; one in the open air beside it and one above its roof
    are not."""
    s = clipgi.scenes.thin_wall_room(wall_thickness=0.10, resolution=SIZE)
    m = s.metadata
    gi = clipgi.GI(s, "low", gbuffer_size=SIZE, **COMPACT_CLIPMAPS)
    gi.update(s.camera)
    cm = gi.probes.clipmap
    h = cm.cell_sizes[0]
    centre = 0.5 * (m["interior_lo"] + m["interior_hi"])
    points = {"room": centre, "open air": np.array([m["outer_hi"][0] + 3.0, centre[1], centre[2]]),
              "above the roof": np.array([centre[0], m["outer_hi"][1] + 1.5, centre[2]])}
    cells = {k: np.floor(p / h).astype(np.int64) for k, p in points.items()}
    ids = np.array([[0, *cm.storage_index(c)] for c in cells.values()], np.int64)
    got = dict(zip(cells, gi._under_cover(ids)))
    gi.close()
    assert got["room"] and not got["open air"] and not got["above the roof"]
