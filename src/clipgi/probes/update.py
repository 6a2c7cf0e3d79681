"""Tracing a batch of probes and blending the result into the irradiance volume (seed: "Irradiance map -
computation loop"; notes "Convergence weights").

Per probe (c, sx, sy, sz) at its cell centre p:

1. ray origin: p, nudged out of solid voxels (probes.nudge); no way out -> *buried*;
2. N rays along the fixed clustered directions d_i (trace.directions) marched through the voxel clipmap with
   ``march_ray_bounce`` (start cascade = the probe's cascade, t_max = config.max_distance; the leftover
   transmittance takes the sky, looked up once per direction of the set) giving radiance L_i -- plus, when the
   voxels keep albedo (config.bounce_at_hit), the bounce at the hit, A / pi x E(hit) (probes.bounce), read from
   the volume before any probe of the batch is blended (so the batch's result does not depend on its order or
   its threads); the six faces are
       E_f = sum_i W[i, f] L_i,   W[i, f] = k_f max(0, a_f . d_i),  k_f = pi / sum_i max(0, a_f . d_i)
   (the uniform-sphere estimator (4 pi / N) sum_i L_i max(0, a_f . d_i) with its quadrature normalised);
   a probe with >= probe_buried_fraction of its rays stopped within probe_buried_voxels voxels is buried too;
   sky control variate (config.probe_sky_control_variate): every probe of a call traces the same directions,
   so the sky's part of face f is the quadrature sum_i W[i, f] T_i S_i (T_i the ray's leftover transmittance,
   march_ray_bounce's T_before_sky, 0 when absorbed; exact hits: 1 for a miss, 0 for a hit; S_i the sky map
   along d_i). Its error on the open sky,
       R_f = E_sky,f - sum_i W[i, f] S_i        (E_sky: the sky's exact ambient cube, trace.sky.sky_arrays)
   is one number per face for the whole call; each probe adds it scaled by its sky visibility on that face,
   v_f = sum_i W[i, f] T_i / sum_i W[i, f]:
       E_f = sum_i W[i, f] L_i + v_f R_f   (clamped at 0)
   A probe that sees the whole sky gets E_sky exactly at any ray count, one that sees none gets nothing added,
   and R_f shrinks as the rays grow -- to the map's own discretisation error, not to 0: sky_along and E_sky do
   not come from quite the same representation. The map holds texel means of the sky, looked up nearest;
   E_sky integrates the sky 4 x 4 times finer (within 0.03 % of a 2048 x 1024 quadrature), and the map's own
   exact integral (trace.sky.map_sky_cube, the target when the caller gives no sky_cube) is +0.3 .. +0.6 %
   above it on the upward face of a 16-62 deg sun (the sky brightens toward the horizon, where the cosine is
   small: a texel's mean radiance times its cosine-weighted solid angle over-counts). So R_f carries the
   fixed directions' quadrature error plus that; a uniform sky has neither (R_f = 0 to float rounding).
   A partly occluded probe gets v_f R_f as if the error were spread evenly over the sky (an approximation: a
   probe whose wall hides the sun's side gets the sun-side share of R_f too; it shrinks with R_f). Without the
   correction 16 fixed directions (the teleport's first pass) integrate a low sun's peaked Hosek-Wilkie sky to
   -11 .. +8 % on the upward face and -58 .. +37 % on the side faces, 64 to -3 .. +3 % and -12 .. +5 %, and
   free-air probes kept that until re-traced;
3. blend with the stored value (notes):
       new = lerp(old, traced, probe_blend_min + probe_blend_extra / (1 + tag)),  tag = old weight 0..255,
   except that an EMPTY, COPIED or BURIED probe has no history and takes the traced value at once;
4. weight: with the *mean face difference relative to the probe's brightness*
       D = mean_{f, rgb} |traced - old|,   B = mean_{f, rgb} (traced + old) / 2,
       d = D / max(B, probe_brightness_floor)
   the new weight is w = clamp(1 + 1.51/255 - d, 3.2/255, 1), stored round(255 w) (253 instead of 254,
   which is WEIGHT_BURIED). A probe whose value stopped changing (d <= 1/255) reaches 255 = converged.
   A probe that took the traced value at once gets WEIGHT_VALID (no history to compare); ``fixed_weight``
   overrides the stored weight (new probes' first raycast: WEIGHT_FIRST_RAYCAST).
   A buried probe keeps its old faces and is marked WEIGHT_BURIED, which the sampler skips, so it never
   turns black and never darkens its neighbours.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .._jit import jit, pjit, prange
from ..packing import decode_rgb9e5, encode_rgb9e5
from ..trace.directions import probe_ray_set
from ..trace.sky import map_sky_cube, sky_radiance
from ..trace.voxel_march import march_ray_bounce, occupied_bounds
from .bounce import bounce_cache, bounce_radiance
from .hits import exact_origins, hit_bounce, hit_surface
from .addressing import check_probe_ids, probe_position, voxel_cascade_at, voxel_kernel_args
from .nudge import NUDGE_DIRECTIONS, alpha_threshold8, nudge_origin_code
from .volume import FACE_COUNT, WEIGHT_BURIED, WEIGHT_CONVERGED, WEIGHT_COPIED, WEIGHT_EMPTY, WEIGHT_VALID

WEIGHT_BOOST = 1.51 / 255.0  # notes: new weight = clamp(1 + 1.51/255 - d, 3.2/255, 1)
WEIGHT_FLOOR = 3.2 / 255.0
STATUS_BLENDED, STATUS_TAKEN, STATUS_BURIED = 0, 1, 2  # per-probe outcome reported by trace_probes
BOUNCE_STRIDE_MIN_RAYS = 256  # ray sets smaller than this add the bounce on every ray (bounce_weights)


@jit
def blend_probe(face_row, traced_row, tag, blend_min, blend_extra, brightness_floor):
    """Blend traced faces (6, 3) into the packed faces (6,) of one probe in place; return the new weight
    0..255 per the module docstring (the caller handles the buried state)."""
    if tag == WEIGHT_EMPTY or tag == WEIGHT_COPIED or tag == WEIGHT_BURIED:
        for f in range(FACE_COUNT):
            face_row[f] = encode_rgb9e5(traced_row[f, 0], traced_row[f, 1], traced_row[f, 2])
        return WEIGHT_VALID
    k = blend_min + blend_extra / (1.0 + tag)
    diff = 0.0
    bright = 0.0
    for f in range(FACE_COUNT):
        o0, o1, o2 = decode_rgb9e5(face_row[f])
        t0, t1, t2 = traced_row[f, 0], traced_row[f, 1], traced_row[f, 2]
        diff += abs(t0 - o0) + abs(t1 - o1) + abs(t2 - o2)
        bright += 0.5 * (t0 + o0 + t1 + o1 + t2 + o2)
        face_row[f] = encode_rgb9e5(o0 + k * (t0 - o0), o1 + k * (t1 - o1), o2 + k * (t2 - o2))
    n = 3.0 * FACE_COUNT
    d = (diff / n) / max(bright / n, brightness_floor)
    w = min(max(1.0 + WEIGHT_BOOST - d, WEIGHT_FLOOR), 1.0)
    stored = int(w * 255.0 + 0.5)
    if stored == WEIGHT_BURIED:
        stored = WEIGHT_BURIED - 1
    return stored


def bounce_weights(fweights, stride: int) -> np.ndarray:
    """The face weights of the rays that carry the bounce (config.bounce_ray_stride): every stride-th ray, its
    W[r, f] scaled per face by sum_r W[r, f] / sum_(bounce rays) W[r, f], so the bounce's estimate of each face
    has the same quadrature weight as the direct light's; -1 rows: rays without the bounce. Sets of fewer than
    BOUNCE_STRIDE_MIN_RAYS rays carry it on every ray: every probe traces the same directions, so the few rays of
    a small set that would carry it bias every probe alike (the open ground's E(down) read 6 % low with 16-ray
    teleport passes at stride 4)."""
    s = int(stride)
    if s < 1:
        raise ValueError(f"bounce_ray_stride must be >= 1, got {stride}")
    if len(fweights) < BOUNCE_STRIDE_MIN_RAYS:
        s = 1
    carry = np.arange(len(fweights)) % s == 0
    part = fweights[carry].sum(axis=0)
    out = np.full_like(fweights, -1.0)
    out[carry] = fweights[carry] * (fweights.sum(axis=0) / np.maximum(part, 1e-300))
    return np.ascontiguousarray(out)


@jit
def sky_along_kernel(dirs, sky_map, out):
    """out[r] = the sky's radiance along direction r."""
    for r in range(dirs.shape[0]):
        out[r, 0], out[r, 1], out[r, 2] = sky_radiance(dirs[r, 0], dirs[r, 1], dirs[r, 2], sky_map)


