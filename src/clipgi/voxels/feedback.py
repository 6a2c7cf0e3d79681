"""G-buffer feedback (seed: "Scene feedback loop"; notes "G-buffer feedback").

The lead relights random g-buffer pixels (radiance = albedo / pi (E_direct + E_indirect) + emission) and
hands them here; each sample is blended into the voxel that holds its surface -- the one containing the
pixel moved a hair (SURFACE_HAIR_CELLS) behind it along -normal, where the voxelizer binned the face -- or,
when that voxel is empty (the pixel a little in front of its face's voxel), the voxel holding the pixel
pushed ``feedback_push_cells`` voxels inside its surface. Pushing always by a fixed 0.25 voxel was wrong for
faces in the last quarter of their voxel (a ceiling at 0.95 of its voxel): the samples went into a new,
never-seen layer behind the face while the face's own voxel kept its fill-time light. Cascade: the finest
containing the pixel, but with probability
``feedback_coarse_fraction`` the next coarser one (so coarse cascades learn too). Moving averages:

    alpha' = alpha + a_b (1 - alpha),  capped at alpha_transparent_cap unless the voxel is already opaque
             (an opaque voxel never becomes transparent; a transparent one only approaches the cap)
    w      = c_b + c_x * |Y_s - Y_v| / max(Y_s, Y_v)     (Y: luminance of sample / voxel radiance)
    L'     = L + w (L_s - L)
    stored radiance = L' alpha'   (premultiplied)

with a_b = 0.125, c_b = 0.075, c_x = 0.02 (config). The brightness-difference term (our choice of the notes'
"0.02 x a brightness-difference term") is the relative luminance change in [0, 1]: a voxel far from the
sample moves a little faster. An empty voxel takes the sample's colour at once (alpha a_b). When the voxels keep albedo (config.bounce_at_hit) it is blended
with the same weight w (not premultiplied), and the sample's radiance is its direct light only: probe rays add the
bounce at their hit (clipgi.probes.bounce). Otherwise the feedback blends lit radiance only.

Quantisation: a moving average with a 7.5 % step stalls in 9-bit RGB9E5 storage about
0.5 quantum / w (~7 quanta) away from the target (the step rounds away). The blended values are therefore
stored with stochastic rounding (floor(x / q + u), u uniform per sample): unbiased, so repeated samples do
converge to the sample value on average.

A sample whose voxel's centre lies inside a window volume (scene.add_window_volume) is dropped: the seed's
windows "won't be filled with voxels ever", by the feedback either (else a camera looking at a small window
re-filled its emptied voxel within ~20 frames).

Indoor volumes (scene.add_indoor_volume): a voxel whose cube overlaps an indoor volume's box belongs to that
room's walls, and only samples from inside the room (the pixel, moved INDOOR_REGION_PUSH_VOXELS along its normal, in the
volume) are blended into it. A 10 cm wall
in a 25 cm voxel has one radiance for both faces; the fill lights such a sheet with its darker face, and without
this rule a camera outside blends the sunlit outer face into it, which the room's probes then see (a 3 x 2.5 x 3 m
room walked into from outside: leak 106 % at medium, 0 % with the rule; a voxel between two rooms takes
samples from neither).

Samples are applied by a serial kernel in input order, so several samples landing in one voxel blend one after
the other (deterministic; 32k samples take a few milliseconds, no parallel race to resolve).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit
from ..clipmap import finest_cascade, wrap
from .windows import NO_VOLUMES, containing_volume, inside_any
from ..packing import (
    RGB9E5_EXP_BIAS,
    RGB9E5_MANTISSA_BITS,
    RGB9E5_MAX,
    decode_albedo,
    decode_rgb9e5,
    ALBEDO_NO_FACE,
    albedo_sheet_face,
    along_face,
    encode_albedo_dither,
)

LUMA = (0.2126, 0.7152, 0.0722)
OPAQUE = 255
MIN_LUMA = 1e-6
# The voxel a sample belongs to is the one holding its surface: the voxelizer bins a face as if moved
# voxelize.BEHIND_SHIFT (1e-4) voxels against its normal; we look this far behind the pixel (a little more, for
# the g-buffer's float error). Only when that voxel is empty is the pixel pushed feedback_push_cells deeper.
SURFACE_HAIR_CELLS = 1e-3
# which room a pixel belongs to is decided this far (voxels of its cascade) in front of it: a room's interior box
# has the inner wall faces on its boundary (clipgi.probes.sampling.INDOOR_REGION_PUSH_CELLS)
INDOOR_REGION_PUSH_VOXELS = 0.5
CREATED_REACH_CELLS = 2.0  # a voxel the feedback created is marked dirty within this many voxels of its pixel


@jit
def encode_rgb9e5_dither(r, g, b, u):
    """RGB9E5 like clipgi.packing.encode_rgb9e5 but rounding floor(x / q + u) (stochastic for u ~ U[0,1))."""
    r = min(max(r, 0.0), RGB9E5_MAX)
    g = min(max(g, 0.0), RGB9E5_MAX)
    b = min(max(b, 0.0), RGB9E5_MAX)
    m = max(r, max(g, b))
    if m < 2.0 ** -24:
        return np.uint32(0)
    _, e = math.frexp(m)
    exp_shared = max(-RGB9E5_EXP_BIAS - 1, e - 1) + 1 + RGB9E5_EXP_BIAS
    scale = math.ldexp(1.0, RGB9E5_EXP_BIAS + RGB9E5_MANTISSA_BITS - exp_shared)
    if math.floor(m * scale + u) >= 512.0:
        exp_shared += 1
        scale *= 0.5
    rm = np.uint32(min(math.floor(r * scale + u), 511.0))
    gm = np.uint32(min(math.floor(g * scale + u), 511.0))
    bm = np.uint32(min(math.floor(b * scale + u), 511.0))
    return np.uint32(rm | (gm << np.uint32(9)) | (bm << np.uint32(18)) | (np.uint32(exp_shared) << np.uint32(27)))


@jit
def _cell_in(x, y, z, c, origins, cell_sizes, res):
    """World cell of point in cascade c and whether it lies inside the cascade's box."""
    h = cell_sizes[c]
    wx, wy, wz = int(np.floor(x / h)), int(np.floor(y / h)), int(np.floor(z / h))
    inside = (0 <= wx - origins[c, 0] < res[0] and 0 <= wy - origins[c, 1] < res[1]
              and 0 <= wz - origins[c, 2] < res[2])
    return wx, wy, wz, inside


