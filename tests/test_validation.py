"""Bad input everywhere (issue 17, "Validation everywhere"): every public constructor and function, and every
flag of the command line, rejects bad shapes, dtypes, NaN / Inf, ranges, unknown ids and wrong types with a
ValueError (SceneError for the scene model and the loaders) whose message names the argument; the command
line prints one line and exits 2, never a traceback.

Table-driven: each case is (what it exercises, a call, the exception class, a word the message must hold).
Wrong *types* raise InputTypeError, which is both a TypeError and a ValueError."""

from __future__ import annotations

import datetime as dt
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import clipgi
from clipgi import SceneError
from clipgi.cli import main
from clipgi.errors import InputTypeError, UnknownObjectError
from clipgi.scene import (
    ConvexVolume,
    EnvironmentSky,
    HosekWilkieSky,
    Material,
    PointLight,
    SpotLight,
    Texture,
)

NAN, INF = float("nan"), float("inf")
TRI_V = [[0, 0, 0], [1, 0, 0], [0, 0, 1]]
TRI_F = [[0, 1, 2]]
UTC = dt.UTC


def _scene():
    s = clipgi.Scene()
    s.add_mesh(TRI_V, TRI_F)
    return s


def _mesh_id(s):
    return next(iter(s.meshes))


def _cam(**kw):
    return clipgi.Camera((0, 1, 3), (0, 0, 0), **kw)


def _gbuffer(**kw):
    h, w = 4, 5
    base = {"position": np.zeros((h, w, 3)), "normal": np.tile([0.0, 1.0, 0.0], (h, w, 1)),
            "albedo": np.full((h, w, 3), 0.5)}
    base.update(kw)
    return clipgi.GBuffer(**base)


def _nan_at(shape, index):
    a = np.zeros(shape)
    a[index] = NAN
    return a


SMALL_GI = {"voxel_resolution": (8, 8, 8), "probe_resolution": (8, 8, 8), "voxel_cascades": 1, "probe_cascades": 1}


@pytest.fixture(scope="module")
def gi():
    g = clipgi.GI(_scene(), "low", seed=0, **SMALL_GI)
    yield g
    g.close()


