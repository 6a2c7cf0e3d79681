"""Cascaded sun shadow maps.

The view frustum [near, far'] (far' = where the scene bounds end along the view axis) is cut into C
slices with the "practical" split scheme (Zhang et al. 2006):
    s_i = LAMBDA * n (f/n)^(i/C) + (1 - LAMBDA) * (n + (f - n) i / C)
Each slice gets an orthographic light view fitted to its 8 corners in light space, clamped to the
scene bounds (nothing outside casts or receives), padded by the PCF kernel and snapped to whole texels
(so the map does not shimmer as the camera moves). The depth range always spans the whole scene box
so every caster between the sun and the slice is in the map. The C maps share one depth atlas
(C*S x S), cascade c in columns [c*S, (c+1)*S).

Cached mode (``ShadowPass(..., cache=True)``, Renderer(shadow_cache=True)): a cascade is fitted with
CACHE_MARGIN of its extent spare on every side, and kept -- matrix and map -- for as long as the sun, the
scene's revision and the depth range stand still and the fresh fit of its slice still lies inside it (and needs
more than CACHE_MIN_FILL of it); only a cascade that fails that is re-rendered. The price: texels
(1 + 2 CACHE_MARGIN) times larger.

Light space: x = dot(p, right), y = dot(p, up), d = dot(p, -sun.direction) (distance travelled by the
light); ndc = 2 (q - q0) / (q1 - q0) - 1 for each of x, y, d.

Biases (in the lighting pass): the receiver is moved along its normal by
    o = (PCF_RADIUS + NORMAL_OFFSET_TEXELS) * texel * sin(theta)      (theta: angle between n and l)
which keeps a lit plane's own depth below the filtered kernel footprint (no acne), plus a constant
DEPTH_BIAS_TEXELS * texel along the light. Both are a few texels (cm near the camera), far below a 10 cm
wall, so thin walls still shadow (no peter-panning).
"""

from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from .rasterizer import ALPHA_GLSL, VERTEX_SHADER, draw_batches, gl_matrix, local_matrix

LAMBDA = 0.75  # log / uniform split blend
PCF_RADIUS = 2  # (2r+1)^2 bilinear-compare taps
NORMAL_OFFSET_TEXELS = 1.5
DEPTH_BIAS_TEXELS = 1.0
PAD_TEXELS = PCF_RADIUS + 3
MAX_CASCADES = 4
CACHE_MARGIN = 0.2  # cached mode: spare extent per side, as a fraction of the fitted extent
CACHE_MIN_FILL = 0.5  # ... re-fit once the slice needs less than this fraction of the cached extent

SHADOW_FRAGMENT_SHADER = """
#version 330
in vec3 v_world;
in vec3 v_normal;
in vec2 v_uv;
flat in int v_id;
flat in float v_det;
""" + ALPHA_GLSL + """
void main() {
    if (cut_out(base_texel())) discard;
}
"""


@dataclass
class Cascade:
    ndc_from_world: np.ndarray  # 4x4, orthographic light view
    texel_size: float  # metres per shadow texel (the larger of x, y)
    depth_range: float  # metres spanned by depth 0..1
    split_near: float  # view depth the slice starts at
    split_far: float


def light_basis(direction) -> np.ndarray:
    """Rows right, up, forward (= -direction: the way the light travels) of a light frame."""
    f = -np.asarray(direction, np.float64)
    f /= np.linalg.norm(f)
    helper = np.array([0.0, 1.0, 0.0]) if abs(f[1]) < 0.99 else np.array([1.0, 0.0, 0.0])
    r = np.cross(helper, f)
    r /= np.linalg.norm(r)
    u = np.cross(f, r)
    return np.stack([r, u, f])


def box_corners(lo, hi) -> np.ndarray:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def view_extent(camera, bounds) -> float:
    """The farthest view depth the scene bounds reach (clamped to [2 near, far])."""
    d = (box_corners(*bounds) - camera.position) @ camera.forward
    return float(np.clip(d.max(), 2 * camera.near, camera.far))


