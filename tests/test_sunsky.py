"""clipgi.SunSky: sun position (astral) and the Hosek-Wilkie sky against Mitsuba 3's ``sunsky`` emitter, the
open ground's E_up from the GI against Mitsuba's path tracer, night, and bad input.

Measured here (Mitsuba 3.9.1, see shared/notes/sunsky.md): sun direction within 0.02 deg of Mitsuba's for the
20 places and times below; sky radiance over the upper hemisphere equal to Mitsuba's to float32 precision
(mean relative error < 1e-4 for turbidity 2-6, sun elevation 5-80 deg); sun irradiance within 1 %.
"""

from __future__ import annotations

import datetime as dt
import itertools
import math

import numpy as np
import pytest

import clipgi
from clipgi.scene import sunsky as S

UTC = dt.UTC


def tz(hours: float) -> dt.timezone:
    return dt.timezone(dt.timedelta(hours=hours))


# 20 places and times: both hemispheres, the tropics, the Arctic summer, both sides of the date line,
# half-hour time zones, morning / noon / evening, a sun just above the horizon and one below it.
PLACES = [
    (47.61, -122.33, dt.datetime(2024, 6, 21, 12, 0, tzinfo=tz(-7))),     # Seattle, solstice
    (35.69, 139.69, dt.datetime(2010, 7, 10, 15, 0, tzinfo=tz(9))),       # Tokyo (Mitsuba's default)
    (35.69, 139.69, dt.datetime(2024, 12, 21, 8, 30, tzinfo=tz(9))),
    (-33.87, 151.21, dt.datetime(2023, 1, 15, 18, 45, tzinfo=tz(11))),    # Sydney, summer evening
    (-33.87, 151.21, dt.datetime(2023, 7, 15, 9, 10, tzinfo=tz(10))),
    (51.48, 0.0, dt.datetime(2025, 3, 20, 12, 0, tzinfo=UTC)),            # Greenwich, equinox
    (0.0, 0.0, dt.datetime(2024, 3, 20, 17, 0, tzinfo=UTC)),
    (0.0, -78.5, dt.datetime(2022, 9, 23, 7, 15, tzinfo=tz(-5))),         # Quito-ish
    (69.65, 18.96, dt.datetime(2024, 6, 21, 23, 30, tzinfo=tz(2))),       # Tromso, midnight sun
    (64.15, -21.94, dt.datetime(2021, 10, 1, 14, 20, tzinfo=UTC)),        # Reykjavik
    (28.61, 77.21, dt.datetime(2024, 5, 1, 6, 30, tzinfo=tz(5.5))),       # Delhi, half-hour zone
    (27.70, 85.32, dt.datetime(2024, 11, 11, 16, 0, tzinfo=tz(5.75))),    # Kathmandu, +5:45
    (-54.80, -68.30, dt.datetime(2024, 12, 21, 21, 0, tzinfo=tz(-3))),    # Ushuaia, low evening sun
    (21.31, -157.86, dt.datetime(2024, 8, 1, 13, 0, tzinfo=tz(-10))),     # Honolulu, near zenith
    (-1.29, 36.82, dt.datetime(2024, 2, 29, 10, 0, tzinfo=tz(3))),        # Nairobi, leap day
    (40.71, -74.01, dt.datetime(2024, 1, 5, 7, 35, tzinfo=tz(-5))),       # New York, just after sunrise
    (55.75, 37.62, dt.datetime(2026, 4, 2, 19, 0, tzinfo=tz(3))),         # Moscow, dusk
    (-13.16, -72.55, dt.datetime(2030, 6, 1, 11, 0, tzinfo=tz(-5))),
    (-17.71, 178.07, dt.datetime(2024, 9, 9, 16, 20, tzinfo=tz(12))),     # Fiji, by the date line
    (34.05, -118.24, dt.datetime(2024, 7, 4, 22, 0, tzinfo=tz(-7))),      # Los Angeles, night
]


def mitsuba():
    pytest.importorskip("mitsuba", reason='needs the reference extra: pip install "clipgi[reference]"')
    from clipgi.reference.variant import activate, is_vectorized, select_variant

    variant = select_variant()
    return activate(variant), is_vectorized(variant)


