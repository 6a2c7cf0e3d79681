"""Ray marching through the voxel clipmap (seed: "honest brute-force raycasting"; notes "Ray marching").

Front-to-back compositing of coverage-premultiplied voxel radiance along o + t d (d unit):

    C += T * R_voxel          (R = L_o * alpha, premultiplied)
    T *= 1 - alpha_voxel

The walk is an exact 3-D DDA (Amanatides & Woo 1987) through the cells of one cascade: every voxel the
ray enters (entry distance < t_max) is counted once, whatever length of it the ray crosses. It starts in
the finest cascade >= ``start_cascade`` that contains o and, when the ray leaves that cascade's box, goes
on in the next coarser cascade containing the exit point (the coarse voxel there is counted whole, even
the part that overlaps the finer cascade already walked).

Endings:
- T < transmittance_cutoff: the ray is absorbed. The small remainder contributes nothing further (no sky)
  and the returned transmittance is 0.
- the next voxel's entry distance reaches t_max, or the ray leaves the coarsest cascade: the leftover
  transmittance takes the sky (notes: "leftover transmittance samples the sky"), C += T * L_sky(d). The
  returned T is the value *before* the sky was added (1 = clean miss, 0 = hit).

Speed: the walk keeps the storage index as one flat index into the C-ordered (C, rx, ry, rz) arrays (read
through ``.flat``), stepped by the axis stride, with per-axis counters of the steps left before the ray leaves
the cascade's box and before the index wraps around the torus; no modulo, no 4-D index arithmetic per step.
Village probe rays, 2 threads, same minute: 5.9 -> 7.2-7.5 Mrays/s.

Occupied bounds (probe rays, clipgi.trace.voxel_march.occupied_bounds): per cascade the world-cell box of the
voxels that hold alpha. Once a ray is past it along an axis in its direction of travel (or, not moving along an
axis, outside it there) nothing more in that cascade can be hit: the walk goes straight to the cascade's box
exit and on in the next cascade, as the plain walk would (same results). Open sky above a village, or a room
inside cascades much larger than it: village probe rays +14 %, Godot living room 2x (6.4 -> 12.9 Mrays/s);
finding the bounds costs ~0.2-0.4 ms a call, once per frame. Not used in a cascade the ray may hop out of
(below): the hop's switch point differs from the box exit. Shadow and visibility rays (transmittance_ray) do
not use them.

Short segments (the sampler's visibility, ``segment_transmittance``): a walk within one cascade from a start
cell the caller found once for several segments, handing anything that leaves the box to the general walk.
Same results; village low, 8,192 feedback samples: visibility 3.6 -> 2.6 ms.

Level of detail (probe rays, config.probe_ray_hop_cells; notes: the original hops cascade 0 -> 1 -> 2 after
~3 m and ~15 m): with ``hop_cells`` finite, the walk leaves cascade c (not the coarsest) at the first cell whose
entry distance is >= hop_cells * h_c and goes on in the next coarser cascade from there, as at a box exit.

t_hit is the entry distance of the voxel where T first dropped below 0.5 (inf if it never did).
A ray starting inside an opaque voxel is blocked by it at t = 0 (the first voxel counts).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit, pjit, prange
from ..clipmap import wrap
from ..packing import albedo_sheet_face, along_face, decode_albedo, decode_rgb9e5
from ..validation import check_points_directions
from .sky import sky_radiance

HIT_TRANSMITTANCE = 0.5  # t_hit: where T first drops below this
SWITCH_EPS_CELLS = 1e-7  # cascade switch: locate the exit point this far (in cells) past the boundary
INF = math.inf
OCCUPIED_ALL = 1 << 40  # _steps_in_occupied: no bound along an axis the ray does not move on
NO_OCCUPIED_BOUNDS = np.zeros((1, 6), np.int64)  # for walks without occupied bounds (use_occupied False)
CLOSING_NONE, CLOSING_ALL = -2, -1  # closing_axis: not closing; closing with every axis full (else the open axis)


@jit
def _axis_setup(o, d, g, org, h):
    """DDA set-up on one axis: (cell step, world distance of the next boundary, distance per cell)."""
    if d > 0.0:
        return 1, ((org + g + 1) * h - o) / d, h / d
    if d < 0.0:
        return -1, ((org + g) * h - o) / d, -h / d
    return 0, INF, INF


@jit
def _steps_in_occupied(s, i, lo, hi):
    """Steps along one axis (step s, cascade index i) the walk can take before it is past the occupied
    bounds [lo, hi] for good; negative when it already is (s = 0: when i is outside them)."""
    if s > 0:
        return hi - i
    if s < 0:
        return i - lo
    return OCCUPIED_ALL if lo <= i <= hi else -1


@jit
def _box_exit(ox, oy, oz, dx, dy, dz, t, c, origins, h, res):
    """Distance where o + t' d leaves cascade c's box (>= t)."""
    t_exit = INF
    if dx != 0.0:
        t_exit = min(t_exit, ((origins[c, 0] + (res[0] if dx > 0.0 else 0)) * h - ox) / dx)
    if dy != 0.0:
        t_exit = min(t_exit, ((origins[c, 1] + (res[1] if dy > 0.0 else 0)) * h - oy) / dy)
    if dz != 0.0:
        t_exit = min(t_exit, ((origins[c, 2] + (res[2] if dz > 0.0 else 0)) * h - oz) / dz)
    return max(t_exit, t)


@jit
def _other_side(albedo_word, dx, dy, dz):
    """Does a ray along d reach this voxel from the side opposite the face its radiance belongs to (a sheet,
    clipgi.packing.encode_albedo)? A ray along the sheet's plane (d . n = 0) counts as the other side."""
    face = albedo_sheet_face(albedo_word)
    return face >= 0 and along_face(face, -dx, -dy, -dz) <= 0.0


