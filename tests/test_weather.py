"""Weather (clipgi.scene.weather): clouds after Kasten & Czeplak (1980) over any clear sun and sky, checked
against the model's own closed forms (global irradiance, diffuse fraction, the CIE overcast shape), the scene's
set_weather bookkeeping, bad input, and the GI under an overcast sky."""

from __future__ import annotations

import datetime as dt
import math

import numpy as np
import pytest
from test_gi import GROUND_CAM, GROUND_POINTS, SMALL, converge

import clipgi
from clipgi.scene.weather import horizontal_irradiance, lat_long_directions
from clipgi.scenes import open_ground

DIRS, SOLID = lat_long_directions()
UP = DIRS[..., 1:2] > 0.0


def global_and_diffuse(scene):
    """(G, D): horizontal global irradiance (sun beam + sky) and the sky's part, RGB."""
    L = scene.sky.radiance_in(DIRS.reshape(-1, 3)).reshape(DIRS.shape)
    d = horizontal_irradiance(np.where(UP, L, 0.0), DIRS, SOLID)
    b = np.zeros(3) if scene.sun is None else np.asarray(scene.sun.irradiance) * max(0.0, scene.sun.direction[1])
    return b + d, d


def clear_scenes():
    uniform = clipgi.Scene("uniform")
    uniform.sun = clipgi.Sun.from_angles(40.0, 30.0, (100.0, 96.0, 88.0))
    uniform.sky = clipgi.UniformSky((5.0, 6.3, 8.5))
    physical = clipgi.Scene("sunsky")
    when = dt.datetime(2024, 6, 21, 15, 0, tzinfo=dt.timezone(dt.timedelta(hours=-7)))
    physical.set_sunsky(clipgi.SunSky(47.61, -122.33, when, turbidity=3.0))
    return [uniform, physical]


@pytest.mark.parametrize("cover", [0.2, 0.5, 0.8, 1.0])
def test_clouds_follow_kasten_czeplak(cover):
    """G(c) = G_clear (1 - 0.75 c^3.4) and D / G = f0 + (1 - f0) c^2 (f0 the clear sky's diffuse fraction),
    per channel, to 0.5 % (the lat-long map's quadrature), for a uniform and a Hosek-Wilkie sky."""
    for s in clear_scenes():
        g0, d0 = global_and_diffuse(s)
        s.set_weather(clipgi.Weather(cloud_cover=cover))
        g, d = global_and_diffuse(s)
        np.testing.assert_allclose(g, g0 * (1 - 0.75 * cover**3.4), rtol=5e-3, err_msg=s.name)
        f0 = d0 / g0
        np.testing.assert_allclose(d / g, f0 + (1 - f0) * cover**2, rtol=5e-3, err_msg=s.name)


def test_overcast_is_the_cie_sky_and_no_sun():
    """c = 1: no beam left, and the sky is CIE type 1: L(h) / L_zenith = (1 + 2 sin h) / 3, the same in every
    azimuth, grey where the clear light was near white."""
    s = clear_scenes()[0]
    s.set_weather(clipgi.Weather(cloud_cover=1.0))
    assert np.all(np.asarray(s.sun.irradiance) == 0.0)
    h = np.radians([5.0, 20.0, 45.0, 70.0])
    az = np.radians([0.0, 90.0, 200.0])
    d = np.array([[math.cos(e) * math.sin(a), math.sin(e), -math.cos(e) * math.cos(a)] for e in h for a in az])
    L = s.sky.radiance_in(d).reshape(len(h), len(az), 3)
    zen = s.sky.radiance_in(np.array([[0.0, 1.0, 0.0]]))[0]
    np.testing.assert_allclose(L / zen, np.broadcast_to(((1 + 2 * np.sin(h)) / 3)[:, None, None], L.shape),
                               rtol=0.04)  # nearest texel of a 64-row map: +-1.4 deg of elevation


def test_clear_weather_changes_nothing_and_set_weather_remembers_the_clear_light():
    s = clear_scenes()[0]
    sun, sky = s.sun, s.sky
    s.set_weather(clipgi.Weather())
    assert s.sun is sun and s.sky is sky
    s.set_weather(clipgi.Weather(cloud_cover=0.6))
    assert s.sun.irradiance[0] < sun.irradiance[0] and s.weather.cloud_cover == 0.6
    s.set_weather(clipgi.Weather(cloud_cover=0.3))  # from the clear pair, not from the 0.6 one
    g, _ = global_and_diffuse(s)
    g0 = (np.asarray(sun.irradiance) * sun.direction[1] + math.pi * np.asarray(sky.radiance))
    np.testing.assert_allclose(g, g0 * (1 - 0.75 * 0.3**3.4), rtol=5e-3)
    s.set_weather(None)
    assert s.sun is sun and s.sky is sky and s.weather is None
    new_sun = clipgi.Sun.from_angles(20.0, 0.0, (50.0, 50.0, 50.0))
    s.sun = new_sun  # set by the user since: the new clear sun
    s.set_weather(clipgi.Weather(cloud_cover=1.0))
    s.set_weather(None)
    assert s.sun is new_sun


@pytest.mark.parametrize("kw", [dict(cloud_cover=-0.1), dict(cloud_cover=1.5), dict(cloud_cover=float("nan")),
                                dict(wetness=2.0), dict(fog_density=-1.0), dict(fog_density=float("inf")),
                                dict(cloud_cover="thick")])
def test_bad_weather_names_the_argument_and_its_range(kw):
    (name,) = kw
    with pytest.raises(ValueError, match=rf"{name} must be .*\[0, 1\]"):
        clipgi.Weather(**kw)
    with pytest.raises(TypeError, match="clipgi.Weather"):
        clipgi.Scene("s").set_weather("rain")


def test_gi_under_an_overcast_sky():
    """Open ground (albedo 0.5), sun 40 deg, uniform sky, 80 % cloud: the GI's E_up (sky only) is the weathered
    sky's D within 2 %, as the open-sky test holds for a uniform sky."""
    s = open_ground(0.5, 1.0, 40.0, 3.0)
    s.set_weather(clipgi.Weather(cloud_cover=0.8))
    _, d = global_and_diffuse(s)
    gi = converge(clipgi.GI(s, "low", **SMALL), GROUND_CAM, 8)
    n = len(GROUND_POINTS)
    up = gi.irradiance(GROUND_POINTS, np.tile([0, 1, 0], (n, 1)))
    print("E_up / D:", (up / d).mean(0))
    np.testing.assert_allclose(up, np.broadcast_to(d, up.shape), rtol=0.02)


def test_cli_clouds_out_of_range_is_one_line_and_exit_2(capsys):
    from clipgi.cli import main

    assert main(["render", "--builtin", "thin_wall_room", "--clouds", "1.5", "-o", "never.png"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--clouds" in err[0] and "[0, 1]" in err[0] and "Traceback" not in err[0]
