"""Conservative triangle voxelization: coverage rules, power of emitters, leak-free thin walls, and the numba
kernels against plain NumPy references (SAT with all 13 axes, Sutherland-Hodgman clipping)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clipgi.config import preset
from clipgi.scene import Scene, Texture
from clipgi.trace.voxel_march import trace_transmittance
from clipgi.voxels import voxelize as vox
from clipgi.voxels.fill import fill_slabs
from clipgi.voxels.geometry import SceneGeometry
from clipgi.voxels.lighting import lighting_args
from clipgi.voxels.volume import VoxelVolume
from clipgi.voxels.voxelize import finalize

BOX_AXES = np.eye(3)


# -- NumPy references -----------------------------------------------------------------------------
def tri_box_overlap(tri, centre, half):
    """Reference SAT: the triangle and the cube overlap unless one of the 13 axes separates them."""
    v = np.asarray(tri, float) - np.asarray(centre, float)
    e = [v[1] - v[0], v[2] - v[1], v[0] - v[2]]
    axes = list(BOX_AXES) + [np.cross(e[0], e[1])] + [np.cross(a, ed) for a in BOX_AXES for ed in e]
    for ax in axes:
        if np.allclose(ax, 0):
            continue
        p = v @ ax
        r = half * np.abs(ax).sum()
        if p.min() > r or p.max() < -r:
            return False
    return True


def clip_polygon_box(poly, lo, hi):
    poly = [np.asarray(p, float) for p in poly]
    for axis in range(3):
        for upper in (False, True):
            b = hi[axis] if upper else lo[axis]
            out = []
            for i in range(len(poly)):
                p, q = poly[i], poly[(i + 1) % len(poly)]
                sp = (b - p[axis]) if upper else (p[axis] - b)
                sq = (b - q[axis]) if upper else (q[axis] - b)
                if sp >= 0:
                    out.append(p)
                if (sp >= 0) != (sq >= 0):
                    out.append(p + sp / (sp - sq) * (q - p))
            poly = out
            if len(poly) < 3:
                return []
    return poly


def polygon_area(poly):
    if len(poly) < 3:
        return 0.0
    s = np.zeros(3)
    for i in range(1, len(poly) - 1):
        s += np.cross(poly[i] - poly[0], poly[i + 1] - poly[0])
    return 0.5 * np.linalg.norm(s)


def plane_section_area(n, p, lo, h):
    """Reference cross-section: clip a big square of the plane to the cube."""
    n = np.asarray(n, float) / np.linalg.norm(n)
    c = np.asarray(lo, float) + 0.5 * h
    q = c - ((c - p) @ n) * n
    a = np.eye(3)[np.argmin(np.abs(n))]
    u = np.cross(n, a)
    u /= np.linalg.norm(u)
    w = np.cross(n, u)
    sq = [q + h * (su * u + sw * w) for su, sw in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    return polygon_area(clip_polygon_box(sq, lo, np.asarray(lo) + h))


def behind(tri, h):
    """The triangle moved BEHIND_SHIFT voxels against its normal (faces on grid planes bin behind them)."""
    n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
    return tri - n / np.linalg.norm(n) * vox.BEHIND_SHIFT * h


def voxelize(tris, h, lo, hi):
    """Reference for clipgi.voxels.voxelize.voxelize on untextured opaque triangles: (coverage, area) dicts."""
    cov, area = {}, {}
    for tri in tris:
        tri = np.asarray(tri, float)
        n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
        if np.linalg.norm(n) < 1e-15:
            continue
        tri = behind(tri, h)
        first = np.floor(tri.min(axis=0) / h).astype(int)
        last = np.maximum(np.ceil(tri.max(axis=0) / h).astype(int) - 1, first)
        for w in np.ndindex(*(last - first + 1)):
            w = tuple(np.asarray(w) + first)
            if any(w[a] < lo[a] or w[a] >= hi[a] for a in range(3)):
                continue
            blo = np.asarray(w) * h
            if not tri_box_overlap(tri, blo + h / 2, h / 2 * (1 + 1e-9)):
                continue
            a = polygon_area(clip_polygon_box(list(tri), blo, blo + h))
            if a <= 1e-9 * h * h:
                continue
            sec = plane_section_area(n, tri[0], blo, h)
            cov[w] = cov.get(w, 0.0) + min(a / sec, 1.0)
            area[w] = area.get(w, 0.0) + a
    return cov, area


# -- helpers --------------------------------------------------------------------------------------
def gather(scene, lo=(-100, -100, -100), hi=(100, 100, 100)):
    return SceneGeometry(scene).gather(lo, hi)


def quad(p0, u, v):
    p0, u, v = (np.asarray(x, float) for x in (p0, u, v))
    return np.array([p0, p0 + u, p0 + u + v, p0 + v]), np.array([[0, 1, 2], [0, 2, 3]])


def add_box(scene, lo, hi, **kw):
    """A closed axis-aligned box (12 triangles)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    c = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    f = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6], [0, 2, 6],
         [0, 6, 4], [1, 5, 7], [1, 7, 3]]
    return scene.add_mesh(c, f, **kw)


