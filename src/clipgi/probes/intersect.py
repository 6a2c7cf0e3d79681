"""Does a probe take part in light transfer? (notes "Choosing probes": "intersects" = any voxel with alpha
inside the probe's cell.)

We test the probe's cell grown by ``margin`` cells on every side (config.probe_intersect_margin_cells, 0.5 =
the probe's whole trilinear support, centre +- h): a surface anywhere a probe is interpolated from is shaded
with it, so such probes belong to the scene-intersecting queue even when their own cell is empty (0 = the
notes' rule). The tested box of world cell w of cascade c is [(w - m) h_c, (w + 1 + m) h_c). It is tested against the finest
voxel cascade whose box contains the whole cell: the voxels overlapping the cell along an axis are
floor(lo / h_v) .. ceil(hi / h_v) - 1, and the probe intersects when any of them has alpha > 0. A cell that
no voxel cascade contains entirely is reported as not intersecting (nothing is known there).

Speed: the selection asks this of every probe in view every frame, and a free probe's box spans 5^3 voxels at
medium (a coarse probe's, 11^3). So the scan goes brick by brick (BRICK^3 voxels of storage): ``occupancy_bricks``
(built from alpha when asked, one pass over the voxels) says which bricks hold any alpha, and only those are
read voxel by voxel. The answer is the same as the plain scan's.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit, pjit, prange
from ..clipmap import wrap
from .addressing import check_probe_ids, probe_world_cell, voxel_kernel_args


BRICK = 4  # voxels per brick edge in the occupancy map (storage space; the last brick of an axis may be partial)


@jit
def brick_occupied(alpha, c, bx, by, bz):
    """1 when any voxel of storage brick (bx, by, bz) of cascade c has alpha > 0, else 0."""
    rx, ry, rz = alpha.shape[1], alpha.shape[2], alpha.shape[3]
    for x in range(bx * BRICK, min((bx + 1) * BRICK, rx)):
        for y in range(by * BRICK, min((by + 1) * BRICK, ry)):
            for z in range(bz * BRICK, min((bz + 1) * BRICK, rz)):
                if alpha[c, x, y, z] > 0:
                    return 1
    return 0


@pjit
def occupancy_bricks_kernel(alpha, out):
    """out[c, bx, by, bz] = brick_occupied(alpha, c, bx, by, bz) for every storage brick."""
    nbx = out.shape[1]
    for k in prange(alpha.shape[0] * nbx):
        c, bx = k // nbx, k % nbx
        for by in range(out.shape[2]):
            for bz in range(out.shape[3]):
                out[c, bx, by, bz] = brick_occupied(alpha, c, bx, by, bz)


def occupancy_bricks(alpha) -> np.ndarray:
    """(C, ceil(rx/BRICK), ceil(ry/BRICK), ceil(rz/BRICK)) uint8 occupancy of the voxel alpha (C, rx, ry, rz)."""
    a = np.ascontiguousarray(alpha)
    if a.ndim != 4 or a.dtype != np.uint8:
        raise ValueError(f"alpha must be a (C, rx, ry, rz) uint8 array, got {a.dtype} {a.shape}")
    out = np.zeros((a.shape[0],) + tuple(-(-r // BRICK) for r in a.shape[1:]), np.uint8)
    occupancy_bricks_kernel(a, out)
    return out


@jit
def _span_end(i, last, res):
    """The last world cell from i (at most ``last``) that stays in i's storage brick."""
    s = wrap(i, res)
    return min(last, i + min(BRICK - 1 - s % BRICK, res - 1 - s))


@jit
def _whole(s, span, res):
    """Does the run of span + 1 storage cells from s cover s's whole brick?"""
    return s % BRICK == 0 and span + 1 == min(BRICK, res - s)


