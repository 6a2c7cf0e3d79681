"""Sun and sky from a place and a time: ``clipgi.SunSky(latitude, longitude, when, turbidity, ground_albedo)``.

- **Sun position**: the ``astral`` package (NOAA solar equations), geometric elevation (no refraction: the
  sky model takes the true elevation, and Mitsuba's ``sunsky`` has none either), azimuth clockwise from north.
- **World frame**: Y up, north = -Z, east = +X (as ``clipgi.viewer.daylight``): a compass azimuth A and
  elevation h give ``d = (sin A cos h, sin h, -cos A cos h)``; clipgi's own azimuth (from +Z toward +X,
  ``Sun.from_angles``) is ``180 - A``.
- **Sky**: the Hosek-Wilkie (2012) RGB sky model, its tables read from ``data/hosek_wilkie_rgb.npz`` (taken
  unchanged from the datasets Mitsuba 3 ships, 3-clause BSD, Hosek & Wilkie; ``tools/extract_hosek_wilkie.py``,
  licence in ``data/HOSEK_WILKIE_LICENSE.txt``). Coefficients are interpolated linearly in turbidity (1..10)
  and ground albedo (0..1) and by the model's quintic Bezier in ``(elevation / 90 deg)^(1/3)``, as in
  Mitsuba's ``sunsky``. Radiance is zero below the horizon (Mitsuba's too: the ground is geometry).
- **Sun irradiance**: the Hosek-Wilkie (2013) solar radiance (RGB, limb darkening baked in) integrated over
  the solar disk (half-angle 0.2679 deg), so a low sun is dimmer and redder (the atmosphere's path).
- **Units**: Mitsuba's RGB ``sunsky`` returns spectral radiance per nm; clipgi's linear RGB is that times
  106.75 nm (the integral of CIE y-bar; it is the tables' raw value), i.e. "CIE-Y-weighted" W/(m^2 sr) and W/m^2: 683 x the Y channel is luminance
  (cd/m^2) / illuminance (lux). A clear noon sun is ~100-150 W/m^2 of it, the sky's pi L ~20-30 W/m^2, the
  scale clipgi's built-in scenes already use.
- **Night**: below the horizon the sun's irradiance is 0 (``.moon``: the moon as a dim directional light,
  ``.light``: the sun by day, the moon by night; ``scene.set_sunsky(s, moon=True)`` uses it); the sky is the model's horizon-sun sky (its
  coefficients at elevation 0, the true sun direction for the angle gamma) dimmed by a twilight factor of
  10^(0.4 h) for h in [-6, 0] deg (civil twilight, ~2.4 decades) and a further 0.3 decades/deg below, plus
  a constant night sky (~1e-3 cd/m^2, bluish). It is finite and >= 0 everywhere.

Why Hosek-Wilkie and not Preetham: Mitsuba's wheel ships the Hosek-Wilkie tables under a licence that allows
keeping them here, so the model the issue asks for costs nothing more than Preetham's formulas would.

Measured against Mitsuba 3.9.1's ``sunsky`` (``tests/test_sunsky.py``, ``shared/notes/sunsky.md``): sun
direction within 0.035 deg (mean 0.012) over 20 places and times; sky radiance over the upper hemisphere within
1e-6 mean relative error for turbidity 2-6 and sun elevations 5-80 deg (same model and tables); sun irradiance
within 0.21 % (1 % at 10 deg, where Mitsuba's 3-deg irradiance table interpolates); the sky's ambient-cube E_up
within 0.6 % of Mitsuba's path-traced E_up on open ground.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
from dataclasses import dataclass
from functools import cache

import numpy as np

from ..validation import check_int
from .lights import Sun

DATA_FILE = os.path.join(os.path.dirname(__file__), "data", "hosek_wilkie_rgb.npz")
TURBIDITY_RANGE = (1.0, 10.0)
# Integral of the CIE 1931 y-bar function (nm) over Mitsuba's table: per-nm spectral radiance -> clipgi
# W/(m^2 sr); Mitsuba's MI_CIE_Y_NORMALIZATION is its inverse (the 1-nm CIE table gives 106.857, +0.1 %).
CIE_Y_INTEGRAL_NM = 106.7502593994140625
# Mitsuba's constant from the spectral solar radiance to its RGB sun table (SPEC_TO_RGB_SUN_CONV).
SPEC_TO_RGB_SUN = 467.069280386
SUN_HALF_APERTURE_DEG = 0.5 * 0.5358
SUN_SEGMENTS = 45
# Twilight: decades of sky radiance lost per degree of sun depression, down to -6 deg, then below.
TWILIGHT_DECADES_PER_DEG = (0.4, 0.3)
CIVIL_TWILIGHT_DEG = -6.0
# Full moon at the zenith above the atmosphere: ~0.25 lux -> clipgi units (lux / 683), as a colour the sun's
MOON_FULL_ILLUMINANCE_LUX = 0.25
SYNODIC_MONTH_DAYS = 29.530588
# Night sky radiance (airglow + starlight, ~1e-3 cd/m^2), bluish, in clipgi's units.
NIGHT_SKY_RADIANCE = (1.2e-6, 1.5e-6, 2.2e-6)


@cache
def _tables() -> dict[str, np.ndarray]:
    with np.load(DATA_FILE) as d:
        return {k: np.asarray(d[k], np.float64) for k in ("sky_params", "sky_rad", "sun_rad")}


def _check_range(name: str, value, lo: float, hi: float, what: str = "") -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in [{lo:g}, {hi:g}]{what}, got {value!r}") from None
    if not (lo <= v <= hi):
        raise ValueError(f"{name} must be in [{lo:g}, {hi:g}]{what}, got {value!r}")
    return v


def _check_albedo(value) -> tuple[float, float, float]:
    try:
        a = np.asarray(value, np.float64).reshape(-1)
    except (TypeError, ValueError):
        a = np.zeros(0)
    if a.size == 1:
        a = np.repeat(a, 3)
    if a.size != 3 or not np.all(np.isfinite(a)) or np.any(a < 0.0) or np.any(a > 1.0):
        raise ValueError(f"ground_albedo must be in [0, 1] (one number or RGB), got {value!r}")
    return (float(a[0]), float(a[1]), float(a[2]))


def _lerp_turbidity_albedo(table: np.ndarray, turbidity: float, albedo) -> np.ndarray:
    """table (10 turbidity, 2 albedo, 6 control points, 3 RGB, ...) -> (6, 3, ...)."""
    t = turbidity - 1.0
    i0 = min(math.floor(t), 8)
    f = t - i0
    tt = table[i0] * (1.0 - f) + table[i0 + 1] * f  # (2, 6, 3, ...)
    a = np.asarray(albedo, np.float64).reshape((1, 3) + (1,) * (tt.ndim - 3))
    return tt[0] * (1.0 - a) + tt[1] * a


def _bezier(ctrl: np.ndarray, elevation_rad: float) -> np.ndarray:
    """The model's quintic Bezier over x = (elevation / (pi/2))^(1/3); ctrl (6, ...)."""
    x = min(max(2.0 * elevation_rad / math.pi, 0.0), 1.0) ** (1.0 / 3.0)
    x = min(x, 1.0 - 1e-7)
    w = np.array([1, 5, 10, 10, 5, 1], np.float64) * x ** np.arange(6) * (1.0 - x) ** (5 - np.arange(6))
    return np.tensordot(w, ctrl, axes=(0, 0))