@jit
def _march(ox, oy, oz, dx, dy, dz, t_max, radiance, alpha, use_occupied, occupied, origins, cell_sizes, res,
           cutoff, start_cascade, with_radiance, hop_cells, albedo, with_albedo):
    """The walk shared by march_ray, march_ray_bounce and transmittance_ray, over flat views of the
    (C, rx, ry, rz) arrays. Returns (r, g, b, T, t_hit, absorbed, ar, ag, ab, t_face, face): with ``with_albedo``
    also the composited albedo A = sum T_i alpha_i albedo_i of the voxels it crossed (``albedo``: RGB565, as
    the radiance's storage) and where its bounce is lit (march_ray_bounce); else zeros and face -1."""
    n_casc = origins.shape[0]
    rx, ry, rz = res[0], res[1], res[2]
    stride_x, stride_y = ry * rz, rz  # C order: storage (c, qx, qy, qz) is c * cascade_size + qx * stride_x + ...
    cascade_size = rx * ry * rz
    alpha_flat, radiance_flat = alpha.flat, radiance.flat  # flat views (the arrays are C-contiguous)
    albedo_flat = albedo.flat
    ar = 0.0
    ag = 0.0
    ab = 0.0
    t_face = INF
    face = -1  # the bounce face (FACE_* order +x, -x, +y, -y, +z, -z): see march_ray_bounce
    last_face = -1  # the face through which the walk entered the current voxel (-1: it started in it)
    r = 0.0
    g = 0.0
    b = 0.0
    T = 1.0
    t_hit = INF
    t = 0.0
    c = max(start_cascade, 0)  # the first cascade from here that holds o (the loop skips those that do not)
    while c < n_casc:
        h = cell_sizes[c]
        t_hop = hop_cells * h if c < n_casc - 1 else INF  # level of detail: on to the coarser cascade here
        eps_t = SWITCH_EPS_CELLS * h if t > 0.0 else 0.0
        px = ox + dx * (t + eps_t)
        py = oy + dy * (t + eps_t)
        pz = oz + dz * (t + eps_t)
        ix = math.floor(px / h) - origins[c, 0]
        iy = math.floor(py / h) - origins[c, 1]
        iz = math.floor(pz / h) - origins[c, 2]
        if not (0 <= ix < rx and 0 <= iy < ry and 0 <= iz < rz):
            c += 1  # the exit point is outside this cascade too: try the next coarser one
            continue
        sx, tnx, tdx = _axis_setup(ox, dx, ix, origins[c, 0], h)
        sy, tny, tdy = _axis_setup(oy, dy, iy, origins[c, 1], h)
        sz, tnz, tdz = _axis_setup(oz, dz, iz, origins[c, 2], h)
        # storage index = (origin + i) mod res, kept as one flat index; per axis the steps left before the
        # walk leaves the cascade's box (left_*) and before the storage index wraps around (wrap_*)
        qx = wrap(origins[c, 0] + ix, rx)
        qy = wrap(origins[c, 1] + iy, ry)
        qz = wrap(origins[c, 2] + iz, rz)
        idx = c * cascade_size + qx * stride_x + qy * stride_y + qz
        left_x = rx - 1 - ix if sx > 0 else ix
        left_y = ry - 1 - iy if sy > 0 else iy
        left_z = rz - 1 - iz if sz > 0 else iz
        wrap_x = rx - 1 - qx if sx > 0 else qx
        wrap_y = ry - 1 - qy if sy > 0 else qy
        wrap_z = rz - 1 - qz if sz > 0 else qz
        step_x, step_y, step_z = sx * stride_x, sy * stride_y, sz
        # stepping +x enters the next voxel through its -x face (outward normal -x: face 1), -x through +x (0)
        entry_x, entry_y, entry_z = (1 if sx > 0 else 0), (3 if sy > 0 else 2), (5 if sz > 0 else 4)
        # occupied bounds: once past them along an axis, the rest of this cascade is empty (no hop only)
        cut_x = cut_y = cut_z = False
        if use_occupied and t_hop == INF:
            ex = _steps_in_occupied(sx, ix, occupied[c, 0] - origins[c, 0], occupied[c, 3] - origins[c, 0])
            ey = _steps_in_occupied(sy, iy, occupied[c, 1] - origins[c, 1], occupied[c, 4] - origins[c, 1])
            ez = _steps_in_occupied(sz, iz, occupied[c, 2] - origins[c, 2], occupied[c, 5] - origins[c, 2])
            if ex < 0 or ey < 0 or ez < 0:  # never (again) inside them: straight to the box exit
                t = _box_exit(ox, oy, oz, dx, dy, dz, t, c, origins, h, res)
                c += 1
                continue
            cut_x, cut_y, cut_z = ex < left_x, ey < left_y, ez < left_z
            left_x, left_y, left_z = min(left_x, ex), min(left_y, ey), min(left_z, ez)
        t_stop = min(t_max, t_hop)
        while True:
            if t >= t_stop:
                if t >= t_max:
                    return r, g, b, T, t_hit, False, ar, ag, ab, t_face, face
                break  # hop: the coarser cascade goes on from the cell that holds o + t d
            a8 = alpha_flat[idx]
            if a8 != 0:
                # a sheet's radiance (clipgi.packing.encode_albedo) is seen from its own face's side only
                if with_radiance and not (with_albedo and _other_side(albedo_flat[idx], dx, dy, dz)):
                    lr, lg, lb = decode_rgb9e5(radiance_flat[idx])
                    r += T * lr
                    g += T * lg
                    b += T * lb
                if with_albedo:
                    pr, pg, pb = decode_albedo(albedo_flat[idx])
                    wa = T * a8 * (1.0 / 255.0)
                    ar += wa * pr
                    ag += wa * pg
                    ab += wa * pb
                    if t_face == INF:  # the first voxel with alpha, until T drops below HIT_TRANSMITTANCE
                        t_face, face = t, last_face
                T *= 1.0 - a8 * (1.0 / 255.0)
                if T < HIT_TRANSMITTANCE and t_hit == INF:
                    t_hit = t
                    t_face, face = t, last_face
                if T < cutoff:
                    return r, g, b, 0.0, t_hit, True, ar, ag, ab, t_face, face
            # step into the neighbour across the nearest boundary
            if tnx <= tny and tnx <= tnz:
                t = tnx
                tnx += tdx
                last_face = entry_x
                left_x -= 1
                if left_x < 0:
                    if cut_x:
                        t = _box_exit(ox, oy, oz, dx, dy, dz, t, c, origins, h, res)
                    break
                idx += step_x
                wrap_x -= 1
                if wrap_x < 0:
                    idx -= sx * rx * stride_x
                    wrap_x = rx - 1
            elif tny <= tnz:
                t = tny
                tny += tdy
                last_face = entry_y
                left_y -= 1
                if left_y < 0:
                    if cut_y:
                        t = _box_exit(ox, oy, oz, dx, dy, dz, t, c, origins, h, res)
                    break
                idx += step_y
                wrap_y -= 1
                if wrap_y < 0:
                    idx -= sy * ry * stride_y
                    wrap_y = ry - 1
            else:
                t = tnz
                tnz += tdz
                last_face = entry_z
                left_z -= 1
                if left_z < 0:
                    if cut_z:
                        t = _box_exit(ox, oy, oz, dx, dy, dz, t, c, origins, h, res)
                    break
                idx += step_z
                wrap_z -= 1
                if wrap_z < 0:
                    idx -= sz * rz
                    wrap_z = rz - 1
        c += 1
    return r, g, b, T, t_hit, False, ar, ag, ab, t_face, face