# (id, call, exception, word the message must contain)
CASES = [
    # -- Scene.add_mesh / Mesh ------------------------------------------------------------------------------
    ("mesh vertices (N, 2)", lambda: clipgi.Scene().add_mesh([[0, 0]] * 3, TRI_F), SceneError, "vertices"),
    ("mesh vertices NaN", lambda: clipgi.Scene().add_mesh([[0, 0, 0], [NAN, 0, 0], [0, 0, 1]], TRI_F), SceneError,
     "vertices"),
    ("mesh vertices Inf", lambda: clipgi.Scene().add_mesh([[0, 0, 0], [INF, 0, 0], [0, 0, 1]], TRI_F), SceneError,
     "vertices"),
    ("mesh vertices strings", lambda: clipgi.Scene().add_mesh([["a", "b", "c"]] * 3, TRI_F), SceneError, "vertices"),
    ("mesh faces (M, 2)", lambda: clipgi.Scene().add_mesh(TRI_V, [[0, 1]]), SceneError, "faces"),
    ("mesh face index too big", lambda: clipgi.Scene().add_mesh(TRI_V, [[0, 1, 3]]), SceneError, "faces"),
    ("mesh face index negative", lambda: clipgi.Scene().add_mesh(TRI_V, [[0, -1, 2]]), SceneError, "faces"),
    ("mesh faces fractional", lambda: clipgi.Scene().add_mesh(TRI_V, [[0, 1, 1.5]]), SceneError, "faces"),
    ("mesh faces strings", lambda: clipgi.Scene().add_mesh(TRI_V, [["a", "b", "c"]]), SceneError, "faces"),
    ("mesh normals shape", lambda: clipgi.Scene().add_mesh(TRI_V, TRI_F, normals=[[0, 1, 0]]), SceneError, "normals"),
    ("mesh normals NaN", lambda: clipgi.Scene().add_mesh(TRI_V, TRI_F, normals=_nan_at((3, 3), (0, 0))), SceneError,
     "normals"),
    ("mesh uvs shape", lambda: clipgi.Scene().add_mesh(TRI_V, TRI_F, uvs=np.zeros((3, 3))), SceneError, "uvs"),
    ("mesh transform 3x3", lambda: clipgi.Scene().add_mesh(TRI_V, TRI_F, transform=np.eye(3)), SceneError,
     "transform"),
    ("mesh transform NaN", lambda: clipgi.Scene().add_mesh(TRI_V, TRI_F, transform=_nan_at((4, 4), (0, 3))),
     SceneError, "transform"),
    ("mesh transform projective", lambda: clipgi.Scene().add_mesh(TRI_V, TRI_F, transform=np.ones((4, 4))),
     SceneError, "transform"),
    ("mesh albedo 2 numbers", lambda: clipgi.Scene().add_mesh(TRI_V, TRI_F, albedo=(1, 2)), SceneError, "albedo"),
    ("mesh albedo > 1", lambda: clipgi.Scene().add_mesh(TRI_V, TRI_F, albedo=1.5), SceneError, "albedo"),
    ("mesh albedo NaN", lambda: clipgi.Scene().add_mesh(TRI_V, TRI_F, albedo=NAN), SceneError, "albedo"),
    ("mesh emission < 0", lambda: clipgi.Scene().add_mesh(TRI_V, TRI_F, emission=-1), SceneError, "emission"),
    ("mesh emission Inf", lambda: clipgi.Scene().add_mesh(TRI_V, TRI_F, emission=INF), SceneError, "emission"),
    ("mesh roughness > 1", lambda: clipgi.Scene().add_mesh(TRI_V, TRI_F, roughness=2), SceneError, "roughness"),
    ("mesh metalness NaN", lambda: clipgi.Scene().add_mesh(TRI_V, TRI_F, metalness=NAN), SceneError, "metalness"),
    ("mesh opacity < 0", lambda: clipgi.Scene().add_mesh(TRI_V, TRI_F, opacity=-0.1), SceneError, "opacity"),
    ("mesh alpha_cutoff > 1", lambda: clipgi.Scene().add_mesh(TRI_V, TRI_F, alpha_cutoff=3), SceneError,
     "alpha_cutoff"),
    ("mesh unknown material arg", lambda: clipgi.Scene().add_mesh(TRI_V, TRI_F, shininess=3), SceneError, "shininess"),
    ("mesh material not a Material", lambda: clipgi.Scene().add_mesh(TRI_V, TRI_F, material="red"), InputTypeError,
     "material"),
    ("mesh texture not a Texture", lambda: clipgi.Scene().add_mesh(TRI_V, TRI_F, texture=np.zeros((2, 2, 3))),
     InputTypeError, "texture"),
    # -- Scene: instances, ids, types -------------------------------------------------------------------------
    ("instance of an unknown mesh", lambda: _scene().add_instance(999, np.eye(4)), UnknownObjectError, "mesh_id"),
    ("instance mesh_id not an int", lambda: _scene().add_instance("a", np.eye(4)), SceneError, "mesh_id"),
    ("instance transform 3x3", lambda: (s := _scene()).add_instance(_mesh_id(s), np.eye(3)), SceneError, "transform"),
    ("remove an unknown id", lambda: _scene().remove(999), UnknownObjectError, "object_id"),
    ("mark_moved an unknown id", lambda: _scene().mark_moved(999), UnknownObjectError, "object_id"),
    ("add an unknown object", lambda: clipgi.Scene().add(object()), InputTypeError, "cannot add"),
    ("scene.sun a string", lambda: setattr(clipgi.Scene(), "sun", "noon"), InputTypeError, "scene.sun"),
    ("scene.sky a number", lambda: setattr(clipgi.Scene(), "sky", 3.0), InputTypeError, "scene.sky"),
    ("set_sunsky a string", lambda: clipgi.Scene().set_sunsky("noon"), InputTypeError, "SunSky"),
    # -- heightmaps -----------------------------------------------------------------------------------------
    ("heightmap heights 1-D", lambda: clipgi.Scene().add_heightmap(np.zeros(4)), SceneError, "heights"),
    ("heightmap heights 1 row", lambda: clipgi.Scene().add_heightmap(np.zeros((1, 4))), SceneError, "heights"),
    ("heightmap heights NaN", lambda: clipgi.Scene().add_heightmap(_nan_at((3, 3), (1, 1))), SceneError, "heights"),
    ("heightmap cell_size 0", lambda: clipgi.Scene().add_heightmap(np.zeros((3, 3)), cell_size=0), SceneError,
     "cell_size"),
    ("heightmap cell_size Inf", lambda: clipgi.Scene().add_heightmap(np.zeros((3, 3)), cell_size=INF), SceneError,
     "cell_size"),
    ("heightmap origin 3 numbers", lambda: clipgi.Scene().add_heightmap(np.zeros((3, 3)), origin=(0, 0, 0)),
     SceneError, "origin"),
    ("heightmap albedo > 1", lambda: clipgi.Scene().add_heightmap(np.zeros((3, 3)), albedo=2), SceneError, "albedo"),
    ("heightmap color_map not a Texture", lambda: clipgi.Scene().add_heightmap(np.zeros((3, 3)), color_map="x"),
     SceneError, "color_map"),
    # -- point / spot lights ----------------------------------------------------------------------------------
    ("point light position NaN", lambda: clipgi.Scene().add_point_light((0, NAN, 0)), ValueError, "position"),
    ("point light position 2 numbers", lambda: clipgi.Scene().add_point_light((0, 1)), ValueError, "position"),
    ("point light intensity < 0", lambda: clipgi.Scene().add_point_light((0, 1, 0), -1), ValueError, "intensity"),
    ("point light radius < 0", lambda: clipgi.Scene().add_point_light((0, 1, 0), radius=-1), ValueError, "radius"),
    ("point light range 0", lambda: clipgi.Scene().add_point_light((0, 1, 0), range=0), ValueError, "range"),
    ("point light range NaN", lambda: PointLight((0, 1, 0), range=NAN), ValueError, "range"),
    ("spot light direction zero", lambda: clipgi.Scene().add_spot_light((0, 1, 0), (0, 0, 0)), ValueError,
     "direction"),
    ("spot light inner > outer", lambda: SpotLight((0, 1, 0), inner_angle_deg=50, outer_angle_deg=40), ValueError,
     "inner_angle_deg"),
    ("spot light outer > 180", lambda: SpotLight((0, 1, 0), outer_angle_deg=200), ValueError, "outer_angle_deg"),
    ("spot light inner NaN", lambda: SpotLight((0, 1, 0), inner_angle_deg=NAN), ValueError, "inner_angle_deg"),
    ("spot light radius NaN", lambda: SpotLight((0, 1, 0), radius=NAN), ValueError, "radius"),
    ("spot light range < 0", lambda: SpotLight((0, 1, 0), range=-2), ValueError, "range"),
    # -- window / indoor volumes --------------------------------------------------------------------------------
    ("volume lo >= hi", lambda: clipgi.Scene().add_window_volume((0, 0, 0), (0, 1, 1)), SceneError, "lo"),
    ("volume lo NaN", lambda: clipgi.Scene().add_window_volume((NAN, 0, 0), (1, 1, 1)), SceneError, "lo"),
    ("volume lo strings", lambda: clipgi.Scene().add_window_volume(("a", 0, 0), (1, 1, 1)), SceneError, "lo"),
    ("volume nothing given", lambda: clipgi.Scene().add_indoor_volume(), SceneError, "exactly one"),
    ("volume center without half_extents", lambda: clipgi.Scene().add_indoor_volume(center=(0, 0, 0)), SceneError,
     "half_extents"),
    ("volume half_extents < 0", lambda: clipgi.Scene().add_window_volume(center=(0, 0, 0), half_extents=(1, -1, 1)),
     SceneError, "half_extents"),
    ("volume rotation not a rotation", lambda: clipgi.Scene().add_window_volume(
        center=(0, 0, 0), half_extents=(1, 1, 1), rotation=np.ones((3, 3))), SceneError, "rotation"),
    ("volume points coplanar", lambda: clipgi.Scene().add_window_volume(points=[[0, 0, 0], [1, 0, 0], [0, 0, 1],
                                                                                [1, 0, 1]]), SceneError, "points"),
    ("volume points NaN", lambda: clipgi.Scene().add_window_volume(points=_nan_at((5, 3), (2, 1))), SceneError,
     "points"),
    # -- Sun and skies --------------------------------------------------------------------------------------
    ("Sun direction zero", lambda: clipgi.Sun((0, 0, 0)), ValueError, "direction"),
    ("Sun direction NaN", lambda: clipgi.Sun((0, NAN, 1)), ValueError, "direction"),
    ("Sun irradiance < 0", lambda: clipgi.Sun((0, 1, 0), -1), ValueError, "irradiance"),
    ("Sun irradiance Inf", lambda: clipgi.Sun((0, 1, 0), INF), ValueError, "irradiance"),
    ("Sun angular_radius_deg < 0", lambda: clipgi.Sun((0, 1, 0), angular_radius_deg=-1), ValueError,
     "angular_radius_deg"),
    ("Sun.from_angles elevation NaN", lambda: clipgi.Sun.from_angles(NAN, 0), ValueError, "elevation_deg"),
    ("Sun.from_angles elevation 100", lambda: clipgi.Sun.from_angles(100, 0), ValueError, "elevation_deg"),
    ("Sun.from_angles azimuth Inf", lambda: clipgi.Sun.from_angles(30, INF), ValueError, "azimuth_deg"),
    ("Sun.from_angles azimuth a string", lambda: clipgi.Sun.from_angles(30, "north"), ValueError, "azimuth_deg"),
    ("UniformSky radiance NaN", lambda: clipgi.UniformSky(NAN), ValueError, "radiance"),
    ("UniformSky radiance 2 numbers", lambda: clipgi.UniformSky((1, 2)), ValueError, "radiance"),
    ("UniformSky radiance < 0", lambda: clipgi.UniformSky(-1), ValueError, "radiance"),
    ("EnvironmentSky texture an array", lambda: EnvironmentSky(np.ones((4, 8, 3))), InputTypeError, "texture"),
    ("EnvironmentSky world_from_env 4x4", lambda: EnvironmentSky(Texture(np.ones((4, 8, 3))), world_from_env=np.eye(4)),
     ValueError, "world_from_env"),
    ("EnvironmentSky scale < 0", lambda: EnvironmentSky(Texture(np.ones((4, 8, 3))), scale=-1), ValueError, "scale"),
    ("Texture pixels 2 channels", lambda: Texture(np.ones((4, 4, 2))), ValueError, "pixels"),
    ("Texture pixels NaN", lambda: Texture(_nan_at((4, 4, 3), (0, 0, 0))), ValueError, "pixels"),
    ("Texture pixels strings", lambda: Texture([["a"]]), ValueError, "pixels"),
    ("HosekWilkieSky sun_direction zero", lambda: HosekWilkieSky((0, 0, 0)), ValueError, "sun_direction"),
    ("HosekWilkieSky turbidity 11", lambda: HosekWilkieSky((0, 1, 0), turbidity=11), ValueError, "turbidity"),
    ("HosekWilkieSky ground_albedo 2", lambda: HosekWilkieSky((0, 1, 0), ground_albedo=2), ValueError,
     "ground_albedo"),
    ("HosekWilkieSky map_supersample 0", lambda: HosekWilkieSky((0, 1, 0), map_supersample=0), ValueError,
     "map_supersample"),
    ("SunSky latitude 91", lambda: clipgi.SunSky(91, 0, dt.datetime(2024, 6, 21, 12, tzinfo=UTC)), ValueError,
     "latitude"),
    ("SunSky longitude NaN", lambda: clipgi.SunSky(0, NAN, dt.datetime(2024, 6, 21, 12, tzinfo=UTC)), ValueError,
     "longitude"),
    ("SunSky when naive", lambda: clipgi.SunSky(0, 0, dt.datetime(2024, 6, 21, 12)), ValueError, "when"),
    ("SunSky when a string", lambda: clipgi.SunSky(0, 0, "noon"), ValueError, "when"),
    ("SunSky turbidity 0", lambda: clipgi.SunSky(0, 0, dt.datetime(2024, 6, 21, 12, tzinfo=UTC), turbidity=0),
     ValueError, "turbidity"),
    ("SunSky ground_albedo -1", lambda: clipgi.SunSky(0, 0, dt.datetime(2024, 6, 21, 12, tzinfo=UTC),
                                                      ground_albedo=-1), ValueError, "ground_albedo"),
    ("Material base_color > 1", lambda: Material(base_color=1.5), ValueError, "base_color"),
    ("Material base_color_texture an array", lambda: Material(base_color_texture=np.ones((2, 2, 3))), InputTypeError,
     "base_color_texture"),
    # -- Camera ---------------------------------------------------------------------------------------------
    ("Camera position NaN", lambda: clipgi.Camera((0, NAN, 0), (0, 0, 1)), ValueError, "position"),
    ("Camera target 2 numbers", lambda: clipgi.Camera((0, 0, 0), (0, 1)), ValueError, "target"),
    ("Camera target == position", lambda: clipgi.Camera((1, 1, 1), (1, 1, 1)), ValueError, "target"),
    ("Camera up zero", lambda: clipgi.Camera((0, 0, 0), (0, 0, 1), up=(0, 0, 0)), ValueError, "up"),
    ("Camera up parallel", lambda: clipgi.Camera((0, 0, 0), (0, 1, 0)), ValueError, "up"),
    ("Camera fov_deg 0", lambda: _cam(fov_deg=0), ValueError, "fov_deg"),
    ("Camera fov_deg 180", lambda: _cam(fov_deg=180), ValueError, "fov_deg"),
    ("Camera fov_deg NaN", lambda: _cam(fov_deg=NAN), ValueError, "fov_deg"),
    ("Camera width 0", lambda: _cam(width=0), ValueError, "width"),
    ("Camera width fractional", lambda: _cam(width=10.5), ValueError, "width"),
    ("Camera height absurd", lambda: _cam(height=10**6), ValueError, "height"),
    ("Camera near 0", lambda: _cam(near=0), ValueError, "near"),
    ("Camera far Inf", lambda: _cam(far=INF), ValueError, "far"),
    ("Camera far < near", lambda: _cam(near=2, far=1), ValueError, "near < far"),
    # -- GBuffer --------------------------------------------------------------------------------------------
    ("GBuffer position (H, W)", lambda: clipgi.GBuffer(np.zeros((4, 5)), np.zeros((4, 5)), np.zeros((4, 5))),
     ValueError, "position"),
    ("GBuffer position empty", lambda: _gbuffer(position=np.zeros((0, 5, 3))), ValueError, "position"),
    ("GBuffer normal shape", lambda: _gbuffer(normal=np.zeros((4, 4, 3))), ValueError, "normal"),
    ("GBuffer albedo < 0", lambda: _gbuffer(albedo=np.full((4, 5, 3), -0.5)), ValueError, "albedo"),
    ("GBuffer position NaN on a surface", lambda: _gbuffer(position=_nan_at((4, 5, 3), (1, 2, 0)),
                                                           object_id=np.zeros((4, 5))), ValueError, "position"),
    ("GBuffer emission Inf", lambda: _gbuffer(emission=np.full((4, 5, 3), INF)), ValueError, "emission"),
    ("GBuffer depth NaN on a surface", lambda: _gbuffer(depth=_nan_at((4, 5), (0, 0))), ValueError, "depth"),
    ("GBuffer object_id shape", lambda: _gbuffer(object_id=np.zeros((5, 4))), ValueError, "object_id"),
    ("GBuffer sun_visibility > 1", lambda: _gbuffer(sun_visibility=np.full((4, 5), 2.0)), ValueError,
     "sun_visibility"),
    ("GBuffer camera a string", lambda: _gbuffer(camera="front"), InputTypeError, "camera"),
    ("GBuffer albedo strings", lambda: _gbuffer(albedo=[["x"]]), ValueError, "albedo"),
    # -- GI constructor and config overrides -----------------------------------------------------------------
    ("GI scene a string", lambda: clipgi.GI("village"), InputTypeError, "scene"),
    ("GI quality unknown", lambda: clipgi.GI(_scene(), "ultra"), ValueError, "quality"),
    ("GI quality not a string", lambda: clipgi.GI(_scene(), 3), ValueError, "quality"),
    ("GI seed < 0", lambda: clipgi.GI(_scene(), "low", seed=-1), ValueError, "seed"),
    ("GI seed fractional", lambda: clipgi.GI(_scene(), "low", seed=0.5), ValueError, "seed"),
    ("GI renderer a number", lambda: clipgi.GI(_scene(), "low", renderer=3), InputTypeError, "renderer"),
    ("GI unknown setting", lambda: clipgi.GI(_scene(), "low", voxel_size=1), ValueError, "voxel_size"),
    ("GI rays_initial < 1", lambda: clipgi.GI(_scene(), "low", rays_initial=0), ValueError, "rays_initial"),
    ("GI queue_free < 0", lambda: clipgi.GI(_scene(), "low", queue_free=-1), ValueError, "queue_free"),
    ("GI feedback_pixels fractional", lambda: clipgi.GI(_scene(), "low", feedback_pixels=1.5), ValueError,
     "feedback_pixels"),
    ("GI voxel_cell_size 0", lambda: clipgi.GI(_scene(), "low", voxel_cell_size=0), ValueError, "voxel_cell_size"),
    ("GI voxel_cell_size Inf", lambda: clipgi.GI(_scene(), "low", voxel_cell_size=INF), ValueError,
     "voxel_cell_size"),
    ("GI max_distance NaN", lambda: clipgi.GI(_scene(), "low", max_distance=NAN), ValueError, "max_distance"),
    ("GI probe_blend_min > 1", lambda: clipgi.GI(_scene(), "low", probe_blend_min=2), ValueError, "probe_blend_min"),
    ("GI feedback a string", lambda: clipgi.GI(_scene(), "low", feedback="yes"), ValueError, "feedback"),
    ("GI voxel_resolution odd", lambda: clipgi.GI(_scene(), "low", voxel_resolution=(8, 7, 8)), ValueError,
     "voxel_resolution"),
    ("GI voxel_resolution absurd", lambda: clipgi.GI(_scene(), "low", voxel_resolution=(8, 8, 10**6)), ValueError,
     "voxel_resolution"),
    ("GI probe_resolution 2 numbers", lambda: clipgi.GI(_scene(), "low", probe_resolution=(8, 8)), ValueError,
     "probe_resolution"),
    ("GI voxel_cascades 0", lambda: clipgi.GI(_scene(), "low", voxel_cascades=0), ValueError, "voxel_cascades"),
    ("GI gbuffer_size 0", lambda: clipgi.GI(_scene(), "low", gbuffer_size=(0, 10)), ValueError, "gbuffer_size"),
    ("GI teleport_distance < 0", lambda: clipgi.GI(_scene(), "low", teleport_distance=-1), ValueError,
     "teleport_distance"),
    ("GI trace unknown", lambda: clipgi.GI(_scene(), "low", trace="cones"), ValueError, "trace"),
    ("GI frame_pipeline unknown", lambda: clipgi.GI(_scene(), "low", frame_pipeline="cuda"), ValueError,
     "frame_pipeline"),
    ("GI probe_nudge_max < min", lambda: clipgi.GI(_scene(), "low", probe_nudge_max_voxels=0.1), ValueError,
     "probe_nudge_max_voxels"),
    # -- clipgi.load ------------------------------------------------------------------------------------------
    ("load path None", lambda: clipgi.load(None), InputTypeError, "path"),
    ("load path a number", lambda: clipgi.load(3), InputTypeError, "path"),
    ("load path empty", lambda: clipgi.load(""), SceneError, "path"),
    ("load a missing file", lambda: clipgi.load("/nonexistent/x.glb"), SceneError, "x.glb"),
    ("load a folder", lambda: clipgi.load(Path(__file__).parent), SceneError, "not a file"),
]

