"""Area lights (emissive triangles lit analytically): clipgi.scene.area_lights + clipgi.trace.area_light.

NumPy references of the kernels (same names), an analytic form factor (rectangle over a corner point),
Monte-Carlo checks with confidence bounds (horizon clipping), voxel shadows, and the GI contract: a lamp's
direct light lands in ``gi.irradiance`` once -- not a second time through the voxels and the feedback."""

from __future__ import annotations

import math

import numpy as np
import pytest

import clipgi
from clipgi.config import preset
from clipgi.scene.area_lights import area_lights
from clipgi.trace.area_light import area_irradiance
from clipgi.trace.area_light import projected_solid_angle as kernel_projected_solid_angle
from clipgi.voxels.volume import VoxelVolume


# -- NumPy references --------------------------------------------------------------------------------------
def projected_solid_angle(p, n, tri):
    """Lambert's formula on the triangle clipped to the upper hemisphere of (p, n) (plain NumPy)."""
    rel = [np.asarray(v, float) - p for v in tri]
    h = [float(v @ n) for v in rel]
    poly = []
    for i in range(3):
        j = (i + 1) % 3
        if h[i] > 0:
            poly.append(rel[i])
        if (h[i] > 0) != (h[j] > 0):
            t = h[i] / (h[i] - h[j])
            poly.append(rel[i] + t * (rel[j] - rel[i]))
    if len(poly) < 3:
        return 0.0
    u = [v / np.linalg.norm(v) for v in poly]
    s = 0.0
    for i in range(len(u)):
        a, b = u[i], u[(i + 1) % len(u)]
        c = np.cross(a, b)
        if np.linalg.norm(c) > 1e-15:
            s += math.acos(np.clip(a @ b, -1, 1)) * (n @ c) / np.linalg.norm(c)
    return 0.5 * abs(s)


def area_light_irradiance(p, n, lights):
    """Unshadowed direct irradiance (3,) from every triangle: L x projected solid angle, one-sided."""
    e = np.zeros(3)
    for v, ln, rad in zip(lights.vertices, lights.normal, lights.radiance):
        if (p - v[0]) @ ln > 0:
            e += rad * projected_solid_angle(p, n, v)
    return e


def rectangle_corner_form_factor(a, b, c):
    """Point-to-parallel-rectangle form factor, receiver below one corner (Howell's catalogue C-11)."""
    x, y = a / c, b / c
    return (x / math.sqrt(1 + x * x) * math.atan(y / math.sqrt(1 + x * x))
            + y / math.sqrt(1 + y * y) * math.atan(x / math.sqrt(1 + y * y))) / (2 * math.pi)


def quad_light_scene(size=0.4, height=0.5, radiance=(2.0, 1.5, 1.0), floor_albedo=(0.0, 0.0, 0.0)):
    """A downward-facing emissive square centred above a black (or grey) floor, nothing else."""
    s = clipgi.Scene("quad_light")
    r = size / 2
    s.add_mesh([[-r, height, -r], [r, height, -r], [r, height, r], [-r, height, r]], [[0, 1, 2], [0, 2, 3]],
               albedo=(0.5, 0.5, 0.5), emission=radiance, name="lamp")  # winding: normal -y (down)
    s.add_mesh([[-3, 0, -3], [3, 0, -3], [3, 0, 3], [-3, 0, 3]], [[0, 2, 1], [0, 3, 2]], albedo=floor_albedo,
               name="floor")
    return s


# -- kernels against the references ------------------------------------------------------------------------
def test_projected_solid_angle_matches_reference_on_random_and_straddling_triangles():
    rng = np.random.default_rng(1)
    worst = 0.0
    straddling = 0
    for _ in range(300):
        tri = rng.normal(size=(3, 3))
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        p = rng.normal(size=3) * 0.3
        h = (tri - p) @ n
        straddling += bool(h.min() < 0 < h.max())
        got = kernel_projected_solid_angle(*p, *n, tri)
        ref = projected_solid_angle(p, n, tri)
        worst = max(worst, abs(got - ref))
    assert straddling > 50  # the horizon clipping is exercised
    assert worst < 1e-9


