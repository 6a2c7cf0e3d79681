"""Textures: images in linear RGB(A), float32, sampled with wrap addressing.

sRGB-encoded images (colour textures in glTF, OBJ, pbrt) are converted to linear on load, so every
consumer (rasterizer, voxelizer, path-tracer bridge) sees linear values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 sRGB decode, elementwise; input and output in [0, 1]."""
    c = np.asarray(c, dtype=np.float32)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 sRGB encode, elementwise; input clipped to [0, 1]."""
    c = np.clip(np.asarray(c, dtype=np.float32), 0.0, 1.0)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * np.power(c, 1.0 / 2.4) - 0.055).astype(np.float32)


@dataclass(eq=False)
class Texture:
    """An image texture.

    pixels: (H, W, C) float32, C in {1, 3, 4}, **linear** values; row 0 is the top of the image and
    texture coordinate v = 0 is the bottom (OpenGL / glTF-after-flip convention: v grows upward).
    path: where it came from, for messages.
    """

    pixels: np.ndarray
    path: str | None = None

    def __post_init__(self):
        try:
            p = np.asarray(self.pixels, dtype=np.float32)
        except (TypeError, ValueError):
            raise ValueError(f"texture pixels must be numbers of shape (H, W, 1|3|4), got {type(self.pixels).__name__}") from None
        if p.ndim == 2:
            p = p[:, :, None]
        if p.ndim != 3 or p.shape[2] not in (1, 3, 4) or p.shape[0] < 1 or p.shape[1] < 1:
            raise ValueError(f"texture pixels must be (H, W, 1|3|4), got {np.shape(self.pixels)}")
        if not np.all(np.isfinite(p)):
            raise ValueError("texture pixels contain NaN or Inf")
        self.pixels = np.ascontiguousarray(p)

    @classmethod
    def from_srgb8(cls, image: np.ndarray, path: str | None = None) -> Texture:
        """From an 8-bit sRGB image (H, W, 3|4); alpha, if any, is kept linear."""
        img = np.asarray(image)
        if img.ndim == 2:
            img = img[:, :, None]
        scale = 65535.0 if img.dtype == np.uint16 else 255.0
        f = img.astype(np.float32) / scale
        if f.shape[2] in (3, 4):
            f[:, :, :3] = srgb_to_linear(f[:, :, :3])
        elif f.shape[2] == 1:
            f = srgb_to_linear(f)
        return cls(f, path)

    @property
    def rgba(self) -> np.ndarray:
        """(H, W, 4) float32 linear RGBA (grey expanded, alpha 1 where absent)."""
        p = self.pixels
        if p.shape[2] == 4:
            return p
        rgb = np.repeat(p, 3, axis=2) if p.shape[2] == 1 else p
        return np.concatenate([rgb, np.ones(p.shape[:2] + (1,), np.float32)], axis=2)

    @property
    def mean_rgb(self) -> np.ndarray:
        return self.rgba[:, :, :3].reshape(-1, 3).mean(axis=0)

    def sample(self, uv: np.ndarray) -> np.ndarray:
        """Nearest-texel lookup with wrap addressing. uv: (N, 2) -> (N, 4) linear RGBA."""
        rgba = self.rgba
        h, w = rgba.shape[:2]
        uv = np.asarray(uv, dtype=np.float64)
        x = np.floor(np.mod(uv[:, 0], 1.0) * w).astype(np.int64) % w
        y = np.floor((1.0 - np.mod(uv[:, 1], 1.0)) * h).astype(np.int64) % h
        return rgba[y, x]
