"""Light binning: a uniform grid over the point and spot lights' ranges, so a voxel, a feedback sample or a pixel
evaluates only the lights that can reach it (issue 16, "a thousand lights").

The grid covers the bounding boxes of the finite-range lights' spheres (plus one cell of padding), in cells of
``cell`` metres. Each cell lists, in CSR layout, every light whose sphere |x - p_k| <= range_k touches the cell's
box (the exact sphere-box test, made a hair conservative: CONSERVATIVE_REL, CONSERVATIVE_ABS):

    lights of cell i = light_index[cell_start[i] : cell_start[i] + cell_count[i]]   (ascending light index)

So for any point x, every light with |x - p_k| <= range_k is in the list of the cell holding x; a point outside
the grid is out of every finite range. What the evaluators still test themselves is the range (d <= range), the
cone and n.l: the grid only removes lights that cannot contribute, so its result is the brute-force sum over all
lights wherever every light's range is respected.

Unlimited lights (``range=None``, stored as inf) cannot be binned: they go into ``always``, a list every point
evaluates in addition to its cell's (inside the grid or not). Nothing is dropped: a scene of unlimited lights
costs what it did before binning (every light everywhere); give lights a ``range`` to make them cheap.

The kernels read a grid as one tuple (see ``LightGrid.kernel``):

    (grid_f (4,) float64 = (origin x, y, z, cell), grid_n (3,) int64 cells per axis,
     cell_start (M,) int64, cell_count (M,) int64, light_index (K,) int64, always (U,) int64)

``light_cell`` gives the flat cell index of a point (-1 outside); ``grid_light`` the q-th candidate of a
point, the ``always`` lights first.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

from .._jit import jit, pjit, prange

CONSERVATIVE_REL = 1e-6  # a light's range is widened by this fraction ... (float rounding at a cell's face:
CONSERVATIVE_ABS = 1e-6  # ... and this many metres when binned; a spare candidate costs one distance test)
DEFAULT_CELL_RANGES = 0.5  # cell edge = this x the median finite range (clipgi.config light_grid_cell_ranges)
DEFAULT_MAX_CELLS = 1 << 20  # the cell edge grows until the grid has at most this many cells


@jit
def _bin_pass(pos, rng, origin, cell, dims, count, start, index, fill):
    """One pass over the lights: count each cell's lights, or (``fill``) write them at start + count."""
    for k in range(pos.shape[0]):
        r = rng[k]
        if not (r < math.inf):
            continue
        r = r * (1.0 + CONSERVATIVE_REL) + CONSERVATIVE_ABS
        r2 = r * r
        x0 = max(math.floor((pos[k, 0] - r - origin[0]) / cell), 0)
        x1 = min(math.floor((pos[k, 0] + r - origin[0]) / cell), dims[0] - 1)
        y0 = max(math.floor((pos[k, 1] - r - origin[1]) / cell), 0)
        y1 = min(math.floor((pos[k, 1] + r - origin[1]) / cell), dims[1] - 1)
        z0 = max(math.floor((pos[k, 2] - r - origin[2]) / cell), 0)
        z1 = min(math.floor((pos[k, 2] + r - origin[2]) / cell), dims[2] - 1)
        for ix in range(x0, x1 + 1):
            bx = origin[0] + ix * cell
            dx = max(max(bx - pos[k, 0], pos[k, 0] - (bx + cell)), 0.0)
            for iy in range(y0, y1 + 1):
                by = origin[1] + iy * cell
                dy = max(max(by - pos[k, 1], pos[k, 1] - (by + cell)), 0.0)
                for iz in range(z0, z1 + 1):
                    bz = origin[2] + iz * cell
                    dz = max(max(bz - pos[k, 2], pos[k, 2] - (bz + cell)), 0.0)
                    if dx * dx + dy * dy + dz * dz > r2:
                        continue
                    i = (ix * dims[1] + iy) * dims[2] + iz
                    if fill:
                        index[start[i] + count[i]] = k
                    count[i] += 1


@jit
def bin_lights(pos, rng, origin, cell, dims):
    """CSR binning of the lights with finite ``rng`` (inf ones are skipped: see ``always``) into the grid of
    ``dims`` cells of edge ``cell`` from ``origin``: returns (cell_start, cell_count, light_index), int64. A light
    enters every cell whose box lies within its range (widened by CONSERVATIVE_*) of its position; each cell's
    lights are in ascending order."""
    n_cells = dims[0] * dims[1] * dims[2]
    count = np.zeros(n_cells, np.int64)
    start = np.zeros(n_cells, np.int64)
    _bin_pass(pos, rng, origin, cell, dims, count, start, start, False)
    total = 0
    for i in range(n_cells):
        start[i] = total
        total += count[i]
    index = np.zeros(total, np.int64)
    count[:] = 0
    _bin_pass(pos, rng, origin, cell, dims, count, start, index, True)
    return start, count, index


