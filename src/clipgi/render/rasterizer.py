"""The g-buffer pass: rasterize every placed mesh and heightmap into float32 targets.

Targets (RGBA32F unless noted), one sample per pixel centre:
  0  world position xyz, view-axis depth  t = dot(p - camera.position, camera.forward)
  1  shading normal xyz (unit, toward the viewer on double-sided surfaces), roughness
  2  diffuse albedo = base_color * texture.rgb * (1 - metalness), metalness
  3  emitted radiance rgb
  4  R32I object id + 1 (0 = background: integer targets clear to 0 bits)

The albedo is weathered by the scene's surface rule (clipgi.scene.surface: autumn on foliage materials, wetness,
snow where the normal -- turned toward the viewer -- is flat enough), the GLSL twin of weathered_albedo.

Meshes without normals get their face normal from screen-space derivatives of the position,
n = normalize(cross(dFdx p, dFdy p)), turned toward the viewer. Alpha cutout (material.alpha_cutoff)
discards fragments with texture.a * opacity below the cutoff. Single-sided materials discard back
faces in the shader (not GL culling) so mirrored instance transforms stay right.
"""

from __future__ import annotations

import moderngl
import numpy as np

from ..gbuffer import GBuffer
from ..scene.surface import (
    NO_SURFACE,
    P_AUTUMN,
    P_AUTUMN_ALBEDO,
    P_SNOW,
    P_SNOW_ALBEDO,
    P_SNOW_COS,
    P_WETNESS,
    WATER_INTERNAL_REFLECTANCE,
    WET_GAIN,
)
from .gpu_scene import Batch

NO_CUTOFF = -1.0

VERTEX_SHADER = """
#version 330
uniform mat4 clip_from_world;
in vec3 in_position;
in vec3 in_normal;
in vec2 in_uv;
in mat4 in_world_from_object;
in mat3 in_normal_matrix;
in float in_det;
in int in_id;
out vec3 v_world;
out vec3 v_normal;
out vec2 v_uv;
flat out int v_id;
flat out float v_det;
void main() {
    vec4 w = in_world_from_object * vec4(in_position, 1.0);
    v_world = w.xyz;
    v_normal = in_normal_matrix * in_normal;
    v_uv = in_uv;
    v_id = in_id;
    v_det = in_det;
    gl_Position = clip_from_world * w;
}
"""

# Alpha test shared by the g-buffer and the shadow pass.
ALPHA_GLSL = """
uniform sampler2D base_texture;
uniform bool has_texture;
uniform float opacity;
uniform float alpha_cutoff;  // < 0: no cutout
vec4 base_texel() { return has_texture ? texture(base_texture, v_uv) : vec4(1.0); }
bool cut_out(vec4 texel) { return alpha_cutoff >= 0.0 && texel.a * opacity < alpha_cutoff; }
"""

