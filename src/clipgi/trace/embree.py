"""Exact triangle hits through Embree 4 (embreex): the bridge for what the voxels cannot resolve.

The voxel clipmap is a conservative, one-voxel-thick stand-in for the scene: it grows every occluder by up to a
cell, which is right for the probes' diffuse gathering but wrong for a sharp shadow seen up close (the Cornell
box's short block shadowed the floor strip in front of it -- lit in the path tracer -- at 2.5 cm voxels).
``TriangleOccluder`` answers shadow-ray queries against the real triangles instead.

Threads: one ``EmbreeScene.run`` call uses one core but releases the GIL (toolchain notes), so a batch is cut
into chunks run on a small thread pool of numba's thread count -- the same threads the voxel kernels use.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

CHUNKS_PER_THREAD = 4  # a batch is cut into threads x this many chunks (load balance)
MIN_CHUNK = 4096  # rays: smaller batches run in one call


def embree_available() -> str | None:
    """None when embreex imports, else why not (for error messages)."""
    try:
        from embreex import rtcore_scene  # noqa: F401
    except ImportError as e:  # pragma: no cover - embreex is a core dependency
        return f"embreex (Embree 4) is not installed: {e}"
    return None


ORIGIN_GRID = 16.0  # metres: the occluder's origin is its triangles' box centre rounded to this (exact in float32)


class TriangleOccluder:
    """Shadow-ray queries against a fixed set of world-space triangles (T, 3, 3).

    Embree works in float32, which far from the world origin is coarse (1e6 m: 6 cm steps): the triangles are
    kept relative to ``origin`` -- their box centre rounded to ORIGIN_GRID metres, subtracted in float64 -- and
    ray origins are moved the same way (give them as float64 to keep their precision)."""

    def __init__(self, triangles, threads: int | None = None):
        t64 = np.asarray(triangles, np.float64)
        if t64.ndim != 3 or t64.shape[1:] != (3, 3):
            raise ValueError(f"triangles must have shape (T, 3, 3), got {t64.shape}")
        if not np.all(np.isfinite(t64)):
            raise ValueError("triangles contain NaN or Inf")
        self.origin = np.zeros(3)
        if len(t64):
            lo, hi = t64.min(axis=(0, 1)), t64.max(axis=(0, 1))
            self.origin = np.round((lo + hi) / 2 / ORIGIN_GRID) * ORIGIN_GRID
        tris = np.ascontiguousarray(t64 - self.origin, np.float32)
        self.triangle_count = len(tris)
        self._scene = None
        if len(tris):
            why = embree_available()
            if why:
                raise RuntimeError(why)
            from embreex import rtcore_scene as rtcs
            from embreex.mesh_construction import TriangleMesh

            self._scene = rtcs.EmbreeScene()
            TriangleMesh(self._scene, tris)
        if threads is None:
            import numba

            threads = numba.get_num_threads()
        self.threads = max(1, int(threads))
        self._pool = ThreadPoolExecutor(max_workers=self.threads) if self.threads > 1 else None

    def occluded(self, origins, directions, t_max) -> np.ndarray:
        """(N,) bool: does a triangle cross o + t d for 0 < t < t_max[i]? (directions need not be unit:
        t is in units of |d|). Rays with t_max <= 0 are never occluded."""
        o = self.local(origins)
        d = np.ascontiguousarray(directions, np.float32)
        t = np.ascontiguousarray(t_max, np.float32).reshape(-1)
        n = len(o)
        if o.shape != (n, 3) or d.shape != (n, 3) or t.shape != (n,):
            raise ValueError(f"origins, directions must be (N, 3) and t_max (N,), got {o.shape}, {d.shape}, "
                             f"{t.shape}")
        out = np.zeros(n, bool)
        live = t > 0
        n_live = int(np.count_nonzero(live))
        if self._scene is None or n_live == 0:
            return out
        if n_live < n:
            o, d, t = o[live], d[live], t[live]

        def run(idx):
            return self._scene.run(o[idx], d[idx], dists=t[idx], query="OCCLUDED")

        if self._pool is None or n_live < 2 * MIN_CHUNK:
            hit = run(slice(None))
        else:
            cuts = np.linspace(0, n_live, min(self.threads * CHUNKS_PER_THREAD, n_live // MIN_CHUNK) + 1).astype(int)
            hit = np.concatenate(list(self._pool.map(run, [slice(a, b) for a, b in zip(cuts[:-1], cuts[1:])])))
        out[live] = hit >= 0  # embreex: 0 = occluded, -1 = free
        return out

    def intersect(self, origins, directions, t_max, local: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Closest hits along o + t d, 0 < t < t_max (unit directions; t_max a scalar or (N,)): (t (N,) float32,
        inf where nothing is hit; Ng (N, 3) float32 the hit triangle's geometric normal, not normalised, either
        side; zeros where nothing is hit). Probe rays of the exact-hit mode (config.trace "triangles"). local: the
        origins are already relative to self.origin (``local(origins)``)."""
        n = len(origins)
        t_out = np.full(n, np.inf, np.float32)
        ng = np.zeros((n, 3), np.float32)
        for idx, r in self._closest(origins, directions, t_max, local):
            hit = r["primID"] >= 0
            t_out[idx] = np.where(hit, r["tfar"], np.inf)
            ng[idx] = np.where(hit[:, None], r["Ng"], 0.0)
        return t_out, ng

    def _closest(self, origins, directions, t_max, local: bool = False) -> list:
        """Embree's closest-hit query over the rays, in chunks on the thread pool: [(slice, result dict)]
        (empty when there is no geometry or no ray). local: as for intersect."""
        o = np.ascontiguousarray(origins, np.float32) if local else self.local(origins)
        d = np.ascontiguousarray(directions, np.float32)
        n = len(o)
        t = np.array(np.broadcast_to(np.asarray(t_max, np.float32), (n,)))  # a writable copy (embreex)
        if o.shape != (n, 3) or d.shape != (n, 3):
            raise ValueError(f"origins, directions must be (N, 3), got {o.shape}, {d.shape}")
        if self._scene is None or n == 0:
            return []

        def run(idx):
            return idx, self._scene.run(o[idx], d[idx], dists=t[idx], output=1)

        if self._pool is None or n < 2 * MIN_CHUNK:
            return [run(slice(None))]
        cuts = np.linspace(0, n, min(self.threads * CHUNKS_PER_THREAD, n // MIN_CHUNK) + 1).astype(int)
        return list(self._pool.map(run, [slice(a, b) for a, b in zip(cuts[:-1], cuts[1:])]))

    def closest_hits(self, origins, directions, t_max) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Closest hits along o + t d, 0 < t < t_max (t_max a scalar or (N,)): (t (N,) float32, inf where nothing
        is hit; prim (N,) int32 the hit triangle's index in the ``triangles`` given, -1 where nothing is hit;
        u, v (N,) float32 its barycentrics: the hit is (1 - u - v) v0 + u v1 + v v2). Primary rays of the CPU
        g-buffer (clipgi.render.embree_renderer)."""
        n = len(origins)
        t_out = np.full(n, np.inf, np.float32)
        prim = np.full(n, -1, np.int32)
        u = np.zeros(n, np.float32)
        v = np.zeros(n, np.float32)
        for idx, r in self._closest(origins, directions, t_max):
            hit = r["primID"] >= 0
            prim[idx] = r["primID"]
            t_out[idx] = np.where(hit, r["tfar"], np.inf)
            u[idx], v[idx] = r["u"], r["v"]
        return t_out, prim, u, v

    def local(self, origins) -> np.ndarray:
        """World ray origins (N, 3) made relative to self.origin, float32 (the subtraction in float64): what
        ``intersect(..., local=True)`` takes."""
        if not np.any(self.origin):
            return np.ascontiguousarray(origins, np.float32)
        o = np.asarray(origins, np.float64)
        return np.ascontiguousarray(o - self.origin if o.ndim == 2 and o.shape[1] == 3 else o, np.float32)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False)
            self._pool = None

    def __repr__(self) -> str:
        return f"TriangleOccluder({self.triangle_count} triangles, {self.threads} threads)"
