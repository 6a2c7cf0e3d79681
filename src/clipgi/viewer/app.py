"""The viewer window: glfw + moderngl (the window's own GL context) + Dear ImGui (imgui-bundle's glfw /
OpenGL3 backend), with a scriptable core.

    v = Viewer(clipgi.scenes.village(), ViewerOptions(width=320, height=180, quality="low"))
    v.step(5)                      # five frames: input, fly camera, render, GI update (async), UI, swap
    v.set_hour(19.5); v.press("w", frames=10); v.click(160, 90, tool="blow up")
    v.screenshot("shot.png")       # the frame as shown (view only; ui=True: the whole window)
    v.run()                        # the interactive loop until the window closes

Each frame (``step``): the fly camera moves by the held keys; :class:`FramePipeline` renders the frame with the
GI's newest finished state (the one place a faster pipeline plugs in); the same g-buffer is handed to
``gi.update`` (async: the worker takes it, ``update`` returns at once); the chosen debug view turns the frame
into the shown image, which is drawn as a texture on a full-screen quad under the ImGui panels.

Scripted use never depends on timing: ``ViewerOptions(fixed_dt=1/30)`` moves the camera by a fixed time step
per frame, and ``step(wait_gi=True)`` waits for the async worker after each update.

Scene edits wait for the async worker to finish its update first (it reads the scene while it works).
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..render.tonemap import auto_exposure, tonemap
from . import debug
from .camera import FlyCamera
from .daylight import Daylight
from .pipeline import pipeline_for

TOOLS = ("teleport", "blow up", "build", "light")
VIEWS = ("lit", "voxels", "probes", "cascades", "gbuffer", "feedback")
WALL_SIZE = (4.0, 3.0, 0.3)  # width, height, thickness (m) of a built wall
LIGHT_INTENSITY = (60.0, 45.0, 25.0)  # W/sr, warm
LIGHT_OFFSET = 0.6  # m off the clicked surface
HISTORY = 240  # frames kept for the frame-time graph
EXPOSURE_SMOOTHING = 0.15  # auto exposure moves this share toward the frame's value per frame
AUTO_EXPOSURE_MAX_GAIN = 5.5  # stops above the day auto exposure: night stays darker than day
RELIGHT_REINIT_RATIO = 4.0  # set_hour re-initializes the GI when the light changes more than this (see there)


class ViewerUnavailable(RuntimeError):
    """The viewer cannot start here; the message is one line saying what to install or do."""


@dataclass
class ViewerOptions:
    width: int = 1280
    height: int = 720
    quality: str = "low"
    async_gi: bool = True
    render_scale: float = 0.5  # the frame is rendered at this fraction of the window and scaled up
    visible: bool = True
    fixed_dt: float | None = None  # seconds per frame for the camera (scripted use); None: wall-clock
    record: str | None = None  # an .mp4 (or any imageio-ffmpeg format) to record the shown frames into
    record_fps: int = 30
    screenshot_dir: str = "."
    seed: int = 0
    pipeline: str = "gpu"  # GIConfig.frame_pipeline: "gpu" (lighting in the shader) or "numpy"
    hour: float | None = None  # start time of day; None: leave the scene's sun as it is
    shadow_cache: bool = True  # Renderer(shadow_cache=True): cascades re-rendered only when outgrown or changed
    overrides: dict = field(default_factory=dict)  # GIConfig fields


def _require():
    """Import glfw / imgui-bundle / PyOpenGL, or raise ViewerUnavailable with the one line to fix it."""
    import os
    import sys

    missing = []
    for mod, pkg in (("glfw", "glfw"), ("imgui_bundle", "imgui-bundle"), ("OpenGL", "PyOpenGL")):
        try:
            __import__(mod)
        except Exception:  # noqa: BLE001 -- a broken install is as missing as an absent one
            missing.append(pkg)
    if missing:
        raise ViewerUnavailable(
            f"clipgi view needs {', '.join(missing)}: pip install -e '.[viewer]' "
            f"(or pip install 'clipgi[viewer]')"
        )
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise ViewerUnavailable(
            "clipgi view needs a display: set DISPLAY or run under xvfb-run "
            "(e.g. xvfb-run -s '-screen 0 1920x1080x24' clipgi view --builtin village)"
        )


def _egl_context_current() -> bool:
    """Is an EGL context current on this thread? (A headless clipgi.Renderer / moderngl standalone EGL context:
    making the window's GLX context current next to it aborts the process with an X error.)"""
    import ctypes
    import ctypes.util

    try:
        lib = ctypes.CDLL(ctypes.util.find_library("EGL") or "libEGL.so.1", mode=ctypes.RTLD_GLOBAL)
        lib.eglGetCurrentContext.restype = ctypes.c_void_p
        return bool(lib.eglGetCurrentContext())
    except (OSError, AttributeError):
        return False


def _open_window(width: int, height: int, visible: bool, title: str):
    import sys

    import glfw

    if sys.platform.startswith("linux") and _egl_context_current():
        raise ViewerUnavailable(
            "clipgi view cannot open its window in a process that holds a headless (EGL) OpenGL context, "
            "e.g. a clipgi.Renderer made without DISPLAY: start the viewer in a fresh process"
        )

    glfw.set_error_callback(None)
    if not glfw.init():
        raise ViewerUnavailable(
            "clipgi view could not open the display (glfw.init failed): check DISPLAY, or run under xvfb-run"
        )
    for hint, value in (
        (glfw.CONTEXT_VERSION_MAJOR, 3),
        (glfw.CONTEXT_VERSION_MINOR, 3),
        (glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE),
        (glfw.OPENGL_FORWARD_COMPAT, True),
        (glfw.VISIBLE, bool(visible)),
    ):
        glfw.window_hint(hint, value)
    window = glfw.create_window(int(width), int(height), title, None, None)
    if not window:
        glfw.terminate()
        raise ViewerUnavailable(
            "clipgi view needs OpenGL 3.3: install Mesa's GL drivers "
            "(apt-get install libgl1-mesa-dri libglx-mesa0) or a GPU driver"
        )
    glfw.make_context_current(window)
    glfw.swap_interval(0)
    return window


QUAD_VS = """
#version 330
in vec2 in_pos;
out vec2 v_uv;
void main() { v_uv = vec2(in_pos.x * 0.5 + 0.5, 0.5 - in_pos.y * 0.5); gl_Position = vec4(in_pos, 0.0, 1.0); }
"""
QUAD_FS = """
#version 330
uniform sampler2D image;
in vec2 v_uv;
out vec4 color;
void main() { color = vec4(texture(image, v_uv).rgb, 1.0); }
"""

GLFW_NAMES = None  # glfw key code -> our key name (filled on first use)


def _key_names():
    global GLFW_NAMES
    if GLFW_NAMES is None:
        import glfw

        names = {getattr(glfw, f"KEY_{c}"): c.lower() for c in "ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789"}
        names.update(
            {
                glfw.KEY_F12: "f12",
                glfw.KEY_ESCAPE: "escape",
                glfw.KEY_TAB: "tab",
                glfw.KEY_LEFT_SHIFT: "shift",
                glfw.KEY_RIGHT_SHIFT: "shift",
                glfw.KEY_SPACE: "space",
                glfw.KEY_F1: "f1",
            }
        )
        GLFW_NAMES = names
    return GLFW_NAMES


class Viewer:
    """See the module docstring. ``scene``: a clipgi.Scene (its ``camera`` is the start view, if any)."""

    def __init__(self, scene, options: ViewerOptions | None = None):
        _require()
        import glfw
        import moderngl
        from imgui_bundle import imgui
        from imgui_bundle.python_backends.glfw_backend import GlfwRenderer

        from ..render import Renderer

        self.options = o = options or ViewerOptions()
        self.scene = scene
        self.window = _open_window(o.width, o.height, o.visible, f"clipgi - {scene.name}")
        self.ctx = moderngl.create_context()
        if self.ctx.version_code < 330:
            raise ViewerUnavailable(
                f"clipgi view needs OpenGL 3.3, this display gives {self.ctx.version_code}"
            )
        self.renderer = Renderer(context=self.ctx, shadow_cache=self.options.shadow_cache)
        self._pipelines = {}
        self._quad_prog = self.ctx.program(vertex_shader=QUAD_VS, fragment_shader=QUAD_FS)
        vbo = self.ctx.buffer(np.array([-1, -1, 1, -1, -1, 1, 1, 1], np.float32).tobytes())
        self._quad = self.ctx.vertex_array(self._quad_prog, [(vbo, "2f", "in_pos")])
        self._texture = None
        imgui.create_context()
        imgui.get_io().set_ini_filename("")  # no imgui.ini written next to the user's files
        self._imgui = GlfwRenderer(self.window, attach_callbacks=False)
        self._attach_callbacks(glfw)

        # state the panels edit
        if scene.camera is not None:
            self.fly = FlyCamera.from_camera(scene.camera)
        else:
            from ..scene.defaults import default_camera

            self.fly = FlyCamera.from_camera(default_camera(scene, o.width, o.height))
        lo, hi = scene.bounds
        self.fly.speed = float(np.clip(np.max(hi - lo) / 25.0, 0.05, 20.0))  # crosses the scene in ~25 s
        self.daylight = Daylight.of_scene(scene)
        self.hour = 15.0 if o.hour is None else float(o.hour)
        if o.hour is not None:
            self.daylight.apply(scene, self.hour)
        self.quality = o.quality
        self.overrides = dict(o.overrides)
        if o.pipeline != "numpy":  # the preset's frame_pipeline is "numpy"
            self.overrides.setdefault("frame_pipeline", o.pipeline)
        self.async_gi = bool(o.async_gi)
        self.gi_on = True
        self.view = "lit"
        self.voxel_cascade, self.voxel_channel = 0, "lit"
        self.probe_cascade, self.probe_colour = 0, "irradiance"
        self.gbuffer_channel = "albedo"
        self.tool = "teleport"
        self.show_ui = True
        self.ui_open_all = False  # every panel section and fold open (tests)
        self.auto_exposure = True
        self.exposure = 0.0
        self._day_exposure = None
        self.edits: list[tuple[str, int]] = []  # (what, object id)
        self.messages: deque = deque(maxlen=6)
        self.history = {
            k: deque(maxlen=HISTORY)
            for k in ("frame_ms", "render_ms", "movement", "feedback", "irradiance_update", "gbuffer")
        }
        self.frames = 0
        self.gi_updates_seen = 0
        self._last_gi_frame = -1
        self._held: dict[str, int] = {}  # scripted holds: key -> frames left
        self._keys_down: set[str] = set()  # real keyboard
        self._mouse_look = None
        self._shift = False
        self._pending_screenshot = False
        self._t_last = time.perf_counter()
        self._fps = deque(maxlen=60)  # times of the last frames shown
        self._gi_times = deque(maxlen=30)  # times a new GI update was installed
        self.frame = None  # the last pipeline Frame
        self.shown = None  # the last shown image (uint8, render size)
        self._writer = None
        if o.record:
            self.start_recording(o.record)
        self.gi = None
        self.rebuild_gi()

    # -- GI ------------------------------------------------------------------------------------------
    def rebuild_gi(self):
        """(Re)create the GI from quality, overrides and async: after a preset or config change."""
        from ..gi import GI

        if self.gi is not None:
            self.gi.close()
        self.gi = GI(
            self.scene,
            self.quality,
            self.options.seed,
            renderer=self.renderer,
            async_update=self.async_gi,
            **self.overrides,
        )
        self._last_gi_frame = -1
        self._gi_light = self._light_level()
        self.say(
            f"GI: {self.quality}, async {'on' if self.async_gi else 'off'}"
            + (f", {len(self.overrides)} override(s)" if self.overrides else "")
        )

    def set_quality(self, quality: str):
        if quality != self.quality:
            self.quality = quality
            self.rebuild_gi()

    def set_async(self, on: bool):
        if bool(on) != self.async_gi:
            self.async_gi = bool(on)
            self.rebuild_gi()

    def set_config(self, name: str, value):
        """Override one GIConfig field (a value equal to the preset's drops the override) and rebuild."""
        from ..config import preset

        base = getattr(preset(self.quality), name)
        cur = self.overrides.get(name, base)
        if value == cur:
            return
        if value == base:
            self.overrides.pop(name, None)
        else:
            self.overrides[name] = value
        try:
            self.rebuild_gi()
        except ValueError as e:  # an invalid combination: keep the old setting
            self.say(f"rejected {name}={value!r}: {e}")
            if cur == base:
                self.overrides.pop(name, None)
            else:
                self.overrides[name] = cur
            self.rebuild_gi()

    def set_feedback(self, on: bool):
        self.set_config("feedback", bool(on))

    def _settle(self):
        """Let the async worker finish before the scene changes under it."""
        if self.gi is not None:
            self.gi.wait()

    # -- time of day and edits ------------------------------------------------------------------------
    def _light_level(self) -> float:
        """Sun irradiance + pi x sky radiance (mean of RGB), W/m^2: how much light the scene has."""
        sun = float(np.mean(self.scene.sun.irradiance)) if self.scene.sun is not None else 0.0
        return sun + math.pi * float(np.mean(self.scene.sky.mean_radiance))

    def set_hour(self, hour: float):
        """Time of day 0..24 h (clipgi.viewer.daylight). When the scene's light changes by more than
        RELIGHT_REINIT_RATIO since the GI was built (dusk to night), the GI is re-initialized: after a light
        change the GI keeps the probes' old values and re-traces them a queue at a time (about 100 of the
        393k probes a frame at low), so a day-to-night change would take minutes to show."""
        self._settle()
        self.hour = float(hour) % 24.0
        info = self.daylight.apply(self.scene, self.hour)
        self.say(f"{self.hour:05.2f} h: {info['light']} at {info['elevation_deg']:.1f} deg")
        level = self._light_level()
        ratio = max(level, 1e-6) / max(self._gi_light, 1e-6)
        if max(ratio, 1.0 / ratio) > RELIGHT_REINIT_RATIO:
            self.rebuild_gi()
            self.say("large change of light: GI re-initialized")

    @property
    def pipeline(self):
        """The frame pipeline of the GI's config.frame_pipeline (clipgi.viewer.pipeline)."""
        name = self.gi.config.frame_pipeline
        if name not in self._pipelines:
            self._pipelines[name] = pipeline_for(name, self.renderer)
        return self._pipelines[name]

    def pick(self, x: float, y: float):
        """(object id, world position, normal) of the surface under window pixel (x, y), or None."""
        if self.frame is None:
            return None
        gb = self.frame.gbuffer
        h, w = gb.shape
        px = int(min(max(x * w / self.options.width, 0), w - 1))
        py = int(min(max(y * h / self.options.height, 0), h - 1))
        oid = int(gb.object_id[py, px])
        if oid < 0:
            return None
        return oid, gb.world_position([py * w + px])[0], gb.normal[py, px].astype(np.float64)

    def click(self, x: float, y: float, tool: str | None = None):
        """Apply a tool (default: the selected one) at window pixel (x, y). Returns what it did, or None."""
        tool = tool or self.tool
        hit = self.pick(x, y)
        if hit is None:
            self.say(f"{tool}: nothing under the cursor")
            return None
        oid, p, n = hit
        if tool == "teleport":
            self.fly.teleport(p, n)
            return ("teleport", p)
        if tool == "blow up":
            return self.blow_up(oid)
        if tool == "build":
            return self.build_wall(p)
        if tool == "light":
            return self.place_light(p + n * LIGHT_OFFSET)
        raise ValueError(f"unknown tool {tool!r}; choose one of {TOOLS}")

    def blow_up(self, object_id: int):
        if object_id in self.scene.heightmaps:
            self.say("blow up: the terrain stays")
            return None
        self._settle()
        sc = self.scene
        mesh = sc.meshes.get(object_id) or (
            sc.meshes.get(sc.instances[object_id].mesh_id) if object_id in sc.instances else None
        )
        sc.remove(object_id)  # a mesh takes its instances with it (the first fence post takes every post)
        self.edits.append(("removed", object_id))
        self.say(f"blew up object {object_id}" + (f" ({mesh.name})" if mesh is not None else ""))
        return ("removed", object_id)

    def build_wall(self, point):
        from ..scenes import shapes

        w, h, t = WALL_SIZE
        f = self.fly.forward
        yaw = math.degrees(math.atan2(f[0], f[2]))  # the wall faces the camera
        part = shapes.box((-w / 2, 0.0, -t / 2), (w / 2, h, t / 2)).transformed(
            shapes.translate(np.asarray(point, float) - np.array([0.0, 0.1, 0.0])) @ shapes.rotate_y(yaw)
        )
        self._settle()
        oid = self.scene.add_mesh(
            part.vertices, part.faces, albedo=(0.55, 0.45, 0.35), normals=part.normals, name="built_wall"
        )
        self.edits.append(("built", oid))
        self.say(f"built wall {oid}")
        return ("built", oid)

    def place_light(self, position):
        self._settle()
        oid = self.scene.add_point_light(tuple(np.asarray(position, float)), LIGHT_INTENSITY)
        self.edits.append(("light", oid))
        self.say(f"placed point light {oid}")
        return ("light", oid)

    # -- views ---------------------------------------------------------------------------------------
    def set_view(self, view: str, **params):
        """view: one of VIEWS; params: cascade, channel (voxels: lit|alpha; gbuffer: debug.GBUFFER_CHANNELS),
        colour (probes: debug.PROBE_COLOURS)."""
        if view not in VIEWS:
            raise ValueError(f"unknown view {view!r}; choose one of {VIEWS}")
        self.view = view
        if view == "voxels":
            self.voxel_cascade = int(params.get("cascade", self.voxel_cascade))
            self.voxel_channel = params.get("channel", self.voxel_channel)
        elif view == "probes":
            self.probe_cascade = int(params.get("cascade", self.probe_cascade))
            self.probe_colour = params.get("colour", self.probe_colour)
        elif view == "gbuffer":
            self.gbuffer_channel = params.get("channel", self.gbuffer_channel)

    def _compose(self, frame, camera) -> np.ndarray:
        if self.auto_exposure:
            target = auto_exposure(frame.image, frame.mask)
            if self._day_exposure is None and self.scene.sun is not None and self.hour_is_day():
                self._day_exposure = target
            if self._day_exposure is not None:
                target = min(target, self._day_exposure + AUTO_EXPOSURE_MAX_GAIN)
            if self.frames == 0:
                self.exposure = target
            self.exposure += (target - self.exposure) * (1.0 if self.options.fixed_dt else EXPOSURE_SMOOTHING)
        lit = tonemap(frame.image, self.exposure)
        v = self.view
        if v == "lit":
            return lit
        gb = frame.gbuffer if v in ("probes", "cascades", "gbuffer", "feedback") else None
        if v == "voxels":
            return debug.voxel_view(self.gi, camera, self.voxel_cascade, self.voxel_channel, self.exposure)
        if v == "probes":
            return debug.probe_view(
                self.gi, camera, lit, gb, self.probe_cascade, self.probe_colour, self.exposure
            )
        if v == "cascades":
            return debug.cascade_view(self.gi, lit, gb)
        if v == "gbuffer":
            return debug.gbuffer_view(self.gi, gb, self.gbuffer_channel, self.exposure)
        if v == "feedback":
            return debug.feedback_view(self.gi, camera, lit, gb)
        raise ValueError(v)

    def hour_is_day(self) -> bool:
        return self.daylight.angles(self.hour)[0] > 0

    # -- input ---------------------------------------------------------------------------------------
    def say(self, text: str):
        self.messages.append(text)

    def press(self, key: str, frames: int = 1):
        """A key press as the keyboard would give it: movement keys (w a s d q e, 'shift+w') are held for
        ``frames`` frames; digits recall bookmarks, 'ctrl+N' saves one; f12 saves a screenshot; g toggles GI;
        tab the panels; escape closes."""
        key = key.lower()
        mods, _, base = key.rpartition("+")
        if base in "wasdqe" and len(base) == 1:
            self._held[key] = self._held.get(key, 0) + int(frames)
            return
        self._key_action(base, "ctrl" in mods)

    def _key_action(self, base: str, ctrl: bool):
        if base.isdigit() and base != "0":
            if ctrl:
                self.fly.save_bookmark(int(base))
                self.say(f"bookmark {base} saved")
            elif self.fly.recall_bookmark(int(base)):
                self.say(f"bookmark {base}")
        elif base == "f12":
            self._pending_screenshot = True
        elif base == "g":
            self.gi_on = not self.gi_on
        elif base in ("tab", "f1"):
            self.show_ui = not self.show_ui
        elif base == "escape":
            import glfw

            glfw.set_window_should_close(self.window, True)

    def _movement(self) -> tuple[float, float, float, bool]:
        f = r = u = 0.0
        fast = self._shift
        keys = set(self._keys_down)
        for k, n in list(self._held.items()):
            keys.add(k.rpartition("+")[2])
            fast |= "shift" in k
            if n <= 1:
                del self._held[k]
            else:
                self._held[k] = n - 1
        f += ("w" in keys) - ("s" in keys)
        r += ("d" in keys) - ("a" in keys)
        u += ("e" in keys) - ("q" in keys)
        return float(f), float(r), float(u), fast

    def _attach_callbacks(self, glfw):
        imp = self._imgui

        def on_key(window, key, scancode, action, mods):
            imp.keyboard_callback(window, key, scancode, action, mods)
            name = _key_names().get(key)
            if name is None:
                return
            if name == "shift":
                self._shift = action != glfw.RELEASE
                return
            if action == glfw.RELEASE:
                self._keys_down.discard(name)
                return
            from imgui_bundle import imgui

            if imgui.get_io().want_capture_keyboard or action != glfw.PRESS:
                return
            if name in "wasdqe" and len(name) == 1:
                self._keys_down.add(name)
            else:
                self._key_action(name, bool(mods & glfw.MOD_CONTROL))

        def on_mouse_button(window, button, action, mods):
            imp.mouse_button_callback(window, button, action, mods)
            from imgui_bundle import imgui

            if imgui.get_io().want_capture_mouse and action == glfw.PRESS:
                return
            x, y = glfw.get_cursor_pos(window)
            if button == glfw.MOUSE_BUTTON_RIGHT:
                self._mouse_look = (x, y) if action == glfw.PRESS else None
            elif button == glfw.MOUSE_BUTTON_LEFT and action == glfw.PRESS:
                self.click(x, y)

        def on_cursor(window, x, y):
            imp.mouse_callback(window, x, y)
            if self._mouse_look is not None:
                self.fly.look(x - self._mouse_look[0], y - self._mouse_look[1])
                self._mouse_look = (x, y)

        def on_scroll(window, dx, dy):
            imp.scroll_callback(window, dx, dy)
            from imgui_bundle import imgui

            if not imgui.get_io().want_capture_mouse:
                self.fly.scroll(dy)

        # kept for tests, which call them with synthetic events as glfw would
        self._callbacks = {
            "key": on_key,
            "mouse_button": on_mouse_button,
            "cursor": on_cursor,
            "scroll": on_scroll,
        }
        glfw.set_key_callback(self.window, on_key)
        glfw.set_mouse_button_callback(self.window, on_mouse_button)
        glfw.set_cursor_pos_callback(self.window, on_cursor)
        glfw.set_scroll_callback(self.window, on_scroll)
        glfw.set_char_callback(self.window, imp.char_callback)
        glfw.set_window_size_callback(self.window, self._on_resize)

    def _on_resize(self, window, width, height):
        self._imgui.resize_callback(window, width, height)
        if width > 0 and height > 0:
            self.options.width, self.options.height = int(width), int(height)

    # -- the frame -----------------------------------------------------------------------------------
    def render_size(self) -> tuple[int, int]:
        s = float(self.options.render_scale)
        w = max(16, int(round(self.options.width * s / 2)) * 2)  # even: video encoders want it
        h = max(16, int(round(self.options.height * s / 2)) * 2)
        return w, h

    def step(self, frames: int = 1, wait_gi: bool = False):
        """Run ``frames`` frames. wait_gi: after each GI update wait for the async worker (deterministic)."""
        for _ in range(int(frames)):
            self._step_once(wait_gi)
        return self

    def _step_once(self, wait_gi: bool):
        import glfw
        from imgui_bundle import imgui

        from . import panels

        t0 = time.perf_counter()
        dt = self.options.fixed_dt if self.options.fixed_dt else min(t0 - self._t_last, 0.25)
        self._t_last = t0
        glfw.poll_events()
        f, r, u, fast = self._movement()
        self.fly.move(dt, f, r, u, fast)
        camera = self.fly.camera(*self.render_size())

        pipeline = self.pipeline
        frame = pipeline.render(self.gi, camera, self.gi_on)
        if self.gi_on:
            self.gi.update(camera, gbuffer=frame.gi_gbuffer if pipeline.shares_gbuffer else None)
            if wait_gi:
                self.gi.wait()
        self.frame = frame
        self.camera = camera
        shown = self._compose(frame, camera)
        self.shown = shown

        self._draw_image(shown)
        err = (
            self.ctx.error
        )  # reads (and clears) glGetError: PyOpenGL in the ImGui backend raises on a stale one
        if err != "GL_NO_ERROR":
            self.say(f"GL: {err}")
        self._imgui.process_inputs()
        imgui.new_frame()
        if self.show_ui:
            panels.draw(self)
        imgui.render()
        self._imgui.render(imgui.get_draw_data())
        glfw.swap_buffers(self.window)

        if self._writer is not None:
            self._writer.append_data(shown)
        if self._pending_screenshot:
            self._pending_screenshot = False
            path = Path(self.options.screenshot_dir) / time.strftime("clipgi-%Y%m%d-%H%M%S.png")
            self.screenshot(path, ui=True)
            self.say(f"saved {path}")
        self._record_times(frame, t0)
        self.frames += 1

    def _draw_image(self, img: np.ndarray):
        import moderngl

        h, w = img.shape[:2]
        if self._texture is None or self._texture.size != (w, h):
            if self._texture is not None:
                self._texture.release()
            self._texture = self.ctx.texture((w, h), 3, dtype="f1")
            self._texture.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self._texture.write(np.ascontiguousarray(img).tobytes(), alignment=1)
        self.ctx.screen.use()
        fw, fh = self._framebuffer_size()
        self.ctx.viewport = (0, 0, fw, fh)
        self.ctx.disable(
            moderngl.DEPTH_TEST | moderngl.CULL_FACE | moderngl.BLEND
        )  # the renderer may leave them on
        self.ctx.clear(0.0, 0.0, 0.0)
        self._texture.use(0)
        self._quad_prog["image"].value = 0
        self._quad.render(mode=5)  # TRIANGLE_STRIP

    def _framebuffer_size(self):
        import glfw

        return glfw.get_framebuffer_size(self.window)

    def _record_times(self, frame, t0):
        h = self.history
        now = time.perf_counter()
        h["frame_ms"].append((now - t0) * 1e3)
        h["render_ms"].append(frame.ms)
        self._fps.append(now)
        st = self.gi.stats
        if self.gi_on and st.frame != self._last_gi_frame:  # a new GI update was installed
            self._last_gi_frame = st.frame
            self.gi_updates_seen += 1
            self._gi_times.append(now)
            for k in ("movement", "feedback", "irradiance_update", "gbuffer"):
                h[k].append(float(st.ms.get(k, 0.0)))

    @staticmethod
    def _rate(t) -> float:
        return (len(t) - 1) / (t[-1] - t[0]) if len(t) > 1 and t[-1] > t[0] else 0.0

    @property
    def display_fps(self) -> float:
        """Frames shown per second (the last 60)."""
        return self._rate(self._fps)

    @property
    def gi_fps(self) -> float:
        """New GI states shown per second (the last 30 installs)."""
        return self._rate(self._gi_times)

    # -- output --------------------------------------------------------------------------------------
    def screenshot(self, path, ui: bool = False) -> Path:
        """Save the shown frame as PNG: the view at render size, or (ui=True) the whole window with panels."""
        from PIL import Image as PILImage

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        if ui:
            fw, fh = self._framebuffer_size()
            data = np.frombuffer(self.ctx.screen.read(viewport=(0, 0, fw, fh), components=3), np.uint8)
            img = data.reshape(fh, fw, 3)[::-1]
        else:
            img = self.shown
        if img is None:
            raise RuntimeError("no frame shown yet: call step() first")
        PILImage.fromarray(np.ascontiguousarray(img)).save(path, optimize=True)
        return path

    def start_recording(self, path):
        try:
            import imageio.v2 as iio
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ViewerUnavailable("--record needs imageio-ffmpeg: pip install -e '.[viewer]'") from None
        self._writer = iio.get_writer(str(path), fps=int(self.options.record_fps), macro_block_size=2)
        self.say(f"recording {path}")

    def stop_recording(self):
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def run(self) -> int:
        import glfw

        while not glfw.window_should_close(self.window):
            self._step_once(False)
        return 0

    def close(self):
        import glfw

        self.stop_recording()
        if self.gi is not None:
            self.gi.close()
            self.gi = None
        if self.window is not None:
            try:
                self._imgui._invalidate_device_objects()
            except Exception:  # noqa: BLE001 -- best effort at shutdown
                pass
            from imgui_bundle import imgui

            imgui.destroy_context()
            self.renderer.release()
            glfw.destroy_window(self.window)
            glfw.terminate()
            self.window = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
