"""The sky as kernels see it: a small lat-long radiance map in the WORLD frame plus its ambient cube.

    direction d -> u = atan2(d.x, -d.z) / (2 pi) + 0.5,  v = acos(d.y) / pi   (v = 0: zenith, top row)

``sky_cube[f]`` is the sky irradiance on a surface with normal along face f (order +x, -x, +y, -y, +z, -z)
with nothing in the way: E_f = integral of L(w) max(0, a_f . w) dw. A uniform sky of radiance L gives
pi L on every face.

``map_sky_cube(sky_map)`` is the same integral of the map itself as ``sky_radiance`` reads it (piecewise
constant over its texels), exactly: each texel's cosine lobe separates in (theta, phi). It differs from
``sky_cube`` where the map is coarser than the sky (a HosekWilkieSky's cube integrates 4 x 4 samples a texel,
its map their mean):
+0.3 .. +0.6 % on the upward face of a 16-62 deg sun, up to 0.1 % on the side faces.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from .._jit import jit
from ..scene.lights import EnvironmentSky, UniformSky
from ..scene.sunsky import HosekWilkieSky

FACE_AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], np.float64)
SKY_MAP_SIZE = (64, 32)  # (width, height) of the world-frame lat-long map handed to kernels


@jit
def sky_radiance(dx, dy, dz, sky_map):
    """Radiance arriving from unit world direction (dx, dy, dz)."""
    h, w = sky_map.shape[0], sky_map.shape[1]
    if h == 1 and w == 1:
        return sky_map[0, 0, 0], sky_map[0, 0, 1], sky_map[0, 0, 2]
    u = math.atan2(dx, -dz) / (2.0 * math.pi) + 0.5
    v = math.acos(min(max(dy, -1.0), 1.0)) / math.pi
    ix = min(max(int(u * w), 0), w - 1)
    iy = min(max(int(v * h), 0), h - 1)
    return sky_map[iy, ix, 0], sky_map[iy, ix, 1], sky_map[iy, ix, 2]


@jit
def sky_irradiance(nx, ny, nz, sky_cube):
    """Ambient-cube reconstruction of the open-sky irradiance for unit normal n: sum_a n_a^2 E_face(sign)."""
    fx = 0 if nx >= 0.0 else 1
    fy = 2 if ny >= 0.0 else 3
    fz = 4 if nz >= 0.0 else 5
    wx, wy, wz = nx * nx, ny * ny, nz * nz
    return (wx * sky_cube[fx, 0] + wy * sky_cube[fy, 0] + wz * sky_cube[fz, 0],
            wx * sky_cube[fx, 1] + wy * sky_cube[fy, 1] + wz * sky_cube[fz, 1],
            wx * sky_cube[fx, 2] + wy * sky_cube[fy, 2] + wz * sky_cube[fz, 2])


def _positive_part_integral(lo, hi, prim, roots):
    """Integral of max(0, f) over [lo, hi] (arrays) for f with antiderivative ``prim`` whose sign changes only
    at ``roots``: the interval split at the roots, each piece's integral (one sign) clamped at 0."""
    cuts = [lo] + [np.clip(r, lo, hi) for r in roots] + [hi]
    cuts = np.sort(np.stack(cuts), axis=0)
    return sum(np.maximum(0.0, prim(b) - prim(a)) for a, b in itertools.pairwise(cuts))


