"""A small sunlit village on rolling terrain: the outdoor GI scene.

Terrain: a heightmap (256 m x 256 m at 1 m cells by default, centred on the origin) of a few long sine
waves (gentle hills of a few metres, damped in the village's dale) plus a knoll for the camera, flattened
to a level pad under each house and its yard, blended back into the hills over ``PAD_BLEND`` metres.

Houses (see ``HOUSES``): walls ``wall_thickness`` thick as closed solids with window and door holes cut
through them, a floor slab, gable roofs as closed chevron slabs over closed gable triangles, or a flat roof
slab with a parapet; house 0 has an interior partition wall with a door (two rooms). A fence of posts
(one mesh, instanced) and rails surrounds the yard of house 0; trees (a trunk mesh and a canopy mesh, both
instanced) are scattered around with ``seed``. Sun and uniform sky: sky irradiance pi L is ~20 % of the
sun's irradiance.

``scene.metadata``: ``houses`` (a list of dicts: centre (x, z), yaw_deg, length, depth, base_y
(floor-slab top), wall_height, interior partition flag, mesh ids -- house 0's west side wall is its own
``side_wall`` mesh), ``terrain_id``, ``tree_count``, ``fence_post_count``, ``wall_thickness``.

Scripted edits (tests and the demo): ``village_demolition(scene)`` blows a hole out of house 0's sunlit west
side wall, ``village_construction(scene)`` builds a free-standing garden wall beside it.
"""

from __future__ import annotations

import math

import numpy as np

from ..scene import Camera, Scene, Sun, UniformSky
from ..scene.mesh import transform_bounds
from . import shapes

# -- materials (linear RGB albedo) ------------------------------------------------------------------
GRASS_ALBEDO = (0.13, 0.21, 0.07)
PLASTER_ALBEDO = (0.62, 0.60, 0.55)
ROOF_TILE_ALBEDO = (0.40, 0.18, 0.12)
FLAT_ROOF_ALBEDO = (0.28, 0.27, 0.26)
WOOD_ALBEDO = (0.32, 0.22, 0.14)
BARK_ALBEDO = (0.16, 0.11, 0.07)
LEAVES_ALBEDO = (0.06, 0.15, 0.05)

# -- light: sun ~100 W/m^2 facing it, slightly warm; blue sky with pi L ~ 20 W/m^2 (~20 % of the sun) --
SUN_IRRADIANCE = (100.0, 95.0, 85.0)
SKY_RADIANCE = (4.8, 6.2, 8.8)  # W/(m^2 sr): pi * mean ~ 20.1 W/m^2

# -- terrain ----------------------------------------------------------------------------------------
# (amplitude m, wavelength along x m, wavelength along z m, phase x, phase z): h = sum A sin(.) cos(.)
HILLS = ((2.6, 140.0, 110.0, 0.4, 1.1), (1.4, 70.0, 90.0, 2.0, 0.3), (0.6, 37.0, 29.0, 1.3, 2.4))
# The hills are damped to VILLAGE_HILL_SCALE inside VILLAGE_RADII[0] m of the origin, rising to full
# height at VILLAGE_RADII[1] m: the houses stand in a shallow dale, the pads stay within ~1 m of each other.
VILLAGE_HILL_SCALE = 0.3
VILLAGE_RADII = (20.0, 60.0)
KNOLL = (22.0, 36.0, 4.5, 16.0)  # x, z, height m, radius m: a round hill the default camera stands on
PAD_MARGIN = 3.0  # m of level ground around each house footprint (yards and fences stand on it)
PAD_BLEND = 6.0  # m over which a pad blends back into the hills (the houses stand farther apart than that)

