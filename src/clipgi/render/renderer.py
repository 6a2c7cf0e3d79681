"""The deferred renderer: g-buffer pass, cascaded sun shadows, direct-light pass, NumPy composition.

    renderer = Renderer()
    image = renderer.render(scene, camera)                     # linear radiance, ambient fallback
    image, gb = renderer.render(scene, camera, indirect=gi_fn, return_gbuffer=True)

GPU copies of each scene are built on first use and then updated from the scene's change log, so
successive frames upload only what changed (see gpu_scene.py). Nothing here prints.
"""

from __future__ import annotations

import numpy as np

from ..gbuffer import GBuffer
from ..scene.camera import Camera
from ..scene.scene import Scene
from .compose import ComposePass
from .context import RENDER_BACKENDS, create_context, gl_context_or_none, made_current
from .gpu_scene import GpuScene
from .lighting import LightingPass
from .rasterizer import GBufferPass
from .scene_cache import synced_resources
from .shading import shade
from .shadows import ShadowPass

NEAR_FAR_MARGIN = 1.01  # the depth range ends just beyond the scene box (tight far plane = depth precision)
# Far from the world origin float32 world positions are coarse (4 km: 0.5 mm steps, 1e6 m: 6 cm, and the
# rasterizer's matrices lose more): beyond REBASE_DISTANCE (metres, any axis) from it, render_gbuffer and
# render draw relative to a render origin -- the camera position rounded to REBASE_GRID metres (exact in float32
# and float64), so it moves rarely and each move re-uploads only the instance buffers -- and the g-buffer
# carries it (GBuffer.origin). Nearer, nothing changes: positions are world positions, as they always were.
REBASE_DISTANCE = 4096.0
REBASE_GRID = 128.0


def render_origin(position) -> np.ndarray | None:
    """The render origin for a camera at ``position`` (see REBASE_DISTANCE): None near the world origin."""
    p = np.asarray(position, np.float64).reshape(3)
    if float(np.max(np.abs(p))) < REBASE_DISTANCE:
        return None
    return np.round(p / REBASE_GRID) * REBASE_GRID


