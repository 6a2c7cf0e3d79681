"""Visibility-weighted sampling (probes hidden behind walls lose their say) and the relighting of g-buffer
samples, against plain-NumPy references of the same names."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import clipgi
from clipgi.packing import decode_rgb9e5_array, encode_rgb9e5_array
from clipgi.probes.nudge import NUDGE_DIRECTIONS, NUDGE_MAX_STEPS, NUDGE_STEP_VOXELS
from clipgi.probes.sampling import (
    INDOOR_REGION_PUSH_CELLS,
    SOLID_ALPHA8,
    VISIBILITY_BIAS_VOXELS,
    VISIBILITY_END_VOXELS,
    VISIBILITY_ESCAPE_VOXELS,
    VISIBILITY_FLOOR,
    irradiance_at,
)
from clipgi.probes.volume import WEIGHT_BURIED, IrradianceVolume
from clipgi.trace.sky import sky_arrays
from clipgi.trace.voxel_march import trace_transmittance
from clipgi.voxels.volume import VoxelVolume
from test_sampling import blend_cascades

CFG = clipgi.preset("low", voxel_resolution=(16, 8, 16), voxel_cascades=2, voxel_cell_size=0.25,
                    probe_resolution=(8, 4, 8), probe_cascades=2, probe_cell_size=0.5,
                    border_fade_cells_xz=1.5, border_fade_cells_y=1.0)


def finest(p, o, h, r):
    for c in range(len(o)):
        g = p / h[c] - o[c]
        if np.all(g >= 0) and np.all(g < r):
            return c
    return -1


def visibility_start(p, n, vox):
    _, alpha, o, h, r = vox.kernel_args()
    c = finest(p, o, h, r)
    if c < 0:
        return p
    for _ in range(VISIBILITY_ESCAPE_VOXELS):
        w = np.floor(p / h[c]).astype(int)
        if alpha[c][tuple(np.mod(w, r))] < SOLID_ALPHA8:
            return p
        t = min(((w[a] + (1 if n[a] > 0 else 0)) * h[c] - p[a]) / n[a] for a in range(3) if abs(n[a]) > 1e-9)
        p = p + n * (t + VISIBILITY_BIAS_VOXELS * h[c])
    return p


def nudged_position(q, code, c, vox, nudge_min):
    if code == 0:
        return q
    _, _, o, h, r = vox.kernel_args()
    vc = next((k for k in range(min(c, len(o) - 1), len(o)) if np.all((q / h[k] - o[k] >= 0) & (q / h[k] - o[k] < r))), -1)
    if vc < 0:
        return q
    j, k = divmod(code - 1, NUDGE_MAX_STEPS)
    return q + NUDGE_DIRECTIONS[j] * (nudge_min + k * NUDGE_STEP_VOXELS) * h[vc]


def containing_volume(q, indoor):
    """The first indoor volume (planes, spans, boxes) holding q, -1 for none."""
    if indoor is None:
        return -1
    planes, spans, boxes = indoor
    for v, (s0, cnt) in enumerate(spans):
        if np.all(boxes[v, :3] <= q) and np.all(q <= boxes[v, 3:]) and np.all(
                planes[s0:s0 + cnt, :3] @ q <= planes[s0:s0 + cnt, 3]):
            return v
    return -1


def sample_cascade(p, n, c, irr, vox, start, visibility="voxels", indoor=None, region=-1):
    faces = decode_rgb9e5_array(irr.faces).astype(float)
    o, h, r = irr.clipmap.kernel_args()
    g = np.clip((p + n * CFG.normal_bias_cells * h[c]) / h[c] - o[c] - 0.5, 0, r - 1.0)
    i0 = np.minimum(np.floor(g).astype(int), r - 2)
    f = g - i0
    sel = [0 if n[0] >= 0 else 1, 2 if n[1] >= 0 else 3, 4 if n[2] >= 0 else 5]
    acc, wsum, wvis, seen = np.zeros(3), 0.0, 0.0, 0.0
    acc_floor, wfloor = np.zeros(3), 0.0  # the blend with floored visibilities, for a cascade with every probe hidden
    corners = {}  # d -> (trilinear weight, visibility: 0 for a probe without data / buried / of another region, e)
    for d in np.ndindex(2, 2, 2):
        w = np.prod([f[a] if d[a] else 1 - f[a] for a in range(3)])
        corners[d] = (w, 0.0, np.zeros(3))
        s = tuple(np.mod(o[c] + i0 + d, r))
        if w <= 0 or irr.weight[c][s] in (0, WEIGHT_BURIED):
            continue
        q = (o[c] + i0 + np.array(d) + 0.5) * h[c]
        q = nudged_position(q, irr.nudge[c][s], c, vox, CFG.probe_nudge_min_voxels)
        if containing_volume(q, indoor) != region:
            continue
        wsum += w
        dist = np.linalg.norm(q - start)
        vis = 1.0
        vc = finest(start, *vox.kernel_args()[2:])
        t_end = dist - VISIBILITY_END_VOXELS * vox.clipmap.cell_sizes[max(vc, 0)]
        if visibility == "plane":  # behind the tangent plane through p: hidden
            vis = 0.0 if np.dot(q - p, n) < 0 else 1.0
        elif visibility == "voxels" and dist > 0 and vc >= 0 and t_end > 0:
            vis = float(trace_transmittance(vox, start[None], ((q - start) / dist)[None], t_max=t_end)[0])
        seen = max(seen, vis)
        e = sum(n[a] ** 2 * faces[c][s][sel[a]] for a in range(3))
        corners[d] = (w, vis, e)
        acc_floor, wfloor = acc_floor + w * max(vis, VISIBILITY_FLOOR) * e, wfloor + w * max(vis, VISIBILITY_FLOOR)
    # each corner keeps w * vis plus what its partner across the normal's dominant axis hides, w_p (1 - vis_p),
    # times its own visibility (sampling._pair_weights)
    axis = int(np.argmax(np.abs(n)))  # ties: the first axis, as the kernel
    for d, (w, vis, e) in corners.items():
        pd = list(d)
        pd[axis] = 1 - pd[axis]
        wp, vp, _ = corners[tuple(pd)]
        we = w * vis + (wp * (1.0 - vp) * vis if visibility != "none" else 0.0)  # plain trilinear: no transfer
        acc, wvis = acc + we * e, wvis + we
    if seen <= VISIBILITY_FLOOR:
        acc, wvis = acc_floor, wfloor
    return (acc / wvis if wvis > 0 else acc), wsum, seen


def sample_irradiance(p, n, irr, vox, sky_cube, visibility="voxels", indoor=None):
    o, h, r = irr.clipmap.kernel_args()
    start = visibility_start(p, n, vox) if visibility == "voxels" else p
    region = containing_volume(p + n * INDOOR_REGION_PUSH_CELLS * h[0], indoor)  # a hair in front of the surface

    def sample_c(c):
        return sample_cascade(p, n, c, irr, vox, start, visibility, indoor, region)

    if region < 0:
        return blend_cascades(p, n, sample_c, o, h, r, sky_cube, CFG.border_fade_cells_xz, CFG.border_fade_cells_y)
    # indoors: no open sky; the cascades with probes of the room share the whole weight (the sky's share, found
    # by blending a unit sky, is what they left)
    probes = blend_cascades(p, n, sample_c, o, h, r, np.zeros_like(sky_cube), CFG.border_fade_cells_xz,
                            CFG.border_fade_cells_y)
    left = blend_cascades(p, np.array([1.0, 0, 0]), lambda c: (np.zeros(3), *sample_c(c)[1:]), o, h, r,
                          np.ones_like(sky_cube), CFG.border_fade_cells_xz, CFG.border_fade_cells_y)[0]
    return probes / (1.0 - left) if left < 1.0 else np.zeros(3)


def world_with_wall(seed=0, cfg=CFG):
    """Random probe values, a solid wall slab through the middle of the voxels, some nudged probes."""
    rng = np.random.default_rng(seed)
    vox = VoxelVolume(cfg)
    vox.clipmap.recenter((0.1, 0.3, -0.2))
    o, h, r = vox.clipmap.kernel_args()
    for c in range(2):
        for w in np.ndindex(*r):
            wc = o[c] + np.mod(np.array(w) - o[c], r)
            x = (wc[0] + 0.5) * h[c]
            if -0.1 <= x < 0.15:  # a wall around x = 0, one fine voxel thick
                vox.alpha[c][w] = 255
    vox.alpha[0][rng.random(vox.alpha[0].shape) < 0.02] = 200  # clutter
    irr = IrradianceVolume(cfg)
    irr.clipmap.recenter((0.1, 0.3, -0.2))
    irr.faces[:] = encode_rgb9e5_array(rng.uniform(0, 4, irr.faces.shape + (3,)))
    irr.weight[:] = rng.choice([0, 3, 3, 3, 200, WEIGHT_BURIED], irr.weight.shape).astype(np.uint8)
    irr.nudge[:] = np.where(rng.random(irr.nudge.shape) < 0.2, rng.integers(1, 1 + 26 * 5, irr.nudge.shape), 0)
    return irr, vox, rng


@pytest.mark.parametrize("visibility", ["voxels", "plane"])
@pytest.mark.parametrize("seed", range(3))
def test_visibility_sampler_matches_numpy_reference(seed, visibility):
    irr, vox, rng = world_with_wall(seed)
    lo, hi = irr.clipmap.bounds(1)
    pts = rng.uniform(lo - 0.5, hi + 0.5, (150, 3))
    pts[:10, 0] = rng.choice([-0.1, 0.0, 0.125, 0.15], 10)  # on and in the wall
    nrm = rng.normal(size=(150, 3))
    nrm[:6] = np.eye(3).repeat(2, axis=0) * np.array([[1.0], [-1.0]] * 3)  # the six axes
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    _, cube = sky_arrays(clipgi.UniformSky((0.3, 0.2, 0.1)))
    got = irradiance_at(irr, pts, nrm, cube, vox, visibility=visibility)
    want = np.array([sample_irradiance(p, n, irr, vox, cube, visibility) for p, n in zip(pts, nrm)])
    # 149 of 150 points agree to 1e-6; a point at the coarsest voxel cascade's outer border (x = -6 m) differs
    # by 0.3 %: a visibility segment leaving the clipmap there, where the kernel and this reference enter
    # their last voxel in a different float order.
    close = np.isclose(got, want, rtol=2e-5, atol=2e-5).all(axis=1)
    assert close.mean() >= 0.98
    np.testing.assert_allclose(got, want, rtol=5e-3, atol=2e-5)


def indoor_rooms(rng):
    """Two indoor volumes: a box across the wall, and a rotated box (an oriented volume, its planes tilted)."""
    s = clipgi.Scene()
    s.add_indoor_volume(rng.uniform(-2.0, -0.5, 3), rng.uniform(0.3, 2.0, 3))
    s.add_indoor_volume(center=rng.uniform(-1.5, 1.5, 3), half_extents=rng.uniform(0.3, 1.2, 3),
                        rotation=np.linalg.qr(rng.normal(size=(3, 3)))[0])
    return (*s.indoor_planes(), s.indoor_boxes())


@pytest.mark.parametrize("visibility", ["voxels", "plane", None])
@pytest.mark.parametrize("seed", range(2))
def test_indoor_sampler_matches_numpy_reference(seed, visibility):
    """Random points in, out of and on the borders of two indoor volumes: the kernel matches the reference,
    which keeps only probes of the point's region and gives an indoor point no open sky."""
    irr, vox, rng = world_with_wall(seed + 10)
    indoor = indoor_rooms(rng)
    lo, hi = irr.clipmap.bounds(1)
    pts = rng.uniform(lo - 0.5, hi + 0.5, (150, 3))
    pts[:40] = rng.uniform(indoor[2][0, :3], indoor[2][0, 3:], (40, 3))  # inside the first room
    pts[40:50] = indoor[2][0, :3] + rng.choice([0, 1], (10, 3)) * (indoor[2][0, 3:] - indoor[2][0, :3])  # corners
    nrm = rng.normal(size=(150, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    _, cube = sky_arrays(clipgi.UniformSky((0.3, 0.2, 0.1)))
    voxels = None if visibility is None else vox
    got = irradiance_at(irr, pts, nrm, cube, voxels, visibility=visibility or "voxels", indoor=indoor)
    if visibility is None:  # plain trilinear: the reference with every probe visible
        vox_open = VoxelVolume(CFG)
        vox_open.clipmap.recenter((0.1, 0.3, -0.2))
        irr.nudge[:] = 0
        want = np.array([sample_irradiance(p, n, irr, vox_open, cube, "none", indoor) for p, n in zip(pts, nrm)])
    else:
        want = np.array([sample_irradiance(p, n, irr, vox, cube, visibility, indoor) for p, n in zip(pts, nrm)])
    close = np.isclose(got, want, rtol=2e-5, atol=2e-5).all(axis=1)
    assert close.mean() >= 0.98
    np.testing.assert_allclose(got, want, rtol=5e-3, atol=2e-5)


def test_indoor_volume_keeps_outside_probes_out_and_inside_probes_in():
    """Bright probes outside a room, dark inside (no wall in the voxels at all): with the room declared indoors
    a point inside reads the dark probes only and a point outside the bright ones only; undeclared, both blend."""
    irr, _, _ = world_with_wall()
    o, h, r = irr.clipmap.kernel_args()
    irr.nudge[:] = 0
    irr.weight[:] = 3
    room_lo, room_hi = np.array([-1.0, -0.5, -1.0]), np.array([1.0, 1.0, 1.0])
    for c in range(2):
        for w in np.ndindex(*r):
            centre = (o[c] + np.mod(np.array(w) - o[c], r) + 0.5) * h[c]
            inside = np.all(room_lo <= centre) and np.all(centre <= room_hi)
            irr.faces[c][w] = encode_rgb9e5_array(np.full(3, 0.5 if inside else 10.0))
    s = clipgi.Scene()
    s.add_indoor_volume(room_lo, room_hi)
    indoor = (*s.indoor_planes(), s.indoor_boxes())
    pts = np.array([[0.85, 0.2, 0.1], [1.1, 0.2, 0.1], [0.1, 0.85, -0.9]])  # in, just out, in a corner
    nrm = np.array([[1.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0]])  # (the region is decided 10 cm along n)
    cube = np.full((6, 3), 10.0)  # the open sky as bright as outside (the coarse cascade's thin y fades to it)
    e_in = irradiance_at(irr, pts, nrm, cube, indoor=indoor)
    e_plain = irradiance_at(irr, pts, nrm, cube)
    print("indoor filter: declared", e_in[:, 0], "undeclared", e_plain[:, 0])
    np.testing.assert_allclose(e_in[[0, 2], 0], 0.5, rtol=1e-2)
    np.testing.assert_allclose(e_in[1, 0], 10.0, rtol=1e-2)
    assert 0.6 < e_plain[0, 0] < 9.9 and 0.6 < e_plain[1, 0] < 9.9  # both sides blend without the volume


def test_probes_behind_a_wall_have_no_say():
    """Bright probes on one side of a wall, black on the other: a point on the black side reads ~black."""
    irr, vox, _ = world_with_wall()
    o, h, r = irr.clipmap.kernel_args()
    irr.nudge[:] = 0
    irr.weight[:] = 3
    for c in range(2):
        for w in np.ndindex(*r):
            wc = o[c] + np.mod(np.array(w) - o[c], r)
            irr.faces[c][w] = encode_rgb9e5_array(np.full(3, 10.0 if wc[0] < 0 else 0.0))
    p = np.array([[0.3, 0.3, -0.2]])  # just right of the wall (x = 0.15): the dark side
    e_vis = irradiance_at(irr, p, [[1.0, 0, 0]], np.zeros((6, 3)), vox)
    e_plain = irradiance_at(irr, p, [[1.0, 0, 0]], np.zeros((6, 3)))
    print("dark side of the wall: plain trilinear", e_plain[0], "visibility-weighted", e_vis[0])
    assert e_plain[0, 0] > 0.3 and e_vis[0, 0] < 10.0 * VISIBILITY_FLOOR * 2  # 10 = the bright value


def test_a_hidden_probe_hands_its_weight_to_the_probe_in_front_of_it():
    """Probe light that varies only with height (E = 3 + the probe centre's y in metres), one probe of the trilinear cell hidden
    behind the surface (buried, the corner a floor and a wall share): the point still reads the plain height
    interpolation -- the hidden weight goes to the probe in front of it at its own height, not to all seven
    (then the upper probes' share grew from 1 - f_y to the lower ones' loss: a wall's base beside a 30 cm floor
    read 2x Mitsuba)."""
    irr, vox, _ = world_with_wall()
    vox.alpha[:] = 0  # open voxels: only the buried probe is hidden
    o, h, r = irr.clipmap.kernel_args()
    irr.nudge[:] = 0
    irr.weight[:] = 3
    for c in range(2):
        for w in np.ndindex(*r):
            wy = o[c, 1] + np.mod(w[1] - o[c, 1], r[1])
            irr.faces[c][w] = encode_rgb9e5_array(np.full(3, 3.0 + (wy + 0.5) * h[c]))
    p, n = np.array([[0.3, 0.4, -0.2]]), np.array([[1.0, 0.0, 0.0]])
    g = (p[0] + n[0] * CFG.normal_bias_cells * h[0]) / h[0] - o[0] - 0.5
    i0, f = np.floor(g).astype(int), g - np.floor(g)
    assert 0.2 < f[1] < 0.8 and f[0] > 0.2  # a real share of both heights, and of the probe behind
    want = irradiance_at(irr, p, n, np.zeros((6, 3)), vox)  # no probe hidden: the height interpolation
    behind_low = tuple(np.mod(o[0] + i0 + (0, 0, 0), r))  # x-behind (dx = 0 for n = +x), the lower layer
    irr.weight[0][behind_low] = WEIGHT_BURIED
    e = irradiance_at(irr, p, n, np.zeros((6, 3)), vox)
    ref = sample_irradiance(p[0], n[0], irr, vox, np.zeros((6, 3)))
    print("no probe hidden", want[0, 0], "one hidden", e[0, 0], "reference", ref[0])
    np.testing.assert_allclose(e, want, rtol=1e-5)
    np.testing.assert_allclose(e[0], ref, rtol=1e-5)


def test_a_cascade_whose_probes_are_all_hidden_hands_its_share_on():
    """A point beside a wall two fine voxels thick: the finest cascade's one probe with data lies inside the wall
    (hidden, bright), the one on the point's side is empty; the coarse cascade has a visible probe (dim). The point
    reads the coarse cascade, not the floored blend of hidden probes (the eaves' bright lines: a wall-top point
    whose walk crossed wall and roof voxels, every finest probe hidden, read the probes nudged into the walls)."""
    tall = dataclasses.replace(CFG, voxel_resolution=(16, 16, 16), probe_resolution=(8, 8, 8))  # no fade in y at the point
    irr, vox, _ = world_with_wall(cfg=tall)
    vo, vh, vr = vox.clipmap.kernel_args()
    for w in np.ndindex(*vr):
        if 0.25 <= (vo[0, 0] + np.mod(w[0] - vo[0, 0], vr[0]) + 0.5) * vh[0] < 0.5:
            vox.alpha[0][w] = 255  # the wall now spans x = 0 .. 0.5 m in the fine voxels
    o, h, r = irr.clipmap.kernel_args()
    irr.nudge[:] = 0
    for c in range(2):
        for w in np.ndindex(*r):
            x = (o[c, 0] + np.mod(w[0] - o[c, 0], r[0]) + 0.5) * h[c]
            irr.weight[c][w] = 0 if (c == 0 and x > 0.6) else 3
            irr.faces[c][w] = encode_rgb9e5_array(np.full(3, 1.0 if c == 1 else 10.0))
    p, n = np.array([[0.55, 0.3, -0.2]]), np.array([[1.0, 0, 0]])
    e = irradiance_at(irr, p, n, np.zeros((6, 3)), vox)
    want = sample_irradiance(p[0], n[0], irr, vox, np.zeros((6, 3)))
    plain = irradiance_at(irr, p, n, np.zeros((6, 3)))
    print("all-hidden finest cascade: kernel", e[0], "reference", want, "plain trilinear", plain[0])
    np.testing.assert_allclose(e[0], 1.0, rtol=1e-2)
    np.testing.assert_allclose(e[0], want, rtol=1e-5)
    assert plain[0, 0] > 5.0  # the finest cascade alone, as the old rule read it


# ---- relighting g-buffer samples (clipgi.relight) --------------------------------------------------
@pytest.mark.parametrize("visibility", ["voxels", "plane"])
def test_relight_samples_with_given_direct_light(visibility):
    irr, vox, rng = world_with_wall(1)
    from clipgi.relight import relight_samples
    from clipgi.voxels.lighting import lighting_args

    s = clipgi.Scene()
    s.sky = clipgi.UniformSky(0.5)
    args = lighting_args(s, CFG, irr, sky_arrays(s.sky)[1])
    n = 40
    pos = rng.uniform(-1, 1, (n, 3))
    nrm = rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    alb = rng.uniform(0, 1, (n, 3))
    emi = rng.uniform(0, 2, (n, 3))
    direct = rng.uniform(0, 5, (n, 3))
    got = relight_samples(vox, args, pos, nrm, alb, emi, direct, visibility=visibility)
    e_ind = irradiance_at(irr, pos, nrm, args.sky_cube, vox, visibility=visibility)
    want = alb / math.pi * (direct + e_ind) + emi
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5)
    with pytest.raises(ValueError, match="visibility must be one of"):
        relight_samples(vox, args, pos, nrm, alb, emi, direct, visibility="none")
    with pytest.raises(ValueError, match="visibility must be one of"):
        irradiance_at(irr, pos, nrm, args.sky_cube, vox, visibility=True)
    from clipgi.config import FEEDBACK_VISIBILITY
    from clipgi.probes.sampling import VISIBILITY_MODES

    assert set(FEEDBACK_VISIBILITY) == set(VISIBILITY_MODES)  # the config's names are the sampler's


def test_relight_samples_computes_the_sun_when_no_direct_light_is_given():
    """Open voxels, a sun at 40 deg: albedo / pi * (E sin + sky irradiance) for an upward surface."""
    from clipgi.relight import relight_samples
    from clipgi.voxels.lighting import lighting_args

    vox = VoxelVolume(CFG)
    vox.clipmap.recenter((0, 0, 0))
    irr = IrradianceVolume(CFG)
    irr.clipmap.recenter((0, 0, 0))  # all probes empty: the sampler falls back to the sky
    s = clipgi.Scene()
    s.sky = clipgi.UniformSky(0.2)
    s.sun = clipgi.Sun.from_angles(40.0, 0.0, 6.0)
    args = lighting_args(s, CFG, irr, sky_arrays(s.sky)[1])
    got = relight_samples(vox, args, [[0.1, 0.2, 0.3]], [[0, 1.0, 0]], [[0.5, 0.5, 0.5]], [[0, 0, 0.0]])
    want = 0.5 / math.pi * (6.0 * math.sin(math.radians(40)) + math.pi * 0.2)
    np.testing.assert_allclose(got, want, rtol=1e-4)
    # under an opaque slab the sun is gone, only the (unoccluded) sky term of empty probes is left
    o, h, r = vox.clipmap.kernel_args()
    vox.alpha[:, :, 3:5, :] = 255
    shade = relight_samples(vox, args, [[0.1, -1.2, 0.3]], [[0, 1.0, 0]], [[0.5, 0.5, 0.5]], [[0, 0, 0.0]])
    np.testing.assert_allclose(shade, 0.5 / math.pi * math.pi * 0.2, rtol=1e-3)
