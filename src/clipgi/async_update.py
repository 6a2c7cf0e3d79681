"""Async GI (seed: "asynced"): ``GI(scene, quality, async_update=True)`` runs the GI update in a worker thread
at its own rate while the caller goes on rendering.

    with clipgi.GI(scene, "medium", async_update=True) as gi:
        for camera in cameras:
            gi.update(camera)        # hands the camera (and g-buffer) to the worker, never waits for it
            image = gi.render(camera)  # reads the last published GI state
        gi.wait()                    # optional: block until the worker has caught up

How it works:

- the worker owns a private, synchronous :class:`clipgi.GI` (same preset, overrides and seed) and runs its
  ``update`` -- movement, feedback, irradiance update, all numba kernels compiled ``nogil`` -- on the
  *latest* submitted camera and g-buffer; requests submitted while it is busy replace each other (it never
  falls behind by more than one frame of work);
- the worker never reads the caller's scene: its GI works on a **mirror** of it (:class:`SceneMirror`), a
  scene of its own whose object tables, transforms, sun, sky, lights and change log are copied from the
  caller's scene by ``update`` on the caller's thread -- the frame's *scene state* travels with its
  camera. So scene edits (``scene.remove``, ``scene.add_*``, ``scene.sun = ...``, transforms edited in
  place and announced by ``mark_moved``) can be made at any time on the caller's thread, also while the
  worker runs: worker update k sees the scene exactly as it was at the k-th ``update`` call -- never half
  of an edit -- and an edit made while it runs is in the next update's state (nothing is lost: when a
  request is replaced, its edits go on in the one that replaces it). Meshes, materials, textures and
  heightmaps are shared, not copied (they are not edited in place); the mirror costs a dict entry and a
  4x4 transform per placed mesh, copied only in frames with a geometry edit;
- ``update`` on the caller's thread renders the g-buffer there when none is given (OpenGL stays on the
  thread that owns the context), submits it, and installs the newest finished result: a *copy* of the
  worker's probe and voxel arrays (and clipmap origins, sky, stats) made by the worker after a complete
  update. The worker never writes an installed snapshot, so ``irradiance`` / ``render`` always read one
  complete state -- no torn reads -- and the state only changes inside ``update`` (call ``update``,
  ``irradiance`` and ``render`` from one thread, like a render loop);
- an exception in the worker is re-raised in the caller at the next ``update`` (or ``wait`` / ``close``)
  as a RuntimeError whose ``__cause__`` is the original; the worker stops;
- ``close()`` (or leaving the ``with`` block) stops and joins the worker -- also after a worker error,
  and again harmlessly when called twice; a GI dropped without ``close()`` stops and joins its worker when
  it is collected, and at interpreter exit (the thread never holds a reference to the caller's GI).

Memory: the worker's state plus the installed snapshot (about twice ``memory_bytes()``), and the mirror's
own triangle cache (clipgi.voxels.geometry) when the caller's GI also needs triangles.
"""

from __future__ import annotations

import copy
import threading
import time
import weakref
from dataclasses import dataclass

import numpy as np

from .changelog import ChangeLog
from .scene.scene import Scene


@dataclass
class Snapshot:
    """One complete GI state published by the worker (arrays owned by the snapshot alone)."""

    probes: object
    voxels: object
    sky_map: object
    sky_cube: object
    stats: object
    frame: int
    request: int  # the submission it answers
    published: float  # time.perf_counter() when it was published


def _copy_volume(vol, names):
    out = copy.copy(vol)  # shallow: config shared (frozen); arrays and clipmap replaced below
    out.clipmap = copy.deepcopy(vol.clipmap)
    for n in names:
        setattr(out, n, getattr(vol, n).copy())
    if hasattr(out, "mark_dirty"):  # its own dirty record (the shallow copy shares the engine's list)
        out.mark_dirty()
    for log in ("changes", "alpha_changes"):  # and its own GPU change logs, new ("everything")
        if hasattr(out, log):
            setattr(out, log, ChangeLog(getattr(vol, log).shape))
    return out


def snapshot_of(engine, request: int) -> Snapshot:
    """Copies of everything ``GI.irradiance`` / ``GI.render`` read, taken from a GI between updates (the
    voxels' albedo, which only the update's kernels read, stays shared)."""
    probes = _copy_volume(engine.probes, ("faces", "weight", "nudge"))
    voxels = _copy_volume(engine.voxels, ("radiance", "alpha", "emissive_cells", "emissive_radiance"))
    return Snapshot(probes, voxels, engine._sky_map.copy(), engine._sky_cube.copy(), copy.deepcopy(engine.stats),
                    engine.frame, request, time.perf_counter())


