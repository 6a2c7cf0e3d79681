"""Mitsuba 3 reference bridge: the ground truth clipgi's GI is tested against.

    from clipgi.reference import reference_irradiance, reference_image, to_mitsuba
    E, se = reference_irradiance(scene, points, normals, spp=1024, return_stderr=True)   # W/m^2

Needs the optional extra: pip install "clipgi[reference]". Importing this package does not import Mitsuba;
the first call does (and picks the variant, see variant.py).
"""

from .cache import CODE_VERSION, cache_dir
from .convert import to_mitsuba
from .images import reference_image
from .irradiance import reference_irradiance
from .variant import select_variant

__all__ = [
           "CODE_VERSION",
           "cache_dir",
           "reference_image",
           "reference_irradiance",
           "select_variant",
           "to_mitsuba",
]