@jit
def foreign_room_voxel(wx, wy, wz, h, region, in_boxes):
    """True when the cube of world voxel (wx, wy, wz) (size h) overlaps the box of an indoor volume other than
    ``region`` (the sample's own volume, -1 outdoors): that room's wall, which only its own samples may light."""
    for v in range(in_boxes.shape[0]):
        if v == region:
            continue
        if (wx * h <= in_boxes[v, 3] and (wx + 1) * h >= in_boxes[v, 0] and wy * h <= in_boxes[v, 4]
                and (wy + 1) * h >= in_boxes[v, 1] and wz * h <= in_boxes[v, 5] and (wz + 1) * h >= in_boxes[v, 2]):
            return True
    return False


@jit
def feedback_kernel(positions, normals, radiance_in, draws, dither, coarse_fraction, push_cells, alpha_blend,
                    color_blend, color_extra, alpha_cap, vox_radiance, vox_alpha, origins, cell_sizes, res, out_cascade,
                    created, albedo_in, vox_albedo, with_albedo, win_planes, win_spans, win_boxes, in_planes, in_spans,
                    in_boxes):
    n_casc = origins.shape[0]
    cap8 = min(int(alpha_cap * 255.0 + 0.5), OPAQUE - 1)
    for i in range(positions.shape[0]):
        px, py, pz = positions[i, 0], positions[i, 1], positions[i, 2]
        nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
        out_cascade[i] = -1
        c = finest_cascade(px, py, pz, origins, cell_sizes, res, 0.0)
        if c < 0:
            continue
        if draws[i] < coarse_fraction and c + 1 < n_casc:
            c += 1
        found = False
        wx = wy = wz = 0
        while c < n_casc:
            # the voxel the voxelizer binned this surface into (the point a hair behind its face) ...
            hair = SURFACE_HAIR_CELLS * cell_sizes[c]
            wx, wy, wz, inside = _cell_in(px - nx * hair, py - ny * hair, pz - nz * hair, c, origins, cell_sizes,
                                          res)
            if inside and vox_alpha[c, wrap(wx, res[0]), wrap(wy, res[1]), wrap(wz, res[2])] > 0:
                found = True
                break
            # ... else (the pixel lies a little in front of its face's voxel) the voxel push_cells deeper
            push = push_cells * cell_sizes[c]
            wx, wy, wz, inside = _cell_in(px - nx * push, py - ny * push, pz - nz * push, c, origins, cell_sizes, res)
            if inside:
                found = True
                break
            c += 1
        if not found:
            continue
        if win_spans.shape[0] > 0:  # a window volume's voxels are never filled (clipgi.voxels.windows)
            h = cell_sizes[c]
            if inside_any((wx + 0.5) * h, (wy + 0.5) * h, (wz + 0.5) * h, win_planes, win_spans, win_boxes):
                continue
        if in_spans.shape[0] > 0:  # an indoor volume's walls take samples from inside it only
            push = INDOOR_REGION_PUSH_VOXELS * cell_sizes[c]  # the pixel's side of its surface
            region = containing_volume(px + nx * push, py + ny * push, pz + nz * push, in_planes, in_spans, in_boxes)
            if foreign_room_voxel(wx, wy, wz, cell_sizes[c], region, in_boxes):
                continue
        qx, qy, qz = wrap(wx, res[0]), wrap(wy, res[1]), wrap(wz, res[2])
        a8 = vox_alpha[c, qx, qy, qz]
        face = ALBEDO_NO_FACE
        if with_albedo and a8 != 0:
            face = albedo_sheet_face(vox_albedo[c, qx, qy, qz])
            if face >= 0 and along_face(face, nx, ny, nz) <= 0.0:
                continue  # a sheet's radiance is its other face's: this side is lit by the bounce at the hit
        out_cascade[i] = c
        sr, sg, sb = radiance_in[i, 0], radiance_in[i, 1], radiance_in[i, 2]
        w = 1.0  # an empty voxel takes the sample at once
        if a8 == 0:
            created[i] = 1  # a voxel the voxelizer left empty now holds alpha (occupancy changed here)
            a_new = alpha_blend
            lr, lg, lb = sr, sg, sb
        else:
            a_old = a8 / 255.0
            rr, rg, rb = decode_rgb9e5(vox_radiance[c, qx, qy, qz])
            lr, lg, lb = rr / a_old, rg / a_old, rb / a_old
            y_s = LUMA[0] * sr + LUMA[1] * sg + LUMA[2] * sb
            y_v = LUMA[0] * lr + LUMA[1] * lg + LUMA[2] * lb
            diff = abs(y_s - y_v) / max(max(y_s, y_v), MIN_LUMA)
            w = color_blend + color_extra * min(diff, 1.0)
            lr += w * (sr - lr)
            lg += w * (sg - lg)
            lb += w * (sb - lb)
            a_new = a_old + alpha_blend * (1.0 - a_old)
        if a8 == OPAQUE:
            n8 = OPAQUE
        else:
            n8 = max(min(int(a_new * 255.0 + 0.5), cap8), int(a8), 1)
        a_stored = n8 / 255.0
        vox_alpha[c, qx, qy, qz] = np.uint8(n8)
        vox_radiance[c, qx, qy, qz] = encode_rgb9e5_dither(lr * a_stored, lg * a_stored, lb * a_stored, dither[i])
        if with_albedo:  # the same moving average, not premultiplied (clipgi.voxels.volume)
            pr, pg, pb = decode_albedo(vox_albedo[c, qx, qy, qz])
            if a8 == 0:
                pr, pg, pb = albedo_in[i, 0], albedo_in[i, 1], albedo_in[i, 2]
            else:
                pr += w * (albedo_in[i, 0] - pr)
                pg += w * (albedo_in[i, 1] - pg)
                pb += w * (albedo_in[i, 2] - pb)
            vox_albedo[c, qx, qy, qz] = encode_albedo_dither(pr, pg, pb, face, dither[i])


