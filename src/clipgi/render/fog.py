"""Exponential height fog, applied per pixel to a composed linear image (issue 16, item 2).

The medium (clipgi.Weather): extinction sigma(y) = sigma_0 exp(-(y - y_0) / H) (``fog_density``,
``fog_base_height``, ``fog_scale_height``; H = inf is homogeneous fog), single-scattering albedo FOG_ALBEDO,
Henyey-Greenstein phase p_g (``fog_anisotropy``). A camera ray x(t) = o + t d that meets a surface of radiance L_s
at distance t_s (t_s = inf for the sky) arrives with

    L = L_s T(t_s) + integral_0^t_s  T(t) sigma_s(x(t)) J(x(t)) dt,        T(t) = exp(-tau(t))

Optical depth, analytic for the exponential profile (A = sigma_0 exp(-(o_y - y_0) / H), k = d_y / H):

    tau(t) = A (1 - exp(-k t)) / k        (-> A t as k -> 0: horizontal rays and homogeneous fog)

so tau(inf) = A / k is finite for rays going up (k > 0): the sky through height fog keeps a finite fog amount,
and T = 0 for rays that never leave it. tau inverts in closed form, t(tau) = -log(1 - tau k / A) / k.

In-scattering. With tau as the integration variable, T sigma dt = -dT, and the integral is sum_j J_j (T_j0 -
T_j1) over FOG_SAMPLES segments of equal optical depth, each with the source J at its middle (in tau). That is
exact where J is constant along the ray -- homogeneous fog with uniform lighting gives L = L_s T + J (1 - T) --
and puts the samples where the fog is, not where the ray is long. Segments cover tau up to FOG_TAU_MAX (T =
exp(-FOG_TAU_MAX) = 0.1 %); the last one runs on to t_s. The source J = FOG_ALBEDO x (sun + ambient):

  - sun:      p_g(d . l) E_sun, l toward the sun, E_sun its irradiance (unshadowed: the fog is not shadowed by
              the geometry -- sunlit fog inside a house is a limitation of this pass);
  - ambient:  the GI's irradiance in the air, for an isotropic phase (the ambient light is low-frequency, the
              anisotropy is left to the sun). The radiance averaged over the sphere is fluence / 4 pi; the volume
              stores irradiance E(+-a) on the six axis faces, and sum_a E(+a) + E(-a) = integral L (|x| + |y| + |z|)
              over the sphere, whose weight averages 3/2: fluence ~ (2/3) sum_6 E = 4 mean_6 E, so

                  J_ambient = mean_6 E / pi           (exact for uniform light: E = pi L on every face)

              read from the probes by plain trilinear interpolation (no surface: no visibility weighting); a
              point outside every cascade gets the open sky's irradiance, so unlit rays take the sky's light.

Punctual lights do not scatter in the fog (a limitation). fog_density = 0 leaves the image untouched (the pass is
skipped). Pure NumPy on the composed image, depth and view rays, so the GL and the CPU renderers share it.
"""

from __future__ import annotations

import math

import numpy as np

FOG_ALBEDO = 1.0  # single-scattering albedo of water droplets in the visible (absorption is negligible)
FOG_TAU_MAX = -math.log(1e-3)  # optical depth the in-scatter samples cover (beyond it T < 0.1 %)
SHALLOW_K = 1e-9  # 1/m: below this |d_y / H| the ray is treated as horizontal (tau = A t)
FACE_NORMALS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], np.float64)


def fog_coefficients(origin_y: float, dir_y, weather):
    """(A, k): tau(t) = A (1 - exp(-k t)) / k for rays from height origin_y with direction y components dir_y."""
    h = float(weather.fog_scale_height)
    a = float(weather.fog_density) * math.exp(-(float(origin_y) - weather.fog_base_height) / h)
    k = np.asarray(dir_y, np.float64) / h
    return a, k


def optical_depth(a: float, k, t) -> np.ndarray:
    """tau(t) of the module docstring (t may be inf)."""
    k = np.asarray(k, np.float64)
    t = np.broadcast_to(np.asarray(t, np.float64), k.shape)
    shallow = np.abs(k) < SHALLOW_K
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        kt = k * t
        curved = -np.expm1(-kt) / np.where(shallow, 1.0, k)
        curved = np.where(np.isinf(t), np.where(k > 0, 1.0 / np.where(shallow, 1.0, k), np.inf), curved)
        tau = a * np.where(shallow, t, curved)
    return np.where(np.isnan(tau), np.inf, np.maximum(tau, 0.0))


