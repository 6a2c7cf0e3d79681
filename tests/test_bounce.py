"""The bounce at a probe ray's hit (config.bounce_at_hit, clipgi.probes.bounce) and the exact-hit shading
(clipgi.probes.hits) against plain-NumPy references of the same names, written from the kernels' docstrings;
then the recurrence end to end: a furnace box whose unseen wall gains bounces without being seen."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

import clipgi
from clipgi.clipmap import Clipmap
from clipgi.packing import (
    SHEET_DARK_PROBES,
    encode_albedo_array,
    encode_rgb9e5_array,
    get_sheet_dark,
    put_sheet_dark,
)
from clipgi.probes import bounce as bounce_mod
from clipgi.probes import hits as hits_mod
from clipgi.probes.nudge import NUDGE_DIRECTIONS, NUDGE_MAX_STEPS, NUDGE_STEP_VOXELS
from clipgi.probes.sampling import SOLID_ALPHA8
from clipgi.probes.volume import WEIGHT_BURIED, WEIGHT_EMPTY
from clipgi.scenes.shapes import box

TALLY: Counter = Counter()  # what the face_irradiance reference decided, per branch (coverage of the random cases)

NUDGE_MIN = 0.25  # config.probe_nudge_min_voxels
NORMAL_BIAS = 0.2  # config.normal_bias_cells
MAX_CODE = 1 + 26 * NUDGE_MAX_STEPS - 1  # the largest nudge code (direction 25, step 7)
SKY = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0], [10.0, 11.0, 12.0], [13.0, 14.0, 15.0],
                [16.0, 17.0, 18.0]])  # a distinct open-sky value per face


# ---- NumPy references --------------------------------------------------------------------------------------
def _rgb9e5(v):
    """RGB9E5 decode: three 9-bit mantissas times 2^(exponent - 15 - 9)."""
    v = int(v)
    return np.array([v & 511, (v >> 9) & 511, (v >> 18) & 511], np.float64) * 2.0 ** ((v >> 27) - 24)


def finest_cascade(p, origins, cell_sizes, res, start=0):
    """Finest cascade >= start whose box holds p; -1 if none."""
    for c in range(max(start, 0), len(origins)):
        g = p / cell_sizes[c] - origins[c]
        if np.all(g >= 0) and np.all(g < res):
            return c
    return -1


def nudged_position(p, code, start, v_origins, v_cell_sizes, v_res, nudge_min, nudge_dirs):
    """Where a probe at p with nudge code ``code`` starts its rays (clipgi.probes.nudge)."""
    if code == 0:
        return p
    vc = finest_cascade(p, v_origins, v_cell_sizes, v_res, start)
    if vc < 0:
        return p
    j, k = divmod(int(code) - 1, NUDGE_MAX_STEPS)
    return p + nudge_dirs[j] * ((nudge_min + k * NUDGE_STEP_VOXELS) * v_cell_sizes[vc])


def _axis_blocked(q, axis, target, vc, alpha, v_origins, v_cell_sizes, v_res):
    """A solid voxel of cascade vc among those after q's own up to target's along ``axis``; a walk that leaves
    the box finds nothing more."""
    h = v_cell_sizes[vc]
    w = np.floor(q / h).astype(np.int64)
    w1 = math.floor(target / h)
    step = 1 if w1 > w[axis] else -1
    while w[axis] != w1:
        w[axis] += step
        if np.any(w < v_origins[vc]) or np.any(w >= v_origins[vc] + v_res):
            return False
        if alpha[(vc, *np.mod(w, v_res))] >= SOLID_ALPHA8:
            return True
    return False


def face_irradiance(x, y, z, face, *args):
    """NumPy reference of clipgi.probes.bounce.face_irradiance, probe by probe from the module docstring."""
    return face_irradiance_depth(x, y, z, 0.0, face, *args)


def face_irradiance_depth(x, y, z, depth, face, faces, weight, nudge, origins, cell_sizes, res, sky_cube, normal_bias,
                          alpha, v_origins, v_cell_sizes, v_res, nudge_min, nudge_dirs):
    """NumPy reference of clipgi.probes.bounce.face_irradiance_depth: face_irradiance of the point ``depth`` behind
    the face centre (x, y, z) -- the trilinear point and the plane there, the cross test from the face's."""
    f0 = np.array([x, y, z], np.float64)
    axis, sign = face // 2, (1.0 if face % 2 == 0 else -1.0)
    n = np.zeros(3)
    n[axis] = sign
    p = f0 - n * depth
    vc = finest_cascade(f0, v_origins, v_cell_sizes, v_res)
    q = f0
    if vc >= 0:  # the centre of the voxel in front of the face
        q = f0 + n * (0.5 * v_cell_sizes[vc])
        vc = finest_cascade(q, v_origins, v_cell_sizes, v_res)
    for c in range(len(origins)):
        h = cell_sizes[c]
        g = p / h - origins[c] - 0.5 + n * normal_bias  # the biased point, cell-centre coordinates
        if not (np.all(g >= 0.0) and np.all(g < res - 1.0)):  # its trilinear cell is not inside the box
            continue
        i0 = np.floor(g).astype(np.int64)
        f = g - i0
        acc, wsum = np.zeros(3), 0.0
        for corner in range(8):
            d = np.array([corner & 1, (corner >> 1) & 1, (corner >> 2) & 1])
            w = np.prod(np.where(d == 1, f, 1.0 - f))
            if w <= 0.0:
                continue
            cell = origins[c] + i0 + d  # world cell of the probe
            s = (c, *np.mod(cell, res))
            if weight[s] in (WEIGHT_EMPTY, WEIGHT_BURIED):
                continue
            centre = (cell + 0.5) * h
            target = centre if vc < 0 else nudged_position(centre, nudge[s], min(c, len(v_origins) - 1),
                                                           v_origins, v_cell_sizes, v_res, nudge_min, nudge_dirs)
            nudged = "nudged" if target is not centre else "centre"
            if (target[axis] - p[axis]) * sign < 0.0:  # behind the face's plane
                TALLY[f"{nudged} behind"] += 1
                continue
            if vc >= 0 and any(_axis_blocked(q, a, target[a], vc, alpha, v_origins, v_cell_sizes, v_res)
                               for a in range(3)):  # a solid voxel in the way on some axis
                TALLY[f"{nudged} blocked"] += 1
                continue
            TALLY[f"{nudged} kept"] += 1
            acc += w * _rgb9e5(faces[s][face])
            wsum += w
        return acc / wsum if wsum > 0.0 else np.zeros(3)  # never a coarser cascade
    return np.asarray(sky_cube[face], np.float64)


def bounce_radiance(ox, oy, oz, dx, dy, dz, ar, ag, ab, t_face, face, start, *volume_args):
    """NumPy reference of clipgi.probes.bounce.bounce_radiance (without its cache): A / pi x E at the centre of
    the voxel face the ray entered at o + t_face d (the voxel just behind the face, in the finest voxel cascade
    >= start that holds the point)."""
    a = np.array([ar, ag, ab])
    if face < 0 or not np.any(a > 0):
        return np.zeros(3)
    p = np.array([ox, oy, oz]) + np.array([dx, dy, dz]) * t_face
    v_origins, v_cell_sizes, v_res = volume_args[9], volume_args[10], volume_args[11]
    vc = next((c for c in range(max(start, 0), len(v_origins))
               if np.all((p / v_cell_sizes[c] - v_origins[c] >= 0) & (p / v_cell_sizes[c] - v_origins[c] < v_res))),
              -1)
    if vc < 0:
        return np.zeros(3)
    h = v_cell_sizes[vc]
    axis, sign = face >> 1, (1.0 if face % 2 == 0 else -1.0)
    q = p.copy()
    q[axis] -= 1e-3 * h * sign
    centre = (np.floor(q / h) + 0.5) * h
    centre[axis] += 0.5 * h * sign
    return a / math.pi * face_irradiance(*centre, face, *volume_args)