def _rows(name, a, n=None):
    x = np.asarray(a, np.float64)
    if x.ndim != 2 or x.shape[1] != 3 or (n is not None and x.shape[0] != n):
        want = "(N, 3)" if n is None else f"({n}, 3)"
        raise ValueError(f"{name} must have shape {want}, got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} contain NaN or Inf")
    return np.ascontiguousarray(x)


def _volume_set(arrays):
    """(planes, spans, boxes) as the kernels' contiguous dtypes; None: no volumes."""
    if arrays is None:
        return NO_VOLUMES
    return tuple(np.ascontiguousarray(a, t) for a, t in zip(arrays, (np.float64, np.int64, np.float64)))


def _log_alpha_writes(volume, p, n, cascades, push_cells) -> None:
    """Tell the volume's GPU alpha change log (clipgi.changelog) which voxels the kernel may have written: for
    each applied sample both candidates of feedback_kernel (the hair-behind voxel and the pushed one, computed
    the same way), so the mirror re-reads their current alpha -- one extra cell per sample at most."""
    log = getattr(volume, "alpha_changes", None)
    ok = np.flatnonzero(cascades >= 0)
    if log is None or not len(ok):
        return
    c = cascades[ok].astype(np.int64)
    h = volume.clipmap.cell_sizes[c][:, None]
    res = volume.clipmap.resolution
    for shift in (SURFACE_HAIR_CELLS, push_cells):
        w = np.floor((p[ok] - n[ok] * (shift * h)) / h).astype(np.int64) % res
        log.mark_flat(np.ravel_multi_index((c, w[:, 0], w[:, 1], w[:, 2]), volume.alpha.shape))


