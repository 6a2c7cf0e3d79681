"""Per-frame probe selection: frustum / occlusion culling, queues, ray budget, bias toward near and
unconverged probes; and the per-frame update_probes step."""

from __future__ import annotations

import math

import numpy as np
import pytest
from probe_fixtures import fill_cells, make_world, small_config
from probe_fixtures import occupancy_bricks as occupancy_bricks_ref
from probe_fixtures import probe_intersects as probe_intersects_ref

from clipgi.probes.frame import update_probes
from clipgi.probes.selection import (
    QUEUE_FREE,
    BUDGET_SHARES,
    QUEUE_INITIAL,
    QUEUE_INTERSECTING,
    SelectionState,
    candidate_map,
    hash_uniform,
    pick_candidates,
    select_probes,
)
from clipgi.probes.volume import WEIGHT_BURIED, WEIGHT_CONVERGED, WEIGHT_COPIED, WEIGHT_EMPTY
from clipgi.scene.camera import Camera
from clipgi.scene.lights import UniformSky
from clipgi.trace.sky import sky_arrays

CAM = Camera((0.1, 0.3, 0.2), (0.1, 0.3, -5.0), fov_deg=60, width=64, height=36)

FEEDBACK_ALBEDO = (0.5, 0.5, 0.5)  # the feedback samples' albedo (the voxels keep it: config.bounce_at_hit)


def classify_probes(irr, voxels, camera, depth, occlusion_cells):
    """NumPy reference of the classification pass (no depth footprint: depth=None only)."""
    assert depth is None
    o, h, r = irr.clipmap.kernel_args()
    queue = np.full(irr.weight.shape, -1, np.int8)
    score = np.zeros(irr.weight.shape)
    view, proj = camera.camera_from_world, camera.clip_from_camera
    tx, ty = 1 / proj[0, 0], 1 / proj[1, 1]
    for idx in np.ndindex(irr.weight.shape):
        c, s = idx[0], np.array(idx[1:])
        w8 = irr.weight[idx]
        if w8 == WEIGHT_CONVERGED:
            continue
        wc = o[c] + np.mod(s - o[c], r)
        p = (wc + 0.5) * h[c]
        if c > 0:  # support wholly where the finer cascade is used alone: never sampled, never traced
            cfg = irr.config
            m = np.array([cfg.border_fade_cells_xz, cfg.border_fade_cells_y, cfg.border_fade_cells_xz]) + 1
            flo, fhi = o[c - 1] * h[c - 1] + m * h[c - 1], (o[c - 1] + r) * h[c - 1] - m * h[c - 1]
            if np.all(p - h[c] >= flo) and np.all(p + h[c] <= fhi):
                continue
        reach = math.sqrt(3) * h[c]
        x, y, zc = (view @ np.append(p, 1.0))[:3]
        z = -zc
        if z < camera.near - reach:
            continue
        if max((x - tx * z), (-x - tx * z)) / math.hypot(1, tx) > reach:
            continue
        if max((y - ty * z), (-y - ty * z)) / math.hypot(1, ty) > reach:
            continue
        w = w8 / 255
        if w8 == WEIGHT_BURIED:
            q, w = QUEUE_INTERSECTING, 1.0
        elif probe_intersects_ref(c, wc, h, voxels[1], *voxels[2:]):
            q = QUEUE_INITIAL if w8 in (WEIGHT_EMPTY, WEIGHT_COPIED) else QUEUE_INTERSECTING
        else:
            q = QUEUE_INITIAL if w8 == WEIGHT_EMPTY else QUEUE_FREE
        queue[idx] = q
        dist = np.linalg.norm(p - camera.position)
        score[idx] = (1 - (1 - w) ** 2) * min((1 + dist) / (r.max() * h[c]), 1)
    return queue, score


def world(seed=0):
    rng = np.random.default_rng(seed)
    cfg = small_config(queue_initial=40, queue_intersecting=12, queue_free=6, rays_initial=64,
                       rays_intersecting=256, rays_free=256, ray_budget=10_000)
    irr, voxels, vclip = make_world(cfg, center=CAM.position)
    fill_cells(voxels, vclip, lambda p: p[..., 1] < -0.4, (0.3, 0.3, 0.3))
    irr.weight[...] = rng.choice([WEIGHT_EMPTY, WEIGHT_COPIED, 3, 50, 150, 250, WEIGHT_CONVERGED, WEIGHT_BURIED],
                                 irr.weight.shape)
    return cfg, irr, voxels


