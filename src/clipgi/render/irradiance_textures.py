"""The GI state on the GPU: irradiance cascades and voxel alpha as 3-D textures, updated in place.

Layouts (one texture each; cascades stacked along the texture's depth axis, so a texel's address is the
C-order storage index of the NumPy array and a full upload is one copy, no transpose):

- ``faces``  GL_RGB9_E5, (width, height, depth) = (6 pz, py, C px): texel (6 sz + face, sy, c px + sx) holds
  IrradianceVolume.faces[c, sx, sy, sz, face] -- the packed uint32 uploaded as is (type
  GL_UNSIGNED_INT_5_9_9_9_REV), decoded by the texture unit. A GL_R32UI view of the same storage takes the
  compute shader's scattered writes (clipgi.render.gl_raw says why).
- ``meta``   GL_RG8UI, (pz, py, C px): (weight, nudge) of each probe.
- ``alpha``  GL_R8UI, (vz, vy, C vx): VoxelVolume.alpha, for the sampler's visibility segments.

``sync`` reads the volumes' change logs (clipgi.changelog): boxes (scrolled / re-voxelized slabs, edits) go
up as sub-image writes, single cells (re-traced probes, feedback voxels) as one scatter dispatch each; only a
new volume object (first sync, an async snapshot) or a log that overflowed uploads everything.
"""

from __future__ import annotations

import time

import moderngl
import numpy as np

from ..changelog import storage_boxes
from ..probes.nudge import NUDGE_DIRECTIONS, NUDGE_MAX_STEPS, NUDGE_STEP_VOXELS
from ..probes.sampling import (
    FADE_DONE,
    INDOOR_REGION_PUSH_CELLS,
    SOLID_ALPHA8,
    VISIBILITY_BIAS_VOXELS,
    VISIBILITY_END_VOXELS,
    VISIBILITY_ESCAPE_VOXELS,
    VISIBILITY_FLOOR,
)
from ..probes.volume import FACE_COUNT, WEIGHT_BURIED, WEIGHT_EMPTY
from ..trace.voxel_march import SWITCH_EPS_CELLS
from .context import made_current, make_current
from .gl_raw import (
    NEAREST,
    R32UI,
    RGB,
    RGB9_E5,
    TEXTURE0,
    TEXTURE_3D,
    TEXTURE_MAG_FILTER,
    TEXTURE_MIN_FILTER,
    UNPACK_ALIGNMENT,
    UNSIGNED_INT_5_9_9_9_REV,
    WRITE_ONLY,
    RawGL,
)

SCATTER_GROUP = 64

PROBE_SCATTER_SHADER = """
#version 450
layout(local_size_x = 64) in;
layout(r32ui, binding = 0) uniform writeonly uimage3D faces_u32;
layout(rg8ui, binding = 1) uniform writeonly uimage3D meta;
layout(std430, binding = 0) readonly buffer Records { uint rec[]; };  // per probe: flat, 6 faces, w | nudge << 8
uniform int count;
uniform ivec3 res;
void main() {
    int k = int(gl_GlobalInvocationID.x);
    if (k >= count) return;
    int flat_i = int(rec[8 * k]);
    int z = flat_i % res.z, y = (flat_i / res.z) % res.y, cx = flat_i / (res.z * res.y);  // cx = c res.x + x
    for (int f = 0; f < 6; ++f) imageStore(faces_u32, ivec3(6 * z + f, y, cx), uvec4(rec[8 * k + 1 + f]));
    uint m = rec[8 * k + 7];
    imageStore(meta, ivec3(z, y, cx), uvec4(m & 255u, m >> 8, 0u, 0u));
}
"""

ALPHA_SCATTER_SHADER = """
#version 450
layout(local_size_x = 64) in;
layout(r8ui, binding = 2) uniform writeonly uimage3D alpha;
layout(std430, binding = 0) readonly buffer Records { uint rec[]; };  // per voxel: flat, alpha
uniform int count;
uniform ivec3 res;
void main() {
    int k = int(gl_GlobalInvocationID.x);
    if (k >= count) return;
    int flat_i = int(rec[2 * k]);
    imageStore(alpha, ivec3(flat_i % res.z, (flat_i / res.z) % res.y, flat_i / (res.z * res.y)), uvec4(rec[2 * k + 1]));
}
"""

