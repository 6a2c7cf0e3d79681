"""The displayed frame's lean passes keep the picture.

- Renderer(pixel_masks=True), the default: the full-screen passes shade only the pixels they are for, through
  the early depth test (clipgi.render.context.draw_masked) -- the direct light and the composition the surfaces,
  the background pass the sky, the half-resolution sampler the blocks whose even pixel is a surface, and the
  pixels the upsample finds no block sample for by a compute shader over their list (ComposePass.fallback_compute;
  or a masked fragment pass).
- GBufferPass.lean, the default: each batch draws with the g-buffer shader variant that leaves out the discards
  its material never takes and the weathered-surface rule the scene does not have.

Only work whose result was thrown away is skipped, so the picture is the unmasked / full shaders' one. The stated
tolerance allows float rounding only (the left-over pixels run the same arithmetic in another program, which the
shader compiler may contract differently): mean relative difference <= 1e-6 and at most 1e-4 of the pixels off
by more than 1e-3 of their value. Measured: 0 (bit-identical) in every case here."""

from __future__ import annotations

import numpy as np
import pytest

import clipgi

pytestmark = pytest.mark.gl

MEAN_REL = 1e-6
PIXELS_OFF = 1e-4
# small clipmaps and update g-buffer (the bench's --quick): the masks do not depend on the GI's size, the test's
# time does
SMALL = {"gbuffer_size": (64, 36), "voxel_resolution": (32, 16, 32), "probe_resolution": (16, 8, 16)}


def _check(name, img, ref):
    assert img.shape == ref.shape and np.all(np.isfinite(img))
    img, ref = np.asarray(img, np.float64), np.asarray(ref, np.float64)
    mean_rel = float(np.abs(img - ref).mean() / max(np.abs(ref).mean(), 1e-30))
    a, b = (x.sum(-1) if x.ndim >= 2 and x.shape[-1] == 3 else x for x in (img, ref))  # per pixel
    off = float(np.mean(np.abs(a - b) > 1e-3 * np.abs(b)))
    print(f"\n{name}: lean vs full, mean relative difference {mean_rel:.2e}, pixels off by > 1e-3 {off:.2e}")
    assert mean_rel <= MEAN_REL and off <= PIXELS_OFF


def test_pixel_masks_keep_the_village_frame(gl_context):
    """Village with GI: full- and half-resolution lighting and the ambient fallback; then a Hosek-Wilkie sky (the
    background pass reads the per-pixel sky texture)."""
    import datetime as dt

    scene = clipgi.scenes.village()
    masked, plain = clipgi.Renderer(gl_context), clipgi.Renderer(gl_context, pixel_masks=False)
    assert masked.pixel_masks and not plain.pixel_masks
    gi = clipgi.GI(scene, "low", seed=2, renderer=masked, **SMALL)
    gi.update(scene.camera)
    cam = scene.camera.with_size(320, 180)
    tex = gi.gpu_textures()
    for half in (False, True):
        _check(f"village 320x180, GI, half_res={half}", masked.render_frame(scene, cam, gi=tex, half_res=half),
               plain.render_frame(scene, cam, gi=tex, half_res=half))
    listed = int(np.frombuffer(masked._compose._fallback_list.read(16), np.uint32)[3])
    assert 0 < listed < cam.width * cam.height // 2  # the compute fallback had pixels to do
    masked._compose.fallback_compute = False  # the masked fragment pass instead of the list
    _check(f"village 320x180, GI, half_res, {listed} fallback pixels by the fragment pass",
           masked.render_frame(scene, cam, gi=tex, half_res=True), plain.render_frame(scene, cam, gi=tex, half_res=True))
    masked._compose.fallback_compute = True
    _check("village 320x180, ambient fallback", masked.render_frame(scene, cam), plain.render_frame(scene, cam))
    scene.set_sunsky(clipgi.SunSky(47.0, 8.0, dt.datetime(2024, 6, 21, 9, 0, tzinfo=dt.timezone.utc)))
    _check("village 320x180, Hosek-Wilkie sky", masked.render_frame(scene, cam), plain.render_frame(scene, cam))
    gi.close()
    masked.release()
    plain.release()


