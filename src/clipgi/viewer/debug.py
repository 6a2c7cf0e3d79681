"""Debug views: NumPy images (uint8 sRGB, (H, W, 3)) of the GI's inner state for the frame being shown.

- ``voxels``: camera rays marched through the voxel clipmap from cascade c on (clipgi.trace.voxel_march):
  the voxels' lit colour (their stored direct light + emission, coverage-premultiplied, sky behind) or their
  alpha (1 - transmittance);
- ``probes``: the irradiance probes of one cascade drawn as splats (nearer ones larger), coloured by their
  irradiance (mean of the six ambient-cube faces), their convergence weight, or the queue that traced them
  this frame (gi.stats.traced);
- ``cascades``: the finest irradiance cascade used at each pixel, tinted, with its borders drawn;
- ``gbuffer``: one g-buffer channel;
- ``feedback``: this frame's g-buffer feedback samples (gi.stats.feedback_points) as dots.
"""

from __future__ import annotations

import numpy as np

from ..packing import decode_rgb9e5_array
from ..probes.volume import WEIGHT_BURIED, WEIGHT_CONVERGED, WEIGHT_EMPTY
from ..render.tonemap import tonemap

GBUFFER_CHANNELS = ("albedo", "normal", "depth", "position", "direct", "indirect", "object_id")
PROBE_COLOURS = ("irradiance", "weight", "queue")
QUEUE_COLOURS = {"initial": (255, 60, 40), "intersecting": (60, 230, 60), "free": (70, 120, 255)}
CASCADE_TINTS = np.array(
    [(90, 140, 255), (255, 90, 90), (255, 230, 80), (90, 255, 90), (220, 90, 255)], np.float32
)
SPLAT_MAX_PX = 7
PROBE_NEAR_CELLS = 1.5


