"""The GPU composition pass: clipgi.render.shading.shade as a full-screen fragment shader.

    L = albedo / pi * (E_direct + E_indirect [+ E_extra]) + L_emitted      on surface pixels
    L = sky radiance                                                       on background pixels

E_direct is the lighting pass's target (left on the GPU), E_indirect the GLSL irradiance sampler over
clipgi.render.irradiance_textures (or, without GI, the ambient fallback pi * mean sky radiance), E_extra an
optional per-pixel texture for what the shader cannot compute (area lights' direct light, from the CPU).
The image goes to an RGBA16F target and only it is read back (its RGB widened to float32 by GL: 12 bytes a
pixel) instead of the ~80 the float g-buffers and the direct light take.

Half-resolution lighting (``half_res=True``): the irradiance sampler runs once per 2x2 block, at the block's
even pixel (a half-size RGBA32F pass), and each full pixel blends the 1, 2 or 4 nearest block samples
bilinearly, keeping only those whose pixel lies on the same surface (view depth within HALF_DEPTH_TOLERANCE
of its own, normals within HALF_NORMAL_COS); a pixel none of them matches (silhouettes, creases) runs the
sampler itself. The even pixels read their own sample, so the error is the interpolation's on smooth surfaces.
"""

from __future__ import annotations

import math

import moderngl
import numpy as np

from ..scene.lights import UniformSky
from .context import (
    MASK_BACKGROUND,
    MASK_SHADE,
    draw_masked,
    ensure_color_target,
    masked_framebuffer,
    release_framebuffers,
)
from .lighting import FULLSCREEN_VERTEX_SHADER
from .shading import ambient_irradiance, background_radiance

HALF_DEPTH_TOLERANCE = 0.02  # relative view depth
HALF_NORMAL_COS = 0.95

HALF_RES_FRAGMENT_SHADER = """
#version 450
uniform sampler2D g_position;
uniform sampler2D g_normal;
uniform isampler2D g_id;
uniform ivec2 full_size;
layout(location = 0) out vec4 o_irradiance;  // rgb, a = the even pixel's view depth (> 0), 0 on the background
layout(location = 1) out vec4 o_normal;      // the even pixel's normal (the upsample reads these, not the targets)
{sampler}
void main() {
    ivec2 q = min(ivec2(gl_FragCoord.xy) * 2, full_size - 1);
    if (texelFetch(g_id, q, 0).r == 0) { o_irradiance = vec4(0.0); o_normal = vec4(0.0); return; }
    vec4 pd = texelFetch(g_position, q, 0);
    vec3 n = texelFetch(g_normal, q, 0).xyz;
    o_irradiance = vec4(gi_irradiance(pd.xyz, n), max(pd.w, 1e-30));
    o_normal = vec4(n, 0.0);
}
"""

UPSAMPLE_GLSL = """
uniform sampler2D g_half;
uniform sampler2D g_half_normal;
uniform ivec2 half_size;
vec3 indirect_upsampled(ivec2 px, vec3 p, vec3 n, float depth) {
    vec2 f = vec2(px) * 0.5;
    ivec2 i0 = ivec2(floor(f));
    vec2 fr = f - vec2(i0);
    vec3 acc = vec3(0.0);
    float wsum = 0.0;
    for (int k = 0; k < 4; ++k) {
        ivec2 d = ivec2(k & 1, k >> 1);
        float wb = (d.x == 1 ? fr.x : 1.0 - fr.x) * (d.y == 1 ? fr.y : 1.0 - fr.y);
        ivec2 i = i0 + d;
        if (wb <= 0.0 || any(greaterThanEqual(i, half_size))) continue;
        vec4 e = texelFetch(g_half, i, 0);
        if (e.a == 0.0) continue;
        if (abs(e.a - depth) > HALF_DEPTH_TOLERANCE * depth) continue;
        if (dot(texelFetch(g_half_normal, i, 0).xyz, n) < HALF_NORMAL_COS) continue;
        acc += wb * e.rgb;
        wsum += wb;
    }
#ifdef FALLBACK_PASS
    return wsum > 0.0 ? acc / wsum : vec3(-1.0);  // no block sample on this surface: FALLBACK_PASS samples it
#else
    return wsum > 0.0 ? acc / wsum : gi_irradiance(p, n);  // no block sample on this surface: its own
#endif
}
"""