@jit
def march_ray(ox, oy, oz, dx, dy, dz, t_max, radiance, alpha, occupied, origins, cell_sizes, res, sky_map,
              transmittance_cutoff, start_cascade, hop_cells):
    """Radiance gathered along a ray through the voxels (+ sky for the leftover transmittance).
    Returns (r, g, b, T_before_sky, t_hit). ``hop_cells``: see the module docstring (inf: no hop)."""
    r, g, b, T, t_hit, absorbed, _, _, _, _, _ = _march(ox, oy, oz, dx, dy, dz, t_max, radiance, alpha, True,
                                                        occupied, origins, cell_sizes, res, transmittance_cutoff,
                                                        start_cascade, True, hop_cells, alpha, False)
    if not absorbed and T > 0.0:
        sr, sg, sb = sky_radiance(dx, dy, dz, sky_map)
        r += T * sr
        g += T * sg
        b += T * sb
    return r, g, b, T, t_hit


@jit
def march_ray_sky_given(ox, oy, oz, dx, dy, dz, t_max, radiance, alpha, occupied, origins, cell_sizes, res, sky_r,
                        sky_g, sky_b, transmittance_cutoff, start_cascade, hop_cells):
    """march_ray with the sky radiance along d handed in (sky_r, sky_g, sky_b): for callers that trace many
    rays along one direction set and look the sky up once per direction (atan2 + acos per ray otherwise).
    ``hop_cells`` as march_ray."""
    r, g, b, T, t_hit, _, _, _, _, _, _ = march_ray_bounce(ox, oy, oz, dx, dy, dz, t_max, radiance, alpha, occupied,
                                                           origins, cell_sizes, res, sky_r, sky_g, sky_b,
                                                           transmittance_cutoff, start_cascade, hop_cells, alpha,
                                                           False)
    return r, g, b, T, t_hit