# -- tests ----------------------------------------------------------------------------------------
def test_triangle_inside_one_voxel_touches_only_it():
    s = Scene()
    h = 0.25
    s.add_mesh([[0.30, 0.30, 0.30], [0.40, 0.32, 0.31], [0.33, 0.45, 0.36]], [[0, 1, 2]])
    b = vox.voxelize(gather(s), h, (-2, -2, -2), (4, 4, 4))
    alpha, albedo, _, normal = finalize(b)
    assert np.count_nonzero(alpha) == 1
    i = tuple(np.argwhere(alpha > 0)[0])
    assert i == (3, 3, 3)  # world cell (1, 1, 1)
    tri = s.meshes[1].vertices.astype(float)
    area = 0.5 * np.linalg.norm(np.cross(tri[1] - tri[0], tri[2] - tri[0]))
    np.testing.assert_allclose(b.area[i], area, rtol=1e-6)
    assert 0 < alpha[i] < 0.2
    np.testing.assert_allclose(albedo[i], 0.8, rtol=1e-6)
    assert abs(np.linalg.norm(normal[i]) - 1) < 1e-5


@pytest.mark.parametrize("y", [0.0, 0.5, 0.6])
def test_axis_aligned_face_quad_gives_alpha_one_in_one_layer(y):
    h = 0.25
    s = Scene()
    v, f = quad((0.25, y, 0.5), (0.25, 0, 0), (0, 0, 0.25))  # exactly one voxel face (on a grid plane or not)
    s.add_mesh(v, f)
    b = vox.voxelize(gather(s), h, (-4, -4, -4), (4, 4, 4))
    alpha = finalize(b)[0]
    assert np.count_nonzero(alpha) == 1
    np.testing.assert_allclose(alpha.max(), 1.0, rtol=1e-6)
    i = np.argwhere(alpha > 0)[0] + np.array([-4, -4, -4])
    assert tuple(i) == (1, math.floor(y / h), 2)


def test_matches_numpy_reference_and_is_conservative():
    """Coverage and area equal the NumPy reference; every voxel the triangle overlaps with positive area (SAT
    with the box shrunk a little) is marked, and every marked voxel overlaps (SAT with the box grown)."""
    rng = np.random.default_rng(3)
    h = 0.25
    tris = rng.random((25, 3, 3)) * 1.5 - 0.2
    tris[:5] = tris[:5, :1] + (tris[:5] - tris[:5, :1]) * 0.1  # a few small ones
    s = Scene()
    s.add_mesh(tris.reshape(-1, 3), np.arange(len(tris) * 3).reshape(-1, 3))
    lo, hi = (-2, -2, -2), (8, 8, 8)
    b = vox.voxelize(gather(s), h, lo, hi)
    ref_cov, ref_area = voxelize(tris, h, lo, hi)
    marked = {tuple(w + np.asarray(lo)) for w in np.argwhere(b.coverage > 0)}
    assert marked == set(ref_cov)
    for w, c in ref_cov.items():
        i = tuple(np.asarray(w) - np.asarray(lo))
        np.testing.assert_allclose(b.coverage[i], c, rtol=1e-4, atol=1e-6)  # float32 sums
        np.testing.assert_allclose(b.area[i], ref_area[w], rtol=1e-4, atol=1e-8)
    tris = np.array([behind(t, h) for t in tris])
    tlo, thi = tris.min(axis=1), tris.max(axis=1)
    for w in np.ndindex(*(np.asarray(hi) - np.asarray(lo))):
        wc = np.asarray(w) + np.asarray(lo)
        centre = (wc + 0.5) * h
        near = tris[np.all((thi >= centre - h) & (tlo <= centre + h), axis=1)]  # bbox pre-cull
        hit = any(tri_box_overlap(t, centre, h / 2 * (1 - 1e-6)) for t in near)
        grown = any(tri_box_overlap(t, centre, h / 2 * (1 + 1e-6)) for t in near)
        if hit:
            assert tuple(wc) in marked
        if tuple(wc) in marked:
            assert grown
    print(f"conservative: {len(marked)} voxels marked by 25 triangles")