# The sampler: clipgi.probes.sampling.sample_irradiance (vis_mode VIS_VOXELS) line for line, in float32.
# Why 8 texelFetch taps and not the texture unit's trilinear filter (the seed's way): the numba sampler leaves
# empty and buried probes out of the filter and weights each of the 8 probes by its own visibility segment, so
# the 8 weights are not the hardware's; one filtered fetch would blend probes that must not be blended (light
# through walls, the black of empty probes). The faces still decode in hardware (GL_RGB9_E5).
SAMPLER_GLSL = """
#define GI_PC {p_cascades}
#define GI_VC {v_cascades}
uniform sampler3D gi_faces;
uniform usampler3D gi_meta;
uniform usampler3D gi_alpha;
uniform ivec3 gi_p_origin[GI_PC];
uniform float gi_p_cell[GI_PC];
const ivec3 gi_p_res = ivec3({p_res});
uniform ivec3 gi_v_origin[GI_VC];
uniform float gi_v_cell[GI_VC];
const ivec3 gi_v_res = ivec3({v_res});
uniform vec3 gi_sky_cube[6];
uniform float gi_normal_bias;
uniform float gi_fade_xz;
uniform float gi_fade_y;
uniform float gi_vis_cutoff;
uniform float gi_nudge_min;
const vec3 GI_NUDGE_DIRS[26] = vec3[]({nudge_dirs});
// indoor volumes (clipgi.voxels.windows arrays): planes n.x <= d, [first plane, count] and the box per volume
#define GI_MAX_INDOOR {max_indoor}
#define GI_MAX_INDOOR_PLANES {max_indoor_planes}
#ifdef GI_NO_INDOOR
#define gi_indoor_count 0  // no indoor volumes (the glsl property's variant): the region tests compile away
#else
uniform int gi_indoor_count;
#endif
uniform vec4 gi_indoor_planes[GI_MAX_INDOOR_PLANES];
uniform ivec2 gi_indoor_spans[GI_MAX_INDOOR];
uniform vec3 gi_indoor_lo[GI_MAX_INDOOR];
uniform vec3 gi_indoor_hi[GI_MAX_INDOOR];

// clipgi.voxels.windows.containing_volume over the indoor volumes: the first holding p, -1 for none
int gi_region(vec3 p) {
    for (int v = 0; v < gi_indoor_count; ++v) {
        if (any(lessThan(p, gi_indoor_lo[v])) || any(greaterThan(p, gi_indoor_hi[v]))) continue;
        bool inside = true;
        ivec2 sp = gi_indoor_spans[v];
        for (int r = sp.x; r < sp.x + sp.y; ++r)
            if (!(dot(gi_indoor_planes[r].xyz, p) <= gi_indoor_planes[r].w)) { inside = false; break; }
        if (inside) return v;
    }
    return -1;
}

// storage index of world cell i on an axis of n cells (clipgi.clipmap.wrap); the resolutions are constants, and
// a power of two takes the mask (two's complement), as the numba code does: an integer division per axis and
// voxel is what llvmpipe's SIMD lanes pay most for in the visibility walk
int gi_wrap(int i, int n) { return (n & (n - 1)) == 0 ? (i & (n - 1)) : (i >= 0 ? i % n : (n - 1) - ((-i - 1) % n)); }

uint gi_alpha_at(int c, ivec3 w) {
    return texelFetch(gi_alpha, ivec3(gi_wrap(w.z, gi_v_res.z), gi_wrap(w.y, gi_v_res.y),
                                      c * gi_v_res.x + gi_wrap(w.x, gi_v_res.x)), 0).r;
}

// finest voxel cascade >= start whose box holds p (clipgi.probes.addressing.voxel_cascade_at); -1: none
int gi_voxel_cascade_at(vec3 p, int start) {
    for (int c = max(start, 0); c < GI_VC; ++c) {
        vec3 g = p / gi_v_cell[c] - vec3(gi_v_origin[c]);
        if (all(greaterThanEqual(g, vec3(0.0))) && all(lessThan(g, vec3(gi_v_res)))) return c;
    }
    return -1;
}

// clipgi.trace.voxel_march.transmittance_ray: exact DDA, coarser cascade at each box exit
float gi_transmittance(vec3 o, vec3 d, float t_max, int start) {
    float T = 1.0;
    float t = 0.0;
    int c = max(start, 0);
    int guard = 0;
    while (c < GI_VC) {
        float h = gi_v_cell[c];
        float eps_t = t > 0.0 ? {switch_eps} * h : 0.0;
        vec3 p = o + d * (t + eps_t);
        ivec3 org = gi_v_origin[c];
        ivec3 i = ivec3(floor(p / h)) - org;
        if (any(lessThan(i, ivec3(0))) || any(greaterThanEqual(i, gi_v_res))) { c += 1; continue; }
        ivec3 s = ivec3(sign(d));
        vec3 tn, td;
        for (int a = 0; a < 3; ++a) {
            if (d[a] > 0.0) { tn[a] = (float(org[a] + i[a] + 1) * h - o[a]) / d[a]; td[a] = h / d[a]; }
            else if (d[a] < 0.0) { tn[a] = (float(org[a] + i[a]) * h - o[a]) / d[a]; td[a] = -h / d[a]; }
            else { tn[a] = 3.0e38; td[a] = 3.0e38; }
        }
        ivec3 left = ivec3(s.x > 0 ? gi_v_res.x - 1 - i.x : i.x, s.y > 0 ? gi_v_res.y - 1 - i.y : i.y,
                           s.z > 0 ? gi_v_res.z - 1 - i.z : i.z);
        ivec3 w = org + i;
        while (true) {
            if (t >= t_max) return T;
            if (++guard > 4096) return T;
            uint a8 = gi_alpha_at(c, w);
            if (a8 != 0u) {
                T *= 1.0 - float(a8) * (1.0 / 255.0);
                if (T < gi_vis_cutoff) return 0.0;
            }
            int ax = (tn.x <= tn.y && tn.x <= tn.z) ? 0 : (tn.y <= tn.z ? 1 : 2);
            t = tn[ax];
            tn[ax] += td[ax];
            left[ax] -= 1;
            if (left[ax] < 0) break;
            w[ax] += s[ax];
        }
        c += 1;
    }
    return T;
}

// clipgi.probes.sampling.visibility_start
vec3 gi_visibility_start(vec3 x, vec3 n) {
    int vc = gi_voxel_cascade_at(x, 0);
    if (vc < 0) return x;
    float h = gi_v_cell[vc];
    vec3 p = x;
    for (int k = 0; k < {escape_voxels}; ++k) {
        ivec3 w = ivec3(floor(p / h));
        if (gi_alpha_at(vc, w) < {solid_alpha8}u) return p;
        float t = 1e30;
        for (int a = 0; a < 3; ++a) {
            if (n[a] > 1e-9) t = min(t, (float(w[a] + 1) * h - p[a]) / n[a]);
            else if (n[a] < -1e-9) t = min(t, (float(w[a]) * h - p[a]) / n[a]);
        }
        if (t > 1e29) return p;
        t += {bias_voxels} * h;
        p += n * t;
    }
    return p;
}

// clipgi.probes.sampling.border_fade
float gi_border_fade(vec3 x, int c) {
    float h = gi_p_cell[c];
    vec3 g = x / h - vec3(gi_p_origin[c]);
    vec3 r = vec3(gi_p_res);
    float dxz = min(min(g.x, r.x - g.x), min(g.z, r.z - g.z)) - 1.0;
    float dy = min(g.y, r.y - g.y) - 1.0;
    return min(min(dxz / max(gi_fade_xz, 1e-6), dy / max(gi_fade_y, 1e-6)), 1.0);
}

// clipgi.probes.sampling.sample_cascade_visible (VIS_VOXELS); .w = trilinear weight of non-empty probes, seen =
// the largest visibility among them
vec4 gi_sample_cascade(vec3 x, vec3 n, int c, vec3 v, int vc, int region, out float seen) {
    float h = gi_p_cell[c];
    ivec3 org = gi_p_origin[c];
    vec3 g = (x + n * (gi_normal_bias * h)) / h - vec3(org) - 0.5;
    g = clamp(g, vec3(0.0), vec3(gi_p_res) - 1.0);
    ivec3 i = min(ivec3(g), gi_p_res - 2);
    vec3 f = g - vec3(i);
    int face_x = n.x >= 0.0 ? 0 : 1;
    int face_y = n.y >= 0.0 ? 2 : 3;
    int face_z = n.z >= 0.0 ? 4 : 5;
    vec3 wn = n * n;
    vec3 e = vec3(0.0);
    vec3 e_floor = vec3(0.0);
    float wsum = 0.0, wvis = 0.0, wfloor = 0.0;
    seen = 0.0;
    int start = min(c, GI_VC - 1);
    float cw[8], cv[8];  // each corner's trilinear weight and visibility (0: no data, buried, another region)
    vec3 ce[8];
    for (int corner = 0; corner < 8; ++corner) {
        ivec3 dc = ivec3(corner & 1, (corner >> 1) & 1, (corner >> 2) & 1);
        float w = (dc.x == 1 ? f.x : 1.0 - f.x) * (dc.y == 1 ? f.y : 1.0 - f.y) * (dc.z == 1 ? f.z : 1.0 - f.z);
        cw[corner] = max(w, 0.0);
        cv[corner] = 0.0;
        ce[corner] = vec3(0.0);
        if (w <= 0.0) continue;
        ivec3 cell = org + i + dc;  // world cell of the probe
        ivec3 st = ivec3(gi_wrap(cell.x, gi_p_res.x), gi_wrap(cell.y, gi_p_res.y), gi_wrap(cell.z, gi_p_res.z));
        uvec2 meta = texelFetch(gi_meta, ivec3(st.z, st.y, c * gi_p_res.x + st.x), 0).rg;
        if (meta.r == {weight_empty}u || meta.r == {weight_buried}u) continue;
        vec3 o = (vec3(cell) + 0.5) * h;  // probe centre, then where its rays start (clipgi.probes.nudge)
        if (meta.g != 0u) {
            int ovc = gi_voxel_cascade_at(o, start);
            if (ovc >= 0) {
                int code = int(meta.g) - 1;
                int j = code / {nudge_max_steps};
                int k = code % {nudge_max_steps};
                o += GI_NUDGE_DIRS[j] * ((gi_nudge_min + float(k) * {nudge_step}) * gi_v_cell[ovc]);
            }
        }
        if (gi_indoor_count > 0 && gi_region(o) != region) continue;  // another room's probe (or outdoors)
        wsum += w;
        float vis = 1.0;
        vec3 q = o - v;
        float dist = length(q);
        if (dist > 0.0 && vc >= 0) {
            float t_end = dist - {end_voxels} * gi_v_cell[vc];
            if (t_end > 0.0) vis = gi_transmittance(v, q / dist, t_end, vc);
        }
        seen = max(seen, vis);
        int zf = 6 * st.z, cx = c * gi_p_res.x + st.x;
        vec3 ea = texelFetch(gi_faces, ivec3(zf + face_x, st.y, cx), 0).rgb;
        vec3 eb = texelFetch(gi_faces, ivec3(zf + face_y, st.y, cx), 0).rgb;
        vec3 ec = texelFetch(gi_faces, ivec3(zf + face_z, st.y, cx), 0).rgb;
        vec3 ep = wn.x * ea + wn.y * eb + wn.z * ec;
        cv[corner] = vis;
        ce[corner] = ep;
        float wf = w * max(vis, {vis_floor});  // the floored blend, for a cascade with every probe hidden
        e_floor += wf * ep;
        wfloor += wf;
    }
    // sampling._pair_weights: each corner keeps w vis, plus what its partner across the normal's dominant axis
    // hides, w_p (1 - vis_p), times its own visibility
    vec3 an = abs(n);
    int bit = (an.x >= an.y && an.x >= an.z) ? 1 : (an.y >= an.z ? 2 : 4);
    for (int corner = 0; corner < 8; ++corner) {
        int p = corner ^ bit;
        float we = cw[corner] * cv[corner] + cw[p] * (1.0 - cv[p]) * cv[corner];
        e += we * ce[corner];
        wvis += we;
    }
    if (seen <= {vis_floor}) { e = e_floor; wvis = wfloor; }
    if (wvis > 0.0) e /= wvis;
    return vec4(e, wsum);
}

vec3 gi_sky_irradiance(vec3 n) {
    vec3 wn = n * n;
    return wn.x * gi_sky_cube[n.x >= 0.0 ? 0 : 1] + wn.y * gi_sky_cube[n.y >= 0.0 ? 2 : 3]
         + wn.z * gi_sky_cube[n.z >= 0.0 ? 4 : 5];
}

// clipgi.probes.sampling.sample_irradiance: irradiance (W/m^2) at x on a surface with normal n
vec3 gi_irradiance(vec3 x, vec3 n) {
    float ln = length(n);
    if (ln > 0.0) n /= ln;
    vec3 v = gi_visibility_start(x, n);
    int vc = gi_voxel_cascade_at(v, 0);
    int region = gi_indoor_count > 0 ? gi_region(x + n * ({region_push} * gi_p_cell[0])) : -1;
    vec3 e = vec3(0.0);
    float remaining = 1.0;
    bool hidden = false;  // the first cascade with data whose probes were all hidden
    vec3 e_hidden = vec3(0.0);
    for (int c = 0; c < GI_PC; ++c) {
        float f = gi_border_fade(x, c);
        if (f <= 0.0) continue;
        float seen;
        vec4 s = gi_sample_cascade(x, n, c, v, vc, region, seen);
        if (s.w <= 0.0) continue;
        if (seen <= {vis_floor}) {  // every probe hidden: the next cascade's share
            if (!hidden) e_hidden = s.rgb;
            hidden = true;
            continue;
        }
        float take = remaining * (f >= {fade_done} ? 1.0 : f);
        e += take * s.rgb;
        remaining -= take;
        if (remaining <= 1e-6) return e;
    }
    if (hidden) return e + remaining * e_hidden;  // no visible probe for what is left: the floored blend
    if (region >= 0) return remaining < 1.0 ? e / (1.0 - remaining) : vec3(0.0);  // indoors: never the sky
    return e + remaining * gi_sky_irradiance(n);
}
"""