# -- houses: centre (x, z), yaw (deg about +Y), length (local x), depth (local z), wall height, roof,
#    partition (an interior wall at local x = fraction * length). Doors in the +z (front) wall.
HOUSES = (
    {
        "centre": (0.0, 0.0),
        "yaw": 0.0,
        "length": 10.0,
        "depth": 7.0,
        "wall_height": 3.0,
        "roof": "gable",
        "partition": 0.62,
    },
    {
        "centre": (21.0, -6.0),
        "yaw": 90.0,
        "length": 8.0,
        "depth": 6.0,
        "wall_height": 2.8,
        "roof": "gable",
        "partition": None,
    },
    {
        "centre": (-23.0, -11.0),
        "yaw": 15.0,
        "length": 9.0,
        "depth": 6.5,
        "wall_height": 3.2,
        "roof": "flat",
        "partition": None,
    },
    {
        "centre": (1.0, -24.0),
        "yaw": -25.0,
        "length": 7.0,
        "depth": 6.0,
        "wall_height": 2.7,
        "roof": "gable",
        "partition": None,
    },
)
FLOOR_SLAB = (0.30, 0.20)  # m below / above the pad level
ROOF_PITCH_DEG = 35.0
ROOF_THICKNESS = 0.15
ROOF_OVERHANG = 0.4
PARAPET_HEIGHT = 0.4
WINDOW_SIZE = (1.1, 1.2)  # width, height
WINDOW_SILL = 0.9
DOOR_SIZE = (1.0, 2.1)

# -- scripted destruction and construction (village_demolition, village_construction) ------------------
DEMOLITION_HOUSE = 0  # whose west side wall (local -x, its own mesh "side_wall", facing the default sun) is blown out
BREACH_SIZE = (3.2, 2.4)  # width, height of the hole (m), centred along the back wall
BREACH_SILL = 0.0  # m above the wall's foot: blown out down to the floor
# village_indoor_camera: house-local eye and target (m; y above the pad) in DEMOLITION_HOUSE's west room, looking
# at the breached wall, and its field of view
INDOOR_EYE = (0.6, 1.8, 0.0)
INDOOR_TARGET = (-5.0, 1.1, 0.0)
INDOOR_FOV_DEG = 75.0
# the built wall: a free-standing garden wall beside house 0, in its local frame (x along its length)
NEW_WALL_X = 9.5  # m from house 0's centre along its length (outside the fence, FENCE_OFFSET = 2.5 m)
NEW_WALL_SPAN = (-4.0, 4.0)  # m along house 0's depth axis
NEW_WALL_SIZE = (0.30, 2.4)  # thickness, height above the ground (m)
NEW_WALL_SINK = 0.3  # m below the terrain, so slopes leave no gap
NEW_WALL_ALBEDO = (0.50, 0.47, 0.42)  # limestone

# -- fence and trees --------------------------------------------------------------------------------
FENCE_OFFSET = 2.5  # m from the house walls to the fence line
FENCE_SPACING = 2.0  # m between posts (at most)
POST_SIZE = (0.10, 1.10, 0.10)  # x, height above ground, z
POST_SINK = 0.3  # m of the post below ground
RAIL_HEIGHTS = (0.40, 0.85)
RAIL_SECTION = (0.05, 0.09)  # thickness, height
GATE_WIDTH = 1.6
TRUNK_RADIUS, TRUNK_HEIGHT = 0.18, 2.2
TREE_SINK = 0.3  # m of trunk below ground (slopes)
TREE_VIEW_HALF_ANGLE_DEG = 40.0  # no trees in this horizontal wedge in front of the default camera ...
TREE_VIEW_BEYOND = 12.0  # ... out to this many metres beyond its target (the houses stay unhidden)

# -- default camera: standing on the knoll south-east of the village, eye height above the terrain -----
CAMERA_XZ = (21.0, 34.0)
CAMERA_TARGET = (3.0, 0.0, -8.0)  # y relative to house 0's pad
CAMERA_EYE_HEIGHT = 1.7
CAMERA_FOV_DEG = 45.0


