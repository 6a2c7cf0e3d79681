"""Heightmap terrain: a regular grid of heights over the XZ plane (Y up).

Sample (i, j) -- row i along +Z, column j along +X -- sits at world
``(origin[0] + j * cell_size, heights[i, j], origin[1] + i * cell_size)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .material import Material, as_rgb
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
        h = np.asarray(self.heights, dtype=np.float32)
        if h.ndim != 2 or h.shape[0] < 2 or h.shape[1] < 2:
            raise ValueError(f"heightmap heights must be (H, W) with H, W >= 2, got {np.shape(self.heights)}")
        if not np.all(np.isfinite(h)):
            raise ValueError("heightmap heights contain NaN or Inf")
        self.heights = np.ascontiguousarray(h)
        self.cell_size = float(self.cell_size)
        if not (self.cell_size > 0 and np.isfinite(self.cell_size)):
            raise ValueError(f"heightmap cell_size must be > 0, got {self.cell_size}")
        o = np.asarray(self.origin, np.float64).reshape(-1)
        if o.size != 2 or not np.all(np.isfinite(o)):
            raise ValueError("heightmap origin must be (x0, z0)")
        self.origin = (float(o[0]), float(o[1]))
        self.albedo = as_rgb(self.albedo, "heightmap albedo")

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