@jit
def probe_intersects(c, wx, wy, wz, p_cell_sizes, alpha, v_origins, v_cell_sizes, v_res, margin, bricks):
    """True when any voxel overlapping the cell of world cell (wx, wy, wz) of probe cascade c, grown by
    ``margin`` cells, has alpha > 0 (``bricks``: occupancy_bricks(alpha))."""
    h = p_cell_sizes[c]
    lx, ly, lz = (wx - margin) * h, (wy - margin) * h, (wz - margin) * h
    ux, uy, uz = (wx + 1 + margin) * h, (wy + 1 + margin) * h, (wz + 1 + margin) * h
    for vc in range(v_origins.shape[0]):
        hv = v_cell_sizes[vc]
        x0, y0, z0 = math.floor(lx / hv), math.floor(ly / hv), math.floor(lz / hv)
        x1, y1, z1 = math.ceil(ux / hv) - 1, math.ceil(uy / hv) - 1, math.ceil(uz / hv) - 1
        ox, oy, oz = v_origins[vc, 0], v_origins[vc, 1], v_origins[vc, 2]
        if (x0 < ox or y0 < oy or z0 < oz or x1 >= ox + v_res[0] or y1 >= oy + v_res[1]
                or z1 >= oz + v_res[2]):
            continue  # the cell is not wholly inside this cascade: try a coarser one
        ax = x0
        while ax <= x1:  # brick by brick; inside a brick the storage indices do not wrap
            ex = _span_end(ax, x1, v_res[0])
            sx = wrap(ax, v_res[0])
            ay = y0
            while ay <= y1:
                ey = _span_end(ay, y1, v_res[1])
                sy = wrap(ay, v_res[1])
                az = z0
                while az <= z1:
                    ez = _span_end(az, z1, v_res[2])
                    sz = wrap(az, v_res[2])
                    if bricks[vc, sx // BRICK, sy // BRICK, sz // BRICK]:
                        if (_whole(sx, ex - ax, v_res[0]) and _whole(sy, ey - ay, v_res[1])
                                and _whole(sz, ez - az, v_res[2])):
                            return True  # the box holds this whole occupied brick
                        for qx in range(sx, sx + ex - ax + 1):
                            for qy in range(sy, sy + ey - ay + 1):
                                for qz in range(sz, sz + ez - az + 1):
                                    if alpha[vc, qx, qy, qz] > 0:
                                        return True
                    az = ez + 1
                ay = ey + 1
            ax = ex + 1
        return False
    return False


@pjit
def probes_intersect_many(ids, p_origins, p_cell_sizes, p_res, alpha, v_origins, v_cell_sizes, v_res, margin, bricks,
                          out):
    for i in prange(ids.shape[0]):
        c = ids[i, 0]
        wx, wy, wz = probe_world_cell(c, ids[i, 1], ids[i, 2], ids[i, 3], p_origins, p_res)
        out[i] = probe_intersects(c, wx, wy, wz, p_cell_sizes, alpha, v_origins, v_cell_sizes, v_res, margin,
                                  bricks)


def probes_intersect(volume, voxels, ids, bricks=None) -> np.ndarray:
    """(N,) bool: does each probe (ids (N, 4) storage indices of ``volume``) hold geometry? ``bricks``:
    occupancy_bricks of the voxels' alpha when the caller has it (built here otherwise)."""
    ids = check_probe_ids(ids, volume)
    _, alpha, v_origins, v_cell_sizes, v_res = voxel_kernel_args(voxels)
    p_origins, p_cell_sizes, p_res = volume.clipmap.kernel_args()
    out = np.zeros(len(ids), np.bool_)
    if len(ids):
        probes_intersect_many(ids, p_origins, p_cell_sizes, p_res, alpha, v_origins, v_cell_sizes, v_res,
                              float(volume.config.probe_intersect_margin_cells),
                              occupancy_bricks(alpha) if bricks is None else bricks, out)
    return out


# -- the per-frame cache ----------------------------------------------------------------------------------
# The selection asks probe_intersects of every probe in view every frame (7 of the 9 ms of candidate_map at
# low), although the answer only changes where the voxels' occupancy changed or a clipmap scrolled. So the
# answers are kept, two bits a probe (known, intersecting), with the occupancy bricks, and only what the voxel
# volume's dirty boxes (clipgi.voxels.volume) and the scrolls touch is forgotten and asked again.

@jit
def _clear_bits(bits, c, sx, sy, sz):
    bits[c, sx, sy, sz >> 3] &= np.uint8(255 - (1 << (sz & 7)))


@jit
def _axis_range(lo, hi, h, margin, origin, res):
    """World cells w of one axis whose tested box [(w - m) h, (w + 1 + m) h) may overlap [lo, hi) (a cell of
    slack each side), clipped to [origin, origin + res)."""
    a = max(math.floor(lo / h - 1.0 - margin) - 1, origin)
    b = min(math.floor(hi / h + margin) + 1, origin + res - 1)
    return a, b


@jit
def probe_intersects_cached(c, sx, sy, sz, wx, wy, wz, p_cell_sizes, alpha, v_origins, v_cell_sizes, v_res,
                            margin, bricks, known, flag):
    """probe_intersects of storage probe (c, sx, sy, sz) at world cell (wx, wy, wz), from the IntersectCache
    bit planes when known there, else computed and recorded."""
    byte, bit = sz >> 3, np.uint8(1 << (sz & 7))
    if known[c, sx, sy, byte] & bit:
        return (flag[c, sx, sy, byte] & bit) != 0
    hit = probe_intersects(c, wx, wy, wz, p_cell_sizes, alpha, v_origins, v_cell_sizes, v_res, margin, bricks)
    known[c, sx, sy, byte] |= bit
    if hit:
        flag[c, sx, sy, byte] |= bit
    else:
        flag[c, sx, sy, byte] &= np.uint8(255 - bit)
    return hit


@jit
def forget_probes_kernel(known, boxes, p_origins, p_cell_sizes, p_res, margin):
    """Clear the known bit of every probe whose tested box may overlap one of ``boxes`` (K, 6)."""
    for k in range(boxes.shape[0]):
        for c in range(p_origins.shape[0]):
            h = p_cell_sizes[c]
            x0, x1 = _axis_range(boxes[k, 0], boxes[k, 3], h, margin, p_origins[c, 0], p_res[0])
            y0, y1 = _axis_range(boxes[k, 1], boxes[k, 4], h, margin, p_origins[c, 1], p_res[1])
            z0, z1 = _axis_range(boxes[k, 2], boxes[k, 5], h, margin, p_origins[c, 2], p_res[2])
            for wx in range(x0, x1 + 1):
                for wy in range(y0, y1 + 1):
                    for wz in range(z0, z1 + 1):
                        _clear_bits(known, c, wrap(wx, p_res[0]), wrap(wy, p_res[1]), wrap(wz, p_res[2]))


@jit
def _brick_mask(lo, hi, h, origin, res, mask):
    """mask[b] = 1 for the storage bricks of the voxel cells overlapping [lo, hi) inside the cascade."""
    a = max(math.floor(lo / h), origin)
    b = min(math.ceil(hi / h) - 1, origin + res - 1)
    for w in range(a, b + 1):
        mask[wrap(w, res) // BRICK] = 1
    return a <= b


@jit
def refresh_bricks_kernel(alpha, boxes, v_origins, v_cell_sizes, v_res, bricks, mx, my, mz):
    """Recompute the occupancy bricks under each dirty box (mx, my, mz: scratch masks over brick indices)."""
    for k in range(boxes.shape[0]):
        for c in range(v_origins.shape[0]):
            h = v_cell_sizes[c]
            mx[:] = 0
            my[:] = 0
            mz[:] = 0
            if not (_brick_mask(boxes[k, 0], boxes[k, 3], h, v_origins[c, 0], v_res[0], mx)
                    and _brick_mask(boxes[k, 1], boxes[k, 4], h, v_origins[c, 1], v_res[1], my)
                    and _brick_mask(boxes[k, 2], boxes[k, 5], h, v_origins[c, 2], v_res[2], mz)):
                continue
            for bx in range(bricks.shape[1]):
                if not mx[bx]:
                    continue
                for by in range(bricks.shape[2]):
                    if not my[by]:
                        continue
                    for bz in range(bricks.shape[3]):
                        if mz[bz]:
                            bricks[c, bx, by, bz] = brick_occupied(alpha, c, bx, by, bz)


def _scroll_boxes(old, new, res, cell_sizes) -> list:
    """World boxes of (old box \\ new box) and (new box \\ old box) of every cascade that moved: where a probe's
    box may have entered or left a voxel cascade, which changes the cascade probe_intersects reads."""
    out = []
    for c in range(len(new)):
        if np.array_equal(old[c], new[c]):
            continue
        for a_lo, b_lo in ((old[c], new[c]), (new[c], old[c])):
            lo, hi = a_lo.astype(np.int64).copy(), (a_lo + res).astype(np.int64)
            for ax in range(3):  # a \ b as disjoint slabs
                if b_lo[ax] > lo[ax]:
                    s_hi = hi.copy()
                    s_hi[ax] = min(hi[ax], b_lo[ax])
                    out.append(np.concatenate([lo, s_hi]) * cell_sizes[c])
                if b_lo[ax] + res[ax] < hi[ax]:
                    s_lo = lo.copy()
                    s_lo[ax] = max(lo[ax], b_lo[ax] + res[ax])
                    out.append(np.concatenate([s_lo, hi]) * cell_sizes[c])
                lo[ax], hi[ax] = max(lo[ax], b_lo[ax]), min(hi[ax], b_lo[ax] + res[ax])
                if hi[ax] <= lo[ax]:
                    break
    return out


class IntersectCache:
    """probe_intersects answers of an IrradianceVolume's probes against a VoxelVolume, kept across frames:
    ``known`` / ``flag`` bit planes (C, px, py, ceil(pz / 8)) uint8 (bit sz & 7 of byte sz >> 3) and the
    occupancy ``bricks``. ``refresh`` forgets what the voxels' dirty boxes and the scrolls of either clipmap
    may have changed; the classification asks the rest again and records the answers."""

    def __init__(self):
        self.known = self.flag = self.bricks = None
        self._v_origins = self._p_origins = None

    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.known, self.flag, self.bricks) if a is not None)

    def refresh(self, volume, voxels) -> None:
        alpha = voxels.alpha
        shape = volume.weight.shape
        planes = shape[:3] + (-(-shape[3] // 8),)
        everything, boxes = voxels.take_dirty()
        v_o, v_h, v_r = voxels.clipmap.kernel_args()
        p_o, p_h, p_r = volume.clipmap.kernel_args()
        if (self.known is None or self.known.shape != planes or self._v_origins.shape != v_o.shape
                or self.bricks.shape[0] != alpha.shape[0]):
            everything = True
        if everything:
            self.known = np.zeros(planes, np.uint8)
            self.flag = np.zeros(planes, np.uint8)
            self.bricks = occupancy_bricks(alpha)
        else:
            if len(boxes):
                nb = self.bricks.shape
                refresh_bricks_kernel(alpha, boxes, v_o, v_h, v_r, self.bricks, np.zeros(nb[1], np.uint8),
                                      np.zeros(nb[2], np.uint8), np.zeros(nb[3], np.uint8))
            moved = _scroll_boxes(self._v_origins, v_o, v_r, v_h)
            moved += _scroll_boxes(self._p_origins, p_o, p_r, p_h)
            if moved:
                boxes = np.concatenate([boxes, np.array(moved, np.float64)])
            if len(boxes):
                forget_probes_kernel(self.known, np.ascontiguousarray(boxes, np.float64), p_o, p_h, p_r,
                                     float(volume.config.probe_intersect_margin_cells))
        self._v_origins, self._p_origins = v_o.copy(), p_o.copy()
