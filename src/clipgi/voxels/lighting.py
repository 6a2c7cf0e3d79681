"""Lighting voxels (seed: "We immediately light this new voxels with sun, indirect light irradiance and most
important lights in the area").

Outgoing Lambertian radiance of a voxel with albedo rho, unit normal n, coverage alpha, stored premultiplied:

    E   = E_sun max(0, n.l) V_sun + sum_k I_k f_k max(0, n.l_k) / d_k^2 V_k + E_area + E_indirect(n)
    R   = alpha * rho / pi * E                    (+ the emissive table, added afterwards)

- V: a shadow ray (clipgi.trace.voxel_march.transmittance_ray) through the voxels, starting on the lit side
  just outside the voxel: centre + n h (0.5 / max_i |n_i| + config.voxel_shadow_bias_cells) (the first point
  along n outside the voxel's own cube, plus a bias), in the voxel's own cascade or coarser. For the sun, with
  config.voxel_sun_shadows "triangles" (LightingArgs.sun_occluder), the shadow rays from that start hit the real
  triangles instead (Embree; config.voxel_sun_shadow_samples rays across the voxel's face, V their visible
  fraction): a window in a wall thinner than a voxel is a tunnel one voxel deep for the voxel rays, which cuts
  a slanting sun's patch on the floor (the thin-wall room at medium: 25 cm voxels, a 10 cm wall, the sun at 45
  degrees: the voxels held 6.6 of the patch's 13.1 W/sr of light) -- the seed lights new voxels from the sun's
  shadow map, i.e. from the real geometry, too. Those rays start on the real surface the voxel holds
  (surface_starts: off the voxel grid the start above is up to a voxel in front of it, and saw the sun through
  the window over a sill), and, where the probe rays march the voxels (config.trace "voxels"), they also stop in
  a voxel that closes an opening (clipgi.trace.voxel_march.closed_opening_ray): a window the voxels close is
  closed to the sun as to the sky.
- point / spot lights: every light whose range reaches the voxel, found through the light grid
  (clipgi.trace.light_grid: the candidates of the voxel centre's cell, plus the unlimited lights, which every
  voxel evaluates); the sum equals the sum over all lights. Binning replaced the seed's "most important
  lights in the area" (a cap of 8 per region), which left out most of a street of lamps. f_k is the spot cone
  falloff (smoothstep in cos, as SpotLight.falloff). With config.voxel_punctual_light_shadows "triangles"
  (LightingArgs.punctual_occluder) d_k, l_k and V_k are taken instead on the real surface the voxel holds, against
  the real triangles (punctual_exact_irradiance): from the centre a wall voxel's light came from up to half a voxel
  behind the wall.
- area lights (clipgi.scene.area_lights, emissive triangles when the scene has few): exact polygon
  irradiance x voxel shadow-ray visibility (clipgi.trace.area_light), from the same shadow-ray start;
  their emission is then not in the voxels (fill leaves them out of the emissive table).
- E_indirect = clipgi.probes.sampling.sample_irradiance at the voxel centre with normal n (0 when the
  lighting has no irradiance volume yet: the first pass of a teleport is direct light only).

Normals. Fill-time lighting uses the area-weighted triangle / terrain normal of the slab buffers. Where the
voxel's faces point opposite ways (a wall or slab thinner than a voxel: the mean normal is short), it is a
SHEET along the axis the voxelizer reports, lit with the DARKER of its two faces: its one radiance cannot
be both, and the darker keeps the sunlit outside from shining into a closed room (the "thin walls bleed
light" failure of voxel GI); the bright side is repaired by the g-buffer feedback wherever the camera looks. Without a
triangle normal (light_box called without normals, or a zero row) the normal is estimated from the alpha of
the 26 neighbours,
g = sum_nb alpha_nb (nb - v) / |nb - v|^2, n = -g / |g| (pointing from solid to empty). When |g| is small:
- a thin sheet (a wall one voxel thick in the middle of the clipmap: empty on both sides along one axis,
  occupied along the others) is lit TWO-SIDED along that axis: E = (E(+a) + E(-a)) / 2 (a guess: which faces
  it has is unknown);
- anything else (an isolated voxel, a cluster without a clear side) is lit ISOTROPICALLY: the mean of E over
  the six axis normals.
Interior voxels (all six face neighbours opaque) can never be seen from outside: they get R = 0 and cost no
rays.

Emission survives relighting through the volume's emissive table (VoxelVolume.emissive_cells): after any
lighting pass the table's premultiplied emitted radiance is added back to the voxels it names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import jit, pjit, prange
from ..clipmap import wrap
from ..packing import (
    ALBEDO_NO_FACE,
    cell_dither,
    decode_rgb9e5,
    encode_albedo_dither,
    encode_rgb9e5,
    sheet_face,
    put_sheet_dark,
)
from ..probes.nudge import NUDGE_DIRECTIONS
from ..probes.sampling import VIS_VOXELS, sample_irradiance
from ..scene.area_lights import AreaLights, area_lights
from ..trace.area_light import area_irradiance_exact, area_light_irradiance, receiver_shift
from ..trace.light_grid import (
    LightGrid,
    cached_light_grid,
    grid_candidates,
    grid_light,
    light_cell,
    punctual_arrays,
    spot_factor,
)
from ..trace.voxel_march import closed_opening_rays, transmittance_ray
from .windows import NO_BOXES, NO_PLANES, NO_SPANS

NORMAL_GIVEN = 0  # the caller's normal (triangles / terrain)
NORMAL_ONE_SIDED = 1  # alpha gradient
NORMAL_TWO_SIDED = 2  # thin sheet guessed from the neighbours' alpha: the mean of its two faces
NORMAL_SHEET = 4  # opposite faces in one voxel, known from the triangles (fill): the darker of the two
NORMAL_ISOTROPIC = 3  # no usable direction: mean over the six axes
NORMAL_UNKNOWN = -1  # not decided yet
GIVEN_NORMAL_MIN = 0.5  # a voxel's mean face normal shorter than this: its faces disagree (thin sheet)
GRADIENT_MIN = 0.5  # |g| (alpha units, face neighbour weight 1) below which the gradient is not trusted
SHEET_MIN = 0.5  # a sheet's normal axis must hold this much less neighbour alpha than the other axes
OPAQUE = 255
INV_PI = 1.0 / math.pi
# How surface_irradiance shadows the sun and the area lights (``shadow_mode``): through the voxels (SHADOW_TRACE); or,
# for those named by the EXACT bits, in two passes over a box (light_box with LightingArgs.sun_occluder /
# area_exact): first only recording each voxel normal's shadow-ray start (SHADOW_COLLECT), then reading what the
# real triangles gave there (SHADOW_GIVEN). shadow_io rows: 0-2 the start s, 3 the sun's face axis + 1 (collect) or
# visibility (given), 4-6 the normal n, 7 area lights wanted (1), 8-10 their exact irradiance (given), 11-13 the
# receiver p (the voxel centre: the area lights' solid angle is taken there, as through the voxels), 14 point and
# spot lights wanted (1), 15-17 their exact irradiance (given: punctual_exact_irradiance)
SHADOW_TRACE, SHADOW_COLLECT, SHADOW_GIVEN = 0, 1, 2
SHADOW_EXACT_SUN, SHADOW_EXACT_AREA, SHADOW_EXACT_PUNCTUAL = 4, 8, 16
SHADOW_IO_COLUMNS = 18
SHADOW_SLOTS = 6  # normals a voxel may be lit with (isotropic: six), a shadow_io row each
SHADOW_CHUNK_VOXELS = 1 << 15  # voxels per collect / trace / light round (bounds shadow_io at 27 MiB)
# the exact rays of one voxel face start at these offsets across it (in cells, along its two other axes): 2 x 2
SUN_SAMPLE_OFFSETS = np.array([[-0.25, -0.25], [0.25, -0.25], [-0.25, 0.25], [0.25, 0.25]])
# the back ray that finds a shadow ray's surface (surface_starts) reaches this many cells past the voxel's far side:
# a surface on that side lies exactly at the ray's end (a floor on the voxel grid), where float32 hits or misses it
SURFACE_START_MARGIN = 0.05
# with the voxel tracer (LightingArgs.sun_closed_voxels) an exact sun ray that passes the triangles is still stopped
# by a voxel that closes an opening: opaque, with both face neighbours opaque along this many of its axes (inside
# a wall or slab of voxels, not at an opening's edge, where the voxels' tunnel is only deeper than the real one)
CLOSED_FULL_AXES = 2
SUN_T_MAX = 1.0e5  # m: an exact sun ray's length (the occluder holds the coarsest cascade's triangles)
PUNCTUAL_SHADOW_GAP = 1e-3  # m: an exact point / spot light's shadow ray stops this far short of a light of no radius
# the sheets' darker faces are kept (VoxelVolume.sheet_dark) in this many of the finest voxel cascades: the rooms
# near the camera. In every cascade the coarse cascades' sheets (a 0.5 m ground slab in 0.75 m voxels: ~18,000)
# took the table's 2^14 slots from the room's (a closed lamp-lit room in daylight: 0.636 of Mitsuba)
SHEET_DARK_CASCADES = 1


@dataclass
class LightingArgs:
    """Everything the voxel lighting kernels read, as arrays (see ``lighting_args``)."""

    sun_dir: np.ndarray  # (3,) unit, toward the sun
    sun_irradiance: np.ndarray  # (3,) W/m^2 (zeros: no sun)
    light_pos: np.ndarray  # (L, 3)
    light_intensity: np.ndarray  # (L, 3) W/sr
    light_range: np.ndarray  # (L,) metres (inf: unlimited)
    light_radius: np.ndarray  # (L,)
    spot_dir: np.ndarray  # (L, 3) the way a spot shines (anything for point lights)
    spot_cos_inner: np.ndarray  # (L,)
    spot_cos_outer: np.ndarray  # (L,) < -1 for point lights (no cone)
    faces: np.ndarray  # irradiance volume (C,px,py,pz,6) uint32
    weight: np.ndarray
    nudge: np.ndarray  # (C,px,py,pz) uint8 nudge codes (clipgi.probes.nudge)
    probe_origins: np.ndarray
    probe_cell_sizes: np.ndarray
    probe_res: np.ndarray
    sky_cube: np.ndarray  # (6, 3)
    use_indirect: bool
    normal_bias: float
    fade_xz: float
    fade_y: float
    transmittance_cutoff: float
    shadow_bias: float  # cells
    light_grid: tuple  # the binned lights, clipgi.trace.light_grid.LightGrid.kernel
    nudge_min: float  # config.probe_nudge_min_voxels (decodes the nudge codes)
    area_v: np.ndarray  # (T, 3, 3) area-light triangles (clipgi.scene.area_lights.AreaLights)
    area_n: np.ndarray  # (T, 3)
    area_l: np.ndarray  # (T, 3) radiance
    area_rays: int  # shadow rays per triangle
    area_backoff: float  # cells
    grid: LightGrid | None = None  # the LightGrid light_grid came from (diagnostics, the bench)
    # exact sun shadows at the voxels (config.voxel_sun_shadows "triangles"): a clipgi.trace.embree.TriangleOccluder
    # of the scene's triangles, and how many rays per voxel face (1: its centre; 4: SUN_SAMPLE_OFFSETS)
    sun_occluder: object = None
    sun_samples: int = 1
    # ... and whether those rays also stop in the voxels' closed openings (closed_opening_ray): the probe rays march
    # the voxels (config.trace "voxels"), so a window the voxels close is closed to them; the sun coming in there
    # would light a room whose sky the probes never see (a 30 cm window at low, no window volume)
    sun_closed_voxels: bool = False
    # exact area-light shadows at the voxels (config.voxel_sun_shadows "triangles", area lights present): (AreaLights,
    # TriangleOccluder, shadow rays per triangle, offset, lattice cell) for trace.area_light.area_irradiance_exact
    area_exact: tuple | None = None
    # exact point / spot light shadows at the voxels (config.voxel_punctual_light_shadows "triangles", lights
    # present): the TriangleOccluder their rays and surface starts use (punctual_exact_irradiance)
    punctual_occluder: object = None


def lighting_args(scene, config, irradiance=None, sky_cube=None, area: AreaLights | None = None) -> LightingArgs:
    """Lighting inputs from a Scene: sun, point and spot lights, area lights (``area``, default: extracted from
    the scene with config.area_light_max_triangles), and (optionally) an IrradianceVolume with the sky's
    ambient cube (clipgi.trace.sky.sky_arrays) for the indirect term; irradiance=None: direct only."""
    if area is None:
        area = area_lights(scene, config.area_light_max_triangles)
    sun = scene.sun
    if sun is not None:
        sd, se = np.asarray(sun.direction, np.float64), np.asarray(sun.irradiance, np.float64)
    else:
        sd, se = np.array([0.0, 1.0, 0.0]), np.zeros(3)
    pl = punctual_arrays(scene.point_lights.values(), scene.spot_lights.values())
    grid = cached_light_grid(pl.position, pl.range, config)
    if irradiance is not None:
        faces, weight, po, ph, pr = irradiance.kernel_args()
        nudge = irradiance.nudge
        if sky_cube is None:
            raise ValueError("sky_cube is required with an irradiance volume (clipgi.trace.sky.sky_arrays)")
        use = True
    else:
        faces = np.zeros((1, 2, 2, 2, 6), np.uint32)
        weight = np.zeros((1, 2, 2, 2), np.uint8)
        nudge = weight
        po, ph, pr = np.zeros((1, 3), np.int64), np.ones(1), np.full(3, 2, np.int64)
        use = False
    cube = np.zeros((6, 3)) if sky_cube is None else np.asarray(sky_cube, np.float64).reshape(6, 3)
    return LightingArgs(sd, se, pl.position, pl.intensity, pl.range, pl.radius, pl.spot_dir, pl.cos_inner,
                        pl.cos_outer, faces, weight, nudge, po, ph, pr, cube,
                        use,
                        float(config.normal_bias_cells), float(config.border_fade_cells_xz),
                        float(config.border_fade_cells_y), float(config.transmittance_cutoff),
                        float(config.voxel_shadow_bias_cells), grid.kernel,
                        float(config.probe_nudge_min_voxels), area.vertices, area.normal, area.radiance,
                        int(config.area_light_shadow_rays), float(config.area_light_backoff_cells), grid)


# -- inner kernels --------------------------------------------------------------------------------
@jit
def _alpha_at(c, wx, wy, wz, alpha, origins, res, fallback):
    """Alpha (0..1) of world cell w of cascade c, ``fallback`` outside the cascade's box."""
    if not (0 <= wx - origins[c, 0] < res[0] and 0 <= wy - origins[c, 1] < res[1]
            and 0 <= wz - origins[c, 2] < res[2]):
        return fallback
    return alpha[c, wrap(wx, res[0]), wrap(wy, res[1]), wrap(wz, res[2])] * (1.0 / 255.0)


