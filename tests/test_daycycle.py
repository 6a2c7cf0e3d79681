"""The day-cycle video (clipgi.daycycle, ``clipgi demo --daycycle``): the script's schedule, its exposure, the
command line's checks, and a few frames written as a real video."""

from __future__ import annotations

import math

import numpy as np
import pytest

import clipgi
from clipgi import daycycle as d
from clipgi.cli import main


def test_the_script_goes_from_twilight_through_noon_to_night():
    hours = np.linspace(*d.DAY_HOURS, 200)
    el = [clipgi.SunSky(*d.DAY_PLACE, d.day_state(h).when).sun.elevation_deg for h in hours]
    assert el[0] < 0 < max(el) and el[-1] < -5  # starts in twilight, ends at night
    assert 55 < max(el) < 70  # Seattle at midsummer: ~66 deg at solar noon
    states = [d.day_state(h) for h in hours]
    assert states[0].fog_density == pytest.approx(d.FOG_PEAK) and states[-1].fog_density == 0.0
    assert max(s.cloud_cover for s in states) > 0.8 and states[0].cloud_cover == states[-1].cloud_cover == 0.0
    wet = sorted({s.wetness for s in states})
    assert wet[0] == 0.0 and len(wet) <= d.WET_STEPS + 1  # stepped: a few material changes, not one a frame
    assert not states[0].demolished and states[-1].demolished
    for s in states:  # every state is a valid Weather
        clipgi.Weather(cloud_cover=s.cloud_cover, fog_density=s.fog_density, wetness=s.wetness)


def test_exposure_adapts_to_the_light_but_not_below_its_floor():
    s = clipgi.scenes.open_ground(0.4, 0.8, 60.0, 3.0)
    bright = d.exposure_for(s)
    e_h = d.horizontal_irradiance(s)
    assert e_h == pytest.approx(3.0 * math.sin(math.radians(60.0)) + math.pi * 0.8, rel=0.02)
    s.sun = None
    s.sky = clipgi.UniformSky((1e-4, 1e-4, 1e-4))
    night = d.exposure_for(s)
    assert night == pytest.approx(d.EXPOSURE_KEY - math.log2(d.ADAPTATION_FLOOR))
    assert math.isfinite(bright) and night >= bright


@pytest.mark.parametrize("args", [
    ["demo", "--daycycle", "day.avi"],  # not a video type imageio-ffmpeg is asked for
    ["demo", "--daycycle", "/no/such/folder/day.mp4"],
    ["demo", "--daycycle", "day.mp4", "--video-frames", "0"],
    ["demo", "--daycycle", "day.mp4", "--fps", "0"],
    ["demo", "--daycycle", "day.mp4", "--stills", "/no/such/folder/s"],
])
def test_bad_daycycle_flags_exit_2(args, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error" in err[0]


def test_render_daycycle_rejects_bad_counts(tmp_path):
    with pytest.raises(ValueError, match="frames"):
        d.render_daycycle(tmp_path / "x.mp4", frames=0)


@pytest.mark.slow
@pytest.mark.gl
def test_a_short_day_is_written_as_video_and_stills(tmp_path):
    """Four frames at 64x36: a video imageio reads back with four frames, and the four stills; night darker
    than noon."""
    imageio = pytest.importorskip("imageio.v2")
    pytest.importorskip("imageio_ffmpeg")
    out = d.render_daycycle(tmp_path / "day.mp4", frames=4, size=(64, 36), gi_frames=1, stills=str(tmp_path / "s"))
    reader = imageio.get_reader(out["path"])
    try:  # iter_data, not list(reader): ffmpeg 9 (imageio-ffmpeg 0.8.2) reports nframes = inf, and list() of the
        frames = list(reader.iter_data())  # reader then raised MemoryError sizing itself by len()
    finally:
        reader.close()
    assert len(frames) == 4 and frames[0].shape == (36, 64, 3)
    assert set(out["stills"]) == {"dawn", "noon", "dusk", "night", "indoor"}
    noon, night = (imageio.imread(out["stills"][k]).astype(float).mean() for k in ("noon", "night"))
    assert night < noon
    indoor = imageio.imread(out["stills"]["indoor"]).astype(float)
    assert indoor.shape == (36, 64, 3) and indoor.std() > 1.0  # inside the house: neither black nor uniform


def test_the_indoor_camera_stands_inside_the_breached_house():
    """clipgi.scenes.village_indoor_camera: its eye inside house DEMOLITION_HOUSE's walls, under its eaves, and
    looking at the side wall village_demolition breaches."""
    import importlib

    v = importlib.import_module("clipgi.scenes.village")  # the module (clipgi.scenes.village is its function)

    scene = clipgi.scenes.village()
    cam = clipgi.scenes.village_indoor_camera(scene, 32, 18)
    info = scene.metadata["houses"][v.DEMOLITION_HOUSE]
    house_from_world = np.linalg.inv(info["world_from_house"])
    eye = (house_from_world @ np.array([*cam.position, 1.0]))[:3]
    spec = v.HOUSES[v.DEMOLITION_HOUSE]
    t = scene.metadata["wall_thickness"]
    assert abs(eye[0]) < 0.5 * spec["length"] - t and abs(eye[2]) < 0.5 * spec["depth"] - t
    assert 0.0 < eye[1] < spec["wall_height"]
    target = (house_from_world @ np.array([*cam.target, 1.0]))[:3]
    assert target[0] < eye[0]  # toward local -x, the west side wall
