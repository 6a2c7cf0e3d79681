"""Surface materials. Pure data: the renderer, voxelizer and reference bridge interpret them.

The GI solver is diffuse: it uses ``diffuse_albedo`` (base colour times (1 - metalness)) and
``emission``. Roughness and metalness are carried for the renderer's specular (a later issue).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .texture import Texture


def as_rgb(value, name: str, *, nonnegative: bool = True) -> tuple[float, float, float]:
    """A colour given as a scalar or 3 numbers, as a tuple of 3 finite floats."""
    a = np.asarray(value, dtype=np.float64).reshape(-1)
    if a.size == 1:
        a = np.repeat(a, 3)
    if a.size != 3:
        raise ValueError(f"{name} must be a number or 3 numbers (r, g, b), got {value!r}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if nonnegative and np.any(a < 0):
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return (float(a[0]), float(a[1]), float(a[2]))


@dataclass(eq=False)
class Material:
    """A surface material (metallic-roughness model, linear RGB).

    base_color: linear RGB reflectance factor, multiplied with ``base_color_texture`` when present.
    emission: emitted radiance in W/(m^2 sr), RGB.
    opacity: 1 opaque .. 0 invisible (used for alpha blending / partial voxel coverage).
    alpha_cutoff: when set, texels (or the surface) with alpha below it are cut out ("mask" mode).
    double_sided: when False, back faces are culled.
    """

    name: str = "default"
    base_color: tuple[float, float, float] = (0.8, 0.8, 0.8)
    base_color_texture: Texture | None = None
    emission: tuple[float, float, float] = (0.0, 0.0, 0.0)
    roughness: float = 1.0
    metalness: float = 0.0
    opacity: float = 1.0
    alpha_cutoff: float | None = None
    double_sided: bool = True
    extra: dict = field(default_factory=dict)  # loader-specific facts (e.g. the pbrt material type)

    def __post_init__(self):
        self.base_color = as_rgb(self.base_color, "base_color")
        if max(self.base_color) > 1.0:
            raise ValueError(f"material {self.name!r}: base_color must be <= 1, got {self.base_color}")
        self.emission = as_rgb(self.emission, "emission")
        for attr in ("roughness", "metalness", "opacity"):
            v = float(getattr(self, attr))
            if not (0.0 <= v <= 1.0):
                raise ValueError(f"material {self.name!r}: {attr} must be in [0, 1], got {v}")
            setattr(self, attr, v)
        if self.alpha_cutoff is not None:
            self.alpha_cutoff = float(self.alpha_cutoff)

    @property
    def diffuse_albedo(self) -> np.ndarray:
        """Mean diffuse reflectance (base colour x texture mean x (1 - metalness)), linear RGB."""
        c = np.asarray(self.base_color, np.float32)
        if self.base_color_texture is not None:
            c = c * self.base_color_texture.mean_rgb
        return c * (1.0 - self.metalness)

    @property
    def is_emissive(self) -> bool:
        return max(self.emission) > 0.0
