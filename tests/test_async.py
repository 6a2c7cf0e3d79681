"""GI(..., async_update=True): the worker thread's results match the synchronous GI, readers never see a torn
state, errors in the worker surface in the caller, close() / with end the worker."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

import clipgi
from clipgi.gbuffer import GBuffer
from clipgi.packing import encode_rgb9e5

SMALL = {"voxel_resolution": (32, 16, 32), "probe_resolution": (16, 8, 16), "gbuffer_size": (48, 32),
         "voxel_cell_size": 0.1, "probe_cell_size": 0.2}


def _scene():
    return clipgi.scenes.thin_wall_room(window=True)


def _flat_gbuffer(n=8):
    """A synthetic g-buffer: a floor patch at y = 0 (no renderer needed)."""
    x, z = np.meshgrid(np.linspace(-0.5, 0.5, n), np.linspace(-0.5, 0.5, n))
    pos = np.stack([x, np.zeros_like(x), z], axis=-1)
    nrm = np.broadcast_to([0.0, 1.0, 0.0], pos.shape)
    return GBuffer(position=pos, normal=nrm, albedo=np.full(pos.shape, 0.5), depth=np.full((n, n), 2.0))


def _camera():
    return clipgi.Camera((0.3, 1.2, 1.5), (0.0, 0.5, 0.0), fov_deg=60, width=48, height=32)


@pytest.mark.gl
def test_async_results_equal_the_synchronous_gi(gl_context):
    scene = _scene()
    renderer = clipgi.Renderer(gl_context)
    cams = [clipgi.Camera((0.3 + 0.05 * k, 1.2, 1.5), (0.0, 0.5, 0.0), fov_deg=60, width=48, height=32)
            for k in range(4)]
    gbs = [renderer.render_gbuffer(scene, c.with_size(48, 32)) for c in cams]
    sync = clipgi.GI(scene, "low", seed=3, renderer=renderer, **SMALL)
    with clipgi.GI(scene, "low", seed=3, renderer=renderer, async_update=True, **SMALL) as agi:
        for cam, gb in zip(cams, gbs):
            sync.update(cam, gbuffer=gb)
            agi.update(cam, gbuffer=gb)
            assert agi.wait(timeout=300)
        np.testing.assert_array_equal(agi.probes.faces, sync.probes.faces)
        np.testing.assert_array_equal(agi.voxels.alpha, sync.voxels.alpha)
        assert agi.frame == sync.frame == len(cams)
        pts = np.array([[0.0, 0.5, 0.0], [0.2, 0.1, -0.3]])
        nrm = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
        np.testing.assert_array_equal(agi.irradiance(pts, nrm), sync.irradiance(pts, nrm))
        image = agi.render(cams[-1])
        assert image.shape == (32, 48, 3) and np.all(np.isfinite(image))
    assert not agi._async._thread.is_alive()


def _slow_fake_update(engine, chunks=16, pause=0.0005):
    """Replace the worker's update: state k = faces all encode(k) and weights all 5 + k % 200, written chunk
    by chunk with pauses (the GIL released in between), so a reader of the live arrays would see mixtures."""
    calls = [0]

    def update(camera, gbuffer=None):
        calls[0] += 1
        k = calls[0]
        f = engine.probes.faces.reshape(-1)
        w = engine.probes.weight.reshape(-1)
        fv, wv = encode_rgb9e5(float(k), float(k), float(k)), 5 + k % 200
        for part in np.array_split(np.arange(len(f)), chunks):
            f[part] = fv
            time.sleep(pause)
        for part in np.array_split(np.arange(len(w)), chunks):
            w[part] = wv
            time.sleep(pause)
        engine.frame = k
        engine.stats = clipgi.gi.FrameStats(frame=k)
        return engine.stats

    engine.update = update
    return calls


def test_readers_never_see_a_torn_state():
    gi = clipgi.GI(_scene(), "low", async_update=True, **SMALL)
    try:
        calls = _slow_fake_update(gi._async.engine)
        gb, cam = _flat_gbuffer(), _camera()
        seen = set()
        stop = time.monotonic() + 3.0
        while time.monotonic() < stop and len(seen) < 25:
            gi.update(cam, gbuffer=gb)
            for _ in range(20):  # read repeatedly while the worker is writing its next state
                faces, weight = gi.probes.faces, gi.probes.weight
                fu, wu = np.unique(faces), np.unique(weight)
                assert len(fu) == 1 and len(wu) == 1, "torn read: a mixture of states"
                if gi.frame:
                    k = gi.frame
                    assert fu[0] == encode_rgb9e5(float(k), float(k), float(k)) and wu[0] == 5 + k % 200
                    assert gi.stats.frame == k
                    seen.add(k)
                time.sleep(0.0002)
        assert gi.wait(timeout=30)
        assert len(seen) >= 3, seen  # several complete states were installed while reading
        assert gi.frame == calls[0]  # after wait: the newest
        assert gi._async.skipped > 0  # requests submitted faster than the worker ran replaced each other
    finally:
        gi.close()


def test_worker_error_surfaces_in_the_caller():
    gi = clipgi.GI(_scene(), "low", async_update=True, **SMALL)

    def boom(camera, gbuffer=None):
        raise ValueError("boom in the worker")

    gi._async.engine.update = boom
    gi.update(_camera(), gbuffer=_flat_gbuffer())
    with pytest.raises(RuntimeError, match="boom in the worker") as info:
        gi.wait(timeout=30)
    assert isinstance(info.value.__cause__, ValueError)
    with pytest.raises(RuntimeError):
        gi.update(_camera(), gbuffer=_flat_gbuffer())
    gi.close()  # already raised: close does not raise again
    assert not gi._async._thread.is_alive()


def test_close_and_sync_mode_helpers():
    with clipgi.GI(_scene(), "low", async_update=True, **SMALL) as gi:
        t = gi._async._thread
        assert t.is_alive() and t.name == "clipgi-gi-update"
    assert not t.is_alive()
    with pytest.raises(RuntimeError, match="closed"):
        gi.update(_camera(), gbuffer=_flat_gbuffer())
    plain = clipgi.GI(_scene(), "low", **SMALL)
    assert plain.wait() is True
    plain.close()
    assert threading.active_count() >= 1