def sky_coefficients(elevation_deg: float, turbidity: float, ground_albedo) -> tuple[np.ndarray, np.ndarray]:
    """Hosek-Wilkie coefficients A..I (3, 9) and the mean radiance per channel (3,) for a sun at
    ``elevation_deg`` (clamped to [0, 90])."""
    tab = _tables()
    el = math.radians(min(max(float(elevation_deg), 0.0), 90.0))
    params = _bezier(_lerp_turbidity_albedo(tab["sky_params"], turbidity, ground_albedo), el)
    rad = _bezier(_lerp_turbidity_albedo(tab["sky_rad"], turbidity, ground_albedo), el)
    return params, rad


def hosek_wilkie(cos_theta: np.ndarray, gamma: np.ndarray, params: np.ndarray, rad: np.ndarray) -> np.ndarray:
    """Sky radiance (N, 3) for view cos(theta) to the zenith and angle gamma to the sun (N,); cos_theta >= 0."""
    ct = np.clip(np.asarray(cos_theta, np.float64), 0.0, 1.0)[:, None]
    g = np.asarray(gamma, np.float64)[:, None]
    cg = np.cos(g)
    A, B, C, D, E, F, G, H, I = (params[:, k][None, :] for k in range(9))
    c1 = 1.0 + A * np.exp(B / (ct + 0.01))
    chi = (1.0 + cg * cg) / np.power(1.0 + I * I - 2.0 * I * cg, 1.5)
    c2 = C + D * np.exp(E * g) + F * cg * cg + G * chi + H * np.sqrt(ct)
    return c1 * c2 * rad[None, :]