# -- the scene mirror -------------------------------------------------------------------------------------
@dataclass
class SceneState:
    """What one ``update`` hands the worker about the scene: everything it reads, as it was at the call."""

    revision: int
    next_id: int
    log: tuple  # the scene's Change records since the previous state
    geometry: dict  # table name -> {id: object} ({id: (object, transform copy)} for meshes and instances)
    point_lights: dict
    spot_lights: dict
    sun: object
    sky: object
    surface: object = None  # scene.surface_params (clipgi.scene.surface)

    def after(self, older: SceneState | None) -> SceneState:
        """This state, standing in for ``older`` too (a replaced request): its change records go on first."""
        if older is not None:
            self.log = older.log + self.log
        return self


class SceneMirror:
    """A private copy of a scene for the worker's GI (see the module docstring). ``capture()`` runs on the
    caller's thread (the one that edits the scene) and returns the scene's state, or None when nothing
    changed since the last capture; ``apply(state)`` runs on the worker's thread and brings ``scene`` (the
    mirror) to it. Mirror meshes are shallow copies with their own transform, kept while the original and
    its transform stay the same (so the mirror's triangle caches keep hitting)."""

    GEOMETRY_TABLES = ("meshes", "instances", "heightmaps", "window_volumes", "indoor_volumes", "instance_sets")

    def __init__(self, live: Scene):
        self.live = live
        self.scene = Scene(live.name)
        self.scene.source, self.scene.metadata = live.source, getattr(live, "metadata", None)
        self._revision = None  # caller side: the revision and log length last captured
        self._log_len = 0
        self._geometry = None
        self._copies: dict[str, dict] = {"meshes": {}, "instances": {}}  # worker side: id -> (original, copy)
        self.apply(self.capture())  # before the worker starts: its GI is built on the mirror

    def capture(self) -> SceneState | None:
        live = self.live
        if live.revision == self._revision:
            return None
        log = tuple(live._log[self._log_len:])
        if self._geometry is None or any(c.kind == "geometry" for c in log):
            self._geometry = {
                "meshes": {i: (m, m.transform.copy()) for i, m in live.meshes.items()},
                "instances": {i: (x, x.transform.copy()) for i, x in live.instances.items()},
                "heightmaps": dict(live.heightmaps),
                "window_volumes": dict(live.window_volumes),
                "indoor_volumes": dict(live.indoor_volumes),
                "instance_sets": dict(live.instance_sets),  # sets are never edited in place: shared
            }
        self._revision, self._log_len = live.revision, len(live._log)
        return SceneState(live.revision, live._next_id, log, self._geometry, dict(live.point_lights),
                          dict(live.spot_lights), live.sun, live.sky, live.surface_params)

    def _placed(self, table: str, captured: dict) -> dict:
        """The mirror's objects of a mesh / instance table: the copy made before while the original and its
        transform are unchanged, else a new shallow copy holding the captured transform."""
        old, new = self._copies[table], {}
        for i, (obj, transform) in captured.items():
            prev = old.get(i)
            if prev is not None and prev[0] is obj and np.array_equal(prev[1].transform, transform):
                new[i] = prev
            else:
                twin = copy.copy(obj)
                twin.transform = transform
                new[i] = (obj, twin)
        self._copies[table] = new
        return {i: twin for i, (_, twin) in new.items()}

    def apply(self, state: SceneState | None) -> None:
        if state is None:
            return
        s, g = self.scene, state.geometry
        s.meshes = self._placed("meshes", g["meshes"])
        s.instances = self._placed("instances", g["instances"])
        s.heightmaps, s.window_volumes, s.indoor_volumes, s.instance_sets = (
            dict(g[k]) for k in self.GEOMETRY_TABLES[2:])
        s.point_lights, s.spot_lights = dict(state.point_lights), dict(state.spot_lights)
        s._sun, s._sky, s._surface = state.sun, state.sky, state.surface
        s._log.extend(state.log)
        s._next_id, s.revision = state.next_id, state.revision
        s._bounds_cache, s._volume_cache = None, {}  # keyed by revision already; dropped to be plain about it


# -- the worker -----------------------------------------------------------------------------------------
class _Worker:
    """The worker thread and what it shares with the caller (guarded by ``cv``). It holds the private GI
    and the scene mirror but nothing of the caller's GI, so that GI can be collected while the thread runs
    (its finalizer then stops the thread)."""

    def __init__(self, engine, mirror: SceneMirror):
        self.engine, self.mirror = engine, mirror
        self.cv = threading.Condition()
        self.request = None  # (id, camera, gbuffer, SceneState | None) not yet taken by the worker
        self.submitted = 0
        self.done = 0  # id of the last request the worker finished
        self.ready: Snapshot | None = None  # finished, not yet installed
        self.error: BaseException | None = None
        self.raised = False
        self.closed = False
        self.updates = 0  # worker updates run
        self.skipped = 0  # requests replaced before the worker took them
        self.thread = threading.Thread(target=self.run, name="clipgi-gi-update", daemon=True)
        self.thread.start()

    def run(self):
        try:
            while True:
                with self.cv:
                    while self.request is None and not self.closed:
                        self.cv.wait()
                    if self.closed:
                        return
                    rid, camera, gbuffer, state = self.request
                    self.request = None
                try:
                    self.mirror.apply(state)
                    self.engine.update(camera, gbuffer)
                    snap = snapshot_of(self.engine, rid)
                except BaseException as e:  # noqa: BLE001 -- surfaced in the caller
                    with self.cv:
                        self.error = e
                        self.cv.notify_all()
                    return
                with self.cv:
                    self.updates += 1
                    self.ready = snap
                    self.done = rid
                    self.cv.notify_all()
        finally:
            self.engine.close()  # its Embree occluder's thread pool

    def stop(self) -> None:
        """Ask the thread to end after its current update and join it (not from the thread itself)."""
        with self.cv:
            self.closed = True
            self.cv.notify_all()
        if self.thread.is_alive() and threading.current_thread() is not self.thread:
            self.thread.join()


