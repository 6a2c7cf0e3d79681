"""The bounce at a probe ray's hit (config.bounce_at_hit; issue 14: bounces that do not depend on the view).

A probe ray that hits returns what leaves the surface there now -- the voxels' direct light (clipgi.voxels.volume:
direct + emission, premultiplied), composited as before, plus

    L_bounce = A / pi * E(x_f, n_f),        A = sum_i T_i alpha_i albedo_i

with A the albedo the walk composited (clipgi.trace.voxel_march.march_ray_bounce) and E the irradiance volume's
CURRENT value at the bounce point x_f, on the face of the hit voxel the ray entered through, for that face's
outward normal n_f (an axis: one of the six ambient-cube faces, so one face read per probe). That is the
recurrence of DDGI (Majercik et al. 2019): each trace of a probe adds one more bounce to what its neighbours
hold, so light keeps flowing wherever probes are traced, in view or not -- the g-buffer feedback no longer has
to carry the bounces, only the direct light and the thin-wall repairs of what the camera sees.

E at the hit: the finest probe cascade that holds x_f with its trilinear cell (one cell margin), trilinear over
the 8 probes around x_f + n_f normal_bias h (the sampler's normal bias), leaving out empty and buried probes and
every probe whose centre lies behind the face's plane, (p - x_f) . n_f < 0. The face is the first one the ray met
on its side of the surface, so those probes lie inside or beyond the wall it belongs to: a probe across a wall
thinner than a probe cell never lights the near side (no leak, the test that keeps closed rooms dark). The
layer of probes past x_f + n_f normal_bias h always lies in front of the plane, so some probe is left unless all
in front are empty or buried; then the point gets no bounce (0), never the next coarser cascade's: its probes
are traced through coarser voxels, where a thin wall is a voxel of little coverage, and inside a closed room
(10 cm walls, full sun) falling back to them took the interior from 0 to 13 % of the exterior irradiance
(tests/test_gi.py, the teleport's first pass reads them before the fine probes are traced) -- nor the open
sky: a closed room's walls must not glow with sky light before their probes are traced. Outside every probe cascade (beyond their boxes; probe rays stop at config.max_distance,
well inside them) the open-sky ambient cube is used.

The plane test only knows the wall that was hit. Near an edge or corner of a closed room the trilinear cell
also reaches across the OTHER wall (a bounce point on a wall 30 cm under a 10 cm ceiling blends probes above
the ceiling: 1.2 % of the sunlit exterior inside the closed test room, tests/test_gi.py). So a cross test
follows: from the centre of the voxel in front of the face, along each axis, toward each of the two probe
layers of the trilinear cell, the voxels between it and the layer's are read (a few per axis: a probe cell is ~2 voxels),
and a probe with a solid voxel (alpha >= SOLID_ALPHA8) in the way on any axis is left out. A probe whose centre
lies in a wall (nudged, clipgi.probes.nudge) is tested, plane and cross, toward where its rays start instead:
its centre's voxel is solid, and its rays may start on either side (counting it as hidden darkened the Cornell
box's corners, mean error 9.9 -> 10.0 %; counting it as seen let a probe nudged out of a closed room's 15 cm
wall light the room at low, 1.4 % of the exterior). Six short walks
per bounce instead of eight voxel segments, one per probe (the sampler's VIS_VOXELS), each of which would cost
about as much as the ray itself. No border blend between cascades either.

Per voxel face, not per ray: E is read at the centre of the voxel face a ray entered, so every ray of a batch
that enters the same face gets the same value, and each thread remembers the faces it read (a direct-mapped
cache of BOUNCE_CACHE_SIZE entries per thread, fresh each batch; the value does not depend on which thread
reads it, so the result does not either). Village medium, 600 probes x 1,024 rays: reading E at every hit point
took the trace from 52 to 121 ms; per face with the cache (4,096 entries a thread: 87-96 ms; 32,768: 80 ms, against
no bounce 43-53 ms in the same runs; the march itself, albedo composited, costs nothing measurable: 43 ms).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit
from ..clipmap import finest_cascade, wrap
from ..packing import decode_rgb9e5
from .addressing import voxel_cascade_at
from .nudge import nudged_position
from .sampling import SOLID_ALPHA8, trilinear_corner
from .volume import WEIGHT_BURIED, WEIGHT_EMPTY

BOUNCE_MARGIN_CELLS = 1.0  # a cascade holds a bounce point when its trilinear cell lies inside the box
# E is read once per voxel face a batch's rays hit (at the face's centre) and remembered per thread: a direct-mapped
# cache of this many entries (a power of two), keyed by the voxel's storage index and the face
BOUNCE_CACHE_SIZE = 32768
BOUNCE_CACHE_MIX = 0x9E3779B1  # Fibonacci hashing of the key into a slot
FACE_POINT_BACK_CELLS = 1e-3  # the voxel entered: the face point moved this far (voxels) behind the face


@jit
def _axis_blocked(sx, sy, sz, axis, target, vc, alpha, v_origins, v_cell_sizes, v_res):
    """Is a solid voxel (alpha >= SOLID_ALPHA8) of voxel cascade vc in the way from point s to coordinate
    ``target`` along ``axis``? The voxels walked are those after s's own, up to and including target's; a walk
    that leaves the cascade's box finds nothing more."""
    h = v_cell_sizes[vc]
    wx, wy, wz = math.floor(sx / h), math.floor(sy / h), math.floor(sz / h)
    w0 = wx if axis == 0 else (wy if axis == 1 else wz)
    w1 = math.floor(target / h)
    step = 1 if w1 > w0 else -1
    w = w0
    while w != w1:
        w += step
        if axis == 0:
            wx = w
        elif axis == 1:
            wy = w
        else:
            wz = w
        if not (0 <= wx - v_origins[vc, 0] < v_res[0] and 0 <= wy - v_origins[vc, 1] < v_res[1]
                and 0 <= wz - v_origins[vc, 2] < v_res[2]):
            return False
        if alpha[vc, wrap(wx, v_res[0]), wrap(wy, v_res[1]), wrap(wz, v_res[2])] >= SOLID_ALPHA8:
            return True
    return False