COMPOSE_FRAGMENT_SHADER = """
#version 450
uniform sampler2D g_position;
uniform sampler2D g_normal;
uniform sampler2D g_albedo;
uniform sampler2D g_emission;
uniform isampler2D g_id;
uniform sampler2D g_direct;
uniform sampler2D g_extra;        // (has_extra) more irradiance per pixel, row 0 at the bottom like the targets
uniform sampler2D g_background;   // (has_background) sky radiance per pixel
uniform bool has_extra;
uniform bool has_background;
uniform vec3 sky_radiance;
uniform vec3 ambient;
layout(location = 0) out vec4 o_color;
{sampler}
void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
#ifndef SURFACES_ONLY
    if (texelFetch(g_id, px, 0).r == 0) {
        o_color = vec4(has_background ? texelFetch(g_background, px, 0).rgb : sky_radiance, 1.0);
        return;
    }
#endif
    vec4 pd = texelFetch(g_position, px, 0);
    vec3 p = pd.xyz;
    vec3 n = texelFetch(g_normal, px, 0).xyz;
    vec3 e = texelFetch(g_direct, px, 0).rgb;
#if defined(WITH_GI) && defined(HALF_RES) && defined(FALLBACK_PASS)
    vec3 up = indirect_upsampled(px, p, n, pd.w);
    if (up.r < 0.0) { o_color = vec4(0.0); return; }  // alpha 0: the fallback mask's "sample here"
    e += up;
#elif defined(WITH_GI) && defined(HALF_RES)
    e += indirect_upsampled(px, p, n, pd.w);
#elif defined(WITH_GI)
    e += gi_irradiance(p, n);
#else
    e += ambient;
#endif
    if (has_extra) e += texelFetch(g_extra, px, 0).rgb;
    o_color = vec4(texelFetch(g_albedo, px, 0).rgb * (1.0 / PI) * e + texelFetch(g_emission, px, 0).rgb, 1.0);
}
"""


BACKGROUND_FRAGMENT_SHADER = """
#version 450
uniform sampler2D g_background;   // (has_background) sky radiance per pixel
uniform bool has_background;
uniform vec3 sky_radiance;
layout(location = 0) out vec4 o_color;
void main() {
    o_color = vec4(has_background ? texelFetch(g_background, ivec2(gl_FragCoord.xy), 0).rgb : sky_radiance, 1.0);
}
"""

# the masks (gl_FragDepth 0 = shade, 1 = skip; clipgi.render.context.draw_masked): the half-res pass's surface
# blocks, and the full-res pixels the upsample found no block sample for (the compose target's alpha 0)
HALF_MASK_FRAGMENT_SHADER = """
#version 450
uniform isampler2D g_id;
uniform ivec2 full_size;
void main() {
    gl_FragDepth = texelFetch(g_id, min(ivec2(gl_FragCoord.xy) * 2, full_size - 1), 0).r == 0 ? 1.0 : 0.0;
}
"""

FALLBACK_MASK_FRAGMENT_SHADER = """
#version 450
uniform sampler2D g_color;
void main() { gl_FragDepth = texelFetch(g_color, ivec2(gl_FragCoord.xy), 0).a == 0.0 ? 0.0 : 1.0; }
"""

MASK_SHADERS = {"background": BACKGROUND_FRAGMENT_SHADER, "half_mask": HALF_MASK_FRAGMENT_SHADER,
                "fallback_mask": FALLBACK_MASK_FRAGMENT_SHADER}

