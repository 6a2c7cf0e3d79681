"""Scene description: pure data (no kernels, no GL)."""

from .camera import Camera
from .heightmap import Heightmap
from .lights import EnvironmentSky, PointLight, SpotLight, Sun, UniformSky, direction_from_angles
from .material import Material
from .mesh import Instance, Mesh
from .scene import Change, DrawItem, Scene
from .texture import Texture, linear_to_srgb, srgb_to_linear

__all__ = ["Scene", "Camera", "Mesh", "Instance", "Material", "Texture", "Heightmap", "Sun", "UniformSky",
           "EnvironmentSky", "PointLight", "SpotLight", "Change", "DrawItem", "direction_from_angles",
           "srgb_to_linear", "linear_to_srgb"]
