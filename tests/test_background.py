"""The background below the horizon (clipgi.render.shading.background_radiance): where the sky has no radiance
there (the Hosek-Wilkie sky, as Mitsuba's sunsky: the ground is geometry), a pixel shows the sky at
HORIZON_FILL_ELEVATION_DEG in its azimuth; a sky with radiance there keeps it; horizon_fill False keeps the black."""

from __future__ import annotations

import math

import numpy as np

import clipgi
from clipgi.render.shading import HORIZON_FILL_ELEVATION_DEG, background_radiance


def _dirs(elevation_deg, azimuths_deg):
    e = math.radians(elevation_deg)
    a = np.radians(np.asarray(azimuths_deg, float))
    return np.stack([np.cos(e) * np.sin(a), np.full(len(a), math.sin(e)), -np.cos(e) * np.cos(a)], axis=1)


def test_below_the_horizon_a_black_sky_shows_its_horizon_in_that_azimuth():
    sky = clipgi.HosekWilkieSky((0.3, 0.5, -0.8), turbidity=3.0)
    az = [0.0, 75.0, 190.0, 300.0]
    below = _dirs(-20.0, az)
    assert np.all(sky.radiance_in(below) == 0.0)  # the model: nothing below the horizon
    got = background_radiance(sky, below)
    want = np.asarray(sky.radiance_in(_dirs(HORIZON_FILL_ELEVATION_DEG, az)), np.float32)
    np.testing.assert_allclose(got, want, rtol=1e-5)
    assert np.all(got > 0.0)
    np.testing.assert_array_equal(background_radiance(sky, below, horizon_fill=False), 0.0)
    above = _dirs(30.0, az)  # above the horizon: the sky itself
    np.testing.assert_array_equal(background_radiance(sky, above), sky.radiance_in(above))


def test_straight_down_is_finite_and_a_sky_with_light_below_keeps_it():
    sky = clipgi.HosekWilkieSky((0.0, 1.0, 0.0), turbidity=2.0)
    down = background_radiance(sky, np.array([[0.0, -1.0, 0.0]]))
    assert np.all(np.isfinite(down)) and np.all(down > 0.0)
    ground = np.ones((8, 16, 4), np.float32)
    ground[4:, :, :3] = (0.2, 0.3, 0.1)  # an environment map whose lower half has light
    env = clipgi.EnvironmentSky(clipgi.Texture(ground))
    below = _dirs(-30.0, [10.0, 200.0])
    np.testing.assert_array_equal(background_radiance(env, below), env.radiance_in(below))
