"""Relighting g-buffer samples for the feedback loop (seed: "For each stochastically selected g-buffer
pixel, we lit it, using its albedo, normal and position with both direct light and Indirect irradiance map").

    L_o = albedo / pi * (E_direct + E_indirect) + emission

(E_indirect left out when the lighting carries no irradiance volume: with config.bounce_at_hit the voxels keep
direct light only and probe rays add the bounce at their hit.) E_indirect always comes from the irradiance volume's one sampler. E_direct comes from the g-buffer when the
renderer measured it (shadow-mapped sun + punctual lights, exactly what the user sees); otherwise it is
computed here with shadow rays through the voxels (clipgi.voxels.lighting.surface_irradiance). Area lights
(clipgi.trace.area_light) are never in the renderer's direct light: with ``args.area_v`` set they are
computed here with voxel shadow rays; GI passes none and adds them itself when config.area_light_shadows is
"triangles" (exact shadows). Their emission is left out of ``emission`` by the caller (GI), so it is not
counted twice.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import balanced_index, jit, pjit, prange
from .clipmap import finest_cascade
from .probes.nudge import NUDGE_DIRECTIONS
from .probes.sampling import sample_irradiance, visibility_mode, visibility_start
from .trace.area_light import area_light_irradiance, receiver_shift
from .voxels.lighting import SHADOW_IO_COLUMNS, SHADOW_TRACE, LightingArgs, surface_irradiance
from .voxels.windows import NO_BOXES, NO_PLANES, NO_SPANS

INV_PI = 1.0 / math.pi


@jit
def surface_area_light(px, py, pz, nx, ny, nz, alpha, origins, cell_sizes, res, cutoff, area_v, area_n, area_l,
                       area_rays, area_backoff):
    """Area-light irradiance at a surface point: shadow rays start where the point leaves its own surface's
    voxels (the sampler's visibility start)."""
    sx, sy, sz = visibility_start(px, py, pz, nx, ny, nz, alpha, origins, cell_sizes, res)
    c = finest_cascade(sx, sy, sz, origins, cell_sizes, res, 0.0)
    su, sv = receiver_shift(px, py, pz, cell_sizes[max(c, 0)])
    return area_light_irradiance(px, py, pz, nx, ny, nz, sx, sy, sz, c, area_v, area_n, area_l, area_rays, su, sv,
                                 alpha, origins, cell_sizes, res, cutoff, area_backoff)


@jit
def relight_sample(px, py, pz, nx, ny, nz, ar, ag, ab, er_d, eg_d, eb_d, have_direct, alpha, origins, cell_sizes,
                   res, sun_dir, sun_e, light_pos, light_intensity, light_range, light_radius, spot_dir,
                   spot_cos_inner, spot_cos_outer, light_grid, faces, weight, nudge, probe_origins, probe_cell_sizes,
                   probe_res, sky_cube, normal_bias, fade_xz, fade_y, cutoff, shadow_bias, nudge_min, area_v,
                   area_n, area_l, area_rays, area_backoff, vis_mode, use_indirect, shadow_io):
    """Outgoing Lambertian radiance (without emission) of one surface sample; ``vis_mode``: the irradiance
    sampler's visibility mode (clipgi.probes.sampling VIS_*); ``use_indirect`` False: direct light only (the
    voxels' part when probe rays add the bounce at their hit, config.bounce_at_hit)."""
    if have_direct:
        er, eg, eb = er_d, eg_d, eb_d
        if use_indirect:
            ir, ig, ib = sample_irradiance(px, py, pz, nx, ny, nz, faces, weight, nudge, probe_origins,
                                           probe_cell_sizes, probe_res, sky_cube, normal_bias, fade_xz, fade_y,
                                           vis_mode, alpha, origins, cell_sizes, res, cutoff, nudge_min,
                                           NUDGE_DIRECTIONS, NO_PLANES, NO_SPANS, NO_BOXES)
            er, eg, eb = er + ir, eg + ig, eb + ib
        if area_v.shape[0] > 0:
            lr, lg, lb = surface_area_light(px, py, pz, nx, ny, nz, alpha, origins, cell_sizes, res, cutoff, area_v,
                                            area_n, area_l, area_rays, area_backoff)
            er, eg, eb = er + lr, eg + lg, eb + lb
    else:
        c = finest_cascade(px, py, pz, origins, cell_sizes, res, 0.0)
        if c < 0:
            c = origins.shape[0] - 1
        er, eg, eb = surface_irradiance(px, py, pz, nx, ny, nz, c, cell_sizes[c], alpha, origins, cell_sizes, res,
                                        sun_dir, sun_e, light_pos, light_intensity, light_range, light_radius,
                                        spot_dir, spot_cos_inner, spot_cos_outer, light_grid, faces, weight, nudge,
                                        probe_origins, probe_cell_sizes, probe_res, sky_cube, use_indirect, normal_bias,
                                        fade_xz, fade_y, cutoff, shadow_bias, nudge_min, area_v, area_n, area_l,
                                        area_rays, area_backoff, False, vis_mode, SHADOW_TRACE, shadow_io, 0)
    return ar * INV_PI * er, ag * INV_PI * eg, ab * INV_PI * eb


@pjit
def relight_samples_kernel(pos, nrm, alb, emi, direct, have_direct, alpha, origins, cell_sizes, res, sun_dir, sun_e,
                           light_pos, light_intensity, light_range, light_radius, spot_dir, spot_cos_inner,
                           spot_cos_outer, light_grid, faces, weight, nudge, probe_origins, probe_cell_sizes, probe_res,
                           sky_cube, normal_bias, fade_xz, fade_y, cutoff, shadow_bias, nudge_min, area_v, area_n,
                           area_l, area_rays, area_backoff, vis_mode, use_indirect, shadow_io, out):
    for j in prange(pos.shape[0]):
        i = balanced_index(j, pos.shape[0])  # scanline-ordered samples cost unevenly along the image
        r, g, b = relight_sample(pos[i, 0], pos[i, 1], pos[i, 2], nrm[i, 0], nrm[i, 1], nrm[i, 2], alb[i, 0],
                                 alb[i, 1], alb[i, 2], direct[i, 0], direct[i, 1], direct[i, 2], have_direct, alpha,
                                 origins, cell_sizes, res, sun_dir, sun_e, light_pos, light_intensity, light_range,
                                 light_radius, spot_dir, spot_cos_inner, spot_cos_outer, light_grid, faces, weight, nudge,
                                 probe_origins, probe_cell_sizes, probe_res, sky_cube, normal_bias, fade_xz, fade_y,
                                 cutoff, shadow_bias, nudge_min, area_v, area_n, area_l, area_rays, area_backoff,
                                 vis_mode, use_indirect, shadow_io)
        out[i, 0] = r + emi[i, 0]
        out[i, 1] = g + emi[i, 1]
        out[i, 2] = b + emi[i, 2]


def relight_samples(voxels, args: LightingArgs, positions, normals, albedo, emission, direct=None,
                    visibility: str = "voxels") -> np.ndarray:
    """Relit radiance (N, 3) of g-buffer samples; ``direct`` (N, 3) W/m^2 or None (computed with voxel
    shadow rays). ``args`` carries the irradiance volume (lighting_args(..., irradiance=volume, sky_cube)) for
    albedo / pi (E_direct + E_indirect); without one (args.use_indirect False) the result is albedo / pi E_direct,
    the voxels' part when probe rays add the bounce at their hit (config.bounce_at_hit).
    ``visibility``: how the irradiance volume's sampler weights probes by visibility, "voxels" (transmittance
    segments) or "plane" (the tangent-plane test only): clipgi.probes.sampling, config.feedback_visibility."""
    mode = visibility_mode(visibility)
    p = np.ascontiguousarray(positions, np.float64)
    n = np.ascontiguousarray(normals, np.float64)
    a = np.ascontiguousarray(albedo, np.float64)
    e = np.ascontiguousarray(emission, np.float64)
    for name, arr in (("positions", p), ("normals", n), ("albedo", a), ("emission", e)):
        if arr.ndim != 2 or arr.shape != (len(p), 3):
            raise ValueError(f"{name} must have shape ({len(p)}, 3), got {arr.shape}")
    have = direct is not None
    d = np.ascontiguousarray(direct, np.float64) if have else np.zeros((len(p), 3))
    _, alpha, origins, cell_sizes, res = voxels.kernel_args()
    out = np.zeros((len(p), 3), np.float64)
    if len(p):
        relight_samples_kernel(p, n, a, e, d, have, alpha, origins, cell_sizes, res, args.sun_dir,
                               args.sun_irradiance, args.light_pos, args.light_intensity, args.light_range,
                               args.light_radius, args.spot_dir, args.spot_cos_inner, args.spot_cos_outer, args.light_grid,
                               args.faces, args.weight, args.nudge, args.probe_origins, args.probe_cell_sizes, args.probe_res,
                               args.sky_cube, args.normal_bias, args.fade_xz, args.fade_y,
                               args.transmittance_cutoff, args.shadow_bias, args.nudge_min, args.area_v,
                               args.area_n, args.area_l, args.area_rays, args.area_backoff, mode,
                               bool(args.use_indirect), np.zeros((1, SHADOW_IO_COLUMNS)), out)
    return out.astype(np.float32)


@pjit
def surface_area_irradiance_kernel(pos, nrm, alpha, origins, cell_sizes, res, cutoff, area_v, area_n, area_l,
                                   area_rays, area_backoff, out):
    for i in prange(pos.shape[0]):
        r, g, b = surface_area_light(pos[i, 0], pos[i, 1], pos[i, 2], nrm[i, 0], nrm[i, 1], nrm[i, 2], alpha, origins,
                                     cell_sizes, res, cutoff, area_v, area_n, area_l, area_rays, area_backoff)
        out[i, 0], out[i, 1], out[i, 2] = r, g, b


def surface_area_irradiance(voxels, args: LightingArgs, points, normals) -> np.ndarray:
    """Direct irradiance (N, 3) float64 from the area lights at surface points (unit normals), shadow rays
    through the voxels from where each point leaves its own surface's voxels (as the sampler's visibility)."""
    p = np.ascontiguousarray(points, np.float64)
    n = np.ascontiguousarray(normals, np.float64)
    out = np.zeros((len(p), 3), np.float64)
    if len(p) and args.area_v.shape[0]:
        _, alpha, origins, cell_sizes, res = voxels.kernel_args()
        surface_area_irradiance_kernel(p, n, alpha, origins, cell_sizes, res, args.transmittance_cutoff, args.area_v,
                                       args.area_n, args.area_l, args.area_rays, args.area_backoff, out)
    return out