def split_depths(near: float, far: float, count: int) -> np.ndarray:
    i = np.arange(count + 1) / count
    s = LAMBDA * near * (far / near) ** i + (1 - LAMBDA) * (near + (far - near) * i)
    s[0], s[-1] = near, far
    return s


def frustum_slice_corners(camera, d0: float, d1: float) -> np.ndarray:
    """The 8 world corners of the view frustum between view depths d0 and d1."""
    t = np.tan(np.radians(camera.fov_deg) / 2)
    f, r, u, a = camera.forward, camera.right, camera.true_up, camera.aspect  # once, not per corner (~1 ms)
    out = []
    for d in (d0, d1):
        for sx in (-1, 1):
            for sy in (-1, 1):
                out.append(camera.position + d * (f + sx * t * a * r + sy * t * u))
    return np.array(out)


def fit_cascades(camera, bounds, direction, count: int, size: int, margin_frac: float = 0.0,
                 boxes: list | None = None) -> list[Cascade]:
    """Fit ``count`` orthographic light views covering the visible part of the scene box. margin_frac: spare
    extent per side (cached mode); boxes: a list to append each slice's tight light-space (lo, hi) to."""
    basis = light_basis(direction)
    scene_ls = box_corners(*bounds) @ basis.T
    slo, shi = scene_ls.min(axis=0), scene_ls.max(axis=0)
    span = float(np.max(shi - slo))
    margin = 1e-3 * max(span, 1.0)
    d_lo, d_hi = slo[2] - margin, shi[2] + margin
    far = view_extent(camera, bounds)
    splits = split_depths(camera.near, far, count)
    cascades = []
    for c in range(count):
        ls = frustum_slice_corners(camera, splits[c], splits[c + 1]) @ basis.T
        lo = np.maximum(ls.min(axis=0)[:2], slo[:2])
        hi = np.minimum(ls.max(axis=0)[:2], shi[:2])
        if np.any(hi <= lo):  # the slice sees none of the scene box: cover the whole box
            lo, hi = slo[:2].copy(), shi[:2].copy()
        if boxes is not None:
            boxes.append((lo.copy(), hi.copy()))
        extent = float(max(np.max(hi - lo), 1e-3)) * (1.0 + 2.0 * margin_frac)
        texel = extent / (size - 2 * PAD_TEXELS)
        centre = (lo + hi) / 2
        half = size * texel / 2
        centre = np.round(centre / texel) * texel  # snap: the map slides by whole texels
        x0, y0 = centre - half
        x1, y1 = centre + half
        ndc = np.eye(4)
        ndc[0, :3] = basis[0] * 2 / (x1 - x0)
        ndc[0, 3] = -2 * x0 / (x1 - x0) - 1
        ndc[1, :3] = basis[1] * 2 / (y1 - y0)
        ndc[1, 3] = -2 * y0 / (y1 - y0) - 1
        ndc[2, :3] = basis[2] * 2 / (d_hi - d_lo)
        ndc[2, 3] = -2 * d_lo / (d_hi - d_lo) - 1
        cascades.append(Cascade(ndc, texel, float(d_hi - d_lo), float(splits[c]), float(splits[c + 1])))
    return cascades