@jit
def alpha_normal(c, wx, wy, wz, alpha, origins, res):
    """Normal estimate of world voxel (wx, wy, wz) from its neighbours' alpha -> (nx, ny, nz, kind)."""
    a0 = _alpha_at(c, wx, wy, wz, alpha, origins, res, 0.0)
    gx = gy = gz = 0.0
    for ox in range(-1, 2):
        for oy in range(-1, 2):
            for oz in range(-1, 2):
                d2 = ox * ox + oy * oy + oz * oz
                if d2 == 0:
                    continue
                a = _alpha_at(c, wx + ox, wy + oy, wz + oz, alpha, origins, res, a0)
                gx += a * ox / d2
                gy += a * oy / d2
                gz += a * oz / d2
    g = math.sqrt(gx * gx + gy * gy + gz * gz)
    if g >= GRADIENT_MIN:
        return -gx / g, -gy / g, -gz / g, NORMAL_ONE_SIDED
    sx = _alpha_at(c, wx + 1, wy, wz, alpha, origins, res, a0) + _alpha_at(c, wx - 1, wy, wz, alpha, origins, res, a0)
    sy = _alpha_at(c, wx, wy + 1, wz, alpha, origins, res, a0) + _alpha_at(c, wx, wy - 1, wz, alpha, origins, res, a0)
    sz = _alpha_at(c, wx, wy, wz + 1, alpha, origins, res, a0) + _alpha_at(c, wx, wy, wz - 1, alpha, origins, res, a0)
    lo = min(sx, min(sy, sz))
    hi_others = max(sx, max(sy, sz))
    if hi_others - lo >= SHEET_MIN:
        if sx == lo:
            return 1.0, 0.0, 0.0, NORMAL_TWO_SIDED
        if sy == lo:
            return 0.0, 1.0, 0.0, NORMAL_TWO_SIDED
        return 0.0, 0.0, 1.0, NORMAL_TWO_SIDED
    return 0.0, 1.0, 0.0, NORMAL_ISOTROPIC


