"""Helpers shared by the scene loaders: errors and warnings that name the file, images, PFM, maths.

Colour images that hold 8/16-bit integers are sRGB-encoded (converted to linear with
``Texture.from_srgb8``); floating-point images (.pfm, .exr, .hdr) are already linear radiance.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from ...errors import SceneError
from ..texture import Texture

# Rec. 709 / linear sRGB luminance weights: Y = 0.2126 R + 0.7152 G + 0.0722 B
LUMINANCE_WEIGHTS = np.array([0.2126, 0.7152, 0.0722])
# Largest image side we accept from a file (guards against absurd headers in corrupt files).
MAX_IMAGE_SIDE = 1 << 15


class LoaderWarning(UserWarning):
    """Something in a scene file was skipped or approximated (the message names the file)."""


def fail(path, message: str) -> SceneError:
    """A SceneError naming ``path`` (raise the result)."""
    return SceneError(message, str(path))


def warn(path, message: str) -> None:
    warnings.warn(f"{path}: {message}", LoaderWarning, stacklevel=3)


def luminance(rgb) -> float:
    return float(np.dot(np.asarray(rgb, np.float64).reshape(3), LUMINANCE_WEIGHTS))


def clamp_color(rgb, hi: float = 1.0) -> tuple[float, float, float]:
    """A reflectance clamped to [0, hi] (materials need base colour <= 1)."""
    a = np.clip(np.nan_to_num(np.asarray(rgb, np.float64).reshape(-1), nan=0.0), 0.0, hi)
    if a.size == 1:
        a = np.repeat(a, 3)
    return (float(a[0]), float(a[1]), float(a[2]))


def read_pfm(path) -> np.ndarray:
    """Read a Portable Float Map: 'PF' (RGB) or 'Pf' (grey), then width height, then scale
    (negative = little-endian), then rows of float32 from the BOTTOM of the image upward.
    Returns (H, W, C) float32 with row 0 = the TOP of the image (flipped, as pbrt does)."""
    data = Path(path).read_bytes()
    fields, pos = [], 0
    while len(fields) < 4:  # header: 4 whitespace-separated tokens
        while pos < len(data) and data[pos : pos + 1].isspace():
            pos += 1
        start = pos
        while pos < len(data) and not data[pos : pos + 1].isspace():
            pos += 1
        if start == pos:
            raise fail(path, "truncated PFM header")
        fields.append(data[start:pos])
    pos += 1  # exactly one whitespace byte after the scale
    magic = fields[0]
    if magic not in (b"PF", b"Pf"):
        raise fail(path, f"not a PFM file (magic {magic[:8]!r}, expected b'PF' or b'Pf')")
    try:
        w, h, scale = int(fields[1]), int(fields[2]), float(fields[3])
    except ValueError:
        raise fail(path, "PFM header width/height/scale are not numbers") from None
    if not (0 < w <= MAX_IMAGE_SIDE and 0 < h <= MAX_IMAGE_SIDE) or scale == 0 or not math.isfinite(scale):
        raise fail(path, f"PFM header is invalid: {w}x{h}, scale {scale}")
    c = 3 if magic == b"PF" else 1
    n = w * h * c
    if len(data) - pos < 4 * n:
        raise fail(
            path, f"PFM is truncated: {w}x{h}x{c} floats need {4 * n} bytes, {len(data) - pos} present"
        )
    px = np.frombuffer(data, dtype="<f4" if scale < 0 else ">f4", count=n, offset=pos).astype(np.float32)
    px = px.reshape(h, w, c)[::-1]  # file rows run bottom-to-top
    if not np.all(np.isfinite(px)):
        raise fail(path, "PFM contains NaN or Inf pixels")
    return np.ascontiguousarray(px) * abs(scale) if abs(scale) != 1.0 else np.ascontiguousarray(px)


def image_to_texture(image, path, *, srgb: bool | None = None) -> Texture:
    """A Texture from a PIL image: 8/16-bit images are decoded from sRGB (unless srgb=False),
    float images are kept linear. Palette / CMYK / etc. are converted to RGB(A)."""

    im = image
    if im.mode in ("F", "I"):  # 32-bit float or int: grey, linear when float
        arr = np.asarray(im, dtype=np.float32)
        if im.mode == "I":
            arr = arr / 65535.0
        return Texture(arr, str(path))
    if im.mode.startswith("I;16"):
        arr = np.asarray(im).astype(np.uint16)
        return Texture.from_srgb8(arr, str(path)) if srgb is not False else Texture(arr / 65535.0, str(path))
    if im.mode not in ("L", "RGB", "RGBA"):
        has_alpha = im.mode in ("LA", "PA", "La", "RGBa") or "transparency" in im.info
        im = im.convert("RGBA" if has_alpha else "RGB")
    arr = np.asarray(im)
    if srgb is False:
        return Texture(arr.astype(np.float32) / 255.0, str(path))
    return Texture.from_srgb8(arr, str(path))


def read_texture(path, *, srgb: bool | None = None) -> Texture:
    """Load an image file as a linear Texture (PFM/EXR/HDR are linear; others sRGB unless srgb=False)."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext == ".pfm":
        return Texture(read_pfm(p), str(p))
    if ext in (".exr", ".hdr"):
        import imageio.v3 as iio

        arr = np.asarray(iio.imread(p), dtype=np.float32)
        if arr.ndim == 3 and arr.shape[2] > 4:
            arr = arr[:, :, :4]
        return Texture(arr, str(p))
    from PIL import Image

    with Image.open(p) as im:
        im.load()
        w, h = im.size
        if w > MAX_IMAGE_SIDE or h > MAX_IMAGE_SIDE:
            raise fail(p, f"image is too large ({w}x{h})")
        return image_to_texture(im, p, srgb=srgb)


def texture_from_bytes(data: bytes, name, *, srgb: bool | None = None) -> Texture:
    """Decode an in-memory PNG/JPEG/... (e.g. a GLB bufferView) into a linear Texture."""
    import io

    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        im.load()
        return image_to_texture(im, name, srgb=srgb)


def unit(v) -> np.ndarray:
    a = np.asarray(v, np.float64)
    n = np.linalg.norm(a)
    return a / n if n > 1e-20 else a


def is_mirror(m: np.ndarray) -> bool:
    """True when the linear part of the 4x4 (or 3x3) transform flips handedness (det < 0)."""
    return float(np.linalg.det(np.asarray(m, np.float64)[:3, :3])) < 0.0