def mitsuba_eval(mi, vectorized: bool, emitter, dirs: np.ndarray) -> np.ndarray:
    """Radiance (N, 3) of a Mitsuba emitter arriving from world directions dirs (N, 3)."""
    import drjit as dr

    if vectorized:
        si = dr.zeros(mi.SurfaceInteraction3f, len(dirs))
        si.wi = mi.Vector3f(np.ascontiguousarray(-dirs.T, np.float32))
        return np.array(emitter.eval(si), np.float64).T
    out = np.zeros((len(dirs), 3))
    for i, d in enumerate(dirs):
        si = dr.zeros(mi.SurfaceInteraction3f)
        si.wi = mi.Vector3f(*(-d).astype(float))
        out[i] = np.array(emitter.eval(si), np.float64).reshape(3)
    return out


def mitsuba_sunsky(mi, sun_direction, turbidity, albedo=0.3, sun_scale=0.0, sky_scale=S.CIE_Y_INTEGRAL_NM):
    from clipgi.reference.convert import SUNSKY_TO_WORLD

    return mi.load_dict({"type": "sunsky", "sun_direction": mi.ScalarVector3f(sun_direction),
                         "to_world": mi.ScalarTransform4f(SUNSKY_TO_WORLD), "turbidity": float(turbidity),
                         "albedo": float(albedo), "sun_scale": float(sun_scale), "sky_scale": float(sky_scale)})


def upper_hemisphere(n: int, seed: int = 1) -> np.ndarray:
    """Stratified uniform directions over the upper hemisphere (y >= 0)."""
    k = int(math.sqrt(n))
    rng = np.random.default_rng(seed)
    u = (np.arange(k)[:, None] + rng.random((k, k))) / k
    v = (np.arange(k)[None, :] + rng.random((k, k))) / k
    y = u.reshape(-1)
    phi = 2 * math.pi * v.reshape(-1)
    r = np.sqrt(np.maximum(0.0, 1 - y * y))
    return np.stack([r * np.cos(phi), y, r * np.sin(phi)], axis=1)


def angle_deg(a, b) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, float(np.dot(a, b))))))


# -- sun position ------------------------------------------------------------------------------------


def test_direction_frame_and_a_known_sun():
    """North -Z, east +X, Y up; Seattle at 12:00 PDT on the June solstice: the sun stands ~62 deg high in the
    south-south-east (NOAA: elevation 61.98, azimuth 143.4)."""
    ss = clipgi.SunSky(47.61, -122.33, dt.datetime(2024, 6, 21, 12, 0, tzinfo=tz(-7)))
    assert ss.sun_elevation_deg == pytest.approx(62.0, abs=0.3)
    assert ss.sun_azimuth_deg == pytest.approx(143.4, abs=0.5)
    d = np.array(ss.sun.direction)
    assert d[1] > 0.85 and d[0] > 0 and d[2] > 0  # up, east, south
    assert np.allclose(S.direction_from_compass(0, 0), (0, 0, -1)) and np.allclose(S.direction_from_compass(0, 90), (1, 0, 0))
    # clipgi's own azimuth (from +Z toward +X) is 180 - compass
    want = clipgi.Sun.from_angles(ss.sun_elevation_deg, 180.0 - ss.sun_azimuth_deg).direction
    np.testing.assert_allclose(d, want, atol=1e-9)


@pytest.mark.mitsuba
def test_sun_direction_within_half_a_degree_of_mitsuba():
    mi, _ = mitsuba()
    errors = []
    for lat, lon, when in PLACES:
        off = when.utcoffset().total_seconds() / 3600.0
        em = mi.load_dict({"type": "sunsky", "latitude": lat, "longitude": lon, "timezone": off,
                           "year": when.year, "month": when.month, "day": when.day, "hour": float(when.hour),
                           "minute": float(when.minute), "second": float(when.second)})
        m = np.array(mi.traverse(em)["sun_direction"], np.float64).reshape(3)
        # Mitsuba's local frame: z up, its azimuth A (clockwise from north) at phi = atan2(y, x) = A - 180
        el = math.degrees(math.asin(max(-1.0, min(1.0, m[2]))))
        az = math.degrees(math.atan2(m[1], m[0])) + 180.0
        ours = clipgi.SunSky(lat, lon, when)
        errors.append(angle_deg(S.direction_from_compass(el, az), ours.sun_direction))
    print(f"sun direction error vs Mitsuba (deg): max {max(errors):.4f} mean {float(np.mean(errors)):.4f}")
    assert max(errors) < 0.5


# -- sky radiance ------------------------------------------------------------------------------------