def test_rectangle_over_a_corner_matches_the_catalogue_form_factor():
    for a, b, c in ((1.0, 1.0, 1.0), (0.3, 2.0, 0.7), (5.0, 0.1, 0.2)):
        tris = np.array([[[0, c, 0], [a, c, 0], [a, c, b]], [[0, c, 0], [a, c, b], [0, c, b]]], float)
        omega = sum(kernel_projected_solid_angle(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, t) for t in tris)
        assert omega / math.pi == pytest.approx(rectangle_corner_form_factor(a, b, c), rel=1e-9)


def test_a_huge_triangle_is_a_whole_hemisphere():
    tri = np.array([[-1e5, 1.0, -1e5], [1e5, 1.0, -1e5], [0.0, 1.0, 1e5]])
    assert kernel_projected_solid_angle(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, tri) == pytest.approx(math.pi, rel=1e-6)


def test_horizon_clipping_agrees_with_monte_carlo():
    """A triangle straddling a tilted receiver's horizon: cos-weighted MC over its area, 5-sigma bound."""
    rng = np.random.default_rng(3)
    tri = np.array([[-1.0, -0.5, 1.0], [1.0, 1.5, 1.2], [0.2, 1.0, 2.0]])
    n = np.array([0.0, 0.8, -0.6])
    m = 400_000
    u, v = rng.random(m), rng.random(m)
    f = u + v > 1
    u[f], v[f] = 1 - u[f], 1 - v[f]
    q = tri[0] + u[:, None] * (tri[1] - tri[0]) + v[:, None] * (tri[2] - tri[0])
    ln = np.cross(tri[1] - tri[0], tri[2] - tri[0])
    area = np.linalg.norm(ln) / 2
    ln /= np.linalg.norm(ln)
    r = np.linalg.norm(q, axis=1)
    d = q / r[:, None]
    g = area * np.maximum(d @ n, 0) * np.abs(d @ ln) / r ** 2
    got = kernel_projected_solid_angle(0.0, 0.0, 0.0, *n, tri)
    assert (d @ n).min() < 0 < (d @ n).max()
    assert abs(got - g.mean()) < 5 * g.std() / math.sqrt(m)


