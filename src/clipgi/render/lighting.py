"""The direct-light pass: a full-screen pass over the g-buffer computing, per pixel,

    E_direct = E_sun * max(0, n.l) * V_sun
             + sum_point I * max(0, n.l) / d^2                      (d <= range when a range is set)
             + sum_spot  I * falloff(cos to axis) * max(0, n.l) / d^2
    V_sun    = PCF lookup in the cascaded shadow atlas, in [0, 1]; 0 where n.l <= 0 or without a sun

(W/m^2, RGB). Point and spot lights are unshadowed (no cube shadow maps yet). d^2 is clamped to
max(radius^2, MIN_DISTANCE^2) so a light on the surface does not divide by zero.
The spot falloff is SpotLight.falloff: smoothstep in cos between cos(outer) and cos(inner).

Lights travel in a float texture, LIGHT_TEXELS texels per light (row k = light k):
  0: position xyz, range (< 0: none)   1: intensity rgb, kind (0 point, 1 spot)
  2: spot axis xyz, cos(inner)          3: cos(outer), radius, 0, 0

Clustered by the light grid (clipgi.trace.light_grid, the one the voxels and the feedback use): each pixel loops
over the unlimited lights and the lights binned into the grid cell holding its position, not over every light.
The grid travels in two integer textures, GRID_TEXTURE_WIDTH texels a row, texel i at (i % width, i / width):
  grid_cells (RG32I):  cell i -> (first entry in grid_list, count)
  grid_list (R32I):    the unlimited lights' indices first (``always_count`` of them), then the cells' lists
"""

from __future__ import annotations

import moderngl
import numpy as np

from ..trace.light_grid import cached_light_grid, punctual_arrays
from .context import draw_masked, ensure_color_target, masked_framebuffer, release_framebuffers
from .rasterizer import local_matrix
from .shadows import DEPTH_BIAS_TEXELS, MAX_CASCADES, NORMAL_OFFSET_TEXELS, PCF_RADIUS

LIGHT_TEXELS = 4
GRID_TEXTURE_WIDTH = 4096  # texels per row of the light grid's textures (llvmpipe allows 16,384)
MIN_DISTANCE = 1e-3  # metres

# One triangle covering the screen, on the far plane (window depth 1.0): drawn with the depth test against the
# g-buffer's depth (clipgi.render.context.draw_masked), ">" shades the surface pixels only, "<=" the sky's.
FULLSCREEN_VERTEX_SHADER = """
#version 330
out vec2 v_uv;
void main() {
    vec2 p = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2);
    v_uv = p;
    gl_Position = vec4(p * 2.0 - 1.0, 1.0, 1.0);
}
"""

