"""The deferred renderer (moderngl): g-buffer, cascaded sun shadows, direct light, shading, tone mapping -- and,
without OpenGL, its CPU stand-in (EmbreeRenderer: the g-buffer ray-cast with Embree, clipgi.render.embree_renderer)."""

from .context import create_context
from .embree_renderer import EmbreeRenderer
from .image_io import read_image, write_image
from .renderer import Renderer
from .shading import shade
from .tonemap import tonemap

__all__ = ["EmbreeRenderer", "Renderer", "create_context", "read_image", "shade", "tonemap", "write_image"]
