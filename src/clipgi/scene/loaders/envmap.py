"""Environment-map parameterizations used by pbrt, resampled into clipgi's lat-long EnvironmentSky.

pbrt-v4 image infinite lights are square images in Clarberg's equal-area octahedral mapping
(``EqualAreaSquareToSphere``; light-space +z at the image centre); pbrt-v3 used lat-long maps with
+z up: dir = (sin t cos p, sin t sin p, cos t), p = 2 pi u, t = pi v. ``EnvironmentSky`` is lat-long
with Y up: for a direction d (env frame), u = atan2(x, -z) / (2 pi) + 0.5, v = acos(y) / pi, row 0 at
the zenith. We resample once at load time with the light's full rotation baked in (world_from_env = I).
"""

from __future__ import annotations

import math

import numpy as np

MAX_LATLONG_HEIGHT = 1024  # resampled map is (H, 2H) with H = min(source height, this)


def equal_area_square_to_sphere(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """pbrt-v4 EqualAreaSquareToSphere: (u, v) in [0, 1]^2 -> unit vectors (..., 3)."""
    a, b = 2 * np.asarray(u, np.float64) - 1, 2 * np.asarray(v, np.float64) - 1
    ap, bp = np.abs(a), np.abs(b)
    signed = 1 - (ap + bp)  # signed distance from the diagonal
    r = 1 - np.abs(signed)
    with np.errstate(invalid="ignore", divide="ignore"):
        phi = np.where(r == 0, 1.0, (bp - ap) / np.where(r == 0, 1.0, r) + 1) * (math.pi / 4)
    z = np.copysign(1 - r * r, signed)
    s = r * np.sqrt(np.maximum(2 - r * r, 0.0))
    x = np.copysign(np.cos(phi), a) * s
    y = np.copysign(np.sin(phi), b) * s
    return np.stack([x, y, z], axis=-1)


def equal_area_sphere_to_square(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """pbrt-v4 EqualAreaSphereToSquare (inverse of the above), exact atan instead of pbrt's polynomial."""
    d = np.asarray(d, np.float64)
    x, y, z = np.abs(d[..., 0]), np.abs(d[..., 1]), np.abs(d[..., 2])
    r = np.sqrt(np.maximum(1 - z, 0.0))
    a, b = np.maximum(x, y), np.minimum(x, y)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(a == 0, 0.0, b / np.where(a == 0, 1.0, a))
    phi = np.arctan(t) * (2 / math.pi)
    phi = np.where(x < y, 1 - phi, phi)
    v = phi * r
    u = r - v
    neg = d[..., 2] < 0
    u, v = np.where(neg, 1 - v, u), np.where(neg, 1 - u, v)
    u = np.copysign(u, d[..., 0])
    v = np.copysign(v, d[..., 1])
    return 0.5 * (u + 1), 0.5 * (v + 1)


def latlong_directions(height: int) -> np.ndarray:
    """Unit env-frame directions at the pixel centres of an (H, 2H) EnvironmentSky map."""
    w = 2 * height
    u = (np.arange(w) + 0.5) / w
    v = (np.arange(height) + 0.5) / height
    phi = (u[None, :] - 0.5) * 2 * math.pi
    theta = v[:, None] * math.pi
    st = np.sin(theta)
    return np.stack([st * np.sin(phi), np.cos(theta) * np.ones_like(phi), -st * np.cos(phi)], axis=-1)


def bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray, wrap_u: bool = False) -> np.ndarray:
    """Bilinear lookup at (u, v) in [0, 1]^2 (v = 0 at row 0), pixel centres at (i + 0.5) / n."""
    h, w = img.shape[:2]
    x = np.asarray(u) * w - 0.5
    y = np.asarray(v) * h - 0.5
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]

    def cx(i):
        return np.mod(i, w) if wrap_u else np.clip(i, 0, w - 1)

    y0c, y1c = np.clip(y0, 0, h - 1), np.clip(y0 + 1, 0, h - 1)
    x0c, x1c = cx(x0), cx(x0 + 1)
    top = img[y0c, x0c] * (1 - fx) + img[y0c, x1c] * fx
    bot = img[y1c, x0c] * (1 - fx) + img[y1c, x1c] * fx
    return (top * (1 - fy) + bot * fy).astype(np.float32)


def resample_to_latlong(img: np.ndarray, light_from_world: np.ndarray, mapping: str) -> np.ndarray:
    """A lat-long (H, 2H, 3) radiance map in the WORLD frame from a pbrt environment image.

    light_from_world: 3x3 linear map of world directions into the light's frame (need not be a pure
    rotation; results are renormalized). mapping: 'equal-area' (pbrt-v4, square) or 'latlong-z' (v3).
    """
    h = min(img.shape[0], MAX_LATLONG_HEIGHT)
    d_world = latlong_directions(h).reshape(-1, 3)
    d = d_world @ np.asarray(light_from_world, np.float64).T
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-30)
    if mapping == "equal-area":
        u, v = equal_area_sphere_to_square(d)
        out = bilinear(img, u, v)
    else:
        theta = np.arccos(np.clip(d[:, 2], -1, 1))
        phi = np.mod(np.arctan2(d[:, 1], d[:, 0]), 2 * math.pi)
        out = bilinear(img, phi / (2 * math.pi), theta / math.pi, wrap_u=True)
    return out.reshape(h, 2 * h, -1)