@jit
def face_irradiance(x, y, z, face, faces, weight, nudge, origins, cell_sizes, res, sky_cube, normal_bias, alpha,
                    v_origins, v_cell_sizes, v_res, nudge_min, nudge_dirs):
    """Irradiance (RGB, W/m^2) of ambient-cube face ``face`` (0..5: +x, -x, +y, -y, +z, -z) at world point
    (x, y, z) on a voxel face with that outward normal, from the irradiance volume as it is now, weighting
    probes by the plane and cross tests of the module docstring (alpha, v_*: the voxel scene). Returns
    (r, g, b)."""
    return face_irradiance_depth(x, y, z, 0.0, face, faces, weight, nudge, origins, cell_sizes, res, sky_cube,
                                 normal_bias, alpha, v_origins, v_cell_sizes, v_res, nudge_min, nudge_dirs)


@jit
def face_irradiance_depth(fx0, fy0, fz0, depth, face, faces, weight, nudge, origins, cell_sizes, res, sky_cube,
                          normal_bias, alpha, v_origins, v_cell_sizes, v_res, nudge_min, nudge_dirs):
    """face_irradiance of a surface ``depth`` m behind the voxel face centred at f0 (inside its voxel, where an
    exact hit found the real surface, clipgi.probes.hits): the trilinear point and the face's plane move there,
    the cross test still starts in the voxel in front of the face."""
    axis = face >> 1
    sign = 1.0 if (face & 1) == 0 else -1.0
    n_vc = v_origins.shape[0]
    x, y, z = fx0, fy0, fz0
    if axis == 0:
        x -= sign * depth
    elif axis == 1:
        y -= sign * depth
    else:
        z -= sign * depth
    # the cross test's start: the centre of the voxel in front of the face, along its normal
    vc = finest_cascade(fx0, fy0, fz0, v_origins, v_cell_sizes, v_res, 0.0)
    qx, qy, qz = fx0, fy0, fz0
    if vc >= 0:
        off = sign * 0.5 * v_cell_sizes[vc]
        if axis == 0:
            qx += off
        elif axis == 1:
            qy += off
        else:
            qz += off
        vc = finest_cascade(qx, qy, qz, v_origins, v_cell_sizes, v_res, 0.0)
    for c in range(origins.shape[0]):
        h = cell_sizes[c]
        # the biased sample point, in cell-centre coordinates of cascade c
        gx = x / h - origins[c, 0] - 0.5
        gy = y / h - origins[c, 1] - 0.5
        gz = z / h - origins[c, 2] - 0.5
        if axis == 0:
            gx += sign * normal_bias
        elif axis == 1:
            gy += sign * normal_bias
        else:
            gz += sign * normal_bias
        if not (BOUNCE_MARGIN_CELLS - 1.0 <= gx < res[0] - BOUNCE_MARGIN_CELLS
                and BOUNCE_MARGIN_CELLS - 1.0 <= gy < res[1] - BOUNCE_MARGIN_CELLS
                and BOUNCE_MARGIN_CELLS - 1.0 <= gz < res[2] - BOUNCE_MARGIN_CELLS):
            continue
        gx = min(max(gx, 0.0), res[0] - 1.0)
        gy = min(max(gy, 0.0), res[1] - 1.0)
        gz = min(max(gz, 0.0), res[2] - 1.0)
        ix, iy, iz = min(int(gx), res[0] - 2), min(int(gy), res[1] - 2), min(int(gz), res[2] - 2)
        fx, fy, fz = gx - ix, gy - iy, gz - iz
        # the face's plane in the same coordinates: a probe centre at cell-centre coordinate k lies at (k + 0.5) h
        plane = (x if axis == 0 else (y if axis == 1 else z)) / h - origins[c, axis] - 0.5
        # cross test: per axis and probe layer (0: lower, 1: upper), a solid voxel in the way from q along it
        blocked = 0  # bit 2 * axis + layer
        if vc >= 0:
            for a in range(3):
                i0 = ix if a == 0 else (iy if a == 1 else iz)
                for layer in range(2):
                    if a == axis and ((i0 + layer) - plane) * sign < 0.0:
                        continue  # behind the face: left out anyway
                    target = (origins[c, a] + i0 + layer + 0.5) * h
                    if _axis_blocked(qx, qy, qz, a, target, vc, alpha, v_origins, v_cell_sizes, v_res):
                        blocked |= 1 << (2 * a + layer)
        r = g = b = 0.0
        wsum = 0.0
        for corner in range(8):
            dx, dy, dz, w, sx, sy, sz = trilinear_corner(corner, fx, fy, fz, ix, iy, iz, c, origins, res)
            if w <= 0.0:
                continue
            w8 = weight[c, sx, sy, sz]
            if w8 == WEIGHT_EMPTY or w8 == WEIGHT_BURIED:
                continue
            code = nudge[c, sx, sy, sz]
            if code == 0 or vc < 0:  # rays start at the centre: the layer tests
                k = (ix + dx) if axis == 0 else ((iy + dy) if axis == 1 else (iz + dz))
                if (k - plane) * sign < 0.0:  # behind the face: inside or beyond the surface hit
                    continue
                if blocked & ((1 << dx) | (1 << (2 + dy)) | (1 << (4 + dz))):  # a wall in the way on some axis
                    continue
            else:  # nudged out of a wall: the same tests toward where its rays start, on whichever side
                ox, oy, oz = nudged_position((origins[c, 0] + ix + dx + 0.5) * h, (origins[c, 1] + iy + dy + 0.5) * h,
                                             (origins[c, 2] + iz + dz + 0.5) * h, code, min(c, n_vc - 1), v_origins,
                                             v_cell_sizes, v_res, nudge_min, nudge_dirs)
                o_axis = ox if axis == 0 else (oy if axis == 1 else oz)
                if (o_axis - (x if axis == 0 else (y if axis == 1 else z))) * sign < 0.0:
                    continue
                if (_axis_blocked(qx, qy, qz, 0, ox, vc, alpha, v_origins, v_cell_sizes, v_res)
                        or _axis_blocked(qx, qy, qz, 1, oy, vc, alpha, v_origins, v_cell_sizes, v_res)
                        or _axis_blocked(qx, qy, qz, 2, oz, vc, alpha, v_origins, v_cell_sizes, v_res)):
                    continue
            fr, fg, fb = decode_rgb9e5(faces[c, sx, sy, sz, face])
            r += w * fr
            g += w * fg
            b += w * fb
            wsum += w
        if wsum > 0.0:
            return r / wsum, g / wsum, b / wsum
        return 0.0, 0.0, 0.0  # never a coarser cascade: its probes may lie across a wall (module docstring)
    return sky_cube[face, 0], sky_cube[face, 1], sky_cube[face, 2]


