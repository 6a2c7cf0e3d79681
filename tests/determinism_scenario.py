"""The determinism tests' scenario, run in a fresh interpreter (tests/test_determinism.py): the thin-walled
room with a window at ``low`` on compact clipmaps, ``FRAMES`` frames along a short walk with a sun change and
a wall removed and put back on the way, run ``--repeats`` times with fresh GI objects from the same seed
(and with ``--async`` once more by an async GI, waited for after each update). Writes every GI state array
(voxels, probes, weights, the clipmap origins) and the irradiance at fixed points of each run to an .npz,
under "0/...", "1/...", ("async/...").

    NUMBA_NUM_THREADS=1 python tests/determinism_scenario.py OUT.npz [--repeats 2] [--frames 6] [--async]

No OpenGL: the g-buffers are ray-cast here with Embree (primary rays, the triangles' geometric normals and
their materials' albedo and emission), so what is tested is the GI alone, and the test runs where no
GL context can be made.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

import clipgi
from clipgi.gbuffer import GBuffer
from clipgi.voxels.fill import scene_geometry

SEED = 7
FRAMES = 6
GBUFFER_SIZE = (48, 32)
COMPACT = {"voxel_resolution": (32, 16, 32), "probe_resolution": (16, 8, 16), "voxel_cell_size": 0.2,
           "probe_cell_size": 0.4, "gbuffer_size": GBUFFER_SIZE}
SUN_CHANGE_FRAME = 2  # the sun moves before this frame's update (voxels relit over frames, probe weights reset)
REMOVE_FRAME, RESTORE_FRAME = 3, 5  # the east wall goes before frame 3 and comes back before frame 5
VOXEL_ARRAYS = ("radiance", "alpha", "emissive_cells", "emissive_radiance")
PROBE_ARRAYS = ("faces", "weight", "nudge")


def raycast_gbuffer(scene, camera, config) -> GBuffer:
    """The g-buffer of ``camera`` by Embree primary rays through pixel centres (row 0 at the top)."""
    from embreex import rtcore_scene as rtcs
    from embreex.mesh_construction import TriangleMesh

    lo, hi = scene.bounds
    tris = scene_geometry(scene, config).gather(lo - 1.0, hi + 1.0, include_heightmaps=True)
    rt = rtcs.EmbreeScene()
    TriangleMesh(rt, np.ascontiguousarray(tris.vertices, np.float32))
    w, h = camera.width, camera.height
    fwd = camera.target - camera.position
    fwd = fwd / np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    th = np.tan(np.radians(camera.fov_deg) / 2)
    xs = (2 * (np.arange(w) + 0.5) / w - 1) * th * w / h
    ys = (1 - 2 * (np.arange(h) + 0.5) / h) * th
    d = fwd + xs[None, :, None] * right + ys[:, None, None] * up
    d = (d / np.linalg.norm(d, axis=2, keepdims=True)).reshape(-1, 3).astype(np.float32)
    o = np.broadcast_to(camera.position.astype(np.float32), d.shape).copy()
    r = rt.run(o, d, dists=np.full(len(d), 1e4, np.float32), output=1)
    prim, t, ng = r["primID"], r["tfar"], np.asarray(r["Ng"], np.float64)
    hit = prim >= 0
    ng /= np.maximum(np.linalg.norm(ng, axis=1, keepdims=True), 1e-30)
    ng *= -np.sign(np.sum(ng * d, axis=1, keepdims=True) + 1e-30)  # facing the camera
    mat = tris.material[np.where(hit, prim, 0)]
    pos = np.where(hit[:, None], o + t[:, None] * d, np.inf)
    depth = np.where(hit, t * (d @ fwd), np.inf)
    albedo = np.where(hit[:, None], tris.mat_albedo[mat], 0.0)
    emission = np.where(hit[:, None], tris.mat_emission[mat], 0.0)
    shape3 = (h, w, 3)
    return GBuffer(position=pos.reshape(shape3), normal=np.where(hit[:, None], ng, 0.0).reshape(shape3),
                   albedo=albedo.reshape(shape3), emission=emission.reshape(shape3),
                   object_id=np.where(hit, 0, -1).reshape(h, w), depth=depth.reshape(h, w), camera=camera)


def cameras(scene, frames: int) -> list:
    """A short walk across the room toward the window (a few cells a frame: the clipmaps scroll)."""
    c = scene.camera
    w, h = GBUFFER_SIZE
    return [clipgi.Camera(c.position + np.array([0.25, 0.0, 0.3]) * k, c.target, fov_deg=c.fov_deg, width=w,
                          height=h, near=c.near, far=c.far) for k in range(frames)]


def run_once(frames: int, async_update: bool = False) -> dict:
    """One run from scratch: a new scene and GI, ``frames`` updates with the edits on the way. Returns the
    state arrays by name."""
    scene = clipgi.scenes.thin_wall_room(window=True)
    m = scene.metadata
    gi = clipgi.GI(scene, "low", seed=SEED, async_update=async_update, **COMPACT)
    east_id = m["mesh_ids"]["wall_east"]
    east = scene.meshes[east_id]
    for k, cam in enumerate(cameras(scene, frames)):
        if k == SUN_CHANGE_FRAME:
            scene.sun = clipgi.Sun.from_angles(30.0, 60.0, scene.sun.irradiance)
        if k == REMOVE_FRAME:
            scene.remove(east_id)
        if k == RESTORE_FRAME:
            scene.add(east)
        gi.update(cam, gbuffer=raycast_gbuffer(scene, cam, gi.config))
        gi.wait()  # async: the same updates, none skipped
    out = {f"voxels.{n}": getattr(gi.voxels, n) for n in VOXEL_ARRAYS}
    out |= {f"probes.{n}": getattr(gi.probes, n) for n in PROBE_ARRAYS}
    out["voxels.origins"] = np.asarray(gi.voxels.clipmap.origins)
    out["probes.origins"] = np.asarray(gi.probes.clipmap.origins)
    pts = np.concatenate([m["interior_points"], m["exterior_points"]])
    rng = np.random.default_rng(0)
    nrm = rng.normal(size=pts.shape)
    out["irradiance"] = gi.irradiance(pts, nrm / np.linalg.norm(nrm, axis=1, keepdims=True))
    out["rays"] = np.array([gi.stats.rays])
    gi.close()
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("output")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--frames", type=int, default=FRAMES)
    p.add_argument("--async", dest="async_update", action="store_true")
    a = p.parse_args(argv)
    import numba

    arrays = {"threads": np.array([numba.get_num_threads()])}
    for r in range(a.repeats):
        arrays |= {f"{r}/{k}": v for k, v in run_once(a.frames).items()}
    if a.async_update:
        arrays |= {f"async/{k}": v for k, v in run_once(a.frames, async_update=True).items()}
    np.savez(a.output, **arrays)
    return 0


if __name__ == "__main__":
    sys.exit(main())
