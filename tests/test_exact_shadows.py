"""Exact area-light shadows (config.area_light_shadows = "triangles"): the Embree bridge
(clipgi.trace.embree.TriangleOccluder) and the kernels around it (clipgi.trace.area_light.shadow_ray_batch,
combine_shadowed, area_irradiance_exact), each against a plain-NumPy twin of the same name, and against
analytic shadows."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_area_lights import projected_solid_angle, quad_light_scene, rectangle_corner_form_factor

import clipgi
from clipgi.scene.area_lights import area_lights
from clipgi.trace import area_light as K
from clipgi.trace.area_light import area_irradiance, area_irradiance_exact
from clipgi.trace.embree import TriangleOccluder

GOLDEN = 0.6180339887498949


# -- NumPy twins ---------------------------------------------------------------------------------------------
def hash_shift(ix, iy, iz):
    m = 0xFFFFFFFF
    h = (ix * 73856093) & m
    h ^= (iy * 19349663) & m
    h ^= (iz * 83492791) & m
    h = ((h ^ (h >> 16)) * 0x45D9F3B) & m
    h = ((h ^ (h >> 16)) * 0x45D9F3B) & m
    h ^= h >> 16
    g = ((h ^ 0x5BD1E995) * 0x27D4EB2D) & m
    g ^= g >> 15
    return h / 4294967296.0, g / 4294967296.0


def shadow_ray_batch(points, normals, tri_v, tri_n, shadow_rays, shift_cell, offset):
    """Plain NumPy: (omega (N, T), ray origins, unit directions, lengths, weights), rays (i, k, j) row-major."""
    n_pts, n_tri = len(points), len(tri_v)
    omega = np.zeros((n_pts, n_tri))
    m = n_pts * n_tri * shadow_rays
    ro, rd, rt, rw = np.zeros((m, 3)), np.tile([0.0, 0.0, 1.0], (m, 1)), np.zeros(m), np.zeros(m)
    for i, (p, n) in enumerate(zip(points, normals)):
        su, sv = hash_shift(*(math.floor(x / shift_cell * 8.0) for x in p))
        off = offset + 8.0 / (1 << 23) * np.abs(p).max()
        o = p + off * n
        for k, (v, ln) in enumerate(zip(tri_v, tri_n)):
            omega[i, k] = projected_solid_angle(p, n, v) if (p - v[0]) @ ln > 0 else 0.0
            for j in range(shadow_rays):
                r = (i * n_tri + k) * shadow_rays + j
                ro[r] = o
                if omega[i, k] <= 0:
                    continue
                u = ((j + 0.5) / shadow_rays + su) % 1.0
                w = (j * GOLDEN + sv) % 1.0
                if u + w > 1:
                    u, w = 1 - u, 1 - w
                q = v[0] + u * (v[1] - v[0]) + w * (v[2] - v[0])
                d = q - p
                dist = np.linalg.norm(d)
                cp, cl = n @ d / dist, -(ln @ d) / dist
                if cp <= 0 or cl <= 0:
                    continue
                rw[r] = cp * cl / dist ** 2
                t = q - o
                ts = np.linalg.norm(t)
                if ts <= 2 * off:
                    rd[r] = (0.0, 0.0, 1.0)
                    continue
                rd[r], rt[r] = t / ts, ts - off
    return omega, ro, rd, rt, rw


def combine_shadowed(omega, ray_w, occluded, tri_l, shadow_rays):
    n_pts, n_tri = omega.shape
    w = ray_w.reshape(n_pts, n_tri, shadow_rays)
    vis_w = (w * ~occluded.reshape(w.shape)).sum(-1)
    wsum = w.sum(-1)
    vis = np.where(wsum > 0, vis_w / np.where(wsum > 0, wsum, 1), 1.0)
    return np.einsum("ik,ik,kc->ic", omega, vis, tri_l)


def _random_lights(rng, count):
    v = rng.uniform(-1, 1, (count, 3, 3))
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return v, n, rng.uniform(0.1, 3.0, (count, 3))


def test_shadow_ray_batch_matches_numpy_on_random_and_grazing_receivers():
    rng = np.random.default_rng(3)
    tri_v, tri_n, _ = _random_lights(rng, 5)
    pts = rng.uniform(-1.5, 1.5, (40, 3))
    nrm = rng.normal(size=(40, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    # grazing: the first receivers lie in a light's plane-ish, normal tangent to it; one touches a vertex
    pts[0] = tri_v[0].mean(0) + 1e-3 * tri_n[0]
    nrm[0] = np.cross(tri_n[0], [0.3, 0.5, 0.8]) / np.linalg.norm(np.cross(tri_n[0], [0.3, 0.5, 0.8]))
    pts[1], nrm[1] = tri_v[1, 0] + 1e-5 * tri_n[1], tri_n[1]
    s = 7
    want = shadow_ray_batch(pts, nrm, tri_v, tri_n, s, 0.1, 1e-4)
    m = len(pts) * len(tri_v) * s
    got = [np.zeros((len(pts), len(tri_v))), np.zeros((m, 3)), np.zeros((m, 3)), np.zeros(m), np.zeros(m)]
    K.shadow_ray_batch(pts, nrm, tri_v, tri_n, s, 0.1, 1e-4, *got)
    for g, w, name in zip(got, want, ("omega", "origins", "directions", "lengths", "weights")):
        np.testing.assert_allclose(g, w, rtol=1e-9, atol=1e-12, err_msg=name)
    assert np.any(want[4] == 0) and np.any(want[4] > 0)  # both kinds of rays occur


def test_combine_shadowed_matches_numpy():
    rng = np.random.default_rng(4)
    n_pts, n_tri, s = 30, 4, 6
    omega = rng.uniform(0, 1, (n_pts, n_tri)) * (rng.random((n_pts, n_tri)) > 0.2)
    w = rng.uniform(0, 2, n_pts * n_tri * s) * (rng.random(n_pts * n_tri * s) > 0.3)
    w[:n_tri * s] = 0.0  # a receiver without a single usable ray: visibility 1
    occ = rng.random(n_pts * n_tri * s) > 0.5
    tri_l = rng.uniform(0, 3, (n_tri, 3))
    got = np.zeros((n_pts, 3))
    K.combine_shadowed(omega, w, occ, tri_l, s, got)
    np.testing.assert_allclose(got, combine_shadowed(omega, w, occ, tri_l, s), rtol=1e-12)


# -- the Embree bridge ----------------------------------------------------------------------------------------
def test_triangle_occluder_answers_shadow_rays():
    occ = TriangleOccluder([[[-1, 1, -1], [1, 1, -1], [0, 1, 1]]], threads=2)  # a triangle in the plane y = 1
    o = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 0], [5, 0, 0], [0, 2, 0]], float)
    d = np.array([[0, 1, 0], [0, 1, 0], [0, 1, 0], [0, 1, 0], [0, 1, 0]], float)
    t = np.array([2.0, 0.99, 0.0, 2.0, 2.0])  # through it / stops short / no ray / misses / starts above
    np.testing.assert_array_equal(occ.occluded(o, d, t), [True, False, False, False, False])
    big = np.repeat(o[:1], 40000, 0)  # threaded path: same answers
    assert occ.occluded(big, np.repeat(d[:1], 40000, 0), np.full(40000, 2.0)).all()
    assert not TriangleOccluder(np.zeros((0, 3, 3))).occluded(o, d, t).any()
    with pytest.raises(ValueError, match="triangles"):
        TriangleOccluder(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="NaN"):
        TriangleOccluder([[[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]]])
    with pytest.raises(ValueError, match="t_max"):
        occ.occluded(o, d, t[:2])
    occ.close()


# -- exact shadows against analytic ones ----------------------------------------------------------------------
def _half_shadow_scene():
    """quad_light_scene's 0.4 m lamp at 0.6 m over the floor; an opaque board at 0.3 m covers x < 0."""
    s = quad_light_scene(height=0.6)
    s.add_mesh([[-2, 0.3, -2], [0, 0.3, -2], [0, 0.3, 2], [-2, 0.3, 2]], [[0, 1, 2], [0, 2, 3]],
               albedo=(0.5, 0.5, 0.5), name="board")
    return s