MAX_INDOOR_VOLUMES = 16  # the shader's uniform arrays: indoor volumes and their planes in all
MAX_INDOOR_PLANES = 128


def sampler_glsl(p_cascades: int, v_cascades: int, p_res=(64, 32, 64), v_res=(128, 64, 128)) -> str:
    """SAMPLER_GLSL with the cascade counts, resolutions and clipgi.probes.sampling's constants filled in."""
    dirs = ", ".join(f"vec3({x:.9f}, {y:.9f}, {z:.9f})" for x, y, z in NUDGE_DIRECTIONS)
    values = {"p_cascades": p_cascades, "v_cascades": v_cascades, "nudge_dirs": dirs,
              "p_res": ", ".join(str(int(r)) for r in p_res), "v_res": ", ".join(str(int(r)) for r in v_res),
              "switch_eps": f"{SWITCH_EPS_CELLS:.9e}", "escape_voxels": VISIBILITY_ESCAPE_VOXELS,
              "solid_alpha8": SOLID_ALPHA8, "bias_voxels": f"{VISIBILITY_BIAS_VOXELS:.9e}",
              "weight_empty": WEIGHT_EMPTY, "weight_buried": WEIGHT_BURIED, "nudge_max_steps": NUDGE_MAX_STEPS,
              "nudge_step": f"{NUDGE_STEP_VOXELS:.9e}", "end_voxels": f"{VISIBILITY_END_VOXELS:.9e}",
              "vis_floor": f"{VISIBILITY_FLOOR:.9e}", "fade_done": f"{FADE_DONE:.9e}",
              "max_indoor": MAX_INDOOR_VOLUMES, "max_indoor_planes": MAX_INDOOR_PLANES,
              "region_push": f"{INDOOR_REGION_PUSH_CELLS:.9e}"}
    src = SAMPLER_GLSL
    for k, v in values.items():
        src = src.replace("{" + k + "}", str(v))
    return src


