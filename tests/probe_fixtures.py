"""Small voxel / probe worlds for the probe tests, and plain-NumPy references of the probe kernels (same
names as the kernels they check)."""

from __future__ import annotations

import math

import numpy as np

from clipgi.clipmap import Clipmap
from clipgi.config import preset
from clipgi.packing import decode_rgb9e5_array, encode_rgb9e5_array
from clipgi.probes.nudge import NUDGE_DIRECTIONS, NUDGE_STEP_VOXELS, alpha_threshold8
from clipgi.probes.volume import WEIGHT_BURIED, WEIGHT_COPIED, WEIGHT_EMPTY, WEIGHT_VALID, IrradianceVolume
from clipgi.trace.directions import face_weights, ray_directions
from clipgi.trace.voxel_march import march_rays, occupied_bounds

SMALL = {"probe_resolution": (8, 4, 8), "probe_cascades": 2, "voxel_resolution": (16, 8, 16), "voxel_cascades": 3}


def small_config(**kw):
    return preset("medium", **{**SMALL, **kw})


def make_world(cfg, center=(0.0, 0.0, 0.0)):
    """(IrradianceVolume placed at center, voxels 5-tuple placed at center, voxel Clipmap)."""
    irr = IrradianceVolume(cfg)
    irr.clipmap.recenter(center)
    vc = Clipmap(cfg.voxel_resolution, cfg.voxel_cell_size, cfg.voxel_cascades, cfg.voxel_ratio)
    vc.recenter(center)
    shape = (cfg.voxel_cascades,) + tuple(cfg.voxel_resolution)
    voxels = (np.zeros(shape, np.uint32), np.zeros(shape, np.uint8)) + vc.kernel_args()
    return irr, voxels, vc


def fill_cells(voxels, clipmap, inside, radiance, alpha8=255):
    """Set every voxel whose centre satisfies inside(points (...,3)) -> bool, in every cascade."""
    rad, al = voxels[0], voxels[1]
    for c in range(clipmap.cascades):
        o, res = clipmap.origins[c], clipmap.resolution
        centres = clipmap.cell_centers(c, o, o + res)
        m = inside(centres)
        st = [np.mod(np.arange(o[a], o[a] + res[a]), res[a]) for a in range(3)]
        ix = np.ix_(*st)
        a_c = al[c][ix]
        r_c = rad[c][ix]
        a_c[m] = alpha8
        r_c[m] = encode_rgb9e5_array(np.asarray(radiance, np.float64) * (alpha8 / 255.0))
        al[c][ix] = a_c
        rad[c][ix] = r_c


# -- NumPy references -------------------------------------------------------------------------------------
def voxel_cascade_at(p, start, origins, cell_sizes, res):
    for vc in range(max(start, 0), len(origins)):
        g = np.asarray(p) / cell_sizes[vc] - origins[vc]
        if np.all(g >= 0) and np.all(g < res):
            return vc
    return -1


def voxel_alpha_at(p, vc, alpha, origins, cell_sizes, res):
    w = np.floor(np.asarray(p) / cell_sizes[vc]).astype(np.int64)
    if np.any(w < origins[vc]) or np.any(w >= origins[vc] + res):
        return -1
    s = np.mod(w, res)
    return int(alpha[vc, s[0], s[1], s[2]])


def nudge_origin(p, start, alpha, origins, cell_sizes, res, thr8, min_v, max_v):
    def inside(q):
        vc = voxel_cascade_at(q, start, origins, cell_sizes, res)
        return vc >= 0 and voxel_alpha_at(q, vc, alpha, origins, cell_sizes, res) >= thr8

    p = np.asarray(p, np.float64)
    if not inside(p):
        return True, p
    hv = cell_sizes[voxel_cascade_at(p, start, origins, cell_sizes, res)]
    for d in np.arange(min_v, max_v + 1e-9, NUDGE_STEP_VOXELS):
        for u in NUDGE_DIRECTIONS:
            q = p + u * d * hv
            if not inside(q):
                return True, q
    return False, p


def probe_intersects(c, w, p_cell_sizes, alpha, v_origins, v_cell_sizes, v_res, margin=0.5):
    h = p_cell_sizes[c]
    lo, hi = (np.asarray(w) - margin) * h, (np.asarray(w) + 1 + margin) * h
    for vc in range(len(v_origins)):
        hv = v_cell_sizes[vc]
        i0, i1 = np.floor(lo / hv).astype(int), np.ceil(hi / hv).astype(int)  # [i0, i1)
        if np.any(i0 < v_origins[vc]) or np.any(i1 > v_origins[vc] + v_res):
            continue
        idx = [np.mod(np.arange(i0[a], i1[a]), v_res[a]) for a in range(3)]
        return bool(np.any(alpha[vc][np.ix_(*idx)] > 0))
    return False


