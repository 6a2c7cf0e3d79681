"""The deferred renderer against analytic light: sun, shadows, point and spot lights, g-buffer geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

import clipgi
from clipgi import Camera, Scene, Sun, UniformSky
from clipgi.render import Renderer, shade
from clipgi.scene.texture import Texture

pytestmark = pytest.mark.gl

QUAD_FACES = [[0, 3, 2], [0, 2, 1]]  # counter-clockwise seen from +Y for the quads below


def floor_quad(half=10.0, y=0.0):
    return [[-half, y, -half], [half, y, -half], [half, y, half], [-half, y, half]]


def box(lo, hi):
    """Closed axis-aligned box (8 vertices, 12 outward CCW triangles)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    v = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    f = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
         [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
    return v, np.array(f)


def project(camera: Camera, p) -> tuple[int, int]:
    """(row, col) of the pixel a world point lands in (row 0 = top)."""
    c = camera.clip_from_world @ np.append(np.asarray(p, float), 1.0)
    ndc = c[:3] / c[3]
    col = int((ndc[0] + 1) / 2 * camera.width)
    row = int((1 - ndc[1]) / 2 * camera.height)
    return row, col


@pytest.fixture(scope="module")
def renderer(gl_context):
    r = Renderer(gl_context, shadow_map_size=1024)
    yield r
    r.release()


def top_camera(size=(96, 64)):
    return Camera((0.0, 8.0, 6.0), (0.0, 0.0, 0.0), fov_deg=50, width=size[0], height=size[1])


# ------------------------------------------------------------------------------------------ sun ----
@pytest.mark.parametrize("elevation", [90.0, 50.0, 15.0])
def test_lit_plane_radiance_is_rho_e_cos_over_pi(renderer, elevation):
    rho, e = 0.6, 4.0
    s = Scene()
    s.add_mesh(floor_quad(), QUAD_FACES, albedo=rho)
    s.sun = Sun.from_angles(elevation, 30.0, irradiance=e)
    cam = top_camera()
    gb = renderer.render_gbuffer(s, cam)
    m = gb.mask
    assert m.mean() > 0.5
    cos = math.sin(math.radians(elevation))
    img = shade(gb, np.zeros(gb.shape + (3,), np.float32), sky=None)
    want = rho * e * cos / math.pi
    err = np.abs(img[m] / want - 1.0).max()
    print(f"elevation {elevation}: L = {img[m].mean():.5f} (want {want:.5f}), max rel err {err:.2e}, "
          f"min visibility {gb.sun_visibility[m].min():.4f}")
    assert err < 0.01
    assert gb.sun_visibility[m].min() > 0.999  # no acne on a lit plane, even at grazing sun
    assert np.all(img[~m] == 0)


def test_occluder_casts_shadow_and_points_outside_are_lit(renderer):
    s = Scene()
    floor = s.add_mesh(floor_quad(), QUAD_FACES, albedo=0.5)
    s.add_mesh(*box((-1, 1, -1), (1, 2, 1)), albedo=0.5)
    s.sun = Sun((0.0, 1.0, 0.0), irradiance=3.0)
    cam = Camera((0.0, 6.0, 7.0), (0.0, 0.0, 0.0), fov_deg=55, width=128, height=96)
    gb = renderer.render_gbuffer(s, cam)
    on_floor = gb.object_id == floor
    x, z = gb.position[..., 0], gb.position[..., 2]
    inside = on_floor & (np.maximum(np.abs(x), np.abs(z)) < 0.9)
    outside = on_floor & (np.maximum(np.abs(x), np.abs(z)) > 1.1)
    print(f"shadow: {inside.sum()} px max vis {gb.sun_visibility[inside].max():.4f}; "
          f"lit: {outside.sum()} px min vis {gb.sun_visibility[outside].min():.4f}")
    assert inside.sum() > 50 and outside.sum() > 1000
    assert gb.sun_visibility[inside].max() < 1e-3
    assert np.abs(gb.direct_irradiance[inside]).max() < 1e-3
    assert gb.sun_visibility[outside].min() > 0.999
    np.testing.assert_allclose(gb.direct_irradiance[outside], 3.0, rtol=1e-3)
    row2, col2 = project(cam, (3.0, 0.0, 3.0))
    assert gb.sun_visibility[row2, col2] == pytest.approx(1.0, abs=1e-3)


def test_thin_wall_shadows_the_floor_right_up_to_its_base(renderer):
    """A 10 cm wall under a 30-degree sun: the floor behind it is dark from the base to h / tan(30)."""
    s = Scene()
    floor = s.add_mesh(floor_quad(12.0), QUAD_FACES, albedo=0.5)
    wall = s.add_mesh(*box((-2.0, 0.0, -0.05), (2.0, 2.0, 0.05)), albedo=0.5)
    s.sun = Sun.from_angles(30.0, 0.0, irradiance=2.0)  # toward +Z: the shadow falls on -Z
    cam = Camera((3.0, 2.5, -4.0), (0.0, 0.3, -1.0), fov_deg=60, width=160, height=120)
    gb = renderer.render_gbuffer(s, cam)
    on_floor = gb.object_id == floor
    x, z = gb.position[..., 0], gb.position[..., 2]
    reach = 2.0 / math.tan(math.radians(30.0))
    shadow = on_floor & (np.abs(x) < 1.8) & (z < -0.05 - 0.01) & (z > -0.05 - reach + 0.15)
    lit = on_floor & ((z < -0.05 - reach - 0.15) | (np.abs(x) > 2.2))
    base = shadow & (z > -0.15)  # within 10 cm of the wall's shadowed face
    lit_face = (gb.object_id == wall) & (gb.normal[..., 2] > 0.9)
    print(f"thin wall: shadow {shadow.sum()} px max vis {gb.sun_visibility[shadow].max():.4f} "
          f"(base strip {base.sum()} px max {gb.sun_visibility[base].max():.4f}); "
          f"lit floor {lit.sum()} px min vis {gb.sun_visibility[lit].min():.4f}")
    assert shadow.sum() > 500 and base.sum() > 10 and lit.sum() > 200
    assert gb.sun_visibility[shadow].max() < 0.01
    assert gb.sun_visibility[lit].min() > 0.99
    # the wall's sunny face (+Z) is not visible from this camera; its shadowed face gets no sun at all
    back = (gb.object_id == wall) & (gb.normal[..., 2] < -0.9)
    assert back.sum() > 100 and gb.direct_irradiance[back].max() == 0.0
    assert lit_face.sum() == 0


def test_thin_wall_lit_face_has_no_acne(renderer):
    s = Scene()
    s.add_mesh(floor_quad(12.0), QUAD_FACES, albedo=0.5)
    wall = s.add_mesh(*box((-2.0, 0.0, -0.05), (2.0, 2.0, 0.05)), albedo=0.5)
    s.sun = Sun.from_angles(30.0, 20.0, irradiance=2.0)
    cam = Camera((1.0, 1.5, 4.0), (0.0, 1.0, 0.0), fov_deg=60, width=128, height=96)
    gb = renderer.render_gbuffer(s, cam)
    face = (gb.object_id == wall) & (gb.normal[..., 2] > 0.9) & (gb.position[..., 1] > 0.05)
    assert face.sum() > 1000
    print(f"lit wall face: min vis {gb.sun_visibility[face].min():.4f}")
    assert gb.sun_visibility[face].min() > 0.999


# ------------------------------------------------------------------------------ punctual lights ----
def test_point_light_irradiance_is_i_cos_over_d2(renderer):
    s = Scene()
    s.add_mesh(floor_quad(), QUAD_FACES, albedo=0.5)
    light = np.array([0.5, 2.0, -0.3])
    s.add_point_light(light, intensity=(10.0, 5.0, 2.0))
    cam = top_camera((80, 60))
    gb = renderer.render_gbuffer(s, cam)
    m = gb.mask
    p, n = gb.position[m].astype(np.float64), gb.normal[m].astype(np.float64)
    to_l = light - p
    d2 = (to_l ** 2).sum(1)
    cos = np.maximum((n * to_l).sum(1) / np.sqrt(d2), 0)
    want = np.array([10.0, 5.0, 2.0]) * (cos / d2)[:, None]
    err = np.abs(gb.direct_irradiance[m] / want - 1).max()
    print(f"point light: {m.sum()} px, max rel err {err:.2e}")
    assert err < 0.01


def test_point_light_range_cuts_off(renderer):
    s = Scene()
    s.add_mesh(floor_quad(), QUAD_FACES, albedo=0.5)
    s.add_point_light((0.0, 1.0, 0.0), intensity=4.0, range=3.0)
    gb = renderer.render_gbuffer(s, top_camera())
    d = np.linalg.norm(gb.position - np.array([0, 1, 0], np.float32), axis=-1)
    m = gb.mask
    assert np.all(gb.direct_irradiance[m & (d > 3.01)] == 0)
    inside = m & (d < 2.99)
    assert inside.sum() > 100 and gb.direct_irradiance[inside].min() > 0


def test_spot_light_falloff_matches_spotlight_falloff(renderer):
    s = Scene()
    s.add_mesh(floor_quad(), QUAD_FACES, albedo=0.5)
    pos = np.array([0.0, 3.0, 0.0])
    sid = s.add_spot_light(pos, direction=(0.2, -1.0, 0.1), intensity=20.0, inner_angle_deg=15.0,
                           outer_angle_deg=35.0)
    spot = s.spot_lights[sid]
    gb = renderer.render_gbuffer(s, top_camera((96, 72)))
    m = gb.mask
    p, n = gb.position[m].astype(np.float64), gb.normal[m].astype(np.float64)
    to_l = pos - p
    d = np.linalg.norm(to_l, axis=1)
    cos_surface = np.maximum((n * to_l).sum(1) / d, 0)
    cos_axis = (-to_l / d[:, None]) @ np.asarray(spot.direction)
    want = 20.0 * spot.falloff(cos_axis) * cos_surface / d ** 2
    got = gb.direct_irradiance[m][:, 0]
    full = spot.falloff(cos_axis) > 0.999
    edge = (spot.falloff(cos_axis) > 0.05) & ~full
    dark = spot.falloff(cos_axis) == 0
    print(f"spot: full {full.sum()} edge {edge.sum()} dark {dark.sum()} px; "
          f"max abs err {np.abs(got - want).max():.2e} (peak {want.max():.3f})")
    assert full.sum() > 20 and edge.sum() > 20 and dark.sum() > 100
    np.testing.assert_allclose(got, want, rtol=0.01, atol=1e-3 * want.max())
    assert np.all(got[dark] == 0)


# ------------------------------------------------------------------------------------- g-buffer ----
def test_position_and_depth_lie_on_the_camera_rays(renderer):
    s = Scene()
    s.add_mesh(floor_quad(), QUAD_FACES, albedo=0.5)
    s.add_mesh(*box((-1, 0, -1), (1, 1.5, 1)), albedo=0.3)
    cam = Camera((4.0, 3.0, 5.0), (0.0, 0.5, 0.0), fov_deg=45, width=120, height=80)
    gb = renderer.render_gbuffer(s, cam)
    m = gb.mask
    dirs = cam.pixel_directions().astype(np.float64)
    t = gb.depth[m] / (dirs[m] @ cam.forward)
    ray_p = cam.position + dirs[m] * t[:, None]
    err = np.linalg.norm(ray_p - gb.position[m], axis=1) / t
    axial = (gb.position[m] - cam.position) @ cam.forward
    print(f"ray consistency: max lateral err / distance {err.max():.2e}, depth err {np.abs(axial - gb.depth[m]).max():.2e}")
    assert err.max() < 2e-3  # < 0.2 % of the distance: within the pixel footprint (fov 45 / 80 px = 1 %)
    np.testing.assert_allclose(gb.depth[m], axial, rtol=1e-5, atol=1e-5)
    assert np.all(np.isinf(gb.depth[~m])) and np.all(gb.object_id[~m] == -1)
    assert gb.position.dtype == np.float32 and gb.object_id.dtype == np.int32
    assert gb.camera is cam


def test_normals_unit_and_facing_viewer_for_double_sided(renderer):
    s = Scene()
    ds = s.add_mesh(floor_quad(2.0), QUAD_FACES, albedo=0.5, double_sided=True)
    cam_below = Camera((0.0, -3.0, 1.0), (0.0, 0.0, 0.0), width=64, height=48)
    gb = renderer.render_gbuffer(s, cam_below)
    m = gb.object_id == ds
    assert m.sum() > 500
    np.testing.assert_allclose(gb.normal[m], np.broadcast_to([0, -1, 0], (m.sum(), 3)), atol=1e-5)
    # single-sided: seen from below it is culled
    s2 = Scene()
    s2.add_mesh(floor_quad(2.0), QUAD_FACES, albedo=0.5, double_sided=False)
    assert not renderer.render_gbuffer(s2, cam_below).mask.any()
    gb_above = renderer.render_gbuffer(s2, Camera((0.0, 3.0, 1.0), (0.0, 0.0, 0.0), width=64, height=48))
    m = gb_above.mask
    np.testing.assert_allclose(gb_above.normal[m], np.broadcast_to([0, 1, 0], (m.sum(), 3)), atol=1e-5)


def test_vertex_normals_are_interpolated_and_box_faces_flat(renderer):
    s = Scene()
    # a quad whose vertex normals tilt +-x: the middle column of pixels sees the average, straight up
    v = np.array(floor_quad(1.0))
    nrm = np.array([[-1, 1, 0], [1, 1, 0], [1, 1, 0], [-1, 1, 0]], float) / math.sqrt(2)
    q = s.add_mesh(v, QUAD_FACES, normals=nrm, albedo=0.5)
    bx = s.add_mesh(*box((2, 0, -0.5), (3, 1, 0.5)), albedo=0.5)
    cam = Camera((1.0, 4.0, 0.01), (1.0, 0.0, 0.0), fov_deg=70, width=96, height=64)
    gb = renderer.render_gbuffer(s, cam)
    m = gb.object_id == q
    x = gb.position[..., 0][m]
    nx = gb.normal[..., 0][m]
    # linear interpolation of the normals along x, renormalised: n = normalize(x, 1, 0)
    np.testing.assert_allclose(nx, x / np.sqrt(x ** 2 + 1), atol=2e-3)
    np.testing.assert_allclose(np.linalg.norm(gb.normal[gb.mask], axis=1), 1.0, atol=1e-5)
    top = (gb.object_id == bx) & (gb.position[..., 1] > 0.999)
    assert top.sum() > 20
    np.testing.assert_allclose(gb.normal[top], np.broadcast_to([0, 1, 0], (top.sum(), 3)), atol=1e-4)


def test_object_ids_albedo_emission_metalness(renderer):
    s = Scene()
    a = s.add_mesh(*box((-2, 0, -0.5), (-1, 1, 0.5)), albedo=(0.8, 0.2, 0.1), metalness=0.5, roughness=0.3)
    b = s.add_mesh(*box((1, 0, -0.5), (2, 1, 0.5)), albedo=0.4, emission=(3.0, 2.0, 1.0))
    cam = Camera((0.0, 2.0, 5.0), (0.0, 0.5, 0.0), width=96, height=64)
    gb = renderer.render_gbuffer(s, cam)
    assert set(np.unique(gb.object_id)) == {-1, a, b}
    ma, mb = gb.object_id == a, gb.object_id == b
    assert np.all(gb.position[ma][:, 0] < -0.99) and np.all(gb.position[mb][:, 0] > 0.99)
    np.testing.assert_allclose(gb.albedo[ma], np.broadcast_to([0.4, 0.1, 0.05], (ma.sum(), 3)), rtol=1e-6)
    np.testing.assert_allclose(gb.metalness[ma], 0.5)
    np.testing.assert_allclose(gb.roughness[ma], 0.3, rtol=1e-6)
    np.testing.assert_allclose(gb.emission[mb], np.broadcast_to([3, 2, 1], (mb.sum(), 3)))
    assert np.all(gb.emission[ma] == 0)


def checker_texture():
    """16x16 texels in four 8x8 quadrants: top red, green; bottom blue, white (row 0 = top, v = 0 bottom).
    Quadrants much larger than a texel, so bilinear filtering only blends within a texel of the seams."""
    quad = np.array([[[1, 0, 0, 1], [0, 1, 0, 1]], [[0, 0, 1, 1], [1, 1, 1, 1]]], np.float32)
    return Texture(np.repeat(np.repeat(quad, 8, axis=0), 8, axis=1))


def uv_quad():
    v = floor_quad(1.0)  # (-1,-1) (1,-1) (1,1) (-1,1) in x, z
    uv = [[0, 1], [1, 1], [1, 0], [0, 0]]  # u along +x, v along -z
    return v, uv


def test_texture_sampling_shows_the_right_texel(renderer):
    s = Scene()
    v, uv = uv_quad()
    q = s.add_mesh(v, QUAD_FACES, uvs=uv, texture=checker_texture(), albedo=(0.5, 1.0, 1.0))
    cam = Camera((0.0, 3.0, 0.001), (0.0, 0.0, 0.0), fov_deg=60, width=64, height=64)
    gb = renderer.render_gbuffer(s, cam)
    x, z = gb.position[..., 0], gb.position[..., 2]
    m = gb.object_id == q
    u, vv = (x + 1) / 2, (1 - z) / 2  # the quad's uv at each pixel
    away = m & (np.abs(u - 0.5) > 0.1) & (np.abs(vv - 0.5) > 0.1) & (np.abs(u - 0.5) < 0.4) & (np.abs(vv - 0.5) < 0.4)
    expect = {(0, 1): [0.5, 0, 0], (1, 1): [0, 1, 0], (0, 0): [0, 0, 1], (1, 0): [0.5, 1, 1]}
    for (cu, cv), colour in expect.items():
        sel = away & ((u > 0.5) == bool(cu)) & ((vv > 0.5) == bool(cv))
        assert sel.sum() > 30
        np.testing.assert_allclose(gb.albedo[sel], np.broadcast_to(colour, (sel.sum(), 3)), atol=2e-3,
                                   err_msg=f"quadrant u>{cu} v>{cv}")
    # wrap addressing: uv + 1 gives the same colours
    s2 = Scene()
    q2 = s2.add_mesh(v, QUAD_FACES, uvs=np.asarray(uv, float) + 1.0, texture=checker_texture(), albedo=(0.5, 1, 1))
    gb2 = renderer.render_gbuffer(s2, cam)
    sel = away & (gb2.object_id == q2)
    np.testing.assert_allclose(gb2.albedo[sel], gb.albedo[sel], atol=2e-3)


def test_alpha_cutout_leaves_holes(renderer):
    px = np.ones((2, 2, 4), np.float32)
    px[:, 0, 3] = 0.0  # left column transparent
    s = Scene()
    v, uv = uv_quad()
    floor = s.add_mesh(floor_quad(5.0, y=-1.0), QUAD_FACES, albedo=0.2)
    q = s.add_mesh(v, QUAD_FACES, uvs=uv, texture=Texture(px), alpha_cutoff=0.5)
    s.sun = Sun((0.0, 1.0, 0.0), irradiance=1.0)
    cam = Camera((0.0, 3.0, 0.001), (0.0, 0.0, 0.0), fov_deg=60, width=64, height=64)
    gb = renderer.render_gbuffer(s, cam)
    row, col_left = project(cam, (-0.5, 0.0, 0.0))
    _, col_right = project(cam, (0.5, 0.0, 0.0))
    assert gb.object_id[row, col_left] == floor  # seen through the hole
    assert gb.object_id[row, col_right] == q
    # the cut-out part casts no shadow; the opaque part does
    on_floor = gb.object_id == floor
    x = gb.position[..., 0]
    assert gb.sun_visibility[on_floor & (x > -0.9) & (x < -0.1) & (np.abs(gb.position[..., 2]) < 0.8)].min() > 0.99


def test_instances_appear_at_their_transforms(renderer):
    s = Scene()
    mid = s.add_mesh(*box((-0.5, 0, -0.5), (0.5, 1, 0.5)), albedo=0.5)
    ids = []
    for x in (-3.0, 3.0):
        t = np.eye(4)
        t[:3, 3] = (x, 0.0, 0.0)
        ids.append(s.add_instance(mid, t))
    mirrored = np.diag([-1.0, 2.0, 1.0, 1.0])  # mirrored and stretched to 2 m tall
    mirrored[:3, 3] = (0.0, 0.0, -3.0)
    mid_m = s.add_instance(mid, mirrored)
    cam = Camera((0.0, 6.0, 8.0), (0.0, 0.0, -0.5), fov_deg=60, width=128, height=96)
    gb = renderer.render_gbuffer(s, cam)
    for oid, cx in zip(ids, (-3.0, 3.0)):
        m = gb.object_id == oid
        assert m.sum() > 50
        assert np.all(np.abs(gb.position[m][:, 0] - cx) <= 0.5 + 1e-4)
    m = gb.object_id == mid_m
    assert m.sum() > 50 and gb.position[m][:, 1].max() > 1.9
    top = m & (gb.position[..., 1] > 1.999)
    np.testing.assert_allclose(gb.normal[top], np.broadcast_to([0, 1, 0], (top.sum(), 3)), atol=1e-4)


def test_heightmap_is_rendered_with_its_normals(renderer):
    s = Scene()
    xs = np.arange(17) * 0.5
    heights = np.tile(0.25 * xs, (17, 1))  # slope dh/dx = 0.25 along +X
    hid = s.add_heightmap(heights, cell_size=0.5, origin=(-4.0, -4.0), albedo=(0.3, 0.4, 0.5))
    gb = renderer.render_gbuffer(s, Camera((0.0, 8.0, 4.0), (0.0, 1.0, 0.0), width=64, height=48))
    m = gb.object_id == hid
    assert m.sum() > 500
    want = np.array([-0.25, 1.0, 0.0]) / math.hypot(0.25, 1.0)
    np.testing.assert_allclose(gb.normal[m], np.broadcast_to(want, (m.sum(), 3)), atol=1e-4)
    np.testing.assert_allclose(gb.albedo[m], np.broadcast_to([0.3, 0.4, 0.5], (m.sum(), 3)), rtol=1e-6)
    hm = s.heightmaps[hid]
    p = gb.position[m]
    np.testing.assert_allclose(p[:, 1], hm.height_at(p[:, 0], p[:, 2]), atol=1e-3)


# ------------------------------------------------------------------------------ resources, API ----
def test_gpu_resources_are_reused_and_updated_incrementally(renderer):
    s = Scene()
    mid = s.add_mesh(*box((-0.5, 0, -0.5), (0.5, 1, 0.5)), albedo=0.5)
    cam = Camera((0.0, 4.0, 6.0), (0.0, 0.0, 0.0), width=64, height=48)
    renderer.render_gbuffer(s, cam)
    g = renderer.gpu_scene(s)
    uploads = g.uploads
    renderer.render_gbuffer(s, cam)
    assert g.uploads == uploads  # nothing changed, nothing uploaded
    t = np.eye(4)
    t[:3, 3] = (2.0, 0.0, 0.0)
    iid = s.add_instance(mid, t)
    gb = renderer.render_gbuffer(s, cam)
    assert g.uploads == uploads and (gb.object_id == iid).any()  # a new instance: only the instance buffer
    old = s.instances[iid].transform.copy()
    s.instances[iid].transform[:3, 3] = (-2.0, 0.0, 0.0)
    s.mark_moved(iid, old)
    gb = renderer.render_gbuffer(s, cam)
    assert g.uploads == uploads
    assert gb.position[gb.object_id == iid][:, 0].max() < -1.49
    other = s.add_mesh(*box((-0.5, 0, 1.5), (0.5, 1, 2.5)), albedo=0.5)
    gb = renderer.render_gbuffer(s, cam)
    assert g.uploads == uploads + 1 and (gb.object_id == other).any()
    s.remove(mid)
    gb = renderer.render_gbuffer(s, cam)
    assert set(np.unique(gb.object_id)) == {-1, other}


def test_render_with_indirect_array_callable_and_fallback(renderer):
    s = Scene()
    s.add_mesh(floor_quad(), QUAD_FACES, albedo=0.5)
    s.sun = Sun((0.0, 1.0, 0.0), irradiance=2.0)
    s.sky = UniformSky((0.1, 0.2, 0.3))
    cam = top_camera((48, 32))
    img, gb = renderer.render(s, cam, return_gbuffer=True)
    m = gb.mask
    fallback = 0.5 / math.pi * (2.0 + math.pi * np.array([0.1, 0.2, 0.3]))
    np.testing.assert_allclose(img[m], np.broadcast_to(fallback, (m.sum(), 3)), rtol=1e-3)
    np.testing.assert_allclose(img[~m], np.broadcast_to([0.1, 0.2, 0.3], ((~m).sum(), 3)), rtol=1e-6)
    seen = {}

    def gi(points, normals):
        seen["n"] = len(points)
        return np.where(points[:, :1] > 0, 1.0, 0.0) * np.ones((1, 3))

    img2 = renderer.render(s, cam, indirect=gi)
    assert seen["n"] == m.sum()
    right = m & (gb.position[..., 0] > 0)
    np.testing.assert_allclose(img2[right][:, 0], 0.5 / math.pi * 3.0, rtol=1e-3)
    arr = np.full(gb.shape + (3,), 1.0, np.float32)
    np.testing.assert_allclose(renderer.render(s, cam, indirect=arr)[m][:, 0], 0.5 / math.pi * 3.0, rtol=1e-3)
    with pytest.raises(ValueError, match="indirect"):
        renderer.render(s, cam, indirect=np.zeros((3, 3, 3)))
    with pytest.raises(ValueError, match="indirect callable"):
        renderer.render(s, cam, indirect=lambda p, n: np.zeros((2, 3)))


def test_bad_arguments_raise_clear_errors(renderer, gl_context):
    with pytest.raises(ValueError, match="scene"):
        renderer.render_gbuffer("nope", top_camera())
    with pytest.raises(ValueError, match="camera"):
        renderer.render_gbuffer(Scene(), "nope")
    with pytest.raises(ValueError, match="shadow_cascades"):
        Renderer(gl_context, shadow_cascades=9)
    with pytest.raises(ValueError, match="shadow_map_size"):
        Renderer(gl_context, shadow_map_size=8)


def test_empty_scene_is_all_sky(renderer):
    s = Scene()
    s.sky = UniformSky(0.5)
    img, gb = renderer.render(s, top_camera((16, 8)), return_gbuffer=True)
    assert not gb.mask.any()
    np.testing.assert_allclose(img, 0.5)


def test_renderer_creates_its_own_context():
    pytest.importorskip("moderngl")
    try:
        r = Renderer(shadow_map_size=256, shadow_cascades=1)
    except RuntimeError as e:
        pytest.skip(f"no OpenGL context: {e}")
    with r:
        s = Scene()
        s.add_mesh(floor_quad(), QUAD_FACES, albedo=0.5)
        s.sun = Sun((0, 1, 0), 1.0)
        gb = r.render_gbuffer(s, top_camera((16, 8)))
        assert gb.mask.sum() > 50 and gb.sun_visibility[gb.mask].min() > 0.999
    assert isinstance(clipgi.Renderer, type)


def test_two_renderers_alive_each_draw_with_their_own_context():
    """moderngl sends GL calls to the thread's current context; each clipgi Renderer owns one. With a second
    renderer made (and drawn with) after the first, the first once drew with the second's object names: after a
    scene.remove the room's floor came out as the ground under it and every object id shifted by one. Each
    renderer's draws must match a renderer that only ever saw the final scene."""
    s = clipgi.scenes.thin_wall_room(wall_thickness=0.10, resolution=(96, 54))
    cam = s.camera.with_size(96, 54)
    with Renderer() as first:
        first.render_gbuffer(s, cam)
        s.remove(s.metadata["mesh_ids"]["wall_north"])
        with Renderer() as second:
            want = second.render_gbuffer(s, cam)
            got = first.render_gbuffer(s, cam)
            again = second.render_gbuffer(s, cam)
    for g in (got, again):
        assert np.array_equal(g.object_id, want.object_id)
        assert np.array_equal(np.nan_to_num(g.albedo), np.nan_to_num(want.albedo))