def map_sky_cube(sky_map) -> np.ndarray:
    """(6, 3) float64: E_f = integral of L_map(w) max(0, a_f . w) dw for the lat-long map (h, w, 3) as
    sky_radiance reads it (nearest texel). Texel (iy, ix) spans theta in [iy, iy + 1] pi / h and phi =
    2 pi (u - 0.5) in [ix / w - 0.5, (ix + 1) / w - 0.5] 2 pi; with w = (sin t sin p, cos t, -sin t cos p) and
    dw = sin t dt dp each face's lobe is a product of one theta and one phi integral:
        +-y: int max(0, +-cos t) sin t dt x dp,   +-x: int sin^2 t dt x int max(0, +-sin p) dp,
        +-z: int sin^2 t dt x int max(0, -+cos p) dp."""
    m = np.asarray(sky_map, np.float64)
    if m.ndim != 3 or m.shape[2] != 3:
        raise ValueError(f"sky_map must be (h, w, 3), got {m.shape}")
    h, w = m.shape[0], m.shape[1]
    if h == 1 and w == 1:  # a uniform sky: pi L on every face
        return np.tile(math.pi * m[0, 0], (6, 1))
    t = np.arange(h + 1) * (math.pi / h)
    p = (np.arange(w + 1) / w - 0.5) * (2 * math.pi)
    t0, t1, p0, p1 = t[:-1], t[1:], p[:-1], p[1:]
    half = math.pi / 2
    up = _positive_part_integral(t0, t1, lambda x: 0.5 * np.sin(x) ** 2, [half])  # int max(0, cos t) sin t dt
    down = _positive_part_integral(t0, t1, lambda x: -0.5 * np.sin(x) ** 2, [half])
    sin2 = 0.5 * (t1 - t0) - 0.25 * (np.sin(2 * t1) - np.sin(2 * t0))  # int sin^2 t dt
    px = _positive_part_integral(p0, p1, lambda x: -np.cos(x), [0.0])  # int max(0, sin p) dp
    nx = _positive_part_integral(p0, p1, np.cos, [0.0])
    pz = _positive_part_integral(p0, p1, lambda x: -np.sin(x), [-half, half])  # max(0, -cos p)
    nz = _positive_part_integral(p0, p1, np.sin, [-half, half])
    dp = p1 - p0
    lobes = [np.outer(sin2, px), np.outer(sin2, nx), np.outer(up, dp), np.outer(down, dp), np.outer(sin2, pz),
             np.outer(sin2, nz)]  # (h, w) each, face order +x, -x, +y, -y, +z, -z
    return np.stack([(lobe[..., None] * m).sum(axis=(0, 1)) for lobe in lobes])


def sky_arrays(sky, size=SKY_MAP_SIZE) -> tuple[np.ndarray, np.ndarray]:
    """(sky_map (h, w, 3) float32 world-frame radiance, sky_cube (6, 3) float64 irradiance per face)."""
    if sky is None:
        sky = UniformSky((0.0, 0.0, 0.0))
    if isinstance(sky, UniformSky):
        L = np.asarray(sky.radiance, np.float64)
        return L.reshape(1, 1, 3).astype(np.float32), np.tile(math.pi * L, (6, 1))
    if not isinstance(sky, (EnvironmentSky, HosekWilkieSky)):
        raise TypeError(f"unsupported sky {type(sky).__name__}")
    # a sky with ``map_supersample`` s (HosekWilkieSky: its circumsolar peak is a few degrees wide) is
    # sampled s x s times per texel: the map holds their mean and the cube integrates them all
    s = max(1, int(getattr(sky, "map_supersample", 1)))
    w, h = size[0] * s, size[1] * s
    u = (np.arange(w) + 0.5) / w
    v = (np.arange(h) + 0.5) / h
    uu, vv = np.meshgrid(u, v)
    phi = (uu - 0.5) * 2 * math.pi
    theta = vv * math.pi
    # inverse of u = atan2(x, -z)/(2 pi) + 0.5, v = acos(y)/pi
    d = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), -np.sin(theta) * np.cos(phi)], axis=-1)
    sky_map = sky.radiance_in(d.reshape(-1, 3)).reshape(h, w, 3).astype(np.float32)
    # irradiance per face: sum L max(0, a.d) dOmega, dOmega = sin(theta) dtheta dphi
    d_omega = (np.sin(theta) * (math.pi / h) * (2 * math.pi / w)).reshape(-1)
    cos = np.clip(d.reshape(-1, 3) @ FACE_AXES.T, 0.0, None)  # (n, 6)
    cube = (cos * d_omega[:, None]).T @ sky_map.reshape(-1, 3).astype(np.float64)
    if s > 1:  # solid-angle-weighted mean of each texel's s x s samples
        wt = np.sin(theta).reshape(h, w, 1)
        num = (sky_map * wt).reshape(size[1], s, size[0], s, 3).sum(axis=(1, 3))
        den = wt.reshape(size[1], s, size[0], s, 1).sum(axis=(1, 3))
        sky_map = (num / np.maximum(den, 1e-30)).astype(np.float32)
    return sky_map, cube
