"""Scene loaders: real third-party scenes, small synthetic files, and bad input.

Expected numbers are derived independently of the loaders (parsing 'f' lines / PLY headers here,
pbrt's own projection written out below, analytic light conversions)."""

from __future__ import annotations

import base64
import io
import json
import math
import re
import struct
import warnings

import numpy as np
import pytest
from conftest import shared_scene

import clipgi
from clipgi import SceneError
from clipgi.scene.loaders import SUPPORTED_EXTENSIONS, LoaderWarning
from clipgi.scene.loaders.common import read_pfm
from clipgi.scene.loaders.envmap import equal_area_sphere_to_square, equal_area_square_to_sphere
from clipgi.scene.loaders.pbrt import pbrt_fov_to_vertical
from clipgi.scene.texture import srgb_to_linear


def load_quiet(path, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LoaderWarning)
        return clipgi.load(path, **kw)


def world_faces_normals(scene, mesh_id):
    m = scene.meshes[mesh_id]
    t = m.transform
    v = m.vertices.astype(np.float64) @ t[:3, :3].T + t[:3, 3]
    n = np.cross(v[m.faces[:, 1]] - v[m.faces[:, 0]], v[m.faces[:, 2]] - v[m.faces[:, 0]])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


# ================================================================================================
# pbrt's camera model, written out independently: camera_from_world M (the CTM at Camera), raster
# x to the right, y down; screen window [-a, a] x [-1, 1] for a = xres / yres >= 1 (shorter axis = 1).
def pbrt_raster(points, camera_from_world, fov_deg, xres, yres):
    c = np.c_[points, np.ones(len(points))] @ camera_from_world.T
    t = math.tan(math.radians(fov_deg) / 2)
    sx, sy = c[:, 0] / (c[:, 2] * t), c[:, 1] / (c[:, 2] * t)
    if xres >= yres:
        a = xres / yres
        return np.c_[(sx + a) / (2 * a) * xres, (1 - sy) / 2 * yres], c[:, 2]
    a = yres / xres
    return np.c_[(sx + 1) / 2 * xres, (a - sy) / (2 * a) * yres], c[:, 2]


def our_raster(points, cam):
    clip = np.c_[points, np.ones(len(points))] @ cam.clip_from_world.T
    ndc = clip[:, :3] / clip[:, 3:4]
    return np.c_[(ndc[:, 0] + 1) / 2 * cam.width, (1 - ndc[:, 1]) / 2 * cam.height], clip[:, 3]


def pbrt_camera_matrix(text):
    """The CTM at the Camera directive of a file that uses one 'Transform' (the shipped scenes)."""
    pre = text.split("WorldBegin")[0]
    nums = re.search(r"Transform\s*\[([^\]]*)\]", pre).group(1).split()
    return np.asarray([float(x) for x in nums]).reshape(4, 4).T


# ================================================================================================
# Real scenes
def test_godot_living_room_glb():
    s = clipgi.load(shared_scene("godot-living-room/living_room.glb"))
    assert s.triangle_count == 5088
    lo, hi = s.bounds
    # SOURCE.txt: 'wall' bbox x -5..5, y -1.5..4, z -2.5..12
    np.testing.assert_allclose(lo, [-5, -1.5, -2.5], atol=1e-3)
    np.testing.assert_allclose(hi, [5, 4, 12], atol=1e-3)
    names = {m.name for m in s.materials}
    assert {"wall", "ceiling", "window_frame", "exterior_wall", "grass", "top", "pole"} <= names
    assert all(m.double_sided and m.metalness == 0 for m in s.materials)
    assert s.name == "living_room" and s.source.endswith("living_room.glb")


def test_sauerbraten_zdm2_glb():
    s = clipgi.load(shared_scene("sauerbraten-zdm2/zdm2.glb"))
    assert s.triangle_count == 58772
    lo, hi = s.bounds
    assert np.all(np.isfinite(lo)) and np.all(hi - lo > 10)
    # no materials in the file: our grey dielectric default (not the spec's metallic=1 black)
    (m,) = s.materials
    assert m.extra.get("gltf_default_material") and m.metalness == 0 and m.diffuse_albedo.min() > 0.5


def _obj_facts(text):
    """Independent count: triangles = sum(n - 2) over 'f' lines; bounds of all 'v' lines."""
    tris, verts = 0, []
    for line in text.splitlines():
        tok = line.split()
        if tok and tok[0] == "f":
            tris += len(tok) - 3
        elif tok and tok[0] == "v":
            verts.append([float(x) for x in tok[1:4]])
    v = np.asarray(verts)
    return tris, v.min(0), v.max(0)


def test_cornell_box_mcguire_obj():
    p = shared_scene("cornell-box/mcguire/CornellBox-Original.obj")
    tris, lo, hi = _obj_facts(p.read_text())
    s = clipgi.load(p)
    print("cornell obj triangles", s.triangle_count, "expected", tris)
    assert s.triangle_count == tris == 36
    blo, bhi = s.bounds
    np.testing.assert_allclose(blo, lo, atol=1e-6)
    np.testing.assert_allclose(bhi, hi, atol=1e-6)
    by_name = {m.name: m for m in s.materials}
    assert by_name["light"].emission == (17.0, 12.0, 4.0)
    assert by_name["leftWall"].base_color == pytest.approx((0.63, 0.065, 0.05))
    assert sum(m.is_emissive for m in s.materials) == 1
    # each wall quad stays in its own place (trimesh 5.2 collapses these relative indices)
    wall = next(m for m in s.meshes.values() if m.name == "leftWall")
    assert wall.vertices[:, 0].max() < -0.98