class ShadowPass:
    """Renders the cascades into one depth atlas with hardware depth comparison enabled."""

    def __init__(self, ctx: moderngl.Context, size: int, cascades: int, cache: bool = False):
        if cascades < 1 or cascades > MAX_CASCADES:
            raise ValueError(f"shadow_cascades must be in 1..{MAX_CASCADES}, got {cascades}")
        max_size = ctx.info["GL_MAX_TEXTURE_SIZE"]
        if size < 64 or size * cascades > max_size:
            raise ValueError(f"shadow_map_size must be >= 64 and shadow_map_size * shadow_cascades <= {max_size} "
                             f"(this GPU's largest texture), got {size} x {cascades}")
        self.ctx, self.size, self.count = ctx, int(size), int(cascades)
        self.program = ctx.program(vertex_shader=VERTEX_SHADER, fragment_shader=SHADOW_FRAGMENT_SHADER)
        self.atlas = ctx.depth_texture((self.size * self.count, self.size))
        self.atlas.compare_func = "<="  # texture() returns 1 where the reference depth is <= the stored one
        self.atlas.filter = (moderngl.LINEAR, moderngl.LINEAR)  # bilinear PCF on the comparisons
        self.atlas.repeat_x = self.atlas.repeat_y = False
        self.fbo = ctx.framebuffer(depth_attachment=self.atlas)
        self.cascades: list[Cascade] = []
        self.cache = bool(cache)
        self._cached: list = [None] * self.count  # cached mode: per cascade (key, Cascade, light-space lo, hi)
        self.rendered: list[int] = []  # the cascades the last draw rendered

    def _cached_draw(self, batches, camera, bounds, direction, key, drawset=None, origin=None) -> list[Cascade]:
        ctx, prog = self.ctx, self.program
        tight: list = []
        fresh = fit_cascades(camera, bounds, direction, self.count, self.size, CACHE_MARGIN, tight)
        basis = light_basis(direction)
        out, self.rendered = [], []
        self.fbo.use()
        ctx.enable_only(moderngl.DEPTH_TEST)
        ctx.depth_func = "<"
        for c, cas in enumerate(fresh):
            lo, hi = tight[c]
            old = self._cached[c]
            if old is not None and old[0] == key:
                _, ocas, olo, ohi = old
                need = float(np.max(hi - lo))
                if np.all(lo >= olo) and np.all(hi <= ohi) and need >= CACHE_MIN_FILL * float(np.max(ohi - olo)):
                    out.append(ocas)
                    continue
            # the region this cascade's map covers (its matrix inverted on x, y), less the PCF pad
            inv = np.linalg.inv(cas.ndc_from_world)
            corners = np.array([inv @ np.array([x, y, 0.0, 1.0]) for x in (-1, 1) for y in (-1, 1)])[:, :3]
            ls = corners @ basis[:2].T
            pad = PAD_TEXELS * cas.texel_size
            self._cached[c] = (key, cas, ls.min(axis=0) + pad, ls.max(axis=0) - pad)
            viewport = (c * self.size, 0, self.size, self.size)
            self.fbo.clear(depth=1.0, viewport=viewport)
            ctx.viewport = viewport
            prog["clip_from_world"].write(gl_matrix(local_matrix(cas.ndc_from_world, origin)))
            draw_batches(ctx, prog, batches, drawset=drawset, clip_from_world=cas.ndc_from_world)
            self.rendered.append(c)
            out.append(cas)
        self.cascades = out
        return out

    def draw(self, batches, camera, bounds, direction, key=None, drawset=None, origin=None) -> list[Cascade]:
        """Render the cascades for ``camera``; cached mode (and a ``key`` naming the scene state, e.g. its
        revision): only those the camera has outgrown (module docstring). drawset: clipgi.render.culling.DrawSet
        (each cascade culls against its own box). origin: the render origin of the instance records
        (clipgi.render.gpu_scene); the cascades' matrices stay world ones."""
        if self.cache and key is not None:
            lo, hi = (np.asarray(b, float) for b in bounds)
            full = (key, tuple(np.round(np.asarray(direction, float), 9)), tuple(lo), tuple(hi))
            return self._cached_draw(batches, camera, bounds, direction, full, drawset, origin)
        ctx, prog = self.ctx, self.program
        self.rendered = list(range(self.count))
        self.cascades = fit_cascades(camera, bounds, direction, self.count, self.size)
        self.fbo.use()
        ctx.viewport = (0, 0, self.size * self.count, self.size)
        self.fbo.clear(depth=1.0)
        ctx.enable_only(moderngl.DEPTH_TEST)  # both faces cast: no culling
        ctx.depth_func = "<"
        for c, cas in enumerate(self.cascades):
            ctx.viewport = (c * self.size, 0, self.size, self.size)
            prog["clip_from_world"].write(gl_matrix(local_matrix(cas.ndc_from_world, origin)))
            draw_batches(ctx, prog, batches, drawset=drawset, clip_from_world=cas.ndc_from_world)
        return self.cascades

    def release(self):
        self.fbo.release()
        self.atlas.release()
        self.program.release()
