"""Voxel ray marching: the numba DDA against an independent NumPy reference (all plane crossings of the ray,
sorted; each interval's cell found from its midpoint), on random toroidal volumes with 2 cascades."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from clipgi.config import preset
from clipgi.packing import decode_rgb9e5_array, encode_rgb9e5_array
from clipgi.trace.voxel_march import trace_rays, trace_transmittance
from clipgi.voxels.volume import VoxelVolume

CUTOFF = 0.05
SKY = np.array([[[0.3, 0.5, 0.7]]], np.float32)


# -- NumPy reference ------------------------------------------------------------------------------
def _box_exit(o, d, lo, hi, t):
    """Largest t' >= t with o + t' d still in [lo, hi] (slab method)."""
    t_exit = math.inf
    for a in range(3):
        if d[a] > 0:
            t_exit = min(t_exit, (hi[a] - o[a]) / d[a])
        elif d[a] < 0:
            t_exit = min(t_exit, (lo[a] - o[a]) / d[a])
    return max(t_exit, t)


def _inside(p, c, origins, h, res):
    g = np.floor(p / h[c]).astype(np.int64) - origins[c]
    return bool(np.all((g >= 0) & (g < res)))


def march_ray(o, d, t_max, radiance, alpha, origins, cell_sizes, res, sky, cutoff, start_cascade, hop_cells=math.inf):
    """Reference: (r, g, b, T_before_sky, t_hit) with the semantics of clipgi.trace.voxel_march.march_ray."""
    o, d = np.asarray(o, float), np.asarray(d, float)
    L = decode_rgb9e5_array(radiance).astype(np.float64)
    C = np.zeros(3)
    T, t_hit, t = 1.0, math.inf, 0.0
    c = start_cascade
    while c < len(cell_sizes) and not _inside(o, c, origins, cell_sizes, res):
        c += 1
    while c < len(cell_sizes):
        h = cell_sizes[c]
        lo, hi = origins[c] * h, (origins[c] + res) * h
        t_exit = _box_exit(o, d, lo, hi, t)
        ts = [t, t_exit]
        for a in range(3):
            if d[a] != 0:
                k = np.arange(math.floor(lo[a] / h), math.ceil(hi[a] / h) + 1)
                tk = (k * h - o[a]) / d[a]
                ts += tk[(tk > t) & (tk < t_exit)].tolist()
        ts = np.unique(ts)
        t_hop = hop_cells * h if c < len(cell_sizes) - 1 else math.inf
        t_next = t_exit  # where the walk goes on in the next cascade
        for t0, t1 in itertools.pairwise(ts):
            if t0 >= t_max:
                return (*(C + T * sky[0, 0]), T, t_hit)
            if t0 >= t_hop:  # level of detail: the first cell entered at or past the hop distance
                t_next = t0
                break
            w = np.floor((o + d * 0.5 * (t0 + t1)) / h).astype(np.int64)
            q = np.mod(w, res)
            a = alpha[c, q[0], q[1], q[2]] / 255.0
            if a > 0:
                C = C + T * L[c, q[0], q[1], q[2]]
                T *= 1 - a
                if T < 0.5 and t_hit == math.inf:
                    t_hit = t0
                if T < cutoff:
                    return (*C, 0.0, t_hit)
        t = t_next
        c += 1
        while c < len(cell_sizes) and not _inside(o + d * (t + 1e-7 * cell_sizes[min(c, len(cell_sizes) - 1)]), c,
                                                  origins, cell_sizes, res):
            c += 1
    return (*(C + T * sky[0, 0]), T, t_hit)


def transmittance_ray(o, d, t_max, alpha, origins, cell_sizes, res, cutoff, start_cascade):
    rad = np.zeros(alpha.shape, np.uint32)
    return march_ray(o, d, t_max, rad, alpha, origins, cell_sizes, res, SKY, cutoff, start_cascade)[3]


def closing_axis(c, w, alpha, origins, res, full_axes):
    """Reference: None (not closing), -1 (every axis full), or the one axis not full."""
    def opaque(u):
        g = np.asarray(u) - origins[c]
        if np.any(g < 0) or np.any(g >= res):
            return False
        q = np.mod(u, res)
        return alpha[c, q[0], q[1], q[2]] == 255
    if not opaque(w):
        return None
    e = np.eye(3, dtype=np.int64)
    full = [opaque(w + e[a]) and opaque(w - e[a]) for a in range(3)]
    if sum(full) < full_axes:
        return None
    return full.index(False) if sum(full) == 2 else -1


def closed_opening_ray(o, d, t_max, c, alpha, origins, cell_sizes, res, full_axes):
    """Reference: the voxels of cascade c along the ray from every boundary crossing (midpoints of the sorted
    crossings), the box's exit ending the walk; True at a closing voxel after the first empty one, if every axis of
    it is full or the ray crosses its mid-plane across the open axis inside it."""
    o, d = np.asarray(o, float), np.asarray(d, float)
    h = cell_sizes[c]
    lo, hi = origins[c] * h, (origins[c] + res) * h
    t_end = _box_exit(o, d, lo, hi, 0.0)
    ts = [0.0, t_end]
    for a in range(3):
        if d[a] != 0:
            k = np.arange(math.floor(lo[a] / h) - 1, math.ceil(hi[a] / h) + 2)
            tk = (k * h - o[a]) / d[a]
            ts += tk[(tk > 0) & (tk < t_end)].tolist()
    left = False
    for t0, t1 in itertools.pairwise(np.unique(ts)):
        if t0 >= t_max:
            return False
        if not _inside(o + d * 0.5 * (t0 + t1), c, origins, cell_sizes, res):
            return False
        w = np.floor((o + d * 0.5 * (t0 + t1)) / h).astype(np.int64)
        q = np.mod(w, res)
        if alpha[c, q[0], q[1], q[2]] == 0:
            left = True
            continue
        a = closing_axis(c, w, alpha, origins, res, full_axes) if left else None
        if a == -1:
            return True
        if a is not None:
            if d[a] == 0:
                return True
            t_mid = ((w[a] + 0.5) * h - o[a]) / d[a]
            if t0 <= t_mid <= t1:
                return True
    return False


# -- fixtures -------------------------------------------------------------------------------------
def random_volume(seed, density=0.15, centre=(-13.3, -2.1, 7.7)):
    cfg = preset("medium", voxel_resolution=(16, 8, 16), voxel_cascades=2, transmittance_cutoff=CUTOFF)
    v = VoxelVolume(cfg)
    v.clipmap.recenter(centre)
    rng = np.random.default_rng(seed)
    occ = rng.random(v.alpha.shape) < density
    v.alpha[:] = np.where(occ, rng.integers(1, 256, v.alpha.shape), 0).astype(np.uint8)
    v.radiance[:] = encode_rgb9e5_array(rng.random(v.alpha.shape + (3,)) * 2.0) * occ
    return v, rng


def random_rays(v, rng, n):
    """n rays from uniform points of cascade 0's box along uniform unit directions."""
    lo, hi = v.clipmap.bounds(0)
    o = lo + rng.random((n, 3)) * (hi - lo)
    d = rng.normal(size=(n, 3))
    return o, d / np.linalg.norm(d, axis=1, keepdims=True)


