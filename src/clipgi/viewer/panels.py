"""The viewer's ImGui panels. Every control calls a Viewer method (set_hour, set_quality, set_config,
set_view, ...), so scripts and tests drive the same code paths without the UI.

Panels: Lighting (time of day -> sun angles, sky), GI (preset, GI / async / feedback on-off, every GIConfig field
under "advanced"), Edit (tool: teleport / blow up / build / light; undo-free), View (debug views), Stats (frame
time graph and the GI's per-pass breakdown from gi.stats), and the controls.
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from ..config import PRESETS, GIConfig, preset
from . import debug

CONTROLS = (
    "WASD fly, Q/E down/up, shift faster, scroll: speed, right-drag: look",
    "left click: the tool (teleport, blow up, build, light)",
    "1-9 bookmark, ctrl+1-9 save one, G GI on/off, Tab panels, F12 screenshot, Esc quit",
)


def _combo(imgui, label, value, items):
    items = list(items)
    changed, idx = imgui.combo(label, items.index(value) if value in items else 0, items)
    return changed, items[idx]


def _open(imgui, v):
    """Viewer.ui_open_all: every header and fold open (tests draw every widget that way)."""
    if getattr(v, "ui_open_all", False):
        imgui.set_next_item_open(True)


def draw(v) -> None:
    from imgui_bundle import imgui

    imgui.set_next_window_pos(imgui.ImVec2(8, 8), imgui.Cond_.first_use_ever)
    imgui.set_next_window_size(imgui.ImVec2(330, 0), imgui.Cond_.first_use_ever)
    imgui.set_next_window_collapsed(v.options.width < 640, imgui.Cond_.first_use_ever)
    if getattr(v, "ui_open_all", False):
        imgui.set_next_window_collapsed(False, imgui.Cond_.always)
    imgui.begin("clipgi")
    fps = v.display_fps
    st = v.gi.stats
    imgui.text(f"{fps:5.1f} frames/s shown, GI {v.gi_fps:4.1f} updates/s (frame {st.frame})")
    imgui.text(f"speed {v.fly.speed:.1f} m/s   pos {np.round(v.fly.position, 1).tolist()}")

    _open(imgui, v)

    if imgui.collapsing_header("Lighting", imgui.TreeNodeFlags_.default_open):
        changed, hour = imgui.slider_float("time of day (h)", float(v.hour), 0.0, 24.0, "%.2f")
        if changed:
            v.set_hour(hour)
        el, az = v.daylight.angles(v.hour)
        imgui.text(f"sun elevation {el:.1f} deg, azimuth {az:.1f} deg")
        sky = getattr(v.scene.sky, "radiance", None)
        if sky is not None:
            imgui.text(f"sky radiance {tuple(round(float(x), 3) for x in sky)} W/(m^2 sr)")
        ch, v.auto_exposure = imgui.checkbox("auto exposure", v.auto_exposure)
        changed, e = imgui.slider_float("exposure (stops)", float(v.exposure), -12.0, 12.0, "%.2f")
        if changed:
            v.auto_exposure, v.exposure = False, e

    _open(imgui, v)

    if imgui.collapsing_header("GI", imgui.TreeNodeFlags_.default_open):
        changed, q = _combo(imgui, "quality", v.quality, PRESETS)
        if changed:
            v.set_quality(q)
        changed, fp = _combo(imgui, "frame pipeline", v.gi.config.frame_pipeline, ("gpu", "numpy"))
        if changed:
            v.set_config("frame_pipeline", fp)
        ch, on = imgui.checkbox("GI", v.gi_on)
        if ch:
            v.gi_on = on
        imgui.same_line()
        ch, on = imgui.checkbox("async", v.async_gi)
        if ch:
            v.set_async(on)
        imgui.same_line()
        ch, on = imgui.checkbox("feedback", bool(v.gi.config.feedback))
        if ch:
            v.set_feedback(on)
        _open(imgui, v)
        if imgui.tree_node("advanced (every GIConfig field; a change rebuilds the GI)"):
            _advanced(imgui, v)
            imgui.tree_pop()

    _open(imgui, v)

    if imgui.collapsing_header("Edit", imgui.TreeNodeFlags_.default_open):
        from .app import TOOLS

        for i, t in enumerate(TOOLS):
            if i:
                imgui.same_line()
            if imgui.radio_button(t, v.tool == t):
                v.tool = t
        imgui.text(f"{len(v.edits)} edit(s)")

    _open(imgui, v)

    if imgui.collapsing_header("View", imgui.TreeNodeFlags_.default_open):
        from .app import VIEWS

        ch, scale = imgui.slider_float("render scale", float(v.options.render_scale), 0.125, 1.0, "%.3f")
        if ch:
            v.options.render_scale = scale
        changed, view = _combo(imgui, "debug view", v.view, VIEWS)
        if changed:
            v.set_view(view)
        if v.view == "voxels":
            ch, c = imgui.slider_int("voxel cascade", v.voxel_cascade, 0, v.gi.voxels.cascades - 1)
            ch2, chan = _combo(imgui, "channel", v.voxel_channel, ("lit", "alpha"))
            if ch or ch2:
                v.set_view("voxels", cascade=c, channel=chan)
        elif v.view == "probes":
            ch, c = imgui.slider_int("probe cascade", v.probe_cascade, 0, v.gi.probes.clipmap.cascades - 1)
            ch2, col = _combo(imgui, "colour", v.probe_colour, debug.PROBE_COLOURS)
            if ch or ch2:
                v.set_view("probes", cascade=c, colour=col)
            if v.probe_colour == "queue":
                imgui.text("red initial, green intersecting, blue free (this frame)")
        elif v.view == "gbuffer":
            ch, chan = _combo(imgui, "channel", v.gbuffer_channel, debug.GBUFFER_CHANNELS)
            if ch:
                v.set_view("gbuffer", channel=chan)

    _open(imgui, v)

    if imgui.collapsing_header("Stats", imgui.TreeNodeFlags_.default_open):
        _stats(imgui, v)

    _open(imgui, v)

    if imgui.collapsing_header("Controls"):
        for line in CONTROLS:
            imgui.text_wrapped(line)
    for m in list(v.messages)[-3:]:
        imgui.text_disabled(m)
    imgui.end()


def _advanced(imgui, v) -> None:
    cfg = v.gi.config
    base = preset(v.quality)
    for f in fields(GIConfig):
        name, value = f.name, getattr(cfg, f.name)
        label = name + (" *" if value != getattr(base, name) else "")
        if isinstance(value, bool):
            ch, new = imgui.checkbox(label, value)
        elif isinstance(value, int):
            ch, new = imgui.input_int(label, value, 0, 0, imgui.InputTextFlags_.enter_returns_true)
        elif isinstance(value, float):
            ch, new = imgui.input_float(
                label, value, 0.0, 0.0, "%.4g", imgui.InputTextFlags_.enter_returns_true
            )
        elif isinstance(value, str):
            choices = {
                "trace": ("voxels", "triangles"),
                "feedback_visibility": ("voxels", "plane"),
                "area_light_shadows": ("triangles", "voxels"),
                "frame_pipeline": ("gpu", "numpy"),
            }.get(name)
            if choices:
                ch, new = _combo(imgui, label, value, choices)
            else:
                ch, new = imgui.input_text(label, value, imgui.InputTextFlags_.enter_returns_true)
        elif isinstance(value, tuple):
            ints = [int(x) for x in value]
            fn = {2: imgui.input_int2, 3: imgui.input_int3}.get(len(ints))
            if fn is None:
                imgui.text(f"{label} = {value}")
                continue
            ch, new = fn(label, ints, imgui.InputTextFlags_.enter_returns_true)
            new = tuple(int(x) for x in new)
        else:  # None (teleport_distance: automatic)
            imgui.text(f"{label} = {value!r} (automatic)")
            continue
        if ch and new != value:
            v.set_config(name, new)


def _stats(imgui, v) -> None:
    h = v.history
    frame = np.asarray(h["frame_ms"], np.float32)
    if len(frame):
        imgui.plot_lines("frame ms", frame, graph_size=imgui.ImVec2(0, 50), scale_min=0.0)
        imgui.text(f"frame {np.median(frame):.0f} ms (median), render {np.median(h['render_ms']):.0f} ms")
    st = v.gi.stats
    for k in ("movement", "feedback", "irradiance_update", "gbuffer"):
        vals = np.asarray(h[k], np.float32)
        if len(vals):
            imgui.plot_lines(f"{k} ms", vals, graph_size=imgui.ImVec2(0, 24), scale_min=0.0)
    imgui.text(
        f"GI update {st.update_ms:.1f} ms: "
        + ", ".join(f"{k} {st.ms.get(k, 0):.1f}" for k in ("movement", "feedback", "irradiance_update"))
    )
    imgui.text(f"probes {dict(st.probes)}  rays {st.rays:,}")
    imgui.text(f"feedback samples {st.feedback_samples:,}  GI updates shown {v.gi_updates_seen}")