def sky_residual(fweights, sky_along, sky_cube) -> np.ndarray:
    """(6, 3) float64: the sky control variate's R_f / sum_i W[i, f] (module docstring) for the face weights
    (N, 6) of a ray set, the sky along its rays (N, 3) and the exact open-sky ambient cube (6, 3): what each
    ray's leftover transmittance T_i adds to face f with weight W[i, f]."""
    fw = np.asarray(fweights, np.float64)
    quad = fw.T @ np.asarray(sky_along, np.float64)  # (6, 3): sum_i W[i, f] S_i
    return (np.asarray(sky_cube, np.float64) - quad) / np.maximum(fw.sum(axis=0), 1e-300)[:, None]


@jit
def accumulate_sky_visibility(sky_vis, i, r, fweights, T):
    """sky_vis[i, f] += W[r, f] T: probe i's sky visibility per face (times sum_r W[r, f]) for the control
    variate, which trace_probes adds as sky_vis[i, f] x sky_residual[f]."""
    for f in range(FACE_COUNT):
        wf = fweights[r, f]
        if wf > 0.0:
            sky_vis[i, f] += wf * T


@jit
def probe_ray_origin(ids, i, p_origins, p_cell_sizes, p_res, alpha, v_origins, v_cell_sizes, v_res, nudge_alpha8,
                     nudge_min, nudge_max, nudge_dirs, buried_voxels):
    """Where probe ids[i]'s rays start: (ok, ox, oy, oz, nudge code, start voxel cascade, ``near``: a hit closer
    than this counts toward burying it); ok False: no free point near it (buried)."""
    c, sx, sy, sz = ids[i, 0], ids[i, 1], ids[i, 2], ids[i, 3]
    px, py, pz = probe_position(c, sx, sy, sz, p_origins, p_cell_sizes, p_res)
    start = min(c, v_origins.shape[0] - 1)
    ok, ox, oy, oz, code = nudge_origin_code(px, py, pz, start, alpha, v_origins, v_cell_sizes, v_res,
                                             nudge_alpha8, nudge_min, nudge_max, nudge_dirs)
    vc = voxel_cascade_at(ox, oy, oz, start, v_origins, v_cell_sizes, v_res)
    near = buried_voxels * v_cell_sizes[vc] if vc >= 0 else 0.0
    return ok, ox, oy, oz, code, start, near


