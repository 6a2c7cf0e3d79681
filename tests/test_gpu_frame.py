"""The GPU frame pipeline (GI.render(camera, pipeline="gpu"): g-buffer, direct light, irradiance sampler and
composition on the GPU, the image read back) against the NumPy one (float g-buffers read back, numba
irradiance, clipgi.render.shading) on the Cornell box (area light: its direct light from the CPU in both) and
the village: the same picture within 1 % mean relative difference."""

from __future__ import annotations

import numpy as np
import pytest

import clipgi

pytestmark = pytest.mark.gl

CORNELL = {"voxel_cell_size": 0.025, "probe_cell_size": 0.05}



def _picture_difference(img, ref):
    """(mean relative difference of the whole image, per-pixel relative difference of the summed RGB over the
    pixels brighter than 1e-3 of the reference's brightest)."""
    mean_rel = np.abs(img - ref).mean() / np.abs(ref).mean()
    lum_r, lum_i = ref.sum(-1), img.sum(-1)
    lit = lum_r > 1e-3 * lum_r.max()
    return mean_rel, np.abs(lum_i - lum_r)[lit] / lum_r[lit]

def _both(gl_context, name, scene, camera, overrides, frames=3):
    renderer = clipgi.Renderer(gl_context)
    gi = clipgi.GI(scene, "low", seed=2, renderer=renderer, **overrides)
    for _ in range(frames):
        gi.update(scene.camera)
    a = gi.render(camera, pipeline="numpy")
    b = gi.render(camera, pipeline="gpu")
    assert a.shape == b.shape and np.all(np.isfinite(b))
    mean_rel, per_pixel = _picture_difference(b, a)
    print(f"\n{name} {camera.width}x{camera.height}: gpu vs numpy pipeline, mean relative difference "
          f"{mean_rel:.2e}, per-pixel median {np.median(per_pixel):.2e}, p99 {np.percentile(per_pixel, 99):.2e}, "
          f"max {per_pixel.max():.2e}; sync {gi.gpu_textures().last_sync}")
    assert mean_rel <= 0.01
    renderer.release()


def test_gpu_pipeline_matches_numpy_cornell_box(gl_context):
    scene = clipgi.scenes.cornell_box(resolution=128)
    _both(gl_context, "Cornell box", scene, scene.camera, CORNELL)


def test_gpu_pipeline_matches_numpy_village(gl_context):
    scene = clipgi.scenes.village()
    _both(gl_context, "village", scene, scene.camera.with_size(320, 180), {})


def test_frame_pipeline_knob():
    assert clipgi.config.preset("low", frame_pipeline="gpu").frame_pipeline == "gpu"
    with pytest.raises(ValueError, match="frame_pipeline"):
        clipgi.config.preset("low", frame_pipeline="cuda")


def test_gpu_gbuffer_feedback_gathers_only_the_picked_pixels_and_changes_nothing(gl_context):
    """config.frame_pipeline "gpu": the update's g-buffer stays on the GPU, its depth and the feedback's picked
    pixels come back; the GI state is bit for bit that of the full read-back."""
    from clipgi.bench.scenes import fly_through

    scene = clipgi.scenes.village()
    renderer = clipgi.Renderer(gl_context)
    a = clipgi.GI(scene, "low", seed=4, renderer=renderer)
    b = clipgi.GI(scene, "low", seed=4, renderer=renderer, frame_pipeline="gpu")
    for cam in fly_through(scene, "village", 3, 320, 180):
        sa, sb = a.update(cam), b.update(cam)
        assert sa.feedback_samples == sb.feedback_samples > 0
    assert np.array_equal(a.voxels.alpha, b.voxels.alpha) and np.array_equal(a.voxels.radiance, b.voxels.radiance)
    assert np.array_equal(a.probes.faces, b.probes.faces)
    w, h = a.config.gbuffer_size
    print(f"\nupdate g-buffer {w}x{h}: read back {w * h * 4 // 1024} KiB depth + "
          f"{sb.feedback_samples * 80 // 1024} KiB of {sb.feedback_samples} feedback pixels instead of "
          f"{w * h * (4 * 16 + 4 + 16) // 1024} KiB; g-buffer pass {sa.ms['gbuffer']:.1f} -> {sb.ms['gbuffer']:.1f} ms, "
          f"feedback {sa.ms['feedback']:.1f} -> {sb.ms['feedback']:.1f} ms (one frame, busy host)")
    renderer.release()


def test_half_resolution_lighting_against_full_resolution(gl_context):
    """config.half_res_lighting: the irradiance once per 2x2 pixels, upsampled depth / normal aware; the
    picture within 2 % mean relative difference of the full-resolution GPU frame (measured, printed)."""
    import time

    scene = clipgi.scenes.village()
    renderer = clipgi.Renderer(gl_context)
    gi = clipgi.GI(scene, "low", seed=2, renderer=renderer)
    for _ in range(3):
        gi.update(scene.camera)
    cam = scene.camera.with_size(640, 360)
    ms = {}
    for half in (False, True, False, True):
        t = time.perf_counter()
        img = gi.render(cam, pipeline="gpu", half_res=half)
        ms.setdefault(half, []).append((time.perf_counter() - t) * 1e3)
        if half:
            half_img = img
        else:
            full_img = img
    mean_rel, per_pixel = _picture_difference(half_img, full_img)
    print(f"\nvillage 640x360, half vs full resolution lighting: mean relative difference {mean_rel:.2e}, "
          f"per-pixel p50 {np.median(per_pixel):.2e}, p99 {np.percentile(per_pixel, 99):.2e}, max "
          f"{per_pixel.max():.2e}; frame {min(ms[False]):.0f} -> {min(ms[True]):.0f} ms (best of 2, busy host)")
    assert mean_rel <= 0.02
    renderer.release()


