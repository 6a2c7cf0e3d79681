"""Built-in scenes that need no download (every number lives in the code).

- :func:`cornell_box`: the measured Cornell box (metres, Mitsuba cbox.xml colours converted to RGB);
- :func:`village`: four houses, a fence and trees on rolling heightmap terrain in sun and sky;
  :func:`village_demolition` blows a hole in a house's back wall, :func:`village_construction` builds a wall;
- :func:`village_night`: the village at night with a thousand (``lights``) street lamps and window lights;
- :func:`thin_wall_room`: a closed room of thin walls in full sun (light-leak tests), optional window;
- :func:`puget_sound`: the 8 km x 8 km Puget Sound heightmap (../shared) with a million placed trees, rocks and
  houses in instance sets; :func:`puget_sound_path` its scripted drive (70 km/h) and walk (20 km/h) (not in
  BUILTINS: it needs the shared file);
- :func:`open_ground`: flat ground under a uniform sky and an optional sun (the analytic checks; not in BUILTINS).

Each returns a :class:`clipgi.Scene` with a default ``scene.camera`` and a ``scene.metadata`` dict.
``builtin(name, **kwargs)`` looks one up by name in ``BUILTINS``.
"""

from __future__ import annotations

from .cornell_box import cornell_box
from .open_ground import open_ground
from .puget_sound import puget_sound, puget_sound_path
from .thin_wall_room import thin_wall_room
from .village import village, village_construction, village_demolition, village_indoor_camera
from .village_night import village_night

BUILTINS = {"cornell_box": cornell_box, "village": village, "village_night": village_night,
            "thin_wall_room": thin_wall_room}


def builtin(name: str, **kwargs):
    """Build the built-in scene ``name`` (a key of ``BUILTINS``) with the given keyword parameters."""
    try:
        factory = BUILTINS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown built-in scene {name!r}; choose one of: {', '.join(sorted(BUILTINS))}"
        ) from None
    return factory(**kwargs)


__all__ = ["BUILTINS", "builtin", "cornell_box", "open_ground", "puget_sound", "puget_sound_path", "thin_wall_room",
           "village", "village_construction", "village_demolition", "village_indoor_camera", "village_night"]