@jit
def is_interior(c, wx, wy, wz, alpha, origins, res):
    """All six face neighbours inside the cascade and opaque."""
    for k in range(6):
        ax = k >> 1
        s = 1 if (k & 1) == 0 else -1
        nx = wx + (s if ax == 0 else 0)
        ny = wy + (s if ax == 1 else 0)
        nz = wz + (s if ax == 2 else 0)
        if not (0 <= nx - origins[c, 0] < res[0] and 0 <= ny - origins[c, 1] < res[1]
                and 0 <= nz - origins[c, 2] < res[2]):
            return False
        if alpha[c, wrap(nx, res[0]), wrap(ny, res[1]), wrap(nz, res[2])] != OPAQUE:
            return False
    return True


@jit
def surface_irradiance(px, py, pz, nx, ny, nz, c, h, alpha, origins, cell_sizes, res, sun_dir, sun_e, light_pos,
                       light_intensity, light_range, light_radius, spot_dir, spot_cos_inner, spot_cos_outer,
                       light_grid, faces, weight, nudge, probe_origins, probe_cell_sizes, probe_res, sky_cube, use_indirect,
                       normal_bias, fade_xz, fade_y, cutoff, shadow_bias, nudge_min, area_v, area_n, area_l, area_rays,
                       area_backoff, indirect_at_face, vis_mode, shadow_mode, shadow_io, shadow_slot):
    """Irradiance (RGB) on a surface at voxel centre p with unit normal n (one side). ``indirect_at_face``
    (a voxel centre): the indirect light is sampled where the voxel's cube ends along n, p + n h / (2 max|n_i|),
    not at the centre: a coarse voxel's centre lies up to half its size inside the solid under its surface,
    where the probes around it are buried or see the inside (a 1.5 m voxel of ground read 0-40 % of the
    irradiance above it). ``vis_mode``: how the irradiance volume's sampler weights probes by visibility
    (clipgi.probes.sampling VIS_*: voxel centres always VIS_VOXELS; surface samples config.feedback_visibility)."""
    m = max(abs(nx), max(abs(ny), abs(nz)))
    off = h * (0.5 / m + shadow_bias)
    sx, sy, sz = px + nx * off, py + ny * off, pz + nz * off  # shadow rays start here
    er = eg = eb = 0.0
    cos_s = nx * sun_dir[0] + ny * sun_dir[1] + nz * sun_dir[2]
    collect = (shadow_mode & 3) == SHADOW_COLLECT
    given = (shadow_mode & 3) == SHADOW_GIVEN
    if cos_s > 0.0 and (sun_e[0] > 0.0 or sun_e[1] > 0.0 or sun_e[2] > 0.0):
        exact = (shadow_mode & SHADOW_EXACT_SUN) != 0
        v = -1.0
        if exact and collect:  # the shadow ray's start, the face's axis and n (light_box's sun_visibility)
            shadow_io[shadow_slot, 0], shadow_io[shadow_slot, 1], shadow_io[shadow_slot, 2] = sx, sy, sz
            shadow_io[shadow_slot, 3] = (0 if abs(nx) == m else (1 if abs(ny) == m else 2)) + 1.0
            shadow_io[shadow_slot, 4], shadow_io[shadow_slot, 5], shadow_io[shadow_slot, 6] = nx, ny, nz
        elif exact and given:
            v = shadow_io[shadow_slot, 3]
        elif not collect:
            v = transmittance_ray(sx, sy, sz, sun_dir[0], sun_dir[1], sun_dir[2], math.inf, alpha, origins,
                                  cell_sizes, res, cutoff, c)
        if v >= 0.0:
            er += sun_e[0] * cos_s * v
            eg += sun_e[1] * cos_s * v
            eb += sun_e[2] * cos_s * v
    exact_punctual = (shadow_mode & SHADOW_EXACT_PUNCTUAL) != 0 and light_pos.shape[0] > 0
    if collect:  # nothing else is lit in this pass; the area lights' receiver and the punctual lights', when exact
        area = (shadow_mode & SHADOW_EXACT_AREA) != 0 and area_v.shape[0] > 0
        if area or exact_punctual:
            shadow_io[shadow_slot, 0], shadow_io[shadow_slot, 1], shadow_io[shadow_slot, 2] = sx, sy, sz
            shadow_io[shadow_slot, 4], shadow_io[shadow_slot, 5], shadow_io[shadow_slot, 6] = nx, ny, nz
            shadow_io[shadow_slot, 11], shadow_io[shadow_slot, 12], shadow_io[shadow_slot, 13] = px, py, pz
        if area:
            shadow_io[shadow_slot, 7] = 1.0
        if exact_punctual:
            shadow_io[shadow_slot, 14] = 1.0
        return 0.0, 0.0, 0.0
    if exact_punctual and given:  # the real surface's light, against the real triangles
        er += shadow_io[shadow_slot, 15]
        eg += shadow_io[shadow_slot, 16]
        eb += shadow_io[shadow_slot, 17]
    cell = light_cell(px, py, pz, light_grid[0], light_grid[1])
    for q in range(0 if (exact_punctual and given) else grid_candidates(cell, light_grid)):
        k = grid_light(q, cell, light_grid)
        lx, ly, lz = light_pos[k, 0] - px, light_pos[k, 1] - py, light_pos[k, 2] - pz
        d2 = lx * lx + ly * ly + lz * lz
        d = math.sqrt(d2)
        if d <= 0.0 or d > light_range[k]:
            continue
        lx, ly, lz = lx / d, ly / d, lz / d
        cos_l = nx * lx + ny * ly + nz * lz
        if cos_l <= 0.0:
            continue
        f = spot_factor(k, lx, ly, lz, spot_dir, spot_cos_inner, spot_cos_outer)
        if f <= 0.0:
            continue
        tx, ty, tz = light_pos[k, 0] - sx, light_pos[k, 1] - sy, light_pos[k, 2] - sz
        ts = math.sqrt(tx * tx + ty * ty + tz * tz)
        t_max = ts - (light_radius[k] + h)  # stop short of the light's own voxel (its fixture)
        v = 1.0
        if t_max > 0.0:
            v = transmittance_ray(sx, sy, sz, tx / ts, ty / ts, tz / ts, t_max, alpha, origins, cell_sizes, res,
                                  cutoff, c)
        s = f * cos_l * v / d2
        er += light_intensity[k, 0] * s
        eg += light_intensity[k, 1] * s
        eb += light_intensity[k, 2] * s
    if area_v.shape[0] > 0 and given and (shadow_mode & SHADOW_EXACT_AREA) != 0:
        er += shadow_io[shadow_slot, 8]
        eg += shadow_io[shadow_slot, 9]
        eb += shadow_io[shadow_slot, 10]
    elif area_v.shape[0] > 0:
        su, sv = receiver_shift(px, py, pz, h)
        ar, ag, ab = area_light_irradiance(px, py, pz, nx, ny, nz, sx, sy, sz, c, area_v, area_n, area_l, area_rays,
                                           su, sv, alpha, origins, cell_sizes, res, cutoff, area_backoff)
        er += ar
        eg += ag
        eb += ab
    if use_indirect:
        qx, qy, qz = px, py, pz
        if indirect_at_face:
            f = h * 0.5 / m
            qx, qy, qz = px + nx * f, py + ny * f, pz + nz * f
        ir, ig, ib = sample_irradiance(qx, qy, qz, nx, ny, nz, faces, weight, nudge, probe_origins, probe_cell_sizes,
                                       probe_res, sky_cube, normal_bias, fade_xz, fade_y, vis_mode, alpha, origins,
                                       cell_sizes, res, cutoff, nudge_min, NUDGE_DIRECTIONS, NO_PLANES,
                                       NO_SPANS, NO_BOXES)
        er += ir
        eg += ig
        eb += ib
    return er, eg, eb


