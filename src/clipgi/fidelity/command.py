"""``clipgi compare``: the fidelity harness on the command line (cli.py only registers it).

    clipgi compare --builtin cornell_box --frames 20           # one scene: table + PNGs under --out
    clipgi compare ../shared/scenes/veach-ajar                 # a table scene by its shared path (or name)
    clipgi compare --all --readme README.md                    # the whole table -> README "Fidelity" section
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

README_COMMAND = "clipgi compare --all --readme README.md"
README_IMAGES = "docs/images/fidelity"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", nargs="?", help="scene file, a shared scene folder of the table, or a table scene name")
    p.add_argument("--builtin", metavar="NAME", help="a built-in scene: cornell_box, village, thin_wall_room")
    p.add_argument("--all", action="store_true", help="every scene of the fidelity table, plus the leak test")
    p.add_argument("--frames", type=int, help="GI frames per method (default: the scene's, 16)")
    p.add_argument("--methods", default=None,
                   help="comma-separated subset of no_gi,single_bounce,low,medium,high,medium_voxels,medium_bounces "
                        "(default: all)")
    p.add_argument("--width", type=int, help="comparison image width in pixels (height from the camera)")
    p.add_argument("--points", type=int, help="irradiance sample points (default 128)")
    p.add_argument("--spp", type=int, help="reference samples per irradiance point (default 4096)")
    p.add_argument("--image-spp", type=int, help="reference samples per pixel (default per scene)")
    p.add_argument("--out", help="folder for the PNGs (default: fidelity/, or docs/images/fidelity beside "
                                 "--readme)")
    p.add_argument("--readme", metavar="README.md", help="with --all: rewrite its Fidelity section between the "
                                                         "<!-- fidelity:begin/end --> markers")
    p.add_argument("--no-leak", action="store_true", help="with --all: skip the closed-room leak test")


def _bad(msg: str):
    from ..errors import SceneError

    raise SceneError(msg)


def _positive(args, name):
    v = getattr(args, name)
    if v is not None and v < 1:
        _bad(f"--{name.replace('_', '-')} must be >= 1, got {v}")


def _resolve(args) -> list:
    """The FidelityScene entries the arguments ask for (SceneError on bad input)."""
    from . import scenes

    given = [bool(args.scene), bool(args.builtin), bool(args.all)]
    if sum(given) != 1:
        _bad("give exactly one of: a scene file, --builtin NAME, --all")
    if args.all:
        return list(scenes.SCENES)
    if args.builtin:
        try:
            return [scenes.for_builtin(args.builtin)]
        except ValueError as e:
            _bad(str(e))
    p = Path(args.scene)
    if not p.exists():
        if args.scene in scenes.BY_NAME:
            return [scenes.BY_NAME[args.scene]]
        _bad(f"{args.scene}: no such file (nor a table scene: {', '.join(scenes.BY_NAME)})")
    resolved = p.resolve()
    for spec in scenes.SCENES:  # a shared scene of the table (the file or its folder) keeps its settings
        for rel in spec.files:
            f = (scenes.shared_scenes_dir() / rel).resolve()
            if resolved in (f, f.parent):
                return [spec]
    if p.is_dir():
        _bad(f"{args.scene}: a folder that is not one of the table's scenes; give the scene file")
    return [scenes.for_file(p)]


def run(args) -> int:
    from ..errors import SceneError
    from . import compare, report, scenes

    for name in ("frames", "width", "points", "spp", "image_spp"):
        _positive(args, name)
    methods = compare.METHODS
    if args.methods:
        methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
        bad = [m for m in methods if m not in compare.METHODS]
        if bad or not methods:
            _bad(f"--methods: unknown {', '.join(bad) or '(empty)'}; choose from {', '.join(compare.METHODS)}")
    if args.readme and not args.all:
        _bad("--readme needs --all (the README table covers every scene)")
    if args.readme and not Path(args.readme).is_file():
        _bad(f"{args.readme}: no such file")
    if args.readme:
        text = Path(args.readme).read_text()
        if text.count(report.BEGIN) != 1 or text.count(report.END) != 1:
            _bad(f"{args.readme}: needs exactly one {report.BEGIN} ... {report.END} block")
    specs = _resolve(args)
    try:
        from ..reference import select_variant

        select_variant()
        import matplotlib  # noqa: F401
        import skimage  # noqa: F401
    except ImportError as e:
        print(f"clipgi: error: compare needs the reference extra ({e}); pip install \"clipgi[reference]\"",
              file=sys.stderr)
        return 1
    if args.out:
        out = Path(args.out)
    elif args.readme:
        out = Path(args.readme).resolve().parent / README_IMAGES
    else:
        out = Path("fidelity")
    out.mkdir(parents=True, exist_ok=True)

    from ..render import Renderer

    renderer = Renderer()
    t0 = time.perf_counter()
    results = []
    for spec in specs:
        why = spec.missing()
        if why:
            if not args.all:
                _bad(why)
            print(f"clipgi: note: skipping {spec.label}: {why}", file=sys.stderr)
            continue
        print(f"== {spec.label}", file=sys.stderr, flush=True)
        try:
            r = compare.compare_scene(spec, frames=args.frames, methods=methods, width=args.width, points=args.points,
                                      irradiance_spp=args.spp, image_spp=args.image_spp, renderer=renderer,
                                      log=lambda msg: print(f"   {msg}", file=sys.stderr, flush=True))
        except (OSError, SceneError) as e:
            _bad(f"{spec.label}: {e}")
        results.append(r)
        report.write_scene_files(r, out, side_by_side_only=bool(args.readme))  # README: keep the repo light
    leak = None
    if args.all and not args.no_leak:
        print("== closed thin-wall room (leak)", file=sys.stderr, flush=True)
        leak = compare.leak_test(frames=3, renderer=renderer, **scenes.COMPACT_CLIPMAPS)
    if results:
        report.write_error_plot(results, out / "error_vs_frame.png")
    wall = time.perf_counter() - t0
    print(report.format_table(results, leak))
    print(f"\ntotal {wall:.0f} s; images in {out}")
    if args.readme:
        rel = Path(README_IMAGES) if not args.out else Path(args.out)
        body = report.readme_section(results, leak, rel.as_posix(), command=README_COMMAND, wall_seconds=wall,
                                     notes=NOTES)
        report.update_readme(args.readme, body)
        print(f"updated {args.readme}")
    return 0


# What the numbers cannot say by themselves (kept beside the command that writes them into the README).
NOTES = """\
How to read it: *irradiance error* is the mean over the sample points of |Y(E) - Y(E_ref)| / Y(E_ref)
(Y = luminance; E = `gi.irradiance`, E_ref = `reference_irradiance`, both without the direct sun and punctual
lights; the points are random visible non-emissive pixels); *E / E_ref* is mean Y(E) / mean Y(E_ref), the
bias (below 1: clipgi too dark); *noise* is the reference's own mean relative standard error, the floor under
every error. *image relMSE* is mean (x - y)^2 / (y^2 + 0.01 mean(y)^2) over the linear images, *SSIM* that of
the tone-mapped luminance (scikit-image), both against Mitsuba in diffuse-only mode (a noisy reference image
raises relMSE and lowers SSIM for everyone alike). The no-GI image is the renderer's direct light plus the
constant ambient pi x mean sky radiance (zero in the two scenes without a sky: Cornell box and Veach, where
its irradiance error is therefore exactly 100 %). *ms / frame* is the median `gi.update` (with its g-buffer)
after the first frame; *time* is the whole run of that row, teleport init included.

