"""GI(..., async_update=True): the worker thread's results match the synchronous GI; scene edits, sun changes
and reads from the caller while the worker runs lose nothing and tear nothing; errors in the worker surface
in the caller; close() / with / garbage collection join the worker.

Every interleaving here is forced with events (the Gate's checkpoints inside the worker's update), never by
sleeping: what the worker has done when the caller acts is fixed by the test, not by the host's timing.
"""

from __future__ import annotations

import gc
import threading
import weakref

import numpy as np
import pytest
from determinism_scenario import COMPACT, raycast_gbuffer

import clipgi
from clipgi.gbuffer import GBuffer
from clipgi.packing import encode_rgb9e5

SMALL = {"voxel_resolution": (32, 16, 32), "probe_resolution": (16, 8, 16), "gbuffer_size": (48, 32),
         "voxel_cell_size": 0.1, "probe_cell_size": 0.2}


def _flat_gbuffer(n=8):
    """A synthetic g-buffer: a floor patch at y = 0 (no renderer needed)."""
    x, z = np.meshgrid(np.linspace(-0.5, 0.5, n), np.linspace(-0.5, 0.5, n))
    pos = np.stack([x, np.zeros_like(x), z], axis=-1)
    nrm = np.broadcast_to([0.0, 1.0, 0.0], pos.shape)
    return GBuffer(position=pos, normal=nrm, albedo=np.full(pos.shape, 0.5), depth=np.full((n, n), 2.0))


def _camera():
    return clipgi.Camera((0.3, 1.2, 1.5), (0.0, 0.5, 0.0), fov_deg=60, width=48, height=32)


@pytest.mark.gl
def test_async_results_equal_the_synchronous_gi(gl_context):
    scene = _room()
    renderer = clipgi.Renderer(gl_context)
    cams = [clipgi.Camera((0.3 + 0.05 * k, 1.2, 1.5), (0.0, 0.5, 0.0), fov_deg=60, width=48, height=32)
            for k in range(4)]
    gbs = [renderer.render_gbuffer(scene, c.with_size(48, 32)) for c in cams]
    sync = clipgi.GI(scene, "low", seed=3, renderer=renderer, **SMALL)
    with clipgi.GI(scene, "low", seed=3, renderer=renderer, async_update=True, **SMALL) as agi:
        for cam, gb in zip(cams, gbs):
            sync.update(cam, gbuffer=gb)
            agi.update(cam, gbuffer=gb)
            assert agi.wait(timeout=300)
        np.testing.assert_array_equal(agi.probes.faces, sync.probes.faces)
        np.testing.assert_array_equal(agi.voxels.alpha, sync.voxels.alpha)
        assert agi.frame == sync.frame == len(cams)
        pts = np.array([[0.0, 0.5, 0.0], [0.2, 0.1, -0.3]])
        nrm = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
        np.testing.assert_array_equal(agi.irradiance(pts, nrm), sync.irradiance(pts, nrm))
        image = agi.render(cams[-1])
        assert image.shape == (32, 48, 3) and np.all(np.isfinite(image))
    assert not agi._async._thread.is_alive()


SCHEDULES = 4  # seeded random schedules in the stress test
STEPS = 60  # caller actions per schedule
MAX_UPDATES = 14  # updates per schedule (later update steps become reads)
WAIT_S = 300.0  # a liveness bound for every wait on the worker (never reached unless something hangs)


class Gate:
    """Checkpoints in the worker's update, opened one at a time by the test: the worker stops at each
    ``checkpoint(name)`` until the test ``permit``s it (or the gate is ``opened``), so which of the caller's
    actions fall between which steps of an update is fixed by the test, not by the host's timing."""

    def __init__(self):
        self.cv = threading.Condition()
        self.at = None  # the checkpoint the worker waits at
        self.arrivals = 0
        self.permits = 0
        self.open = False

    def checkpoint(self, name):  # worker thread
        with self.cv:
            if self.open:
                return
            self.at = name
            self.arrivals += 1
            self.cv.notify_all()
            if not self.cv.wait_for(lambda: self.permits > 0 or self.open, WAIT_S):
                raise TimeoutError(f"the test never opened checkpoint {name!r}")
            if not self.open:
                self.permits -= 1
            self.at = None

    def wait_arrival(self, after: int):
        """Block until the worker stands at a checkpoint it reached after ``after`` arrivals."""
        with self.cv:
            assert self.cv.wait_for(lambda: self.arrivals > after and self.at is not None, WAIT_S)
            return self.at

    def permit(self):
        with self.cv:
            self.permits += 1
            self.cv.notify_all()

    def __enter__(self):
        return self

    def __exit__(self, *exc):  # a failed test must not leave the worker held (close() joins it)
        self.set_open(True)

    def set_open(self, value: bool):
        with self.cv:
            self.open, self.permits = value, 0
            self.cv.notify_all()