POINTS_SHADER = """
#version 450
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer Points { vec4 points[]; };
layout(std430, binding = 1) readonly buffer Normals { vec4 normals[]; };
layout(std430, binding = 2) writeonly buffer Out { vec4 result[]; };
uniform int count;
""" + "{sampler}" + """
void main() {
    int k = int(gl_GlobalInvocationID.x);
    if (k >= count) return;
    result[k] = vec4(gi_irradiance(points[k].xyz, normals[k].xyz), 0.0);
}
"""


class IrradianceTextures:
    """IrradianceTextures(ctx, config): the GPU copy of a GI's probes and voxel alpha (module docstring).

    ``sync(probes, voxels, sky_cube)`` brings it up to date; ``bind(program, first_unit)`` binds the textures
    and sets the uniforms of a program built with :attr:`glsl`; ``irradiance(points, normals)`` evaluates the
    shader sampler at arbitrary points (tests, tools). ``last_sync`` says what the last sync moved.
    """

    def __init__(self, ctx: moderngl.Context, config):
        make_current(ctx)
        self.ctx = ctx
        self.config = config
        self.gl = RawGL()
        c, (px, py, pz) = config.probe_cascades, config.probe_resolution
        vc, (vx, vy, vz) = config.voxel_cascades, config.voxel_resolution
        self.p_shape, self.v_shape = (c, px, py, pz), (vc, vx, vy, vz)
        gl = self.gl
        stale = gl.clear_errors()
        self.faces_name = gl.gen_texture()
        self.faces_view = gl.gen_texture()
        self._bind_raw(self.faces_name)
        gl.TexStorage3D(TEXTURE_3D, 1, RGB9_E5, FACE_COUNT * pz, py, c * px)
        gl.TexParameteri(TEXTURE_3D, TEXTURE_MIN_FILTER, NEAREST)
        gl.TexParameteri(TEXTURE_3D, TEXTURE_MAG_FILTER, NEAREST)
        gl.TextureView(self.faces_view, TEXTURE_3D, self.faces_name, R32UI, 0, 1, 0, 1)
        e = gl.clear_errors()
        if e:
            raise RuntimeError(f"OpenGL error 0x{e:x} creating the GL_RGB9_E5 irradiance texture and its R32UI view "
                               f"(GL 4.3 texture views are needed; an earlier call had left 0x{stale:x})")
        self.meta = ctx.texture3d((pz, py, c * px), 2, dtype="u1")
        self.alpha = ctx.texture3d((vz, vy, vc * vx), 1, dtype="u1")
        for t in (self.meta, self.alpha):
            t.filter = (moderngl.NEAREST, moderngl.NEAREST)
        src = sampler_glsl(c, vc, (px, py, pz), (vx, vy, vz))
        self._glsl = {True: src, False: "#define GI_NO_INDOOR\n" + src}  # indoor volumes or not
        self._probe_scatter = ctx.compute_shader(PROBE_SCATTER_SHADER)
        self._alpha_scatter = ctx.compute_shader(ALPHA_SCATTER_SHADER)
        self._records = ctx.buffer(reserve=4096)
        self._points_progs: dict = {}  # glsl -> the points compute shader
        self._synced = (None, None)  # the volume objects last synced (a new one: full upload)
        self._sky_cube = np.zeros((6, 3), np.float32)
        self._origins = None
        self._indoor = (np.zeros((0, 4), np.float32), np.zeros((0, 2), np.int32), np.zeros((0, 6), np.float32))
        self.last_sync = {}

    @property
    def glsl(self) -> str:
        """The sampler's GLSL for the indoor volumes of the last sync: without any, the variant that leaves the
        region tests out (GI_NO_INDOOR: llvmpipe runs a branch's body for every pixel, whatever the condition,
        and the region loops cost ~10 % of the sampler where the scene has no indoor volume). The same values."""
        return self._glsl[len(self._indoor[1]) > 0]

    # -- uploads --------------------------------------------------------------------------------------
    def _bind_raw(self, name: int) -> None:
        self.gl.ActiveTexture(TEXTURE0 + self.ctx.default_texture_unit)
        self.gl.BindTexture(TEXTURE_3D, name)

    def _faces_write(self, data: np.ndarray, offset, size) -> None:
        """data (X, Y, Z, 6) uint32 -> texels at offset (s, t, r), size (w, h, d)."""
        a = np.ascontiguousarray(data, np.uint32)
        self._bind_raw(self.faces_name)
        self.gl.PixelStorei(UNPACK_ALIGNMENT, 4)
        self.gl.TexSubImage3D(TEXTURE_3D, 0, *offset, *size, RGB, UNSIGNED_INT_5_9_9_9_REV, a.ctypes.data)

    def _upload_probes_full(self, probes) -> int:
        c, px, py, pz = self.p_shape
        self._faces_write(probes.faces, (0, 0, 0), (FACE_COUNT * pz, py, c * px))
        self.meta.write(np.ascontiguousarray(np.stack([probes.weight, probes.nudge], axis=-1)))
        return probes.faces.nbytes + probes.weight.nbytes * 2

    def _upload_probe_box(self, probes, c, lo, hi) -> int:
        px = self.p_shape[1]
        n = 0
        for (x0, y0, z0), (x1, y1, z1) in storage_boxes(lo, hi, self.p_shape[1:]):
            f = probes.faces[c, x0:x1, y0:y1, z0:z1]
            self._faces_write(f, (FACE_COUNT * z0, y0, c * px + x0), (FACE_COUNT * (z1 - z0), y1 - y0, x1 - x0))
            m = np.stack([probes.weight[c, x0:x1, y0:y1, z0:z1], probes.nudge[c, x0:x1, y0:y1, z0:z1]], axis=-1)
            self.meta.write(np.ascontiguousarray(m), viewport=(z0, y0, c * px + x0, z1 - z0, y1 - y0, x1 - x0))
            n += f.nbytes + m.nbytes
        return n

    def _scatter(self, program, records: np.ndarray, count: int, res) -> int:
        data = np.ascontiguousarray(records, np.uint32)
        if self._records.size < data.nbytes:
            size = max(data.nbytes, 2 * self._records.size)
            self._records.release()
            self._records = self.ctx.buffer(reserve=size)
        self._records.write(data.tobytes())
        self._records.bind_to_storage_buffer(0)
        program["count"].value = int(count)
        program["res"].value = tuple(int(r) for r in res)
        program.run((count + SCATTER_GROUP - 1) // SCATTER_GROUP)
        self.ctx.memory_barrier()
        return data.nbytes

    def _scatter_probes(self, probes, flat) -> int:
        _, px, py, pz = self.p_shape
        rec = np.empty((len(flat), 8), np.uint32)
        rec[:, 0] = flat
        rec[:, 1:7] = probes.faces.reshape(-1, FACE_COUNT)[flat]
        rec[:, 7] = probes.weight.reshape(-1)[flat].astype(np.uint32) | (probes.nudge.reshape(-1)[flat].astype(np.uint32) << 8)
        self.gl.BindImageTexture(0, self.faces_view, 0, 1, 0, WRITE_ONLY, R32UI)
        self.meta.bind_to_image(1, read=False, write=True)
        return self._scatter(self._probe_scatter, rec, len(flat), (px, py, pz))

    def _scatter_alpha(self, voxels, flat) -> int:
        rec = np.empty((len(flat), 2), np.uint32)
        rec[:, 0] = flat
        rec[:, 1] = voxels.alpha.reshape(-1)[flat]
        self.alpha.bind_to_image(2, read=False, write=True)
        return self._scatter(self._alpha_scatter, rec, len(flat), self.v_shape[1:])

    def _upload_alpha_box(self, voxels, c, lo, hi) -> int:
        vx = self.v_shape[1]
        n = 0
        for (x0, y0, z0), (x1, y1, z1) in storage_boxes(lo, hi, self.v_shape[1:]):
            a = np.ascontiguousarray(voxels.alpha[c, x0:x1, y0:y1, z0:z1])
            self.alpha.write(a, viewport=(z0, y0, c * vx + x0, z1 - z0, y1 - y0, x1 - x0))
            n += a.nbytes
        return n

    def _upload_alpha_full(self, voxels) -> int:
        self.alpha.write(np.ascontiguousarray(voxels.alpha))
        return voxels.alpha.nbytes

    @staticmethod
    def _apply_changes(st, log, new, volume, full, box, scatter, keys) -> None:
        """One volume's change log into its texture: everything (or a new volume object) as a full upload, else
        its boxes and scattered cells; counts into ``st`` under ``keys`` (full, boxes, scattered)."""
        everything, flat, boxes = log.take()
        if everything or new:
            st["bytes"] += full(volume)
            st[keys[0]] = True
            return
        for c, lo, hi in boxes:
            st["bytes"] += box(volume, c, lo, hi)
        st[keys[1]] = len(boxes)
        if len(flat):
            st["bytes"] += scatter(volume, flat)
            st[keys[2]] = len(flat)

    @made_current
    def sync(self, probes, voxels, sky_cube, indoor=None) -> dict:
        """Upload what changed in ``probes`` (IrradianceVolume) and ``voxels`` (VoxelVolume) since the last
        sync, from their change logs; returns (and keeps in ``last_sync``) bytes, cells and milliseconds.
        ``indoor``: the scene's indoor volumes as (planes, spans, boxes) (None: none), at most
        MAX_INDOOR_VOLUMES with MAX_INDOOR_PLANES planes in all."""
        t = time.perf_counter()
        if indoor is None:
            self._indoor = (np.zeros((0, 4), np.float32), np.zeros((0, 2), np.int32), np.zeros((0, 6), np.float32))
        else:
            planes, spans, boxes = (np.asarray(a) for a in indoor)
            if len(spans) > MAX_INDOOR_VOLUMES or len(planes) > MAX_INDOOR_PLANES:
                raise ValueError(f"the GPU pipeline takes at most {MAX_INDOOR_VOLUMES} indoor volumes with "
                                 f"{MAX_INDOOR_PLANES} planes in all, the scene has {len(spans)} with {len(planes)}: "
                                 f"use frame_pipeline='numpy'")
            self._indoor = (planes.astype(np.float32), spans.astype(np.int32), boxes.astype(np.float32))
        if probes.weight.shape != self.p_shape or voxels.alpha.shape != self.v_shape:
            raise ValueError("sync: the volumes' shapes differ from the config these textures were made for")
        st = {"probe_full": False, "alpha_full": False, "probes_scattered": 0, "probe_boxes": 0,
              "voxels_scattered": 0, "alpha_boxes": 0, "bytes": 0}
        new_p, new_v = probes is not self._synced[0], voxels is not self._synced[1]
        self._apply_changes(st, probes.changes, new_p, probes, self._upload_probes_full, self._upload_probe_box,
                            self._scatter_probes, ("probe_full", "probe_boxes", "probes_scattered"))
        self._apply_changes(st, voxels.alpha_changes, new_v, voxels, self._upload_alpha_full, self._upload_alpha_box,
                            self._scatter_alpha, ("alpha_full", "alpha_boxes", "voxels_scattered"))
        self._synced = (probes, voxels)
        self._sky_cube = np.asarray(sky_cube, np.float32).reshape(6, 3)
        self._origins = (probes.clipmap.origins.astype(np.int32).copy(), probes.clipmap.cell_sizes.astype(np.float32),
                         voxels.clipmap.origins.astype(np.int32).copy(), voxels.clipmap.cell_sizes.astype(np.float32))
        st["ms"] = (time.perf_counter() - t) * 1e3
        self.last_sync = st
        return st

    # -- use ------------------------------------------------------------------------------------------
    @made_current
    def bind(self, program, first_unit: int) -> int:
        """Bind the three textures on units first_unit.. and set the gi_* uniforms of ``program``; returns the
        next free unit."""
        if self._origins is None:
            raise RuntimeError("IrradianceTextures.bind before the first sync")
        self.gl.ActiveTexture(TEXTURE0 + first_unit)
        self.gl.BindTexture(TEXTURE_3D, self.faces_name)
        self.meta.use(first_unit + 1)
        self.alpha.use(first_unit + 2)
        cfg = self.config
        p_org, p_cell, v_org, v_cell = self._origins
        values = {"gi_faces": first_unit, "gi_meta": first_unit + 1, "gi_alpha": first_unit + 2,
                  "gi_normal_bias": float(cfg.normal_bias_cells), "gi_fade_xz": float(cfg.border_fade_cells_xz),
                  "gi_fade_y": float(cfg.border_fade_cells_y), "gi_vis_cutoff": float(cfg.transmittance_cutoff),
                  "gi_nudge_min": float(cfg.probe_nudge_min_voxels)}
        for k, v in values.items():
            if k in program:
                program[k].value = v
        planes, spans, boxes = self._indoor
        if "gi_indoor_count" in program:
            program["gi_indoor_count"].value = len(spans)
        def full(a, rows):  # moderngl writes whole uniform arrays
            out = np.zeros((rows, a.shape[1]), a.dtype)
            out[:len(a)] = a
            return out

        indoor = (("gi_indoor_planes", full(planes, MAX_INDOOR_PLANES)),
                  ("gi_indoor_spans", full(spans, MAX_INDOOR_VOLUMES)),
                  ("gi_indoor_lo", full(boxes[:, :3], MAX_INDOOR_VOLUMES)),
                  ("gi_indoor_hi", full(boxes[:, 3:], MAX_INDOOR_VOLUMES))) if len(spans) else ()
        for k, a in (("gi_p_origin", p_org), ("gi_p_cell", p_cell), ("gi_v_origin", v_org), ("gi_v_cell", v_cell),
                     ("gi_sky_cube", self._sky_cube), *indoor):
            if k in program:
                program[k].write(np.ascontiguousarray(a).tobytes())
        return first_unit + 3

    @made_current
    def irradiance(self, points, normals) -> np.ndarray:
        """The shader sampler at (N, 3) points with normals -> (N, 3) float32 W/m^2 (a compute dispatch)."""
        p = np.asarray(points, np.float32).reshape(-1, 3)
        n = np.asarray(normals, np.float32).reshape(-1, 3)
        glsl = self.glsl
        if glsl not in self._points_progs:
            self._points_progs[glsl] = self.ctx.compute_shader(POINTS_SHADER.replace("{sampler}", glsl))
        out = np.zeros((len(p), 3), np.float32)
        if not len(p):
            return out
        pad = np.zeros((len(p), 1), np.float32)
        bufs = [self.ctx.buffer(np.hstack([a, pad]).tobytes()) for a in (p, n)]
        res = self.ctx.buffer(reserve=len(p) * 16)
        for k, b in enumerate(bufs + [res]):
            b.bind_to_storage_buffer(k)
        prog = self._points_progs[glsl]
        self.bind(prog, 0)
        prog["count"].value = len(p)
        prog.run((len(p) + 63) // 64)
        self.ctx.memory_barrier()
        out = np.frombuffer(res.read(), np.float32).reshape(-1, 4)[:, :3].copy()
        for b in bufs + [res]:
            b.release()
        return out

    @made_current
    def release(self) -> None:
        for name in (self.faces_view, self.faces_name):
            self.gl.delete_texture(name)
        for r in (self.meta, self.alpha, self._probe_scatter, self._alpha_scatter, self._records,
                  *self._points_progs.values()):
            if r is not None:
                r.release()
