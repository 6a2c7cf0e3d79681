"""Error metrics of the fidelity harness (all on linear RGB, luminance Rec. 709).

- :func:`relative_irradiance_error`: per point |Y(E) - Y(E_ref)| / max(Y(E_ref), floor), floor =
  ``FLOOR_FRACTION`` x mean Y(E_ref) (so that a handful of nearly black reference points cannot dominate the
  mean; 1 % of the mean is far below any error the table is about);
- :func:`rel_mse`: mean over pixels and channels of (x - y)^2 / (y^2 + eps), eps = ``EPS_FRACTION`` x
  mean(y)^2 -- the usual rendering relMSE with its epsilon made scale-free (the scenes' units differ by 10^3);
- :func:`ssim`: structural similarity (scikit-image) of the two images tone-mapped with the *reference's*
  exposure, on luminance in [0, 1] -- a perceptual number the relMSE does not give;
- :func:`leak_ratio`: worst interior / mean exterior irradiance of a closed room, over six normals.
"""

from __future__ import annotations

import numpy as np

LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
FLOOR_FRACTION = 0.01
EPS_FRACTION = 0.01


def luminance(rgb) -> np.ndarray:
    return np.asarray(rgb, np.float64) @ LUMINANCE


def relative_irradiance_errors(estimate, reference) -> np.ndarray:
    """Per-point relative error of luminance irradiance (see the module docstring)."""
    e, r = luminance(estimate), luminance(reference)
    if e.shape != r.shape:
        raise ValueError(f"estimate {np.shape(estimate)} and reference {np.shape(reference)} differ in shape")
    if r.size == 0:
        raise ValueError("no points to compare")
    floor = FLOOR_FRACTION * max(float(np.mean(np.abs(r))), 1e-30)
    return np.abs(e - r) / np.maximum(np.abs(r), floor)


def relative_irradiance_error(estimate, reference) -> float:
    """Mean relative luminance-irradiance error over the points."""
    return float(np.mean(relative_irradiance_errors(estimate, reference)))


def irradiance_ratio(estimate, reference) -> float:
    """mean Y(E) / mean Y(E_ref): the bias (1 = right on average), which the mean relative error does not
    tell apart from scatter."""
    r = float(np.mean(luminance(reference)))
    return float(np.mean(luminance(estimate))) / r if r > 0 else float("nan")


def reference_noise(reference, stderr) -> float:
    """The reference's own noise level: mean over points of stderr(Y) / max(Y, floor) (the floor as above).
    Errors below about this are indistinguishable from the path tracer's noise."""
    r = luminance(reference)
    # stderr of Y from per-channel stderrs, treating the channels as fully correlated (an upper bound)
    s = np.asarray(stderr, np.float64) @ LUMINANCE
    floor = FLOOR_FRACTION * max(float(np.mean(np.abs(r))), 1e-30)
    return float(np.mean(s / np.maximum(np.abs(r), floor)))


def rel_mse(image, reference) -> float:
    """Relative mean squared error of linear images (H, W, 3) (see the module docstring)."""
    x, y = np.asarray(image, np.float64), np.asarray(reference, np.float64)
    if x.shape != y.shape:
        raise ValueError(f"image {x.shape} and reference {y.shape} differ in shape")
    eps = EPS_FRACTION * max(float(np.mean(y)) ** 2, 1e-30)
    return float(np.mean((x - y) ** 2 / (y * y + eps)))


def relative_error_map(image, reference) -> np.ndarray:
    """(H, W) per-pixel |Y(x) - Y(y)| / (Y(y) + 0.1 mean Y(y)) for the heat map."""
    x, y = luminance(image), luminance(reference)
    return np.abs(x - y) / (y + 0.1 * max(float(np.mean(y)), 1e-30))


def display(image, exposure: float) -> np.ndarray:
    """Float sRGB in [0, 1] of linear ``image`` at ``exposure`` stops (clipgi's own tone mapper)."""
    from ..render.tonemap import tonemap

    return tonemap(np.asarray(image, np.float32), exposure).astype(np.float64) / 255.0


def ssim(image, reference, exposure: float | None = None) -> float:
    """SSIM in [-1, 1] of the two images tone-mapped with one exposure (the reference's automatic one)."""
    from skimage.metrics import structural_similarity

    from ..render.tonemap import auto_exposure

    x, y = np.asarray(image, np.float32), np.asarray(reference, np.float32)
    if x.shape != y.shape:
        raise ValueError(f"image {x.shape} and reference {y.shape} differ in shape")
    if exposure is None:
        exposure = auto_exposure(y)
    a, b = luminance(display(x, exposure)), luminance(display(y, exposure))
    win = min(7, *(d if d % 2 else d - 1 for d in a.shape))
    if win < 3:
        raise ValueError(f"image {a.shape} too small for SSIM")
    return float(structural_similarity(a, b, data_range=1.0, win_size=win))


def leak_ratio(interior, exterior) -> float:
    """Light leak of a closed room: the worst over normals k of max_i Y(E_in[k, i]) / mean_j Y(E_out[k, j]).
    ``interior`` (K, N, 3), ``exterior`` (K, M, 3): irradiance at interior / exterior points facing K normals
    (the GI acceptance test's definition: every interior point, every normal, against the open air)."""
    e_in, e_out = luminance(interior), luminance(exterior)
    if e_in.ndim == 1:
        e_in, e_out = e_in[None], e_out[None]
    outside = e_out.mean(axis=-1)
    if np.any(outside <= 0):
        raise ValueError("exterior irradiance is zero: no leak ratio")
    return float(np.max(e_in.max(axis=-1) / outside))


def box_downsample(image, factor: int) -> np.ndarray:
    """Mean over factor x factor pixel blocks (H and W must be multiples of factor)."""
    a = np.asarray(image, np.float64)
    h, w = a.shape[:2]
    if factor < 1 or h % factor or w % factor:
        raise ValueError(f"cannot box-downsample {w}x{h} by {factor}")
    return a.reshape(h // factor, factor, w // factor, factor, -1).mean(axis=(1, 3)).astype(np.float32)