def gated(engine, gate):
    """Checkpoints in the worker's real update: before it ("begin"), after the movement pass ("moved", where
    the scene's edits have been read), after the feedback ("fed back") and after it ("end", before the
    snapshot). Returns the list of the cameras the worker updated with, in order."""
    ran = []
    update, move, feedback = engine.update, engine._move, engine._feedback

    def g_update(camera, gbuffer=None):
        ran.append(camera)
        gate.checkpoint("begin")
        st = update(camera, gbuffer)
        gate.checkpoint("end")
        return st

    def g_move(pos, st):
        move(pos, st)
        gate.checkpoint("moved")

    def g_feedback(gb):
        out = feedback(gb)
        gate.checkpoint("fed back")
        return out

    engine.update, engine._move, engine._feedback = g_update, g_move, g_feedback
    return ran


class Driver:
    """The caller's side of a gated async GI, and a log of what it did, for the synchronous replay."""

    def __init__(self, gi, gate):
        self.gi, self.gate = gi, gate
        self.w = gi._async._worker
        self.ran = gated(gi._async.engine, gate)
        self.ops = []  # ("edit", name) / ("sun", Sun) / ("update", camera, gbuffer)
        self.expected = None

    def idle(self):
        with self.w.cv:
            return self.w.request is None and self.w.done == self.w.submitted

    def update(self, camera):
        gb = raycast_gbuffer(self.gi.scene, camera, self.gi.config)
        was_idle, before = self.idle(), self.gate.arrivals
        self.gi.update(camera, gbuffer=gb)
        self.ops.append(("update", camera, gb))
        if was_idle:  # the worker takes it at once: wait until it stands at "begin"
            assert self.gate.wait_arrival(before) == "begin"
        self.snap_reads()

    def advance(self):
        """Let the worker past its current checkpoint; return when it stands at the next one or is idle."""
        w, at, before = self.w, self.gate.at, self.gate.arrivals
        assert at is not None
        with w.cv:
            done = w.done
        self.gate.permit()
        if at != "end":
            self.gate.wait_arrival(before)
            return
        with w.cv:  # past "end": the snapshot is published next, then the next request is taken (if any)
            assert w.cv.wait_for(lambda: w.done > done or w.error is not None, WAIT_S)
            assert w.error is None, w.error
            more = w.submitted > w.done
        if more:
            assert self.gate.wait_arrival(before) == "begin"

    def snap_reads(self):
        """What reads must give until the next update installs something else."""
        self.expected = (self.gi.frame, self.gi.probes.faces.copy(), self.gi.voxels.alpha.copy(),
                         self.gi.irradiance(READ_POINTS, READ_NORMALS))

    def read(self):
        frame, faces, alpha, e = self.expected
        assert self.gi.frame == frame
        np.testing.assert_array_equal(self.gi.probes.faces, faces)
        np.testing.assert_array_equal(self.gi.voxels.alpha, alpha)
        np.testing.assert_array_equal(self.gi.irradiance(READ_POINTS, READ_NORMALS), e)

    def finish(self, camera):
        """Open the gate, submit a last update (it carries every edit not handed over yet) and wait."""
        self.gate.set_open(True)
        gb = raycast_gbuffer(self.gi.scene, camera, self.gi.config)
        self.gi.update(camera, gbuffer=gb)
        self.ops.append(("update", camera, gb))
        assert self.gi.wait(timeout=WAIT_S)


def _room():
    return clipgi.scenes.thin_wall_room(window=True)


EDITABLE = ("wall_east", "ceiling")  # removed and put back
MOVABLE = "wall_west"  # moved in place
READ_POINTS = np.array([[0.0, 0.6, 0.0], [1.5, 1.2, -1.5], [-2.0, 2.5, 2.0], [0.0, 4.0, 0.0]])
READ_NORMALS = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]])


class Edits:
    """Remove / put back the EDITABLE meshes of a room (the same ops replayed on a twin scene give the same ids)."""

    def __init__(self, scene):
        self.scene, self.ids, self.kept = scene, dict(scene.metadata["mesh_ids"]), {}
        self.shifted = False

    def move(self, name=MOVABLE, dx=0.3):
        """Slide a mesh along x by editing its transform in place (announced by mark_moved), or back."""
        i = self.ids[name]
        m = self.scene.meshes[i]
        old = m.transform.copy()
        m.transform[0, 3] += -dx if self.shifted else dx
        self.shifted = not self.shifted
        self.scene.mark_moved(i, old)

    def toggle(self, name):
        if name in self.kept:
            self.ids[name] = self.scene.add(self.kept.pop(name))
        else:
            self.kept[name] = self.scene.meshes[self.ids[name]]
            self.scene.remove(self.ids[name])


