"""Weathered surfaces: wet albedo, snow cover and autumn foliage (issue 16, items 2 and 3). Pure data and NumPy.

``Season(snow, autumn, snow_slope_deg, snow_albedo)`` with ``scene.set_season(season)``, and the ``wetness`` of
``scene.set_weather(Weather(...))``, change the diffuse albedo every part of clipgi reads -- the voxelizer
(clipgi.voxels.geometry, clipgi.voxels.heightmap_fill), both renderers' g-buffers -- by one rule of the surface's
albedo A, its upward normal component n_y and whether its material is foliage (``Material(foliage=True)``):

    autumn:  A1 = A + autumn (AUTUMN_ALBEDO - A)                       on foliage only
    wet:     A2 = A1 + wetness (A_wet(A1) - A1)
    snow:    A3 = A2 + snow (snow_albedo - A2)                           where n_y > cos(snow_slope_deg)

Wet albedo after Lekner & Dorf (1988), "Why some things are darker when wet", Applied Optics 27(7) 1278 -- the
model Lagarde's "Water drop 2a - Dynamic rain and its effects" (2013) starts from: a water film of index n over
a diffuse surface of albedo A. Light that enters the film (1 - r_e of it; r_e the hemispherical reflectance of
water seen from the air) and is reflected by the surface leaves the film with probability 1 - r_i, where
r_i = 1 - (1 - r_e) / n^2 is the film's diffuse internal reflectance (total internal reflection beyond the
critical angle); the rest goes back to the surface and is reflected again with A. Summing the bounces,

    A_wet = (1 - r_e)(1 - r_i) A / (1 - r_i A)

(the film's specular reflection r_e is left out: clipgi's surfaces are diffuse). With n = 1.33, r_e = 0.066:
r_i = 0.47 and A = 0.5 -> 0.32, A = 0.2 -> 0.10, A = 0.9 -> 0.77: dark rough materials darken most, as observed.

Snow: fresh snow's broadband albedo is 0.8-0.9 (Warren 1982, "Optical properties of snow", Rev. Geophys. 20);
it lies where the surface is flatter than ``snow_slope_deg`` (steeper, it slides: the angle of repose of snow is
35-50 deg), i.e. where the surface normal's y (normals turned toward the viewer in the renderers, the triangles'
own winding in the voxels) exceeds cos(snow_slope_deg). Every upward surface gets it, sheltered ones included:
there is no test of the sky above (a limitation, in the README).

An albedo change goes through the scene's change log as a "material" change: the GI re-voxelizes every voxel
over a few frames (``config.refill_chunks_per_frame``) and resets the probe weights, as for a light change.
The rule travels as a small float64 array (``surface_params``) so kernels take arrays and scalars only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..validation import check_rgb

WATER_INDEX = 1.33  # refractive index of water
WATER_EXTERNAL_REFLECTANCE = 0.066  # r_e: hemispherical (diffuse) reflectance of a water surface from the air
WATER_INTERNAL_REFLECTANCE = 1.0 - (1.0 - WATER_EXTERNAL_REFLECTANCE) / WATER_INDEX**2  # r_i = 0.472
WET_GAIN = (1.0 - WATER_EXTERNAL_REFLECTANCE) * (1.0 - WATER_INTERNAL_REFLECTANCE)  # (1 - r_e)(1 - r_i)
SNOW_ALBEDO = (0.85, 0.86, 0.88)  # fresh snow, linear RGB (Warren 1982: 0.8-0.9 broadband, flat in the visible)
SNOW_SLOPE_DEG = 40.0  # steeper surfaces hold no snow (angle of repose of snow: 35-50 deg)
# A senescent (yellow-orange) broad leaf, linear RGB: reflectance ~0.05 in the blue, ~0.15 in the green, ~0.4 in
# the red once chlorophyll is gone (e.g. Gitelson & Merzlyak 1994, maple and chestnut leaves in autumn).
AUTUMN_ALBEDO = (0.40, 0.15, 0.04)

# surface_params layout (float64): the rule as the kernels and shaders take it
P_WETNESS, P_SNOW, P_SNOW_COS, P_SNOW_ALBEDO, P_AUTUMN, P_AUTUMN_ALBEDO = 0, 1, 2, 3, 6, 7
SURFACE_PARAM_COUNT = 10
NO_SURFACE = np.zeros(SURFACE_PARAM_COUNT, np.float64)  # the rule that changes nothing (dry, no season)
NO_SURFACE.flags.writeable = False


def wet_albedo(albedo):
    """Lekner & Dorf's albedo under a water film (module docstring), elementwise on an array in [0, 1]."""
    a = np.clip(np.asarray(albedo, np.float64), 0.0, 1.0)
    return WET_GAIN * a / (1.0 - WATER_INTERNAL_REFLECTANCE * a)