@jit
def spot_factor(k, lx, ly, lz, spot_dir, spot_cos_inner, spot_cos_outer):
    """Light k's cone falloff toward the unit direction (lx, ly, lz) from the point to the light: smoothstep in
    the cosine between cos_outer and cos_inner (SpotLight.falloff); 1 for a point light (cos_outer < -1)."""
    if spot_cos_outer[k] < -1.0:
        return 1.0
    ca = -(spot_dir[k, 0] * lx + spot_dir[k, 1] * ly + spot_dir[k, 2] * lz)
    t = min(max((ca - spot_cos_outer[k]) / max(spot_cos_inner[k] - spot_cos_outer[k], 1e-6), 0.0), 1.0)
    return t * t * (3.0 - 2.0 * t)


@jit
def light_cell(px, py, pz, grid_f, grid_n):
    """Flat index of the grid cell holding point p, -1 outside the grid (or an empty grid)."""
    c = grid_f[3]
    if not (c > 0.0):
        return -1
    ix = math.floor((px - grid_f[0]) / c)
    iy = math.floor((py - grid_f[1]) / c)
    iz = math.floor((pz - grid_f[2]) / c)
    if not (0 <= ix < grid_n[0] and 0 <= iy < grid_n[1] and 0 <= iz < grid_n[2]):
        return -1
    return (int(ix) * grid_n[1] + int(iy)) * grid_n[2] + int(iz)


@jit
def grid_candidates(cell, grid):
    """How many candidate lights a point in ``cell`` (from light_cell) has: the always list plus its cell's."""
    n = grid[5].shape[0]
    if cell >= 0:
        n += grid[3][cell]
    return n


@jit
def grid_light(q, cell, grid):
    """The q-th candidate light (0 <= q < grid_candidates(cell, grid)) of a point in ``cell``."""
    always = grid[5]
    if q < always.shape[0]:
        return always[q]
    return grid[4][grid[2][cell] + q - always.shape[0]]


@dataclass
class LightGrid:
    """A binned set of lights (see the module docstring). ``origin``, ``cell``: the grid's lower corner (world,
    metres) and cell edge (0: no grid, every light in ``always``)."""

    origin: np.ndarray  # (3,) float64
    cell: float
    dims: np.ndarray  # (3,) int64
    cell_start: np.ndarray  # (M,) int64
    cell_count: np.ndarray  # (M,) int64
    light_index: np.ndarray  # (K,) int64
    always: np.ndarray  # (U,) int64: unlimited lights, evaluated everywhere
    n_lights: int = 0  # lights the grid was built over (binned or always)

    @property
    def kernel(self) -> tuple:
        """The tuple the numba kernels take (module docstring)."""
        f = np.array([*self.origin, self.cell], np.float64)
        return (f, self.dims, self.cell_start, self.cell_count, self.light_index, self.always)

    @property
    def light_count(self) -> int:
        """Lights the grid was built over (binned or always)."""
        return int(self.n_lights)

    def lights_at(self, point) -> np.ndarray:
        """Candidate light indices for a world point (always first, then the cell's), int64."""
        p = np.asarray(point, np.float64).reshape(3)
        cell = light_cell(p[0], p[1], p[2], self.kernel[0], self.dims)
        if cell < 0:
            return self.always.copy()
        s, n = self.cell_start[cell], self.cell_count[cell]
        return np.concatenate([self.always, self.light_index[s:s + n]])

    def mean_candidates(self) -> float:
        """Mean candidate count over the grid's non-empty cells (the always lights included): what binning saves."""
        occupied = self.cell_count > 0
        if not occupied.any():
            return float(len(self.always))
        return float(self.cell_count[occupied].mean()) + len(self.always)


def brute_force_grid(n_lights: int) -> LightGrid:
    """Every light in ``always``, no cells: the unbinned sum over all lights (tests compare against it)."""
    return _empty(np.arange(int(n_lights), dtype=np.int64), int(n_lights))


def _empty(always, n) -> LightGrid:
    z = np.zeros(0, np.int64)
    return LightGrid(np.zeros(3), 0.0, np.zeros(3, np.int64), z, z.copy(), z.copy(), np.asarray(always, np.int64), n)


