"""The 64 km² world (issue 16, item 6): instance sets and their chunk index, the voxel fill through it, the Puget
Sound scene's placement and paths, bad input. Timings (build time, memory, the drive) are in ``clipgi bench
--only world``, not here."""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest
from conftest import shared_scene

import clipgi
from clipgi.errors import SceneError
from clipgi.scene.instance_set import InstanceSet, ranges
from clipgi.scene.mesh import Mesh
from clipgi.voxels.geometry import SceneGeometry

ps = importlib.import_module("clipgi.scenes.puget_sound")  # the module (the package exports the function)
SMALL = 10_000  # objects in the fast tests' world


def _tri_mesh():
    v = np.array([[-1.0, 0, -0.5], [1.0, 0.2, -0.5], [0.0, 2.0, 0.7], [0.3, -0.3, 0.9]], np.float32)
    f = np.array([[0, 1, 2], [0, 2, 3], [1, 3, 2]], np.int32)
    return Mesh(v, f, name="probe")


def _random_set(n=5000, seed=3, chunk=16.0):
    rng = np.random.default_rng(seed)
    pos = np.c_[rng.uniform(-100, 100, n), rng.uniform(-2, 2, n), rng.uniform(-60, 140, n)]
    return InstanceSet(_tri_mesh(), pos, rng.uniform(0, 2 * math.pi, n), rng.uniform(0.3, 3.0, n), chunk_size=chunk)


@pytest.fixture(scope="module")
def world():
    shared_scene(ps.HEIGHTMAP)
    return clipgi.scenes.puget_sound(instances=SMALL, seed=0)


def test_ranges_concatenates_aranges():
    starts, stops = np.array([5, 10, 3, 7]), np.array([7, 10, 6, 8])
    assert ranges(starts, stops).tolist() == [5, 6, 3, 4, 5, 7]
    assert ranges(np.zeros(0, np.int64), np.zeros(0, np.int64)).size == 0


def test_index_query_equals_brute_force_on_random_and_border_boxes():
    s = _random_set()
    rng = np.random.default_rng(11)
    boxes = []
    for _ in range(300):  # random boxes, small to larger than the set
        c = rng.uniform(-120, 160, 3)
        e = rng.exponential(8.0, 3)
        boxes.append((c - e, c + e))
    # boxes whose faces lie on chunk borders, and degenerate (flat / point) boxes there
    gx = s.grid_origin[0] + s.chunk_size * np.arange(0, 14)
    gz = s.grid_origin[1] + s.chunk_size * np.arange(0, 14)
    for k in range(100):
        x0, x1 = np.sort(rng.choice(gx, 2))
        z0, z1 = np.sort(rng.choice(gz, 2))
        boxes.append((np.array([x0, -1.0, z0]), np.array([x1, 1.0, z1])))
        p = np.array([rng.choice(gx), 0.0, rng.choice(gz)])
        boxes.append((p, p))
    # boxes exactly on some copies' own bounds (closed boxes: touching counts)
    for k in rng.choice(len(s), 50, replace=False):
        boxes.append((s.hi[k].astype(np.float64), s.hi[k].astype(np.float64) + 1.0))
    hits = 0
    for lo, hi in boxes:
        got, want = s.query(lo, hi), s.query_brute(lo, hi)
        assert np.array_equal(got, want), (lo, hi)
        hits += len(got)
    assert hits > 1000  # the boxes did hit something


def test_instance_boxes_hold_their_triangles():
    s = _random_set(n=500)
    tris = s.world_triangles(np.arange(len(s))).reshape(len(s), -1, 3, 3)
    assert np.all(tris.min(axis=(1, 2)) >= s.lo) and np.all(tris.max(axis=(1, 2)) <= s.hi)


def test_instance_set_transforms_match_the_shapes_conventions():
    from clipgi.scenes import shapes

    s = InstanceSet(_tri_mesh(), [[3.0, 1.0, -2.0]], [0.7], [1.8])
    want = shapes.translate((3, 1, -2)) @ shapes.rotate_y(math.degrees(0.7)) @ shapes.scale(1.8)
    assert np.allclose(s.transforms([0])[0], want, atol=1e-6)


@pytest.mark.parametrize("kw, what", [({"positions": [[0, 0]]}, "positions"),
                                      ({"positions": [[0, np.nan, 0]]}, "positions"),
                                      ({"scale": [0.0]}, "scale"), ({"yaw": [0.0, 1.0]}, "yaw"),
                                      ({"chunk_size": 0.0}, "chunk_size")])
def test_instance_set_bad_input_names_the_argument(kw, what):
    args = {"positions": [[0.0, 0.0, 0.0]]} | kw
    with pytest.raises(SceneError, match=what):
        InstanceSet(_tri_mesh(), args.pop("positions"), **args)


