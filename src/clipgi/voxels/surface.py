"""The weathered-surface rule (clipgi.scene.surface: wetness, snow, autumn foliage) for the kernels: one surface's
albedo from the rule's float64 parameter array. Same arithmetic as clipgi.scene.surface.weathered_albedo, which
the tests hold it to."""

from __future__ import annotations

import numpy as np

from .._jit import jit
from ..scene.surface import (
    NO_SURFACE,
    P_AUTUMN,
    P_AUTUMN_ALBEDO,
    P_SNOW,
    P_SNOW_ALBEDO,
    P_SNOW_COS,
    P_WETNESS,
    WATER_INTERNAL_REFLECTANCE,
    WET_GAIN,
)


def surface_array(params) -> np.ndarray:
    """scene.surface_params (or None) as the kernels' array."""
    return NO_SURFACE if params is None else np.ascontiguousarray(params, np.float64)


@jit
def weathered_channel(a, ny, foliage, params, ch):
    """Channel ``ch`` (0-2) of the weathered albedo of a surface of albedo ``a`` in that channel."""
    if foliage:
        a += params[P_AUTUMN] * (params[P_AUTUMN_ALBEDO + ch] - a)
    c = min(max(a, 0.0), 1.0)
    wet = WET_GAIN * c / (1.0 - WATER_INTERNAL_REFLECTANCE * c)
    a += params[P_WETNESS] * (wet - a)
    if ny > params[P_SNOW_COS]:
        a += params[P_SNOW] * (params[P_SNOW_ALBEDO + ch] - a)
    return a