Settings: every GI row runs the presets' clipmaps (128 x 64 x 128 voxels, 64 x 32 x 64 probes), as users run
them. Until 2026-12-18 every row but the Cornell box's used compact clipmaps (0.42x the counts, see
`fidelity/scenes.py`) to save teleport time; they put the living room's side walls, 4 m from the camera, into the
finest probe cascade's 10-cell border fade, where the coarser cascade's probes take over (fade weight 0.08 there):
compact -> presets, medium, the same points and references, both with session 9's hidden-hit walk: living room
16.4 -> 9.5 %, zdm2 19.1 -> 18.7 %, Veach 24.7 -> 32.8 % (E / E_ref 1.12 -> 1.04); breakfast room 32.7 % (before
the walk) -> 28.3 %. The table now takes ~40 minutes on a busy 2-core host. The cell sizes are the presets'
(low = 2x coarser) or, for small interiors, the ones in each scene's note, with the presets' rays, queues and
feedback; the Cornell box runs 60 frames.

Where clipgi medium does not beat both baselines (the verdict lines above): it beats them in every scene since
2026-12-18, and since the presets' clipmaps every medium row is within issue 14's bars. How close, and why
(docs/interiors-log.md, sessions 8 and 9):

- **Sauerbraten zdm2** (18.7 %, E / E_ref 0.87; the constant ambient 26.0 %): one grey surface of albedo 0.8 (the
  file has no materials) under a uniform sky needs many bounces (x 1 / (1 - 0.8)); medium adds four at the
  teleport (`teleport_bounce_passes`) and one with each probe trace. A hidden hit in the finest voxel cascade is
  lit from the voxel a voxel ray would have stopped in (`probes/hits.py`; 20.2 -> 19.1 % on compact clipmaps).
  Medium's voxel tracer reads 21.1 % at E / E_ref 1.12: its fat coarse voxels block half the sky's direct light
  and show lit faces where the sky is (session 7); with eight gather passes instead (the opt-in row), 1.20.
- **Veach, Ajar** (32.8 %, E / E_ref 1.04) is lit only by light that comes through the gap of the ajar door; the
  exact hits see through it, and the voxels' own area-light shadow rays trace the triangles
  (`voxel_area_light_shadows`), so the main room's voxels are lit through the real gap. 16 frames are few for
  it: the presets' larger probe cascades hold more probes to converge than the compact ones did (24.7 %).
- **Breakfast room** (28.3 %, E / E_ref 1.01): the exact hits open the blinds (48.9 % with the voxel tracer). It
  is still converging at frame 16 and noisy from frame to frame (the same run: 36.0 / 33.1 / 40.4 / 33.7 / 28.3 %
  at frames 1 / 4 / 8 / 12 / 16, then 26.1 / 24.7 / 23.9 / 23.2 % at 20-32): the blinds' sun stripes light
  surfaces a probe cell (18 cm) away, and the light they bounce changes over less than that.

Leak: the closed thin-wall room (10 cm walls, full sun; the GI acceptance test's points and definition) stays
dark at low and medium (0.0 %), within the 1 % asked.

Tungsten comparison (Veach, Ajar and the breakfast room; Bitterli's renders at 1280x720, box-downsampled to
the table's size, same camera): Tungsten renders the full materials and clipgi and Mitsuba here do not. In
diffuse-only mode conductors have no diffuse albedo and render black (Veach: the floor, the hinges, the door
handle, one teapot; breakfast room: gold, chrome and rough-metal objects); coated-diffuse and plastic
surfaces lose their glossy coat; the breakfast room's "FrostedGlass" windows are an opaque coated-diffuse
surface in the pbrt-v4 file; textures missing from the snapshot (Veach: the landscape painting and the table;
breakfast room: picture3) are constant colours. So those rows measure materials as much as light; the
"Mitsuba 3 (diffuse only)" row is what a perfect diffuse-only GI would score against Tungsten.
"""