def test_gather_of_an_instance_set_equals_the_same_copies_as_instances():
    """The fill reads a set's copies through the index: the triangles must be those of the same copies placed as
    ordinary instances (and only the copies the index returns are placed)."""
    s = _random_set(n=400, chunk=32.0)
    a = clipgi.Scene()
    a.add_instance_set(s.mesh, s.positions, s.yaw, s.scale, chunk_size=32.0)
    b = clipgi.Scene()
    mid = b.add(Mesh(s.mesh.vertices, s.mesh.faces, s.mesh.material, transform=s.transforms([0])[0]))
    for m in s.transforms(np.arange(1, len(s))):
        b.add_instance(mid, m)
    lo, hi = np.array([-30.0, -1.0, 0.0]), np.array([25.0, 3.0, 40.0])
    ga, gb = SceneGeometry(a), SceneGeometry(b)
    ta, tb = ga.gather(lo, hi), gb.gather(lo, hi)
    assert ta.count == tb.count > 0

    def key(t):
        v = np.round(t.vertices.reshape(len(t.vertices), -1), 4)
        return v[np.lexsort(v.T[::-1])]

    assert np.allclose(key(ta), key(tb), atol=1e-3)
    (sid,) = a.instance_sets
    assert np.array_equal(ga.last_set_hits[sid], a.instance_sets[sid].query_brute(lo, hi))


def test_bad_instance_counts_raise_value_error():
    for bad in (-1, 1.5, "10", True, None):
        with pytest.raises(ValueError, match="instances"):
            clipgi.scenes.puget_sound(instances=bad)
    with pytest.raises(ValueError, match="kind"):
        clipgi.scenes.puget_sound_path("fly")


def test_placement_is_deterministic_for_a_seed(world):
    again = clipgi.scenes.puget_sound(instances=SMALL, seed=0)
    other = clipgi.scenes.puget_sound(instances=SMALL, seed=1)
    for sid, s in world.instance_sets.items():
        t = again.instance_sets[sid]
        assert np.array_equal(s.positions, t.positions) and np.array_equal(s.yaw, t.yaw)
        assert np.array_equal(s.scale, t.scale)
    sid = next(iter(world.instance_sets))
    assert not np.array_equal(world.instance_sets[sid].positions, other.instance_sets[sid].positions)


def test_world_placement_counts_land_slopes_and_paths(world):
    meta = world.metadata
    assert sum(meta["counts"].values()) == SMALL
    assert meta["counts"] == ps.kind_counts(SMALL)
    lo, hi = world.bounds
    assert hi[0] - lo[0] == pytest.approx(ps.WORLD_SIZE, abs=20) and hi[2] - lo[2] == pytest.approx(ps.WORLD_SIZE, abs=20)
    hm = world.heightmaps[meta["terrain_id"]]
    assert hm.cell_size == pytest.approx(ps.WORLD_SIZE / 1024)
    for kind, ids in meta["set_ids"].items():
        for sid in ids:
            s = world.instance_sets[sid]
            assert len(s) == meta["counts"][kind]
            p = s.positions.astype(np.float64)
            assert np.all(p[:, 1] > ps.SHORE_HEIGHT)  # nothing in the sea
            assert np.allclose(p[:, 1], hm.height_at(p[:, 0], p[:, 2]), atol=1e-3)  # on the ground
            for path in ps.PATHS.values():
                assert ps._segment_distance(p[:, 0], p[:, 2], path["start"], path["end"]).min() > ps.PATH_CLEARANCE


def test_paths_move_at_their_speed(world):
    for kind, length in (("drive", 2000.0), ("walk", 500.0)):
        cams = clipgi.scenes.puget_sound_path(kind, fps=30, scene=world)
        pos = np.array([c.position for c in cams])
        step = np.linalg.norm(np.diff(pos[:, [0, 2]], axis=0), axis=1)
        assert np.allclose(step, ps.PATHS[kind]["speed_kmh"] / 3.6 / 30, rtol=1e-9)
        assert np.linalg.norm(pos[-1, [0, 2]] - pos[0, [0, 2]]) == pytest.approx(length, abs=step[0])
        hm = world.heightmaps[world.metadata["terrain_id"]]
        assert np.allclose(pos[:, 1] - hm.height_at(pos[:, 0], pos[:, 2]), ps.PATHS[kind]["eye"], atol=1e-4)


def test_fill_near_the_camera_touches_only_the_index_hits(world):
    """A voxel slab at the start of the drive gathers the copies the index gives for its box -- a few out of
    the world's -- and fill_slabs voxelizes them (the terrain comes from the heightmap)."""
    from clipgi.voxels.fill import scene_geometry

    gi = clipgi.GI(world, "low", voxel_resolution=(32, 16, 32), probe_resolution=(16, 8, 16), feedback=False)
    cam = world.camera
    gi.voxels.clipmap.recenter(cam.position)
    geo = scene_geometry(world, gi.config)
    c = gi.voxels.cascades - 1
    lo, hi = gi.voxels.clipmap.bounds(c)
    geo.gather(lo, hi)
    total = sum(len(s) for s in world.instance_sets.values())
    touched = 0
    for sid, idx in geo.last_set_hits.items():
        s = world.instance_sets[sid]
        assert np.array_equal(idx, s.query_brute(lo, hi))
        touched += len(idx)
    assert 0 < touched < 0.05 * total
    gi.update(cam)  # the first frame fills every cascade through the index
    assert gi.voxels.alpha.any()