def _hills(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    h = np.zeros(np.broadcast(x, z).shape)
    for amp, lx, lz, px, pz in HILLS:
        h += amp * np.sin(2 * np.pi * x / lx + px) * np.cos(2 * np.pi * z / lz + pz)
    r = np.hypot(x, z)
    h *= VILLAGE_HILL_SCALE + (1 - VILLAGE_HILL_SCALE) * _smoothstep(VILLAGE_RADII[0], VILLAGE_RADII[1], r)
    kx, kz, kh, kr = KNOLL
    h += kh * np.exp(-((x - kx) ** 2 + (z - kz) ** 2) / (kr * kr))  # Gaussian knoll
    return h


def _smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def _local_xz(house: dict, x: np.ndarray, z: np.ndarray):
    """World (x, z) -> house-local (x, z) (the inverse of rotate_y(yaw) then translate(centre))."""
    a = math.radians(house["yaw"])
    dx, dz = x - house["centre"][0], z - house["centre"][1]
    # rotate_y(a): x_w = c x + s z, z_w = -s x + c z  =>  x = c x_w - s z_w, z = s x_w + c z_w
    return math.cos(a) * dx - math.sin(a) * dz, math.sin(a) * dx + math.cos(a) * dz


def _terrain(size: float, cell: float, houses) -> tuple[np.ndarray, tuple[float, float], list[float]]:
    n = round(size / cell) + 1
    origin = (-0.5 * (n - 1) * cell, -0.5 * (n - 1) * cell)
    xs = origin[0] + cell * np.arange(n)
    zs = origin[1] + cell * np.arange(n)
    x, z = np.meshgrid(xs, zs)  # row i along +Z, column j along +X (Heightmap convention)
    h = _hills(x, z)
    pads = []
    for house in houses:
        pad = float(_hills(np.array(house["centre"][0]), np.array(house["centre"][1])))
        lx, lz = _local_xz(house, x, z)
        ex = np.maximum(np.abs(lx) - (0.5 * house["length"] + PAD_MARGIN), 0.0)
        ez = np.maximum(np.abs(lz) - (0.5 * house["depth"] + PAD_MARGIN), 0.0)
        w = 1.0 - _smoothstep(0.0, PAD_BLEND, np.hypot(ex, ez))  # 1 on the pad, 0 beyond the blend
        h = h * (1 - w) + pad * w
        pads.append(pad)
    return h.astype(np.float32), origin, pads


def _house_parts(house: dict, t: float, side_wall: bool = False, breach: bool = False) -> dict[str, list[shapes.Part]]:
    """House-local parts (x along the length, z across, y = 0 at the pad) by material. ``side_wall``: the
    west side wall (local -x) is a part of its own ("side_wall"), the wall village_demolition blows out;
    ``breach``: it has BREACH_SIZE blown out of its middle (its window is gone with it)."""
    L, D, H = house["length"], house["depth"], house["wall_height"]
    y0 = FLOOR_SLAB[1]  # walls stand on the floor slab
    hl, hd = 0.5 * L, 0.5 * D
    ww, wh = WINDOW_SIZE
    dw, dh = DOOR_SIZE
    plaster, wood, roof = [], [], []
    wood.append(shapes.box((-hl, -FLOOR_SLAB[0], -hd), (hl, FLOOR_SLAB[1], hd)))

    def windows(length, count, skip=None):
        """``count`` windows evenly spread along a wall of ``length`` (u0, v0, u1, v1), minus any that
        would hit the door span ``skip`` = (u0, u1)."""
        out = []
        for k in range(count):
            uc = length * (k + 1) / (count + 1)
            o = (uc - 0.5 * ww, WINDOW_SILL, uc + 0.5 * ww, WINDOW_SILL + wh)
            if skip is None or o[2] + 0.2 < skip[0] or o[0] - 0.2 > skip[1]:
                out.append(o)
        return out

    # Front wall (+z), full length, with the door a quarter of the way along and windows.
    door_u = 0.3 * L
    door = (door_u - 0.5 * dw, 0.0, door_u + 0.5 * dw, dh)
    front_open = [door] + windows(L, max(2, int(L // 3)), skip=(door[0], door[2]))
    plaster.append(shapes.wall_segment((-hl, hd - 0.5 * t), (hl, hd - 0.5 * t), y0, H, t, front_open))
    # Back wall (-z), runs from +x to -x.
    plaster.append(
        shapes.wall_segment(
            (hl, -hd + 0.5 * t), (-hl, -hd + 0.5 * t), y0, H, t, windows(L, max(2, int(L // 3.5)))
        )
    )
    # Side walls between front and back, one window each.
    inner = D - 2 * t
    plaster.append(
        shapes.wall_segment((hl - 0.5 * t, hd - t), (hl - 0.5 * t, -hd + t), y0, H, t, windows(inner, 1))
    )
    west_open = windows(inner, 1)
    if breach:
        bw, bh = min(BREACH_SIZE[0], inner - 1.0), min(BREACH_SIZE[1], H - 0.3)
        hole = (0.5 * (inner - bw), BREACH_SILL, 0.5 * (inner + bw), BREACH_SILL + bh)
        west_open = [o for o in west_open if o[2] + 0.2 < hole[0] or o[0] - 0.2 > hole[2]] + [hole]
    west = shapes.wall_segment((-hl + 0.5 * t, -hd + t), (-hl + 0.5 * t, hd - t), y0, H, t, west_open)
    side = [west] if side_wall or breach else []
    if not side:
        plaster.append(west)
    if house["partition"] is not None:  # interior wall across the depth, with a door: two rooms
        xp = -hl + house["partition"] * L
        pdoor = (0.5 * inner - 0.5 * dw, 0.0, 0.5 * inner + 0.5 * dw, dh)
        plaster.append(shapes.wall_segment((xp, -hd + t), (xp, hd - t), y0, H, t, [pdoor]))
    top = y0 + H
    if house["roof"] == "gable":
        roof.append(shapes.gable_roof(L, D, ROOF_PITCH_DEG, ROOF_THICKNESS, ROOF_OVERHANG, top))
        # Gable triangles close the attic over the two end walls (x = +-(hl - t/2)); the ridge runs along x,
        # so the triangle spans z: gable_triangle builds it across z with thickness along x.
        for xs in (hl - 0.5 * t, -hl + 0.5 * t):
            plaster.append(
                shapes.gable_triangle(D, ROOF_PITCH_DEG, t, top).transformed(shapes.translate((xs, 0, 0)))
            )
    else:  # flat roof slab with a low parapet ring standing on its edge
        slab = ROOF_THICKNESS + 0.05
        roof.append(shapes.box((-hl - 0.2, top, -hd - 0.2), (hl + 0.2, top + slab, hd + 0.2)))
        yb, yt = top + slab, top + slab + PARAPET_HEIGHT
        e = 0.2
        roof += [
            shapes.box((-hl - e, yb, hd + e - t), (hl + e, yt, hd + e)),
            shapes.box((-hl - e, yb, -hd - e), (hl + e, yt, -hd - e + t)),
            shapes.box((-hl - e, yb, -hd - e + t), (-hl - e + t, yt, hd + e - t)),
            shapes.box((hl + e - t, yb, -hd - e + t), (hl + e, yt, hd + e - t)),
        ]
    parts = {"walls": plaster, "floor": wood, "roof": roof}
    if side:
        parts["side_wall"] = side
    return parts


def _fence_layout(house: dict) -> tuple[list[np.ndarray], list[tuple[np.ndarray, np.ndarray]]]:
    """House-local post positions (x, z) and rail segments around the yard, gap for a gate at the door."""
    hx = 0.5 * house["length"] + FENCE_OFFSET
    hz = 0.5 * house["depth"] + FENCE_OFFSET
    door_x = -0.5 * house["length"] + 0.3 * house["length"]
    # Runs of fence: the front (+z) side is split by the gate in front of the door.
    runs = [
        ((door_x + 0.5 * GATE_WIDTH, hz), (hx, hz)),
        ((hx, hz), (hx, -hz)),
        ((hx, -hz), (-hx, -hz)),
        ((-hx, -hz), (-hx, hz)),
        ((-hx, hz), (door_x - 0.5 * GATE_WIDTH, hz)),
    ]
    posts, rails = [], []
    for a, b in runs:
        a, b = np.asarray(a, float), np.asarray(b, float)
        n = max(1, math.ceil(np.linalg.norm(b - a) / FENCE_SPACING))
        pts = [a + (b - a) * k / n for k in range(n + 1)]
        for p in pts:
            if not any(np.allclose(p, q) for q in posts):
                posts.append(p)
        rails.append((a, b))
    return posts, rails


def _in_view_wedge(p: np.ndarray, eye: np.ndarray, target: np.ndarray) -> bool:
    """Is the ground point p (x, z) inside the default camera's horizontal view wedge, nearer than the
    target plus TREE_VIEW_BEYOND?"""
    view = target - eye
    reach = float(np.linalg.norm(view)) + TREE_VIEW_BEYOND
    w = p - eye
    dist = float(np.linalg.norm(w))
    if dist > reach:
        return False
    cos_angle = float(np.dot(w, view)) / max(dist * float(np.linalg.norm(view)), 1e-12)
    return dist < 3.0 or cos_angle > math.cos(math.radians(TREE_VIEW_HALF_ANGLE_DEG))


def _tree_parts() -> tuple[shapes.Part, shapes.Part]:
    """A low-poly conifer at the origin: trunk (base below ground) and a two-cone canopy."""
    trunk = shapes.cylinder(TRUNK_RADIUS, TRUNK_HEIGHT + TREE_SINK, 6).transformed(
        shapes.translate((0, -TREE_SINK, 0))
    )
    canopy = shapes.merge([shapes.cone(1.8, 3.2, 8, base=1.4), shapes.cone(1.3, 2.6, 8, base=3.4)])
    return trunk, canopy


def village(
    sun_elevation_deg: float = 35.0,
    sun_azimuth_deg: float = 290.0,
    seed: int = 0,
    *,
    terrain_size: float = 256.0,
    cell_size: float = 1.0,
    wall_thickness: float = 0.15,
    tree_count: int = 90,
    sun_irradiance=SUN_IRRADIANCE,
    sky_radiance=SKY_RADIANCE,
    resolution=(960, 540),
) -> Scene:
    """A village of four houses, a fence and trees on a heightmap, in sun and sky.

    Parameters
    ----------
    sun_elevation_deg, sun_azimuth_deg : the sun's direction (azimuth from +Z toward +X; the default sun
        stands in the west-north-west, the camera looks north-west from the south-east, so the house
        fronts (+Z) are lit and the shadows fall to the right of the houses).
    seed : places the trees (the houses and the terrain are fixed).
    terrain_size, cell_size : the heightmap's extent (m, square, centred on the origin) and grid step (m).
    wall_thickness : house wall thickness (m), 0.10 .. 0.30 (default 15 cm).
    tree_count : how many trees to scatter.
    sun_irradiance : W/m^2 facing the sun (RGB); sky_radiance : uniform sky W/(m^2 sr) (RGB).
    resolution : (width, height) of the default camera.
    """
    t = float(wall_thickness)
    if not (0.10 <= t <= 0.30):
        raise ValueError(f"village wall_thickness must be in [0.10, 0.30] m, got {wall_thickness}")
    if not (terrain_size >= 80.0 and 0.1 <= cell_size <= 4.0):
        raise ValueError(
            f"village terrain_size must be >= 80 m and cell_size in [0.1, 4] m, got "
            f"{terrain_size}, {cell_size}"
        )
    if int(tree_count) < 0:
        raise ValueError(f"village tree_count must be >= 0, got {tree_count}")
    if not (-90.0 <= sun_elevation_deg <= 90.0):
        raise ValueError(f"sun_elevation_deg must be in [-90, 90], got {sun_elevation_deg}")
    rng = np.random.default_rng(seed)
    scene = Scene("village")
    heights, origin, pads = _terrain(float(terrain_size), float(cell_size), HOUSES)
    terrain_id = scene.add_heightmap(
        heights, cell_size=float(cell_size), origin=origin, albedo=GRASS_ALBEDO, name="terrain"
    )
    hm = scene.heightmaps[terrain_id]

    albedo = {"walls": PLASTER_ALBEDO, "floor": WOOD_ALBEDO}
    meta_houses = []
    for k, (house, pad) in enumerate(zip(HOUSES, pads)):
        world_from_house = shapes.translate((house["centre"][0], pad, house["centre"][1])) @ shapes.rotate_y(
            house["yaw"]
        )
        parts = _house_parts(house, t, side_wall=k == DEMOLITION_HOUSE)
        ids = {}
        for kind, plist in parts.items():
            p = shapes.merge(plist).transformed(world_from_house)
            a = albedo.get(kind, PLASTER_ALBEDO if kind == "side_wall" else
                           ROOF_TILE_ALBEDO if house["roof"] == "gable" else FLAT_ROOF_ALBEDO)
            ids[kind] = scene.add_mesh(
                p.vertices, p.faces, albedo=a, normals=p.normals, name=f"house{k}_{kind}"
            )
        meta_houses.append(
            {
                "centre": house["centre"],
                "yaw_deg": house["yaw"],
                "length": house["length"],
                "depth": house["depth"],
                "base_y": pad + FLOOR_SLAB[1],
                "wall_height": house["wall_height"],
                "partition": house["partition"] is not None,
                "roof": house["roof"],
                "mesh_ids": ids,
                "world_from_house": world_from_house,
            }
        )

    # Fence around house 0's yard: one post mesh placed at the first post, instances for the rest.
    fence_house = HOUSES[0]
    world_from_yard = shapes.translate(
        (fence_house["centre"][0], pads[0], fence_house["centre"][1])
    ) @ shapes.rotate_y(fence_house["yaw"])
    posts, rails = _fence_layout(fence_house)
    px, py, pz = POST_SIZE
    post = shapes.box((-0.5 * px, -POST_SINK, -0.5 * pz), (0.5 * px, py, 0.5 * pz))
    post_transforms = [world_from_yard @ shapes.translate((p[0], 0.0, p[1])) for p in posts]
    post_id = scene.add_mesh(
        post.vertices,
        post.faces,
        albedo=WOOD_ALBEDO,
        normals=post.normals,
        transform=post_transforms[0],
        name="fence_post",
    )
    for m in post_transforms[1:]:
        scene.add_instance(post_id, m)
    rt, rh = RAIL_SECTION
    rail_parts = []
    for a, b in rails:
        for y in RAIL_HEIGHTS:
            seg, length = shapes.frame_along(a, b, y - 0.5 * rh)
            rail_parts.append(
                shapes.box((0.0, 0.0, -0.5 * pz - rt), (length, rh, -0.5 * pz)).transformed(seg)
            )
    rp = shapes.merge(rail_parts).transformed(world_from_yard)
    scene.add_mesh(rp.vertices, rp.faces, albedo=WOOD_ALBEDO, normals=rp.normals, name="fence_rails")

    # Trees: rejection-sample positions off the house pads and out of the camera's foreground.
    cam_xz = np.array(CAMERA_XZ)
    sight_end = np.array([CAMERA_TARGET[0], CAMERA_TARGET[2]])
    trunk, canopy = _tree_parts()
    half = 0.5 * float(terrain_size) - 6.0
    placed = []
    tries = 0
    while len(placed) < int(tree_count) and tries < 200 * max(1, int(tree_count)):
        tries += 1
        # Denser near the village: radius from an exponential, angle uniform.
        r = min(half, 9.0 + rng.exponential(30.0))
        phi = rng.uniform(0, 2 * np.pi)
        x, z = r * math.cos(phi), r * math.sin(phi)
        if abs(x) > half or abs(z) > half:
            continue
        if _in_view_wedge(np.array([x, z]), cam_xz, sight_end):
            continue
        clear = True
        for house in HOUSES:
            lx, lz = _local_xz(house, np.array(x), np.array(z))
            if (
                abs(lx) < 0.5 * house["length"] + FENCE_OFFSET + 2.5
                and abs(lz) < 0.5 * house["depth"] + FENCE_OFFSET + 2.5
            ):
                clear = False
                break
        if not clear or any(np.hypot(x - q[0], z - q[1]) < 3.5 for q in placed):
            continue
        placed.append((x, z))
    tree_transforms = []
    for x, z in placed:
        s = rng.uniform(0.75, 1.35)
        y = float(hm.height_at(x, z))
        tree_transforms.append(
            shapes.translate((x, y, z)) @ shapes.rotate_y(rng.uniform(0, 360)) @ shapes.scale(s)
        )
    if tree_transforms:
        trunk_id = scene.add_mesh(
            trunk.vertices,
            trunk.faces,
            albedo=BARK_ALBEDO,
            normals=trunk.normals,
            transform=tree_transforms[0],
            name="tree_trunk",
        )
        canopy_id = scene.add_mesh(
            canopy.vertices,
            canopy.faces,
            albedo=LEAVES_ALBEDO,
            normals=canopy.normals,
            transform=tree_transforms[0],
            name="tree_canopy",
            foliage=True,  # an autumn clipgi.Season colours it
        )
        for m in tree_transforms[1:]:
            scene.add_instance(trunk_id, m)
            scene.add_instance(canopy_id, m)

    scene.sun = Sun.from_angles(sun_elevation_deg, sun_azimuth_deg, sun_irradiance)
    scene.sky = UniformSky(sky_radiance)
    eye_y = float(hm.height_at(cam_xz[0], cam_xz[1])) + CAMERA_EYE_HEIGHT
    target = (CAMERA_TARGET[0], pads[0] + CAMERA_TARGET[1], CAMERA_TARGET[2])
    rw, rh_ = (int(v) for v in resolution)
    scene.camera = Camera(
        (cam_xz[0], eye_y, cam_xz[1]),
        target,
        fov_deg=CAMERA_FOV_DEG,
        width=rw,
        height=rh_,
        near=0.1,
        far=1000.0,
    )
    scene.metadata = {
        "wall_thickness": t,
        "houses": meta_houses,
        "terrain_id": terrain_id,
        "tree_count": len(placed),
        "fence_post_count": len(posts),
        "camera_eye_height": CAMERA_EYE_HEIGHT,
    }
    return scene


def _mesh_box(scene, mesh_id: int) -> tuple[np.ndarray, np.ndarray]:
    """World AABB of a placed mesh."""
    m = scene.meshes[mesh_id]
    return transform_bounds(*m.object_bounds(), m.transform)


def village_demolition(scene: Scene) -> dict:
    """Blow a BREACH_SIZE hole out of the west side wall of house DEMOLITION_HOUSE (a village() scene; the wall
    faces the default sun, so light floods the west room): that wall's mesh is removed and the same wall with the
    breach is added -- an edit the GI picks up on its next update, like any scene.remove / add_mesh. Updates
    ``scene.metadata["houses"][DEMOLITION_HOUSE]["mesh_ids"]["side_wall"]``. Returns {"removed": old wall id,
    "added": new wall id, "box": (lo, hi) world box of the edit, "breach_centre": (3,) world point at the
    middle of the hole, "outward": (3,) unit normal of the wall, out of the house}."""
    info = _village_house(scene, DEMOLITION_HOUSE)
    old = info["mesh_ids"]["side_wall"]
    if scene.meshes[old].name.endswith("_breached"):
        raise ValueError(f"village house {DEMOLITION_HOUSE}'s side wall is already breached")
    box = _mesh_box(scene, old)
    spec = HOUSES[DEMOLITION_HOUSE]
    t = scene.metadata["wall_thickness"]
    w = info["world_from_house"]
    p = shapes.merge(_house_parts(spec, t, breach=True)["side_wall"]).transformed(w)
    scene.remove(old)
    new = scene.add_mesh(p.vertices, p.faces, albedo=PLASTER_ALBEDO, normals=p.normals,
                         name=f"house{DEMOLITION_HOUSE}_side_wall_breached")
    info["mesh_ids"]["side_wall"] = new
    y = FLOOR_SLAB[1] + BREACH_SILL + 0.5 * min(BREACH_SIZE[1], spec["wall_height"] - 0.3)
    centre = (w @ np.array([-0.5 * spec["length"] + 0.5 * t, y, 0.0, 1.0]))[:3]
    return {"removed": old, "added": new, "box": box, "breach_centre": centre, "outward": -w[:3, 0]}


def village_indoor_camera(scene: Scene, width: int = 320, height: int = 180) -> Camera:
    """A camera inside house DEMOLITION_HOUSE of a village() scene: in its west room at eye height, looking at the
    west side wall (the one village_demolition breaches)."""
    info = _village_house(scene, DEMOLITION_HOUSE)
    w = info["world_from_house"]
    eye, target = ((w @ np.array([*p, 1.0]))[:3] for p in (INDOOR_EYE, INDOOR_TARGET))
    return Camera(tuple(eye), tuple(target), fov_deg=INDOOR_FOV_DEG, width=width, height=height)


def village_construction(scene: Scene) -> dict:
    """Build a free-standing garden wall (NEW_WALL_SIZE, limestone) beside house 0 of a village() scene, its
    foot NEW_WALL_SINK m in the terrain. Returns {"added": its mesh id, "box": (lo, hi) its world box}; it
    is recorded in ``scene.metadata["built"]``."""
    info = _village_house(scene, 0)
    hm = scene.heightmaps[scene.metadata["terrain_id"]]
    th, height = NEW_WALL_SIZE
    w = info["world_from_house"]
    ends = [(w @ np.array([NEW_WALL_X, 0.0, z, 1.0]))[[0, 2]] for z in NEW_WALL_SPAN]
    ground = min(float(hm.height_at(*e)) for e in ends)
    top = max(float(hm.height_at(*e)) for e in ends) + height
    part = shapes.wall_segment(tuple(ends[0]), tuple(ends[1]), ground - NEW_WALL_SINK, top - ground + NEW_WALL_SINK,
                               th)
    i = scene.add_mesh(part.vertices, part.faces, albedo=NEW_WALL_ALBEDO, normals=part.normals,
                       name="garden_wall")
    scene.metadata.setdefault("built", []).append(i)
    return {"added": i, "box": _mesh_box(scene, i)}


def _village_house(scene: Scene, house: int) -> dict:
    meta = getattr(scene, "metadata", None)
    if not isinstance(meta, dict) or "houses" not in meta or scene.name != "village":
        raise ValueError("village_demolition / village_construction need a scene built by clipgi.scenes.village()")
    if not (isinstance(house, (int, np.integer)) and 0 <= int(house) < len(meta["houses"])):
        raise ValueError(f"house must be an index 0..{len(meta['houses']) - 1}, got {house!r}")
    return meta["houses"][int(house)]