def distance_at_depth(a: float, k, tau) -> np.ndarray:
    """t(tau), the inverse of optical_depth (tau below tau(inf))."""
    k = np.asarray(k, np.float64)
    tau = np.asarray(tau, np.float64)
    shallow = np.abs(k) < SHALLOW_K
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.minimum(tau * k / a, 1.0 - 1e-12)  # < 1: tau < A / k for rays going up
        curved = -np.log1p(-x) / np.where(shallow, 1.0, k)
    return np.where(shallow, tau / a, curved)


def henyey_greenstein(cos_theta, g: float) -> np.ndarray:
    """p(theta) = (1 - g^2) / (4 pi (1 + g^2 - 2 g cos theta)^(3/2)), normalised over the sphere."""
    c = np.asarray(cos_theta, np.float64)
    return (1.0 - g * g) / (4.0 * math.pi * (1.0 + g * g - 2.0 * g * c) ** 1.5)


def apply_fog(image, distance, directions, origin, weather, sun=None, ambient=None, samples: int = 4) -> np.ndarray:
    """The fogged image (H, W, 3) float32 (module docstring).

    image: linear radiance (H, W, 3); distance: (H, W) metres from ``origin`` along each pixel's ray to its surface,
    inf for the sky; directions: (H, W, 3) unit view rays; weather: a clipgi.Weather; sun: a clipgi.Sun or None;
    ambient: None or a callable(points (N, 3)) -> (N, 3) ambient in-scatter radiance J_ambient (W/(m^2 sr)) at
    points in the air; samples: in-scatter segments per ray (config.fog_samples)."""
    img = np.asarray(image, np.float32)
    if weather is None or weather.fog_density <= 0.0:
        return img
    h, w = img.shape[:2]
    d = np.asarray(directions, np.float64).reshape(-1, 3)
    dist = np.asarray(distance, np.float64).reshape(-1)
    o = np.asarray(origin, np.float64).reshape(3)
    a, k = fog_coefficients(o[1], d[:, 1], weather)
    tau_end = optical_depth(a, k, dist)
    tau_seg = np.minimum(tau_end, FOG_TAU_MAX)
    n = max(int(samples), 1)
    source = np.zeros((len(d), 3), np.float64)
    if sun is not None and np.any(np.asarray(sun.irradiance) > 0.0):
        cos = d @ np.asarray(sun.direction, np.float64)
        source += henyey_greenstein(cos, weather.fog_anisotropy)[:, None] * np.asarray(sun.irradiance, np.float64)
    inscatter = np.zeros((len(d), 3), np.float64)
    for j in range(n):
        t0 = np.exp(-tau_seg * (j / n))
        t1 = np.exp(-tau_end) if j == n - 1 else np.exp(-tau_seg * ((j + 1) / n))
        src = source
        if ambient is not None:
            t_mid = distance_at_depth(a, k, tau_seg * ((j + 0.5) / n))
            t_mid = np.where(np.isfinite(dist), np.minimum(t_mid, dist), t_mid)
            pts = o + d * t_mid[:, None]
            amb = np.asarray(ambient(pts), np.float64).reshape(-1, 3)
            src = source + np.clip(np.nan_to_num(amb, nan=0.0, posinf=0.0), 0.0, None)
        inscatter += src * (t0 - t1)[:, None]
    out = img.reshape(-1, 3).astype(np.float64) * np.exp(-tau_end)[:, None] + FOG_ALBEDO * inscatter
    return np.clip(np.nan_to_num(out, nan=0.0, posinf=0.0), 0.0, None).astype(np.float32).reshape(h, w, 3)


def ambient_from_irradiance(irradiance):
    """A J_ambient callable for apply_fog from an irradiance function ``irradiance(points, normals)`` (the GI's
    probes): mean over the six axis faces / pi (module docstring)."""

    def ambient(points):
        p = np.asarray(points, np.float64)
        pts = np.repeat(p, 6, axis=0)
        nrm = np.tile(FACE_NORMALS, (len(p), 1))
        e = np.asarray(irradiance(pts, nrm), np.float64).reshape(len(p), 6, 3)
        return e.mean(axis=1) / math.pi

    return ambient
