"""A day over the village as a video (``clipgi demo --daycycle out.mp4``, issue 16 item 7): dawn -> noon -> dusk
-> night, with weather passing and the scripted demolition, every frame lit by the GI as it follows.

The script (all of it in the named constants below, one place to change the day):
- the sun and sky are clipgi.SunSky for DAY_PLACE on DAY_DATE, from DAY_HOURS[0] to DAY_HOURS[1] local time
  (Seattle at midsummer: the sun rises at ~05:10 and sets at ~21:10, so the clip starts in twilight and ends at
  night);
- weather: morning valley fog (FOG_PEAK 1/m at dawn, gone by FOG_END_HOUR), clouds building to CLOUD_PEAK around
  CLOUD_HOURS and clearing, and the surfaces wet after them (WET_LEVEL from the clouds' peak, drying by
  DRY_HOUR; stepped in WET_STEPS so that a material change -- every voxel re-filled -- happens a few times, not
  every frame);
- at DEMOLITION_HOUR a house wall is blown out (clipgi.scenes.village_demolition);
- while the sun is more than LIGHTS_ON_ELEVATION_DEG below the horizon the houses' window lights are on (point
  lights behind each window, as clipgi.scenes.village_night places them): at dawn, off at sunrise, on at dusk.
Each video frame advances the clock, applies the script (each change goes through the scene's change log, as a
user's would: the voxels relight over a few frames, the probes in view re-trace), runs ``gi_frames`` GI
updates and renders with ``gi.render``. Exposure follows the light like an eye that adapts only so far: the
stops that map the horizontal irradiance E_h (sun + sky, W/m^2) to EXPOSURE_KEY, with E_h floored at
ADAPTATION_FLOOR so that night stays dark.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass

import numpy as np

DAY_PLACE = (47.61, -122.33)  # latitude, longitude (Seattle)
DAY_DATE = (2024, 6, 21)
DAY_UTC_OFFSET_HOURS = -7.0  # Pacific daylight time
DAY_HOURS = (4.75, 22.75)  # local time of the first and last frame
DAY_TURBIDITY = 3.0
FOG_PEAK, FOG_END_HOUR = 0.02, 8.5  # 1/m at the first frame, thinning to 0 by then
FOG_SCALE_HEIGHT = 25.0  # m: valley fog, thin over the hills
CLOUD_PEAK, CLOUD_HOURS = 0.85, (11.0, 16.0)  # overcast at the middle of the span, clear at its ends
WET_LEVEL, DRY_HOUR, WET_STEPS = 0.8, 19.0, 4  # wet from the clouds' peak, dry by DRY_HOUR, in 4 steps
DEMOLITION_HOUR = 17.5
LIGHTS_ON_ELEVATION_DEG = -2.0
EXPOSURE_KEY = 1.2  # stops at E_h = 1 W/m^2 (exposure_for); the village's auto exposure read 1.4 at noon, 0.7 at dawn
ADAPTATION_FLOOR = 4.0  # W/m^2: below this horizontal irradiance the eye adapts no further
STILL_HOURS = {"dawn": 5.75, "noon": 13.0, "dusk": 20.75, "night": 22.5}
# ... and an indoor still: at the first frame from this hour on (after the demolition), inside the breached house
# (clipgi.scenes.village_indoor_camera), lit by a GI of its own that follows that camera for INDOOR_STILL_FRAMES
# updates (the video's GI follows the outdoor camera, whose finest cascades do not reach the house), exposed
# INDOOR_EXPOSURE_STOPS brighter than the outdoor frames (an eye that has stepped inside)
INDOOR_STILL_HOUR = 18.0
INDOOR_STILL_FRAMES = 30
INDOOR_EXPOSURE_STOPS = 1.0


@dataclass(frozen=True)
class DayState:
    """What the script says at one local hour."""

    hour: float
    when: dt.datetime
    cloud_cover: float
    fog_density: float
    wetness: float
    demolished: bool


def _bump(h: float, a: float, b: float) -> float:
    """0 outside [a, b], rising as sin^2 to 1 at the middle."""
    if h <= a or h >= b:
        return 0.0
    return math.sin(math.pi * (h - a) / (b - a)) ** 2


def day_state(hour: float) -> DayState:
    """The script at local ``hour`` (module docstring)."""
    h = float(hour)
    if not math.isfinite(h):
        raise ValueError(f"hour must be finite, got {hour!r}")
    tz = dt.timezone(dt.timedelta(hours=DAY_UTC_OFFSET_HOURS))
    when = dt.datetime(*DAY_DATE, tzinfo=tz) + dt.timedelta(hours=h)
    fog = FOG_PEAK * max(0.0, 1.0 - (h - DAY_HOURS[0]) / (FOG_END_HOUR - DAY_HOURS[0]))
    clouds = CLOUD_PEAK * _bump(h, *CLOUD_HOURS)
    mid = 0.5 * (CLOUD_HOURS[0] + CLOUD_HOURS[1])
    wet = 0.0
    if mid <= h < DRY_HOUR:
        wet = WET_LEVEL * (1.0 - (h - mid) / (DRY_HOUR - mid))
        wet = math.ceil(wet / WET_LEVEL * WET_STEPS) / WET_STEPS * WET_LEVEL  # stepped (module docstring)
    return DayState(h, when, clouds, fog, wet, h >= DEMOLITION_HOUR)


def horizontal_irradiance(scene) -> float:
    """E_h (W/m^2, luminance-weighted): the sun on a horizontal plane plus the sky's upward irradiance."""
    from .trace.sky import sky_arrays

    w = np.array([0.2126, 0.7152, 0.0722])
    e = float(np.dot(sky_arrays(scene.sky)[1][2], w)) if scene.sky is not None else 0.0  # the +y face
    sun = scene.sun
    if sun is not None and sun.direction[1] > 0:
        e += float(np.dot(np.asarray(sun.irradiance), w)) * sun.direction[1]
    return e


