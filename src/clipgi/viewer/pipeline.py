"""The frame pipeline the viewer shows: the ONE place that turns (GI, camera) into a displayed frame.

Today it is the public API: ``Renderer.render(scene, camera, indirect=gi.irradiance, return_gbuffer=True)``
(what ``GI.render`` does), rasterized and shaded on the window's own moderngl context, read back, tonemapped
in NumPy and uploaded as a texture. A faster pipeline (lighting in the fragment shader, issue 15) replaces
:meth:`FramePipeline.render` and nothing else: it must return a :class:`Frame` (linear image and the
g-buffer the viewer picks, teleports and draws its debug views from).

The same g-buffer is handed to ``gi.update`` (``share_gbuffer``), so each displayed frame rasterizes the scene
once instead of twice (the GI would otherwise render its own 320x180 one).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..gbuffer import GBuffer


@dataclass
class Frame:
    image: np.ndarray  # (H, W, 3) float32 linear radiance
    gbuffer: GBuffer
    ms: float  # time to produce it


class FramePipeline:
    """``render(gi, camera, gi_on)`` -> Frame. ``gi_on`` False: direct light + the constant ambient."""

    name = "public API (Renderer.render + gi.irradiance, NumPy compose)"

    def __init__(self, renderer):
        self.renderer = renderer

    def render(self, gi, camera, gi_on: bool = True) -> Frame:
        t = time.perf_counter()
        indirect = gi.irradiance if (gi_on and gi is not None) else None
        image, gb = self.renderer.render(gi.scene, camera, indirect=indirect, return_gbuffer=True)
        return Frame(image, gb, (time.perf_counter() - t) * 1e3)
