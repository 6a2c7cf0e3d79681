"""Heightmap fill, voxel lighting, slab fill / relight / revoxelize, g-buffer feedback (small volumes)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clipgi.config import preset
from clipgi.packing import decode_albedo_array, decode_rgb9e5_array, encode_albedo_array, encode_rgb9e5_array
from clipgi.probes.volume import WEIGHT_VALID, IrradianceVolume
from clipgi.scene import Heightmap, Scene, Sun
from clipgi.scene.lights import UniformSky
from clipgi.trace.sky import sky_arrays
from clipgi.voxels.feedback import feedback
from clipgi.voxels.fill import fill_slabs, light_slabs, revoxelize_box
from clipgi.voxels.heightmap_fill import fill_heightmap
from clipgi.voxels.lighting import (
    NORMAL_ISOTROPIC,
    NORMAL_ONE_SIDED,
    NORMAL_TWO_SIDED,
    alpha_normal,
    lighting_args,
)
from clipgi.voxels.volume import VoxelVolume
from clipgi.voxels.voxelize import SlabBuffers, finalize

CFG = preset("medium", voxel_resolution=(16, 8, 16), voxel_cascades=2, probe_resolution=(8, 4, 8),
             probe_cascades=2)

FACE_NORMALS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], np.float64)
FEEDBACK_ALBEDO = (0.5, 0.5, 0.5)  # the feedback samples' albedo (the voxels keep it: config.bounce_at_hit)


# -- NumPy references -----------------------------------------------------------------------------
def fill_column(hm: Heightmap, h, wx, wz, y_cells, S=4):
    """Reference alpha of the voxels (wx, y, wz), y in y_cells: fraction of S x S sub-columns with H > y0."""
    xs = (wx + (np.arange(S) + 0.5) / S) * h
    zs = (wz + (np.arange(S) + 0.5) / S) * h
    X, Z = np.meshgrid(xs, zs, indexing="ij")
    H = hm.height_at(X.ravel(), Z.ravel())
    return np.array([(H > y * h).mean() for y in y_cells])


def alpha_normal_ref(a, i, j, k):
    """Reference of lighting.alpha_normal on a dense alpha block a (0..1), all neighbours inside."""
    g = np.zeros(3)
    for o in np.ndindex(3, 3, 3):
        o = np.asarray(o) - 1
        if not o.any():
            continue
        g += a[i + o[0], j + o[1], k + o[2]] * o / (o @ o)
    if np.linalg.norm(g) >= 0.5:
        return -g / np.linalg.norm(g), NORMAL_ONE_SIDED
    s = np.array([a[i + 1, j, k] + a[i - 1, j, k], a[i, j + 1, k] + a[i, j - 1, k], a[i, j, k + 1] + a[i, j, k - 1]])
    if s.max() - s.min() >= 0.5:
        return np.eye(3)[np.argmin(s)], NORMAL_TWO_SIDED
    return np.array([0.0, 1.0, 0.0]), NORMAL_ISOTROPIC


# -- helpers --------------------------------------------------------------------------------------
def ground_scene(albedo=0.5, y=0.1, sun=None):  # mid-voxel: a face on a grid plane bins behind it
    s = Scene()
    s.add_mesh([[-20, y, -20], [20, y, -20], [20, y, 20], [-20, y, 20]], [[0, 3, 2], [0, 2, 1]], albedo=albedo)
    s.sun = sun
    return s


def filled(scene, args_kw=None, centre=(0.1, 0.6, 0.1), cfg=CFG):
    v = VoxelVolume(cfg)
    args = lighting_args(scene, cfg, **(args_kw or {}))
    fill_slabs(v, scene, v.clipmap.recenter(centre), args)
    return v, args


def voxel(v, c, w):
    q = np.mod(np.asarray(w).reshape(3), v.resolution)
    return (int(c), int(q[0]), int(q[1]), int(q[2]))


def uniform_probe_volume(L_sky, centre=(0.1, 0.6, 0.1)):
    iv = IrradianceVolume(CFG)
    iv.clipmap.recenter(centre)
    iv.faces[:] = encode_rgb9e5_array(np.full(3, math.pi * L_sky))
    iv.weight[:] = WEIGHT_VALID
    return iv


# -- heightmap ------------------------------------------------------------------------------------
def test_heightmap_solid_below_and_surface_coverage_matches_reference():
    rng = np.random.default_rng(0)
    heights = 0.4 + 0.3 * rng.random((9, 9)).astype(np.float32)
    hm = Heightmap(heights, 0.5, (-2.0, -2.0), albedo=(0.2, 0.4, 0.1))
    h = 0.25
    b = SlabBuffers.empty(0, (-8, -2, -8), (16, 8, 16), h)
    fill_heightmap(hm, b)
    alpha, albedo, _, normal = finalize(b)
    for wx, wz in [(-5, -3), (0, 0), (3, 6), (7, -8)]:
        ref = fill_column(hm, h, wx, wz, range(-2, 6))
        np.testing.assert_allclose(alpha[wx + 8, :, wz + 8], np.where(ref > 0, np.maximum(ref, 1 / 255), 0), atol=1e-6)
        below = np.arange(-2, 6) * h + h <= heights.min()
        assert np.all(alpha[wx + 8, below, wz + 8] == 1.0)  # voxels under the surface are solid
    occ = alpha > 0
    np.testing.assert_allclose(albedo[occ], np.broadcast_to([0.2, 0.4, 0.1], albedo[occ].shape), atol=1e-6)
    assert np.all(normal[occ][:, 1] > 0.5)  # terrain normals point up


# -- lighting -------------------------------------------------------------------------------------
@pytest.mark.parametrize("elevation", [20.0, 60.0])
def test_ground_under_sun_matches_lambert(elevation):
    E = 10.0
    s = ground_scene(0.5, sun=Sun.from_angles(elevation, 30.0, irradiance=E))
    v, _ = filled(s)
    w = voxel(v, 0, (0, 0, 0))
    got = decode_rgb9e5_array(v.radiance[w]).reshape(3)
    expect = 0.5 / math.pi * E * math.sin(math.radians(elevation))  # the voxelizer's albedo, never quantised
    print(f"sun {elevation} deg: L {np.ravel(got)[0]:.4f} expected {np.ravel(expect)[0]:.4f}")
    np.testing.assert_allclose(got, expect, rtol=5e-3)  # RGB9E5: 9-bit mantissa
    assert v.alpha[w] == 255


def test_ground_with_sky_irradiance_and_shadow_under_a_slab():
    E, L_sky = 10.0, 0.7
    s = ground_scene(0.5, sun=Sun.from_angles(45.0, 0.0, irradiance=E))
    # an opaque roof 1 m above, over x in [-1.5, 1.5]
    s.add_mesh([[-1.5, 1.0, -20], [1.5, 1.0, -20], [1.5, 1.0, 20], [-1.5, 1.0, 20]], [[0, 3, 2], [0, 2, 1]])
    s.sky = UniformSky((L_sky,) * 3)
    _, sky_cube = sky_arrays(s.sky)
    iv = uniform_probe_volume(L_sky)
    v, _ = filled(s, {"irradiance": iv, "sky_cube": sky_cube})
    sun_dir = np.asarray(s.sun.direction)
    for wx, shadowed in [(-7, False), (0, True)]:
        w = voxel(v, 0, (wx, 0, 0))
        got = decode_rgb9e5_array(v.radiance[w]).reshape(3)
        direct = 0.0 if shadowed else E * sun_dir[1]
        expect = 0.5 / math.pi * (direct + math.pi * L_sky)
        np.testing.assert_allclose(got, expect, rtol=5e-3)
    print(f"sunlit {decode_rgb9e5_array(v.radiance[voxel(v, 0, (-7, 0, 0))]).reshape(3)[0]:.4f}, "
          f"shadowed {decode_rgb9e5_array(v.radiance[voxel(v, 0, (0, 0, 0))]).reshape(3)[0]:.4f}")


def test_alpha_normal_matches_reference():
    rng = np.random.default_rng(1)
    v = VoxelVolume(CFG)
    v.clipmap.recenter((0, 0, 0))
    v.alpha[0] = (rng.random(v.alpha[0].shape) < 0.4) * 255
    v.alpha[0, :, :, 3] = 0
    a = v.alpha[0].astype(float) / 255
    org, res = v.clipmap.origins, v.resolution
    kinds = set()
    for _ in range(200):
        i, j, k = rng.integers(1, 15), rng.integers(1, 7), rng.integers(1, 15)
        # storage index (i, j, k) of world cell w: choose w inside the box with w mod res = (i, j, k)
        w = org[0] + np.mod(np.array([i, j, k]) - org[0], res)
        if np.any(w - org[0] == 0) or np.any(w - org[0] == res - 1):
            continue
        # dense neighbourhood in world order
        nb = np.zeros((3, 3, 3))
        for o in np.ndindex(3, 3, 3):
            qq = np.mod(w + np.asarray(o) - 1, res)
            nb[o] = a[qq[0], qq[1], qq[2]]
        n_ref, kind_ref = alpha_normal_ref(nb, 1, 1, 1)
        nx, ny, nz, kind = alpha_normal(0, w[0], w[1], w[2], v.alpha, org, res)
        assert kind == kind_ref
        np.testing.assert_allclose([nx, ny, nz], n_ref, atol=1e-9)
        kinds.add(kind)
    assert NORMAL_ONE_SIDED in kinds


def test_light_slabs_equals_a_new_fill_and_keeps_emission():
    """Lighting voxelized slabs again from the albedo and normals fill_slabs returned (the teleport's second
    pass) gives what voxelizing them again under the new light gives, and the emissive table survives."""
    E = 8.0
    s = ground_scene(0.5, sun=Sun.from_angles(50.0, 10.0, irradiance=E))
    # a small emissive patch floating at y = 1.3 (4 x 4 voxels, axis-aligned)
    s.add_mesh([[0, 1.3, 0], [1, 1.3, 0], [1, 1.3, 1], [0, 1.3, 1]], [[0, 2, 1], [0, 3, 2]], emission=(3.0, 2.0, 1.0),
               albedo=0.0)
    cfg = CFG.with_overrides(area_light_max_triangles=0)  # the seed's way: emission stored in the voxels
    v = VoxelVolume(cfg)
    slabs = v.clipmap.recenter((0.1, 0.6, 0.1))
    surfaces = fill_slabs(v, s, slabs, lighting_args(s, cfg), keep_surfaces=True)
    patch = voxel(v, 0, (1, 5, 1))
    np.testing.assert_allclose(decode_rgb9e5_array(v.radiance)[patch], [3.0, 2.0, 1.0], rtol=5e-3)
    s.sun = Sun.from_angles(50.0, 10.0, irradiance=2 * E)
    light_slabs(v, slabs, lighting_args(s, cfg), surfaces)
    fresh, _ = filled(s, cfg=cfg)
    np.testing.assert_array_equal(v.alpha, fresh.alpha)
    np.testing.assert_array_equal(v.radiance, fresh.radiance)
    g = voxel(v, 0, (-3, 0, 4))
    print(f"ground under 2x sun {decode_rgb9e5_array(v.radiance)[g]}")
    np.testing.assert_allclose(decode_rgb9e5_array(v.radiance)[g], 0.5 / math.pi * 2 * E * math.sin(math.radians(50)),
                               rtol=5e-3)
    with pytest.raises(ValueError, match="one"):
        light_slabs(v, slabs, lighting_args(s, cfg), surfaces[:-1] if len(surfaces) > 1 else [])


def test_revoxelize_removes_and_adds_a_wall():
    s = ground_scene(0.5, sun=Sun.from_angles(40.0, 0.0, irradiance=5.0))
    wall = s.add_mesh([[1.1, 0, -3], [1.1, 1.5, -3], [1.1, 1.5, 3], [1.1, 0, 3]], [[0, 1, 2], [0, 2, 3]])
    v, args = filled(s)
    w = voxel(v, 0, (4, 2, 0))
    assert v.alpha[w] == 255
    box = s.changes_since(0)[-1].bounds
    rev = s.revision
    s.remove(wall)
    revoxelize_box(v, s, s.changes_since(rev)[-1].bounds, args)
    assert v.alpha[w] == 0 and v.alpha[voxel(v, 0, (0, 0, 0))] == 255  # gone; the ground stays
    s.add_mesh([[1.1, 0, -3], [1.1, 1.5, -3], [1.1, 1.5, 3], [1.1, 0, 3]], [[0, 1, 2], [0, 2, 3]])
    revoxelize_box(v, s, box, args)
    assert v.alpha[w] == 255


# -- feedback -------------------------------------------------------------------------------------
def test_feedback_empty_takes_sample_converges_and_opaque_stays():
    cfg = CFG.with_overrides(feedback_coarse_fraction=0.0)
    v = VoxelVolume(cfg)
    v.clipmap.recenter((0, 0, 0))
    rng = np.random.default_rng(0)
    p = np.array([[0.3, 0.1, 0.3]])
    n = np.array([[0.0, 1.0, 0.0]])
    out = feedback(v, p, n, [[2.0, 1.0, 0.5]], rng, albedo=FEEDBACK_ALBEDO)
    q = voxel(v, 0, np.floor((p[0] - n[0] * 0.25 * 0.25) / 0.25).astype(int))
    assert out[0] == 0
    a = v.alpha[q] / 255
    np.testing.assert_allclose(decode_rgb9e5_array(v.radiance[q]).reshape(3) / a, [2.0, 1.0, 0.5], rtol=5e-3)
    for _ in range(150):
        feedback(v, p, n, [[0.4, 0.8, 1.2]], rng, albedo=FEEDBACK_ALBEDO)
    # stochastic rounding: the voxel wanders around the target; average its value over further updates
    Ls = []
    for _ in range(400):
        feedback(v, p, n, [[0.4, 0.8, 1.2]], rng, albedo=FEEDBACK_ALBEDO)
        Ls.append(decode_rgb9e5_array(v.radiance[q]).reshape(3) / (v.alpha[q] / 255))
    a = v.alpha[q] / 255
    L_mean = np.mean(Ls, axis=0)
    print(f"feedback converged: L {L_mean} (target 0.4 0.8 1.2), alpha {a:.3f}")
    np.testing.assert_allclose(L_mean, [0.4, 0.8, 1.2], rtol=5e-3)
    assert 0.95 < a < 1.0  # transparent voxels approach the cap, never opaque
    # opaque stays opaque
    v.alpha[q] = 255
    feedback(v, p, n, [[0.4, 0.8, 1.2]], rng, albedo=FEEDBACK_ALBEDO)
    assert v.alpha[q] == 255


def test_feedback_coarse_fraction():
    v = VoxelVolume(CFG)
    v.clipmap.recenter((0, 0, 0))
    rng = np.random.default_rng(5)
    N = 4000
    p = rng.uniform(-1.5, 1.5, (N, 3)) * [1, 0.3, 1]
    n = np.tile([0.0, 1.0, 0.0], (N, 1))
    out = feedback(v, p, n, np.ones((N, 3)), rng, albedo=FEEDBACK_ALBEDO)
    frac = (out == 1).mean()
    sigma = math.sqrt(0.25 * 0.75 / N)
    print(f"coarse fraction {frac:.4f} (expected 0.25 +- {3 * sigma:.4f})")
    assert abs(frac - 0.25) < 4 * sigma and np.all(out >= 0)


def test_feedback_bad_input():
    v = VoxelVolume(CFG)
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="normals"):
        feedback(v, np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), rng, albedo=FEEDBACK_ALBEDO)
    with pytest.raises(ValueError, match="radiance"):
        feedback(v, np.zeros((1, 3)), np.ones((1, 3)), -np.ones((1, 3)), rng, albedo=FEEDBACK_ALBEDO)
    with pytest.raises(ValueError, match="positions"):
        feedback(v, np.zeros((1, 2)), np.ones((1, 3)), np.ones((1, 3)), rng, albedo=FEEDBACK_ALBEDO)


def test_feedback_goes_to_the_voxel_holding_the_surface():
    """A face in the last quarter of its voxel (a ceiling at 0.95 of the voxel, seen from below): its samples
    must land in that voxel (the one the voxelizer binned the face into and rays hit), not 0.25 voxel
    deeper in a never-seen voxel behind it. A pixel a hair in front of a face on a voxel boundary (a floor at
    y = k h, float error) still reaches the face's voxel through the push."""
    cfg = CFG.with_overrides(feedback_coarse_fraction=0.0)
    h = 0.25
    v = VoxelVolume(cfg)
    v.clipmap.recenter((0, 0, 0))
    ceiling = (1, 2, 1)
    floor = (1, -2, 1)
    for w in (ceiling, floor):
        v.alpha[voxel(v, 0, w)] = 255
    rng = np.random.default_rng(0)
    p = np.array([[(ceiling[0] + 0.5) * h, (ceiling[1] + 0.95) * h, (ceiling[2] + 0.5) * h],
                  [(floor[0] + 0.5) * h, (floor[1] + 1) * h + 2e-3 * h, (floor[2] + 0.5) * h]])
    n = np.array([[0.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
    feedback(v, p, n, [[1.0, 1.0, 1.0], [2.0, 2.0, 2.0]], rng, albedo=FEEDBACK_ALBEDO)
    for w, L in ((ceiling, 1.0), (floor, 2.0)):
        got = decode_rgb9e5_array(v.radiance[voxel(v, 0, w)]).reshape(3)
        # one blend step from 0 toward L: w = c_b + c_x * 1 (relative luminance difference 1), alpha stays 1
        np.testing.assert_allclose(got, (cfg.feedback_color_blend + cfg.feedback_color_blend_extra) * L, rtol=0.02)
    behind = (ceiling[0], ceiling[1] + 1, ceiling[2])
    in_front = (floor[0], floor[1] + 1, floor[2])
    assert v.alpha[voxel(v, 0, behind)] == 0 and v.alpha[voxel(v, 0, in_front)] == 0


def feedback_kernel(positions, normals, radiance_in, draws, dither, coarse_fraction, push_cells, alpha_blend,
                    color_blend, color_extra, alpha_cap, vox_radiance, vox_alpha, origins, cell_sizes, res,
                    out_cascade, created, albedo_in, vox_albedo, with_albedo, win_planes, win_spans, win_boxes,
                    in_planes, in_spans, in_boxes):
    """NumPy reference of clipgi.voxels.feedback.feedback_kernel: samples blended one after the other, in order
    (the module docstring's moving averages, RGB9E5 and the albedo's sqrt-curve 5-5-5 / sheet 4-4-4 with the given
    dither; a sheet voxel takes samples from its own face's side only;
    a voxel overlapping an indoor volume takes samples from inside that volume only)."""
    from clipgi.packing import RGB9E5_EXP_BIAS, RGB9E5_MANTISSA_BITS, RGB9E5_MAX
    from clipgi.voxels.feedback import INDOOR_REGION_PUSH_VOXELS, LUMA, MIN_LUMA, SURFACE_HAIR_CELLS

    def finest(q):
        for c in range(len(origins)):
            g = q / cell_sizes[c] - origins[c]
            if np.all(g >= 0) and np.all(g < res):
                return c
        return -1

    def cell_in(q, c):
        w = np.floor(q / cell_sizes[c]).astype(np.int64)
        return w, bool(np.all((w - origins[c] >= 0) & (w - origins[c] < res)))

    def encode(rgb, u):
        rgb = np.clip(rgb, 0.0, RGB9E5_MAX)
        m = rgb.max()
        if m < 2.0 ** -24:
            return 0
        e = math.frexp(m)[1]
        exp = max(-RGB9E5_EXP_BIAS - 1, e - 1) + 1 + RGB9E5_EXP_BIAS
        scale = 2.0 ** (RGB9E5_EXP_BIAS + RGB9E5_MANTISSA_BITS - exp)
        if math.floor(m * scale + u) >= 512:
            exp, scale = exp + 1, scale / 2
        q = [int(min(math.floor(x * scale + u), 511)) for x in rgb]
        return q[0] | (q[1] << 9) | (q[2] << 18) | (exp << 27)

    cap8 = min(int(alpha_cap * 255 + 0.5), 254)
    for i in range(len(positions)):
        p, n = positions[i], normals[i]
        out_cascade[i] = -1
        c = finest(p)
        if c < 0:
            continue
        if draws[i] < coarse_fraction and c + 1 < len(origins):
            c += 1
        w = None
        while c < len(origins):
            wh, inside = cell_in(p - n * SURFACE_HAIR_CELLS * cell_sizes[c], c)
            if inside and vox_alpha[(c, *np.mod(wh, res))] > 0:
                w = wh
                break
            wp, inside = cell_in(p - n * push_cells * cell_sizes[c], c)
            if inside:
                w = wp
                break
            c += 1
        if w is None:
            continue
        centre = (w + 0.5) * cell_sizes[c]
        if any(np.all(box[:3] <= centre) and np.all(centre <= box[3:])
               and np.all(win_planes[s0:s0 + k, :3] @ centre <= win_planes[s0:s0 + k, 3])
               for (s0, k), box in zip(win_spans, win_boxes)):
            continue  # a window volume's voxel: never filled
        q = p + n * INDOOR_REGION_PUSH_VOXELS * cell_sizes[c]  # the pixel's side of its surface
        region = next((v for v, ((s0, k), box) in enumerate(zip(in_spans, in_boxes))
                       if np.all(box[:3] <= q) and np.all(q <= box[3:])
                       and np.all(in_planes[s0:s0 + k, :3] @ q <= in_planes[s0:s0 + k, 3])), -1)
        vlo, vhi = w * cell_sizes[c], (w + 1) * cell_sizes[c]
        if any(v != region and np.all(vlo <= box[3:]) and np.all(vhi >= box[:3]) for v, box in enumerate(in_boxes)):
            continue  # another room's wall: only that room's samples light it
        q = (c, *np.mod(w, res))
        a8 = int(vox_alpha[q])
        face = ((int(vox_albedo[q]) >> 12) & 7) if with_albedo and a8 and int(vox_albedo[q]) >> 15 else -1
        if face >= 0 and np.dot(FACE_NORMALS[face], n) <= 0:
            continue  # a sheet whose radiance is its other face's
        out_cascade[i] = c
        s = radiance_in[i].astype(np.float64)
        wb = 1.0
        if a8 == 0:
            created[i] = 1
            a_new, L = alpha_blend, s.copy()
        else:
            a_old = a8 / 255
            L = decode_rgb9e5_array(vox_radiance[q]).reshape(3).astype(np.float64) / a_old
            y_s, y_v = float(np.dot(LUMA, s)), float(np.dot(LUMA, L))
            wb = color_blend + color_extra * min(abs(y_s - y_v) / max(y_s, y_v, MIN_LUMA), 1.0)
            L = L + wb * (s - L)
            a_new = a_old + alpha_blend * (1 - a_old)
        n8 = 255 if a8 == 255 else max(min(int(a_new * 255 + 0.5), cap8), a8, 1)
        vox_alpha[q] = n8
        vox_radiance[q] = encode(L * (n8 / 255), dither[i])
        if with_albedo:
            A = decode_albedo_array(vox_albedo[q]).reshape(3).astype(np.float64)
            A = albedo_in[i].copy() if a8 == 0 else A + wb * (albedo_in[i] - A)
            m = 31 if face < 0 else 15
            qa = [min(int(math.sqrt(min(max(x, 0.0), 1.0)) * m + dither[i]), m) for x in A]
            if face < 0:
                vox_albedo[q] = (qa[0] << 10) | (qa[1] << 5) | qa[2]
            else:
                vox_albedo[q] = (1 << 15) | (face << 12) | (qa[0] << 8) | (qa[1] << 4) | qa[2]


@pytest.mark.parametrize("seed", range(3))
def test_feedback_kernel_matches_reference_in_order(seed):
    """Random samples crowded into a few voxels (so one voxel takes several samples a call, in order), over
    empty, partial and opaque voxels of both cascades, at and outside the box: the kernel against its NumPy
    twin, state and all. Float rounding may move a stored value by one RGB9E5 step (later samples then blend
    from it), nothing more."""
    from clipgi.voxels.feedback import feedback_kernel as kernel

    rng = np.random.default_rng(seed)
    cfg = CFG
    v = VoxelVolume(cfg)
    v.clipmap.recenter(rng.uniform(-1, 1, 3))
    v.alpha[:] = rng.choice([0, 0, 0, 40, 200, 255], v.alpha.shape).astype(np.uint8)
    v.radiance[:] = encode_rgb9e5_array(rng.uniform(0, 3, v.radiance.shape + (3,)))
    lo, hi = v.clipmap.bounds(1)
    n = 300
    centres = np.concatenate([rng.uniform(*v.clipmap.bounds(0), (6, 3)), rng.uniform(lo, hi, (6, 3))])
    pos = centres[rng.integers(0, 12, n)] + rng.normal(0, 0.05, (n, 3))
    pos[:10] = rng.uniform(lo - 2, hi + 2, (10, 3))  # some outside every cascade or at its border
    nrm = rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm[10:16] = np.repeat(np.eye(3), 2, axis=0) * np.array([[1.0], [-1.0]] * 3)  # axis-aligned
    rad = rng.uniform(0, 4, (n, 3))
    rad[16:20] = 0.0
    draws, dither = rng.random(n), rng.random(n)
    o, h, r = v.clipmap.kernel_args()
    args = (float(cfg.feedback_coarse_fraction), float(cfg.feedback_push_cells), float(cfg.feedback_alpha_blend),
            float(cfg.feedback_color_blend), float(cfg.feedback_color_blend_extra), float(cfg.alpha_transparent_cap))
    sheets = np.where(rng.random(v.albedo.shape) < 0.3, rng.integers(0, 6, v.albedo.shape), -1)
    v.albedo[:] = encode_albedo_array(rng.uniform(0, 1, v.albedo.shape + (3,)), sheets)
    alb = rng.uniform(0, 1, (n, 3))
    got_r, got_a, got_alb = v.radiance.copy(), v.alpha.copy(), v.albedo.copy()
    want_r, want_a, want_alb = v.radiance.copy(), v.alpha.copy(), v.albedo.copy()
    got_c, want_c = np.full(n, -1, np.int32), np.full(n, -1, np.int32)
    got_new, want_new = np.zeros(n, np.uint8), np.zeros(n, np.uint8)
    # one window volume (a box as 6 planes) over a corner of cascade 0's box: its voxels take no samples
    wlo, whi = centres[0] - 0.3, centres[0] + 0.3
    eye = np.eye(3)
    win = (np.concatenate([np.c_[eye, whi], np.c_[-eye, -wlo]]), np.array([[0, 6]], np.int64),
           np.concatenate([wlo, whi])[None])
    # and one indoor room over another crowd: its wall voxels take only the samples from inside it
    ilo, ihi = centres[7] - 0.01, centres[7] + 0.4  # the crowd straddles its lower corner
    ind = (np.concatenate([np.c_[eye, ihi], np.c_[-eye, -ilo]]), np.array([[0, 6]], np.int64),
           np.concatenate([ilo, ihi])[None])
    kernel(pos, nrm, rad, draws, dither, *args, got_r, got_a, o, h, r, got_c, got_new, alb, got_alb, True, *win,
           *ind)
    feedback_kernel(pos, nrm, rad, draws, dither, *args, want_r, want_a, o, h, r, want_c, want_new, alb, want_alb,
                    True, *win, *ind)
    np.testing.assert_array_equal(got_c, want_c)
    crowd = np.linalg.norm(pos - centres[7], axis=1) < 0.2
    inside = np.all((pos >= ilo) & (pos <= ihi), axis=1)
    assert np.any(got_c[crowd & ~inside] == -1)  # outside samples on the room's walls are dropped
    np.testing.assert_array_equal(got_new, want_new)
    # well inside the window box: the cascade-0 voxel's centre is too, so none lands there (a coarser voxel's
    # centre may lie outside the box)
    in_window = np.all((pos > wlo + 0.1) & (pos < whi - 0.1), axis=1)
    assert in_window.sum() >= 5 and not np.any(got_c[in_window] == 0) and np.any(got_c[in_window] == -1)
    assert (got_c >= 0).sum() > 200 and got_new.sum() > 0  # (the window and the room's walls drop ~60 of 300) and len(np.unique(got_c[got_c >= 0])) == 2
    assert np.abs(got_a.astype(int) - want_a).max() <= 1
    np.testing.assert_allclose(decode_rgb9e5_array(got_r), decode_rgb9e5_array(want_r), rtol=1e-2, atol=1e-3)
    # albedo: one sqrt-curve code (1 / 31, a sheet's 1 / 15, of sqrt(albedo)) where float rounding moved an
    # earlier blend; a sheet keeps its face
    np.testing.assert_allclose(np.sqrt(decode_albedo_array(got_alb)), np.sqrt(decode_albedo_array(want_alb)),
                               atol=1.01 / 15)
    np.testing.assert_array_equal(got_alb >> 12, want_alb >> 12)


def store_slab(coverage, lo, c, alpha, radiance, res):
    """NumPy reference of fill.store_slab_kernel: uint8 coverage (>= 1 where any), radiance 0, wrapped storage."""
    idx = np.ix_(*[np.mod(lo[a] + np.arange(coverage.shape[a]), res[a]) for a in range(3)])
    alpha[c][idx] = np.where(coverage > 0.0, np.maximum(np.rint(coverage * 255.0), 1.0), 0.0).astype(np.uint8)
    radiance[c][idx] = 0


def test_store_slab_kernel_matches_reference_on_wrapped_slabs():
    from clipgi.voxels.fill import store_slab_kernel

    rng = np.random.default_rng(5)
    res = np.array([16, 8, 16])
    for lo, shape in (((-20, -3, 7), (3, 8, 16)), ((14, 0, -1), (4, 2, 5)), ((0, 0, 0), (16, 8, 16))):
        cov = rng.random(shape).astype(np.float32)
        cov[rng.random(shape) < 0.4] = 0.0
        cov[0, 0, 0] = 1e-4  # a sliver still counts as a voxel
        cov[-1, -1, -1] = 1.0
        got_a, got_r = rng.integers(0, 256, (2, *res)).astype(np.uint8), rng.integers(1, 9, (2, *res)).astype(np.uint32)
        ref_a, ref_r = got_a.copy(), got_r.copy()
        store_slab_kernel(cov, np.array(lo, np.int64), 1, got_a, got_r, res)
        store_slab(cov, np.array(lo), 1, ref_a, ref_r, res)
        np.testing.assert_array_equal(got_a, ref_a)
        np.testing.assert_array_equal(got_r, ref_r)
