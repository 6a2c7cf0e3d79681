"""Light sources. Radiometric units throughout, linear RGB:

- Sun: irradiance E in W/m^2 on a plane facing it; ``direction`` points *toward* the sun.
- UniformSky / EnvironmentSky: radiance L in W/(m^2 sr); a uniform sky gives E = pi L on an open plane.
- PointLight / SpotLight: radiant intensity I in W/sr; irradiance at distance d is I cos(theta) / d^2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..validation import check_array, check_number, check_type, check_vector
from .material import as_rgb
from .texture import Texture


def _unit(v, name: str) -> tuple[float, float, float]:
    a = check_vector(v, name, nonzero=True)
    a = a / float(np.linalg.norm(a))
    return (float(a[0]), float(a[1]), float(a[2]))


def _point(v, name: str) -> tuple[float, float, float]:
    a = check_vector(v, name)
    return (float(a[0]), float(a[1]), float(a[2]))


def _range(value, name: str) -> float | None:
    """A light's cut-off distance: None (unlimited) or a finite number > 0."""
    return None if value is None else check_number(value, name, lo=0.0, lo_open=True)


def direction_from_angles(elevation_deg: float, azimuth_deg: float) -> tuple[float, float, float]:
    """Unit vector toward a point at ``elevation`` above the horizon and ``azimuth`` measured from
    +Z toward +X (so azimuth 90 is +X). Y is up."""
    el, az = math.radians(elevation_deg), math.radians(azimuth_deg)
    return (math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az))


@dataclass(eq=False)
class Sun:
    """A distant directional light. direction: toward the sun; irradiance: W/m^2 facing it."""

    direction: tuple[float, float, float] = (0.3, 0.8, 0.5)
    irradiance: tuple[float, float, float] = (1.0, 1.0, 1.0)
    angular_radius_deg: float = 0.27

    def __post_init__(self):
        self.direction = _unit(self.direction, "Sun.direction")
        self.irradiance = as_rgb(self.irradiance, "Sun.irradiance")
        self.angular_radius_deg = check_number(self.angular_radius_deg, "Sun.angular_radius_deg", lo=0.0, hi=90.0)

    @classmethod
    def from_angles(cls, elevation_deg: float, azimuth_deg: float, irradiance=(1.0, 1.0, 1.0)) -> Sun:
        el = check_number(elevation_deg, "Sun.from_angles elevation_deg", lo=-90.0, hi=90.0)
        az = check_number(azimuth_deg, "Sun.from_angles azimuth_deg")
        return cls(direction_from_angles(el, az), irradiance)

    @property
    def elevation_deg(self) -> float:
        return math.degrees(math.asin(max(-1.0, min(1.0, self.direction[1]))))


@dataclass(eq=False)
class UniformSky:
    """Constant radiance from every direction of the sphere (W/(m^2 sr)), also from below the horizon,
    as for a furnace test; ground geometry blocks the lower half where there is ground."""

    radiance: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        self.radiance = as_rgb(self.radiance, "UniformSky.radiance")

    @property
    def mean_radiance(self) -> np.ndarray:
        return np.asarray(self.radiance, np.float32)

    def radiance_in(self, directions: np.ndarray) -> np.ndarray:
        """Radiance arriving from world ``directions`` (N, 3) -> (N, 3)."""
        d = np.asarray(directions)
        return np.broadcast_to(self.mean_radiance, d.shape[:-1] + (3,)).astype(np.float32)


