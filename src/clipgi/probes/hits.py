"""Exact-hit mode (config.trace "triangles"; seed: "Using HW RT caps to improve quality": "Trace available
(collision or LOD) data to get correct hit position ... calculate incoming ray light using actual hit normal and
position").

Probe rays hit the scene's real triangles through Embree (clipgi.trace.embree.TriangleOccluder.intersect), so a
door ajar or a gap between blinds that the conservative voxels close stays open. What a hit returns:

    L = L_direct(v) + rho(v) / pi * E(x, n),      E(x, n) = sum_a n_a^2 E_face(a, sign n_a)(x)

- x: the hit point, n: the triangle's geometric normal turned toward the ray (the side the probe sees);
- v: the voxel holding the surface there (x moved a hair against n, where the voxelizer binned the face, or
  SURFACE_PUSH_CELLS deeper when that voxel is empty); L_direct(v) = R / alpha, the voxel's direct light
  (sun, punctual and area lights with their shadows, computed at fill and refined by the g-buffer feedback;
  none when v is a sheet whose radiance is its other face's, clipgi.packing.encode_albedo);
  rho(v) its albedo (clipgi.voxels.volume, config.bounce_at_hit);
- E: the ambient cube of the irradiance volume for the hit's own normal, each of its three faces read as the
  bounce reads one (clipgi.probes.bounce.face_irradiance: plane and cross tests keep probes across walls out), at
  the centre of the face of v that n_a points through -- where the voxel tracer reads it for a ray entering there.
  Read at x itself, inside v, the cross test's walks started in v (a floor's voxel) and met the solid voxels beside
  it along the surface: every probe was left out and E read 0 at most hits (zdm2, medium, 6 bounce passes at the
  teleport: E / E_ref 0.58 before, 0.89 after; the Cornell box 16.7 -> 8.7 %). A face across which the neighbour
  voxel is solid gives no bounce: no voxel ray could enter there (a floor voxel under a 10 cm wall standing in the
  same voxel column), and read from inside the wall's voxel the cross test walked out of a closed room (2.8 % of
  the sunlit exterior inside the 10 cm room at medium). Both rules hold in the finest voxel cascade only
  (HIDDEN_HIT_CASCADES). The trilinear point and the face's plane (not the cross test) move to the hit's depth
  behind that face, in DEPTH_LEVELS steps of the voxel (bounce.face_irradiance_depth): off the voxel grid a
  wall's conservative voxels reach up to a voxel in front of it, and E read on the voxel face was E that far into
  the room (the moved window rooms of docs/interiors-log.md, session 13). Each face and depth level is read once
  per batch and thread (the bounce cache, keyed (k * 6 + face) * DEPTH_LEVELS + level) and only the rays of
  config.bounce_ray_stride carry the bounce: reading three faces on every hit, uncached, took 64 % of a medium
  village frame.
- the ray origin: a probe nudged out of solid voxels starts its rays back toward its centre, just in front of the
  real surface (exact_origins, config.probe_exact_origins), so its light is measured where the trilinear filter
  weights it; such an origin may lie inside the wall's voxels, so the hidden-hit walk never goes back past it.

A hit whose voxel is empty (inside a window volume, or a triangle the voxels miss) returns no light. Partial
coverage (alpha-masked foliage, fences) is not seen by Embree's opaque hits: the voxel tracer remains the
default.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit
from ..clipmap import wrap
from ..packing import albedo_sheet_face, along_face, decode_albedo, decode_rgb9e5, get_sheet_dark
from .addressing import voxel_cascade_at
from .bounce import BOUNCE_CACHE_MIX, face_centre, face_irradiance_depth
from .sampling import SOLID_ALPHA8

SURFACE_HAIR_CELLS = 1e-3  # the voxel of a surface: the hit moved this far (voxels) against its normal
SURFACE_PUSH_CELLS = 0.5  # ... or this far, when that voxel is empty (a face just in front of its voxel)
INV_PI = 1.0 / math.pi
# the hidden-hit rule and the bounce faces' solid-neighbour test (hit_surface, hit_bounce) apply in this many of the
# finest voxel cascades. Coarser voxels are fatter than the walls they hold (conservative), so a solid neighbour
# there is no sign that the hit is hidden: applied in every cascade the rules took zdm2's light (medium, 6 bounce
# passes at the teleport, the table's points) to E / E_ref 0.734 (27.6 % error); in the finest only 0.846
# (17.5 %), in the two finest 0.754. The closed rooms the rules keep dark are near the camera, in the finest.
HIDDEN_HIT_CASCADES = 1
DEPTH_LEVELS = 8  # hit_bounce reads E at the real surface's depth inside its voxel, in this many steps
EXACT_ORIGIN_GAP = 0.005  # m: exact_origins stops a probe's rays' origin this far in front of a real surface
HIDDEN_WALK_CELLS = 3  # the longest walk back along a hidden hit's ray over solid voxels (hit_surface)


@jit
def _voxel_of_surface(x, y, z, nx, ny, nz, start, alpha, v_origins, v_cell_sizes, v_res):
    """(cascade, flat storage index, world cell x, y, z) of the voxel holding the surface at x with normal n;
    cascade and index -1 if none."""
    for push in (SURFACE_HAIR_CELLS, SURFACE_PUSH_CELLS):
        vc = voxel_cascade_at(x, y, z, start, v_origins, v_cell_sizes, v_res)
        if vc < 0:
            return -1, -1, 0, 0, 0
        h = v_cell_sizes[vc] * push
        px, py, pz = x - nx * h, y - ny * h, z - nz * h
        vc = voxel_cascade_at(px, py, pz, vc, v_origins, v_cell_sizes, v_res)  # the pushed point's, at a border
        if vc < 0:
            return -1, -1, 0, 0, 0
        hv = v_cell_sizes[vc]
        wx, wy, wz = math.floor(px / hv), math.floor(py / hv), math.floor(pz / hv)
        qx, qy, qz = wrap(wx, v_res[0]), wrap(wy, v_res[1]), wrap(wz, v_res[2])
        if alpha[vc, qx, qy, qz] != 0:
            return vc, ((vc * v_res[0] + qx) * v_res[1] + qy) * v_res[2] + qz, wx, wy, wz
    return -1, -1, 0, 0, 0


@jit
def _solid(ux, uy, uz, vc, alpha, v_origins, v_res):
    """Is world voxel u of cascade vc inside its box and solid (alpha >= SOLID_ALPHA8)?"""
    return (0 <= ux - v_origins[vc, 0] < v_res[0] and 0 <= uy - v_origins[vc, 1] < v_res[1]
            and 0 <= uz - v_origins[vc, 2] < v_res[2]
            and alpha[vc, wrap(ux, v_res[0]), wrap(uy, v_res[1]), wrap(uz, v_res[2])] >= SOLID_ALPHA8)


@jit
def _walk_back(x, y, z, bx, by, bz, wx, wy, wz, vc, alpha, v_origins, v_cell_sizes, v_res, t_limit):
    """(found, world cell) of the first solid voxel of cascade vc that a ray arriving at x (inside solid world
    voxel w) entered from an empty one: an Amanatides-Woo walk from x along b (the reversed ray) while the voxels
    stay solid, at most HIDDEN_WALK_CELLS steps, and never past the ray's origin, ``t_limit`` back along b: a ray
    that started in solid voxels (exact_origins puts a probe's origin in front of the real surface, inside the
    wall's fatter voxels) is lit from the voxel it started in, where a voxel ray would have stopped."""
    h = v_cell_sizes[vc]
    sx = 1 if bx > 0.0 else -1
    sy = 1 if by > 0.0 else -1
    sz = 1 if bz > 0.0 else -1
    # t_a: the distance along b to the next cell face on axis a; dt_a: between faces (as clipgi.trace.voxel_march steps)
    tx = ((wx + (sx > 0)) * h - x) / bx if bx != 0.0 else math.inf
    ty = ((wy + (sy > 0)) * h - y) / by if by != 0.0 else math.inf
    tz = ((wz + (sz > 0)) * h - z) / bz if bz != 0.0 else math.inf
    dtx = h / abs(bx) if bx != 0.0 else math.inf
    dty = h / abs(by) if by != 0.0 else math.inf
    dtz = h / abs(bz) if bz != 0.0 else math.inf
    for _ in range(HIDDEN_WALK_CELLS):
        if min(tx, ty, tz) >= t_limit:  # the origin lies in this voxel
            return True, wx, wy, wz
        ux, uy, uz = wx, wy, wz
        if tx <= ty and tx <= tz:
            ux += sx
            tx += dtx
        elif ty <= tz:
            uy += sy
            ty += dty
        else:
            uz += sz
            tz += dtz
        if not _solid(ux, uy, uz, vc, alpha, v_origins, v_res):
            return True, wx, wy, wz
        wx, wy, wz = ux, uy, uz
    return False, wx, wy, wz


@jit
def hit_surface(x, y, z, dx, dy, dz, gx, gy, gz, start, radiance, alpha, albedo, v_origins, v_cell_sizes, v_res,
                sheet_dark, t_hit):
    """The surface hit at x by a ray along d, for the triangle's geometric normal g (either side, any length):
    (vc, k, wx, wy, wz, nx, ny, nz, lr, lg, lb) -- its voxel v (cascade vc, flat storage index k, world cell w;
    vc -1: none, nothing is returned), the unit normal n turned toward the ray, and L_direct(v) (module docstring).
    t_hit: the hit's distance from the ray's origin (math.inf: not known), which the hidden-hit walk back never
    goes past (_walk_back)."""
    ln = math.sqrt(gx * gx + gy * gy + gz * gz)
    if ln <= 0.0:
        return -1, -1, 0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    nx, ny, nz = gx / ln, gy / ln, gz / ln
    if nx * dx + ny * dy + nz * dz > 0.0:  # the side the ray came from
        nx, ny, nz = -nx, -ny, -nz
    vc, k, wx, wy, wz = _voxel_of_surface(x, y, z, nx, ny, nz, start, alpha, v_origins, v_cell_sizes, v_res)
    if vc < 0:
        return -1, -1, 0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    # hidden in the voxels: the voxel u across v's face along the normal's largest axis is solid (the strip of a
    # room's floor inside the voxel column of a 10 cm wall: v then also holds the wall's foot and the sunlit ground
    # outside, and its light is theirs). The hit is then lit from the voxel a voxel ray would have stopped in: the
    # walk back along the ray from v over solid voxels (at most HIDDEN_WALK_CELLS) ends in the first one the ray
    # entered from an empty voxel -- v itself when the ray came in through an open face of v (a floor beside a
    # thick wall, seen from the room), u or the floor beside v when v's open faces all look outside. None when
    # the walk stays in solid voxels
    if vc < HIDDEN_HIT_CASCADES:
        ax = 0 if abs(nx) >= abs(ny) and abs(nx) >= abs(nz) else (1 if abs(ny) >= abs(nz) else 2)
        na = nx if ax == 0 else (ny if ax == 1 else nz)
        step = 1 if na >= 0.0 else -1
        if _solid(wx + (step if ax == 0 else 0), wy + (step if ax == 1 else 0), wz + (step if ax == 2 else 0), vc,
                  alpha, v_origins, v_res):
            ok, wx, wy, wz = _walk_back(x, y, z, -dx, -dy, -dz, wx, wy, wz, vc, alpha, v_origins, v_cell_sizes,
                                        v_res, t_hit)
            if not ok:
                return -1, -1, 0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
            k = ((vc * v_res[0] + wrap(wx, v_res[0])) * v_res[1] + wrap(wy, v_res[1])) * v_res[2] + wrap(wz, v_res[2])
    a = alpha.flat[k] * (1.0 / 255.0)
    lr, lg, lb = decode_rgb9e5(radiance.flat[k])
    lr, lg, lb = lr / a, lg / a, lb / a
    sheet = albedo_sheet_face(albedo.flat[k])
    if sheet >= 0 and along_face(sheet, nx, ny, nz) <= 0.0:  # a sheet's radiance is its other face's: this
        v = get_sheet_dark(sheet_dark, k)  # face's is in the darker-face table (none when its slot was taken)
        if v < 0:
            lr = lg = lb = 0.0
        else:
            lr, lg, lb = decode_rgb9e5(v)
            lr, lg, lb = lr / a, lg / a, lb / a
    return vc, k, wx, wy, wz, nx, ny, nz, lr, lg, lb


@jit
def hit_bounce(vc, k, wx, wy, wz, nx, ny, nz, faces, weight, nudge, p_origins, p_cell_sizes, p_res, albedo,
               alpha, v_origins, v_cell_sizes, v_res, sky_cube, normal_bias, nudge_min, nudge_dirs, cache_keys,
               cache_values, tid, hx, hy, hz):
    """rho(v) / pi x sum_a n_a^2 E_face(a, sign n_a), each face read on v's face that n_a points through at the
    depth of the hit h behind it (DEPTH_LEVELS steps; the first level on the face's centre itself), none across
    which the neighbour voxel is solid (module docstring); each remembered in thread ``tid``'s row of the bounce
    cache under the key (k * 6 + face) * DEPTH_LEVELS + level."""
    hv = v_cell_sizes[vc]
    er = eg = eb = 0.0
    for axis in range(3):
        na = nx if axis == 0 else (ny if axis == 1 else nz)
        w = na * na
        if w < 1e-6:
            continue
        face = 2 * axis + (0 if na >= 0.0 else 1)
        # the voxel across that face: solid (a wall standing on the floor voxel hit, in the same voxel column)
        # means no ray of the voxel tracer could enter there, and a read from inside it would let the cross test
        # walk out of the room (a closed 10 cm room at medium: 2.8 % of the exterior): no bounce from this face
        step = 1 if na >= 0.0 else -1
        if vc < HIDDEN_HIT_CASCADES and _solid(wx + (step if axis == 0 else 0), wy + (step if axis == 1 else 0),
                                               wz + (step if axis == 2 else 0), vc, alpha, v_origins, v_res):
            continue
        # the real surface's depth behind that face, in DEPTH_LEVELS steps of the voxel (part of the key)
        cx, cy, cz = face_centre(wx, wy, wz, face, hv)
        behind = ((cx - hx) if axis == 0 else ((cy - hy) if axis == 1 else (cz - hz))) * step
        level = min(max(int(behind / hv * DEPTH_LEVELS), 0), DEPTH_LEVELS - 1)
        key = (k * 6 + face) * DEPTH_LEVELS + level
        slot = (key * BOUNCE_CACHE_MIX) & (cache_keys.shape[1] - 1)
        if cache_keys[tid, slot] == key:
            fr, fg, fb = cache_values[tid, slot, 0], cache_values[tid, slot, 1], cache_values[tid, slot, 2]
        else:
            depth = (level + 0.5) / DEPTH_LEVELS * hv if level > 0 else 0.0
            fr, fg, fb = face_irradiance_depth(cx, cy, cz, depth, face, faces, weight, nudge, p_origins, p_cell_sizes,
                                               p_res, sky_cube, normal_bias, alpha, v_origins, v_cell_sizes, v_res,
                                               nudge_min, nudge_dirs)
            cache_keys[tid, slot] = key
            cache_values[tid, slot, 0], cache_values[tid, slot, 1], cache_values[tid, slot, 2] = fr, fg, fb
        er += w * fr
        eg += w * fg
        eb += w * fb
    rr, rg, rb = decode_albedo(albedo.flat[k])
    return rr * INV_PI * er, rg * INV_PI * eg, rb * INV_PI * eb


@jit
def hit_radiance(x, y, z, dx, dy, dz, gx, gy, gz, start, faces, weight, nudge, p_origins, p_cell_sizes, p_res,
                 radiance, alpha, albedo, v_origins, v_cell_sizes, v_res, sky_cube, normal_bias, nudge_min,
                 nudge_dirs, sheet_dark):
    """Radiance (RGB) leaving the surface hit at x toward a ray along d, for the triangle's geometric normal g
    (either side, any length): L_direct(v) + the bounce (module docstring), with a one-entry cache of its own."""
    vc, k, wx, wy, wz, nx, ny, nz, lr, lg, lb = hit_surface(x, y, z, dx, dy, dz, gx, gy, gz, start, radiance, alpha,
                                                            albedo, v_origins, v_cell_sizes, v_res, sheet_dark,
                                                            math.inf)
    if vc < 0:
        return 0.0, 0.0, 0.0
    br, bg, bb = hit_bounce(vc, k, wx, wy, wz, nx, ny, nz, faces, weight, nudge, p_origins, p_cell_sizes, p_res,
                            albedo, alpha, v_origins, v_cell_sizes, v_res, sky_cube, normal_bias, nudge_min,
                            nudge_dirs, np.full((1, 1), -1, np.int64), np.zeros((1, 1, 3)), 0, x, y, z)
    return lr + br, lg + bg, lb + bb


def exact_origins(triangles, origins, centres, codes, live, gap: float = EXACT_ORIGIN_GAP) -> int:
    """Exact-hit mode: move each nudged probe's ray origin (codes != 0, ``live``) from its voxel nudge point back
    toward its centre, as far as the real triangles allow -- to ``gap`` m in front of the first triangle a ray
    from the nudge point to the centre hits, or to the centre itself when none does. In place on ``origins``
    ((N, 3) world); returns how many moved.

    Why: the trilinear filter weights a probe as if its light were measured at its centre. The conservative
    voxels of a wall off the voxel grid are up to a voxel thicker than the wall, on each side, so the voxel
    nudge puts a probe whose centre lies in the wall up to a voxel in front of the real surface (a 15 cm wall
    moved 0.41 m off the 25 cm grid: 18.5 cm, against 4 cm on the grid), where it sees more of the room than
    the wall does; every read near the wall then comes out too bright (the moved window room: probes 1.05x
    Mitsuba, the bounce's reads at its walls 1.17x, against 0.98x and 1.05x on the grid). The segment back to
    the centre crosses no triangle, so the origin stays on the nudge point's side of every real surface: the
    sampler's and the bounce's visibility tests keep using the nudge point (the code), only the rays move."""
    idx = np.flatnonzero((codes != 0) & live)
    if not len(idx):
        return 0
    o = origins[idx]
    d = centres[idx] - o
    dist = np.sqrt(np.einsum("ij,ij->i", d, d))
    keep = dist > gap
    idx, o, d, dist = idx[keep], o[keep], d[keep], dist[keep]
    if not len(idx):
        return 0
    u = d / dist[:, None]
    t, _ng = triangles.intersect(triangles.local(o), u.astype(np.float32), dist.astype(np.float32), local=True)
    # a triangle in between: just in front of it; none: the centre itself
    move = np.where(np.isfinite(t), np.maximum(t.astype(np.float64) - gap, 0.0), dist)
    origins[idx] = o + u * move[:, None]
    return int(np.count_nonzero(move > 0.0))