def twilight_factor(elevation_deg: float) -> float:
    """Sky dimming for a sun at ``elevation_deg`` below the horizon (1 at or above it)."""
    h = float(elevation_deg)
    if h >= 0.0:
        return 1.0
    a, b = TWILIGHT_DECADES_PER_DEG
    decades = a * max(h, CIVIL_TWILIGHT_DEG) + b * min(h - CIVIL_TWILIGHT_DEG, 0.0)
    return 10.0 ** max(decades, -30.0)


def sun_irradiance(elevation_deg: float, turbidity: float, samples: int = 64) -> np.ndarray:
    """Direct solar irradiance (3,) on a plane facing the sun, in clipgi units: the Hosek-Wilkie (2013) RGB
    solar radiance (limb darkening baked in) integrated over the disk; 0 when the sun is below the horizon."""
    el = math.radians(float(elevation_deg))
    if el <= 0.0:
        return np.zeros(3)
    tab = _tables()["sun_rad"]
    t = turbidity - 1.0
    i0 = min(math.floor(t), 8)
    f = t - i0
    coef = tab[i0] * (1.0 - f) + tab[i0 + 1] * f  # (45, 3, 4, 6)
    el = min(el, 0.5 * math.pi)
    pos = min(math.floor((2.0 * el / math.pi) ** (1.0 / 3.0) * SUN_SEGMENTS), SUN_SEGMENTS - 1)
    x = el - 0.5 * math.pi * (pos / SUN_SEGMENTS) ** 3
    c = np.tensordot(x ** np.arange(4), coef[pos], axes=(0, 1))  # (3, 6) in powers of cos psi
    # E = 2 pi int_0^alpha L(gamma) sin(gamma) d gamma, cos psi = sqrt(1 - sin^2 gamma / sin^2 alpha)
    alpha = math.radians(SUN_HALF_APERTURE_DEG)
    u = (np.arange(samples) + 0.5) / samples
    gamma = alpha * u
    cos_psi = np.sqrt(np.clip(1.0 - (np.sin(gamma) / math.sin(alpha)) ** 2, 0.0, 1.0))
    L = (cos_psi[:, None] ** np.arange(6)[None, :]) @ c.T  # (samples, 3)
    E = 2.0 * math.pi * (L * np.sin(gamma)[:, None]).sum(axis=0) * (alpha / samples)
    return np.maximum(E * SPEC_TO_RGB_SUN, 0.0)


def direction_from_compass(elevation_deg: float, azimuth_deg: float) -> tuple[float, float, float]:
    """World direction toward elevation h, compass azimuth A (clockwise from north): north -Z, east +X."""
    h, a = math.radians(elevation_deg), math.radians(azimuth_deg)
    return (math.sin(a) * math.cos(h), math.sin(h), -math.cos(a) * math.cos(h))