@jit
def voxel_irradiance(px, py, pz, nx, ny, nz, kind, c, h, alpha, origins, cell_sizes, res, sun_dir, sun_e,
                     light_pos, light_intensity, light_range, light_radius, spot_dir, spot_cos_inner,
                     spot_cos_outer, light_grid, faces, weight, nudge, probe_origins, probe_cell_sizes, probe_res, sky_cube,
                     use_indirect, normal_bias, fade_xz, fade_y, cutoff, shadow_bias, nudge_min, area_v, area_n, area_l, area_rays,
                       area_backoff, brighter, shadow_mode, shadow_io, slot):
    """Irradiance for a voxel by normal kind: one-sided, sheet (the darker of +-n, or with ``brighter`` the
    brighter), two-sided (mean of +-n) or isotropic (6 axes). Returns (r, g, b, side, dr, dg, db): side +1 / -1
    when a sheet kept n / -n, else 0; d the face a sheet did not keep (0 for the other kinds). shadow_mode /
    shadow_io: surface_irradiance's; the q-th normal evaluated uses row slot + q (at most SHADOW_SLOTS rows)."""
    if kind == NORMAL_GIVEN or kind == NORMAL_ONE_SIDED:
        er, eg, eb = surface_irradiance(px, py, pz, nx, ny, nz, c, h, alpha, origins, cell_sizes, res, sun_dir, sun_e,
                                  light_pos, light_intensity, light_range, light_radius, spot_dir, spot_cos_inner,
                                  spot_cos_outer, light_grid, faces, weight, nudge, probe_origins, probe_cell_sizes,
                                  probe_res, sky_cube, use_indirect, normal_bias, fade_xz, fade_y, cutoff,
                                  shadow_bias, nudge_min, area_v, area_n, area_l, area_rays, area_backoff, True,
                                  VIS_VOXELS, shadow_mode, shadow_io, slot)
        return er, eg, eb, 0.0, 0.0, 0.0, 0.0
    if kind == NORMAL_SHEET:
        # A sheet thinner than a voxel (a 10 cm wall at 25 cm voxels) has two faces but one radiance. With
        # ``brighter`` (the voxels keep albedo and the face: config.bounce_at_hit) it keeps the brighter face and
        # returns which (+1: n, -1: -n); rays from the other side then see none of it and get the bounce at their
        # hit, so the sunlit outside does not shine into a closed room, nor is a lamp-lit inside dark to its
        # probes. Without the face it keeps the darker: averaging would let the sunlit outside shine in (the
        # "thin walls bleed light" problem of voxel GI); the darker choice under-lights the bright side, which
        # the g-buffer feedback repairs only where the camera looks.
        r1, g1, b1 = surface_irradiance(px, py, pz, nx, ny, nz, c, h, alpha, origins, cell_sizes, res, sun_dir,
                                        sun_e, light_pos, light_intensity, light_range, light_radius, spot_dir,
                                        spot_cos_inner, spot_cos_outer, light_grid, faces, weight, nudge, probe_origins,
                                        probe_cell_sizes, probe_res, sky_cube, use_indirect, normal_bias, fade_xz,
                                        fade_y, cutoff, shadow_bias, nudge_min, area_v, area_n, area_l, area_rays,
                                  area_backoff, True, VIS_VOXELS, shadow_mode, shadow_io, slot)
        r2, g2, b2 = surface_irradiance(px, py, pz, -nx, -ny, -nz, c, h, alpha, origins, cell_sizes, res, sun_dir,
                                        sun_e, light_pos, light_intensity, light_range, light_radius, spot_dir,
                                        spot_cos_inner, spot_cos_outer, light_grid, faces, weight, nudge, probe_origins,
                                        probe_cell_sizes, probe_res, sky_cube, use_indirect, normal_bias, fade_xz,
                                        fade_y, cutoff, shadow_bias, nudge_min, area_v, area_n, area_l, area_rays,
                                  area_backoff, True, VIS_VOXELS, shadow_mode, shadow_io, slot + 1)
        first = 0.2126 * r1 + 0.7152 * g1 + 0.0722 * b1 <= 0.2126 * r2 + 0.7152 * g2 + 0.0722 * b2
        if brighter:
            first = not first
        if first:
            return r1, g1, b1, 1.0, r2, g2, b2
        return r2, g2, b2, -1.0, r1, g1, b1
    er = eg = eb = 0.0
    n_dirs = 2 if kind == NORMAL_TWO_SIDED else 6
    for q in range(n_dirs):
        if kind == NORMAL_TWO_SIDED:
            s = 1.0 if q == 0 else -1.0
            dx, dy, dz = s * nx, s * ny, s * nz
        else:
            s = 1.0 if (q & 1) == 0 else -1.0
            ax = q >> 1
            dx, dy, dz = (s if ax == 0 else 0.0), (s if ax == 1 else 0.0), (s if ax == 2 else 0.0)
        r, g, b = surface_irradiance(px, py, pz, dx, dy, dz, c, h, alpha, origins, cell_sizes, res, sun_dir, sun_e,
                                     light_pos, light_intensity, light_range, light_radius, spot_dir,
                                     spot_cos_inner, spot_cos_outer, light_grid, faces, weight, nudge, probe_origins,
                                     probe_cell_sizes, probe_res, sky_cube, use_indirect, normal_bias, fade_xz,
                                     fade_y, cutoff, shadow_bias, nudge_min, area_v, area_n, area_l, area_rays,
                                  area_backoff, True, VIS_VOXELS, shadow_mode, shadow_io, slot + q)
        er += r
        eg += g
        eb += b
    return er / n_dirs, eg / n_dirs, eb / n_dirs, 0.0, 0.0, 0.0, 0.0


