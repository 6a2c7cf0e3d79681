"""The renderers' per-scene resources (GPU buffers, the CPU ray-casting copy), one set per live Scene.

Keyed by id(scene) and checked against a weak reference, so a new Scene at a recycled address never gets
another's resources; entries whose scene is gone are released first, and at most MAX_CACHED_SCENES are kept
(the oldest released)."""

from __future__ import annotations

MAX_CACHED_SCENES = 4


def synced_resources(cache: dict, scene, make):
    """cache[id(scene)], made with ``make(scene)`` if missing or stale, then ``.sync(scene)``-ed. Entries have
    ``scene_ref`` (a weakref), ``sync(scene)`` and ``release()``."""
    for key in [k for k, g in cache.items() if g.scene_ref() is None]:
        cache.pop(key).release()
    g = cache.get(id(scene))
    if g is None or g.scene_ref() is not scene:
        if g is not None:
            g.release()
        while len(cache) >= MAX_CACHED_SCENES:
            cache.pop(next(iter(cache))).release()
        g = cache[id(scene)] = make(scene)
    g.sync(scene)
    return g
