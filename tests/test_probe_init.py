"""New probes after a scroll: copy from the coarser cascade, first raycast; the scene-intersection test."""

from __future__ import annotations

import math

import numpy as np
from probe_fixtures import fill_cells, make_world, occupancy_bricks, small_config
from probe_fixtures import probe_intersects as probe_intersects_ref

from clipgi.packing import decode_rgb9e5_array, encode_rgb9e5_array
from clipgi.probes.addressing import probe_ids_in_box
from clipgi.probes.init import COPY_MIN_WEIGHT, copy_probes_from_coarser, init_new_probes
from clipgi.probes.intersect import probes_intersect
from clipgi.probes.volume import (
    WEIGHT_BURIED,
    WEIGHT_COPIED,
    WEIGHT_EMPTY,
    WEIGHT_FIRST_RAYCAST,
    WEIGHT_VALID,
)
from clipgi.scene.lights import UniformSky
from clipgi.trace.sky import sky_arrays

Q9 = 2.0 ** -8  # RGB9E5 rounding: half an ulp, at most 2^-8 of the largest channel


def ids_of(irr, c):
    o, r = irr.clipmap.origins[c], irr.clipmap.resolution
    return probe_ids_in_box(c, o, o + r, r)


def positions(irr, ids):
    o, h, r = irr.clipmap.kernel_args()
    c = ids[:, 0]
    w = o[c] + np.mod(ids[:, 1:] - o[c], r)
    return (w + 0.5) * h[c][:, None]


def copy_from_coarser(irr, ids, sky_cube):
    """NumPy reference of the copy kernel: per fine probe, trilinear of the 6 faces of the next coarser
    cascade holding data (empty / buried probes skipped, weights renormalised, at least COPY_MIN_WEIGHT of
    them), else sky_cube."""
    o, h, r = irr.clipmap.kernel_args()
    faces = decode_rgb9e5_array(irr.faces).astype(np.float64)
    out = np.zeros((len(ids), 6, 3))
    for i, p in enumerate(positions(irr, ids)):
        out[i] = sky_cube
        for cc in range(ids[i, 0] + 1, len(o)):
            g = p / h[cc] - o[cc]
            if np.any(g < 0) or np.any(g >= r):
                continue
            g = np.clip(g - 0.5, 0, r - 1.0)
            i0 = np.minimum(np.floor(g).astype(int), r - 2)
            f = g - i0
            acc, ws = np.zeros((6, 3)), 0.0
            for corner in np.ndindex(2, 2, 2):
                wt = np.prod(np.where(corner, f, 1 - f))
                s = np.mod(o[cc] + i0 + corner, r)
                if wt <= 0 or irr.weight[cc, s[0], s[1], s[2]] in (WEIGHT_EMPTY, WEIGHT_BURIED):
                    continue
                acc += wt * faces[cc, s[0], s[1], s[2]]
                ws += wt
            if ws >= COPY_MIN_WEIGHT:
                out[i] = acc / ws
                break
    return out


def test_copy_reproduces_a_linear_field():
    cfg = small_config()
    irr, _, _ = make_world(cfg, center=(0.2, 0.1, -0.3))
    coarse = ids_of(irr, 1)
    p = positions(irr, coarse)
    grad = np.random.default_rng(1).uniform(0.05, 0.3, (6, 3, 3))
    def field(q):  # positive over the volume
        return 5.0 + np.einsum("fck,nk->nfc", grad, q)

    irr.faces[1, coarse[:, 1], coarse[:, 2], coarse[:, 3]] = encode_rgb9e5_array(field(p))
    irr.weight[1] = WEIGHT_VALID
    fine = ids_of(irr, 0)
    copy_probes_from_coarser(irr, fine, np.zeros((6, 3)))
    got = decode_rgb9e5_array(irr.faces[0, fine[:, 1], fine[:, 2], fine[:, 3]])
    want = field(positions(irr, fine))
    err = np.abs(got - want).max() / want.max()
    print(f"linear field copied to the finer cascade: max relative error {err:.2e} (bound {2 * Q9:.2e})")
    assert err <= 2 * Q9  # trilinear is exact on linear fields; two RGB9E5 roundings remain
    assert np.all(irr.weight[0] == WEIGHT_COPIED)


