"""Height fog (clipgi.render.fog): the analytic optical depth, L = L_s T + J (1 - T) in homogeneous fog, the
Henyey-Greenstein sun term, no NaN / negative values, finite fog over the sky, and gi.render through fog on open
ground against the closed form (J = the six-face mean of the GI's irradiance / pi = 0.75 L_sky there)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_gi import SMALL, converge

import clipgi
from clipgi.render.fog import apply_fog, distance_at_depth, fog_coefficients, henyey_greenstein, optical_depth
from clipgi.scenes import open_ground

INF = math.inf


def rays(n=64, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def test_optical_depth_is_the_integral_of_the_density():
    """tau(t) against a fine midpoint sum of sigma_0 exp(-(y - y0) / H) along the ray (1e-4), tau(inf) = A / k for
    rays going up, inf for rays going down, and t(tau) inverts it."""
    w = clipgi.Weather(fog_density=0.05, fog_base_height=2.0, fog_scale_height=30.0)
    o = np.array([1.0, 12.0, -3.0])
    d = rays()
    a, k = fog_coefficients(o[1], d[:, 1], w)
    t = 80.0
    s = (np.arange(20000) + 0.5) / 20000 * t
    y = o[1] + s[None, :] * d[:, 1:2]
    numeric = (w.fog_density * np.exp(-(y - w.fog_base_height) / w.fog_scale_height)).sum(axis=1) * (t / 20000)
    np.testing.assert_allclose(optical_depth(a, k, t), numeric, rtol=1e-4)
    tau_inf = optical_depth(a, k, INF)
    up = d[:, 1] > 0
    np.testing.assert_allclose(tau_inf[up], a / k[up], rtol=1e-12)
    assert np.all(np.isinf(tau_inf[~up]))
    tau = optical_depth(a, k, 25.0)
    np.testing.assert_allclose(distance_at_depth(a, k, tau), 25.0, rtol=1e-9)
    horizontal = optical_depth(a, np.zeros(1), np.array([7.0]))
    np.testing.assert_allclose(horizontal, a * 7.0, rtol=1e-12)


def test_henyey_greenstein_is_normalised():
    c = np.linspace(-1, 1, 200001)
    for g in (0.0, 0.2, 0.7, -0.4):
        integral = 2 * math.pi * np.trapezoid(henyey_greenstein(c, g), c)
        assert integral == pytest.approx(1.0, rel=1e-4)
    assert henyey_greenstein(0.3, 0.0) == pytest.approx(1 / (4 * math.pi))


@pytest.mark.parametrize("samples", [1, 4])
def test_homogeneous_fog_over_a_surface_is_the_closed_form(samples):
    """Homogeneous fog (H = inf), a surface of radiance L_s at distance t, uniform in-scattered light J: L = L_s T
    + J (1 - T), T = exp(-sigma t), to float32 precision, for any sample count; the sky (t = inf) is all fog."""
    sigma = 0.04
    w = clipgi.Weather(fog_density=sigma, fog_scale_height=INF)
    h, wd = 4, 5
    dist = np.linspace(0.5, 120.0, h * wd).reshape(h, wd)
    dist[0, 0] = INF
    d = rays(h * wd, 1).reshape(h, wd, 3)
    ls = np.array([0.3, 0.5, 0.9], np.float32)
    J = np.array([0.75, 0.8, 1.1])
    img = np.broadcast_to(ls, (h, wd, 3)).copy()
    out = apply_fog(img, dist, d, (0, 1.5, 0), w, None, lambda p: np.broadcast_to(J, (len(p), 3)), samples)
    T = np.exp(-sigma * dist)[..., None]
    np.testing.assert_allclose(out, ls * T + J * (1 - T), rtol=2e-6, atol=1e-7)
    np.testing.assert_allclose(out[0, 0], J, rtol=2e-6)  # sky pixel: finite, all in-scatter


def test_sun_in_fog_follows_the_phase_function():
    """No ambient, sun E along l: the fog adds p_g(d . l) E (1 - T)."""
    w = clipgi.Weather(fog_density=0.1, fog_scale_height=INF, fog_anisotropy=0.6)
    sun = clipgi.Sun.from_angles(20.0, 40.0, (50.0, 40.0, 30.0))
    d = rays(16, 2).reshape(4, 4, 3)
    dist = np.full((4, 4), 10.0)
    out = apply_fog(np.zeros((4, 4, 3), np.float32), dist, d, (0, 2, 0), w, sun, None)
    p = henyey_greenstein(d @ np.asarray(sun.direction), 0.6)[..., None]
    np.testing.assert_allclose(out, p * np.asarray(sun.irradiance) * (1 - math.exp(-1.0)), rtol=1e-5)


def test_no_fog_is_bit_identical_and_fog_is_never_nan_or_negative():
    img = np.random.default_rng(3).random((6, 7, 3)).astype(np.float32)
    d = rays(42, 4).reshape(6, 7, 3)
    dist = np.full((6, 7), INF)
    dist[2:] = np.linspace(0.0, 1e7, 28).reshape(4, 7)
    assert apply_fog(img, dist, d, (0, 1, 0), None, None, None) is img
    np.testing.assert_array_equal(apply_fog(img, dist, d, (0, 1, 0), clipgi.Weather(cloud_cover=0.3), None, None), img)
    sun = clipgi.Sun.from_angles(5.0, 0.0, 80.0)
    for w in (clipgi.Weather(fog_density=1.0, fog_scale_height=0.01), clipgi.Weather(fog_density=1e-6),
              clipgi.Weather(fog_density=0.3, fog_base_height=-500.0, fog_scale_height=1.0),
              clipgi.Weather(fog_density=0.02, fog_base_height=1e4)):
        out = apply_fog(img, dist, d, (0, 1, 0), w, sun, lambda p: np.full((len(p), 3), 0.5), 4)
        assert np.all(np.isfinite(out)) and np.all(out >= 0.0), w


@pytest.fixture(scope="module")
def ground_gi():
    """Open ground (albedo 0.5, uniform sky 1, no sun) and its GI at `low`, converged 8 frames (shared: each test
    leaves the scene without weather)."""
    s = open_ground(0.5, 1.0)
    return s, converge(clipgi.GI(s, "low", **SMALL), clipgi.Camera((0, 1.7, 0), (5, 0.5, 5)), 8)


def test_gi_render_through_homogeneous_fog_on_open_ground(ground_gi):
    """Open ground (albedo 0.5) under a uniform sky L = 1, no sun, homogeneous fog sigma = 0.1, a camera looking
    down at the ground within 10 m: there the light in the air is the sky above and the ground's 0.5 below, six-face
    mean of E = 0.75 pi, so J = 0.75 and gi.render with fog = L_s T + 0.75 (1 - T) (L_s the fog-free image), per
    pixel within 5 % (test_gi holds the GI's E_down on this scene to 5 %). Sky pixels at the horizon (T ~ 0) take J
    from farther up and out, where the light tends to the open sky's 1: finite and between the two."""
    s, gi = ground_gi
    down = clipgi.Camera((0, 1.7, 0), (2, 0, 2), fov_deg=40.0, width=48, height=32)
    horizon = clipgi.Camera((0, 1.7, 0), (10, 1.7, 10), width=48, height=32)
    clear, clear_h = gi.render(down), gi.render(horizon)
    sigma = 0.1
    s.set_weather(clipgi.Weather(fog_density=sigma, fog_scale_height=INF))
    foggy = gi.render(down)
    _, gb = gi.renderer.render(s, down, return_gbuffer=True)
    assert np.all(np.isfinite(gb.depth))  # all ground
    dist = gb.depth / (down.pixel_directions() @ down.forward)
    T = np.exp(-sigma * dist)[..., None]
    expected = clear * T + 0.75 * (1 - T)
    ratio = foggy / expected
    print(f"T {T.min():.3f}..{T.max():.3f}; fogged / closed form: {ratio.min():.4f} .. {ratio.max():.4f}")
    np.testing.assert_allclose(foggy, expected, rtol=0.05)
    foggy_h = gi.render(horizon)
    _, gb_h = gi.renderer.render(s, horizon, return_gbuffer=True)
    sky = ~np.isfinite(gb_h.depth)
    assert sky.any() and np.all(np.isfinite(foggy_h)) and np.all(foggy_h >= 0)
    print(f"sky pixels through fog: {foggy_h[sky].min():.3f} .. {foggy_h[sky].max():.3f}")
    assert np.all((foggy_h[sky] >= 0.75 * 0.95) & (foggy_h[sky] <= 1.0 * 1.02))
    s.set_weather(None)
    np.testing.assert_array_equal(gi.render(down), clear)  # no fog: bit-identical to before
    np.testing.assert_array_equal(gi.render(horizon), clear_h)


def fog_closed_form_check(gi, scene, cam, sigma=0.1, pipeline=None):
    """(clear, fogged, T) of gi.render(cam) without and with homogeneous fog sigma, T from the renderer's depth."""
    scene.set_weather(None)
    clear = gi.render(cam, pipeline=pipeline)
    scene.set_weather(clipgi.Weather(fog_density=sigma, fog_scale_height=INF))
    foggy = gi.render(cam, pipeline=pipeline)
    _, gb = gi.renderer.render(scene, cam, return_gbuffer=True)
    T = np.exp(-sigma * gb.depth / (cam.pixel_directions() @ cam.forward))[..., None]
    scene.set_weather(None)
    return clear, foggy, T


def test_fog_without_opengl_is_the_same_closed_form():
    """The CPU (Embree) g-buffer's path: the open-ground fog check above, within the same 5 %."""
    s = open_ground(0.5, 1.0)
    gi = converge(clipgi.GI(s, "low", render_backend="embree", **SMALL), clipgi.Camera((0, 1.7, 0), (5, 0.5, 5)), 8)
    cam = clipgi.Camera((0, 1.7, 0), (2, 0, 2), fov_deg=40.0, width=32, height=24)
    clear, foggy, T = fog_closed_form_check(gi, s, cam)
    assert gi.renderer.backend == "embree"
    np.testing.assert_allclose(foggy, clear * T + 0.75 * (1 - T), rtol=0.05)


@pytest.mark.gl
def test_fog_on_the_gpu_pipeline_is_the_same_pass(ground_gi):
    """frame_pipeline "gpu" composes on the GPU, then the same fog pass runs on its image with the GPU's depth:
    fogged_gpu - fogged_numpy = (clear_gpu - clear_numpy) T, to float32 rounding."""
    s, gi = ground_gi
    if gi.renderer.backend != "gl":
        pytest.skip("no OpenGL here: the gpu pipeline falls back to numpy")
    cam = clipgi.Camera((0, 1.7, 0), (2, 0, 2), fov_deg=40.0, width=48, height=32)
    c_np, f_np, T = fog_closed_form_check(gi, s, cam, pipeline="numpy")
    c_gpu, f_gpu, _ = fog_closed_form_check(gi, s, cam, pipeline="gpu")
    print(f"gpu - numpy without fog: max {np.abs(c_gpu - c_np).max():.2e}")
    np.testing.assert_allclose(f_gpu - f_np, (c_gpu - c_np) * T, atol=2e-6)
