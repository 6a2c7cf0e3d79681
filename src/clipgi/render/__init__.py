"""The deferred renderer (moderngl): g-buffer, cascaded sun shadows, direct light, shading, tone mapping."""

from .context import create_context
from .image_io import read_image, write_image
from .renderer import Renderer
from .shading import shade
from .tonemap import tonemap

__all__ = ["Renderer", "create_context", "read_image", "shade", "tonemap", "write_image"]
