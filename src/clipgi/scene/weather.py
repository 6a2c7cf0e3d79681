"""Weather: clouds over the sun and sky (issue 16, item 2).

``Weather(cloud_cover, fog_density, wetness)``; ``scene.set_weather(weather)`` turns the scene's clear sun and sky
into the weathered ones (``Weather.apply``), and can be called again with other weather (or after a new
``set_sunsky``) at any time: the GI relights as for any light change.

Clouds (cloud_cover c in [0, 1], the sky fraction covered: c = N / 8 for N oktas). Kasten & Czeplak (1980),
"Solar and terrestrial radiation dependent on the amount and type of cloud", Solar Energy 24, from ten years
of Hamburg records, give the global (horizontal) irradiance and its diffuse fraction under N oktas:

    G(c) = G_clear (1 - 0.75 c^3.4)           (CLOUD_DIMMING, CLOUD_DIMMING_POWER)
    D / G = 0.3 + 0.7 c^2

Their 0.3 is a clear day's diffuse fraction in Hamburg; here the clear sky's own f0 = D_clear / G_clear stands in
for it, so that c = 0 is exactly the clear sun and sky: f(c) = f0 + (1 - f0) c^2, per RGB channel. Then

    sun:  E_sun' = E_sun (G (1 - f)) / B_clear,    B_clear = E_sun sin(elevation)  (the beam on the ground)
    sky:  L'(w) = D [ (1 - c) L(w) / D_clear + c L_ovc(w) / D_ovc ]    above the horizon,
          L'(w) = (1 - 0.75 c^3.4) L(w)                                below it (light from the ground, dimmed)

with L_ovc the CIE standard overcast sky, L(h) = L_z (1 + 2 sin h) / 3 at elevation h (Moon & Spencer 1942,
CIE S 011/E:2003 type 1), and D_ovc, D_clear the horizontal irradiance of each shape (integrated on the
lat-long grid the sky is stored on). So clouds dim the sun, move its light into the sky (softer shadows: the
beam-to-diffuse ratio falls to 0 at c = 1) and grey the sky toward the overcast shape, and the horizontal
irradiance follows Kasten & Czeplak. The weathered sky is an EnvironmentSky of SKY_MAP_SIZE texels, which
the GI and the Mitsuba reference read as any environment map.

Fog (``fog_density`` sigma_0, 1/m): exponential height fog, extinction sigma(y) = sigma_0 exp(-(y - y_0) / H) with
y_0 = ``fog_base_height`` and H = ``fog_scale_height`` (inf: homogeneous fog), scattering with a Henyey-Greenstein
phase of ``fog_anisotropy`` g. ``gi.render`` applies it per pixel (clipgi.render.fog says how).

Wetness (0 dry .. 1 soaked) darkens every surface's albedo (clipgi.scene.surface: Lekner & Dorf's water film),
through the scene's change log as a material change, so the voxels relight over a few frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .lights import EnvironmentSky, Sun
from .texture import Texture

CLOUD_DIMMING = 0.75  # Kasten & Czeplak: G / G_clear = 1 - 0.75 c^3.4
CLOUD_DIMMING_POWER = 3.4
CLOUD_DIFFUSE_POWER = 2.0  # D / G rises to 1 as c^2
SKY_MAP_SIZE = (64, 128)  # lat-long texels (rows from the zenith, columns) of the weathered sky
MAX_FOG_DENSITY = 1.0  # 1/m: visibility (3 / density) of 3 m; thicker is not weather
FOG_SCALE_HEIGHT = 40.0  # m: ground fog / valley mist thins e-fold over a few tens of metres
FOG_ANISOTROPY = 0.2  # Henyey-Greenstein g: mildly forward (haze; fog droplets' own g ~0.85 is a narrow peak
# a few degrees wide around the sun, which this per-pixel model would only alias)


def _unit_range(name: str, value, hi: float = 1.0) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"Weather {name} must be a number in [0, {hi:g}], got {value!r}") from None
    if not (math.isfinite(v) and 0.0 <= v <= hi):
        raise ValueError(f"Weather {name} must be in [0, {hi:g}], got {value!r}")
    return v


def _number(name: str, value, what: str) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"Weather {name} must be {what}, got {value!r}") from None


def lat_long_directions(size=SKY_MAP_SIZE) -> tuple[np.ndarray, np.ndarray]:
    """World directions (H, W, 3) at the texel centres of an EnvironmentSky map (world_from_env = I), and
    each texel's solid angle (H, 1)."""
    h, w = size
    v = (np.arange(h) + 0.5) / h
    u = (np.arange(w) + 0.5) / w
    theta = v * math.pi  # from the zenith
    phi = (u - 0.5) * 2.0 * math.pi  # EnvironmentSky: u = atan2(x, -z) / (2 pi) + 0.5
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    d = np.stack([st * np.sin(phi)[None, :], np.broadcast_to(ct, (h, w)), -st * np.cos(phi)[None, :]], axis=-1)
    solid = (2.0 * math.pi / w) * (np.cos(theta - 0.5 * math.pi / h) - np.cos(theta + 0.5 * math.pi / h))
    return d, solid[:, None]