@dataclass(eq=False)
class HosekWilkieSky:
    """The Hosek-Wilkie clear sky for a sun direction (world, toward the sun), turbidity in [1, 10] and ground
    albedo in [0, 1]; zero radiance below the horizon; a twilight / night sky when the sun is below it."""

    sun_direction: tuple[float, float, float]
    turbidity: float = 3.0
    ground_albedo: tuple[float, float, float] | float = 0.3
    # the world-frame lat-long map handed to kernels averages map_supersample^2 samples per texel, and the
    # ambient cube integrates at that finer resolution (the circumsolar peak is a few degrees wide)
    map_supersample: int = 4

    def __post_init__(self):
        try:
            d = np.asarray(self.sun_direction, np.float64).reshape(-1)
        except (TypeError, ValueError):
            d = np.zeros(0)
        if d.size != 3 or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-12:
            raise ValueError(f"HosekWilkieSky.sun_direction must be 3 finite numbers, not zero, got {self.sun_direction!r}")
        d = d / np.linalg.norm(d)
        self.sun_direction = (float(d[0]), float(d[1]), float(d[2]))
        self.turbidity = _check_range("turbidity", self.turbidity, *TURBIDITY_RANGE, " (the Hosek-Wilkie model's range)")
        self.ground_albedo = _check_albedo(self.ground_albedo)
        self.map_supersample = check_int(self.map_supersample, "HosekWilkieSky.map_supersample", lo=1, hi=16)
        self._params, self._rad = sky_coefficients(self.sun_elevation_deg, self.turbidity, self.ground_albedo)
        self._scale = twilight_factor(self.sun_elevation_deg)
        self._mean = None

    @property
    def sun_elevation_deg(self) -> float:
        return math.degrees(math.asin(max(-1.0, min(1.0, self.sun_direction[1]))))

    def radiance_in(self, directions: np.ndarray) -> np.ndarray:
        """Radiance W/(m^2 sr) arriving from world ``directions`` (..., 3) -> (..., 3) float32."""
        shape = np.shape(directions)
        d = np.asarray(directions, np.float64).reshape(-1, 3)
        n = np.linalg.norm(d, axis=1)
        d = d / np.where(n > 0, n, 1.0)[:, None]
        up = d[:, 1] >= 0.0
        out = np.zeros((d.shape[0], 3))
        if np.any(up):
            du = d[up]
            gamma = np.arccos(np.clip(du @ np.asarray(self.sun_direction), -1.0, 1.0))
            # the RGB fit dips a little below zero near the horizon for a horizon sun: clipped (Mitsuba keeps it)
            L = np.maximum(hosek_wilkie(du[:, 1], gamma, self._params, self._rad), 0.0) * self._scale
            if self._scale < 1.0:
                L = L + np.asarray(NIGHT_SKY_RADIANCE)
            out[up] = L
        out = np.nan_to_num(np.maximum(out, 0.0), nan=0.0, posinf=0.0)
        return out.reshape(shape[:-1] + (3,)).astype(np.float32)

    @property
    def mean_radiance(self) -> np.ndarray:
        """Solid-angle mean radiance over the whole sphere (the lower half is zero), as EnvironmentSky's."""
        if self._mean is None:
            w, h = 128, 64
            u = (np.arange(w) + 0.5) / w
            v = (np.arange(h) + 0.5) / h
            uu, vv = np.meshgrid(u, v)
            phi, theta = (uu - 0.5) * 2 * math.pi, vv * math.pi
            d = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), -np.sin(theta) * np.cos(phi)], -1)
            L = self.radiance_in(d.reshape(-1, 3)).astype(np.float64)
            wt = np.sin(theta).reshape(-1)
            self._mean = ((L * wt[:, None]).sum(0) / (wt.sum())).astype(np.float32)
        return self._mean


