"""Sampling the irradiance volume (seed: "Rendering with Irradiance map").

One implementation serves shading, g-buffer feedback, voxel lighting and ``GI.irradiance``:

1. choose the finest cascade that holds the point (with a one-cell margin for trilinear filtering);
2. in it, take the 3 of 6 ambient-cube faces picked by the signs of the normal, weighted by n_a^2
   (HL2 ambient cube: E(n) = n_x^2 E_{+-x} + n_y^2 E_{+-y} + n_z^2 E_{+-z}), filtered trilinearly between
   the 8 surrounding probes, with the sample point pushed ``normal_bias`` cells along the normal
   (notes: normal-biased trilinear) and empty / buried probes left out of the filter; with the voxel scene
   at hand each probe's trilinear weight is also multiplied by its *visibility*: the transmittance of the
   voxel segment from the sample point (moved just outside its own voxel along the normal) to the probe (the
   segment ends VISIBILITY_END_VOXELS short of the probe). A probe on the other side of a wall then has no say,
   so light does not leak through walls thinner than a probe cell (the seed's "Interiors and outdoors:
   trilinear filtering" problem) -- not even when the one probe on the point's side has a small trilinear
   weight (a floor of 1e-3 on the hidden probes' weights, as before, let a room corner 30 cm from three 10 cm
   walls read the outside through the seven probes beyond them: 1.39 W/m² in a closed dark room). A cascade
   whose probes are all hidden (visibility <= VISIBILITY_FLOOR) hands its share to the next coarser one (at
   the top of a wall under a roof the walk along the normal crosses wall and roof voxels, and the finest
   probes there lie in the walls: bright lines along the eaves); only where no cascade has a visible probe is
   the first all-hidden cascade's blend used, each probe's visibility floored at VISIBILITY_FLOOR (plain
   trilinear where all are fully hidden). The weight a hidden probe loses goes first to its partner across the
   normal's dominant axis (the probe in front of it, _pair_weights), so a point at the base of a wall keeps its
   share of the probes at its own height instead of handing it to the probes a cell up.
   The cheap alternative (VIS_PLANE, config.feedback_visibility "plane") walks no voxels: only a probe whose
   ray origin lies behind the sample's tangent plane, (o - x) . n < 0, is hidden -- the probes inside a thick
   floor or wall under the surface, which see its inside (a probe nudged into a hollow 2 m ground box read
   81 % of the sky's irradiance);
3. near the cascade's border (``fade_xz`` / ``fade_y`` cells) blend with the next coarser cascade;
   outside every cascade use the open-sky irradiance ``sky_cube`` (clipgi.trace.sky).

Indoor volumes (seed: "Interiors and outdoors": "convex for indoor volumes ... filtering where we sample in one
set of irradiance maps"; scene.add_indoor_volume): the *region* of a point is the first indoor volume that holds
it (for a surface point: the point INDOOR_REGION_PUSH_CELLS finest probe cells in front of it), or -1 (outdoors). A probe counts only when the region of where its rays start (its centre, or its nudged
origin when visibility is on) equals the sample's region: a point inside never blends probes from outside, a
point outside never blends probes from inside. A cascade with no probe of the sample's region hands its share on
to the next coarser one; for an indoor point the cascades that had some share the whole weight (never the open
sky), and one that finds none anywhere gets no probe light.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import balanced_index, jit, pjit, prange
from ..clipmap import finest_cascade, wrap
from ..packing import decode_rgb9e5
from ..trace.sky import sky_irradiance
from ..trace.voxel_march import segment_transmittance
from ..voxels.windows import NO_BOXES, NO_PLANES, NO_SPANS, NO_VOLUMES, containing_volume
from ..validation import check_points_directions
from .nudge import NUDGE_DIRECTIONS, nudged_position
from .volume import WEIGHT_BURIED, WEIGHT_EMPTY

FADE_DONE = 0.9999  # notes: cascade 0 alone when its border fade weight is above 0.9999
VISIBILITY_FLOOR = 1e-3  # a cascade whose probes all have at most this visibility is hidden (module docstring)
VISIBILITY_BIAS_VOXELS = 0.05  # the visibility segment starts this far (in voxels) beyond the sample's voxel
# ... and ends this far (in voxels of the start's cascade) short of the probe: a probe's ray origin is in free
# space by construction, but it may lie exactly on a voxel face (5 cm probes over 2.5 cm voxels put every centre
# on one), where the DDA would count the solid voxel beyond it and hide a probe the sample sees
VISIBILITY_END_VOXELS = 0.05
VISIBILITY_ESCAPE_VOXELS = 3  # solid voxels a sample's visibility start may step through along its normal
SOLID_ALPHA8 = 128  # a sample point in a voxel at least this opaque starts its visibility segments outside it
# A surface point's indoor region is that of the point this far (in finest probe cells) in front of it along its
# normal: a volume declared as a room's interior box has the walls' inner faces on its boundary, where a plain
# point-in-box test flips with float noise (interior walls speckled with outdoor light); pushed, an inner face
# is inside and the outer face of a wall thicker than the push is outside.
INDOOR_REGION_PUSH_CELLS = 0.2
# visibility modes of the sampler (``vis_mode``): plain trilinear; voxel segments; the tangent-plane test only
VIS_NONE = 0
VIS_VOXELS = 1
VIS_PLANE = 2


@jit
def trilinear_corner(corner, fx, fy, fz, ix, iy, iz, c, origins, res):
    """Corner 0..7 of the trilinear cell (ix, iy, iz) + (0|1)^3 of cascade c with fractions f:
    (dx, dy, dz, trilinear weight, storage sx, sy, sz)."""
    dx, dy, dz = corner & 1, (corner >> 1) & 1, (corner >> 2) & 1
    w = (fx if dx else 1.0 - fx) * (fy if dy else 1.0 - fy) * (fz if dz else 1.0 - fz)
    return (dx, dy, dz, w, wrap(origins[c, 0] + ix + dx, res[0]), wrap(origins[c, 1] + iy + dy, res[1]),
            wrap(origins[c, 2] + iz + dz, res[2]))


@jit
def sample_cascade(x, y, z, nx, ny, nz, c, faces, weight, origins, cell_sizes, res, normal_bias):
    """Trilinear ambient-cube irradiance of cascade c at world (x, y, z) for unit normal n, without
    visibility (probe-to-probe copies). Returns (r, g, b, w_sum); w_sum is the trilinear weight of the
    non-empty probes (0: nothing there)."""
    r, g, b, wsum, _ = sample_cascade_visible(x, y, z, nx, ny, nz, c, faces, weight, weight, origins, cell_sizes,
                                              res, normal_bias, VIS_NONE, 0.0, 0.0, 0.0, weight, origins, cell_sizes,
                                              res, 0.0, 0.0, NUDGE_DIRECTIONS, NO_PLANES, NO_SPANS, NO_BOXES, -1)
    return r, g, b, wsum


@jit
def _pair_weights(oka, wa, va, okb, wb, vb, use_vis):
    """The blend weights of a pair of trilinear corners that differ along the normal's dominant axis, a probe in
    front of the surface and one behind it (or beside it, in a wall): each keeps w * vis, and with visibility the
    part of its partner's trilinear weight that its partner's visibility hides, w_p * (1 - vis_p), moves to it
    scaled by its own visibility. Renormalising the hidden weight over all eight corners (as before) shifted it
    to the probes along the surface as well, away from the surface: the base of a wall beside a 30 cm floor read
    the probes 45 cm up as much as those at the floor (2x Mitsuba there). A probe without data, buried or of
    another region hides its whole weight; a pair hidden on both sides leaves its weight to the renormalisation.
    Returns (weight of a, weight of b)."""
    if not oka:
        va = 0.0
    if not okb:
        vb = 0.0
    ea, eb = wa * va, wb * vb
    if use_vis:
        ha = wa * (1.0 - va)
        hb = wb * (1.0 - vb)
        ea += hb * va
        eb += ha * vb
    return ea, eb


@jit
def _corner_light(corner, fx, fy, fz, ix, iy, iz, c, faces, weight, nudge, origins, h, res, face_x, face_y, face_z,
                  wx, wy, wz, use_vis, vis_mode, x, y, z, nx, ny, nz, vx, vy, vz, vc, vwx, vwy, vwz, alpha,
                  v_origins, v_cell_sizes, v_res, vis_cutoff, nudge_min, nudge_dirs, in_planes, in_spans, in_boxes,
                  region):
    """One trilinear corner of sample_cascade_visible: (ok, trilinear weight, visibility, r, g, b); ok is False for
    a probe without data, buried, or of another region (then the rest is 0)."""
    dx, dy, dz, w, sx, sy, sz = trilinear_corner(corner, fx, fy, fz, ix, iy, iz, c, origins, res)
    if w <= 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0
    w8 = weight[c, sx, sy, sz]
    if w8 == WEIGHT_EMPTY or w8 == WEIGHT_BURIED:  # nothing there / buried in a wall
        return False, w, 0.0, 0.0, 0.0, 0.0
    # where its rays start: the probe centre, world cell (origin + i + d) at (cell + 0.5) * h; then its nudge
    ox = (origins[c, 0] + ix + dx + 0.5) * h
    oy = (origins[c, 1] + iy + dy + 0.5) * h
    oz = (origins[c, 2] + iz + dz + 0.5) * h
    if use_vis:
        start = min(c, v_origins.shape[0] - 1)
        ox, oy, oz = nudged_position(ox, oy, oz, nudge[c, sx, sy, sz], start, v_origins, v_cell_sizes, v_res,
                                     nudge_min, nudge_dirs)
    if in_spans.shape[0] > 0 and containing_volume(ox, oy, oz, in_planes, in_spans, in_boxes) != region:
        return False, w, 0.0, 0.0, 0.0, 0.0  # indoors vs outdoors: another region's probe never blends in
    vis = 1.0
    if use_vis:
        if vis_mode == VIS_PLANE:  # hidden when its rays start behind the sample's tangent plane
            if (ox - x) * nx + (oy - y) * ny + (oz - z) * nz < 0.0:
                vis = 0.0
        else:
            qx, qy, qz = ox - vx, oy - vy, oz - vz
            dist = math.sqrt(qx * qx + qy * qy + qz * qz)
            if dist > 0.0 and vc >= 0:  # the segment stops VISIBILITY_END_VOXELS short of the probe
                t_end = dist - VISIBILITY_END_VOXELS * v_cell_sizes[vc]
                if t_end > 0.0:
                    vis = segment_transmittance(vx, vy, vz, vwx, vwy, vwz, qx / dist, qy / dist, qz / dist,
                                                t_end, alpha, vc, v_origins, v_cell_sizes, v_res, vis_cutoff)
    ax, ay, az = decode_rgb9e5(faces[c, sx, sy, sz, face_x])
    bx, by, bz = decode_rgb9e5(faces[c, sx, sy, sz, face_y])
    cx, cy, cz = decode_rgb9e5(faces[c, sx, sy, sz, face_z])
    return (True, w, vis, wx * ax + wy * bx + wz * cx, wx * ay + wy * by + wz * cy, wx * az + wy * bz + wz * cz)


@jit
def sample_cascade_visible(x, y, z, nx, ny, nz, c, faces, weight, nudge, origins, cell_sizes, res, normal_bias,
                           vis_mode, vx, vy, vz, alpha, v_origins, v_cell_sizes, v_res, vis_cutoff, nudge_min,
                           nudge_dirs, in_planes, in_spans, in_boxes, region):
    """As sample_cascade; with ``vis_mode`` VIS_VOXELS each probe's weight is scaled by the voxel
    transmittance from (vx, vy, vz) (the sample point just outside its voxel) to where the probe's rays start
    (its centre, or where it was nudged out of a wall: ``nudge`` codes, clipgi.probes.nudge); with VIS_PLANE
    only a probe whose rays start behind the plane through (x, y, z) normal to n is hidden (visibility 0). When
    every probe is hidden the visibilities are floored at VISIBILITY_FLOOR instead. With indoor volumes
    (in_planes, in_spans, in_boxes; clipgi.voxels.windows arrays) only the probes whose rays start in the sample's
    ``region`` count (module docstring).
    Returns (r, g, b, w_sum, seen): w_sum stays the plain trilinear weight of the non-empty probes of the region
    (it says whether there is data); ``seen`` is the largest visibility among them (1 without visibility; at
    most VISIBILITY_FLOOR: every probe hidden)."""
    h = cell_sizes[c]
    gx = (x + nx * normal_bias * h) / h - origins[c, 0] - 0.5
    gy = (y + ny * normal_bias * h) / h - origins[c, 1] - 0.5
    gz = (z + nz * normal_bias * h) / h - origins[c, 2] - 0.5
    gx = min(max(gx, 0.0), res[0] - 1.0)
    gy = min(max(gy, 0.0), res[1] - 1.0)
    gz = min(max(gz, 0.0), res[2] - 1.0)
    ix, iy, iz = min(int(gx), res[0] - 2), min(int(gy), res[1] - 2), min(int(gz), res[2] - 2)
    fx, fy, fz = gx - ix, gy - iy, gz - iz
    face_x = 0 if nx >= 0.0 else 1
    face_y = 2 if ny >= 0.0 else 3
    face_z = 4 if nz >= 0.0 else 5
    wx, wy, wz = nx * nx, ny * ny, nz * nz
    r = g = b = 0.0  # the blend with each probe's weight scaled by its visibility ...
    fr = fg = fb = 0.0  # ... and by its visibility floored at VISIBILITY_FLOOR (used when every probe is hidden)
    wsum = 0.0
    wvis = 0.0
    wfloor = 0.0
    seen = 0.0
    # the visibility segments' start cascade: the same for every corner
    use_vis = vis_mode != VIS_NONE
    vc = finest_cascade(vx, vy, vz, v_origins, v_cell_sizes, v_res, 0.0) if vis_mode == VIS_VOXELS else -1
    # ... and their start cell in it (segment_transmittance)
    vwx = vwy = vwz = 0
    if vc >= 0:
        hv = v_cell_sizes[vc]
        vwx, vwy, vwz = math.floor(vx / hv), math.floor(vy / hv), math.floor(vz / hv)
    # the pair axis: the normal's dominant one (see _pair_weights)
    bit = 1 if (abs(nx) >= abs(ny) and abs(nx) >= abs(nz)) else (2 if abs(ny) >= abs(nz) else 4)
    for corner in range(8):
        if corner & bit:
            continue
        oka, wa, va, ar, ag, ab = _corner_light(corner, fx, fy, fz, ix, iy, iz, c, faces, weight, nudge, origins,
                                                 h, res, face_x, face_y, face_z, wx, wy, wz, use_vis, vis_mode, x, y,
                                                 z, nx, ny, nz, vx, vy, vz, vc, vwx, vwy, vwz, alpha, v_origins,
                                                 v_cell_sizes, v_res, vis_cutoff, nudge_min, nudge_dirs, in_planes,
                                                 in_spans, in_boxes, region)
        okb, wb, vb, br, bg, bb = _corner_light(corner | bit, fx, fy, fz, ix, iy, iz, c, faces, weight, nudge,
                                                 origins, h, res, face_x, face_y, face_z, wx, wy, wz, use_vis,
                                                 vis_mode, x, y, z, nx, ny, nz, vx, vy, vz, vc, vwx, vwy, vwz, alpha,
                                                 v_origins, v_cell_sizes, v_res, vis_cutoff, nudge_min, nudge_dirs,
                                                 in_planes, in_spans, in_boxes, region)
        ea, eb_ = _pair_weights(oka, wa, va, okb, wb, vb, use_vis)
        r, g, b, wvis = r + ea * ar + eb_ * br, g + ea * ag + eb_ * bg, b + ea * ab + eb_ * bb, wvis + ea + eb_
        if oka:
            wsum += wa
            seen = max(seen, va)
            wf = wa * max(va, VISIBILITY_FLOOR)
            fr, fg, fb, wfloor = fr + wf * ar, fg + wf * ag, fb + wf * ab, wfloor + wf
        if okb:
            wsum += wb
            seen = max(seen, vb)
            wf = wb * max(vb, VISIBILITY_FLOOR)
            fr, fg, fb, wfloor = fr + wf * br, fg + wf * bg, fb + wf * bb, wfloor + wf
    if seen <= VISIBILITY_FLOOR:  # every probe hidden: the floored blend (the caller hands the share on)
        r, g, b, wvis = fr, fg, fb, wfloor
    if wvis > 0.0:
        r, g, b = r / wvis, g / wvis, b / wvis
    return r, g, b, wsum, seen


@jit
def border_fade(x, y, z, c, origins, cell_sizes, res, fade_xz, fade_y):
    """1 deep inside cascade c, falling linearly to 0 at its border (in cells; one cell kept for filtering);
    negative when outside."""
    h = cell_sizes[c]
    gx = x / h - origins[c, 0]
    gy = y / h - origins[c, 1]
    gz = z / h - origins[c, 2]
    dxz = min(min(gx, res[0] - gx), min(gz, res[2] - gz)) - 1.0
    dy = min(gy, res[1] - gy) - 1.0
    return min(dxz / max(fade_xz, 1e-6), dy / max(fade_y, 1e-6), 1.0)


@jit
def visibility_start(x, y, z, nx, ny, nz, alpha, v_origins, v_cell_sizes, v_res):
    """Where visibility segments from a sample start: the point itself when its voxel is (mostly) empty, else
    the point where the ray along the normal leaves the solid voxels it starts in (at most
    VISIBILITY_ESCAPE_VOXELS voxels: a tilted face voxelizes into a staircase, and stopping in the next step
    would hide every probe from every other column of pixels), plus VISIBILITY_BIAS_VOXELS -- a surface
    point lies in or on the voxels that hold its own surface, which must not hide every probe."""
    px, py, pz, _ = visibility_walk(x, y, z, nx, ny, nz, alpha, v_origins, v_cell_sizes, v_res)
    return px, py, pz


@jit
def visibility_walk(x, y, z, nx, ny, nz, alpha, v_origins, v_cell_sizes, v_res):
    """visibility_start, and whether the walk ended still in a solid voxel (``stuck``: a point at the joint of
    two walls thinner than a voxel, whose walk along n runs up inside the other wall; see resolve_stuck_starts)."""
    vc = finest_cascade(x, y, z, v_origins, v_cell_sizes, v_res, 0.0)
    if vc < 0:
        return x, y, z, False
    h = v_cell_sizes[vc]
    px, py, pz = x, y, z
    for _ in range(VISIBILITY_ESCAPE_VOXELS):
        wx, wy, wz = math.floor(px / h), math.floor(py / h), math.floor(pz / h)
        if alpha[vc, wrap(wx, v_res[0]), wrap(wy, v_res[1]), wrap(wz, v_res[2])] < SOLID_ALPHA8:
            return px, py, pz, False
        t = 1e30  # slab exit distance along n from the voxel [w h, (w + 1) h)
        if nx > 1e-9:
            t = min(t, ((wx + 1) * h - px) / nx)
        elif nx < -1e-9:
            t = min(t, (wx * h - px) / nx)
        if ny > 1e-9:
            t = min(t, ((wy + 1) * h - py) / ny)
        elif ny < -1e-9:
            t = min(t, (wy * h - py) / ny)
        if nz > 1e-9:
            t = min(t, ((wz + 1) * h - pz) / nz)
        elif nz < -1e-9:
            t = min(t, (wz * h - pz) / nz)
        if t > 1e29:
            return px, py, pz, True
        t += VISIBILITY_BIAS_VOXELS * h
        px, py, pz = px + nx * t, py + ny * t, pz + nz * t
    wx, wy, wz = math.floor(px / h), math.floor(py / h), math.floor(pz / h)
    stuck = alpha[vc, wrap(wx, v_res[0]), wrap(wy, v_res[1]), wrap(wz, v_res[2])] >= SOLID_ALPHA8
    return px, py, pz, stuck


@pjit
def visibility_walks_kernel(points, normals, alpha, v_origins, v_cell_sizes, v_res, starts, stuck):
    """starts[i], stuck[i] = visibility_walk of point i (unit normals)."""
    for i in prange(points.shape[0]):
        sx, sy, sz, st = visibility_walk(points[i, 0], points[i, 1], points[i, 2], normals[i, 0], normals[i, 1],
                                         normals[i, 2], alpha, v_origins, v_cell_sizes, v_res)
        starts[i, 0], starts[i, 1], starts[i, 2] = sx, sy, sz
        stuck[i] = st


@pjit
def free_neighbour_kernel(points, alpha, v_origins, v_cell_sizes, v_res, cand, dist):
    """For each point, the nearest point VISIBILITY_BIAS_VOXELS inside each free voxel (alpha < SOLID_ALPHA8)
    among the 26 neighbours of its voxel: cand (N, 26, 3), dist (N, 26) (inf: solid or outside the cascade)."""
    for i in prange(points.shape[0]):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        for k in range(26):
            dist[i, k] = math.inf
        vc = finest_cascade(x, y, z, v_origins, v_cell_sizes, v_res, 0.0)
        if vc < 0:
            continue
        h = v_cell_sizes[vc]
        b = VISIBILITY_BIAS_VOXELS * h
        w0x, w0y, w0z = math.floor(x / h), math.floor(y / h), math.floor(z / h)
        k = 0
        for m in range(27):
            if m == 13:
                continue
            cx, cy, cz = w0x + m % 3 - 1, w0y + (m // 3) % 3 - 1, w0z + m // 9 - 1
            inside = (0 <= cx - v_origins[vc, 0] < v_res[0] and 0 <= cy - v_origins[vc, 1] < v_res[1]
                      and 0 <= cz - v_origins[vc, 2] < v_res[2])
            if inside and alpha[vc, wrap(cx, v_res[0]), wrap(cy, v_res[1]), wrap(cz, v_res[2])] < SOLID_ALPHA8:
                qx = min(max(x, cx * h + b), (cx + 1) * h - b)
                qy = min(max(y, cy * h + b), (cy + 1) * h - b)
                qz = min(max(z, cz * h + b), (cz + 1) * h - b)
                cand[i, k, 0], cand[i, k, 1], cand[i, k, 2] = qx, qy, qz
                dist[i, k] = math.sqrt((qx - x) ** 2 + (qy - y) ** 2 + (qz - z) ** 2)
            k += 1


@jit
def sample_irradiance(x, y, z, nx, ny, nz, faces, weight, nudge, origins, cell_sizes, res, sky_cube,
                      normal_bias, fade_xz, fade_y, vis_mode, alpha, v_origins, v_cell_sizes, v_res, vis_cutoff,
                      nudge_min, nudge_dirs, in_planes, in_spans, in_boxes):
    """Irradiance (W/m^2, RGB) at world point (x, y, z) on a surface with unit normal n: finest cascade,
    blended toward coarser ones near borders, sky outside all cascades. ``vis_mode`` (VIS_NONE, VIS_VOXELS,
    VIS_PLANE): how the voxel scene (alpha, v_origins, v_cell_sizes, v_res) weights each probe by its
    visibility; in_planes, in_spans, in_boxes: the indoor volumes (empty: none; module docstring)."""
    vx, vy, vz = x, y, z
    if vis_mode == VIS_VOXELS:
        vx, vy, vz = visibility_start(x, y, z, nx, ny, nz, alpha, v_origins, v_cell_sizes, v_res)
    return sample_irradiance_from(x, y, z, nx, ny, nz, vx, vy, vz, faces, weight, nudge, origins, cell_sizes, res,
                                  sky_cube, normal_bias, fade_xz, fade_y, vis_mode, alpha, v_origins, v_cell_sizes,
                                  v_res, vis_cutoff, nudge_min, nudge_dirs, in_planes, in_spans, in_boxes)


@jit
def sample_irradiance_from(x, y, z, nx, ny, nz, vx, vy, vz, faces, weight, nudge, origins, cell_sizes, res, sky_cube,
                           normal_bias, fade_xz, fade_y, vis_mode, alpha, v_origins, v_cell_sizes, v_res, vis_cutoff,
                           nudge_min, nudge_dirs, in_planes, in_spans, in_boxes):
    """sample_irradiance with the visibility segments' start (vx, vy, vz) given (VIS_VOXELS)."""
    region = -1
    if in_spans.shape[0] > 0:  # of the point a little in front of its surface (see INDOOR_REGION_PUSH_CELLS)
        push = INDOOR_REGION_PUSH_CELLS * cell_sizes[0]
        region = containing_volume(x + nx * push, y + ny * push, z + nz * push, in_planes, in_spans, in_boxes)
    r = g = b = 0.0
    remaining = 1.0  # weight still to distribute to coarser cascades / the sky
    hidden, hr, hg, hb = False, 0.0, 0.0, 0.0  # the first cascade with data whose probes were all hidden
    for c in range(origins.shape[0]):
        f = border_fade(x, y, z, c, origins, cell_sizes, res, fade_xz, fade_y)
        if f <= 0.0:
            continue
        cr, cg, cb, ws, seen = sample_cascade_visible(x, y, z, nx, ny, nz, c, faces, weight, nudge, origins,
                                                      cell_sizes, res, normal_bias, vis_mode, vx, vy, vz, alpha,
                                                      v_origins, v_cell_sizes, v_res, vis_cutoff, nudge_min,
                                                      nudge_dirs, in_planes, in_spans, in_boxes, region)
        if ws <= 0.0:
            continue
        if seen <= VISIBILITY_FLOOR:  # every probe hidden: the next cascade's share (the first such kept)
            if not hidden:
                hidden, hr, hg, hb = True, cr, cg, cb
            continue
        take = remaining * (1.0 if f >= FADE_DONE else f)
        r += take * cr
        g += take * cg
        b += take * cb
        remaining -= take
        if remaining <= 1e-6:
            return r, g, b
    if hidden:  # all-hidden cascades and no visible probe for what is left: plain trilinear (floored) as before
        return r + remaining * hr, g + remaining * hg, b + remaining * hb
    if region >= 0:  # indoors: the cascades that had probes of the room share the whole weight, never the sky
        got = 1.0 - remaining
        return (r / got, g / got, b / got) if got > 0.0 else (0.0, 0.0, 0.0)
    sr, sg, sb = sky_irradiance(nx, ny, nz, sky_cube)
    return r + remaining * sr, g + remaining * sg, b + remaining * sb


