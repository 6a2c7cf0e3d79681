"""Window and indoor volumes: the scene API and its validation, the inside test (against a NumPy twin), and
voxelization leaving window volumes empty (slabs, edits through the change log)."""

from __future__ import annotations

import numpy as np
import pytest

import clipgi
from clipgi.config import preset
from clipgi.scene import ConvexVolume, Scene
from clipgi.scene.volumes import MAX_HULL_POINTS, hull_planes, volume_arrays
from clipgi.voxels.fill import fill_slabs, revoxelize_changes, scene_geometry, voxelize_slab
from clipgi.voxels.lighting import lighting_args
from clipgi.voxels.volume import VoxelVolume
from clipgi.voxels.windows import clear_window_voxels, inside_windows

CFG = preset("medium", voxel_resolution=(16, 8, 16), voxel_cascades=2, probe_resolution=(8, 4, 8),
             probe_cascades=2)
CUBE = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 2.0) for z in (0.0, 3.0)])


# -- NumPy twin -----------------------------------------------------------------------------------
def inside_ref(points, planes, spans):
    """Reference of voxels.windows.inside_windows: any volume whose every plane has n . p <= d."""
    out = np.zeros(len(points), bool)
    for start, count in spans:
        pl = planes[start:start + count]
        out |= np.all(points @ pl[:, :3].T <= pl[:, 3], axis=1)
    return out


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


# -- scene API ------------------------------------------------------------------------------------
def test_add_remove_ids_and_change_log():
    s = Scene()
    m = s.add_mesh([[0, 0, 0], [1, 0, 0], [0, 0, 1]], [[0, 1, 2]])
    r0 = s.revision
    w = s.add_window_volume((0, 1, 2), (1, 2, 3))
    i = s.add_indoor_volume(center=(0, 0, 0), half_extents=(1, 2, 3), rotation=np.eye(3))
    h = s.add_window_volume(points=CUBE + 5.0)
    assert len({m, w, i, h}) == 4 and set(s.window_volumes) == {w, h} and set(s.indoor_volumes) == {i}
    assert isinstance(s.window_volumes[w], ConvexVolume) and s.window_volumes[w].kind == "window"
    ch = s.changes_since(r0)
    assert [c.kind for c in ch] == ["geometry"] * 3 and [c.object_id for c in ch] == [w, i, h]
    np.testing.assert_allclose(ch[0].bounds, [[0, 1, 2], [1, 2, 3]])
    np.testing.assert_allclose(ch[1].bounds, [[-1, -2, -3], [1, 2, 3]])
    np.testing.assert_allclose(ch[2].bounds, [[5, 5, 5], [6, 7, 8]])
    planes, spans = s.window_planes()
    assert planes.shape == (12, 4) and spans.tolist() == [[0, 6], [6, 6]] and s.window_boxes().shape == (2, 6)
    assert s.indoor_planes()[0].shape == (6, 4) and s.indoor_boxes().shape == (1, 6)
    assert s.summary()["window_volumes"] == 2 and s.summary()["indoor_volumes"] == 1
    r1 = s.revision
    s.remove(w)
    s.remove(i)
    ch = s.changes_since(r1)
    assert [(c.kind, c.object_id) for c in ch] == [("geometry", w), ("geometry", i)]
    np.testing.assert_allclose(ch[0].bounds, [[0, 1, 2], [1, 2, 3]])
    assert list(s.window_volumes) == [h] and not s.indoor_volumes and s.window_planes()[1].tolist() == [[0, 6]]
    assert s.triangle_count == 1 and np.allclose(s.bounds[1], [1, 0, 1])  # volumes are not geometry
    with pytest.raises(KeyError):
        s.remove(w)


def test_oriented_box_and_hull_contain_what_they_should():
    rng = np.random.default_rng(1)
    s = Scene()
    rot = random_rotation(rng)
    c, e = np.array([1.0, 2.0, -1.0]), np.array([0.5, 0.2, 1.0])
    s.add_window_volume(center=c, half_extents=e, rotation=rot)
    vol = next(iter(s.window_volumes.values()))
    local = rng.uniform(-1.5, 1.5, (4000, 3)) * e
    p = c + local @ rot.T
    want = np.all(np.abs(local) <= e, axis=1)
    np.testing.assert_array_equal(vol.contains(p), want)
    corners = c + (np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * e) @ rot.T
    np.testing.assert_allclose(vol.lo, corners.min(0))
    np.testing.assert_allclose(vol.hi, corners.max(0))
    # the hull of the same corners is the same box
    planes, verts = hull_planes(corners)
    assert len(planes) == 6 and len(verts) == 8
    np.testing.assert_array_equal(inside_ref(p, planes, [[0, 6]]), want)