@pytest.mark.parametrize("cell", [0.005, 0.007, 0.01])
def test_cornell_light_keeps_its_power(cell):
    """Sum over voxels of premultiplied emitted radiance x h^2 = quad area x emission (130 x 105 mm)."""
    s = Scene()
    e = 17.0
    v, f = quad((0.213, 0.5487, 0.227), (0.130, 0, 0), (0, 0, 0.105))
    s.add_mesh(v, f, emission=(e, e, e), albedo=0.78)
    lo = np.floor(np.array([0.15, 0.50, 0.15]) / cell).astype(int)
    hi = np.ceil(np.array([0.40, 0.60, 0.40]) / cell).astype(int)
    _, _, emission, _ = finalize(vox.voxelize(gather(s), cell, lo, hi))
    power = emission[..., 0].sum() * cell * cell
    ratio = power / (0.130 * 0.105 * e)
    print(f"light at {cell * 1000:.0f} mm voxels: power ratio {ratio:.5f}")
    assert abs(ratio - 1) < 0.03


def test_tilted_emitter_keeps_its_power_and_crossing_voxels_are_opaque():
    s = Scene()
    e = 5.0
    ang = math.radians(33)
    v, f = quad((0.02, 0.03, 0.01), (0.9 * math.cos(ang), 0.9 * math.sin(ang), 0), (0, 0.1, 0.8))
    s.add_mesh(v, f, emission=(e, e, e))
    h = 0.05
    b = vox.voxelize(gather(s), h, (-5, -5, -5), (25, 25, 25))
    alpha, _, emission, _ = finalize(b)
    area = np.linalg.norm(np.cross(v[1] - v[0], v[3] - v[0]))
    ratio = emission[..., 0].sum() * h * h / (area * e)
    print(f"tilted emitter power ratio {ratio:.5f}; alpha-weighted area ratio "
          f"{alpha.sum() * h * h / area:.3f} (what alpha-premultiplying would give)")
    assert abs(ratio - 1) < 1e-3
    assert np.isclose(np.percentile(alpha[alpha > 0], 50), 1.0)  # most touched voxels are crossed: opaque


@pytest.mark.parametrize("angle_deg", [0.0, 27.0])
def test_thin_wall_leaks_no_ray(angle_deg):
    """A closed 10 cm wall at 0.25 m voxels: every ray from one side to the other is blocked."""
    cfg = preset("medium", voxel_resolution=(32, 16, 32), voxel_cascades=1)
    s = Scene()
    c, sn = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    rot = np.array([[c, 0, sn, 0], [0, 1, 0, 0], [-sn, 0, c, 0], [0, 0, 0, 1]])
    rot[:3, 3] = [0.37, 0.0, 0.11]
    add_box(s, (-0.05, -1.5, -3.0), (0.05, 1.5, 3.0), transform=rot)
    vol = VoxelVolume(cfg)
    fill_slabs(vol, s, vol.clipmap.recenter((0.0, 0.0, 0.0)), lighting_args(s, cfg))
    rng = np.random.default_rng(int(angle_deg))
    n = 2000
    local_a = np.stack([np.full(n, -1.2), rng.uniform(-1, 1, n), rng.uniform(-2, 2, n), np.ones(n)], 1)
    local_b = np.stack([np.full(n, 1.2), rng.uniform(-1, 1, n), rng.uniform(-2, 2, n), np.ones(n)], 1)
    a, b = (local_a @ rot.T)[:, :3], (local_b @ rot.T)[:, :3]
    d = b - a
    T = trace_transmittance(vol, a, d, t_max=float(np.linalg.norm(d, axis=1).max()))
    print(f"wall at {angle_deg} deg: max transmittance {T.max():.3g} over {n} rays")
    assert T.max() <= cfg.transmittance_cutoff


def test_textures_albedo_and_alpha_cutoff():
    h = 0.25
    # 2x2 texture: left half red opaque, right half green with alpha 0 (cut out)
    px = np.zeros((2, 2, 4), np.float32)
    px[:, 0] = [1, 0, 0, 1]
    px[:, 1] = [0, 1, 0, 0]
    tex = Texture(px)
    s = Scene()
    v, f = quad((0, 0.1, 0), (1.0, 0, 0), (0, 0, 1.0))
    s.add_mesh(v, f, uvs=[[0, 0], [1, 0], [1, 1], [0, 1]], texture=tex, albedo=(0.5, 0.5, 0.5), alpha_cutoff=0.5)
    b = vox.voxelize(gather(s), h, (0, 0, 0), (4, 1, 4))
    alpha, albedo, _, _ = finalize(b)
    np.testing.assert_allclose(alpha[:2, 0, :], 1.0, rtol=1e-6)  # x < 0.5: texels kept
    assert np.all(alpha[2:, 0, :] == 0)  # x > 0.5: cut out
    np.testing.assert_allclose(albedo[0, 0, 0], [0.5, 0, 0], atol=1e-6)
    # without a cutoff, texel alpha scales coverage (blend): the right half has alpha 0 -> empty too
    s2 = Scene()
    s2.add_mesh(v, f, uvs=[[0, 0], [1, 0], [1, 1], [0, 1]], texture=tex, opacity=0.5)
    alpha2 = finalize(vox.voxelize(gather(s2), h, (0, 0, 0), (4, 1, 4)))[0]
    np.testing.assert_allclose(alpha2[:2, 0, :], 0.5, rtol=1e-6)