@pjit
def sample_irradiance_many(points, normals, starts, faces, weight, nudge, origins, cell_sizes, res, sky_cube,
                           normal_bias, fade_xz, fade_y, vis_mode, alpha, v_origins, v_cell_sizes, v_res, vis_cutoff,
                           nudge_min, nudge_dirs, in_planes, in_spans, in_boxes, out):
    """out[i] = irradiance of point i (unit normals); with VIS_VOXELS its visibility segments start at
    starts[i] (visibility_walks_kernel, resolve_stuck_starts)."""
    for j in prange(points.shape[0]):
        i = balanced_index(j, points.shape[0])  # points in image order cost unevenly along the image
        r, g, b = sample_irradiance_from(points[i, 0], points[i, 1], points[i, 2], normals[i, 0], normals[i, 1],
                                         normals[i, 2], starts[i, 0], starts[i, 1], starts[i, 2], faces, weight,
                                         nudge, origins, cell_sizes, res, sky_cube, normal_bias, fade_xz, fade_y,
                                         vis_mode, alpha, v_origins, v_cell_sizes, v_res, vis_cutoff, nudge_min,
                                         nudge_dirs, in_planes, in_spans, in_boxes)
        out[i, 0], out[i, 1], out[i, 2] = r, g, b


SIDE_RAY_OFFSET = 1e-4  # m: resolve_stuck_starts' rays leave the point this far along n (off its own surface)