@jit
def accumulate_ray(traced, i, r, fweights, lr, lg, lb):
    """traced[i, f] += W[r, f] L for the six faces (the module docstring's estimator)."""
    for f in range(FACE_COUNT):
        wf = fweights[r, f]
        if wf > 0.0:
            traced[i, f, 0] += wf * lr
            traced[i, f, 1] += wf * lg
            traced[i, f, 2] += wf * lb


@pjit
def trace_probes_kernel(ids, dirs, fweights, faces, weight, p_origins, p_cell_sizes, p_res, radiance, alpha,
                        occupied, v_origins, v_cell_sizes, v_res, sky, t_max, cutoff, hop_cells, nudge_alpha8,
                        nudge_min, nudge_max, nudge_dirs, buried_fraction, buried_voxels, albedo, with_bounce,
                        sky_cube, normal_bias, bweights, nudge, cache_keys, cache_values, traced, origins_out,
                        codes, status, sky_vis, rec_keys, rec_albedo, rec_bounce):
    """Trace every probe through the voxels (nothing is blended here: the bounce reads the faces of the
    irradiance volume as they were before the batch; blend_probes_kernel stores the results); sky_vis (N, 6):
    sum_r W[r, f] T_r per probe and face, for the sky control variate. When rec_keys has a row per probe (else
    (0, 0)), each ray's bounce face key (-1: none; probes.bounce.bounce_face) and composited albedo A go to
    rec_keys / rec_albedo, and the bounce part of each probe's faces to rec_bounce (clipgi.probes.gather iterates
    the bounce over them)."""
    n_rays = dirs.shape[0]
    record = rec_keys.shape[0] > 0
    for i in prange(ids.shape[0]):
        ok, ox, oy, oz, code, start, near = probe_ray_origin(ids, i, p_origins, p_cell_sizes, p_res, alpha,
                                                             v_origins, v_cell_sizes, v_res, nudge_alpha8,
                                                             nudge_min, nudge_max, nudge_dirs, buried_voxels)
        codes[i] = code
        origins_out[i, 0], origins_out[i, 1], origins_out[i, 2] = ox, oy, oz
        traced[i] = 0.0
        if record:
            rec_keys[i] = -1
            rec_bounce[i] = 0.0
        tid = numba.get_thread_id()  # the bounce cache's row
        buried = not ok
        if ok:
            blocked = 0
            for r in range(n_rays):
                dx, dy, dz = dirs[r, 0], dirs[r, 1], dirs[r, 2]
                lr, lg, lb, t_sky, t_hit, absorbed, ar, ag, ab, t_face, face = march_ray_bounce(
                    ox, oy, oz, dx, dy, dz, t_max, radiance, alpha, occupied, v_origins, v_cell_sizes, v_res,
                    sky[r, 0], sky[r, 1], sky[r, 2], cutoff, start, hop_cells, albedo, with_bounce)
                if with_bounce and face >= 0 and bweights[r, 0] >= 0.0:
                    br, bg, bb, key = bounce_radiance(ox, oy, oz, dx, dy, dz, ar, ag, ab, t_face, face, start,
                                                      faces, weight, nudge, p_origins, p_cell_sizes, p_res,
                                                      sky_cube, normal_bias, alpha, v_origins, v_cell_sizes,
                                                      v_res, nudge_min, nudge_dirs, cache_keys, cache_values, tid)
                    accumulate_ray(traced, i, r, bweights, br, bg, bb)
                    if record and key >= 0:
                        rec_keys[i, r] = key
                        rec_albedo[i, r, 0], rec_albedo[i, r, 1], rec_albedo[i, r, 2] = ar, ag, ab
                        accumulate_ray(rec_bounce, i, r, bweights, br, bg, bb)
                if t_hit <= near:
                    blocked += 1
                accumulate_ray(traced, i, r, fweights, lr, lg, lb)
                if not absorbed and t_sky > 0.0:
                    accumulate_sky_visibility(sky_vis, i, r, fweights, t_sky)
            buried = blocked >= buried_fraction * n_rays
        status[i] = STATUS_BURIED if buried else STATUS_BLENDED


