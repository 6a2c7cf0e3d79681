"""Scene description: pure data (no kernels, no GL)."""

from .camera import Camera
from .heightmap import Heightmap
from .lights import EnvironmentSky, PointLight, SpotLight, Sun, UniformSky, direction_from_angles
from .material import Material
from .instance_set import InstanceSet
from .mesh import Instance, Mesh
from .scene import Change, DrawItem, Scene, Sky
from .sunsky import HosekWilkieSky, SunSky
from .surface import Season
from .texture import Texture, linear_to_srgb, srgb_to_linear
from .volumes import ConvexVolume
from .weather import Weather

__all__ = [
    "Weather",
           "Camera",
           "Change",
           "ConvexVolume",
           "DrawItem",
           "EnvironmentSky",
           "Heightmap",
           "HosekWilkieSky",
           "Instance",
           "InstanceSet",
           "Material",
           "Mesh",
           "PointLight",
           "Scene",
           "Season",
           "Sky",
           "SpotLight",
           "Sun",
           "SunSky",
           "Texture",
           "UniformSky",
           "direction_from_angles",
           "linear_to_srgb",
           "srgb_to_linear",
]