GI_CASES = [  # need a GI instance (the module fixture)
    ("gi.update camera a string", lambda g: g.update("front"), InputTypeError, "camera"),
    ("gi.update gbuffer an array", lambda g: g.update(_cam(), np.zeros((4, 4, 3))), InputTypeError, "gbuffer"),
    ("gi.render camera None", lambda g: g.render(None), InputTypeError, "camera"),
    ("gi.render pipeline unknown", lambda g: g.render(_cam(), pipeline="cuda"), ValueError, "pipeline"),
    ("gi.irradiance points (N, 2)", lambda g: g.irradiance(np.zeros((3, 2)), np.zeros((3, 2))), ValueError, "points"),
    ("gi.irradiance points NaN", lambda g: g.irradiance(_nan_at((3, 3), (1, 1)), np.tile([0, 1, 0], (3, 1))),
     ValueError, "points"),
    ("gi.irradiance normals zero", lambda g: g.irradiance(np.zeros((3, 3)), np.zeros((3, 3))), ValueError, "normals"),
    ("gi.irradiance normals shape", lambda g: g.irradiance(np.zeros((3, 3)), np.zeros((2, 3))), ValueError,
     "normals"),
    ("gi.irradiance normals Inf", lambda g: g.irradiance(np.zeros((1, 3)), [[0, INF, 0]]), ValueError, "normals"),
    ("gi.irradiance points strings", lambda g: g.irradiance([["a", "b", "c"]], [[0, 1, 0]]), ValueError, "points"),
]