def crossed_walls(points, normals, starts, stuck, occluded) -> int:
    """Mark as ``stuck`` the points whose walk along n went through a surface: the walk leaves the solid voxels
    the point lies in, but a voxel of a wall thinner than it also holds air on the wall's other side -- at low
    (50 cm voxels) a point 30 cm inside a closed room beside its 10 cm wall walked out through the wall, whose
    outside probes then lit it (the fidelity leak test: 407 % of the exterior). One triangle ray per walked point
    (from a hair off its surface to its start) tells; resolve_stuck_starts then finds a start on its side.
    Returns how many were marked."""
    walked = np.flatnonzero(~stuck & np.any(starts != points, axis=1))
    if not len(walked):
        return 0
    o = points[walked] + SIDE_RAY_OFFSET * normals[walked]
    hit = occluded(o, starts[walked] - o, np.ones(len(walked)))
    stuck[walked[hit]] = True
    return int(hit.sum())


def resolve_stuck_starts(points, normals, starts, stuck, voxels, occluded) -> int:
    """Where a point's walk along its normal ends in solid voxels (the joint of a floor and a wall thinner than a
    voxel: the walk runs up inside the wall), every probe would be hidden and the sampler's floor would blend
    them all -- the light outside the room: bright lines along every joint of a closed room (2.4 W/m^2 against
    0.47 on the rest of the thin-wall room's surfaces at medium, no direct light there). The voxels cannot tell
    which of the free voxels around the point lies on its side of the wall; the real triangles can: the start
    moves to the nearest free neighbour (free_neighbour_kernel) that a ray from the point reaches without
    crossing a triangle (``occluded(origins, directions, t_max) -> (N,) bool``, e.g. TriangleOccluder.occluded).
    Updates ``starts`` in place; returns how many points moved."""
    idx = np.flatnonzero(stuck)
    if not len(idx):
        return 0
    p = points[idx]
    _, alpha, v_origins, v_cell_sizes, v_res = voxels.kernel_args()
    cand = np.zeros((len(idx), 26, 3))
    dist = np.zeros((len(idx), 26))
    free_neighbour_kernel(p, alpha, v_origins, v_cell_sizes, v_res, cand, dist)
    order = np.argsort(dist, axis=1)
    dist = np.take_along_axis(dist, order, axis=1)
    cand = np.take_along_axis(cand, order[..., None], axis=1)
    o = p + SIDE_RAY_OFFSET * normals[idx]
    todo = np.arange(len(idx))
    moved = 0
    for k in range(dist.shape[1]):  # nearest first: most points are settled by their first or second candidate
        todo = todo[np.isfinite(dist[todo, k])]
        if not len(todo):
            break
        free = ~occluded(o[todo], cand[todo, k] - o[todo], np.ones(len(todo)))
        starts[idx[todo[free]]] = cand[todo[free], k]
        moved += int(free.sum())
        todo = todo[~free]
    return moved