def test_exact_shadows_are_sharp_where_voxels_blur():
    s = _half_shadow_scene()
    lights = area_lights(s, 64)
    from clipgi.voxels.geometry import SceneGeometry

    occ = TriangleOccluder(SceneGeometry(s).gather(np.full(3, -1e9), np.full(3, 1e9)).vertices)
    up = np.array([0.0, 1.0, 0.0])
    # x = 0.35: every line to the lamp crosses the board's plane at x in [0.075, 0.275] -> fully lit;
    # x = -0.6: at x in [-0.4, -0.2] -> fully hidden
    pts = np.array([[0.35, 0.0, 0.1], [-0.6, 0.0, -0.1]])
    e = area_irradiance_exact(lights, pts, np.tile(up, (2, 1)), occ, shadow_rays=8)
    np.testing.assert_allclose(e[0], area_irradiance(lights, pts[:1], up[None])[0], rtol=1e-12)
    assert np.all(e[1] == 0.0)
    # x = 0 under the lamp's centre: exactly the half x > 0 is seen -- two 0.2 x 0.2 rectangles over a corner
    e0 = area_irradiance_exact(lights, [[0.0, 0.0, 0.0]], [up], occ, shadow_rays=512)[0]
    want = 2.0 * 2 * math.pi * rectangle_corner_form_factor(0.2, 0.2, 0.6)
    assert e0[0] == pytest.approx(want, rel=0.02)
    with pytest.raises(ValueError, match="shadow_rays"):
        area_irradiance_exact(lights, pts, np.tile(up, (2, 1)), occ, shadow_rays=-1)
    occ.close()


@pytest.mark.gl
def test_gi_lights_the_strip_beside_a_shadow_exactly(gl_context):
    """GI at 10 cm voxels: a floor point 5 cm past the edge of the board's penumbra is fully lit with exact
    shadows (the default); the voxel variant only has to stay a valid, non-negative estimate."""
    s = _half_shadow_scene()
    cam = clipgi.Camera((0.8, 1.2, -1.6), (0.2, 0.1, 0.0), fov_deg=60, width=96, height=64)
    pt, up = np.array([[0.25, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]])  # full light from x = 0.2 on
    want = area_irradiance(area_lights(s, 64), pt, up)[0]
    kw = dict(voxel_cell_size=0.1, probe_cell_size=0.2, gbuffer_size=(96, 64), feedback_pixels=2048,
              renderer=clipgi.Renderer(gl_context))
    gi = clipgi.GI(s, "low", **kw)
    gi.update(cam)
    direct = gi._area_direct(pt, up)[0]
    np.testing.assert_allclose(direct, want, rtol=1e-9)
    gi_vox = clipgi.GI(s, "low", area_light_shadows="voxels", **kw)
    gi_vox.update(cam)
    assert np.all(gi_vox._area_direct(pt, up) >= 0)
    with pytest.raises(ValueError, match="triangles"):
        clipgi.GI(s, "low", area_light_shadows="exact")