def horizontal_irradiance(radiance: np.ndarray, directions: np.ndarray, solid: np.ndarray) -> np.ndarray:
    """RGB irradiance on an upward-facing plane from a lat-long radiance map (H, W, 3)."""
    cos = np.clip(directions[..., 1], 0.0, None)[..., None]
    return (radiance * cos * solid[..., None]).sum(axis=(0, 1))


@dataclass(frozen=True)
class Weather:
    """cloud_cover: 0 (clear) .. 1 (overcast), the covered sky fraction (oktas / 8); fog_density: extinction in
    1/m at ``fog_base_height``, 0 .. MAX_FOG_DENSITY; wetness: 0 (dry) .. 1 (soaked); fog_base_height: y (m) where
    the fog has fog_density; fog_scale_height: metres over which it thins by e going up (inf: homogeneous);
    fog_anisotropy: the Henyey-Greenstein g of its phase function, in (-1, 1)."""

    cloud_cover: float = 0.0
    fog_density: float = 0.0
    wetness: float = 0.0
    fog_base_height: float = 0.0
    fog_scale_height: float = FOG_SCALE_HEIGHT
    fog_anisotropy: float = FOG_ANISOTROPY

    def __post_init__(self):
        object.__setattr__(self, "cloud_cover", _unit_range("cloud_cover", self.cloud_cover))
        object.__setattr__(self, "fog_density", _unit_range("fog_density", self.fog_density, MAX_FOG_DENSITY))
        object.__setattr__(self, "wetness", _unit_range("wetness", self.wetness))
        base = _number("fog_base_height", self.fog_base_height, "a finite height in metres")
        if not math.isfinite(base):
            raise ValueError(f"Weather fog_base_height must be a finite height in metres, got {self.fog_base_height!r}")
        scale = _number("fog_scale_height", self.fog_scale_height, "> 0 metres (inf: homogeneous fog)")
        if not scale > 0.0:  # NaN fails too
            raise ValueError(f"Weather fog_scale_height must be > 0 metres (inf: homogeneous fog), "
                             f"got {self.fog_scale_height!r}")
        g = _number("fog_anisotropy", self.fog_anisotropy, "in (-1, 1)")
        if not -1.0 < g < 1.0:
            raise ValueError(f"Weather fog_anisotropy must be in (-1, 1), got {self.fog_anisotropy!r}")
        object.__setattr__(self, "fog_base_height", base)
        object.__setattr__(self, "fog_scale_height", scale)
        object.__setattr__(self, "fog_anisotropy", g)

    @property
    def global_factor(self) -> float:
        """G / G_clear (Kasten & Czeplak)."""
        return 1.0 - CLOUD_DIMMING * self.cloud_cover**CLOUD_DIMMING_POWER

    def apply(self, sun: Sun | None, sky) -> tuple[Sun | None, object]:
        """The weathered (sun, sky) for a clear ``sun`` (or None) and ``sky`` (anything with radiance_in)."""
        c = self.cloud_cover
        if c == 0.0:
            return sun, sky
        d, solid = lat_long_directions()
        clear = np.asarray(sky.radiance_in(d.reshape(-1, 3)), np.float64).reshape(d.shape)
        clear = np.clip(np.nan_to_num(clear, nan=0.0, posinf=0.0), 0.0, None)
        up = d[..., 1] > 0.0
        d_clear = horizontal_irradiance(np.where(up[..., None], clear, 0.0), d, solid)
        e_sun = np.zeros(3) if sun is None else np.asarray(sun.irradiance, np.float64)
        b_clear = e_sun * max(0.0, float(sun.direction[1]) if sun is not None else 0.0)
        g_clear = b_clear + d_clear
        k = self.global_factor
        g = k * g_clear
        f0 = np.where(g_clear > 0.0, d_clear / np.where(g_clear > 0.0, g_clear, 1.0), 1.0)
        f = f0 + (1.0 - f0) * c**CLOUD_DIFFUSE_POWER
        diffuse, beam = f * g, (1.0 - f) * g
        overcast = np.where(up, (1.0 + 2.0 * np.clip(d[..., 1], 0.0, 1.0)) / 3.0, 0.0)[..., None] * np.ones(3)
        d_ovc = horizontal_irradiance(overcast, d, solid)
        shape = c * overcast / d_ovc
        shape = shape + (1.0 - c) * np.where(d_clear > 0.0, clear / np.where(d_clear > 0.0, d_clear, 1.0), 0.0)
        if np.any(d_clear <= 0.0):  # no clear sky light in a channel: the overcast shape takes all of it
            shape = np.where(d_clear > 0.0, shape, overcast / d_ovc)
        weathered = np.where(up[..., None], diffuse * shape, k * clear).astype(np.float32)
        new_sky = EnvironmentSky(Texture(weathered, path=f"weather(cloud_cover={c:g})"))
        if sun is None:
            return None, new_sky
        scale = np.where(b_clear > 0.0, beam / np.where(b_clear > 0.0, b_clear, 1.0), 0.0)
        new_sun = Sun(sun.direction, tuple(float(x) for x in e_sun * scale), angular_radius_deg=sun.angular_radius_deg)
        return new_sun, new_sky