class SunSky:
    """Sun and sky at ``latitude`` (deg, north +), ``longitude`` (deg, east +) and ``when`` (a timezone-aware
    ``datetime``), with ``turbidity`` in [1, 10] and ``ground_albedo`` in [0, 1] (one number or RGB).

    ``.sun``: a ``clipgi.Sun`` (irradiance 0 when the sun is below the horizon); ``.sky``: a
    ``HosekWilkieSky``; ``scene.set_sunsky(sunsky)`` sets both. See the module docstring for frames and units.
    """

    def __init__(self, latitude: float, longitude: float, when: _dt.datetime, turbidity: float = 3.0,
                 ground_albedo=0.3):
        self.latitude = _check_range("latitude", latitude, -90.0, 90.0, " degrees")
        self.longitude = _check_range("longitude", longitude, -180.0, 180.0, " degrees")
        if not isinstance(when, _dt.datetime):
            # ValueError like every other bad argument here (the CLI turns it into one line and exit 2)
            raise ValueError(f"when must be a timezone-aware datetime.datetime, got {type(when).__name__}")  # noqa: TRY004
        if when.tzinfo is None or when.tzinfo.utcoffset(when) is None:
            raise ValueError("when must be a timezone-aware datetime (e.g. datetime(..., tzinfo=timezone.utc)), "
                             f"got the naive {when.isoformat()}")
        self.when = when
        self.turbidity = _check_range("turbidity", turbidity, *TURBIDITY_RANGE, " (the Hosek-Wilkie model's range)")
        self.ground_albedo = _check_albedo(ground_albedo)
        self.sun_elevation_deg, self.sun_azimuth_deg = solar_position(self.latitude, self.longitude, when)
        self.sun_direction = direction_from_compass(self.sun_elevation_deg, self.sun_azimuth_deg)
        self._sky = None

    @property
    def sun(self) -> Sun:
        E = sun_irradiance(self.sun_elevation_deg, self.turbidity)
        return Sun(self.sun_direction, tuple(float(v) for v in E), angular_radius_deg=SUN_HALF_APERTURE_DEG)

    @property
    def moon(self) -> Sun:
        """The moon as a directional light (``astral``'s position and phase): full moon ~0.25 lux at the zenith
        (3.7e-4 W/m^2 in these units), dimmed by phase (Allen's lunar magnitude, 0.026 mag/deg + 4e-9 deg^-4) and
        by the atmosphere as the sun is at the same elevation; irradiance 0 below the horizon."""
        el, az, phase_days = lunar_position(self.latitude, self.longitude, self.when)
        alpha = abs(180.0 - 360.0 * (phase_days % SYNODIC_MONTH_DAYS) / SYNODIC_MONTH_DAYS)  # phase angle, deg
        phase = 10.0 ** (-0.4 * (0.026 * alpha + 4e-9 * alpha**4))
        E = np.zeros(3)
        if el > 0.0:
            zenith = sun_irradiance(90.0, self.turbidity)
            sun = sun_irradiance(el, self.turbidity)
            y = float(zenith @ [0.2126, 0.7152, 0.0722])
            E = sun / y * (MOON_FULL_ILLUMINANCE_LUX / 683.0) * phase
        return Sun(direction_from_compass(el, az), tuple(float(v) for v in E), angular_radius_deg=0.26)

    @property
    def light(self) -> Sun:
        """The sun while it is up, else the moon while that is up, else the (dark) sun."""
        if self.sun_elevation_deg > 0.0:
            return self.sun
        m = self.moon
        return m if max(m.irradiance) > 0.0 else self.sun

    @property
    def sky(self) -> HosekWilkieSky:
        if self._sky is None:
            self._sky = HosekWilkieSky(self.sun_direction, self.turbidity, self.ground_albedo)
        return self._sky

    def __repr__(self) -> str:
        return (f"SunSky(latitude={self.latitude:g}, longitude={self.longitude:g}, when={self.when.isoformat()}, "
                f"turbidity={self.turbidity:g}, sun elevation {self.sun_elevation_deg:.2f} deg, azimuth "
                f"{self.sun_azimuth_deg:.2f} deg)")


def lunar_position(latitude: float, longitude: float, when: _dt.datetime) -> tuple[float, float, float]:
    """(elevation, compass azimuth) in degrees and the phase in days (0 new, ~14.8 full), from ``astral``."""
    from astral import Observer
    from astral import moon as _moon

    obs = Observer(latitude=latitude, longitude=longitude, elevation=0.0)
    utc = when.astimezone(_dt.UTC)
    return float(_moon.elevation(obs, utc)), float(_moon.azimuth(obs, utc)) % 360.0, float(_moon.phase(utc.date()))


def solar_position(latitude: float, longitude: float, when: _dt.datetime) -> tuple[float, float]:
    """(geometric elevation, compass azimuth clockwise from north) in degrees, from ``astral``."""
    from astral import Observer
    from astral import sun as _sun

    obs = Observer(latitude=latitude, longitude=longitude, elevation=0.0)
    el = _sun.elevation(obs, when, with_refraction=False)
    az = _sun.azimuth(obs, when)
    return float(el), float(az) % 360.0
