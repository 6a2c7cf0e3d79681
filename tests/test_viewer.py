"""The viewer (clipgi view, issue 15): the window session (tests/viewer_window.py, in its own process under a
display: an Xvfb started here when DISPLAY is unset), the CLI's one-line errors, the fly camera's arithmetic and
the Jupyter image.
"""

from __future__ import annotations

import io
import os
import select
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import clipgi
from clipgi.viewer.camera import FlyCamera

HERE = Path(__file__).resolve().parent
XVFB_START_LIMIT_S = 120  # a liveness bound for Xvfb to say it is ready (it takes well under a second)


def _viewer_deps():
    for mod in ("glfw", "imgui_bundle", "OpenGL"):
        try:
            __import__(mod)
        except Exception as e:  # noqa: BLE001
            return f"{mod} not importable ({e}): pip install -e '.[viewer]'"
    return None


@pytest.fixture(scope="module")
def display():
    """A display for glfw: $DISPLAY, or an Xvfb started for this module."""
    if os.environ.get("DISPLAY"):
        yield os.environ["DISPLAY"]
        return
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        pytest.skip("no DISPLAY and no Xvfb (apt-get install xvfb)")
    # -displayfd: Xvfb picks a free display itself and writes its number once it accepts connections (no
    # guessed number that another Xvfb may hold, no sleep that a busy host may outlast)
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen(
        [xvfb, "-displayfd", str(write_fd), "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        pass_fds=(write_fd,),
    )
    os.close(write_fd)
    with os.fdopen(read_fd) as ready:  # until Xvfb is ready ("" when it exits without starting)
        line = ready.readline().strip() if select.select([ready], [], [], XVFB_START_LIMIT_S)[0] else ""
    if not line.isdigit():
        proc.kill()
        proc.wait(10)
        pytest.skip("Xvfb did not start")
    num = f":{line}"
    os.environ["DISPLAY"] = num
    try:
        yield num
    finally:
        del os.environ["DISPLAY"]
        proc.terminate()
        proc.wait(10)


def _python(args, env):
    """Run ``python *args`` in a fresh interpreter (captured text, no raise on failure)."""
    return subprocess.run([sys.executable, *args], check=False, capture_output=True, text=True, env=env, timeout=120)


def _cli(args, env):
    return _python(["-c", "import sys; from clipgi.cli import main; sys.exit(main(sys.argv[1:]))", *args], env)


def _env(**changes):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(Path(clipgi.__file__).parents[1]) + os.pathsep + env.get("PYTHONPATH", "")
    for k, val in changes.items():
        if val is None:
            env.pop(k, None)
        else:
            env[k] = val
    return env


def test_cli_view_without_a_display_says_so_in_one_line():
    r = _cli(["view", "--builtin", "village"], _env(DISPLAY=None, WAYLAND_DISPLAY=None))
    print(r.stderr)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("clipgi: error: clipgi view needs")
    assert ("display" in lines[0] and "xvfb-run" in lines[0]) or "pip install" in lines[0]


def test_cli_view_without_glfw_says_what_to_install(tmp_path):
    (tmp_path / "glfw.py").write_text("raise ImportError('no glfw here')\n")  # shadows the real one
    env = _env()
    env["PYTHONPATH"] = str(tmp_path) + os.pathsep + env["PYTHONPATH"]
    r = _cli(["view", "--builtin", "village"], env)
    print(r.stderr)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "glfw" in lines[0] and "pip install -e '.[viewer]'" in lines[0]


def test_fly_camera_moves_bookmarks_and_teleports():
    cam = clipgi.Camera((0, 2, 10), (0, 2, 0))
    fly = FlyCamera.from_camera(cam, speed=2.0)
    assert np.allclose(fly.forward, (0, 0, -1), atol=1e-9)
    fly.move(1.0, forward=1.0)
    assert np.allclose(fly.position, (0, 2, 8))
    fly.move(0.5, right=1.0, fast=True)
    assert np.allclose(fly.position, (4, 2, 8))
    fly.save_bookmark(3)
    fly.look(600, 0)  # 90 degrees right: now looking along +X
    assert np.allclose(fly.forward, (1, 0, 0), atol=1e-9)
    fly.scroll(2)
    assert fly.speed == pytest.approx(2.0 * 1.25**2)
    fly.teleport((20, 0, 8), normal=(0, 1, 0))  # onto the ground: eye height above, a step back
    assert np.allclose(fly.position, (18, 1.7, 8))
    assert (
        fly.recall_bookmark(3)
        and np.allclose(fly.position, (4, 2, 8))
        and np.allclose(fly.forward, (0, 0, -1))
    )
    assert not fly.recall_bookmark(9)
    c = fly.camera(64, 36)
    assert (c.width, c.height) == (64, 36) and np.allclose(c.forward, (0, 0, -1))


def test_image_repr_png_is_the_tonemapped_srgb():
    from PIL import Image as PILImage

    from clipgi.render import tonemap

    rng = np.random.default_rng(0)
    radiance = (rng.random((12, 20, 3)) * 3).astype(np.float32)
    img = clipgi.show(radiance)
    png = img._repr_png_()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    decoded = np.asarray(PILImage.open(io.BytesIO(png)).convert("RGB"))
    assert decoded.shape == (12, 20, 3)
    assert np.array_equal(decoded, tonemap(radiance))
    fixed = clipgi.Image(radiance, exposure=-1.0)
    assert np.array_equal(
        np.asarray(PILImage.open(io.BytesIO(fixed._repr_png_())).convert("RGB")), tonemap(radiance, -1.0)
    )
    assert "20x12" in repr(fixed)
    with pytest.raises(ValueError):
        clipgi.Image(np.zeros((4, 4)))


def test_cli_view_without_opengl_33_says_so_in_one_line(display):
    if _viewer_deps():
        pytest.skip(_viewer_deps())
    code = (
        "import sys, glfw; glfw.create_window = lambda *a, **k: None; from clipgi.cli import main; "
        "sys.exit(main(['view', '--builtin', 'village']))"
    )
    r = _python(["-c", code], _env(DISPLAY=display))
    print(r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(lines) == 1 and "OpenGL 3.3" in lines[0]


def test_the_window_session_in_its_own_process(display):
    """tests/viewer_window.py (fly, bookmarks, blow up a wall, build, light, every debug view, day and night,
    panels, settings, video, F12, the glfw callbacks) in a fresh interpreter: see its docstring for why."""
    reason = _viewer_deps()
    if reason:
        pytest.skip(reason)
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            str(HERE / "viewer_window.py"),
            "-q",
            "-s",
            "-p",
            "no:cacheprovider",
        ],
        check=False,
        capture_output=True,
        text=True,
        env=_env(DISPLAY=display),
        timeout=1800,
    )
    print(r.stdout[-6000:], r.stderr[-3000:])
    assert r.returncode == 0, r.stdout[-3000:]
    assert " passed" in r.stdout and "skipped" not in r.stdout.splitlines()[-1]


def test_a_process_holding_an_egl_context_gets_a_clear_error_not_an_abort(display):
    if _viewer_deps():
        pytest.skip(_viewer_deps())
    code = (
        "import os, moderngl\n"
        "ctx = moderngl.create_standalone_context(backend='egl')\n"
        f"os.environ['DISPLAY'] = {display!r}\n"
        "import clipgi\n"
        "from clipgi.viewer import Viewer, ViewerOptions, ViewerUnavailable\n"
        "try:\n"
        "    Viewer(clipgi.scenes.cornell_box(), ViewerOptions(width=64, height=36))\n"
        "except ViewerUnavailable as e:\n"
        "    print('unavailable:', e)\n"
    )
    r = _python(["-c", code], _env(DISPLAY=None))
    if "EGL" in r.stderr and "unavailable" not in r.stdout:
        pytest.skip(f"no EGL here: {r.stderr[-300:]}")
    assert r.returncode == 0, r.stderr[-2000:]
    assert (
        "unavailable: clipgi view cannot open its window in a process that holds a headless (EGL)" in r.stdout
    )