def bounce_cache_args():
    from clipgi.probes.bounce import bounce_cache

    return (*bounce_cache(1), 0)


def _albedo(v):
    """The voxels' albedo word: top bit 0: sqrt-curve r5 g5 b5; 1: a sheet's face (3 bits) and r4 g4 b4."""
    v = int(v)
    if v >> 15:
        return np.array([(v >> 8) & 15, (v >> 4) & 15, v & 15], np.float64) ** 2 / 15.0**2
    return np.array([(v >> 10) & 31, (v >> 5) & 31, v & 31], np.float64) ** 2 / 31.0**2


FACE_NORMALS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], np.float64)


def _sheet_face(v):
    """The face (0..5: +x, -x, +y, -y, +z, -z) a sheet voxel's radiance belongs to; -1: a plain voxel."""
    v = int(v)
    return (v >> 12) & 7 if v >> 15 else -1


def _sheet_dark_twin(table, flat):
    """NumPy reference of clipgi.packing.get_sheet_dark, decoded: the RGB stored for voxel ``flat`` or None (its
    home slot and the next SHEET_DARK_PROBES - 1, up to the first empty one)."""
    home = ((flat * 0x9E3779B1) >> 12) & (len(table) - 1)
    for q in range(SHEET_DARK_PROBES):
        w = int(table[(home + q) % len(table)])
        if (w >> 32) == flat + 1:
            return _rgb9e5(np.uint32(w & 0xFFFFFFFF))
        if w == 0:
            return None
    return None


def _solid_twin(u, vc, alpha, v_origins, v_res):
    """NumPy reference of clipgi.probes.hits._solid: world voxel u of cascade vc inside its box and solid."""
    return bool(np.all((u >= v_origins[vc]) & (u < v_origins[vc] + v_res)) and alpha[(vc, *np.mod(u, v_res))] >= SOLID_ALPHA8)


def _walk_back(p, b, w, vc, alpha, v_origins, v_cell_sizes, v_res, t_limit=math.inf):
    """NumPy reference of clipgi.probes.hits._walk_back: from p (in solid voxel w) along b over solid voxels, the
    last solid one before an empty one; None after HIDDEN_WALK_CELLS steps in solid voxels; the voxel the walk is
    in when its next face lies at or beyond t_limit (the ray's origin is in it). The next face on each axis is at
    distance (boundary - p_a) / b_a; the smallest is crossed (x before y before z on ties)."""
    h = v_cell_sizes[vc]
    w = w.copy()
    with np.errstate(divide="ignore"):
        t = np.where(b != 0, ((w + (b > 0)) * h - p) / np.where(b != 0, b, 1.0), np.inf)
        dt = np.where(b != 0, h / np.abs(np.where(b != 0, b, 1.0)), np.inf)
    for _ in range(hits_mod.HIDDEN_WALK_CELLS):
        if t.min() >= t_limit:
            return w
        a = int(np.argmin(t))  # first minimum: the kernel's tie order
        u = w.copy()
        u[a] += 1 if b[a] > 0 else -1
        t[a] += dt[a]
        if not _solid_twin(u, vc, alpha, v_origins, v_res):
            return w
        w = u
    return None


def hit_radiance(x, y, z, dx, dy, dz, gx, gy, gz, start, faces, weight, nudge, p_origins, p_cell_sizes, p_res,
                 radiance, alpha, albedo, v_origins, v_cell_sizes, v_res, sky_cube, normal_bias, nudge_min,
                 nudge_dirs, sheet_dark):
    """NumPy reference of clipgi.probes.hits.hit_radiance: L_direct(v) + rho(v) / pi x sum_a n_a^2 E_face."""
    p, d, g = np.array([x, y, z]), np.array([dx, dy, dz]), np.array([gx, gy, gz], np.float64)
    ln = np.linalg.norm(g)
    if not ln > 0:
        return np.zeros(3)
    n = g / ln
    if np.dot(n, d) > 0:
        n = -n  # the side the ray came from
    vc = finest_cascade(p, v_origins, v_cell_sizes, v_res, start)
    if vc < 0:
        return np.zeros(3)
    s = None
    for push in (hits_mod.SURFACE_HAIR_CELLS, hits_mod.SURFACE_PUSH_CELLS):
        w = np.floor((p - n * (v_cell_sizes[vc] * push)) / v_cell_sizes[vc]).astype(np.int64)
        if np.any(w < v_origins[vc]) or np.any(w >= v_origins[vc] + v_res):
            break  # the pushed point left the hit's cascade: no voxel of it holds the surface
        if alpha[(vc, *np.mod(w, v_res))] != 0:
            s = (vc, *np.mod(w, v_res))
            break
    if s is None:
        return np.zeros(3)
    ax = int(np.argmax(np.abs(n)))  # hidden: the voxel across the face along the normal's largest axis is solid
    u = w.copy()
    u[ax] += 1 if n[ax] >= 0 else -1
    if vc < hits_mod.HIDDEN_HIT_CASCADES and _solid_twin(u, vc, alpha, v_origins, v_res):
        w = _walk_back(p, -d, w, vc, alpha, v_origins, v_cell_sizes, v_res)  # lit from where a voxel ray stops
        if w is None:
            return np.zeros(3)
        s = (vc, *np.mod(w, v_res))
    hv = v_cell_sizes[vc]
    direct = _rgb9e5(radiance[s]) / (alpha[s] / 255.0)
    if _sheet_face(albedo[s]) >= 0 and np.dot(FACE_NORMALS[_sheet_face(albedo[s])], n) <= 0:
        direct = _sheet_dark_twin(sheet_dark, int(np.ravel_multi_index(s, alpha.shape)))  # the other face's
        direct = np.zeros(3) if direct is None else direct / (alpha[s] / 255.0)  # light: the darker-face table
    e = np.zeros(3)
    for a in range(3):
        if n[a] ** 2 < 1e-6:
            continue
        u = w.copy()
        u[a] += 1 if n[a] >= 0 else -1  # the voxel across that face: solid -> no bounce from it
        if vc < hits_mod.HIDDEN_HIT_CASCADES and _solid_twin(u, vc, alpha, v_origins, v_res):  # finest only
            continue
        q = (w + 0.5) * hv  # the centre of the surface voxel's face that n_a points through (as face_centre
        q[a] += 0.5 * hv * (1.0 if n[a] >= 0 else -1.0)  # rounds it: the point lies on a voxel boundary)
        # read at the hit's depth behind that face, in DEPTH_LEVELS steps (the first: on the face itself)
        level = min(max(int((q[a] - p[a]) * (1.0 if n[a] >= 0 else -1.0) / hv * hits_mod.DEPTH_LEVELS), 0),
                    hits_mod.DEPTH_LEVELS - 1)
        depth = (level + 0.5) / hits_mod.DEPTH_LEVELS * hv if level > 0 else 0.0
        TALLY[f"hit depth level {'0' if level == 0 else '>0'}"] += 1
        e += n[a] ** 2 * face_irradiance_depth(*q, depth, 2 * a + (0 if n[a] >= 0 else 1), faces, weight, nudge,
                                               p_origins, p_cell_sizes, p_res, sky_cube, normal_bias, alpha,
                                               v_origins, v_cell_sizes, v_res, nudge_min, nudge_dirs)
    return direct + _albedo(albedo[s]) / math.pi * e