@pytest.mark.mitsuba
def test_sky_radiance_matches_mitsuba_turbidity_2_to_6_elevation_5_to_80():
    mi, vec = mitsuba()
    dirs = upper_hemisphere(4096 if vec else 400)
    table = {}
    for T in (2.0, 3.0, 4.0, 5.0, 6.0):
        for el in (5.0, 10.0, 20.0, 40.0, 60.0, 80.0):
            sd = np.array(S.direction_from_compass(el, 200.0))
            ref = mitsuba_eval(mi, vec, mitsuba_sunsky(mi, sd, T), dirs)
            ours = clipgi.HosekWilkieSky(tuple(sd), T, 0.3).radiance_in(dirs).astype(np.float64)
            rel = np.abs(ours - ref).sum(axis=1) / np.maximum(ref.sum(axis=1), 1e-12)
            table[(T, el)] = float(rel.mean())
    for (T, el), e in table.items():
        print(f"T {T:g} elevation {el:>4g}: mean relative error {100 * e:.4f} %")
    assert max(table.values()) < 0.10  # the line
    assert max(table.values()) < 1e-3  # what holds: the same model and tables


@pytest.mark.mitsuba
def test_sun_irradiance_matches_mitsuba_within_two_percent():
    mi, vec = mitsuba()
    solid = 2 * math.pi * (1 - math.cos(math.radians(S.SUN_HALF_APERTURE_DEG)))
    worst = 0.0
    for T in (2.0, 4.0, 6.0):
        for el in (5.0, 20.0, 60.0):
            sd = np.array(S.direction_from_compass(el, 100.0))
            em = mitsuba_sunsky(mi, sd, T, sun_scale=S.CIE_Y_INTEGRAL_NM, sky_scale=0.0)
            E_ref = mitsuba_eval(mi, vec, em, sd[None, :])[0] * solid  # Mitsuba's sun disk is uniform
            E = S.sun_irradiance(el, T)
            worst = max(worst, float(np.max(np.abs(E / E_ref - 1))))
    print(f"sun irradiance vs Mitsuba: worst {100 * worst:.2f} %")
    assert worst < 0.02


def test_low_sun_is_dimmer_and_redder():
    es = {el: S.sun_irradiance(el, 3.0) for el in (3.0, 10.0, 30.0, 70.0)}
    Y = {el: float(e @ [0.2126, 0.7152, 0.0722]) for el, e in es.items()}
    assert Y[3.0] < Y[10.0] < Y[30.0] < Y[70.0]
    ratio = {el: e[2] / e[0] for el, e in es.items()}  # blue / red
    assert ratio[3.0] < ratio[10.0] < ratio[30.0] < ratio[70.0]
    assert 100 < Y[70.0] < 200  # clear noon: ~150 W/m^2 in clipgi's (luminous / 683) units
    # more haze, less sun
    assert S.sun_irradiance(30.0, 8.0)[1] < S.sun_irradiance(30.0, 2.0)[1]


# -- open ground: E_up ------------------------------------------------------------------------------------

GROUND_CASES = [
    (47.61, -122.33, dt.datetime(2024, 6, 21, 12, 0, tzinfo=tz(-7)), 3.0),  # sun 62 deg
    (35.69, 139.69, dt.datetime(2024, 12, 21, 8, 30, tzinfo=tz(9)), 5.0),  # 16 deg, south-east
    (0.0, 0.0, dt.datetime(2024, 3, 20, 17, 0, tzinfo=UTC), 2.0),  # 17 deg, west
]


def open_ground(sunsky):
    from clipgi.scenes.shapes import box

    s = clipgi.Scene("open ground under the physical sky")
    b = box((-400, -2, -400), (400, 0, 400))
    s.add_mesh(b.vertices, b.faces, albedo=0.3)
    s.set_sunsky(sunsky)
    return s


@pytest.mark.mitsuba
@pytest.mark.parametrize("case", GROUND_CASES, ids=["seattle-62", "tokyo-16", "equator-17"])
def test_open_sky_cube_matches_mitsuba_path_traced(case, tmp_path, monkeypatch):
    """The sky's exact ambient cube (what GI uses beyond its cascades) against Mitsuba's path-traced E_up
    under its own sunsky: within 4 standard errors + 0.5 % (measured -0.1 .. -0.5 %, inside the noise)."""
    pytest.importorskip("mitsuba", reason='needs the reference extra: pip install "clipgi[reference]"')
    from clipgi.reference import cache as ref_cache
    from clipgi.reference import reference_irradiance
    from clipgi.trace.sky import sky_arrays

    monkeypatch.setenv(ref_cache.CACHE_ENV, str(tmp_path / "cache"))
    s = open_ground(clipgi.SunSky(*case))
    pts = np.array([[1.0, 1.0, 2.0], [3.0, 2.0, 4.0], [-2.0, 1.5, 1.0], [4.0, 1.0, -3.0]])
    ref, se = reference_irradiance(s, pts, np.tile([0.0, 1.0, 0.0], (4, 1)), spp=4096, return_stderr=True)
    ref, se = ref.mean(axis=0), se.mean(axis=0) / 2.0  # 4 independent points
    cube = sky_arrays(s.sky)[1][2]
    print("E_up cube", cube, "Mitsuba", ref, "+-", se, "error %", 100 * (cube / ref - 1))
    assert np.all(np.abs(cube - ref) < 4 * se + 0.005 * ref)


