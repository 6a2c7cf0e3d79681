"""A closed room with thin walls standing in full sun: the light-leak test scene.

Layout (metres, Y up, centred on the origin): ``size = (W, H, D)`` is the clear INTERIOR (x in [-W/2, W/2],
y in [t, t + H], z in [-D/2, D/2], t = wall_thickness). Around it, six closed boxes of thickness t:
floor slab (y in [0, t]) and ceiling slab (y in [t + H, 2t + H]) over the full outer footprint, the north
(+z) and south (-z) walls over the full outer width, the east (+x) and west (-x) walls between them. Boxes
meet face to face, so the corners are solid: no ray gets out of the interior except through the optional
window (a hole through the north wall, which the default sun shines into). The room stands on a flat
ground slab whose top is y = 0.

``scene.metadata`` describes the room for tests:

- ``interior_lo``, ``interior_hi``: the interior box; ``outer_lo``, ``outer_hi``: the room's outer box;
- ``interior_points`` (N, 3): points well inside the room; ``exterior_points`` (N, 3): points in the open
  air around it (above the ground, outside the walls);
- ``window``: None, or (lo, hi) world box of the opening through the wall;
- ``wall_thickness``; ``mesh_ids``: name -> mesh id for ``floor``, ``ceiling``, ``wall_north``,
  ``wall_south``, ``wall_east``, ``wall_west``, ``ground``; ``room_mesh_ids``: the six room solids.
"""

from __future__ import annotations

import numpy as np

from ..scene import Camera, Scene, Sun, UniformSky
from . import shapes

GROUND_SIZE = 100.0  # m, square ground slab
GROUND_THICKNESS = 0.5  # m
PLASTER_ALBEDO = (0.60, 0.58, 0.55)
CONCRETE_ALBEDO = (0.45, 0.45, 0.45)
GROUND_ALBEDO = (0.20, 0.24, 0.12)  # dry grass
SUN_IRRADIANCE = (100.0, 95.0, 85.0)  # W/m^2 facing the sun, slightly warm
SKY_RADIANCE = (5.0, 6.3, 8.5)  # W/(m^2 sr): pi L ~ 20.3 W/m^2 on average, ~21 % of the sun's irradiance
MIN_WALL_THICKNESS = 0.01  # m
WINDOW_VOLUME_MARGIN = 0.25  # m: the window volume reaches this far beyond the wall on each side (half a 50 cm voxel)


