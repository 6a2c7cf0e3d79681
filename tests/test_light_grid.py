"""The light grid (clipgi.trace.light_grid): binning against a NumPy twin, and every light evaluator (voxel fill,
feedback relight, the renderers' direct light) giving the brute-force sum over all lights when binned."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from clipgi import PointLight, Scene, SpotLight
from clipgi.config import preset
from clipgi.packing import decode_rgb9e5_array
from clipgi.relight import relight_samples
from clipgi.scenes import builtin, village_demolition, village_night
from clipgi.trace.light_grid import (
    CONSERVATIVE_ABS,
    CONSERVATIVE_REL,
    brute_force_grid,
    build_light_grid,
    cached_light_grid,
    punctual_arrays,
    punctual_irradiance,
)
from clipgi.trace.light_grid import bin_lights as bin_lights_kernel
from clipgi.voxels.fill import fill_slabs, light_slabs
from clipgi.voxels.lighting import lighting_args
from clipgi.voxels.volume import VoxelVolume

CFG = preset("medium", voxel_resolution=(16, 8, 16), voxel_cascades=2, probe_resolution=(8, 4, 8),
             probe_cascades=2)
RGB9E5_STEP = 2.0 ** -8  # relative size of one step of a 9-bit mantissa (summation order can flip the last bit)


# -- the NumPy twin -----------------------------------------------------------------------------------
def bin_lights(pos, rng, origin, cell, dims):
    """NumPy twin of clipgi.trace.light_grid.bin_lights: (cell_start, cell_count, light_index)."""
    dims = np.asarray(dims, np.int64)
    n_cells = int(np.prod(dims))
    lists = [[] for _ in range(n_cells)]
    ijk = np.stack(np.meshgrid(*[np.arange(d) for d in dims], indexing="ij"), axis=-1).reshape(-1, 3)
    box_lo = origin + ijk * cell
    flat = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    for k in range(len(pos)):
        if not np.isfinite(rng[k]):
            continue
        r = rng[k] * (1.0 + CONSERVATIVE_REL) + CONSERVATIVE_ABS
        d = np.maximum(np.maximum(box_lo - pos[k], pos[k] - (box_lo + cell)), 0.0)
        for i in flat[(d * d).sum(axis=1) <= r * r]:
            lists[i].append(k)
    count = np.array([len(x) for x in lists], np.int64)
    start = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int64)
    index = np.array([k for x in lists for k in x], np.int64)
    return start, count, index


def random_lights(rng, n, lo=-4.0, hi=4.0, r=(0.5, 3.0), unlimited=0.0):
    pos = rng.uniform(lo, hi, (n, 3))
    ranges = rng.uniform(*r, n)
    ranges[rng.random(n) < unlimited] = np.inf
    return pos, ranges


def check_against_twin(pos, ranges, **kw):
    g = build_light_grid(pos, ranges, **kw)
    if g.cell == 0.0:
        return g
    want = bin_lights(pos, ranges, g.origin, g.cell, g.dims)
    for name, a, b in zip(("cell_start", "cell_count", "light_index"), (g.cell_start, g.cell_count, g.light_index),
                          want):
        np.testing.assert_array_equal(a, b, err_msg=name)
    return g


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_binning_matches_numpy_twin_on_random_lights(seed):
    rng = np.random.default_rng(seed)
    pos, ranges = random_lights(rng, 60, unlimited=0.1)
    g = check_against_twin(pos, ranges)
    np.testing.assert_array_equal(g.always, np.flatnonzero(~np.isfinite(ranges)))
    assert g.light_count == 60
    # every light reaching a point is among the point's candidates (the grid's promise), and the grid prunes
    pts = rng.uniform(-7.0, 7.0, (400, 3))
    sizes = []
    for p in pts:
        cand = set(g.lights_at(p).tolist())
        reach = np.flatnonzero(np.linalg.norm(pos - p, axis=1) <= ranges)
        assert set(reach.tolist()) <= cand
        sizes.append(len(cand))
    print(f"seed {seed}: {g.dims} cells of {g.cell:.2f} m, mean candidates {np.mean(sizes):.1f} of 60")
    assert np.mean(sizes) < 30


def test_binning_edge_cases():
    # a light exactly on a cell border (cell 1 m, from a chosen origin): in both cells' lists, as in the twin
    pos = np.array([[1.0, 0.5, 0.5]])
    rng_ = np.array([0.25])
    start, count, index = bin_lights_kernel(pos, rng_, np.zeros(3), 1.0, np.array([3, 1, 1], np.int64))
    want = bin_lights(pos, rng_, np.zeros(3), 1.0, np.array([3, 1, 1]))
    for a, b in zip((start, count, index), want):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(count, [1, 1, 0])
    # a light whose range covers the whole grid lands in every cell
    pos = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    rng_ = np.array([100.0, 0.5])
    dims = np.array([4, 3, 5], np.int64)
    got = bin_lights_kernel(pos, rng_, np.full(3, -1.0), 1.0, dims)
    for a, b in zip(got, bin_lights(pos, rng_, np.full(3, -1.0), 1.0, dims)):
        np.testing.assert_array_equal(a, b)
    assert np.all(got[1] >= 1) and (got[2] == 0).sum() == np.prod(dims)
    g = check_against_twin(pos, rng_, cell=10.0)
    # a point exactly at a light's range is a candidate (the evaluators' test is d <= range)
    assert 1 in g.lights_at(pos[1] + np.array([0.5, 0.0, 0.0]))
    # zero lights, and only unlimited ones: no cells, everything in always
    g0 = build_light_grid(np.zeros((0, 3)), np.zeros(0))
    assert g0.cell == 0.0 and len(g0.always) == 0 and len(g0.lights_at((1, 2, 3))) == 0
    gu = build_light_grid(np.zeros((3, 3)), np.full(3, np.inf))
    np.testing.assert_array_equal(gu.lights_at((1e6, 0, 0)), [0, 1, 2])  # unlimited: never dropped
    # a cap on the cells grows the cell edge
    pos, ranges = random_lights(np.random.default_rng(5), 30, lo=-50, hi=50, r=(0.5, 1.0))
    g = check_against_twin(pos, ranges, max_cells=500)
    assert np.prod(g.dims) <= 500


def test_bad_input_raises_naming_the_argument():
    with pytest.raises(ValueError, match="PointLight.range"):
        PointLight((0, 0, 0), range=-1.0)
    with pytest.raises(ValueError, match="SpotLight.range"):
        SpotLight((0, 0, 0), range=float("nan"))
    with pytest.raises(ValueError, match="PointLight.range"):
        PointLight((0, 0, 0), range=0.0)
    with pytest.raises(ValueError, match="ranges"):
        build_light_grid(np.zeros((2, 3)), [1.0, float("nan")])
    with pytest.raises(ValueError, match="positions"):
        build_light_grid([[0.0, float("nan"), 0.0]], [1.0])
    with pytest.raises(ValueError, match="one value per light"):
        build_light_grid(np.zeros((2, 3)), [1.0])
    with pytest.raises(ValueError, match="light_grid_cell_ranges"):
        preset("low", light_grid_cell_ranges=0.0)
    with pytest.raises(ValueError, match="lights"):
        village_night(lights=-1)


# -- evaluators: binned == brute force ----------------------------------------------------------------
def lit_room(n_lights=40, seed=3, unlimited=1):
    """A floor and a wall in the 4 m cascade 0 of CFG, with point and spot lights of short ranges (and
    ``unlimited`` lights of no range)."""
    rng = np.random.default_rng(seed)
    s = Scene()
    s.add_mesh([[-8, 0.1, -8], [8, 0.1, -8], [8, 0.1, 8], [-8, 0.1, 8]], [[0, 3, 2], [0, 2, 1]], albedo=0.5)
    s.add_mesh([[0.3, 0.1, -8], [0.3, 3, -8], [0.3, 3, 8], [0.3, 0.1, 8]], [[0, 1, 2], [0, 2, 3]], albedo=0.7)
    for k in range(n_lights):
        p = (rng.uniform(-3, 3), rng.uniform(0.3, 1.8), rng.uniform(-3, 3))
        r = float(rng.uniform(0.6, 1.6))
        inten = tuple(rng.uniform(0.2, 2.0, 3))
        if k % 2:
            s.add_point_light(p, inten, range=r)
        else:
            s.add_spot_light(p, tuple(rng.normal(size=3) + [0, -1.5, 0]), inten, 20.0, 50.0, range=r)
    for _ in range(unlimited):
        s.add_point_light((1.5, 2.5, 0.5), (0.3, 0.3, 0.3))
    return s


def test_voxel_fill_binned_equals_brute_force():
    s = lit_room()
    args = lighting_args(s, CFG)
    n = len(args.light_pos)
    assert args.grid.mean_candidates() < 0.5 * n  # binning prunes here
    v = VoxelVolume(CFG)
    slabs = v.clipmap.recenter((0.1, 0.6, 0.1))
    surfaces = fill_slabs(v, s, slabs, args, keep_surfaces=True)
    binned = decode_rgb9e5_array(v.radiance.copy())
    light_slabs(v, slabs, replace(args, light_grid=brute_force_grid(n).kernel), surfaces)
    brute = decode_rgb9e5_array(v.radiance)
    lit = brute.max(axis=-1) > 0
    assert lit.sum() > 300
    same = np.all(binned == brute, axis=-1)
    print(f"voxels: {lit.sum()} lit, {same[lit].mean() * 100:.2f} % bit-identical, "
          f"max rel diff {np.abs(binned - brute)[lit].max() / brute[lit].max():.2e}")
    assert same[lit].mean() > 0.99
    np.testing.assert_allclose(binned, brute, rtol=RGB9E5_STEP, atol=1e-12)


def test_relight_samples_binned_equals_brute_force():
    s = lit_room()
    args = lighting_args(s, CFG)
    v = VoxelVolume(CFG)
    fill_slabs(v, s, v.clipmap.recenter((0.1, 0.6, 0.1)), args)
    rng = np.random.default_rng(1)
    m = 2000
    pos = np.column_stack([rng.uniform(-1.9, 1.9, m), np.full(m, 0.1), rng.uniform(-1.9, 1.9, m)])
    nrm = np.tile([0.0, 1.0, 0.0], (m, 1))
    alb = np.full((m, 3), 0.5)
    emi = np.zeros((m, 3))
    binned = relight_samples(v, args, pos, nrm, alb, emi)
    brute = relight_samples(v, replace(args, light_grid=brute_force_grid(len(args.light_pos)).kernel), pos, nrm,
                            alb, emi)
    assert (brute.max(axis=1) > 0).mean() > 0.5
    np.testing.assert_allclose(binned, brute, rtol=1e-5, atol=1e-9)


def test_punctual_irradiance_binned_equals_brute_force():
    s = lit_room(n_lights=200, seed=4, unlimited=2)
    pl = punctual_arrays(s.point_lights.values(), s.spot_lights.values())
    rng = np.random.default_rng(2)
    pts = rng.uniform(-4, 4, (5000, 3))
    nrm = rng.normal(size=(5000, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    g = cached_light_grid(pl.position, pl.range)
    assert cached_light_grid(pl.position, pl.range) is g  # reused while the lights stay
    binned = punctual_irradiance(pts, nrm, pl, g, 1e-3)
    brute = punctual_irradiance(pts, nrm, pl, brute_force_grid(len(pl)), 1e-3)
    assert (brute.max(axis=1) > 0).mean() > 0.5  # random normals face away from every light at some points
    np.testing.assert_allclose(binned, brute, rtol=1e-12, atol=0.0)
    with pytest.raises(ValueError, match="grid was built"):
        punctual_irradiance(pts, nrm, pl, brute_force_grid(3), 1e-3)


# -- the scene -------------------------------------------------------------------------------------
def test_village_night_lights():
    s = village_night(lights=120, seed=0, tree_count=10, resolution=(64, 36))
    assert s.sun is None and s.sky is not None
    assert len(s.point_lights) + len(s.spot_lights) == 120
    assert s.metadata["window_lights"] == len(s.point_lights) > 0
    assert s.metadata["street_lamps"] == len(s.spot_lights)
    ranges = [L.range for L in [*s.point_lights.values(), *s.spot_lights.values()]]
    assert all(r is not None and math.isfinite(r) for r in ranges)
    again = builtin("village_night", lights=120, seed=0, tree_count=10, resolution=(64, 36))
    p1 = [L.position for L in s.spot_lights.values()]
    assert p1 == [L.position for L in again.spot_lights.values()]  # a fixed seed places the same lamps
    other = village_night(lights=120, seed=1, tree_count=10, resolution=(64, 36))
    assert p1 != [L.position for L in other.spot_lights.values()]
    g = lighting_args(s, CFG).grid
    print(f"village_night(120): {g.dims} cells of {g.cell:.1f} m, mean candidates {g.mean_candidates():.1f}")
    assert g.mean_candidates() < 20
    assert len(village_night(lights=0, tree_count=0, resolution=(64, 36)).spot_lights) == 0
    assert village_demolition(s)["removed"] not in s.meshes  # the scripted edits work at night too


# -- the GL lighting pass (clustered by the same grid) ---------------------------------------------------
GL_REL_TOL = 1e-3  # float32 in the shader against float64 here
GL_OUTLIER_FRACTION = 1e-3  # pixels within float32 rounding of a range's edge may keep or drop that light


@pytest.mark.gl
def test_gl_lighting_pass_binned_equals_brute_force(gl_context):
    from clipgi.render import Renderer
    from clipgi.render.lighting import MIN_DISTANCE

    s = village_night(lights=1000, seed=0, tree_count=20, resolution=(160, 90))
    s.add_point_light((3.0, 4.0, 9.0), (2.0, 2.0, 2.0))  # an unlimited light too (always evaluated)
    r = Renderer(gl_context, shadow_map_size=256)
    try:
        gb = r.render_gbuffer(s, s.camera)
    finally:
        r.release()
    m = gb.mask
    pl = punctual_arrays(s.point_lights.values(), s.spot_lights.values())
    p = gb.position[m].astype(np.float64)
    if getattr(gb, "origin", None) is not None:
        p = p + gb.origin
    n = gb.normal[m].astype(np.float64)
    want = punctual_irradiance(p, n, pl, brute_force_grid(len(pl)), MIN_DISTANCE)
    got = gb.direct_irradiance[m].astype(np.float64)
    err = np.abs(got - want).max(axis=1) / np.maximum(want.max(axis=1), 1e-3)
    bad = (err > GL_REL_TOL).mean()
    print(f"GL clustered vs brute force: {m.sum()} px, median rel err {np.median(err):.1e}, "
          f"{bad * 100:.3f} % above {GL_REL_TOL:g}; sum {got.sum():.4g} vs {want.sum():.4g}")
    assert m.mean() > 0.5 and (want.max(axis=1) > 0.01).mean() > 0.2  # lamps light much of the frame
    assert bad <= GL_OUTLIER_FRACTION
    assert abs(got.sum() / want.sum() - 1) < 1e-3
