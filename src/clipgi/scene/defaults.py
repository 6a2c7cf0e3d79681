"""Defaults for scene files that lack something: the sun and sky of a file without lights, and a camera
for a file without one. Pure data and numpy, beside the scene model, so that the command line
(``clipgi.cli``), the benchmarks (``clipgi.bench``) and the fidelity table (``clipgi.fidelity``) all take the
same numbers from here -- and the command line stays a leaf that nothing else imports.
"""

from __future__ import annotations

import numpy as np

from .camera import Camera
from .lights import Sun, UniformSky

# default lights for scene files that have none (relative magnitudes as in the built-in village)
DEFAULT_SUN_ELEVATION, DEFAULT_SUN_AZIMUTH = 50.0, 135.0  # degrees; azimuth from +Z toward +X
DEFAULT_SUN_IRRADIANCE = (100.0, 96.0, 88.0)  # W/m^2
DEFAULT_SKY_RADIANCE = (5.0, 6.3, 8.5)  # W/(m^2 sr): pi L ~ 20 % of the sun

# default_camera: from the front-right and above, this many bounding radii from the centre
DEFAULT_CAMERA_DIRECTION = (0.6, 0.45, 1.0)
DEFAULT_CAMERA_DISTANCE_RADII = 2.2
DEFAULT_CAMERA_FOV_DEG = 50.0
MIN_CAMERA_RADIUS = 0.1  # m: an empty or point-like scene is still looked at from somewhere


def default_sun() -> Sun:
    return Sun.from_angles(DEFAULT_SUN_ELEVATION, DEFAULT_SUN_AZIMUTH, DEFAULT_SUN_IRRADIANCE)


def default_sky() -> UniformSky:
    return UniformSky(DEFAULT_SKY_RADIANCE)


def has_lights(scene) -> tuple[bool, bool]:
    """(punctual / sun / sky light present, emissive surfaces present)."""
    sky_lit = float(np.max(scene.sky.mean_radiance)) > 0.0
    lit = scene.sun is not None or sky_lit or bool(scene.point_lights) or bool(scene.spot_lights)
    return lit, any(m.is_emissive for m in scene.materials)


def add_default_lights(scene):
    """Give ``scene`` the default sun and sky (whatever it had); returns it."""
    scene.sun = default_sun()
    scene.sky = default_sky()
    return scene


def default_camera(scene, width: int, height: int) -> Camera:
    """Look at the scene's bounds from the front-right, above, far enough to see it all."""
    lo, hi = scene.bounds
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, MIN_CAMERA_RADIUS)
    direction = np.array(DEFAULT_CAMERA_DIRECTION)
    direction /= np.linalg.norm(direction)
    return Camera(centre + direction * radius * DEFAULT_CAMERA_DISTANCE_RADII, centre, fov_deg=DEFAULT_CAMERA_FOV_DEG,
                  width=width, height=height)
