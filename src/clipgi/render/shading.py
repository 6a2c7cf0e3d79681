"""Deferred composition in NumPy: g-buffer + irradiance -> outgoing radiance.

Lambertian surfaces:  L = albedo / pi * (E_direct + E_indirect) + L_emitted
Background pixels:    L = sky radiance in the view direction.
With no indirect irradiance the constant ambient fallback E_indirect = pi * mean sky radiance is used
(the irradiance an open plane gets from a uniform sky; the GI solver replaces it).
"""

from __future__ import annotations

import math

import numpy as np

from ..gbuffer import GBuffer
from ..scene.lights import UniformSky


def ambient_irradiance(sky) -> np.ndarray:
    """The "no GI" ambient term: E = pi * mean sky radiance (W/m^2, RGB); zero without a sky."""
    if sky is None:
        return np.zeros(3, np.float32)
    return (math.pi * np.asarray(sky.mean_radiance, np.float32)).astype(np.float32)


# Background pixels below the horizon where the sky has no radiance (the Hosek-Wilkie sky is 0 there, as Mitsuba's
# sunsky is: the ground is geometry) show the sky's radiance at this elevation in their azimuth, so a terrain that
# ends short of the horizon does not end in a black band (the day cycle's stills); ``horizon_fill`` False keeps the
# black (the fidelity harness, whose references have it).
HORIZON_FILL_ELEVATION_DEG = 0.5


def background_radiance(sky, directions, horizon_fill: bool = True) -> np.ndarray:
    """(N, 3) float32 radiance of ``sky`` along unit ``directions`` (N, 3) as the background shows it (above)."""
    d = np.asarray(directions, np.float64).reshape(-1, 3)
    out = np.asarray(sky.radiance_in(d), np.float32).reshape(-1, 3).copy()
    if horizon_fill:
        below = (d[:, 1] < 0.0) & ~np.any(out > 0.0, axis=1)
        if below.any():
            h = d[below][:, [0, 2]]
            ln = np.linalg.norm(h, axis=1, keepdims=True)
            h = np.where(ln > 1e-9, h / np.maximum(ln, 1e-9), [1.0, 0.0])  # straight down: any azimuth
            e = math.radians(HORIZON_FILL_ELEVATION_DEG)
            up = np.stack([h[:, 0] * math.cos(e), np.full(len(h), math.sin(e)), h[:, 1] * math.cos(e)], axis=1)
            out[below] = np.asarray(sky.radiance_in(up), np.float32).reshape(-1, 3)
    return out


def sky_background(gbuffer: GBuffer, sky, horizon_fill: bool = True) -> np.ndarray:
    """(H, W, 3) sky radiance seen through every pixel (zero without a sky; below the horizon see
    background_radiance)."""
    h, w = gbuffer.shape
    if sky is None:
        return np.zeros((h, w, 3), np.float32)
    if isinstance(sky, UniformSky):
        return np.broadcast_to(sky.mean_radiance, (h, w, 3)).astype(np.float32)
    if gbuffer.camera is None:
        raise ValueError("shade: gbuffer.camera is needed to look up a non-uniform sky in the background")
    dirs = gbuffer.camera.pixel_directions()
    if dirs.shape[:2] != (h, w):
        raise ValueError(f"shade: gbuffer.camera is {dirs.shape[1]}x{dirs.shape[0]} but the g-buffer is {w}x{h}")
    return background_radiance(sky, dirs.reshape(-1, 3), horizon_fill).reshape(h, w, 3)


def shade(gbuffer: GBuffer, indirect_irradiance: np.ndarray | None = None, sky=None,
          horizon_fill: bool = True) -> np.ndarray:
    """Outgoing radiance (H, W, 3) float32 of a g-buffer.

    indirect_irradiance: (H, W, 3) W/m^2, or None for the ambient fallback pi * sky.mean_radiance.
    sky: a UniformSky / EnvironmentSky for the background and the fallback (None = black); horizon_fill: see
    background_radiance.
    ``gbuffer.direct_irradiance`` None counts as zero.
    """
    if not isinstance(gbuffer, GBuffer):
        raise ValueError(f"shade: gbuffer must be a clipgi.GBuffer, got {type(gbuffer).__name__}")  # noqa: TRY004
    h, w = gbuffer.shape
    if indirect_irradiance is None:
        e = np.broadcast_to(ambient_irradiance(sky), (h, w, 3))
    else:
        e = np.asarray(indirect_irradiance, np.float32)
        if e.shape != (h, w, 3):
            raise ValueError(f"shade: indirect_irradiance must be {(h, w, 3)}, got {e.shape}")
        if not np.all(np.isfinite(e[gbuffer.mask])):
            raise ValueError("shade: indirect_irradiance contains NaN or Inf on surface pixels")
    if gbuffer.direct_irradiance is not None:
        e = e + gbuffer.direct_irradiance
    radiance = gbuffer.albedo * np.float32(1.0 / math.pi) * e + gbuffer.emission
    mask = gbuffer.mask
    out = np.where(mask[..., None], radiance, 0.0).astype(np.float32)
    if not np.all(mask):
        bg = sky_background(gbuffer, sky, horizon_fill)
        out[~mask] = bg[~mask]
    return out
