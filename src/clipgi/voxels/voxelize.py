"""Conservative triangle -> voxel splatting into a slab of one cascade.

For every triangle t and every voxel v of its (half-open) cell range, the separating-axis test of
Akenine-Moeller (2001: 3 box axes, the triangle normal, 9 edge x axis cross products) rejects voxels the
triangle misses; for the others the triangle is clipped to the voxel box (Sutherland-Hodgman) and

    A_tv     = area(t  intersect v)           (exact, polygon area)
    P_tv     = area(plane(t) intersect v)     (the cross-section of the voxel by t's plane)
    coverage = A_tv / P_tv  in [0, 1]          (1: t crosses the voxel completely)

Coverage alpha of a voxel  alpha_v = min(1, sum_t o_t k_tv A_tv / P_tv)  (o: opacity, k: the texture's
coverage at the sample points). Why this estimate: a wall face that crosses a voxel gives exactly 1 however
it is tilted (so a ray crossing any large surface always meets an opaque voxel: walls thinner than a voxel do
not leak), a small triangle inside a voxel gives its share of the cross-section, and an axis-aligned face
gives alpha = A_tv / h^2, the covered fraction. Every voxel with a positive-area intersection gets alpha
>= 1/255 (conservative marking).

Power: what emits or reflects is area, so the emitted radiance stored premultiplied is
R_emit = sum_t A_tv e_t / h^2 (flux through the voxel's cross-section), NOT e * alpha: a tilted emitter's
corner voxels (alpha 1, small area) do not grow its emitting area. For axis-aligned quads both agree.

Half-open cells: on each axis a triangle's cells run from floor(min/h) to ceil(max/h) - 1 (a triangle lying
in the plane x = k h belongs to cell k only), so a face on a grid plane lands in one layer, not two.

Per-slab temporary buffers (float32): ``coverage``, ``area`` (sum o k A), ``albedo_sum`` (area-weighted),
``emission_sum`` (area-weighted radiance), ``normal_sum`` (area-weighted unit normals).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from .._jit import jit, pjit, prange
from .geometry import TriangleSet

MAX_POLY = 16  # a triangle clipped by 6 planes has at most 9 vertices
BEHIND_SHIFT = 1e-4  # voxels: faces are binned as if moved this far against their normal
SAT_EPS = 1e-9  # box grown by this fraction of h in the SAT test (robustness; clipping decides the area)
MIN_AREA_FRACTION = 1e-9  # clipped areas below this x h^2 count as no contact
TEXTURE_SAMPLES_PER_FAN = 4  # texture fetches per fan triangle of the clipped polygon
# normal_sum channels: 0-2 area-weighted unit normal (signed), 3-5 area-weighted |n| per axis. Opposite faces
# of a sheet thinner than a voxel cancel in 0-2; 3-5 still tell the sheet's axis.
NORMAL_CHANNELS = 6
SHEET_WEAK_NORMAL = 0.1  # finalize: length of the sheet-axis vector it returns for cancelled voxels


@dataclass
class SlabBuffers:
    """Accumulators of one slab, shape (sx, sy, sz[, 3]) over world cells [lo, lo + shape)."""

    cascade: int
    lo: tuple[int, int, int]
    cell_size: float
    coverage: np.ndarray
    area: np.ndarray
    albedo_sum: np.ndarray
    emission_sum: np.ndarray
    normal_sum: np.ndarray

    @classmethod
    def empty(cls, cascade, lo, shape, cell_size):
        s = tuple(int(x) for x in shape)
        z = lambda *extra: np.zeros(s + extra, np.float32)
        return cls(int(cascade), tuple(int(x) for x in lo), float(cell_size), z(), z(), z(3), z(3), z(NORMAL_CHANNELS))

    @property
    def shape(self):
        return self.coverage.shape


# -- inner kernels --------------------------------------------------------------------------------
@jit
def _axis_test(a0, a1, a2, p0, p1, p2, r):
    """SAT on one axis: the projections p_i of the triangle vs the box radius r."""
    mn = min(p0, min(p1, p2))
    mx = max(p0, max(p1, p2))
    return not (mn > r or mx < -r)


@jit
def tri_box_overlap(tri, bcx, bcy, bcz, half):
    """Akenine-Moeller triangle / axis-aligned cube overlap (cube centre bc, half size ``half``)."""
    v0x, v0y, v0z = tri[0, 0] - bcx, tri[0, 1] - bcy, tri[0, 2] - bcz
    v1x, v1y, v1z = tri[1, 0] - bcx, tri[1, 1] - bcy, tri[1, 2] - bcz
    v2x, v2y, v2z = tri[2, 0] - bcx, tri[2, 1] - bcy, tri[2, 2] - bcz
    # 1) box face normals (the triangle's AABB vs the box)
    if min(v0x, min(v1x, v2x)) > half or max(v0x, max(v1x, v2x)) < -half:
        return False
    if min(v0y, min(v1y, v2y)) > half or max(v0y, max(v1y, v2y)) < -half:
        return False
    if min(v0z, min(v1z, v2z)) > half or max(v0z, max(v1z, v2z)) < -half:
        return False
    e0x, e0y, e0z = v1x - v0x, v1y - v0y, v1z - v0z
    e1x, e1y, e1z = v2x - v1x, v2y - v1y, v2z - v1z
    e2x, e2y, e2z = v0x - v2x, v0y - v2y, v0z - v2z
    # 2) triangle normal: plane vs box
    nx = e0y * e1z - e0z * e1y
    ny = e0z * e1x - e0x * e1z
    nz = e0x * e1y - e0y * e1x
    d = nx * v0x + ny * v0y + nz * v0z
    r = half * (abs(nx) + abs(ny) + abs(nz))
    if abs(d) > r:
        return False
    # 3) the nine axes a_i x e_j
    for k in range(3):
        if k == 0:
            ex, ey, ez = e0x, e0y, e0z
        elif k == 1:
            ex, ey, ez = e1x, e1y, e1z
        else:
            ex, ey, ez = e2x, e2y, e2z
        # x cross e = (0, -ez, ey)
        if not _axis_test(0, 0, 0, -ez * v0y + ey * v0z, -ez * v1y + ey * v1z, -ez * v2y + ey * v2z,
                          half * (abs(ez) + abs(ey))):
            return False
        # y cross e = (ez, 0, -ex)
        if not _axis_test(0, 0, 0, ez * v0x - ex * v0z, ez * v1x - ex * v1z, ez * v2x - ex * v2z,
                          half * (abs(ez) + abs(ex))):
            return False
        # z cross e = (-ey, ex, 0)
        if not _axis_test(0, 0, 0, -ey * v0x + ex * v0y, -ey * v1x + ex * v1y, -ey * v2x + ex * v2y,
                          half * (abs(ey) + abs(ex))):
            return False
    return True


@jit
def clip_polygon_box(poly, n, tmp, lox, loy, loz, hix, hiy, hiz):
    """Clip the convex polygon poly[:n] to the closed box; result in poly, returns its vertex count."""
    for plane in range(6):
        axis = plane >> 1
        upper = plane & 1
        bound = (hix if axis == 0 else (hiy if axis == 1 else hiz)) if upper else \
            (lox if axis == 0 else (loy if axis == 1 else loz))
        m = 0
        for i in range(n):
            j = i + 1 if i + 1 < n else 0
            si = poly[i, axis] - bound
            sj = poly[j, axis] - bound
            if upper:
                si, sj = -si, -sj
            in_i = si >= 0.0
            in_j = sj >= 0.0
            if in_i:
                tmp[m, 0], tmp[m, 1], tmp[m, 2] = poly[i, 0], poly[i, 1], poly[i, 2]
                m += 1
            if in_i != in_j:
                f = si / (si - sj)
                tmp[m, 0] = poly[i, 0] + f * (poly[j, 0] - poly[i, 0])
                tmp[m, 1] = poly[i, 1] + f * (poly[j, 1] - poly[i, 1])
                tmp[m, 2] = poly[i, 2] + f * (poly[j, 2] - poly[i, 2])
                tmp[m, axis] = bound
                m += 1
        for i in range(m):
            poly[i, 0], poly[i, 1], poly[i, 2] = tmp[i, 0], tmp[i, 1], tmp[i, 2]
        n = m
        if n < 3:
            return 0
    return n


@jit
def polygon_area(poly, n):
    """Area of the planar polygon poly[:n]: |sum (p_i - p_0) x (p_{i+1} - p_0)| / 2."""
    sx = sy = sz = 0.0
    for i in range(1, n - 1):
        ax, ay, az = poly[i, 0] - poly[0, 0], poly[i, 1] - poly[0, 1], poly[i, 2] - poly[0, 2]
        bx, by, bz = poly[i + 1, 0] - poly[0, 0], poly[i + 1, 1] - poly[0, 1], poly[i + 1, 2] - poly[0, 2]
        sx += ay * bz - az * by
        sy += az * bx - ax * bz
        sz += ax * by - ay * bx
    return 0.5 * math.sqrt(sx * sx + sy * sy + sz * sz)


@jit
def plane_section_area(nx, ny, nz, px, py, pz, poly, tmp, lox, loy, loz, h):
    """Area of the cross-section of the cube [lo, lo + h] by the plane through p with unit normal n."""
    cx, cy, cz = lox + 0.5 * h, loy + 0.5 * h, loz + 0.5 * h
    dist = nx * (cx - px) + ny * (cy - py) + nz * (cz - pz)
    qx, qy, qz = cx - dist * nx, cy - dist * ny, cz - dist * nz  # the cube centre projected on the plane
    # tangent frame: u = normalize(n x a) with a the axis least aligned with n
    if abs(nx) <= abs(ny) and abs(nx) <= abs(nz):
        ux, uy, uz = 0.0, nz, -ny
    elif abs(ny) <= abs(nz):
        ux, uy, uz = -nz, 0.0, nx
    else:
        ux, uy, uz = ny, -nx, 0.0
    lu = math.sqrt(ux * ux + uy * uy + uz * uz)
    ux, uy, uz = ux / lu, uy / lu, uz / lu
    wx, wy, wz = ny * uz - nz * uy, nz * ux - nx * uz, nx * uy - ny * ux
    R = h  # > half-diagonal sqrt(3)/2 h: the square [-R, R]^2 covers the whole section
    for k in range(4):
        su = -R if (k == 0 or k == 3) else R
        sw = -R if k < 2 else R
        poly[k, 0] = qx + su * ux + sw * wx
        poly[k, 1] = qy + su * uy + sw * wy
        poly[k, 2] = qz + su * uz + sw * wz
    m = clip_polygon_box(poly, 4, tmp, lox, loy, loz, lox + h, loy + h, loz + h)
    return polygon_area(poly, m) if m >= 3 else 0.0


@jit
def sample_texture(tex_pixels, off, th, tw, u, v):
    """Nearest texel, wrap addressing, v = 0 at the bottom row (clipgi.scene.texture). -> (r, g, b, a)."""
    fu = u - math.floor(u)
    fv = v - math.floor(v)
    x = math.floor(fu * tw) % tw
    y = math.floor((1.0 - fv) * th) % th
    k = off + (y * tw + x) * 4
    return tex_pixels[k], tex_pixels[k + 1], tex_pixels[k + 2], tex_pixels[k + 3]


@jit
def _texture_terms(tri, uv, poly, n, tex_pixels, off, th, tw, cutoff):
    """Mean over sample points of the clipped polygon poly[:n] (area-weighted): (coverage k, k*r, k*g, k*b)."""
    # barycentric set-up of the triangle
    e0x, e0y, e0z = tri[1, 0] - tri[0, 0], tri[1, 1] - tri[0, 1], tri[1, 2] - tri[0, 2]
    e1x, e1y, e1z = tri[2, 0] - tri[0, 0], tri[2, 1] - tri[0, 1], tri[2, 2] - tri[0, 2]
    d00 = e0x * e0x + e0y * e0y + e0z * e0z
    d01 = e0x * e1x + e0y * e1y + e0z * e1z
    d11 = e1x * e1x + e1y * e1y + e1z * e1z
    den = d00 * d11 - d01 * d01
    if den <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    k_sum = r_sum = g_sum = b_sum = w_sum = 0.0
    for f in range(1, n - 1):
        ax, ay, az = poly[f, 0] - poly[0, 0], poly[f, 1] - poly[0, 1], poly[f, 2] - poly[0, 2]
        bx, by, bz = poly[f + 1, 0] - poly[0, 0], poly[f + 1, 1] - poly[0, 1], poly[f + 1, 2] - poly[0, 2]
        cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        wa = math.sqrt(cx * cx + cy * cy + cz * cz)
        if wa <= 0.0:
            continue
        for s in range(TEXTURE_SAMPLES_PER_FAN):
            # centroid, then the three points (2/3, 1/6, 1/6) of the fan triangle (p0, pf, pf+1)
            if s == 0:
                l0, l1, l2 = 1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0
            elif s == 1:
                l0, l1, l2 = 2.0 / 3.0, 1.0 / 6.0, 1.0 / 6.0
            elif s == 2:
                l0, l1, l2 = 1.0 / 6.0, 2.0 / 3.0, 1.0 / 6.0
            else:
                l0, l1, l2 = 1.0 / 6.0, 1.0 / 6.0, 2.0 / 3.0
            px = l0 * poly[0, 0] + l1 * poly[f, 0] + l2 * poly[f + 1, 0] - tri[0, 0]
            py = l0 * poly[0, 1] + l1 * poly[f, 1] + l2 * poly[f + 1, 1] - tri[0, 1]
            pz = l0 * poly[0, 2] + l1 * poly[f, 2] + l2 * poly[f + 1, 2] - tri[0, 2]
            d20 = px * e0x + py * e0y + pz * e0z
            d21 = px * e1x + py * e1y + pz * e1z
            bv = (d11 * d20 - d01 * d21) / den
            bw = (d00 * d21 - d01 * d20) / den
            bu = 1.0 - bv - bw
            u = bu * uv[0, 0] + bv * uv[1, 0] + bw * uv[2, 0]
            v = bu * uv[0, 1] + bv * uv[1, 1] + bw * uv[2, 1]
            tr, tg, tb, ta = sample_texture(tex_pixels, off, th, tw, u, v)
            if cutoff >= 0.0:
                k = 1.0 if ta >= cutoff else 0.0
            else:
                k = ta
            k_sum += wa * k
            r_sum += wa * k * tr
            g_sum += wa * k * tg
            b_sum += wa * k * tb
            w_sum += wa
    if w_sum <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    return k_sum / w_sum, r_sum / w_sum, g_sum / w_sum, b_sum / w_sum


@jit
def cell_range(mn, mx, h):
    """Half-open cell range [first, last] on one axis of an interval [mn, mx]."""
    first = math.floor(mn / h)
    last = math.ceil(mx / h) - 1
    return first, max(last, first)


@jit
def voxelize_triangle(t, tris, mats, uvs, mat_albedo, mat_emission, mat_opacity, mat_cutoff, mat_texture,
                      tex_pixels, tex_offsets, tex_sizes, h, rx0, ry0, rz0, rx1, ry1, rz1, bx, by, bz, poly, tmp,
                      tri, coverage, area, albedo_sum, emission_sum, normal_sum):
    """Splat triangle t into the buffers, over world cells [r0, r1) only; buffer index = world cell - b.
    ``tri`` is a (>= 3, 3) scratch buffer for the triangle moved BEHIND_SHIFT voxels against its normal."""
    src = tris[t]
    e0x, e0y, e0z = src[1, 0] - src[0, 0], src[1, 1] - src[0, 1], src[1, 2] - src[0, 2]
    e1x, e1y, e1z = src[2, 0] - src[0, 0], src[2, 1] - src[0, 1], src[2, 2] - src[0, 2]
    nx, ny, nz = e0y * e1z - e0z * e1y, e0z * e1x - e0x * e1z, e0x * e1y - e0y * e1x
    ln = math.sqrt(nx * nx + ny * ny + nz * nz)
    if ln <= 1e-300 or ln < 1e-12 * h * h:
        return  # degenerate: no area
    nx, ny, nz = nx / ln, ny / ln, nz / ln
    # A face lying exactly on a voxel boundary belongs to the voxel behind it (its solid side): moving it a
    # hair against its normal keeps the free side free (the inner face of a wall on a grid plane must not
    # turn the room's first voxel layer solid).
    for k in range(3):
        tri[k, 0] = src[k, 0] - nx * BEHIND_SHIFT * h
        tri[k, 1] = src[k, 1] - ny * BEHIND_SHIFT * h
        tri[k, 2] = src[k, 2] - nz * BEHIND_SHIFT * h
    m = mats[t]
    opacity = mat_opacity[m]
    if opacity <= 0.0:
        return
    tex = mat_texture[m]
    x0, x1 = cell_range(min(tri[0, 0], min(tri[1, 0], tri[2, 0])), max(tri[0, 0], max(tri[1, 0], tri[2, 0])), h)
    y0, y1 = cell_range(min(tri[0, 1], min(tri[1, 1], tri[2, 1])), max(tri[0, 1], max(tri[1, 1], tri[2, 1])), h)
    z0, z1 = cell_range(min(tri[0, 2], min(tri[1, 2], tri[2, 2])), max(tri[0, 2], max(tri[1, 2], tri[2, 2])), h)
    x0, x1 = max(x0, rx0), min(x1, rx1 - 1)
    y0, y1 = max(y0, ry0), min(y1, ry1 - 1)
    z0, z1 = max(z0, rz0), min(z1, rz1 - 1)
    half = 0.5 * h * (1.0 + SAT_EPS)
    for wx in range(x0, x1 + 1):
        for wy in range(y0, y1 + 1):
            for wz in range(z0, z1 + 1):
                lox, loy, loz = wx * h, wy * h, wz * h
                if not tri_box_overlap(tri, lox + 0.5 * h, loy + 0.5 * h, loz + 0.5 * h, half):
                    continue
                for k in range(3):
                    poly[k, 0], poly[k, 1], poly[k, 2] = tri[k, 0], tri[k, 1], tri[k, 2]
                n = clip_polygon_box(poly, 3, tmp, lox, loy, loz, lox + h, loy + h, loz + h)
                if n < 3:
                    continue
                a = polygon_area(poly, n)
                if a <= MIN_AREA_FRACTION * h * h:
                    continue
                if tex >= 0:
                    kc, kr, kg, kb = _texture_terms(tri, uvs[t], poly, n, tex_pixels, tex_offsets[tex],
                                                    tex_sizes[tex, 0], tex_sizes[tex, 1], mat_cutoff[m])
                else:
                    kc, kr, kg, kb = 1.0, 1.0, 1.0, 1.0
                    if mat_cutoff[m] >= 0.0 and opacity < mat_cutoff[m]:
                        kc = 0.0
                if kc <= 0.0:
                    continue
                sec = plane_section_area(nx, ny, nz, tri[0, 0], tri[0, 1], tri[0, 2], poly, tmp, lox, loy, loz, h)
                ratio = min(a / sec, 1.0) if sec > 0.0 else 1.0
                w = opacity * a  # area carried by this surface in this voxel (x coverage below)
                i, j, l = wx - bx, wy - by, wz - bz
                coverage[i, j, l] += opacity * kc * ratio
                area[i, j, l] += w * kc
                albedo_sum[i, j, l, 0] += w * kr * mat_albedo[m, 0]
                albedo_sum[i, j, l, 1] += w * kg * mat_albedo[m, 1]
                albedo_sum[i, j, l, 2] += w * kb * mat_albedo[m, 2]
                emission_sum[i, j, l, 0] += w * kc * mat_emission[m, 0]
                emission_sum[i, j, l, 1] += w * kc * mat_emission[m, 1]
                emission_sum[i, j, l, 2] += w * kc * mat_emission[m, 2]
                normal_sum[i, j, l, 0] += w * kc * nx
                normal_sum[i, j, l, 1] += w * kc * ny
                normal_sum[i, j, l, 2] += w * kc * nz
                normal_sum[i, j, l, 3] += w * kc * abs(nx)
                normal_sum[i, j, l, 4] += w * kc * abs(ny)
                normal_sum[i, j, l, 5] += w * kc * abs(nz)


@pjit
def voxelize_kernel(tris, mats, uvs, mat_albedo, mat_emission, mat_opacity, mat_cutoff, mat_texture, tex_pixels,
                    tex_offsets, tex_sizes, h, slab_lo, slab_hi, split_axis, chunk_bounds, scratch, coverage, area,
                    albedo_sum, emission_sum, normal_sum):
    """Parallel driver: chunk k owns the world cells [chunk_bounds[k], chunk_bounds[k+1]) along split_axis, so
    no two threads write the same voxel (deterministic sums); every chunk walks the triangle list."""
    for k in prange(chunk_bounds.shape[0] - 1):
        rx0, ry0, rz0 = slab_lo[0], slab_lo[1], slab_lo[2]
        rx1, ry1, rz1 = slab_hi[0], slab_hi[1], slab_hi[2]
        if split_axis == 0:
            rx0, rx1 = chunk_bounds[k], chunk_bounds[k + 1]
        elif split_axis == 1:
            ry0, ry1 = chunk_bounds[k], chunk_bounds[k + 1]
        else:
            rz0, rz1 = chunk_bounds[k], chunk_bounds[k + 1]
        poly = scratch[k, 0]
        tmp = scratch[k, 1]
        tri = scratch[k, 2]
        for t in range(tris.shape[0]):
            voxelize_triangle(t, tris, mats, uvs, mat_albedo, mat_emission, mat_opacity, mat_cutoff, mat_texture,
                              tex_pixels, tex_offsets, tex_sizes, h, rx0, ry0, rz0, rx1, ry1, rz1, slab_lo[0],
                              slab_lo[1], slab_lo[2], poly, tmp, tri, coverage, area, albedo_sum, emission_sum,
                              normal_sum)


def voxelize(triangles: TriangleSet, cell_size: float, lo, hi, cascade: int = 0,
             buffers: SlabBuffers | None = None) -> SlabBuffers:
    """Splat ``triangles`` into the world cells [lo, hi) of a grid of cell size ``cell_size``; accumulates
    into ``buffers`` when given (e.g. after another source), else into new ones."""
    h = float(cell_size)
    if not (h > 0 and math.isfinite(h)):
        raise ValueError(f"cell_size must be > 0, got {cell_size}")
    lo = np.asarray(lo, np.int64).reshape(3)
    hi = np.asarray(hi, np.int64).reshape(3)
    if np.any(hi <= lo):
        raise ValueError(f"empty cell box lo={lo.tolist()} hi={hi.tolist()}")
    if not isinstance(triangles, TriangleSet):
        raise ValueError("triangles must be a clipgi.voxels.geometry.TriangleSet")  # noqa: TRY004
    if triangles.vertices.ndim != 3 or triangles.vertices.shape[1:] != (3, 3):
        raise ValueError(f"triangles.vertices must be (T, 3, 3), got {triangles.vertices.shape}")
    if not np.all(np.isfinite(triangles.vertices)):
        raise ValueError("triangles.vertices contain NaN or Inf")
    shape = tuple((hi - lo).tolist())
    if buffers is None:
        buffers = SlabBuffers.empty(cascade, lo, shape, h)
    elif buffers.shape != shape or tuple(buffers.lo) != tuple(lo.tolist()):
        raise ValueError(f"buffers cover {buffers.lo} + {buffers.shape}, not {lo.tolist()} + {shape}")
    if triangles.count == 0:
        return buffers
    axis = int(np.argmax(hi - lo))
    n_chunks = int(min(hi[axis] - lo[axis], 4 * numba.get_num_threads()))
    chunk_bounds = np.linspace(lo[axis], hi[axis], n_chunks + 1).round().astype(np.int64)
    scratch = np.zeros((n_chunks, 3, MAX_POLY, 3), np.float64)
    t = triangles
    voxelize_kernel(np.ascontiguousarray(t.vertices, np.float64), t.material, t.uvs, t.mat_albedo, t.mat_emission,
                    t.mat_opacity, t.mat_cutoff, t.mat_texture, t.tex_pixels, t.tex_offsets, t.tex_sizes, h, lo, hi,
                    axis, chunk_bounds, scratch, buffers.coverage, buffers.area, buffers.albedo_sum,
                    buffers.emission_sum, buffers.normal_sum)
    return buffers


@pjit
def finalize_kernel(cov, area, albedo_sum, emission_sum, normal_sum, inv_h2, alpha, albedo, emission, normal):
    """finalize's per-voxel arithmetic (see there); writes alpha, albedo, emission, normal."""
    nx, ny, nz = cov.shape
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                c = cov[i, j, k]
                alpha[i, j, k] = max(min(c, 1.0), 1.0 / 255.0) if c > 0.0 else 0.0
                for ch in range(3):
                    emission[i, j, k, ch] = emission_sum[i, j, k, ch] * inv_h2
                a = area[i, j, k]
                if not a > 0.0:
                    for ch in range(3):
                        albedo[i, j, k, ch] = 0.0
                        normal[i, j, k, ch] = 0.0
                    continue
                for ch in range(3):
                    albedo[i, j, k, ch] = albedo_sum[i, j, k, ch] / a
                mx, my, mz = normal_sum[i, j, k, 0] / a, normal_sum[i, j, k, 1] / a, normal_sum[i, j, k, 2] / a
                if math.sqrt(mx * mx + my * my + mz * mz) >= 0.5:
                    normal[i, j, k, 0], normal[i, j, k, 1], normal[i, j, k, 2] = mx, my, mz
                else:  # the sheet axis: the first axis with the most |n| (as np.argmax)
                    ax = 0
                    for q in range(1, 3):
                        if normal_sum[i, j, k, 3 + q] > normal_sum[i, j, k, 3 + ax]:
                            ax = q
                    for q in range(3):
                        normal[i, j, k, q] = SHEET_WEAK_NORMAL if q == ax else 0.0