def test_pixel_masks_keep_the_cornell_box_with_area_light(gl_context):
    """Cornell box: the area light's direct light comes from the CPU (the composition's extra texture), at full and
    half resolution, through gi.render(pipeline="gpu") with the masks on and off on the same renderer."""
    scene = clipgi.scenes.cornell_box(resolution=96)
    renderer = clipgi.Renderer(gl_context)
    gi = clipgi.GI(scene, "low", seed=2, renderer=renderer, voxel_cell_size=0.05, probe_cell_size=0.1, **SMALL)
    gi.update(scene.camera)
    for half in (False, True):
        renderer.pixel_masks = True
        img = gi.render(scene.camera, pipeline="gpu", half_res=half)
        renderer.pixel_masks = False
        ref = gi.render(scene.camera, pipeline="gpu", half_res=half)
        _check(f"Cornell box 96x96 with its area light, half_res={half}", img, ref)
    gi.close()
    renderer.release()


def test_lean_gbuffer_shaders_keep_every_target(gl_context):
    """The village plus an alpha-cut-out quad and a single-sided one (both drawn with the discarding variant, in
    their order among the others); then with a snowy autumn (the weathered-surface rule); then with an emitting
    quad (all five targets written) and without it again (the emission target back to 0): every g-buffer field
    and the direct light as the full shader writes them."""
    from clipgi.scene.texture import Texture

    scene = clipgi.scenes.village()
    px = np.ones((2, 2, 4), np.float32)
    px[:, 0, 3] = 0.0  # left column transparent
    quad = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 2.0, 0.0], [-1.0, 2.0, 0.0]])
    y = float(next(iter(scene.heightmaps.values())).height_at(14.0, 18.0))
    faces = [[0, 1, 2], [0, 2, 3]]
    cutout = scene.add_mesh(quad + (13.0, y, 18.0), faces, uvs=[[0, 0], [1, 0], [1, 1], [0, 1]],
                            texture=Texture(px), alpha_cutoff=0.5, albedo=0.7)
    single = scene.add_mesh(quad + (16.0, y, 18.0), faces, albedo=0.6, double_sided=False)
    cam = scene.camera.with_size(192, 108)
    r = clipgi.Renderer(gl_context)
    assert r._gbuffer.lean
    ids = r.render_gbuffer(scene, cam).object_id
    assert np.sum(ids == cutout) > 30 and np.sum(ids == single) > 30  # both in view
    lamp = None
    for phase in ("plain", "season", "emitting quad", "quad removed"):
        if phase == "season":
            scene.set_season(clipgi.Season(snow=0.5, autumn=1.0, snow_slope_deg=30.0))
        elif phase == "emitting quad":
            lamp = scene.add_mesh(quad + (10.0, y, 18.0), faces, albedo=0.5, emission=(2.0, 1.5, 1.0))
        elif phase == "quad removed":
            scene.remove(lamp)
        r._gbuffer.lean = True
        r.render_gbuffer(scene, cam)
        lean = r.render_gbuffer(scene, cam)  # the second lean frame in a row: without a lamp, emission untouched
        r._gbuffer.lean = False
        full = r.render_gbuffer(scene, cam)
        assert np.array_equal(lean.object_id, full.object_id)
        if phase == "emitting quad":
            assert np.sum(lean.object_id == lamp) > 30 and lean.emission.max() == 2.0
        for field in ("position", "normal", "albedo", "emission", "direct_irradiance", "sun_visibility"):
            a, b = getattr(lean, field), getattr(full, field)
            m = lean.mask
            if field == "emission":
                assert np.array_equal(a, b)  # mostly 0: exact
                continue
            _check(f"village + cut-out + single-sided 192x108, {phase}, {field}", a[m], b[m])
    r.release()