def test_copy_matches_reference_with_holes_and_sky_fallback():
    rng = np.random.default_rng(5)
    cfg = small_config(probe_cascades=3)
    irr, _, _ = make_world(cfg, center=(-0.7, 0.4, 1.1))
    irr.faces[...] = encode_rgb9e5_array(rng.uniform(0, 4, irr.faces.shape + (3,)))
    irr.weight[1:] = rng.choice([WEIGHT_EMPTY, WEIGHT_VALID, 200, WEIGHT_BURIED], irr.weight[1:].shape,
                                p=[0.4, 0.3, 0.2, 0.1])
    irr.weight[1, :, :, :2] = WEIGHT_EMPTY  # a hole in cascade 1: those probes fall through to cascade 2
    sky_cube = rng.uniform(0, 2, (6, 3))
    for c in (1, 0):
        ids = ids_of(irr, c)
        want = copy_from_coarser(irr, ids, sky_cube)
        copy_probes_from_coarser(irr, ids, sky_cube)
        got = decode_rgb9e5_array(irr.faces[c, ids[:, 1], ids[:, 2], ids[:, 3]])
        scale = want.max(axis=-1, keepdims=True)
        assert np.all(np.abs(got - want) <= Q9 * scale + 1e-9)
    # the coarsest cascade has nothing coarser: sky
    top = ids_of(irr, 2)
    copy_probes_from_coarser(irr, top, sky_cube)
    np.testing.assert_allclose(decode_rgb9e5_array(irr.faces[2]), np.broadcast_to(sky_cube, (8, 4, 8, 6, 3)),
                               rtol=Q9)


def test_intersect_matches_reference():
    rng = np.random.default_rng(2)
    cfg = small_config()
    irr, voxels, _ = make_world(cfg, center=(0.5, -0.2, 0.9))
    al = voxels[1]
    al[...] = np.where(rng.random(al.shape) < 0.01, rng.integers(1, 256, al.shape), 0).astype(np.uint8)
    ids = np.concatenate([ids_of(irr, 0), ids_of(irr, 1)])
    got = probes_intersect(irr, voxels, ids)
    po, ph, pr = irr.clipmap.kernel_args()
    want = [probe_intersects_ref(c, po[c] + np.mod(np.array(s) - po[c], pr), ph, al, *voxels[2:])
            for c, *s in ids]
    print(f"intersecting probes: {int(got.sum())} of {len(ids)}")
    assert np.array_equal(got, want)
    assert 0 < got.sum() < len(ids)


def test_init_first_placement_sky_then_64_rays():
    cfg = small_config()
    irr, voxels, vclip = make_world(cfg)
    irr.clipmap.placed = False
    slabs = irr.clipmap.recenter((0.0, 0.0, 0.0))
    L, Lg = 1.0, 0.25
    fill_cells(voxels, vclip, lambda p: p[..., 1] < 0.0, (Lg, Lg, Lg))
    sky_map, sky_cube = sky_arrays(UniformSky((L, L, L)))
    stats = init_new_probes(irr, slabs, voxels, sky_map, sky_cube, cfg)
    print(f"init stats {stats}")
    top = ids_of(irr, 1)
    wt = irr.weight[1, top[:, 1], top[:, 2], top[:, 3]]
    assert np.all((wt == WEIGHT_FIRST_RAYCAST) | (wt == WEIGHT_BURIED))  # every coarsest probe traced
    fine = ids_of(irr, 0)
    inter = probes_intersect(irr, voxels, fine)
    wf = irr.weight[0, fine[:, 1], fine[:, 2], fine[:, 3]]
    assert np.all(np.isin(wf[inter], [WEIGHT_FIRST_RAYCAST, WEIGHT_BURIED]))
    assert np.all(wf[~inter] == WEIGHT_COPIED)
    assert stats["rays"] == stats["traced"] * cfg.rays_new_probe
    assert stats["copied"] == irr.weight.size
    # a coarsest probe above the floor: sky on +y, the floor on -y (64 rays: the floor's grazing band and
    # the ray set's quadrature leave a few per cent)
    p = positions(irr, top)
    above = (p[:, 1] > 0) & (wt == WEIGHT_FIRST_RAYCAST)
    E = decode_rgb9e5_array(irr.faces[1, top[above, 1], top[above, 2], top[above, 3]])[..., 0]
    np.testing.assert_allclose(E[:, 2], math.pi * L, rtol=2 * Q9)
    assert np.all(E[:, 3] < 0.5 * math.pi * L) and np.all(E[:, 3] >= math.pi * Lg * (1 - 2 * Q9))
    # free-space fine probes above the floor copied the traced coarse values, not the plain sky
    free_above = ~inter & (positions(irr, fine)[:, 1] > 0.3)
    Ef = decode_rgb9e5_array(irr.faces[0, fine[free_above, 1], fine[free_above, 2], fine[free_above, 3]])
    assert np.all(Ef[:, 3, 0] < 0.6 * math.pi * L)