def replay(ops, ran, seed) -> clipgi.GI:
    """A synchronous GI given the same edits in the same order and updated only with the requests the
    worker ran (``ran``: their cameras): what the async GI must equal."""
    scene = _room()
    edits = Edits(scene)
    sync = clipgi.GI(scene, "low", seed=seed, **COMPACT)
    ran_ids = {id(c) for c in ran}
    for op in ops:
        if op[0] == "edit":
            edits.toggle(op[1])
        elif op[0] == "move":
            edits.move()
        elif op[0] == "sun":
            scene.sun = op[1]
        elif id(op[1]) in ran_ids:
            sync.update(op[1], gbuffer=op[2])
    return sync


def assert_same_state(agi, sync):
    for name in ("faces", "weight", "nudge"):
        np.testing.assert_array_equal(getattr(agi.probes, name), getattr(sync.probes, name), err_msg=name)
    for name in ("radiance", "alpha"):
        np.testing.assert_array_equal(getattr(agi.voxels, name), getattr(sync.voxels, name), err_msg=name)
    np.testing.assert_array_equal(agi.voxels.clipmap.origins, sync.voxels.clipmap.origins)
    np.testing.assert_array_equal(agi.irradiance(READ_POINTS, READ_NORMALS), sync.irradiance(READ_POINTS, READ_NORMALS))
    assert agi.frame == sync.frame


def _walk(scene, k):
    c = scene.camera
    w, h = COMPACT["gbuffer_size"]
    return clipgi.Camera(c.position + np.array([0.1, 0.0, 0.12]) * (k % 12), c.target, fov_deg=c.fov_deg, width=w,
                         height=h, near=c.near, far=c.far)


def test_an_edit_made_while_the_worker_reads_the_scene_is_not_lost():
    """The worker stands just past the movement pass (it has read the scene's change log) when the caller
    removes a wall and moves the sun: both are in the next update's scene state, so after two updates the
    async GI equals a synchronous GI given the same edits between the same updates. (Before the scene
    mirror, the worker read the live scene and took the revision after its pass as seen: the wall stayed in
    the voxels for good.)"""
    scene = _room()
    gate = Gate()
    with clipgi.GI(scene, "low", seed=5, async_update=True, **COMPACT) as gi, gate:
        d = Driver(gi, gate)
        edits = Edits(scene)
        d.update(_walk(scene, 0))  # the first update is a teleport: begin, fed back, end
        while gate.at is not None:
            d.advance()
        d.update(_walk(scene, 1))
        d.advance()
        assert gate.at == "moved"
        edits.toggle("wall_east")
        d.ops.append(("edit", "wall_east"))
        scene.sun = clipgi.Sun.from_angles(25.0, 80.0, scene.sun.irradiance)
        d.ops.append(("sun", scene.sun))
        assert gi._async.engine.scene.revision < scene.revision  # the worker's scene did not change under it
        d.finish(_walk(scene, 2))
        assert [c for c in d.ran] == [op[1] for op in d.ops if op[0] == "update"]
        mirror = gi._async.engine.scene
        assert mirror.revision == scene.revision and set(mirror.meshes) == set(scene.meshes)
        assert mirror.sun is scene.sun
        assert_same_state(gi, replay(d.ops, d.ran, seed=5))