@pjit
def probe_origins_kernel(ids, p_origins, p_cell_sizes, p_res, alpha, v_origins, v_cell_sizes, v_res, nudge_alpha8,
                         nudge_min, nudge_max, nudge_dirs, buried_voxels, origins_out, codes, near_out, status,
                         centres_out):
    """Exact-hit mode, before the rays: each probe's ray origin, nudge code, burial distance and centre."""
    for i in prange(ids.shape[0]):
        ok, ox, oy, oz, code, _s, near = probe_ray_origin(ids, i, p_origins, p_cell_sizes, p_res, alpha,
                                                          v_origins, v_cell_sizes, v_res, nudge_alpha8, nudge_min,
                                                          nudge_max, nudge_dirs, buried_voxels)
        origins_out[i, 0], origins_out[i, 1], origins_out[i, 2] = ox, oy, oz
        c, sx, sy, sz = ids[i, 0], ids[i, 1], ids[i, 2], ids[i, 3]
        centres_out[i, 0], centres_out[i, 1], centres_out[i, 2] = probe_position(c, sx, sy, sz, p_origins,
                                                                                 p_cell_sizes, p_res)
        codes[i] = code
        near_out[i] = near
        status[i] = STATUS_BLENDED if ok else STATUS_BURIED


@pjit
def shade_hits_kernel(ids, dirs, fweights, t_hit, ng, origins_in, near_in, faces, weight, nudge, p_origins,
                      p_cell_sizes, p_res, radiance, alpha, albedo, v_origins, v_cell_sizes, v_res, sky, sky_cube,
                      normal_bias, nudge_min, nudge_dirs, buried_fraction, bweights, cache_keys, cache_values,
                      traced, status, sky_vis, sheet_dark):
    """Exact-hit mode: every probe's rays, hit against the triangles (t_hit (N * R,) inf: none, ng their
    geometric normals), shaded as clipgi.probes.hits.hit_radiance says: the direct light on every ray, the bounce
    on the rays bweights carries (config.bounce_ray_stride, as the voxel tracer's) through the per-thread bounce
    cache; misses take the sky and count as T = 1 in sky_vis (as in trace_probes_kernel)."""
    n_rays = dirs.shape[0]
    for i in prange(ids.shape[0]):
        traced[i] = 0.0
        if status[i] == STATUS_BURIED:
            continue
        ox, oy, oz = origins_in[i, 0], origins_in[i, 1], origins_in[i, 2]
        start = min(ids[i, 0], v_origins.shape[0] - 1)
        tid = numba.get_thread_id()  # the bounce cache's row
        blocked = 0
        for r in range(n_rays):
            k = i * n_rays + r
            t = t_hit[k]
            if t == math.inf:
                accumulate_ray(traced, i, r, fweights, sky[r, 0], sky[r, 1], sky[r, 2])
                accumulate_sky_visibility(sky_vis, i, r, fweights, 1.0)
                continue
            if t <= near_in[i]:
                blocked += 1
            dx, dy, dz = dirs[r, 0], dirs[r, 1], dirs[r, 2]
            vc, kv, wx, wy, wz, nx, ny, nz, lr, lg, lb = hit_surface(
                ox + dx * t, oy + dy * t, oz + dz * t, dx, dy, dz, ng[k, 0], ng[k, 1], ng[k, 2], start, radiance,
                alpha, albedo, v_origins, v_cell_sizes, v_res, sheet_dark, t)
            if vc < 0:
                continue
            accumulate_ray(traced, i, r, fweights, lr, lg, lb)
            if bweights[r, 0] >= 0.0:
                br, bg, bb = hit_bounce(vc, kv, wx, wy, wz, nx, ny, nz, faces, weight, nudge, p_origins, p_cell_sizes,
                                        p_res, albedo, alpha, v_origins, v_cell_sizes, v_res, sky_cube, normal_bias,
                                        nudge_min, nudge_dirs, cache_keys, cache_values, tid, ox + dx * t,
                                        oy + dy * t, oz + dz * t)
                accumulate_ray(traced, i, r, bweights, br, bg, bb)
        if blocked >= buried_fraction * n_rays:
            status[i] = STATUS_BURIED


