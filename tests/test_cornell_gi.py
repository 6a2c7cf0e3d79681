"""GI core acceptance against the path tracer: the measured Cornell box, irradiance at visible surface points
within 10 % mean relative error of Mitsuba 3. Slow (Mitsuba reference + 60 GI frames).

Measured 9.2 % (mean ratio 0.963) against a 65,536-spp reference (reference noise ~2 %). History: 21.6 % with
the lamp as emissive voxels, 18.1 % as an analytic area light with voxel shadows, 16.6 % with the background
refresh, 9.6 % (16,384 spp) once the lamp's shadows at surface points became exact (Embree). The target is met
on these 64 points but not with margin: two other draws of 256 points read 9.0 % and 10.5 %. What is left is
on the blocks (the short block's front face, lit at grazing angles from the floor strip before it, reads ~0.75 of
the reference; the gap between the tall block and the red wall ~0.5): corners and gaps narrower than two 5 cm
probe cells."""

from __future__ import annotations

import numpy as np
import pytest

import clipgi

pytest.importorskip("mitsuba", reason="the Cornell fidelity test needs the reference extra (mitsuba)")
pytestmark = [pytest.mark.slow, pytest.mark.gl, pytest.mark.mitsuba]

LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
# The box is 0.55 m across: the test overrides the cell sizes to suit it (2.5 cm voxels, 5 cm probes).
CORNELL = dict(voxel_cell_size=0.025, probe_cell_size=0.05, probe_ray_rotation=True)


def test_cornell_box_surface_irradiance_matches_mitsuba():
    from clipgi.reference import reference_irradiance

    scene = clipgi.scenes.cornell_box()
    cam = scene.camera
    renderer = clipgi.Renderer()
    gb = renderer.render_gbuffer(scene, cam.with_size(128, 128))
    rng = np.random.default_rng(2)
    surface = np.flatnonzero((gb.mask & (gb.emission.max(-1) == 0)).ravel())
    pick = rng.choice(surface, 64, replace=False)
    pts = gb.position.reshape(-1, 3)[pick].astype(float)
    nrm = gb.normal.reshape(-1, 3)[pick].astype(float)
    ref = reference_irradiance(scene, pts, nrm, spp=65536, seed=7)
    gi = clipgi.GI(scene, "medium", renderer=renderer, **CORNELL)
    for _ in range(60):
        gi.update(cam)
    e = gi.irradiance(pts, nrm)
    err = np.abs(e @ LUMINANCE - ref @ LUMINANCE) / (ref @ LUMINANCE)
    print(f"Cornell: mean relative irradiance error {err.mean():.3f}, mean ratio "
          f"{np.mean((e @ LUMINANCE) / (ref @ LUMINANCE)):.3f}")
    assert err.mean() <= 0.10