def test_classification_matches_reference():
    cfg, irr, voxels = world()
    queue, score, _ = candidate_map(irr, voxels, CAM, None, cfg)
    q_ref, s_ref = classify_probes(irr, voxels, CAM, None, cfg.probe_occlusion_cells)
    print(f"candidates per queue: {[int((queue == q).sum()) for q in range(3)]} of {queue.size}")
    assert np.array_equal(queue, q_ref)
    m = queue >= 0
    np.testing.assert_allclose(score[m], s_ref[m], rtol=1e-6)
    assert 0 < m.sum() < queue.size  # the frustum culls
    assert not np.any(m[irr.weight == WEIGHT_CONVERGED])


def selected_positions(irr, ids):
    o, h, r = irr.clipmap.kernel_args()
    c = ids[:, 0]
    return (o[c] + np.mod(ids[:, 1:] - o[c], r) + 0.5) * h[c][:, None]


def test_selection_respects_frustum_queues_budget_and_is_reproducible():
    cfg, irr, voxels = world()
    a = select_probes(irr, voxels, CAM, None, cfg, np.random.default_rng(42), SelectionState())
    b = select_probes(irr, voxels, CAM, None, cfg, np.random.default_rng(42), SelectionState())
    for qa, qb in zip(a.queues, b.queues):
        assert np.array_equal(qa, qb)
    print(f"selection stats {a.stats}, rays {a.total_rays}")
    limits = (cfg.queue_initial, cfg.queue_intersecting, cfg.queue_free)
    queue, _, _ = candidate_map(irr, voxels, CAM, None, cfg)
    for q, ids in enumerate(a.queues):
        assert len(ids) <= limits[q]
        assert np.all(queue[ids[:, 0], ids[:, 1], ids[:, 2], ids[:, 3]] == q)  # only candidates of that queue
        assert np.all(irr.weight[ids[:, 0], ids[:, 1], ids[:, 2], ids[:, 3]] != WEIGHT_CONVERGED)
    assert a.total_rays <= cfg.ray_budget
    # every selected probe is within the probe reach of the view frustum (in front of the camera)
    p = selected_positions(irr, np.concatenate(a.queues))
    zc = (CAM.camera_from_world @ np.c_[p, np.ones(len(p))].T)[2]
    assert np.all(-zc > -math.sqrt(3) * cfg.probe_cell_size * 3)
    # a tight budget is shared: every queue keeps its guaranteed share, leftovers go by priority
    tight = cfg.with_overrides(ray_budget=40 * 64 + 3 * 256)
    t = select_probes(irr, voxels, CAM, None, tight, np.random.default_rng(42), SelectionState())
    assert t.total_rays <= tight.ray_budget
    rays = (tight.rays_initial, tight.rays_intersecting, tight.rays_free)
    full = [len(x) for x in a.queues]
    for q in range(3):
        assert len(t.queues[q]) >= min(full[q], int(tight.ray_budget * BUDGET_SHARES[q]) // rays[q])
        np.testing.assert_array_equal(t.queues[q], a.queues[q][:len(t.queues[q])])  # the most urgent kept


def hash_uniform_ref(seed, i):
    """NumPy reference of selection.hash_uniform (lowbias32 of i * golden + seed, 32-bit)."""
    m = np.uint64(0xFFFFFFFF)
    x = (np.asarray(i, np.uint64) * np.uint64(0x9E3779B1) + np.uint64(seed)) & m
    x ^= x >> np.uint64(16)
    x = (x * np.uint64(0x7FEB352D)) & m
    x ^= x >> np.uint64(15)
    x = (x * np.uint64(0x846CA68B)) & m
    x ^= x >> np.uint64(16)
    return (x.astype(np.float64) + 0.5) / 2.0 ** 32


def test_pick_candidates_matches_reference_and_its_draws_are_uniform():
    """The kernel's pick equals the NumPy one (key = u score <= p[queue]) on random classifications, edge
    seeds and p in {0, 1} included; its u are uniform and independent of the index (KS and lag correlation)."""
    rng = np.random.default_rng(3)
    for seed, p in ((0, (0.3, 0.5, 1.0)), (2 ** 32 - 1, (0.0, 1.0, 0.01)), (12345, (0.7, 0.2, 0.4))):
        n = 5000
        queue = rng.integers(-1, 3, n).astype(np.int8)
        score = rng.random(n).astype(np.float32)
        counts = np.zeros((2, 3), np.int64)
        idx, key = np.empty(n, np.int64), np.empty(n, np.float64)
        k = pick_candidates(queue, score, np.array(p), seed, counts, idx, key)
        u = hash_uniform_ref(seed, np.arange(n))
        ref_key = u * score
        cand = queue >= 0
        pick = cand & (ref_key <= np.array(p)[np.maximum(queue, 0)])
        np.testing.assert_array_equal(idx[:k], np.flatnonzero(pick))
        np.testing.assert_allclose(key[:k], ref_key[pick], rtol=1e-12)
        np.testing.assert_array_equal(counts, [[np.sum(queue == q) for q in range(3)],
                                               [np.sum(pick & (queue == q)) for q in range(3)]])
    assert hash_uniform(7, 11) == hash_uniform_ref(7, 11)
    u = hash_uniform_ref(99, np.arange(200_000))
    d = np.abs(np.sort(u) - (np.arange(len(u)) + 0.5) / len(u)).max()
    assert d < 1.63 / math.sqrt(len(u))  # Kolmogorov-Smirnov at the 1 % level
    assert abs(np.corrcoef(u[:-1], u[1:])[0, 1]) < 4 / math.sqrt(len(u))  # neighbours' draws uncorrelated
    assert abs(np.corrcoef(u, hash_uniform_ref(100, np.arange(len(u))))[0, 1]) < 4 / math.sqrt(len(u))  # next seed


def test_the_prefiltered_classification_picks_exactly_what_the_full_one_would(monkeypatch):
    """select_probes draws the pick inside the classification and skips the occlusion / intersection tests of
    probes no queue they could land in would pick: over frames of adapting p (down to a few picks of
    thousands), with and without a depth buffer, the queues equal those of the full classification."""
    import clipgi.probes.selection as selection

    cfg, irr, voxels = world(3)
    depth = np.random.default_rng(4).uniform(0.5, 6.0, (36, 64)).astype(np.float32)
    full = selection._classify

    def no_prefilter(volume, voxels_, camera, depth_, config, cache, seed=0, p=None):
        return full(volume, voxels_, camera, depth_, config, cache, seed, None)

    for d in (None, depth):
        runs = []
        for patched in (False, True):
            if patched:
                monkeypatch.setattr(selection, "_classify", no_prefilter)
            st, rng, picks = SelectionState(), np.random.default_rng(8), []
            for _ in range(6):
                sel = select_probes(irr, voxels, CAM, d, cfg, rng, st)
                picks.append((sel.queues, sel.stats["picked"], sel.stats["in_view"]))
            runs.append((picks, st.p.copy()))
            monkeypatch.setattr(selection, "_classify", full)
        (a, pa), (b, pb) = runs
        np.testing.assert_array_equal(pa, pb)
        for (qa, ka, va), (qb, kb, vb) in zip(a, b):
            assert ka == kb and va == vb
            for x, y in zip(qa, qb):
                np.testing.assert_array_equal(x, y)
        assert sum(len(x) for x in a[-1][0]) > 0 and min(pa) < 0.2  # it picked, with p well below 1


def test_converged_probes_are_never_chosen():
    cfg, irr, voxels = world()
    irr.weight[...] = WEIGHT_CONVERGED
    irr.weight[0, 3, 1, 0] = 100
    st = SelectionState()
    for f in range(5):
        s = select_probes(irr, voxels, CAM, None, cfg, np.random.default_rng(f), st)
        allq = np.concatenate(s.queues)
        assert len(allq) <= 1
        if len(allq):
            assert allq[0].tolist() == [0, 3, 1, 0]


def _draw(irr, voxels, cfg, rng, frames=30):
    st = SelectionState()
    picked = []
    for _ in range(frames):
        picked.append(select_probes(irr, voxels, CAM, None, cfg, rng, st).queues[QUEUE_FREE])
    return np.concatenate(picked), st


def test_nearer_and_less_converged_are_favoured():
    cfg, irr, voxels = world()
    rng = np.random.default_rng(9)
    voxels[1][...] = 0  # everything is free space: one queue
    cfg = cfg.with_overrides(queue_free=20, ray_budget=10**9)
    # (a) convergence: half the probes at w = 20/255, half at 240/255, same distances
    irr.weight[...] = rng.choice([20, 240], irr.weight.shape)
    queue, _, dist = candidate_map(irr, voxels, CAM, None, cfg)
    cand = queue == QUEUE_FREE
    ids, st = _draw(irr, voxels, cfg, rng)
    frac_low = np.mean(irr.weight[tuple(ids.T)] == 20)
    base_low = np.mean(irr.weight[cand] == 20)
    # 600 draws: a binomial share's standard error is <= 0.5 / sqrt(600) = 0.02; demand 10 of them
    print(f"share of unconverged among selected {frac_low:.2f} vs candidates {base_low:.2f}; p={st.p}")
    assert frac_low > base_low + 0.2
    assert 0 < st.p[QUEUE_FREE] < 1  # p adapted toward the limit
    # (b) distance: equal weights; the distance factor saturate((1 + dist) / B) of picked probes is smaller
    irr.weight[...] = 100
    _, h, r = irr.clipmap.kernel_args()
    box = (r.max() * h)[:, None, None, None]
    factor = np.minimum((1 + dist) / box, 1.0)
    ids, _ = _draw(irr, voxels, cfg, rng)
    f_sel, f_cand = factor[tuple(ids.T)].mean(), factor[cand].mean()
    sd = factor[cand].std() / math.sqrt(len(ids))
    print(f"distance factor: picked {f_sel:.3f} vs candidates {f_cand:.3f} (sd of a random pick {sd:.3f})")
    assert f_sel < f_cand - 5 * sd


def test_depth_buffer_occludes_probes_behind_a_wall():
    cfg, irr, voxels = world()
    irr.weight[...] = 100
    depth = np.full((CAM.height, CAM.width), 1.0, np.float32)  # a wall 1 m in front of the camera
    q_open, _, _ = candidate_map(irr, voxels, CAM, None, cfg)
    q_wall, _, _ = candidate_map(irr, voxels, CAM, depth, cfg)
    o, h, r = irr.clipmap.kernel_args()
    p = np.stack(np.meshgrid(*[np.arange(n) for n in irr.weight.shape[1:]], indexing="ij"), -1)
    kept = (q_wall >= 0)
    assert kept.sum() < (q_open >= 0).sum()
    # every kept on-screen probe is within 1 m + 2 cells (+ its reach) of the camera plane
    for c in range(irr.weight.shape[0]):
        w = o[c] + np.mod(p - o[c], r)
        pos = (w + 0.5) * h[c]
        zd = -(np.einsum("ij,...j->...i", CAM.camera_from_world[:3, :3], pos) + CAM.camera_from_world[:3, 3])[..., 2]
        assert np.all(zd[kept[c]] <= 1.0 + cfg.probe_occlusion_cells * h[c] + 1e-9)
    # background (inf) sees past everything: same as no depth buffer
    q_inf, _, _ = candidate_map(irr, voxels, CAM, np.full_like(depth, np.inf), cfg)
    assert np.array_equal(q_inf, q_open)


def test_update_probes_frame_step():
    cfg, irr, voxels = world()
    sky_map, sky_cube = sky_arrays(UniformSky((1.0, 1.0, 1.0)))
    st = SelectionState()
    rng = np.random.default_rng(0)
    stats = update_probes(irr, voxels, CAM, None, sky_map, sky_cube, cfg, rng, st)
    print(f"update_probes: {stats['probes']} rays {stats['rays']} ms {stats['ms']}")
    assert stats["rays"] <= cfg.ray_budget
    assert sum(stats["probes"].values()) > 0
    assert set(stats["ms"]) == {"select", "trace_initial", "trace_intersecting", "trace_free"}
    with pytest.raises(ValueError, match="state"):
        update_probes(irr, voxels, CAM, None, sky_map, sky_cube, cfg, rng, None)


def test_bad_arguments():
    cfg, irr, voxels = world()
    with pytest.raises(ValueError, match="rng"):
        select_probes(irr, voxels, CAM, None, cfg, 5, SelectionState())
    with pytest.raises(ValueError, match="depth"):
        candidate_map(irr, voxels, CAM, np.zeros(5), cfg)
    with pytest.raises(ValueError, match="camera"):
        candidate_map(irr, voxels, object(), None, cfg)


def test_intersect_cache_matches_a_fresh_classification_through_edits_scrolls_and_feedback():
    """The selection keeps the probes' intersect answers across frames (IntersectCache) and forgets them only
    where the voxel volume recorded a dirty box or a clipmap scrolled: after every kind of change the cached
    classification equals a fresh one, and most answers survive a local change."""
    from clipgi.clipmap import Slab
    from clipgi.probes.intersect import IntersectCache
    from clipgi.probes.volume import IrradianceVolume
    from clipgi.voxels.feedback import feedback
    from clipgi.voxels.volume import VoxelVolume

    rng = np.random.default_rng(3)
    cfg = small_config()
    irr, vox = IrradianceVolume(cfg), VoxelVolume(cfg)
    pos = np.array(CAM.position, float)
    irr.clipmap.recenter(pos)
    vox.clipmap.recenter(pos)
    vox.alpha[:] = np.where(rng.random(vox.alpha.shape) < 0.01, 255, 0).astype(np.uint8)
    irr.weight[...] = rng.choice([WEIGHT_EMPTY, WEIGHT_COPIED, 3, 50, 250], irr.weight.shape)
    cam = Camera(CAM.position, CAM.target, fov_deg=100, width=64, height=36)
    cache = IntersectCache()
    res = vox.clipmap.resolution

    def random_fill(slab):
        vox.clear(slab)
        idx = vox.storage_indices(slab)
        vox.alpha[slab.cascade][idx] = np.where(rng.random(slab.shape) < 0.05, 200, 0).astype(np.uint8)

    def check(step):
        q_cached, _, _ = candidate_map(irr, vox, cam, None, cfg, cache)
        q_fresh, _, _ = candidate_map(irr, vox, cam, None, cfg)
        assert np.array_equal(q_cached, q_fresh), step
        assert np.array_equal(cache.bricks, occupancy_bricks_ref(vox.alpha)), step

    check("first")
    for step in range(15):
        kind = step % 5
        if kind == 0:  # a re-voxelized slab (scroll fill, refresh, edit)
            c = int(rng.integers(vox.cascades))
            lo = vox.clipmap.origins[c] + rng.integers(0, res - 4)
            random_fill(Slab(c, tuple(int(v) for v in lo), tuple(int(v) for v in lo + rng.integers(1, 5, 3))))
        elif kind == 1:  # feedback samples in empty space create voxels
            p = pos + rng.normal(0, 1.0, (200, 3))
            n = rng.normal(size=(200, 3))
            feedback(vox, p, n, np.ones((200, 3)), rng, albedo=FEEDBACK_ALBEDO)
        elif kind == 2:  # the voxels scroll (left unfilled: storage now means other world cells), then the probes
            pos = pos + rng.choice([-1, 1], 3) * rng.integers(2, 4, 3) * cfg.voxel_cell_size * cfg.voxel_scroll_cells
            assert vox.clipmap.recenter(pos)
            check(f"{step} voxels moved")
            assert irr.clipmap.recenter(pos)
            cam = Camera(tuple(pos), tuple(pos + np.array([0.3, -0.2, -5.0])), fov_deg=100, width=64, height=36)
        elif kind == 3:  # a scroll as the GI does it: the exposed voxel slabs are filled
            pos = pos + np.array([1.0, 0.0, -1.0]) * cfg.voxel_cell_size * cfg.voxel_scroll_cells
            for s in vox.clipmap.recenter(pos):
                random_fill(s)
            irr.clipmap.recenter(pos)
        else:  # a direct write, declared with mark_dirty
            c = 0
            w = vox.clipmap.origins[c] + rng.integers(0, res)
            vox.alpha[(c,) + tuple(int(v) for v in np.mod(w, res))] = 255
            h = vox.clipmap.cell_sizes[c]
            vox.mark_dirty(w * h, (w + 1) * h)
        before = None if cache.known is None else np.unpackbits(cache.known).sum()
        check(step)
        if kind in (0, 4):
            cache.refresh(irr, vox)  # nothing new: nothing forgotten
            assert np.unpackbits(cache.known).sum() >= 0.5 * before


def test_footprint_max_depth_is_the_max_over_the_pyramid_texels_that_cover_the_footprint():
    """NumPy twin: the 4 taps read the max over exactly the pixels of the 2 x 2 texels (of the finest level
    spanning the rectangle in <= 2 texels per axis), so never less than the footprint's true maximum; invalid
    depth (<= 0, NaN) counts as inf; odd sizes repeat the edge."""
    from clipgi.probes.selection import depth_max_pyramid, footprint_max_depth

    rng = np.random.default_rng(11)
    for h, w in ((36, 64), (17, 5), (1, 1), (180, 320)):
        d = rng.uniform(0.5, 50.0, (h, w)).astype(np.float32)
        d[rng.random((h, w)) < 0.01] = 0.0
        d[rng.random((h, w)) < 0.01] = np.nan
        valid = np.where(d > 0, d, np.inf)
        pyr = depth_max_pyramid(d)
        for _ in range(300):
            c0, c1 = np.sort(rng.integers(0, w, 2))
            r0, r1 = np.sort(rng.integers(0, h, 2))
            got = footprint_max_depth(*pyr, int(c0), int(r0), int(c1), int(r1))
            lv = 0
            while (c1 >> lv) - (c0 >> lv) > 1 or (r1 >> lv) - (r0 >> lv) > 1:
                lv += 1
            s = 1 << lv
            want = valid[(r0 >> lv) * s:((r1 >> lv) + 1) * s, (c0 >> lv) * s:((c1 >> lv) + 1) * s].max()
            assert got == want
            assert got >= valid[r0:r1 + 1, c0:c1 + 1].max()
