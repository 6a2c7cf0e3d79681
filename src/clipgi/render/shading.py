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


def sky_background(gbuffer: GBuffer, sky) -> np.ndarray:
    """(H, W, 3) sky radiance seen through every pixel (zero without a sky)."""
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
    return np.asarray(sky.radiance_in(dirs.reshape(-1, 3)), np.float32).reshape(h, w, 3)


def shade(gbuffer: GBuffer, indirect_irradiance: np.ndarray | None = None, sky=None) -> np.ndarray:
    """Outgoing radiance (H, W, 3) float32 of a g-buffer.

    indirect_irradiance: (H, W, 3) W/m^2, or None for the ambient fallback pi * sky.mean_radiance.
    sky: a UniformSky / EnvironmentSky for the background and the fallback (None = black).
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
        bg = sky_background(gbuffer, sky)
        out[~mask] = bg[~mask]
    return out
