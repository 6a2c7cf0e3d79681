"""Heightmap terrain: a regular grid of heights over the XZ plane (Y up).

Sample (i, j) -- row i along +Z, column j along +X -- sits at world
``(origin[0] + j * cell_size, heights[i, j], origin[1] + i * cell_size)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from ..validation import check_array, check_number, check_rgb, check_type, check_vector
from .material import Material
from .texture import Texture


@dataclass(eq=False)
class Heightmap:
    heights: np.ndarray
    cell_size: float = 1.0
    origin: tuple[float, float] = (0.0, 0.0)
    albedo: tuple[float, float, float] = (0.3, 0.3, 0.3)
    color_map: Texture | None = None  # covers the whole terrain: u along +X, v along -Z (image top = +Z max)
    name: str = "terrain"

    def __post_init__(self):
        h = check_array(self.heights, "heights", (None, None), dtype=np.float32)
        if h.shape[0] < 2 or h.shape[1] < 2:
            raise ValueError(f"heights must be (H, W) with H, W >= 2, got {h.shape}")
        self.heights = h
        self.cell_size = check_number(self.cell_size, "cell_size", lo=0.0, lo_open=True)
        o = check_vector(self.origin, "origin (x0, z0)", 2)
        self.origin = (float(o[0]), float(o[1]))
        self.albedo = check_rgb(self.albedo, "albedo", hi=1.0)
        if self.color_map is not None:
            check_type(self.color_map, "color_map", Texture, "a clipgi.Texture or None")

    @property
    def shape(self) -> tuple[int, int]:
        return self.heights.shape

    @property
    def extent(self) -> tuple[float, float]:
        """Size along X and Z in metres."""
        return ((self.shape[1] - 1) * self.cell_size, (self.shape[0] - 1) * self.cell_size)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.array([self.origin[0], self.heights.min(), self.origin[1]])
        ex, ez = self.extent
        hi = np.array([self.origin[0] + ex, self.heights.max(), self.origin[1] + ez])
        return lo, hi

    def height_at(self, x, z) -> np.ndarray:
        """Bilinearly interpolated height at world (x, z); clamped at the edges."""
        x = np.asarray(x, np.float64)
        z = np.asarray(z, np.float64)
        gx = np.clip((x - self.origin[0]) / self.cell_size, 0, self.shape[1] - 1)
        gz = np.clip((z - self.origin[1]) / self.cell_size, 0, self.shape[0] - 1)
        j0 = np.minimum(np.floor(gx).astype(np.int64), self.shape[1] - 2)
        i0 = np.minimum(np.floor(gz).astype(np.int64), self.shape[0] - 2)
        fx, fz = gx - j0, gz - i0
        h = self.heights
        return ((h[i0, j0] * (1 - fx) + h[i0, j0 + 1] * fx) * (1 - fz)
                + (h[i0 + 1, j0] * (1 - fx) + h[i0 + 1, j0 + 1] * fx) * fz)

    def albedo_at(self, x, z) -> np.ndarray:
        """Linear RGB albedo at world (x, z): the colour map times ``albedo`` when there is a colour map."""
        x = np.asarray(x, np.float64).reshape(-1)
        z = np.asarray(z, np.float64).reshape(-1)
        base = np.asarray(self.albedo, np.float32)
        if self.color_map is None:
            return np.broadcast_to(base, (x.size, 3)).copy()
        ex, ez = self.extent
        uv = np.stack([(x - self.origin[0]) / ex, 1.0 - (z - self.origin[1]) / ez], axis=1)
        uv = np.clip(uv, 0.0, 0.999999)
        return self.color_map.sample(uv)[:, :3] * base

    def to_mesh_arrays(self, stride: int = 1):
        """Triangulate (every ``stride``-th sample): vertices (N,3) f32, faces (M,3) i32 (counter-clockwise
        seen from above, so normals point up), uvs (N,2) f32 over the whole terrain."""
        h = self.heights[::stride, ::stride]
        rows, cols = h.shape
        j = np.arange(cols) * stride
        i = np.arange(rows) * stride
        jj, ii = np.meshgrid(j, i)
        v = np.stack([self.origin[0] + jj * self.cell_size, h, self.origin[1] + ii * self.cell_size], axis=-1)
        ex, ez = self.extent
        uv = np.stack([jj * self.cell_size / ex, 1.0 - ii * self.cell_size / ez], axis=-1)
        idx = np.arange(rows * cols).reshape(rows, cols)
        a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
        c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
        # Y up, X right, Z toward the viewer: (a, c, b) is counter-clockwise seen from +Y.
        faces = np.concatenate([np.stack([a, c, b], 1), np.stack([b, c, d], 1)])
        return v.reshape(-1, 3).astype(np.float32), faces.astype(np.int32), uv.reshape(-1, 2).astype(np.float32)

    def material(self) -> Material:
        return Material(name=self.name, base_color=self.albedo, base_color_texture=self.color_map)


@dataclass
class TerrainLods:
    """A heightmap cut into square chunks, each triangulated at a few strides (distance LODs), with skirts.

    vertices / normals / uvs: the full-resolution grid samples (row-major, ``heights.size`` of them) followed by
    one *skirt* copy of every sample on a chunk border, ``skirt_depth`` lower (same normal and uv). ``indices``:
    one int32 array; chunk ``k`` at level ``l`` is ``indices[first[k, l] : first[k, l] + count[k, l]]`` (its grid
    triangles at stride ``strides[l]`` plus its skirt quads on the edges it shares with another chunk, one
    winding: the material is double-sided). ``lo`` / ``hi``: each chunk's world
    box (skirts included). The skirts hang below every chunk edge so neighbours at different strides leave no
    holes (the T-junction gaps look onto the skirt, which has the edge's own normal and uv)."""

    vertices: np.ndarray
    normals: np.ndarray | None
    uvs: np.ndarray
    indices: np.ndarray
    first: np.ndarray  # (K, L) int64
    count: np.ndarray  # (K, L) int64
    lo: np.ndarray  # (K, 3)
    hi: np.ndarray  # (K, 3)
    strides: tuple
    chunk_cells: int
    skirt_depth: float

    def triangle_count(self, levels) -> int:
        """Triangles drawn when chunk k is at level levels[k]."""
        levels = np.asarray(levels, np.int64)
        return int(self.count[np.arange(len(levels)), levels].sum() // 3)


def terrain_lods(hm: Heightmap, chunk_cells: int = 32, strides=(1, 2, 4), normals=None) -> TerrainLods:
    """Chunked LOD triangulation of ``hm`` (see TerrainLods). chunk_cells must be a multiple of every stride.
    normals: per-sample (H * W, 3) normals to carry over (None: left out)."""
    strides = tuple(int(s) for s in strides)
    if any(chunk_cells % s for s in strides):
        raise ValueError(f"chunk_cells ({chunk_cells}) must be a multiple of every stride {strides}")
    h = hm.heights
    rows, cols = h.shape
    v, _, uv = hm.to_mesh_arrays()
    grid = np.arange(rows * cols).reshape(rows, cols)
    # chunk borders along each axis (the last chunk may be smaller; its far edge is the grid's)
    def cuts(n):
        return list(range(0, n - 1, chunk_cells)) + [n - 1]

    ci, cj = cuts(rows), cuts(cols)
    border = np.zeros((rows, cols), bool)
    border[ci, :] = True
    border[:, cj] = True
    skirt_src = grid[border]
    skirt_index = np.full(rows * cols, -1, np.int64)
    skirt_index[skirt_src] = rows * cols + np.arange(len(skirt_src))

    # skirt depth: the largest height error of the coarsest stride against the full grid (its triangles read at
    # the grid samples), with a margin
    st = strides[-1]
    hh = h.astype(np.float64)
    ii, jj = np.arange(rows), np.arange(cols)
    i0 = np.minimum(ii // st * st, (rows - 1) // st * st)
    j0 = np.minimum(jj // st * st, (cols - 1) // st * st)
    i1, j1 = np.minimum(i0 + st, rows - 1), np.minimum(j0 + st, cols - 1)
    fi = np.where(i1 > i0, (ii - i0) / np.maximum(i1 - i0, 1), 0.0)[:, None]
    fj = np.where(j1 > j0, (jj - j0) / np.maximum(j1 - j0, 1), 0.0)[None, :]
    coarse = ((hh[np.ix_(i0, j0)] * (1 - fj) + hh[np.ix_(i0, j1)] * fj) * (1 - fi)
              + (hh[np.ix_(i1, j0)] * (1 - fj) + hh[np.ix_(i1, j1)] * fj) * fi)
    skirt_depth = float(1.5 * np.abs(coarse - hh).max() + 0.1 * hm.cell_size)
    sv = v[skirt_src].copy()
    sv[:, 1] -= skirt_depth
    vertices = np.concatenate([v, sv]).astype(np.float32)
    uvs = np.concatenate([uv, uv[skirt_src]]).astype(np.float32)
    nrm = None if normals is None else np.concatenate([normals, normals[skirt_src]]).astype(np.float32)

    parts, first, count, lo, hi = [], [], [], [], []
    offset = 0
    for i0, i1 in pairwise(ci):
        for j0, j1 in pairwise(cj):
            f_row, c_row = [], []
            for st in strides:
                ii = list(range(i0, i1, st)) + [i1]
                jj = list(range(j0, j1, st)) + [j1]
                g = grid[np.ix_(ii, jj)]
                a, b = g[:-1, :-1].ravel(), g[:-1, 1:].ravel()
                c, d = g[1:, :-1].ravel(), g[1:, 1:].ravel()
                tris = [np.stack([a, c, b], 1), np.stack([b, c, d], 1)]
                # skirt quads on the edges shared with another chunk (the terrain's material is double-sided:
                # one winding)
                for edge, inner in ((g[0, :], i0 > 0), (g[-1, :], i1 < rows - 1), (g[:, 0], j0 > 0),
                                    (g[:, -1], j1 < cols - 1)):
                    if not inner:
                        continue
                    e0, e1 = edge[:-1], edge[1:]
                    s0, s1 = skirt_index[e0], skirt_index[e1]
                    tris += [np.stack([e0, s0, e1], 1), np.stack([e1, s0, s1], 1)]
                idx = np.concatenate(tris).ravel()
                parts.append(idx)
                f_row.append(offset)
                c_row.append(len(idx))
                offset += len(idx)
            first.append(f_row)
            count.append(c_row)
            sub = h[i0:i1 + 1, j0:j1 + 1]
            lo.append([hm.origin[0] + j0 * hm.cell_size, float(sub.min()) - skirt_depth,
                       hm.origin[1] + i0 * hm.cell_size])
            hi.append([hm.origin[0] + j1 * hm.cell_size, float(sub.max()), hm.origin[1] + i1 * hm.cell_size])
    return TerrainLods(vertices, nrm, uvs, np.concatenate(parts).astype(np.int32), np.array(first, np.int64),
                       np.array(count, np.int64), np.array(lo), np.array(hi), strides, int(chunk_cells), skirt_depth)