@jit
def bounce_face(ox, oy, oz, dx, dy, dz, t_face, face, start, v_origins, v_cell_sizes, v_res):
    """The voxel face a probe ray's bounce is read on (clipgi.trace.voxel_march.march_ray_bounce outputs;
    ``start``: the ray's first voxel cascade): (key, cx, cy, cz) with the face's centre c and its key
    ((((vc * nx + sx) * ny + sy) * nz + sz) * 6 + face) over the voxel's cascade and storage index; key -1 when
    the ray has no bounce face. The voxel is the one the ray entered: just behind the face point."""
    if face < 0:
        return -1, 0.0, 0.0, 0.0
    axis = face >> 1
    sign = 1.0 if (face & 1) == 0 else -1.0
    px, py, pz = ox + dx * t_face, oy + dy * t_face, oz + dz * t_face
    vc = voxel_cascade_at(px, py, pz, start, v_origins, v_cell_sizes, v_res)
    if vc < 0:
        return -1, 0.0, 0.0, 0.0
    h = v_cell_sizes[vc]
    back = FACE_POINT_BACK_CELLS * h * sign
    wx = math.floor((px - (back if axis == 0 else 0.0)) / h)
    wy = math.floor((py - (back if axis == 1 else 0.0)) / h)
    wz = math.floor((pz - (back if axis == 2 else 0.0)) / h)
    key = ((((vc * v_res[0] + wrap(wx, v_res[0])) * v_res[1] + wrap(wy, v_res[1])) * v_res[2] + wrap(wz, v_res[2]))
           * 6 + face)
    cx, cy, cz = face_centre(wx, wy, wz, face, h)
    return key, cx, cy, cz