def blend_probe(old_faces_u32, traced, tag, blend_min, blend_extra, floor):
    """-> (new faces uint32 (6,), new weight)."""
    if tag in (WEIGHT_EMPTY, WEIGHT_COPIED, WEIGHT_BURIED):
        return encode_rgb9e5_array(traced), WEIGHT_VALID
    old = decode_rgb9e5_array(old_faces_u32).astype(np.float64)
    k = blend_min + blend_extra / (1 + tag)
    d = np.mean(np.abs(traced - old)) / max(np.mean((traced + old) / 2), floor)
    w = min(max(1 + 1.51 / 255 - d, 3.2 / 255), 1.0)
    stored = math.floor(w * 255 + 0.5)
    return encode_rgb9e5_array(old + k * (traced - old)), (253 if stored == 254 else stored)


def sky_lookup(dirs, sky_map):
    """The lat-long map's radiance along unit directions (N, 3), nearest texel (trace.sky.sky_radiance)."""
    m = np.asarray(sky_map, np.float64)
    h, w = m.shape[:2]
    u = np.arctan2(dirs[:, 0], -dirs[:, 2]) / (2 * math.pi) + 0.5
    v = np.arccos(np.clip(dirs[:, 1], -1, 1)) / math.pi
    return m[np.clip((v * h).astype(int), 0, h - 1), np.clip((u * w).astype(int), 0, w - 1)]


def sky_control_variate(fw, dirs, sky_map, sky_cube):
    """(6, 3): the module docstring's R_f / sum_i W[i, f] of probes.update (plain NumPy)."""
    return (sky_cube - fw.T @ sky_lookup(dirs, sky_map)) / fw.sum(axis=0)[:, None]


def trace_probes(irr, voxels, ids, n_rays, sky_map, cfg):
    """Reference of probes.update.trace_probes: per probe, NumPy nudge + A's march_rays for the rays +
    NumPy accumulation (with the sky control variate against the map's own integral, as trace_probes without
    a sky_cube) and blend. Works on copies; returns (faces, weight, traced, status)."""
    from clipgi.trace.sky import map_sky_cube

    faces, weight = irr.faces.copy(), irr.weight.copy()
    rad, al, vo, vh, vr = voxels
    po, ph, pr = irr.clipmap.kernel_args()
    dirs = np.array(ray_directions(n_rays, cfg.ray_group_size))
    fw = face_weights(dirs)
    fix = 0.0
    if cfg.probe_sky_control_variate:
        fix = sky_control_variate(fw, dirs, sky_map, map_sky_cube(sky_map))
    traced = np.zeros((len(ids), 6, 3))
    status = np.zeros(len(ids), np.int8)
    for i, (c, sx, sy, sz) in enumerate(ids):
        w = po[c] + np.mod(np.array([sx, sy, sz]) - po[c], pr)
        p = (w + 0.5) * ph[c]
        start = min(c, len(vo) - 1)
        ok, o = nudge_origin(p, start, al, vo, vh, vr, alpha_threshold8(cfg.probe_nudge_alpha),
                             cfg.probe_nudge_min_voxels, cfg.probe_nudge_max_voxels)
        buried = not ok
        if ok:
            out = np.zeros((n_rays, 5))
            march_rays(np.tile(o, (n_rays, 1)), dirs, cfg.max_distance, rad, al, occupied_bounds(al, vo, vr), vo, vh, vr,
                       np.ascontiguousarray(sky_map, np.float32), cfg.transmittance_cutoff, start,
                       float(cfg.probe_ray_hop_cells), out)
            traced[i] = np.maximum(fw.T @ out[:, :3] + (fw * out[:, 3:4]).sum(axis=0)[:, None] * fix, 0.0)
            vc = voxel_cascade_at(o, start, vo, vh, vr)
            near = cfg.probe_buried_voxels * vh[vc] if vc >= 0 else 0.0
            buried = np.count_nonzero(out[:, 4] <= near) >= cfg.probe_buried_fraction * n_rays
        if buried:
            weight[c, sx, sy, sz] = WEIGHT_BURIED
            status[i] = 2
            continue
        tag = int(weight[c, sx, sy, sz])
        f, wn = blend_probe(faces[c, sx, sy, sz], traced[i], tag, cfg.probe_blend_min, cfg.probe_blend_extra,
                            cfg.probe_brightness_floor)
        faces[c, sx, sy, sz], weight[c, sx, sy, sz] = f, wn
        status[i] = 1 if tag in (WEIGHT_EMPTY, WEIGHT_COPIED, WEIGHT_BURIED) else 0
    return faces, weight, traced, status


def occupancy_bricks(alpha, brick=4):
    """Plain NumPy: 1 where a storage brick of ``brick``^3 voxels (partial at the far ends) holds any alpha."""
    c, *r = alpha.shape
    nb = [-(-x // brick) for x in r]
    pad = np.zeros((c,) + tuple(n * brick for n in nb), bool)
    pad[:, :r[0], :r[1], :r[2]] = alpha > 0
    return pad.reshape(c, nb[0], brick, nb[1], brick, nb[2], brick).any(axis=(2, 4, 6)).astype(np.uint8)