class AsyncUpdater:
    """The worker behind ``GI(..., async_update=True)`` (see the module docstring)."""

    def __init__(self, gi, seed: int, overrides: dict):
        self._gi = weakref.ref(gi)  # the GI owns this object; a strong reference back would be a cycle
        self.mirror = SceneMirror(gi.scene)
        # the caller's class, private and synchronous, on the mirror (no import of clipgi.gi here)
        engine = type(gi)(self.mirror.scene, gi.quality, seed, **overrides)
        # frame_pipeline "gpu": the feedback's pixels are picked here, on the thread that owns the GL context
        self._pick_rng = np.random.default_rng([seed, 1])
        self.installed: Snapshot | None = None
        self._worker = _Worker(engine, self.mirror)
        self._finalizer = weakref.finalize(self, _Worker.stop, self._worker)  # collected or at exit: join

    # white-box views for tests and tools (the worker's state, read without the lock)
    engine = property(lambda self: self._worker.engine)
    updates = property(lambda self: self._worker.updates)
    skipped = property(lambda self: self._worker.skipped)
    _thread = property(lambda self: self._worker.thread)
    _cv = property(lambda self: self._worker.cv)

    @property
    def gi(self):
        return self._gi()

    # -- caller side --------------------------------------------------------------------------------
    def submit(self, camera, gbuffer):
        self._check()
        gi = self.gi
        cfg = gi.config
        if gbuffer is None:
            w, h = cfg.gbuffer_size
            if cfg.frame_pipeline == "gpu":  # only the depth and the feedback's pixels come back
                g = gi.renderer.render_gbuffer_gpu(gi.scene, camera.with_size(w, h))
                gbuffer = g.gathered(cfg.feedback_pixels if cfg.feedback else 0, self._pick_rng)
            else:
                gbuffer = gi.renderer.render_gbuffer(gi.scene, camera.with_size(w, h))
        elif hasattr(gbuffer, "gathered"):  # a g-buffer on the GPU (a shown frame's): its rows, gathered now
            gbuffer = gbuffer.gathered(cfg.feedback_pixels if cfg.feedback else 0, self._pick_rng)
        state = self.mirror.capture()  # the scene as it is now: this frame's
        w = self._worker
        with w.cv:
            if w.closed:
                raise RuntimeError("GI async worker is closed")
            if w.request is not None:  # replaced before the worker took it: its scene edits go on in this one
                w.skipped += 1
                older = w.request[3]
                state = older if state is None else state.after(older)
            w.submitted += 1
            w.request = (w.submitted, camera, gbuffer, state)
            w.cv.notify_all()
        self.install()
        return gi.stats

    def install(self) -> bool:
        """Install the newest finished snapshot into the GI (True when there was one)."""
        w = self._worker
        with w.cv:
            snap, w.ready = w.ready, None
        if snap is None:
            return False
        g = self.gi
        g.probes, g.voxels = snap.probes, snap.voxels
        g._sky_map, g._sky_cube = snap.sky_map, snap.sky_cube
        g.stats, g.frame = snap.stats, snap.frame
        self.installed = snap
        return True

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the worker has finished every submitted request, then install the result.
        Returns False on timeout, and at once (False if requests were left) once closed."""
        w = self._worker
        end = None if timeout is None else time.monotonic() + timeout
        with w.cv:
            while w.error is None and not w.closed and w.done < w.submitted:
                left = None if end is None else end - time.monotonic()
                if left is not None and left <= 0:
                    return False
                w.cv.wait(left)
            finished = w.done >= w.submitted
        self._check()
        self.install()
        return finished

    def close(self, raise_error: bool = True) -> None:
        """Stop and join the worker (idempotent); then re-raise its error if it met one not raised yet
        (``raise_error``)."""
        self._finalizer()  # _Worker.stop, once
        self._worker.stop()  # joined even if the finalizer ran on another thread (no-op when done)
        if raise_error and not self._worker.raised:
            self._check()

    def _check(self):
        w = self._worker
        if w.error is not None and not w.raised:
            w.raised = True
            raise RuntimeError(f"GI async update failed: {type(w.error).__name__}: {w.error}") from w.error
        if w.error is not None:
            raise RuntimeError("GI async worker stopped after an error (raised before)")