@pjit
def light_box_kernel(c, box_lo, box_shape, normals, use_normals, albedo, radiance, alpha, origins, cell_sizes, res,
                     sun_dir, sun_e, light_pos, light_intensity, light_range, light_radius, spot_dir, spot_cos_inner,
                     spot_cos_outer, light_grid, faces, weight, nudge, probe_origins, probe_cell_sizes, probe_res, sky_cube,
                     use_indirect, normal_bias, fade_xz, fade_y, cutoff, shadow_bias, nudge_min, area_v, area_n, area_l, area_rays,
                       area_backoff, vox_albedo, with_albedo, shadow_mode, shadow_io, sheet_dark):
    """Light every voxel of world cells [box_lo, box_lo + box_shape) of cascade c (writes ``radiance``, reads
    alpha; each iteration owns its voxels: no races). ``with_albedo``: the volume keeps albedo (vox_albedo,
    config.bounce_at_hit); a sheet then keeps its brighter face, whose index goes into its albedo word
    (clipgi.packing.encode_albedo). albedo: (sx,sy,sz,3) per voxel of the box; normals:
    (sx,sy,sz,3) given normals when use_normals (zero rows fall back to the alpha estimate). shadow_mode SHADOW_COLLECT
    writes nothing but the sun shadow rays' starts to shadow_io (rows SHADOW_SLOTS * ((i * ny + j) * nz + k) + q over the
    box's voxels), SHADOW_GIVEN reads their visibility from there (sun_shadows_exact), SHADOW_TRACE traces them through
    the voxels."""
    h = cell_sizes[c]
    collect = (shadow_mode & 3) == SHADOW_COLLECT
    for i in prange(box_shape[0]):
        wx = box_lo[0] + i
        qx = wrap(wx, res[0])
        for j in range(box_shape[1]):
            wy = box_lo[1] + j
            qy = wrap(wy, res[1])
            for k in range(box_shape[2]):
                wz = box_lo[2] + k
                qz = wrap(wz, res[2])
                a8 = alpha[c, qx, qy, qz]
                if a8 == 0 or is_interior(c, wx, wy, wz, alpha, origins, res):
                    if not collect:
                        radiance[c, qx, qy, qz] = 0
                    continue
                kind = NORMAL_UNKNOWN
                nx = ny = nz = 0.0
                if use_normals:
                    nx, ny, nz = normals[i, j, k, 0], normals[i, j, k, 1], normals[i, j, k, 2]
                    ln2 = nx * nx + ny * ny + nz * nz
                    if ln2 > 0.0:
                        ln = math.sqrt(ln2)
                        # faces agree on a side: trust it; else voxelize gave the axis of a thin sheet
                        kind = NORMAL_GIVEN if ln2 > GIVEN_NORMAL_MIN * GIVEN_NORMAL_MIN else NORMAL_SHEET
                        nx, ny, nz = nx / ln, ny / ln, nz / ln
                if kind == NORMAL_UNKNOWN:  # no triangle normal: estimate from the neighbours
                    nx, ny, nz, kind = alpha_normal(c, wx, wy, wz, alpha, origins, res)
                px, py, pz = (wx + 0.5) * h, (wy + 0.5) * h, (wz + 0.5) * h
                er, eg, eb, side, dr, dg, db = voxel_irradiance(px, py, pz, nx, ny, nz, kind, c, h, alpha, origins, cell_sizes,
                                                    res, sun_dir, sun_e, light_pos, light_intensity, light_range,
                                                    light_radius, spot_dir, spot_cos_inner, spot_cos_outer, light_grid,
                                                    faces, weight, nudge, probe_origins, probe_cell_sizes, probe_res,
                                                    sky_cube, use_indirect, normal_bias, fade_xz, fade_y, cutoff,
                                                    shadow_bias, nudge_min, area_v, area_n, area_l, area_rays,
                                                    area_backoff, with_albedo, shadow_mode, shadow_io,
                                                    SHADOW_SLOTS * ((i * box_shape[1] + j) * box_shape[2] + k))
                if collect:
                    continue
                ar, ag, ab = albedo[i, j, k, 0], albedo[i, j, k, 1], albedo[i, j, k, 2]
                if with_albedo:  # the face a sheet kept (else a plain voxel), in the same dither as the fill's
                    face = ALBEDO_NO_FACE if side == 0.0 else sheet_face(side * nx, side * ny, side * nz)
                    vox_albedo[c, qx, qy, qz] = encode_albedo_dither(ar, ag, ab, face, cell_dither(c, wx, wy, wz))
                s = a8 * (1.0 / 255.0) * INV_PI
                radiance[c, qx, qy, qz] = encode_rgb9e5(s * ar * er, s * ag * eg, s * ab * eb)
                if with_albedo and side != 0.0 and c < SHEET_DARK_CASCADES:  # the face the sheet did not keep
                    flat = ((c * res[0] + qx) * res[1] + qy) * res[2] + qz
                    put_sheet_dark(sheet_dark, flat, encode_rgb9e5(s * ar * dr, s * ag * dg, s * ab * db))