def project(camera, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World points (N, 3) -> pixel x, y (float, row 0 at the top) and view depth (along camera.forward);
    points behind the camera get depth <= 0."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    clip = np.c_[p, np.ones(len(p))] @ camera.clip_from_world.T
    w = np.where(np.abs(clip[:, 3]) < 1e-9, 1e-9, clip[:, 3])
    x = (clip[:, 0] / w + 1) * 0.5 * camera.width
    y = (1 - clip[:, 1] / w) * 0.5 * camera.height
    depth = (p - camera.position) @ camera.forward
    return x, y, depth


def _splat(img, x, y, radius, colour):
    """Draw discs (far ones first: the caller sorts) into img (H, W, 3) uint8 in place."""
    h, w = img.shape[:2]
    r = int(SPLAT_MAX_PX)
    oy, ox = np.mgrid[-r : r + 1, -r : r + 1]
    oy, ox, od = oy.ravel(), ox.ravel(), np.hypot(oy.ravel(), ox.ravel())
    xi = np.round(x).astype(np.int64)[:, None] + ox[None]
    yi = np.round(y).astype(np.int64)[:, None] + oy[None]
    keep = (od[None] <= radius[:, None]) & (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
    cols = np.broadcast_to(np.asarray(colour, np.uint8)[:, None, :], keep.shape + (3,))
    img[yi[keep], xi[keep]] = cols[keep]  # repeated pixels: the last (nearest) splat wins


def voxel_view(gi, camera, cascade: int, channel: str, exposure: float) -> np.ndarray:
    from ..trace.voxel_march import trace_rays

    dirs = camera.pixel_directions().reshape(-1, 3).astype(np.float64)
    orig = np.broadcast_to(camera.position, dirs.shape)
    c = int(min(max(cascade, 0), gi.voxels.cascades - 1))
    out = trace_rays(gi.voxels, orig, dirs, gi._sky_map, t_max=1e4, start_cascade=c)
    h, w = camera.height, camera.width
    if channel == "alpha":  # 1 - transmittance, shaded by the hit distance (nearer brighter) to show shapes
        a = np.clip(1.0 - out[:, 3], 0.0, 1.0)
        t = np.where(np.isfinite(out[:, 4]), out[:, 4], 0.0)
        shade = 0.35 + 0.65 * np.exp(-t / (8.0 * gi.voxels.clipmap.cell_sizes[c] * 4))
        g = (a * shade).reshape(h, w)
        return np.round(np.repeat(g[..., None], 3, axis=2) * 255).astype(np.uint8)
    return tonemap(out[:, :3].reshape(h, w, 3).astype(np.float32), exposure)


def probe_view(
    gi,
    camera,
    base: np.ndarray,
    gbuffer,
    cascade: int,
    colour_by: str,
    exposure: float,
    max_splats: int = 6000,
) -> np.ndarray:
    """Probes of ``cascade`` in view, not hidden behind the g-buffer's surfaces, splatted over a dimmed ``base``."""
    vol = gi.probes
    cm = vol.clipmap
    c = int(min(max(cascade, 0), cm.cascades - 1))
    res = cm.resolution
    ids = np.stack(np.meshgrid(*[np.arange(n) for n in res], indexing="ij"), axis=-1).reshape(-1, 3)
    world = cm.origins[c] + np.mod(ids - cm.origins[c], res)  # storage index -> world cell (toroidal)
    pos = (world + 0.5) * cm.cell_sizes[c]
    wgt = vol.weight[c].reshape(-1)
    x, y, d = project(camera, pos)
    h, w = camera.height, camera.width
    inside = (d > camera.near) & (x >= 0) & (x < w) & (y >= 0) & (y < h) & (wgt != WEIGHT_EMPTY)
    if gbuffer is not None and gbuffer.depth is not None and np.any(inside):
        xi = np.clip(x.astype(np.int64), 0, w - 1)
        yi = np.clip(y.astype(np.int64), 0, h - 1)
        # the probes that shade what is seen: within PROBE_NEAR_CELLS cells in front of (or just behind) the
        # visible surface at their pixel (the free-space probes in front of it would hide it)
        gd = gbuffer.depth[yi, xi]
        inside &= (d <= gd + 0.5 * cm.cell_sizes[c]) & (d >= gd - PROBE_NEAR_CELLS * cm.cell_sizes[c])
    sel = np.flatnonzero(inside)
    if len(sel) > max_splats:  # nearest first
        sel = sel[np.argsort(d[sel])[:max_splats]]
    sel = sel[np.argsort(-d[sel])]  # far to near
    img = (base.astype(np.float32) * 0.35).astype(np.uint8)
    if len(sel) == 0:
        return img
    focal = h / (2 * np.tan(np.radians(camera.fov_deg) / 2))
    radius = np.clip(0.18 * cm.cell_sizes[c] * focal / d[sel], 1.0, SPLAT_MAX_PX)
    if colour_by == "weight":
        wv = wgt[sel].astype(np.float32)
        t = np.clip(
            np.log(np.maximum(wv, 1.0)) / np.log(WEIGHT_CONVERGED), 0, 1
        )  # log: most weights are small
        col = np.stack([255 * (1 - t), 255 * t, 60 + 0 * t], axis=1)
        col[wgt[sel] == WEIGHT_BURIED] = (90, 90, 90)
    elif colour_by == "queue":
        col = np.full((len(sel), 3), 70.0)
        radius = np.minimum(radius, 2.0)
        key = {tuple(v): k for k, v in enumerate(ids[sel].tolist())}
        for q, traced in gi.stats.traced.items():
            if q not in QUEUE_COLOURS or len(traced) == 0:
                continue
            for row in np.asarray(traced):
                if int(row[0]) != c:
                    continue
                k = key.get((int(row[1]), int(row[2]), int(row[3])))
                if k is not None:
                    col[k] = QUEUE_COLOURS[q]
                    radius[k] = max(radius[k], 4.0)
        order = np.argsort((col[:, 0] != 70.0) * 1.0, kind="stable")  # traced ones drawn last (on top)
        sel, col, radius = sel[order], col[order], radius[order]
    else:
        faces = decode_rgb9e5_array(vol.faces[c].reshape(-1, 6)[sel]).reshape(len(sel), 6, 3).mean(axis=1)
        col = tonemap((faces * (0.5 / np.pi)).reshape(1, -1, 3).astype(np.float32), exposure)[0].astype(
            np.float32
        )
    _splat(img, x[sel], y[sel], radius, col.astype(np.uint8))
    return img


def cascade_view(gi, base: np.ndarray, gbuffer) -> np.ndarray:
    """The finest irradiance cascade holding each surface pixel, tinted over ``base``, borders in white."""
    cm = gi.probes.clipmap
    h, w = gbuffer.shape
    idx = np.full((h, w), -1, np.int64)
    mask = gbuffer.mask
    p = gbuffer.world_position()[mask]
    level = np.full(len(p), cm.cascades, np.int64)
    for c in reversed(range(cm.cascades)):
        lo, hi = cm.bounds(c)
        margin = cm.cell_sizes[c]
        level[np.all((p >= lo + margin) & (p < hi - margin), axis=1)] = c
    idx[mask] = level
    tint = np.vstack([CASCADE_TINTS, [(40, 40, 40)] * 8])[np.clip(idx, 0, None)]
    out = base.astype(np.float32) * 0.65 + tint * 0.35
    out[~mask] = base[~mask]
    edge = np.zeros((h, w), bool)
    edge[:, 1:] |= (idx[:, 1:] != idx[:, :-1]) & (idx[:, 1:] >= 0) & (idx[:, :-1] >= 0)
    edge[1:, :] |= (idx[1:, :] != idx[:-1, :]) & (idx[1:, :] >= 0) & (idx[:-1, :] >= 0)
    edge[:, :-1] |= edge[:, 1:]
    out[edge] = 255
    return out.astype(np.uint8)


def gbuffer_view(gi, gbuffer, channel: str, exposure: float) -> np.ndarray:
    gb = gbuffer
    mask = gb.mask
    h, w = gb.shape
    if channel == "albedo":
        from ..scene.texture import linear_to_srgb

        return np.round(linear_to_srgb(np.clip(gb.albedo, 0, 1)) * 255).astype(np.uint8)
    if channel == "normal":
        return np.round(np.where(mask[..., None], gb.normal * 0.5 + 0.5, 0) * 255).astype(np.uint8)
    if channel == "depth":
        d = np.where(mask, gb.depth, np.nan)
        lo, hi = np.nanpercentile(d, [1, 99]) if np.any(mask) else (0, 1)
        t = np.where(
            mask,
            1
            - np.clip(
                (np.log(np.maximum(d, 1e-3)) - np.log(max(lo, 1e-3)))
                / max(np.log(max(hi, 1e-3)) - np.log(max(lo, 1e-3)), 1e-6),
                0,
                1,
            ),
            0,
        )
        return np.round(np.repeat(t[..., None], 3, axis=2) * 255).astype(np.uint8)
    if channel == "position":
        p = gb.world_position()
        return np.round(np.where(mask[..., None], np.mod(p, 4.0) / 4.0, 0) * 255).astype(np.uint8)
    if channel == "direct":
        e = gb.direct_irradiance if gb.direct_irradiance is not None else np.zeros((h, w, 3), np.float32)
        return tonemap(e * np.float32(0.5 / np.pi), exposure)
    if channel == "indirect":
        e = np.zeros((h, w, 3), np.float32)
        if np.any(mask):
            e[mask] = gi.irradiance(gb.world_position()[mask], gb.normal[mask])
        return tonemap(e * np.float32(0.5 / np.pi), exposure + 0.5)  # half a stop brighter: it is dimmer
    if channel == "object_id":
        oid = gb.object_id.astype(np.uint64)
        hsh = (oid * np.uint64(2654435761)) & np.uint64(0xFFFFFF)
        rgb = np.stack([(hsh >> np.uint64(s)) & np.uint64(255) for s in (0, 8, 16)], axis=-1).astype(np.uint8)
        rgb[~mask] = 0
        return rgb
    raise ValueError(f"unknown g-buffer channel {channel!r}; choose one of {GBUFFER_CHANNELS}")


def feedback_view(gi, camera, base: np.ndarray, gbuffer) -> np.ndarray:
    pts = getattr(gi.stats, "feedback_points", None)
    img = (base.astype(np.float32) * 0.45).astype(np.uint8)
    if pts is None or len(pts) == 0:
        return img
    x, y, d = project(camera, pts)
    h, w = camera.height, camera.width
    ok = (d > camera.near) & (x >= 0) & (x < w) & (y >= 0) & (y < h)
    xi, yi = x[ok].astype(np.int64), y[ok].astype(np.int64)
    if gbuffer is not None:  # samples of the GI's (slightly older) frame hidden behind this frame's surfaces
        vis = d[ok] <= gbuffer.depth[yi, xi] * 1.02 + 0.3
        xi, yi = xi[vis], yi[vis]
    dots = (0, 1) if w >= 640 else (0,)
    for dy in dots:
        for dx in dots:
            img[np.clip(yi + dy, 0, h - 1), np.clip(xi + dx, 0, w - 1)] = (255, 230, 40)
    return img
