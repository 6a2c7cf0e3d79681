"""Time of day -> sun (and moon) and sky for the viewer's time-of-day slider.

Sun position from the textbook solar geometry (hour angle H = 15 deg x (hour - 12), declination from the day of
the year, latitude): in local east / north / up, s = (-cos d sin H, sin d cos phi - cos d cos H sin phi,
sin d sin phi + cos d cos H cos phi). North is -Z, east +X (the village's sun sits in the south-west in the
afternoon). The sun's irradiance and the sky's radiance are the scene's daytime values, faded and warmed
toward the horizon; at night a dim bluish moon opposite the sun and a dark sky take over.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..scene.lights import Sun, UniformSky

MOON_IRRADIANCE = np.array([0.5, 0.6, 0.9])  # W/m^2 (a real full moon is ~1e-3 W/m^2: this one is to see by)
NIGHT_SKY = np.array([0.004, 0.006, 0.014])  # W/(m^2 sr)
TWILIGHT_DEG = (-6.0, 10.0)  # sky fades in over these sun elevations; the sun over 0..10 deg


@dataclass(frozen=True)
class Daylight:
    """The scene's daytime sun irradiance and sky radiance (what the slider scales)."""

    sun_irradiance: tuple
    sky_radiance: tuple | None  # None: the scene's sky is not a UniformSky and is left alone
    latitude_deg: float = 45.0
    day_of_year: int = 172  # June 21

    @classmethod
    def of_scene(cls, scene) -> Daylight:
        sun = scene.sun.irradiance if scene.sun is not None else (100.0, 95.0, 85.0)
        sky = tuple(scene.sky.radiance) if isinstance(scene.sky, UniformSky) else None
        return cls(tuple(sun), sky)

    def sun_direction(self, hour: float) -> np.ndarray:
        phi = math.radians(self.latitude_deg)
        d = math.radians(23.44) * math.sin(2 * math.pi * (284 + self.day_of_year) / 365.0)
        h = math.radians(15.0 * (hour - 12.0))
        east = -math.cos(d) * math.sin(h)
        north = math.sin(d) * math.cos(phi) - math.cos(d) * math.cos(h) * math.sin(phi)
        up = math.sin(d) * math.sin(phi) + math.cos(d) * math.cos(h) * math.cos(phi)
        v = np.array([east, up, -north])
        return v / np.linalg.norm(v)

    def angles(self, hour: float) -> tuple[float, float]:
        """(elevation, azimuth) in degrees, azimuth from +Z toward +X (clipgi.Sun.from_angles)."""
        v = self.sun_direction(hour)
        return math.degrees(math.asin(v[1])), math.degrees(math.atan2(v[0], v[2])) % 360.0

    def apply(self, scene, hour: float) -> dict:
        """Set ``scene.sun`` and (for a uniform sky) ``scene.sky`` for ``hour`` (0..24). Returns what was set."""
        v = self.sun_direction(hour)
        el = math.degrees(math.asin(v[1]))
        s = np.clip(el / 10.0, 0.0, 1.0)
        warm = np.array([1.0, 0.75 + 0.25 * s, 0.5 + 0.5 * s])  # low sun: less blue
        if el > 0.0:
            scene.sun = Sun(tuple(v), tuple(np.asarray(self.sun_irradiance) * warm * s**0.5))
            kind = "sun"
        else:
            scene.sun = Sun((-v[0], max(-v[1], 0.25), -v[2]), tuple(MOON_IRRADIANCE))  # opposite the sun
            kind = "moon"
        if self.sky_radiance is not None:
            t = float(np.clip((el - TWILIGHT_DEG[0]) / (TWILIGHT_DEG[1] - TWILIGHT_DEG[0]), 0.0, 1.0))
            t = t * t * (3 - 2 * t)
            scene.sky = UniformSky(tuple(NIGHT_SKY + (np.asarray(self.sky_radiance) - NIGHT_SKY) * t))
        return {"elevation_deg": el, "light": kind}
