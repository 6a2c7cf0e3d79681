"""The GPU frame pipeline's irradiance (clipgi.render.irradiance_textures): the GLSL sampler over the RGB9E5 /
R8UI textures against the numba sampler (clipgi.probes.sampling.irradiance_at, what gi.irradiance adds area
lights to), at 1,000 random surface points after a few GI frames; and the in-place updates (change logs)
against a fresh full upload."""

from __future__ import annotations

import numpy as np
import pytest

import clipgi
from clipgi.changelog import ChangeLog, storage_boxes
from clipgi.probes.sampling import irradiance_at

pytestmark = pytest.mark.gl

CORNELL = {"voxel_cell_size": 0.025, "probe_cell_size": 0.05}
POINTS = 1000


def test_change_log_collapses_and_boxes_wrap():
    log = ChangeLog((2, 4, 4, 4))
    assert log.take()[0]  # new: everything
    log.mark_ids([[1, 0, 1, 2]])
    log.mark_flat([3, 3])
    everything, flat, _ = log.take()
    assert not everything and flat.tolist() == [3, 64 + 4 * 4 * 0 + 4 * 1 + 2]
    log.mark_flat(np.arange(17))  # more than an eighth of 128 cells
    assert log.take()[0]
    assert storage_boxes((-1, 0, 2), (1, 4, 5), (4, 4, 4)) == [
        ((3, 0, 2), (4, 4, 4)), ((3, 0, 0), (4, 4, 1)), ((0, 0, 2), (1, 4, 4)), ((0, 0, 0), (1, 4, 1))]
    assert storage_boxes((0, 0, 2), (4, 4, 6), (4, 4, 4)) == [((0, 0, 0), (4, 4, 4))]


def _surface_points(gi, camera, rng, n=POINTS):
    gb = gi.renderer.render_gbuffer(gi.scene, camera.with_size(160, 90))
    surface = np.flatnonzero(gb.mask.ravel())
    pick = rng.choice(surface, n, replace=len(surface) < n)
    return gb.position.reshape(-1, 3)[pick].astype(float), gb.normal.reshape(-1, 3)[pick].astype(float)


def _compare(gl_context, name, scene, quality, frames, overrides):
    from clipgi.render.irradiance_textures import IrradianceTextures

    renderer = clipgi.Renderer(gl_context)
    gi = clipgi.GI(scene, quality, seed=1, renderer=renderer, **overrides)
    cam = scene.camera
    tex = IrradianceTextures(renderer.ctx, gi.config)
    syncs = []
    for k in range(frames):
        gi.update(cam)
        syncs.append(tex.sync(gi.probes, gi.voxels, gi._sky_cube, gi._indoor()))
    rng = np.random.default_rng(5)
    pts, nrm = _surface_points(gi, cam, rng)
    # (the shader has no side rays at wall joints: the numba sampler without them, config.sampler_side_rays)
    ref = irradiance_at(gi.probes, pts, nrm, gi._sky_cube, gi.voxels, indoor=gi._indoor()).astype(np.float64)
    gpu = tex.irradiance(pts, nrm).astype(np.float64)
    luma = np.array([0.2126, 0.7152, 0.0722])
    mean_rel = abs((gpu @ luma).mean() - (ref @ luma).mean()) / (ref @ luma).mean()
    per_point = np.abs(gpu - ref).sum(1) / np.maximum(ref.sum(1), 1e-12)
    # the incrementally updated textures hold what a fresh full upload holds
    fresh = IrradianceTextures(renderer.ctx, gi.config)
    fresh.sync(gi.probes, gi.voxels, gi._sky_cube, gi._indoor())
    again = fresh.irradiance(pts, nrm)
    inc = [s for s in syncs[1:] if not s["probe_full"]]
    full_bytes = gi.probes.faces.nbytes + 2 * gi.probes.weight.nbytes + gi.voxels.alpha.nbytes
    print(f"\n{name} ({quality}, {frames} frames): shader vs numba irradiance, {POINTS} surface points: mean "
          f"{mean_rel:.2e} apart, per-point relative difference median {np.median(per_point):.2e}, "
          f"max {per_point.max():.2e}; in-place syncs "
          f"{[s['bytes'] // 1024 for s in syncs[1:]]} KiB (full {full_bytes // 1024} KiB), "
          f"{[round(s['ms'], 2) for s in syncs[1:]]} ms")
    assert mean_rel <= 0.01
    assert np.median(per_point) <= 0.01
    assert np.array_equal(gpu.astype(np.float32), again), "incremental sync differs from a full upload"
    assert inc and all(s["bytes"] < full_bytes / 4 for s in inc)
    tex.release()
    fresh.release()
    renderer.release()


def test_shader_irradiance_matches_numba_cornell_box(gl_context):
    _compare(gl_context, "Cornell box", clipgi.scenes.cornell_box(resolution=160), "low", 4, CORNELL)


def test_shader_irradiance_matches_numba_village(gl_context):
    _compare(gl_context, "village", clipgi.scenes.village(), "low", 4, {})


def test_shader_irradiance_matches_numba_with_an_indoor_volume(gl_context):
    """The window room with its interior declared indoors: the shader keeps the same probes out as numba."""
    scene = clipgi.scenes.thin_wall_room(window=True)
    m = scene.metadata
    scene.add_indoor_volume(m["interior_lo"], m["interior_hi"], name="room")
    _compare(gl_context, "thin-wall room, indoor volume", scene, "low", 4, {})
    from clipgi.render.irradiance_textures import MAX_INDOOR_VOLUMES, IrradianceTextures

    gi = clipgi.GI(scene, "low")
    tex = IrradianceTextures(clipgi.Renderer(gl_context).ctx, gi.config)
    many = (np.zeros((6 * (MAX_INDOOR_VOLUMES + 1), 4)), np.zeros((MAX_INDOOR_VOLUMES + 1, 2), np.int64),
            np.zeros((MAX_INDOOR_VOLUMES + 1, 6)))
    with pytest.raises(ValueError, match="at most 16 indoor volumes"):
        tex.sync(gi.probes, gi.voxels, gi._sky_cube, many)
    tex.release()