def build_light_grid(positions, ranges, cell_ranges: float = DEFAULT_CELL_RANGES,
                     max_cells: int = DEFAULT_MAX_CELLS, cell: float | None = None) -> LightGrid:
    """Bin lights at ``positions`` (L, 3) with cut-off ``ranges`` (L,) metres (inf: unlimited, into ``always``).
    The cell edge: ``cell`` metres if given, else ``cell_ranges`` x the median finite range; grown until the
    grid has at most ``max_cells`` cells. Raises ValueError for a NaN position or a NaN / non-positive range."""
    pos = np.ascontiguousarray(np.asarray(positions, np.float64).reshape(-1, 3))
    rng = np.ascontiguousarray(np.asarray(ranges, np.float64).reshape(-1))
    if len(rng) != len(pos):
        raise ValueError(f"ranges must have one value per light ({len(pos)}), got {len(rng)}")
    if not np.all(np.isfinite(pos)):
        raise ValueError("light positions must be finite (a NaN or inf position cannot be binned)")
    if np.any(np.isnan(rng)) or np.any(rng <= 0.0):
        raise ValueError("light ranges must be > 0 (inf: unlimited), got a NaN or non-positive range")
    if not (cell_ranges > 0.0 and math.isfinite(cell_ranges)):
        raise ValueError(f"cell_ranges must be a finite number > 0, got {cell_ranges}")
    if int(max_cells) < 1:
        raise ValueError(f"max_cells must be >= 1, got {max_cells}")
    finite = np.isfinite(rng)
    always = np.flatnonzero(~finite).astype(np.int64)
    if not finite.any():
        return _empty(always, len(pos))
    r = rng[finite]
    lo = (pos[finite] - r[:, None]).min(axis=0)
    hi = (pos[finite] + r[:, None]).max(axis=0)
    if cell is None:
        cell = float(cell_ranges) * float(np.median(r))
    elif not (cell > 0.0 and math.isfinite(cell)):
        raise ValueError(f"cell must be a finite number of metres > 0, got {cell}")
    cell = float(cell)
    origin = lo - cell  # one cell of padding either side: a point on the boundary still falls inside
    while True:
        dims = (np.floor((hi + cell - origin) / cell).astype(np.int64) + 1)
        if int(np.prod(dims)) <= int(max_cells):
            break
        cell *= 1.25
        origin = lo - cell
    start, count, index = bin_lights(pos, rng, origin, cell, dims)
    return LightGrid(origin, cell, dims, start, count, index, always, len(pos))


@dataclass
class PunctualArrays:
    """The point lights then the spot lights of a scene as arrays (what every light evaluator reads)."""

    position: np.ndarray  # (L, 3) float64
    intensity: np.ndarray  # (L, 3) W/sr
    range: np.ndarray  # (L,) metres, inf: unlimited
    radius: np.ndarray  # (L,)
    spot_dir: np.ndarray  # (L, 3) the way a spot shines ((0, -1, 0) for point lights)
    cos_inner: np.ndarray  # (L,) -2 for point lights
    cos_outer: np.ndarray  # (L,) -3 for point lights (< -1: no cone)

    def __len__(self) -> int:
        return len(self.range)


NO_CONE = (-2.0, -3.0)  # (cos inner, cos outer) of a point light: cos outer < -1 means "no cone"


def punctual_arrays(point_lights, spot_lights) -> PunctualArrays:
    """PunctualArrays of clipgi PointLight and SpotLight objects (points first, in the given order). Read afresh
    on every call (a light edited in place is seen), attribute by attribute: 1,000 lights in about a millisecond."""
    pts, spots = list(point_lights), list(spot_lights)
    every = pts + spots

    def col(values, width):
        return np.ascontiguousarray(np.asarray(values, np.float64).reshape(-1, width))

    position = col([L.position for L in every], 3)
    intensity = col([L.intensity for L in every], 3)
    rng = col([math.inf if L.range is None else L.range for L in every], 1).reshape(-1)
    radius = col([L.radius for L in every], 1).reshape(-1)
    spot_dir = np.zeros((len(every), 3))
    spot_dir[:, 1] = -1.0
    ci = np.full(len(every), NO_CONE[0])
    co = np.full(len(every), NO_CONE[1])
    if spots:
        spot_dir[len(pts):] = col([L.direction for L in spots], 3)
        ci[len(pts):] = np.cos(np.radians(col([L.inner_angle_deg for L in spots], 1).reshape(-1)))
        co[len(pts):] = np.cos(np.radians(col([L.outer_angle_deg for L in spots], 1).reshape(-1)))
    return PunctualArrays(position, intensity, rng, radius, spot_dir, ci, co)