@jit
def face_centre(wx, wy, wz, face, h):
    """World centre of face ``face`` (0..5: +x, -x, +y, -y, +z, -z) of world voxel (wx, wy, wz), cell size h."""
    axis = face >> 1
    sign = 1.0 if (face & 1) == 0 else -1.0
    cx, cy, cz = (wx + 0.5) * h, (wy + 0.5) * h, (wz + 0.5) * h
    if axis == 0:
        cx += 0.5 * h * sign
    elif axis == 1:
        cy += 0.5 * h * sign
    else:
        cz += 0.5 * h * sign
    return cx, cy, cz


@jit
def bounce_key_face(key, v_origins, v_cell_sizes, v_res):
    """Inverse of bounce_face's key for the voxel cascades as they are now: (face, cx, cy, cz), the face and
    its world centre (the voxel's world cell w = origin + wrap(s - origin, res), clipgi.probes.addressing)."""
    face = key % 6
    rest = key // 6
    sz = rest % v_res[2]
    rest //= v_res[2]
    sy = rest % v_res[1]
    rest //= v_res[1]
    sx = rest % v_res[0]
    vc = rest // v_res[0]
    wx = v_origins[vc, 0] + wrap(sx - v_origins[vc, 0], v_res[0])
    wy = v_origins[vc, 1] + wrap(sy - v_origins[vc, 1], v_res[1])
    wz = v_origins[vc, 2] + wrap(sz - v_origins[vc, 2], v_res[2])
    cx, cy, cz = face_centre(wx, wy, wz, face, v_cell_sizes[vc])
    return face, cx, cy, cz


@jit
def bounce_radiance(ox, oy, oz, dx, dy, dz, ar, ag, ab, t_face, face, start, faces, weight, nudge, origins,
                    cell_sizes, res, sky_cube, normal_bias, alpha, v_origins, v_cell_sizes, v_res, nudge_min,
                    nudge_dirs, cache_keys, cache_values, tid):
    """A / pi x E at a probe ray's bounce point o + t_face d on ``face`` (clipgi.trace.voxel_march.march_ray_bounce
    outputs; ``start``: the ray's first voxel cascade); 0 when the ray has no bounce face. E is read at the
    centre of that voxel face (bounce_face) and remembered in thread ``tid``'s row of the cache (cache_keys
    (threads, K) int64, -1 empty; cache_values (threads, K, 3)): see the module docstring. Returns (r, g, b, key),
    key the face's (bounce_face; -1: no bounce), which clipgi.probes.gather records."""
    if not (ar > 0.0 or ag > 0.0 or ab > 0.0):
        return 0.0, 0.0, 0.0, -1
    key, cx, cy, cz = bounce_face(ox, oy, oz, dx, dy, dz, t_face, face, start, v_origins, v_cell_sizes, v_res)
    if key < 0:
        return 0.0, 0.0, 0.0, -1
    slot = (key * BOUNCE_CACHE_MIX) & (cache_keys.shape[1] - 1)
    if cache_keys[tid, slot] == key:
        er, eg, eb = cache_values[tid, slot, 0], cache_values[tid, slot, 1], cache_values[tid, slot, 2]
    else:
        er, eg, eb = face_irradiance(cx, cy, cz, face, faces, weight, nudge, origins, cell_sizes, res, sky_cube,
                                     normal_bias, alpha, v_origins, v_cell_sizes, v_res, nudge_min, nudge_dirs)
        cache_keys[tid, slot] = key
        cache_values[tid, slot, 0], cache_values[tid, slot, 1], cache_values[tid, slot, 2] = er, eg, eb
    s = 1.0 / math.pi
    return ar * s * er, ag * s * eg, ab * s * eb, key


def bounce_cache(threads: int):
    """Fresh (cache_keys, cache_values) for bounce_radiance: one row of BOUNCE_CACHE_SIZE per thread."""
    return np.full((threads, BOUNCE_CACHE_SIZE), -1, np.int64), np.zeros((threads, BOUNCE_CACHE_SIZE, 3))