@pytest.mark.mitsuba
@pytest.mark.gl
@pytest.mark.parametrize("case", GROUND_CASES, ids=["seattle-62", "tokyo-16", "equator-17"])
def test_open_ground_E_up_from_gi_within_3_percent_of_mitsuba(case, tmp_path, monkeypatch):
    """clipgi.GI at low (small clipmaps) on open ground, at the preset's own rays (the teleport's 16-ray first
    pass): E_up 1-2 m above it within 3 % of Mitsuba's path-traced value. The free-air probes keep that pass's
    estimate (at low only 16 free probes are re-traced a frame), and 16 fixed directions integrate a peaked
    low-sun sky to -11 % / +8 % (red) depending on the sun's azimuth; the probes' sky control variate
    (clipgi.probes.update) makes an unoccluded face the sky's exact cube at any ray count. Measured before it
    only with rays_teleport_first=512: 0.0-0.5 %; with it at 16 rays: see shared/notes/sunsky.md."""
    pytest.importorskip("mitsuba", reason='needs the reference extra: pip install "clipgi[reference]"')
    from clipgi.reference import cache as ref_cache
    from clipgi.reference import reference_irradiance

    monkeypatch.setenv(ref_cache.CACHE_ENV, str(tmp_path / "cache"))
    s = open_ground(clipgi.SunSky(*case))
    gi = clipgi.GI(s, "low", voxel_resolution=(64, 32, 64), probe_resolution=(32, 16, 32))
    assert gi.config.rays_teleport_first == 16
    cam = clipgi.Camera((0, 1.7, 0), (5, 0.5, 5))
    for _ in range(8):
        gi.update(cam)
    pts = np.array([[x, y, z] for x in (1, 3, 5) for z in (2, 4) for y in (1.0, 2.0)])
    up = gi.irradiance(pts, np.tile([0.0, 1.0, 0.0], (len(pts), 1))).mean(axis=0)
    ref = reference_irradiance(s, pts[:4], np.tile([0.0, 1.0, 0.0], (4, 1)), spp=4096).mean(axis=0)
    print("E_up GI", up, "Mitsuba", ref, "error %", 100 * (up / ref - 1))
    np.testing.assert_allclose(up, ref, rtol=0.03)


# -- night ------------------------------------------------------------------------------------------


def test_night_and_twilight_are_dim_finite_and_non_negative():
    dirs = np.concatenate([upper_hemisphere(2500), -upper_hemisphere(400)])
    start = dt.datetime(2024, 3, 20, 0, 0, tzinfo=UTC)
    seen_night = False
    prev = None
    for lat, lon in ((51.48, 0.0), (78.2, 15.6), (-89.9, 0.0)):  # London, Svalbard, the South Pole
        for k in range(24 * 4):
            when = start + dt.timedelta(minutes=15 * k)
            ss = clipgi.SunSky(lat, lon, when)
            L = ss.sky.radiance_in(dirs)
            E = np.asarray(ss.sun.irradiance)
            assert np.all(np.isfinite(L)) and np.all(L >= 0) and np.all(np.isfinite(E)) and np.all(E >= 0)
            assert np.all(np.isfinite(ss.sky.mean_radiance)) and np.all(ss.sky.mean_radiance >= 0)
            if ss.sun_elevation_deg < 0:
                assert np.all(E == 0)
                assert L.max() < 40.0  # a horizon sun's sky is ~10-30; twilight only dims it
            if ss.sun_elevation_deg < -12:
                seen_night = True
                assert L[:2500].max() < 1e-2 and L[:2500].min() > 0  # dark, but not black
            prev = ss
    assert seen_night and prev is not None
    # twilight dims monotonically with the sun's depression
    f = [S.twilight_factor(h) for h in (0.0, -3.0, -6.0, -12.0, -18.0, -40.0)]
    assert f[0] == 1.0 and all(a > b for a, b in itertools.pairwise(f)) and f[-1] > 0


