"""clipgi: scalable real-time dynamic global illumination in Python.

An implementation of the GI of "Lighting in Enlisted" (GDC 2019): nested voxel clipmaps of the lit
scene, nested irradiance clipmaps of HL2 ambient cubes, stochastic probe ray casting and g-buffer
feedback. Units: metres, Y up, linear RGB, irradiance in W/m^2.

    import clipgi
    scene = clipgi.scenes.village()
    cam = clipgi.Camera((20, 6, 30), (0, 2, 0))
    image = clipgi.Renderer().render(scene, cam)
"""

from __future__ import annotations

from .config import PRESETS, GIConfig, preset
from .errors import SceneError
from .gbuffer import GBuffer
from .scene import (
    Camera,
    EnvironmentSky,
    Heightmap,
    HosekWilkieSky,
    Instance,
    InstanceSet,
    Material,
    Mesh,
    PointLight,
    Scene,
    Season,
    Sky,
    SpotLight,
    Sun,
    SunSky,
    Texture,
    UniformSky,
    Weather,
)

__version__ = "0.1.0"

__all__ = [
    "GI",
    "PRESETS",
    "Camera",
    "EnvironmentSky",
    "GBuffer",
    "GIConfig",
    "Heightmap",
    "HosekWilkieSky",
    "Image",
    "Instance",
    "InstanceSet",
    "Material",
    "Mesh",
    "PointLight",
    "Renderer",
    "Scene",
    "SceneError",
    "Season",
    "Sky",
    "SpotLight",
    "Sun",
    "SunSky",
    "Texture",
    "UniformSky",
    "Weather",
    "load",
    "preset",
    "scenes",
    "show",
]


def load(path, **options) -> Scene:
    """Load a scene file (.gltf, .glb, .obj, .ply, .pbrt). Raises SceneError on bad input."""
    from .scene.loaders import load as _load

    return _load(path, **options)


def __getattr__(name):  # lazy: importing clipgi does not start numba or OpenGL
    if name == "Renderer":
        from .render import Renderer

        return Renderer
    if name == "GI":
        from .gi import GI

        return GI
    if name in ("Image", "show"):  # Jupyter: clipgi.show(gi.render(camera)) displays inline
        from .render import display

        return getattr(display, name)
    if name == "scenes":
        # import_module, not "from . import scenes": the latter asks this __getattr__ again (recursion).
        import importlib

        return importlib.import_module(f"{__name__}.scenes")
    raise AttributeError(f"module 'clipgi' has no attribute {name!r}")
