"""LightingPass(pcf_early_out=True), the default: the sun's PCF kernel stops after its corners and centre when they
agree. The direct light and the frame are the same as with the full kernel within a tiny difference."""

from __future__ import annotations

import numpy as np
import pytest

import clipgi

pytestmark = pytest.mark.gl


def test_pcf_early_out_keeps_the_picture(gl_context):
    scene = clipgi.scenes.village()
    cam = scene.camera.with_size(192, 108)
    r = clipgi.Renderer(gl_context)
    assert r._lighting.pcf_early_out
    fast = r.render_frame(scene, cam)
    d_fast = r.render_gbuffer(scene, cam).direct_irradiance
    r._lighting.pcf_early_out = False
    full = r.render_frame(scene, cam)
    d_full = r.render_gbuffer(scene, cam).direct_irradiance
    r.release()
    frame = np.abs(fast - full).mean() / np.abs(full).mean()
    direct = np.abs(d_fast - d_full).mean() / np.abs(d_full).mean()
    changed = np.mean(np.abs(d_fast - d_full).sum(-1) > 1e-3 * d_full.sum(-1).max())
    print(f"\nPCF early-out, village 192x108: direct light mean relative difference {direct:.2e}, frame {frame:.2e}, "
          f"pixels changed by > 1e-3 of the brightest {changed:.2e}")
    assert direct < 1e-4 and frame < 1e-4 and changed < 1e-3