def _ply_face_count(path):
    """Faces in a binary PLY, checking every face is a triangle (uint8 count + 3 int32)."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode()
    nv = int(re.search(r"element vertex (\d+)", header).group(1))
    nf = int(re.search(r"element face (\d+)", header).group(1))
    vprops = len(re.findall(r"property float \w+", header.split("element face")[0]))
    assert "property list uint8 int vertex_indices" in header
    face = np.frombuffer(data, np.uint8, count=nf * 13, offset=end + nv * vprops * 4).reshape(nf, 13)
    assert np.all(face[:, 0] == 3)
    return nf


def _pbrt_expected_triangles(pbrt_path):
    text = pbrt_path.read_text()
    tris = 0
    for fn in re.findall(r'"string filename"\s*\[\s*"(models/[^"]+\.ply)"', text):
        tris += _ply_face_count(pbrt_path.parent / fn)
    for idx in re.findall(r'"integer indices"\s*\[([^\]]*)\]', text):
        tris += len(idx.split()) // 3
    return tris


def _check_pbrt_camera_matches(scene, pbrt_path, xres, yres):
    text = pbrt_path.read_text()
    M = pbrt_camera_matrix(text)
    fov = float(re.search(r'"float fov"\s*\[\s*([-\d.eE+]+)', text).group(1))
    cam = scene.camera
    assert (cam.width, cam.height) == (xres, yres)
    assert cam.fov_deg == pytest.approx(pbrt_fov_to_vertical(fov, xres, yres))
    # project scene vertices both ways; the world is not mirrored for these files (det M < 0)
    rng = np.random.default_rng(1)
    pts = []
    for d in list(scene.draw_items())[:40]:
        v = d.mesh.vertices[rng.integers(0, len(d.mesh.vertices), 20)].astype(np.float64)
        pts.append(v @ d.world_from_object[:3, :3].T + d.world_from_object[:3, 3])
    pts = np.concatenate(pts)
    ours, w = our_raster(pts, cam)
    theirs, z = pbrt_raster(pts, M, fov, xres, yres)  # our world == pbrt world here
    front = (z > 0.1) & (w > 0.1)
    assert front.sum() > 100
    err = np.abs(ours[front] - theirs[front]).max()
    print(pbrt_path.parent.name, "max raster disagreement vs pbrt projection (px):", err)
    assert err < 0.1  # sub-pixel: the file's rounded, slightly non-orthonormal matrix is the rest


def test_veach_ajar_pbrt():
    p = shared_scene("veach-ajar/scene-v4.pbrt")
    with pytest.warns(LoaderWarning, match="landscape-with-a-lake.tga"):
        s = clipgi.load(p)
    expected = _pbrt_expected_triangles(p)
    print("veach-ajar triangles", s.triangle_count, "expected", expected)
    assert s.triangle_count == expected
    lo, hi = s.bounds
    assert np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))
    assert np.all(hi - lo > 2) and np.all(hi - lo < 100)  # a room, metres
    assert s.camera is not None
    _check_pbrt_camera_matches(s, p, 1280, 720)
    emissive = [i for i, m in s.meshes.items() if m.material.is_emissive]
    assert len(emissive) == 1
    light = s.meshes[emissive[0]]
    assert light.material.emission == (1000.0, 1000.0, 1000.0)
    # front faces point where pbrt emits: along the shading normal N = (0, 0, -1)
    np.testing.assert_allclose(world_faces_normals(s, emissive[0]), [[0, 0, -1]] * 2, atol=1e-5)
    types = {m.name: m.extra.get("pbrt_type") for m in s.materials}
    assert types["Material"] == "dielectric" and types["Floor"] == "conductor"
    glass = next(m for m in s.materials if m.name == "Material")
    assert glass.opacity == pytest.approx(0.04)  # ((1.5 - 1) / (1.5 + 1))^2
    floor = next(m for m in s.materials if m.name == "Floor")
    assert floor.metalness == 1 and floor.roughness == pytest.approx(math.sqrt(0.1))
    door = next(m for m in s.materials if m.name == "Door")
    assert door.base_color_texture is not None  # cherry wood, present
    table = next(m for m in s.materials if m.name == "Table")
    assert table.base_color_texture is None and table.base_color == (0.5, 0.5, 0.5)


def test_breakfast_room_pbrt():
    p = shared_scene("breakfast-room/scene-v4.pbrt")
    with pytest.warns(LoaderWarning, match="picture3.tga"):
        s = clipgi.load(p)
    expected = _pbrt_expected_triangles(p)
    print("breakfast-room triangles", s.triangle_count, "expected", expected)
    assert s.triangle_count == expected
    lo, hi = s.bounds
    assert np.all(np.isfinite(lo)) and np.all(hi - lo > 2) and np.all(hi - lo < 100)
    _check_pbrt_camera_matches(s, p, 960, 540)
    assert s.sun is not None
    d = np.array([0.88698, 0.288862, 0.360313])
    np.testing.assert_allclose(s.sun.direction, d / np.linalg.norm(d), atol=1e-6)
    assert s.sun.irradiance == (10.0, 10.0, 10.0)
    assert isinstance(s.sky, clipgi.EnvironmentSky)
    # equal-area source: its plain pixel mean is the solid-angle mean; resampling must keep it
    src = read_pfm(p.parent / "textures/Skydome.pfm")
    mean_src = src.reshape(-1, 3).mean(0)
    print("sky mean radiance: source", mean_src, "resampled", s.sky.mean_radiance)
    np.testing.assert_allclose(s.sky.mean_radiance, mean_src, rtol=5e-3)
    # the dome is a sky above a black lower hemisphere (tilted 7 degrees by the file's Rotate)
    assert s.sky.radiance_in(np.array([[0.0, 1.0, 0.0]])).min() > 0.3
    assert s.sky.radiance_in(np.array([[0.0, -1.0, 0.0]])).max() < 1e-3


def test_bitterli_cornell_pbrt_is_a_box():
    p = shared_scene("cornell-box/bitterli/scene-v4.pbrt")
    s = load_quiet(p)
    lo, hi = s.bounds
    np.testing.assert_allclose(lo, [-1, 0, -1], atol=1e-3)
    np.testing.assert_allclose(hi, [1, 2, 1], atol=1e-3)
    assert any(m.is_emissive for m in s.materials)
    # camera at z = 6.8 looking down -z with +x to the right (no mirroring: left wall is red at -x)
    np.testing.assert_allclose(s.camera.position, [0, 1, 6.8], atol=1e-6)
    np.testing.assert_allclose(s.camera.right, [1, 0, 0], atol=1e-6)
    red = next(m for m in s.meshes.values() if m.material.base_color[0] > 0.5 > m.material.base_color[1])
    assert red.vertices[:, 0].max() < 0  # red wall on the image left, as in TungstenRender.png


# ================================================================================================
# glTF written by hand (JSON + binary), as .gltf with a data-URI buffer and as .glb
def _png_bytes(rgb8):
    from PIL import Image

    b = io.BytesIO()
    Image.fromarray(np.asarray(rgb8, np.uint8)).save(b, format="PNG")
    return b.getvalue()


def _gltf_doc():
    """A textured quad used by two nodes, three punctual lights and a camera."""
    pos = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)  # glTF: v = 0 at the image top
    idx = np.array([0, 1, 2, 0, 2, 3], np.uint16)
    blob = pos.tobytes() + uv.tobytes() + idx.tobytes() + b"\0\0"
    # 2x2 image: top row red, green; bottom row blue, white (sRGB 8-bit)
    img = _png_bytes([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]])
    s = math.sqrt(0.5)
    doc = {
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_lights_punctual", "KHR_materials_emissive_strength"],
        "scene": 0,
        "scenes": [{"nodes": [0, 1, 2, 3, 4, 5, 6]}],
        "nodes": [
            {"mesh": 0, "name": "a"},
            {"mesh": 0, "name": "b", "translation": [5, 0, 0], "scale": [2, 2, 2]},
            # rotate -90 deg about X: local -Z -> world -Y, so the light shines down (sun overhead)
            {"name": "sun", "rotation": [-s, 0, 0, s], "extensions": {"KHR_lights_punctual": {"light": 0}}},
            {"name": "bulb", "translation": [1, 2, 3], "extensions": {"KHR_lights_punctual": {"light": 1}}},
            {
                "name": "spot",
                "translation": [0, 4, 0],
                "rotation": [-s, 0, 0, s],
                "extensions": {"KHR_lights_punctual": {"light": 2}},
            },
            {"name": "cam", "translation": [0, 1, 10], "camera": 0},
            {"mesh": 1, "name": "masked"},
        ],
        "meshes": [
            {
                "name": "quad",
                "primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "material": 0}],
            },
            {"name": "quad2", "primitives": [{"attributes": {"POSITION": 0}, "indices": 2, "material": 1}]},
        ],
        "materials": [
            {
                "name": "tex",
                "pbrMetallicRoughness": {
                    "baseColorFactor": [0.5, 1, 1, 1],
                    "baseColorTexture": {"index": 0},
                    "metallicFactor": 0.25,
                    "roughnessFactor": 0.75,
                },
                "emissiveFactor": [1, 0.5, 0],
                "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 4}},
                "doubleSided": True,
            },
            {
                "name": "cut",
                "alphaMode": "MASK",
                "alphaCutoff": 0.3,
                "pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 0.5]},
            },
        ],
        "textures": [{"source": 0}],
        "images": [
            {"uri": "data:image/png;base64," + base64.b64encode(img).decode(), "mimeType": "image/png"}
        ],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": 4,
                "type": "VEC3",
                "min": [0, 0, 0],
                "max": [1, 1, 0],
            },
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"},
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 48},
            {"buffer": 0, "byteOffset": 48, "byteLength": 32},
            {"buffer": 0, "byteOffset": 80, "byteLength": 12},
        ],
        "buffers": [{"byteLength": len(blob)}],
        "extensions": {
            "KHR_lights_punctual": {
                "lights": [
                    {"type": "directional", "color": [1, 0.9, 0.8], "intensity": 3.0},
                    {"type": "point", "color": [1, 1, 1], "intensity": 5.0, "range": 10},
                    {
                        "type": "spot",
                        "color": [0, 1, 0],
                        "intensity": 2.0,
                        "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.5},
                    },
                ]
            }
        },
        "cameras": [
            {
                "type": "perspective",
                "perspective": {"yfov": 0.8, "aspectRatio": 1.5, "znear": 0.1, "zfar": 100},
            }
        ],
    }
    return doc, blob


def _write_glb(path, doc, blob):
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    blob = blob + b"\0" * (-len(blob) % 4)
    total = 12 + 8 + len(js) + 8 + len(blob)
    path.write_bytes(
        struct.pack("<III", 0x46546C67, 2, total)
        + struct.pack("<II", len(js), 0x4E4F534A)
        + js
        + struct.pack("<II", len(blob), 0x004E4942)
        + blob
    )


def _write_gltf(path, doc, blob):
    doc = json.loads(json.dumps(doc))
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
    path.write_text(json.dumps(doc))


@pytest.mark.parametrize("kind", ["glb", "gltf"])
def test_gltf_roundtrip_texture_lights_camera(tmp_path, kind):
    doc, blob = _gltf_doc()
    p = tmp_path / f"scene.{kind}"
    (_write_glb if kind == "glb" else _write_gltf)(p, doc, blob)
    s = clipgi.load(p)
    # quad used by two nodes -> one mesh + one instance; plus the masked quad
    assert len(s.meshes) == 2 and len(s.instances) == 1 and s.triangle_count == 6
    inst = next(iter(s.instances.values()))
    np.testing.assert_allclose(inst.transform, [[2, 0, 0, 5], [0, 2, 0, 0], [0, 0, 2, 0], [0, 0, 0, 1]])
    quad = next(m for m in s.meshes.values() if m.name == "quad")
    mat = quad.material
    assert mat.base_color == (0.5, 1.0, 1.0) and mat.metalness == 0.25 and mat.roughness == 0.75
    assert mat.emission == pytest.approx((4.0, 2.0, 0.0)) and mat.double_sided
    # uv convention: vertex 0 has glTF uv (0, 1) = bottom-left of the image = blue texel
    np.testing.assert_allclose(quad.uvs[0], [0, 0])
    tex = mat.base_color_texture
    assert tex is not None
    np.testing.assert_allclose(tex.sample(quad.uvs[[0]] + 0.01)[0, :3], [0, 0, 1], atol=1e-6)  # blue
    np.testing.assert_allclose(tex.sample(quad.uvs[[3]] + [0.01, -0.01])[0, :3], [1, 0, 0], atol=1e-6)  # red
    cut = next(m for m in s.meshes.values() if m.name == "quad2").material
    assert cut.alpha_cutoff == pytest.approx(0.3) and cut.opacity == 1.0 and not cut.double_sided
    assert cut.metalness == 1.0  # explicit material without metallicFactor: the spec's default
    # lights: candela -> W/sr and lux -> W/m^2 1:1
    np.testing.assert_allclose(s.sun.direction, [0, 1, 0], atol=1e-6)
    np.testing.assert_allclose(s.sun.irradiance, [3.0, 2.7, 2.4])
    (pl,) = s.point_lights.values()
    assert pl.position == (1, 2, 3) and pl.intensity == (5, 5, 5) and pl.range == 10
    (sl,) = s.spot_lights.values()
    np.testing.assert_allclose(sl.direction, [0, -1, 0], atol=1e-6)
    assert sl.intensity == (0, 2, 0)
    assert sl.inner_angle_deg == pytest.approx(math.degrees(0.2))
    assert sl.outer_angle_deg == pytest.approx(math.degrees(0.5))
    cam = s.camera
    assert cam.fov_deg == pytest.approx(math.degrees(0.8)) and cam.width / cam.height == pytest.approx(
        1.5, 1e-2
    )
    np.testing.assert_allclose(cam.position, [0, 1, 10])
    np.testing.assert_allclose(cam.forward, [0, 0, -1], atol=1e-9)


def test_gltf_from_trimesh_export(tmp_path):
    """A GLB written by another writer (trimesh): counts and the texture/uv orientation survive."""
    import trimesh
    from PIL import Image

    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (8, 8, 3), dtype=np.uint8)
    box = trimesh.creation.box()
    uv = rng.uniform(0.05, 0.95, (len(box.vertices), 2))
    box.visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.fromarray(img))
    p = tmp_path / "box.glb"
    box.export(p)
    s = clipgi.load(p)
    assert s.triangle_count == len(box.faces) == 12
    (m,) = s.meshes.values()
    # trimesh uvs have v = 0 at the image bottom, as ours: the texel we sample must be that texel
    got = m.material.base_color_texture.sample(m.uvs)[:, :3]
    # match each loaded vertex to the original by position (trimesh may reorder)
    for v, c in zip(m.vertices, got):
        k = np.argmin(
            np.linalg.norm(box.vertices - v, axis=1)
            + np.linalg.norm(uv - m.uvs[np.argmin(np.linalg.norm(m.vertices - v, axis=1))], axis=1)
        )
        x = int(uv[k, 0] * 8) % 8
        y = int((1 - uv[k, 1]) * 8) % 8
        np.testing.assert_allclose(c, srgb_to_linear(img[y, x] / 255.0), atol=1e-5)


def test_glb_truncated(tmp_path):
    doc, blob = _gltf_doc()
    p = tmp_path / "t.glb"
    _write_glb(p, doc, blob)
    data = p.read_bytes()
    for cut in (5, 40, len(data) - 7):
        q = tmp_path / f"cut{cut}.glb"
        q.write_bytes(data[:cut])
        with pytest.raises(SceneError, match=rf"cut{cut}\.glb.*truncated"):
            clipgi.load(q)


def test_gltf_accessor_outside_buffer(tmp_path):
    doc, blob = _gltf_doc()
    doc["accessors"][0]["count"] = 400
    p = tmp_path / "bad.gltf"
    _write_gltf(p, doc, blob)
    with pytest.raises(SceneError, match=r"bad\.gltf.*accessor 0"):
        clipgi.load(p)


def _volume_doc(extra_nodes=()):
    """One unit cube [-0.5, 0.5]^3 (8 vertices, 12 triangles) placed by nodes named and tagged as volumes or not."""
    pos = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)], np.float32)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    idx = np.array([[q[0], q[1], q[2], q[0], q[2], q[3]] for q in quads], np.uint16).reshape(-1)
    blob = pos.tobytes() + idx.tobytes()
    s = math.sqrt(0.5)  # 90 deg about Y
    nodes = [
        {"mesh": 0, "name": "room", "scale": [4, 3, 4]},
        {"mesh": 0, "name": "Window.001", "translation": [0, 1.25, 2], "scale": [0.3, 0.3, 0.45]},
        {"mesh": 0, "name": "hall", "translation": [0, 1.5, 0], "scale": [4, 3, 4], "extras": {"clipgi": "indoor"}},
        {"mesh": 0, "name": "frame", "translation": [3, 1, 0], "rotation": [0, s, 0, s], "scale": [1, 0.5, 0.2],
         "extras": {"clipgi": "window"}},
        {"mesh": 0, "name": "windowsill", "translation": [0, 1.0, 2]},
        *extra_nodes,
    ]
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": list(range(len(nodes)))}],
        "nodes": nodes,
        "meshes": [{"name": "cube", "primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]},
                   {"name": "quad", "primitives": [{"attributes": {"POSITION": 0}, "indices": 2}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 8, "type": "VEC3",
             "min": [-0.5] * 3, "max": [0.5] * 3},
            {"bufferView": 1, "componentType": 5123, "count": 36, "type": "SCALAR"},
            {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"},  # one face: flat
        ],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 96},
                        {"buffer": 0, "byteOffset": 96, "byteLength": 72}],
        "buffers": [{"byteLength": len(blob)}],
    }
    return doc, blob


@pytest.mark.parametrize("kind", ["glb", "gltf"])
def test_gltf_window_and_indoor_volume_nodes(tmp_path, kind):
    doc, blob = _volume_doc()
    p = tmp_path / f"vol.{kind}"
    (_write_glb if kind == "glb" else _write_gltf)(p, doc, blob)
    s = clipgi.load(p)
    # drawn: the room and the windowsill (an instance of the same cube); the volumes are not
    assert len(s.meshes) == 1 and len(s.instances) == 1 and s.triangle_count == 24
    assert next(iter(s.meshes.values())).name == "cube"
    assert len(s.window_volumes) == 2 and len(s.indoor_volumes) == 1
    by_name = {v.name: v for v in (*s.window_volumes.values(), *s.indoor_volumes.values())}
    win, hall, frame = by_name["Window.001"], by_name["hall"], by_name["frame"]
    np.testing.assert_allclose(win.lo, [-0.15, 1.1, 1.775], atol=1e-6)
    np.testing.assert_allclose(win.hi, [0.15, 1.4, 2.225], atol=1e-6)
    assert len(win.planes) == 6 and hall.kind == "indoor"
    np.testing.assert_allclose(hall.lo, [-2, 0, -2], atol=1e-6)
    # the rotated node: its hull is the turned box (x extent 0.2, z extent 1), not an axis-aligned 1 x 0.2
    np.testing.assert_allclose(frame.lo, [2.9, 0.75, -0.5], atol=1e-6)
    np.testing.assert_allclose(frame.hi, [3.1, 1.25, 0.5], atol=1e-6)
    assert frame.contains([[3.0, 1.0, 0.45]])[0] and not frame.contains([[3.45, 1.0, 0.0]])[0]
    # the window volume keeps the GI's voxels empty there: its box went into the change log as geometry
    boxes = [c.bounds for c in s.changes_since(0) if c.object_id in s.window_volumes]
    assert len(boxes) == 2


@pytest.mark.parametrize("name,extras,want", [
    ("window", None, "window"), ("WINDOW_2", None, "window"), ("Indoor.hall", None, "indoor"),
    ("indoor", None, "indoor"), ("window7", None, "window"),
    ("windowsill", None, None), ("windows", None, None), ("a window", None, None), ("room", None, None),
    ("room", {"clipgi": "Window"}, "window"), ("room", {"clipgi": "indoor"}, "indoor"),
    ("window", {"clipgi": "other"}, "window"), ("room", {"clipgi": 3}, None), ("room", ["clipgi"], None),
])
def test_gltf_volume_node_names(name, extras, want):
    from clipgi.scene.loaders.gltf import volume_kind

    node = {"name": name} if extras is None else {"name": name, "extras": extras}
    assert volume_kind(node) == want


def test_gltf_flat_window_volume_is_an_error(tmp_path):
    doc, blob = _volume_doc([{"mesh": 1, "name": "window_flat"}])
    p = tmp_path / "flat.gltf"
    _write_gltf(p, doc, blob)
    with pytest.raises(SceneError, match=r"flat\.gltf.*'window_flat' \(window volume\).*coplanar"):
        clipgi.load(p)


# ================================================================================================
# OBJ + MTL
def test_obj_with_mtl_texture_and_negative_indices(tmp_path):
    from PIL import Image

    Image.fromarray(np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]], np.uint8)).save(
        tmp_path / "checker.png"
    )
    (tmp_path / "m.mtl").write_text(
        "newmtl red\nKd 0.8 0.1 0.1\nKe 2 1 0.5\nd 0.5\nNs 98\n\n"
        "newmtl textured\nKd 1 1 1\nmap_Kd -s 1 1 1 checker.png\nTr 0.25\n"
        "newmtl hot\nKd 2 2 2\n"
    )
    (tmp_path / "scene.obj").write_text(
        "mtllib m.mtl\n"
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 2\n"
        "usemtl red\nf 1 2 3 4\n"  # quad -> 2 triangles
        "v 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\nv 0.5 1.5 1\n"
        "usemtl textured\nf -5/1/1 -4/2/1 -3/3/1 -1/3/1 -2/4/1\n"  # pentagon, relative -> 3 triangles
        "usemtl hot\nf 1 2 3\n"
    )
    s = clipgi.load(tmp_path / "scene.obj")
    assert s.triangle_count == 2 + 3 + 1
    by = {m.name: m for m in s.meshes.values()}
    red = by["red"].material
    assert red.base_color == pytest.approx((0.8, 0.1, 0.1)) and red.emission == (2.0, 1.0, 0.5)
    assert red.opacity == 0.5 and red.roughness == pytest.approx((2 / 100) ** 0.25)
    t = by["textured"]
    assert t.material.opacity == 0.75 and t.material.base_color_texture is not None
    np.testing.assert_allclose(t.vertices[:, 2], 1.0)  # relative indices resolved to the z=1 vertices
    np.testing.assert_allclose(np.linalg.norm(t.normals, axis=1), 1.0)  # vn normalized
    # OBJ vt (0, 0) is the image bottom-left: blue
    k = int(np.argmin(np.linalg.norm(t.uvs - [0, 0], axis=1)))
    np.testing.assert_allclose(t.material.base_color_texture.sample(t.uvs[[k]] + 0.01)[0, :3], [0, 0, 1])
    assert by["hot"].material.base_color == (1.0, 1.0, 1.0)  # Kd clamped to 1


def test_obj_out_of_range_index(tmp_path):
    p = tmp_path / "bad.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 7\n")
    with pytest.raises(SceneError, match=r"bad\.obj.*line 5.*vertex 7.*3 vertices"):
        clipgi.load(p)
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -4 -2 -1\n")
    with pytest.raises(SceneError, match=r"bad\.obj.*vertex -4"):
        clipgi.load(p)


def test_obj_nan_vertex(tmp_path):
    p = tmp_path / "nan.obj"
    p.write_text("v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(SceneError, match=r"nan\.obj.*vertex 1 is not finite"):
        clipgi.load(p)


def test_obj_missing_texture_warns_and_falls_back(tmp_path):
    (tmp_path / "m.mtl").write_text("newmtl a\nKd 0.2 0.3 0.4\nmap_Kd nothere.png\n")
    (tmp_path / "x.obj").write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n")
    with pytest.warns(LoaderWarning, match="nothere.png"):
        s = clipgi.load(tmp_path / "x.obj")
    (m,) = s.materials
    assert m.base_color_texture is None and m.base_color == pytest.approx((0.2, 0.3, 0.4))


# ================================================================================================
# PLY
def test_ascii_ply_with_vertex_colors(tmp_path):
    p = tmp_path / "c.ply"
    p.write_text(
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\n"
        "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0 255 0 0\n1 0 0 255 0 0\n1 1 0 0 0 255\n0 1 0 0 0 255\n3 0 1 2\n3 0 2 3\n"
    )
    s = clipgi.load(p)
    assert s.triangle_count == 2 and len(s.meshes) == 1
    (m,) = s.materials
    np.testing.assert_allclose(m.base_color, [0.5, 0.0, 0.5], atol=1e-6)  # mean of linear colours
    np.testing.assert_allclose(s.bounds[1], [1, 1, 0])


def test_binary_ply_roundtrip(tmp_path):
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=2)
    p = tmp_path / "ico.ply"
    ico.export(p, encoding="binary")
    s = clipgi.load(p)
    (m,) = s.meshes.values()
    assert m.triangle_count == len(ico.faces) == 320
    np.testing.assert_allclose(np.sort(m.vertices, 0), np.sort(ico.vertices, 0), atol=1e-6)


def test_ply_out_of_range_face(tmp_path):
    p = tmp_path / "bad.ply"
    p.write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
        "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n"
    )
    with pytest.raises(SceneError, match=r"bad\.ply"):
        clipgi.load(p)


# ================================================================================================
# pbrt
TINY_PBRT = """# a tiny pbrt-v4 scene
LookAt 0 1 5   0 1 0   0 1 0
Camera "perspective" "float fov" [ 40 ]
Film "rgb" "integer xresolution" [ 300 ] "integer yresolution" [ 600 ] "string filename" "x.exr"
WorldBegin
LightSource "distant" "point3 from" [ 1 2 3 ] "point3 to" [ 0 0 0 ] "rgb L" [ 2 3 4 ] "float scale" 0.5
LightSource "infinite" "rgb L" [ 0.1 0.2 0.3 ]
LightSource "point" "point3 from" [ 0 3 0 ] "rgb I" [ 1 1 1 ] "float power" 100
MakeNamedMaterial "red" "string type" "diffuse" "rgb reflectance" [ 0.7 0.1 0.1 ]
NamedMaterial "red"
Shape "trianglemesh" "point3 P" [ -1 0 -1  1 0 -1  1 0 1  -1 0 1 ]
    "integer indices" [ 0 1 2  0 2 3 ]