def test_geometry_culls_items_and_caches_world_triangles():
    s = Scene()
    v, f = quad((0, 0, 0), (1, 0, 0), (0, 0, 1))
    m = s.add_mesh(v, f)
    for k in range(50):
        t = np.eye(4)
        t[:3, 3] = [3.0 * k, 0, 0]
        s.add_instance(m, t)
    g = SceneGeometry(s)
    ts = g.gather((2.9, -1, -1), (7.1, 1, 1))
    xs = sorted({float(x) for x in ts.vertices[:, :, 0].min(axis=1)})
    assert xs == [3.0, 6.0] and ts.count == 4
    n_cached = len(g._cache)
    ts2 = g.gather((2.9, -1, -1), (7.1, 1, 1))
    assert len(g._cache) == n_cached and np.array_equal(ts.vertices, ts2.vertices)
    # moving an instance (new transform) invalidates its cache entry
    inst = next(iter(s.instances))
    t = np.eye(4)
    t[:3, 3] = [100.0, 0, 0]
    old = s.instances[inst].transform.copy()
    s.instances[inst].transform = t
    s.mark_moved(inst, old)
    assert g.gather((100.2, -1, -1), (100.8, 1, 1)).count == 2
    assert g.gather((-0.5, -1, -1), (0.5, 1, 1)).count == 2  # the mesh itself at the origin stays


def test_bad_input():
    s = Scene()
    with pytest.raises(ValueError, match="cell_size"):
        vox.voxelize(gather(s), 0.0, (0, 0, 0), (1, 1, 1))
    with pytest.raises(ValueError, match="empty cell box"):
        vox.voxelize(gather(s), 0.25, (0, 0, 0), (0, 1, 1))


def finalize_reference(buffers):
    """Plain NumPy twin of clipgi.voxels.voxelize.finalize."""
    from clipgi.voxels.voxelize import SHEET_WEAK_NORMAL

    cov = buffers.coverage
    alpha = np.clip(cov, 0.0, 1.0)
    alpha = np.where(cov > 0.0, np.maximum(alpha, 1.0 / 255.0), 0.0)
    area = buffers.area[..., None].astype(np.float64)
    safe = np.where(area > 0.0, area, 1.0)
    albedo = np.where(area > 0.0, buffers.albedo_sum / safe, 0.0)
    emission = buffers.emission_sum / (buffers.cell_size ** 2)
    mean = np.where(area > 0.0, buffers.normal_sum[..., :3] / safe, 0.0)
    strong = np.linalg.norm(mean, axis=-1, keepdims=True) >= 0.5
    axis = np.argmax(buffers.normal_sum[..., 3:], axis=-1)
    sheet = np.eye(3)[axis] * SHEET_WEAK_NORMAL * (area > 0.0)
    return alpha, albedo, emission, np.where(strong, mean, sheet)


def test_finalize_kernel_matches_numpy_reference():
    """Random accumulators with empty voxels, over-full coverage, cancelling sheets (ties in |n| included)."""
    from clipgi.voxels.voxelize import SlabBuffers

    rng = np.random.default_rng(5)
    b = SlabBuffers.empty(0, (0, 0, 0), (7, 5, 9), 0.3)
    shape = b.coverage.shape
    b.coverage[...] = np.where(rng.random(shape) < 0.3, 0.0, rng.uniform(0.0, 1.6, shape))
    b.area[...] = np.where(b.coverage > 0, rng.uniform(0.01, 0.2, shape), 0.0)
    b.albedo_sum[...] = rng.random(shape + (3,)) * b.area[..., None]
    b.emission_sum[...] = rng.random(shape + (3,)) * (rng.random(shape + (1,)) < 0.1)
    b.normal_sum[..., :3] = rng.normal(0, 1, shape + (3,)) * b.area[..., None] * rng.uniform(0, 1.5, shape + (1,))
    b.normal_sum[..., 3:] = np.abs(rng.normal(0, 1, shape + (3,)))
    b.normal_sum[0, 0, :, 3:] = 1.0  # ties: the first axis wins
    got, want = finalize(b), finalize_reference(b)
    for g, w in zip(got, want):
        assert g.dtype == np.float32
        np.testing.assert_allclose(g, w, rtol=1e-5, atol=1e-6)