@pytest.mark.parametrize("kwargs,name", [
    ({"lo": (0, 0, 0), "hi": (1, 0, 1)}, "lo must be below hi"),
    ({"lo": (0, 2, 0), "hi": (1, 1, 1)}, "not on y"),
    ({"lo": (0, np.nan, 0), "hi": (1, 1, 1)}, "lo contains NaN"),
    ({"lo": (0, 0, 0), "hi": (1, np.inf, 1)}, "hi contains NaN or Inf"),
    ({"lo": (0, 0), "hi": (1, 1, 1)}, "lo must be 3 numbers"),
    ({"lo": (0, 0, 0)}, "hi is missing"),
    ({"lo": (0, 0, 0), "hi": (1, 1, 1), "points": CUBE}, "exactly one"),
    ({}, "exactly one"),
    ({"center": (0, 0, 0), "half_extents": (1, 0, 1)}, "half_extents must be > 0"),
    ({"center": (0, 0, 0), "half_extents": (1, 1, 1), "rotation": np.diag([1.0, 1.0, -1.0])}, "rotation must be"),
    ({"center": (0, 0, 0), "half_extents": (1, 1, 1), "rotation": np.eye(2)}, "rotation must be a 3x3"),
    ({"half_extents": (1, 1, 1)}, "center is missing"),
    ({"points": CUBE[:3]}, "points must hold at least 4"),
    ({"points": CUBE[:, :2]}, r"points must have shape \(N, 3\)"),
    ({"points": np.r_[CUBE, [[np.nan, 0, 0]]]}, "points contain NaN"),
    ({"points": [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [2, 2, 0]]}, "points are coplanar"),
    ({"points": np.r_[CUBE, [[0.5, 1.0, 1.5]]]}, "points are not all vertices"),  # strictly inside
    ({"points": np.r_[CUBE, [[0.5, 0.0, 1.5]]]}, "points are not all vertices"),  # on a face
    ({"points": np.r_[CUBE, [[0.5, 0.0, 0.0]]]}, "points are not all vertices"),  # on an edge
    ({"points": np.r_[CUBE, CUBE[:1]]}, "points repeat a point"),
    ({"points": np.random.default_rng(0).normal(size=(MAX_HULL_POINTS + 1, 3))}, "at most"),
])
def test_bad_volumes_raise_value_errors_naming_the_argument(kwargs, name):
    s = Scene()
    for add in (s.add_window_volume, s.add_indoor_volume):
        with pytest.raises(ValueError, match=name):
            add(**kwargs)
    assert not s.window_volumes and not s.indoor_volumes and s.revision == 0


def test_hull_of_random_convex_points_matches_a_brute_force_inside_test():
    rng = np.random.default_rng(2)
    p = rng.normal(size=(30, 3))
    p = p / np.linalg.norm(p, axis=1, keepdims=True) * rng.uniform(1.0, 2.0, (30, 1))
    planes, verts = hull_planes(p, strict=False)  # some points of a random cloud are inside: dropped
    assert 4 <= len(verts) < len(p)
    with pytest.raises(ValueError, match="not all vertices"):
        hull_planes(p)
    planes2, _ = hull_planes(verts)  # its vertices alone: strict passes, same hull
    q = rng.uniform(-2, 2, (3000, 3))
    np.testing.assert_array_equal(inside_ref(q, planes, [[0, len(planes)]]), inside_ref(q, planes2, [[0, len(planes2)]]))
    # every input point is inside (within rounding) or a vertex; the centroid inside, a far point outside
    assert (p @ planes[:, :3].T - planes[:, 3] <= 1e-9).all()
    c = verts.mean(0)
    assert inside_ref(c[None], planes, [[0, len(planes)]])[0] and not inside_ref(c[None] + 10, planes, [[0, len(planes)]])[0]