@pytest.mark.gl
def test_instance_set_renders_as_the_same_instances(gl_context):
    """Within its draw distance (a set without a LOD mesh: the full mesh) an instance set draws the picture its copies draw as
    ordinary instances; the set's records are streamed for the drawn chunks only."""
    from clipgi.render import culling
    from clipgi.scenes import shapes

    rng = np.random.default_rng(5)
    n = 300
    pos = np.c_[rng.uniform(-40, 40, n), np.zeros(n), rng.uniform(-40, 40, n)]
    pos = np.concatenate([pos, [[3000.0, 0.0, 3000.0]]])  # one copy far beyond the draw distance
    cone = shapes.cone(2.0, 4.0, 8)
    mesh = Mesh(cone.vertices, cone.faces, clipgi.Material(base_color=(0.6, 0.3, 0.2)), normals=cone.normals)
    yaw, scale = rng.uniform(0, 6.28, n + 1), rng.uniform(0.5, 1.5, n + 1)

    def lit(scene):
        scene.add_mesh([[-60, 0, -60], [60, 0, -60], [60, 0, 60], [-60, 0, 60]], [[0, 3, 2], [0, 2, 1]],
                       albedo=(0.4, 0.4, 0.4))
        scene.sun = clipgi.Sun.from_angles(40, 30, 3.0)
        scene.sky = clipgi.UniformSky((0.2, 0.25, 0.3))
        return scene

    a = lit(clipgi.Scene())
    sid = a.add_instance_set(mesh, pos, yaw, scale, chunk_size=16.0)
    b = lit(clipgi.Scene())
    s = a.instance_sets[sid]
    mid = b.add(Mesh(mesh.vertices, mesh.faces, mesh.material, normals=mesh.normals, transform=s.transforms([0])[0]))
    for m in s.transforms(np.arange(1, len(s))):
        b.add_instance(mid, m)
    cam = clipgi.Camera((0, 25, 70), (0, 0, 0), width=160, height=90)
    # no LOD mesh: every chunk within the draw distance draws the full mesh -- the whole field, not the far copy
    field = np.linalg.norm(pos[:-1] - cam.position, axis=1).max()
    assert field < culling.INSTANCE_DRAW_PER_METRE * s.object_radius < 4000.0
    r = clipgi.Renderer(gl_context)
    ia, ib = r.render(a, cam), r.render(b, cam)
    assert np.abs(ia - ib).max() <= 1e-4 * max(float(ib.max()), 1.0)
    chunks = r.gpu_scene(a).batches[("iset", sid)].chunks
    assert chunks.records_written == n  # the far copy's chunk was never streamed
    r.render(a, cam)
    assert chunks.records_written == n  # nothing streamed again for the same view
    r.release()


@pytest.mark.gl
def test_bench_world_section_structure(world):
    """`clipgi bench --only world --quick`: build cost from a fresh process, both paths, the table (no timing
    asserted)."""
    from clipgi.bench import QUICK_OVERRIDES
    from clipgi.bench.report import _world_lines
    from clipgi.bench.world import world as world_section

    res = world_section("low", quick=True, log=lambda *_: None, overrides=QUICK_OVERRIDES)
    b = res["build"]
    assert b["objects"] == SMALL and b["build_s"] > 0 and b["peak_rss_MB"] > 0
    for path in ("drive", "walk"):
        d = res[path]
        assert d["frames"] == 3 and d["speed_kmh"] == ps.PATHS[path]["speed_kmh"]
        assert set(d["ms"]["movement"]) == {"median", "p95", "mean"}
        assert d["memory_start"]["total"] > 0 and d["never_computed_longest_run"] >= 0
    text = "\n".join(_world_lines(res))
    assert "movement ms median / p95" in text and "peak resident memory" in text


@pytest.fixture(scope="module")
def drive_stretch(world):
    """The first 60 frames (39 m) of the 70 km/h drive at low (clipgi.bench.world.drive)."""
    from clipgi.bench.world import drive

    return drive("low", frames=60, scene=world)


@pytest.mark.slow
@pytest.mark.gl
def test_drive_keeps_gi_memory_fixed(drive_stretch):
    """GI memory in bytes is the same at the start and the end of the stretch (every buffer has a fixed size)."""
    d = drive_stretch
    assert d["memory_same"], (d["memory_start"], d["memory_end"])


@pytest.mark.slow
@pytest.mark.gl
def test_drive_probes_in_view_are_computed_within_5_frames(drive_stretch):
    """No probe in view stays never computed (the GI's initial queue: weight empty, or only copied in a cell that
    intersects geometry) for more than 5 consecutive frames."""
    from clipgi.bench.world import NEVER_COMPUTED_FRAMES

    assert drive_stretch["never_computed_longest_run"] <= NEVER_COMPUTED_FRAMES


def test_cli_world_frames_must_be_positive(capsys):
    """`clipgi bench --world-frames 0`: one line naming the flag, exit 2, no traceback, nothing run."""
    from clipgi.cli import main

    assert main(["bench", "--only", "world", "--world-frames", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--world-frames" in err[0] and "Traceback" not in err[0]
