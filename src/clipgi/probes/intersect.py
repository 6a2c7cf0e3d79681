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


@pjit
def occupancy_bricks_kernel(alpha, out):
    """out[c, bx, by, bz] = 1 when any voxel of that storage brick has alpha > 0."""
    n_c, rx, ry, rz = alpha.shape
    nbx = out.shape[1]
    for k in prange(n_c * nbx):
        c, bx = k // nbx, k % nbx
        for by in range(out.shape[2]):
            for bz in range(out.shape[3]):
                hit = 0
                for x in range(bx * BRICK, min((bx + 1) * BRICK, rx)):
                    for y in range(by * BRICK, min((by + 1) * BRICK, ry)):
                        for z in range(bz * BRICK, min((bz + 1) * BRICK, rz)):
                            if alpha[c, x, y, z] > 0:
                                hit = 1
                                break
                        if hit:
                            break
                    if hit:
                        break
                out[c, bx, by, bz] = hit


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