# -- kernels --------------------------------------------------------------------------------------
def random_volumes(rng, n):
    s = Scene()
    for _ in range(n):
        kind = rng.integers(3)
        c = rng.uniform(-3, 3, 3)
        if kind == 0:
            s.add_window_volume(c - rng.uniform(0.1, 1.5, 3), c + rng.uniform(0.1, 1.5, 3))
        elif kind == 1:
            s.add_window_volume(center=c, half_extents=rng.uniform(0.1, 1.5, 3), rotation=random_rotation(rng))
        else:
            p = rng.normal(size=(12, 3))
            s.add_window_volume(points=c + hull_planes(p, strict=False)[1])
    return s


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_inside_windows_matches_reference_on_random_volumes(seed):
    rng = np.random.default_rng(seed)
    s = random_volumes(rng, 6)
    planes, spans = s.window_planes()
    pts = rng.uniform(-5, 5, (20000, 3))
    want = inside_ref(pts, planes, spans)
    assert 0 < want.sum() < len(pts)
    np.testing.assert_array_equal(inside_windows(pts, planes, spans), want)
    np.testing.assert_array_equal(inside_windows(pts, planes, spans, s.window_boxes()), want)
    # (V, 6) boxes alone; corners lie on the boundary: inside (n . x <= d); NaN: outside
    boxes = np.array([[0, 0, 0, 1, 1, 1], [2, 2, 2, 3, 4, 5]], float)
    corners = np.array([[0, 0, 0], [1, 1, 1], [3, 4, 5], [1.0000001, 0.5, 0.5], [np.nan, 0.5, 0.5]])
    np.testing.assert_array_equal(inside_windows(corners, boxes), [True, True, True, False, False])
    assert inside_windows(np.zeros((0, 3)), planes, spans).shape == (0,)
    assert not inside_windows(pts, *volume_arrays([])[:2]).any()


def test_inside_windows_bad_input():
    planes, spans, _boxes = volume_arrays([])
    with pytest.raises(ValueError, match=r"points must have shape \(N, 3\)"):
        inside_windows(np.zeros((3, 2)), planes, spans)
    with pytest.raises(ValueError, match="planes must have shape"):
        inside_windows(np.zeros((3, 3)), np.zeros((2, 3)), np.zeros((1, 2), np.int64))
    with pytest.raises(ValueError, match="spans must index"):
        inside_windows(np.zeros((3, 3)), np.zeros((2, 4)), np.array([[1, 5]]))
    with pytest.raises(ValueError, match="without spans"):
        inside_windows(np.zeros((3, 3)), np.zeros((2, 4)))
    with pytest.raises(ValueError, match="planes contain NaN"):
        inside_windows(np.zeros((3, 3)), np.full((1, 4), np.nan), np.array([[0, 1]]))


def clear_ref(shape, lo, h, planes, spans):
    """Reference of clear_window_voxels: the voxels whose centres (lo + ijk + 0.5) h lie inside, (S) bool."""
    idx = np.indices(shape).reshape(3, -1).T
    centres = (np.asarray(lo) + idx + 0.5) * h
    return inside_ref(centres, planes, spans).reshape(shape)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_clear_window_voxels_matches_reference_on_random_slabs(seed):
    rng = np.random.default_rng(seed)
    s = random_volumes(rng, 4)
    planes, spans = s.window_planes()
    h = float(rng.choice([0.25, 0.5, 0.3]))
    lo = rng.integers(-14, 2, 3)
    shape = tuple(rng.integers(3, 20, 3))
    alpha = rng.random(shape).astype(np.float32)
    emission, albedo, normal = (rng.random(shape + (3,)).astype(np.float32) + 0.1 for _ in range(3))
    gone = clear_ref(shape, lo, h, planes, spans)
    a0, em0 = alpha.copy(), emission.copy()
    n = clear_window_voxels(alpha, emission, albedo, normal, lo, h, planes, spans, s.window_boxes())
    np.testing.assert_array_equal(alpha, np.where(gone, 0.0, a0))
    assert n == gone.sum()
    assert np.all(emission[gone] == 0) and np.all(albedo[gone] == 0) and np.all(normal[gone] == 0)
    np.testing.assert_array_equal(emission[~gone], em0[~gone])
    # a slab far from every volume: untouched, nothing visited
    a2 = np.ones((4, 4, 4), np.float32)
    e2 = np.ones((4, 4, 4, 3), np.float32)
    assert clear_window_voxels(a2, e2, e2.copy(), e2.copy(), (1000, 0, 0), h, planes, spans, s.window_boxes()) == 0
    assert a2.min() == 1.0


