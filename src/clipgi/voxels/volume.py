"""The voxel scene: nested toroidal clipmaps of lit, coverage-premultiplied radiance (seed: "Basic scene
parametrization": 128x64x128 per cascade, cell 0.25 m * 3^i; notes "Voxel scene").

Per voxel (C, nx, ny, nz), 7 bytes -- the seed's "lighting + albedo in two volume textures" (its "improved
quality" layout), with config.bounce_at_hit (the default):

- ``radiance`` uint32 RGB9E5: outgoing Lambertian radiance of the DIRECT light (sun, punctual and area lights)
  plus emission, times coverage, R = L_direct * alpha, W/(m^2 sr);
- ``alpha``    uint8 coverage / opacity 0..255;
- ``albedo``   uint16 RGB565 diffuse albedo on a square-root curve (clipgi.packing), not premultiplied.

A probe ray that hits adds the bounce itself: albedo / pi x the irradiance volume's current value at the hit
(clipgi.probes.bounce), so light keeps bouncing wherever probes are traced, seen or not.

Without bounce_at_hit, 5 bytes -- the seed's "lit colour + alpha" (its 16 MB scene representation): ``radiance``
is then the whole lit colour, direct + the irradiance at fill time, and ``albedo`` a one-voxel stand-in. A voxel
is lit when it is voxelized (from the voxelizer's own albedo), and any later change of light re-voxelizes it
(GI refill), as the seed does; the g-buffer feedback blends lit radiance.

Normals are not stored either (the voxelizer hands them to the lighting at fill time).
Emission must survive relighting, so the few emissive voxels are kept in a small side table
(``emissive_cells`` (K, 4) int64 rows (cascade, wx, wy, wz) in world cells, ``emissive_radiance`` (K, 3)
float32 premultiplied emitted radiance) that lighting adds back after every relight.

Storage of world cell w of cascade c is ``w mod res`` (clipgi.clipmap).

Dirty regions: every change of *which voxels hold alpha* (a cleared / re-voxelized slab, a voxel the g-buffer
feedback created) is recorded as a world box, for consumers that cache something derived from the occupancy
(the probe selection's intersect cache, clipgi.probes.intersect). Code that writes ``alpha`` directly should
call ``mark_dirty`` (no arguments: everything).
"""

from __future__ import annotations

import numpy as np

from ..changelog import ChangeLog
from ..clipmap import Clipmap, Slab
from ..config import GIConfig

SHEET_DARK_SLOTS = 1 << 14  # the sheets' darker-face table (VoxelVolume.sheet_dark): 128 KiB
DIRTY_MAX_BOXES = 4096  # more dirty boxes than this between two takes collapse into "everything changed"


