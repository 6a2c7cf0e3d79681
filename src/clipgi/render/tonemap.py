"""Tone mapping: linear radiance -> 8-bit sRGB for display.

    x = radiance * 2^exposure                      (exposure in stops)
    auto exposure: 2^exposure = KEY / Lavg,  Lavg = exp(mean(log(Y)))  over lit, non-background pixels
    y = ACES fitted curve (Narkowicz 2015):  (x (a x + b)) / (x (c x + d) + e), clipped to [0, 1]
    out = round(255 * sRGB_encode(y))
"""

from __future__ import annotations

import numpy as np

from ..scene.texture import linear_to_srgb

KEY = 0.18  # the scene's geometric-mean luminance maps to mid grey
REC709_LUMA = np.array([0.2126, 0.7152, 0.0722], np.float32)
MIN_LUMINANCE = 1e-8  # pixels darker than this do not take part in auto exposure (black, background)
# ACES filmic fit, Krzysztof Narkowicz, "ACES Filmic Tone Mapping Curve" (2015)
ACES_A, ACES_B, ACES_C, ACES_D, ACES_E = 2.51, 0.03, 2.43, 0.59, 0.14


def luminance(rgb: np.ndarray) -> np.ndarray:
    """Rec. 709 relative luminance Y of linear RGB (..., 3) -> (...)."""
    return np.asarray(rgb, np.float32) @ REC709_LUMA


def auto_exposure(radiance: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Exposure in stops that maps the geometric-mean luminance to KEY; 0 for an all-black image."""
    y = luminance(radiance)
    valid = np.isfinite(y) & (y > MIN_LUMINANCE)
    if mask is not None:
        valid &= np.asarray(mask, bool)
    if not np.any(valid):
        return 0.0
    log_avg = float(np.mean(np.log(y[valid].astype(np.float64))))
    return float(np.log2(KEY) - log_avg / np.log(2.0))


def aces_filmic(x: np.ndarray) -> np.ndarray:
    """Narkowicz's ACES fit, monotonic on x >= 0, 0 -> 0, saturating at 1."""
    x = np.maximum(np.asarray(x, np.float32), 0.0)
    return np.clip((x * (ACES_A * x + ACES_B)) / (x * (ACES_C * x + ACES_D) + ACES_E), 0.0, 1.0)


def tonemap(radiance: np.ndarray, exposure: float | None = None, mask: np.ndarray | None = None) -> np.ndarray:
    """Linear radiance (H, W, 3) -> uint8 sRGB (H, W, 3).

    exposure: stops (radiance is multiplied by 2^exposure); None = auto exposure over the pixels in
    ``mask`` (e.g. ``gbuffer.mask`` to ignore the sky) that are not black. NaN/Inf pixels become black.
    """
    r = np.asarray(radiance)
    if r.ndim != 3 or r.shape[2] != 3:
        raise ValueError(f"tonemap: radiance must be (H, W, 3), got {r.shape}")
    if mask is not None and np.shape(mask) != r.shape[:2]:
        raise ValueError(f"tonemap: mask must be {r.shape[:2]}, got {np.shape(mask)}")
    r = np.where(np.isfinite(r), r, 0.0).astype(np.float32)
    if exposure is None:
        exposure = auto_exposure(r, mask)
    elif not np.isfinite(exposure):
        raise ValueError(f"tonemap: exposure must be finite stops, got {exposure}")
    y = aces_filmic(r * np.float32(2.0 ** float(exposure)))
    return np.round(linear_to_srgb(y) * 255.0).astype(np.uint8)
