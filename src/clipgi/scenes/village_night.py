"""The village at night, lit by ``lights`` point and spot lights (issue 16, "a thousand lights").

:func:`village` with the sun off and a dim, bluish night sky (NIGHT_SKY_RADIANCE: pi L ~ 0.0006 W/m^2), and two
kinds of lamps, placed with ``seed``:

- window lights: a warm point light WINDOW_LIGHT_INSET m inside each window of every house, at the window's
  middle (range WINDOW_LIGHT_RANGE); a quarter of the lights at most, chosen among the windows with ``seed``;
- street lamps: downward spots LAMP_HEIGHT m above the terrain along LANES (a street in front of the houses, a
  lane behind them, a ring road round the village and a grid of straight lanes across the terrain, which is
  NIGHT_TERRAIN_SIZE m square: twice the day village's, so a thousand lamps stand ~13 m apart), evenly spaced along
  the lanes' whole length (so more lights make the streets denser, not longer), alternating sides of the lane
  LAMP_SIDE_OFFSET m off its axis, jittered along it; none inside a house's yard.

Every light has a finite ``range`` (LAMP_RANGE, WINDOW_LIGHT_RANGE): what the light grid bins
(clipgi.trace.light_grid). The lamps are lights only (no pole or fixture meshes). ``scene.metadata`` is the
village's plus ``night`` True, ``street_lamps`` and ``window_lights`` (counts) and ``lamp_spacing`` (m).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from ..scene import UniformSky
from .village import DOOR_SIZE, FENCE_OFFSET, FLOOR_SLAB, HOUSES, WINDOW_SILL, WINDOW_SIZE, _local_xz, village

# W/(m^2 sr), bluish: pi * mean ~ 0.0006 W/m^2, a moonlit night's order next to the day village's 20 W/m^2 of sky
NIGHT_SKY_RADIANCE = (0.00012, 0.00017, 0.00032)
MAX_LIGHTS = 16_384  # the GL lighting pass keeps one light a texture row (llvmpipe: at most 16,384 rows)

LAMP_HEIGHT = 5.0  # m above the terrain
LAMP_INTENSITY = (40.0, 30.0, 16.0)  # W/sr on the axis (warm sodium-white): 1.6 W/m^2 on the ground below
LAMP_CONE_DEG = (30.0, 50.0)  # inner, outer half-angles: a pool ~ 2 LAMP_HEIGHT tan(50) = 12 m across
LAMP_RANGE = 9.0  # m: past the pool's rim (5 m / cos 50 = 7.8 m away)
LAMP_RADIUS = 0.1  # m (the bulb; soft shadows in reference renders)
LAMP_SIDE_OFFSET = 1.5  # m from the lane's axis, alternating sides
LAMP_JITTER = 0.3  # of the spacing, along the lane
YARD_CLEARANCE = 1.0  # m beyond a house's fence line where no lamp stands

WINDOW_LIGHT_INTENSITY = (6.0, 4.5, 2.5)  # W/sr, a warm room lamp
WINDOW_LIGHT_RANGE = 6.0  # m
WINDOW_LIGHT_RADIUS = 0.05
WINDOW_LIGHT_INSET = 0.8  # m inside the wall from the window
WINDOW_SHARE = 0.25  # at most this fraction of the lights are window lights

# Lanes: polylines in (x, z), metres, on a terrain of NIGHT_TERRAIN_SIZE m square centred on the origin: so many
# lanes that a thousand lamps stand ~13 m apart, their pools (2 LAMP_HEIGHT tan(outer) ~ 12 m
# across) apart too; on the village's 256 m a thousand lamps would stand 3 m apart, one glare.
NIGHT_TERRAIN_SIZE = 512.0
LANE_HALF_LENGTH = 240.0
_RING = [(40.0 * math.cos(a), 40.0 * math.sin(a)) for a in np.linspace(0.0, 2.0 * math.pi, 33)]
_GRID = (48.0, 80.0, 112.0, 144.0, 176.0, 208.0)  # lanes at +- these x and z, beyond the village's streets
LANES = (
    [(-LANE_HALF_LENGTH, 14.0), (LANE_HALF_LENGTH, 14.0)],  # the street in front of the houses (toward the camera)
    [(-LANE_HALF_LENGTH, -36.0), (LANE_HALF_LENGTH, -36.0)],  # the lane behind them
    [(10.0, -LANE_HALF_LENGTH), (10.0, LANE_HALF_LENGTH)],  # a cross street
    _RING,
    *[[(s * x, -LANE_HALF_LENGTH), (s * x, LANE_HALF_LENGTH)] for x in _GRID for s in (-1.0, 1.0)],
    *[[(-LANE_HALF_LENGTH, s * z), (LANE_HALF_LENGTH, s * z)] for z in _GRID for s in (-1.0, 1.0)],
)


def _window_lights(house: dict, world_from_house: np.ndarray, t: float) -> list[np.ndarray]:
    """World positions of one light behind each window of ``house`` (the windows village()'s _house_parts cuts)."""
    L, D = house["length"], house["depth"]
    hl, hd = 0.5 * L, 0.5 * D
    ww, wh = WINDOW_SIZE
    dw = DOOR_SIZE[0]
    inner = D - 2 * t

    def centres(length, count, skip=None):
        out = []
        for k in range(count):
            uc = length * (k + 1) / (count + 1)
            if skip is None or uc + 0.5 * ww + 0.2 < skip[0] or uc - 0.5 * ww - 0.2 > skip[1]:
                out.append(uc)
        return out

    door_u = 0.3 * L
    walls = [((-hl, hd - 0.5 * t), (hl, hd - 0.5 * t), centres(L, max(2, int(L // 3)),
                                                               skip=(door_u - 0.5 * dw, door_u + 0.5 * dw))),
             ((hl, -hd + 0.5 * t), (-hl, -hd + 0.5 * t), centres(L, max(2, int(L // 3.5)))),
             ((hl - 0.5 * t, hd - t), (hl - 0.5 * t, -hd + t), centres(inner, 1)),
             ((-hl + 0.5 * t, -hd + t), (-hl + 0.5 * t, hd - t), centres(inner, 1))]
    y = FLOOR_SLAB[1] + WINDOW_SILL + 0.5 * wh
    out = []
    for a, b, us in walls:
        a, b = np.asarray(a), np.asarray(b)
        d = (b - a) / np.linalg.norm(b - a)
        n = np.array([-d[1], d[0]])
        if np.dot(n, -(a + b) * 0.5) < 0:  # toward the house's middle
            n = -n
        for u in us:
            p = a + d * u + n * WINDOW_LIGHT_INSET
            out.append((world_from_house @ np.array([p[0], y, p[1], 1.0]))[:3])
    return out


def _in_a_yard(x: float, z: float) -> bool:
    for house in HOUSES:
        lx, lz = _local_xz(house, np.array(x), np.array(z))
        if (abs(lx) < 0.5 * house["length"] + FENCE_OFFSET + YARD_CLEARANCE
                and abs(lz) < 0.5 * house["depth"] + FENCE_OFFSET + YARD_CLEARANCE):
            return True
    return False


def _lamp_sites(n: int, rng: np.random.Generator) -> tuple[list[tuple[float, float]], float]:
    """n lamp sites (x, z) evenly along LANES, and the spacing used (shrunk until n fit outside the yards)."""
    segments = []
    for lane in LANES:
        for a, b in itertools.pairwise(lane):
            a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
            segments.append((a, b, float(np.linalg.norm(b - a))))
    total = sum(s[2] for s in segments)
    if n == 0:
        return [], 0.0
    spacing = total / n
    jitter = rng.uniform(-LAMP_JITTER, LAMP_JITTER, 8 * n + 64)
    for _ in range(64):
        sites = []
        s0 = 0.0  # arc length where the current segment starts
        k = 0
        for a, b, length in segments:
            d = (b - a) / length
            side = np.array([-d[1], d[0]])
            i0 = math.ceil(s0 / spacing - 0.5)
            while (i0 + 0.5) * spacing < s0 + length and len(sites) < n:
                u = (i0 + 0.5 + jitter[k % len(jitter)]) * spacing - s0
                u = min(max(u, 0.0), length)
                p = a + d * u + side * (LAMP_SIDE_OFFSET if k % 2 == 0 else -LAMP_SIDE_OFFSET)
                k += 1
                i0 += 1
                if not _in_a_yard(float(p[0]), float(p[1])):
                    sites.append((float(p[0]), float(p[1])))
            s0 += length
        if len(sites) >= n:
            return sites[:n], spacing
        spacing *= 0.95
    raise ValueError(f"could not place {n} street lamps along the lanes")  # pragma: no cover


def village_night(lights: int = 1000, seed: int = 0, **village_kwargs):
    """The village at night with ``lights`` point and spot lights placed with ``seed`` (module docstring);
    ``village_kwargs`` go to clipgi.scenes.village (tree_count, resolution, wall_thickness, ...; not the sun's
    or the sky's, which the night sets)."""
    if isinstance(lights, bool) or not isinstance(lights, (int, np.integer)) or not 0 <= int(lights) <= MAX_LIGHTS:
        raise ValueError(f"village_night lights must be an integer in [0, {MAX_LIGHTS}], got {lights!r}")
    for k in ("sun_elevation_deg", "sun_azimuth_deg", "sun_irradiance", "sky_radiance"):
        if k in village_kwargs:
            raise ValueError(f"village_night sets the sun and sky itself: drop {k}")
    village_kwargs.setdefault("terrain_size", NIGHT_TERRAIN_SIZE)
    if village_kwargs["terrain_size"] < 2 * LANE_HALF_LENGTH + 12.0:
        raise ValueError(f"village_night needs terrain_size >= {2 * LANE_HALF_LENGTH + 12.0:g} m (its lanes span "
                         f"{2 * LANE_HALF_LENGTH:g} m), got {village_kwargs['terrain_size']}")
    n = int(lights)
    scene = village(seed=seed, **village_kwargs)
    scene.sun = None
    scene.sky = UniformSky(NIGHT_SKY_RADIANCE)
    rng = np.random.default_rng([int(seed), 16])  # its own stream: the trees stay where village(seed) put them
    t = scene.metadata["wall_thickness"]
    windows = [p for h, m in zip(HOUSES, scene.metadata["houses"]) for p in _window_lights(h, m["world_from_house"], t)]
    n_win = min(len(windows), int(n * WINDOW_SHARE))
    for i in sorted(rng.choice(len(windows), n_win, replace=False).tolist()) if n_win else []:
        scene.add_point_light(tuple(windows[i]), WINDOW_LIGHT_INTENSITY, WINDOW_LIGHT_RADIUS, WINDOW_LIGHT_RANGE)
    hm = scene.heightmaps[scene.metadata["terrain_id"]]
    sites, spacing = _lamp_sites(n - n_win, rng)
    ci, co = LAMP_CONE_DEG
    for x, z in sites:
        y = float(hm.height_at(x, z)) + LAMP_HEIGHT
        scene.add_spot_light((x, y, z), (0.0, -1.0, 0.0), LAMP_INTENSITY, ci, co, LAMP_RADIUS, LAMP_RANGE)
    scene.metadata.update({"night": True, "street_lamps": len(sites), "window_lights": n_win,
                           "lamp_spacing": spacing})
    return scene


__all__ = ["village_night"]
