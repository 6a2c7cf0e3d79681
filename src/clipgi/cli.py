"""The ``clipgi`` command line: render, demo, info, view, bench, compare."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from .config import scale_to_scene
from .scene.defaults import (  # noqa: F401  (the defaults live beside the scene model: the CLI is a leaf)
    DEFAULT_SKY_RADIANCE,
    DEFAULT_SUN_AZIMUTH,
    DEFAULT_SUN_ELEVATION,
    DEFAULT_SUN_IRRADIANCE,
    add_default_lights,
    default_camera,
)
from .scene.defaults import has_lights as _has_lights

EXIT_BAD_INPUT = 2


def _parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
        if w < 1 or h < 1:
            raise ValueError
        return w, h
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must look like 1280x720, got {text!r}") from None


def _parse_camera(text: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        v = []
    if len(v) != 6 or not all(np.isfinite(v)):
        raise argparse.ArgumentTypeError(f"camera must be px,py,pz,tx,ty,tz (6 finite numbers), got {text!r}")
    if v[:3] == v[3:]:
        raise argparse.ArgumentTypeError(f"camera position and target must differ, got {text!r}")
    return tuple(v[:3]), tuple(v[3:])


def _number(lo=None, hi=None, *, lo_open: bool = False):
    """An argparse type: a finite number in the range (clipgi.validation.check_number's message)."""
    from clipgi.validation import check_number

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
        try:
            return check_number(v, "value", lo=lo, hi=hi, lo_open=lo_open)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e).removeprefix("value ")) from None

    return parse


