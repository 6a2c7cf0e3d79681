"""The background refresh (config.background_*): surfaces the camera never sees still gain bounces.

A closed 1 m box of albedo 0.5 whose walls all emit L = 1 (area lights) has the analytic irradiance
E = pi L / (1 - rho) = 2 pi everywhere on its walls. With the camera looking away from the front wall, the
view-driven queues and the g-buffer feedback never touch it: it keeps the teleport's two bounces,
E ~ pi (1 + rho + rho^2) = 0.875 x 2 pi. The background refresh re-traces probes near geometry and
re-voxelizes slabs in view or not, so the next bounces arrive there too."""

from __future__ import annotations

import math

import numpy as np
import pytest

import clipgi
from clipgi.scenes.shapes import box

RHO = 0.5
BEHIND = np.array([[0.3, 0.5, 0.0], [0.7, 0.3, 0.0], [0.5, 0.7, 0.0]])  # on the front wall, behind the camera


def furnace_wall_ratio(renderer, frames=40, **overrides) -> float:
    b = box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    s = clipgi.Scene("furnace")
    s.add_mesh(b.vertices, np.asarray(b.faces)[:, ::-1], albedo=(RHO,) * 3, emission=(1.0, 1.0, 1.0))  # inward
    cam = clipgi.Camera((0.5, 0.5, 0.05), (0.5, 0.5, 1.0), fov_deg=70, width=64, height=64)
    gi = clipgi.GI(s, "low", voxel_cell_size=0.05, probe_cell_size=0.1, gbuffer_size=(64, 64),
                   feedback_pixels=2048, renderer=renderer, **overrides)
    for _ in range(frames):
        gi.update(cam)
    e = gi.irradiance(BEHIND, np.tile([0.0, 0.0, 1.0], (len(BEHIND), 1)))
    return float(e.mean() / (math.pi / (1 - RHO)))


@pytest.mark.gl
def test_unseen_walls_gain_bounces_with_the_background_refresh(gl_context):
    renderer = clipgi.Renderer(gl_context)
    off = furnace_wall_ratio(renderer, background_probes_per_frame=0, background_voxel_slabs=0)
    on = furnace_wall_ratio(renderer, background_probes_per_frame=256, background_voxel_slabs=8)
    print(f"unseen wall E / analytic: refresh off {off:.3f}, on {on:.3f}")
    two_bounces = 1 - RHO ** 3  # (1 + rho + rho^2)(1 - rho)
    assert off == pytest.approx(two_bounces, abs=0.02)  # frozen at the teleport's two bounces
    assert on > off + 0.05 and on <= 1.01  # more bounces arrive; never more light than exists