class VoxelVolume:
    def __init__(self, config: GIConfig):
        self.config = config
        self.clipmap = Clipmap(config.voxel_resolution, config.voxel_cell_size, config.voxel_cascades,
                               config.voxel_ratio, config.voxel_scroll_cells)
        shape = (config.voxel_cascades,) + tuple(config.voxel_resolution)
        self.radiance = np.zeros(shape, np.uint32)
        self.alpha = np.zeros(shape, np.uint8)
        # diffuse albedo (RGB565, clipgi.packing) when probe rays add the bounce at their hit
        # (config.bounce_at_hit); else a one-voxel stand-in no kernel reads
        self.albedo = np.zeros(shape if config.bounce_at_hit else (1, 1, 1, 1), np.uint16)
        # the darker faces of sheets (voxels holding both faces of a wall thinner than them, which keep the brighter
        # face's light in ``radiance``): a direct-mapped table of SHEET_DARK_SLOTS words, each the voxel's flat
        # storage index + 1 in the high 32 bits and the darker face's premultiplied radiance (RGB9E5) in the low
        # ones (0: empty); written by the lighting, read by the exact hits from the sheet's other side
        # (clipgi.probes.hits). A voxel that lost its slot to another reads no direct light from that side.
        self.sheet_dark = np.zeros(SHEET_DARK_SLOTS if config.bounce_at_hit else 1, np.uint64)
        self.emissive_cells = np.zeros((0, 4), np.int64)
        self.emissive_radiance = np.zeros((0, 3), np.float32)
        self._dirty: list[np.ndarray] = []  # (K, 6) world boxes (lo xyz, hi xyz) whose occupancy changed
        self._dirty_all = True  # everything may have changed (new volume, clear_all, too many boxes)
        # which voxels' alpha values changed since the GPU mirror last looked (clipgi.changelog; the dirty boxes
        # above record occupancy only, the feedback's alpha blends are not in them)
        self.alpha_changes = ChangeLog(shape)

    @property
    def cascades(self) -> int:
        return self.clipmap.cascades

    @property
    def resolution(self) -> np.ndarray:
        return self.clipmap.resolution

    @property
    def has_albedo(self) -> bool:
        """Does the volume keep per-voxel albedo (config.bounce_at_hit)? Then ``radiance`` is direct light and
        emission only, and probe rays add the bounce at their hit."""
        return self.albedo.shape == self.alpha.shape

    def kernel_args(self):
        """(radiance, alpha, origins (C,3) int64, cell_sizes (C,) float64, res (3,) int64) -- the 5-tuple the
        kernels and clipgi.probes.addressing.voxel_kernel_args take."""
        o, h, r = self.clipmap.kernel_args()
        return self.radiance, self.alpha, o, h, r

    def memory_bytes(self) -> int:
        return int(self.radiance.nbytes + self.alpha.nbytes + (self.albedo.nbytes if self.has_albedo else 0)
                   + self.sheet_dark.nbytes + self.emissive_cells.nbytes + self.emissive_radiance.nbytes)

    # -- dirty regions ---------------------------------------------------------------------------
    def mark_dirty(self, lo=None, hi=None) -> None:
        """Record that the occupancy (alpha > 0) may have changed inside the world box [lo, hi) (metres);
        no arguments: anywhere. ``lo`` may also be a (K, 6) array of boxes."""
        if lo is None:
            self._dirty_all = True
            self._dirty = []
            return
        if self._dirty_all:
            return
        boxes = np.asarray(lo, np.float64).reshape(-1, 6) if hi is None else np.concatenate(
            [np.asarray(lo, np.float64), np.asarray(hi, np.float64)]).reshape(1, 6)
        if len(boxes):
            self._dirty.append(boxes)
            if sum(len(b) for b in self._dirty) > DIRTY_MAX_BOXES:
                self.mark_dirty()

    def take_dirty(self) -> tuple[bool, np.ndarray]:
        """(everything changed?, (K, 6) world boxes) recorded since the last take, and forget them."""
        everything, boxes = self._dirty_all, self._dirty
        self._dirty_all, self._dirty = False, []
        return everything, (np.concatenate(boxes) if boxes and not everything else np.zeros((0, 6)))

    # -- slabs ----------------------------------------------------------------------------------
    def check_slab_size(self, slab: Slab) -> None:
        """ValueError unless the slab spans at most the cascade resolution along every axis (its world cells
        then map to distinct storage cells)."""
        res = self.clipmap.resolution
        if any(h - l > r for l, h, r in zip(slab.lo, slab.hi, res)):
            raise ValueError(f"slab {slab} is larger than the cascade resolution {res.tolist()}")

    def storage_indices(self, slab: Slab):
        """np.ix_ index tuple (storage x, y, z) of a slab's world cells (a slab spans <= res per axis)."""
        self.check_slab_size(slab)
        res = self.clipmap.resolution
        return np.ix_(*[np.mod(np.arange(slab.lo[a], slab.hi[a]), res[a]) for a in range(3)])

    def clear(self, slab: Slab, zero: bool = True) -> None:
        """Empty every voxel of the slab (and forget its emissive voxels). ``zero=False``: only that
        bookkeeping (dirty box, emissive table), for a caller that overwrites every voxel of the slab."""
        if not 0 <= slab.cascade < self.cascades:
            raise ValueError(f"slab cascade {slab.cascade} out of range 0..{self.cascades - 1}")
        if zero:
            idx = self.storage_indices(slab)
            c = slab.cascade
            self.radiance[c][idx] = 0
            self.alpha[c][idx] = 0
            if self.has_albedo:
                self.albedo[c][idx] = 0
        self.mark_dirty(*self.world_box(slab))
        self.alpha_changes.mark_box(slab.cascade, slab.lo, slab.hi)
        if len(self.emissive_cells):
            self.emissive_cells, self.emissive_radiance = _drop_inside(
                self.emissive_cells, self.emissive_radiance, slab)

    def clear_all(self) -> None:
        self.mark_dirty()
        self.alpha_changes.mark_all()
        self.radiance[:] = 0
        self.alpha[:] = 0
        self.albedo[:] = 0
        self.sheet_dark[:] = 0
        self.emissive_cells = np.zeros((0, 4), np.int64)
        self.emissive_radiance = np.zeros((0, 3), np.float32)

    def add_emissive(self, cells: np.ndarray, radiance: np.ndarray) -> None:
        """Record emissive voxels (K,4) (cascade, wx, wy, wz) with premultiplied emitted radiance (K,3)."""
        if len(cells):
            self.emissive_cells = np.concatenate([self.emissive_cells, np.asarray(cells, np.int64)])
            self.emissive_radiance = np.concatenate([self.emissive_radiance, np.asarray(radiance, np.float32)])

    def drop_emissive_outside(self) -> None:
        """Forget emissive voxels that scrolled out of their cascade."""
        if not len(self.emissive_cells):
            return
        c = self.emissive_cells[:, 0]
        w = self.emissive_cells[:, 1:]
        o = self.clipmap.origins[c]
        keep = np.all((w >= o) & (w < o + self.clipmap.resolution), axis=1)
        self.emissive_cells, self.emissive_radiance = self.emissive_cells[keep], self.emissive_radiance[keep]

    def world_box(self, slab: Slab) -> tuple[np.ndarray, np.ndarray]:
        h = self.clipmap.cell_sizes[slab.cascade]
        return np.asarray(slab.lo, np.float64) * h, np.asarray(slab.hi, np.float64) * h


def _drop_inside(cells, radiance, slab: Slab):
    inside = (cells[:, 0] == slab.cascade) & np.all(
        (cells[:, 1:] >= np.asarray(slab.lo)) & (cells[:, 1:] < np.asarray(slab.hi)), axis=1)
    return cells[~inside], radiance[~inside]
