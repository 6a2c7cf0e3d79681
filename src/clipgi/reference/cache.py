"""On-disk cache of reference results, keyed by what determines them.

key = SHA-256 over: CODE_VERSION, the Mitsuba variant and version, the call's kind and settings, the scene's
content (vertex / face / normal / uv bytes, world_from_object transforms, materials with texture pixels,
heightmaps, lights, sun, sky) and the call's own arrays (query points, normals, camera). Results are
stored as .npz (lossless), so a cached result loads bit-identical. Directory: $CLIPGI_CACHE_DIR, else
~/.cache/clipgi/reference.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import numpy as np

from ..scene import Camera, EnvironmentSky, HosekWilkieSky, Material, Scene, Texture, UniformSky

# Bump when a change in this package changes the numbers it produces (invalidates every cached result).
CODE_VERSION = "reference-1"
CACHE_ENV = "CLIPGI_CACHE_DIR"


def cache_dir() -> Path:
    """Where cached results live ($CLIPGI_CACHE_DIR or ~/.cache/clipgi/reference)."""
    env = os.environ.get(CACHE_ENV, "").strip()
    return Path(env) if env else Path.home() / ".cache" / "clipgi" / "reference"


class _Hasher:
    """SHA-256 fed with tagged, typed values, so that different structures never collide by concatenation."""

    def __init__(self):
        self.h = hashlib.sha256()

    def tag(self, s: str) -> None:
        b = s.encode()
        self.h.update(len(b).to_bytes(8, "little") + b)

    def value(self, v) -> None:
        if v is None:
            self.tag("None")
        elif isinstance(v, (bool, np.bool_)):
            self.tag(f"bool:{bool(v)}")
        elif isinstance(v, (int, np.integer)):
            self.tag(f"int:{int(v)}")
        elif isinstance(v, (float, np.floating)):
            self.tag(f"float:{float(v)!r}")
        elif isinstance(v, str):
            self.tag("str:" + v)
        elif isinstance(v, np.ndarray):
            a = np.ascontiguousarray(v)
            self.tag(f"array:{a.dtype.str}:{a.shape}")
            self.h.update(a.tobytes())
        elif isinstance(v, (tuple, list)):
            self.tag(f"seq:{len(v)}")
            for x in v:
                self.value(x)
        elif isinstance(v, dict):
            self.tag(f"dict:{len(v)}")
            for k in sorted(v, key=str):
                self.tag(str(k))
                self.value(v[k])
        else:
            raise TypeError(f"cannot hash a {type(v).__name__} for the reference cache")

    def hexdigest(self) -> str:
        return self.h.hexdigest()


def _texture(hs: _Hasher, tex: Texture | None) -> None:
    hs.value(None if tex is None else tex.pixels)


def _material(hs: _Hasher, m: Material) -> None:
    hs.value([m.base_color, m.emission, m.roughness, m.metalness, m.opacity, m.alpha_cutoff, m.double_sided])
    _texture(hs, m.base_color_texture)


def hash_scene(hs: _Hasher, scene: Scene) -> None:
    """Feed everything about ``scene`` that light transport depends on (not names, ids or the log)."""
    hs.tag("draw_items")
    for item in scene.draw_items():
        m = item.mesh
        hs.value([m.vertices, m.faces, m.normals, m.uvs, np.asarray(item.world_from_object, np.float64)])
        _material(hs, m.material)
    hs.tag("heightmaps")
    for hm in scene.heightmaps.values():
        hs.value([hm.heights, hm.cell_size, hm.origin, hm.albedo])
        _texture(hs, hm.color_map)
    hs.tag("sun")
    sun = scene.sun
    hs.value(None if sun is None else [sun.direction, sun.irradiance, sun.angular_radius_deg])
    hs.tag("sky")
    sky = scene.sky
    if isinstance(sky, UniformSky):
        hs.value(["uniform", sky.radiance])
    elif isinstance(sky, EnvironmentSky):
        hs.value(["env", sky.scale, np.asarray(sky.world_from_env, np.float64)])
        _texture(hs, sky.texture)
    elif isinstance(sky, HosekWilkieSky):
        hs.value(["hosek-wilkie", sky.sun_direction, sky.turbidity, sky.ground_albedo])
    else:
        raise TypeError(f"unsupported sky {type(sky).__name__}")
    hs.tag("point_lights")
    for pl in scene.point_lights.values():
        hs.value([pl.position, pl.intensity, pl.radius, pl.range])
    hs.tag("spot_lights")
    for sl in scene.spot_lights.values():
        hs.value([sl.position, sl.direction, sl.intensity, sl.inner_angle_deg, sl.outer_angle_deg, sl.radius,
                  sl.range])


def camera_key(camera: Camera) -> list:
    return [camera.position, camera.target, camera.up, camera.fov_deg, camera.width, camera.height,
            camera.near, camera.far]


def result_key(kind: str, scene: Scene, settings: dict, arrays: dict, variant: str) -> str:
    """The cache key (hex SHA-256) of one reference computation."""
    import mitsuba

    hs = _Hasher()
    hs.value([CODE_VERSION, kind, variant, mitsuba.__version__])
    hs.value(settings)
    hs.value(arrays)
    hash_scene(hs, scene)
    return hs.hexdigest()


def _path(kind: str, key: str, directory: Path | None) -> Path:
    return (directory or cache_dir()) / f"{kind}-{key}.npz"


def load(kind: str, key: str, directory: Path | None = None) -> dict[str, np.ndarray] | None:
    """The cached arrays for ``key``, or None (also for an unreadable / truncated file)."""
    p = _path(kind, key, directory)
    if not p.is_file():
        return None
    try:
        with np.load(p, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError):
        return None


def save(kind: str, key: str, arrays: dict[str, np.ndarray], directory: Path | None = None) -> Path:
    """Store ``arrays`` atomically (write a temporary file, then rename), so readers never see half a file."""
    p = _path(kind, key, directory)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=p.stem, suffix=".tmp.npz", dir=p.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return p