@pytest.mark.parametrize("schedule_seed", range(SCHEDULES))
def test_random_interleavings_lose_nothing_and_tear_nothing(schedule_seed):
    """A seeded random schedule of the caller's actions -- updates (some replacing a request the worker has
    not taken yet), wall removals / rebuilds, a wall moved in place, sun changes, irradiance reads -- each placed between two given
    checkpoints of the worker's real update, plus stretches where the worker runs freely while the caller
    reads. Every read between two updates gives the installed state exactly (the worker never writes it),
    and at the end the async GI equals, bit for bit, a synchronous GI that got the same edits in the same
    order and the updates the worker ran (so no edit or sun change was lost or half seen)."""
    rng = np.random.default_rng(schedule_seed)
    scene = _room()
    gate = Gate()
    with clipgi.GI(scene, "low", seed=3, async_update=True, **COMPACT) as gi, gate:
        d = Driver(gi, gate)
        edits = Edits(scene)
        k = 0
        d.update(_walk(scene, k))
        counts = dict.fromkeys(("update", "advance", "edit", "move", "sun", "read", "free"), 0)
        for _ in range(STEPS):
            action = rng.choice(["update", "advance", "advance", "advance", "edit", "move", "sun", "read", "free"])
            busy = gate.at is not None
            if action in ("advance", "free") and not busy:
                action = "update"
            if action == "update" and k >= MAX_UPDATES:
                action = "read"
            counts[action] += 1
            if action == "update":
                k += 1
                d.update(_walk(scene, k))
            elif action == "advance":
                d.advance()
            elif action == "edit":
                name = EDITABLE[int(rng.integers(len(EDITABLE)))]
                edits.toggle(name)
                d.ops.append(("edit", name))
            elif action == "move":
                edits.move()
                d.ops.append(("move",))
            elif action == "sun":
                scene.sun = clipgi.Sun.from_angles(float(rng.uniform(15, 75)), float(rng.uniform(0, 360)),
                                                   scene.sun.irradiance)
                d.ops.append(("sun", scene.sun))
            elif action == "read":
                d.read()
            else:  # the worker runs on by itself (its kernels beside ours) while we read the installed state
                gate.set_open(True)
                for _ in range(3):
                    d.read()
                assert gi.wait(timeout=WAIT_S)
                gate.set_open(False)
                d.snap_reads()
        d.finish(_walk(scene, k + 1))
        print(f"schedule {schedule_seed}: {counts}, worker updates {gi._async.updates}, skipped "
              f"{gi._async.skipped}")
        assert gi._async.skipped == len([op for op in d.ops if op[0] == "update"]) - len(d.ran)
        assert_same_state(gi, replay(d.ops, d.ran, seed=3))


