"""The measurements of ``clipgi bench``. Each returns a plain dict (JSON-ready); nothing asserts.

- :func:`frame_breakdown`  per-pass milliseconds along a fly-through (median / p95 over the frames after the
  first, which is the teleport init and is reported apart);
- :func:`rays_per_second`  clipgi's voxel tracer vs Embree (embreex) on the same probe rays, same threads;
- :func:`memory`           the seed's "Memory footprint" slide (``GI.memory_table``);
- :func:`first_frame`      process start to the first rendered frame, cold and warm numba cache (subprocesses);
- :func:`mitsuba_ratio`    a converged clipgi frame vs the time Mitsuba 3 needs to reach the same image error.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .scenes import fly_through, load_scene

PASS_KEYS = ("movement", "feedback", "irradiance_update", "update", "gbuffer", "lighting", "shading")
# the seed's "Performance breakdown" slide (Xbox One, ms) and "Memory footprint" slide (MB)
SEED_MS = {"movement": 0.1, "feedback": 0.02, "irradiance_update": 1.2, "lighting": 0.3}
SEED_MB = {"irradiance map": 13.5, "scene representation": 16.0, "temporal buffers": 1.0, "total": 31.0}


def _stats(values) -> dict:
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], float)
    if not len(v):
        return {"median": None, "p95": None, "mean": None}
    return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)), "mean": float(v.mean())}


def _timed_render(gi, camera) -> tuple[float, float]:
    """(total ms of gi.render, ms spent in gi.irradiance inside it = the seed's "lighting" pass)."""
    spent = [0.0, 0]
    inner = gi.irradiance

    def timed(points, normals):
        t = time.perf_counter()
        out = inner(points, normals)
        spent[0] += time.perf_counter() - t
        spent[1] += 1
        return out

    gi.irradiance = timed  # instance attribute: gi.render's self.irradiance finds it
    try:
        t = time.perf_counter()
        gi.render(camera)
        total = (time.perf_counter() - t) * 1e3
    finally:
        del gi.irradiance
    return total, (spent[0] * 1e3 if spent[1] else float("nan"))


# bench "qualities" beyond the presets: (preset, config overrides)
VARIANTS = {"medium_voxels": ("medium", {"trace": "voxels"}), "low_exact": ("low", {"trace": "triangles"})}
# the paired section: each quality's GI update against the seed's layout (voxels keep lit colour, no bounce at
# probe hits, rays through the voxels: what clipgi ran before issue 14) and against the other tracer (medium's
# probe rays hit the triangles, low's the voxels), frame by frame in one process
PAIRED_VARIANTS = {"seed layout (bounce_at_hit=False)": {"bounce_at_hit": False, "trace": "voxels"}, "default": {},
                   "exact hits (trace=triangles)": {"trace": "triangles"},
                   "voxel tracer (trace=voxels)": {"trace": "voxels"}}


def make_gi(scene, quality: str, async_update: bool = False, **overrides):
    import clipgi

    from ..config import scale_to_scene

    quality, settings = VARIANTS.get(quality, (quality, {}))
    kw = dict(scale_to_scene(scene, quality)) | settings
    kw.update(overrides)
    if async_update:
        kw["async_update"] = True
    return clipgi.GI(scene, quality, **kw)


def frame_breakdown(scene_name: str, quality: str, frames: int, size: tuple[int, int], render_every: int = 1,
                    scene=None, overrides: dict | None = None) -> tuple[dict, object]:
    """Run the fly-through; returns (report dict, the GI after the run)."""
    scene = load_scene(scene_name) if scene is None else scene
    gi = make_gi(scene, quality, **(overrides or {}))
    cams = fly_through(scene, scene_name, frames, *size)
    rows = []
    for k, cam in enumerate(cams):
        st = gi.update(cam)
        row = {p: float(st.ms.get(p, 0.0)) for p in ("movement", "feedback", "irradiance_update", "gbuffer")}
        row["update"] = float(st.update_ms)
        row["rays"] = int(st.rays)
        row["lighting"] = row["shading"] = None
        if render_every > 0 and k % render_every == 0:
            total, lighting = _timed_render(gi, cam)
            row["lighting"] = lighting
            row["shading"] = total - lighting if np.isfinite(lighting) else total
        rows.append(row)
    steady = rows[1:] if len(rows) > 1 else rows
    out = {"scene": scene_name, "quality": quality, "frames": len(rows), "size": list(size),
           "gbuffer_size": list(gi.config.gbuffer_size), "first_frame_ms": rows[0],
           "passes": {p: _stats([r[p] for r in steady]) for p in PASS_KEYS},
           "rays_per_frame": _stats([r["rays"] for r in steady]),
           "per_frame": {p: [r[p] for r in rows] for p in ("update", "movement", "feedback", "irradiance_update",
                                                          "gbuffer", "lighting", "shading")}}
    rays = np.array([r["rays"] for r in steady], float)
    upd = np.array([r["irradiance_update"] for r in steady], float)
    out["probe_rays_per_second"] = float(rays.sum() / max(upd.sum() * 1e-3, 1e-9))
    return out, gi


def paired_updates(scene_name: str, quality: str, frames: int, size: tuple[int, int], variants=None,
                   overrides: dict | None = None) -> dict:
    """GI updates of several config variants on one fly-through, in one process, frame by frame in turn (so
    each frame of every variant meets the same host load): per variant the median update ms and the median of
    the per-frame ratio to the first variant (frames after the first, the teleport). A variant whose config is an
    earlier one's (the default at this quality) is left out."""
    variants = PAIRED_VARIANTS if variants is None else variants
    scene = load_scene(scene_name)
    gis = {}
    for name, kw in variants.items():
        gi = make_gi(scene, quality, **(kw | (overrides or {})))
        if any(gi.config == other.config for other in gis.values()):  # e.g. exact hits at medium: the default
            gi.close()
            continue
        gis[name] = gi
    cams = fly_through(scene, scene_name, frames, *size)
    ms = {name: [] for name in gis}
    try:
        for cam in cams:
            for name, gi in gis.items():
                ms[name].append(float(gi.update(cam).update_ms))
    finally:
        for gi in gis.values():
            gi.close()
    base = np.array(ms[next(iter(ms))][1:])
    return {"scene": scene_name, "quality": quality, "frames": len(cams),
            "variants": {name: {"median_ms": float(np.median(v[1:])),
                                "ratio_median": float(np.median(np.array(v[1:]) / np.maximum(base, 1e-9)))}
                         for name, v in ms.items()}}


def paired_frame_pipelines(scene_name: str, quality: str, frames: int, size: tuple[int, int],
                           overrides: dict | None = None) -> dict:
    """The displayed frame (g-buffer + direct light + irradiance + compose, the image back in NumPy) of the
    NumPy pipeline and the GPU one (config.frame_pipeline) on one fly-through, both rendered every frame after
    the frame's GI update (order alternating), in one process: per pipeline median ms, the median per-frame
    ratio numpy / gpu, the display rate 1000 / median ms, and the GI update rate beside it. The GPU
    pipeline's time includes syncing its textures with what the update changed. Also timed: the GPU pipeline
    with half-resolution lighting (config.half_res_lighting), and its floor, the same frame without any GI
    (ambient fallback: shadows + g-buffer + direct light + compose + read-back, what the shader lighting
    cannot remove); and both GPU variants with the renderer's shadow cache (Renderer(shadow_cache=True), a
    second renderer on the same context), with the share of frames that re-rendered any cascade. ``numpy_today``:
    the NumPy pipeline with the raster as it was before culling, terrain LODs, the PCF early-out, the pixel
    masks and the lean g-buffer shaders (all off on the same renderer for that frame): the ``*_vs_today`` ratios
    are against it."""
    import clipgi

    scene = load_scene(scene_name)
    gi = make_gi(scene, quality, **(overrides or {}))
    cached = clipgi.Renderer(gi.renderer.ctx, shadow_cache=True)
    redrawn = []
    cams = fly_through(scene, scene_name, frames, *size)
    ms = {"numpy": [], "numpy_today": [], "gpu": [], "gpu_half": [], "no_gi": [], "gpu_cached": [],
          "gpu_half_cached": []}

    def today(c):
        r = gi.renderer
        r.cull = r.terrain_lod = r._lighting.pcf_early_out = r.pixel_masks = r._gbuffer.lean = False
        try:
            return gi.render(c, pipeline="numpy")
        finally:
            r.cull = r.terrain_lod = r._lighting.pcf_early_out = r.pixel_masks = r._gbuffer.lean = True

    update, sync, sync_kib = [], [], []
    renders = {"numpy": lambda c: gi.render(c, pipeline="numpy"), "numpy_today": today, "gpu": lambda c: gi.render(c, pipeline="gpu"),
               "gpu_half": lambda c: gi.render(c, pipeline="gpu", half_res=True),
               "no_gi": lambda c: gi.renderer.render_frame(gi.scene, c, gi=None),
               "gpu_cached": lambda c: cached.render_frame(gi.scene, c, gi=gi.gpu_textures()),
               "gpu_half_cached": lambda c: cached.render_frame(gi.scene, c, gi=gi.gpu_textures(), half_res=True)}
    order = list(renders)
    try:
        for k, cam in enumerate(cams):
            update.append(float(gi.update(cam).update_ms))
            for name in order[k % len(order):] + order[:k % len(order)]:  # rotated: each meets each position
                t = time.perf_counter()
                renders[name](cam)
                ms[name].append((time.perf_counter() - t) * 1e3)
                if name == "gpu_cached":
                    redrawn.append(len(cached._shadow.rendered))
                if name == "gpu" and gi._gpu_tex.last_sync["bytes"]:  # the first GPU render after the update
                    st = gi._gpu_tex.last_sync
                    sync.append(float(st["ms"]))
                    sync_kib.append(st["bytes"] / 1024)
    finally:
        cached.release()
        gi.close()
    a, b = np.array(ms["numpy"][1:]), np.array(ms["gpu"][1:])
    half, floor = np.array(ms["gpu_half"][1:]), np.array(ms["no_gi"][1:])
    med_upd = float(np.median(update[1:]))
    sync, sync_kib = sync[1:] or [0.0], sync_kib[1:] or [0.0]
    return {"scene": scene_name, "quality": quality, "frames": len(cams), "size": list(size),
            "numpy_ms": float(np.median(a)), "gpu_ms": float(np.median(b)),
            "ratio_median": float(np.median(a / np.maximum(b, 1e-9))),
            "gpu_half_ms": float(np.median(half)), "ratio_half_median": float(np.median(a / np.maximum(half, 1e-9))),
            "no_gi_ms": float(np.median(floor)), "ratio_floor_median": float(np.median(a / np.maximum(floor, 1e-9))),
            **{f"{k}_ms": float(np.median(ms[k][1:])) for k in ("gpu_cached", "gpu_half_cached")},
            **{f"ratio_{k}_median": float(np.median(a / np.maximum(np.array(ms[k][1:]), 1e-9)))
               for k in ("gpu_cached", "gpu_half_cached")},
            "numpy_today_ms": float(np.median(ms["numpy_today"][1:])),
            **{f"ratio_{k}_vs_today": float(np.median(np.array(ms["numpy_today"][1:])
                                                      / np.maximum(np.array(ms[k][1:]), 1e-9)))
               for k in ("numpy", "gpu", "gpu_half", "gpu_cached", "gpu_half_cached")},
            "shadow_redraw_frames": float(np.mean(np.array(redrawn[1:]) > 0)) if len(redrawn) > 1 else None,
            "gpu_sync_ms": float(np.median(sync)), "gpu_sync_KiB": float(np.median(sync_kib)),
            "display_fps_gpu": 1e3 / float(np.median(b)), "display_fps_numpy": 1e3 / float(np.median(a)),
            "gi_update_ms": med_upd, "gi_update_fps": 1e3 / max(med_upd, 1e-9)}


def memory(gi) -> dict:
    """The GI state's rows of gi.memory_table() (the seed's slide), and apart from them the scene triangles held
    for exact shadow rays (scene geometry, not GI state)."""
    tab = dict(gi.memory_table())
    tris = int(tab.pop("exact-shadow triangles (not in total)", 0))
    return {"bytes": {k: int(v) for k, v in tab.items()}, "MB": {k: v / 1e6 for k, v in tab.items()},
            "MiB_total": tab["total"] / 2**20, "seed_MB": SEED_MB, "exact_shadow_triangles_bytes": tris}


# -- rays per second -----------------------------------------------------------------------------------
def probe_rays(gi, camera, probes: int, ray_count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The rays of up to ``probes`` scene-intersecting (or never computed), not buried probes in view (any
    cascade, as the selection sees them): their nudged origins x the fixed clustered directions -- what the
    irradiance update traces."""
    import copy

    from ..probes.selection import QUEUE_INITIAL, QUEUE_INTERSECTING, candidate_map
    from ..probes.update import STATUS_BURIED, trace_probes
    from ..trace.directions import ray_directions

    queue, _, _ = candidate_map(gi.probes, gi.voxels, camera, None, gi.config)
    flat = np.flatnonzero(((queue == QUEUE_INTERSECTING) | (queue == QUEUE_INITIAL)).reshape(-1))
    if len(flat) == 0:
        flat = np.flatnonzero((queue >= 0).reshape(-1))
    rng = np.random.default_rng(seed)
    pick = np.sort(rng.choice(flat, size=min(probes, len(flat)), replace=False))
    ids = np.stack(np.unravel_index(pick, queue.shape), axis=1).astype(np.int64)
    scratch = copy.deepcopy(gi.probes)  # trace_probes blends in place: keep the GI's state untouched
    out = trace_probes(scratch, gi.voxels, ids, 8, gi._sky_map, gi.config)
    origins = out["origins"][out["status"] != STATUS_BURIED]
    dirs = np.asarray(ray_directions(ray_count, gi.config.ray_group_size))
    o = np.repeat(origins, len(dirs), axis=0)
    d = np.tile(dirs, (len(origins), 1))
    return np.ascontiguousarray(o), np.ascontiguousarray(d)


def _best_of(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def rays_per_second(gi, camera, threads: int = 2, probes: int = 256, ray_count: int = 1024,
                    repeats: int = 3) -> dict:
    """Mrays/s of clipgi's voxel tracer (``trace.voxel_march.march_rays``, radiance + sky compositing) and of
    Embree (closest hit, primitive id only: its cheapest query) on the same rays, t_max = config.max_distance,
    with ``threads`` threads each (numba.set_num_threads; a thread pool over ray chunks for Embree, whose
    ``run`` uses one core and releases the GIL). Best of ``repeats`` after a warm-up."""
    import numba

    from ..trace.voxel_march import march_rays, occupied_bounds
    from ..voxels.geometry import SceneGeometry

    o, d = probe_rays(gi, camera, probes, ray_count)
    n = len(o)
    t_max = float(gi.config.max_distance)
    out = {"rays": int(n), "threads": int(threads), "t_max_m": t_max, "probes": int(n // ray_count)}
    if n == 0:
        return out | {"voxel_mrays_s": None, "embree_mrays_s": None, "ratio": None}
    radiance, alpha, org, cs, res = gi.voxels.kernel_args()
    sky = np.ascontiguousarray(gi._sky_map, np.float32)
    buf = np.zeros((n, 5))
    old = numba.get_num_threads()
    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    try:
        def voxel():
            occupied = occupied_bounds(alpha, org, res)  # as trace_probes does, once per call: timed too
            march_rays(o, d, t_max, radiance, alpha, occupied, org, cs, res, sky,
                       float(gi.config.transmittance_cutoff), 0, float(gi.config.probe_ray_hop_cells), buf)
        voxel()
        tv = _best_of(voxel, repeats)
    finally:
        numba.set_num_threads(old)
    out["voxel_mrays_s"] = n / tv / 1e6
    out["voxel_hit_fraction"] = float(np.mean(buf[:, 3] < 0.5))
    try:
        from embreex import rtcore_scene as rtcs
        from embreex.mesh_construction import TriangleMesh
    except ImportError as e:
        return out | {"embree_mrays_s": None, "ratio": None, "embree_error": str(e)}
    geo = SceneGeometry(gi.scene)
    tris = geo.gather(np.full(3, -1e30), np.full(3, 1e30), include_heightmaps=True).vertices
    t = time.perf_counter()
    es = rtcs.EmbreeScene()
    TriangleMesh(es, np.ascontiguousarray(tris, np.float32))
    o32, d32 = o.astype(np.float32), d.astype(np.float32)
    far = np.full(n, t_max, np.float32)
    es.run(o32[:1], d32[:1], dists=far[:1])  # builds the BVH
    out["embree_build_s"] = time.perf_counter() - t
    out["triangles"] = len(tris)
    chunks = np.array_split(np.arange(n), max(threads, 1) * 8)
    hits = np.zeros(n, np.int32)

    def run_chunk(idx):
        hits[idx] = es.run(o32[idx], d32[idx], dists=far[idx])

    with ThreadPoolExecutor(max_workers=max(threads, 1)) as pool:
        def embree():
            list(pool.map(run_chunk, chunks))
        embree()
        te = _best_of(embree, repeats)
    out["embree_mrays_s"] = n / te / 1e6
    out["embree_hit_fraction"] = float(np.mean(hits >= 0))
    out["ratio"] = out["voxel_mrays_s"] / out["embree_mrays_s"]
    return out


# -- first frame -----------------------------------------------------------------------------------------
_FIRST_FRAME_SCRIPT = r"""
import json, sys, time
t0 = time.perf_counter()
import clipgi
from clipgi.bench.scenes import fly_through, load_scene
from clipgi.bench.measure import make_gi
t1 = time.perf_counter()
name, quality, w, h = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
overrides = {k: tuple(v) if isinstance(v, list) else v for k, v in json.loads(sys.argv[5]).items()}
scene = load_scene(name)
gi = make_gi(scene, quality, **overrides)
cam = fly_through(scene, name, 1, w, h)[0]
t2 = time.perf_counter()
gi.update(cam)
t3 = time.perf_counter()
gi.render(cam)
t4 = time.perf_counter()
print("BENCH_JSON " + json.dumps({"import_s": t1 - t0, "scene_s": t2 - t1, "update_s": t3 - t2,
                                 "render_s": t4 - t3, "total_s": t4 - t0}))
"""


def _first_frame_run(scene_name, quality, size, cache_dir, timeout, overrides) -> dict:
    env = dict(os.environ, CLIPGI_QUIET="1")
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = str(cache_dir)
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", _FIRST_FRAME_SCRIPT, scene_name, quality, str(size[0]), str(size[1]),
                        json.dumps(overrides or {})],
                       env=env, capture_output=True, text=True, timeout=timeout, check=False)
    wall = time.perf_counter() - t
    line = next((x for x in p.stdout.splitlines() if x.startswith("BENCH_JSON ")), None)
    if p.returncode != 0 or line is None:
        return {"error": (p.stderr or p.stdout)[-2000:], "wall_s": wall}
    return json.loads(line[len("BENCH_JSON "):]) | {"wall_s": wall}


def first_frame(scene_name: str, quality: str, size: tuple[int, int], cold: bool = True,
                timeout: float = 1800.0, overrides: dict | None = None) -> dict:
    """Process start -> first rendered frame (import, scene, teleport update, render) in a fresh Python.
    cold: an empty temporary NUMBA_CACHE_DIR (every kernel compiles); warm: a second process on that dir.
    Without ``cold`` one warm run on the ordinary cache (numba's default, beside the sources)."""
    out = {"scene": scene_name, "quality": quality}
    if cold:
        with tempfile.TemporaryDirectory(prefix="clipgi-numba-") as d:
            out["cold"] = _first_frame_run(scene_name, quality, size, d, timeout, overrides)
            out["warm"] = _first_frame_run(scene_name, quality, size, d, timeout, overrides)
    else:
        out["cold"] = None
        out["warm"] = _first_frame_run(scene_name, quality, size, None, timeout, overrides)
    return out


# -- Mitsuba time to the same error -------------------------------------------------------------------
def rel_mse(image, reference, eps: float = 1e-2) -> float:
    """Relative MSE, mean over pixels and channels of (x - r)^2 / (r^2 + eps), with both images scaled so
    the reference's mean is 1 (eps then means the same at any exposure)."""
    x, r = np.asarray(image, np.float64), np.asarray(reference, np.float64)
    s = 1.0 / max(float(r.mean()), 1e-12)
    return float(np.mean((x * s - r * s) ** 2 / ((r * s) ** 2 + eps)))


def _metric():
    """The fidelity harness's relMSE when it exists, else rel_mse above."""
    try:
        from ..fidelity import metrics as fm  # another engineer's harness, when present

        fn = getattr(fm, "rel_mse", None) or getattr(fm, "relmse", None)
        if callable(fn):
            return fn, "clipgi.fidelity.metrics." + fn.__name__
    except Exception:  # noqa: BLE001, S110 -- absent or not importable: fall back
        pass
    return rel_mse, "clipgi.bench.measure.rel_mse"


def mitsuba_ratio(quality: str = "medium", size: tuple[int, int] = (128, 128), frames: int = 60,
                  reference_spp: int = 1024, max_spp: int = 256, timed_frames: int = 10,
                  overrides: dict | None = None) -> dict:
    """On the built-in Cornell box: clipgi converged for ``frames`` frames; the time of one converged frame
    (update + render, median of the last ``timed_frames``) and its relMSE vs a ``reference_spp`` Mitsuba
    image; then Mitsuba at 1, 2, 4, ... spp (timed without cache, after a warm-up render) until its relMSE vs
    the same reference is at most clipgi's."""
    import clipgi

    try:
        from ..reference import reference_image
        from ..reference.variant import import_mitsuba

        import_mitsuba()
    except Exception as e:  # noqa: BLE001
        return {"skipped": f"Mitsuba 3 not available: {e}"}
    metric, metric_name = _metric()
    scene = clipgi.scenes.cornell_box()
    cam = scene.camera.with_size(*size)
    gi = make_gi(scene, quality, **(overrides or {}))
    t = time.perf_counter()
    times = []
    for _ in range(frames):
        t1 = time.perf_counter()
        gi.update(cam)
        times.append(time.perf_counter() - t1)
    frame_times = []
    for _ in range(timed_frames):
        t1 = time.perf_counter()
        gi.update(cam)
        image = gi.render(cam)
        frame_times.append(time.perf_counter() - t1)
    from_scratch = time.perf_counter() - t
    ref = reference_image(scene, cam, spp=reference_spp, seed=12345)
    err = metric(image, ref)
    out = {"scene": "cornell_box", "quality": quality, "size": list(size), "frames": frames + timed_frames,
           "metric": metric_name, "reference_spp": reference_spp, "clipgi_rel_mse": float(err),
           "clipgi_frame_s": float(np.median(frame_times)), "clipgi_from_scratch_s": float(from_scratch),
           "mitsuba": []}
    # Mitsuba's own cost: the scene is converted and loaded once, then only mi.render is timed (after a
    # warm-up render that compiles Dr.Jit's kernels), like clipgi's frame time excludes loading.
    from ..reference.convert import to_mitsuba
    from ..reference.variant import activate, select_variant

    variant = select_variant()
    mi = activate(variant)
    mscene = mi.load_dict(to_mitsuba(scene, cam, width=size[0], height=size[1], spp=1, variant=variant))
    np.asarray(mi.render(mscene, spp=1, seed=1))
    out["mitsuba_variant"] = variant
    spp = 1
    reached = None
    while spp <= max_spp:
        t1 = time.perf_counter()
        img = np.asarray(mi.render(mscene, spp=spp, seed=7 + spp), np.float64)[:, :, :3]
        dt = time.perf_counter() - t1
        e = float(metric(img, ref))
        out["mitsuba"].append({"spp": spp, "s": dt, "rel_mse": e})
        if e <= err:
            reached = {"spp": spp, "s": dt, "rel_mse": e}
            break
        spp *= 2
    out["mitsuba_reached"] = reached
    out["ratio"] = None if reached is None else reached["s"] / out["clipgi_frame_s"]
    out["ratio_from_scratch"] = None if reached is None else reached["s"] / from_scratch
    return out
