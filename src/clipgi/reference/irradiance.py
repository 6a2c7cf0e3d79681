"""Reference irradiance at arbitrary points: Monte Carlo over the hemisphere with Mitsuba's path tracer.

For a point p with unit normal n, E(p, n) = integral over the hemisphere of L_i(p, w) (n . w) dw.
With directions drawn from the cosine density pdf(w) = (n . w) / pi,  E = pi * mean(L_i), and the standard
error of that estimate is pi * s / sqrt(spp) (s = sample standard deviation of L_i).

L_i(p, w) is ``integrator.sample`` of Mitsuba's "path" integrator for the ray (p + offset n, w). A ray can
never hit a delta light (sun, point, spot), so E is exactly "sky + emissive surfaces + bounced light",
where the bounced part DOES include the delta lights (they are sampled at every later path vertex).
With ``exclude_delta=False`` their direct term is added analytically with a shadow ray:
sun E_s max(0, n.s) V; point I max(0, n.l) / d^2 V; spot the same times clipgi's cone falloff.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from ..scene import Scene
from . import cache as _cache
from .convert import to_mitsuba
from .progress import ProgressArg, reporter
from .variant import activate, is_vectorized, select_variant

# Rays per Mitsuba wavefront call (bounds memory: ~1 KiB of path state per ray in llvm_ad_rgb).
DEFAULT_CHUNK_RAYS = 1 << 20
# Ray origins are pushed off the surface by OFFSET_ABS + OFFSET_REL * (largest |coordinate|): ~30 float32
# ulps at that magnitude plus 0.1 mm, enough to escape the surface the point lies on.
OFFSET_ABS_M = 1e-4
OFFSET_REL = 4e-6
# Shadow rays to point / spot lights stop this fraction short of the light.
SHADOW_SHORTEN = 1e-4


def _as_points(a, name: str) -> np.ndarray:
    p = np.asarray(a, dtype=np.float64)
    if p.ndim == 1 and p.size == 3:
        p = p.reshape(1, 3)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{name} must be (N, 3), got shape {np.shape(a)}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} contains NaN or Inf")
    return p


def tangent_frames(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal tangents (t, b) with (t, b, n) right-handed, for unit normals (N, 3)
    (Duff et al. 2017, "Building an orthonormal basis, revisited")."""
    sign = np.where(n[:, 2] >= 0.0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t = np.stack([1.0 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], axis=1)
    bt = np.stack([b, sign + n[:, 1] ** 2 * a, -n[:, 1]], axis=1)
    return t, bt


def cosine_directions(n: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Cosine-weighted directions around unit normals n (M, 3) from uniform u (M, 2) in [0, 1):
    r = sqrt(u0), phi = 2 pi u1, local (r cos phi, r sin phi, sqrt(1 - u0))."""
    t, b = tangent_frames(n)
    r = np.sqrt(u[:, 0])
    phi = 2.0 * math.pi * u[:, 1]
    z = np.sqrt(np.maximum(0.0, 1.0 - u[:, 0]))
    d = (r * np.cos(phi))[:, None] * t + (r * np.sin(phi))[:, None] * b + z[:, None] * n
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def default_offset(scene: Scene, points: np.ndarray) -> float:
    lo, hi = scene.bounds
    big = max(float(np.max(np.abs(lo))), float(np.max(np.abs(hi))), float(np.max(np.abs(points), initial=0.0)))
    return OFFSET_ABS_M + OFFSET_REL * big


def _chunk_seed(seed: int, chunk: int) -> int:
    return (int(seed) * 0x9E3779B1 + chunk * 0x85EBCA6B + 0x6A09E667) % (1 << 32)


def _trace(mi, mscene, origins: np.ndarray, dirs: np.ndarray, sampler_seed: int, vectorized: bool) -> np.ndarray:
    """Radiance (M, 3) float64 arriving along each ray, from Mitsuba's integrator."""
    integrator = mscene.integrator()
    m = len(origins)
    sampler = mi.load_dict({"type": "independent"})
    if vectorized:
        sampler.seed(sampler_seed, m)
        ray = mi.Ray3f(mi.Point3f(np.ascontiguousarray(origins.T, np.float32)),
                       mi.Vector3f(np.ascontiguousarray(dirs.T, np.float32)))
        spec, _, _ = integrator.sample(mscene, sampler, ray)
        return np.asarray(spec, np.float64).T.reshape(m, 3)
    sampler.seed(sampler_seed)
    out = np.empty((m, 3))
    for i in range(m):  # scalar variant: one ray per call
        ray = mi.Ray3f(mi.ScalarPoint3f(*origins[i]), mi.ScalarVector3f(*dirs[i]))
        spec, _, _ = integrator.sample(mscene, sampler, ray)
        out[i] = np.asarray(spec, np.float64).reshape(3)
        sampler.advance()
    return out


def _visible(mi, mscene, origins, dirs, maxt, vectorized: bool) -> np.ndarray:
    """True where the segment origin + t dir, 0 < t < maxt, hits nothing."""
    if vectorized:
        ray = mi.Ray3f(mi.Point3f(np.ascontiguousarray(origins.T, np.float32)),
                       mi.Vector3f(np.ascontiguousarray(dirs.T, np.float32)))
        ray = mi.Ray3f(ray, mi.Float(np.ascontiguousarray(maxt, np.float32)))
        return ~np.asarray(mscene.ray_test(ray), bool).reshape(-1)
    out = np.empty(len(origins), bool)
    for i in range(len(origins)):
        ray = mi.Ray3f(mi.Ray3f(mi.ScalarPoint3f(*origins[i]), mi.ScalarVector3f(*dirs[i])), float(maxt[i]))
        out[i] = not bool(mscene.ray_test(ray))
    return out


def direct_delta_irradiance(mi, mscene, scene: Scene, origins, normals, vectorized: bool) -> np.ndarray:
    """Shadowed direct irradiance (N, 3) from the sun, point and spot lights (see module docstring)."""
    e = np.zeros((len(origins), 3))
    if scene.sun is not None and max(scene.sun.irradiance) > 0:
        s = np.broadcast_to(np.asarray(scene.sun.direction, np.float64), origins.shape)
        cos = np.maximum(0.0, normals @ np.asarray(scene.sun.direction))
        lit = cos > 0
        if lit.any():
            v = _visible(mi, mscene, origins[lit], s[lit], np.full(lit.sum(), np.inf), vectorized)
            e[lit] += (cos[lit] * v)[:, None] * np.asarray(scene.sun.irradiance)
    lights = [(pl, None) for pl in scene.point_lights.values()] + [(sl, sl) for sl in scene.spot_lights.values()]
    for light, spot in lights:
        to_l = np.asarray(light.position) - origins
        dist = np.linalg.norm(to_l, axis=1)
        ok = dist > 0
        ldir = to_l / np.where(ok, dist, 1.0)[:, None]
        factor = np.maximum(0.0, np.sum(normals * ldir, axis=1)) / np.where(ok, dist, 1.0) ** 2
        if spot is not None:  # angle between the spot axis and the direction light -> point
            factor *= spot.falloff(-(ldir @ np.asarray(spot.direction)))
        lit = ok & (factor > 0)
        if lit.any():
            v = _visible(mi, mscene, origins[lit], ldir[lit], dist[lit] * (1 - SHADOW_SHORTEN), vectorized)
            e[lit] += (factor[lit] * v)[:, None] * np.asarray(light.intensity)
    return e


def reference_irradiance(scene: Scene, points, normals, *, spp: int = 1024, seed: int = 0,
                         exclude_delta: bool = True, cache: bool = True, return_stderr: bool = False,
                         max_depth: int = -1, offset: float | None = None,
                         chunk_rays: int = DEFAULT_CHUNK_RAYS, progress: ProgressArg = None,
                         variant: str | None = None):
    """Reference irradiance E (N, 3) float32, W/m^2, at ``points`` facing unit ``normals`` (both (N, 3)).

    Sky + emissive surfaces + all bounced light; with ``exclude_delta`` (default) NOT the direct light of
    the sun / point / spot lights (the part the GI solver gets from its shadow maps). ``spp`` cosine-weighted
    rays per point; ``max_depth`` -1 = unbounded path length. With ``return_stderr`` also returns the
    standard error (N, 3) of each value (pi s / sqrt(spp); inf for spp = 1). Results are cached on disk
    (see cache.py) unless ``cache=False``. ``progress``: callable(done_rays, total_rays) or True (rich bar).
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a clipgi.Scene, got {type(scene).__name__}")
    p = _as_points(points, "points")
    n = _as_points(normals, "normals")
    if n.shape != p.shape:
        raise ValueError(f"normals must have the shape of points {p.shape}, got {n.shape}")
    ln = np.linalg.norm(n, axis=1)
    if np.any(ln < 1e-12):
        raise ValueError(f"normals must be non-zero (normal {int(np.argmax(ln < 1e-12))} is zero)")
    n = n / ln[:, None]
    if isinstance(spp, bool) or not isinstance(spp, (int, np.integer)) or spp < 1:
        raise ValueError(f"spp must be an integer >= 1, got {spp!r}")
    if not isinstance(chunk_rays, (int, np.integer)) or chunk_rays < 1:
        raise ValueError(f"chunk_rays must be an integer >= 1, got {chunk_rays!r}")
    if offset is None:
        offset = default_offset(scene, p)
    elif not (math.isfinite(offset) and offset >= 0):
        raise ValueError(f"offset must be a finite distance >= 0 in metres, got {offset!r}")
    spp, count = int(spp), len(p)
    if count == 0:
        empty = np.zeros((0, 3), np.float32)
        return (empty, empty.copy()) if return_stderr else empty

    variant = variant or select_variant()
    key = None
    if cache:
        settings = {"spp": spp, "seed": int(seed), "exclude_delta": bool(exclude_delta),
                    "max_depth": int(max_depth), "offset": float(offset), "chunk_rays": int(chunk_rays)}
        key = _cache.result_key("irradiance", scene, settings,
                                {"points": p.astype(np.float32), "normals": n.astype(np.float32)}, variant)
        hit = _cache.load("irradiance", key)
        if hit is not None:
            return (hit["irradiance"], hit["stderr"]) if return_stderr else hit["irradiance"]

    e, se = _render_irradiance(scene, p, n, spp, int(seed), exclude_delta, max_depth, float(offset),
                               int(chunk_rays), progress, variant)
    if key is not None:
        _cache.save("irradiance", key, {"irradiance": e, "stderr": se})
    return (e, se) if return_stderr else e


def _render_irradiance(scene, p, n, spp, seed, exclude_delta, max_depth, offset, chunk_rays, progress, variant):
    """The uncached estimate: (E, stderr) as float32 (N, 3)."""
    mi = activate(variant)
    vectorized = is_vectorized(variant)
    if not vectorized:
        chunk_rays = min(chunk_rays, 1 << 14)
    mscene = mi.load_dict(to_mitsuba(scene, max_depth=max_depth, point_light_spheres=False, variant=variant))
    origins_all = p + offset * n
    count = len(p)
    total = count * spp
    acc = np.zeros((count, 3))
    acc2 = np.zeros((count, 3))
    with reporter(progress, total, "reference irradiance") as update:
        for chunk, start in enumerate(range(0, total, chunk_rays)):
            idx = np.arange(start, min(start + chunk_rays, total))
            point = idx // spp  # ray k of point i is flat index i * spp + k
            rng = np.random.default_rng([seed, chunk])
            dirs = cosine_directions(n[point], rng.random((len(idx), 2)))
            radiance = _trace(mi, mscene, origins_all[point], dirs, _chunk_seed(seed, chunk), vectorized)
            bad = ~np.isfinite(radiance)
            if bad.any():  # a NaN / Inf path must not poison E, but must not pass silently either
                warnings.warn(f"reference irradiance: {int(bad.any(axis=1).sum())} non-finite path samples "
                              "counted as 0", RuntimeWarning, stacklevel=3)
                radiance = np.where(bad, 0.0, radiance)
            for c in range(3):
                acc[:, c] += np.bincount(point, radiance[:, c], minlength=count)
                acc2[:, c] += np.bincount(point, radiance[:, c] ** 2, minlength=count)
            update(idx[-1] + 1)
    mean = acc / spp
    if spp > 1:
        var = np.maximum(0.0, (acc2 - spp * mean ** 2) / (spp - 1))
        stderr = math.pi * np.sqrt(var / spp)
    else:
        stderr = np.full_like(mean, np.inf)
    e = math.pi * mean
    if not exclude_delta:
        e = e + direct_delta_irradiance(mi, mscene, scene, origins_all, n, vectorized)
    return e.astype(np.float32), stderr.astype(np.float32)
