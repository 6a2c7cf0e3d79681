"""Run one scene through clipgi (baselines and presets) and the Mitsuba 3 reference; measure the errors.

Methods (the table's rows):

- ``no_gi``: direct light + the constant ambient pi * mean sky radiance (``clipgi render --no-gi``); its
  irradiance at every point is that constant;
- ``single_bounce``: ``GI(scene, "medium", feedback=False, bounce_at_hit=False)`` -- voxels keep their
  fill-time light and probe rays add no bounce at their hits;
- ``low`` / ``medium`` / ``high``: ``GI(scene, quality)`` with the scene's cell sizes (scenes.py);
- ``medium_voxels``: ``GI(scene, "medium", trace="voxels")`` -- probe rays through the voxels (the low preset's
  tracer, and medium's before its probe rays hit the real triangles).

Irradiance is compared at ``points`` visible, non-emissive g-buffer pixels with ``reference_irradiance``
(which, like ``gi.irradiance``, excludes the direct sun and punctual lights); images (``gi.render`` and the
no-GI render) with ``reference_image`` in diffuse-only mode, both linear radiance. Only clipgi's public API
is used.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from . import metrics
from .scenes import FidelityScene, shared_scenes_dir

METHODS = ("no_gi", "single_bounce", "low", "medium", "high", "medium_voxels", "medium_bounces")
GI_METHODS = ("single_bounce", "low", "medium", "high", "medium_voxels", "medium_bounces")
LABELS = {"no_gi": "no GI (constant ambient)",
          "single_bounce": "single bounce (medium, feedback and bounce at hits off)",
          "low": "clipgi low", "medium": "clipgi medium", "high": "clipgi high",
          "medium_voxels": "clipgi medium, voxel tracer (trace=voxels)",
          "medium_bounces": "clipgi medium, voxel tracer, 8 gather passes instead of the 4 bounce passes (opt-in)",
          "reference": "Mitsuba 3"}
# each GI method: (preset, config overrides)
METHOD_SETTINGS = {"single_bounce": ("medium", {"feedback": False, "bounce_at_hit": False, "trace": "voxels"}),
                   "low": ("low", {}), "medium": ("medium", {}), "high": ("high", {}),
                   "medium_voxels": ("medium", {"trace": "voxels"}),
                   "medium_bounces": ("medium", {"trace": "voxels", "teleport_bounce_passes": 0,
                                                 "teleport_gather_passes": 8})}
AXES = np.array([[0, 1, 0], [0, -1, 0], [1, 0, 0], [-1, 0, 0], [0, 0, 1], [0, 0, -1]], float)


@dataclass
class MethodResult:
    method: str
    irradiance_error: float  # mean relative luminance irradiance error at the points
    image_rel_mse: float
    ssim: float
    ms_per_frame: float | None  # median of update + g-buffer over frames after the first (None: no GI)
    first_frame_s: float | None  # the teleport init
    seconds: float  # all of it: construction, frames, final render
    errors_per_frame: list = field(default_factory=list)  # irradiance error after each frame
    irradiance_ratio: float = float("nan")  # mean Y(E) / mean Y(E_ref): the bias
    image: np.ndarray | None = field(default=None, repr=False)
    irradiance: np.ndarray | None = field(default=None, repr=False)

    @property
    def label(self) -> str:
        return LABELS.get(self.method, self.method)


@dataclass
class ReferenceResult:
    irradiance: np.ndarray = field(repr=False)
    stderr: np.ndarray = field(repr=False)
    image: np.ndarray = field(repr=False)
    seconds: float  # time it took to compute (also when this run read it from the cache)
    cached: bool
    noise: float  # mean relative standard error of the reference irradiance
    irradiance_spp: int
    image_spp: int
    variant: str


@dataclass
class TungstenResult:
    """Images against the Tungsten render shipped with the scene (full materials), same camera."""

    image: np.ndarray = field(repr=False)
    rows: dict  # label -> (rel_mse, ssim)


@dataclass
class SceneResult:
    name: str
    label: str
    frames: int
    width: int
    height: int
    points: int
    methods: list
    reference: ReferenceResult | None
    load_seconds: float
    seconds: float
    note: str = ""
    tungsten: TungstenResult | None = None
    positions: np.ndarray | None = field(default=None, repr=False)

    def method(self, name: str) -> MethodResult | None:
        return next((m for m in self.methods if m.method == name), None)


@dataclass
class LeakResult:
    """Closed thin-wall room in full sun: worst interior / mean exterior irradiance over six normals."""

    rows: dict  # method -> leak ratio
    frames: int
    seconds: float


def pick_points(gbuffer, count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``count`` random distinct visible, non-emissive surface pixels of a g-buffer: (points, normals, flat
    pixel indices). Fewer when fewer pixels qualify."""
    ok = gbuffer.mask & (gbuffer.emission.max(axis=-1) <= 0)
    n = np.linalg.norm(gbuffer.normal, axis=-1)
    ok &= np.isfinite(n) & (n > 0.5)
    idx = np.flatnonzero(ok.ravel())
    if len(idx) == 0:
        raise ValueError("no visible surface in the view to sample irradiance at")
    rng = np.random.default_rng(seed)
    pick = np.sort(rng.choice(idx, min(count, len(idx)), replace=False))
    p = gbuffer.world_position(pick)
    nn = gbuffer.normal.reshape(-1, 3)[pick].astype(np.float64)
    return p, nn / np.linalg.norm(nn, axis=1, keepdims=True), pick


