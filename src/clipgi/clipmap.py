"""Toroidal clipmap addressing, shared by the voxel scene and the irradiance volume.

A clipmap is ``C`` cascades of the same resolution ``(nx, ny, nz)`` centred on the camera; cascade ``i``
has cell size ``h_i = h_0 * k^i``. Each cascade's placement is an integer *world cell* coordinate
``origin_i`` (its min corner, in units of its own cells), so precision does not degrade far from the world
origin. Storage wraps (like a texture with WRAP addressing):

    storage index of world cell w  =  w mod (nx, ny, nz)

so scrolling by whole cells moves no data: only the newly exposed slabs must be filled.

    world_from_cell:  x = (w + 0.5) * h_i   (cell centre)      cell_from_world: w = floor(x / h_i)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._jit import jit


@dataclass(frozen=True)
class Slab:
    """A box of newly exposed cells of one cascade, in world cell coordinates [lo, hi)."""

    cascade: int
    lo: tuple[int, int, int]
    hi: tuple[int, int, int]

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(int(h - l) for l, h in zip(self.lo, self.hi))

    @property
    def cell_count(self) -> int:
        s = self.shape
        return s[0] * s[1] * s[2]


class Clipmap:
    """Placement of ``cascades`` nested grids around a moving point.

    resolution: (nx, ny, nz) cells per cascade; cell_size: finest cell in metres; ratio: k;
    scroll_cells: a cascade moves once its centre is this many cells from the target (hysteresis).
    """

    def __init__(self, resolution, cell_size: float, cascades: int, ratio: int = 3, scroll_cells: int = 1):
        self.resolution = np.asarray(resolution, dtype=np.int64).reshape(3)
        if np.any(self.resolution < 2):
            raise ValueError(f"clipmap resolution must be >= 2 per axis, got {resolution}")
        if cascades < 1:
            raise ValueError("a clipmap needs at least one cascade")
        self.cascades = int(cascades)
        self.ratio = int(ratio)
        self.cell_sizes = float(cell_size) * float(ratio) ** np.arange(self.cascades, dtype=np.float64)
        self.scroll_cells = max(int(scroll_cells), 1)
        self.origins = np.zeros((self.cascades, 3), dtype=np.int64)
        self.placed = False

    # -- geometry -------------------------------------------------------------------------------
    def extent(self, cascade: int) -> np.ndarray:
        """Size of a cascade in metres, (3,)."""
        return self.resolution * self.cell_sizes[cascade]

    def bounds(self, cascade: int) -> tuple[np.ndarray, np.ndarray]:
        lo = self.origins[cascade] * self.cell_sizes[cascade]
        return lo, lo + self.extent(cascade)

    def cell_centers(self, cascade: int, lo, hi) -> np.ndarray:
        """World positions of the centres of world cells [lo, hi) of a cascade, (X, Y, Z, 3) float64."""
        h = self.cell_sizes[cascade]
        axes = [(np.arange(lo[a], hi[a]) + 0.5) * h for a in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)

    def target_origin(self, cascade: int, position) -> np.ndarray:
        """Origin that centres cascade ``cascade`` on ``position``."""
        p = np.asarray(position, dtype=np.float64).reshape(3)
        return np.floor(p / self.cell_sizes[cascade]).astype(np.int64) - self.resolution // 2

    def storage_index(self, world_cell) -> np.ndarray:
        return np.mod(np.asarray(world_cell, dtype=np.int64), self.resolution)

    def contains(self, cascade: int, points) -> np.ndarray:
        lo, hi = self.bounds(cascade)
        p = np.asarray(points, dtype=np.float64)
        return np.all((p >= lo) & (p < hi), axis=-1)

    # -- moving ---------------------------------------------------------------------------------
    def recenter(self, position, force: bool = False) -> list[Slab]:
        """Move the cascades toward ``position``; return the newly exposed slabs (all cells the first time,
        or when ``force``, or after a jump of a whole cascade). Slabs of one cascade do not overlap."""
        slabs: list[Slab] = []
        for c in range(self.cascades):
            new = self.target_origin(c, position)
            old = self.origins[c].copy()
            delta = new - old
            if self.placed and not force and np.all(np.abs(delta) < self.scroll_cells):
                continue
            self.origins[c] = new
            res = self.resolution
            if not self.placed or force or np.any(np.abs(delta) >= res):
                slabs.append(Slab(c, tuple(new.tolist()), tuple((new + res).tolist())))
                continue
            # Newly exposed cells = new box minus old box, as disjoint slabs: axis a takes the cells outside
            # the old range on a, restricted on earlier axes to the old range (already covered otherwise).
            lo, hi = new.copy(), new + res
            for a in range(3):
                if delta[a] == 0:
                    continue
                s_lo, s_hi = lo.copy(), hi.copy()
                if delta[a] > 0:
                    s_lo[a] = old[a] + res[a]
                else:
                    s_hi[a] = old[a]
                slabs.append(Slab(c, tuple(s_lo.tolist()), tuple(s_hi.tolist())))
                # later axes only need what lies inside the old range on this axis
                lo[a], hi[a] = max(lo[a], old[a]), min(hi[a], old[a] + res[a])
        self.placed = True
        return slabs

    def kernel_args(self):
        """(origins (C,3) int64, cell_sizes (C,) float64, resolution (3,) int64) for kernels."""
        return self.origins, self.cell_sizes, self.resolution


# -- kernel-side addressing (inner functions on scalars) --------------------------------------------
@jit
def wrap(i, n):
    """i mod n for possibly negative integers (storage index of a world cell along one axis). A power-of-two n
    (every preset's resolution) takes a mask: two's complement makes i & (n - 1) the non-negative residue,
    without the integer division that % costs (tens of cycles, several times per sample and ray)."""
    if n & (n - 1) == 0:
        return i & (n - 1)
    r = i % n
    return r + n if r < 0 else r


@jit
def finest_cascade(x, y, z, origins, cell_sizes, res, margin):
    """Index of the finest cascade whose box, shrunk by ``margin`` cells, contains world point (x, y, z);
    -1 when none does."""
    for c in range(origins.shape[0]):
        h = cell_sizes[c]
        gx = x / h - origins[c, 0]
        gy = y / h - origins[c, 1]
        gz = z / h - origins[c, 2]
        if (margin <= gx < res[0] - margin and margin <= gy < res[1] - margin
                and margin <= gz < res[2] - margin):
            return c
    return -1