def test_area_irradiance_is_one_sided_and_matches_the_reference():
    s = quad_light_scene()
    lights = area_lights(s, 64)
    assert lights.count == 2 and np.allclose(lights.normal, [0, -1, 0])
    rng = np.random.default_rng(4)
    pts = rng.uniform(-1, 1, (50, 3)) * [1, 0.4, 1] + [0, 0.2, 0]
    nrm = rng.normal(size=(50, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    got = area_irradiance(lights, pts, nrm)
    ref = np.array([area_light_irradiance(p, q, lights) for p, q in zip(pts, nrm)])
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)
    above = area_irradiance(lights, [[0, 0.8, 0]], [[0, -1, 0]])  # behind the emitter, facing it
    assert np.all(above == 0)


def test_emissive_triangle_orientation_follows_the_vertex_normals():
    s = clipgi.Scene()
    s.add_mesh([[0, 1, 0], [1, 1, 0], [0, 1, 1]], [[0, 1, 2]], emission=(1, 1, 1), normals=[[0, 1, 0]] * 3)
    assert np.allclose(area_lights(s, 64).normal, [[0, 1, 0]])  # winding says -y, the normals say +y


def test_too_many_emissive_triangles_stay_in_the_voxels():
    s = quad_light_scene()
    lights = area_lights(s, 1)
    assert lights.count == 0 and "area_light_max_triangles" in lights.reason
    assert area_lights(clipgi.Scene(), 64).reason == "no emissive meshes"


# -- voxel shadows ---------------------------------------------------------------------------------------------
def _volume_with_slab(y0, y1, cfg):
    v = VoxelVolume(cfg)
    v.clipmap.recenter((0.0, 0.0, 0.0), force=True)
    h = v.clipmap.cell_sizes[0]
    for c in range(v.cascades):
        hc = v.clipmap.cell_sizes[c]
        o, r = v.clipmap.origins[c], v.resolution
        ys = np.arange(o[1], o[1] + r[1])
        sel = (ys + 0.5) * hc
        rows = np.mod(ys[(sel > y0) & (sel < y1)], r[1])
        v.alpha[c][:, rows, :] = 255
    return v, h


def test_an_opaque_slab_between_receiver_and_light_casts_a_full_shadow():
    cfg = preset("low", voxel_cell_size=0.05, voxel_resolution=(32, 32, 32), voxel_cascades=2)
    lights = area_lights(quad_light_scene(height=0.6), 64)
    pts, nrm = np.array([[0.0, 0.02, 0.0], [0.1, 0.02, -0.1]]), np.array([[0, 1.0, 0], [0, 1.0, 0]])
    free = area_irradiance(lights, pts, nrm)
    empty = VoxelVolume(cfg)
    empty.clipmap.recenter((0.0, 0.0, 0.0), force=True)
    np.testing.assert_allclose(area_irradiance(lights, pts, nrm, voxels=empty), free, rtol=1e-12)
    blocked, _ = _volume_with_slab(0.25, 0.35, cfg)
    assert np.all(area_irradiance(lights, pts, nrm, voxels=blocked) < 1e-9)


def test_the_lights_own_voxel_layer_does_not_shadow_it():
    """The emitter sits inside a layer of opaque voxels (a ceiling): shadow rays stop before it."""
    cfg = preset("low", voxel_cell_size=0.05, voxel_resolution=(32, 32, 32), voxel_cascades=2)
    lights = area_lights(quad_light_scene(height=0.62), 64)
    ceiling, _ = _volume_with_slab(0.6, 0.65, cfg)  # the voxel row [0.60, 0.65) holds the lamp
    pts = np.array([[0.0, 0.1, 0.0], [0.5, 0.3, 0.2], [0.9, 0.55, 0.0]])  # the last one grazing
    nrm = np.array([[0, 1.0, 0], [0, 1.0, 0], [-1.0, 0, 0]])
    got = area_irradiance(lights, pts, nrm, voxels=ceiling)
    np.testing.assert_allclose(got, area_irradiance(lights, pts, nrm), rtol=1e-12)


# -- the GI contract -----------------------------------------------------------------------------------------
@pytest.mark.gl
def test_gi_irradiance_counts_a_lamps_direct_light_once(gl_context):
    """Black floor, no sky: everything under the lamp is its direct light, exactly (the feedback and the
    voxels must not add its emission a second time)."""
    s = quad_light_scene()
    cam = clipgi.Camera((0.0, 1.2, -1.6), (0.0, 0.2, 0.0), fov_deg=60, width=96, height=64)
    gi = clipgi.GI(s, "low", voxel_cell_size=0.05, probe_cell_size=0.1, gbuffer_size=(96, 64),
                   feedback_pixels=4096, renderer=clipgi.Renderer(gl_context))
    for _ in range(4):
        gi.update(cam)
    assert gi.area_lights.count == 2
    assert len(gi.voxels.emissive_cells) == 0  # the lamp is not in the voxels
    pts = np.array([[0.0, 0.0, 0.0], [0.15, 0.0, -0.1], [0.6, 0.0, 0.3]])
    nrm = np.tile([0.0, 1.0, 0.0], (3, 1))
    want = area_irradiance(gi.area_lights, pts, nrm)
    np.testing.assert_allclose(gi.irradiance(pts, nrm), want, rtol=0.02)
    a = 0.2  # one quarter of the lamp seen from below its centre (Howell C-11)
    assert want[0, 0] == pytest.approx(2.0 * 4 * math.pi * rectangle_corner_form_factor(a, a, 0.5), rel=1e-6)


@pytest.mark.gl
def test_voxel_emission_mode_still_lights_the_floor(gl_context):
    """area_light_max_triangles=0: the seed's way (emissive voxels seen by the probes) -- same light, coarser."""
    s = quad_light_scene()
    cam = clipgi.Camera((0.0, 1.2, -1.6), (0.0, 0.2, 0.0), fov_deg=60, width=96, height=64)
    gi = clipgi.GI(s, "low", voxel_cell_size=0.05, probe_cell_size=0.1, gbuffer_size=(96, 64),
                   feedback_pixels=4096, area_light_max_triangles=0, renderer=clipgi.Renderer(gl_context))
    for _ in range(4):
        gi.update(cam)
    assert gi.area_lights.count == 0 and len(gi.voxels.emissive_cells) > 0
    e = gi.irradiance([[0.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    want = area_irradiance(area_lights(s, 64), [[0.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    assert 0.5 < e[0, 0] / want[0, 0] < 1.5
