"""The viewer's window session (clipgi view, issue 15), run by tests/test_viewer.py in a process of its own.

Not collected by a plain ``pytest`` (the name does not start with test_): the session's GL state must not meet
the EGL context the rest of the suite keeps current (conftest.gl_context) -- making the window's GLX context
current on a thread that holds an EGL one aborts the process (X_GLXMakeCurrent BadAccess). Run it alone with
``DISPLAY=:99 pytest tests/viewer_window.py``.

The session opens the village at 320x180, low quality, async GI, and drives it through Viewer.step / press /
click / set_* (no real input, no timing: fixed camera time step, the async worker waited for after each
update). Every screenshot must be neither black nor uniform; blowing up house 0's walls must change the image
where they were much more than elsewhere.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import clipgi

SIZE = (320, 180)
GALLERY = os.environ.get("CLIPGI_VIEWER_GALLERY")  # a folder: also save the screenshots there


@pytest.fixture(scope="module")
def viewer():
    if not os.environ.get("DISPLAY"):
        pytest.skip("no DISPLAY (tests/test_viewer.py runs this file under an Xvfb of its own)")
    from clipgi.viewer import Viewer, ViewerOptions, ViewerUnavailable

    scene = clipgi.scenes.village()
    try:
        v = Viewer(
            scene,
            ViewerOptions(
                width=SIZE[0], height=SIZE[1], quality="low", async_gi=True, render_scale=1.0, fixed_dt=1 / 30
            ),
        )
    except ViewerUnavailable as e:
        pytest.skip(str(e))
    yield v
    v.close()


def _check_image(img: np.ndarray, name: str):
    a = np.asarray(img, np.float64)
    assert a.ndim == 3 and a.shape[2] == 3, name
    assert a.mean() > 8.0, f"{name}: black (mean {a.mean():.1f})"
    assert a.std() > 6.0, f"{name}: uniform (std {a.std():.1f})"
    # and not a single flat colour over most of the frame
    q = (a // 8).astype(np.int64)
    codes = q[..., 0] * 1024 + q[..., 1] * 32 + q[..., 2]
    assert np.unique(codes).size > 4, f"{name}: only {np.unique(codes).size} colours"


def _shot(v, tmp_path, name, shots):
    path = v.screenshot(tmp_path / f"{name}.png")
    from PIL import Image

    img = np.asarray(Image.open(path).convert("RGB"))
    _check_image(img, name)
    shots[name] = img
    if GALLERY:
        v.screenshot(Path(GALLERY) / f"{name}.png")
    return img


def test_scripted_session_flies_changes_the_hour_blows_up_a_wall_and_shows_every_debug_view(viewer, tmp_path):
    v = viewer
    shots: dict[str, np.ndarray] = {}
    v.step(2, wait_gi=True)  # first frame: teleport init in the worker
    _shot(v, tmp_path, "day", shots)

    # fly: W held for 10 frames moves the camera forward and changes the picture
    start = v.fly.position.copy()
    v.press("w", frames=10)
    v.step(10, wait_gi=True)
    moved = float(np.linalg.norm(v.fly.position - start))
    assert moved > 1.0, moved
    assert v.gi.stats.frame >= 5  # the async GI kept updating
    flown = _shot(v, tmp_path, "flown", shots)
    assert np.abs(flown.astype(float) - shots["day"].astype(float)).mean() > 2.0

    # bookmarks: ctrl+1 saves, flying away and pressing 1 comes back
    v.press("ctrl+1")
    saved = v.fly.position.copy()
    v.press("shift+s", frames=3)
    v.step(3, wait_gi=True)
    assert np.linalg.norm(v.fly.position - saved) > 0.5
    v.press("1")
    assert np.allclose(v.fly.position, saved)
    v.step(2, wait_gi=True)

    # blow up house 0's walls (the mesh under the cursor), fixed exposure so only the scene changes
    walls = v.scene.metadata["houses"][0]["mesh_ids"]["walls"]
    oid = v.frame.gbuffer.object_id
    ys, xs = np.nonzero(oid == walls)
    assert len(xs) > 50, "house 0's walls should be in view"
    where = oid == walls
    k = len(xs) // 2
    v.auto_exposure = False
    v.step(1, wait_gi=True)
    before = _shot(v, tmp_path, "before_blow_up", shots)
    v.tool = "blow up"
    assert v.click(xs[k] + 0.5, ys[k] + 0.5) == ("removed", walls)
    assert walls not in v.scene.meshes
    v.step(4, wait_gi=True)
    after = _shot(v, tmp_path, "after_blow_up", shots)
    diff = np.abs(after.astype(float) - before.astype(float)).mean(axis=2)
    inside, outside = diff[where].mean(), diff[~where].mean()
    print(f"blow-up: mean |change| where the walls were {inside:.1f}, elsewhere {outside:.1f} (0-255 sRGB)")
    assert inside > 10.0 and inside > 4.0 * outside, (inside, outside)
    v.auto_exposure = True

    # teleport: a click on the ground puts the camera at eye height above a point just short of it
    keep = v.fly.position.copy(), v.fly.yaw, v.fly.pitch
    gb = v.frame.gbuffer
    gx, gy = SIZE[0] // 2, int(SIZE[1] * 0.9)
    assert gb.object_id[gy, gx] >= 0
    p = gb.position[gy, gx].astype(float)
    assert v.click(gx + 0.5, gy + 0.5, tool="teleport")[0] == "teleport"
    assert float(np.linalg.norm(v.fly.position - p)) < 3.0 < float(np.linalg.norm(keep[0] - p))
    v.fly.position, v.fly.yaw, v.fly.pitch = keep
    v.step(1, wait_gi=True)

    # build a wall and place a light where we click (the middle of the frame holds ground or a house)
    cx, cy = SIZE[0] / 2, SIZE[1] * 0.7
    built = v.click(cx, cy, tool="build")
    assert built is not None and built[0] == "built" and built[1] in v.scene.meshes
    light = v.click(cx, cy, tool="light")
    assert light is not None and light[1] in v.scene.point_lights
    v.step(2, wait_gi=True)

    # every debug view
    views = [
        ("voxels", dict(cascade=0, channel="lit")),
        ("voxels", dict(cascade=1, channel="alpha")),
        ("probes", dict(cascade=0, colour="irradiance")),
        ("probes", dict(cascade=0, colour="weight")),
        ("probes", dict(cascade=0, colour="queue")),
        ("cascades", {}),
        ("feedback", {}),
    ]
    views += [
        ("gbuffer", dict(channel=c))
        for c in ("albedo", "normal", "depth", "position", "direct", "indirect", "object_id")
    ]
    for view, params in views:
        v.set_view(view, **params)
        v.step(1, wait_gi=True)
        name = "view_" + "_".join([view] + [str(x) for x in params.values()])
        _shot(v, tmp_path, name, shots)
    v.set_view("lit")

    # the hour: night darkens the frame (the sun becomes a dim moon; exposure gains at most a few stops)
    day_mean = v.shown.astype(float).mean()
    v.set_hour(23.0)
    assert v.scene.sun.irradiance[0] < 1.0
    v.step(8, wait_gi=True)
    night = _shot(v, tmp_path, "night", shots)
    print(f"mean sRGB day {day_mean:.1f}, night {night.mean():.1f}")
    assert night.mean() < day_mean - 5
    v.set_hour(15.0)

    # the window with its panels (ImGui drawn over the frame), and the stats it shows; every section and the
    # "advanced" fold open once, so every widget is drawn (with each debug view's own controls)
    v.ui_open_all = True
    for view in ("voxels", "probes", "gbuffer", "lit"):
        v.set_view(view)
        v.step(1, wait_gi=True)
    v.ui_open_all = False
    v.step(1, wait_gi=True)
    v.screenshot(tmp_path / "ui.png", ui=True)
    from PIL import Image

    ui = np.asarray(Image.open(tmp_path / "ui.png").convert("RGB"))
    assert ui.shape == (SIZE[1], SIZE[0], 3)
    _check_image(ui, "ui")
    # counts, not timings: every wait_gi step above installs one GI update
    assert len(v.history["frame_ms"]) > 20 and v.gi_updates_seen > 10
    print(f"{len(shots)} screenshots; GI updates shown {v.gi_updates_seen}, frames {v.frames}")


def test_settings_rebuild_the_gi(viewer):
    v = viewer
    old = v.gi
    v.set_config("feedback_pixels", 2048)
    assert v.gi is not old and v.gi.config.feedback_pixels == 2048
    v.set_config("trace", "nonsense")  # rejected, the old setting stays
    assert v.gi.config.trace == "voxels"
    v.set_feedback(False)
    assert v.gi.config.feedback is False
    v.set_async(False)
    v.step(1)
    assert v.gi._async is None and v.gi.stats.frame == 0
    v.set_async(True)
    v.set_feedback(True)
    v.set_config("feedback_pixels", clipgi.preset("low").feedback_pixels)
    assert v.overrides == {"frame_pipeline": "gpu"}  # the viewer's default; the presets' is "numpy"
    v.set_config("frame_pipeline", "numpy")  # the NumPy pipeline: its g-buffer is shared with the GI update
    v.step(2, wait_gi=True)
    assert v.pipeline.name == "numpy" and v.overrides == {}
    _check_image(v.shown, "numpy pipeline")
    v.set_config("frame_pipeline", "gpu")
    v.step(1, wait_gi=True)
    assert v.pipeline.name == "gpu"


def test_record_video_and_f12_screenshot(viewer, tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    import imageio.v2 as iio

    v = viewer
    v.options.screenshot_dir = str(tmp_path)
    v.start_recording(tmp_path / "fly.mp4")
    v.press("d", frames=4)
    v.step(4, wait_gi=True)
    v.press("f12")
    v.step(1)
    v.stop_recording()
    frames = iio.mimread(tmp_path / "fly.mp4", memtest=False)
    assert len(frames) == 5 and frames[0].shape[:2] == (v.render_size()[1], v.render_size()[0])
    pngs = list(tmp_path.glob("clipgi-*.png"))
    assert len(pngs) == 1
    from PIL import Image

    _check_image(np.asarray(Image.open(pngs[0]).convert("RGB")), "f12")


def test_glfw_input_callbacks_fly_look_and_scroll(viewer):
    """The real input path: the callbacks glfw calls, fed synthetic events."""
    import glfw

    v, cb, win = viewer, viewer._callbacks, viewer.window
    v.show_ui = False  # no panel under the cursor to capture the mouse
    v.step(1)
    pos, yaw, speed = v.fly.position.copy(), v.fly.yaw, v.fly.speed
    cb["key"](win, glfw.KEY_W, 0, glfw.PRESS, 0)
    v.step(3)
    cb["key"](win, glfw.KEY_W, 0, glfw.RELEASE, 0)
    assert float(np.dot(v.fly.position - pos, v.fly.forward)) > 0.1
    v.step(1)
    moved = v.fly.position.copy()
    v.step(2)
    assert np.allclose(v.fly.position, moved)  # released: it stops
    cb["mouse_button"](win, glfw.MOUSE_BUTTON_RIGHT, glfw.PRESS, 0)
    x, y = glfw.get_cursor_pos(win)
    cb["cursor"](win, x + 100.0, y)
    cb["mouse_button"](win, glfw.MOUSE_BUTTON_RIGHT, glfw.RELEASE, 0)
    assert (v.fly.yaw - yaw) % 360 == pytest.approx(15.0)
    cb["scroll"](win, 0.0, 1.0)
    assert v.fly.speed == pytest.approx(speed * 1.25)
    cb["key"](win, glfw.KEY_G, 0, glfw.PRESS, 0)
    assert v.gi_on is False
    cb["key"](win, glfw.KEY_G, 0, glfw.PRESS, 0)
    assert v.gi_on is True
    v.show_ui = True
