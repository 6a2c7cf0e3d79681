"""The probes' sky control variate (clipgi.probes.update, module docstring): every probe of a trace call adds
the ray set's quadrature error on the open sky, R_f = E_sky,f - sum_i W[i, f] S_i, times its sky visibility on
the face. Checked here: a uniform sky needs none (the face weights integrate a constant exactly), a low sun's
peaked Hosek-Wilkie sky is integrated exactly by an unoccluded probe at 16 and 64 rays (it was -11 .. +8 % off
on the upward face), a probe over a floor gets it on the faces that see sky, and the open ground's E_up from
the GI at the presets' own ray counts (the teleport's 16-ray first pass) is within 3 % of the sky's exact
E_up."""

from __future__ import annotations

import datetime as dt
import math

import numpy as np
import pytest
from probe_fixtures import fill_cells, make_world, sky_control_variate, sky_lookup, small_config

import clipgi
from clipgi.probes.addressing import probe_ids_in_box
from clipgi.probes.update import sky_residual, trace_probes
from clipgi.scene.lights import UniformSky
from clipgi.trace.directions import probe_ray_set
from clipgi.trace.sky import map_sky_cube, sky_arrays

RAY_COUNTS = (16, 64)
# low suns (16 and 17 deg) with a peaked circumsolar sky; the sun's azimuth decides which fixed directions
# see it
LOW_SUNS = {
    "tokyo-16": (35.69, 139.69, dt.datetime(2024, 12, 21, 8, 30, tzinfo=dt.timezone(dt.timedelta(hours=9))),
                 5.0),
    "equator-17": (0.0, 0.0, dt.datetime(2024, 3, 20, 17, 0, tzinfo=dt.UTC), 2.0),
}
FLOAT32_SKY = 1e-6  # the sky map is float32: sums over it agree with float64 cubes to ~1e-7 relative


def low_sun_sky(name):
    ss = clipgi.SunSky(*LOW_SUNS[name])
    assert ss.sun_elevation_deg < 20
    return ss.sky


@pytest.mark.parametrize("n", (16, 64, 1024))
def test_uniform_sky_needs_no_correction(n):
    """A constant sky: the normalised face weights integrate it exactly, R_f = 0 to float rounding."""
    L = np.array([1.3, 0.7, 0.2])
    sky_map, cube = sky_arrays(UniformSky(tuple(L)))
    dirs, fw = probe_ray_set(n)
    fix = sky_residual(fw, sky_lookup(dirs, sky_map), cube)
    assert np.abs(fix).max() <= FLOAT32_SKY * L.max()
    np.testing.assert_allclose(map_sky_cube(sky_map), cube, rtol=1e-7)


@pytest.mark.parametrize("name", LOW_SUNS)
@pytest.mark.parametrize("n", RAY_COUNTS)
def test_open_probe_integrates_a_low_sun_sky_exactly(name, n):
    """Plain NumPy: an unoccluded probe's faces (T = 1 on every ray) are sky_cube to float rounding, whatever
    the quadrature error of the fixed directions without the correction (printed; 16 rays: -11 % / +8 % on the
    upward face)."""
    sky_map, cube = sky_arrays(low_sun_sky(name))
    dirs, fw = probe_ray_set(n)
    S = sky_lookup(dirs, sky_map)
    plain = fw.T @ S
    fix = sky_control_variate(fw, dirs, sky_map, cube)
    np.testing.assert_allclose(fix, sky_residual(fw, S, cube), rtol=1e-12, atol=1e-15)
    corrected = plain + fw.sum(axis=0)[:, None] * fix
    print(name, n, "rays: E_up error without", np.round(100 * (plain[2] / cube[2] - 1), 1), "%")
    lit = cube > 0  # the -y face sees no sky
    np.testing.assert_allclose(corrected[lit], cube[lit], rtol=1e-12)
    assert np.all(np.abs(corrected[~lit]) < 1e-12)
    assert np.abs(plain[2] / cube[2] - 1).max() > 0.005  # the correction has something to correct


def _free_probes(irr):
    o, r = irr.clipmap.origins[0], irr.clipmap.resolution
    return probe_ids_in_box(0, o, o + r, r)[::7]