LIGHTING_FRAGMENT_SHADER = """
#version 330
#define MAX_CASCADES {max_cascades}
#define PCF_RADIUS {pcf_radius}
in vec2 v_uv;
uniform sampler2D g_position;
uniform sampler2D g_normal;
uniform sampler2DShadow shadow_atlas;
uniform sampler2D light_data;
uniform isampler2D grid_cells;
uniform isampler2D grid_list;
uniform vec4 grid_origin_cell;  // the grid's lower corner relative to the render origin, cell edge (0: no grid)
uniform ivec3 grid_dims;
uniform int always_count;
uniform bool has_sun;
uniform vec3 sun_direction;
uniform vec3 sun_irradiance;
uniform int cascade_count;
uniform mat4 cascade_ndc_from_world[MAX_CASCADES];
uniform float cascade_texel[MAX_CASCADES];
uniform float cascade_depth_range[MAX_CASCADES];
uniform float shadow_size;
uniform bool pcf_early_out;
layout(location = 0) out vec4 o_direct;

float sun_visibility(vec3 p, vec3 n, float ndl) {
    float sin_theta = sqrt(max(0.0, 1.0 - ndl * ndl));
    for (int c = 0; c < cascade_count; ++c) {
        float texel = cascade_texel[c];
        vec3 q = p + n * ((float(PCF_RADIUS) + {normal_offset}) * texel * sin_theta);
        vec3 ndc = (cascade_ndc_from_world[c] * vec4(q, 1.0)).xyz;
        float inner = 1.0 - 2.0 * float(PCF_RADIUS + 1) / shadow_size;
        if (any(greaterThan(abs(ndc.xy), vec2(inner)))) continue;  // outside this cascade: try the next
        vec2 uv = ndc.xy * 0.5 + 0.5;
        float ref = ndc.z * 0.5 + 0.5 - {depth_bias} * texel / cascade_depth_range[c];
        const int side = 2 * PCF_RADIUS + 1;
        float a = 0.0;  // the kernel's four corners and centre: when they agree, the whole kernel (almost always) does
        if (pcf_early_out)
            for (int k = 0; k < 5; ++k) {
                vec2 o = k == 4 ? vec2(0.0) : vec2((k & 1) == 0 ? -PCF_RADIUS : PCF_RADIUS,
                                                   (k & 2) == 0 ? -PCF_RADIUS : PCF_RADIUS);
                vec2 t = uv + o / shadow_size;
                a += texture(shadow_atlas, vec3((float(c) + t.x) / float(cascade_count), t.y, ref));
            }
        bool agree = pcf_early_out && (a == 0.0 || a == 5.0);
        int taps = agree ? 0 : side * side;  // a run-time count: a real loop, which a SIMD group whose pixels all
        float sum = 0.0;                      // agreed skips (llvmpipe runs both sides of a branch otherwise)
        for (int k = 0; k < taps; ++k) {
            vec2 t = uv + vec2(k % side - PCF_RADIUS, k / side - PCF_RADIUS) / shadow_size;
            sum += texture(shadow_atlas, vec3((float(c) + t.x) / float(cascade_count), t.y, ref));
        }
        return agree ? a / 5.0 : sum / float(side * side);
    }
    return 1.0;  // outside every cascade = outside the scene box: nothing can occlude
}

void main() {
#ifdef SURFACES_ONLY
    ivec2 px = ivec2(gl_FragCoord.xy);
    vec3 n = texelFetch(g_normal, px, 0).xyz;
    vec3 p = texelFetch(g_position, px, 0).xyz;
#else
    vec3 n = texture(g_normal, v_uv).xyz;
    if (dot(n, n) < 0.25) { o_direct = vec4(0.0); return; }  // background
    vec3 p = texture(g_position, v_uv).xyz;
#endif
    vec3 e = vec3(0.0);
    float vis = 0.0;
    if (has_sun) {
        float ndl = dot(n, sun_direction);
        if (ndl > 0.0) {
            vis = sun_visibility(p, n, ndl);
            e += sun_irradiance * (ndl * vis);
        }
    }
#ifndef NO_PUNCTUAL
    int first = 0, count = 0;
    if (grid_origin_cell.w > 0.0) {
        ivec3 c = ivec3(floor((p - grid_origin_cell.xyz) / grid_origin_cell.w));
        if (all(greaterThanEqual(c, ivec3(0))) && all(lessThan(c, grid_dims))) {
            int i = (c.x * grid_dims.y + c.y) * grid_dims.z + c.z;
            ivec2 fc = texelFetch(grid_cells, ivec2(i % {grid_width}, i / {grid_width}), 0).xy;
            first = fc.x;
            count = fc.y;
        }
    }
    for (int q = 0; q < always_count + count; ++q) {
        int j = q < always_count ? q : first + q - always_count;
        int k = texelFetch(grid_list, ivec2(j % {grid_width}, j / {grid_width}), 0).x;
        vec4 t0 = texelFetch(light_data, ivec2(0, k), 0);
        vec4 t1 = texelFetch(light_data, ivec2(1, k), 0);
        vec3 to_light = t0.xyz - p;
        float d2 = dot(to_light, to_light);
        if (t0.w >= 0.0 && d2 > t0.w * t0.w) continue;  // beyond the range
        vec4 t3 = texelFetch(light_data, ivec2(3, k), 0);
        vec3 l = to_light * inversesqrt(max(d2, 1e-30));
        float ndl = dot(n, l);
        if (ndl <= 0.0) continue;
        float f = 1.0;
        if (t1.w > 0.5) {
            vec4 t2 = texelFetch(light_data, ivec2(2, k), 0);
            float t = clamp((dot(-l, t2.xyz) - t3.x) / max(t2.w - t3.x, 1e-6), 0.0, 1.0);
            f = t * t * (3.0 - 2.0 * t);
        }
        float r = max(t3.y, {min_distance});
        e += t1.rgb * (f * ndl / max(d2, r * r));
    }
#endif
    o_direct = vec4(e, vis);
}
"""
for _name, _value in {"max_cascades": MAX_CASCADES, "pcf_radius": PCF_RADIUS, "normal_offset": f"{NORMAL_OFFSET_TEXELS:.6f}",
                      "depth_bias": f"{DEPTH_BIAS_TEXELS:.6f}", "min_distance": f"{MIN_DISTANCE:.6f}",
                      "grid_width": GRID_TEXTURE_WIDTH}.items():
    LIGHTING_FRAGMENT_SHADER = LIGHTING_FRAGMENT_SHADER.replace("{" + _name + "}", str(_value))


