"""The irradiance-volume sampler against a plain-NumPy reference of the same name."""

import math

import numpy as np
import pytest

import clipgi
from clipgi.packing import decode_rgb9e5_array, encode_rgb9e5_array
from clipgi.probes.sampling import FADE_DONE, VISIBILITY_FLOOR, irradiance_at
from clipgi.probes.volume import IrradianceVolume
from clipgi.trace.sky import sky_arrays


# ---- NumPy reference ------------------------------------------------------------------------------
def sample_cascade(p, n, c, faces_f, weight, origins, cell_sizes, res, normal_bias):
    h = cell_sizes[c]
    g = (p + n * normal_bias * h) / h - origins[c] - 0.5
    g = np.clip(g, 0, res - 1.0)
    i0 = np.minimum(np.floor(g).astype(int), res - 2)
    f = g - i0
    sel = [0 if n[0] >= 0 else 1, 2 if n[1] >= 0 else 3, 4 if n[2] >= 0 else 5]
    acc, wsum = np.zeros(3), 0.0
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                w = (f[0] if dx else 1 - f[0]) * (f[1] if dy else 1 - f[1]) * (f[2] if dz else 1 - f[2])
                s = np.mod(origins[c] + i0 + [dx, dy, dz], res)
                if w <= 0 or weight[c, s[0], s[1], s[2]] == 0:
                    continue
                cube = faces_f[c, s[0], s[1], s[2]]  # (6, 3)
                acc += w * sum(n[a] ** 2 * cube[sel[a]] for a in range(3))
                wsum += w
    return (acc / wsum if wsum > 0 else acc), wsum


def border_fade(p, c, origins, cell_sizes, res, fade_xz, fade_y):
    g = p / cell_sizes[c] - origins[c]
    dxz = min(g[0], res[0] - g[0], g[2], res[2] - g[2]) - 1
    dy = min(g[1], res[1] - g[1]) - 1
    return min(dxz / fade_xz, dy / fade_y, 1.0)


def blend_cascades(p, n, sample_c, origins, cell_sizes, res, sky_cube, fade_xz, fade_y):
    """Finest cascade first, faded toward coarser ones near borders, sky for what is left.
    sample_c(c) -> (irradiance (3,), plain trilinear weight of the probes with data[, largest visibility among
    them]); a cascade whose probes are all hidden (visibility <= VISIBILITY_FLOOR) hands its share on, and the
    first such fills what no visible cascade took."""
    out, remaining, hidden = np.zeros(3), 1.0, None
    for c in range(len(origins)):
        f = border_fade(p, c, origins, cell_sizes, res, fade_xz, fade_y)
        if f <= 0:
            continue
        v, ws, *seen = sample_c(c)
        if ws <= 0:
            continue
        if seen and seen[0] <= VISIBILITY_FLOOR:
            hidden = v if hidden is None else hidden
            continue
        take = remaining * (1.0 if f >= FADE_DONE else f)
        out += take * v
        remaining -= take
        if remaining <= 1e-6:
            return out
    if hidden is not None:
        return out + remaining * hidden
    sel = [0 if n[0] >= 0 else 1, 2 if n[1] >= 0 else 3, 4 if n[2] >= 0 else 5]
    return out + remaining * sum(n[a] ** 2 * sky_cube[sel[a]] for a in range(3))


def sample_irradiance(p, n, faces_f, weight, origins, cell_sizes, res, sky_cube, bias, fade_xz, fade_y):
    return blend_cascades(p, n, lambda c: sample_cascade(p, n, c, faces_f, weight, origins, cell_sizes, res, bias),
                          origins, cell_sizes, res, sky_cube, fade_xz, fade_y)


# ---- tests -------------------------------------------------------------------------------------------
def make_volume(seed=0, centre=(0.3, 1.1, -0.7)):
    cfg = clipgi.preset("low", probe_resolution=(8, 6, 8), probe_cascades=3, probe_cell_size=0.5,
                        border_fade_cells_xz=2.0, border_fade_cells_y=1.5)
    vol = IrradianceVolume(cfg)
    vol.clipmap.recenter(centre)
    rng = np.random.default_rng(seed)
    vol.faces[:] = encode_rgb9e5_array(rng.uniform(0, 5, vol.faces.shape + (3,)))
    vol.weight[:] = rng.choice([0, 3, 3, 3, 255], vol.weight.shape).astype(np.uint8)
    return vol


@pytest.mark.parametrize("seed", range(3))
def test_sampler_matches_numpy_reference(seed):
    vol = make_volume(seed)
    rng = np.random.default_rng(100 + seed)
    lo, hi = vol.clipmap.bounds(vol.clipmap.cascades - 1)
    pts = rng.uniform(lo - 1, hi + 1, (300, 3))  # includes points outside every cascade and on seams
    pts[:20] = vol.clipmap.bounds(0)[0] + rng.integers(0, 8, (20, 3)) * 0.5  # exactly on cell corners / seams
    nrm = rng.normal(size=(300, 3))
    nrm[:10] = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1], [1, 1, 0], [0, -1, -1],
                [1e-9, 1, 0], [-1, 0, 1e-12]]
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    _, cube = sky_arrays(clipgi.UniformSky((0.2, 0.4, 0.6)))
    got = irradiance_at(vol, pts, nrm, cube)
    faces_f = decode_rgb9e5_array(vol.faces).astype(np.float64)
    o, h, r = vol.clipmap.kernel_args()
    cfg = vol.config
    want = np.array([sample_irradiance(p, n, faces_f, vol.weight, o, h, r, cube, cfg.normal_bias_cells,
                                       cfg.border_fade_cells_xz, cfg.border_fade_cells_y) for p, n in zip(pts, nrm)])
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


def test_constant_field_is_reproduced_for_any_normal():
    vol = make_volume()
    cube = np.array([[1, 1, 1], [2, 2, 2], [3, 3, 3], [4, 4, 4], [5, 5, 5], [6, 6, 6]], float)
    vol.faces[:] = encode_rgb9e5_array(cube)[None, None, None, None, :]
    vol.weight[:] = 3
    c = vol.clipmap.bounds(0)
    p = (c[0] + c[1]) / 2
    n = np.array([[0.6, -0.8, 0.0]])
    got = irradiance_at(vol, p[None], n, np.zeros((6, 3)))
    np.testing.assert_allclose(got[0], 0.36 * 1 + 0.64 * 4, rtol=1e-3)


def test_outside_everything_is_sky():
    vol = make_volume()
    _, cube = sky_arrays(clipgi.UniformSky(0.5))
    got = irradiance_at(vol, [[1e6, 0, 0]], [[0, 0, 1]], cube)
    np.testing.assert_allclose(got, [[math.pi * 0.5] * 3], rtol=1e-6)


@pytest.mark.parametrize("bad,arg", [
    (dict(points=[[np.nan, 0, 0]]), "points"), (dict(normals=[[0, np.inf, 0]]), "normals"),
    (dict(points=[[0, 0]]), "points"), (dict(normals=[[0, 0, 0]]), "normals"),
    (dict(normals=[[0, 1, 0], [0, 1, 0]]), "normals")])
def test_bad_input_names_the_argument(bad, arg):
    vol = make_volume()
    kw = dict(points=[[0.0, 0, 0]], normals=[[0, 1.0, 0]]) | bad
    with pytest.raises(ValueError, match=arg):
        irradiance_at(vol, kw["points"], kw["normals"], np.zeros((6, 3)))
