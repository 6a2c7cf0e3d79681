"""Showing a rendered image inline in Jupyter: ``clipgi.show(gi.render(camera))``.

:class:`Image` holds linear radiance (H, W, 3) and displays itself tonemapped to sRGB (clipgi.render.tonemap:
auto exposure unless ``exposure`` stops are given) through IPython's ``_repr_png_`` -- the last expression of a
notebook cell shows as a picture. ``save(path)`` writes .png (the same tonemapped pixels) or .exr (linear).
"""

from __future__ import annotations

import io

import numpy as np

from .tonemap import tonemap


class Image:
    """Image(radiance (H, W, 3) linear, exposure=None stops: automatic)."""

    def __init__(self, radiance, exposure: float | None = None):
        r = np.asarray(radiance, np.float32)
        if r.ndim != 3 or r.shape[2] != 3:
            raise ValueError(f"Image: radiance must be (H, W, 3), got {r.shape}")
        self.radiance = r
        self.exposure = None if exposure is None else float(exposure)

    @property
    def shape(self) -> tuple[int, int]:
        return self.radiance.shape[:2]

    @property
    def srgb(self) -> np.ndarray:
        """(H, W, 3) uint8 tonemapped sRGB, what is shown."""
        return tonemap(self.radiance, self.exposure)

    def png_bytes(self) -> bytes:
        from PIL import Image as PILImage

        buf = io.BytesIO()
        PILImage.fromarray(self.srgb).save(buf, format="PNG")
        return buf.getvalue()

    def _repr_png_(self) -> bytes:  # IPython / Jupyter rich display
        return self.png_bytes()

    def save(self, path) -> None:
        from .image_io import write_image

        write_image(path, self.radiance, exposure=self.exposure)

    def __array__(self, dtype=None, copy=None):
        return self.radiance if dtype is None else self.radiance.astype(dtype)

    def __repr__(self) -> str:
        h, w = self.shape
        return f"clipgi.Image({w}x{h}, exposure={'auto' if self.exposure is None else self.exposure})"


def show(radiance, exposure: float | None = None) -> Image:
    """Wrap linear radiance (e.g. ``gi.render(camera)``) so Jupyter shows it inline (tonemapped sRGB)."""
    return (
        radiance
        if isinstance(radiance, Image) and exposure is None
        else Image(np.asarray(radiance), exposure)
    )