def feedback(volume, positions, normals, radiance, rng, albedo=None, windows=None, indoor=None) -> np.ndarray:
    """Blend relit g-buffer samples into the voxels (see the module docstring).
    positions, normals (unit), radiance: (N, 3); rng: numpy Generator (cascade choice); albedo: (N, 3) the
    samples' diffuse albedo (or one (3,) for all), required when the volume keeps albedo (config.bounce_at_hit), ignored otherwise;
    windows: the scene's window volumes as (planes, spans, boxes) (scene.window_planes(), scene.window_boxes()):
    a sample whose voxel's centre lies inside one is dropped, so the feedback never fills a window either;
    indoor: the indoor volumes the same way (scene.indoor_planes(), scene.indoor_boxes()): a voxel overlapping one
    takes only samples from inside it (module docstring).
    Returns the cascade each sample went to, (N,) int32 (-1: outside every cascade)."""
    p = _rows("positions", positions)
    n = _rows("normals", normals, len(p))
    r = _rows("radiance", radiance, len(p))
    if volume.has_albedo:
        if albedo is None:
            raise ValueError("albedo is required: this voxel volume keeps albedo (config.bounce_at_hit)")
        a = np.asarray(albedo, np.float64)
        alb = _rows("albedo", np.broadcast_to(a, (len(p), 3)) if a.shape == (3,) else a, len(p))
    else:
        alb = np.zeros((0, 3))
    if np.any(r < 0):
        raise ValueError("radiance must be >= 0")
    ln = np.sqrt(np.einsum("ij,ij->i", n, n))  # np.linalg.norm(axis=1), a third of the time
    if np.any(ln < 1e-12):
        raise ValueError("normals contain a zero vector")
    n = n / ln[:, None]
    if not isinstance(rng, np.random.Generator):
        raise ValueError("rng must be a numpy.random.Generator")  # noqa: TRY004
    cfg = volume.config
    win, ind = _volume_set(windows), _volume_set(indoor)
    draws = rng.random(len(p))
    dither = rng.random(len(p))
    out = np.full(len(p), -1, np.int32)
    created = np.zeros(len(p), np.uint8)
    if len(p):
        rad, alpha, origins, cell_sizes, res = volume.kernel_args()
        feedback_kernel(p, n, r, draws, dither, float(cfg.feedback_coarse_fraction), float(cfg.feedback_push_cells),
                        float(cfg.feedback_alpha_blend), float(cfg.feedback_color_blend),
                        float(cfg.feedback_color_blend_extra), float(cfg.alpha_transparent_cap), rad, alpha, origins,
                        cell_sizes, res, out, created, alb, volume.albedo, volume.has_albedo, *win, *ind)
    _log_alpha_writes(volume, p, n, out, float(cfg.feedback_push_cells))
    new = np.flatnonzero(created)
    if len(new):  # the voxel lies within push_cells (< 1) voxels of the pixel: a 2-voxel box holds it
        reach = (CREATED_REACH_CELLS * cell_sizes[out[new]])[:, None]
        volume.mark_dirty(np.concatenate([p[new] - reach, p[new] + reach], axis=1))
    return out
