"""Async GI (seed: "asynced"): ``GI(scene, quality, async_update=True)`` runs the GI update in a worker thread
at its own rate while the caller goes on rendering.

    with clipgi.GI(scene, "medium", async_update=True) as gi:
        for camera in cameras:
            gi.update(camera)        # hands the camera (and g-buffer) to the worker, never waits for it
            image = gi.render(camera)  # reads the last published GI state
        gi.wait()                    # optional: block until the worker has caught up

How it works:

- the worker owns a private, synchronous :class:`clipgi.GI` (same scene, preset, overrides and seed) and
  runs its ``update`` -- movement, feedback, irradiance update, all numba kernels compiled ``nogil`` -- on
  the *latest* submitted camera and g-buffer; requests submitted while it is busy replace each other (it
  never falls behind by more than one frame of work);
- ``update`` on the caller's thread renders the g-buffer there when none is given (OpenGL stays on the
  thread that owns the context), submits it, and installs the newest finished result: a *copy* of the
  worker's probe and voxel arrays (and clipmap origins, sky, stats) made by the worker after a complete
  update. The worker never writes an installed snapshot, so ``irradiance`` / ``render`` always read one
  complete state -- no torn reads -- and the state only changes inside ``update`` (call ``update``,
  ``irradiance`` and ``render`` from one thread, like a render loop);
- an exception in the worker is re-raised in the caller (``update``, ``wait`` or ``close``) as a
  RuntimeError whose ``__cause__`` is the original; the worker stops;
- ``close()`` (or leaving the ``with`` block) stops and joins the worker.

Scene edits (``scene.sun = ...``, ``scene.remove``) are read by the worker during its update: make them
between ``update`` calls and they are picked up by the next worker update. Memory: the worker's state plus
the installed snapshot (about twice ``memory_bytes()``).
"""

from __future__ import annotations

import copy
import threading
import time
from dataclasses import dataclass

import numpy as np

from .changelog import ChangeLog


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
    """Copies of everything ``GI.irradiance`` / ``GI.render`` read, taken from a GI between updates."""
    probes = _copy_volume(engine.probes, ("faces", "weight", "nudge"))
    voxels = _copy_volume(engine.voxels, ("radiance", "alpha", "emissive_cells", "emissive_radiance"))
    return Snapshot(probes, voxels, engine._sky_map.copy(), engine._sky_cube.copy(), copy.deepcopy(engine.stats),
                    engine.frame, request, time.perf_counter())


class AsyncUpdater:
    """The worker behind ``GI(..., async_update=True)`` (see the module docstring)."""

    def __init__(self, gi, seed: int, overrides: dict):
        self.gi = gi
        self.engine = type(gi)(gi.scene, gi.quality, seed, **overrides)  # private, synchronous
        # frame_pipeline "gpu": the feedback's pixels are picked here, on the thread that owns the GL context
        self._pick_rng = np.random.default_rng([seed, 1])
        self._cv = threading.Condition()
        self._request = None  # (id, camera, gbuffer) not yet taken by the worker
        self._submitted = 0
        self._done = 0  # id of the last request the worker finished
        self._ready: Snapshot | None = None  # finished, not yet installed
        self._error: BaseException | None = None
        self._raised = False
        self._closed = False
        self.updates = 0  # worker updates run
        self.skipped = 0  # requests replaced before the worker took them
        self.installed: Snapshot | None = None
        self._thread = threading.Thread(target=self._run, name="clipgi-gi-update", daemon=True)
        self._thread.start()

    # -- caller side --------------------------------------------------------------------------------
    def submit(self, camera, gbuffer):
        self._check()
        if gbuffer is None:
            cfg = self.gi.config
            w, h = cfg.gbuffer_size
            if cfg.frame_pipeline == "gpu":  # only the depth and the feedback's pixels come back
                g = self.gi.renderer.render_gbuffer_gpu(self.gi.scene, camera.with_size(w, h))
                gbuffer = g.gathered(cfg.feedback_pixels if cfg.feedback else 0, self._pick_rng)
            else:
                gbuffer = self.gi.renderer.render_gbuffer(self.gi.scene, camera.with_size(w, h))
        elif hasattr(gbuffer, "gathered"):  # a g-buffer on the GPU (a shown frame's): its rows, gathered now
            cfg = self.gi.config
            gbuffer = gbuffer.gathered(cfg.feedback_pixels if cfg.feedback else 0, self._pick_rng)
        with self._cv:
            if self._closed:
                raise RuntimeError("GI async worker is closed")
            if self._request is not None:
                self.skipped += 1
            self._submitted += 1
            self._request = (self._submitted, camera, gbuffer)
            self._cv.notify_all()
        self.install()
        return self.gi.stats

    def install(self) -> bool:
        """Install the newest finished snapshot into the GI (True when there was one)."""
        with self._cv:
            snap, self._ready = self._ready, None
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
        Returns False on timeout."""
        end = None if timeout is None else time.monotonic() + timeout
        with self._cv:
            while self._error is None and self._done < self._submitted:
                left = None if end is None else end - time.monotonic()
                if left is not None and left <= 0:
                    return False
                self._cv.wait(left)
        self._check()
        self.install()
        return True

    def close(self) -> None:
        with self._cv:
            self._closed = True
            self._cv.notify_all()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join()
        if not self._raised:
            self._check()

    def _check(self):
        if self._error is not None and not self._raised:
            self._raised = True
            raise RuntimeError(f"GI async update failed: {type(self._error).__name__}: {self._error}") \
                from self._error
        if self._error is not None:
            raise RuntimeError("GI async worker stopped after an error (raised before)")

    # -- worker side --------------------------------------------------------------------------------
    def _run(self):
        while True:
            with self._cv:
                while self._request is None and not self._closed:
                    self._cv.wait()
                if self._closed:
                    return
                rid, camera, gbuffer = self._request
                self._request = None
            try:
                self.engine.update(camera, gbuffer)
                snap = snapshot_of(self.engine, rid)
            except BaseException as e:  # noqa: BLE001 -- surfaced in the caller
                with self._cv:
                    self._error = e
                    self._cv.notify_all()
                return
            with self._cv:
                self.updates += 1
                self._ready = snap
                self._done = rid
                self._cv.notify_all()