@pytest.mark.parametrize("n", RAY_COUNTS)
def test_trace_probes_in_free_air_take_the_exact_sky_cube(n):
    """The kernel: probes with no voxels around take sky_cube exactly (to the float32 map's rounding); with
    config.probe_sky_control_variate off, the fixed directions' quadrature error is back."""
    sky_map, cube = sky_arrays(low_sun_sky("tokyo-16"))
    cfg = small_config()
    irr, voxels, _ = make_world(cfg)
    ids = _free_probes(irr)
    out = trace_probes(irr, voxels, ids, n, sky_map, cfg, sky_cube=cube)
    lit = cube > 0
    np.testing.assert_allclose(out["traced"][:, lit], np.broadcast_to(cube[lit], (len(ids), lit.sum())),
                               rtol=FLOAT32_SKY)
    irr2, voxels2, _ = make_world(cfg)
    off = trace_probes(irr2, voxels2, ids, n, sky_map, small_config(probe_sky_control_variate=False),
                       sky_cube=cube)
    assert np.abs(off["traced"][:, 2] / cube[2] - 1).max() > 0.005
    # no sky_cube given: the target is the map's own integral
    irr3, voxels3, _ = make_world(cfg)
    own = trace_probes(irr3, voxels3, ids, n, sky_map, cfg)
    mc = map_sky_cube(sky_map)
    np.testing.assert_allclose(own["traced"][:, lit], np.broadcast_to(mc[lit], (len(ids), lit.sum())),
                               rtol=FLOAT32_SKY)


def test_probe_over_a_floor_is_corrected_where_it_sees_sky():
    """A probe 0.225 m above an opaque floor at 16 rays: its upward face sees only sky (v = 1) and is exact;
    its downward face sees only floor (v ~ 0: a grazing ray or two may pass under the voxels' reach) and keeps
    the floor's value; the side faces see half sky and get about half the open-sky correction."""
    sky_map, cube = sky_arrays(low_sun_sky("equator-17"))
    cfg = small_config()
    irr, voxels, vclip = make_world(cfg)
    Lg = 0.25
    fill_cells(voxels, vclip, lambda p: p[..., 1] < 0.0, (Lg, Lg, Lg))
    po = irr.clipmap.origins[0]
    ids = np.array([[0, *np.mod(po + np.array([4, 2, 4]), irr.clipmap.resolution)]])
    on = trace_probes(irr, voxels, ids, 16, sky_map, cfg, sky_cube=cube)["traced"][0]
    irr2, voxels2, _ = make_world(cfg)
    fill_cells(voxels2, vclip, lambda p: p[..., 1] < 0.0, (Lg, Lg, Lg))
    off = trace_probes(irr2, voxels2, ids, 16, sky_map, small_config(probe_sky_control_variate=False),
                       sky_cube=cube)["traced"][0]
    np.testing.assert_allclose(on[2], cube[2], rtol=FLOAT32_SKY)
    dirs, fw = probe_ray_set(16)
    fix = sky_residual(fw, sky_lookup(dirs, sky_map), cube)  # per unit W T
    up = fw[:, :] * (dirs[:, 1:2] > 0)  # the rays that see sky here: the upper hemisphere (floor below)
    expect = up.sum(axis=0)[:, None] * fix  # v_f R_f with T = 1 above the horizon, 0 below
    for f in (0, 1, 3, 4, 5):
        np.testing.assert_allclose(on[f] - off[f], expect[f], rtol=1e-5, atol=1e-6 * cube.max())
    assert np.all(on >= 0)


@pytest.mark.gl
@pytest.mark.parametrize("quality, trace", [("low", "voxels"), ("medium", "voxels"), ("low", "triangles")])
def test_open_ground_E_up_at_the_presets_rays_within_3_percent_of_the_sky(quality, trace):
    """clipgi.GI on open ground under a low sun, at the preset's own ray counts (the teleport's 16-ray first
    pass, then the queues' rays) on compact clipmaps, rays through the voxels or (exact hits) the triangles:
    E_up 1-2 m above the ground after 4 frames is within 3 % of the sky's exact E_up, sky_cube's upward face
    (tests/test_sunsky.py: within 0.5 % of Mitsuba's path-traced value). Without the control variate this read -11 .. -9 % (red, the sun in the south-east) at
    low; with it -0.14 %, RGB9E5 rounding."""
    from test_sunsky import open_ground

    s = open_ground(clipgi.SunSky(*LOW_SUNS["tokyo-16"]))
    gi = clipgi.GI(s, quality, voxel_resolution=(64, 32, 64), probe_resolution=(32, 16, 32), trace=trace)
    assert gi.config.rays_teleport_first == 16
    cam = clipgi.Camera((0, 1.7, 0), (5, 0.5, 5))
    for _ in range(4):
        gi.update(cam)
    pts = np.array([[x, y, z] for x in (1, 3, 5) for z in (2, 4) for y in (1.0, 2.0)])
    up = gi.irradiance(pts, np.tile([0.0, 1.0, 0.0], (len(pts), 1))).astype(np.float64)
    exact = sky_arrays(s.sky)[1][2]
    err = up / exact - 1
    print(quality, trace, "E_up GI", up.mean(axis=0), "exact", exact, "error % min", np.round(100 * err.min(0), 2),
          "max", np.round(100 * err.max(0), 2))
    assert np.abs(err).max() < 0.03
    assert math.isfinite(float(up.sum()))
