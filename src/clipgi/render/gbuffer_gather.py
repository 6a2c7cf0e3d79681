"""A g-buffer left on the GPU, of which only what the GI update reads comes back (config.frame_pipeline "gpu").

The update needs the view depth of every pixel (probe selection: occlusion against a max-depth pyramid) and,
for the g-buffer feedback, position / normal / albedo / emission / direct light of a few thousand random
pixels (config.feedback_pixels). :class:`GpuGBuffer` reads the depth back (4 bytes a pixel, inf on the
background, from which the mask follows) and gathers the picked pixels with a compute shader (80 bytes a
sample), instead of the ~84 bytes a pixel of the whole float g-buffer and direct light. The gathered rows are
the very texels a full read would give, so the GI evolves exactly as with ``Renderer.render_gbuffer``.
"""

from __future__ import annotations

import numpy as np

from .context import made_current

DEPTH_SHADER = """
#version 450
layout(local_size_x = 64) in;
uniform sampler2D g_position;
uniform isampler2D g_id;
uniform ivec2 size;      // the depth read back: every stride-th pixel of the targets
uniform ivec2 full_size;  // the targets
uniform int stride;
layout(std430, binding = 0) writeonly buffer Depth { float depth[]; };  // row 0 = top of the image
void main() {
    int i = int(gl_GlobalInvocationID.x);
    if (i >= size.x * size.y) return;
    ivec2 px = ivec2((i % size.x) * stride, full_size.y - 1 - (i / size.x) * stride);
    depth[i] = texelFetch(g_id, px, 0).r == 0 ? uintBitsToFloat(0x7f800000u) : texelFetch(g_position, px, 0).w;
}
"""

GATHER_SHADER = """
#version 450
layout(local_size_x = 64) in;
uniform sampler2D g_position;
uniform sampler2D g_normal;
uniform sampler2D g_albedo;
uniform sampler2D g_emission;
uniform sampler2D g_direct;
uniform ivec2 size;
uniform ivec2 full_size;
uniform int stride;
uniform int count;
layout(std430, binding = 0) readonly buffer Pick { int pick[]; };  // flat pixel index, row 0 = top
layout(std430, binding = 1) writeonly buffer Rows { vec4 rows[]; };  // 5 per sample
void main() {
    int k = int(gl_GlobalInvocationID.x);
    if (k >= count) return;
    int i = pick[k];
    ivec2 px = ivec2((i % size.x) * stride, full_size.y - 1 - (i / size.x) * stride);
    rows[5 * k + 0] = texelFetch(g_position, px, 0);
    rows[5 * k + 1] = texelFetch(g_normal, px, 0);
    rows[5 * k + 2] = texelFetch(g_albedo, px, 0);
    rows[5 * k + 3] = texelFetch(g_emission, px, 0);
    rows[5 * k + 4] = texelFetch(g_direct, px, 0);
}
"""


class GatherPrograms:
    def __init__(self, ctx):
        self.ctx = ctx
        self.depth = ctx.compute_shader(DEPTH_SHADER)
        self.gather = ctx.compute_shader(GATHER_SHADER)

    def release(self):
        self.depth.release()
        self.gather.release()


class _DepthView:
    """What the GI reads of a g-buffer it did not read back whole: the view depth (inf = sky) and its mask."""

    depth: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.depth.shape

    @property
    def mask(self) -> np.ndarray:
        return np.isfinite(self.depth)


