"""Many placed copies of one mesh, stored as arrays, with a 2-D chunk index (pure data).

A million trees cannot be a million :class:`clipgi.scene.mesh.Instance` objects (a Python object and a 4x4
float64 matrix each: ~250 bytes plus the scene's per-object bookkeeping, and every consumer iterating them).
An :class:`InstanceSet` holds one mesh and, per copy, a position (x, y, z), a yaw about +Y and a uniform scale:
20 bytes, plus its world box (24 bytes). The world transform of copy k is

    translate(position[k]) @ rotate_y(yaw[k]) @ scale(scale[k])          (clipgi.scenes.shapes' conventions)

**Chunk index.** The copies are sorted by the cell of a uniform ``chunk_size`` grid over x / z that holds
their position (CSR: the copies of chunk c are ``[starts[c], starts[c + 1])``), and each chunk keeps the union
of its copies' world boxes. ``query(lo, hi)`` -- the copies whose world box overlaps the box [lo, hi] -- looks
only at the grid cells the box (grown by the largest copy's horizontal reach) covers, then tests those copies'
boxes: its cost follows the copies near the box, not the set's size. ``query_brute`` is the NumPy twin over
every copy (tests). The renderer draws chunk ranges (one instanced draw per chunk) and the voxel fill gathers
through ``query``.

World boxes are conservative: a copy's horizontal extent is its mesh's largest distance from the object-space
Y axis times its scale (whatever the yaw), its vertical extent the mesh's y range times its scale.
"""

from __future__ import annotations

import numpy as np

from ..errors import SceneError
from .mesh import Mesh

DEFAULT_CHUNK_SIZE = 128.0  # metres per chunk cell (a few hundred copies per cell at the Puget Sound density)
MAX_CHUNKS = 1 << 22  # grid cells per set at most (a chunk_size far too small for the set's extent is a typo)


