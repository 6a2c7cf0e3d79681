"""Built-in scenes (clipgi.scenes): geometry, closure, materials, cameras, and the shape helpers."""

from __future__ import annotations

import importlib.util
import math
import sys

import numpy as np
import pytest
import trimesh
from conftest import REPO, shared_scene

import clipgi
from clipgi.scenes import BUILTINS, builtin, cornell_box, shapes, thin_wall_room, village

CORNELL = sys.modules["clipgi.scenes.cornell_box"]
VILLAGE = sys.modules["clipgi.scenes.village"]


# -- helpers ----------------------------------------------------------------------------------------
def world_triangles(scene, with_heightmaps=True):
    """(T, 3, 3) world triangles of every placed mesh (and heightmap), and the object id of each."""
    tris, owner = [], []
    for d in scene.draw_items():
        m = d.world_from_object
        v = d.mesh.vertices.astype(np.float64) @ m[:3, :3].T + m[:3, 3]
        tris.append(v[d.mesh.faces])
        owner.append(np.full(len(d.mesh.faces), d.object_id))
    if with_heightmaps:
        for hid, hm in scene.heightmaps.items():
            v, f, _ = hm.to_mesh_arrays()
            tris.append(v.astype(np.float64)[f])
            owner.append(np.full(len(f), hid))
    return np.concatenate(tris), np.concatenate(owner)


def cast(triangles, origins, directions):
    """First hit of each ray: (distance (inf = miss), triangle index (-1 = miss))."""
    import embreex.rtcore_scene as rtcs
    from embreex.mesh_construction import TriangleMesh

    sc = rtcs.EmbreeScene()
    TriangleMesh(sc, triangles.astype(np.float32))
    res = sc.run(
        np.ascontiguousarray(origins, np.float32), np.ascontiguousarray(directions, np.float32), output=1
    )
    prim = np.where(res["geomID"] >= 0, res["primID"], -1)
    return np.where(prim >= 0, res["tfar"], np.inf), prim


def sphere_directions(n):
    """n unit directions on a Fibonacci sphere (deterministic, well spread)."""
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = np.pi * (1 + 5**0.5) * k
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(phi), z, r * np.sin(phi)], 1)


def watertight(vertices, faces):
    m = trimesh.Trimesh(vertices, faces, process=True)
    return m.is_watertight and m.is_winding_consistent and m.volume > 0, m


def all_meshes(scene):
    return list(scene.meshes.values())


@pytest.fixture(scope="module")
def scenes():
    return {
        "cornell_box": cornell_box(),
        "village": village(),
        "thin_wall_room": thin_wall_room(),
        "thin_wall_room_window": thin_wall_room(window=True),
    }


# -- registry ---------------------------------------------------------------------------------------
def test_registry_names_and_unknown_name():
    assert set(BUILTINS) == {"cornell_box", "village", "village_night", "thin_wall_room"}
    assert builtin("thin_wall_room", wall_thickness=0.2).metadata["wall_thickness"] == 0.2
    with pytest.raises(ValueError, match="cornell_box, thin_wall_room, village"):
        builtin("castle")
    assert clipgi.scenes.village is village  # lazy attribute on the package


@pytest.mark.parametrize("name", ["cornell_box", "village", "thin_wall_room", "thin_wall_room_window"])
def test_every_scene_is_finite_flat_shaded_and_has_a_camera(scenes, name):
    s = scenes[name]
    assert isinstance(s.camera, clipgi.Camera) and isinstance(s.metadata, dict)
    for mesh in all_meshes(s):
        assert np.all(np.isfinite(mesh.vertices)) and mesh.normals is not None
        assert np.allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-5)
        # Stored (flat) normals agree with the counter-clockwise winding of every face.
        agree = np.einsum("ij,ij->i", mesh.face_normals(), mesh.normals[mesh.faces[:, 0]])
        assert agree.min() > 0.999, (mesh.name, agree.min())
    for hm in s.heightmaps.values():
        assert np.all(np.isfinite(hm.heights))
    lo, hi = s.bounds
    assert np.all(np.isfinite(lo)) and np.all(hi > lo)