# ---- worlds ------------------------------------------------------------------------------------------------
class World:
    """A probe volume and a voxel scene as the kernels take them (2 cascades each, toroidal storage)."""

    def __init__(self, p_cell, v_cell, centre, p_res=(8, 4, 8), v_res=(16, 8, 16)):
        self.pcm = Clipmap(p_res, p_cell, 2, 3)
        self.pcm.recenter(centre)
        self.vcm = Clipmap(v_res, v_cell, 2, 3)
        self.vcm.recenter(centre)
        self.faces = np.zeros((2, *p_res, 6), np.uint32)
        self.weight = np.full((2, *p_res), 3, np.uint8)
        self.nudge = np.zeros((2, *p_res), np.uint8)
        self.alpha = np.zeros((2, *v_res), np.uint8)
        self.sheet_dark = np.zeros(64, np.uint64)  # the sheets' darker faces (empty unless a test stores some)
        self.radiance = np.zeros((2, *v_res), np.uint32)
        self.albedo = np.zeros((2, *v_res), np.uint16)

    def fill(self, inside, alpha8=255):
        """alpha8 in every voxel (every cascade) whose centre satisfies inside(points (..., 3))."""
        o, _, r = self.vcm.kernel_args()
        for c in range(2):
            m = inside(self.vcm.cell_centers(c, o[c], o[c] + r))
            ix = np.ix_(*[np.mod(np.arange(o[c, a], o[c, a] + r[a]), r[a]) for a in range(3)])
            a_c = self.alpha[c][ix]
            a_c[m] = alpha8
            self.alpha[c][ix] = a_c

    def probe_values(self, fn):
        """faces[c, s, f] = fn(c, world cell (3,), f) -> rgb."""
        o, _, r = self.pcm.kernel_args()
        for c in range(2):
            for s in np.ndindex(*r):
                w = o[c] + np.mod(np.array(s) - o[c], r)
                for f in range(6):
                    self.faces[(c, *s, f)] = encode_rgb9e5_array(np.asarray(fn(c, w, f), np.float64))

    def args(self):
        po, ph, pr = self.pcm.kernel_args()
        vo, vh, vr = self.vcm.kernel_args()
        return (self.faces, self.weight, self.nudge, po, ph, pr, SKY, NORMAL_BIAS, self.alpha, vo, vh, vr,
                NUDGE_MIN, NUDGE_DIRECTIONS)


def random_world(seed, p_cell, v_cell):
    """Random probes (values, EMPTY / BURIED / valid weights, nudge codes) over a voxel scene of solid walls
    (one voxel thick, across x and z, a floor) and random clutter of partial and solid voxels."""
    rng = np.random.default_rng(seed)
    wd = World(p_cell, v_cell, rng.uniform(-3, 3, 3))
    lo, hi = wd.vcm.bounds(0)
    xw, zw, yf = rng.uniform(lo, hi)
    wd.fill(lambda q: np.abs(q[..., 0] - xw) < 0.5 * v_cell)
    wd.fill(lambda q: (np.abs(q[..., 2] - zw) < 0.5 * v_cell) & (q[..., 1] > yf))
    wd.fill(lambda q: q[..., 1] < yf)
    clutter = rng.random(wd.alpha.shape) < 0.04
    wd.alpha[clutter] = rng.choice([40, SOLID_ALPHA8 - 1, SOLID_ALPHA8, 200, 255], clutter.sum())
    wd.faces[:] = encode_rgb9e5_array(rng.uniform(0, 4, wd.faces.shape + (3,)))
    wd.weight[:] = rng.choice([WEIGHT_EMPTY, 3, 3, 3, 200, WEIGHT_BURIED, 255], wd.weight.shape)
    wd.nudge[:] = np.where(rng.random(wd.nudge.shape) < 0.25, rng.integers(1, MAX_CODE + 1, wd.nudge.shape), 0)
    return wd, rng


