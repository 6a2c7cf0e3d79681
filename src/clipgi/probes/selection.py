"""Choosing which probes to trace this frame (seed: "computation loop", "computation queues"; notes
"Choosing probes").

Candidates (one numba pass over the probes, ``classify_probes``; along each (cascade, x, y) row of storage
the frustum tests are linear in world z, so only the z interval that can pass them is visited --
``frustum_z_range`` -- and the rest of the row is not a candidate without further work):
- inside the camera frustum grown by the probe's reach r = sqrt(3) h_c (the sampler filters probes up to one
  cell from a shaded point), near plane included, far plane ignored (the cascades bound the distance);
- not occluded, when a depth buffer (H, W) of view depth (distance along the view axis, inf = background)
  is given: the probe is projected and compared with the farthest depth in its footprint (the square of
  the projected reach, at most FOOTPRINT_MAX_PX pixels in radius, clamped to the image). That maximum is
  read from a max-depth pyramid (``depth_max_pyramid``, level l = max over 2^l x 2^l pixels) at the finest
  level where the footprint spans at most 2 x 2 texels: 4 taps, never less than the true maximum over the
  footprint's pixels (it is the maximum over the texels' pixels, a square up to ~4x the footprint's). It is occluded when it lies more than
  config.probe_occlusion_cells probe cells behind it, so probes at and just behind visible surfaces (the
  scene-intersecting ones) stay candidates. Off-screen parts of the grown frustum count as visible;
- not converged (WEIGHT_CONVERGED is skipped);
- not covered by the finer cascade: a probe of cascade c > 0 whose trilinear support lies where cascade c - 1
  is used alone (inside its box by 1 + the border fade) is never sampled, so it is not traced.

Queues (the seed's three): 0 initial = never computed, or only copied and intersecting geometry (notes:
"Weight 0, or a probe whose values were only copied and that intersects geometry, goes to the initial queue";
the seed: "relit as soon as they get visible"); 1 intersecting = the probe's cell holds geometry
(probes.intersect), buried probes too (re-checked now and then, at the lowest priority w = 1, because geometry may move);
2 free = the rest. A candidate with convergence w = weight / 255 at distance dist from the camera, in a
cascade of box size B (its largest extent), is picked when

    rand * (1 - (1 - w)^2) * saturate((1 + dist) / B) <= p[queue]

so less converged and nearer probes are favoured. rand is ``hash_uniform`` of a per-frame seed drawn from the
caller's rng and the probe's flat index, so one serial pass (``pick_candidates``) picks without a random array
the size of the volume (~0.4 ms instead of ~2 ms of NumPy at 393 k probes). select_probes makes this draw
inside the classification already and skips the occlusion and intersection tests of every probe that no queue
it could land in would pick: the same picks, for less work (at low ~64 of ~66 k candidates are picked a
frame; classification 2.9 -> 0.7 ms). Of the picked, at most the queue's limit are kept (smallest
left-hand side first, nearer first on ties); p[queue] then moves toward the value that would have picked
the limit: p *= clamp(limit / picked, 1/4, 4), within [P_MIN, 1]. Finally the frame's ray budget
(config.ray_budget) is shared: each queue is guaranteed BUDGET_SHARES of it, and what a queue leaves unused goes
to the others in priority order initial > intersecting > free (each queue keeps its most urgent probes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._jit import balanced_index, jit, pjit, prange
from ..clipmap import wrap
from .addressing import probe_world_cell, voxel_kernel_args
from .intersect import IntersectCache, occupancy_bricks, probe_intersects_cached
from .volume import WEIGHT_BURIED, WEIGHT_CONVERGED, WEIGHT_COPIED, WEIGHT_EMPTY

QUEUE_INITIAL, QUEUE_INTERSECTING, QUEUE_FREE = 0, 1, 2
QUEUE_NAMES = ("initial", "intersecting", "free")
QUEUE_NONE = -1
FOOTPRINT_MAX_PX = 32.0  # largest footprint radius sampled, pixels
P_INIT = 1.0  # first frame: everything may be picked, the limit keeps the most urgent
P_MIN = 1e-6
P_STEP_MAX = 4.0  # p changes at most 4x per frame
BUDGET_SHARES = (0.4, 0.45, 0.15)  # guaranteed share of config.ray_budget per queue (initial, intersecting, free)


@dataclass
class SelectionState:
    """Per-queue selection thresholds p (adapted every frame), a frame counter, and the probes' intersect
    answers kept across frames (used when the voxels are a VoxelVolume, which records its dirty regions)."""

    p: np.ndarray = field(default_factory=lambda: np.full(3, P_INIT))
    frame: int = 0
    intersect: IntersectCache = field(default_factory=IntersectCache)

    def nbytes(self) -> int:
        return int(self.p.nbytes + self.intersect.nbytes())


@dataclass
class ProbeSelection:
    """Probes chosen this frame: per queue an (N, 4) int64 array of storage ids (cascade, sx, sy, sz),
    most urgent first; the rays per probe of each queue; and statistics."""

    queues: tuple[np.ndarray, np.ndarray, np.ndarray]
    rays: tuple[int, int, int]
    stats: dict

    @property
    def total_rays(self) -> int:
        return int(sum(len(q) * r for q, r in zip(self.queues, self.rays)))


@jit
def depth_max_pyramid_kernel(depth, texels, offsets, widths, heights):
    """Fill ``texels`` level after level (see depth_max_pyramid): level 0 the depth with <= 0 and NaN as inf,
    level l + 1 texel (r, c) the max of level l's texels (2r .. 2r + 1, 2c .. 2c + 1), clamped at the edge."""
    h0, w0 = depth.shape
    for r in range(h0):
        for c in range(w0):
            v = depth[r, c]
            texels[r * w0 + c] = v if v > 0.0 else np.inf  # NaN fails v > 0 too
    for lv in range(1, offsets.shape[0]):
        pw, ph, pb = widths[lv - 1], heights[lv - 1], offsets[lv - 1]
        w, b = widths[lv], offsets[lv]
        for r in range(heights[lv]):
            ra, rb = pb + 2 * r * pw, pb + min(2 * r + 1, ph - 1) * pw
            for c in range(w):
                ca, cb = 2 * c, min(2 * c + 1, pw - 1)
                texels[b + r * w + c] = max(max(texels[ra + ca], texels[ra + cb]), max(texels[rb + ca], texels[rb + cb]))