_CACHE: dict = {}  # (key) -> LightGrid, the last CACHE_ENTRIES built: rebuilt when positions or ranges change
CACHE_ENTRIES = 4
_CACHE_LOCK = threading.Lock()  # GI's worker thread (clipgi.async_update) and the renderer both ask


def cached_light_grid(positions, ranges, config=None) -> LightGrid:
    """build_light_grid with the config's knobs (light_grid_cell_ranges, light_grid_max_cells), reusing a grid
    while the positions and ranges are the same (GI asks for its lighting several times a frame, the renderer
    once more; 1,000 lights take a few ms to bin)."""
    cell_ranges = DEFAULT_CELL_RANGES if config is None else float(config.light_grid_cell_ranges)
    max_cells = DEFAULT_MAX_CELLS if config is None else int(config.light_grid_max_cells)
    pos = np.ascontiguousarray(positions, np.float64)
    rng = np.ascontiguousarray(ranges, np.float64)
    key = (pos.tobytes(), rng.tobytes(), cell_ranges, max_cells)
    with _CACHE_LOCK:
        grid = _CACHE.pop(key, None)
        if grid is None:
            grid = build_light_grid(pos, rng, cell_ranges, max_cells)
        _CACHE[key] = grid  # most recent last
        while len(_CACHE) > CACHE_ENTRIES:
            del _CACHE[next(iter(_CACHE))]
    return grid

@pjit
def punctual_irradiance_kernel(pos, nrm, light_pos, light_intensity, light_range, light_radius, spot_dir,
                               spot_cos_inner, spot_cos_outer, grid, min_distance, out):
    """Unshadowed point + spot irradiance at surface points (the renderers' direct-light formula,
    clipgi.render.lighting): out[i] = sum over the point's candidate lights with d^2 <= range^2 and n.l > 0 of
    I f n.l / max(d^2, max(radius, min_distance)^2)."""
    for i in prange(pos.shape[0]):
        px, py, pz = pos[i, 0], pos[i, 1], pos[i, 2]
        nx, ny, nz = nrm[i, 0], nrm[i, 1], nrm[i, 2]
        cell = light_cell(px, py, pz, grid[0], grid[1])
        er = eg = eb = 0.0
        for q in range(grid_candidates(cell, grid)):
            k = grid_light(q, cell, grid)
            lx, ly, lz = light_pos[k, 0] - px, light_pos[k, 1] - py, light_pos[k, 2] - pz
            d2 = lx * lx + ly * ly + lz * lz
            if d2 > light_range[k] * light_range[k]:
                continue
            inv = 1.0 / math.sqrt(max(d2, 1e-30))
            lx, ly, lz = lx * inv, ly * inv, lz * inv
            ndl = nx * lx + ny * ly + nz * lz
            if ndl <= 0.0:
                continue
            f = spot_factor(k, lx, ly, lz, spot_dir, spot_cos_inner, spot_cos_outer)
            r = max(light_radius[k], min_distance)
            s = f * ndl / max(d2, r * r)
            er += light_intensity[k, 0] * s
            eg += light_intensity[k, 1] * s
            eb += light_intensity[k, 2] * s
        out[i, 0] += er
        out[i, 1] += eg
        out[i, 2] += eb


def punctual_irradiance(points, normals, lights: PunctualArrays, grid: LightGrid, min_distance: float) -> np.ndarray:
    """Unshadowed direct irradiance (N, 3) float64 of the point and spot lights at surface points with unit
    normals (see punctual_irradiance_kernel); ``grid`` binned over ``lights`` (build_light_grid or
    brute_force_grid)."""
    p = np.ascontiguousarray(points, np.float64).reshape(-1, 3)
    n = np.ascontiguousarray(normals, np.float64).reshape(-1, 3)
    if n.shape != p.shape:
        raise ValueError(f"normals must have the shape of points {p.shape}, got {n.shape}")
    if grid.light_count != len(lights):
        raise ValueError(f"the grid was built over {grid.light_count} lights, not these {len(lights)}")
    out = np.zeros((len(p), 3), np.float64)
    if len(p) and len(lights):
        punctual_irradiance_kernel(p, n, lights.position, lights.intensity, lights.range, lights.radius,
                                   lights.spot_dir, lights.cos_inner, lights.cos_outer, grid.kernel,
                                   float(min_distance), out)
    return out
