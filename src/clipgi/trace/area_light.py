"""Direct irradiance from area lights (emissive triangles, clipgi.scene.area_lights) with voxel shadows.

For a receiver at p with unit normal n and a triangle of radiance L on the emitting side,

    E = L * Omega * V,   Omega = 1/2 |sum_i acos(r_i . r_i+1) (n . (r_i x r_i+1) / |r_i x r_i+1|)|

Omega is Lambert's exact polygon formula (the cosine-weighted solid angle of the polygon, r_i = unit vectors
from p to the vertices of the triangle CLIPPED to the receiver's upper hemisphere n.(x - p) >= 0, so that
the part below the horizon counts nothing). V is the visibility as a ratio estimator over S shadow rays to
points q_j of the triangle (a rank-1 lattice, Cranley-Patterson shifted per receiver):

    V = sum_j w_j T_j / sum_j w_j,   w_j = max(0, n.d_j) max(0, -n_l.d_j) / |q_j - p|^2

with T_j the voxel transmittance (clipgi.trace.voxel_march.transmittance_ray) from the shadow-ray start s
(the receiver moved out of its own voxel by the caller) toward q_j, stopped ``backoff`` short of q_j
(the emitter's own voxel layer must not shadow it: ``layer_backoff``), h the finest voxel cell holding q_j. A fully lit or fully hidden receiver gets the exact Omega; noise is
confined to penumbrae. S = 0: no shadow rays (V = 1).

Layers: ``projected_solid_angle`` and ``area_light_irradiance`` (inner, scalars and arrays), the parallel
driver ``area_irradiance_many``, the public ``area_irradiance`` (validates, allocates).

Exact shadows (config.area_light_shadows = "triangles"): the same estimator with V_j from shadow rays against
the scene's real triangles (clipgi.trace.embree.TriangleOccluder) instead of the voxels, from p itself moved
``offset`` along n, stopped ``offset`` short of q_j. Embree is called between two kernels:
``shadow_ray_batch`` (per receiver and triangle: Omega, the S lattice rays and their weights w_j) and
``combine_shadowed`` (E = sum_k L_k Omega_k sum_j w_j V_j / sum_j w_j); ``area_irradiance_exact`` is the public
function.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit, pjit, prange
from ..clipmap import finest_cascade
from ..validation import check_points_directions
from .voxel_march import transmittance_ray

BACKOFF_COS_MIN = 0.25  # layer_backoff: rays more grazing than cos = 1/16 are cut at 16 layer depths
HORIZON_EPS = 1e-12  # m: vertices this close to the receiver's tangent plane count as on it
GOLDEN = 0.6180339887498949  # rank-1 lattice generator (Fibonacci lattice on the unit square)
FLOAT32_REL = 8.0 / (1 << 23)  # exact shadows: the offset grows by 8 float32 ulps of |p|
EXACT_RAY_CHUNK = 1 << 19  # area_irradiance_exact: shadow rays per Embree batch (bounded scratch memory)


@jit
def _lerp_to_plane(ax, ay, az, da, bx, by, bz, db):
    """The point where segment a -> b crosses the plane (da, db: signed heights of a and b)."""
    t = da / (da - db)
    return ax + t * (bx - ax), ay + t * (by - ay), az + t * (bz - az)


@jit
def _edge_term(ax, ay, az, bx, by, bz, nx, ny, nz):
    """acos(a.b) n.(a x b)/|a x b| for unit a, b (one edge of Lambert's formula)."""
    cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    ln = math.sqrt(cx * cx + cy * cy + cz * cz)
    if ln <= 1e-15:
        return 0.0
    d = min(max(ax * bx + ay * by + az * bz, -1.0), 1.0)
    return math.acos(d) * (nx * cx + ny * cy + nz * cz) / ln


@jit
def _emit(x, y, z, cnt, fx, fy, fz, qx, qy, qz, s, nx, ny, nz):
    """Append vertex (x, y, z) (relative to the receiver) to the clipped polygon streamed through Lambert's
    sum: normalise it, add the edge from the previous vertex. Returns the new state."""
    ln = math.sqrt(x * x + y * y + z * z)
    if ln > 0.0:
        x, y, z = x / ln, y / ln, z / ln
    if cnt == 0:
        fx, fy, fz = x, y, z
    else:
        s += _edge_term(qx, qy, qz, x, y, z, nx, ny, nz)
    return cnt + 1, fx, fy, fz, x, y, z, s


@jit
def projected_solid_angle(px, py, pz, nx, ny, nz, tri):
    """Omega (module docstring): the cosine-weighted solid angle of triangle tri (3, 3) seen from the receiver
    (p, n) -- the triangle clipped to the upper hemisphere (Sutherland-Hodgman against the tangent plane, at
    most 4 vertices, streamed without storing them), then Lambert's formula. E = L Omega for an unoccluded
    triangle of radiance L; Omega <= pi (a whole hemisphere)."""
    cnt = 0
    fx = fy = fz = qx = qy = qz = 0.0
    s = 0.0
    for i in range(3):
        j = (i + 1) % 3
        ax, ay, az = tri[i, 0] - px, tri[i, 1] - py, tri[i, 2] - pz
        bx, by, bz = tri[j, 0] - px, tri[j, 1] - py, tri[j, 2] - pz
        da = ax * nx + ay * ny + az * nz - HORIZON_EPS
        db = bx * nx + by * ny + bz * nz - HORIZON_EPS
        if da > 0.0:
            cnt, fx, fy, fz, qx, qy, qz, s = _emit(ax, ay, az, cnt, fx, fy, fz, qx, qy, qz, s, nx, ny, nz)
        if (da > 0.0) != (db > 0.0):
            x, y, z = _lerp_to_plane(ax, ay, az, da, bx, by, bz, db)
            cnt, fx, fy, fz, qx, qy, qz, s = _emit(x, y, z, cnt, fx, fy, fz, qx, qy, qz, s, nx, ny, nz)
    if cnt < 3:
        return 0.0
    s += _edge_term(qx, qy, qz, fx, fy, fz, nx, ny, nz)
    return 0.5 * abs(s)


@jit
def lattice_point(j, count, shift_u, shift_v):
    """Sample j of ``count`` on the unit square (rank-1 lattice + shift), folded onto the triangle's
    barycentric half (u + v <= 1)."""
    u = (j + 0.5) / count + shift_u
    v = j * GOLDEN + shift_v
    u -= math.floor(u)
    v -= math.floor(v)
    if u + v > 1.0:
        u, v = 1.0 - u, 1.0 - v
    return u, v


@jit
def hash_shift(ix, iy, iz):
    """Two pseudo-random numbers in [0, 1) from three integers (32-bit arithmetic, same in plain Python)."""
    h = (ix * 73856093) & 0xFFFFFFFF
    h ^= (iy * 19349663) & 0xFFFFFFFF
    h ^= (iz * 83492791) & 0xFFFFFFFF
    h = ((h ^ (h >> 16)) * 0x45D9F3B) & 0xFFFFFFFF
    h = ((h ^ (h >> 16)) * 0x45D9F3B) & 0xFFFFFFFF
    h ^= h >> 16
    g = ((h ^ 0x5BD1E995) * 0x27D4EB2D) & 0xFFFFFFFF
    g ^= g >> 15
    return h * (1.0 / 4294967296.0), g * (1.0 / 4294967296.0)


@jit
def layer_backoff(qx, qy, qz, dx, dy, dz, lnx, lny, lnz, h, bias_cells):
    """How far short of the light point q a shadow ray arriving along unit d must stop: the emitter lies
    inside a layer of opaque voxels one cell thick (its own, and a ceiling or wall it is mounted on), so the
    ray stops where it enters that layer -- the plane of q's cell boundary on the emitting side, across the
    light normal's dominant axis -- plus ``bias_cells`` cells, measured along the ray."""
    ax, ay, az = abs(lnx), abs(lny), abs(lnz)
    if ax >= ay and ax >= az:
        q, n, d = qx, lnx, dx
    elif ay >= az:
        q, n, d = qy, lny, dy
    else:
        q, n, d = qz, lnz, dz
    g = q / h
    # distance from q to its cell's face on the side the light faces (n > 0: the upper face)
    delta = (math.floor(g) + 1.0 - g) * h if n > 0.0 else (g - math.floor(g)) * h
    return (delta + bias_cells * h) / max(abs(d), BACKOFF_COS_MIN * 0.25)


@jit
def receiver_shift(px, py, pz, h):
    """The lattice shift of a receiver: hashed from its position in eighths of a voxel h (neighbouring pixels
    decorrelate; the same point always gets the same shift)."""
    return hash_shift(math.floor(px / h * 8.0), math.floor(py / h * 8.0), math.floor(pz / h * 8.0))


@jit
def light_sample(px, py, pz, nx, ny, nz, tri, lnx, lny, lnz, j, count, shift_u, shift_v):
    """Shadow-ray sample j of ``count`` on triangle tri (3, 3) seen from receiver p (unit normal n): the
    lattice point q and its weight w = max(0, n.d) max(0, -n_l.d) / |q - p|^2 (0: behind either side)."""
    u, v = lattice_point(j, count, shift_u, shift_v)
    qx = tri[0, 0] + u * (tri[1, 0] - tri[0, 0]) + v * (tri[2, 0] - tri[0, 0])
    qy = tri[0, 1] + u * (tri[1, 1] - tri[0, 1]) + v * (tri[2, 1] - tri[0, 1])
    qz = tri[0, 2] + u * (tri[1, 2] - tri[0, 2]) + v * (tri[2, 2] - tri[0, 2])
    dx, dy, dz = qx - px, qy - py, qz - pz
    d2 = dx * dx + dy * dy + dz * dz
    if d2 <= 0.0:
        return qx, qy, qz, 0.0
    d = math.sqrt(d2)
    cos_p = (nx * dx + ny * dy + nz * dz) / d
    cos_l = -(lnx * dx + lny * dy + lnz * dz) / d
    if cos_p <= 0.0 or cos_l <= 0.0:
        return qx, qy, qz, 0.0
    return qx, qy, qz, cos_p * cos_l / d2


@jit
def area_light_irradiance(px, py, pz, nx, ny, nz, sx, sy, sz, c, tri_v, tri_n, tri_l, shadow_rays, shift_u, shift_v,
                          alpha, origins, cell_sizes, res, cutoff, backoff_cells):
    """Direct irradiance (RGB, W/m^2) at receiver p (unit normal n) from every area light, shadow rays from s
    (start cascade c; c < 0: no voxels, V = 1)."""
    er = eg = eb = 0.0
    for k in range(tri_v.shape[0]):
        lnx, lny, lnz = tri_n[k, 0], tri_n[k, 1], tri_n[k, 2]
        # one-sided: the receiver must be in front of the emitter
        if (px - tri_v[k, 0, 0]) * lnx + (py - tri_v[k, 0, 1]) * lny + (pz - tri_v[k, 0, 2]) * lnz <= 0.0:
            continue
        f = projected_solid_angle(px, py, pz, nx, ny, nz, tri_v[k])
        if f <= 0.0:
            continue
        vis = 1.0
        if shadow_rays > 0 and c >= 0:
            wsum = 0.0
            vsum = 0.0
            for j in range(shadow_rays):
                qx, qy, qz, w = light_sample(px, py, pz, nx, ny, nz, tri_v[k], lnx, lny, lnz, j, shadow_rays, shift_u,
                                             shift_v)
                if w <= 0.0:
                    continue
                tx, ty, tz = qx - sx, qy - sy, qz - sz
                ts = math.sqrt(tx * tx + ty * ty + tz * tz)
                cq = finest_cascade(qx, qy, qz, origins, cell_sizes, res, 0.0)
                hq = cell_sizes[max(cq, c)] if cq >= 0 else cell_sizes[origins.shape[0] - 1]
                t_max = ts - layer_backoff(qx, qy, qz, tx / ts, ty / ts, tz / ts, lnx, lny, lnz, hq, backoff_cells)
                tj = 1.0
                if t_max > 0.0 and ts > 0.0:
                    tj = transmittance_ray(sx, sy, sz, tx / ts, ty / ts, tz / ts, t_max, alpha, origins, cell_sizes,
                                           res, cutoff, c)
                wsum += w
                vsum += w * tj
            if wsum > 0.0:
                vis = vsum / wsum
        er += tri_l[k, 0] * f * vis
        eg += tri_l[k, 1] * f * vis
        eb += tri_l[k, 2] * f * vis
    return er, eg, eb


@pjit
def area_irradiance_many(points, normals, starts, tri_v, tri_n, tri_l, shadow_rays, alpha, origins, cell_sizes, res,
                         cutoff, backoff_cells, out):
    """out[i] += direct area-light irradiance at points[i] (unit normals[i]), shadow rays from starts[i]."""
    for i in prange(points.shape[0]):
        sx, sy, sz = starts[i, 0], starts[i, 1], starts[i, 2]
        c = finest_cascade(sx, sy, sz, origins, cell_sizes, res, 0.0)
        h = cell_sizes[max(c, 0)]
        su, sv = receiver_shift(points[i, 0], points[i, 1], points[i, 2], h)
        r, g, b = area_light_irradiance(points[i, 0], points[i, 1], points[i, 2], normals[i, 0], normals[i, 1],
                                        normals[i, 2], sx, sy, sz, c, tri_v, tri_n, tri_l, shadow_rays, su, sv, alpha,
                                        origins, cell_sizes, res, cutoff, backoff_cells)
        out[i, 0] += r
        out[i, 1] += g
        out[i, 2] += b


def area_irradiance(lights, points, normals, voxels=None, starts=None, shadow_rays: int = 16,
                    backoff_cells: float = 1.0, transmittance_cutoff: float = 0.05) -> np.ndarray:
    """Direct irradiance (N, 3) float64 from ``lights`` (clipgi.scene.area_lights.AreaLights) at world
    ``points`` with ``normals``. ``voxels``: a VoxelVolume for shadows (None: unshadowed); ``starts``: where
    each point's shadow rays start (default: the points themselves -- pass points moved off their surface)."""
    p, n = check_points_directions(points, normals, ("points", "normals"))
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    s = p if starts is None else np.ascontiguousarray(starts, np.float64)
    if s.shape != p.shape:
        raise ValueError(f"starts must have shape {p.shape}, got {s.shape}")
    out = np.zeros((len(p), 3))
    if lights.count == 0 or len(p) == 0:
        return out
    if voxels is None:
        alpha = np.zeros((1, 2, 2, 2), np.uint8)
        origins, cell_sizes, res = np.full((1, 3), 1 << 40, np.int64), np.ones(1), np.full(3, 2, np.int64)
        shadow_rays = 0
    else:
        _, alpha, origins, cell_sizes, res = voxels.kernel_args()
    area_irradiance_many(p, n, s, lights.vertices, lights.normal, lights.radiance, int(shadow_rays), alpha, origins,
                         cell_sizes, res, float(transmittance_cutoff), float(backoff_cells), out)
    return out


# -- exact shadows: rays for Embree, then the ratio estimator ------------------------------------------------
@jit
def _receiver_rays(i, px, py, pz, nx, ny, nz, tri_v, tri_n, shadow_rays, shift_u, shift_v, offset, omega, ray_o,
                   ray_d, ray_t, ray_w):
    """Fill receiver i's rows: omega[i, k] and, for ray r = (i * T + k) * S + j, origin, unit direction,
    length and weight w_j (0 and length 0 where q_j is behind the receiver or the emitter)."""
    n_tri = tri_v.shape[0]
    offset = offset + FLOAT32_REL * max(abs(px), abs(py), abs(pz))  # g-buffer positions are float32
    ox, oy, oz = px + offset * nx, py + offset * ny, pz + offset * nz
    for k in range(n_tri):
        lnx, lny, lnz = tri_n[k, 0], tri_n[k, 1], tri_n[k, 2]
        front = (px - tri_v[k, 0, 0]) * lnx + (py - tri_v[k, 0, 1]) * lny + (pz - tri_v[k, 0, 2]) * lnz > 0.0
        f = projected_solid_angle(px, py, pz, nx, ny, nz, tri_v[k]) if front else 0.0
        omega[i, k] = f
        for j in range(shadow_rays):
            r = (i * n_tri + k) * shadow_rays + j
            ray_o[r, 0], ray_o[r, 1], ray_o[r, 2] = ox, oy, oz
            ray_d[r, 0], ray_d[r, 1], ray_d[r, 2] = 0.0, 0.0, 1.0
            ray_t[r] = 0.0
            ray_w[r] = 0.0
            if f <= 0.0:
                continue
            qx, qy, qz, w = light_sample(px, py, pz, nx, ny, nz, tri_v[k], lnx, lny, lnz, j, shadow_rays, shift_u,
                                         shift_v)
            if w <= 0.0:
                continue
            ray_w[r] = w
            tx, ty, tz = qx - ox, qy - oy, qz - oz
            ts = math.sqrt(tx * tx + ty * ty + tz * tz)
            if ts <= 2.0 * offset:
                continue  # the light point touches the receiver: nothing can come between them
            ray_d[r, 0], ray_d[r, 1], ray_d[r, 2] = tx / ts, ty / ts, tz / ts
            ray_t[r] = ts - offset


@pjit
def shadow_ray_batch(points, normals, tri_v, tri_n, shadow_rays, shift_cell, offset, omega, ray_o, ray_d, ray_t,
                     ray_w):
    """Parallel driver of ``_receiver_rays`` (lattice shift hashed from each point in eighths of shift_cell)."""
    for i in prange(points.shape[0]):
        su, sv = receiver_shift(points[i, 0], points[i, 1], points[i, 2], shift_cell)
        _receiver_rays(i, points[i, 0], points[i, 1], points[i, 2], normals[i, 0], normals[i, 1], normals[i, 2],
                       tri_v, tri_n, shadow_rays, su, sv, offset, omega, ray_o, ray_d, ray_t, ray_w)


@pjit
def combine_shadowed(omega, ray_w, occluded, tri_l, shadow_rays, out):
    """out[i] = sum_k L_k omega[i, k] V_ik, V_ik = sum_j w_j (1 - occluded_j) / sum_j w_j (1 without rays)."""
    n_tri = omega.shape[1]
    for i in prange(omega.shape[0]):
        er = eg = eb = 0.0
        for k in range(n_tri):
            f = omega[i, k]
            if f <= 0.0:
                continue
            vis = 1.0
            wsum = 0.0
            vsum = 0.0
            for j in range(shadow_rays):
                r = (i * n_tri + k) * shadow_rays + j
                wsum += ray_w[r]
                if not occluded[r]:
                    vsum += ray_w[r]
            if wsum > 0.0:
                vis = vsum / wsum
            er += tri_l[k, 0] * f * vis
            eg += tri_l[k, 1] * f * vis
            eb += tri_l[k, 2] * f * vis
        out[i, 0], out[i, 1], out[i, 2] = er, eg, eb


def area_irradiance_exact(lights, points, normals, occluder, shadow_rays: int = 8, offset: float = 1e-4,
                          shift_cell: float = 0.25, starts=None) -> np.ndarray:
    """Direct irradiance (N, 3) float64 from ``lights`` at world ``points`` (on surfaces with ``normals``) with
    shadow rays against real triangles: ``occluder`` a clipgi.trace.embree.TriangleOccluder (None: unshadowed).
    ``offset`` (m): the rays start this far along n and stop this far short of the light; ``shift_cell``: the
    lattice shift is hashed per eighth of this length (the finest voxel, as the voxel variant). ``starts`` (N, 3):
    the shadow rays start there instead, toward the same lattice points (a voxel: its centre is the receiver, the
    rays leave from outside its cube, as in the voxel variant)."""
    p, n = check_points_directions(points, normals, ("points", "normals"))
    st = None if starts is None else np.asarray(starts, np.float64).reshape(p.shape)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    out = np.zeros((len(p), 3))
    if lights.count == 0 or len(p) == 0:
        return out
    s = int(shadow_rays) if occluder is not None else 0
    if s < 0:
        raise ValueError(f"shadow_rays must be >= 0, got {shadow_rays}")
    if not (offset >= 0 and shift_cell > 0):
        raise ValueError(f"offset must be >= 0 and shift_cell > 0, got {offset}, {shift_cell}")
    step = max(1, EXACT_RAY_CHUNK // max(lights.count * s, 1))  # bounded scratch: ~EXACT_RAY_CHUNK rays a batch
    for a in range(0, len(p), step):
        pc, nc = p[a:a + step], n[a:a + step]
        omega = np.zeros((len(pc), lights.count))
        m = len(pc) * lights.count * s
        # float32 rays: what Embree takes (TriangleOccluder would convert them)
        ray_o, ray_d = np.zeros((m, 3), np.float32), np.zeros((m, 3), np.float32)
        ray_t, ray_w = np.zeros(m, np.float32), np.zeros(m)
        shadow_ray_batch(pc, nc, lights.vertices, lights.normal, s, float(shift_cell), float(offset), omega, ray_o,
                         ray_d, ray_t, ray_w)
        if st is not None and m:  # the same lattice points q = o + d (t + offset), seen from the given starts
            q = ray_o + ray_d * (ray_t + offset)[:, None]
            o = np.repeat(st[a:a + step], lights.count * s, axis=0)
            dq = q - o
            ln = np.linalg.norm(dq, axis=1)
            ray_o = o.astype(np.float32)
            ray_d = (dq / np.maximum(ln, 1e-12)[:, None]).astype(np.float32)
            ray_t = np.where(ray_t > 0, ln - offset, 0.0).astype(np.float32)
        occluded = occluder.occluded(ray_o, ray_d, ray_t) if m else np.zeros(0, bool)
        combine_shadowed(omega, ray_w, occluded, lights.radiance, s, out[a:a + step])
    return out