@dataclass(eq=False)
class EnvironmentSky:
    """An equirectangular (lat-long) environment map of radiance, times ``scale``.

    ``world_from_env``: 3x3 rotation from the map's frame (Y up, u = 0 at -X... see ``radiance_in``) to
    world; pbrt's ``infinite`` lights load into this.
    """

    texture: Texture
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    world_from_env: np.ndarray | None = None

    def __post_init__(self):
        check_type(self.texture, "EnvironmentSky.texture", Texture, "a clipgi.Texture (an equirectangular map)")
        self.scale = as_rgb(self.scale, "EnvironmentSky.scale")
        self.world_from_env = (np.eye(3) if self.world_from_env is None
                               else check_array(self.world_from_env, "EnvironmentSky.world_from_env", (3, 3)))

    @property
    def mean_radiance(self) -> np.ndarray:
        """Solid-angle-weighted mean radiance (rows weighted by cos(latitude))."""
        p = self.texture.rgba[:, :, :3]
        h = p.shape[0]
        lat = (0.5 - (np.arange(h) + 0.5) / h) * math.pi
        w = np.cos(lat)[:, None, None]
        return (p * w).sum(axis=(0, 1)) / (w.sum() * p.shape[1]) * np.asarray(self.scale, np.float32)

    def radiance_in(self, directions: np.ndarray) -> np.ndarray:
        """Radiance from world directions (N, 3): env dir = R^T d; u = atan2(x, -z)/(2 pi) + 0.5,
        v = acos(y)/pi (v = 0 at the zenith, the top image row)."""
        d = np.asarray(directions, np.float64).reshape(-1, 3) @ self.world_from_env
        p = self.texture.rgba[:, :, :3]
        h, w = p.shape[:2]
        u = np.arctan2(d[:, 0], -d[:, 2]) / (2 * math.pi) + 0.5
        v = np.arccos(np.clip(d[:, 1], -1, 1)) / math.pi
        x = np.clip((u * w).astype(np.int64), 0, w - 1)
        y = np.clip((v * h).astype(np.int64), 0, h - 1)
        out = p[y, x] * np.asarray(self.scale, np.float32)
        return out.reshape(np.shape(directions)[:-1] + (3,)).astype(np.float32)


@dataclass(eq=False)
class PointLight:
    """An isotropic point light. intensity: W/sr (RGB). radius: the emitter's physical radius in metres
    (soft shadows, reference renders; irradiance outside it is still I cos / d^2). range: optional
    distance beyond which the light is ignored (None = unlimited)."""

    position: tuple[float, float, float]
    intensity: tuple[float, float, float] = (1.0, 1.0, 1.0)
    radius: float = 0.0
    range: float | None = None

    def __post_init__(self):
        self.position = _point(self.position, "PointLight.position")
        self.intensity = as_rgb(self.intensity, "PointLight.intensity")
        self.radius = check_number(self.radius, "PointLight.radius", lo=0.0)
        self.range = _range(self.range, "PointLight.range")


@dataclass(eq=False)
class SpotLight:
    """A point light restricted to a cone around ``direction`` (the way it shines). Intensity I (W/sr)
    on the axis, full inside ``inner_angle_deg``, smoothly falling to 0 at ``outer_angle_deg``."""

    position: tuple[float, float, float]
    direction: tuple[float, float, float] = (0.0, -1.0, 0.0)
    intensity: tuple[float, float, float] = (1.0, 1.0, 1.0)
    inner_angle_deg: float = 30.0
    outer_angle_deg: float = 45.0
    radius: float = 0.0
    range: float | None = None

    def __post_init__(self):
        self.position = _point(self.position, "SpotLight.position")
        self.direction = _unit(self.direction, "SpotLight.direction")
        self.intensity = as_rgb(self.intensity, "SpotLight.intensity")
        self.inner_angle_deg = check_number(self.inner_angle_deg, "SpotLight.inner_angle_deg", lo=0.0, hi=180.0)
        self.outer_angle_deg = check_number(self.outer_angle_deg, "SpotLight.outer_angle_deg", lo=0.0, hi=180.0)
        if self.inner_angle_deg > self.outer_angle_deg:
            raise ValueError(f"SpotLight.inner_angle_deg ({self.inner_angle_deg:g}) must be <= outer_angle_deg "
                             f"({self.outer_angle_deg:g})")
        self.radius = check_number(self.radius, "SpotLight.radius", lo=0.0)
        self.range = _range(self.range, "SpotLight.range")

    def falloff(self, cos_angle: np.ndarray) -> np.ndarray:
        """Angular factor in [0, 1] for the cosine of the angle to the axis (smoothstep in cos)."""
        ci = math.cos(math.radians(self.inner_angle_deg))
        co = math.cos(math.radians(self.outer_angle_deg))
        t = np.clip((np.asarray(cos_angle) - co) / max(ci - co, 1e-6), 0.0, 1.0)
        return t * t * (3.0 - 2.0 * t)