def _timed_reference(scene, camera, points, normals, irradiance_spp, image_spp, seed, report) -> ReferenceResult:
    """reference_irradiance + reference_image (both disk-cached), and how long they took when computed (kept
    in the same cache beside them, so a cached table still reports the reference's real cost)."""
    from ..reference import cache as rcache
    from ..reference import reference_image, reference_irradiance, select_variant

    variant = select_variant()
    settings = {"irradiance_spp": int(irradiance_spp), "image_spp": int(image_spp), "seed": int(seed),
                "camera": rcache.camera_key(camera)}
    arrays = {"points": points.astype(np.float32), "normals": normals.astype(np.float32)}
    tkey = rcache.result_key("fidelity-seconds", scene, settings, arrays, variant)
    timing = rcache.load("fidelity-seconds", tkey)
    t = time.perf_counter()
    report("reference irradiance")
    e, se = reference_irradiance(scene, points, normals, spp=irradiance_spp, seed=seed, return_stderr=True)
    report("reference image")
    img = reference_image(scene, camera, spp=image_spp, seed=seed)
    seconds = time.perf_counter() - t
    cached = timing is not None
    if cached:
        seconds = float(timing["seconds"])
    else:
        rcache.save("fidelity-seconds", tkey, {"seconds": np.array(seconds)})
    return ReferenceResult(e, se, img, seconds, cached, metrics.reference_noise(e, se), int(irradiance_spp),
                           int(image_spp), variant)


def _no_gi(scene, camera, renderer, points, ref) -> MethodResult:
    from ..render.shading import ambient_irradiance

    t = time.perf_counter()
    image = renderer.render(scene, camera)
    e = np.broadcast_to(ambient_irradiance(scene.sky), points.shape).astype(np.float32)
    seconds = time.perf_counter() - t
    err = metrics.relative_irradiance_error(e, ref.irradiance) if ref is not None else float("nan")
    ratio = metrics.irradiance_ratio(e, ref.irradiance) if ref is not None else float("nan")
    return MethodResult("no_gi", err, float("nan"), float("nan"), None, None, seconds, [], ratio, image, e)


def gi_for(spec: FidelityScene, scene, method: str, renderer, seed: int = 0, **extra):
    """The clipgi.GI a table method runs (see the module docstring)."""
    from .. import GI

    quality, settings = METHOD_SETTINGS[method]
    overrides = spec.cells(scene, quality) | settings
    overrides.update(extra)
    return GI(scene, quality, seed=seed, renderer=renderer, **overrides)