def _check(call, exc, word):
    with pytest.raises(exc) as info:
        call()
    e = info.value
    assert isinstance(e, ValueError), f"{type(e).__name__} is not a ValueError: {e}"
    assert word in str(e), f"the message does not name {word!r}: {e}"
    assert "\n" not in str(e)


@pytest.mark.parametrize("what,call,exc,word", CASES, ids=[c[0] for c in CASES])
def test_bad_input_raises_a_clear_error(what, call, exc, word):
    _check(call, exc, word)


@pytest.mark.parametrize("what,call,exc,word", GI_CASES, ids=[c[0] for c in GI_CASES])
def test_bad_input_to_a_gi(gi, what, call, exc, word):
    _check(lambda: call(gi), exc, word)


def test_good_edge_values_are_accepted(gi):
    """The checks keep what is valid: 1-pixel cameras, background pixels at infinity, unlimited ranges,
    integral floats for ints, numpy scalars, a 0-point irradiance query, a fully dark sun."""
    assert _cam(width=1, height=1).aspect == 1.0
    assert clipgi.Camera((0, 0, 0), (0, 0, -1), fov_deg=np.float32(90), width=np.int64(4), height=4.0).height == 4
    pos = np.zeros((4, 5, 3))
    pos[0, 0] = INF  # background: object_id -1 there
    gb = _gbuffer(position=pos, depth=np.where(np.isfinite(pos[..., 0]), 1.0, INF))
    assert gb.object_id[0, 0] == -1 and gb.mask.sum() == 19
    assert PointLight((0, 1, 0), range=None).range is None
    assert clipgi.Sun((0, 1, 0), 0.0).irradiance == (0.0, 0.0, 0.0)
    assert clipgi.preset("low", feedback_pixels=2048.0, probe_ray_hop_cells=INF).feedback_pixels == 2048
    assert gi.irradiance(np.zeros((0, 3)), np.zeros((0, 3))).shape == (0, 3)
    s = _scene()
    with pytest.raises(KeyError):  # an unknown id is still a KeyError, as a mapping's missing key
        s.remove(12345)
    assert isinstance(ConvexVolume, type)