def reference_many(v, o, d, t_max, start=0, hop_cells=math.inf):
    rad, alpha, org, cs, res = v.kernel_args()
    return np.array([march_ray(o[i], d[i], t_max, rad, alpha, org, cs, res, SKY, CUTOFF, start, hop_cells)
                     for i in range(len(o))])


def assert_match(got, ref):
    np.testing.assert_allclose(got[:, :4], ref[:, :4], rtol=1e-9, atol=1e-9)
    same_inf = np.isinf(got[:, 4]) == np.isinf(ref[:, 4])
    assert same_inf.all()
    fin = ~np.isinf(ref[:, 4])
    np.testing.assert_allclose(got[fin, 4], ref[fin, 4], rtol=1e-9, atol=1e-9)


# -- tests ----------------------------------------------------------------------------------------
def test_random_rays_match_reference_across_cascades_and_wrap():
    v, rng = random_volume(1)
    n = 300
    o, d = random_rays(v, rng, n)
    t_max = 30.0
    got = trace_rays(v, o, d, SKY, t_max=t_max)
    ref = reference_many(v, o, d, t_max)
    assert_match(got, ref)
    assert (v.clipmap.origins % v.resolution != 0).any() and (v.clipmap.origins < 0).any()
    print(f"random: {n} rays, hits {(ref[:, 3] == 0).mean():.2f}, partial {((ref[:, 3] > 0) & (ref[:, 3] < 1)).mean():.2f}")