def _integer(lo: int, hi: int | None = None):
    """An argparse type: an integer in [lo, hi]."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if v < lo or (hi is not None and v > hi):
            want = f"in [{lo}, {hi}]" if hi is not None else f">= {lo}"
            raise argparse.ArgumentTypeError(f"must be an integer {want}, got {v}")
        return v

    return parse


def _quality(text: str) -> str:
    from clipgi.config import PRESETS

    if text not in PRESETS:
        raise argparse.ArgumentTypeError(f"unknown quality {text!r}; choose one of {', '.join(PRESETS)}")
    return text


def _output_file(text: str, suffixes, kind: str, wrong_suffix: str) -> str:
    """An output path with one of ``suffixes`` in a folder that exists -- checked before any work."""
    p = Path(text)
    if p.suffix.lower() not in suffixes:
        raise argparse.ArgumentTypeError(f"{text!r}: {wrong_suffix}")
    if not p.parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r}: folder {str(p.parent)!r} does not exist")
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a folder: give {kind} file name")
    return text


def _output_image(text: str) -> str:
    """An argparse type: an image path (.png or .exr) in a folder that exists."""
    return _output_file(text, (".png", ".exr"), "an image", "the image must be .png (tone-mapped) or .exr (linear)")


def _output_video(text: str) -> str:
    """An argparse type: a video path (.mp4, .webm, .mkv or .gif, written by imageio-ffmpeg) in a folder that exists."""
    return _output_file(text, VIDEO_SUFFIXES, "a video", f"the video must be one of {', '.join(VIDEO_SUFFIXES)}")


VIDEO_SUFFIXES = (".mp4", ".webm", ".mkv", ".gif")


def _path_prefix(text: str) -> str:
    """An argparse type: a file name prefix in a folder that exists."""
    p = Path(text)
    if not p.name or p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r}: give a file name prefix (e.g. out/day), not a folder")
    if not p.parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r}: folder {str(p.parent)!r} does not exist")
    return text


class _OneLineParser(argparse.ArgumentParser):
    """argparse that reports a bad flag as one line ("clipgi render: error: argument --size: ...") and raises
    _BadArguments (main returns exit code 2) instead of printing the usage block and calling sys.exit."""

    def error(self, message):
        raise _BadArguments(f"{self.prog}: error: {message} (see {self.prog} --help)")


class _BadArguments(Exception):
    pass


def _add_scene_args(p: argparse.ArgumentParser):
    p.add_argument("scene", nargs="?", help="scene file (.gltf .glb .obj .ply .pbrt)")
    p.add_argument("--builtin", metavar="NAME", help="a built-in scene: cornell_box, village, village_night, thin_wall_room")


def _load_scene(args):
    import clipgi
    from clipgi.progress import progress

    if args.scene is not None and not str(args.scene).strip():
        raise clipgi.SceneError("the scene file name is empty")
    if bool(args.scene) == bool(args.builtin):
        raise clipgi.SceneError("give either a scene file or --builtin NAME (not both)")
    if args.builtin:
        from clipgi import scenes

        try:
            return scenes.builtin(args.builtin)
        except ValueError as e:
            raise clipgi.SceneError(str(e)) from None
    with progress(f"Loading {Path(args.scene).name}") as _:
        return clipgi.load(args.scene)


def _camera_for(scene, args):
    import clipgi

    w, h = args.size if args.size else (None, None)
    if args.camera:
        pos, tgt = args.camera
        base = scene.camera
        fov = base.fov_deg if base is not None else 60.0
        d = np.subtract(tgt, pos)
        up = (0.0, 0.0, -1.0) if abs(d[1]) > 0.9999 * np.linalg.norm(d) else (0.0, 1.0, 0.0)  # looking straight down / up
        return clipgi.Camera(pos, tgt, up=up, fov_deg=fov, width=w or 1280, height=h or 720)
    if scene.camera is not None:
        cam = scene.camera
        return cam.with_size(w, h) if w else cam
    return default_camera(scene, w or 1280, h or 720)


def _apply_sun(scene, args):
    import clipgi

    if args.sun_elevation is None and args.sun_azimuth is None:
        return
    old = scene.sun
    el = args.sun_elevation if args.sun_elevation is not None else (old.elevation_deg if old else 45.0)
    az = args.sun_azimuth if args.sun_azimuth is not None else 135.0
    irr = old.irradiance if old else (1.0, 1.0, 1.0)
    scene.sun = clipgi.Sun.from_angles(el, az, irr)


def sunsky_from_args(args):
    """A clipgi.SunSky from --place LAT,LON, --when ISO8601, --turbidity, --ground-albedo, or None when neither
    --place nor --when is given. Bad values raise ValueError naming the option and its valid range."""
    import datetime as _dt

    import clipgi

    place, when = getattr(args, "place", None), getattr(args, "when", None)
    if place is None and when is None:
        return None
    if place is None or when is None:
        raise ValueError("--place LAT,LON and --when ISO8601 go together (e.g. --place 47.6,-122.3 "
                         "--when 2024-06-21T12:00-07:00)")
    parts = place.split(",")
    try:
        lat, lon = (float(v) for v in parts)
    except ValueError:
        raise ValueError(f"--place must be LAT,LON in degrees (latitude [-90, 90], longitude [-180, 180]), "
                         f"got {place!r}") from None
    try:
        t = _dt.datetime.fromisoformat(when)
    except ValueError:
        raise ValueError(f"--when must be an ISO 8601 date and time with a UTC offset, e.g. "
                         f"2024-06-21T12:00-07:00 or 2024-06-21T19:00Z, got {when!r}") from None
    if t.tzinfo is None:
        raise ValueError(f"--when {when!r} has no UTC offset: add one, e.g. {when}Z or {when}+02:00")
    try:
        return clipgi.SunSky(lat, lon, t, turbidity=args.turbidity, ground_albedo=args.ground_albedo)
    except ValueError as e:
        raise ValueError(f"--place/--when/--turbidity/--ground-albedo: {e}") from None


def render_image(scene, camera, *, gi: bool, frames: int, quality: str, seed: int = 0,
                 return_gbuffer: bool = False):
    """Linear radiance (H, W, 3) of ``scene`` from ``camera``: direct light with the constant ambient, or
    with clipgi's GI converged for ``frames`` frames. ``return_gbuffer``: (image, the g-buffer it shaded)."""
    from clipgi.progress import progress

    if not gi:
        from clipgi.render import Renderer

        with progress("Rendering"):
            image, gb = Renderer().render(scene, camera, return_gbuffer=True)
            image = _fog_without_gi(scene, camera, image, gb)
        return (image, gb) if return_gbuffer else image
    from clipgi import GI

    engine = GI(scene, quality=quality, seed=seed, **scale_to_scene(scene, quality))
    with progress("Converging GI", total=frames) as advance:
        for _ in range(frames):
            engine.update(camera)
            advance()
    image = engine.render(camera)
    return (image, engine.renderer.last_gbuffer) if return_gbuffer else image