def _run_gi(spec, scene, method, camera, renderer, frames, points, normals, ref, seed, advance,
            overrides) -> MethodResult:
    t = time.perf_counter()
    gi = gi_for(spec, scene, method, renderer, seed, **overrides)
    frame_ms, errors, first = [], [], None
    for f in range(frames):
        tf = time.perf_counter()
        st = gi.update(camera)
        if f == 0:
            first = time.perf_counter() - tf
        else:
            frame_ms.append(st.update_ms + st.ms["gbuffer"])
        if ref is not None:
            errors.append(metrics.relative_irradiance_error(gi.irradiance(points, normals), ref.irradiance))
        advance()
    e = gi.irradiance(points, normals)
    image = gi.render(camera)
    seconds = time.perf_counter() - t
    err = metrics.relative_irradiance_error(e, ref.irradiance) if ref is not None else float("nan")
    ratio = metrics.irradiance_ratio(e, ref.irradiance) if ref is not None else float("nan")
    ms = float(np.median(frame_ms)) if frame_ms else None
    return MethodResult(method, err, float("nan"), float("nan"), ms, first, seconds, errors, ratio, image, e)


def _image_metrics(result: MethodResult, ref_image, exposure):
    result.image_rel_mse = metrics.rel_mse(result.image, ref_image)
    result.ssim = metrics.ssim(result.image, ref_image, exposure)