ObjectBegin "tri"
  Shape "trianglemesh" "point3 P" [ 0 0 0  1 0 0  0 1 0 ] "integer indices" [ 0 1 2 ]
ObjectEnd
AttributeBegin
  Translate 2 0 0
  ObjectInstance "tri"
AttributeEnd
AttributeBegin
  Translate -2 0 0
  ObjectInstance "tri"
AttributeEnd
AttributeBegin
  AreaLightSource "diffuse" "rgb L" [ 4 4 4 ]
  Material "diffuse" "rgb reflectance" [ 0 0 0 ]
  Shape "trianglemesh" "point3 P" [ 0 2 0  1 2 0  0 2 1 ] "integer indices" [ 0 1 2 ]
     "normal N" [ 0 -1 0  0 -1 0  0 -1 0 ]
AttributeEnd
"""


def test_tiny_pbrt(tmp_path):
    p = tmp_path / "tiny.pbrt"
    p.write_text(TINY_PBRT)
    s = clipgi.load(p)
    assert s.triangle_count == 2 + 1 + 1 + 1 and len(s.instances) == 1
    cam = s.camera
    assert (cam.width, cam.height) == (300, 600)
    # portrait: pbrt's 40 degrees span the (shorter) x axis
    assert cam.fov_deg == pytest.approx(math.degrees(2 * math.atan(math.tan(math.radians(20)) * 2)))
    # LookAt camera is not mirrored -> world mirrored by z -> -z; our camera must still see pbrt's image
    pts = np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [0.3, 1.7, 0.2], [2, 0, 0]], float)
    M = np.linalg.inv(np.array([[-1, 0, 0, 0], [0, 1, 0, 1], [0, 0, -1, 5], [0, 0, 0, 1]], float))  # LookAt
    pbrt_px, _ = pbrt_raster(pts, M, 40, 300, 600)
    ours_px, _ = our_raster(pts * [1, 1, -1], cam)  # the same points in our (mirrored) world
    np.testing.assert_allclose(ours_px, pbrt_px, atol=1e-6)
    d = np.array([1, 2, -3.0])  # from - to, mirrored
    np.testing.assert_allclose(s.sun.direction, d / np.linalg.norm(d))
    assert s.sun.irradiance == (1.0, 1.5, 2.0)
    assert s.sky.radiance == pytest.approx((0.1, 0.2, 0.3))
    (pl,) = s.point_lights.values()
    assert pl.intensity[0] == pytest.approx(100 / (4 * math.pi))  # white of luminance 1 x P / 4 pi
    red = next(m for m in s.meshes.values() if m.triangle_count == 2)
    assert red.material.base_color == pytest.approx((0.7, 0.1, 0.1))
    lamp = next(i for i, m in s.meshes.items() if m.material.is_emissive)
    assert s.meshes[lamp].material.emission == (4.0, 4.0, 4.0)
    np.testing.assert_allclose(world_faces_normals(s, lamp), [[0, -1, 0]], atol=1e-9)  # faces N
    tri = next(i for i, m in s.meshes.items() if m.triangle_count == 1 and not m.material.is_emissive)
    xs = sorted([s.meshes[tri].transform[0, 3]] + [i.transform[0, 3] for i in s.instances.values()])
    assert xs == [-2, 2]


def test_pbrt_missing_plymesh(tmp_path):
    p = tmp_path / "m.pbrt"
    p.write_text('WorldBegin\nShape "plymesh" "string filename" "models/none.ply"\n')
    with pytest.raises(SceneError, match=r"m\.pbrt.*none\.ply.*not found"):
        clipgi.load(p)


def test_pbrt_unknown_directive_warns(tmp_path):
    p = tmp_path / "u.pbrt"
    p.write_text(
        'Frobnicate "x" [ 1 2 ] "float y" 3\nWorldBegin\n'
        'Shape "trianglemesh" "point3 P" [ 0 0 0 1 0 0 0 1 0 ] "integer indices" [ 0 1 2 ]\n'
    )
    with pytest.warns(LoaderWarning, match=r"u\.pbrt.*Frobnicate"):
        s = clipgi.load(p)
    assert s.triangle_count == 1


@pytest.mark.parametrize(
    "text, what",
    [
        ('WorldBegin\nShape "trianglemesh" "point3 P" [ 0 0 0 \n', "never closed"),
        ('WorldBegin\nShape "trianglemesh "point3 P" [ 0 0 0 ]\n', "unterminated string"),
        (
            'WorldBegin\nShape "trianglemesh" "point3 P" [ 0 0 0 1 0 0 0 1 0 ] "integer indices" [ 0 1 5 ]\n',
            "out of range",
        ),
        ("Translate 1 2\nWorldBegin\n", "Translate needs 3 numbers"),
        ("WorldBegin\n@\n", "unexpected character"),
    ],
)
def test_pbrt_unparseable(tmp_path, text, what):
    p = tmp_path / "bad.pbrt"
    p.write_text(text)
    with pytest.raises(SceneError, match=rf"bad\.pbrt.*{what}"):
        clipgi.load(p)


def test_pfm_reader_orientation_and_endianness(tmp_path):
    img = np.arange(2 * 3 * 3, dtype=np.float32).reshape(2, 3, 3)  # row 0 = top
    for scale, dt in ((-1.0, "<f4"), (1.0, ">f4")):
        p = tmp_path / "x.pfm"
        p.write_bytes(b"PF\n3 2\n%g\n" % scale + img[::-1].astype(dt).tobytes())  # file rows bottom-up
        np.testing.assert_array_equal(read_pfm(p), img)
    p.write_bytes(b"PF\n3 2\n-1\n" + b"\0" * 10)
    with pytest.raises(SceneError, match="truncated"):
        read_pfm(p)


def test_equal_area_mapping_roundtrip_and_uniformity():
    rng = np.random.default_rng(0)
    u, v = rng.uniform(0, 1, 20000), rng.uniform(0, 1, 20000)
    d = equal_area_square_to_sphere(u, v)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1, atol=1e-12)
    u2, v2 = equal_area_sphere_to_square(d)
    np.testing.assert_allclose(np.c_[u2, v2], np.c_[u, v], atol=1e-9)
    # equal area: uniform square samples are uniform on the sphere -> z ~ U(-1, 1) (KS bound)
    z = np.sort(d[:, 2])
    ks = np.abs((z + 1) / 2 - (np.arange(len(z)) + 0.5) / len(z)).max()
    assert ks < 1.63 / math.sqrt(len(z))  # 99 % Kolmogorov-Smirnov critical value
    np.testing.assert_allclose(equal_area_square_to_sphere(np.array([0.5]), np.array([0.5]))[0], [0, 0, 1])


# ================================================================================================
# generic bad input
def test_missing_file(tmp_path):
    with pytest.raises(SceneError, match=r"nope\.glb.*does not exist"):
        clipgi.load(tmp_path / "nope.glb")


def test_unsupported_extension(tmp_path):
    p = tmp_path / "a.fbx"
    p.write_text("x")
    with pytest.raises(SceneError, match=r"a\.fbx.*unsupported.*\.gltf.*\.glb.*\.obj.*\.ply.*\.pbrt"):
        clipgi.load(p)
    assert SUPPORTED_EXTENSIONS == (".gltf", ".glb", ".obj", ".ply", ".pbrt")


def test_unknown_option_is_a_type_error(tmp_path):
    p = tmp_path / "a.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert clipgi.load(p, name="custom").name == "custom"
    with pytest.raises(TypeError):
        clipgi.load(p, frobnicate=True)


def test_gltf_strided_sparse_strip(tmp_path):
    """byteStride-interleaved positions, a sparse override of one vertex, a triangle strip."""
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], np.float32)
    inter = np.zeros((4, 6), np.float32)
    inter[:, :3] = pos
    inter[:, 3:] = 7.0  # another attribute interleaved after each position
    sp_idx = np.array([3], np.uint16).tobytes() + b"\0\0"
    sp_val = np.array([[2, 2, 0]], np.float32).tobytes()
    blob = inter.tobytes() + sp_idx + sp_val
    doc = {
        "asset": {"version": "2.0"},
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "mode": 5}]}],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": 4,
                "type": "VEC3",
                "sparse": {
                    "count": 1,
                    "indices": {"bufferView": 1, "componentType": 5123},
                    "values": {"bufferView": 2},
                },
            }
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 96, "byteStride": 24},
            {"buffer": 0, "byteOffset": 96, "byteLength": 4},
            {"buffer": 0, "byteOffset": 100, "byteLength": 12},
        ],
        "buffers": [{"byteLength": len(blob)}],
    }
    p = tmp_path / "s.glb"
    _write_glb(p, doc, blob)
    s = clipgi.load(p)
    (m,) = s.meshes.values()
    np.testing.assert_allclose(m.vertices, [[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 2, 0]])
    assert m.faces.tolist() == [[0, 1, 2], [2, 1, 3]]  # odd strip triangle re-wound
    assert np.all(world_faces_normals(s, next(iter(s.meshes)))[:, 2] > 0)  # both face +z


def test_pbrt_sphere_and_disk_tessellation(tmp_path):
    p = tmp_path / "sph.pbrt"
    p.write_text(
        'WorldBegin\nAttributeBegin\nTranslate 0 3 0\nAreaLightSource "diffuse" "rgb L" [ 1 1 1 ]\n'
        'Shape "sphere" "float radius" 2\nAttributeEnd\nShape "disk" "float radius" 1\n'
    )
    s = clipgi.load(p)
    sph = next(i for i, m in s.meshes.items() if m.material.is_emissive)
    m = s.meshes[sph]
    np.testing.assert_allclose(np.linalg.norm(m.vertices, axis=1), 2.0, rtol=1e-6)
    # no camera: pbrt's default one is not mirrored, so the world is (z -> -z); check in world space
    assert np.linalg.det(m.transform[:3, :3]) < 0
    v = m.vertices.astype(np.float64) @ m.transform[:3, :3].T + m.transform[:3, 3]
    cr = np.cross(v[m.faces[:, 1]] - v[m.faces[:, 0]], v[m.faces[:, 2]] - v[m.faces[:, 0]])
    area = 0.5 * np.linalg.norm(cr, axis=1).sum()
    assert area == pytest.approx(16 * math.pi, rel=0.02)  # inscribed polyhedron: slightly less
    centre = v[m.faces].mean(1) - [0, 3, 0]
    assert np.all(np.einsum("ij,ij->i", cr, centre) > 0)  # front faces point outward (along N)
    disk = next(mm for mm in s.meshes.values() if not mm.material.is_emissive)
    assert disk.triangle_count == 32