@jit
def march_ray_bounce(ox, oy, oz, dx, dy, dz, t_max, radiance, alpha, occupied, origins, cell_sizes, res, sky_r,
                     sky_g, sky_b, transmittance_cutoff, start_cascade, hop_cells, albedo, with_albedo):
    """march_ray_sky_given, plus what the caller needs to add the bounce at the hit (config.bounce_at_hit):
    returns (r, g, b, T_before_sky, t_hit, absorbed, ar, ag, ab, t_face, face) with A = (ar, ag, ab) the
    composited albedo sum_i T_i alpha_i albedo_i, and the bounce point o + t_face d on voxel face ``face``
    (0..5: +x, -x, +y, -y, +z, -z, the outward normal of the face the walk entered that voxel through) -- the
    voxel where T first dropped below HIT_TRANSMITTANCE, else the first voxel with alpha; face -1 when the
    ray started inside that voxel or crossed none. The bounce is then A / pi x E(bounce point, face normal)."""
    r, g, b, T, t_hit, absorbed, ar, ag, ab, t_face, face = _march(
        ox, oy, oz, dx, dy, dz, t_max, radiance, alpha, True, occupied, origins, cell_sizes, res,
        transmittance_cutoff, start_cascade, True, hop_cells, albedo, with_albedo)
    if not absorbed and T > 0.0:
        r += T * sky_r
        g += T * sky_g
        b += T * sky_b
    return r, g, b, T, t_hit, absorbed, ar, ag, ab, t_face, face


