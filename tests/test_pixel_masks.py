"""Renderer(pixel_masks=True), the default: the full-screen passes shade only the pixels they are for, through
the early depth test (clipgi.render.context.draw_masked) -- the direct light and the composition the surfaces,
the background pass the sky, the half-resolution sampler the blocks whose even pixel is a surface and the pixels
the upsample finds no block sample for in a pass of their own. Only work whose result was thrown away is
skipped, so the picture is the unmasked one's: the stated tolerance allows float rounding only (the left-over
pixels run the same arithmetic in another program, which the shader compiler may contract differently): mean
relative difference <= 1e-6 and at most 1e-4 of the pixels off by more than 1e-3 of their value."""

from __future__ import annotations

import numpy as np
import pytest

import clipgi

pytestmark = pytest.mark.gl

MEAN_REL = 1e-6
PIXELS_OFF = 1e-4


def _difference(img, ref):
    """(mean relative difference, share of pixels whose summed RGB differs by more than 1e-3 of its value)."""
    mean_rel = float(np.abs(img - ref).mean() / np.abs(ref).mean())
    lum_r, lum_i = ref.sum(-1), img.sum(-1)
    off = float(np.mean(np.abs(lum_i - lum_r) > 1e-3 * np.maximum(lum_r, 1e-30)))
    return mean_rel, off


def _check(name, img, ref):
    assert img.shape == ref.shape and np.all(np.isfinite(img))
    mean_rel, off = _difference(img, ref)
    print(f"\n{name}: masked vs unmasked, mean relative difference {mean_rel:.2e}, pixels off by > 1e-3 {off:.2e}")
    assert mean_rel <= MEAN_REL and off <= PIXELS_OFF


def test_pixel_masks_keep_the_village_frame(gl_context):
    """Village with GI: full- and half-resolution lighting and the ambient fallback; then a Hosek-Wilkie sky (the
    background pass reads the per-pixel sky texture)."""
    import datetime as dt

    scene = clipgi.scenes.village()
    masked, plain = clipgi.Renderer(gl_context), clipgi.Renderer(gl_context, pixel_masks=False)
    assert masked.pixel_masks and not plain.pixel_masks
    gi = clipgi.GI(scene, "low", seed=2, renderer=masked)
    for _ in range(2):
        gi.update(scene.camera)
    cam = scene.camera.with_size(320, 180)
    tex = gi.gpu_textures()
    for half in (False, True):
        _check(f"village 320x180, GI, half_res={half}", masked.render_frame(scene, cam, gi=tex, half_res=half),
               plain.render_frame(scene, cam, gi=tex, half_res=half))
    _check("village 320x180, ambient fallback", masked.render_frame(scene, cam), plain.render_frame(scene, cam))
    scene.set_sunsky(clipgi.SunSky(47.0, 8.0, dt.datetime(2024, 6, 21, 9, 0, tzinfo=dt.timezone.utc)))
    _check("village 320x180, Hosek-Wilkie sky", masked.render_frame(scene, cam, gi=None, half_res=True),
           plain.render_frame(scene, cam, gi=None, half_res=True))
    gi.close()
    masked.release()
    plain.release()


def test_pixel_masks_keep_the_cornell_box_with_area_light(gl_context):
    """Cornell box: the area light's direct light comes from the CPU (the composition's extra texture), at full and
    half resolution, through gi.render(pipeline="gpu") with the masks on and off on the same renderer."""
    scene = clipgi.scenes.cornell_box(resolution=128)
    renderer = clipgi.Renderer(gl_context)
    gi = clipgi.GI(scene, "low", seed=2, renderer=renderer, voxel_cell_size=0.025, probe_cell_size=0.05)
    for _ in range(2):
        gi.update(scene.camera)
    for half in (False, True):
        renderer.pixel_masks = True
        img = gi.render(scene.camera, pipeline="gpu", half_res=half)
        renderer.pixel_masks = False
        ref = gi.render(scene.camera, pipeline="gpu", half_res=half)
        _check(f"Cornell box 128x128 with its area light, half_res={half}", img, ref)
    gi.close()
    renderer.release()