class InstanceSet:
    """``InstanceSet(mesh, positions, yaw=None, scale=None, chunk_size=128.0, lod_mesh=None, name=...)``.

    mesh: a :class:`clipgi.scene.mesh.Mesh` (its own ``transform`` is ignored: the copies place it);
    positions: (N, 3) world metres; yaw: (N,) radians about +Y (None: 0); scale: (N,) > 0 (None: 1);
    lod_mesh: an optional cheaper Mesh the rasterizer draws far away (clipgi.render.culling), same material.
    Copies are stored in chunk order (``order`` maps a stored index to the given one). Raises SceneError
    naming the argument on bad input."""

    def __init__(self, mesh: Mesh, positions, yaw=None, scale=None, chunk_size: float = DEFAULT_CHUNK_SIZE,
                 lod_mesh: Mesh | None = None, name: str = "instances"):
        if not isinstance(mesh, Mesh):
            raise SceneError(f"instance set {name!r}: mesh must be a clipgi Mesh, got {type(mesh).__name__}")
        if lod_mesh is not None and not isinstance(lod_mesh, Mesh):
            raise SceneError(f"instance set {name!r}: lod_mesh must be a clipgi Mesh or None, "
                             f"got {type(lod_mesh).__name__}")
        p = _array(positions, "positions", name)
        if p.ndim != 2 or p.shape[1] != 3:
            raise SceneError(f"instance set {name!r}: positions must be (N, 3) metres, got shape {p.shape}")
        n = len(p)
        yaw = np.zeros(n) if yaw is None else _array(yaw, "yaw", name)
        scale = np.ones(n) if scale is None else _array(scale, "scale", name)
        for arr, what in ((yaw, "yaw"), (scale, "scale")):
            if arr.shape != (n,):
                raise SceneError(f"instance set {name!r}: {what} must be ({n},), one per position, got {arr.shape}")
        if n and not np.all(scale > 0):
            raise SceneError(f"instance set {name!r}: scale must be > 0 for every copy "
                             f"(copy {int(np.argmin(scale > 0))} has {float(scale[np.argmin(scale > 0)])})")
        cs = float(chunk_size) if np.isscalar(chunk_size) else float("nan")
        if not (np.isfinite(cs) and cs > 0):
            raise SceneError(f"instance set {name!r}: chunk_size must be a positive number of metres, "
                             f"got {chunk_size!r}")
        self.name, self.mesh, self.lod_mesh, self.chunk_size = name, mesh, lod_mesh, cs
        # the mesh's reach: largest distance from the object Y axis, and its y range (object space)
        v = mesh.vertices.astype(np.float64)
        if lod_mesh is not None and len(lod_mesh.vertices):
            v = np.concatenate([v, lod_mesh.vertices.astype(np.float64)])
        self.object_radius = float(np.sqrt(v[:, 0] ** 2 + v[:, 2] ** 2).max()) if len(v) else 0.0
        self.object_y = (float(v[:, 1].min()), float(v[:, 1].max())) if len(v) else (0.0, 0.0)

        # the chunk grid over the positions' x / z
        lo_xz = p[:, [0, 2]].min(axis=0) if n else np.zeros(2)
        hi_xz = p[:, [0, 2]].max(axis=0) if n else np.zeros(2)
        dims = np.maximum(np.floor((hi_xz - lo_xz) / cs).astype(np.int64) + 1, 1)
        if int(dims[0]) * int(dims[1]) > MAX_CHUNKS:
            raise SceneError(f"instance set {name!r}: chunk_size {cs:g} m makes {int(dims[0]) * int(dims[1])} chunk "
                             f"cells over the set's {hi_xz - lo_xz} m extent (at most {MAX_CHUNKS}); give a larger one")
        self.grid_origin = lo_xz.astype(np.float64)
        self.grid_dims = (int(dims[0]), int(dims[1]))  # cells along x, along z
        cell = self._cells(p[:, 0], p[:, 2])
        order = np.argsort(cell, kind="stable")
        self.order = order  # stored index -> index as given
        self.positions = np.ascontiguousarray(p[order], np.float32)
        self.yaw = np.ascontiguousarray(yaw[order], np.float32)
        self.scale = np.ascontiguousarray(scale[order], np.float32)
        chunk = cell[order]
        n_chunks = self.grid_dims[0] * self.grid_dims[1]
        self.starts = np.zeros(n_chunks + 1, np.int64)
        np.cumsum(np.bincount(chunk, minlength=n_chunks), out=self.starts[1:])
        # per-copy world boxes (float32 widened outward by one float32 step, so they stay conservative)
        k = self.scale.astype(np.float64)  # float64 throughout: a float32 product here rounds inward
        r = self.object_radius * k
        pos = self.positions.astype(np.float64)
        lo = np.stack([pos[:, 0] - r, pos[:, 1] + self.object_y[0] * k, pos[:, 2] - r], axis=1)
        hi = np.stack([pos[:, 0] + r, pos[:, 1] + self.object_y[1] * k, pos[:, 2] + r], axis=1)
        self.lo = np.nextafter(lo.astype(np.float32), np.float32(-np.inf))
        self.hi = np.nextafter(hi.astype(np.float32), np.float32(np.inf))
        self.max_radius = float(r.max()) if n else 0.0
        # per-chunk union boxes (empty chunks: an inverted box that overlaps nothing)
        self.chunk_lo = np.full((n_chunks, 3), np.inf, np.float32)
        self.chunk_hi = np.full((n_chunks, 3), -np.inf, np.float32)
        if n:
            np.minimum.at(self.chunk_lo, chunk, self.lo)
            np.maximum.at(self.chunk_hi, chunk, self.hi)

    # -- sizes ----------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.positions)

    @property
    def chunk_count(self) -> int:
        return len(self.starts) - 1

    @property
    def nbytes(self) -> int:
        """Bytes of the per-copy and per-chunk arrays (the mesh not counted)."""
        return int(sum(a.nbytes for a in (self.positions, self.yaw, self.scale, self.lo, self.hi, self.order,
                                          self.starts, self.chunk_lo, self.chunk_hi)))

    @property
    def triangle_count(self) -> int:
        """Triangles of all copies at full detail."""
        return len(self) * self.mesh.triangle_count

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        if not len(self):
            return np.zeros(3), np.zeros(3)
        return self.lo.min(axis=0).astype(np.float64), self.hi.max(axis=0).astype(np.float64)

    # -- the index ------------------------------------------------------------------------------------
    def _cells(self, x, z) -> np.ndarray:
        g = np.floor((np.stack([x, z], axis=-1) - self.grid_origin) / self.chunk_size).astype(np.int64)
        g = np.clip(g, 0, np.array(self.grid_dims) - 1)
        return g[..., 1] * self.grid_dims[0] + g[..., 0]

    def chunks_overlapping(self, lo, hi) -> np.ndarray:
        """Chunk ids whose union box overlaps [lo, hi] (looks at the grid cells the box covers only)."""
        lo = np.asarray(lo, np.float64).reshape(3)
        hi = np.asarray(hi, np.float64).reshape(3)
        if not len(self) or np.any(hi < lo):
            return np.zeros(0, np.int64)
        m = self.max_radius  # a copy's box reaches this far out of its position's cell
        g0 = np.floor((lo[[0, 2]] - m - self.grid_origin) / self.chunk_size).astype(np.int64)
        g1 = np.floor((hi[[0, 2]] + m - self.grid_origin) / self.chunk_size).astype(np.int64)
        dims = np.array(self.grid_dims)
        g0, g1 = np.maximum(g0, 0), np.minimum(g1, dims - 1)
        if np.any(g1 < g0):
            return np.zeros(0, np.int64)
        gx, gz = np.arange(g0[0], g1[0] + 1), np.arange(g0[1], g1[1] + 1)
        cells = (gz[:, None] * dims[0] + gx[None, :]).ravel()
        keep = np.all((self.chunk_hi[cells] >= lo) & (self.chunk_lo[cells] <= hi), axis=1)
        return cells[keep]

    def query(self, lo, hi) -> np.ndarray:
        """Stored indices (sorted, int64) of the copies whose world box overlaps [lo, hi] (closed boxes)."""
        lo = np.asarray(lo, np.float64).reshape(3)
        hi = np.asarray(hi, np.float64).reshape(3)
        cells = self.chunks_overlapping(lo, hi)
        if not len(cells):
            return np.zeros(0, np.int64)
        idx = ranges(self.starts[cells], self.starts[cells + 1])
        keep = np.all((self.hi[idx] >= lo) & (self.lo[idx] <= hi), axis=1)
        return idx[keep]

    def query_brute(self, lo, hi) -> np.ndarray:
        """query's NumPy twin over every copy (no index): the reference the tests compare against."""
        lo = np.asarray(lo, np.float64).reshape(3)
        hi = np.asarray(hi, np.float64).reshape(3)
        return np.flatnonzero(np.all((self.hi >= lo) & (self.lo <= hi), axis=1)).astype(np.int64)

    # -- placement ------------------------------------------------------------------------------------
    def transforms(self, idx) -> np.ndarray:
        """(K, 4, 4) float64 world_from_object of the stored copies ``idx``."""
        idx = np.asarray(idx, np.int64)
        c, s = np.cos(self.yaw[idx].astype(np.float64)), np.sin(self.yaw[idx].astype(np.float64))
        k = self.scale[idx].astype(np.float64)
        m = np.zeros((len(idx), 4, 4))
        m[:, 0, 0], m[:, 0, 2], m[:, 2, 0], m[:, 2, 2] = c * k, s * k, -s * k, c * k
        m[:, 1, 1] = k
        m[:, :3, 3] = self.positions[idx]
        m[:, 3, 3] = 1.0
        return m

    def world_triangles(self, idx, object_tris: np.ndarray | None = None) -> np.ndarray:
        """(K * T, 3, 3) float64 world triangles of the stored copies ``idx`` (copy-major; T: the mesh's
        triangles, or ``object_tris`` (T, 3, 3) object-space triangles to place instead)."""
        if object_tris is None:
            object_tris = self.mesh.vertices.astype(np.float64)[self.mesh.faces]
        m = self.transforms(idx)
        w = np.einsum("kij,tvj->ktvi", m[:, :3, :3], object_tris) + m[:, None, None, :3, 3]
        return w.reshape(-1, 3, 3)


def ranges(starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """The concatenation of arange(starts[i], stops[i]) (int64), vectorised."""
    starts = np.asarray(starts, np.int64)
    lengths = np.asarray(stops, np.int64) - starts
    keep = lengths > 0
    starts, lengths = starts[keep], lengths[keep]
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, np.int64)
    out = np.ones(total, np.int64)
    out[0] = starts[0]
    ends = np.cumsum(lengths)[:-1]
    out[ends] = starts[1:] - (starts[:-1] + lengths[:-1]) + 1
    return np.cumsum(out)


def _array(a, what: str, name: str) -> np.ndarray:
    try:
        arr = np.asarray(a, np.float64)
    except (TypeError, ValueError):
        raise SceneError(f"instance set {name!r}: {what} must be numbers") from None
    if not np.all(np.isfinite(arr)):
        raise SceneError(f"instance set {name!r}: {what} must be finite (no NaN or Inf)")
    return arr