@jit
def transmittance_ray(ox, oy, oz, dx, dy, dz, t_max, alpha, origins, cell_sizes, res, transmittance_cutoff,
                      start_cascade):
    """Shadow ray: transmittance through the voxels along o + t d, t < t_max (0 once below the cutoff)."""
    _, _, _, T, _, _, _, _, _, _, _ = _march(ox, oy, oz, dx, dy, dz, t_max, alpha, alpha, False, NO_OCCUPIED_BOUNDS,
                                             origins, cell_sizes, res, transmittance_cutoff, start_cascade, False,
                                             INF, alpha, False)
    return T


@jit
def segment_transmittance(ox, oy, oz, wx, wy, wz, dx, dy, dz, t_max, alpha, c, origins, cell_sizes, res, cutoff):
    """transmittance_ray(o, d, t_max, ..., start_cascade=c) for a segment from o, whose world cell in cascade c
    is (wx, wy, wz) = floor(o / h_c): the sampler's visibility segments, 8 from each sample point, share that
    cell (one floor division for all) and nearly always end inside cascade c, where this walk needs neither
    the cascade loop nor the box and wrap counters of the general one. A segment that starts outside the box
    or leaves it before t_max is handed to transmittance_ray whole: the result is the same either way."""
    h = cell_sizes[c]
    lx, ly, lz = origins[c, 0], origins[c, 1], origins[c, 2]
    rx, ry, rz = res[0], res[1], res[2]
    if not (lx <= wx < lx + rx and ly <= wy < ly + ry and lz <= wz < lz + rz):
        return transmittance_ray(ox, oy, oz, dx, dy, dz, t_max, alpha, origins, cell_sizes, res, cutoff, c)
    sx, tnx, tdx = _axis_setup(ox, dx, wx, 0, h)  # world cells: origin 0
    sy, tny, tdy = _axis_setup(oy, dy, wy, 0, h)
    sz, tnz, tdz = _axis_setup(oz, dz, wz, 0, h)
    T = 1.0
    t = 0.0
    while t < t_max:  # t: the entry distance of voxel w
        a8 = alpha[c, wrap(wx, rx), wrap(wy, ry), wrap(wz, rz)]
        if a8 != 0:
            T *= 1.0 - a8 * (1.0 / 255.0)
            if T < cutoff:
                return 0.0
        if tnx <= tny and tnx <= tnz:
            t = tnx
            tnx += tdx
            wx += sx
            inside = lx <= wx < lx + rx
        elif tny <= tnz:
            t = tny
            tny += tdy
            wy += sy
            inside = ly <= wy < ly + ry
        else:
            t = tnz
            tnz += tdz
            wz += sz
            inside = lz <= wz < lz + rz
        if not inside:
            if t >= t_max:
                return T  # the general walk would end here too, before reading the next cascade
            return transmittance_ray(ox, oy, oz, dx, dy, dz, t_max, alpha, origins, cell_sizes, res, cutoff, c)
    return T