class Renderer:
    """Renderer(context=None, shadow_map_size=2048, shadow_cascades=3, shadow_cache=False, cull=True,
    terrain_lod=True, backend="auto", pixel_masks=True).

    context: a moderngl context (None = :func:`create_context`). The renderer releases only contexts
    it created itself (``release()`` or use it as a context manager). backend (with no context): "auto" -- OpenGL
    where a context can be made, else (said once, with the packages to install; or ``CLIPGI_NO_GL=1``) the CPU
    renderer, which ray-casts the g-buffer with Embree: ``Renderer()`` is then a
    clipgi.render.embree_renderer.EmbreeRenderer (``backend`` attribute "embree", ``ctx`` None); "gl" -- OpenGL
    or RuntimeError; "embree" -- always the CPU renderer. shadow_cache: keep each shadow cascade
    while sun, scene and the camera's slice allow, re-rendering only the cascades it outgrew (shadows.py;
    texels 1.4x larger). cull: draw only the instances and terrain chunks in each pass's frustum (the view, each
    shadow cascade); terrain_lod: heightmap chunks at distance LODs (clipgi.render.culling). Both False: every
    batch whole, the full terrain grid. ``last_drawset`` counts the triangles and draws of the last frame.
    pixel_masks: the full-screen passes (direct light, composition, the GI sampler) shade only the pixels they are
    for -- surfaces, not sky; at half resolution the upsample's left-over pixels in a pass of their own -- through
    the early depth test (clipgi.render.context.draw_masked); the same picture, False: every pass every pixel.
    """

    backend = "gl"

    def __new__(cls, context=None, *args, backend: str = "auto", **kwargs):
        """With no context, pick the backend (see the class docstring): an EmbreeRenderer instead of a GL one
        when OpenGL is off or cannot be had. A context made here to find out is kept for __init__."""
        if cls is not Renderer or context is not None:
            return super().__new__(cls)
        if backend not in RENDER_BACKENDS:
            raise ValueError(f"backend must be one of {RENDER_BACKENDS}, got {backend!r}")
        ctx = None
        if backend == "auto":
            ctx = gl_context_or_none()
            if ctx is None:
                backend = "embree"
        if backend == "embree":
            from .embree_renderer import EmbreeRenderer

            return super().__new__(EmbreeRenderer)
        obj = super().__new__(cls)
        obj._made_context = ctx
        return obj

    def __init__(self, context=None, shadow_map_size: int = 2048, shadow_cascades: int = 3,
                 shadow_cache: bool = False, cull: bool = True, terrain_lod: bool = True, backend: str = "auto",
                 pixel_masks: bool = True):
        self._own_context = context is None
        if context is None:
            context = self.__dict__.pop("_made_context", None) or create_context()
        self.ctx = context
        try:
            size, count = int(shadow_map_size), int(shadow_cascades)
        except (TypeError, ValueError):
            raise ValueError("shadow_map_size and shadow_cascades must be integers") from None
        self.shadow_map_size, self.shadow_cascades = size, count
        self._shadow = ShadowPass(self.ctx, size, count, cache=shadow_cache)
        self._gbuffer = GBufferPass(self.ctx)
        self._lighting = LightingPass(self.ctx)
        self._compose = None  # ComposePass, made on first render_frame
        self._gather = None  # GatherPrograms, made on first render_gbuffer_gpu
        self._gbuffer_generation = 0  # g-buffers drawn so far (a GpuGBuffer is valid until the next)
        self._scenes: dict[int, GpuScene] = {}
        self.cull, self.terrain_lod = bool(cull), bool(terrain_lod)
        self.pixel_masks = bool(pixel_masks)
        self.horizon_fill = True  # the background below the horizon (clipgi.render.shading.background_radiance)
        self._indirect: dict = {}  # the draw sets' indirect command buffers
        self.last_drawset = None
        self.last_gbuffer: GBuffer | None = None

    # -- scene resources ------------------------------------------------------------------------------
    def _gpu_scene(self, scene: Scene) -> GpuScene:
        g = synced_resources(self._scenes, scene, lambda sc: GpuScene(self.ctx, sc))
        g.refresh_materials()
        return g

    @made_current
    def gpu_scene(self, scene: Scene) -> GpuScene:
        """The synced GPU copy of ``scene`` (for tests and tools)."""
        return self._gpu_scene(scene)

    # -- passes ---------------------------------------------------------------------------------------
    @staticmethod
    def _check(scene, camera):
        if not isinstance(scene, Scene):
            raise ValueError(f"scene must be a clipgi.Scene, got {type(scene).__name__}")  # noqa: TRY004
        if not isinstance(camera, Camera):
            raise ValueError(f"camera must be a clipgi.Camera, got {type(camera).__name__}")  # noqa: TRY004

    @staticmethod
    def _depth_range_camera(camera: Camera, bounds) -> Camera:
        """The camera with its far plane pulled in to where the scene ends (never beyond camera.far)."""
        lo, hi = bounds
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        far = float(((corners - camera.position) @ camera.forward).max()) * NEAR_FAR_MARGIN
        far = min(camera.far, max(far, 4 * camera.near))
        return Camera(camera.position, camera.target, camera.up, camera.fov_deg, camera.width, camera.height,
                      camera.near, far)

    def _drawset(self, batches, camera, terrain_lod: bool | None = None):
        """This frame's culling and terrain LOD choices (clipgi.render.culling); None: draw everything whole."""
        from .culling import DrawSet, instance_levels, lod_levels

        levels = {}
        for b in batches:  # instance sets are always drawn by chunk (never all their copies), streamed here
            if b.chunks is not None:
                lv = levels[b.key] = instance_levels(b.chunks, camera.position)
                b.chunks.ensure(np.flatnonzero(lv >= 0))
        lod = self.terrain_lod if terrain_lod is None else bool(terrain_lod)
        if not (self.cull or lod or levels):
            return None
        if lod:
            for b in batches:
                if b.lods is not None:
                    levels[b.key] = lod_levels(b.lods, b.source.cell_size, camera.position)
        return DrawSet(cull=self.cull, levels=levels, buffers=self._indirect)

    def _draw_gbuffer_and_light(self, scene: Scene, camera: Camera, read: bool, rebase: bool = False,
                                terrain_lod: bool | None = None):
        """Shadows, g-buffer and direct light on the GPU; (direct, visibility) read back when ``read``. rebase:
        draw relative to render_origin(camera.position) (REBASE_DISTANCE) -- the read-back paths; the GPU
        composition's shaders (render_frame, render_gbuffer_gpu) take world positions."""
        self._gbuffer_generation += 1
        origin = render_origin(camera.position) if rebase else None
        g = self._gpu_scene(scene)
        g.set_origin(origin)
        batches = list(g.batches.values())
        bounds = scene.bounds
        raster_cam = self._depth_range_camera(camera, bounds)
        sun = scene.sun
        drawset = self._drawset(batches, camera, terrain_lod)
        cascades = []
        if sun is not None and batches:
            cascades = self._shadow.draw(batches, camera, bounds, sun.direction, key=(id(scene), scene.revision),
                                         drawset=drawset, origin=origin)
        self._gbuffer.draw(batches, camera, raster_cam.clip_from_world, drawset=drawset, origin=origin,
                           surface=scene.surface_params)
        self.last_drawset = drawset
        return self._lighting.draw(self._gbuffer, self._shadow, cascades, sun, list(scene.point_lights.values()),
                                   list(scene.spot_lights.values()), read=read, masked=self.pixel_masks)

    @made_current
    def render_gbuffer(self, scene: Scene, camera: Camera, terrain_lod: bool | None = None) -> GBuffer:
        """Rasterize ``scene`` seen by ``camera`` into a :class:`clipgi.GBuffer`, lighting fields included (far
        from the world origin its positions are relative to ``gbuffer.origin``: REBASE_DISTANCE). ``terrain_lod``
        False: heightmaps at full detail whatever the renderer's setting (None: its setting), for positions that
        must lie on the real surface (a distant chunk's coarser stride is up to its skirt depth off it)."""
        self._check(scene, camera)
        direct, vis = self._draw_gbuffer_and_light(scene, camera, read=True, rebase=True, terrain_lod=terrain_lod)
        gb = self._gbuffer.read(camera)
        gb.direct_irradiance = direct
        gb.sun_visibility = vis
        self.last_gbuffer = gb
        return gb

    @made_current
    def render_gbuffer_gpu(self, scene: Scene, camera: Camera):
        """The g-buffer and direct light drawn and left on the GPU: a clipgi.render.gbuffer_gather.GpuGBuffer
        with the view depth read back and ``gather(pick)`` for the rows of chosen pixels (the GI's feedback)."""
        from .gbuffer_gather import GatherPrograms, GpuGBuffer

        self._check(scene, camera)
        self._draw_gbuffer_and_light(scene, camera, read=False)
        if self._gather is None:
            self._gather = GatherPrograms(self.ctx)
        return GpuGBuffer(self._gather, self._gbuffer, self._lighting, camera, self._gbuffer_generation, self)

    @made_current
    def current_gbuffer_gpu(self, camera: Camera, stride: int = 1):
        """The g-buffer the last render_frame / render_gbuffer_gpu drew, as a GpuGBuffer, drawn nothing again: hand
        a shown frame's g-buffer to ``gi.update`` (the viewer). ``camera``: the one it was drawn with. stride: every
        stride-th pixel only (the GI at its own g-buffer size; the GpuGBuffer's camera is then that size)."""
        from .gbuffer_gather import GatherPrograms, GpuGBuffer

        if self._gbuffer.size != (camera.width, camera.height):
            raise ValueError(f"current_gbuffer_gpu: the last g-buffer is {self._gbuffer.size}, the camera "
                             f"{(camera.width, camera.height)}")
        if self._gather is None:
            self._gather = GatherPrograms(self.ctx)
        s = max(1, int(stride))
        small = camera if s == 1 else camera.with_size(camera.width // s, camera.height // s)
        return GpuGBuffer(self._gather, self._gbuffer, self._lighting, small, self._gbuffer_generation, self, s)

    @made_current
    def render(self, scene: Scene, camera: Camera, indirect=None, return_gbuffer: bool = False):
        """Linear radiance (H, W, 3) float32 of ``scene`` from ``camera``.

        indirect: None (ambient fallback pi * sky.mean_radiance), an (H, W, 3) irradiance array, or a
        callable(points (N, 3), normals (N, 3)) -> (N, 3) irradiance evaluated on the surface pixels.
        return_gbuffer: also return the g-buffer, as (image, gbuffer).
        """
        gb = self.render_gbuffer(scene, camera)
        e = None
        if callable(indirect):
            mask = gb.mask
            e = np.zeros(gb.shape + (3,), np.float32)
            if np.any(mask):
                pts = gb.position[mask] if gb.origin is None else gb.world_position()[mask]
                vals = np.asarray(indirect(pts, gb.normal[mask]), np.float32)
                if vals.shape != (int(mask.sum()), 3):
                    raise ValueError(f"indirect callable must return ({int(mask.sum())}, 3) irradiance for "
                                     f"the surface points it was given, got {vals.shape}")
                e[mask] = vals
        elif indirect is not None:
            e = np.asarray(indirect, np.float32)
            if e.shape != gb.shape + (3,):
                raise ValueError(f"indirect must be {gb.shape + (3,)} irradiance, a callable or None; got {e.shape}")
        image = shade(gb, e, scene.sky, self.horizon_fill)
        return (image, gb) if return_gbuffer else image

    @made_current
    def render_frame(self, scene: Scene, camera: Camera, gi=None, extra=None, half_res: bool = False) -> np.ndarray:
        """Linear radiance (H, W, 3) float32 composed on the GPU (clipgi.render.compose): the same picture as
        ``render`` with ``indirect`` the irradiance sampler, but only the image is read back.

        gi: a synced clipgi.render.irradiance_textures.IrradianceTextures (None: the ambient fallback);
        extra: None, or a callable(points (N, 3), normals (N, 3)) -> (N, 3) irradiance added on surface pixels
        for what the shader cannot compute (area lights): it reads the g-buffer back, as ``render`` does.
        half_res: the irradiance sampled at half resolution and upsampled depth / normal aware
        (clipgi.render.compose; GIConfig.half_res_lighting).
        """
        self._check(scene, camera)
        self._draw_gbuffer_and_light(scene, camera, read=False)
        e = None
        if extra is not None:
            gb = self._gbuffer.read(camera)
            mask = gb.mask
            e = np.zeros(gb.shape + (3,), np.float32)
            if np.any(mask):
                e[mask] = np.asarray(extra(gb.position[mask], gb.normal[mask]), np.float32)
        if self._compose is None:
            self._compose = ComposePass(self.ctx)
        return self._compose.draw(self._gbuffer, self._lighting, scene.sky, gi=gi, extra=e, camera=camera,
                                  half_res=half_res, masked=self.pixel_masks, horizon_fill=self.horizon_fill)

    # -- lifetime -------------------------------------------------------------------------------------
    def release(self) -> None:
        self._release_resources()
        if self._own_context and self.ctx is not None:
            self.ctx.release()
        self.ctx = None

    @made_current
    def _release_resources(self) -> None:
        for g in self._scenes.values():
            g.release()
        self._scenes.clear()
        for p in (self._shadow, self._gbuffer, self._lighting, self._compose, self._gather):
            if p is not None:
                p.release()
        for b in self._indirect.values():
            b.release()
        self._indirect.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()
