"""Extremes stay finite and sensible (issue 17): a sun of 1e6 W/m^2, zero albedo, an albedo-1.0 furnace, a
camera inside a wall, a teleport of 100 km, a scene of one triangle, an empty scene, a 1-pixel camera.

Each case runs a few GI frames on small clipmaps and checks that the whole GI state is finite
(clipgi.bench.soak.state_check: float buffers free of NaN / Inf, gi.irradiance finite and >= 0; values at the
RGB9E5 ceiling are counted, and must be none in the first sun case), then one physical statement about the
answer, with its tolerance:

- sun 1e6 W/m^2 over ground of albedo 0.05: the ground's upward bounce E_down = rho (E sin(theta) + pi L) =
  43,000 W/m^2 within 5 %, as at 3 W/m^2 (tests/test_gi.py: light is linear). The probes and voxels store light
  as RGB9E5 (the GPU's GL_RGB9_E5; the seed's R11G11B10 has the same 65,000 ceiling), which holds at most
  65,408 W/m^2 (W/(m^2 sr) for voxels): over albedo 0.8 the bounce, 6.9e5 W/m^2, saturates there -- finite,
  never above the true value, at the ceiling -- rather than overflowing. Brighter scenes: scale the units;
- zero albedo: no bounce, E_up = pi L; E_down <= 1 % of E_up (measured 0.8 % at worst: the uniform sky also
  shines from below, and grazing probe rays let a little of it through the voxel ground's edges);
- albedo-1.0 furnace: a closed box of albedo 1 whose walls emit L has no finite solution (E_n = (n + 1) pi L
  after n bounces): the irradiance starts at the teleport's bounces (~3 pi L), never falls, grows (slowly: the
  background refresh re-traces a few probes a frame; measured 2.95 -> 3.00 pi L over 13 frames), stays finite and
  below the bound of one bounce per probe trace, pi L (frames + teleport passes + 2); a white furnace (ground of albedo 1 under a
  uniform sky) converges to E_down = E_up = pi L (5 %);
- camera inside a wall: no error, the room outside still lit by the sky (E_up at 3 m above the ground = pi L,
  5 %: the teleport init does not depend on what the camera sees);
- teleport of 100 km: at 100 km the world is empty (E_up = E_down = pi L of the uniform sky, 2 %); back home
  the scene's irradiance is within 10 % of what it was before it left;
- one triangle (albedo 0.5, uniform sky, no sun): E_up just above it = pi L (the sky, 2 %); 40 cm under it the
  triangle hides F = 0.765 of the cosine-weighted sky and its underside returns half of that: E_up = (1 - F / 2)
  pi L = 0.617 pi L (Monte Carlo, 4e5 directions), within 20 % (measured 0.707: the probes' trilinear support,
  0.25-0.5 m, reaches past the sheet's edges). With a sun the single-voxel sheet glows from below as from above
  (one colour per voxel: the seed's thin-wall limit), 0.93 pi L;
- empty scene: users expect sky-only light, not an error: E = pi L for every normal (2 %);
- 1-pixel camera (and a 1x1 g-buffer): update and render work, the pixel is finite and >= 0.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import clipgi
from clipgi.bench.soak import state_check
from clipgi.scenes.shapes import box

pytestmark = pytest.mark.gl  # GI.update renders its own g-buffer

# tests/test_gi.py's small clipmaps (half the 32 x 16 x 32 probes miss a quarter of the ground's bounce)
SMALL = dict(voxel_resolution=(64, 32, 64), probe_resolution=(32, 16, 32), gbuffer_size=(48, 32),
             feedback_pixels=512)
UP, DOWN = np.array([0.0, 1.0, 0.0]), np.array([0.0, -1.0, 0.0])
CAM = clipgi.Camera((0, 1.7, 0), (5, 0.5, 5), width=48, height=32)
POINTS = np.array([[x, y, z] for x in (1.0, 3.0) for z in (2.0, 4.0) for y in (1.0, 2.0)])
SKY = 1.0
ONE_TRIANGLE_BELOW = 0.617  # E_up / (pi L) 40 cm under the triangle (module docstring)


@pytest.fixture(scope="module")
def renderer(gl_context):
    return clipgi.Renderer(gl_context)


def ground(rho, sun=None, elevation=60.0, sky=SKY):
    return clipgi.scenes.open_ground(rho, sky, None if sun is None else elevation, sun)


def run(scene, renderer, frames, camera=CAM, **overrides):
    gi = clipgi.GI(scene, "low", seed=0, renderer=renderer, **(SMALL | overrides))
    for _ in range(frames):
        gi.update(camera)
    return gi


def assert_finite(gi, where=CAM.position):
    c = state_check(gi, where)
    assert c["nonfinite"] == 0 and c["negative"] == 0, c
    return c


def e(gi, points, normal):
    return gi.irradiance(points, np.tile(normal, (len(points), 1))).astype(np.float64)


def test_sun_of_a_million_watts(renderer):
    rho, E, elev = 0.05, 1.0e6, 60.0
    gi = run(ground(rho, E, elev), renderer, 4)
    c = assert_finite(gi)
    assert c["saturated"] == 0
    want = rho * (E * math.sin(math.radians(elev)) + math.pi * SKY)
    down = e(gi, POINTS, DOWN)
    print(f"sun 1e6, albedo 0.05: E_down / expected = {(down / want).mean():.4f}")
    np.testing.assert_allclose(down, want, rtol=0.05)
    np.testing.assert_allclose(e(gi, POINTS, UP), math.pi * SKY, rtol=0.02)

    rho = 0.8  # beyond the voxels' storage range: saturates, finite
    gi = run(ground(rho, E, elev), renderer, 4)
    assert_finite(gi)
    want = rho * (E * math.sin(math.radians(elev)) + math.pi * SKY)
    down = e(gi, POINTS, DOWN)
    from clipgi.packing import RGB9E5_MAX

    print(f"sun 1e6, albedo 0.8: E_down / expected = {(down / want).mean():.4f}, / storage ceiling "
          f"{(down / RGB9E5_MAX).mean():.4f}")
    assert np.all(down <= want)
    assert np.all(down >= 0.95 * RGB9E5_MAX) and np.all(down <= RGB9E5_MAX * 1.001)


def test_zero_albedo(renderer):
    gi = run(ground(0.0, 3.0), renderer, 6)
    assert_finite(gi)
    up, down = e(gi, POINTS, UP), e(gi, POINTS, DOWN)
    print(f"zero albedo: E_down {down.mean():.2e}, E_up {up.mean():.4f}")
    assert np.all(down <= 0.01 * up)
    np.testing.assert_allclose(up, math.pi * SKY, rtol=0.02)


def furnace_box(rho, emission):
    b = box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    s = clipgi.Scene("furnace")
    s.add_mesh(b.vertices, np.asarray(b.faces)[:, ::-1], albedo=(rho,) * 3, emission=(emission,) * 3)  # inward
    return s


def test_albedo_one_furnace(renderer):
    L, frames = 1.0, 13
    cam = clipgi.Camera((0.5, 0.5, 0.1), (0.5, 0.5, 1.0), fov_deg=70, width=64, height=64)
    pts = np.array([[0.3, 0.5, 0.5], [0.5, 0.5, 0.5], [0.7, 0.4, 0.6]])
    gi = clipgi.GI(furnace_box(1.0, L), "low", seed=0, renderer=renderer, voxel_cell_size=0.05,
                   probe_cell_size=0.1, gbuffer_size=(64, 64), feedback_pixels=2048, background_probes_per_frame=256,
                   background_voxel_slabs=8)
    series = []
    for k in range(frames):
        gi.update(cam)
        if k % 6 == 0 or k == frames - 1:
            series.append(float(e(gi, pts, np.array([0.0, 0.0, 1.0])).mean()))
            assert_finite(gi, cam.position)
    print("albedo-1 furnace, E / (pi L) along the frames:", [round(x / (math.pi * L), 3) for x in series])
    assert series[0] >= 2.0 * math.pi * L  # the teleport's passes: emission + at least one bounce
    assert all(b >= a * 0.999 for a, b in zip(series, series[1:]))  # never falls
    assert series[-1] > series[0] * 1.005  # grows by bounces
    assert series[-1] <= math.pi * L * (frames + 2 + 3)  # one bounce per probe trace at most, the teleport's passes

    white = run(ground(1.0), renderer, 8)  # the white furnace: open ground of albedo 1 under a uniform sky
    assert_finite(white)
    down, up = e(white, POINTS, DOWN), e(white, POINTS, UP)
    print(f"white furnace: E_down / (pi L) = {down.mean() / math.pi:.4f}, E_up / (pi L) = {up.mean() / math.pi:.4f}")
    np.testing.assert_allclose(down, math.pi * SKY, rtol=0.05)
    np.testing.assert_allclose(up, math.pi * SKY, rtol=0.02)


def test_camera_inside_a_wall(renderer):
    s = ground(0.5, 3.0)
    w = box((-2, 0, 3), (2, 3, 5))  # a 2 m thick wall
    s.add_mesh(w.vertices, w.faces, albedo=0.5)
    inside = clipgi.Camera((0.0, 1.5, 4.0), (0.0, 1.5, 10.0), width=48, height=32)
    gi = run(s, renderer, 6, camera=inside)
    assert_finite(gi, inside.position)
    pts = np.array([[6.0, 3.0, 0.0], [-6.0, 3.0, 8.0], [0.0, 3.0, -4.0]])
    up = e(gi, pts, UP)
    print(f"camera inside a wall: E_up / (pi L) = {up.mean() / math.pi:.4f}")
    np.testing.assert_allclose(up, math.pi * SKY, rtol=0.05)


def test_teleport_of_100_km(renderer):
    s = ground(0.5, 3.0)
    gi = run(s, renderer, 4)
    before = e(gi, POINTS, DOWN)
    far = clipgi.Camera((1.0e5, 1.7, 0.0), (1.0e5 + 5, 0.5, 5.0), width=48, height=32)
    for _ in range(3):
        st = gi.update(far)
    assert_finite(gi, far.position)
    away = far.position + POINTS - CAM.position
    for n in (UP, DOWN):  # 100 km out the ground has ended: only the sky
        np.testing.assert_allclose(e(gi, away, n), math.pi * SKY, rtol=0.02)
    for _ in range(4):
        st = gi.update(CAM)
    assert st.teleported is False and gi.stats.frame == 10
    assert_finite(gi)
    back = e(gi, POINTS, DOWN)
    print(f"teleport 100 km and back: E_down back / before = {(back / before).mean():.4f}")
    np.testing.assert_allclose(back, before, rtol=0.10)


def test_one_triangle(renderer):
    s = clipgi.Scene("one triangle")
    s.add_mesh([[-1.0, 1.0, -1.0], [1.0, 1.0, -1.0], [0.0, 1.0, 1.0]], [[0, 2, 1]], albedo=0.5)
    s.sky = clipgi.UniformSky(SKY)
    cam = clipgi.Camera((0.0, 3.0, -4.0), (0.0, 1.0, 0.0), width=48, height=32)
    gi = run(s, renderer, 6, camera=cam, voxel_cell_size=0.125, probe_cell_size=0.25)
    assert_finite(gi, cam.position)
    above = e(gi, np.array([[0.0, 1.01, -0.2]]), UP)
    below = e(gi, np.array([[0.0, 0.6, -0.2]]), UP)
    print(f"one triangle: E_up above / (pi L) = {above.mean() / math.pi:.4f}, below {below.mean() / math.pi:.4f}")
    np.testing.assert_allclose(above, math.pi * SKY, rtol=0.02)
    np.testing.assert_allclose(below, ONE_TRIANGLE_BELOW * math.pi * SKY, rtol=0.20)


def test_empty_scene_gives_sky_only_light(renderer):
    s = clipgi.Scene("empty")
    s.sky = clipgi.UniformSky(SKY)
    gi = run(s, renderer, 3)
    assert_finite(gi)
    for n in (UP, DOWN, np.array([1.0, 0.0, 0.0])):
        np.testing.assert_allclose(e(gi, POINTS, n), math.pi * SKY, rtol=0.02)
    image = gi.render(CAM)
    assert np.all(np.isfinite(image)) and image.min() >= 0


def test_one_pixel_camera(renderer):
    s = ground(0.5, 3.0)
    one = clipgi.Camera((0, 1.7, 0), (5, 0.5, 5), width=1, height=1)
    gi = run(s, renderer, 4, camera=one, gbuffer_size=(1, 1))
    assert_finite(gi, one.position)
    image = gi.render(one)
    assert image.shape == (1, 1, 3)
    assert np.all(np.isfinite(image)) and image.min() >= 0 and image.max() > 0