@jit
def closing_axis(c, wx, wy, wz, alpha, origins, res, full_axes):
    """How world voxel w of cascade c closes an opening: opaque (255), with both face neighbours opaque along at
    least ``full_axes`` of its axes (inside a wall or slab of voxels, not at an edge; neighbours outside the box
    count as not opaque). CLOSING_NONE: it does not; CLOSING_ALL: every axis full (inside a solid); else the one
    axis that is not full -- the sheet's normal, across which closed_opening_ray asks for its mid-plane."""
    if alpha[c, wrap(wx, res[0]), wrap(wy, res[1]), wrap(wz, res[2])] != 255:
        return CLOSING_NONE
    full = 0
    open_axis = CLOSING_ALL
    n_open = 0
    for ax in range(3):
        both = True
        for s in (-1, 1):
            ux = wx + (s if ax == 0 else 0)
            uy = wy + (s if ax == 1 else 0)
            uz = wz + (s if ax == 2 else 0)
            if not (0 <= ux - origins[c, 0] < res[0] and 0 <= uy - origins[c, 1] < res[1]
                    and 0 <= uz - origins[c, 2] < res[2]):
                both = False
            elif alpha[c, wrap(ux, res[0]), wrap(uy, res[1]), wrap(uz, res[2])] != 255:
                both = False
        if both:
            full += 1
        else:
            open_axis = ax
            n_open += 1
    if full < full_axes:
        return CLOSING_NONE
    return open_axis if n_open == 1 else CLOSING_ALL


@jit
def closed_opening_ray(ox, oy, oz, dx, dy, dz, t_max, c, alpha, origins, cell_sizes, res, full_axes):
    """Does the ray o + t d, t < t_max, meet a voxel of cascade c that closes an opening (closing_axis) once it has
    left the voxels it starts in? The walk (Amanatides-Woo, in cascade c's box only: past it, False) first steps
    over the non-empty voxels around o -- the ray's own surface, a slab whose voxels all close it -- and answers
    True at the first closing voxel after an empty one whose mid-plane across its open axis (the sheet's normal)
    the ray crosses inside it: a ray that only clips its corner -- the voxels of a thin wall are deeper than the
    wall, and a slanting ray through a real opening beside them can enter the next voxel row -- goes on. A
    voxel full on every axis stops it anywhere."""
    h = cell_sizes[c]
    wx, wy, wz = math.floor(ox / h), math.floor(oy / h), math.floor(oz / h)
    lx, ly, lz = origins[c, 0], origins[c, 1], origins[c, 2]
    sx, tnx, tdx = _axis_setup(ox, dx, wx, 0, h)  # world cells: origin 0
    sy, tny, tdy = _axis_setup(oy, dy, wy, 0, h)
    sz, tnz, tdz = _axis_setup(oz, dz, wz, 0, h)
    left_start = False
    t = 0.0
    while t < t_max:  # t: the entry distance of voxel w
        if not (lx <= wx < lx + res[0] and ly <= wy < ly + res[1] and lz <= wz < lz + res[2]):
            return False
        if alpha[c, wrap(wx, res[0]), wrap(wy, res[1]), wrap(wz, res[2])] == 0:
            left_start = True
        elif left_start:
            a = closing_axis(c, wx, wy, wz, alpha, origins, res, full_axes)
            if a == CLOSING_ALL:
                return True
            if a >= 0:  # the mid-plane x_a = (w_a + 1/2) h, crossed at t_mid, inside [t, t_exit]?
                da = dx if a == 0 else (dy if a == 1 else dz)
                if da == 0.0:
                    return True  # along the sheet, inside it
                oa = ox if a == 0 else (oy if a == 1 else oz)
                wa = wx if a == 0 else (wy if a == 1 else wz)
                t_mid = ((wa + 0.5) * h - oa) / da
                if t <= t_mid <= min(tnx, min(tny, tnz)):
                    return True
        if tnx <= tny and tnx <= tnz:
            t = tnx
            tnx += tdx
            wx += sx
        elif tny <= tnz:
            t = tny
            tny += tdy
            wy += sy
        else:
            t = tnz
            tnz += tdz
            wz += sz
    return False