def exposure_for(scene) -> float:
    """Stops for the frame (module docstring): log2(2^EXPOSURE_KEY / max(E_h, ADAPTATION_FLOOR))."""
    return EXPOSURE_KEY - math.log2(max(horizontal_irradiance(scene), ADAPTATION_FLOOR))


def render_daycycle(path, frames: int = 240, size=(480, 270), quality: str = "low", gi_frames: int = 2,
                    fps: int = 24, stills: str | None = None, progress=None) -> dict:
    """Render the day (module docstring) to the video ``path`` (.mp4 through imageio-ffmpeg). ``frames``: video
    frames over DAY_HOURS; ``gi_frames``: GI updates per video frame; ``stills``: a path prefix -- the frames
    nearest STILL_HOURS are also written as ``{stills}_{name}.png``, and the indoor still (INDOOR_STILL_HOUR) as
    ``{stills}_indoor.png``; ``progress``: called with 1 per frame.
    Returns {"frames", "path", "stills": {name: png path}, "seconds"}."""
    import time

    from . import scenes
    from .gi import GI
    from .render.image_io import write_image
    from .render.tonemap import tonemap
    from .scene.sunsky import SunSky
    from .scene.weather import Weather

    frames, gi_frames, fps = int(frames), int(gi_frames), int(fps)
    if frames < 1 or gi_frames < 1 or fps < 1:
        raise ValueError(f"frames, gi_frames and fps must be >= 1, got {frames}, {gi_frames}, {fps}")
    try:
        import imageio.v2 as iio
        import imageio_ffmpeg  # noqa: F401 -- the writer's backend
    except ImportError:
        raise RuntimeError("--daycycle needs imageio-ffmpeg: pip install imageio-ffmpeg "
                           "(or pip install -e '.[viewer]')") from None
    from .scenes.village import HOUSES
    from .scenes.village_night import (
        WINDOW_LIGHT_INTENSITY,
        WINDOW_LIGHT_RADIUS,
        WINDOW_LIGHT_RANGE,
        _window_lights,
    )

    t0 = time.perf_counter()
    scene = scenes.village()
    camera = scene.camera.with_size(*size)
    hours = np.linspace(DAY_HOURS[0], DAY_HOURS[1], frames)
    still_at = {name: int(np.argmin(np.abs(hours - h))) for name, h in STILL_HOURS.items()} if stills else {}
    after = np.flatnonzero(hours >= INDOOR_STILL_HOUR)
    indoor_at = int(after[0]) if stills and len(after) else -1
    gi = None
    lamps: list[int] = []  # the window lights' ids while they are on
    demolished = False
    written = {}
    writer = iio.get_writer(str(path), fps=fps, macro_block_size=2, quality=7)
    try:
        for i, h in enumerate(hours):
            s = day_state(h)
            scene.set_sunsky(SunSky(*DAY_PLACE, s.when, turbidity=DAY_TURBIDITY))
            scene.set_weather(Weather(cloud_cover=s.cloud_cover, fog_density=s.fog_density, wetness=s.wetness,
                                      fog_scale_height=FOG_SCALE_HEIGHT))
            if s.demolished and not demolished:
                scenes.village_demolition(scene)
                demolished = True
            sun_down = scene.sun is None or scene.sun.elevation_deg < LIGHTS_ON_ELEVATION_DEG
            if sun_down and not lamps:
                t = scene.metadata["wall_thickness"]
                lamps = [scene.add_point_light(tuple(p), WINDOW_LIGHT_INTENSITY, WINDOW_LIGHT_RADIUS, WINDOW_LIGHT_RANGE)
                         for house, m in zip(HOUSES, scene.metadata["houses"])
                         for p in _window_lights(house, m["world_from_house"], t)]
            elif not sun_down and lamps:  # sunrise: the lights go off
                for lamp in lamps:
                    scene.remove(lamp)
                lamps = []
            if gi is None:
                gi = GI(scene, quality, light_change_rescale=True)  # the day runs faster than the queues (config)
            for _ in range(gi_frames):
                gi.update(camera)
            image = gi.render(camera)
            rgb = tonemap(image, exposure_for(scene))
            writer.append_data(rgb)
            for name, k in still_at.items():
                if k == i:
                    written[name] = f"{stills}_{name}.png"
                    write_image(written[name], image, exposure=exposure_for(scene))
            if i == indoor_at:
                written["indoor"] = f"{stills}_indoor.png"
                write_image(written["indoor"], _indoor_still(scene, quality, size),
                            exposure=exposure_for(scene) + INDOOR_EXPOSURE_STOPS)
            if progress is not None:
                progress(1)
    finally:
        writer.close()
        if gi is not None:
            gi.close()
    return {"frames": frames, "path": str(path), "stills": written, "seconds": time.perf_counter() - t0}


def _indoor_still(scene, quality: str, size):
    """The radiance seen by clipgi.scenes.village_indoor_camera, lit by a GI of its own (INDOOR_STILL_HOUR)."""
    from .gi import GI
    from .scenes import village_indoor_camera

    camera = village_indoor_camera(scene, *size)
    gi = GI(scene, quality, light_change_rescale=True)
    try:
        for _ in range(INDOOR_STILL_FRAMES):
            gi.update(camera)
        return gi.render(camera)
    finally:
        gi.close()


__all__ = ["DayState", "day_state", "exposure_for", "horizontal_irradiance", "render_daycycle"]