# The upsample's left-over pixels as a list (ComposePass.fallback_compute): scattered along silhouettes, 2.8 % of
# the village's pixels touch 8 % of llvmpipe's 4x4 blocks, and a masked fragment pass pays the sampler for every
# pixel of a touched block; a compute shader over the packed list pays it once per pixel. The list buffer: the
# indirect dispatch's (groups x, 1, 1), the count, then the pixels (x | y << 16). A new group starts at every
# 64th entry, so groups x = ceil(count / FALLBACK_GROUP) without a second pass.
FALLBACK_GROUP = 64
FALLBACK_LIST_GLSL = """
layout(std430, binding = 0) buffer FallbackList { uint fb_groups[3]; uint fb_count; uint fb_pixel[]; };
"""

FALLBACK_COMPACT_SHADER = """
#version 450
layout(local_size_x = 8, local_size_y = 8) in;
""" + FALLBACK_LIST_GLSL + """
uniform sampler2D g_color;
uniform ivec2 size;
void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    if (p.x >= size.x || p.y >= size.y) return;
    if (texelFetch(g_color, p, 0).a == 0.0) {  // alpha 0: the composition found no block sample here
        uint i = atomicAdd(fb_count, 1u);
        fb_pixel[i] = uint(p.x) | (uint(p.y) << 16u);
        if (i % """ + str(FALLBACK_GROUP) + """u == 0u) atomicAdd(fb_groups[0], 1u);
    }
}
"""

FALLBACK_MAIN_GLSL = """
layout(local_size_x = """ + str(FALLBACK_GROUP) + """) in;
""" + FALLBACK_LIST_GLSL + """
layout(rgba16f, binding = 0) uniform writeonly image2D o_image;
void main() {
    uint k = gl_GlobalInvocationID.x;
    if (k >= fb_count) return;
    uint v = fb_pixel[k];
    ivec2 p = ivec2(int(v & 0xffffu), int(v >> 16u));
    g_frag_coord = vec2(p) + 0.5;  // the pixel centre, as gl_FragCoord
    compose_main();
    imageStore(o_image, p, o_color);
}
"""


def compute_compose_source(fragment_source: str) -> str:
    """The composition fragment shader ``fragment_source`` as a compute shader over the fallback list: its main
    becomes compose_main, gl_FragCoord a global set per listed pixel, o_color a global stored to the image."""
    src = fragment_source.replace("layout(location = 0) out vec4 o_color;", "vec4 o_color;\nvec2 g_frag_coord;")
    src = src.replace("gl_FragCoord.xy", "g_frag_coord").replace("void main() {", "void compose_main() {")
    if "gl_FragCoord" in src or "compose_main" not in src:
        raise RuntimeError("compute_compose_source: the composition shader no longer has the lines it rewrites")
    return src + FALLBACK_MAIN_GLSL