def random_points(wd, rng, n):
    """Points over (and a little beyond) the coarsest probe cascade, half of them denser around cascade 0 --
    and half of all snapped onto a voxel face along the axis of their face (where the march puts a bounce)."""
    lo1, hi1 = wd.pcm.bounds(1)
    lo0, hi0 = wd.pcm.bounds(0)
    pts = np.concatenate([rng.uniform(lo1 - 0.5, hi1 + 0.5, (n // 2, 3)),
                          rng.uniform(lo0 - 0.3, hi0 + 0.3, (n - n // 2, 3))])
    face = rng.integers(0, 6, n)
    h = wd.vcm.cell_sizes[rng.integers(0, 2, n)]
    snap = rng.random(n) < 0.5
    ax = face // 2
    k = np.arange(n)
    pts[k[snap], ax[snap]] = np.round(pts[k[snap], ax[snap]] / h[snap]) * h[snap]
    return pts, face


def kernel_face(wd, p, face):
    return np.array(bounce_mod.face_irradiance(*map(float, p), int(face), *wd.args()))


def reference_face(wd, p, face):
    return face_irradiance(*p, int(face), *wd.args())


# ---- face_irradiance -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("cells", [(0.5, 0.25), (0.45, 0.25)], ids=["probe-on-voxel-faces", "unaligned"])
@pytest.mark.parametrize("seed", range(2))
def test_face_irradiance_matches_reference_on_random_worlds(seed, cells):
    """Random points and faces over random probe volumes and voxel walls: kernel = twin. The twin sums the same
    decoded RGB9E5 values with the same trilinear weights (float64), so they agree to rounding (1e-9); every
    branch is exercised (sky, an empty front: 0, probes left out by the plane and the cross tests)."""
    wd, rng = random_world(seed, *cells)
    pts, face = random_points(wd, rng, 240)
    got = np.array([kernel_face(wd, p, f) for p, f in zip(pts, face)])
    TALLY.clear()
    want = np.array([reference_face(wd, p, f) for p, f in zip(pts, face)])
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
    sky = np.all(got == SKY[face], axis=1)
    zero = np.all(got == 0.0, axis=1)
    print(f"seed {seed} cells {cells}: {sky.sum()} sky, {zero.sum()} zero, {len(got) - sky.sum() - zero.sum()} "
          f"blended of {len(got)}; probes {dict(TALLY)}")
    assert all(TALLY[f"{k} {v}"] >= 5 for k in ("centre", "nudged") for v in ("behind", "blocked", "kept"))
    assert sky.sum() >= 10 and zero.sum() >= 3 and (~sky & ~zero).sum() >= 40


@pytest.mark.parametrize("seed", range(2))
def test_face_irradiance_depth_matches_reference_on_random_worlds(seed):
    """face_irradiance_depth (the exact hits' read at the real surface's depth behind a voxel face): random
    points, faces and depths up to a voxel over random worlds, kernel = twin; depth 0 is face_irradiance itself,
    and some reads change with the depth (the trilinear point and the plane move, the cross test does not)."""
    wd, rng = random_world(seed, 0.45, 0.25)
    pts, face = random_points(wd, rng, 400)
    depth = rng.uniform(0.0, 0.25, len(pts))
    depth[:20] = 0.0
    changed = 0
    for p, f, dep in zip(pts, face, depth):
        got = np.array(bounce_mod.face_irradiance_depth(*map(float, p), float(dep), int(f), *wd.args()))
        np.testing.assert_allclose(got, face_irradiance_depth(*p, dep, int(f), *wd.args()), rtol=1e-9, atol=1e-12)
        flat = kernel_face(wd, p, f)
        if dep == 0.0:
            assert np.array_equal(got, flat)
        changed += not np.allclose(got, flat)
    print(f"seed {seed}: {changed} of {len(pts)} reads change with the depth")
    assert changed >= 25


def test_face_irradiance_matches_reference_on_voxel_faces_and_probe_planes():
    """150 points of the 1/8 m lattice over cascade 0 (on voxel faces and probe planes of a 0.25 m / 0.5 m world,
    exactly representable, so the ties -- a probe exactly on the face's plane, a probe centre or a walk's target on
    a voxel face -- are decided the same way by both), for all six faces. (The border ties: the next tests.)"""
    wd, rng = random_world(7, 0.5, 0.25)
    lo, hi = wd.pcm.bounds(0)
    lattice = np.stack(np.meshgrid(*[np.arange(lo[a] - 0.25, hi[a] + 0.25, 0.125) for a in range(3)],
                                   indexing="ij"), -1).reshape(-1, 3)
    pts = lattice[rng.choice(len(lattice), 150, replace=False)]
    for p in pts:
        for f in range(6):
            np.testing.assert_allclose(kernel_face(wd, p, f), reference_face(wd, p, f), rtol=1e-9, atol=1e-12)


def corner_world():
    """Recentred on the origin: probe cascade 0 holds x, z in [-2, 2), y in [-1, 1), probe centres at
    0.25 + 0.5 k; voxels of 0.125 m; a floor (solid below y = 0); probe values that name their world cell."""
    wd = World(0.5, 0.125, (0.0, 0.0, 0.0), v_res=(32, 16, 32))
    wd.fill(lambda q: q[..., 1] < 0.0)
    wd.probe_values(lambda c, w, f: (10.0 * c + 1.0 + 0.125 * (w[0] + 4), 1.0 + 0.125 * (w[1] + 4),
                                     1.0 + 0.125 * (w[2] + 4)))
    return wd


def probe_value(wd, c, local, face):
    """Decoded face of cascade c's probe at ``local`` cell (relative to the cascade's origin)."""
    return _rgb9e5(wd.faces[probe_slot(wd, c, local)][face])


def probe_slot(wd, c, local):
    return (c, *np.mod(np.asarray(local) + wd.pcm.origins[c], wd.pcm.resolution))


FLOOR_POINT = np.array([0.1, 0.0, 0.1])  # on the floor's top voxel face, +y
# its biased point in cascade 0: g = (3.7, 1.7, 3.7): trilinear cell local x, z in {3, 4} (centres -0.25, 0.25),
# y in {1, 2} (centres -0.25 under the floor, 0.25 above it); plane y = 1.5
FX = FZ = 0.1 / 0.5 + 4 - 0.5 - 3


def front_blend(wd, keep=lambda dx, dz: True):
    """The blend of the front (upper y) layer's probes of FLOOR_POINT's cell that ``keep`` keeps."""
    acc, wsum = np.zeros(3), 0.0
    for dx in (0, 1):
        for dz in (0, 1):
            if keep(dx, dz):
                w = (FX if dx else 1 - FX) * (FZ if dz else 1 - FZ)
                acc += w * probe_value(wd, 0, (3 + dx, 2, 3 + dz), 2)
                wsum += w
    return acc / wsum


def test_face_irradiance_leaves_out_the_probes_behind_the_floor():
    """On the floor (+y): the probe layer under it (y = -0.25) lies behind the plane; the point reads the
    bilinear blend of the layer above (y = 0.25) exactly -- the cross walks find nothing in the way there."""
    wd = corner_world()
    np.testing.assert_allclose(kernel_face(wd, FLOOR_POINT, 2), front_blend(wd), rtol=1e-12)
    np.testing.assert_allclose(reference_face(wd, FLOOR_POINT, 2), front_blend(wd), rtol=1e-12)


def test_face_irradiance_a_wall_hides_exactly_the_probe_layer_behind_it():
    """A wall across x between the bounce point's voxel (x in [0, 0.125)) and the upper x layer of probes
    (x = 0.25): the cross walk along x toward that layer meets it, so exactly those corners are left out (with
    the four behind the floor); what is left is the lower x layer's blend along z. A wall just beyond the upper
    layer's voxel (x in [0.375, 0.5)), or a partial one (alpha < SOLID_ALPHA8), hides nothing."""
    wd = corner_world()
    wd.fill(lambda q: (q[..., 0] > 0.125) & (q[..., 0] < 0.25))  # voxel x index 1
    want = front_blend(wd, lambda dx, dz: dx == 0)
    np.testing.assert_allclose(kernel_face(wd, FLOOR_POINT, 2), want, rtol=1e-12)
    np.testing.assert_allclose(reference_face(wd, FLOOR_POINT, 2), want, rtol=1e-12)
    for lo, hi, a8 in ((0.375, 0.5, 255), (0.125, 0.25, SOLID_ALPHA8 - 1)):
        other = corner_world()
        other.fill(lambda q, lo=lo, hi=hi: (q[..., 0] > lo) & (q[..., 0] < hi), alpha8=a8)
        np.testing.assert_allclose(kernel_face(other, FLOOR_POINT, 2), front_blend(other), rtol=1e-12)
    # a wall across z on the -z side hides the lower z layer alone
    wz = corner_world()
    wz.fill(lambda q: (q[..., 2] > -0.125) & (q[..., 2] < 0.0))  # voxel z index -1
    np.testing.assert_allclose(kernel_face(wz, FLOOR_POINT, 2), front_blend(wz, lambda dx, dz: dz == 1),
                               rtol=1e-12)


@pytest.mark.parametrize("state", [WEIGHT_EMPTY, WEIGHT_BURIED])
def test_face_irradiance_with_no_probe_in_front_is_zero_not_the_coarser_cascade(state):
    """The four probes in front of the floor point empty (or buried), the four behind it valid, cascade 1 full
    of light: the bounce is 0. One of them left: its value alone."""
    wd = corner_world()
    for dx in (0, 1):
        for dz in (0, 1):
            wd.weight[probe_slot(wd, 0, (3 + dx, 2, 3 + dz))] = state
    assert np.all(kernel_face(wd, FLOOR_POINT, 2) == 0.0)
    assert np.all(reference_face(wd, FLOOR_POINT, 2) == 0.0)
    wd.weight[probe_slot(wd, 0, (4, 2, 3))] = 3
    np.testing.assert_allclose(kernel_face(wd, FLOOR_POINT, 2), probe_value(wd, 0, (4, 2, 3), 2), rtol=1e-12)


def test_face_irradiance_nudged_probe_is_tested_at_its_ray_origin():
    """Nudge codes move where a probe's rays start (0.25 + 0.25 k voxels along direction j): a probe under the
    floor nudged up exactly onto the floor's plane joins the blend (on the plane is not behind it), one step
    less (y = -1/32) it stays out; a front probe nudged -x past a wall the centre's walk does not reach is left
    out by the cross walk toward its ray origin."""
    wd = corner_world()
    assert np.allclose(NUDGE_DIRECTIONS[:4], [[0, 1, 0], [0, -1, 0], [1, 0, 0], [-1, 0, 0]])
    up7, up6, minus_x7 = 1 + 0 * NUDGE_MAX_STEPS + 7, 1 + 0 * NUDGE_MAX_STEPS + 6, 1 + 3 * NUDGE_MAX_STEPS + 7
    under = probe_slot(wd, 0, (3, 1, 3))  # centre (-0.25, -0.25, -0.25), inside the floor
    w_under = (1 - FX) * (1 - 0.7) * (1 - FZ)  # its trilinear weight (g_y = 1.7)
    wd.nudge[under] = up7  # y = -0.25 + (0.25 + 7 * 0.25) * 0.125 = 0.0
    w_front = [(FX if dx else 1 - FX) * 0.7 * (FZ if dz else 1 - FZ) for dz in (0, 1) for dx in (0, 1)]
    v_front = [probe_value(wd, 0, (3 + dx, 2, 3 + dz), 2) for dz in (0, 1) for dx in (0, 1)]
    want = (w_under * probe_value(wd, 0, (3, 1, 3), 2) + sum(w * v for w, v in zip(w_front, v_front))) \
        / (w_under + sum(w_front))
    np.testing.assert_allclose(kernel_face(wd, FLOOR_POINT, 2), want, rtol=1e-12)
    np.testing.assert_allclose(reference_face(wd, FLOOR_POINT, 2), want, rtol=1e-12)
    wd.nudge[under] = up6
    np.testing.assert_allclose(kernel_face(wd, FLOOR_POINT, 2), front_blend(wd), rtol=1e-12)
    wd.nudge[under] = 0
    wd.fill(lambda q: (q[..., 0] > -0.5) & (q[..., 0] < -0.375))  # voxel x index -4
    front = probe_slot(wd, 0, (3, 2, 3))  # centre x = -0.25: its walk ends at voxel -2, before the wall
    np.testing.assert_allclose(kernel_face(wd, FLOOR_POINT, 2), front_blend(wd), rtol=1e-12)
    wd.nudge[front] = minus_x7  # its rays start at x = -0.5: voxel -4, the wall
    want = front_blend(wd, lambda dx, dz: (dx, dz) != (0, 0))
    np.testing.assert_allclose(kernel_face(wd, FLOOR_POINT, 2), want, rtol=1e-12)
    np.testing.assert_allclose(reference_face(wd, FLOOR_POINT, 2), want, rtol=1e-12)


def test_face_irradiance_at_cascade_borders_and_outside_everything():
    """The biased point's trilinear cell must lie inside the box (g in [0, res - 1)): at g = 0 and just under
    res - 1 cascade 0 answers, just under 0 and at res - 1 cascade 1 does (its probes' red > 10); beyond every
    cascade the open sky's face value, for each face. Normal bias 0.5 cells keeps every g exact (dyadic)."""
    wd = corner_world()
    wd.alpha[:] = 0  # no walls: every cascade has probes in front
    args = list(wd.args())
    args[7] = 0.5
    eps = 2.0 ** -20
    # +y: g_y = 2 y + 2 (< 3); -y: g_y = 2 y + 1 (>= 0); +x: g_x = 2 x + 4 (< 7)
    cases = [((0.1, 0.5 - eps, 0.1), 2, 0), ((0.1, 0.5, 0.1), 2, 1), ((0.1, -0.5, 0.1), 3, 0),
             ((0.1, -0.5 - eps, 0.1), 3, 1), ((1.5 - eps, 0.1, 0.1), 0, 0), ((1.5, 0.1, 0.1), 0, 1)]
    for p, f, c in cases:
        got = np.array(bounce_mod.face_irradiance(*p, f, *args))
        np.testing.assert_allclose(got, face_irradiance(*p, f, *args), rtol=1e-12)
        assert (got[0] > 10.0) == (c == 1), (p, f, got)
    lo, hi = wd.pcm.bounds(1)
    for f in range(6):
        for p in (lo - 1.0, hi + 1.0, np.array([0.0, hi[1] + 0.01, 0.0])):
            assert np.array_equal(kernel_face(wd, p, f), SKY[f])
            assert np.array_equal(reference_face(wd, p, f), SKY[f])


# ---- bounce_radiance -----------------------------------------------------------------------------------------
def test_bounce_radiance_is_albedo_over_pi_times_the_face_irradiance():
    wd, rng = random_world(3, 0.5, 0.25)
    pts, face = random_points(wd, rng, 60)
    for p, f in zip(pts, face):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        t = rng.uniform(0, 3)
        o = p - d * t
        a = rng.uniform(0, 1, 3)
        cache = bounce_cache_args()
        for _ in range(2):  # the second read comes from the cache: the same value
            *got, key = bounce_mod.bounce_radiance(*o, *d, *a, t, int(f), 0, *wd.args(), *cache)
            want = bounce_radiance(*o, *d, *a, t, int(f), 0, *wd.args())
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
            _, _, _, _, _, _, _, _, _, vo, vh, vr, _, _ = wd.args()
            assert key == bounce_mod.bounce_face(*o, *d, t, int(f), 0, vo, vh, vr)[0]  # what the gather records
    # no face, or nothing composited: no bounce
    lo, _ = wd.pcm.bounds(1)
    for face, a in ((-1, (0.5, 0.5, 0.5)), (2, (0.0, 0.0, 0.0))):
        assert bounce_mod.bounce_radiance(*(lo - 1), 0.0, 1.0, 0.0, *a, 0.5, face, 0, *wd.args(),
                                          *bounce_cache_args()) == (0.0, 0.0, 0.0, -1)
    # one channel of albedo: only that channel
    p, f = pts[0], int(face_of := 2)
    got = np.array(bounce_mod.bounce_radiance(*p, 0.0, 1.0, 0.0, 0.0, 0.25, 0.0, 0.0, f, 0, *wd.args(),
                                              *bounce_cache_args())[:3])
    assert got[0] == 0.0 and got[2] == 0.0 and face_of == 2
    np.testing.assert_allclose(got, bounce_radiance(*p, 0.0, 1.0, 0.0, 0.0, 0.25, 0.0, 0.0, f, 0, *wd.args()),
                               rtol=1e-9, atol=1e-12)


# ---- hit_radiance ------------------------------------------------------------------------------------------
def surface_world(seed):
    """Voxelized surfaces: the floor (y < y0, y0 off the voxel faces so the hair push sometimes lands in an empty
    voxel and the 0.5-voxel push finds the surface) and a tilted half-space (x + y < c); random partial and
    solid alpha, direct light and albedo per voxel; random probes."""
    # probes of 0.4463 m: no voxel face centre (a multiple of 1/16 m here) lies on a probe cascade's trilinear margin
    # within the box (the first would be ~280 m out), where the kernel's fastmath rounding and the twin's decide
    # the cascade differently (with 0.45 m probes, every 2.25 m)
    wd, rng = random_world(seed, 0.4463, 0.25)
    wd.alpha[:] = 0
    lo, hi = wd.vcm.bounds(0)
    y0 = rng.uniform(lo[1] + 0.5, hi[1] - 0.5)
    cx = rng.uniform(lo[0] + 1.0, hi[0] - 1.0)
    wd.fill(lambda q: q[..., 1] < y0)
    wd.fill(lambda q: q[..., 0] + q[..., 1] - y0 < cx, alpha8=200)
    a = wd.alpha
    partial = (a > 0) & (rng.random(a.shape) < 0.3)
    a[partial] = rng.choice([1, 40, 128], partial.sum())
    wd.radiance[:] = encode_rgb9e5_array(rng.uniform(0, 3, a.shape + (3,)) * (a[..., None] / 255.0))
    # a third of the voxels sheets, their radiance one random face's
    faces = np.where(rng.random(a.shape) < 0.33, rng.integers(0, 6, a.shape), -1)
    wd.albedo[:] = encode_albedo_array(rng.uniform(0, 1, a.shape + (3,)), faces)
    return wd, rng, y0, cx


def hit_args(wd):
    faces, weight, nudge, po, ph, pr, sky, nb, alpha, vo, vh, vr, nmin, ndirs = wd.args()
    return (faces, weight, nudge, po, ph, pr, wd.radiance, alpha, wd.albedo, vo, vh, vr, sky, nb, nmin, ndirs,
            wd.sheet_dark)


def random_hits(wd, rng, y0, cx, n):
    """(points, ray directions, geometric normals (any length, either side)) on the two surfaces, and some in
    free space, kept 1 voxel inside cascade 0's or cascade 1's box (the border: see the next test)."""
    lo0, hi0 = wd.vcm.bounds(0)
    lo1, hi1 = wd.vcm.bounds(1)
    pts = np.where(rng.random((2 * n, 1)) < 0.7, rng.uniform(lo0 + 0.3, hi0 - 0.3, (2 * n, 3)),
                   rng.uniform(lo1 + 1.0, hi1 - 1.0, (2 * n, 3)))
    near_border0 = np.all((pts > lo0 - 0.3) & (pts < hi0 + 0.3), axis=1) & ~np.all(
        (pts > lo0 + 0.3) & (pts < hi0 - 0.3), axis=1)
    pts = pts[~near_border0][:n]
    kind = rng.integers(0, 3, n)  # 0: floor, 1: tilted, 2: free space
    ng = rng.normal(size=(n, 3))
    pts[kind == 0, 1] = y0
    ng[kind == 0] = [0.0, 1.0, 0.0]
    t = kind == 1
    pts[t, 0] = cx + y0 - pts[t, 1]
    ng[t] = [1.0, 1.0, 0.0]
    ng *= rng.choice([-1.0, 1.0], (n, 1)) * rng.uniform(0.1, 3.0, (n, 1))
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ng[:3] = 0.0  # a degenerate triangle
    return pts, d, ng


@pytest.mark.parametrize("seed", range(2))
def test_hit_radiance_matches_reference_on_voxelized_surfaces(seed):
    """Random hits on the floor and the tilted surface from both sides, any normal length, both voxel cascades,
    and misses into free space: kernel = twin to float rounding (the direct light is RGB9E5 / alpha, the albedo
    the sqrt-curve 5-5-5 / sheet 4-4-4 decode, a sheet's direct light only on its face's side, the bounce three
    face reads)."""
    wd, rng, y0, cx = surface_world(seed)
    pts, d, ng = random_hits(wd, rng, y0, cx, 150)
    args = hit_args(wd)
    got, want = [], []
    for p, di, g in zip(pts, d, ng):
        for start in (0, 1):
            got.append(hits_mod.hit_radiance(*p, *di, *g, start, *args))
            want.append(hit_radiance(*p, *di, *g, start, *args))
    got, want = np.array(got), np.array(want)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
    lit = np.any(got > 0, axis=1)
    print(f"seed {seed}: {lit.sum()} of {len(got)} hits return light")
    assert lit.sum() >= 100 and (~lit).sum() >= 20


def test_hit_radiance_of_a_known_voxel():
    """One surface voxel, no probes (so E is 0 inside the box): L = R / alpha exactly; a probe volume of
    constant irradiance E0 on every face adds rho / pi E0 (sum_a n_a^2 = 1 for any normal)."""
    wd = corner_world()
    wd.faces[:] = encode_rgb9e5_array(np.full(wd.faces.shape + (3,), 2.0))
    s = (0, *np.mod(np.floor(np.array([0.1, -0.05, 0.1]) / 0.125).astype(int), wd.vcm.resolution))
    wd.alpha[s] = 128
    wd.radiance[s] = encode_rgb9e5_array(np.array([1.0, 0.5, 0.25]) * (128 / 255.0))
    wd.albedo[s] = encode_albedo_array(np.array([0.25, 0.5, 1.0]))
    rho = _albedo(wd.albedo[s])
    direct = _rgb9e5(wd.radiance[s]) / (128 / 255.0)
    for g in ([0, 1, 0], [0.3, 1, -0.2], [0, -2, 0]):  # the ray comes from above: the normal turns up
        got = np.array(hits_mod.hit_radiance(0.1, 0.0, 0.1, 0.0, -1.0, 0.0, *g, 0, *hit_args(wd)))
        want = hit_radiance(0.1, 0.0, 0.1, 0.0, -1.0, 0.0, *g, 0, *hit_args(wd))
        np.testing.assert_allclose(got, want, rtol=1e-9)
    np.testing.assert_allclose(hits_mod.hit_radiance(0.1, 0.0, 0.1, 0.0, -1.0, 0.0, 0, 1, 0, 0, *hit_args(wd)),
                               direct + rho / math.pi * 2.0, rtol=1e-9)
    wd.weight[:] = WEIGHT_EMPTY
    np.testing.assert_allclose(hits_mod.hit_radiance(0.1, 0.0, 0.1, 0.0, -1.0, 0.0, 0, 1, 0, 0, *hit_args(wd)),
                               direct, rtol=1e-9)


def test_hit_radiance_inside_a_floor_voxel_reads_the_irradiance_on_its_face():
    """An exact hit lies inside its surface's voxel (here 10 cm under the top face of a floor of 12.5 cm voxels,
    normal +y). E is read at the centre of that voxel's top face, as the voxel tracer reads it for a ray entering
    there; read
    at the hit itself, the cross test's walks started inside the floor and met its solid voxels along x and z
    for every probe: E was 0, and every bounce of the exact-hit mode went missing at such hits (zdm2 at medium,
    6 bounce passes: E / E_ref 0.58 before, 0.89 after)."""
    wd = corner_world()
    s = (0, *np.mod(np.floor(np.array([0.1, -0.1, 0.1]) / 0.125).astype(int), wd.vcm.resolution))
    assert wd.alpha[s] == 255
    wd.radiance[s] = 0
    wd.albedo[s] = encode_albedo_array(np.array([0.5, 0.5, 0.5]))
    rho = _albedo(wd.albedo[s])
    args = hit_args(wd)
    got = np.array(hits_mod.hit_radiance(0.1, -0.1, 0.1, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, 0, *args))
    e_face = np.array(face_irradiance(0.0625, 0.0, 0.0625, 2, *wd.args()))  # the voxel's top face, its centre
    print("hit inside the floor voxel:", got, "rho / pi x E on its top face:", rho / math.pi * e_face)
    assert np.all(e_face > 1.0)
    np.testing.assert_allclose(got, rho / math.pi * e_face, rtol=1e-9)


def test_hit_radiance_in_a_coarse_cascade_keeps_its_own_voxel_beside_a_solid_neighbour():
    """The hidden-hit rule (a floor voxel with a solid voxel above it is lit from that voxel) holds in the finest
    voxel cascade only (hits.HIDDEN_HIT_CASCADES): coarser voxels are fatter than the walls they hold, a solid
    neighbour there says nothing about the hit being hidden, and zdm2 lost a third of its bounce to it."""
    wd = corner_world()
    o, h, r = wd.vcm.kernel_args()
    wd.albedo[:] = encode_albedo_array(np.zeros(wd.albedo.shape + (3,)))  # no bounce: the direct light alone
    args = hit_args(wd)
    for c, x, want in ((0, 0.1, 5.0), (1, 3.1, 1.0)):
        floor = (c, *np.mod(np.floor(np.array([x, -0.001, x]) / h[c]).astype(int), r))
        above = (c, *np.mod(np.floor(np.array([x, 0.001, x]) / h[c]).astype(int), r))
        wd.radiance[floor] = encode_rgb9e5_array(np.ones(3))
        wd.alpha[above] = 255
        wd.radiance[above] = encode_rgb9e5_array(np.full(3, 5.0))
        got = np.array(hits_mod.hit_radiance(x, 0.0, x, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, 0, *args))
        np.testing.assert_allclose(got, hit_radiance(x, 0.0, x, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, 0, *args), rtol=1e-9)
        np.testing.assert_allclose(got, want, rtol=1e-6)


def test_a_hidden_hit_is_lit_from_where_a_voxel_ray_would_stop():
    """The hidden-hit rule's walk back (hits._walk_back): a floor voxel v (light 1) under a solid voxel u (5), under
    another solid voxel (7). A ray straight down enters v through u, and u through the one above it: lit as the
    voxel tracer would stop, from the topmost (before the walk, such a hit returned nothing). A shallow ray that
    came into v through its open side (the floor voxel beside it removed) is lit from v itself (before: from u)."""
    wd = corner_world()
    o, h, r = wd.vcm.kernel_args()
    wd.albedo[:] = encode_albedo_array(np.zeros(wd.albedo.shape + (3,)))  # no bounce: the direct light alone
    args = hit_args(wd)

    def cell(wx, wy, wz):
        return (0, *np.mod(np.array([wx, wy, wz]), r))
    for c, value in ((cell(0, -1, 0), 1.0), (cell(0, 0, 0), 5.0), (cell(0, 1, 0), 7.0)):
        wd.alpha[c] = 255
        wd.radiance[c] = encode_rgb9e5_array(np.full(3, value))
    wd.alpha[cell(1, -1, 0)] = 0  # the side of v open

    def both(p, d):
        got = np.array(hits_mod.hit_radiance(*p, *d, 0.0, 1.0, 0.0, 0, *args))
        np.testing.assert_allclose(got, hit_radiance(*p, *d, 0.0, 1.0, 0.0, 0, *args), rtol=1e-9)
        return got
    np.testing.assert_allclose(both((0.1, 0.0, 0.1), (0.0, -1.0, 0.0)), 7.0, rtol=1e-6)
    d = np.array([-0.9, -0.1, 0.0]) / np.linalg.norm([-0.9, -0.1, 0.0])
    np.testing.assert_allclose(both((0.1, -0.05, 0.1), d), 1.0, rtol=1e-6)
    wd.alpha[cell(0, 2, 0)] = wd.alpha[cell(0, 3, 0)] = 255  # a column of solid voxels longer than the walk
    args = hit_args(wd)
    assert np.all(both((0.1, 0.0, 0.1), (0.0, -1.0, 0.0)) == 0.0)


def test_a_hidden_hit_of_a_ray_that_started_in_solid_voxels_is_lit_from_its_first_voxel():
    """An exact-hit probe ray may start inside solid voxels (hits.exact_origins: in front of the real surface
    inside a wall's fatter voxels). Its hidden hit walks back only as far as its origin: in the column of the
    previous test, a ray from inside u (5) down to v is lit from u, not from the voxel above it (7), which the ray
    never crossed -- read past the origin, the walk took the light of a wall's sunlit outer voxels (a probe in a
    room's top corner read 4.6x Mitsuba)."""
    wd = corner_world()
    o, h, r = wd.vcm.kernel_args()
    wd.albedo[:] = encode_albedo_array(np.zeros(wd.albedo.shape + (3,)))

    def cell(wx, wy, wz):
        return (0, *np.mod(np.array([wx, wy, wz]), r))
    for c, value in ((cell(0, -1, 0), 1.0), (cell(0, 0, 0), 5.0), (cell(0, 1, 0), 7.0)):
        wd.alpha[c] = 255
        wd.radiance[c] = encode_rgb9e5_array(np.full(3, value))
    faces, weight, nudge, po, ph, pr, radiance, alpha, albedo, vo, vh, vr, sky, nb, nmin, ndirs, dark = hit_args(wd)
    p, d = np.array([0.1, 0.0, 0.1]), np.array([0.0, -1.0, 0.0])
    for t_hit, want in ((0.06, 5.0), (0.2, 7.0), (math.inf, 7.0)):  # origin in u; in the voxel above; no limit
        out = hits_mod.hit_surface(*p, *d, 0.0, 1.0, 0.0, 0, radiance, alpha, albedo, vo, vh, vr, dark, t_hit)
        assert out[0] == 0
        np.testing.assert_allclose(out[8:], want, rtol=1e-6)
        w = _walk_back(p, -d, np.floor(p / h[0] - [0, 1e-3, 0]).astype(np.int64), 0, alpha, vo, vh, vr, t_hit)
        assert tuple(w) == tuple(out[2:5])


def test_exact_origins_stop_in_front_of_the_real_surface_or_reach_the_centre():
    """clipgi.probes.hits.exact_origins against a real occluder: a wall's face at z = 0.3. A nudged probe whose
    centre lies behind that face (in the wall) starts EXACT_ORIGIN_GAP in front of it; one whose centre is in the
    open (between the nudge point and the wall) starts at its centre; probes not nudged, or buried, keep theirs."""
    from clipgi.trace.embree import TriangleOccluder

    wall = box((-2.0, -2.0, 0.3), (2.0, 2.0, 0.45))
    occ = TriangleOccluder(wall.vertices[wall.faces], threads=1)
    origins = np.array([[0.0, 0.0, 0.05], [0.5, 0.0, 0.05], [1.0, 0.0, 0.05], [1.5, 0.0, 0.05]])
    centres = np.array([[0.0, 0.0, 0.40], [0.5, 0.0, 0.25], [1.0, 0.0, 0.40], [1.5, 0.0, 0.40]])
    codes = np.array([9, 9, 0, 9], np.uint8)
    live = np.array([True, True, True, False])
    before = origins.copy()
    moved = hits_mod.exact_origins(occ, origins, centres, codes, live)
    assert moved == 2
    np.testing.assert_allclose(origins[0], [0.0, 0.0, 0.3 - hits_mod.EXACT_ORIGIN_GAP], atol=1e-5)
    np.testing.assert_allclose(origins[1], centres[1], atol=1e-12)
    assert np.array_equal(origins[2:], before[2:])


def test_a_sheet_seen_from_its_other_side_reads_its_darker_face():
    """A sheet voxel (a wall thinner than the voxel, both faces in it) keeps its brighter face's light in
    ``radiance``; the other face's comes from the darker-face table (VoxelVolume.sheet_dark): a closed lamp-lit
    room in daylight read 0.55 of Mitsuba while its walls' inner faces returned no direct light. Without an entry
    (or with its slot taken by another voxel) that side reads none, as before."""
    wd = corner_world()
    o, h, r = wd.vcm.kernel_args()
    wall = (0, *np.mod(np.floor(np.array([0.1, 0.3, 0.1]) / h[0]).astype(int), r))
    wd.alpha[wall] = 255
    wd.radiance[wall] = encode_rgb9e5_array(np.full(3, 5.0))  # the +y face's (kept)
    wd.albedo[:] = encode_albedo_array(np.zeros(wd.albedo.shape + (3,)))  # no bounce: the direct light alone
    wd.albedo[wall] = encode_albedo_array(np.zeros(3), np.array(2))  # a sheet that kept face +y
    args = hit_args(wd)

    def both(d):
        p = (0.1, 0.3, 0.1)
        got = np.array(hits_mod.hit_radiance(*p, *d, 0.0, 1.0, 0.0, 0, *args))
        np.testing.assert_allclose(got, hit_radiance(*p, *d, 0.0, 1.0, 0.0, 0, *args), rtol=1e-9)
        return got
    np.testing.assert_allclose(both((0.0, -1.0, 0.0)), 5.0, rtol=1e-6)  # from above: the kept face
    assert np.all(both((0.0, 1.0, 0.0)) == 0.0)  # from below, no entry: nothing
    flat = int(np.ravel_multi_index(wall, wd.alpha.shape))
    put_sheet_dark(wd.sheet_dark, flat, int(encode_rgb9e5_array(np.full(3, 2.0))))
    assert get_sheet_dark(wd.sheet_dark, flat + 1) == -1  # another voxel finds no entry of its own
    np.testing.assert_allclose(both((0.0, 1.0, 0.0)), 2.0, rtol=1e-6)  # from below: the darker face


def test_the_darker_face_table_keeps_colliding_sheets():
    """Voxels whose home slots coincide all keep their entry (linear probing over SHEET_DARK_PROBES slots): with one
    slot a closed 10 cm-walled lamp room in daylight lost 6.1 % of its sheets' inner faces to collisions. Past that
    many, the home slot's entry is replaced, and every lookup still finds its own value or none."""
    table = np.zeros(64, np.uint64)
    home = lambda f: ((f * 0x9E3779B1) >> 12) & 63  # noqa: E731 -- the table's hash (packing._sheet_dark_slot)
    same = [f for f in range(200_000) if home(f) == home(7)][: SHEET_DARK_PROBES + 2]
    for i, f in enumerate(same):
        put_sheet_dark(table, f, 100 + i)
    for i, f in enumerate(same[:SHEET_DARK_PROBES]):
        want = 100 + i if i > 0 else -1  # the first was replaced by the ninth and tenth, which share its slot
        assert get_sheet_dark(table, f) == want, (i, f)
    assert get_sheet_dark(table, same[-1]) == 100 + len(same) - 1  # the last put holds the home slot
    assert get_sheet_dark(table, same[-2]) == -1  # ... replacing the one before it
    put_sheet_dark(table, same[3], 7)  # an update finds its own entry, in place
    assert get_sheet_dark(table, same[3]) == 7 and np.count_nonzero(table) == SHEET_DARK_PROBES
    for f in same:
        twin = _sheet_dark_twin(table, f)
        got = get_sheet_dark(table, f)
        assert (twin is None) == (got == -1)


def test_hit_radiance_at_a_cascade_border_reads_no_voxel_from_the_far_side():
    """A hit on cascade 0's lower x face (x = -2, its box is [-2, 2)), normal +x: the voxel behind the surface
    (world cell -17) lies outside cascade 0 -- and in cascade 1 it is empty. Its storage index, -17 mod 32 = 15,
    is that of world cell 15 at the box's far end (x in [1.875, 2)), which holds a lit voxel: the kernel must
    not return that voxel's light (5) (it did, before the pushed point's cascade was checked)."""
    wd = corner_world()
    wd.weight[:] = WEIGHT_EMPTY
    assert np.array_equal(wd.vcm.bounds(0)[0], [-2.0, -1.0, -2.0])
    wd.alpha[0, 15, 2, 2] = 255  # world cell (15, 2, 2): x in [1.875, 2), y, z in [0.25, 0.375)
    wd.radiance[0, 15, 2, 2] = encode_rgb9e5_array(np.array([5.0, 5.0, 5.0]))
    p = (-2.0, 0.3, 0.3)
    got = np.array(hits_mod.hit_radiance(*p, -1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0, *hit_args(wd)))
    print("hit on cascade 0's lower x face:", got, "reference:", hit_radiance(*p, -1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0,
                                                                              *hit_args(wd)))
    assert np.all(got == 0.0)


# ---- the recurrence end to end -----------------------------------------------------------------------------
RHO = 0.5
BEHIND = np.array([[0.3, 0.5, 0.0], [0.7, 0.3, 0.0], [0.5, 0.7, 0.0]])  # on the front wall, behind the camera


def furnace_behind_ratio(renderer, bounce_at_hit, frames, trace="voxels", **overrides):
    """A closed 1 m box of albedo RHO whose walls all emit L = 1 (inward): the analytic irradiance on the walls
    is pi L / (1 - rho). The camera stands at the front wall looking at the back one; returns E / analytic on
    the front wall, which it never sees, right after the teleport and after ``frames`` frames. The teleport holds
    two bounces unless ``teleport_bounce_passes`` (medium's 4) is given."""
    overrides.setdefault("teleport_bounce_passes", 0)
    b = box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    s = clipgi.Scene("furnace")
    s.add_mesh(b.vertices, np.asarray(b.faces)[:, ::-1], albedo=(RHO,) * 3, emission=(1.0, 1.0, 1.0))
    cam = clipgi.Camera((0.5, 0.5, 0.05), (0.5, 0.5, 1.0), fov_deg=70, width=64, height=64)
    gi = clipgi.GI(s, "medium", voxel_cell_size=0.05, probe_cell_size=0.1, voxel_resolution=(64, 32, 64),
                   probe_resolution=(32, 16, 32), gbuffer_size=(64, 64), feedback_pixels=2048, renderer=renderer,
                   bounce_at_hit=bounce_at_hit, trace=trace, **overrides)
    out = []
    for f in range(frames):
        gi.update(cam)
        if f == 0 or f == frames - 1:
            e = gi.irradiance(BEHIND, np.tile([0.0, 0.0, 1.0], (len(BEHIND), 1)))
            out.append(float(e.mean() / (math.pi / (1 - RHO))))
    return out


@pytest.mark.gl
@pytest.mark.parametrize("trace", ["voxels", "triangles"])
@pytest.mark.parametrize("background", [True, False], ids=["background-refresh", "no-background-refresh"])
def test_bounce_at_hit_brings_the_unseen_wall_closer_to_the_furnace_value(gl_context, background, trace):
    """After the teleport both paths hold two bounces on the unseen wall: E / analytic = (1 + rho + rho^2)
    (1 - rho) = 1 - rho^3 = 0.875. Twelve frames later the bounce at the hit (every probe trace adds one more
    bounce from the volume's current values, seen or not) must be closer to 1 than the seed's path (bounces
    only through the voxels the feedback or the refresh relights), by at least 0.015 of the analytic value, and
    never above it (+1 %: no light is created). Without the background refresh the seed's path cannot reach the
    unseen wall at all: it stays at the teleport's 0.875. The same for exact hits (trace="triangles", medium's
    tracer), against the same seed path (the voxels)."""
    renderer = clipgi.Renderer(gl_context)
    kw = {} if background else {"background_probes_per_frame": 0, "background_voxel_slabs": 0}
    kw["teleport_gather_passes"] = 0  # the frames' bounces, from the teleport's two (the gather: the next test)
    frames = 12
    on = furnace_behind_ratio(renderer, True, frames, trace=trace, **kw)
    off = furnace_behind_ratio(renderer, False, frames, **kw)
    two_bounces = 1 - RHO ** 3
    print(f"unseen wall E / analytic ({trace}, background refresh {'on' if background else 'off'}): after the teleport "
          f"bounce_at_hit {on[0]:.4f} / seed path {off[0]:.4f}; after {frames} frames {on[1]:.4f} / {off[1]:.4f}")
    assert on[0] == pytest.approx(two_bounces, abs=0.015) and off[0] == pytest.approx(two_bounces, abs=0.015)
    assert abs(1 - on[1]) < abs(1 - off[1]) - 0.015
    assert on[1] > on[0] + 0.015 and on[1] <= 1.01
    if not background:
        assert off[1] == pytest.approx(off[0], abs=0.005)


@pytest.mark.gl
@pytest.mark.parametrize("trace", ["voxels", "triangles"])
def test_each_teleport_bounce_pass_adds_one_bounce_to_the_unseen_wall(gl_context, trace):
    """config.teleport_bounce_passes (4 at medium and high): each pass re-traces the probes near geometry before the
    teleport's last one, one bounce more everywhere, seen or not: k passes leave 2 + k bounces on the unseen wall,
    E / analytic = 1 - rho^(3 + k) (0.9375 for one, 0.992 for four), never above the furnace value (+1 %)."""
    renderer = clipgi.Renderer(gl_context)
    for k in (1, 4):
        got = furnace_behind_ratio(renderer, True, 1, trace=trace, teleport_bounce_passes=k)[0]
        print(f"unseen wall E / analytic right after the teleport ({trace}): {k} bounce passes {got:.4f} "
              f"(1 - rho^{3 + k} = {1 - RHO ** (3 + k):.4f})")
        assert got == pytest.approx(1 - RHO ** (3 + k), abs=0.015) and got <= 1.01


@pytest.mark.gl
def test_each_gather_pass_adds_one_bounce_to_the_unseen_wall(gl_context):
    """clipgi.probes.gather: a gather pass over the teleport's recorded rays is one Jacobi step of the bounce, like
    re-tracing every probe near geometry: after the teleport the unseen wall holds 2 + k bounces with k passes,
    E / analytic = 1 - rho^(3 + k) (0.9375 for one pass); eight passes reach the furnace value within
    1.5 % and never exceed it (+1 %)."""
    renderer = clipgi.Renderer(gl_context)
    one = furnace_behind_ratio(renderer, True, 1, teleport_gather_passes=1)[0]
    eight = furnace_behind_ratio(renderer, True, 1, teleport_gather_passes=8)[0]
    print(f"unseen wall E / analytic right after the teleport: 1 gather pass {one:.4f} (1 - rho^4 = "
          f"{1 - RHO ** 4:.4f}), 8 passes {eight:.4f}")
    assert one == pytest.approx(1 - RHO ** 4, abs=0.015)
    assert eight == pytest.approx(1.0, abs=0.015) and eight <= 1.01