GBUFFER_FRAGMENT_SHADER_TEMPLATE = """
#version 330
in vec3 v_world;
in vec3 v_normal;
in vec2 v_uv;
flat in int v_id;
flat in float v_det;
""" + ALPHA_GLSL + """
uniform vec3 camera_position;
uniform vec3 camera_forward;
uniform vec3 base_color;
uniform vec3 emission;
uniform float roughness;
uniform float metalness;
uniform bool has_normals;
uniform bool double_sided;
uniform bool foliage;
uniform float wetness;      // the weathered-surface rule (clipgi.scene.surface); all 0: none
uniform float snow;
uniform float snow_cos;
uniform vec3 snow_albedo;
uniform float autumn;
uniform vec3 autumn_albedo;
const float WET_GAIN = @WET_GAIN@;
const float WET_INTERNAL = @WET_INTERNAL@;
vec3 weathered(vec3 a, float ny) {
    if (foliage) a += autumn * (autumn_albedo - a);
    vec3 c = clamp(a, 0.0, 1.0);
    a += wetness * (WET_GAIN * c / (1.0 - WET_INTERNAL * c) - a);
    if (ny > snow_cos) a += snow * (snow_albedo - a);
    return a;
}
layout(location = 0) out vec4 o_position;
layout(location = 1) out vec4 o_normal;
layout(location = 2) out vec4 o_albedo;
#ifdef NO_EMISSION
layout(location = 3) out int o_id;  // the framebuffer without the emission target (GBufferPass.fbo_no_emission)
#else
layout(location = 3) out vec4 o_emission;
layout(location = 4) out int o_id;
#endif
void main() {
    vec4 texel = base_texel();
    bool front = gl_FrontFacing == (v_det > 0.0);  // a mirroring transform flips the screen winding
#ifndef NO_DISCARD
    if (cut_out(texel)) discard;
    if (!double_sided && !front) discard;
#endif
    vec3 to_eye = camera_position - v_world;
    vec3 face_n = cross(dFdx(v_world), dFdy(v_world));
    face_n = dot(face_n, face_n) > 0.0 ? normalize(face_n) : normalize(to_eye);
    if (dot(face_n, to_eye) < 0.0) face_n = -face_n;
    vec3 n = face_n;
    if (has_normals && dot(v_normal, v_normal) > 1e-20) {
        n = normalize(v_normal);
        if (!front) n = -n;
    }
    o_position = vec4(v_world, dot(v_world - camera_position, camera_forward));
    o_normal = vec4(n, roughness);
#ifdef NO_WEATHER
    o_albedo = vec4(base_color * texel.rgb * (1.0 - metalness), metalness);
#else
    o_albedo = vec4(weathered(base_color * texel.rgb * (1.0 - metalness), n.y), metalness);
#endif
#ifndef NO_EMISSION
    o_emission = vec4(emission, 1.0);
#endif
    o_id = v_id + 1;
}
"""


GBUFFER_FRAGMENT_SHADER = GBUFFER_FRAGMENT_SHADER_TEMPLATE.replace("@WET_GAIN@", repr(WET_GAIN)).replace(
    "@WET_INTERNAL@", repr(WATER_INTERNAL_REFLECTANCE))  # the constants of clipgi.scene.surface


def has_weather(params) -> bool:
    """Whether the weathered-surface rule ``params`` (scene.surface_params) changes any albedo: wetness, snow or
    autumn above 0 (else weathered(a) is a + 0 * (...) = a, and the g-buffer's NO_WEATHER variant is exact)."""
    return params is not None and any(float(params[i]) != 0.0 for i in (P_WETNESS, P_SNOW, P_AUTUMN))


def needs_discard(batch: Batch) -> bool:
    """Whether the batch's material can discard a fragment: an alpha cutout or single-sided back faces. The
    others draw with the NO_DISCARD variant, which llvmpipe depth-tests before shading (a shader that may
    discard is shaded first and depth-tested after: hidden fragments pay for the whole shader)."""
    m = batch.material
    return m.alpha_cutoff is not None or not m.double_sided


def emits(batch: Batch) -> bool:
    """Whether the batch's material emits light (a non-zero emission)."""
    return any(float(v) != 0.0 for v in batch.material.emission)


def set_surface_uniforms(prog: moderngl.Program, params) -> None:
    """The scene's weathered-surface rule (scene.surface_params, None: none) as the g-buffer's uniforms."""
    p = NO_SURFACE if params is None else params
    values = {"wetness": float(p[P_WETNESS]), "snow": float(p[P_SNOW]), "snow_cos": float(p[P_SNOW_COS]),
              "snow_albedo": tuple(float(x) for x in p[P_SNOW_ALBEDO:P_SNOW_ALBEDO + 3]),
              "autumn": float(p[P_AUTUMN]),
              "autumn_albedo": tuple(float(x) for x in p[P_AUTUMN_ALBEDO:P_AUTUMN_ALBEDO + 3])}
    for k, v in values.items():
        if k in prog:
            prog[k].value = v


def set_material_uniforms(prog: moderngl.Program, batch: Batch, texture_unit: int) -> None:
    """Upload the batch's material as uniforms (names missing from a program are skipped)."""
    m = batch.material
    values = {
        "base_color": tuple(m.base_color), "emission": tuple(m.emission), "roughness": m.roughness,
        "metalness": m.metalness, "opacity": m.opacity,
        "alpha_cutoff": NO_CUTOFF if m.alpha_cutoff is None else m.alpha_cutoff,
        "has_texture": batch.texture is not None, "has_normals": batch.has_normals,
        "double_sided": bool(m.double_sided), "base_texture": texture_unit, "foliage": bool(m.foliage),
    }
    for k, v in values.items():
        if k in prog:
            prog[k].value = v
    if batch.texture is not None:
        batch.texture.use(texture_unit)