class ComposePass:
    """ComposePass(ctx): programs per sampler source (one with GI, one with the ambient fallback).

    Masked (``draw(..., masked=True)``, the default): each full-screen pass shades only the pixels it is for
    (clipgi.render.context.draw_masked): the background pass the sky, the composition the surfaces; at half
    resolution the sampler only the blocks whose even pixel is a surface (a half-size mask pass first), and the
    pixels the upsample finds no block sample for are sampled in a pass of their own (marked alpha 0 by the
    composition, turned into a mask). The picture is the unmasked one's; llvmpipe just stops running the
    sampler (and the upsample) where its result is thrown away."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self._programs: dict = {}
        self._vaos: dict = {}
        self.size = None
        self.target = self.fbo = None
        self._aux: dict = {}  # name -> (texture, size)
        self.half_size = None
        self.half_target = self.half_fbo = None
        self._masks: dict = {}  # name -> (depth texture, size): the mask passes' depth targets
        self._masked: dict = {}  # masked_framebuffer's cache
        self.fallback_compute = True  # the upsample's left-over pixels by a compute shader over their list
        self._compact = None  # FALLBACK_COMPACT_SHADER
        self._fallback_list = None  # its buffer

    def _program(self, glsl: str | None, kind: str = "compose", compute: bool = False):
        """kind: "compose", "compose_half" (upsampling the half-res pass), either + "_masked" (for surface pixels
        only; "compose_half_masked" leaves the upsample's fallback to a pass of its own), "half" (the half-res
        pass) or one of MASK_SHADERS. compute: the composition as a compute shader over the fallback list
        (compute_compose_source; vertex array None)."""
        key = (glsl, kind, compute)
        if key not in self._programs:
            head = f"#define PI {math.pi:.9f}\n#define HALF_DEPTH_TOLERANCE {HALF_DEPTH_TOLERANCE:.9f}\n" \
                   f"#define HALF_NORMAL_COS {HALF_NORMAL_COS:.9f}\n"
            if glsl is not None:
                head += "#define WITH_GI\n" + glsl
            if kind.endswith("_masked"):  # drawn on surface pixels only (the background pass does the sky)
                head += "#define SURFACES_ONLY\n"
            if kind == "compose_half_masked":
                head += "#define FALLBACK_PASS\n"
            if kind in ("compose_half", "compose_half_masked"):
                head += "#define HALF_RES\n" + UPSAMPLE_GLSL
            body = MASK_SHADERS.get(kind, HALF_RES_FRAGMENT_SHADER if kind == "half" else COMPOSE_FRAGMENT_SHADER)
            if kind == "half":
                body = body.replace("#version 450\n", "#version 450\n" + f"#define PI {math.pi:.9f}\n", 1)
                head = glsl
            fragment = body.replace("{sampler}", head)
            if compute:
                self._programs[key] = self.ctx.compute_shader(compute_compose_source(fragment))
                self._vaos[key] = None
                return self._programs[key], None
            prog = self.ctx.program(vertex_shader=FULLSCREEN_VERTEX_SHADER.replace("#version 330", "#version 450"),
                                    fragment_shader=fragment)
            self._programs[key] = prog
            self._vaos[key] = self.ctx.vertex_array(prog, [])
        return self._programs[key], self._vaos[key]

    def _mask_target(self, name: str, size):
        """The depth texture ``name`` of ``size`` (a mask pass writes it, a masked pass tests against it)."""
        tex, at = self._masks.get(name, (None, None))
        if at != size:
            if tex is not None:
                tex.release()
            tex = self.ctx.depth_texture(size)
            self._masks[name] = (tex, size)
        return tex

    def _mask_pass(self, kind: str, size, textures: dict, **uniforms):
        """Draw the mask ``kind`` (gl_FragDepth of every pixel, the depth test always passing) into its depth
        target of ``size``; textures: uniform name -> (texture, unit). Returns the depth texture."""
        depth = self._mask_target(kind, size)
        fbo = masked_framebuffer(self.ctx, self._masked, kind, [], depth)
        prog, vao = self._program(None, kind)
        for name, (tex, unit) in textures.items():
            tex.use(unit)
            prog[name].value = unit
        for name, value in uniforms.items():
            prog[name].value = value
        fbo.depth_mask = True
        fbo.use()
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.depth_func = "1"  # always
        vao.render(moderngl.TRIANGLES, vertices=3)
        self.ctx.disable(moderngl.DEPTH_TEST)
        fbo.depth_mask = False
        return depth

    def _half_pass(self, gbuffer_pass, gi, masked: bool = False):
        """The irradiance sampler at every 2x2 block's even pixel, into ``half_target`` (masked: only where that
        pixel is a surface; the others are cleared to 0, what the shader writes there)."""
        w, h = gbuffer_pass.size
        size = ((w + 1) // 2, (h + 1) // 2)
        if self.half_size != size:
            if self.half_fbo is not None:
                self.half_fbo.release()
                self.half_target.release()
                self.half_normal.release()
            self.half_target = self.ctx.texture(size, 4, dtype="f4")
            self.half_normal = self.ctx.texture(size, 4, dtype="f4")
            for t in (self.half_target, self.half_normal):
                t.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self.half_fbo = self.ctx.framebuffer([self.half_target, self.half_normal])
            self.half_size = size
        mask = None
        if masked:
            mask = self._mask_pass("half_mask", size, {"g_id": (gbuffer_pass.targets[4], 4)}, full_size=(w, h))
        prog, vao = self._program(gi.glsl, "half")
        self.half_fbo.use()
        self.ctx.viewport = (0, 0) + size
        for name, unit in (("g_position", 0), ("g_normal", 1), ("g_id", 4)):
            gbuffer_pass.targets[unit].use(unit)
            prog[name].value = unit
        prog["full_size"].value = (w, h)
        gi.bind(prog, 8)
        if masked:
            self.half_fbo.clear(0.0, 0.0, 0.0, 0.0)
            fbo = masked_framebuffer(self.ctx, self._masked, "half", [self.half_target, self.half_normal], mask)
            draw_masked(self.ctx, fbo, vao)
        else:
            vao.render(moderngl.TRIANGLES, vertices=3)
        return size

    def _ensure_target(self, size):
        ensure_color_target(self, size, "f2")

    def _aux_texture(self, name, image: np.ndarray):
        """Upload (H, W, 3) float32 (row 0 = top) as an RGB32F texture with GL's bottom-up rows."""
        h, w = image.shape[:2]
        tex, size = self._aux.get(name, (None, None))
        if size != (w, h):
            if tex is not None:
                tex.release()
            tex = self.ctx.texture((w, h), 3, dtype="f4")
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self._aux[name] = (tex, (w, h))
        tex.write(np.ascontiguousarray(image[::-1], np.float32))
        return tex

    def _set_compose_uniforms(self, prog, gbuffer_pass, lighting_pass, sky, gi, has_extra, uniform, half_size):
        units = {"g_position": 0, "g_normal": 1, "g_albedo": 2, "g_emission": 3, "g_id": 4}
        units["g_direct"] = 5
        for name, unit in units.items():
            (lighting_pass.target if unit == 5 else gbuffer_pass.targets[unit]).use(unit)
            if name in prog:  # the fallback leaves position and normal unread
                prog[name].value = unit
        for name, value in (("g_extra", 6), ("g_background", 7), ("has_extra", has_extra),
                            ("has_background", not uniform)):
            if name in prog:
                prog[name].value = value
        mean = np.zeros(3) if sky is None else np.asarray(sky.mean_radiance, np.float64)
        if "sky_radiance" in prog:
            prog["sky_radiance"].value = tuple(float(v) for v in mean)
        if "ambient" in prog:
            prog["ambient"].value = tuple(float(v) for v in ambient_irradiance(sky))
        if gi is not None:
            gi.bind(prog, 8)
        if half_size is not None:
            self.half_target.use(11)
            self.half_normal.use(12)
            prog["g_half"].value = 11
            prog["g_half_normal"].value = 12
            prog["half_size"].value = half_size

    def draw(self, gbuffer_pass, lighting_pass, sky, gi=None, extra: np.ndarray | None = None, camera=None,
             read: bool = True, half_res: bool = False, masked: bool = True, horizon_fill: bool = True):
        """Compose into the RGBA16F target; returns the (H, W, 3) float32 image (row 0 top) when ``read``.
        gi: a synced IrradianceTextures (None: ambient fallback); extra: (H, W, 3) more irradiance; camera: for
        the background of a non-uniform sky; half_res: the irradiance at half resolution, upsampled; masked:
        each pass only on its pixels (both: the class docstring); horizon_fill: the background below the horizon
        (clipgi.render.shading.background_radiance)."""
        size = gbuffer_pass.size
        half = half_res and gi is not None
        half_size = self._half_pass(gbuffer_pass, gi, masked) if half else None
        self._ensure_target(size)
        ctx = self.ctx
        ctx.disable(moderngl.DEPTH_TEST)
        has_extra = extra is not None
        if has_extra:
            self._aux_texture("extra", extra).use(6)
        uniform = sky is None or isinstance(sky, UniformSky)
        if not uniform:
            if camera is None:
                raise ValueError("compose: a camera is needed to look up a non-uniform sky in the background")
            bg = background_radiance(sky, camera.pixel_directions().reshape(-1, 3), horizon_fill)
            self._aux_texture("background", bg.reshape(size[1], size[0], 3)).use(7)
        glsl = None if gi is None else gi.glsl
        kind = ("compose_half" if half else "compose") + ("_masked" if masked else "")
        prog, vao = self._program(glsl, kind)
        self._set_compose_uniforms(prog, gbuffer_pass, lighting_pass, sky, gi, has_extra, uniform, half_size)
        if not masked:
            self.fbo.use()
            ctx.viewport = (0, 0) + size
            vao.render(moderngl.TRIANGLES, vertices=3)
        else:
            bprog, bvao = self._program(None, "background")
            self._set_compose_uniforms(bprog, gbuffer_pass, lighting_pass, sky, None, has_extra, uniform, None)
            fbo = masked_framebuffer(ctx, self._masked, "compose", [self.target], gbuffer_pass.depth)
            draw_masked(ctx, fbo, bvao, MASK_BACKGROUND)
            draw_masked(ctx, fbo, vao, MASK_SHADE)
            if half and self.fallback_compute:  # the pixels the upsample left (alpha 0), listed and composed
                self._fallback_by_list(size, gbuffer_pass, lighting_pass, sky, gi, has_extra, uniform, glsl)
            elif half:  # ... or by a masked fragment pass (4x4 blocks)
                mask = self._mask_pass("fallback_mask", size, {"g_color": (self.target, 13)})
                fprog, fvao = self._program(glsl, "compose_masked")
                self._set_compose_uniforms(fprog, gbuffer_pass, lighting_pass, sky, gi, has_extra, uniform, None)
                draw_masked(ctx, masked_framebuffer(ctx, self._masked, "fallback", [self.target], mask), fvao)
        if not read:
            return None
        w, h = size
        # RGB as float32 from GL (the half floats widened exactly, as NumPy would, at half its cost)
        out = np.frombuffer(self.fbo.read(components=3, dtype="f4"), np.float32).reshape(h, w, 3)[::-1]
        return np.ascontiguousarray(out)

    def _fallback_by_list(self, size, gbuffer_pass, lighting_pass, sky, gi, has_extra, uniform, glsl):
        """The composition of the pixels the upsample found no block sample for (alpha 0 in the target): listed
        by FALLBACK_COMPACT_SHADER, composed by the compute twin of the composition (an indirect dispatch of the
        list's groups), stored into the target."""
        ctx = self.ctx
        w, h = size
        need = 16 + 4 * w * h
        if self._fallback_list is None or self._fallback_list.size < need:
            if self._fallback_list is not None:
                self._fallback_list.release()
            self._fallback_list = ctx.buffer(reserve=need)
            self._compact = self._compact or ctx.compute_shader(FALLBACK_COMPACT_SHADER)
        buf = self._fallback_list
        buf.write(np.array([0, 1, 1, 0], np.uint32).tobytes())  # no groups, y = z = 1, count 0
        buf.bind_to_storage_buffer(0)
        self.target.use(13)
        self._compact["g_color"].value = 13
        self._compact["size"].value = (w, h)
        self._compact.run((w + 7) // 8, (h + 7) // 8)
        ctx.memory_barrier()
        prog, _ = self._program(glsl, "compose_masked", compute=True)
        self._set_compose_uniforms(prog, gbuffer_pass, lighting_pass, sky, gi, has_extra, uniform, None)
        self.target.bind_to_image(0, read=False, write=True)
        prog.run_indirect(buf)
        ctx.memory_barrier()

    def release(self):
        release_framebuffers(self._masked)
        for r in (self._compact, self._fallback_list):
            if r is not None:
                r.release()
        for r in [v for v in self._vaos.values() if v is not None] + list(self._programs.values()) \
                + [t for t, _ in self._aux.values()] + [t for t, _ in self._masks.values()]:
            r.release()
        for fbo, tex in ((self.fbo, self.target), (self.half_fbo, self.half_target)):
            if fbo is not None:
                fbo.release()
                tex.release()
        if self.half_fbo is not None:
            self.half_normal.release()