def finalize(buffers: SlabBuffers):
    """Per-voxel results of a slab: (alpha (S) float32 in [0, 1], albedo (S,3), emission_premult (S,3)
    W/(m^2 sr) = sum A e / h^2, normal (S,3): the area-weighted mean face normal when its length is >= 0.5,
    else the sheet axis at length SHEET_WEAK_NORMAL, zero where no surface).
    A voxel with any contact gets alpha >= 1/255.

    The mean normal is the area-weighted MEAN, not normalised: its length says how much the voxel's faces
    agree (1: one side). Where opposite faces of a sheet thinner than the voxel cancel (length < 0.5), it is
    the sheet's axis -- the axis with the most |n| -- at length SHEET_WEAK_NORMAL, which lighting reads as
    "two-sided along this axis" (clipgi.voxels.lighting)."""
    shape = buffers.coverage.shape
    alpha = np.empty(shape, np.float32)
    albedo = np.empty(shape + (3,), np.float32)
    emission = np.empty(shape + (3,), np.float32)
    normal = np.empty(shape + (3,), np.float32)
    finalize_kernel(buffers.coverage, buffers.area, buffers.albedo_sum, buffers.emission_sum, buffers.normal_sum,
                    1.0 / float(buffers.cell_size) ** 2, alpha, albedo, emission, normal)
    return alpha, albedo, emission, normal