def depth_max_pyramid(depth) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Max-depth pyramid of a view-depth buffer (H, W) (invalid / non-positive depth counts as inf, seen past):
    level 0 is the buffer, level l + 1 the max over 2 x 2 texels of level l (edge texels repeated), down to
    1 x 1. Returns (texels (N,) float32 of every level row-major one after the other, offsets (L,), widths
    (L,), heights (L,) int64). One numba pass (NumPy's pad-and-slice per level took ~0.6 ms at 320 x 180)."""
    d = np.ascontiguousarray(depth, np.float32)
    h, w = d.shape
    widths, heights = [w], [h]
    while h > 1 or w > 1:
        h, w = (h + 1) // 2, (w + 1) // 2
        widths.append(w)
        heights.append(h)
    widths, heights = np.array(widths, np.int64), np.array(heights, np.int64)
    sizes = widths * heights
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    texels = np.empty(int(sizes.sum()), np.float32)
    depth_max_pyramid_kernel(d, texels, offsets, widths, heights)
    return texels, offsets, widths, heights


@jit
def footprint_max_depth(texels, offsets, widths, heights, c0, r0, c1, r1):
    """Max depth over the pixel rectangle [c0, c1] x [r0, r1] (inclusive, inside the image) or more: 4 taps at
    the finest pyramid level where it spans at most 2 x 2 texels."""
    lv = 0
    while lv + 1 < offsets.shape[0] and ((c1 >> lv) - (c0 >> lv) > 1 or (r1 >> lv) - (r0 >> lv) > 1):
        lv += 1
    w = widths[lv]
    base = offsets[lv]
    a0, a1, b0, b1 = c0 >> lv, c1 >> lv, r0 >> lv, r1 >> lv
    return max(max(texels[base + b0 * w + a0], texels[base + b0 * w + a1]),
               max(texels[base + b1 * w + a0], texels[base + b1 * w + a1]))


@jit
def covered_by_finer(x, y, z, h, f, p_origins, p_cell_sizes, p_res, fade_xz, fade_y):
    """True when the trilinear support (centre +- h) of a probe at (x, y, z) lies where the finer cascade f is
    used alone (its border fade is 1: 1 + fade cells inside its box): the sampler never reads the probe there,
    so tracing it would spend rays on nothing the image or the voxels use."""
    hf = p_cell_sizes[f]
    mxz = (1.0 + fade_xz) * hf
    my = (1.0 + fade_y) * hf
    lox, loy, loz = p_origins[f, 0] * hf, p_origins[f, 1] * hf, p_origins[f, 2] * hf
    hix, hiy, hiz = lox + p_res[0] * hf, loy + p_res[1] * hf, loz + p_res[2] * hf
    return (x - h >= lox + mxz and x + h <= hix - mxz and z - h >= loz + mxz and z + h <= hiz - mxz
            and y - h >= loy + my and y + h <= hiy - my)


@jit
def _keep_range(alpha, beta, limit, lo, hi):
    """Narrow [lo, hi] to the z with alpha + beta z <= limit."""
    if beta > 0.0:
        hi = min(hi, (limit - alpha) / beta)
    elif beta < 0.0:
        lo = max(lo, (limit - alpha) / beta)
    elif alpha > limit:
        hi = -math.inf
    return lo, hi


@jit
def frustum_z_range(x, y, view, tan_x, tan_y, inv_x, inv_y, near, reach):
    """World z interval where a probe at (x, y, z) passes classify_probes' near-plane and side-plane tests
    (each is linear in z); empty when lo > hi."""
    ax = view[0, 0] * x + view[0, 1] * y + view[0, 3]
    ay = view[1, 0] * x + view[1, 1] * y + view[1, 3]
    ad = -(view[2, 0] * x + view[2, 1] * y + view[2, 3])
    bx, by, bd = view[0, 2], view[1, 2], -view[2, 2]
    lo, hi = -math.inf, math.inf
    lo, hi = _keep_range(-ad, -bd, reach - near, lo, hi)  # zd >= near - reach
    lo, hi = _keep_range((ax - tan_x * ad) * inv_x, (bx - tan_x * bd) * inv_x, reach, lo, hi)
    lo, hi = _keep_range((-ax - tan_x * ad) * inv_x, (-bx - tan_x * bd) * inv_x, reach, lo, hi)
    lo, hi = _keep_range((ay - tan_y * ad) * inv_y, (by - tan_y * bd) * inv_y, reach, lo, hi)
    lo, hi = _keep_range((-ay - tan_y * ad) * inv_y, (-by - tan_y * bd) * inv_y, reach, lo, hi)
    return lo, hi


@jit
def _mul32(x, c):
    """x c mod 2^32 for 0 <= x, c < 2^32 without a 64-bit product: (x (c >> 16) mod 2^16) 2^16 + x (c & 0xFFFF),
    whose terms stay below 2^48 (a plain product of two such numbers overflows int64)."""
    return ((((x * (c >> 16)) & 0xFFFF) << 16) + x * (c & 0xFFFF)) & 0xFFFFFFFF


@jit
def hash_uniform(seed, i):
    """A pseudo-random number in (0, 1) from a 32-bit seed and an index (the "lowbias32" integer hash;
    32-bit arithmetic, the same in plain Python)."""
    x = (_mul32(i & 0xFFFFFFFF, 0x9E3779B1) + seed) & 0xFFFFFFFF
    x ^= x >> 16
    x = _mul32(x, 0x7FEB352D)
    x ^= x >> 15
    x = _mul32(x, 0x846CA68B)
    x ^= x >> 16
    return (x + 0.5) * (1.0 / 4294967296.0)


@pjit
def classify_probes(weight, p_origins, p_cell_sizes, p_res, alpha, v_origins, v_cell_sizes, v_res, view, tan_x,
                    tan_y, near, cam, dh, dw, texels, offsets, widths, heights, occlusion_cells, margin, fade_xz,
                    fade_y, bricks, known, flag, prefilter, seed, p, queue_out, score_out, dist_out, in_view_out):
    """Per probe: queue (QUEUE_* or -1 when not a candidate), score (1 - (1 - w)^2) saturate((1 + dist)/B)
    and distance to the camera (see module docstring); in_view_out[c * px + sx]: the probes of that storage
    slab inside the grown frustum, not converged and not covered by the finer cascade.

    ``prefilter`` (select_probes): the pick's draw (pick_candidates: hash_uniform(seed, flat index) x score
    <= p[queue]) is made before the occlusion and intersection tests, and a probe that no queue it could
    land in would pick is left out (-1) without them -- the same picks for a quarter of the time (village
    low 2.9 -> 0.7 ms: ~64 of ~66 k candidates are picked a frame)."""
    n_c = weight.shape[0]
    px, py, pz = weight.shape[1], weight.shape[2], weight.shape[3]
    inv_x = 1.0 / math.sqrt(1.0 + tan_x * tan_x)
    inv_y = 1.0 / math.sqrt(1.0 + tan_y * tan_y)
    for kk in prange(n_c * px):
        k = balanced_index(kk, n_c * px)  # the cascades' rows cost unevenly: spread each over both threads
        c = k // px
        sx = k % px
        in_view_out[k] = 0
        h = p_cell_sizes[c]
        reach = math.sqrt(3.0) * h
        box = max(p_res[0], max(p_res[1], p_res[2])) * h
        for sy in range(py):
            for sz in range(pz):
                queue_out[c, sx, sy, sz] = QUEUE_NONE
            # A row (c, sx, sy) holds every world z cell of the box; the frustum tests below are linear in z
            # along it, so only the z cells that can pass them (a cell of slack each side) are visited.
            wx, wy, _ = probe_world_cell(c, sx, sy, 0, p_origins, p_res)
            x, y = (wx + 0.5) * h, (wy + 0.5) * h
            z_lo, z_hi = frustum_z_range(x, y, view, tan_x, tan_y, inv_x, inv_y, near, reach)
            if not z_lo <= z_hi:
                continue
            wz0 = p_origins[c, 2]
            lo_cell = min(max(z_lo / h - 0.5, wz0 - 2.0), wz0 + pz + 2.0)  # clamped before int()
            hi_cell = min(max(z_hi / h - 0.5, wz0 - 2.0), wz0 + pz + 2.0)
            z_first = max(wz0, math.floor(lo_cell) - 1)
            z_last = min(wz0 + pz - 1, math.ceil(hi_cell) + 1)
            for wz in range(z_first, z_last + 1):
                sz = wrap(wz, pz)
                w8 = weight[c, sx, sy, sz]
                if w8 == WEIGHT_CONVERGED:
                    continue
                z = (wz + 0.5) * h
                if c > 0 and covered_by_finer(x, y, z, h, c - 1, p_origins, p_cell_sizes, p_res, fade_xz, fade_y):
                    continue
                xc = view[0, 0] * x + view[0, 1] * y + view[0, 2] * z + view[0, 3]
                yc = view[1, 0] * x + view[1, 1] * y + view[1, 2] * z + view[1, 3]
                zd = -(view[2, 0] * x + view[2, 1] * y + view[2, 2] * z + view[2, 3])  # view depth
                if zd < near - reach:
                    continue
                if (xc - tan_x * zd) * inv_x > reach or (-xc - tan_x * zd) * inv_x > reach:
                    continue
                if (yc - tan_y * zd) * inv_y > reach or (-yc - tan_y * zd) * inv_y > reach:
                    continue
                in_view_out[k] += 1
                dx, dy, dz = x - cam[0], y - cam[1], z - cam[2]
                dist = math.sqrt(dx * dx + dy * dy + dz * dz)
                w = 1.0 if w8 == WEIGHT_BURIED else w8 / 255.0
                score = np.float32((1.0 - (1.0 - w) * (1.0 - w)) * min((1.0 + dist) / box, 1.0))
                if prefilter:
                    if w8 == WEIGHT_BURIED:  # the queues this probe can land in (below)
                        p_max = p[QUEUE_INTERSECTING]
                    elif w8 == WEIGHT_EMPTY:
                        p_max = p[QUEUE_INITIAL]
                    elif w8 == WEIGHT_COPIED:
                        p_max = max(p[QUEUE_INITIAL], p[QUEUE_FREE])
                    else:
                        p_max = max(p[QUEUE_INTERSECTING], p[QUEUE_FREE])
                    if hash_uniform(seed, ((c * px + sx) * py + sy) * pz + sz) * float(score) > p_max:
                        continue
                if dh > 0 and zd > near:
                    col = (xc / (zd * tan_x) + 1.0) * 0.5 * dw
                    row = (1.0 - yc / (zd * tan_y)) * 0.5 * dh
                    if 0.0 <= col < dw and 0.0 <= row < dh:
                        rad = min(reach / (zd * tan_y) * 0.5 * dh, FOOTPRINT_MAX_PX)
                        far = footprint_max_depth(
                            texels, offsets, widths, heights, int(max(col - rad, 0.0)), int(max(row - rad, 0.0)),
                            int(min(col + rad, dw - 1.0)), int(min(row + rad, dh - 1.0)))
                        if zd > far + occlusion_cells * h:
                            continue
                if w8 == WEIGHT_BURIED:
                    q = QUEUE_INTERSECTING
                elif probe_intersects_cached(c, sx, sy, sz, wx, wy, wz, p_cell_sizes, alpha, v_origins, v_cell_sizes,
                                             v_res, margin, bricks, known, flag):
                    # notes: never computed, or only copied and intersecting geometry -> the initial queue
                    q = QUEUE_INITIAL if (w8 == WEIGHT_EMPTY or w8 == WEIGHT_COPIED) else QUEUE_INTERSECTING
                else:
                    q = QUEUE_INITIAL if w8 == WEIGHT_EMPTY else QUEUE_FREE
                queue_out[c, sx, sy, sz] = q
                score_out[c, sx, sy, sz] = score
                dist_out[c, sx, sy, sz] = dist


@jit
def pick_candidates(queue, score, p, seed, counts, out_idx, out_key):
    """The stochastic pick over the flat classification (module docstring): of every candidate i (queue[i]
    >= 0), key = u_i score[i] with u_i = hash_uniform(seed, i), picked when key <= p[queue[i]].
    out_idx / out_key[:n] = the picked, in index order; counts[0, q] = candidates, counts[1, q] = picked.
    Returns n. One serial pass, no random array: the caller's out_idx / out_key are np.empty buffers of the
    volume's size, touched only where picked."""
    n = 0
    for i in range(queue.shape[0]):
        q = queue[i]
        if q < 0:
            continue
        counts[0, q] += 1
        key = hash_uniform(seed, i) * float(score[i])  # float64 (plain Python too)
        if key <= p[q]:
            counts[1, q] += 1
            out_idx[n] = i
            out_key[n] = key
            n += 1
    return n


def _camera_args(camera):
    try:
        view = np.ascontiguousarray(camera.camera_from_world, dtype=np.float64)
        proj = np.asarray(camera.clip_from_camera, dtype=np.float64)
        near = float(camera.near)
    except AttributeError:
        raise ValueError("camera must be a clipgi Camera (camera_from_world, clip_from_camera, near)") from None
    if view.shape != (4, 4) or proj.shape != (4, 4) or proj[0, 0] <= 0 or proj[1, 1] <= 0:
        raise ValueError("camera matrices must be 4x4 with a perspective projection")
    cam = -view[:3, :3].T @ view[:3, 3]  # the eye: a view matrix is a rotation R and a shift t = -R eye
    return view, 1.0 / proj[0, 0], 1.0 / proj[1, 1], near, cam


def candidate_map(volume, voxels, camera, depth=None, config=None, cache: IntersectCache | None = None):
    """(queue (C,px,py,pz) int8, score float32, dist float32) of every probe -- the classification pass.
    ``cache``: an IntersectCache kept across frames (needs a VoxelVolume); None asks every probe afresh."""
    queue, score, dist, _ = _classify(volume, voxels, camera, depth, config, cache)
    return queue, score, dist


def _classify(volume, voxels, camera, depth, config, cache, seed: int = 0, p=None):
    """candidate_map, plus the probes in view per storage slab (in_view, (C * px,) int64); with ``p`` (the
    queues' thresholds) only the probes the pick's draw (``seed``) can take are classified (classify_probes'
    prefilter)."""
    cfg = volume.config if config is None else config
    _, alpha, v_origins, v_cell_sizes, v_res = voxel_kernel_args(voxels)
    view, tan_x, tan_y, near, cam = _camera_args(camera)
    if depth is None:
        dh = dw = 0
        pyramid = depth_max_pyramid(np.zeros((1, 1), np.float32))
    else:
        d = np.asarray(depth)
        if d.ndim != 2 or d.size == 0:
            raise ValueError(f"depth must be an (H, W) view-depth buffer, got shape {d.shape}")
        dh, dw = d.shape
        pyramid = depth_max_pyramid(d)
    p_origins, p_cell_sizes, p_res = volume.clipmap.kernel_args()
    shape = volume.weight.shape
    queue = np.empty(shape, np.int8)
    score = np.empty(shape, np.float32)  # written where queue >= 0, read only there
    dist = np.empty(shape, np.float32)
    in_view = np.empty(shape[0] * shape[1], np.int64)
    if cache is None:
        bricks = occupancy_bricks(alpha)
        known = np.zeros(shape[:3] + (-(-shape[3] // 8),), np.uint8)
        flag = known.copy()
    else:
        cache.refresh(volume, voxels)
        bricks, known, flag = cache.bricks, cache.known, cache.flag
    prefilter = p is not None
    p = np.ones(3) if p is None else np.asarray(p, np.float64)
    classify_probes(volume.weight, p_origins, p_cell_sizes, p_res, alpha, v_origins, v_cell_sizes, v_res, view,
                    tan_x, tan_y, near, cam, dh, dw, *pyramid, float(cfg.probe_occlusion_cells),
                    float(cfg.probe_intersect_margin_cells), float(cfg.border_fade_cells_xz),
                    float(cfg.border_fade_cells_y), bricks, known, flag, prefilter, int(seed), p, queue, score, dist,
                    in_view)
    return queue, score, dist, in_view


def select_probes(volume, voxels, camera, depth, config, rng: np.random.Generator,
                  state: SelectionState) -> ProbeSelection:
    """This frame's probes per queue (see module docstring); updates ``state.p`` in place."""
    if not isinstance(rng, np.random.Generator):
        raise ValueError("rng must be a numpy.random.Generator (seeded, for reproducible selection)")  # noqa: TRY004
    if not isinstance(state, SelectionState):
        raise ValueError("state must be a SelectionState")  # noqa: TRY004
    cache = state.intersect if hasattr(voxels, "take_dirty") else None
    seed = int(rng.integers(0, 2 ** 32))  # the pick's draw, made in the classification already
    queue, score, dist, in_view = _classify(volume, voxels, camera, depth, config, cache, seed, state.p)
    flat_q = queue.reshape(-1)
    limits = (config.queue_initial, config.queue_intersecting, config.queue_free)
    rays = (int(config.rays_initial), int(config.rays_intersecting), int(config.rays_free))
    counts = np.zeros((2, 3), np.int64)
    picked_idx = np.empty(flat_q.size, np.int64)  # np.empty: only the n picked are ever touched
    picked_key = np.empty(flat_q.size, np.float64)
    n = pick_candidates(flat_q, score.reshape(-1), np.asarray(state.p, np.float64), seed, counts, picked_idx,
                        picked_key)
    picked_idx, picked_key = picked_idx[:n], picked_key[:n]
    picked_q = flat_q[picked_idx]
    # candidates: the classified ones (those the draw could pick); in_view: every probe the frustum test passed
    chosen, stats = [], {"in_view": int(in_view.sum()), "candidates": [], "picked": [], "selected": [], "p": []}
    for q in range(3):
        m = picked_q == q
        idx, keys = picked_idx[m], picked_key[m]
        order = np.lexsort((dist.reshape(-1)[idx], keys))  # most urgent first, nearer first on ties
        idx = idx[order[:max(int(limits[q]), 0)]]
        stats["candidates"].append(int(counts[0, q]))
        stats["picked"].append(int(counts[1, q]))
        stats["p"].append(float(state.p[q]))
        factor = min(max(limits[q] / max(int(counts[1, q]), 1), 1.0 / P_STEP_MAX), P_STEP_MAX)
        state.p[q] = min(max(state.p[q] * factor, P_MIN), 1.0)
        chosen.append(idx)
    # The frame's ray budget: each queue first gets up to its share (BUDGET_SHARES) so that no queue starves
    # the others, then what is left goes out in priority order initial > intersecting > free.
    budget = int(config.ray_budget)
    want = [len(chosen[q]) * rays[q] for q in range(3)]
    grant = [min(want[q], int(budget * BUDGET_SHARES[q])) for q in range(3)]
    left = budget - sum(grant)
    for q in range(3):
        extra = min(want[q] - grant[q], max(left, 0))
        grant[q] += extra
        left -= extra
    for q in range(3):
        chosen[q] = chosen[q][:grant[q] // max(rays[q], 1)]
    shape = queue.shape
    out = []
    for q in range(3):
        c, sx, sy, sz = np.unravel_index(chosen[q], shape)
        out.append(np.stack([c, sx, sy, sz], axis=1).astype(np.int64))
        stats["selected"].append(len(chosen[q]))
    state.frame += 1
    return ProbeSelection(tuple(out), rays, stats)
