"""The frame pipelines the viewer shows: the ONE place that turns (GI, camera) into a displayed frame.

- ``numpy`` (:class:`FramePipeline`): ``Renderer.render(scene, camera, indirect=gi.irradiance,
  return_gbuffer=True)``, what ``GI.render`` does with ``frame_pipeline="numpy"``: the g-buffer is read back,
  the irradiance sampled per pixel in numba, composed in NumPy. The same g-buffer is handed to ``gi.update``
  (``shares_gbuffer``), so a shown frame rasterizes the scene once.
- ``gpu`` (:class:`GpuFramePipeline`): ``GI.render(camera, pipeline="gpu")``, the lighting in the fragment
  shader from the irradiance cascades as 3-D textures (clipgi.render.irradiance_textures, compose); only the
  image and the object ids (4 B a pixel: the auto exposure's mask, what is under the cursor) come back. The
  full g-buffer is rasterized again only when something asks for it (a click, a debug view). The shown frame's
  g-buffer, still on the GPU, is handed to ``gi.update`` (``Frame.gi_gbuffer``: Renderer.current_gbuffer_gpu,
  the depth read back and the feedback's pixels gathered, from every stride-th pixel so that the GI sees about
  its own GIConfig.gbuffer_size), so a shown frame rasterizes the scene once here too.

Which one runs follows the GI's ``config.frame_pipeline`` (:func:`pipeline_for`).
"""

from __future__ import annotations

import time

import numpy as np

from ..gbuffer import GBuffer


class Frame:
    """A shown frame: linear ``image`` (H, W, 3), ``object_id`` (H, W) and the ``gbuffer`` (made on first use
    when the pipeline did not read it back)."""

    def __init__(self, image, ms: float, gbuffer: GBuffer | None = None, object_id=None, make_gbuffer=None,
                 gi_gbuffer=None):
        self.image = image
        self._gi_gbuffer = gi_gbuffer
        self.ms = ms
        self._gbuffer = gbuffer
        self._object_id = object_id
        self._make_gbuffer = make_gbuffer

    @property
    def gbuffer(self) -> GBuffer:
        if self._gbuffer is None:
            self._gbuffer = self._make_gbuffer()
        return self._gbuffer

    @property
    def gi_gbuffer(self):
        """What ``gi.update`` takes for this frame: the g-buffer (numpy) or the GPU one (gpu)."""
        return self._gi_gbuffer if self._gi_gbuffer is not None else self.gbuffer

    @property
    def object_id(self) -> np.ndarray:
        return self._object_id if self._object_id is not None else self.gbuffer.object_id

    @property
    def mask(self) -> np.ndarray:
        return self.object_id >= 0


class FramePipeline:
    """``render(gi, camera, gi_on)`` -> Frame. ``gi_on`` False: direct light + the constant ambient."""

    name = "numpy"
    shares_gbuffer = True  # the viewer hands frame.gbuffer to gi.update

    def __init__(self, renderer):
        self.renderer = renderer

    def render(self, gi, camera, gi_on: bool = True) -> Frame:
        t = time.perf_counter()
        indirect = gi.irradiance if gi_on else None
        image, gb = self.renderer.render(gi.scene, camera, indirect=indirect, return_gbuffer=True)
        return Frame(image, (time.perf_counter() - t) * 1e3, gbuffer=gb)


class GpuFramePipeline(FramePipeline):
    name = "gpu"
    shares_gbuffer = True  # frame.gi_gbuffer: the shown frame's g-buffer on the GPU

    def render(self, gi, camera, gi_on: bool = True) -> Frame:
        t = time.perf_counter()
        r, scene = self.renderer, gi.scene
        image = gi.render(camera, pipeline="gpu") if gi_on else r.render_frame(scene, camera, gi=None)
        targets = r._gbuffer  # this frame's g-buffer targets, still on the GPU: read the object ids only
        w, h = targets.size
        raw = targets.fbo.read(attachment=4, components=1, dtype="i4")
        oid = np.frombuffer(raw, np.int32).reshape(h, w)[::-1] - 1
        handed = None
        if gi_on:  # read now, before another draw; every stride-th pixel: the GI's g-buffer at its own size
            stride = max(1, round(w / gi.config.gbuffer_size[0]))
            handed = r.current_gbuffer_gpu(camera, stride)
        return Frame(
            image,
            (time.perf_counter() - t) * 1e3,
            object_id=oid,
            make_gbuffer=lambda: r.render_gbuffer(scene, camera),
            gi_gbuffer=handed,
        )


PIPELINES = {"numpy": FramePipeline, "gpu": GpuFramePipeline}


def pipeline_for(name: str, renderer) -> FramePipeline:
    return PIPELINES[name](renderer)