def _fog_without_gi(scene, camera, image, gb):
    """The weather's fog over a direct-light image, lit by the sun and the constant ambient the image used (the
    sky's mean radiance: its irradiance / pi); gi.render applies it with the GI's irradiance instead."""
    weather = scene.weather
    if weather is None or weather.fog_density <= 0.0:
        return image
    import numpy as np

    from clipgi.render.fog import apply_fog
    from clipgi.render.shading import ambient_irradiance

    j = np.asarray(ambient_irradiance(scene.sky), np.float64).reshape(3) / np.pi
    dirs = camera.pixel_directions().astype(np.float64)
    dist = gb.depth / np.maximum(dirs @ camera.forward, 1e-6)
    return apply_fog(image, dist, dirs, camera.position, weather, scene.sun, lambda p: np.broadcast_to(j, (len(p), 3)))


def _default_lights(scene, args) -> None:
    """A scene file with no light at all would render black: give it a default sun and sky (and say so)."""
    lit, emissive = _has_lights(scene)
    if lit or args.no_default_lights:
        if not lit and not emissive:
            print("clipgi: note: the scene has no lights; the image will be black", file=sys.stderr)
        return
    if emissive:
        if not args.gi:
            print("clipgi: note: the scene is lit only by emissive surfaces; direct rendering shows just the "
                  "emitters -- add --gi to see the light they cast", file=sys.stderr)
        return
    add_default_lights(scene)
    print("clipgi: note: the scene has no lights; added a default sun and sky (--no-default-lights: none)",
          file=sys.stderr)


WEATHER_OPTIONS = (("--clouds", "clouds", "cloud_cover"), ("--fog", "fog", "fog_density"),
                   ("--fog-height", "fog_height", "fog_scale_height"), ("--wetness", "wetness", "wetness"))
SEASON_OPTIONS = (("--snow", "snow", "snow"), ("--autumn", "autumn", "autumn"))


def _from_options(cls, args, options):
    """cls(**fields) from the options given (None: none given); a bad value's ValueError names the option."""
    given = {field: getattr(args, dest) for _, dest, field in options if getattr(args, dest, None) is not None}
    if not given:
        return None
    for flag, _, field in options:  # each alone first: the message names the option that is wrong
        if field in given:
            try:
                cls(**{field: given[field]})
            except ValueError as e:
                raise ValueError(f"{flag}: {e}") from None
    return cls(**given)


def weather_from_args(args):
    """A clipgi.Weather from --clouds (0 clear .. 1 overcast), --fog (1/m at the ground), --fog-height (m) and
    --wetness (0 dry .. 1 soaked), or None; ValueError names the option."""
    import clipgi

    return _from_options(clipgi.Weather, args, WEATHER_OPTIONS)


def season_from_args(args):
    """A clipgi.Season from --snow and --autumn (0 .. 1 each), or None; ValueError names the option."""
    import clipgi

    return _from_options(clipgi.Season, args, SEASON_OPTIONS)


def cmd_render(args) -> int:
    from clipgi.render import write_image

    sunsky = sunsky_from_args(args)  # bad values fail before the scene loads
    weather = weather_from_args(args)
    season = season_from_args(args)
    scene = _load_scene(args)
    if sunsky is not None:
        scene.set_sunsky(sunsky)
        print(f"clipgi: {sunsky}", file=sys.stderr)
    _default_lights(scene, args)
    _apply_sun(scene, args)
    if weather is not None:
        scene.set_weather(weather)
    if season is not None:
        scene.set_season(season)
    camera = _camera_for(scene, args)
    if args.debug is not None and not str(args.output).lower().endswith(".png"):
        raise ValueError(f"--debug {args.debug} draws over the tone-mapped image: write a .png, not {args.output}")
    t0 = time.perf_counter()
    image, gb = render_image(scene, camera, gi=args.gi, frames=args.frames, quality=args.quality,
                             return_gbuffer=True)
    if args.debug is None:
        write_image(args.output, image, exposure=args.exposure)
    else:
        from PIL import Image

        from clipgi.render.debug import DEBUG_VIEWS, draw_volumes
        from clipgi.render.tonemap import tonemap

        kinds = DEBUG_VIEWS[args.debug]
        counts = {k: len(scene.indoor_volumes if k == "indoor" else scene.window_volumes) for k in kinds}
        if not any(counts.values()):
            print(f"note: the scene has no {' or '.join(kinds)} volumes: --debug {args.debug} draws nothing")
        rgb = draw_volumes(tonemap(image, args.exposure), camera, gb, scene, kinds)
        Image.fromarray(rgb, "RGB").save(args.output)
    print(f"wrote {args.output} ({camera.width}x{camera.height}, {time.perf_counter() - t0:.1f} s)")
    return 0