def test_night_sky_goes_through_the_gi_sky_arrays_and_the_reference_converter():
    from clipgi.trace.sky import sky_arrays

    ss = clipgi.SunSky(51.48, 0.0, dt.datetime(2024, 12, 21, 22, 0, tzinfo=UTC))
    assert ss.sun_elevation_deg < -30
    m, cube = sky_arrays(ss.sky)
    assert m.shape == (32, 64, 3) and np.all(np.isfinite(m)) and np.all(m >= 0)
    assert np.all(np.isfinite(cube)) and np.all(cube >= 0) and np.all(cube[3] == 0)  # nothing from below


def test_sky_arrays_cube_is_the_exact_integral():
    """The ambient cube of a HosekWilkieSky (4x supersampled map) against a fine quadrature: within 0.3 %."""
    from clipgi.trace.sky import sky_arrays

    sky = clipgi.SunSky(35.69, 139.69, dt.datetime(2024, 12, 21, 8, 30, tzinfo=tz(9)), 5.0).sky
    cube = sky_arrays(sky)[1]
    w, h = 1024, 512
    u, v = np.meshgrid((np.arange(w) + 0.5) / w, (np.arange(h) + 0.5) / h)
    phi, theta = (u - 0.5) * 2 * math.pi, v * math.pi
    d = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), -np.sin(theta) * np.cos(phi)], -1).reshape(-1, 3)
    L = sky.radiance_in(d).astype(np.float64)
    dw = (np.sin(theta) * (math.pi / h) * (2 * math.pi / w)).reshape(-1)
    E_up = (L * (np.clip(d[:, 1], 0, None) * dw)[:, None]).sum(axis=0)
    np.testing.assert_allclose(cube[2], E_up, rtol=3e-3)


def test_set_sunsky_sets_sun_and_sky_and_logs_a_lighting_change():
    s = clipgi.Scene()
    rev = s.revision
    ss = clipgi.SunSky(10.0, 20.0, dt.datetime(2024, 5, 5, 12, 0, tzinfo=tz(1)), turbidity=4.0, ground_albedo=(0.1, 0.2, 0.3))
    s.set_sunsky(ss)
    assert isinstance(s.sky, clipgi.HosekWilkieSky) and isinstance(s.sky, clipgi.Sky)
    assert s.sun.direction == pytest.approx(ss.sun_direction)
    assert s.sky.ground_albedo == (0.1, 0.2, 0.3) and s.sky.turbidity == 4.0
    assert s.revision > rev
    with pytest.raises(TypeError):
        s.set_sunsky("noon")


# -- bad input ------------------------------------------------------------------------------------

GOOD = {"latitude": 45.0, "longitude": 7.0, "when": dt.datetime(2024, 6, 1, 12, 0, tzinfo=UTC)}


@pytest.mark.parametrize("arg, value, words", [
    ("when", dt.datetime(2024, 6, 1, 12, 0), ["when", "timezone-aware", "naive"]),
    ("when", "2024-06-01T12:00Z", ["when", "datetime"]),
    ("latitude", 90.5, ["latitude", "[-90, 90]"]),
    ("latitude", -91, ["latitude", "[-90, 90]"]),
    ("latitude", float("nan"), ["latitude", "[-90, 90]"]),
    ("longitude", 180.01, ["longitude", "[-180, 180]"]),
    ("longitude", "east", ["longitude", "[-180, 180]"]),
    ("turbidity", 0.5, ["turbidity", "[1, 10]"]),
    ("turbidity", 10.5, ["turbidity", "[1, 10]"]),
    ("ground_albedo", 1.2, ["ground_albedo", "[0, 1]"]),
    ("ground_albedo", (0.1, -0.1, 0.2), ["ground_albedo", "[0, 1]"]),
])
def test_bad_input_names_the_argument_and_the_range(arg, value, words):
    kw = dict(GOOD, **{arg: value})
    with pytest.raises(ValueError) as e:
        clipgi.SunSky(**kw)
    for w in words:
        assert w in str(e.value), (w, str(e.value))


