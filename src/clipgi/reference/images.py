"""Reference images: Mitsuba's path tracer seen through a clipgi Camera, as linear radiance.

Pixel (row r, column c) is the mean radiance W/(m^2 sr) over the pixel's footprint (box filter), row 0 at the
top, column 0 at the left, like Camera.pixel_directions(). Rendered in passes of at most PASS_SAMPLES samples
(averaged with weights = their spp), so ``progress`` can report and memory stays bounded.
"""

from __future__ import annotations

import numpy as np

from ..scene import Camera, Scene
from . import cache as _cache
from .convert import to_mitsuba
from .progress import ProgressArg, reporter
from .variant import activate, select_variant

# Samples (pixels x spp) per mi.render call.
PASS_SAMPLES = 1 << 22


def _pass_sizes(spp: int, pixels: int) -> list[int]:
    per_pass = max(1, min(spp, PASS_SAMPLES // max(pixels, 1)))
    sizes = [per_pass] * (spp // per_pass)
    if spp % per_pass:
        sizes.append(spp % per_pass)
    return sizes


def reference_image(scene: Scene, camera: Camera | None = None, *, spp: int = 256, seed: int = 0,
                    cache: bool = True, max_depth: int = -1, diffuse_only: bool = True,
                    width: int | None = None, height: int | None = None, progress: ProgressArg = None,
                    variant: str | None = None) -> np.ndarray:
    """Path-traced (H, W, 3) float32 linear radiance of ``scene`` through ``camera`` (default
    ``scene.camera``; size ``camera.width x camera.height`` unless ``width`` / ``height`` are given).
    All lights, direct and indirect. Cached on disk unless ``cache=False``."""
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a clipgi.Scene, got {type(scene).__name__}")
    camera = camera if camera is not None else scene.camera
    if camera is None:
        raise ValueError("camera is required (the scene has no camera either)")
    if not isinstance(camera, Camera):
        raise TypeError(f"camera must be a clipgi.Camera, got {type(camera).__name__}")
    if isinstance(spp, bool) or not isinstance(spp, (int, np.integer)) or spp < 1:
        raise ValueError(f"spp must be an integer >= 1, got {spp!r}")
    w = int(width if width is not None else camera.width)
    h = int(height if height is not None else camera.height)
    if w < 1 or h < 1:
        raise ValueError(f"image size must be positive, got {w}x{h}")
    variant = variant or select_variant()
    key = None
    if cache:
        settings = {"spp": int(spp), "seed": int(seed), "max_depth": int(max_depth),
                    "diffuse_only": bool(diffuse_only), "width": w, "height": h,
                    "camera": _cache.camera_key(camera), "pass_samples": PASS_SAMPLES}
        key = _cache.result_key("image", scene, settings, {}, variant)
        hit = _cache.load("image", key)
        if hit is not None:
            return hit["image"]
    image = _render_image(scene, camera, w, h, int(spp), int(seed), max_depth, diffuse_only, progress, variant)
    if key is not None:
        _cache.save("image", key, {"image": image})
    return image


def _render_image(scene, camera, w, h, spp, seed, max_depth, diffuse_only, progress, variant) -> np.ndarray:
    mi = activate(variant)
    mscene = mi.load_dict(to_mitsuba(scene, camera, width=w, height=h, spp=spp, max_depth=max_depth,
                                     diffuse_only=diffuse_only, variant=variant))
    acc = np.zeros((h, w, 3))
    done = 0
    with reporter(progress, spp, "reference image") as update:
        for i, n in enumerate(_pass_sizes(spp, w * h)):
            img = np.asarray(mi.render(mscene, spp=n, seed=seed * 7919 + i), np.float64)
            acc += n * img[:, :, :3]
            done += n
            update(done)
    out = acc / spp
    if not np.all(np.isfinite(out)):
        raise FloatingPointError("Mitsuba returned non-finite pixels for this scene")
    return out.astype(np.float32)