def cmd_demo(args) -> int:
    from clipgi import scenes
    from clipgi.render import write_image

    if args.daycycle:
        return _demo_daycycle(args)
    scene = scenes.village()
    camera = scene.camera.with_size(*args.size) if args.size else scene.camera
    t0 = time.perf_counter()
    image = render_image(scene, camera, gi=not args.no_gi, frames=args.frames, quality=args.quality)
    write_image(args.output, image, exposure=args.exposure)
    print(f"wrote {args.output} ({camera.width}x{camera.height}, {time.perf_counter() - t0:.1f} s)")
    return 0


def _demo_daycycle(args) -> int:
    from clipgi.daycycle import render_daycycle
    from clipgi.progress import progress

    size = args.size or (480, 270)
    with progress("Rendering the day", total=args.video_frames) as advance:
        out = render_daycycle(args.daycycle, frames=args.video_frames, size=size, quality=args.quality,
                              gi_frames=args.gi_frames, fps=args.fps, stills=args.stills, progress=advance)
    extra = f"; stills {', '.join(out['stills'].values())}" if out["stills"] else ""
    print(f"wrote {out['path']} ({out['frames']} frames, {size[0]}x{size[1]}, {out['seconds']:.0f} s){extra}")
    return 0


def cmd_info(args) -> int:
    scene = _load_scene(args)
    s = scene.summary()
    print(f"scene      {s['name']}" + (f"  ({scene.source})" if scene.source else ""))
    print(f"triangles  {s['triangles']:,}  (meshes {s['meshes']}, instances {s['instances']}, "
          f"heightmaps {s['heightmaps']})")
    print(f"materials  {s['materials']}  ({s['emissive_materials']} emissive)")
    for m in scene.materials:
        tex = " textured" if m.base_color_texture is not None else ""
        em = f" emission {tuple(round(e, 3) for e in m.emission)}" if m.is_emissive else ""
        print(f"  - {m.name}: albedo {tuple(round(c, 3) for c in m.base_color)}{tex} roughness {m.roughness:g} "
              f"metalness {m.metalness:g}{em}")
    lights = []
    if scene.sun is not None:
        lights.append(f"sun (elevation {scene.sun.elevation_deg:.1f} deg, irradiance {scene.sun.irradiance})")
    lights.append(f"sky {s['sky']}")
    lights += [f"{s['point_lights']} point light(s)"] if s["point_lights"] else []
    lights += [f"{s['spot_lights']} spot light(s)"] if s["spot_lights"] else []
    print("lights     " + ", ".join(lights))
    lo, hi = s["bounds_min"], s["bounds_max"]
    print(f"bounds     min {tuple(round(v, 3) for v in lo)}  max {tuple(round(v, 3) for v in hi)} (metres)")
    if s["window_volumes"] or s["indoor_volumes"]:
        print(f"volumes    {s['window_volumes']} window, {s['indoor_volumes']} indoor")
    if scene.camera is not None:
        print(f"camera     {scene.camera}")
    return 0


def cmd_bench(args) -> int:
    from clipgi.bench import main as bench_main

    _check_bench_args(args)
    return bench_main(args)


def _check_bench_args(args) -> None:
    """bench's flags (declared in clipgi.bench.add_arguments), checked before any work; ValueError naming the flag."""
    from clipgi.config import PRESETS

    try:
        args.size = "x".join(str(v) for v in _parse_size(str(args.size)))
    except argparse.ArgumentTypeError as e:
        raise ValueError(f"--size: {e}") from None
    bad = [q for q in args.quality if q not in PRESETS]
    if bad:
        raise ValueError(f"--quality: unknown {', '.join(map(repr, bad))}; choose from {', '.join(PRESETS)}")
    for flag in ("frames", "threads", "render_every", "world_frames"):
        v = getattr(args, flag, None)
        if v is not None and v < 1:
            raise ValueError(f"--{flag.replace('_', '-')} must be >= 1, got {v}")
    src = getattr(args, "from_json", None)
    if src and not Path(src).is_file():
        raise ValueError(f"--from-json {src}: no such file")
    for flag in ("json", "plot", "readme"):
        v = getattr(args, flag, None)
        if v and not Path(v).resolve().parent.is_dir():
            raise ValueError(f"--{flag} {v}: folder {str(Path(v).parent)!r} does not exist")
    if getattr(args, "readme", None) and not Path(args.readme).is_file():
        raise ValueError(f"--readme {args.readme}: no such file")


def cmd_compare(args) -> int:
    from clipgi.fidelity import command as fidelity_command

    return fidelity_command.run(args)