def test_level_of_detail_hop_matches_reference():
    """hop_cells: the walk leaves the fine cascade at the first cell entered at or past hop_cells cells (the
    original's 3 m hop); random sparse rays and a voxel only the fine cascade holds, beyond the hop."""
    v, rng = random_volume(5, density=0.03)
    o, d = random_rays(v, rng, 200)
    for hop in (1.0, 2.5, 4.0):
        assert_match(trace_rays(v, o, d, SKY, t_max=30.0, hop_cells=hop), reference_many(v, o, d, 30.0, 0, hop))
    # one opaque fine voxel 3 cells ahead: hit without the hop, passed over (coarse cascade empty) with hop 2
    v.alpha[:] = 0
    v.radiance[:] = 0
    h = v.clipmap.cell_sizes[0]
    c0 = (v.clipmap.origins[0] + v.resolution // 2) * h + 0.5 * h  # a fine cell centre, deep in cascade 0
    q = np.mod(np.floor(c0 / h).astype(np.int64) + [3, 0, 0], v.resolution)
    v.alpha[0, q[0], q[1], q[2]] = 255
    ray = (c0[None], np.array([[1.0, 0.0, 0.0]]))
    assert trace_rays(v, *ray, SKY, t_max=10.0)[0, 3] == 0.0
    assert trace_rays(v, *ray, SKY, t_max=10.0, hop_cells=2.0)[0, 3] == 1.0
    with pytest.raises(ValueError):
        trace_rays(v, *ray, SKY, hop_cells=0.0)


def occupied_bounds(alpha, origins, res):
    """Reference of voxel_march.occupied_bounds: world-cell bounds of the alpha > 0 voxels per cascade."""
    out = np.zeros((alpha.shape[0], 6), np.int64)
    for c in range(alpha.shape[0]):
        w = [origins[c, a] + np.arange(res[a]) for a in range(3)]
        occ = alpha[c][np.ix_(*[np.mod(w[a], res[a]) for a in range(3)])] > 0  # in world order
        if not occ.any():
            out[c] = np.concatenate([origins[c] + res, origins[c] - 1])
            continue
        idx = np.argwhere(occ)
        out[c] = np.concatenate([origins[c] + idx.min(0), origins[c] + idx.max(0)])
    return out


def test_occupied_bounds_match_reference_and_rays_past_them_skip_to_the_next_cascade():
    """The marcher leaves a cascade once a ray is past its occupied bounds for good: same results as the
    plain walk (the NumPy reference knows nothing of the bounds) on clusters of voxels, wrapped storage and
    an empty cascade."""
    from clipgi.trace.voxel_march import occupied_bounds as kernel_occupied_bounds

    for seed in range(3):
        v, rng = random_volume(10 + seed, density=0.0)
        org, res = v.clipmap.origins, v.resolution
        for c in range(v.cascades if seed < 2 else 1):  # seed 2: the coarse cascade stays empty
            lo = rng.integers(0, res - 3)
            size = rng.integers(1, 4, 3)
            w = org[c] + lo + np.stack(np.meshgrid(*[np.arange(k) for k in size], indexing="ij"), -1).reshape(-1, 3)
            q = np.mod(w, res)
            v.alpha[c, q[:, 0], q[:, 1], q[:, 2]] = rng.integers(100, 256, len(q))
            v.radiance[c, q[:, 0], q[:, 1], q[:, 2]] = encode_rgb9e5_array(rng.random((len(q), 3)))
        np.testing.assert_array_equal(kernel_occupied_bounds(v.alpha, org, res), occupied_bounds(v.alpha, org, res))
        n = 300
        o, d = random_rays(v, rng, n)
        d[: n // 10, 1:] = 0.0  # axis-aligned rays: past the bounds on one axis, never inside on the others
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        ref = reference_many(v, o, d, 30.0)
        assert_match(trace_rays(v, o, d, SKY, t_max=30.0), ref)
        assert (ref[:, 3] < 1).sum() > 5  # some rays do hit the clusters


def test_occupied_bounds_on_rows_not_a_multiple_of_eight_and_sparse_random_storage():
    """The kernel reads rows 8 voxels at a time where rz allows it and one at a time otherwise: both equal the
    reference, for random origins (wrapped storage), sparse and empty cascades."""
    from clipgi.trace.voxel_march import occupied_bounds as kernel_occupied_bounds

    rng = np.random.default_rng(7)
    for res in (np.array([5, 6, 7]), np.array([8, 4, 16])):
        for density in (0.0, 0.002, 0.05):
            alpha = (rng.random((3, *res)) < density).astype(np.uint8) * rng.integers(1, 256, (3, *res)).astype(np.uint8)
            origins = rng.integers(-50, 50, (3, 3))
            np.testing.assert_array_equal(kernel_occupied_bounds(alpha, origins, res),
                                          occupied_bounds(alpha, origins, res))


def test_sparse_volume_rays_reach_the_coarse_cascade_and_sky():
    v, rng = random_volume(2, density=0.01)
    o, d = random_rays(v, rng, 200)
    got = trace_rays(v, o, d, SKY, t_max=100.0)
    ref = reference_many(v, o, d, 100.0)
    assert_match(got, ref)
    assert (ref[:, 3] > 0.5).mean() > 0.3  # many rays cross the seam and leave to the sky


def test_start_cascade_and_short_t_max():
    v, rng = random_volume(3)
    lo, hi = v.clipmap.bounds(0)
    o = lo + rng.random((100, 3)) * (hi - lo)
    d = rng.normal(size=(100, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    for start, t_max in ((1, 20.0), (0, 0.4)):
        assert_match(trace_rays(v, o, d, SKY, t_max=t_max, start_cascade=start), reference_many(v, o, d, t_max, start))


def test_grazing_axis_rays_on_cell_boundaries():
    v, rng = random_volume(4, density=0.2)
    h = v.clipmap.cell_sizes[0]
    org = v.clipmap.origins[0]
    o, d = [], []
    for k in range(60):
        axis = k % 3
        p = (org + rng.integers(1, 7, 3)).astype(float) * h  # a cell corner: on boundaries of all axes
        p[axis] += rng.random() * h
        dd = np.zeros(3)
        dd[axis] = 1.0 if k % 2 else -1.0
        o.append(p), d.append(dd)
    o, d = np.array(o), np.array(d)
    assert_match(trace_rays(v, o, d, SKY, t_max=30.0), reference_many(v, o, d, 30.0))


def test_diagonal_through_corners_is_conservative():
    """A ray exactly through voxel corners: the DDA also enters the zero-length cells at the tie (a 45-degree
    staircase of opaque voxels does not leak); the reference skips them, so T_dda <= T_ref."""
    v, _ = random_volume(5, density=0.3)
    h = v.clipmap.cell_sizes[0]
    org = v.clipmap.origins[0]
    o = np.tile((org + np.array([2, 2, 2])) * h, (4, 1)).astype(float)
    d = np.array([[1, 1, 0], [1, 1, 1], [0, 1, 1], [1, 0, -1]], float)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    got = trace_rays(v, o, d, SKY, t_max=30.0)
    ref = reference_many(v, o, d, 30.0)
    assert np.all(got[:, 3] <= ref[:, 3] + 1e-12)
    # a checkerboard staircase: voxels (i, i+1) opaque only -> the diagonal through corners (i, i) must hit
    v.alpha[:] = 0
    for i in range(7):
        q = np.mod(org + np.array([i + 1, i, 3]), v.resolution)
        v.alpha[0, q[0], q[1], q[2]] = 255
        q = np.mod(org + np.array([i, i + 1, 3]), v.resolution)
        v.alpha[0, q[0], q[1], q[2]] = 255
    o = ((org + np.array([0, 0, 3.5])) * h)[None]
    d = np.array([[1.0, 1.0, 0.0]]) / math.sqrt(2)
    assert trace_transmittance(v, o, d)[0] == 0.0


def test_opaque_slab_empty_space_sky_and_inside_start():
    v, _ = random_volume(6, density=0.0)
    h = v.clipmap.cell_sizes[0]
    org = v.clipmap.origins[0]
    o = ((org + np.array([8.5, 4.5, 1.5])) * h)[None]
    d = np.array([[0.0, 0.0, 1.0]])
    out = trace_rays(v, o, d, SKY, t_max=100.0)
    np.testing.assert_allclose(out[0, :3], SKY[0, 0], rtol=1e-6)  # empty space: all sky
    assert out[0, 3] == 1.0 and math.isinf(out[0, 4])
    q = np.mod(org + np.array([8, 4, 6]), v.resolution)
    v.alpha[0, :, :, q[2]] = 255  # an opaque slab at world z cell org+6
    v.radiance[0, :, :, q[2]] = encode_rgb9e5_array([1.0, 2.0, 3.0])
    out = trace_rays(v, o, d, SKY, t_max=100.0)
    assert out[0, 3] == 0.0
    np.testing.assert_allclose(out[0, :3], [1, 2, 3], rtol=1e-3)  # the slab's radiance, no sky
    np.testing.assert_allclose(out[0, 4], 4.5 * h, rtol=1e-9)  # entry distance of the slab
    assert trace_transmittance(v, o, d)[0] == 0.0
    # start inside the opaque slab: the first voxel counts
    o2 = ((org + np.array([3.2, 2.7, 6.5])) * h)[None]
    out = trace_rays(v, o2, -d, SKY, t_max=100.0)
    assert out[0, 3] == 0.0 and out[0, 4] == 0.0
    # t_max before the slab: a miss, sky added
    out = trace_rays(v, o, d, SKY, t_max=4.0 * h)
    assert out[0, 3] == 1.0
    np.testing.assert_allclose(out[0, :3], SKY[0, 0], rtol=1e-6)


def test_half_transparent_voxels_composite_front_to_back():
    v, _ = random_volume(7, density=0.0)
    h = v.clipmap.cell_sizes[0]
    org = v.clipmap.origins[0]
    for k, (a, L) in enumerate([(100, 1.0), (100, 4.0)]):
        q = np.mod(org + np.array([8, 4, 4 + k]), v.resolution)
        v.alpha[0, q[0], q[1], q[2]] = a
        v.radiance[0, q[0], q[1], q[2]] = encode_rgb9e5_array([L * a / 255] * 3)
    o = ((org + np.array([8.5, 4.5, 1.5])) * h)[None]
    out = trace_rays(v, o, np.array([[0.0, 0.0, 1.0]]), SKY, t_max=100.0)
    a = 100 / 255
    T = (1 - a) ** 2
    expect = 1.0 * a + (1 - a) * 4.0 * a + T * SKY[0, 0]
    np.testing.assert_allclose(out[0, :3], expect, rtol=2e-3)
    np.testing.assert_allclose(out[0, 3], T, rtol=1e-9)
    np.testing.assert_allclose(out[0, 4], 3.5 * h, rtol=1e-9)  # T < 0.5 after the second voxel


def test_wrap_addressing_of_a_single_voxel():
    """A voxel written at storage (w mod res) of a negative, non-aligned world cell is hit where expected."""
    v, _ = random_volume(8, density=0.0, centre=(-101.3, -7.9, 33.3))
    h = v.clipmap.cell_sizes[0]
    w = v.clipmap.origins[0] + np.array([11, 3, 5])
    q = np.mod(w, v.resolution)
    v.alpha[0, q[0], q[1], q[2]] = 255
    o = ((w + np.array([0.5, 0.5, -3.0])) * h)[None]
    out = trace_rays(v, o, np.array([[0.0, 0.0, 1.0]]), SKY, t_max=10.0)
    assert out[0, 3] == 0.0
    np.testing.assert_allclose(out[0, 4], 3.0 * h, rtol=1e-9)


def test_transmittance_matches_reference():
    v, rng = random_volume(9, density=0.05)
    lo, hi = v.clipmap.bounds(0)
    o = lo + rng.random((150, 3)) * (hi - lo)
    d = rng.normal(size=(150, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    got = trace_transmittance(v, o, d, t_max=12.0)
    _, alpha, org, cs, res = v.kernel_args()
    ref = np.array([transmittance_ray(o[i], d[i], 12.0, alpha, org, cs, res, CUTOFF, 0) for i in range(len(o))])
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)


def test_segment_transmittance_matches_reference_inside_across_the_box_and_from_solid_voxels():
    """The sampler's short-segment walk equals the reference transmittance on segments that stay in the
    cascade, leave its box (handed to the general walk), run along an axis, or start in an opaque voxel."""
    from clipgi.trace.voxel_march import segment_transmittance

    v, rng = random_volume(11, density=0.2)
    _, alpha, org, cs, res = v.kernel_args()
    o, d = random_rays(v, rng, 300)
    d[:30, 1:] = 0.0  # along x
    d[30:45, :2] = 0.0  # along z
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t_max = rng.choice([0.05, 0.4, 1.5, 6.0, 40.0], len(o))  # short segments up to ones that leave the box
    q = np.mod(np.floor(o[:20] / cs[0]).astype(np.int64), res)
    alpha[0, q[:, 0], q[:, 1], q[:, 2]] = 255  # the first 20 start in opaque voxels
    w = np.floor(o / cs[0]).astype(np.int64)
    got = np.array([segment_transmittance(*o[i], *w[i], *d[i], t_max[i], alpha, 0, org, cs, res, CUTOFF)
                    for i in range(len(o))])
    ref = np.array([transmittance_ray(o[i], d[i], t_max[i], alpha, org, cs, res, CUTOFF, 0) for i in range(len(o))])
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)
    assert np.all(got[:20] == 0.0)
    assert 0.1 < np.mean((ref > 0) & (ref < 1)) and np.mean(ref == 1.0) > 0.05  # partly and fully clear ones too
    # a start cell outside the cascade (the caller's rounding at its border) falls back to the general walk
    far = org[0] * cs[0] - 0.5 * cs[0]
    assert segment_transmittance(*far, *np.floor(far / cs[0]).astype(np.int64), 1.0, 0.0, 0.0, 2.0, alpha, 0, org,
                                 cs, res, CUTOFF) == pytest.approx(transmittance_ray(far, np.array([1.0, 0, 0]), 2.0,
                                                                                     alpha, org, cs, res, CUTOFF, 0))


def test_bad_input_is_rejected():
    v, _ = random_volume(10)
    with pytest.raises(ValueError, match="origins"):
        trace_rays(v, np.zeros((2, 2)), np.ones((2, 3)), SKY)
    with pytest.raises(ValueError, match="dirs"):
        trace_rays(v, np.zeros((2, 3)), np.zeros((2, 3)), SKY)
    with pytest.raises(ValueError, match="NaN"):
        trace_rays(v, np.full((1, 3), np.nan), np.ones((1, 3)), SKY)
    with pytest.raises(ValueError, match="t_max"):
        trace_rays(v, np.zeros((1, 3)), np.ones((1, 3)), SKY, t_max=-1)
    with pytest.raises(ValueError, match="sky_map"):
        trace_rays(v, np.zeros((1, 3)), np.ones((1, 3)), np.ones(3))
    assert trace_rays(v, np.zeros((0, 3)), np.zeros((0, 3)), SKY).shape == (0, 5)


def test_a_sheets_radiance_is_seen_from_its_own_face_only():
    """A sheet voxel (both faces of a wall thinner than it, clipgi.packing.encode_albedo) holds the radiance of
    one face, +z here: the bounce march (march_ray_bounce, config.bounce_at_hit) adds it for rays that reach the
    voxel from +z, none for rays from -z or along the sheet's plane; alpha, albedo and the hit face are the same
    from every side. A plain voxel is seen from everywhere."""
    from clipgi.packing import decode_albedo_array, encode_albedo_array
    from clipgi.trace.voxel_march import march_ray_bounce, occupied_bounds

    cfg = preset("medium", voxel_resolution=(16, 8, 16), voxel_cascades=2, transmittance_cutoff=CUTOFF)
    v = VoxelVolume(cfg)
    v.clipmap.recenter((0.3, 0.2, -0.4))
    h = v.clipmap.cell_sizes[0]
    w = v.clipmap.origins[0] + np.array([8, 4, 8])
    q = (0, *np.mod(w, v.resolution))
    v.alpha[q] = 255
    v.radiance[q] = encode_rgb9e5_array([2.0, 1.0, 0.5])
    rad, alpha, origins, cell_sizes, res = v.kernel_args()
    occ = occupied_bounds(alpha, origins, res)
    centre = (w + 0.5) * h

    def march(o, d):
        out = march_ray_bounce(*o, *d, 10.0, rad, alpha, occ, origins, cell_sizes, res, 0.0, 0.0, 0.0, CUTOFF, 0,
                               math.inf, v.albedo, True)
        return np.array(out[:3]), np.array(out[6:9]), out[10]

    for face in (4, -1):
        v.albedo[q] = encode_albedo_array([0.5, 0.5, 0.5], face)
        rho = decode_albedo_array(v.albedo[q]).reshape(3)
        for o, d, front in (((0, 0, 3 * h), (0, 0, -1), True), ((0, 0, -3 * h), (0, 0, 1), False),
                            ((0.05 * h, 0.1 * h, 3 * h), (0.02, -0.01, -1), True),
                            ((-3 * h, 0.1 * h, 0), (1, 0, 0), False)):
            d = np.array(d, float) / np.linalg.norm(d)
            L, A, hit_face = march(centre + np.array(o), d)
            expect = [2.0, 1.0, 0.5] if (front or face < 0) else [0.0, 0.0, 0.0]
            np.testing.assert_allclose(L, expect, rtol=2e-3, err_msg=f"face {face}, ray {o} -> {d}")
            np.testing.assert_allclose(A, rho, rtol=1e-6)  # the albedo composites from every side
            assert hit_face >= 0


def test_closed_opening_rays_match_reference_and_step_over_their_own_surface():
    """closed_opening_ray (the voxel tracer's gate on exact sun rays at voxels, clipgi.voxels.lighting) equals its
    reference on random voxels (runs of opaque ones), from empty and from opaque starts, and across the box."""
    from clipgi.trace.voxel_march import CLOSING_ALL, CLOSING_NONE, closed_opening_ray as kernel, closing_axis as kernel_axis

    v, rng = random_volume(5, density=0.0)
    _, alpha, org, cs, res = v.kernel_args()
    alpha[:] = np.where(rng.random(alpha.shape) < 0.6, 255, np.where(rng.random(alpha.shape) < 0.1, 128, 0))
    cells = org[0] + rng.integers(0, res, (200, 3))
    for w in cells:
        for full in (1, 2, 3):
            ref = closing_axis(0, w, alpha, org, res, full)
            assert kernel_axis(0, *w, alpha, org, res, full) == (CLOSING_NONE if ref is None else
                                                                 CLOSING_ALL if ref == -1 else ref)
    o, d = random_rays(v, rng, 400)
    d[:20, 1:] = 0.0  # along x
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t_max = rng.choice([0.3, 2.0, math.inf], len(o))
    got = np.array([kernel(*o[i], *d[i], t_max[i], 0, alpha, org, cs, res, 2) for i in range(len(o))])
    ref = np.array([closed_opening_ray(o[i], d[i], t_max[i], 0, alpha, org, cs, res, 2) for i in range(len(o))])
    np.testing.assert_array_equal(got, ref)
    assert 0.1 < got.mean() < 0.9


def test_a_closed_slab_stops_the_ray_its_edge_and_its_own_surface_do_not():
    """A slab of opaque voxels one voxel thick: a ray that starts in it (its own surface) and leaves is not stopped;
    one that crosses it from outside is, but not through its edge row (an opening's edge: both neighbours
    opaque along one axis only)."""
    from clipgi.trace.voxel_march import closed_opening_ray

    v, _ = random_volume(0, density=0.0)
    _, alpha, org, cs, res = v.kernel_args()
    h = cs[0]
    g = org[0] + res // 2  # the slab: y = g[1], x, z from the box's start to g
    for x in range(org[0, 0], g[0] + 1):
        for z in range(org[0, 2], org[0, 2] + res[2]):
            alpha[0, x % res[0], g[1] % res[1], z % res[2]] = 255
    up = np.array([0.0, 1.0, 0.0])
    inside = (np.array([g[0] - 2, g[1], g[2]]) + 0.5) * h
    below = inside - [0.0, 1.5 * h, 0.0]
    edge = np.array([g[0] + 0.5, g[1] - 1.5, g[2] + 0.5]) * h
    assert not closed_opening_ray(*inside, *up, math.inf, 0, alpha, org, cs, res, 2)
    assert closed_opening_ray(*below, *up, math.inf, 0, alpha, org, cs, res, 2)
    assert not closed_opening_ray(*edge, *up, math.inf, 0, alpha, org, cs, res, 2)
    assert not closed_opening_ray(*below, *up, 0.4 * h, 0, alpha, org, cs, res, 2)  # stops short of it
    # slanting across the slab's row next to the edge row: it crosses that voxel's mid-plane (y = (g_y + 1/2) h)
    # inside it from below the slab's middle voxels, not when it enters it past the mid-plane from the edge row
    slant = np.array([-1.0, 1.0, 0.0]) / math.sqrt(2.0)
    through = np.array([g[0] - 1 + 0.9, g[1] - 0.25, g[2] + 0.5]) * h  # at y mid x = g_x - 1 + 0.15: inside
    clip = np.array([g[0] + 1.2, g[1] - 0.25, g[2] + 0.5]) * h  # over the edge voxel (x g_x) at y mid: goes on
    assert closed_opening_ray(*through, *slant, math.inf, 0, alpha, org, cs, res, 2)
    assert not closed_opening_ray(*clip, *slant, 2.0 * h, 0, alpha, org, cs, res, 2)
