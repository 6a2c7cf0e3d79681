"""The scene model: validation, stable ids, change log, bounds, lights, camera."""

import math

import numpy as np
import pytest

import clipgi
from clipgi.scene import EnvironmentSky, Texture, direction_from_angles, linear_to_srgb, srgb_to_linear

QUAD_V = [[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]]
QUAD_F = [[0, 3, 2], [0, 2, 1]]


def test_add_mesh_and_ids_are_stable():
    s = clipgi.Scene()
    a = s.add_mesh(QUAD_V, QUAD_F, albedo=0.5)
    b = s.add_mesh(QUAD_V, QUAD_F, albedo=(0.1, 0.2, 0.3))
    s.remove(a)
    c = s.add_mesh(QUAD_V, QUAD_F)
    assert len({a, b, c}) == 3 and b in s.meshes and c in s.meshes and a not in s.meshes
    assert s.meshes[b].material.base_color == (0.1, 0.2, 0.3)


def test_instances_bounds_and_triangle_count():
    s = clipgi.Scene()
    m = s.add_mesh(QUAD_V, QUAD_F)
    t = np.eye(4)
    t[:3, 3] = (10, 2, 0)
    s.add_instance(m, t)
    lo, hi = s.bounds
    np.testing.assert_allclose(lo, [-1, 0, -1])
    np.testing.assert_allclose(hi, [11, 2, 1])
    assert s.triangle_count == 4
    lo[:] = 99.0  # the bounds are kept between edits: a caller's change must not reach them
    np.testing.assert_allclose(s.bounds[0], [-1, 0, -1])
    inst = next(iter(s.instances))
    s.instances[inst].transform[:3, 3] = (-20, 0, 0)  # edited in place, then announced
    s.mark_moved(inst)
    np.testing.assert_allclose(s.bounds[0], [-21, 0, -1])
    np.testing.assert_allclose(s.bounds[1], [1, 0, 1])
    s.remove(m)  # takes its instance with it
    assert not s.instances and s.triangle_count == 0
    np.testing.assert_allclose(s.bounds, np.zeros((2, 3)))


def test_change_log_records_geometry_boxes_and_lighting():
    s = clipgi.Scene()
    r0 = s.revision
    m = s.add_mesh(QUAD_V, QUAD_F)
    s.sun = clipgi.Sun((0, 1, 0), 2.0)
    s.remove(m)
    ch = s.changes_since(r0)
    assert [c.kind for c in ch] == ["geometry", "lighting", "geometry"]
    np.testing.assert_allclose(ch[0].bounds[0], [-1, 0, -1])
    assert s.changes_since(s.revision) == []


@pytest.mark.parametrize("verts,faces,msg", [
    ([[0, 0, 0], [1, 0, 0], [np.nan, 0, 1]], [[0, 1, 2]], "not finite"),
    ([[0, 0, 0], [1, 0, 0], [0, 0, 1]], [[0, 1, 3]], "refers to vertex 3"),
    ([[0, 0, 0], [1, 0, 0]], [[0, 1]], "faces must be"),
    ([[0, 0], [1, 0]], [[0, 1, 1]], "vertices must be"),
    ([[0, 0, 0], [1, 0, 0], [0, 0, 1]], [[0, -1, 2]], "refers to vertex -1"),
])
def test_bad_meshes_raise_scene_error(verts, faces, msg):
    with pytest.raises(clipgi.SceneError, match=msg):
        clipgi.Scene().add_mesh(verts, faces)


def test_bad_material_values():
    with pytest.raises(clipgi.SceneError, match="roughness"):
        clipgi.Scene().add_mesh(QUAD_V, QUAD_F, roughness=2.0)
    with pytest.raises(clipgi.SceneError, match="albedo|base_color"):
        clipgi.Scene().add_mesh(QUAD_V, QUAD_F, albedo=(1, 2))


def test_sun_direction_is_normalised_and_angles():
    sun = clipgi.Sun((0, 2, 0), 3.0)
    assert sun.direction == (0.0, 1.0, 0.0) and sun.irradiance == (3.0, 3.0, 3.0)
    d = direction_from_angles(30, 90)
    np.testing.assert_allclose(d, [math.cos(math.radians(30)), 0.5, 0], atol=1e-12)
    assert clipgi.Sun.from_angles(30, 0).elevation_deg == pytest.approx(30)
    with pytest.raises(ValueError):
        clipgi.Sun((0, 0, 0))


def test_srgb_round_trip():
    x = np.linspace(0, 1, 101)
    np.testing.assert_allclose(srgb_to_linear(linear_to_srgb(x)), x, atol=1e-5)
    assert srgb_to_linear(np.array([0.5]))[0] == pytest.approx(0.21404, abs=1e-4)


def test_environment_sky_mean_and_lookup():
    # a map bright in the upper half only: mean radiance = half the value (equal solid angles)
    px = np.zeros((64, 128, 3), np.float32)
    px[:32] = 2.0
    sky = EnvironmentSky(Texture(px))
    np.testing.assert_allclose(sky.mean_radiance, 1.0, rtol=2e-2)
    np.testing.assert_allclose(sky.radiance_in(np.array([[0, 1.0, 0], [0, -1.0, 0]])), [[2] * 3, [0] * 3])


def test_camera_matrices_project_target_to_centre():
    cam = clipgi.Camera((3, 2, 5), (0, 1, 0), fov_deg=45, width=200, height=100)
    p = cam.clip_from_world @ np.array([0, 1, 0, 1.0])
    np.testing.assert_allclose(p[:2] / p[3], [0, 0], atol=1e-12)
    d = cam.pixel_directions()
    assert d.shape == (100, 200, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1, atol=1e-6)
    # the top row looks up relative to the bottom row; the right column to the camera's right
    assert (d[0, 100] - d[-1, 100]) @ cam.true_up > 0
    assert (d[50, -1] - d[50, 0]) @ cam.right > 0
    with pytest.raises(ValueError):
        clipgi.Camera((0, 0, 0), (0, 0, 0))
    with pytest.raises(ValueError):
        clipgi.Camera((0, 0, 0), (0, 1, 0), up=(0, 1, 0))


def test_gbuffer_validates_shapes():
    h, w = 4, 5
    z = np.zeros((h, w, 3))
    g = clipgi.GBuffer(position=z, normal=z, albedo=z)
    assert g.shape == (4, 5) and g.mask.all()
    with pytest.raises(ValueError, match="albedo"):
        clipgi.GBuffer(position=z, normal=z, albedo=np.zeros((h, w)))


def test_preset_and_overrides():
    assert clipgi.preset("low").voxel_cell_size == 0.5
    assert clipgi.preset("medium", voxel_cell_size=0.01).voxel_cell_size == 0.01
    with pytest.raises(ValueError, match="low, medium, high"):
        clipgi.preset("ultra")
    with pytest.raises(ValueError, match="unknown GI setting"):
        clipgi.preset("medium", voxel_size=1)