def cmd_view(args) -> int:
    """The interactive viewer (clipgi.viewer, the ``viewer`` extra): one clear line and exit code 2 when it
    cannot start here (no display, no glfw / imgui-bundle, no OpenGL 3.3)."""
    try:
        from clipgi.viewer import Viewer, ViewerOptions, ViewerUnavailable
    except ImportError as e:  # clipgi.viewer itself imports nothing optional; a broken install lands here
        print(f"clipgi: error: clipgi view cannot start ({e}): pip install -e '.[viewer]'", file=sys.stderr)
        return EXIT_BAD_INPUT
    scene = _load_scene(args)
    _default_lights(scene, args)
    w, h = args.size
    opts = ViewerOptions(width=w, height=h, quality=args.quality, async_gi=not args.no_async,
                         render_scale=args.render_scale, record=args.record, hour=args.hour, pipeline=args.pipeline,
                         overrides=scale_to_scene(scene, args.quality))
    try:
        viewer = Viewer(scene, opts)
    except ViewerUnavailable as e:
        print(f"clipgi: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        if args.frames:
            viewer.step(args.frames)
        else:
            viewer.run()
        if args.screenshot:
            viewer.step(1, wait_gi=True)  # the GI's newest update in the saved frame
            viewer.step(1)
            viewer.screenshot(args.screenshot, ui=True)
    finally:
        viewer.close()
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(prog="clipgi", description="Real-time dynamic global illumination.")
    sub = parser.add_subparsers(dest="command", required=True)

    r = sub.add_parser("render", help="render a scene to an image (.png sRGB, .exr linear)")
    _add_scene_args(r)
    r.add_argument("--camera", type=_parse_camera, help="px,py,pz,tx,ty,tz (default: the file's camera)")
    r.add_argument("--size", type=_parse_size, help="WIDTHxHEIGHT, e.g. 1280x720")
    r.add_argument("--sun-elevation", type=_number(-90.0, 90.0), metavar="DEG")
    r.add_argument("--sun-azimuth", type=_number(), metavar="DEG", help="from +Z toward +X")
    r.add_argument("--place", metavar="LAT,LON", help="sun and Hosek-Wilkie sky for this place (degrees, "
                   "north and east positive; north is -Z) at --when")
    r.add_argument("--when", metavar="ISO8601", help="date and time with a UTC offset, e.g. 2024-06-21T12:00-07:00")
    # finite here; their ranges are SunSky's (its message names turbidity / ground_albedo and the range)
    r.add_argument("--turbidity", type=_number(), default=3.0, help="with --place: haze, 1-10 (default 3)")
    r.add_argument("--ground-albedo", type=_number(), default=0.3, help="with --place: 0-1 (default 0.3)")
    r.add_argument("--clouds", type=_number(), metavar="C", help="cloud cover 0 (clear) .. 1 (overcast): a dimmer, "
                   "softer sun and a greyer sky (clipgi.Weather)")
    r.add_argument("--fog", type=_number(), metavar="SIGMA", help="height fog: extinction 0 .. 1 per metre at y = 0 "
                   "(visibility ~3 / SIGMA m), lit by the sun and the GI (clipgi.Weather fog_density)")
    r.add_argument("--fog-height", type=_number(), metavar="M", help="with --fog: metres over which the fog thins by "
                   "e going up (default 40)")
    r.add_argument("--wetness", type=_number(), metavar="W", help="0 (dry) .. 1 (soaked): wet surfaces darken")
    r.add_argument("--snow", type=_number(), metavar="S", help="0 .. 1: snow on surfaces flatter than 40 deg "
                   "(clipgi.Season)")
    r.add_argument("--autumn", type=_number(), metavar="A", help="0 .. 1: autumn colour on foliage materials")
    r.add_argument("--gi", action="store_true", help="add clipgi's global illumination")
    r.add_argument("--frames", type=_integer(1), default=30, help="GI frames to converge before writing (with --gi)")
    r.add_argument("--quality", type=_quality, default="medium", help="GI preset: low, medium, high")
    r.add_argument("--exposure", type=_number(-64.0, 64.0), help="exposure in stops for PNG (default: automatic)")
    r.add_argument("--no-default-lights", action="store_true",
                   help="render a scene without lights as it is (black) instead of adding a sun and sky")
    from clipgi.render.debug import DEBUG_VIEWS

    r.add_argument("--debug", choices=sorted(DEBUG_VIEWS),
                   help="draw a debug view over the image (.png): indoor / window volumes (tinted surfaces inside, "
                        "edges), or both (volumes)")
    r.add_argument("-o", "--output", required=True, type=_output_image, help="image file: .png or .exr")
    r.set_defaults(func=cmd_render)

    d = sub.add_parser("demo", help="render the built-in village with GI to demo.png")
    d.add_argument("-o", "--output", default="demo.png", type=_output_image)
    d.add_argument("--size", type=_parse_size)
    d.add_argument("--frames", type=_integer(1), default=30)
    d.add_argument("--quality", type=_quality, default="medium")
    d.add_argument("--no-gi", action="store_true", help="direct light and constant ambient only")
    d.add_argument("--exposure", type=_number(-64.0, 64.0))
    d.add_argument("--daycycle", type=_output_video, metavar="VIDEO",
                   help="instead of one image, a day over the village (dawn, noon, dusk, night, weather passing, the "
                        "demolition) as a video (.mp4 / .webm / .mkv / .gif; needs imageio-ffmpeg)")
    d.add_argument("--video-frames", type=_integer(1, 100_000), default=240, help="--daycycle: frames of video")
    d.add_argument("--gi-frames", type=_integer(1, 1000), default=2, help="--daycycle: GI updates per video frame")
    d.add_argument("--fps", type=_integer(1, 240), default=24, help="--daycycle: frames a second")
    d.add_argument("--stills", metavar="PREFIX", type=_path_prefix,
                   help="--daycycle: also write the dawn, noon, dusk and night frames and a view inside the "
                        "breached house as PREFIX_<name>.png")
    d.set_defaults(func=cmd_demo)

    i = sub.add_parser("info", help="print triangles, materials, lights and bounds of a scene")
    _add_scene_args(i)
    i.set_defaults(func=cmd_info)

    v = sub.add_parser("view", help="fly through a scene with GI in a window (needs the viewer extra and a "
                                    "display)")
    _add_scene_args(v)
    v.add_argument("--size", type=_parse_size, default=(1280, 720), help="window WIDTHxHEIGHT (default 1280x720)")
    v.add_argument("--quality", type=_quality, default="low", help="GI preset: low (default), medium, high")
    v.add_argument("--render-scale", type=_number(0.0, 1.0, lo_open=True), default=0.5,
                   help="render at this fraction of the window, scaled up (default 0.5)")
    v.add_argument("--hour", type=_number(0.0, 24.0), help="start time of day, 0-24 (default: the scene's own sun)")
    v.add_argument("--no-async", action="store_true", help="run the GI update on the render thread")
    v.add_argument("--pipeline", choices=("gpu", "numpy"), default="gpu",
                   help="frame pipeline: gpu (lighting in the shader, default) or numpy")
    v.add_argument("--record", metavar="OUT.mp4", help="record the shown frames as video (imageio-ffmpeg)")
    v.add_argument("--frames", type=_integer(0), default=0, help="run this many frames, then close (0: until closed)")
    v.add_argument("--screenshot", metavar="PNG", help="save the last frame (with panels) on exit")
    v.add_argument("--no-default-lights", action="store_true", help="a scene without lights stays dark")
    v.set_defaults(func=cmd_view, gi=True)

    b = sub.add_parser("bench", help="measure the GI's per-frame cost, rays/s vs Embree, memory, first frame, "
                                     "time vs Mitsuba 3")
    from clipgi.bench import add_arguments as _bench_arguments

    _bench_arguments(b)
    b.set_defaults(func=cmd_bench)

    c = sub.add_parser("compare", help="clipgi against Mitsuba 3 path tracing: error table and images")
    from clipgi.fidelity.command import add_arguments as _compare_arguments

    _compare_arguments(c)
    c.set_defaults(func=cmd_compare)
    return parser


def main(argv=None) -> int:
    from clipgi.errors import SceneError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except _BadArguments as e:  # a bad flag: one line, no usage block
        print(e, file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        return args.func(args)
    except (SceneError, ValueError) as e:  # bad input (ValueError includes InputTypeError), file or value
        print(f"clipgi: error: {_one_line(e)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (FileNotFoundError, PermissionError, IsADirectoryError, NotADirectoryError) as e:
        print(f"clipgi: error: {_one_line(e)}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _one_line(e: BaseException) -> str:
    """The exception's message on one line (a multi-line message is joined with ' / ')."""
    return " / ".join(line.strip() for line in str(e).splitlines() if line.strip()) or type(e).__name__


if __name__ == "__main__":
    sys.exit(main())
