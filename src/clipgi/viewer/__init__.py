"""``clipgi view``: an interactive window to fly through a scene with GI (issue 15).

Needs the ``viewer`` extra (glfw, imgui-bundle, PyOpenGL, imageio-ffmpeg) and a display. clipgi itself never
imports this package; ``clipgi.cli`` imports it lazily.

    from clipgi.viewer import Viewer, ViewerOptions
    with Viewer(clipgi.scenes.village(), ViewerOptions(quality="low")) as v:
        v.run()
"""

from __future__ import annotations

from .app import TOOLS, VIEWS, Viewer, ViewerOptions, ViewerUnavailable

__all__ = ["TOOLS", "VIEWS", "Viewer", "ViewerOptions", "ViewerUnavailable"]