def _fraction(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"Season {name} must be a number in [0, 1], got {value!r}") from None
    if not (math.isfinite(v) and 0.0 <= v <= 1.0):
        raise ValueError(f"Season {name} must be in [0, 1], got {value!r}")
    return v


@dataclass(frozen=True)
class Season:
    """snow: 0 (none) .. 1 (covered), how much of a flat enough surface's albedo becomes ``snow_albedo``;
    autumn: 0 (summer green) .. 1 (autumn colours) on foliage materials (``Material(foliage=True)``);
    snow_slope_deg: surfaces steeper than this (degrees from horizontal, in [0, 90)) hold no snow."""

    snow: float = 0.0
    autumn: float = 0.0
    snow_slope_deg: float = SNOW_SLOPE_DEG
    snow_albedo: tuple = SNOW_ALBEDO

    def __post_init__(self):
        object.__setattr__(self, "snow", _fraction("snow", self.snow))
        object.__setattr__(self, "autumn", _fraction("autumn", self.autumn))
        try:
            s = float(self.snow_slope_deg)
        except (TypeError, ValueError):
            s = math.nan
        if not (math.isfinite(s) and 0.0 <= s < 90.0):
            raise ValueError(f"Season snow_slope_deg must be in [0, 90) degrees, got {self.snow_slope_deg!r}")
        object.__setattr__(self, "snow_slope_deg", s)
        object.__setattr__(self, "snow_albedo", check_rgb(self.snow_albedo, "Season snow_albedo", hi=1.0))


def surface_params(wetness: float = 0.0, season: Season | None = None) -> np.ndarray | None:
    """The rule as a (SURFACE_PARAM_COUNT,) float64 array, or None when it changes nothing (dry, no season)."""
    snow = 0.0 if season is None else season.snow
    autumn = 0.0 if season is None else season.autumn
    if wetness == 0.0 and snow == 0.0 and autumn == 0.0:
        return None
    p = np.zeros(SURFACE_PARAM_COUNT, np.float64)
    p[P_WETNESS], p[P_SNOW], p[P_AUTUMN] = wetness, snow, autumn
    p[P_SNOW_COS] = math.cos(math.radians(season.snow_slope_deg)) if season is not None else 1.0
    p[P_SNOW_ALBEDO:P_SNOW_ALBEDO + 3] = season.snow_albedo if season is not None else SNOW_ALBEDO
    p[P_AUTUMN_ALBEDO:P_AUTUMN_ALBEDO + 3] = AUTUMN_ALBEDO
    return p


def weathered_albedo(albedo, normal_y, foliage, params: np.ndarray | None) -> np.ndarray:
    """The rule of the module docstring: albedo (N, 3), normal_y (N,) (the surface normal's y), foliage (N,) bool
    -> (N, 3) float64. ``params`` None: the albedo unchanged."""
    a = np.asarray(albedo, np.float64)
    if params is None:
        return a.copy()
    ny = np.broadcast_to(np.asarray(normal_y, np.float64), a.shape[:-1])
    fol = np.broadcast_to(np.asarray(foliage, bool), a.shape[:-1])
    autumn = params[P_AUTUMN] * fol[..., None]
    a = a + autumn * (params[P_AUTUMN_ALBEDO:P_AUTUMN_ALBEDO + 3] - a)
    a = a + params[P_WETNESS] * (wet_albedo(a) - a)
    snow = params[P_SNOW] * (ny > params[P_SNOW_COS])[..., None]
    return a + snow * (params[P_SNOW_ALBEDO:P_SNOW_ALBEDO + 3] - a)
