"""Probe tracing and blending: analytic skies / floors, the blend and weight rules, buried probes, and the
kernel against its NumPy reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from probe_fixtures import fill_cells, make_world, small_config
from probe_fixtures import trace_probes as trace_probes_ref

from clipgi.packing import decode_rgb9e5_array, encode_rgb9e5_array
from clipgi.probes.addressing import probe_ids_in_box
from clipgi.probes.init import reset_after_sky_change
from clipgi.probes.sampling import irradiance_at
from clipgi.probes.update import STATUS_BLENDED, STATUS_BURIED, STATUS_TAKEN, blend_weight_value, trace_probes
from clipgi.probes.volume import (
    WEIGHT_BURIED,
    WEIGHT_CONVERGED,
    WEIGHT_COPIED,
    WEIGHT_EMPTY,
    WEIGHT_FIRST_RAYCAST,
    WEIGHT_SKY_CHANGED,
    WEIGHT_VALID,
)
from clipgi.scene.lights import UniformSky
from clipgi.trace.directions import face_weights, ray_directions
from clipgi.trace.sky import sky_arrays

Q9 = 2.0 ** -8  # RGB9E5 rounding: half an ulp, at most 2^-8 of the largest channel


def all_ids(irr, cascade):
    o, r = irr.clipmap.origins[cascade], irr.clipmap.resolution
    return probe_ids_in_box(cascade, o, o + r, r)


def test_uniform_sky_gives_pi_L_on_every_face():
    cfg = small_config()
    irr, voxels, _ = make_world(cfg)
    L = np.array([1.0, 0.5, 0.25])
    sky_map, _ = sky_arrays(UniformSky(tuple(L)))
    ids = np.concatenate([all_ids(irr, 0), all_ids(irr, 1)])
    out = trace_probes(irr, voxels, ids, 1024, sky_map, cfg)
    # face_weights are normalised so a uniform radiance is integrated exactly: the only error left is
    # float round-off in the traced sums and RGB9E5 quantisation (2^-9 of the largest channel) when stored.
    np.testing.assert_allclose(out["traced"], np.broadcast_to(math.pi * L, out["traced"].shape), rtol=1e-9)
    stored = decode_rgb9e5_array(irr.faces[ids[:, 0], ids[:, 1], ids[:, 2], ids[:, 3]])
    err = np.abs(stored - math.pi * L).max()
    print(f"uniform sky: max |stored - pi L| = {err:.2e} (bound {Q9 * math.pi:.2e})")
    assert err <= Q9 * math.pi * L.max()
    assert np.all(out["status"] == STATUS_TAKEN)
    assert np.all(irr.weight[ids[:, 0], ids[:, 1], ids[:, 2], ids[:, 3]] == WEIGHT_VALID)
    assert out["rays"] == len(ids) * 1024


def test_half_space_floor_and_sky():
    cfg = small_config()
    irr, voxels, vclip = make_world(cfg)
    L, Lg = 1.0, 0.25  # both exact in RGB9E5
    fill_cells(voxels, vclip, lambda p: p[..., 1] < 0.0, (Lg, Lg, Lg))
    sky_map, _ = sky_arrays(UniformSky((L, L, L)))
    # the two probes of cascade 0 nearest the centre, above the floor at y = 0.225 and 0.675
    po = irr.clipmap.origins[0]
    ids = np.array([[0, *np.mod(po + np.array([4, k, 4]), irr.clipmap.resolution)] for k in (2, 3)])
    out = trace_probes(irr, voxels, ids, 1024, sky_map, cfg)
    E = out["traced"][:, :, 0]
    fw = face_weights(ray_directions(1024))
    d = ray_directions(1024)
    lo, hi = vclip.bounds(vclip.cascades - 1)
    for k, y0 in enumerate((0.225, 0.675)):
        p = out["origins"][k]
        assert abs(p[1] - y0) < 1e-12  # free space: not nudged
        # Rays below the horizon by less than theta_m = atan(y0 / R) leave the voxels (or pass t_max)
        # before reaching the floor and see the sky: R = nearest horizontal distance to the reach limit.
        R = min(cfg.max_distance, float(np.min(np.concatenate([p[[0, 2]] - lo[[0, 2]], hi[[0, 2]] - p[[0, 2]]]))))
        theta = math.atan(y0 / R)
        # quadrature of the half-space split by the fixed ray set (deterministic):
        quad = np.abs(fw[d[:, 1] > 0].sum(axis=0) - math.pi / 2)
        print(f"y0={y0}: E/pi = {np.round(E[k] / math.pi, 4)}, theta_m={math.degrees(theta):.2f} deg")
        assert abs(E[k, 2] - math.pi * L) <= 1e-9  # +y: only sky above
        # -y: missed grazing rays carry weight <= integral of sin(el) over the band ~ pi theta^2
        assert abs(E[k, 3] - math.pi * Lg) <= math.pi * theta ** 2 * (L - Lg) + Q9 * math.pi
        side = math.pi * (L + Lg) / 2  # half of each side face's cosine lobe sees sky, half the floor
        for f in (0, 1, 4, 5):
            bound = 2 * theta * (L - Lg) + quad[f] * (L - Lg) + Q9 * math.pi
            assert abs(E[k, f] - side) <= bound, (f, E[k, f], side, bound)
            assert E[k, f] >= side - quad[f] * (L - Lg) - 1e-9  # misses only ever add sky (brighter)


def test_blend_rule_converges_and_weight_rises():
    cfg = small_config()
    irr, voxels, _ = make_world(cfg)
    sky_map, _ = sky_arrays(UniformSky((1.0, 1.0, 1.0)))
    ids = all_ids(irr, 0)[:16]
    c, x, y, z = ids.T
    start = 0.5 * math.pi
    irr.faces[c, x, y, z] = encode_rgb9e5_array(np.full((16, 6, 3), start))
    irr.weight[c, x, y, z] = WEIGHT_FIRST_RAYCAST
    old = start
    weights = []
    for it in range(40):
        tag = int(irr.weight[c[0], x[0], y[0], z[0]])
        out = trace_probes(irr, voxels, ids, 64, sky_map, cfg)
        assert np.all(out["status"] == STATUS_BLENDED)
        k = cfg.probe_blend_min + cfg.probe_blend_extra / (1 + tag)
        expect = old + k * (math.pi - old)
        got = decode_rgb9e5_array(irr.faces[c, x, y, z])
        assert np.all(np.abs(got - expect) <= Q9 * expect + 1e-12), (it, got.max(), expect)
        old = float(got[0, 0, 0])
        weights.append(int(irr.weight[c[0], x[0], y[0], z[0]]))
        if weights[-1] == WEIGHT_CONVERGED:
            break
    print(f"weights over updates: {weights}")
    assert weights[0] < 200  # far from the traced value: low weight
    assert weights == sorted(weights)  # rises as the probe stops changing
    assert weights[-1] == WEIGHT_CONVERGED
    # RGB9E5 stalls the lerp once k |traced - old| is below half an ulp (<= 2^-9 of the value, relative):
    # |old - traced| <= 2^-9 / k_min relative, k_min = probe_blend_min
    stall = 2.0 ** -9 / cfg.probe_blend_min
    print(f"converged to {old:.5f} vs pi: relative {abs(old / math.pi - 1):.2e} (stall bound {stall:.2e})")
    assert abs(old - math.pi) <= stall * math.pi


def test_weight_formula_values():
    # clamp(1 + 1.51/255 - d, 3.2/255, 1) * 255, rounded; 254 is reserved for WEIGHT_BURIED
    assert blend_weight_value(0.0) == 255
    assert blend_weight_value(2.0 / 255) == 255  # 254.51 rounds up
    assert blend_weight_value(2.2 / 255) == 253  # 254.31 would be 254 = buried: skipped
    assert blend_weight_value(0.5) == round(255 * (1 + 1.51 / 255 - 0.5))
    assert blend_weight_value(5.0) == 3  # floor 3.2/255


def test_copied_probe_takes_first_trace_at_once():
    cfg = small_config()
    irr, voxels, _ = make_world(cfg)
    sky_map, _ = sky_arrays(UniformSky((2.0, 2.0, 2.0)))
    ids = all_ids(irr, 1)[:8]
    c, x, y, z = ids.T
    irr.faces[c, x, y, z] = encode_rgb9e5_array(np.full((8, 6, 3), 100.0))
    irr.weight[c, x, y, z] = WEIGHT_COPIED
    out = trace_probes(irr, voxels, ids, 64, sky_map, cfg)
    assert np.all(out["status"] == STATUS_TAKEN)
    np.testing.assert_allclose(decode_rgb9e5_array(irr.faces[c, x, y, z]), 2 * math.pi, rtol=Q9)
    assert np.all(irr.weight[c, x, y, z] == WEIGHT_VALID)


def test_fixed_weight_and_sky_change_reset():
    cfg = small_config()
    irr, voxels, _ = make_world(cfg)
    sky_map, _ = sky_arrays(UniformSky((1.0, 1.0, 1.0)))
    ids = all_ids(irr, 0)
    trace_probes(irr, voxels, ids[:100], 64, sky_map, cfg, fixed_weight=WEIGHT_FIRST_RAYCAST)
    c, x, y, z = ids.T
    assert np.all(irr.weight[c[:100], x[:100], y[:100], z[:100]] == WEIGHT_FIRST_RAYCAST)
    irr.weight[c[100:110], x[100:110], y[100:110], z[100:110]] = WEIGHT_COPIED
    irr.weight[c[110:120], x[110:120], y[110:120], z[110:120]] = WEIGHT_BURIED
    irr.weight[c[120:130], x[120:130], y[120:130], z[120:130]] = WEIGHT_CONVERGED
    before = irr.faces.copy()
    n = reset_after_sky_change(irr)
    assert n == 110
    w = irr.weight[c, x, y, z]
    assert np.all(w[:100] == WEIGHT_SKY_CHANGED) and np.all(w[120:130] == WEIGHT_SKY_CHANGED)
    assert np.all(w[100:110] == WEIGHT_COPIED) and np.all(w[110:120] == WEIGHT_BURIED)
    assert np.all(w[130:] == WEIGHT_EMPTY)
    assert np.array_equal(before, irr.faces)  # values kept


def _solid_floor_world(top, **kw):
    cfg = small_config(**kw)
    irr, voxels, vclip = make_world(cfg)
    fill_cells(voxels, vclip, lambda p: p[..., 1] < top, (0.25, 0.25, 0.25))
    sky_map, sky_cube = sky_arrays(UniformSky((1.0, 1.0, 1.0)))
    return cfg, irr, voxels, sky_map, sky_cube


def test_probe_in_solid_is_buried_and_does_not_poison_the_sampler():
    # floor top at y = -0.25: cascade-0 probes at y = -0.675 lie 0.425 m = 1.7 voxels deep (> 1.25: buried),
    # those at y = -0.225 are just above it. 8 probe layers and 1-cell border fades so that the sample
    # points below are served by cascade 0 alone.
    cfg, irr, voxels, sky_map, sky_cube = _solid_floor_world(-0.25, probe_resolution=(8, 8, 8),
                                                             border_fade_cells_xz=1.0, border_fade_cells_y=1.0)
    ids = all_ids(irr, 0)
    c, x, y, z = ids.T
    irr.faces[c, x, y, z] = encode_rgb9e5_array(np.full((len(ids), 6, 3), 1.0))
    irr.weight[c, x, y, z] = WEIGHT_COPIED
    out = trace_probes(irr, voxels, ids, 256, sky_map, cfg)
    oy, ny = irr.clipmap.origins[0, 1], irr.clipmap.resolution[1]
    py = (oy + np.mod(y - oy, ny) + 0.5) * 0.45
    buried = out["status"] == STATUS_BURIED
    assert np.all(buried[np.isclose(py, -0.675)]), "the probes 1.7 voxels deep are buried"
    assert not np.any(buried[py > -0.5]), "probes above the floor are not"
    assert np.all(irr.weight[c[buried], x[buried], y[buried], z[buried]] == WEIGHT_BURIED)
    # a buried probe keeps its old values (never written black)
    np.testing.assert_allclose(decode_rgb9e5_array(irr.faces[c[buried], x[buried], y[buried], z[buried]]), 1.0)
    # points whose trilinear stencil spans the buried layer (y = -0.675) and the lit one (y = -0.225)
    # sample the lit layer only, not a blend toward zero
    pts = np.array([[0.1, -0.4, 0.1], [0.3, -0.35, -0.2]])
    nrm = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    got = irradiance_at(irr, pts, nrm, sky_cube)
    lit = irradiance_at(irr, pts * [1, 0, 1] + [0, -0.225, 0], nrm, sky_cube)
    print(f"sample beside buried probes {got[:, 0]}, lit layer {lit[:, 0]}")
    np.testing.assert_allclose(got, lit, rtol=1e-6)
    # what a naive "black" buried probe would have done (stencil weight 0.39 and 0.28 on the buried layer)
    irr.weight[c[buried], x[buried], y[buried], z[buried]] = WEIGHT_VALID
    irr.faces[c[buried], x[buried], y[buried], z[buried]] = 0
    naive = irradiance_at(irr, pts, nrm, sky_cube)
    assert np.all(naive[:, 0] < 0.8 * got[:, 0])


def test_probe_just_inside_a_wall_is_nudged_out():
    # floor top at y = 0: the probe at y = -0.225 is 0.225 m = 0.9 voxel deep; the shortest way out is
    # 1.0 voxel along +y (every shorter offset, diagonals included, stays in the solid layer) -> y = 0.025
    cfg, irr, voxels, sky_map, _ = _solid_floor_world(0.0)
    po = irr.clipmap.origins[0]
    ids = np.array([[0, *np.mod(po + np.array([4, 1, 4]), irr.clipmap.resolution)]])  # y = -0.225
    out = trace_probes(irr, voxels, ids, 256, sky_map, cfg)
    assert out["status"][0] == STATUS_TAKEN
    np.testing.assert_allclose(out["origins"][0], [0.225, 0.025, 0.225], atol=1e-12)
    E = out["traced"][0, :, 0]
    assert abs(E[2] - math.pi) < 1e-9 and abs(E[3] - 0.25 * math.pi) < 0.01 * math.pi


def test_kernel_matches_numpy_reference_on_random_worlds():
    rng = np.random.default_rng(7)
    cfg = small_config()
    irr, voxels, vclip = make_world(cfg, center=(0.3, 0.1, -0.2))
    # random boxes of random opacity and colour, plus a solid chunk that buries a few probes
    for _ in range(12):
        lo = rng.uniform(-4, 3, 3)
        hi = lo + rng.uniform(0.2, 2.0, 3)
        a8 = int(rng.choice([40, 128, 255]))
        fill_cells(voxels, vclip, lambda p, lo=lo, hi=hi: np.all((p >= lo) & (p < hi), axis=-1),
                   rng.uniform(0, 3, 3), a8)
    fill_cells(voxels, vclip, lambda p: np.all(np.abs(p - [1.0, -0.5, 1.0]) < 0.7, axis=-1), (0.5, 0.4, 0.3))
    sky_map = rng.uniform(0.2, 2.0, (8, 16, 3)).astype(np.float32)
    # random existing state of every kind
    n_probe = irr.weight.size
    irr.faces[...] = encode_rgb9e5_array(rng.uniform(0, 5, irr.faces.shape + (3,)))
    states = np.array([WEIGHT_EMPTY, WEIGHT_COPIED, WEIGHT_FIRST_RAYCAST, WEIGHT_VALID, WEIGHT_SKY_CHANGED, 100,
                       250, WEIGHT_BURIED])
    irr.weight[...] = rng.choice(states, irr.weight.shape)
    flat = rng.choice(n_probe, 60, replace=False)
    ids = np.stack(np.unravel_index(flat, irr.weight.shape), axis=1).astype(np.int64)
    ref_faces, ref_weight, ref_traced, ref_status = trace_probes_ref(irr, voxels, ids, 64, sky_map, cfg)
    out = trace_probes(irr, voxels, ids, 64, sky_map, cfg)
    print(f"statuses {np.bincount(out['status'], minlength=3)} (blended, taken, buried)")
    assert np.array_equal(out["status"], ref_status)
    np.testing.assert_allclose(out["traced"], ref_traced, rtol=1e-9, atol=1e-12)
    a, b = decode_rgb9e5_array(irr.faces), decode_rgb9e5_array(ref_faces)
    scale = np.maximum(a.max(axis=-1, keepdims=True), b.max(axis=-1, keepdims=True))
    assert np.all(np.abs(a - b) <= Q9 * scale + 1e-12)
    assert np.abs(irr.weight.astype(int) - ref_weight.astype(int)).max() <= 1
    assert np.count_nonzero(ref_status == STATUS_BURIED) >= 1


def test_probes_outside_the_voxels_see_the_sky():
    cfg = small_config(probe_cascades=3)
    irr, voxels, _ = make_world(cfg)
    L = 0.7
    sky_map, _ = sky_arrays(UniformSky((L, L, L)))
    # coarsest probe cascade (cell 4.05 m, 32 x 16 x 32 m) reaches beyond the coarsest voxels (36 x 18 x 36 m)
    ids = all_ids(irr, 2)
    out = trace_probes(irr, voxels, ids, 64, sky_map, cfg)
    np.testing.assert_allclose(out["traced"], math.pi * L, rtol=1e-6)  # float32 sky map


@pytest.mark.parametrize("kw, match", [
    ({"ids": np.zeros((3, 3), np.int64)}, "probe ids"),
    ({"ids": np.array([[5, 0, 0, 0]])}, "cascade"),
    ({"ids": np.array([[0, 0, 9, 0]])}, "sy"),
    ({"ids": np.array([[0, 1, 1, 1], [0, 1, 1, 1]])}, "repeat"),
    ({"ray_count": 0}, "ray_count"),
    ({"sky_map": np.zeros((4, 4))}, "sky_map"),
    ({"rotation": np.ones((3, 3))}, "rotation"),
])
def test_bad_input(kw, match):
    cfg = small_config()
    irr, voxels, _ = make_world(cfg)
    args = {"ids": np.array([[0, 1, 1, 1]]), "ray_count": 64, "sky_map": np.ones((1, 1, 3), np.float32)}
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        trace_probes(irr, voxels, args["ids"], args["ray_count"], args["sky_map"], cfg,
                     rotation=kw.get("rotation"))


def test_bad_voxels():
    cfg = small_config()
    irr, voxels, _ = make_world(cfg)
    with pytest.raises(ValueError, match="voxels"):
        trace_probes(irr, (voxels[0].astype(np.float32),) + voxels[1:], np.array([[0, 1, 1, 1]]), 64,
                     np.ones((1, 1, 3), np.float32), cfg)
