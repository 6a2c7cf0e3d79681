"""The ``dynamics`` section of ``clipgi bench``: how fast the GI follows destruction, construction and the sun.

- ``wall``: the closed sunlit thin-wall room (clipgi.scenes.thin_wall_room, camera inside), its sun-facing wall
  removed after ``frames`` frames and put back ``frames`` frames later: the frames until the mean interior
  irradiance stays within 10 % of the step to its converged value (the open room's from a GI built on it and
  run 2 x ``frames`` frames; the closed room's from before the edit), and the GI update's ms in the edit frame
  and the next 4, against the median of the frames before it;
- ``sun``: open ground, the sun moved from 30 to 60 degrees elevation: frames until the downward irradiance
  above the ground (the light the ground bounces) stays within 10 % of the step to the analytic value.

The same measurements are tests/test_destruction.py's slow tests (which assert the frame counts, never a time).
"""

from __future__ import annotations

import math

import numpy as np

from ..fidelity.scenes import COMPACT_CLIPMAPS

SETTLED = 0.90  # "reaches 90 % of its new value"
EDIT_FRAMES = 5  # the edit frame and the next 4: the per-frame cost of the edit
NORMALS = np.array([[0, 1, 0], [0, -1, 0], [1, 0, 0], [0, 0, 1], [0, 0, -1]], float)


def frames_to(curve, start: float, target: float, fraction: float = SETTLED):
    """First frame (1-based) from which ``curve`` stays within (1 - fraction) |target - start| of ``target``."""
    tol = (1.0 - fraction) * abs(target - start)
    ok = np.abs(np.asarray(curve, float) - target) <= tol
    for i in range(len(ok)):
        if ok[i:].all():
            return i + 1
    return None


def wall_edit(quality: str = "medium", frames: int = 30, size=(160, 90), overrides=None) -> dict:
    import clipgi

    s = clipgi.scenes.thin_wall_room(wall_thickness=0.10, resolution=size)
    m = s.metadata
    cfg = dict(COMPACT_CLIPMAPS, gbuffer_size=tuple(size)) | dict(overrides or {})
    pts = np.repeat(m["interior_points"], len(NORMALS), axis=0)
    nrm = np.tile(NORMALS, (len(m["interior_points"]), 1))

    def mean_e(g):
        return float(g.irradiance(pts, nrm).mean())

    gi = clipgi.GI(s, quality, **cfg)
    settle_ms = [gi.update(s.camera).update_ms for _ in range(frames)]
    closed = mean_e(gi)
    wall_id = m["mesh_ids"]["wall_north"]  # the default sun stands in the north-north-east
    wall = s.meshes[wall_id]
    s.remove(wall_id)
    open_ms, opening = [], []
    for _ in range(frames):
        open_ms.append(gi.update(s.camera).update_ms)
        opening.append(mean_e(gi))
    ref = clipgi.GI(s, quality, **cfg)
    for _ in range(2 * frames):
        ref.update(s.camera)
    open_e = mean_e(ref)
    ref.close()
    s.add(wall)
    close_ms, closing = [], []
    for _ in range(frames):
        close_ms.append(gi.update(s.camera).update_ms)
        closing.append(mean_e(gi))
    gi.close()
    base = float(np.median(settle_ms[1:])) if len(settle_ms) > 1 else float(settle_ms[0])
    return {"quality": quality, "frames": frames, "closed_E": closed, "open_E": open_e,
            "frames_to_open": frames_to(opening, closed, open_e),
            "frames_to_closed": frames_to(closing, opening[-1], closed),
            "open_fraction_at_end": opening[-1] / open_e if open_e > 0 else None,
            "closed_residual_at_end": (closing[-1] - closed) / max(opening[-1] - closed, 1e-30),
            "update_ms_before": base, "update_ms_edit_open": float(np.mean(open_ms[:EDIT_FRAMES])),
            "update_ms_edit_close": float(np.mean(close_ms[:EDIT_FRAMES])),
            "opening": opening, "closing": closing}


def sun_move(quality: str = "medium", frames: int = 30, size=(160, 90), overrides=None) -> dict:
    import clipgi

    from ..scenes import open_ground

    rho, sky, e_sun = 0.4, 0.8, 3.0
    s = open_ground(rho, sky, 30.0, e_sun)
    cam = clipgi.Camera((0, 1.7, 0), (5, 0.5, 5), width=size[0], height=size[1])
    pts = np.array([[x, y, z] for x in (1, 3, 5) for z in (2, 4) for y in (1.0, 2.0)], float)
    down = np.tile([0.0, -1.0, 0.0], (len(pts), 1))
    gi = clipgi.GI(s, quality, **(dict(COMPACT_CLIPMAPS, gbuffer_size=tuple(size)) | dict(overrides or {})))
    for _ in range(min(frames, 10)):
        gi.update(cam)
    before = float(gi.irradiance(pts, down).mean())
    s.sun = clipgi.Sun.from_angles(60.0, 30.0, e_sun)
    ms, curve = [], []
    for _ in range(frames):
        ms.append(gi.update(cam).update_ms)
        curve.append(float(gi.irradiance(pts, down).mean()))
    gi.close()
    want = rho * (e_sun * math.sin(math.radians(60.0)) + math.pi * sky)
    return {"quality": quality, "frames": frames, "before_E": before, "analytic_E": want,
            "frames_to_new": frames_to(curve, before, want), "end_error": curve[-1] / want - 1.0,
            "update_ms_after": float(np.mean(ms[:EDIT_FRAMES])), "curve": curve}


def dynamics(quality: str = "medium", frames: int = 30, size=(160, 90), overrides=None) -> dict:
    """Both measurements (module docstring)."""
    return {"wall": wall_edit(quality, frames, size, overrides), "sun": sun_move(quality, frames, size, overrides)}
