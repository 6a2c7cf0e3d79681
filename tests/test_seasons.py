"""Weathered surfaces (clipgi.scene.surface): Lekner & Dorf's wet albedo, snow above the slope threshold, autumn on
foliage; the same rule in the voxels (meshes and heightmaps), both renderers' g-buffers and the numba twin; the
change reaching the GI over a few frames (E_down over open ground to rho' pi L), and exact restore."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_gi import GROUND_CAM, GROUND_POINTS, SMALL, converge

import clipgi
from clipgi.scene.surface import (
    AUTUMN_ALBEDO,
    P_SNOW_COS,
    SNOW_ALBEDO,
    surface_params,
    weathered_albedo,
    wet_albedo,
)
from clipgi.scenes import open_ground
from clipgi.scenes.shapes import box

RELIGHT_FRAMES = 16  # frames run after a change: half the 30 for a change of light (measured: 8-9)


def test_wet_albedo_is_lekner_dorf():
    """A_wet = (1 - r_e)(1 - r_i) A / (1 - r_i A), r_i = 1 - (1 - r_e) / n^2 (n 1.33, r_e 0.066): the numbers of
    the module docstring, darker for every A in (0, 1], 0 stays 0."""
    np.testing.assert_allclose(wet_albedo([0.2, 0.5, 0.9]), [0.109, 0.323, 0.772], atol=1e-3)
    a = np.linspace(0.0, 1.0, 101)
    w = wet_albedo(a)
    assert w[0] == 0.0 and np.all(w[1:] < a[1:]) and np.all(np.diff(w) > 0)


def test_rule_snow_by_slope_autumn_by_foliage_and_identity():
    season = clipgi.Season(snow=0.5, autumn=1.0, snow_slope_deg=30.0)
    p = surface_params(0.0, season)
    assert p[P_SNOW_COS] == pytest.approx(math.cos(math.radians(30.0)))
    a = np.array([[0.2, 0.3, 0.1]] * 4)
    ny = np.array([1.0, math.cos(math.radians(29.0)), math.cos(math.radians(31.0)), 0.0])
    out = weathered_albedo(a, ny, [False, False, False, True], p)
    snowy = a[0] + 0.5 * (np.asarray(SNOW_ALBEDO) - a[0])
    np.testing.assert_allclose(out[:2], [snowy, snowy])
    np.testing.assert_allclose(out[2], a[2])  # too steep
    np.testing.assert_allclose(out[3], AUTUMN_ALBEDO)  # foliage wall: autumn, no snow
    assert surface_params(0.0, clipgi.Season()) is None and surface_params(0.0, None) is None
    np.testing.assert_array_equal(weathered_albedo(a, ny, False, None), a)


def test_the_kernel_rule_is_the_numpy_rule():
    """clipgi.voxels.surface.weathered_channel (the heightmap fill's) against weathered_albedo."""
    from clipgi.voxels.surface import weathered_channel

    rng = np.random.default_rng(0)
    p = surface_params(0.7, clipgi.Season(snow=0.6, autumn=0.4, snow_slope_deg=25.0))
    for _ in range(50):
        a, ny, fol = rng.random(3), rng.uniform(-1, 1), bool(rng.integers(2))
        want = weathered_albedo(a[None], ny, fol, p)[0]
        got = [weathered_channel(a[c], ny, fol, p, c) for c in range(3)]
        np.testing.assert_allclose(got, want, rtol=1e-12)


@pytest.mark.parametrize("kw", [{"snow": 1.5}, {"snow": -0.1}, {"autumn": float("nan")}, {"snow": "deep"}])
def test_bad_season_names_the_argument_and_its_range(kw):
    (name,) = kw
    with pytest.raises(ValueError, match=rf"{name} must be .*\[0, 1\]"):
        clipgi.Season(**kw)


def test_bad_season_slope_and_type():
    with pytest.raises(ValueError, match=r"snow_slope_deg must be in \[0, 90\)"):
        clipgi.Season(snow=1.0, snow_slope_deg=90.0)
    with pytest.raises(ValueError, match="snow_albedo"):
        clipgi.Season(snow=1.0, snow_albedo=(1.2, 0.9, 0.9))
    with pytest.raises(TypeError, match="clipgi.Season"):
        clipgi.Scene("s").set_season("winter")


def test_season_and_wetness_are_material_changes_and_keep_the_materials():
    s = open_ground(0.5, 1.0)
    mat = s.materials[0]
    r = s.revision
    s.set_season(clipgi.Season(snow=1.0))
    assert [c.kind for c in s.changes_since(r)] == ["material"]
    s.set_weather(clipgi.Weather(wetness=0.5))
    assert any(c.kind == "material" for c in s.changes_since(r + 1)) and s.surface_params[0] == 0.5
    r = s.revision
    s.set_weather(clipgi.Weather(wetness=0.5, cloud_cover=0.2))  # the same surfaces: no material change
    assert all(c.kind != "material" for c in s.changes_since(r))
    s.set_season(None)
    s.set_weather(None)
    assert s.surface_params is None and s.materials[0] is mat and mat.base_color == (0.5, 0.5, 0.5)


def roof_and_wall_scene():
    """A flat-roofed block (its top faces up, its walls sideways) and a foliage box, on open ground."""
    s = open_ground(0.4, 1.0)
    house = box((-2, 0, -2), (2, 3.2, 2))
    s.add_mesh(house.vertices, house.faces, albedo=(0.3, 0.2, 0.1), name="house")
    leaves = box((4, 0, 4), (5, 1, 5))
    s.add_mesh(leaves.vertices, leaves.faces, albedo=(0.06, 0.15, 0.05), name="leaves", foliage=True)
    return s


def test_voxel_albedo_under_snow_and_exact_restore():
    """Voxelizing the same box with and without snow: a slab's top voxels and a flat heightmap's take the snow
    albedo (RGB, to float32), wet ones Lekner & Dorf's, and taking the season away gives the original voxel
    albedo bit for bit (the materials are never edited)."""
    from clipgi.voxels.fill import scene_geometry
    from clipgi.voxels.heightmap_fill import fill_heightmap
    from clipgi.voxels.voxelize import finalize, voxelize

    s = clipgi.Scene("slab and terrain")
    slab = box((-2, -2, -2), (2, 0, 2))
    s.add_mesh(slab.vertices, slab.faces, albedo=0.5)
    s.add_heightmap(np.zeros((9, 9)), cell_size=1.0, origin=(20.0, 20.0), albedo=(0.3, 0.3, 0.3))  # flat, y = 0
    cfg = clipgi.preset("low")
    h = 0.5

    def voxel_albedo():
        g = scene_geometry(s, cfg)
        lo, hi = np.array([-4, -4, -4]), np.array([60, 4, 60])
        b = voxelize(g.gather(lo * h, hi * h), h, tuple(lo), tuple(hi))
        for hm in s.heightmaps.values():
            fill_heightmap(hm, b, s.surface_params)
        alpha, albedo, _, _ = finalize(b)
        return alpha, albedo

    alpha0, alb0 = voxel_albedo()
    s.set_season(clipgi.Season(snow=1.0))
    alpha1, alb1 = voxel_albedo()
    np.testing.assert_array_equal(alpha1, alpha0)
    top_ground = (slice(1, 7), 3, slice(1, 7))  # cells y in [-0.5, 0) off the slab's sides (cells 0 and 7)
    np.testing.assert_allclose(alb1[top_ground], np.broadcast_to(SNOW_ALBEDO, alb1[top_ground].shape), rtol=1e-6)
    terrain = (slice(44, 52), 3, slice(44, 52))  # the heightmap's surface voxels
    np.testing.assert_allclose(alb1[terrain], np.broadcast_to(SNOW_ALBEDO, alb1[terrain].shape), rtol=1e-6)
    s.set_season(None)
    s.set_weather(clipgi.Weather(wetness=1.0))
    _, alb2 = voxel_albedo()
    np.testing.assert_allclose(alb2[top_ground], wet_albedo(alb0[top_ground]), rtol=1e-5)
    np.testing.assert_allclose(alb2[terrain], wet_albedo(alb0[terrain]), rtol=1e-5)
    s.set_weather(None)
    _, alb3 = voxel_albedo()
    np.testing.assert_array_equal(alb3, alb0)


def cpu_gbuffer(scene, camera):
    from clipgi.render.embree_renderer import EmbreeRenderer

    return EmbreeRenderer().render_gbuffer(scene, camera)


def check_gbuffer_rule(render):
    """The g-buffer's albedo under snow + wetness + autumn is weathered_albedo of the dry one with the pixel's
    normal (toward the viewer): snow on the roof top and the ground, not on the wall sides."""
    s = roof_and_wall_scene()
    cam = clipgi.Camera((9, 7, 9), (0, 1.5, 0), width=64, height=48)
    dry = render(s, cam)
    s.set_season(clipgi.Season(snow=0.8, autumn=1.0))
    s.set_weather(clipgi.Weather(wetness=0.6))
    wet = render(s, cam)
    m = dry.mask
    foliage = dry.object_id == next(k for k, v in s.meshes.items() if v.name == "leaves")
    want = weathered_albedo(dry.albedo[m], dry.normal[m][:, 1], foliage[m], s.surface_params)
    np.testing.assert_allclose(wet.albedo[m], want, rtol=2e-5, atol=1e-6)
    up = m & (dry.normal[..., 1] > 0.99)
    side = m & (np.abs(dry.normal[..., 1]) < 0.01)
    assert up.sum() > 100 and side.sum() > 100
    assert np.all(wet.albedo[up] > 0.6) and np.all(wet.albedo[side] < 0.5)
    s.set_season(None)
    s.set_weather(None)
    np.testing.assert_array_equal(render(s, cam).albedo, dry.albedo)


def test_cpu_gbuffer_albedo_follows_the_rule():
    check_gbuffer_rule(cpu_gbuffer)


@pytest.mark.gl
def test_gl_gbuffer_albedo_follows_the_rule():
    from clipgi.render import Renderer

    try:
        r = Renderer(backend="gl")
    except Exception as e:  # noqa: BLE001  (no EGL here: the CPU test above covers the rule)
        pytest.skip(f"no OpenGL: {e}")
    check_gbuffer_rule(r.render_gbuffer)


def weathered(scene, change):
    if change == "snow":
        scene.set_season(clipgi.Season(snow=1.0))
        return SNOW_ALBEDO[1]
    scene.set_weather(clipgi.Weather(wetness=1.0))
    return float(wet_albedo(0.5))


def relight(change):
    """Open ground (albedo 0.5, uniform sky L = 1, no feedback: only the fill writes albedo) converged, then
    ``change`` ("snow" / "wet") for RELIGHT_FRAMES frames, then taken away for as many: E_down at GROUND_POINTS
    after each frame, and whether the voxels' albedo came back bit for bit."""
    s = open_ground(0.5, 1.0)
    gi = converge(clipgi.GI(s, "low", feedback=False, **SMALL), GROUND_CAM, 8)
    down = np.tile([0, -1, 0], (len(GROUND_POINTS), 1))

    def e_down(g):
        return float(g.irradiance(GROUND_POINTS, down)[:, 1].mean())

    e0, albedo0 = e_down(gi), gi.voxels.albedo.copy()
    rho = weathered(s, change)
    curve = [e_down(gi) for _ in range(RELIGHT_FRAMES) if gi.update(GROUND_CAM) is not None]
    s.set_season(None)
    s.set_weather(None)
    back = [e_down(gi) for _ in range(RELIGHT_FRAMES) if gi.update(GROUND_CAM) is not None]
    print(f"{change}: E_down {e0:.3f} -> {curve[-1]:.3f} in {RELIGHT_FRAMES} frames (rho' pi L = {rho * math.pi:.3f}); "
          f"back to {back[-1]:.3f}")
    print("  curve", np.round(curve, 3).tolist(), "\n  back", np.round(back, 3).tolist())
    return {"e0": e0, "rho": rho, "curve": curve, "back": back,
            "albedo_restored": bool(np.array_equal(gi.voxels.albedo, albedo0))}


@pytest.fixture(scope="module", params=["snow", pytest.param("wet", marks=pytest.mark.slow)])
def relit(request):
    return request.param, relight(request.param)


def test_gi_follows_snow_and_rain_to_the_analytic_bounce(relit):
    """Snow (rho -> 0.86 in green) or soaking rain (rho -> A_wet(0.5) = 0.323) on open ground under a uniform sky:
    after RELIGHT_FRAMES frames at `low`, E_down = rho' pi L within 5 % (test_gi's E_down tolerance); taken away,
    E_down is back within 5 % of its value before, and the voxels' albedo is the original one bit for bit."""
    _, r = relit
    assert r["curve"][-1] == pytest.approx(r["rho"] * math.pi, rel=0.05)
    assert r["back"][-1] == pytest.approx(r["e0"], rel=0.05)
    assert r["albedo_restored"]


def test_gi_settles_within_30_frames_of_snow_or_rain(relit):
    """E_down settles within 10 % of its step to rho' pi L within RELIGHT_FRAMES frames (clipgi.bench.dynamics
    .frames_to, as test_destruction's light and geometry changes), and back to its value before the same way."""
    from clipgi.bench.dynamics import frames_to

    change, r = relit
    k = frames_to(r["curve"], r["e0"], r["rho"] * math.pi)
    k_back = frames_to(r["back"], r["curve"][-1], r["e0"])
    print(f"{change}: settled after {k} frames, back after {k_back}")
    assert k is not None and k <= RELIGHT_FRAMES
    assert k_back is not None and k_back <= RELIGHT_FRAMES


@pytest.mark.parametrize("kw, match", [({"fog_density": float("nan")}, r"fog_density must be in \[0, 1\]"),
                                       ({"fog_density": -0.01}, r"fog_density must be in \[0, 1\]"),
                                       ({"wetness": 1.01}, r"wetness must be in \[0, 1\]"),
                                       ({"fog_scale_height": 0.0}, r"fog_scale_height must be > 0"),
                                       ({"fog_base_height": float("inf")}, "fog_base_height must be a finite"),
                                       ({"fog_anisotropy": 1.0}, r"fog_anisotropy must be in \(-1, 1\)")])
def test_bad_fog_and_wetness_name_the_argument_and_its_range(kw, match):
    with pytest.raises(ValueError, match=match):
        clipgi.Weather(**kw)


@pytest.mark.parametrize("argv, flag", [(["--fog", "-1"], "--fog"), (["--fog", "0.1", "--fog-height", "0"], "--fog-height"),
                                        (["--wetness", "2"], "--wetness"), (["--snow", "1.5"], "--snow"),
                                        (["--autumn", "-0.2"], "--autumn")])
def test_cli_weather_and_season_out_of_range_is_one_line_and_exit_2(capsys, argv, flag):
    from clipgi.cli import main

    assert main(["render", "--builtin", "thin_wall_room", *argv, "-o", "never.png"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0] and "Traceback" not in err[0]
    assert "[0, 1]" in err[0] or "> 0" in err[0]


def test_async_mirror_carries_the_surface_rule():
    """The async worker's scene copy (clipgi.async_update.SceneMirror) gets the rule and its change record."""
    from clipgi.async_update import SceneMirror

    s = open_ground(0.5, 1.0)
    m = SceneMirror(s)
    s.set_season(clipgi.Season(snow=1.0))
    m.apply(m.capture())
    np.testing.assert_array_equal(m.scene.surface_params, s.surface_params)
    assert m.scene.changes_since(m.scene.revision - 1)[-1].kind == "material"
    s.set_season(None)
    m.apply(m.capture())
    assert m.scene.surface_params is None