def pack_grid(grid) -> tuple[np.ndarray, np.ndarray]:
    """The light grid's two textures (module docstring) as (cells (rows, GRID_TEXTURE_WIDTH, 2) int32,
    list (rows, GRID_TEXTURE_WIDTH) int32), each at least one row."""
    n_always = len(grid.always)
    cells = np.stack([grid.cell_start + n_always, grid.cell_count], axis=1).astype(np.int32)
    entries = np.concatenate([grid.always, grid.light_index]).astype(np.int32)

    def rows(a, comps):
        n = max(1, -(-len(a) // GRID_TEXTURE_WIDTH))
        out = np.zeros((n * GRID_TEXTURE_WIDTH,) + comps, np.int32)
        out[:len(a)] = a
        return out.reshape((n, GRID_TEXTURE_WIDTH) + comps)

    return rows(cells, (2,)), rows(entries, ())


def pack_lights(point_lights, spot_lights, origin=None, arrays=None) -> np.ndarray:
    """(N, LIGHT_TEXELS, 4) float32 rows as described in the module docstring; positions relative to ``origin``
    (the render origin, float64 before float32; None: world). ``arrays``: the lights' PunctualArrays, if made."""
    a = punctual_arrays(point_lights, spot_lights) if arrays is None else arrays
    n = len(a)
    if not n:
        return np.zeros((0, LIGHT_TEXELS, 4), np.float32)
    o = np.zeros(3) if origin is None else np.asarray(origin, np.float64)
    spot = a.cos_outer >= -1.0
    rows = np.zeros((n, LIGHT_TEXELS, 4), np.float64)
    rows[:, 0, :3] = a.position - o
    rows[:, 0, 3] = np.where(np.isfinite(a.range), a.range, -1.0)
    rows[:, 1, :3] = a.intensity
    rows[:, 1, 3] = spot
    rows[:, 2, :3] = a.spot_dir
    rows[:, 2, 3] = np.where(spot, a.cos_inner, 1.0)
    rows[:, 3, 0] = np.where(spot, a.cos_outer, 1.0)
    rows[:, 3, 1] = a.radius
    return rows.astype(np.float32)


class LightingPass:
    """pcf_early_out: the sun's PCF kernel takes 5 taps first (its corners and centre) and stops there when they
    agree, fully lit or fully shadowed (the full (2r+1)^2 taps only in penumbrae).

    draw(masked=True) (the renderer's pixel_masks) shades the surface pixels only, with a lean variant of the
    shader (``program_for``): no background test (SURFACES_ONLY: texelFetch of the pixel, not a filtered lookup)
    and, without point and spot lights, no light grid lookup and loop (NO_PUNCTUAL) -- llvmpipe runs a branch's
    body, and a loop's first iteration, for every pixel whatever the condition says, so code a frame never needs
    must not be in its shader. masked=False: the shader as it was, on every pixel."""

    def __init__(self, ctx: moderngl.Context, pcf_early_out: bool = True):
        self.ctx = ctx
        self.pcf_early_out = bool(pcf_early_out)
        self._programs: dict = {}  # (punctual, masked) -> (program, vertex array)
        self.program, self.vao = self.program_for(True, False)
        self.size = None
        self.target = self.fbo = None
        self.light_tex = None
        self.light_key = None
        self.grid = None  # the LightGrid in grid_tex
        self.grid_tex = (None, None)
        self._masked: dict = {}  # masked_framebuffer's cache

    def program_for(self, punctual: bool, masked: bool):
        """(program, vertex array) of the variant: punctual -- with the point / spot light loop; masked -- for
        surface pixels only (class docstring)."""
        key = (bool(punctual), bool(masked))
        if key not in self._programs:
            head = "#version 330\n" + ("" if punctual else "#define NO_PUNCTUAL\n") \
                + ("#define SURFACES_ONLY\n" if masked else "")
            prog = self.ctx.program(vertex_shader=FULLSCREEN_VERTEX_SHADER,
                                    fragment_shader=LIGHTING_FRAGMENT_SHADER.replace("#version 330\n", head, 1))
            self._programs[key] = (prog, self.ctx.vertex_array(prog, []))
        return self._programs[key]

    def _ensure_target(self, size):
        ensure_color_target(self, size, "f4")

    def _upload_lights(self, lights: np.ndarray):
        key = lights.tobytes()
        if key == self.light_key:
            return
        if self.light_tex is not None:
            self.light_tex.release()
        data = lights if len(lights) else np.zeros((1, LIGHT_TEXELS, 4), np.float32)
        self.light_tex = self.ctx.texture((LIGHT_TEXELS, len(data)), 4, np.ascontiguousarray(data).tobytes(), dtype="f4")
        self.light_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.light_key = key

    def _upload_grid(self, grid):
        if grid is self.grid:
            return
        for t in self.grid_tex:
            if t is not None:
                t.release()
        cells, entries = pack_grid(grid)
        tc = self.ctx.texture((GRID_TEXTURE_WIDTH, cells.shape[0]), 2, cells.tobytes(), dtype="i4")
        tl = self.ctx.texture((GRID_TEXTURE_WIDTH, entries.shape[0]), 1, entries.tobytes(), dtype="i4")
        for t in (tc, tl):
            t.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.grid, self.grid_tex = grid, (tc, tl)

    def draw(self, gbuffer_pass, shadow_pass, cascades, sun, point_lights, spot_lights, read: bool = True,
             grid=None, masked: bool = True):
        """Run the pass over the g-buffer targets; returns (direct (H,W,3), sun_visibility (H,W)), row 0 top.
        ``read=False``: leave the result in ``self.target`` (RGBA32F: direct rgb, visibility) and return None.
        ``grid``: the LightGrid over these lights (default: clipgi.trace.light_grid.cached_light_grid of them; the
        bench passes brute_force_grid for the unbinned cost). masked: shade only the surface pixels (the sky's
        stay the cleared 0; clipgi.render.context.draw_masked), else every pixel runs the shader."""
        size = gbuffer_pass.size
        self._ensure_target(size)
        origin = gbuffer_pass.origin  # the g-buffer's positions are relative to it (None: world)
        arrays = punctual_arrays(point_lights, spot_lights)
        lights = pack_lights(point_lights, spot_lights, origin, arrays)
        self._upload_lights(lights)
        if grid is None:
            grid = cached_light_grid(arrays.position, arrays.range)
        elif grid.light_count != len(arrays):
            raise ValueError(f"grid was built over {grid.light_count} lights, not these {len(arrays)}")
        self._upload_grid(grid)
        ctx = self.ctx
        prog, vao = self.program_for(len(arrays) > 0 or not masked, masked)
        self.fbo.use()
        ctx.viewport = (0, 0) + size
        ctx.disable(moderngl.DEPTH_TEST)
        gbuffer_pass.targets[0].use(0)
        gbuffer_pass.targets[1].use(1)
        shadow_pass.atlas.use(2)
        self.light_tex.use(3)
        self.grid_tex[0].use(4)
        self.grid_tex[1].use(5)
        o = np.zeros(3) if origin is None else np.asarray(origin, np.float64)
        for name, value in (("g_position", 0), ("g_normal", 1), ("shadow_atlas", 2), ("light_data", 3),
                            ("grid_cells", 4), ("grid_list", 5),
                            ("grid_origin_cell", (*(np.asarray(grid.origin, np.float64) - o), float(grid.cell))),
                            ("grid_dims", tuple(int(v) for v in grid.dims)), ("always_count", len(grid.always))):
            if name in prog:  # NO_PUNCTUAL has no light grid
                prog[name].value = value
        prog["has_sun"].value = sun is not None and len(cascades) > 0
        if sun is not None:
            prog["sun_direction"].value = tuple(sun.direction)
            prog["sun_irradiance"].value = tuple(sun.irradiance)
        n = len(cascades)
        prog["cascade_count"].value = n
        if n:
            mats = np.zeros((MAX_CASCADES, 4, 4), np.float32)
            texel = np.ones(MAX_CASCADES, np.float32)
            rng = np.ones(MAX_CASCADES, np.float32)
            for c, cas in enumerate(cascades):
                mats[c] = local_matrix(cas.ndc_from_world, origin).T
                texel[c], rng[c] = cas.texel_size, cas.depth_range
            prog["cascade_ndc_from_world"].write(mats.tobytes())
            prog["cascade_texel"].write(texel.tobytes())
            prog["cascade_depth_range"].write(rng.tobytes())
            prog["shadow_size"].value = float(shadow_pass.size)
            if "pcf_early_out" in prog:
                prog["pcf_early_out"].value = self.pcf_early_out
        self.fbo.clear(0.0, 0.0, 0.0, 0.0)
        if masked:
            fbo = masked_framebuffer(ctx, self._masked, "surfaces", [self.target], gbuffer_pass.depth)
            draw_masked(ctx, fbo, vao)
        else:
            vao.render(moderngl.TRIANGLES, vertices=3)
        if not read:
            return None
        w, h = size
        out = np.frombuffer(self.fbo.read(components=4, dtype="f4"), np.float32).reshape(h, w, 4)[::-1]
        return np.ascontiguousarray(out[..., :3]), np.ascontiguousarray(out[..., 3])

    def release(self):
        release_framebuffers(self._masked)
        for r in (self.fbo, self.target, self.light_tex, *self.grid_tex,
                  *(x for pv in self._programs.values() for x in pv)):
            if r is not None:
                r.release()
