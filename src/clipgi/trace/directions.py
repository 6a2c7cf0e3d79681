"""Fixed, well-distributed probe ray directions (seed: "cluster ray directions"; notes: "1,024 fixed
Poisson-disk directions per probe (not rotated per frame, for cache coherence), traced in 16 groups of 64").

Each ray count N gets its own spherical-Fibonacci set (golden-angle spiral with equal-area latitude
bands, cell area 4 pi / N), so the 64-, 256- and 1024-ray sets are each well distributed on their own
rather than being sub-samples of one another. Within a set the directions are ordered so that every run of
``group_size`` consecutive rays is a compact cluster on the sphere (balanced recursive bisection along the
axis of largest spread), which is what keeps neighbouring threads marching similar paths.

The directions are Monte-Carlo samples of the uniform sphere, so the ambient-cube face estimator is

    E_f = (4 pi / N) * sum_i L_i max(0, a_f . d_i)        (a_f: face axis +x, -x, +y, -y, +z, -z)

``face_weights`` returns these weights with the quadrature normalised per face,
k_f = pi / sum_i max(0, a_f . d_i)  (= 4 pi / N up to the set's quadrature error), so a uniform radiance L
gives exactly pi L on every face; for any other radiance the two differ by that same small factor.

Per-probe rotations are deliberately not used (coherence). ``random_rotation`` gives one rotation for the
whole set per frame, for callers that prefer to trade the fixed pattern's small bias for noise that the
temporal blend averages out (config.probe_ray_rotation, off by default as in the notes).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from .sky import FACE_AXES

GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))  # 2 pi / phi^2, radians


def fibonacci_sphere(count: int) -> np.ndarray:
    """(count, 3) float64 unit directions of the spherical Fibonacci point set.

    Point i: y_i = 1 - (2 i + 1) / count (equal-area bands), azimuth i * golden angle."""
    n = _check_count(count, "count")
    i = np.arange(n, dtype=np.float64)
    y = 1.0 - (2.0 * i + 1.0) / n
    r = np.sqrt(np.maximum(0.0, 1.0 - y * y))
    phi = i * GOLDEN_ANGLE
    return np.stack([r * np.cos(phi), y, r * np.sin(phi)], axis=1)


def cluster_order(dirs: np.ndarray, group_size: int) -> np.ndarray:
    """Permutation of ``dirs`` (N,3) such that consecutive runs of ``group_size`` form compact clusters.

    Balanced recursive bisection: a set destined for g groups is split, along the principal axis of its
    points (largest second moment about their mean), into g//2 and g - g//2 groups' worth of points."""
    d = np.asarray(dirs, dtype=np.float64)
    if d.ndim != 2 or d.shape[1] != 3:
        raise ValueError(f"dirs must have shape (N, 3), got {d.shape}")
    gs = _check_count(group_size, "group_size")
    order = np.empty(len(d), dtype=np.int64)
    # iterative stack instead of recursion: (indices, number of groups, write offset)
    stack = [(np.arange(len(d)), max(1, math.ceil(len(d) / gs)), 0)]
    while stack:
        idx, groups, at = stack.pop()
        if groups <= 1 or len(idx) <= gs:
            order[at:at + len(idx)] = idx
            continue
        p = d[idx]
        centred = p - p.mean(axis=0)
        _, vecs = np.linalg.eigh(centred.T @ centred)
        key = centred @ vecs[:, -1]
        sorted_idx = idx[np.argsort(key, kind="stable")]
        g_left = groups // 2
        n_left = min(g_left * gs, round(len(idx) * g_left / groups))
        n_left = max(n_left, len(idx) - (groups - g_left) * gs)
        stack.append((sorted_idx[n_left:], groups - g_left, at + n_left))
        stack.append((sorted_idx[:n_left], g_left, at))
    return order


@lru_cache(maxsize=16)
def _ray_directions_cached(count: int, group_size: int) -> np.ndarray:
    d = fibonacci_sphere(count)
    d = d[cluster_order(d, group_size)]
    d.setflags(write=False)
    return d


def ray_directions(count: int, group_size: int = 64) -> np.ndarray:
    """The fixed (count, 3) float64 unit ray directions for a probe trace of ``count`` rays, clustered in
    groups of ``group_size`` (read-only, cached)."""
    return _ray_directions_cached(_check_count(count, "count"), _check_count(group_size, "group_size"))


def face_weights(dirs: np.ndarray) -> np.ndarray:
    """(N, 6) float64 weights W[i, f] = k_f max(0, a_f . d_i) with k_f = pi / sum_i max(0, a_f . d_i), so
    E_f = sum_i W[i, f] L_i is the ambient-cube face irradiance (exact for uniform radiance)."""
    d = np.asarray(dirs, dtype=np.float64)
    if d.ndim != 2 or d.shape[1] != 3 or len(d) == 0:
        raise ValueError(f"dirs must have shape (N, 3) with N >= 1, got {d.shape}")
    cos = np.clip(d @ FACE_AXES.T, 0.0, None)
    total = cos.sum(axis=0)
    if np.any(total <= 0.0):
        raise ValueError("dirs leave an ambient-cube face without any ray in its hemisphere")
    return np.ascontiguousarray(cos * (math.pi / total))


@lru_cache(maxsize=8)
def _rotated_cached(count: int, group_size: int, rotation: bytes | None) -> tuple[np.ndarray, np.ndarray]:
    dirs = _ray_directions_cached(count, group_size)
    if rotation is not None:
        dirs = np.ascontiguousarray(dirs @ np.frombuffer(rotation, np.float64).reshape(3, 3).T)
    fw = face_weights(dirs)
    dirs.flags.writeable = False
    fw.flags.writeable = False
    return dirs, fw


def probe_ray_set(count: int, group_size: int = 64, rotation=None) -> tuple[np.ndarray, np.ndarray]:
    """(dirs (count, 3), face weights (count, 6)) of a probe trace: ray_directions rotated by ``rotation`` (a
    3x3 orthonormal matrix, or None) and their face_weights; read-only, cached for the last few rotations
    (a frame's queues share one: three ~0.1 ms recomputations a frame otherwise)."""
    key = None
    if rotation is not None:
        rot = np.ascontiguousarray(rotation, np.float64)
        if rot.shape != (3, 3) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6):
            raise ValueError("rotation must be a 3x3 orthonormal matrix")
        key = rot.tobytes()
    return _rotated_cached(_check_count(count, "count"), _check_count(group_size, "group_size"), key)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random 3x3 rotation matrix (QR of a Gaussian matrix with the sign fix, det = +1)."""
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def _check_count(value, name: str) -> int:
    try:
        n = int(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive integer, got {value!r}") from None
    if n != value or n < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return n
