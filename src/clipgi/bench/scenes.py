"""The benchmark's fixed scenes and their scripted camera paths.

- ``village``: the built-in village, a slow arc at eye height above the terrain (walking pace, 1.5 m/s at
  30 fps, so the clipmaps scroll every few frames);
- ``zdm2``: ``../shared/scenes/sauerbraten-zdm2/zdm2.glb`` (the map of Godot's GI demo);
- ``living_room``: ``../shared/scenes/godot-living-room/living_room.glb``.

File scenes get a loop through the middle of their bounds at the same walking pace, looking at the centre,
and the CLI's default sun and sky when they have no lights. Shared scenes are read where they lie
(``$CLIPGI_SHARED/scenes`` or ``../shared/scenes`` next to the repository), never copied.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

FPS = 30.0
WALK_SPEED = 1.5  # m/s
SCENES = ("village", "zdm2", "living_room")
_FILES = {"zdm2": "sauerbraten-zdm2/zdm2.glb", "living_room": "godot-living-room/living_room.glb"}


def shared_dir() -> Path:
    env = os.environ.get("CLIPGI_SHARED")  # like tests/conftest.py: the folder that holds scenes/
    root = Path(env) if env else Path(__file__).resolve().parents[3].parent / "shared"
    return root / "scenes"


def scene_path(name: str) -> Path | None:
    rel = _FILES.get(name)
    return None if rel is None else shared_dir() / rel


def available(name: str) -> tuple[bool, str]:
    if name not in SCENES:
        return False, f"unknown bench scene {name!r}; choose from {', '.join(SCENES)}"
    p = scene_path(name)
    if p is not None and not p.exists():
        return False, f"{p} not found (set CLIPGI_SHARED)"
    return True, ""


def load_scene(name: str):
    """The scene, lit (default sun and sky for files without lights)."""
    import clipgi

    ok, why = available(name)
    if not ok:
        raise FileNotFoundError(why)
    if name == "village":
        return clipgi.scenes.village()
    scene = clipgi.load(str(scene_path(name)))
    from ..scene.defaults import add_default_lights, has_lights

    lit, _ = has_lights(scene)
    if not lit:
        add_default_lights(scene)
    return scene


def fly_through(scene, name: str, frames: int, width: int, height: int) -> list:
    """``frames`` cameras along the scene's scripted path."""
    import clipgi

    cams = []
    if name == "village":
        hm = next(iter(scene.heightmaps.values()))
        for i in range(frames):
            angle = WALK_SPEED * (i / FPS) / 25.0
            x, z = 25.0 * math.sin(angle), 25.0 * math.cos(angle) - 5.0
            y = float(hm.height_at(x, z)) + 1.7
            cams.append(clipgi.Camera((x, y, z), (0.0, y - 0.5, -5.0), fov_deg=60, width=width, height=height))
        return cams
    lo, hi = (np.asarray(b, float) for b in scene.bounds)
    centre = (lo + hi) / 2
    radius = 0.25 * float(min(hi[0] - lo[0], hi[2] - lo[2]))
    y = lo[1] + 0.35 * (hi[1] - lo[1])
    for i in range(frames):
        angle = WALK_SPEED * (i / FPS) / max(radius, 1e-3)
        pos = (centre[0] + radius * math.sin(angle), y, centre[2] + radius * math.cos(angle))
        cams.append(clipgi.Camera(pos, (centre[0], y - 0.2 * radius, centre[2]), fov_deg=60, width=width,
                                  height=height))
    return cams