class GpuGBuffer(_DepthView):
    """What ``Renderer.render_gbuffer_gpu`` returns: ``depth`` (H, W) float32 (inf = background), ``mask``,
    ``shape``, ``camera``, and ``gather(pick)`` -> dict of (N, 3) float32 rows (position, normal, albedo,
    emission, direct) for flat pixel indices (row 0 = top). Valid until the renderer draws its next g-buffer.
    stride: only every stride-th pixel of the targets along each axis (the top-left one of each block): a shown
    frame handed to the GI at the GI's own g-buffer size (``camera`` is then the small one)."""

    direct_irradiance = "gpu"  # computed: GI._feedback gathers it with the rest

    def __init__(self, programs: GatherPrograms, gbuffer_pass, lighting_pass, camera, generation: int, renderer,
                 stride: int = 1):
        self._programs, self._gb, self._light = programs, gbuffer_pass, lighting_pass
        self.ctx = programs.ctx  # made current while gathering (clipgi.render.context.made_current)
        self.camera = camera
        self._generation, self._renderer = generation, renderer
        self.stride = int(stride)
        self._full = gbuffer_pass.size
        w, h = self._full[0] // self.stride, self._full[1] // self.stride
        ctx = programs.ctx
        prog = programs.depth
        gbuffer_pass.targets[0].use(0)
        gbuffer_pass.targets[4].use(1)
        prog["g_position"].value, prog["g_id"].value = 0, 1
        prog["size"].value = (w, h)
        prog["full_size"].value = self._full
        prog["stride"].value = self.stride
        buf = ctx.buffer(reserve=w * h * 4)
        buf.bind_to_storage_buffer(0)
        prog.run((w * h + 63) // 64)
        ctx.memory_barrier()
        self.depth = np.frombuffer(buf.read(), np.float32).reshape(h, w).copy()
        buf.release()

    @made_current
    def gather(self, pick) -> dict:
        if self._renderer._gbuffer_generation != self._generation:
            raise RuntimeError("GpuGBuffer.gather: the renderer has drawn another g-buffer since")
        idx = np.ascontiguousarray(pick, np.int32).reshape(-1)
        out = {k: np.zeros((len(idx), 3), np.float32) for k in ("position", "normal", "albedo", "emission", "direct")}
        if not len(idx):
            return out
        ctx, prog = self._programs.ctx, self._programs.gather
        for unit, tex in enumerate(self._gb.targets[:4] + [self._light.target]):
            tex.use(unit)
        for unit, name in enumerate(("g_position", "g_normal", "g_albedo", "g_emission", "g_direct")):
            prog[name].value = unit
        w, h = self._full
        prog["size"].value = (w // self.stride, h // self.stride)
        prog["full_size"].value = (w, h)
        prog["stride"].value = self.stride
        prog["count"].value = len(idx)
        src = ctx.buffer(idx.tobytes())
        dst = ctx.buffer(reserve=len(idx) * 80)
        src.bind_to_storage_buffer(0)
        dst.bind_to_storage_buffer(1)
        prog.run((len(idx) + 63) // 64)
        ctx.memory_barrier()
        rows = np.frombuffer(dst.read(), np.float32).reshape(len(idx), 5, 4)
        src.release()
        dst.release()
        for j, k in enumerate(("position", "normal", "albedo", "emission", "direct")):
            out[k] = np.ascontiguousarray(rows[:, j, :3])
        return out

    def gathered(self, count: int, rng) -> GatheredGBuffer:
        """Pick ``count`` random surface pixels now (as GI._feedback would, with ``rng``), gather their rows and
        return them with the depth: a g-buffer that no longer needs the GL context (GI's async worker)."""
        idx = np.flatnonzero(self.mask.reshape(-1))
        n = min(int(count), len(idx))
        pick = np.sort(idx[rng.integers(0, len(idx), n)]) if n else np.zeros(0, np.int64)
        return GatheredGBuffer(self.depth, self.camera, pick, self.gather(pick))


class GatheredGBuffer(_DepthView):
    """Depth plus the rows of pixels picked in advance (``prepicked``): GI._feedback takes those instead of
    drawing its own (the async update, whose worker thread cannot read the GL context)."""

    direct_irradiance = "gpu"

    def __init__(self, depth, camera, pick, rows):
        self.depth, self.camera, self.prepicked, self._rows = depth, camera, pick, rows

    def gather(self, pick) -> dict:
        if not np.array_equal(pick, self.prepicked):
            raise ValueError("GatheredGBuffer.gather: only the pixels picked in advance are here")
        return self._rows
