"""A 64 km² world: the Puget Sound heightmap at 8 km x 8 km with a million placed trees, rocks and houses.

Terrain: ``../shared/scenes/terrain-puget-sound/ps_height_1k.png`` (1025 x 1025 16-bit samples; its SOURCE.txt:
160 m between samples, one unit = 0.1 m, 0 = sea level; USGS / University of Washington, public domain), read
where it lies (``$CLIPGI_SHARED/scenes`` or ``../shared/scenes`` beside the repository), never copied. The
163.84 km of the data are scaled to ``WORLD_SIZE`` = 8 km (cells of 7.8125 m) and the heights by the same
factor (``VERTICAL_SCALE`` = 0.1 m x 8000 / 163840 ~ 4.9 mm per unit), so slopes stay the real ones: Mount
Rainier's 4,380 m become a 214 m hill, the lowlands a few metres to tens of metres, the sea (value 0) stays at
y = 0. The world is centred on the origin (x, z in [-4000, 4000] m), inside the renderer's float32 range
(clipgi.render.renderer.REBASE_DISTANCE).

Objects: ``instances`` copies (default 1,000,000) of three kinds, drawn with a fixed ``seed``: conifers
(``KIND_SHARE`` 80 %: a trunk set and a canopy set sharing the placement), rocks (15 %) and houses (5 %: a body
set and a roof set). Each kind is placed by rejection: uniform over the map, kept above ``SHORE_HEIGHT`` (no
object in the sea), below its slope limit (``SLOPE_LIMIT_DEG``), and off the scripted paths' corridor
(``PATH_CLEARANCE``: the drive's road and the walk's trail are clear). They are clipgi.scene.instance_set
InstanceSets (positions, yaw, scale arrays with a chunk index): no per-object Python, no world triangle array.

Paths (``puget_sound_path``): a 2 km drive at 70 km/h and a 500 m walk at 20 km/h (the seed's movement limits),
one Camera per frame at ``fps``, eye height above the terrain, looking ahead along the path.

``scene.metadata``: ``counts`` (placed per kind), ``terrain_id``, ``set_ids`` (kind -> set ids),
``world_size``, ``vertical_scale``, ``seed``, ``heightmap`` (the file read).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ..scene import Camera, Scene, Sun, UniformSky
from ..scene.material import Material
from ..scene.mesh import Mesh
from ..validation import check_int
from . import shapes
from .village import BARK_ALBEDO, PLASTER_ALBEDO
from .village import ROOF_TILE_ALBEDO as ROOF_ALBEDO

HEIGHTMAP = "terrain-puget-sound/ps_height_1k.png"
SOURCE_SPACING = 160.0  # m between samples of the data (SOURCE.txt)
SOURCE_UNIT = 0.1  # m per 16-bit unit (SOURCE.txt)
WORLD_SIZE = 8000.0  # m: the map's side (64 km²)
VERTICAL_SCALE = SOURCE_UNIT * WORLD_SIZE / (1024 * SOURCE_SPACING)  # the horizontal factor: real slopes
SHORE_HEIGHT = 0.5  # m (scaled): nothing is placed lower (the sea is at 0)
DEFAULT_INSTANCES = 1_000_000
MAX_INSTANCES = 20_000_000  # ~0.9 GB of placement arrays: more is a typo
KIND_SHARE = {"tree": 0.80, "rock": 0.15, "house": 0.05}
SLOPE_LIMIT_DEG = {"tree": 35.0, "rock": 50.0, "house": 8.0}
SCALE_RANGE = {"tree": (0.7, 1.5), "rock": (0.5, 2.0), "house": (0.9, 1.2)}
PLACEMENT_ROUNDS = 64  # rejection rounds per kind before giving up (land is ~95 % of the map: 2-3 are needed)
PATH_CLEARANCE = 8.0  # m either side of a scripted path kept free of objects

# -- materials (linear RGB); bark, plaster and roof tiles as the village's --------------------------
GROUND_ALBEDO = (0.14, 0.18, 0.08)
LEAVES_ALBEDO = (0.05, 0.13, 0.05)
ROCK_ALBEDO = (0.30, 0.29, 0.27)

# -- light (as the village: sun ~100 W/m^2, sky pi L ~ 20 W/m^2) ------------------------------------
SUN_ELEVATION_DEG, SUN_AZIMUTH_DEG = 40.0, 135.0
SUN_IRRADIANCE = (100.0, 95.0, 85.0)
SKY_RADIANCE = (4.8, 6.2, 8.8)

# -- paths: (start x, z), (end x, z) metres, speed km/h; on the western lowland, clear of the sea -----------
PATHS = {
    "drive": {"start": (-1500.0, -800.0), "end": (-1500.0, 1200.0), "speed_kmh": 70.0, "eye": 1.6},
    "walk": {"start": (-500.0, 0.0), "end": (0.0, 0.0), "speed_kmh": 20.0, "eye": 1.7},
}
LOOK_AHEAD = 30.0  # m: the camera looks at the path this far ahead, LOOK_DOWN m below eye height
LOOK_DOWN = 2.0


def shared_scenes_dir() -> Path:
    """``$CLIPGI_SHARED/scenes``, else ``../shared/scenes`` beside the repository."""
    env = os.environ.get("CLIPGI_SHARED", "").strip()
    root = Path(env) if env else Path(__file__).resolve().parents[3].parent / "shared"
    return root / "scenes"


def heightmap_path() -> Path:
    return shared_scenes_dir() / HEIGHTMAP


def load_heights(path=None) -> np.ndarray:
    """The scaled terrain heights (1025, 1025) float32 metres; FileNotFoundError naming the file if absent."""
    from PIL import Image

    p = Path(path) if path is not None else heightmap_path()
    if not p.exists():
        raise FileNotFoundError(f"Puget Sound heightmap not found: {p} (it lives in ../shared/scenes; set "
                                "CLIPGI_SHARED to the folder that holds scenes/)")
    with Image.open(p) as im:
        raw = np.asarray(im, dtype=np.uint16)
    return (raw.astype(np.float32) * np.float32(VERTICAL_SCALE))


def _parts():
    """Object-space meshes: (kind -> list of (name, Mesh, lod Mesh or None))."""
    trunk = shapes.cylinder(0.25, 2.6, 6).transformed(shapes.translate((0, -0.3, 0)))
    trunk_lod = shapes.cylinder(0.25, 2.6, 3).transformed(shapes.translate((0, -0.3, 0)))
    canopy = shapes.merge([shapes.cone(1.8, 3.2, 8, base=1.4), shapes.cone(1.3, 2.6, 8, base=3.4)])
    canopy_lod = shapes.cone(1.8, 4.6, 4, base=1.4)
    # a rock: an irregular octahedron sunk a little into the ground
    rv = np.array([[1.1, 0.0, 0.0], [-0.9, 0.1, 0.2], [0.1, 0.8, -0.1], [0.0, -0.4, 0.0], [0.2, 0.0, 1.0],
                   [-0.1, 0.05, -0.95]], np.float32)
    rf = np.array([[0, 2, 4], [4, 2, 1], [1, 2, 5], [5, 2, 0], [0, 4, 3], [4, 1, 3], [1, 5, 3], [5, 0, 3]], np.int32)
    # outward winding: flip faces whose normal points toward the centre
    c = rv.mean(axis=0)
    n = np.cross(rv[rf[:, 1]] - rv[rf[:, 0]], rv[rf[:, 2]] - rv[rf[:, 0]])
    inward = np.einsum("ij,ij->i", n, rv[rf].mean(axis=1) - c) < 0
    rf[inward] = rf[inward][:, ::-1]
    body = shapes.box((-4.0, -0.5, -3.0), (4.0, 4.0, 3.0))
    roof = shapes.prism([(-4.4, 3.9), (4.4, 3.9), (0.0, 6.4)], -3.3, 3.3)

    def mesh(part, albedo, name, double_sided=False):
        return Mesh(part.vertices, part.faces, Material(name=name, base_color=albedo, double_sided=double_sided),
                    normals=part.normals, name=name)

    return {
        "tree": [("tree_trunk", mesh(trunk, BARK_ALBEDO, "tree_trunk"), mesh(trunk_lod, BARK_ALBEDO, "tree_trunk")),
                 ("tree_canopy", mesh(canopy, LEAVES_ALBEDO, "tree_canopy"),
                  mesh(canopy_lod, LEAVES_ALBEDO, "tree_canopy"))],
        "rock": [("rock", Mesh(rv, rf, Material(name="rock", base_color=ROCK_ALBEDO), name="rock"), None)],
        "house": [("house_body", mesh(body, PLASTER_ALBEDO, "house_body"), None),
                  ("house_roof", mesh(roof, ROOF_ALBEDO, "house_roof"), None)],
    }


def kind_counts(instances: int) -> dict[str, int]:
    """Objects per kind for ``instances`` in all (KIND_SHARE; the rounding goes to the trees)."""
    counts = {k: math.floor(instances * s) for k, s in KIND_SHARE.items() if k != "tree"}
    counts["tree"] = instances - sum(counts.values())
    return {k: counts[k] for k in KIND_SHARE}


def _segment_distance(px, pz, a, b) -> np.ndarray:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    d = b - a
    t = np.clip(((px - a[0]) * d[0] + (pz - a[1]) * d[1]) / float(d @ d), 0.0, 1.0)
    return np.hypot(px - (a[0] + t * d[0]), pz - (a[1] + t * d[1]))


def place(heights: np.ndarray, cell: float, origin, counts: dict, seed: int) -> dict:
    """(kind -> (positions (n, 3) float64, yaw (n,), scale (n,))) placed by rejection (module docstring).
    Deterministic for a seed: one generator, drawn in a fixed order, in fixed-size rounds."""
    from ..scene.heightmap import Heightmap

    rng = np.random.default_rng(seed)
    hm = Heightmap(heights, cell, origin)
    dhz, dhx = np.gradient(heights.astype(np.float64), cell)
    slope = np.degrees(np.arctan(np.hypot(dhx, dhz)))  # per sample
    ex, ez = hm.extent
    out = {}
    for kind in KIND_SHARE:
        n = counts[kind]
        got_p, got = [], 0
        for _ in range(PLACEMENT_ROUNDS):
            if got >= n:
                break
            m = int((n - got) * 1.3) + 64  # a round: what is missing plus the expected rejections
            x = origin[0] + rng.random(m) * ex
            z = origin[1] + rng.random(m) * ez
            y = hm.height_at(x, z)
            j = np.clip(np.rint((x - origin[0]) / cell).astype(np.int64), 0, heights.shape[1] - 1)
            i = np.clip(np.rint((z - origin[1]) / cell).astype(np.int64), 0, heights.shape[0] - 1)
            ok = (y > SHORE_HEIGHT) & (slope[i, j] <= SLOPE_LIMIT_DEG[kind])
            for p in PATHS.values():
                ok &= _segment_distance(x, z, p["start"], p["end"]) > PATH_CLEARANCE
            keep = np.flatnonzero(ok)[:n - got]
            got_p.append(np.stack([x[keep], y[keep], z[keep]], axis=1))
            got += len(keep)
        if got < n:
            raise ValueError(f"could place only {got} of {n} {kind}s on the terrain in {PLACEMENT_ROUNDS} rounds")
        pos = np.concatenate(got_p) if got_p else np.zeros((0, 3))
        lo, hi = SCALE_RANGE[kind]
        yaw = rng.random(n) * (2 * math.pi)
        scale = lo + rng.random(n) * (hi - lo)
        out[kind] = (pos, yaw, scale)
    return out


def puget_sound(instances: int = DEFAULT_INSTANCES, seed: int = 0, heightmap=None) -> Scene:
    """The 8 km x 8 km Puget Sound world with ``instances`` placed objects (module docstring).
    heightmap: another path to ps_height_1k.png (None: ../shared/scenes). Raises ValueError for a count
    that is not a whole number in [0, MAX_INSTANCES] or a bad seed, FileNotFoundError without the file."""
    if isinstance(instances, bool) or not isinstance(instances, (int, np.integer)):
        raise ValueError(  # noqa: TRY004  (the issue: bad input raises ValueError with the valid range)
            f"instances must be a whole number of objects in [0, {MAX_INSTANCES}], got {instances!r}")
    instances = check_int(instances, "instances", lo=0, hi=MAX_INSTANCES)
    seed = check_int(seed, "seed", lo=0)
    heights = load_heights(heightmap)
    cols = heights.shape[1]
    cell = WORLD_SIZE / (cols - 1)
    origin = (-WORLD_SIZE / 2, -WORLD_SIZE / 2)
    scene = Scene("puget_sound")
    # one albedo, no colour map for the sea: on llvmpipe a terrain texture (1025^2, mipmapped, anisotropic) is
    # sampled in every shadow-map texel too (the alpha test) and made a frame 6-20x slower
    terrain_id = scene.add_heightmap(heights, cell_size=cell, origin=origin, albedo=GROUND_ALBEDO,
                                     name="puget_sound")
    counts = kind_counts(instances)
    placed = place(heights, cell, origin, counts, seed)
    parts = _parts()
    set_ids = {}
    for kind, (pos, yaw, scale) in placed.items():
        set_ids[kind] = [scene.add_instance_set(mesh, pos, yaw, scale, lod_mesh=lod, name=name)
                         for name, mesh, lod in parts[kind]]
    scene.sun = Sun.from_angles(SUN_ELEVATION_DEG, SUN_AZIMUTH_DEG, SUN_IRRADIANCE)
    scene.sky = UniformSky(SKY_RADIANCE)
    scene.metadata = {"terrain_id": terrain_id}
    scene.camera = puget_sound_path("drive", fps=30.0, scene=scene, frames=1)[0]
    scene.metadata = {"counts": counts, "terrain_id": terrain_id, "set_ids": set_ids, "world_size": WORLD_SIZE,
                      "vertical_scale": VERTICAL_SCALE, "seed": seed, "heightmap": str(heightmap or heightmap_path())}
    return scene


def puget_sound_path(kind: str = "drive", fps: float = 30.0, scene: Scene | None = None, heights=None,
                     frames: int | None = None) -> list[Camera]:
    """One Camera per frame along the scripted ``kind`` path ("drive": 2 km at 70 km/h, "walk": 500 m at 20 km/h)
    at ``fps``, at eye height over the terrain of ``scene`` (or ``heights``; None: the heightmap file), looking
    LOOK_AHEAD m ahead. frames: only the first ones (None: the whole path)."""
    from ..scene.heightmap import Heightmap

    if kind not in PATHS:
        raise ValueError(f"kind must be one of {', '.join(PATHS)}, got {kind!r}")
    fps = float(fps)
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number of frames per second, got {fps!r}")
    if scene is not None:
        hm = scene.heightmaps[scene.metadata["terrain_id"]]
    else:
        h = load_heights() if heights is None else np.asarray(heights, np.float32)
        hm = Heightmap(h, WORLD_SIZE / (h.shape[1] - 1), (-WORLD_SIZE / 2, -WORLD_SIZE / 2))
    p = PATHS[kind]
    a, b = np.asarray(p["start"], np.float64), np.asarray(p["end"], np.float64)
    length = float(np.linalg.norm(b - a))
    step = p["speed_kmh"] / 3.6 / fps  # metres per frame
    n = math.floor(length / step) + 1
    if frames is not None:
        n = min(n, check_int(frames, "frames", lo=1))
    u = (b - a) / length
    s = np.arange(n) * step
    xz = a[None, :] + s[:, None] * u[None, :]
    ahead = a[None, :] + np.minimum(s + LOOK_AHEAD, length + LOOK_AHEAD)[:, None] * u[None, :]
    y = hm.height_at(xz[:, 0], xz[:, 1]) + p["eye"]
    ya = hm.height_at(ahead[:, 0], ahead[:, 1]) + p["eye"] - LOOK_DOWN
    return [Camera((xz[k, 0], y[k], xz[k, 1]), (ahead[k, 0], ya[k], ahead[k, 1]), fov_deg=70.0)
            for k in range(n)]