def _fake_update(engine, gate=None):
    """Replace the worker's update: state k = faces all encode(k) and weights all 5 + k % 200, written in
    two halves with a checkpoint between them (``gate``), so a reader of the live arrays would see a
    mixture there."""
    calls = [0]

    def update(camera, gbuffer=None):
        calls[0] += 1
        k = calls[0]
        f = engine.probes.faces.reshape(-1)
        w = engine.probes.weight.reshape(-1)
        f[: len(f) // 2] = encode_rgb9e5(float(k), float(k), float(k))
        w[: len(w) // 2] = 5 + k % 200
        if gate is not None:
            gate.checkpoint("half written")
        f[len(f) // 2:] = encode_rgb9e5(float(k), float(k), float(k))
        w[len(w) // 2:] = 5 + k % 200
        engine.frame = k
        engine.stats = clipgi.gi.FrameStats(frame=k)
        return engine.stats

    engine.update = update
    return calls


def _assert_complete(gi):
    fu, wu = np.unique(gi.probes.faces), np.unique(gi.probes.weight)
    assert len(fu) == 1 and len(wu) == 1, "torn read: a mixture of states"
    if gi.frame:
        k = gi.frame
        assert fu[0] == encode_rgb9e5(float(k), float(k), float(k)) and wu[0] == 5 + k % 200
        assert gi.stats.frame == k


def test_readers_never_see_a_torn_state():
    """The worker is held between writing the first and the second half of its next state while the caller
    reads and updates: every read is one complete state. A request submitted while the worker is held, then
    replaced by another, is skipped -- forced here, not left to the host's timing."""
    gi = clipgi.GI(_room(), "low", async_update=True, **SMALL)
    gate = Gate()
    try:
        calls = _fake_update(gi._async.engine, gate)
        gb, cam = _flat_gbuffer(), _camera()
        seen = set()
        for rnd in range(6):
            before = gate.arrivals
            gi.update(cam, gbuffer=gb)  # the worker takes it...
            assert gate.wait_arrival(before) == "half written"  # ...and stands half way through writing
            for _ in range(3):
                _assert_complete(gi)
                seen.add(gi.frame)
            gi.update(cam, gbuffer=gb)  # pending behind the held update
            gi.update(cam, gbuffer=gb)  # replaces it: skipped
            assert gi._async.skipped == rnd + 1
            _assert_complete(gi)
            gate.permit()  # finish the held update; the worker takes the pending one and is held again
            assert gate.wait_arrival(before + 1) == "half written"
            gi.update(cam, gbuffer=gb)  # installs the finished state
            _assert_complete(gi)
            seen.add(gi.frame)
            gate.set_open(True)
            assert gi.wait(timeout=WAIT_S)
            _assert_complete(gi)
            seen.add(gi.frame)
            gate.set_open(False)
        assert gi.frame == calls[0]  # after wait: the newest
        assert len(seen) >= 6, seen  # many complete states were installed while reading
        assert gi._async.skipped == 6 and gi._async.updates == calls[0]
    finally:
        gate.set_open(True)
        gi.close()


def test_worker_error_surfaces_at_the_next_update():
    gi = clipgi.GI(_room(), "low", async_update=True, **SMALL)

    def boom(camera, gbuffer=None):
        raise ValueError("boom in the worker")

    gi._async.engine.update = boom
    gi.update(_camera(), gbuffer=_flat_gbuffer())
    gi._async._thread.join(WAIT_S)  # the worker stops after the error (a join, not a sleep)
    assert not gi._async._thread.is_alive()
    with pytest.raises(RuntimeError, match="boom in the worker") as info:
        gi.update(_camera(), gbuffer=_flat_gbuffer())  # the next update, without a wait before it
    assert isinstance(info.value.__cause__, ValueError)
    with pytest.raises(RuntimeError, match="raised before"):
        gi.update(_camera(), gbuffer=_flat_gbuffer())
    gi.close()  # already raised: close does not raise again
    gi.close()


def test_worker_error_surfaces_in_wait_and_in_close():
    for where in ("wait", "close"):
        gi = clipgi.GI(_room(), "low", async_update=True, **SMALL)

        def boom(camera, gbuffer=None):
            raise ValueError("boom in the worker")

        gi._async.engine.update = boom
        gi.update(_camera(), gbuffer=_flat_gbuffer())
        if where == "close":  # close before the worker took the request would end it unrun: let it fail first
            gi._async._thread.join(WAIT_S)
        with pytest.raises(RuntimeError, match="boom in the worker") as info:
            gi.wait(timeout=WAIT_S) if where == "wait" else gi.close()
        assert isinstance(info.value.__cause__, ValueError)
        gi.close()
        assert not gi._async._thread.is_alive()


def test_close_and_with_join_the_worker_and_a_second_close_is_harmless():
    with clipgi.GI(_room(), "low", async_update=True, **SMALL) as gi:
        t = gi._async._thread
        assert t.is_alive() and t.name == "clipgi-gi-update"
    assert not t.is_alive()
    gi.close()
    with pytest.raises(RuntimeError, match="closed"):
        gi.update(_camera(), gbuffer=_flat_gbuffer())
    assert gi.wait(timeout=WAIT_S) is True  # closed, nothing left: returns at once


def test_close_during_an_update_lets_it_finish_then_joins():
    gi = clipgi.GI(_room(), "low", async_update=True, **SMALL)
    w = gi._async._worker
    entered, finished = threading.Event(), []

    def held(camera, gbuffer=None):
        entered.set()
        with w.cv:
            assert w.cv.wait_for(lambda: w.closed, WAIT_S)  # held until close() asks the worker to stop
        finished.append(True)
        return clipgi.gi.FrameStats()

    gi._async.engine.update = held
    gi.update(_camera(), gbuffer=_flat_gbuffer())
    assert entered.wait(WAIT_S)  # the worker is inside the update (closing before it took it would drop it)
    gi.update(_camera(), gbuffer=_flat_gbuffer())  # pending: dropped by close
    gi.close()
    assert finished == [True] and not w.thread.is_alive()
    assert gi.wait(timeout=WAIT_S) is False  # a request was left when it closed, and wait does not hang


def test_an_exception_in_the_with_block_joins_the_worker_and_is_not_replaced():
    def boom(camera, gbuffer=None):
        raise ValueError("boom in the worker")

    with pytest.raises(KeyError, match="the body's"), clipgi.GI(_room(), "low", async_update=True, **SMALL) as gi:
        t = gi._async._thread
        gi._async.engine.update = boom
        gi.update(_camera(), gbuffer=_flat_gbuffer())
        t.join(WAIT_S)
        raise KeyError("the body's")
    assert not t.is_alive()


def test_a_gi_dropped_without_close_is_collected_and_joins_its_worker():
    gi = clipgi.GI(_room(), "low", async_update=True, **SMALL)
    gi.update(_camera(), gbuffer=_flat_gbuffer())
    assert gi.wait(timeout=WAIT_S)
    t = gi._async._thread
    ref = weakref.ref(gi)
    del gi
    gc.collect()
    assert ref() is None  # the worker thread holds no reference to the caller's GI
    assert not t.is_alive()  # its finalizer stopped and joined the worker


def test_sync_mode_helpers():
    plain = clipgi.GI(_room(), "low", **SMALL)
    assert plain.wait() is True
    plain.close()
    plain.close()