@jit
def add_emission_kernel(cells, emitted, radiance, res):
    """radiance[cell] += emitted (premultiplied), for the emissive table rows."""
    for n in range(cells.shape[0]):
        c = cells[n, 0]
        qx, qy, qz = wrap(cells[n, 1], res[0]), wrap(cells[n, 2], res[1]), wrap(cells[n, 3], res[2])
        r, g, b = decode_rgb9e5(radiance[c, qx, qy, qz])
        radiance[c, qx, qy, qz] = encode_rgb9e5(r + emitted[n, 0], g + emitted[n, 1], b + emitted[n, 2])


# -- public ---------------------------------------------------------------------------------------
def light_box(volume, cascade: int, lo, hi, args: LightingArgs, albedo, normals=None) -> None:
    """Light the voxels of world cells [lo, hi) of one cascade (clamped to the cascade's box), then add back
    the emissive table's voxels in that box. albedo: (sx,sy,sz,3) diffuse albedo per voxel over [lo, hi)
    (the voxelizer's: the volume stores none); normals: optional (sx,sy,sz,3) per-voxel normals over [lo, hi)."""
    if not isinstance(args, LightingArgs):
        raise ValueError("args must be a LightingArgs (clipgi.voxels.lighting.lighting_args)")  # noqa: TRY004
    if not 0 <= cascade < volume.cascades:
        raise ValueError(f"cascade {cascade} out of range 0..{volume.cascades - 1}")
    radiance, alpha, origins, cell_sizes, res = volume.kernel_args()
    lo = np.asarray(lo, np.int64).reshape(3)
    hi = np.asarray(hi, np.int64).reshape(3)
    clo = np.maximum(lo, origins[cascade])
    chi = np.minimum(hi, origins[cascade] + res)
    if np.any(chi <= clo):
        return
    inner = tuple(slice(a, b) for a, b in zip(clo - lo, chi - lo))
    want = tuple((hi - lo).tolist()) + (3,)

    def per_voxel(name, a):
        a = np.asarray(a, np.float32)
        if a.shape != want:
            raise ValueError(f"{name} must be {want}, got {a.shape}")
        return np.ascontiguousarray(a[inner])

    albedo = per_voxel("albedo", albedo)
    if normals is not None:
        normals, use = per_voxel("normals", normals), True
    else:
        normals, use = np.zeros((1, 1, 1, 3), np.float32), False
    a = args

    def run(lo_, shape_, nrm, alb, shadow_mode, shadow_io):
        light_box_kernel(int(cascade), lo_, shape_, nrm, use, alb, radiance, alpha, origins, cell_sizes, res,
                         a.sun_dir, a.sun_irradiance, a.light_pos, a.light_intensity, a.light_range, a.light_radius,
                         a.spot_dir, a.spot_cos_inner, a.spot_cos_outer, a.light_grid, a.faces, a.weight, a.nudge,
                         a.probe_origins, a.probe_cell_sizes, a.probe_res, a.sky_cube, a.use_indirect, a.normal_bias,
                         a.fade_xz, a.fade_y, a.transmittance_cutoff, a.shadow_bias, a.nudge_min, a.area_v, a.area_n,
                         a.area_l, a.area_rays, a.area_backoff, volume.albedo, volume.has_albedo, shadow_mode, shadow_io,
                         volume.sheet_dark)

    shape = chi - clo
    mode = ((SHADOW_EXACT_SUN if a.sun_occluder is not None and np.any(a.sun_irradiance > 0.0) else 0)
            | (SHADOW_EXACT_AREA if a.area_exact is not None and a.area_v.shape[0] > 0 else 0)
            | (SHADOW_EXACT_PUNCTUAL if a.punctual_occluder is not None and len(a.light_pos) > 0 else 0))
    if not mode:
        run(clo, shape, normals, albedo, SHADOW_TRACE, np.zeros((1, SHADOW_IO_COLUMNS)))
    else:  # exact shadows: per chunk of x-slices, the rays' starts, what the triangles give there, the lighting
        step = max(1, SHADOW_CHUNK_VOXELS // int(shape[1] * shape[2]))
        for x0 in range(0, int(shape[0]), step):
            x1 = min(int(shape[0]), x0 + step)
            lo_ = clo + np.array([x0, 0, 0], np.int64)
            shape_ = np.array([x1 - x0, shape[1], shape[2]], np.int64)
            nrm = normals[x0:x1] if use else normals
            io = np.zeros((SHADOW_SLOTS * int(np.prod(shape_)), SHADOW_IO_COLUMNS))
            run(lo_, shape_, nrm, albedo[x0:x1], mode | SHADOW_COLLECT, io)
            if mode & SHADOW_EXACT_SUN:
                sun_visibility(io, a, float(cell_sizes[cascade]), volume, cascade)
            if mode & SHADOW_EXACT_AREA:
                area_exact_irradiance(io, a)
            if mode & SHADOW_EXACT_PUNCTUAL:
                punctual_exact_irradiance(io, a, float(cell_sizes[cascade]))
            run(lo_, shape_, nrm, albedo[x0:x1], mode | SHADOW_GIVEN, io)
    add_emission(volume, cascade, clo, chi)


def area_exact_irradiance(shadow_io, args: LightingArgs) -> None:
    """In place: every row of ``shadow_io`` that wants the area lights (SHADOW_COLLECT: column 7) gets in columns 8-10
    their irradiance for its normal n: the exact polygon irradiance at the receiver p (the voxel centre) times the
    visibility of the lattice points from the shadow-ray start s, against the real triangles (the estimator of
    clipgi.trace.area_light with the rays of its voxel variant; args.area_exact = (AreaLights, TriangleOccluder,
    rays per triangle, offset, lattice cell))."""
    rows = np.flatnonzero(shadow_io[:, 7] > 0.0)
    if not len(rows):
        return
    lights, occluder, rays, offset, cell = args.area_exact
    shadow_io[rows, 8:11] = area_irradiance_exact(lights, shadow_io[rows, 11:14], shadow_io[rows, 4:7], occluder,
                                                  rays, offset, cell, starts=shadow_io[rows, :3])


@jit
def punctual_pair_weight(x, y, z, nx, ny, nz, k, light_pos, light_range, spot_dir, spot_cos_inner, spot_cos_outer):
    """f_k max(0, n . l_k) / d_k^2 of light k at receiver (x, y, z) with unit normal n, 0 when out of range, behind
    the surface or outside the cone (punctual_exact_irradiance)."""
    lx, ly, lz = light_pos[k, 0] - x, light_pos[k, 1] - y, light_pos[k, 2] - z
    d2 = lx * lx + ly * ly + lz * lz
    d = math.sqrt(d2)
    if d <= 0.0 or d > light_range[k]:
        return 0.0
    lx, ly, lz = lx / d, ly / d, lz / d
    cos_l = nx * lx + ny * ly + nz * lz
    if cos_l <= 0.0:
        return 0.0
    return spot_factor(k, lx, ly, lz, spot_dir, spot_cos_inner, spot_cos_outer) * cos_l / d2


@pjit
def pair_count_kernel(x, n, light_pos, light_range, spot_dir, spot_cos_inner, spot_cos_outer, light_grid, count):
    """count[i] = how many candidate lights of receiver i (its light-grid cell's) light it (weight > 0)."""
    for i in prange(x.shape[0]):
        cell = light_cell(x[i, 0], x[i, 1], x[i, 2], light_grid[0], light_grid[1])
        c = 0
        for q in range(grid_candidates(cell, light_grid)):
            k = grid_light(q, cell, light_grid)
            if punctual_pair_weight(x[i, 0], x[i, 1], x[i, 2], n[i, 0], n[i, 1], n[i, 2], k, light_pos, light_range,
                                    spot_dir, spot_cos_inner, spot_cos_outer) > 0.0:
                c += 1
        count[i] = c


@pjit
def pair_fill_kernel(x, n, s, first, light_pos, light_range, light_radius, spot_dir, spot_cos_inner, spot_cos_outer,
                     light_grid, gap, row, light, weight, dirs, t_max):
    """The pairs pair_count_kernel counted, receiver i's from first[i]: its row, the light, the weight, and the
    shadow ray from start s[i] toward the light (unit direction, length stopping max(radius, gap) short of it)."""
    for i in prange(x.shape[0]):
        cell = light_cell(x[i, 0], x[i, 1], x[i, 2], light_grid[0], light_grid[1])
        j = first[i]
        for q in range(grid_candidates(cell, light_grid)):
            k = grid_light(q, cell, light_grid)
            w = punctual_pair_weight(x[i, 0], x[i, 1], x[i, 2], n[i, 0], n[i, 1], n[i, 2], k, light_pos, light_range,
                                     spot_dir, spot_cos_inner, spot_cos_outer)
            if w <= 0.0:
                continue
            rx, ry, rz = light_pos[k, 0] - s[i, 0], light_pos[k, 1] - s[i, 1], light_pos[k, 2] - s[i, 2]
            t = math.sqrt(rx * rx + ry * ry + rz * rz)
            row[j], light[j], weight[j] = i, k, w
            if t > 0.0:
                dirs[j, 0], dirs[j, 1], dirs[j, 2] = rx / t, ry / t, rz / t
            t_max[j] = t - max(light_radius[k], gap)
            j += 1


def punctual_exact_irradiance(shadow_io, args: LightingArgs, h: float) -> None:
    """In place: every row of ``shadow_io`` that wants the point and spot lights (SHADOW_COLLECT: column 14) gets in
    columns 15-17 their irradiance on the real surface its voxel holds: the shadow-ray start s moved onto that
    surface (surface_starts, s = x + bias n; where none lies under it s stays and x is the voxel centre, as through
    the voxels), and for each light k in range

        E += I_k f_k max(0, n . l_k) / d_k^2 V_k,    V_k: no triangle between s and the light (short of its radius)

    (d_k, l_k from x; f_k the spot cone, clipgi.trace.light_grid.spot_factor; the candidates of x's light-grid cell,
    as the voxel kernel takes its centre's). Through the voxels (SHADOW_TRACE) the
    same sum is taken from the voxel's centre, up to half a voxel behind the surface, with a shadow ray that starts
    in the conservative voxels a wall pushes in front of it."""
    rows = np.flatnonzero(shadow_io[:, 14] > 0.0)
    if not len(rows):
        return
    occluder = args.punctual_occluder
    n = np.ascontiguousarray(shadow_io[rows, 4:7])
    s, found = surface_starts(shadow_io[rows, :3], n, args, h, occluder)
    # the receiver: the surface point (the start less its bias), or the voxel centre where no surface was found
    x = np.ascontiguousarray(np.where(found[:, None], s - n * (h * float(args.shadow_bias)), shadow_io[rows, 11:14]))
    s = np.ascontiguousarray(s)
    # the (row, light) pairs that can light a row: its light-grid cell's candidates in range, in front, in the cone
    count = np.zeros(len(rows), np.int64)
    pair_count_kernel(x, n, args.light_pos, args.light_range, args.spot_dir, args.spot_cos_inner,
                      args.spot_cos_outer, args.light_grid, count)
    first = np.concatenate([[0], np.cumsum(count)])
    m = int(first[-1])
    e = np.zeros((len(rows), 3))
    if m:
        row, light = np.zeros(m, np.int64), np.zeros(m, np.int64)
        weight, dirs, t_max = np.zeros(m), np.zeros((m, 3), np.float32), np.zeros(m, np.float32)
        pair_fill_kernel(x, n, s, first, args.light_pos, args.light_range, args.light_radius, args.spot_dir,
                         args.spot_cos_inner, args.spot_cos_outer, args.light_grid, PUNCTUAL_SHADOW_GAP, row, light,
                         weight, dirs, t_max)
        lit = ~occluder.occluded(s[row], dirs, t_max)  # one batch of shadow rays, from the (biased) starts
        np.add.at(e, row[lit], weight[lit, None] * args.light_intensity[light[lit]])
    shadow_io[rows, 15:18] = e


def surface_starts(start, n, args: LightingArgs, h: float, occluder=None):
    """Shadow-ray starts moved onto the real surface, and whether each found one. A voxel's rays start half a voxel
    (and a bias) out from its centre along n, which lies up to a voxel in front of the surface the voxel holds when
    the surface is off the voxel grid -- and a ray from there sees through an opening above the surface (a wall
    under a window, lit through the window: a sunlit room moved 13 / 41 cm off the grid read 1.19x Mitsuba). A ray
    back along -n over the voxel's depth (and SURFACE_START_MARGIN) finds the surface; the start moves to it, plus
    the bias. None found: the start is not over the voxel's surface (a face sample past the surface's edge),
    unchanged, flagged False. ``occluder``: the triangles (default: args.sun_occluder)."""
    n = np.asarray(n, np.float64)
    m = np.max(np.abs(n), axis=1)
    depth = h * (1.0 / np.maximum(m, 1e-6) + float(args.shadow_bias) + SURFACE_START_MARGIN)
    t, _ = (args.sun_occluder if occluder is None else occluder).intersect(start, -n, depth.astype(np.float32))
    found = np.isfinite(t)
    out = np.array(start, np.float64)
    back = t[found].astype(np.float64) - h * float(args.shadow_bias)
    out[found] -= n[found] * np.maximum(back, 0.0)[:, None]
    return out, found


def sun_visibility(shadow_io, args: LightingArgs, h: float, volume=None, cascade: int = 0) -> None:
    """In place: every recorded row of ``shadow_io`` (SHADOW_COLLECT: ray start x, y, z, the voxel face's axis + 1 in
    column 3 and n in columns 4-6; 0: unused) gets in column 3 the fraction of args.sun_samples rays toward the sun,
    started across that face (SUN_SAMPLE_OFFSETS cells along its other two axes) and moved onto the real surface
    (surface_starts), that no triangle of args.sun_occluder stops. A sample with no surface under it (past the
    surface's edge: beside a sill it would see the sun through the opening) does not count; a face with no sample
    over a surface keeps its unmoved starts, every sample counting. (Counted as unlit instead, such samples took V
    to 1/4 on the edge voxels of a plain floor in the sun, whose diagonal normal's samples miss its faces.) With
    args.sun_closed_voxels, a ray the triangles let through that meets a voxel of ``volume``'s cascade ``cascade``
    closing an opening (clipgi.trace.voxel_march.closed_opening_ray, CLOSED_FULL_AXES) counts as stopped."""
    rows = np.flatnonzero(shadow_io[:, 3] > 0.0)
    if not len(rows):
        return
    start = shadow_io[rows, :3]
    axis = shadow_io[rows, 3].astype(np.int64) - 1
    n = shadow_io[rows, 4:7]
    offsets = SUN_SAMPLE_OFFSETS if int(args.sun_samples) > 1 else np.zeros((1, 2))
    eye = np.eye(3)
    u, v = eye[(axis + 1) % 3], eye[(axis + 2) % 3]
    origins = np.concatenate([start + h * (du * u + dv * v) for du, dv in offsets])
    origins, on = surface_starts(origins, np.tile(n, (len(offsets), 1)), args, h)
    on = on.reshape(len(offsets), len(rows))
    none = ~on.any(axis=0)
    on[:, none] = True  # no surface found under any sample: every sample counts, unmoved
    dirs = np.broadcast_to(np.asarray(args.sun_dir, np.float32), origins.shape)
    hit = args.sun_occluder.occluded(origins, dirs, np.full(len(origins), SUN_T_MAX, np.float32))
    if args.sun_closed_voxels and volume is not None:  # ... nor, for the voxel tracer, a voxel closing an opening
        _, alpha, v_origins, cell_sizes, res = volume.kernel_args()
        free = np.flatnonzero(~hit)
        closed = np.zeros(len(free), np.bool_)
        closed_opening_rays(np.ascontiguousarray(origins[free]), np.ascontiguousarray(dirs[free], np.float64),
                            math.inf, int(cascade), alpha, v_origins, cell_sizes, res, CLOSED_FULL_AXES, closed)
        hit[free[closed]] = True
    shadow_io[rows, 3] = ((~hit.reshape(len(offsets), len(rows))) & on).sum(axis=0) / on.sum(axis=0)


def add_emission(volume, cascade=None, lo=None, hi=None) -> None:
    """Add the emissive table's radiance to its voxels (those of one cascade's box [lo, hi) when given)."""
    cells = volume.emissive_cells
    if not len(cells):
        return
    sel = np.ones(len(cells), bool)
    if cascade is not None:
        sel &= cells[:, 0] == cascade
        if lo is not None:
            sel &= np.all((cells[:, 1:] >= lo) & (cells[:, 1:] < hi), axis=1)
    if sel.any():
        add_emission_kernel(np.ascontiguousarray(cells[sel]), np.ascontiguousarray(volume.emissive_radiance[sel],
                            np.float64), volume.radiance, volume.resolution)