def thin_wall_room(
    wall_thickness: float = 0.10,
    size=(6.0, 3.0, 6.0),
    window: bool = False,
    sun_elevation_deg: float = 45.0,
    sun_azimuth_deg: float = 20.0,
    *,
    window_size=(1.2, 1.2),
    window_sill: float = 0.9,
    window_offset: float = 0.0,
    window_volume: bool = True,
    sun_irradiance=SUN_IRRADIANCE,
    sky_radiance=SKY_RADIANCE,
    resolution=(640, 360),
    offset=(0.0, 0.0, 0.0),
) -> Scene:
    """A closed room of ``wall_thickness`` walls, floor and ceiling on a 100 m ground, in sun and sky.

    Parameters
    ----------
    wall_thickness : thickness t of all six slabs (m), >= 1 cm.
    size : (W, H, D) interior clear size in metres (x, y, z).
    window : cut a ``window_size`` (width, height) opening, ``window_sill`` m above the interior floor,
        in the north (+z) wall, its centre ``window_offset`` m along +x from the wall's middle.
    window_volume : declare the opening a window volume (scene.add_window_volume, named "window"), as a scene
        author would: the conservative voxelization otherwise closes about a voxel around its edges (a 1 x 1.4 m
        window in 25 cm voxels lets through a third of its light). The box is the opening, grown
        WINDOW_VOLUME_MARGIN m along the wall's normal each side, so that the voxels holding the wall have
        their centres in it at every voxel size up to 50 cm.
    sun_elevation_deg, sun_azimuth_deg : the sun's direction (azimuth from +Z toward +X, so the default
        sun stands in the north-north-east and shines through the north window onto the floor).
    sun_irradiance : W/m^2 facing the sun (RGB); sky_radiance : uniform sky radiance W/(m^2 sr) (RGB).
    resolution : (width, height) of the default camera, which stands inside the room.
    offset : (x, y, z) metres the whole scene (ground, room, camera, metadata) is moved by: the same room at
        other positions against the voxel and probe grids (the leak tests).
    """
    t = float(wall_thickness)
    if not (np.isfinite(t) and t >= MIN_WALL_THICKNESS):
        raise ValueError(
            f"thin_wall_room wall_thickness must be >= {MIN_WALL_THICKNESS} m, got {wall_thickness}"
        )
    sz = np.asarray(size, np.float64).reshape(-1)
    if sz.size != 3 or not np.all(np.isfinite(sz)) or np.any(sz < 1.0):
        raise ValueError(f"thin_wall_room size must be (W, H, D) interior metres, each >= 1, got {size!r}")
    w, h, d = (float(x) for x in sz)
    ww, wh = (float(x) for x in np.asarray(window_size, np.float64).reshape(2))
    wo = float(window_offset)
    if window and not (0 < ww < w - 0.2 and abs(wo) + 0.5 * ww < 0.5 * w - 0.1 and 0 < wh and 0 < window_sill
                       and window_sill + wh < h - 0.05):
        raise ValueError(
            f"thin_wall_room window {window_size} at sill {window_sill} does not fit the {w} x {h} north wall"
        )
    if not (-90.0 <= sun_elevation_deg <= 90.0):
        raise ValueError(f"sun_elevation_deg must be in [-90, 90], got {sun_elevation_deg}")

    off = np.asarray(offset, np.float64).reshape(-1)
    if off.size != 3 or not np.all(np.isfinite(off)):
        raise ValueError(f"thin_wall_room offset must be 3 finite metres, got {offset!r}")
    scene = Scene("thin_wall_room")
    hw, hd = 0.5 * w, 0.5 * d
    y_floor, y_ceil = t, t + h  # interior floor and ceiling heights
    ids = {}

    def add(part, name, albedo):
        ids[name] = scene.add_mesh(np.asarray(part.vertices) + off, part.faces, albedo=albedo, normals=part.normals,
                                   name=name)

    g = 0.5 * GROUND_SIZE
    add(shapes.box((-g, -GROUND_THICKNESS, -g), (g, 0.0, g)), "ground", GROUND_ALBEDO)
    add(shapes.box((-hw - t, 0.0, -hd - t), (hw + t, y_floor, hd + t)), "floor", CONCRETE_ALBEDO)
    add(shapes.box((-hw - t, y_ceil, -hd - t), (hw + t, y_ceil + t, hd + t)), "ceiling", CONCRETE_ALBEDO)
    add(shapes.box((-hw - t, y_floor, -hd - t), (hw + t, y_ceil, -hd)), "wall_south", PLASTER_ALBEDO)
    add(shapes.box((-hw - t, y_floor, -hd), (-hw, y_ceil, hd)), "wall_west", PLASTER_ALBEDO)
    add(shapes.box((hw, y_floor, -hd), (hw + t, y_ceil, hd)), "wall_east", PLASTER_ALBEDO)
    window_box = None
    if window:
        # North wall: along x from -hw - t to hw + t, centred on z = hd + t/2; the window centred in it.
        length = w + 2 * t
        u0 = 0.5 * length - 0.5 * ww + wo
        opening = (u0, window_sill, u0 + ww, window_sill + wh)
        north = shapes.wall_segment((-hw - t, hd + 0.5 * t), (hw + t, hd + 0.5 * t), y_floor, h, t, [opening])
        window_box = (
            np.array([wo - 0.5 * ww, y_floor + window_sill, hd]),
            np.array([wo + 0.5 * ww, y_floor + window_sill + wh, hd + t]),
        )
    else:
        north = shapes.box((-hw - t, y_floor, hd), (hw + t, y_ceil, hd + t))
    add(north, "wall_north", PLASTER_ALBEDO)
    if window_box is not None and window_volume:
        grow = np.array([0.0, 0.0, WINDOW_VOLUME_MARGIN])
        scene.add_window_volume(window_box[0] - grow + off, window_box[1] + grow + off, name="window")

    scene.sun = Sun.from_angles(sun_elevation_deg, sun_azimuth_deg, sun_irradiance)
    scene.sky = UniformSky(sky_radiance)

    # Camera inside: near the south-west corner at eye height, looking toward the north-east (window side).
    eye = (-hw + 0.35 * min(w, 2.0), y_floor + min(1.6, 0.6 * h), -hd + 0.35 * min(d, 2.0))
    target = (0.3 * hw, y_floor + 0.35 * h, hd)
    rw, rh = (int(x) for x in resolution)
    scene.camera = Camera(np.add(eye, off), np.add(target, off), fov_deg=70.0, width=rw, height=rh, near=0.02,
                          far=500.0)

    interior_lo = np.array([-hw, y_floor, -hd])
    interior_hi = np.array([hw, y_ceil, hd])
    centre = 0.5 * (interior_lo + interior_hi)
    margin = np.minimum(0.3, 0.25 * (interior_hi - interior_lo))
    ilo, ihi = interior_lo + margin, interior_hi - margin
    interior_points = np.array(
        [centre] + [[x, y, z] for x in (ilo[0], ihi[0]) for y in (ilo[1], ihi[1]) for z in (ilo[2], ihi[2])]
    )
    outer_lo = np.array([-hw - t, 0.0, -hd - t])
    outer_hi = np.array([hw + t, y_ceil + t, hd + t])
    gap = 1.0  # m of open air between the exterior probes and the room
    mid_y = 0.5 * (y_floor + y_ceil)
    exterior_points = np.array(
        [
            [outer_hi[0] + gap, mid_y, 0.0],
            [outer_lo[0] - gap, mid_y, 0.0],
            [0.0, mid_y, outer_hi[2] + gap],
            [0.0, mid_y, outer_lo[2] - gap],
            [0.0, outer_hi[1] + gap, 0.0],
            [outer_hi[0] + gap, 0.5, outer_hi[2] + gap],
        ]
    )
    if window_box is not None:
        window_box = (window_box[0] + off, window_box[1] + off)
    scene.metadata = {
        "interior_lo": interior_lo + off,
        "interior_hi": interior_hi + off,
        "outer_lo": outer_lo + off,
        "outer_hi": outer_hi + off,
        "interior_points": interior_points + off,
        "exterior_points": exterior_points + off,
        "window": window_box,
        "wall_thickness": t,
        "mesh_ids": ids,
        "room_mesh_ids": [
            ids[k] for k in ("floor", "ceiling", "wall_north", "wall_south", "wall_east", "wall_west")
        ],
    }
    return scene
