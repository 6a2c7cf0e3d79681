"""Cascaded shadow maps against ray-traced sun visibility (Embree) on a cluttered scene."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage
from test_render import QUAD_FACES, box, floor_quad

from clipgi import Camera, Scene, Sun
from clipgi.render import Renderer

pytestmark = pytest.mark.gl

RAY_OFFSET = 1e-3  # metres along the normal, so a ray does not hit its own surface


def ray_traced_visibility(scene: Scene, points, normals, direction) -> np.ndarray:
    """1 where a ray from the point toward the sun escapes (and n.l > 0), else 0."""
    rtcs = pytest.importorskip("embreex.rtcore_scene")
    from embreex.mesh_construction import TriangleMesh

    tris = []
    for d in scene.draw_items():
        m = d.world_from_object
        v = d.mesh.vertices.astype(np.float64) @ m[:3, :3].T + m[:3, 3]
        tris.append(v[d.mesh.faces])
    sc = rtcs.EmbreeScene()
    TriangleMesh(sc, np.concatenate(tris).astype(np.float32))
    d = np.asarray(direction, np.float32)
    o = (points + normals * RAY_OFFSET).astype(np.float32)
    hit = sc.run(o, np.ascontiguousarray(np.broadcast_to(d, o.shape)), output=1)["geomID"] >= 0
    return np.where(normals @ d > 0, ~hit, False).astype(np.float32)


def cluttered_scene(seed=4):
    rng = np.random.default_rng(seed)
    s = Scene()
    s.add_mesh(floor_quad(15.0), QUAD_FACES, albedo=0.5)
    for _ in range(12):
        lo = np.array([rng.uniform(-8, 8), rng.uniform(0, 1.5), rng.uniform(-8, 8)])
        s.add_mesh(*box(lo, lo + rng.uniform(0.1, 2.0, 3)), albedo=0.5)  # floating and standing boxes, some 10 cm thin
    return s


@pytest.fixture(scope="module")
def renderer(gl_context):
    r = Renderer(gl_context, shadow_map_size=2048, shadow_cascades=3)
    yield r
    r.release()


@pytest.mark.parametrize("elevation,azimuth", [(60.0, 30.0), (20.0, 200.0)])
def test_shadow_map_agrees_with_ray_traced_visibility(renderer, elevation, azimuth):
    s = cluttered_scene()
    s.sun = Sun.from_angles(elevation, azimuth, irradiance=1.0)
    cam = Camera((12.0, 6.0, 12.0), (0.0, 0.0, 0.0), fov_deg=60, width=200, height=120)
    gb = renderer.render_gbuffer(s, cam)
    m = gb.mask
    truth_img = np.zeros(gb.shape, np.float32)
    truth_img[m] = ray_traced_visibility(s, gb.position[m], gb.normal[m], s.sun.direction)
    # pixels with a 3x3 neighbour on the other side of a shadow boundary: PCF penumbra may differ there
    edge = ndimage.maximum_filter(truth_img, 3) != ndimage.minimum_filter(truth_img, 3)
    truth, vis = truth_img[m], gb.sun_visibility[m]
    wrong = np.abs(vis - truth) > 0.5
    off_edge = wrong & ~edge[m]
    print(f"sun {elevation}/{azimuth}: {m.sum()} px, lit {truth.mean():.3f} (map {np.mean(vis > 0.5):.3f}), "
          f"disagree {wrong.mean() * 100:.3f} % ({off_edge.sum()} px away from shadow edges)")
    assert off_edge.sum() == 0  # no acne, no leaks, no peter-panning away from the boundaries
    assert wrong.mean() < 0.01
    assert np.mean(vis > 0.5) == pytest.approx(truth.mean(), abs=0.005)