def check_points_normals(points, normals) -> tuple[np.ndarray, np.ndarray]:
    """Validate (N,3) finite points and non-zero finite normals; ValueError naming the argument."""
    return check_points_directions(points, normals, ("points", "normals"))


VISIBILITY_MODES = {"voxels": VIS_VOXELS, "plane": VIS_PLANE}  # by name (config.feedback_visibility)


def visibility_mode(name: str) -> int:
    """The sampler's vis_mode for a visibility name ("voxels" or "plane"); ValueError otherwise."""
    if name not in VISIBILITY_MODES:
        raise ValueError(f"visibility must be one of {sorted(VISIBILITY_MODES)}, got {name!r}")
    return VISIBILITY_MODES[name]


def irradiance_at(volume, points, normals, sky_cube, voxels=None, visibility: str = "voxels",
                  indoor=None, occluded=None) -> np.ndarray:
    """Public sampler: (N,3) points and normals -> (N,3) float32 irradiance from the volume. ``voxels``: the
    VoxelVolume for visibility-weighted filtering (None: plain trilinear); ``visibility`` with voxels: "voxels"
    (transmittance segments) or "plane" (the tangent-plane test only, see the module docstring); ``indoor``:
    the indoor volumes as (planes, spans, boxes) (scene.indoor_planes() + (scene.indoor_boxes(),)), None: none;
    ``occluded``: a triangle ray test (origins, directions, t_max) -> (N,) bool that decides the visibility start
    of points whose walk ends in solid voxels (resolve_stuck_starts), None: they keep it."""
    mode = visibility_mode(visibility)
    p, n = check_points_normals(points, normals)
    ln = np.sqrt(np.einsum("ij,ij->i", n, n))
    n = n / ln[:, None]
    in_planes, in_spans, in_boxes = NO_VOLUMES if indoor is None else indoor
    cfg = volume.config
    faces, weight, origins, cell_sizes, res = volume.kernel_args()
    if voxels is None:
        vis_mode, alpha, v_origins, v_cell_sizes, v_res = VIS_NONE, weight, origins, cell_sizes, res
    else:
        vis_mode = mode
        _, alpha, v_origins, v_cell_sizes, v_res = voxels.kernel_args()
    out = np.zeros((len(p), 3), np.float64)
    starts = p
    if len(p) and vis_mode == VIS_VOXELS:
        starts, stuck = np.empty_like(p), np.zeros(len(p), np.bool_)
        visibility_walks_kernel(p, n, alpha, v_origins, v_cell_sizes, v_res, starts, stuck)
        if occluded is not None:
            crossed_walls(p, n, starts, stuck, occluded)
            resolve_stuck_starts(p, n, starts, stuck, voxels, occluded)
    if len(p):
        sample_irradiance_many(p, n, starts, faces, weight, volume.nudge, origins, cell_sizes, res,
                               np.asarray(sky_cube, np.float64), cfg.normal_bias_cells, cfg.border_fade_cells_xz,
                               cfg.border_fade_cells_y, vis_mode, alpha, v_origins, v_cell_sizes, v_res,
                               cfg.transmittance_cutoff, float(cfg.probe_nudge_min_voxels), NUDGE_DIRECTIONS,
                               in_planes, in_spans, in_boxes, out)
    return out.astype(np.float32)