@pjit
def blend_probes_kernel(ids, codes, traced, status, faces, weight, nudge, blend_min, blend_extra, brightness_floor,
                        fixed_weight):
    """Store a traced batch: nudge codes, buried states, and the blend of the module docstring (each iteration
    owns its probe)."""
    for i in prange(ids.shape[0]):
        c, sx, sy, sz = ids[i, 0], ids[i, 1], ids[i, 2], ids[i, 3]
        nudge[c, sx, sy, sz] = codes[i]
        if status[i] == STATUS_BURIED:
            weight[c, sx, sy, sz] = WEIGHT_BURIED
            continue
        tag = int(weight[c, sx, sy, sz])
        w_new = blend_probe(faces[c, sx, sy, sz], traced[i], tag, blend_min, blend_extra, brightness_floor)
        status[i] = STATUS_TAKEN if (tag == WEIGHT_EMPTY or tag == WEIGHT_COPIED or tag == WEIGHT_BURIED) \
            else STATUS_BLENDED
        weight[c, sx, sy, sz] = w_new if fixed_weight < 0 else fixed_weight


def trace_probes(volume, voxels, ids, ray_count: int, sky_map, config=None, rotation=None,
                 fixed_weight: int | None = None, occupied=None, sky_cube=None, triangles=None,
                 record: bool = False) -> dict:
    """Trace probes ``ids`` ((N, 4) storage indices of IrradianceVolume ``volume``) with ``ray_count`` rays
    through ``voxels`` (VoxelVolume or its 5 arrays) and blend into ``volume`` in place.

    sky_map: the world-frame lat-long radiance map (clipgi.trace.sky.sky_arrays); rotation: optional 3x3
    rotation of the whole direction set (config.probe_ray_rotation); fixed_weight: store this weight state
    instead of the blend rule's (e.g. WEIGHT_FIRST_RAYCAST); occupied: the voxels' current
    clipgi.trace.voxel_march.occupied_bounds, when the caller has them (computed here otherwise); sky_cube:
    the open sky's ambient cube (6, 3), for bounce points outside every probe cascade (zeros if None) and the
    target of the sky control variate (module docstring; None: the map's own integral, map_sky_cube).
    When ``voxels`` is a VoxelVolume that keeps albedo (config.bounce_at_hit), each ray's hit adds the bounce
    A / pi x E read from ``volume`` as it was before this call (clipgi.probes.bounce).
    triangles: a clipgi.trace.embree.TriangleOccluder of the scene's triangles for exact hits (config.trace
    "triangles", clipgi.probes.hits): the rays hit the real triangles instead of the voxels.
    record: also return each ray's bounce face and albedo, for the bounce iterations of clipgi.probes.gather (voxel
    rays with the bounce only): "keys" (N, ray_count) int64 (-1: no bounce), "albedo" (N, ray_count, 3) float32,
    "bounce" (N, 6, 3) the bounce part of "traced".
    Returns {"traced": (N, 6, 3) float64 face irradiances of this trace, "origins": (N, 3) nudged ray origins,
    "status": (N,) int8 STATUS_*, "rays": N * ray_count}."""
    cfg = volume.config if config is None else config
    ids = check_probe_ids(ids, volume)
    n = int(ray_count)
    if n != ray_count or n < 1:
        raise ValueError(f"ray_count must be a positive integer, got {ray_count!r}")
    radiance, alpha, v_origins, v_cell_sizes, v_res = voxel_kernel_args(voxels)
    # the bounce at the hit (clipgi.probes.bounce) needs the voxels' albedo: a VoxelVolume that keeps it
    with_bounce = bool(getattr(voxels, "has_albedo", False))
    albedo = voxels.albedo if with_bounce else alpha
    sky = np.ascontiguousarray(sky_map, dtype=np.float32)
    if sky.ndim != 3 or sky.shape[2] != 3:
        raise ValueError(f"sky_map must be (h, w, 3), got {sky.shape}")
    target = None if sky_cube is None else np.asarray(sky_cube, np.float64).reshape(6, 3)
    sky_cube = np.zeros((FACE_COUNT, 3)) if target is None else target
    dirs, fw = probe_ray_set(n, cfg.ray_group_size, rotation)
    fixed = -1 if fixed_weight is None else int(fixed_weight)
    if fixed_weight is not None and not (0 <= fixed <= WEIGHT_CONVERGED):
        raise ValueError(f"fixed_weight must be a weight state 0..255, got {fixed_weight}")
    traced = np.zeros((len(ids), FACE_COUNT, 3), np.float64)
    origins_out = np.zeros((len(ids), 3), np.float64)
    status = np.zeros(len(ids), np.int8)
    extra = {}
    if len(ids) > 1:  # 1-D sort of the flat indices (np.unique over rows sorted 0.5 s of a 5 s teleport)
        flat = np.sort(np.ravel_multi_index(tuple(ids.T), volume.weight.shape))
        if np.any(flat[1:] == flat[:-1]):
            raise ValueError("probe ids must not repeat (each probe is blended once per call)")
    if len(ids):
        faces, weight, p_origins, p_cell_sizes, p_res = volume.kernel_args()
        sky_along = np.empty((n, 3))  # every probe traces the same directions: the sky along each, looked up once
        sky_along_kernel(dirs, sky, sky_along)
        sky_vis = np.zeros((len(ids), FACE_COUNT))  # sum_r W[r, f] T_r: the control variate's visibility
        codes = np.zeros(len(ids), np.uint8)
        origin_args = (alpha_threshold8(cfg.probe_nudge_alpha), float(cfg.probe_nudge_min_voxels),
                       float(cfg.probe_nudge_max_voxels), NUDGE_DIRECTIONS)
        if triangles is None:
            recording = record and with_bounce
            rec = (np.empty((len(ids) if recording else 0, n), np.int64),
                   np.empty((len(ids) if recording else 0, n, 3), np.float32),
                   np.empty((len(ids) if recording else 0, FACE_COUNT, 3), np.float64))
            if occupied is None:
                occupied = occupied_bounds(alpha, v_origins, v_res)
            trace_probes_kernel(ids, dirs, fw, faces, weight, p_origins, p_cell_sizes, p_res, radiance, alpha,
                                occupied, v_origins, v_cell_sizes, v_res, sky_along, float(cfg.max_distance),
                                float(cfg.transmittance_cutoff), float(cfg.probe_ray_hop_cells), *origin_args,
                                float(cfg.probe_buried_fraction), float(cfg.probe_buried_voxels), albedo, with_bounce,
                                sky_cube, float(cfg.normal_bias_cells), bounce_weights(fw, cfg.bounce_ray_stride),
                                volume.nudge,
                                *bounce_cache(numba.get_num_threads()), traced, origins_out, codes, status,
                                sky_vis, *rec)
            if recording:
                extra = {"keys": rec[0], "albedo": rec[1], "bounce": rec[2]}
        else:
            if not with_bounce:
                raise ValueError("exact hits (triangles) need voxels that keep albedo (config.bounce_at_hit)")
            near = np.zeros(len(ids))
            centres = np.empty((len(ids), 3), np.float64)
            probe_origins_kernel(ids, p_origins, p_cell_sizes, p_res, alpha, v_origins, v_cell_sizes, v_res,
                                 *origin_args, float(cfg.probe_buried_voxels), origins_out, codes, near, status,
                                 centres)
            if cfg.probe_exact_origins:
                exact_origins(triangles, origins_out, centres, codes, status != STATUS_BURIED)
            o = np.repeat(triangles.local(origins_out), n, axis=0)  # relative to the occluder's origin, in float64
            d = np.tile(dirs.astype(np.float32), (len(ids), 1))
            t_hit, ng = triangles.intersect(o, d, float(cfg.max_distance), local=True)
            del o, d
            shade_hits_kernel(ids, dirs, fw, t_hit, ng, origins_out, near, faces, weight, volume.nudge, p_origins,
                              p_cell_sizes, p_res, radiance, alpha, albedo, v_origins, v_cell_sizes, v_res, sky_along,
                              sky_cube, float(cfg.normal_bias_cells), float(cfg.probe_nudge_min_voxels),
                              NUDGE_DIRECTIONS, float(cfg.probe_buried_fraction),
                              bounce_weights(fw, cfg.bounce_ray_stride), *bounce_cache(numba.get_num_threads()),
                              traced, status, sky_vis, voxels.sheet_dark)
        if cfg.probe_sky_control_variate:  # module docstring: E_f += v_f R_f, clamped at 0
            fix = sky_residual(fw, sky_along, map_sky_cube(sky) if target is None else target)
            traced += sky_vis[:, :, None] * fix[None]
            np.maximum(traced, 0.0, out=traced)
        blend_probes_kernel(ids, codes, traced, status, faces, weight, volume.nudge, float(cfg.probe_blend_min),
                            float(cfg.probe_blend_extra), float(cfg.probe_brightness_floor), fixed)
        _log_changes(volume, ids)
    return {"traced": traced, "origins": origins_out, "status": status, "rays": len(ids) * n, **extra}


def _log_changes(volume, ids) -> None:
    """Tell the volume's GPU change log (clipgi.changelog) which probes were written, if it keeps one."""
    log = getattr(volume, "changes", None)
    if log is not None:
        log.mark_ids(ids)


def blend_weight_value(d: float) -> int:
    """The stored weight for relative face difference d (the kernel's rule, for tests and docs)."""
    w = min(max(1.0 + WEIGHT_BOOST - d, WEIGHT_FLOOR), 1.0)
    stored = math.floor(w * 255.0 + 0.5)
    return WEIGHT_BURIED - 1 if stored == WEIGHT_BURIED else stored