def test_async_gpu_pipeline_gathers_feedback_pixels_on_the_caller_thread(gl_context):
    """Async GI with frame_pipeline "gpu": submit picks and gathers the feedback's pixels from the GPU g-buffer
    (the worker has no GL context), the worker feeds them back, and the GPU frame renders the installed state."""
    from clipgi.bench.scenes import fly_through

    scene = clipgi.scenes.village()
    renderer = clipgi.Renderer(gl_context)
    with clipgi.GI(scene, "low", seed=4, renderer=renderer, async_update=True, frame_pipeline="gpu") as agi:
        for cam in fly_through(scene, "village", 3, 160, 90):
            agi.update(cam)
            assert agi.wait(timeout=300)
        assert agi.stats.feedback_samples == agi.config.feedback_pixels
        req = agi._async.installed
        assert req is not None
        image = agi.render(cam)
        assert np.all(np.isfinite(image)) and image.mean() > 0
    renderer.release()


# the async variant and the strided hand-over are in the slow suite (pytest -m slow): the fast suite's 10 minutes
@pytest.mark.parametrize("async_update", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_shown_frames_gpu_gbuffer_handed_to_the_update(gl_context, async_update):
    """The viewer hands the shown frame's g-buffer, still on the GPU (Renderer.current_gbuffer_gpu after
    render_frame), to gi.update instead of the update rasterizing its own: at the same resolution the GI state
    after a few frames is bit for bit the same (sync and async)."""
    from clipgi.bench.scenes import fly_through

    scene = clipgi.scenes.village()
    r_own, r_hand = clipgi.Renderer(gl_context), clipgi.Renderer(gl_context)
    kw = {"seed": 4, "frame_pipeline": "gpu", "async_update": async_update}
    a = clipgi.GI(scene, "low", renderer=r_own, **kw)
    b = clipgi.GI(scene, "low", renderer=r_hand, **kw)
    w, h = a.config.gbuffer_size
    for cam in fly_through(scene, "village", 3, w, h):
        a.update(cam)
        r_hand.render_frame(scene, cam, gi=b.gpu_textures())  # the shown frame
        b.update(cam, gbuffer=r_hand.current_gbuffer_gpu(cam))
        if async_update:
            assert a.wait(timeout=300) and b.wait(timeout=300)
    assert a.stats.feedback_samples == b.stats.feedback_samples > 0
    assert np.array_equal(a.voxels.alpha, b.voxels.alpha) and np.array_equal(a.voxels.radiance, b.voxels.radiance)
    assert np.array_equal(a.probes.faces, b.probes.faces)
    with pytest.raises(ValueError, match="current_gbuffer_gpu"):
        r_hand.current_gbuffer_gpu(cam.with_size(w + 2, h))
    a.close()
    b.close()
    r_own.release()
    r_hand.release()


@pytest.mark.slow
def test_shown_frame_handed_at_a_stride_is_statistically_the_own_gbuffer(gl_context):
    """The viewer's frame is larger than GIConfig.gbuffer_size: it hands every stride-th pixel (a 640x360 frame at
    stride 2 for the 320x180 the GI draws itself at low). Pixel centres sit half a frame pixel apart from the GI's
    own raster, so the state is not bit for bit the same; the probes traced and the irradiance are the same
    within a few per cent."""
    from clipgi.bench.scenes import fly_through

    scene = clipgi.scenes.village()
    r_own, r_hand = clipgi.Renderer(gl_context), clipgi.Renderer(gl_context)
    a = clipgi.GI(scene, "low", seed=4, renderer=r_own, frame_pipeline="gpu")
    b = clipgi.GI(scene, "low", seed=4, renderer=r_hand, frame_pipeline="gpu")
    w, h = a.config.gbuffer_size
    traced_a, traced_b = [], []
    for cam in fly_through(scene, "village", 4, 2 * w, 2 * h):
        traced_a.append(a.update(cam).rays)
        r_hand.render_frame(scene, cam, gi=b.gpu_textures())
        handed = r_hand.current_gbuffer_gpu(cam, stride=2)
        assert handed.depth.shape == (h, w) and handed.camera.width == w
        traced_b.append(b.update(cam, gbuffer=handed).rays)
    assert a.stats.feedback_samples == b.stats.feedback_samples > 0
    gb = r_own.render_gbuffer(scene, cam.with_size(w, h))
    pts, nrm = gb.position[gb.mask][::7], gb.normal[gb.mask][::7]
    ea, eb = a.irradiance(pts, nrm), b.irradiance(pts, nrm)
    rel = float(np.abs(ea - eb).mean() / np.abs(ea).mean())
    ta, tb = float(np.sum(traced_a)), float(np.sum(traced_b))
    print(f"\nhanded at stride 2 vs own 320x180 g-buffer, 4 frames: irradiance mean relative difference {rel:.2e} at "
          f"{len(pts)} points; probe rays {ta:.0f} vs {tb:.0f}")
    assert rel < 0.05
    assert abs(ta - tb) <= 0.1 * ta
    a.close()
    b.close()
    r_own.release()
    r_hand.release()
