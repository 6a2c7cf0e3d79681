"""Every knob of the GI system, and the ``low`` / ``medium`` / ``high`` presets.

Numbers come from the seed talk ("Lighting in Enlisted", GDC 2019) and the notes on its original
implementation (``../shared/notes/original-implementation.md``); each field says where. Nothing else in
clipgi hard-codes a GI parameter: pass overrides to ``GI(scene, quality, **overrides)`` by field name,
e.g. ``GI(scene, "medium", voxel_cell_size=0.01, probe_cell_size=0.02)``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from .validation import check_int, check_number

PRESETS = ("low", "medium", "high")
MAX_RESOLUTION = 1024  # cells per axis of a clipmap cascade (1024^3 is already 1 G cells: more is a typo)
MAX_GBUFFER_SIDE = 16384  # pixels (clipgi.scene.camera.MAX_SIDE)
MAX_CASCADES = 8
UNIT = (0.0, 1.0, False, False)  # [0, 1]
POSITIVE = (0.0, None, True, False)  # > 0
NONNEGATIVE = (0.0, None, False, False)  # >= 0
AT_LEAST_ONE = (1, None, False, False)
# The valid range of each numeric field, (lo, hi, lo_open, may_be_inf); GIConfig checks every field's type
# (int / float / bool) and, for the fields named here, its range.
FIELD_RANGES = {
    **{n: (1, MAX_CASCADES, False, False) for n in ("voxel_cascades", "probe_cascades")},
    **{n: AT_LEAST_ONE for n in ("voxel_ratio", "probe_ratio", "ray_group_size", "bounce_ray_stride", "rays_initial",
                                 "rays_intersecting", "rays_free", "rays_new_probe", "rays_teleport_first",
                                 "refill_chunks_per_cascade", "voxel_texture_max_size",
                                 "light_grid_max_cells", "fog_samples")},
    **{n: NONNEGATIVE for n in ("voxel_scroll_cells", "probe_scroll_cells", "queue_initial", "queue_intersecting",
                                "queue_free", "teleport_bounce_passes", "teleport_gather_passes", "ray_budget", "feedback_pixels",
                                "area_light_max_triangles", "area_light_shadow_rays",
                                "refill_chunks_per_frame", "background_probes_per_frame", "background_voxel_slabs",
                                "voxel_geometry_cache_triangles", "area_light_backoff_cells",
                                "area_light_shadow_offset", "border_fade_cells_xz", "border_fade_cells_y",
                                "normal_bias_cells", "edit_reach", "probe_nudge_min_voxels", "probe_nudge_max_voxels",
                                "probe_buried_voxels", "probe_brightness_floor", "probe_intersect_margin_cells",
                                "probe_occlusion_cells", "voxel_shadow_bias_cells", "feedback_push_cells",
                                "light_change_retrace_passes", "light_change_retrace_max")},
    **{n: POSITIVE for n in ("voxel_cell_size", "probe_cell_size", "max_distance", "teleport_distance",
                             "light_grid_cell_ranges")},
    "probe_ray_hop_cells": (0.0, None, True, True),  # > 0, inf = never hop
    **{n: UNIT for n in ("transmittance_cutoff", "probe_blend_min", "probe_blend_extra", "feedback_coarse_fraction",
                         "feedback_alpha_blend", "feedback_color_blend", "feedback_color_blend_extra",
                         "alpha_transparent_cap", "probe_nudge_alpha", "probe_buried_fraction")},
}
AREA_LIGHT_SHADOWS = ("triangles", "voxels")
SUN_SHADOW_SAMPLES = (1, 4)  # exact sun rays per voxel face (clipgi.voxels.lighting.SUN_SAMPLE_OFFSETS)
FEEDBACK_VISIBILITY = ("voxels", "plane")  # clipgi.probes.sampling.VISIBILITY_MODES
FRAME_PIPELINES = ("numpy", "gpu")  # GIConfig.frame_pipeline
TRACE_MODES = ("voxels", "triangles")  # what probe rays hit (GIConfig.trace)
RENDER_BACKENDS = ("auto", "gl", "embree")  # GIConfig.render_backend (clipgi.render.context.RENDER_BACKENDS)


@dataclass(frozen=True)
class GIConfig:
    # --- scene voxel clipmap (seed: "Each cascade is 128x64x128, cell 0.25 m * 3^i (0.5 m on low-end)")
    voxel_resolution: tuple[int, int, int] = (128, 64, 128)  # (x, y, z), y up
    voxel_cell_size: float = 0.25  # metres, finest cascade
    voxel_cascades: int = 3
    voxel_ratio: int = 3  # cell size ratio between cascades (the talk: 3; the shipped code: 2)
    voxel_scroll_cells: int = 4  # the scene moves once the camera is this many voxels off centre (notes)
    # --- irradiance clipmap (seed: "~64x32x64, cell 0.45 m * 3^i (0.9 m on low-end)")
    probe_resolution: tuple[int, int, int] = (64, 32, 64)
    probe_cell_size: float = 0.45
    probe_cascades: int = 3
    probe_ratio: int = 3
    probe_scroll_cells: int = 2  # notes: "moves when the camera has moved 2 probes"
    # --- probe queues (seed slide "computation queues"; notes "Rays and queues")
    rays_initial: int = 256  # never-computed probes: fast, lower quality
    queue_initial: int = 4096
    rays_intersecting: int = 1024  # probes whose cell holds geometry
    queue_intersecting: int = 512
    rays_free: int = 1024  # free-space probes (for dynamic objects, volumetrics)
    queue_free: int = 128
    rays_new_probe: int = 64  # notes: new cascade-intersecting / coarsest probes trace 64 rays at once
    # the teleport's first irradiance pass (GI._teleport (2)) only lights the voxels of its second bounce, each
    # voxel averaging several probes: every probe traces this many rays (the notes' 64: 9.3 s of a 9.9 s first
    # frame at medium in the village)
    rays_teleport_first: int = 16
    # with bounce_at_hit, this many more teleport passes over the probes near geometry (rays_teleport_first rays)
    # before the last one: each adds a bounce everywhere, seen or not, before the first frame. With the voxel
    # tracer (zdm2, compact clipmaps, 32 frames) 0 -> 2 passes read 56.8 -> 45.9 %, first frame 3.2 -> 6.8 s: off
    # at low. With exact hits (medium, high), `clipgi compare`, 0 / 2 / 4 / 6 passes: zdm2 40.9 / 25.2 / 20.2 /
    # 18.4 % (E / E_ref 0.64 / 0.81 / 0.86 / 0.88), living room 21.7 / 16.7 / 16.4, thin-wall room 24.9 / 19.1 /
    # 18.6, Veach 32.1 / 26.3 / 24.7 (E / E_ref 0.97 / 1.09 / 1.12), Cornell box 8.0 / - / 7.7, breakfast room
    # 31.5 / - / 32.7, village 2.1 / - / 2.1. Cost: the first frame (the village at medium, busy host) 9.0 -> 16.6 s
    teleport_bounce_passes: int = 4
    # with bounce_at_hit, after the teleport's last pass: this many Jacobi steps of the bounce over that pass's
    # recorded rays (clipgi.probes.gather), each one more bounce for every probe near geometry without re-tracing.
    # Measured (medium, compact clipmaps): 8 passes reach the furnace value within 1.3 % (tests/test_bounce.py);
    # thin-wall room 31.6 -> 21.3 % with the exact voxel sun, zdm2 57 -> 31 %, first frame +0.3-1.7 s; but where the
    # bounce is already too strong per bounce (the Cornell box, 1.2x Mitsuba's first reflection; zdm2 with the exact
    # sun, 1.3-1.5x) more bounces overshoot (Cornell 9.9 -> 10.3 % in its 10 % harness test): opt-in
    teleport_gather_passes: int = 0
    ray_group_size: int = 64  # 1024 directions traced in groups of 64 (clustered for coherence)
    ray_budget: int = 600_000  # rays per frame across all queues (bounded per-frame cost)
    max_distance: float = 35.0  # metres (notes: maximum trace distance 35 m)
    transmittance_cutoff: float = 0.05  # stop marching below this transmittance (notes)
    # level of detail of probe rays: a ray goes on in the next coarser voxel cascade once it is this many cells
    # of the current one from its probe (notes: the original hops 0 -> 1 -> 2 after ~3 m and ~15 m; 12 cells
    # of 0.25 m is its 3 m). inf (default): only where it leaves the cascade's box. Measured at 12: probe
    # tracing 16 % faster (village medium), but a coarse voxel only partly covers a wall thinner than it, so
    # rays hopping inside rooms leak out: the furnace test's unseen walls reach 0.908 of the analytic value,
    # 0.946 without the hop (tests/test_background_refresh.py).
    # Shadow and visibility rays never hop.
    probe_ray_hop_cells: float = math.inf
    probe_blend_min: float = 0.24  # notes: new = lerp(old, traced, 0.24 + 0.25 / (1 + tag))
    probe_blend_extra: float = 0.25
    # --- bounces (issue 14): True -- the voxels keep direct light (+ emission) and albedo apart, and every probe
    # ray's hit returns direct + albedo / pi x the irradiance volume's current value there, for the face the
    # ray entered (the DDGI recurrence): each probe trace adds a bounce wherever probes are traced, in view or
    # not. False -- the seed's layout: the voxels keep lit colour (direct + the irradiance at fill time), and
    # further bounces come only through the g-buffer feedback of pixels the camera sees. Costs 2 B a voxel
    # (clipgi.voxels.volume: RGB565 albedo, 6.3 MB at medium).
    bounce_at_hit: bool = True
    # the bounce is added to every n-th probe ray of a probe's set (n x its value: the same mean): the irradiance
    # reads at hits are the bounce's whole cost (sets under 256 rays, the teleport's, carry it on every ray:
    # clipgi.probes.update.bounce_weights). `clipgi compare`, medium, 1 -> 4: zdm2 56.8 -> 56.7 %, living room
    # 22.6 -> 22.6, Cornell 9.9 -> 9.8, breakfast 85.1 -> 84.9 (the probes' moving average takes the extra noise);
    # ms / frame zdm2 479 -> 379, living room 347 -> 262, Cornell 199 -> 159
    bounce_ray_stride: int = 4
    # what probe rays hit (seed: "Using HW RT caps to improve quality"): "voxels" -- the DDA through the voxel
    # clipmap (clipgi.trace.voxel_march); "triangles" -- the scene's real triangles through Embree
    # (clipgi.probes.hits: exact hit points and normals, narrow gaps stay open), lit from the voxel under the hit
    # plus the irradiance volume's bounce there. Needs bounce_at_hit. Medium and high hit the triangles: the
    # coarse voxels, conservative, are fatter than what they hold, so rays beyond the finest cascade miss the sky
    # and meet lit voxel faces instead (zdm2, medium, voxels: the sky's direct light at the table's points 0.42 of
    # Mitsuba's, the sun's first reflection 1.83x; triangles 1.00 and 1.27x). `clipgi compare`, medium, voxels ->
    # triangles (32 spp images): Cornell 9.9 -> 9.7 %, thin-wall 31.8 -> 24.9, village 3.9 -> 2.0, sunsky village
    # 8.8 -> 5.3, breakfast 60.8 -> 30.4, Veach 88.9 -> 76.2; worse: living room 20.8 -> 22.0, zdm2 35.0 -> 46.8
    # (E / E_ref 0.78 -> 0.58: its two errors no longer cancel, and it lacks bounces); GI update, paired: 1.20x
    # the seed layout at medium (low 1.28x: low keeps the voxels).
    trace: str = "triangles"
    # --- g-buffer feedback (seed: "constantly updated with stochastically chosen 32k g-buffer pixels")
    feedback: bool = True  # False (with bounce_at_hit False: single bounce): the voxels keep their fill-time light
    feedback_pixels: int = 32768
    feedback_coarse_fraction: float = 0.25  # notes: 25 % of samples go to a coarser cascade
    feedback_alpha_blend: float = 0.125  # notes
    feedback_color_blend: float = 0.075  # notes: 0.075 + 0.02 x brightness-difference term
    feedback_color_blend_extra: float = 0.02
    # how the relight of a feedback pixel weights the irradiance volume's probes by visibility
    # (clipgi.probes.sampling): "voxels" -- each probe's trilinear weight times the voxel transmittance from the
    # pixel to it, which keeps light from leaking through walls thinner than a probe cell, but only where walls
    # are at least a voxel thick; "plane" -- no voxel walk, only probes whose rays start behind the pixel's
    # tangent plane are left out (those inside the floor or wall under it). At low's 50 cm voxels a 10-20 cm
    # wall is a voxel of 20-40 % coverage that hides little either way. Measured at low: relight of the same
    # 8,192 village pixels 4.0 -> 2.2 ms; `clipgi compare --all --methods low`, voxels -> plane: irradiance
    # error Cornell 12.0 -> 11.9 %, thin-wall 98.1 -> 98.1, village 6.1 -> 6.1, living room 31.3 -> 31.4, zdm2
    # 72.3 -> 72.3, Veach 72.1 -> 72.1, breakfast 127.0 -> 126.7, leak 756 -> 757 %.
    feedback_visibility: str = "voxels"
    # gi.irradiance / gi.render: a surface point whose visibility walk along its normal ends in solid voxels (the
    # joint of a floor and a wall thinner than a voxel) picks its side of the wall with rays against the real
    # triangles (Embree; clipgi.probes.sampling.resolve_stuck_starts). False: it keeps the stuck start, where every
    # probe is hidden and the outside's light shows along the joints of closed rooms
    sampler_side_rays: bool = True
    alpha_transparent_cap: float = 0.992  # notes: transparent alpha capped; opaque stays opaque
    # --- point and spot lights (clipgi.trace.light_grid): binned into a uniform grid over their ranges, so a voxel,
    # a feedback sample and a pixel evaluate only the lights that reach them -- all of them, where the seed lit new
    # voxels with "the most important lights in the area" (a cap that left most of a street of lamps out).
    # Cell edge = this x the median light range (a point's candidates: the lights whose sphere touches its cell;
    # 0.5 gives about twice the lights that really reach it, each a distance test, no shadow ray)
    light_grid_cell_ranges: float = 0.5
    light_grid_max_cells: int = 1 << 20  # the cells grow until the grid has at most this many (8 MB of offsets)
    # --- area lights (clipgi.scene.area_lights): emissive triangles lit like the sun -- exact polygon
    # irradiance x voxel shadow rays at every lit point -- instead of as emissive voxels, when the scene has at
    # most this many (0 = never: all emission stays in the voxels, as in the seed)
    area_light_max_triangles: int = 64
    area_light_shadow_rays: int = 8  # per triangle and lit point (0: unshadowed)
    # shadow rays stop this far (voxels) before the light's voxel layer: one whole voxel, because the g-buffer
    # feedback thickens a thin emitter seen from its back by a voxel on the other side of its plane (+5 %: off
    # the cell boundary)
    area_light_backoff_cells: float = 1.05
    # which shadow rays light SURFACE points (g-buffer feedback samples, gi.irradiance, gi.render):
    # "triangles" -- exact, against the scene's triangles through Embree (clipgi.trace.embree); "voxels" -- through
    # the voxels, which grow every occluder by up to a cell (at 2.5 cm voxels the Cornell box's short block
    # shadowed the floor strip in front of it that the path tracer lights: mean error 16.6 % -> 10.0 %).
    # Voxel centres (fill, refresh, teleport) always use the voxels.
    area_light_shadows: str = "triangles"
    area_light_shadow_offset: float = 1e-4  # m: exact shadow rays start this far off the surface (+ float32 ulps)
    # the sun's shadow rays at VOXELS (fill, refresh, teleport; clipgi.voxels.lighting): "voxels" -- through the
    # voxels, where a window in a wall thinner than a voxel is a tunnel a voxel deep that cuts a slanting sun's
    # patch (the thin-wall room's floor held half its sun: 47.6 -> 31.6 % with "triangles"); "triangles" -- from the
    # same starts against the real triangles (Embree), voxel_sun_shadow_samples rays across each voxel face (1 or
    # 4), V their visible fraction. Paired on the village: the GI update 1.10x the seed layout at low, 1.02x at medium.
    # Each ray starts on the real surface its voxel holds (a sunlit room moved 13 / 41 cm off the voxel grid, 300
    # frames: 19.3 -> 12.7 %, E / E_ref 1.188 -> 1.113), and with trace "voxels" it also stops in the voxels' closed
    # openings (a 30 cm window at low without a window volume stays closed to the sun as to the probes)
    voxel_sun_shadows: str = "triangles"
    # the area lights' shadow rays at voxels, the same choice: "triangles" opens Veach's ajar door to the main
    # room's voxels lit through it, which the voxels' own shadow rays close. `clipgi compare`, voxels -> triangles:
    # medium (exact hits) Veach 76.4 -> 32.1 % (E / E_ref 0.26 -> 0.97), Cornell box 9.7 -> 8.0 % (0.955 ->
    # 0.979); low Veach 68.6 -> 71.1 % (0.35 -> 0.90), Cornell 11.7 -> 11.5 %. (With medium's old voxel tracer it
    # brightened the Cornell box, whose first reflection there was already 1.2x Mitsuba's: 9.9 -> 10.6 %.)
    voxel_area_light_shadows: str = "triangles"
    # point and spot lights at voxels, the same choice: "voxels" -- I cos / d^2 from the voxel's centre, shadowed
    # through the voxels; "triangles" -- from the real surface the voxel holds (surface_starts), shadowed against
    # the real triangles, one ray per light in range. The centre lies up to half a voxel behind the surface and the
    # voxel shadow ray starts in the wall's protruding voxels: a closed lamp-lit room's wall voxels held 0.76-0.93
    # of the lamp's light on the real walls (docs/interiors-log.md, session 14)
    voxel_punctual_light_shadows: str = "triangles"
    voxel_sun_shadow_samples: int = 4
    # --- rendering (notes "Rendering": border fades, normal-biased trilinear)
    border_fade_cells_xz: float = 10.0
    border_fade_cells_y: float = 4.0
    normal_bias_cells: float = 0.2
    # --- light changes (sun, sky, lights) re-voxelize the clipmaps spread over frames: each cascade in this
    # many slabs, this many slabs per frame (0 = all at once)
    refill_chunks_per_cascade: int = 8
    refill_chunks_per_frame: int = 4
    # --- background refresh (not in the seed): what the camera never sees is never refreshed by the view-driven
    # queues and the g-buffer feedback, so it keeps the 2-bounce light of the teleport -- a closed box of albedo
    # 0.5 lit by its walls stayed at 0.88 of its analytic irradiance, Veach's room behind its door at 0.08.
    # Each frame, round-robin over the finest cascade: this many probes near geometry are traced with
    # rays_initial rays (out of view too), and one of this many slabs (cut along x) is re-voxelized and lit
    # with the current irradiance (0 = off: the seed's behaviour)
    background_probes_per_frame: int = 128
    background_voxel_slabs: int = 32
    # --- scene edits: probes this far (metres) around an edited box are re-traced soon (light floods in / out)
    edit_reach: float = 10.0
    # ... of which those this close (metres) lose their history at once and wait in the initial ("fast") queue;
    # the rest keep their values at the least converged blended weight (WEIGHT_VALID: favoured, blended fastest).
    # All 10 m at once sent ~21 k village probes to a queue of ~100 a frame (low), the ones at the edit among them.
    edit_fast_reach: float = 3.0
    # (beyond it, out to edit_reach, the probes under cover -- a voxel column up and one down each block the sky,
    # GI._under_cover -- join the re-trace list below: their light comes by bounces, which build up one a trace)
    # ... and those (under cover within edit_reach, or in the edit's sun shadow) are then re-traced this many times more,
    # this many a frame with rays_initial rays, outside the queues: with the bounce at the hit each pass adds a
    # bounce, which the queues gave them only every few seconds (the opened sunlit room read 77 % of its new
    # light after 30 frames). 0 = off
    edit_retrace_passes: int = 6
    edit_retrace_per_frame: int = 512
    # ... each pass's trace replaces the probe's values instead of blending into them, as the teleport's bounce
    # passes do: blended at 0.24-0.3 a trace, six passes moved the opened room only about half of the way the bounce
    # recurrence asks (81.7 % of its new light after 30 frames; replaced: 91.7 %, 90 % at frame 24). Geometry
    # edits only: a light change's passes blend
    edit_retrace_replace: bool = True
    edit_retrace_max: int = 2048  # the nearest this many to the camera (a pass over all ~10^4 took ~20 frames)
    # --- light changes (sun, sky, lights): the light_change_retrace_max probes in view nearest the camera (the
    # frame's frustum and depth, as the queues see them) take the new light at their next trace (GI.
    # _light_change_probes) and are re-traced this many times through the edit re-trace (edit_retrace_per_frame
    # a frame, rays_initial rays). The queues alone re-trace a free-air probe every few seconds: a sun moved from
    # 30 to 60 degrees over open ground had moved the light the ground bounces 9 % of the way after 30 frames.
    # 0 = off (the seed: a sky change only lowers every weight)
    light_change_retrace_passes: int = 3
    light_change_retrace_max: int = 4096
    # ... and, when True, every computed probe's values are first scaled per channel by the ratio of the scene's
    # horizontal irradiance (the sun on a level plane + the sky's upward face) after / before the change, within
    # [1/1024, 1024] (GI._rescale_probes): a prior until each probe is traced again -- exact for open ground under
    # sun and sky, a guess indoors and near lamps. For light that changes faster than the queues re-trace (a day
    # in a few hundred frames: clipgi.daycycle's night kept 44 % of the afternoon's light in the probes after 48
    # frames at medium). False (default): the seed's values kept
    light_change_rescale: bool = False
    # ... and the sun's light on the voxels changes in the edit's shadow: the edited box swept away from the sun
    # down to the scene's floor, at most this many metres (0 = the box only), is re-voxelized with it (and its
    # probes re-traced). Without it a wall blown out left the floor behind it shadowed in the voxels until the
    # feedback and the background refresh found it: the closed thin-wall room opened read 3.3 W/m^2 inside
    # after 3 frames and 7.5 after 60, still rising.
    edit_shadow_reach: float = 30.0
    # --- teleport: camera jumps farther than this (metres; None = the finest voxel cascade's half extent)
    teleport_distance: float | None = None
    # --- g-buffer the GI renders for itself when none is handed in
    gbuffer_size: tuple[int, int] = (320, 180)
    # --- the renderer the GI makes for itself (its g-buffers, GI.render) when none is handed in: "auto" -- OpenGL
    # (moderngl, EGL headless) where a context can be made, else -- said once, with the packages to install -- the
    # CPU renderer, which ray-casts the g-buffer with Embree and shadows the sun with shadow rays
    # (clipgi.render.embree_renderer); CLIPGI_NO_GL=1 in the environment makes "auto" choose the CPU without
    # trying OpenGL. "gl": OpenGL or an error; "embree": always the CPU renderer. Measured against the GL
    # g-buffer in tests/test_no_gl.py (README "No OpenGL")
    render_backend: str = "auto"
    # --- how GI.render composes the displayed frame: "numpy" reads the float g-buffers back and samples the
    # irradiance with numba (clipgi.render.shading); "gpu" samples it in the fragment shader from 3-D textures
    # updated in place (clipgi.render.irradiance_textures, clipgi.render.compose) and reads back the image only
    frame_pipeline: str = "numpy"
    # ... with "gpu": the irradiance sampled once per 2x2 pixels and upsampled depth / normal aware (compose.py)
    half_res_lighting: bool = False
    # ... and the weather's height fog on it (clipgi.render.fog): in-scatter segments of equal optical depth per
    # pixel ray, each reading the probes' irradiance in the air at its middle (6 trilinear lookups). Exact for
    # any count where the light along the ray is uniform; 4 follows the light from a sunlit street into shade
    fog_samples: int = 4
    # --- probe tracing details (engineer B; notes "Ray marching", "Choosing probes", "Convergence weights")
    probe_nudge_alpha: float = 0.5  # a probe centre in a voxel at least this opaque is nudged out (notes)
    probe_nudge_min_voxels: float = 0.25  # notes: "nudged out 0.25-1.25 voxels"
    probe_nudge_max_voxels: float = 1.25
    probe_buried_fraction: float = 0.97  # this share of rays blocked within probe_buried_voxels: buried
    probe_buried_voxels: float = 1.5
    # exact hits (trace "triangles"): a nudged probe's rays start just in front of the real surface between its
    # voxel nudge point and its centre, or at its centre (clipgi.probes.hits.exact_origins); False: at the nudge point
    probe_exact_origins: bool = True
    probe_brightness_floor: float = 1e-3  # W/m^2: relative face difference of darker probes uses this
    probe_intersect_margin_cells: float = 0.5  # "intersecting" = geometry within the probe's trilinear support
    probe_occlusion_cells: float = 2.0  # a probe this many probe cells behind the depth buffer is occluded
    probe_ray_rotation: bool = False  # rotate the whole direction set per frame (notes: fixed, not rotated)
    # the sky control variate (clipgi.probes.update): each traced face adds the ray set's quadrature error on
    # the open sky (exact cube - fixed-direction sum) times the probe's sky visibility on that face, so a probe
    # in free air gets the sky's exact integral at any ray count. Off: 16 rays (the teleport's first pass) read
    # a low sun's peaked sky -11 .. +8 % on the upward face (the open ground's E_up)
    probe_sky_control_variate: bool = True
    # --- voxel scene details (engineer A; seed "Initial scene fill", notes "Voxel scene", "G-buffer feedback")
    voxel_shadow_bias_cells: float = 0.25  # voxel lighting: shadow rays start this far past the voxel's face
    voxel_texture_max_size: int = 256  # textures are box-downsampled to this for voxelization (voxels >> texels)
    voxel_geometry_cache_triangles: int = 4_000_000  # LRU bound of cached world-space triangles
    feedback_push_cells: float = 0.25  # feedback: the pixel is pushed this far (voxels) inside its surface

    def __post_init__(self):
        self._check_types_and_ranges()
        for name in ("voxel_resolution", "probe_resolution"):
            v = getattr(self, name)
            try:
                r = tuple(check_int(x, name, lo=4, hi=MAX_RESOLUTION) for x in v)
            except (TypeError, ValueError):
                r = ()
            if len(r) != 3 or any(x % 2 for x in r):
                raise ValueError(f"{name} must be 3 even integers in [4, {MAX_RESOLUTION}], got {v!r}")
            object.__setattr__(self, name, r)
        try:
            g = tuple(check_int(x, "gbuffer_size", lo=1, hi=MAX_GBUFFER_SIDE) for x in self.gbuffer_size)
        except (TypeError, ValueError):
            g = ()
        if len(g) != 2:
            raise ValueError(f"gbuffer_size must be (width, height), 2 integers in [1, {MAX_GBUFFER_SIDE}], "
                             f"got {self.gbuffer_size!r}")
        object.__setattr__(self, "gbuffer_size", g)
        if self.probe_nudge_max_voxels < self.probe_nudge_min_voxels:
            raise ValueError(f"probe_nudge_max_voxels ({self.probe_nudge_max_voxels:g}) must be >= "
                             f"probe_nudge_min_voxels ({self.probe_nudge_min_voxels:g})")
        if self.feedback_visibility not in FEEDBACK_VISIBILITY:
            raise ValueError(f"feedback_visibility must be one of {FEEDBACK_VISIBILITY}, "
                             f"got {self.feedback_visibility!r}")
        if self.frame_pipeline not in FRAME_PIPELINES:
            raise ValueError(f"frame_pipeline must be one of {FRAME_PIPELINES}, got {self.frame_pipeline!r}")
        if self.render_backend not in RENDER_BACKENDS:
            raise ValueError(f"render_backend must be one of {RENDER_BACKENDS}, got {self.render_backend!r}")
        if self.trace not in TRACE_MODES:
            raise ValueError(f"trace must be one of {TRACE_MODES}, got {self.trace!r}")
        if self.trace == "triangles" and not self.bounce_at_hit:
            raise ValueError("trace='triangles' (the medium and high presets' probe tracer) needs bounce_at_hit=True "
                             "(the hits are lit from the voxels' direct light and albedo); with bounce_at_hit=False "
                             "pass trace='voxels' too")
        if self.area_light_shadows not in AREA_LIGHT_SHADOWS:
            raise ValueError(f"area_light_shadows must be one of {AREA_LIGHT_SHADOWS}, got {self.area_light_shadows!r}")
        for name in ("voxel_sun_shadows", "voxel_area_light_shadows", "voxel_punctual_light_shadows"):
            if getattr(self, name) not in AREA_LIGHT_SHADOWS:
                raise ValueError(f"{name} must be one of {AREA_LIGHT_SHADOWS}, got {getattr(self, name)!r}")
        if self.voxel_sun_shadow_samples not in SUN_SHADOW_SAMPLES:
            raise ValueError(f"voxel_sun_shadow_samples must be one of {SUN_SHADOW_SAMPLES}, got "
                             f"{self.voxel_sun_shadow_samples!r}")
        for name in ("voxel_cascades", "probe_cascades", "voxel_ratio", "probe_ratio", "ray_group_size",
                     "bounce_ray_stride"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")

    def _check_types_and_ranges(self):
        """Every field by its declared type -- int: an integer, float: a finite number (inf where FIELD_RANGES
        allows it), bool: True / False, ``X | None``: also None -- and, where FIELD_RANGES lists it, its range.
        Integral floats given for int fields are stored as ints. (String fields are checked against their
        choices in __post_init__.)"""
        for f in fields(self):
            v = getattr(self, f.name)
            kind = str(f.type).replace(" ", "")
            optional = kind.endswith("|None")
            kind = kind.removesuffix("|None")
            if v is None and optional:
                continue
            lo, hi, lo_open, may_be_inf = FIELD_RANGES.get(f.name, (None, None, False, False))
            if kind == "int":
                object.__setattr__(self, f.name, check_int(v, f.name, lo=lo, hi=hi))
            elif kind == "float":
                object.__setattr__(self, f.name, check_number(v, f.name, lo=lo, hi=hi, lo_open=lo_open,
                                                              finite=not may_be_inf))
            elif kind == "bool":
                if not isinstance(v, (bool, np.bool_)):
                    raise ValueError(f"{f.name} must be True or False, got {v!r}")
                object.__setattr__(self, f.name, bool(v))

    def with_overrides(self, **overrides) -> GIConfig:
        known = {f.name for f in fields(self)}
        bad = sorted(set(overrides) - known)
        if bad:
            raise ValueError(f"unknown GI setting(s) {bad}; known settings: {sorted(known)}")
        return replace(self, **overrides)

    def as_dict(self) -> dict:
        return asdict(self)


_PRESET_OVERRIDES: dict[str, dict] = {
    # low-end: double cell sizes (the seed's numbers), fewer rays and pixels. Feedback: 4,096 pixels (the
    # shipped engine's speed x 256 x 64 at speed 0.25; medium 32k, the talk's), and the plane visibility test
    # (feedback_visibility says why). Paired in one process, village fly-through: 8,192 -> 4,096 pixels 0.87x
    # GI update; `clipgi compare --all --methods low` with plane visibility, 8,192 -> 4,096: irradiance error
    # Cornell 11.9 -> 12.2 %, thin-wall 98.1 -> 98.2, village 6.1 -> 6.2, living room 31.4 -> 31.7, zdm2 72.3 ->
    # 72.6, Veach 72.1 -> 72.0, breakfast 126.7 -> 127.1 (each below its reference's noise, 0.4-9 %).
    "low": dict(voxel_cell_size=0.5, probe_cell_size=0.9, queue_initial=256, queue_intersecting=48,
                queue_free=16, rays_intersecting=512, rays_free=512, feedback_pixels=4096, ray_budget=60_000,
                background_probes_per_frame=32, background_voxel_slabs=64, feedback_visibility="plane",
                trace="voxels", teleport_bounce_passes=0),
    "medium": dict(),
    # high: 2048 rays per probe (the seed: "1024-2048 rays depending on settings"), more feedback.
    "high": dict(rays_intersecting=2048, rays_free=2048, queue_intersecting=768, feedback_pixels=65536,
                 background_probes_per_frame=256,
                 ray_budget=2_000_000, gbuffer_size=(640, 360)),
}


def preset(quality: str = "medium", **overrides) -> GIConfig:
    """The config for a named preset, with field overrides applied."""
    if quality not in _PRESET_OVERRIDES:
        raise ValueError(f"unknown quality {quality!r}; choose one of {', '.join(PRESETS)}")
    return GIConfig(**_PRESET_OVERRIDES[quality]).with_overrides(**overrides)


SMALL_SCENE_VOXELS = 48  # a scene smaller than this many finest voxels across gets finer cells


def small_scene_cells(extent: float, quality: str = "medium") -> dict:
    """Cell-size overrides for a scene of ``extent`` metres (its largest side) much smaller than the preset's
    voxels (a 2 m Cornell box at 0.5 m voxels would be 4 voxels wide): the finest voxel becomes
    extent / SMALL_SCENE_VOXELS, probes keep the preset's probe-to-voxel ratio. {} for large scenes."""
    cfg = preset(quality)
    extent = float(extent)
    if not extent > 0 or extent >= SMALL_SCENE_VOXELS * cfg.voxel_cell_size:
        return {}
    voxel = extent / SMALL_SCENE_VOXELS
    return {"voxel_cell_size": voxel, "probe_cell_size": voxel * cfg.probe_cell_size / cfg.voxel_cell_size}


def scale_to_scene(scene, quality: str, note: bool = True) -> dict:
    """small_scene_cells for the scene's bounds (the rule of ``clipgi render`` / ``view`` / ``bench``), with a
    note on stderr when it applies (``note``)."""
    import sys

    lo, hi = scene.bounds
    extent = max(float(v) for v in (hi - lo))
    cells = small_scene_cells(extent, quality)
    if cells and note:
        print(f"clipgi: note: small scene ({extent:.2f} m): voxel cell {cells['voxel_cell_size']:.3g} m instead of "
              f"{preset(quality).voxel_cell_size:g} m", file=sys.stderr)
    return cells
