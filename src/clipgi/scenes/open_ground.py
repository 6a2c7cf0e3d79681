"""Open ground: an 800 m square slab of one albedo under a uniform sky, with an optional sun -- the scene of the
analytic checks (E_up = pi L, E_down = rho (E_sun sin(elevation) + pi L)) in the tests and the bench."""

from __future__ import annotations

from ..scene import Scene, Sun, UniformSky
from .shapes import box

GROUND_HALF_SIZE = 400.0  # m
GROUND_THICKNESS = 2.0  # m; its top is y = 0


def open_ground(albedo=0.5, sky=1.0, sun_elevation=None, sun_irradiance=3.0, sun_azimuth: float = 30.0) -> Scene:
    """Flat ground (top at y = 0) of ``albedo`` under a UniformSky(``sky``); a sun at ``sun_elevation`` degrees
    (azimuth ``sun_azimuth``) of ``sun_irradiance`` W/m^2 when the elevation is given."""
    s = Scene("open ground")
    g = GROUND_HALF_SIZE
    b = box((-g, -GROUND_THICKNESS, -g), (g, 0.0, g))
    s.add_mesh(b.vertices, b.faces, albedo=albedo)
    s.sky = UniformSky(sky)
    if sun_elevation is not None:
        s.sun = Sun.from_angles(sun_elevation, sun_azimuth, sun_irradiance)
    return s