@pjit
def closed_opening_rays(ray_origins, dirs, t_max, c, alpha, origins, cell_sizes, res, full_axes, out):
    for i in prange(ray_origins.shape[0]):
        out[i] = closed_opening_ray(ray_origins[i, 0], ray_origins[i, 1], ray_origins[i, 2], dirs[i, 0], dirs[i, 1],
                                    dirs[i, 2], t_max, c, alpha, origins, cell_sizes, res, full_axes)


@jit
def _row_occupied(words, c, qx, qy):
    """Does storage row (c, qx, qy) hold any alpha? ``words``: the alpha read 8 voxels at a time (a uint64
    view) where the rows allow it."""
    for j in range(words.shape[3]):
        if words[c, qx, qy, j] != 0:
            return True
    return False


@pjit
def occupied_bounds_kernel(alpha, words, origins, res, rows_out):
    """rows_out[c, qx] = offsets from the cascade's box origin (y lo, y hi, z lo, z hi) of the voxels with
    alpha in storage slab x = qx (lo > hi: none). Every read runs along z, the contiguous axis: y lo / hi
    from the first occupied row up / down, the z offsets from each occupied row's ends inwards, stopping
    once they span the whole box (the ground: every row full)."""
    rx, ry, rz = res[0], res[1], res[2]
    for k in prange(alpha.shape[0] * rx):
        c, qx = k // rx, k % rx
        shift_y, shift_z = wrap(origins[c, 1], ry), wrap(origins[c, 2], rz)
        rows_out[c, qx, 0], rows_out[c, qx, 1], rows_out[c, qx, 2], rows_out[c, qx, 3] = ry, -1, rz, -1
        y_lo = 0
        while y_lo < ry and not _row_occupied(words, c, qx, wrap(shift_y + y_lo, ry)):
            y_lo += 1
        if y_lo == ry:
            continue
        y_hi = ry - 1
        while not _row_occupied(words, c, qx, wrap(shift_y + y_hi, ry)):
            y_hi -= 1
        z_lo, z_hi = rz, -1
        for ky in range(y_lo, y_hi + 1):
            if z_lo == 0 and z_hi == rz - 1:
                break
            qy = wrap(shift_y + ky, ry)
            if not _row_occupied(words, c, qx, qy):
                continue
            for kz in range(z_lo):  # a smaller lo: from the box's first z cell on
                if alpha[c, qx, qy, wrap(shift_z + kz, rz)] != 0:
                    z_lo = kz
                    break
            for kz in range(rz - 1, z_hi, -1):  # a larger hi: from the box's last z cell back
                if alpha[c, qx, qy, wrap(shift_z + kz, rz)] != 0:
                    z_hi = kz
                    break
        rows_out[c, qx, 0], rows_out[c, qx, 1], rows_out[c, qx, 2], rows_out[c, qx, 3] = y_lo, y_hi, z_lo, z_hi


def occupied_bounds(alpha, origins, res) -> np.ndarray:
    """(C, 6) int64 world-cell bounds (lo x, y, z, hi x, y, z; inclusive) of the voxels holding alpha in each
    cascade (lo > hi: none). The marcher leaves a cascade at once where a ray is past them for good, so
    they must be taken from the alpha the rays will read. One pass over the storage, ~0.3 ms for the three
    1 M-voxel cascades of medium (the per-cascade slab search it replaced: ~1.2 ms)."""
    a = np.ascontiguousarray(alpha)
    org = np.ascontiguousarray(origins, np.int64)
    r = np.ascontiguousarray(res, np.int64)
    words = a.view(np.uint64) if a.shape[3] % 8 == 0 else a
    rows = np.empty((a.shape[0], a.shape[1], 4), np.int64)
    occupied_bounds_kernel(a, words, org, r, rows)
    out = np.zeros((a.shape[0], 6), np.int64)
    rx = int(r[0])
    for c in range(a.shape[0]):
        kx = np.flatnonzero(rows[c, :, 1] >= 0)  # storage x slabs holding alpha
        if len(kx) == 0:
            out[c, :3], out[c, 3:] = org[c] + r, org[c] - 1  # empty cascade: lo > hi on every axis
            continue
        off_x = np.mod(kx - org[c, 0], rx)  # their offsets from the box origin along x
        occ = rows[c, kx]
        out[c, :3] = org[c] + (off_x.min(), occ[:, 0].min(), occ[:, 2].min())
        out[c, 3:] = org[c] + (off_x.max(), occ[:, 1].max(), occ[:, 3].max())
    return out


