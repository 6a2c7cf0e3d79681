"""Does a probe take part in light transfer? (notes "Choosing probes": "intersects" = any voxel with alpha
inside the probe's cell.)

We test the probe's cell grown by ``margin`` cells on every side (config.probe_intersect_margin_cells, 0.5 =
the probe's whole trilinear support, centre +- h): a surface anywhere a probe is interpolated from is shaded
with it, so such probes belong to the scene-intersecting queue even when their own cell is empty (0 = the
notes' rule). The tested box of world cell w of cascade c is [(w - m) h_c, (w + 1 + m) h_c). It is tested against the finest
voxel cascade whose box contains the whole cell: the voxels overlapping the cell along an axis are
floor(lo / h_v) .. ceil(hi / h_v) - 1, and the probe intersects when any of them has alpha > 0. A cell that
no voxel cascade contains entirely is reported as not intersecting (nothing is known there).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit, pjit, prange
from ..clipmap import wrap
from .addressing import check_probe_ids, probe_world_cell, voxel_kernel_args


@jit
def probe_intersects(c, wx, wy, wz, p_cell_sizes, alpha, v_origins, v_cell_sizes, v_res, margin):
    """True when any voxel overlapping the cell of world cell (wx, wy, wz) of probe cascade c, grown by
    ``margin`` cells, has alpha > 0."""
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
        nz = v_res[2]
        sz0 = wrap(z0, nz)
        for ix in range(x0, x1 + 1):
            sx = wrap(ix, v_res[0])
            for iy in range(y0, y1 + 1):
                sy = wrap(iy, v_res[1])
                sz = sz0  # storage z kept incrementally (no modulo per voxel)
                for _ in range(z1 - z0 + 1):
                    if alpha[vc, sx, sy, sz] > 0:
                        return True
                    sz += 1
                    if sz == nz:
                        sz = 0
        return False
    return False


@pjit
def probes_intersect_many(ids, p_origins, p_cell_sizes, p_res, alpha, v_origins, v_cell_sizes, v_res, margin, out):
    for i in prange(ids.shape[0]):
        c = ids[i, 0]
        wx, wy, wz = probe_world_cell(c, ids[i, 1], ids[i, 2], ids[i, 3], p_origins, p_res)
        out[i] = probe_intersects(c, wx, wy, wz, p_cell_sizes, alpha, v_origins, v_cell_sizes, v_res, margin)


def probes_intersect(volume, voxels, ids) -> np.ndarray:
    """(N,) bool: does each probe (ids (N, 4) storage indices of ``volume``) hold geometry?"""
    ids = check_probe_ids(ids, volume)
    _, alpha, v_origins, v_cell_sizes, v_res = voxel_kernel_args(voxels)
    p_origins, p_cell_sizes, p_res = volume.clipmap.kernel_args()
    out = np.zeros(len(ids), np.bool_)
    if len(ids):
        probes_intersect_many(ids, p_origins, p_cell_sizes, p_res, alpha, v_origins, v_cell_sizes, v_res,
                              float(volume.config.probe_intersect_margin_cells), out)
    return out
