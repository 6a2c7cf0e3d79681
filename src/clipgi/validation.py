"""Input checks shared by the public functions that take points and directions (clear ValueErrors that name
the argument, never a crash deep inside a kernel)."""

from __future__ import annotations

import numpy as np


def check_points_directions(points, directions, names=("points", "normals")) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) finite float64 points and (N, 3) finite non-zero directions, contiguous; ValueError otherwise.
    ``names`` are the argument names used in the messages."""
    p_name, d_name = names
    p = np.asarray(points, dtype=np.float64)
    d = np.asarray(directions, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{p_name} must have shape (N, 3), got {p.shape}")
    if d.shape != p.shape:
        raise ValueError(f"{d_name} must have the same shape as {p_name} {p.shape}, got {d.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{p_name} contain NaN or Inf")
    if not np.all(np.isfinite(d)):
        raise ValueError(f"{d_name} contain NaN or Inf")
    if np.any(np.einsum("ij,ij->i", d, d) < 1e-24):  # |d| < 1e-12, without norm's slower reduction
        raise ValueError(f"{d_name} contain a zero vector")
    return np.ascontiguousarray(p), np.ascontiguousarray(d)