# -- the command line -----------------------------------------------------------------------------------------
CLI_CASES = [
    (["render", "--builtin", "village", "--size", "0x5", "-o", "{tmp}/a.png"], "--size"),
    (["render", "--builtin", "village", "--size", "big", "-o", "{tmp}/a.png"], "--size"),
    (["render", "--builtin", "village", "--camera", "1,2,3", "-o", "{tmp}/a.png"], "--camera"),
    (["render", "--builtin", "village", "--camera", "1,2,3,nan,0,0", "-o", "{tmp}/a.png"], "--camera"),
    (["render", "--builtin", "village", "--camera", "1,2,3,1,2,3", "-o", "{tmp}/a.png"], "--camera"),
    (["render", "--builtin", "village", "--sun-elevation", "nan", "-o", "{tmp}/a.png"], "--sun-elevation"),
    (["render", "--builtin", "village", "--sun-elevation", "95", "-o", "{tmp}/a.png"], "--sun-elevation"),
    (["render", "--builtin", "village", "--sun-azimuth", "inf", "-o", "{tmp}/a.png"], "--sun-azimuth"),
    (["render", "--builtin", "village", "--place", "100,0", "--when", "2024-06-21T12:00Z", "-o", "{tmp}/a.png"],
     "latitude"),
    (["render", "--builtin", "village", "--place", "1,2,3", "--when", "2024-06-21T12:00Z", "-o", "{tmp}/a.png"],
     "--place"),
    (["render", "--builtin", "village", "--place", "10,20", "--when", "noon", "-o", "{tmp}/a.png"], "--when"),
    (["render", "--builtin", "village", "--place", "10,20", "--when", "2024-06-21T12:00", "-o", "{tmp}/a.png"],
     "UTC offset"),
    (["render", "--builtin", "village", "--place", "10,20", "-o", "{tmp}/a.png"], "--when"),
    (["render", "--builtin", "village", "--turbidity", "nan", "-o", "{tmp}/a.png"], "--turbidity"),
    (["render", "--builtin", "village", "--place", "10,20", "--when", "2024-06-21T12:00Z", "--turbidity", "11", "-o",
      "{tmp}/a.png"], "turbidity"),
    (["render", "--builtin", "village", "--ground-albedo", "inf", "-o", "{tmp}/a.png"], "--ground-albedo"),
    (["render", "--builtin", "village", "--place", "10,20", "--when", "2024-06-21T12:00Z", "--ground-albedo", "-1",
      "-o", "{tmp}/a.png"], "ground_albedo"),
    (["render", "--builtin", "village", "--frames", "0", "-o", "{tmp}/a.png"], "--frames"),
    (["render", "--builtin", "village", "--frames", "x", "-o", "{tmp}/a.png"], "--frames"),
    (["render", "--builtin", "village", "--quality", "ultra", "-o", "{tmp}/a.png"], "--quality"),
    (["render", "--builtin", "village", "--exposure", "nan", "-o", "{tmp}/a.png"], "--exposure"),
    (["render", "--builtin", "village", "--debug", "nope", "-o", "{tmp}/a.png"], "--debug"),
    (["render", "--builtin", "village", "-o", "{tmp}/a.gif"], "--output"),
    (["render", "--builtin", "village", "-o", "{tmp}/no/such/folder/a.png"], "--output"),
    (["render", "--builtin", "village", "-o", "{tmp}"], "--output"),
    (["render", "--builtin", "village"], "--output"),
    (["render", "--builtin", "castle", "-o", "{tmp}/a.png"], "castle"),
    (["render", "{tmp}/missing.glb", "-o", "{tmp}/a.png"], "missing.glb"),
    (["render", "{tmp}/empty.gltf", "-o", "{tmp}/a.png"], "asset"),
    (["render", "{tmp}/empty.gltf", "--builtin", "village", "-o", "{tmp}/a.png"], "either a scene file"),
    (["render", "--builtin", "village", "--bogus", "-o", "{tmp}/a.png"], "--bogus"),
    (["info"], "either a scene file"),
    (["info", ""], "empty"),
    (["info", "{tmp}/scene.xyz"], "unsupported extension"),
    (["demo", "--frames", "-3", "-o", "{tmp}/d.png"], "--frames"),
    (["demo", "--size", "10", "-o", "{tmp}/d.png"], "--size"),
    (["demo", "--quality", "best", "-o", "{tmp}/d.png"], "--quality"),
    (["demo", "--exposure", "x", "-o", "{tmp}/d.png"], "--exposure"),
    (["demo", "-o", "{tmp}/d.jpg"], "--output"),
    (["view", "--builtin", "village", "--hour", "25"], "--hour"),
    (["view", "--builtin", "village", "--render-scale", "0"], "--render-scale"),
    (["view", "--builtin", "village", "--frames", "-1"], "--frames"),
    (["view", "--builtin", "village", "--quality", "x"], "--quality"),
    (["view", "--builtin", "village", "--pipeline", "cuda"], "--pipeline"),
    (["view", "--builtin", "village", "--size", "0x0"], "--size"),
    (["bench", "--size", "abc"], "--size"),
    (["bench", "--quality", "ultra"], "--quality"),
    (["bench", "--frames", "0"], "--frames"),
    (["bench", "--threads", "0"], "--threads"),
    (["bench", "--render-every", "0"], "--render-every"),
    (["bench", "--scene", "castle"], "--scene"),
    (["bench", "--only", "nothing"], "--only"),
    (["bench", "--from-json", "{tmp}/missing.json"], "--from-json"),
    (["bench", "--from-json", "{tmp}/bad.json"], "Expecting"),
    (["bench", "--json", "{tmp}/no/such/folder/r.json"], "--json"),
    (["compare", "--builtin", "cornell_box", "--frames", "0"], "--frames"),
    (["compare", "--builtin", "cornell_box", "--width", "-5"], "--width"),
    (["compare", "--builtin", "cornell_box", "--methods", "best"], "--methods"),
    (["compare", "--builtin", "cornell_box", "--all"], "exactly one"),
    (["compare", "--builtin", "cornell_box", "--spp", "x"], "--spp"),
    (["compare", "--readme", "{tmp}/README.md", "--builtin", "cornell_box"], "--readme"),
    (["nosuch"], "invalid choice"),
    ([], "required"),
]


