"""Renderer(shadow_cache=True): shadow cascades kept while sun, scene and the camera's slice allow
(clipgi.render.shadows, cached mode): a camera walking a few centimetres re-renders no cascade, a sun change
or an edit re-renders all, and the picture stays close to the uncached one."""

from __future__ import annotations

import numpy as np
import pytest

import clipgi

pytestmark = pytest.mark.gl


def test_shadow_cache_reuses_cascades_and_follows_changes(gl_context):
    scene = clipgi.scenes.village()
    cam = scene.camera.with_size(160, 90)
    cached = clipgi.Renderer(gl_context, shadow_cache=True)
    plain = clipgi.Renderer(gl_context)
    a = cached.render(scene, cam)
    assert cached._shadow.rendered == [0, 1, 2]
    step = clipgi.Camera(cam.position + np.array([0.03, 0.0, 0.02]), cam.target + np.array([0.03, 0.0, 0.02]),
                         fov_deg=cam.fov_deg, width=cam.width, height=cam.height)
    b = cached.render(scene, step)
    assert cached._shadow.rendered == []  # a small step: every cascade kept
    ref = plain.render(scene, step)
    diff = np.abs(b - ref).mean() / np.abs(ref).mean()
    print(f"\ncached vs fresh shadow cascades, village 160x90: mean relative picture difference {diff:.2e}")
    assert diff < 0.02
    scene.sun = clipgi.Sun.from_angles(elevation_deg=20, azimuth_deg=250, irradiance=scene.sun.irradiance)
    cached.render(scene, step)
    assert cached._shadow.rendered == [0, 1, 2]  # the sun moved: all again
    far = clipgi.Camera(cam.position + np.array([15.0, 0.0, 0.0]), cam.target + np.array([15.0, 0.0, 0.0]),
                        fov_deg=cam.fov_deg, width=cam.width, height=cam.height)
    cached.render(scene, far)
    assert 0 in cached._shadow.rendered  # the near slice moved out of its cascade
    assert a.shape == b.shape
    cached.release()
    plain.release()