@pjit
def march_rays(ray_origins, dirs, t_max, radiance, alpha, occupied, origins, cell_sizes, res, sky_map,
               transmittance_cutoff, start_cascade, hop_cells, out):
    """Parallel driver: out[i] = (r, g, b, T_before_sky, t_hit) for ray i (unit directions)."""
    for i in prange(ray_origins.shape[0]):
        r, g, b, T, th = march_ray(ray_origins[i, 0], ray_origins[i, 1], ray_origins[i, 2], dirs[i, 0],
                                   dirs[i, 1], dirs[i, 2], t_max, radiance, alpha, occupied, origins, cell_sizes,
                                   res, sky_map, transmittance_cutoff, start_cascade, hop_cells)
        out[i, 0] = r
        out[i, 1] = g
        out[i, 2] = b
        out[i, 3] = T
        out[i, 4] = th


@pjit
def transmittance_rays(ray_origins, dirs, t_max, alpha, origins, cell_sizes, res, transmittance_cutoff,
                       start_cascade, out):
    for i in prange(ray_origins.shape[0]):
        out[i] = transmittance_ray(ray_origins[i, 0], ray_origins[i, 1], ray_origins[i, 2], dirs[i, 0],
                                   dirs[i, 1], dirs[i, 2], t_max, alpha, origins, cell_sizes, res,
                                   transmittance_cutoff, start_cascade)


def _check_rays(origins, dirs):
    o, d = check_points_directions(origins, dirs, ("origins", "dirs"))
    return o, np.ascontiguousarray(d / np.linalg.norm(d, axis=1)[:, None])


def _check_hop(hop_cells):
    h = float(hop_cells)
    if not h > 0:  # also rejects NaN
        raise ValueError(f"hop_cells must be > 0 (inf: no hop), got {hop_cells}")
    return h


def _check_t_max(t_max):
    t = float(t_max)
    if not t > 0:  # also rejects NaN
        raise ValueError(f"t_max must be > 0, got {t_max}")
    return t


def trace_rays(volume, origins, dirs, sky_map, t_max=None, start_cascade: int = 0,
               hop_cells: float = math.inf) -> np.ndarray:
    """March (N,3) rays (directions are normalised) through a VoxelVolume.
    Returns (N, 5) float64: r, g, b (radiance incl. sky), transmittance before the sky, t_hit.
    t_max defaults to config.max_distance; hop_cells: level of detail (module docstring; inf: none)."""
    o, d = _check_rays(origins, dirs)
    t = _check_t_max(volume.config.max_distance if t_max is None else t_max)
    sky = np.ascontiguousarray(np.asarray(sky_map, np.float32))
    if sky.ndim != 3 or sky.shape[2] != 3:
        raise ValueError(f"sky_map must be (h, w, 3), got {sky.shape}")
    radiance, alpha, org, cs, res = volume.kernel_args()
    out = np.zeros((len(o), 5), np.float64)
    if len(o):
        march_rays(o, d, t, radiance, alpha, occupied_bounds(alpha, org, res), org, cs, res, sky,
                   float(volume.config.transmittance_cutoff), int(start_cascade), _check_hop(hop_cells), out)
    return out


def trace_transmittance(volume, origins, dirs, t_max=math.inf, start_cascade: int = 0) -> np.ndarray:
    """Shadow rays through a VoxelVolume: (N,) transmittance (0 once below the cutoff)."""
    o, d = _check_rays(origins, dirs)
    t = _check_t_max(t_max)
    _, alpha, org, cs, res = volume.kernel_args()
    out = np.zeros(len(o), np.float64)
    if len(o):
        transmittance_rays(o, d, t, alpha, org, cs, res, float(volume.config.transmittance_cutoff),
                           int(start_cascade), out)
    return out
