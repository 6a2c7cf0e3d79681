"""Surface materials. Pure data: the renderer, voxelizer and reference bridge interpret them.

The GI solver is diffuse: it uses ``diffuse_albedo`` (base colour times (1 - metalness)) and
``emission``. Roughness and metalness are carried for the renderer's specular (a later issue).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..validation import check_number, check_rgb, check_type
from .texture import Texture


def as_rgb(value, name: str, *, nonnegative: bool = True) -> tuple[float, float, float]:
    """A colour given as a scalar or 3 numbers, as a tuple of 3 finite floats (clipgi.validation.check_rgb)."""
    return check_rgb(value, name, nonnegative=nonnegative)


@dataclass(eq=False)
class Material:
    """A surface material (metallic-roughness model, linear RGB).

    base_color: linear RGB reflectance factor, multiplied with ``base_color_texture`` when present.
    emission: emitted radiance in W/(m^2 sr), RGB.
    opacity: 1 opaque .. 0 invisible (used for alpha blending / partial voxel coverage).
    alpha_cutoff: when set, texels (or the surface) with alpha below it are cut out ("mask" mode).
    double_sided: when False, back faces are culled.
    foliage: leaves and needles: an autumn ``clipgi.Season`` colours them (clipgi.scene.surface).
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
    foliage: bool = False
    extra: dict = field(default_factory=dict)  # loader-specific facts (e.g. the pbrt material type)

    def __post_init__(self):
        what = f"material {self.name!r}"
        self.base_color = check_rgb(self.base_color, f"{what}: base_color", hi=1.0)
        if self.base_color_texture is not None:
            check_type(self.base_color_texture, f"{what}: base_color_texture", Texture, "a clipgi.Texture or None")
        self.emission = check_rgb(self.emission, f"{what}: emission")
        for attr in ("roughness", "metalness", "opacity"):
            setattr(self, attr, check_number(getattr(self, attr), f"{what}: {attr}", lo=0.0, hi=1.0))
        if self.alpha_cutoff is not None:
            self.alpha_cutoff = check_number(self.alpha_cutoff, f"{what}: alpha_cutoff", lo=0.0, hi=1.0)
        self.double_sided = bool(self.double_sided)
        self.foliage = bool(self.foliage)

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