def test_bad_sky_input():
    with pytest.raises(ValueError, match=r"turbidity.*\[1, 10\]"):
        clipgi.HosekWilkieSky((0, 1, 0), turbidity=11)
    with pytest.raises(ValueError, match="sun_direction"):
        clipgi.HosekWilkieSky((0, 0, 0))
    with pytest.raises(ValueError, match=r"ground_albedo.*\[0, 1\]"):
        clipgi.HosekWilkieSky((0, 1, 0), ground_albedo=-0.1)


# -- command line ------------------------------------------------------------------------------------


@pytest.mark.parametrize("extra, needle", [
    (["--place", "47.6,-122.3", "--when", "2024-06-21T12:00"], "UTC offset"),
    (["--place", "95,10", "--when", "2024-06-21T12:00Z"], "latitude must be in [-90, 90]"),
    (["--place", "45,190", "--when", "2024-06-21T12:00Z"], "longitude must be in [-180, 180]"),
    (["--place", "45", "--when", "2024-06-21T12:00Z"], "--place must be LAT,LON"),
    (["--place", "45,7", "--when", "noon"], "--when must be an ISO 8601"),
    (["--place", "45,7"], "go together"),
    (["--place", "45,7", "--when", "2024-06-21T12:00Z", "--turbidity", "12"], "turbidity must be in [1, 10]"),
    (["--place", "45,7", "--when", "2024-06-21T12:00Z", "--ground-albedo", "2"], "ground_albedo must be in [0, 1]"),
])
def test_cli_bad_place_or_time_is_one_line_and_exit_2(extra, needle, capsys, tmp_path):
    from clipgi.cli import main

    code = main(["render", "--builtin", "cornell_box", "--size", "16x16", "-o", str(tmp_path / "x.png"), *extra])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert needle in err and len(err.splitlines()) == 1, err


@pytest.mark.gl
def test_cli_render_with_place_and_time(tmp_path, capsys):
    from clipgi.cli import main
    from clipgi.render import read_image

    out = tmp_path / "v.png"
    assert main(["render", "--builtin", "village", "--size", "64x36", "--place", "47.6,-122.3",
                 "--when", "2024-06-21T18:30-07:00", "-o", str(out)]) == 0
    assert "sun elevation" in capsys.readouterr().err
    assert read_image(out).max() > 0


@pytest.mark.mitsuba
def test_reference_converter_day_sunsky_night_envmap():
    mi, _ = mitsuba()
    from clipgi.reference import to_mitsuba
    from clipgi.reference.cache import result_key

    keys = []
    for hour in (12, 23):
        s = open_ground(clipgi.SunSky(51.48, 0.0, dt.datetime(2024, 12, 21, hour, 0, tzinfo=UTC)))
        d = to_mitsuba(s)
        assert d["sky"]["type"] == ("sunsky" if hour == 12 else "envmap")
        assert "sun" not in d or hour == 12  # a zero-irradiance sun is left out
        mi.load_dict(d)
        keys.append(result_key("irradiance", s, {}, {}, "scalar_rgb"))
    assert keys[0] != keys[1]


def test_moon_lights_the_night_dimly():
    full = clipgi.SunSky(51.48, 0.0, dt.datetime(2024, 12, 14, 23, 0, tzinfo=UTC))  # full moon 2024-12-15, 66 deg up
    assert full.sun_elevation_deg < -30 and full.moon.elevation_deg > 50
    E = np.asarray(full.moon.irradiance)
    assert 1e-4 < float(E @ [0.2126, 0.7152, 0.0722]) < 5e-4  # ~0.1-0.3 lux / 683
    assert E[0] > E[2]  # sunlight through the same air: not bluer than the sun
    assert np.all(np.asarray(full.sun.irradiance) == 0)
    s = clipgi.Scene()
    s.set_sunsky(full, moon=True)
    assert s.sun.direction == pytest.approx(full.moon.direction)
    s.set_sunsky(full)
    assert max(s.sun.irradiance) == 0
    # new moon (2024-12-30): far dimmer; a moon below the horizon gives nothing
    new = clipgi.SunSky(51.48, 0.0, dt.datetime(2024, 12, 30, 12, 0, tzinfo=UTC))
    assert max(new.moon.irradiance) < 0.05 * max(E)
    down = clipgi.SunSky(51.48, 0.0, dt.datetime(2024, 12, 28, 23, 0, tzinfo=UTC))
    assert down.moon.elevation_deg < 0 and max(down.moon.irradiance) == 0
    day = clipgi.SunSky(51.48, 0.0, dt.datetime(2024, 12, 15, 12, 0, tzinfo=UTC))
    assert day.light.direction == pytest.approx(day.sun.direction)