# -- Cornell box ------------------------------------------------------------------------------------
def read_obj_vertices(path):
    return np.array(
        [
            [float(x) for x in line.split()[1:4]]
            for line in path.read_text().splitlines()
            if line.startswith("v ")
        ]
    )


def test_cornell_box_bounds_and_light(scenes):
    s = scenes["cornell_box"]
    lo, hi = s.bounds
    np.testing.assert_allclose(lo, [0, 0, 0], atol=1e-6)
    np.testing.assert_allclose(hi, [0.556, 0.5488, 0.5592], atol=1e-6)
    light = s.meshes[s.metadata["mesh_ids"]["light"]]
    tri = light.vertices.astype(np.float64)[light.faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    print(f"light area {area:.6f} m^2 (0.130 x 0.105 = {0.130 * 0.105:.6f})")
    assert area == pytest.approx(0.130 * 0.105, rel=1e-5)
    np.testing.assert_allclose(light.vertices[:, 1], 0.5483, atol=1e-6)  # 548.8 mm lowered by 0.5 mm
    np.testing.assert_allclose(light.face_normals(), [[0, -1, 0]] * 2, atol=1e-6)  # emits downward
    assert min(light.material.emission) > 0 and light.material.emission == CORNELL.LIGHT_RADIANCE
    assert sum(m.material.is_emissive for m in s.meshes.values()) == 1
    assert s.sun is None and s.sky.radiance == (0.0, 0.0, 0.0)
    assert s.triangle_count == 5 * 2 + 2 * 12 + 2


def test_cornell_box_reflectances_are_plausible(scenes):
    s = scenes["cornell_box"]
    alb = {m.name: np.asarray(m.material.base_color) for m in s.meshes.values()}
    red, green, white = alb["red_wall"], alb["green_wall"], alb["back_wall"]
    print("white", white, "red", red, "green", green)
    assert red[0] > 5 * red[1] and red[0] > 5 * red[2] and 0.4 < red[0] < 0.6
    assert green[1] > 3 * green[0] and green[1] > 3 * green[2] and 0.3 < green[1] < 0.5
    assert np.ptp(white) < 0.01 and 0.70 < white.mean() < 0.76  # measured white ~0.73 (flat spectrum)
    for name in ("floor", "ceiling", "short_block", "tall_block"):
        np.testing.assert_array_equal(alb[name], white)


def test_cornell_box_uses_the_exact_cornell_coordinates(scenes):
    s = scenes["cornell_box"]
    by_name = {m.name: m for m in s.meshes.values()}
    files = {
        "floor": "cbox_floor.obj",
        "ceiling": "cbox_ceiling.obj",
        "back_wall": "cbox_back.obj",
        "red_wall": "cbox_redwall.obj",
        "green_wall": "cbox_greenwall.obj",
        "light": "cbox_luminaire.obj",
        "short_block": "cbox_smallbox.obj",
        "tall_block": "cbox_largebox.obj",
    }
    for name, fname in files.items():
        ref = read_obj_vertices(shared_scene(f"cornell-box/cornell-measured/meshes/{fname}")) * 0.001
        if name in ("floor", "ceiling"):
            ref = ref[:4]  # floor: block-footprint "holes" unused; ceiling: the light's hole marker left out
        if name == "light":
            ref[:, 1] -= 0.0005
        got = np.unique(np.round(by_name[name].vertices.astype(np.float64), 6), axis=0)
        np.testing.assert_allclose(got, np.unique(np.round(ref, 6), axis=0), atol=1e-6, err_msg=name)


def test_cornell_box_walls_face_inward_and_blocks_are_closed(scenes):
    s = scenes["cornell_box"]
    centre = np.array([0.278, 0.274, 0.28])
    volumes = {}
    for m in s.meshes.values():
        if m.name.endswith("_block"):
            ok, tm = watertight(m.vertices, m.faces)
            assert ok, m.name
            volumes[m.name] = tm.volume
            continue
        tri = m.vertices.astype(np.float64)[m.faces]
        to_centre = centre - tri.mean(axis=1)
        assert np.all(np.einsum("ij,ij->i", m.face_normals(), to_centre) > 0), m.name
    floor = next(m for m in s.meshes.values() if m.name == "floor")
    np.testing.assert_allclose(floor.face_normals(), [[0, 1, 0]] * 2, atol=1e-6)
    # Footprint areas by the shoelace formula x heights 0.165 m and 0.330 m.
    for name, top, h in (
        ("short_block", CORNELL.SHORT_BLOCK_TOP_MM, 0.165),
        ("tall_block", CORNELL.TALL_BLOCK_TOP_MM, 0.33),
    ):
        xz = np.asarray(top) * 0.001
        area = 0.5 * abs(np.sum(xz[:, 0] * np.roll(xz[:, 1], -1) - np.roll(xz[:, 0], -1) * xz[:, 1]))
        assert volumes[name] == pytest.approx(area * h, rel=1e-5)


def test_cornell_box_camera_matches_cbox_xml(scenes):
    cam = scenes["cornell_box"].camera
    np.testing.assert_allclose(cam.position, [0.278, 0.273, -0.8])
    np.testing.assert_allclose(cam.forward, [0, 0, 1], atol=1e-12)
    assert cam.fov_deg == pytest.approx(39.3077) and cam.width == cam.height == 512
    np.testing.assert_allclose(cam.right, [-1, 0, 0], atol=1e-12)  # +x (red wall) is the image left
    # The red wall's centre projects into the left half of the image, the green wall's into the right.
    for p, left in (((0.554, 0.27, 0.28), True), ((0.0, 0.27, 0.28), False)):
        c = cam.clip_from_world @ np.array([*p, 1.0])
        assert (c[0] / c[3] < 0) == left


def test_cornell_constants_match_mitsuba_conversion():
    pytest.importorskip("mitsuba")
    xml = shared_scene("cornell-box/cornell-measured/cbox.xml")
    spec = importlib.util.spec_from_file_location("cornell_rgb", REPO / "tools" / "cornell_rgb.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    refl, (wl, val) = tool.read_spectra(xml)
    for bsdf_id, const in tool.REFLECTANCE_NAMES.items():
        rgb = mi.spectrum_list_to_srgb(*refl[bsdf_id], bounded=True, d65=True)
        np.testing.assert_allclose(getattr(CORNELL, const), list(rgb), rtol=2e-5, err_msg=const)
    rgb = mi.spectrum_list_to_srgb(wl, val, bounded=False, d65=False)
    np.testing.assert_allclose(CORNELL.LIGHT_RADIANCE, list(rgb), rtol=2e-5)


@pytest.mark.mitsuba
def test_cornell_box_renders_like_mitsubas_own_cbox_xml():
    """Our scene through the reference bridge vs Mitsuba rendering cbox.xml itself (same variant, spp)."""
    pytest.importorskip("mitsuba")
    xml = shared_scene("cornell-box/cornell-measured/cbox.xml")
    import mitsuba as mi

    from clipgi.reference import reference_image, select_variant

    res, spp = 64, 64
    ours = reference_image(cornell_box(resolution=res), spp=spp, cache=False, max_depth=6)
    mi.set_variant(select_variant())
    theirs = np.array(mi.render(mi.load_file(str(xml), res=res, spp=spp, max_depth=6), spp=spp))[..., :3]
    whole = ours.reshape(-1, 3).mean(0) / theirs.reshape(-1, 3).mean(0)
    blocks = ours.reshape(4, 16, 4, 16, 3).mean((1, 3)) / theirs.reshape(4, 16, 4, 16, 3).mean((1, 3))
    print(
        f"mean ratio ours / cbox.xml {np.round(whole, 4)}, 16x16-block ratios {blocks.min():.3f}..{blocks.max():.3f}"
    )
    # 64 spp x 4096 px: the image mean has ~0.3 % noise, a 256-px block ~3 % at worst (dark blue corners).
    np.testing.assert_allclose(whole, 1.0, atol=0.02)
    assert 0.95 < blocks.min() and blocks.max() < 1.05


# -- thin-wall room ---------------------------------------------------------------------------------
@pytest.mark.parametrize("thickness", [0.02, 0.10, 0.30])
def test_thin_wall_room_solids_are_watertight(thickness):
    s = thin_wall_room(wall_thickness=thickness, window=True)
    for mid in s.metadata["room_mesh_ids"] + [s.metadata["mesh_ids"]["ground"]]:
        m = s.meshes[mid]
        assert watertight(m.vertices, m.faces)[0], m.name
    w, h = 6.0, 3.0
    t = thickness
    north = s.meshes[s.metadata["mesh_ids"]["wall_north"]]
    vol = watertight(north.vertices, north.faces)[1].volume
    assert vol == pytest.approx((w + 2 * t) * h * t - 1.2 * 1.2 * t, rel=1e-5)  # the window is a hole


def test_thin_wall_room_layout_points_and_camera(scenes):
    s = scenes["thin_wall_room"]
    md = s.metadata
    t = md["wall_thickness"]
    np.testing.assert_allclose(md["interior_lo"], [-3, t, -3])
    np.testing.assert_allclose(md["interior_hi"], [3, 3 + t, 3])
    inside = lambda p: np.all((p > md["interior_lo"]) & (p < md["interior_hi"]), axis=-1)
    outside_room = lambda p: np.any((p < md["outer_lo"]) | (p > md["outer_hi"]), axis=-1)
    assert inside(md["interior_points"]).all() and outside_room(md["exterior_points"]).all()
    assert (md["exterior_points"][:, 1] > 0).all()  # above the ground
    assert inside(s.camera.position) and md["window"] is None
    floor = s.meshes[md["mesh_ids"]["floor"]]
    top = floor.face_normals()[floor.vertices[floor.faces].mean(axis=1)[:, 1] > t - 1e-6]
    np.testing.assert_allclose(top, [[0, 1, 0]] * 2, atol=1e-6)  # the floor's walking surface faces up
    # Sky irradiance pi L is 15-25 % of the sun's.
    ratio = math.pi * np.mean(s.sky.radiance) / np.mean(s.sun.irradiance)
    print(f"sky/sun irradiance ratio {ratio:.3f}")
    assert 0.15 <= ratio <= 0.25


@pytest.mark.parametrize("thickness", [0.02, 0.10])
def test_thin_wall_room_is_closed_to_rays(thickness):
    s = thin_wall_room(wall_thickness=thickness)
    md = s.metadata
    tris, owner = world_triangles(s)
    room = np.isin(owner, md["room_mesh_ids"])
    dirs = sphere_directions(4000)
    lo, hi = md["interior_lo"], md["interior_hi"]
    # Rays also aimed exactly at the 8 interior corners and the 12 edge midpoints, where walls meet.
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    edges = np.array([(a + b) / 2 for a in corners for b in corners if np.sum(a != b) == 1])
    diag = np.linalg.norm(hi - lo)
    for p in md["interior_points"]:
        aimed = np.concatenate([corners, edges]) - p
        d = np.concatenate([dirs, aimed / np.linalg.norm(aimed, axis=1, keepdims=True)])
        dist, prim = cast(tris, np.tile(p, (len(d), 1)), d)
        assert np.all(prim >= 0), f"{int(np.sum(prim < 0))} rays escaped from {p}"
        assert np.all(room[prim]) and np.all(dist <= diag + 1e-3)


def rectangle_solid_angle(x0, x1, y0, y1, z):
    """Solid angle of the rectangle [x0, x1] x [y0, y1] in the plane at distance z (seen from the origin):
    sum over corners of +-atan(x y / (z sqrt(x^2 + y^2 + z^2)))."""
    return sum(
        sx * sy * math.atan(x * y / (z * math.sqrt(x * x + y * y + z * z)))
        for x, sx in ((x0, -1), (x1, 1))
        for y, sy in ((y0, -1), (y1, 1))
    )


def test_thin_wall_room_window_lets_rays_out_only_through_the_window(scenes):
    s = scenes["thin_wall_room_window"]
    md = s.metadata
    tris, owner = world_triangles(s)
    room = np.isin(owner, md["room_mesh_ids"])
    p = md["interior_points"][0]
    d = sphere_directions(20000)
    _dist, prim = cast(tris, np.tile(p, (len(d), 1)), d)
    out = (prim < 0) | ~room[np.maximum(prim, 0)]  # reached the sky or the ground outside
    escaped = d[out]
    # Expected: the solid angle of the window tunnel = the inner opening (plane z = wlo.z) projected onto
    # the outer plane (z = whi.z) and intersected with the outer opening, seen from p.
    wlo, whi = md["window"]
    z_in, z_out = wlo[2] - p[2], whi[2] - p[2]
    k = z_out / z_in
    x0, x1 = max(k * (wlo[0] - p[0]), wlo[0] - p[0]), min(k * (whi[0] - p[0]), whi[0] - p[0])
    y0, y1 = max(k * (wlo[1] - p[1]), wlo[1] - p[1]), min(k * (whi[1] - p[1]), whi[1] - p[1])
    expected = rectangle_solid_angle(x0, x1, y0, y1, z_out) / (4 * math.pi)
    frac, n = len(escaped) / len(d), len(d)
    sigma = math.sqrt(expected * (1 - expected) / n)
    print(f"escaped fraction {frac:.5f}, window tunnel solid angle / 4pi {expected:.5f} (sigma {sigma:.5f})")
    assert abs(frac - expected) < 4 * sigma  # Fibonacci points do better than random ones
    # Every escaping ray crosses the outer wall plane inside the window rectangle.
    tz = z_out / escaped[:, 2]
    q = p + tz[:, None] * escaped
    assert np.all(tz > 0)
    assert np.all((q[:, 0] >= wlo[0] - 1e-4) & (q[:, 0] <= whi[0] + 1e-4))
    assert np.all((q[:, 1] >= wlo[1] - 1e-4) & (q[:, 1] <= whi[1] + 1e-4))


def test_thin_wall_room_rejects_bad_input():
    with pytest.raises(ValueError, match="wall_thickness"):
        thin_wall_room(wall_thickness=0.0)
    with pytest.raises(ValueError, match="size"):
        thin_wall_room(size=(6, 3))
    with pytest.raises(ValueError, match="window"):
        thin_wall_room(window=True, window_size=(10.0, 1.0))


# -- village ----------------------------------------------------------------------------------------
def test_village_terrain_is_gentle_and_flat_under_houses(scenes):
    s = scenes["village"]
    hm = s.heightmaps[s.metadata["terrain_id"]]
    assert hm.shape == (257, 257) and hm.extent == (256.0, 256.0) and hm.cell_size == 1.0
    grad = np.hypot(*np.gradient(hm.heights.astype(np.float64), hm.cell_size))
    print(f"terrain heights {hm.heights.min():.2f}..{hm.heights.max():.2f} m, max slope {grad.max():.3f}")
    assert grad.max() < 0.45 and np.ptp(hm.heights) > 3.0  # rolling (< 24 deg), not flat
    v, f, _ = hm.to_mesh_arrays()
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    assert np.all(n[:, 1] > 0)  # terrain faces up
    for house in s.metadata["houses"]:
        m = house["world_from_house"]
        gx, gz = np.meshgrid(
            np.linspace(-0.5, 0.5, 9) * house["length"], np.linspace(-0.5, 0.5, 9) * house["depth"]
        )
        pts = np.stack([gx.ravel(), np.zeros(gx.size), gz.ravel(), np.ones(gx.size)], 1) @ m.T
        h = hm.height_at(pts[:, 0], pts[:, 2])
        np.testing.assert_allclose(h, house["base_y"] - VILLAGE.FLOOR_SLAB[1], atol=1e-4)


def test_village_contents_counts_and_materials(scenes):
    s = scenes["village"]
    md = s.metadata
    print(s.summary())
    assert 3 <= len(md["houses"]) <= 5 and s.triangle_count < 50_000
    assert sum(h["partition"] for h in md["houses"]) >= 1
    assert {h["roof"] for h in md["houses"]} == {"gable", "flat"}
    mesh_of = {m.name: i for i, m in s.meshes.items()}
    inst = {}
    for i in s.instances.values():
        inst[s.meshes[i.mesh_id].name] = inst.get(s.meshes[i.mesh_id].name, 0) + 1
    assert inst["fence_post"] == md["fence_post_count"] - 1 >= 10
    assert inst["tree_trunk"] == inst["tree_canopy"] == md["tree_count"] - 1 >= 20
    grass = np.asarray(s.heightmaps[md["terrain_id"]].albedo)
    assert grass[1] > grass[0] > grass[2] and 0.1 < grass.mean() < 0.3
    plaster = np.asarray(s.meshes[mesh_of["house0_walls"]].material.base_color)
    roof = np.asarray(s.meshes[mesh_of["house0_roof"]].material.base_color)
    assert 0.5 < plaster.mean() < 0.7 and roof[0] > roof[1] > roof[2] and 0.15 < roof.mean() < 0.35
    assert s.sun.elevation_deg == pytest.approx(35.0)
    ratio = math.pi * np.mean(s.sky.radiance) / np.mean(s.sun.irradiance)
    print(f"sky/sun irradiance ratio {ratio:.3f}")
    assert 0.15 <= ratio <= 0.25


def test_village_house_solids_are_closed(scenes):
    s = scenes["village"]
    for house in s.metadata["houses"]:
        for mid in house["mesh_ids"].values():
            m = s.meshes[mid]
            bodies = trimesh.Trimesh(m.vertices, m.faces, process=True).split(only_watertight=False)
            assert len(bodies) >= 1
            for b in bodies:
                assert b.is_watertight and b.is_winding_consistent and b.volume > 0, m.name
    for name in ("fence_post", "fence_rails", "tree_trunk", "tree_canopy"):
        m = next(m for m in s.meshes.values() if m.name == name)
        for b in trimesh.Trimesh(m.vertices, m.faces, process=True).split(only_watertight=False):
            assert b.is_watertight and b.volume > 0, name


def test_village_walls_have_thickness_holes_and_a_partition(scenes):
    s = scenes["village"]
    house = s.metadata["houses"][0]
    t = 0.15
    tris, owner = world_triangles(s, with_heightmaps=False)
    walls = tris[owner == house["mesh_ids"]["walls"]]
    m = house["world_from_house"]
    to_world = lambda p: (m @ np.array([*p, 1.0]))[:3]
    fwd = m[:3, :3] @ np.array([0, 0, -1.0])  # from the front (+z) toward the back
    y_win = VILLAGE.FLOOR_SLAB[1] + VILLAGE.WINDOW_SILL + 0.5 * VILLAGE.WINDOW_SIZE[1]
    hd = 0.5 * house["depth"]
    # Solid wall between openings (local x = -4.4): entry and exit of the front wall are t apart.
    o = to_world((-4.4, y_win, hd + 1.0))
    d1, _ = cast(walls, o[None], fwd[None])
    d2, _ = cast(walls, (o + fwd * (d1[0] + 1e-3))[None], fwd[None])
    assert d1[0] == pytest.approx(1.0, abs=1e-4) and d2[0] + 1e-3 == pytest.approx(t, abs=1e-3)
    # Through the door, below the window sills, the ray passes the front wall and meets the back wall,
    # depth - t further on.
    door_x = -0.5 * house["length"] + 0.3 * house["length"]
    o = to_world((door_x, VILLAGE.FLOOR_SLAB[1] + 0.5, hd + 1.0))
    d, _ = cast(walls, o[None], fwd[None])
    assert d[0] == pytest.approx(1.0 + house["depth"] - t, abs=1e-3)
    # Along the length inside the house, at z = -1.5 (off the partition door), the partition blocks.
    side = m[:3, :3] @ np.array([1.0, 0, 0])
    o = to_world((-0.5 * house["length"] + 0.5, VILLAGE.FLOOR_SLAB[1] + 1.0, -1.5))
    d, _ = cast(walls, o[None], side[None])
    xp = -0.5 * house["length"] + VILLAGE.HOUSES[0]["partition"] * house["length"]
    assert d[0] == pytest.approx(xp - 0.5 * t - (-0.5 * house["length"] + 0.5), abs=1e-3)


def test_village_trees_stand_on_the_terrain_and_seed_moves_them(scenes):
    s = scenes["village"]
    hm = s.heightmaps[s.metadata["terrain_id"]]
    trunk_id = next(i for i, m in s.meshes.items() if m.name == "tree_trunk")
    bases = [s.meshes[trunk_id].transform[:3, 3]] + [
        i.transform[:3, 3] for i in s.instances.values() if i.mesh_id == trunk_id
    ]
    bases = np.array(bases)
    np.testing.assert_allclose(bases[:, 1], hm.height_at(bases[:, 0], bases[:, 2]), atol=1e-4)
    other = village(seed=1)
    trunk1 = next(m for m in other.meshes.values() if m.name == "tree_trunk")
    assert not np.allclose(trunk1.transform, s.meshes[trunk_id].transform)
    again = village(seed=0)
    assert np.allclose(
        next(m for m in again.meshes.values() if m.name == "tree_trunk").transform,
        s.meshes[trunk_id].transform,
    )


def test_village_camera_is_outside_at_eye_height_and_sees_houses(scenes):
    s = scenes["village"]
    cam = s.camera
    hm = s.heightmaps[s.metadata["terrain_id"]]
    assert cam.position[1] - hm.height_at(cam.position[0], cam.position[2]) == pytest.approx(1.7, abs=1e-3)
    seen = 0
    for house in s.metadata["houses"]:
        centre = house["world_from_house"][:3, 3]
        dist = np.linalg.norm(centre - cam.position)
        assert dist > 0.5 * math.hypot(house["length"], house["depth"]) + 5  # outside every house
        c = cam.clip_from_world @ np.array([*centre, 1.0])
        ndc = c[:3] / c[3]
        seen += bool(c[3] > 0 and np.all(np.abs(ndc[:2]) < 1))
        assert 10 < dist < 80  # a few tens of metres away
    assert seen >= 3


def test_village_rejects_bad_input():
    with pytest.raises(ValueError, match="wall_thickness"):
        village(wall_thickness=0.05)
    with pytest.raises(ValueError, match="tree_count"):
        village(tree_count=-1)


# -- renders (needs the renderer and an EGL context) --------------------------------------------------
@pytest.mark.gl
def test_renders_sun_stays_out_of_the_closed_room_and_lights_the_village(gl_context, scenes):
    r = clipgi.Renderer(context=gl_context, shadow_map_size=1024)
    closed = scenes["thin_wall_room"]
    gb = r.render_gbuffer(closed, closed.camera.with_size(160, 90))
    assert gb.mask.all() and float(gb.sun_visibility.max()) == 0.0  # no sun inside the closed room
    win = scenes["thin_wall_room_window"]
    gb = r.render_gbuffer(win, win.camera.with_size(160, 90))
    lit = gb.sun_visibility[gb.mask & (gb.position[..., 1] < win.metadata["interior_lo"][1] + 0.01)] > 0.5
    assert 0.005 < lit.mean() < 0.5  # a sun patch on the floor through the window
    v = scenes["village"]
    img, gb = r.render(v, v.camera.with_size(240, 135), return_gbuffer=True)
    assert np.all(np.isfinite(img))
    ground = gb.mask & (gb.normal[..., 1] > 0.9)
    shadowed = float((gb.sun_visibility[ground] < 0.5).mean())
    print(f"village: shadowed fraction of upward-facing pixels {shadowed:.3f}")
    assert 0.02 < shadowed < 0.6


# -- shape helpers ----------------------------------------------------------------------------------
def test_shapes_are_closed_with_analytic_volumes():
    cases = {
        "box": (shapes.box((0, 0, 0), (1, 2, 3)), 6.0),
        "wall": (
            shapes.wall_with_openings(5, 3, 0.2, [(1, 0, 2, 2.1), (3, 1, 4, 2)]),
            0.2 * (15 - 2.1 - 1.0),
        ),
        "wall_segment": (shapes.wall_segment((1, 2), (1, 7), 0.5, 3, 0.2, [(1, 1, 2, 2)]), 0.2 * (15 - 1)),
        "prism_L": (shapes.prism([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], 0, 0.5), 3 * 0.5),
        "cylinder": (shapes.cylinder(0.5, 2.0, 7), 0.5 * 7 * 0.25 * math.sin(2 * math.pi / 7) * 2.0),
        "cone": (shapes.cone(1.0, 3.0, 8, base=1.0), 0.5 * 8 * math.sin(2 * math.pi / 8) * 3.0 / 3),
        # chevron band: (span + 2 overhang) wide, t / cos(pitch) tall, (length + 2 overhang) long
        "gable_roof": (
            shapes.gable_roof(8, 6, 35, 0.15, 0.4, 3),
            (6 + 0.8) * 0.15 / math.cos(math.radians(35)) * 8.8,
        ),
        "gable_triangle": (
            shapes.gable_triangle(6, 35, 0.2, 3),
            0.5 * 6 * 3 * math.tan(math.radians(35)) * 0.2,
        ),
    }
    for name, (part, volume) in cases.items():
        ok, tm = watertight(part.vertices, part.faces)
        assert ok, name
        assert tm.volume == pytest.approx(volume, rel=1e-5), name
        agree = np.einsum(
            "ij,ij->i", clipgi.Mesh(part.vertices, part.faces).face_normals(), part.normals[part.faces[:, 0]]
        )
        assert agree.min() > 0.999, name


def test_shapes_geometry_and_errors():
    roof = shapes.gable_roof(8, 6, 35, 0.15, 0.4, 3)
    lo, hi = roof.vertices.min(0), roof.vertices.max(0)
    ridge = 3 + 3 * math.tan(math.radians(35))
    np.testing.assert_allclose(
        [lo[0], hi[0], lo[2], hi[2]], [-4.4, 4.4, -3.4, 3.4], atol=1e-5
    )  # ridge along x
    assert hi[1] == pytest.approx(ridge + 0.15 / math.cos(math.radians(35)), abs=1e-5)
    m, length = shapes.frame_along((0, 0), (0, 2))
    assert length == 2 and np.linalg.det(m[:3, :3]) == pytest.approx(1.0)
    mirrored = shapes.box((0, 0, 0), (1, 1, 1)).transformed(shapes.scale((-1, 1, 1)))
    assert watertight(mirrored.vertices, mirrored.faces)[0]  # winding follows a mirror
    with pytest.raises(ValueError, match="overlap"):
        shapes.wall_with_openings(5, 3, 0.2, [(1, 0, 2, 2), (2, 1, 3, 2)])
    with pytest.raises(ValueError, match="leaves the wall"):
        shapes.wall_with_openings(5, 3, 0.2, [(4, 1, 6, 2)])
    with pytest.raises(ValueError, match="hi must exceed lo"):
        shapes.box((0, 0, 0), (1, 0, 1))


def test_thin_wall_room_declares_its_window_a_window_volume():
    """window=True declares the opening a window volume (as a scene author would: conservative voxels close a
    voxel around its edges), reaching WINDOW_VOLUME_MARGIN beyond the wall on each side; window_volume=False
    and the closed room declare none."""
    from clipgi.scenes.thin_wall_room import WINDOW_VOLUME_MARGIN

    s = thin_wall_room(window=True)
    (vol,) = s.window_volumes.values()
    lo, hi = s.metadata["window"]
    grow = np.array([0.0, 0.0, WINDOW_VOLUME_MARGIN])
    np.testing.assert_allclose(vol.lo, lo - grow)
    np.testing.assert_allclose(vol.hi, hi + grow)
    assert not thin_wall_room(window=True, window_volume=False).window_volumes
    assert not thin_wall_room().window_volumes