def tungsten_image(spec: FidelityScene, width: int, height: int) -> np.ndarray | None:
    """The scene's Tungsten reference, box-downsampled to width x height (None when it has none)."""
    if spec.tungsten is None:
        return None
    path = shared_scenes_dir() / spec.tungsten
    if not path.exists():
        return None
    from ..render import read_image

    full = read_image(path)
    h, w = full.shape[:2]
    if w % width or h % height or w // width != h // height:
        raise ValueError(f"the Tungsten render is {w}x{h}: choose a comparison size that divides it "
                         f"(got {width}x{height})")
    return metrics.box_downsample(full[:, :, :3], w // width)


def compare_scene(spec: FidelityScene, *, renderer=None, **kw) -> SceneResult:
    """Run ``spec`` through every method in ``methods`` and the reference (see the module docstring; the keywords
    are _compare_scene's). The renderer draws the background black below the horizon, as the references do
    (Renderer.horizon_fill off while it runs)."""
    from ..render import Renderer

    renderer = renderer or Renderer()
    fill, renderer.horizon_fill = renderer.horizon_fill, False
    try:
        return _compare_scene(spec, renderer=renderer, **kw)
    finally:
        renderer.horizon_fill = fill


def _compare_scene(spec: FidelityScene, *, frames: int | None = None, methods=METHODS, width: int | None = None,
                   points: int | None = None, irradiance_spp: int | None = None, image_spp: int | None = None,
                   reference: bool = True, seed: int = 0, renderer=None, show_progress: bool | None = None,
                   log=None, **overrides) -> SceneResult:
    """compare_scene's work. ``overrides``: GIConfig fields for every GI method on top of the scene's cells (e.g.
    smaller clipmaps)."""
    from ..progress import progress
    from ..render.tonemap import auto_exposure

    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise ValueError(f"unknown method(s) {', '.join(bad)}; choose from: {', '.join(METHODS)}")
    frames = int(spec.frames if frames is None else frames)
    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    log = log or (lambda msg: None)
    t_all = time.perf_counter()
    with progress(f"Loading {spec.label}", enabled=show_progress):
        t = time.perf_counter()
        scene = spec.build()
        load_s = time.perf_counter() - t
    camera = spec.camera(scene, width)
    # the points lie on the real surfaces (the reference traces the real triangles): no terrain LOD here -- a
    # distant chunk's coarser triangles are centimetres off the terrain, and a point under it reads the inside
    # (the village read 16.5 % instead of 4.1 % with them)
    gb = renderer.render_gbuffer(scene, camera.with_size(camera.width * 2, camera.height * 2), terrain_lod=False)
    pts, nrm, _ = pick_points(gb, int(points or spec.points), seed)
    ref = None
    if reference:
        with progress(f"{spec.label}: Mitsuba reference", enabled=show_progress):
            ref = _timed_reference(scene, camera, pts, nrm, irradiance_spp or spec.irradiance_spp,
                                   image_spp or spec.image_spp, seed, log)
        log(f"reference {ref.seconds:.1f} s{' (cached)' if ref.cached else ''}, noise {ref.noise:.3f}")
    results = []
    for method in methods:
        if method == "no_gi":
            results.append(_no_gi(scene, camera, renderer, pts, ref))
            continue
        with progress(f"{spec.label}: {LABELS[method]}", total=frames, enabled=show_progress) as advance:
            results.append(_run_gi(spec, scene, method, camera, renderer, frames, pts, nrm, ref, seed, advance,
                                   overrides))
        r = results[-1]
        log(f"{method}: {r.seconds:.1f} s, irradiance error {r.irradiance_error:.3f}")
    tungsten = None
    if ref is not None:
        exposure = auto_exposure(ref.image)
        for r in results:
            _image_metrics(r, ref.image, exposure)
        tw = tungsten_image(spec, camera.width, camera.height)
        if tw is not None:
            texp = auto_exposure(tw)
            rows = {LABELS["reference"] + " (diffuse only)": (metrics.rel_mse(ref.image, tw),
                                                               metrics.ssim(ref.image, tw, texp))}
            for r in results:
                if r.method in ("no_gi", "medium"):
                    rows[r.label] = (metrics.rel_mse(r.image, tw), metrics.ssim(r.image, tw, texp))
            tungsten = TungstenResult(tw, rows)
    return SceneResult(spec.name, spec.label, frames, camera.width, camera.height, len(pts), results, ref, load_s,
                       time.perf_counter() - t_all, spec.note, tungsten, pts)


def leak_test(methods=("no_gi", "single_bounce", "low", "medium"), frames: int = 3, renderer=None,
              reference: bool = True, wall_thickness: float = 0.10, seed: int = 0, indoor_volume: bool = False,
              **overrides) -> LeakResult:
    """The closed thin-wall room (10 cm walls, full sun): leak ratio (metrics.leak_ratio) per method, and for
    the Mitsuba reference when ``reference`` (exactly 0 for a closed room: no path gets in).
    ``indoor_volume``: declare the room's interior box an indoor volume (scene.add_indoor_volume).
    ``overrides``: GIConfig fields for every GI method (e.g. smaller clipmaps in tests)."""
    from .. import GI
    from ..render import Renderer
    from ..render.shading import ambient_irradiance
    from ..scenes import thin_wall_room

    t0 = time.perf_counter()
    scene = thin_wall_room(wall_thickness=wall_thickness)
    m = scene.metadata
    if indoor_volume:
        scene.add_indoor_volume(m["interior_lo"], m["interior_hi"], name="indoor_room")
    ip, ep = np.asarray(m["interior_points"], float), np.asarray(m["exterior_points"], float)
    renderer = renderer or Renderer()

    def sample(fn):
        e_in = np.stack([fn(ip, np.tile(n, (len(ip), 1))) for n in AXES])
        e_out = np.stack([fn(ep, np.tile(n, (len(ep), 1))) for n in AXES])
        return metrics.leak_ratio(e_in, e_out)

    rows = {}
    for method in methods:
        if method == "no_gi":
            amb = ambient_irradiance(scene.sky)
            # the constant ambient is the same inside and out; the exterior mean is the GI-free sky term
            rows[method] = sample(lambda p, n, amb=amb: np.broadcast_to(amb, p.shape))
            continue
        if method not in GI_METHODS:
            raise ValueError(f"unknown method {method!r}")
        quality, settings = METHOD_SETTINGS[method]
        gi = GI(scene, quality, seed=seed, renderer=renderer, **(settings | overrides))
        for _ in range(frames):
            gi.update(scene.camera)
        rows[method] = sample(gi.irradiance)
    if reference:
        from ..reference import reference_irradiance

        rows["reference"] = sample(lambda p, n: reference_irradiance(scene, p, n, spp=256, seed=seed))
    return LeakResult(rows, frames, time.perf_counter() - t0)
