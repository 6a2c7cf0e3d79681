"""The fidelity table's scenes: how each is built, lit, framed and sized for a 2-core CPU.

Every entry names the finest voxel / probe cell at ``medium`` when the preset's (0.25 m / 0.45 m) does not
suit the scene; ``low`` and ``high`` scale those cells by the presets' own ratios (low = 2x coarser).
Scene files come from the shared folder (``$CLIPGI_SHARED``, else ``shared/`` beside the repository) and are
used in place, never copied. Files without lights (living room, zdm2) get the CLI's default sun and sky.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import preset, small_scene_cells
from ..scene import Camera, Scene

REPO = Path(__file__).resolve().parents[3]
# Compact clipmaps: 96 x 48 x 96 voxels and 48 x 24 x 48 probes, 0.42x the presets' counts with the presets'
# balance kept (at medium cells the finest voxel cascade spans 24 m, the probe one 21.6 m; the presets: 32 m and
# 28.8 m). The table's rows used them until 2026-12-18, to save teleport time; they are kept for the leak row
# and the dynamics bench. They do not keep the quality at a point: they reach less far, and a room's walls then
# lie in the finest probe cascade's 10-cell border fade, where the coarser cascade's probes take over (the living
# room's side walls at x = +-4 m, 4.3 m from the camera: fade weight 0.08 there; compact -> presets, medium, the
# table's points: living room 16.4 -> 9.5 %, breakfast room 32.7 -> 28.3 %, zdm2 19.1 -> 18.7 %). Measured on the
# closed thin-wall room: leak 0.0 % like the presets (halving both, to 64 / 32, leaks 5 %: the 10-cell border
# fade then reaches into a 6 m room).
COMPACT_CLIPMAPS = {"voxel_resolution": (96, 48, 96), "probe_resolution": (48, 24, 48)}


def shared_scenes_dir() -> Path:
    """``$CLIPGI_SHARED/scenes``, else ``../shared/scenes`` beside the repository."""
    env = os.environ.get("CLIPGI_SHARED", "").strip()
    return (Path(env) if env else REPO.parent / "shared") / "scenes"


@dataclass(frozen=True)
class FidelityScene:
    """One row group of the table. ``build()`` returns the lit scene; ``camera(scene)`` the view."""

    name: str
    label: str
    build: Callable[[], Scene]
    voxel_cell_size: float | None = None  # finest voxel at medium (None: the preset / small-scene rule)
    probe_cell_size: float | None = None
    camera_fn: Callable[[Scene], Camera] | None = None  # None: scene.camera
    width: int = 160  # comparison image width (height from the camera's aspect)
    frames: int = 16
    points: int = 128  # irradiance sample points (visible, non-emissive g-buffer pixels)
    irradiance_spp: int = 4096
    image_spp: int = 1024
    files: tuple[str, ...] = ()  # shared files it needs (relative to the scenes folder)
    tungsten: str | None = None  # Tungsten reference EXR (relative to the scenes folder)
    note: str = ""
    # further GIConfig overrides for every GI method (none: the presets' clipmaps, as users run them)
    config: dict = field(default_factory=dict)

    def missing(self) -> str | None:
        """Why the scene cannot be built here (a missing shared file), or None."""
        for rel in self.files:
            if not (shared_scenes_dir() / rel).exists():
                return f"{rel} not found under {shared_scenes_dir()} (set CLIPGI_SHARED)"
        return None

    def camera(self, scene: Scene, width: int | None = None) -> Camera:
        cam = self.camera_fn(scene) if self.camera_fn is not None else scene.camera
        if cam is None:
            cam = default_camera(scene)
        w = int(width or self.width)
        h = max(2, round(w / cam.aspect))
        return cam.with_size(w, h)

    def cells(self, scene: Scene, quality: str) -> dict:
        """GIConfig overrides for ``quality``: the cell sizes (none: the preset's) and ``config``."""
        if self.voxel_cell_size is None:
            return {**scaled_cells(scene, quality), **self.config}
        med, q = preset("medium"), preset(quality)
        return dict(voxel_cell_size=self.voxel_cell_size * q.voxel_cell_size / med.voxel_cell_size,
                    probe_cell_size=self.probe_cell_size * q.probe_cell_size / med.probe_cell_size, **self.config)


def scaled_cells(scene: Scene, quality: str) -> dict:
    """The CLI's rule (clipgi.config.small_scene_cells), quietly."""
    lo, hi = scene.bounds
    return small_scene_cells(float(np.max(hi - lo)), quality)


def default_camera(scene: Scene) -> Camera:
    """clipgi.scene.defaults.default_camera (the CLI's) at 160 x 90."""
    from ..scene.defaults import default_camera as scene_camera

    return scene_camera(scene, 160, 90)


def add_default_lights(scene: Scene) -> Scene:
    """The default sun and sky for a file without lights (clipgi.scene.defaults: the numbers ``clipgi render``
    uses)."""
    from ..scene.defaults import add_default_lights as add

    return add(scene)


def load_shared(rel: str, default_lights: bool = False) -> Scene:
    import warnings

    from .. import load

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # missing textures etc. are stated in SOURCE.txt and the README
        scene = load(shared_scenes_dir() / rel)
    return add_default_lights(scene) if default_lights else scene


# -- the table ------------------------------------------------------------------------------------------


def _cornell():
    from ..scenes import cornell_box

    return cornell_box()


def _thin_wall_room():
    from ..scenes import thin_wall_room

    return thin_wall_room(window=True)


def _village():
    from ..scenes import village

    return village()


# Seattle, a summer evening: sun ~20 deg high in the west-north-west (behind the camera's left), Hosek-Wilkie
# sky at turbidity 3 (Mitsuba renders the same sky with its own sunsky emitter, see reference/convert.py)
SUNSKY_PLACE = (47.61, -122.33)
SUNSKY_WHEN = "2024-06-21T18:30:00-07:00"


def _village_sunsky():
    import datetime as dt

    from ..scene import SunSky
    from ..scenes import village

    scene = village()
    scene.set_sunsky(SunSky(*SUNSKY_PLACE, dt.datetime.fromisoformat(SUNSKY_WHEN), turbidity=3.0))
    return scene


LIVING_ROOM = "godot-living-room/living_room.glb"
ZDM2 = "sauerbraten-zdm2/zdm2.glb"
VEACH = "veach-ajar/scene-v4.pbrt"
BREAKFAST = "breakfast-room/scene-v4.pbrt"


def _living_room():
    """The CLI's default sky and sun irradiance, with the sun where the Godot demo puts it: its
    DirectionalLight3D basis Z column (0.060, 0.866, 0.496) points toward the sun (elevation 60 deg, azimuth
    6.9 deg), so the sun shines in through the windows of the z = 2.2 wall."""
    from ..scene import Sun
    from ..scene.defaults import DEFAULT_SUN_IRRADIANCE

    scene = load_shared(LIVING_ROOM, True)
    scene.sun = Sun.from_angles(60.0, 6.9, DEFAULT_SUN_IRRADIANCE)
    return scene


def _living_room_camera(scene):
    # from the back of the room (floor at y = 1.0) toward the two windows
    return Camera((0.0, 2.1, -1.8), (0.0, 1.6, 2.3), fov_deg=75.0)


def _zdm2_camera(scene):
    return Camera((20.0, 8.0, -10.0), (0.0, 0.0, 5.0), fov_deg=60.0)


SCENES: tuple[FidelityScene, ...] = (
    # the compact clipmaps would put the back half of the box (1.1-1.4 m from the camera) into the second probe
    # cascade (15 cm probes): 18.9 % instead of 13.1 % on the small test's settings
    FidelityScene("cornell_box", "Cornell box (measured)", _cornell, voxel_cell_size=0.025, probe_cell_size=0.05,
                  width=128, irradiance_spp=65536, frames=60, config={},
                  note="0.55 m box: 2.5 cm voxels, 5 cm probes at medium; preset clipmaps, 60 frames"),
    FidelityScene("thin_wall_room", "thin-wall room (window)", _thin_wall_room,
                  note="10 cm walls, 6 x 3 x 6 m, sun through a north window; preset cells"),
    FidelityScene("village", "village", _village, note="heightmap terrain, houses, trees; preset cells"),
    FidelityScene("village_sunsky", "village, physical sun and sky", _village_sunsky,
                  note=f"clipgi.SunSky at {SUNSKY_PLACE} on {SUNSKY_WHEN}, turbidity 3 (Mitsuba: its sunsky)"),
    FidelityScene("living_room", "Godot living room", _living_room,
                  voxel_cell_size=0.1, probe_cell_size=0.18, camera_fn=_living_room_camera, files=(LIVING_ROOM,),
                  note="no lights in the file: default sky, sun from the Godot demo's "
                  "direction; 10 cm voxels"),
    FidelityScene("zdm2", "Sauerbraten zdm2", lambda: load_shared(ZDM2, True), camera_fn=_zdm2_camera,
                  files=(ZDM2,), frames=32,
                  note="no lights or materials in the file: default sun and sky, grey 0.8 albedo; preset cells"),
    FidelityScene("veach_ajar", "Veach, Ajar (Bitterli)", lambda: load_shared(VEACH), voxel_cell_size=0.1,
                  probe_cell_size=0.18, files=(VEACH,), tungsten="veach-ajar/TungstenRender.exr",
                  irradiance_spp=16384, image_spp=2048,
                  note="lit only by an area light behind the ajar door; 10 cm voxels"),
    FidelityScene("breakfast_room", "Breakfast room (Bitterli)", lambda: load_shared(BREAKFAST),
                  voxel_cell_size=0.1, probe_cell_size=0.18, files=(BREAKFAST,),
                  tungsten="breakfast-room/TungstenRender.exr",
                  note="sun and sky through windows and blinds; 10 cm voxels"),
)

BY_NAME = {s.name: s for s in SCENES}


def get(name: str) -> FidelityScene:
    try:
        return BY_NAME[name]
    except KeyError:
        raise ValueError(f"unknown fidelity scene {name!r}; choose one of: {', '.join(BY_NAME)}") from None


def for_file(path, *, frames: int = 16) -> FidelityScene:
    """An ad-hoc entry for any scene file (default lights when it has none, its own camera or the CLI's)."""
    p = Path(path)

    def build():
        from .. import load

        scene = load(p)
        sky_lit = float(np.max(scene.sky.mean_radiance)) > 0
        lit = scene.sun is not None or sky_lit or bool(scene.point_lights) or bool(scene.spot_lights)
        if not lit and not any(m.is_emissive for m in scene.materials):
            add_default_lights(scene)
        return scene

    return FidelityScene(p.stem, p.name, build, frames=frames)


def for_builtin(name: str) -> FidelityScene:
    """The table's entry for a built-in scene, else an ad-hoc one."""
    from ..scenes import BUILTINS, builtin

    if name in BY_NAME and name in BUILTINS:
        return BY_NAME[name]
    if name not in BUILTINS:
        raise ValueError(f"unknown built-in scene {name!r}; choose one of: {', '.join(sorted(BUILTINS))}")
    return FidelityScene(name, name, lambda: builtin(name))
