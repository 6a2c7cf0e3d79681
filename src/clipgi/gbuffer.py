"""The g-buffer: per-pixel surface data as numpy arrays.

Our renderer produces one (``Renderer.render_gbuffer``); users with their own renderer build one with
``GBuffer(...)`` and hand it to ``GI.update``. Row 0 is the top of the image. Background pixels have
``object_id == -1`` and ``depth == inf``.

Far from the world origin a float32 world position is coarse (1e6 m: 6 cm steps). A g-buffer may then hold its
positions relative to ``origin`` (float64 (3,) metres): world = origin + position. Our renderer does so once the
camera is farther than clipgi.render.renderer.REBASE_DISTANCE from the world origin; ``world_position`` adds it
back in float64. ``origin`` None (the default, and what user g-buffers give): positions are world positions.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from .validation import check_type

_RGB = ("position", "normal", "albedo", "emission")


@dataclass(eq=False)
class GBuffer:
    position: np.ndarray  # (H, W, 3) float32 world position, metres
    normal: np.ndarray  # (H, W, 3) float32 unit shading normal, facing the camera on double-sided surfaces
    albedo: np.ndarray  # (H, W, 3) float32 linear diffuse reflectance (base colour x (1 - metalness))
    emission: np.ndarray | None = None  # (H, W, 3) float32 emitted radiance W/(m^2 sr)
    roughness: np.ndarray | None = None  # (H, W) float32
    metalness: np.ndarray | None = None  # (H, W) float32
    object_id: np.ndarray | None = None  # (H, W) int32, -1 = background
    depth: np.ndarray | None = None  # (H, W) float32 distance along the view axis, inf = background
    direct_irradiance: np.ndarray | None = None  # (H, W, 3) float32 W/m^2 from sun + punctual lights, if known
    sun_visibility: np.ndarray | None = None  # (H, W) float32 in [0, 1] (shadow-map result), if known
    camera: object | None = None  # the clipgi.Camera it was rendered with, if known
    origin: np.ndarray | None = None  # (3,) float64: position is relative to it (module docstring); None: world

    def __post_init__(self):
        try:
            p = np.asarray(self.position, dtype=np.float32)
        except (TypeError, ValueError):
            raise ValueError("GBuffer position must be numbers of shape (H, W, 3)") from None
        if p.ndim != 3 or p.shape[2] != 3 or p.shape[0] < 1 or p.shape[1] < 1:
            raise ValueError(f"GBuffer position must be (H, W, 3), got {p.shape}")
        h, w = p.shape[:2]
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None or f.name == "camera":
                continue
            if f.name == "origin":
                o = np.asarray(v, np.float64).reshape(-1)
                if o.shape != (3,) or not np.all(np.isfinite(o)):
                    raise ValueError(f"GBuffer origin must be 3 finite numbers (metres) or None, got {v!r}")
                self.origin = o
                continue
            dtype = np.int32 if f.name == "object_id" else np.float32
            try:
                a = np.ascontiguousarray(np.asarray(v, dtype=dtype))
            except (TypeError, ValueError, OverflowError):
                raise ValueError(f"GBuffer {f.name} must be numbers, got {type(v).__name__}") from None
            want = (h, w, 3) if f.name in _RGB or f.name == "direct_irradiance" else (h, w)
            if a.shape != want:
                raise ValueError(f"GBuffer {f.name} must be {want}, got {a.shape}")
            setattr(self, f.name, a)
        if self.camera is not None:
            from .scene.camera import Camera

            check_type(self.camera, "GBuffer camera", Camera, "a clipgi.Camera or None")
        if self.object_id is None:
            finite = np.all(np.isfinite(self.position), axis=2)
            self.object_id = np.where(finite, 0, -1).astype(np.int32)
        if self.emission is None:
            self.emission = np.zeros((h, w, 3), np.float32)
        self._check_values()

    def _check_values(self):
        """Surface pixels (object_id >= 0) must hold finite values, albedo / emission / direct light >= 0 and a
        finite depth, so that no NaN reaches the voxels through the feedback (whole arrays first: the cheap
        case of a clean buffer costs one pass each)."""
        hit, clean = None, set()
        for name in (*_RGB, "direct_irradiance", "roughness", "metalness", "sun_visibility", "depth"):
            a = getattr(self, name)
            if a is None or np.isfinite(a).all():
                clean.add(name)
                continue
            if hit is None:
                hit = self.object_id >= 0
            bad = ~np.isfinite(a) if a.ndim == 2 else ~np.isfinite(a).all(axis=2)
            bad &= hit
            if bad.any():
                y, x = (int(i) for i in np.argwhere(bad)[0])
                raise ValueError(f"GBuffer {name} is NaN or Inf at surface pixel (row {y}, column {x}) of "
                                 f"{int(bad.sum())}: give finite values where object_id >= 0 (-1 = background)")
        for name in ("albedo", "emission", "direct_irradiance"):
            a = getattr(self, name)
            low = None if a is None else (a.min() if name in clean else np.nanmin(a))
            if low is not None and low < 0:
                raise ValueError(f"GBuffer {name} must be >= 0 (found {float(low):g})")
        v = self.sun_visibility
        if v is not None and not (0.0 <= np.nanmin(v) and np.nanmax(v) <= 1.0):
            raise ValueError("GBuffer sun_visibility must be in [0, 1]")

    @property
    def shape(self) -> tuple[int, int]:
        return self.position.shape[:2]

    def world_position(self, rows=None) -> np.ndarray:
        """World positions, float64: all (H, W, 3), or the (N, 3) rows of flat pixel indices ``rows``."""
        p = self.position if rows is None else np.take(self.position.reshape(-1, 3), rows, axis=0)
        p = p.astype(np.float64)
        return p if self.origin is None else p + self.origin

    @property
    def mask(self) -> np.ndarray:
        """True where a surface was hit."""
        return self.object_id >= 0