def draw_batches(ctx: moderngl.Context, prog, batches, texture_unit: int = 0,
                 drawset=None, clip_from_world=None) -> None:
    """One instanced draw call per batch with its material uniforms. drawset (clipgi.render.culling.DrawSet) and
    the pass's clip_from_world: only the instances and terrain chunks in its frustum, terrain at its LOD levels
    (one multi-draw-indirect per batch); None: everything whole. prog: a program, or a callable batch -> program
    (the batches stay in their order: at equal depth the first drawn stays)."""
    indirect = drawset is not None and ctx.version_code >= 430
    program_of = prog if callable(prog) else (lambda _b: prog)
    for b in batches:
        prog = program_of(b)
        if b.instance_count == 0 or b.index_count == 0:
            continue
        if b.chunks is not None and not indirect:
            continue  # an instance set is drawn by chunk only (its records are streamed); GL < 4.3 leaves it out
        cmd = drawset.commands(b, clip_from_world) if indirect else None
        if cmd is not None and len(cmd) == 0:
            continue
        set_material_uniforms(prog, b, texture_unit)
        vao = b.vertex_array(ctx, prog)
        if cmd is None:
            vao.render(moderngl.TRIANGLES, vertices=b.index_count, first=b.first_index, instances=b.instance_count)
            if drawset is not None:
                drawset.triangles += b.index_count // 3 * b.instance_count
                drawset.draws += 1
            continue
        buf = drawset.indirect_buffer(ctx, cmd)
        vao.render_indirect(buf, moderngl.TRIANGLES, count=len(cmd))
        drawset.triangles += int((cmd[:, 0].astype(np.int64) * cmd[:, 1]).sum() // 3)
        drawset.draws += 1


def translation(offset) -> np.ndarray:
    """4x4 float64 translation by ``offset`` (3,) metres."""
    m = np.eye(4)
    m[:3, 3] = np.asarray(offset, np.float64).reshape(3)
    return m


def local_matrix(m: np.ndarray, origin) -> np.ndarray:
    """A pass's ``x_from_world`` matrix made to take positions relative to ``origin`` (the render origin,
    clipgi.render.gpu_scene): m @ translate(origin), in float64 before the shader's float32 (None: m)."""
    m = np.asarray(m, np.float64)
    return m if origin is None else m @ translation(origin)


def gl_matrix(m: np.ndarray) -> bytes:
    """A 4x4 matrix as GLSL (column-major) float32 bytes."""
    return np.ascontiguousarray(np.asarray(m, np.float64).T, np.float32).tobytes()


class GBufferPass:
    """Owns the g-buffer programs and the per-size framebuffer. lean (default True): each batch draws with the
    variant of the shader that leaves out what it cannot use -- the discards for materials that never discard
    (needs_discard), the weathered-surface rule where the scene has none (has_weather) and, where no batch drawn
    emits, the emission target (``fbo_no_emission``: four targets written instead of five; the emission target
    is cleared once and stays 0, what the full shader would write but for its alpha); the same fragments and
    values. False: the full shader for every batch, as before."""

    def __init__(self, ctx: moderngl.Context, lean: bool = True):
        self.ctx = ctx
        self.lean = bool(lean)
        self._programs: dict = {}  # (discard, weather, emission) -> program
        self.program = self.program_for(True, True)
        self.size = None
        self.fbo_no_emission = None
        self._emission_zero = False  # whether the emission target holds only the clear's 0s
        self.targets: list[moderngl.Texture] = []
        self.fbo = None
        self.origin = None  # the render origin of the last draw: positions are relative to it (None: world)

    def program_for(self, discard: bool, weather: bool, emission: bool = True) -> moderngl.Program:
        """The g-buffer program with (discard) or without (NO_DISCARD) the cutout / back-face discards, with
        (weather) or without (NO_WEATHER) the weathered-surface rule, and with (emission) or without (NO_EMISSION,
        for fbo_no_emission) the emission target."""
        key = (bool(discard), bool(weather), bool(emission))
        if key not in self._programs:
            head = "#version 330\n" + ("" if discard else "#define NO_DISCARD\n") \
                + ("" if weather else "#define NO_WEATHER\n") + ("" if emission else "#define NO_EMISSION\n")
            self._programs[key] = self.ctx.program(
                vertex_shader=VERTEX_SHADER, fragment_shader=GBUFFER_FRAGMENT_SHADER.replace("#version 330\n", head, 1))
        return self._programs[key]

    def _ensure_targets(self, size):
        if self.size == size:
            return
        self.release_targets()
        ctx = self.ctx
        self.targets = [ctx.texture(size, 4, dtype="f4") for _ in range(4)] + [ctx.texture(size, 1, dtype="i4")]
        for t in self.targets:
            t.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.depth = ctx.depth_texture(size)
        self.fbo = ctx.framebuffer(self.targets, self.depth)
        self.fbo_no_emission = ctx.framebuffer(self.targets[:3] + self.targets[4:], self.depth)
        self._emission_zero = False
        self.size = size

    def draw(self, batches, camera, clip_from_world: np.ndarray, drawset=None, origin=None, surface=None) -> None:
        """Rasterize into the g-buffer targets (left on the GPU for the lighting pass). origin: the render origin
        the instance records are relative to (clipgi.render.gpu_scene; None: world); positions come out relative
        to it. surface: the scene's weathered-surface rule (scene.surface_params; None: none)."""
        self.origin = None if origin is None else np.asarray(origin, np.float64).reshape(3).copy()
        size = (camera.width, camera.height)
        self._ensure_targets(size)
        ctx = self.ctx
        weather = not self.lean or has_weather(surface)
        emission = not self.lean or any(emits(b) for b in batches)
        fbo = self.fbo if emission or not self._emission_zero else self.fbo_no_emission
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)  # (the full one also zeroes the emission target)
        self._emission_zero = not emission
        if not emission:
            fbo = self.fbo_no_emission
        fbo.use()
        ctx.viewport = (0, 0) + size
        ctx.enable_only(moderngl.DEPTH_TEST)
        ctx.depth_func = "<"

        def program_of(b):
            return self.program_for(not self.lean or needs_discard(b), weather, emission)

        eye = camera.position if self.origin is None else camera.position - self.origin
        matrix = gl_matrix(local_matrix(clip_from_world, self.origin))
        for prog in {id(p): p for p in map(program_of, batches)}.values():
            prog["clip_from_world"].write(matrix)
            prog["camera_position"].value = tuple(eye)
            prog["camera_forward"].value = tuple(camera.forward)
            set_surface_uniforms(prog, surface)
        draw_batches(ctx, program_of, batches, drawset=drawset, clip_from_world=clip_from_world)

    def read(self, camera) -> GBuffer:
        """Read the targets back as a GBuffer (row 0 = top). Lighting fields are left None."""
        w, h = self.size

        def rd(i, comps, dtype, np_dtype):
            a = np.frombuffer(self.fbo.read(attachment=i, components=comps, dtype=dtype), np_dtype)
            return a.reshape(h, w, comps)[::-1]

        pos, nrm, alb, emi = (rd(i, 4, "f4", np.float32) for i in range(4))
        oid = rd(4, 1, "i4", np.int32)[..., 0] - 1
        bg = oid < 0
        depth = np.where(bg, np.inf, pos[..., 3]).astype(np.float32)
        return GBuffer(position=pos[..., :3], normal=nrm[..., :3], albedo=alb[..., :3], emission=emi[..., :3],
                       roughness=nrm[..., 3], metalness=alb[..., 3], object_id=oid, depth=depth, camera=camera,
                       origin=self.origin)

    def release_targets(self):
        for t in self.targets:
            t.release()
        if self.fbo is not None:
            self.fbo.release()
            self.fbo_no_emission.release()
            self.depth.release()
        self.targets, self.fbo, self.fbo_no_emission, self.size = [], None, None, None

    def release(self):
        self.release_targets()
        for p in self._programs.values():
            p.release()
