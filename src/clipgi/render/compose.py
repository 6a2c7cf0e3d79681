"""The GPU composition pass: clipgi.render.shading.shade as a full-screen fragment shader.

    L = albedo / pi * (E_direct + E_indirect [+ E_extra]) + L_emitted      on surface pixels
    L = sky radiance                                                       on background pixels

E_direct is the lighting pass's target (left on the GPU), E_indirect the GLSL irradiance sampler over
clipgi.render.irradiance_textures (or, without GI, the ambient fallback pi * mean sky radiance), E_extra an
optional per-pixel texture for what the shader cannot compute (area lights' direct light, from the CPU).
The image goes to an RGBA16F target and only it is read back: 8 bytes a pixel instead of the ~80 the float
g-buffers and the direct light take.
"""

from __future__ import annotations

import math

import moderngl
import numpy as np

from ..scene.lights import UniformSky
from .lighting import FULLSCREEN_VERTEX_SHADER
from .shading import ambient_irradiance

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
    if (texelFetch(g_id, px, 0).r == 0) {
        o_color = vec4(has_background ? texelFetch(g_background, px, 0).rgb : sky_radiance, 1.0);
        return;
    }
    vec3 p = texelFetch(g_position, px, 0).xyz;
    vec3 n = texelFetch(g_normal, px, 0).xyz;
    vec3 e = texelFetch(g_direct, px, 0).rgb;
#ifdef WITH_GI
    e += gi_irradiance(p, n);
#else
    e += ambient;
#endif
    if (has_extra) e += texelFetch(g_extra, px, 0).rgb;
    o_color = vec4(texelFetch(g_albedo, px, 0).rgb * (1.0 / PI) * e + texelFetch(g_emission, px, 0).rgb, 1.0);
}
"""


class ComposePass:
    """ComposePass(ctx): programs per sampler source (one with GI, one with the ambient fallback)."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self._programs: dict = {}
        self._vaos: dict = {}
        self.size = None
        self.target = self.fbo = None
        self._aux: dict = {}  # name -> (texture, size)

    def _program(self, glsl: str | None):
        if glsl not in self._programs:
            head = f"#define PI {math.pi:.9f}\n" + ("#define WITH_GI\n" + glsl if glsl is not None else "")
            src = COMPOSE_FRAGMENT_SHADER.replace("{sampler}", head)
            prog = self.ctx.program(vertex_shader=FULLSCREEN_VERTEX_SHADER.replace("#version 330", "#version 450"),
                                    fragment_shader=src)
            self._programs[glsl] = prog
            self._vaos[glsl] = self.ctx.vertex_array(prog, [])
        return self._programs[glsl], self._vaos[glsl]

    def _ensure_target(self, size):
        if self.size == size:
            return
        if self.fbo is not None:
            self.fbo.release()
            self.target.release()
        self.target = self.ctx.texture(size, 4, dtype="f2")
        self.fbo = self.ctx.framebuffer([self.target])
        self.size = size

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

    def draw(self, gbuffer_pass, lighting_pass, sky, gi=None, extra: np.ndarray | None = None, camera=None,
             read: bool = True):
        """Compose into the RGBA16F target; returns the (H, W, 3) float32 image (row 0 top) when ``read``.
        gi: a synced IrradianceTextures (None: ambient fallback); extra: (H, W, 3) more irradiance; camera: for
        the background of a non-uniform sky."""
        size = gbuffer_pass.size
        self._ensure_target(size)
        prog, vao = self._program(None if gi is None else gi.glsl)
        ctx = self.ctx
        self.fbo.use()
        ctx.viewport = (0, 0) + size
        ctx.disable(moderngl.DEPTH_TEST)
        units = {"g_position": 0, "g_normal": 1, "g_albedo": 2, "g_emission": 3, "g_id": 4}
        units["g_direct"] = 5
        for name, unit in units.items():
            (lighting_pass.target if unit == 5 else gbuffer_pass.targets[unit]).use(unit)
            if name in prog:  # the fallback leaves position and normal unread
                prog[name].value = unit
        has_extra = extra is not None
        if has_extra:
            self._aux_texture("extra", extra).use(6)
        uniform = sky is None or isinstance(sky, UniformSky)
        if not uniform:
            if camera is None:
                raise ValueError("compose: a camera is needed to look up a non-uniform sky in the background")
            bg = np.asarray(sky.radiance_in(camera.pixel_directions().reshape(-1, 3)), np.float32)
            self._aux_texture("background", bg.reshape(size[1], size[0], 3)).use(7)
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
        vao.render(moderngl.TRIANGLES, vertices=3)
        if not read:
            return None
        w, h = size
        out = np.frombuffer(self.fbo.read(components=4, dtype="f2"), np.float16).reshape(h, w, 4)[::-1]
        return np.ascontiguousarray(out[..., :3], np.float32)

    def release(self):
        for r in list(self._vaos.values()) + list(self._programs.values()) + [t for t, _ in self._aux.values()]:
            r.release()
        if self.fbo is not None:
            self.fbo.release()
            self.target.release()