@pytest.fixture
def cli_files(tmp_path):
    (tmp_path / "empty.gltf").write_text("{}")
    (tmp_path / "scene.xyz").write_text("hello")
    (tmp_path / "bad.json").write_text("{not json")
    return tmp_path


@pytest.mark.parametrize("argv,word", CLI_CASES, ids=[" ".join(a[:4]) for a, _ in CLI_CASES])
def test_cli_bad_input_is_one_line_and_exit_2(argv, word, cli_files, capsys):
    argv = [a.replace("{tmp}", str(cli_files)) for a in argv]
    assert main(argv) == 2
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert len(lines) == 1, f"stderr is not one line: {out.err!r}"
    assert "Traceback" not in out.err and word in lines[0], lines[0]


def test_cli_subprocess_one_line_exit_2(tmp_path):
    """As a user runs it: a separate process, the real exit code and stderr (no traceback)."""
    (tmp_path / "empty.gltf").write_text("{}")
    r = subprocess.run([sys.executable, "-m", "clipgi.cli", "render", str(tmp_path / "empty.gltf"), "-o",
                        str(tmp_path / "a.png")], capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "asset" in lines[0] and "Traceback" not in r.stderr, r.stderr


def test_zero_scale_emitter_with_normals_is_valid():
    """Found by tools/fuzz.py (random scenes): a mesh scaled to 0 on an axis (a way to hide it) that emits and has
    vertex normals made the area-light gather invert a singular matrix (LinAlgError inside gi.update)."""
    from clipgi.scene.area_lights import area_lights

    s = clipgi.Scene()
    m = np.diag([1.0, 1.0, 0.0, 1.0])  # z scaled to 0: the triangle is a segment
    s.add_mesh(TRI_V, TRI_F, emission=5.0, normals=np.tile([0.0, 1.0, 0.0], (3, 1)), transform=m)
    s.add_mesh(TRI_V, TRI_F, emission=5.0, normals=np.tile([0.0, 1.0, 0.0], (3, 1)),
               transform=np.diag([1.0, -1.0, 1.0, 1.0]))  # a mirror: the emitting side follows the normals
    lights = area_lights(s, 64)
    assert lights.count == 1 and np.allclose(lights.normal[0], [0, -1, 0])


def test_cli_camera_straight_down_is_valid():
    """--camera looking straight down (or up) gets another up vector instead of Camera's 'up parallel' error."""
    import argparse

    from clipgi.cli import _camera_for

    args = argparse.Namespace(size=(16, 16), camera=((0.0, 5.0, 0.0), (0.0, 0.0, 0.0)))
    cam = _camera_for(_scene(), args)
    np.testing.assert_allclose(cam.forward, [0, -1, 0], atol=1e-12)