def test_scroll_initialises_only_the_new_slab():
    cfg = small_config()
    irr, voxels, _ = make_world(cfg)
    sky_map, sky_cube = sky_arrays(UniformSky((1.0, 1.0, 1.0)))
    irr.faces[...] = encode_rgb9e5_array(np.full(irr.faces.shape + (3,), 9.0))
    irr.weight[...] = 200
    before_w, before_f = irr.weight.copy(), irr.faces.copy()
    slabs = irr.clipmap.recenter((2 * cfg.probe_cell_size + 0.01, 0.0, 0.0))
    assert [s.cascade for s in slabs] == [0] and slabs[0].shape == (2, 4, 8)
    init_new_probes(irr, slabs, voxels, sky_map, sky_cube, cfg)
    new = probe_ids_in_box(0, slabs[0].lo, slabs[0].hi, irr.clipmap.resolution)
    mask = np.zeros(irr.weight.shape, bool)
    mask[new[:, 0], new[:, 1], new[:, 2], new[:, 3]] = True
    assert np.array_equal(irr.weight[~mask], before_w[~mask])
    assert np.array_equal(irr.faces[~mask], before_f[~mask])
    assert np.all(irr.weight[mask] == WEIGHT_COPIED)  # empty scene: nothing intersects, not coarsest
    np.testing.assert_allclose(decode_rgb9e5_array(irr.faces[mask]), 9.0, rtol=Q9)  # copied from cascade 1


def test_brick_occupancy_and_the_brick_scan_match_the_plain_scan():
    """Resolutions that are not multiples of the brick (partial bricks), a world off-centre (wrapped storage),
    nearly empty and half full alpha: the brick-skipping scan answers exactly as the reference."""
    from clipgi.probes.intersect import occupancy_bricks as kernel_occupancy_bricks

    rng = np.random.default_rng(7)
    cfg = small_config(voxel_resolution=(22, 10, 18))
    irr, voxels, _ = make_world(cfg, center=(3.3, -1.7, 2.1))
    al = voxels[1]
    ids = np.concatenate([ids_of(irr, 0), ids_of(irr, 1)])
    po, ph, pr = irr.clipmap.kernel_args()
    for density in (0.002, 0.5):
        al[...] = np.where(rng.random(al.shape) < density, rng.integers(1, 256, al.shape), 0).astype(np.uint8)
        np.testing.assert_array_equal(kernel_occupancy_bricks(al), occupancy_bricks(al))
        got = probes_intersect(irr, voxels, ids)
        want = [probe_intersects_ref(c, po[c] + np.mod(np.array(s) - po[c], pr), ph, al, *voxels[2:])
                for c, *s in ids]
        np.testing.assert_array_equal(got, want)
        assert 0 < got.sum() < len(got) or density > 0.1