# -- voxelization ---------------------------------------------------------------------------------
def wall_scene():
    """A 1.5 m high wall at x = 1.1 (voxels x = 4 at 0.25 m) on a ground plane at y = 0.1."""
    s = Scene()
    s.add_mesh([[-20, 0.1, -20], [20, 0.1, -20], [20, 0.1, 20], [-20, 0.1, 20]], [[0, 3, 2], [0, 2, 1]])
    s.add_mesh([[1.1, 0, -3], [1.1, 1.5, -3], [1.1, 1.5, 3], [1.1, 0, 3]], [[0, 1, 2], [0, 2, 3]],
               emission=(1.0, 1.0, 1.0))
    s.sun = clipgi.Sun.from_angles(40.0, 0.0, irradiance=5.0)
    return s


WINDOW_LO, WINDOW_HI = np.array([0.8, 0.5, -0.6]), np.array([1.3, 1.05, 0.4])  # centres x .875 1.125, y .625 .875, 4 z


def filled(scene):
    v = VoxelVolume(CFG)
    fill_slabs(v, scene, v.clipmap.recenter((0.1, 0.6, 0.1)), lighting_args(scene, CFG))
    return v


def cell_centres(v, c=0):
    """World centres (C, nx, ny, nz, 3) of the voxels of cascade c, indexed like storage."""
    o, h, r = v.clipmap.origins[c], v.clipmap.cell_sizes[c], v.resolution
    w = [o[a] + np.mod(np.arange(r[a]) - o[a], r[a]) for a in range(3)]  # world cell of each storage index
    g = np.stack(np.meshgrid(*w, indexing="ij"), -1)
    return (g + 0.5) * h


def test_voxelization_leaves_window_volumes_empty_and_the_rest_unchanged():
    plain = filled(wall_scene())
    s = wall_scene()
    s.add_window_volume(WINDOW_LO, WINDOW_HI)
    win = filled(s)
    for c in range(CFG.voxel_cascades):
        centres = cell_centres(win, c).reshape(-1, 3)
        inside = ((centres >= WINDOW_LO) & (centres <= WINDOW_HI)).all(1).reshape(win.alpha[c].shape)
        if c == 0:
            assert inside.sum() == 2 * 2 * 4 and (plain.alpha[0][inside] == 255).sum() == 2 * 4  # 8 wall voxels
        assert not win.alpha[c][inside].any() and not win.radiance[c][inside].any()
        np.testing.assert_array_equal(win.alpha[c][~inside], plain.alpha[c][~inside])
    # the wall is emissive (lit as an area light above; as voxel emission here): none inside the window
    tables = []
    for scene in (wall_scene(), s):
        v = VoxelVolume(CFG)
        for slab in v.clipmap.recenter((0.1, 0.6, 0.1)):
            voxelize_slab(v, scene, slab, scene_geometry(scene, CFG), emissive=True)
        cells = v.emissive_cells
        centres = (cells[:, 1:] + 0.5) * v.clipmap.cell_sizes[cells[:, 0]][:, None]
        tables.append(((centres >= WINDOW_LO) & (centres <= WINDOW_HI)).all(1).sum())
    assert tables == [8, 0]


def test_adding_and_removing_a_window_volume_revoxelizes_through_the_change_log():
    s = wall_scene()
    v = filled(s)
    w = cell_centres(v).reshape(-1, 3)
    inside = ((w >= WINDOW_LO) & (w <= WINDOW_HI)).all(1).reshape(v.alpha[0].shape)
    before = v.alpha.copy()
    r = s.revision
    wid = s.add_window_volume(WINDOW_LO, WINDOW_HI)
    args = lighting_args(s, CFG)
    assert revoxelize_changes(v, s, r, args)
    assert not v.alpha[0][inside].any() and (before[0][inside] == 255).sum() == 8
    r = s.revision
    s.remove(wid)
    revoxelize_changes(v, s, r, args)
    np.testing.assert_array_equal(v.alpha, before)
