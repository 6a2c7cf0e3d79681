"""The clipgi command line: render, demo, info, and exit code 2 with a message on bad input."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_scene

from clipgi.cli import main
from clipgi.render import read_image


def test_info_builtin(capsys):
    assert main(["info", "--builtin", "cornell_box"]) == 0
    out = capsys.readouterr().out
    assert "triangles" in out and "emissive" in out and "bounds" in out


def test_info_builtin_village_night(capsys):
    assert main(["info", "--builtin", "village_night"]) == 0
    out = capsys.readouterr().out
    assert "22 point light(s)" in out and "978 spot light(s)" in out


def test_info_shared_scene(capsys):
    path = shared_scene("godot-living-room/living_room.glb")
    assert main(["info", str(path)]) == 0
    assert "5,088" in capsys.readouterr().out


@pytest.mark.gl
def test_render_builtin_png_and_exr(tmp_path):
    png, exr = tmp_path / "v.png", tmp_path / "v.exr"
    assert main(["render", "--builtin", "village", "--size", "160x90", "-o", str(png)]) == 0
    assert main(["render", "--builtin", "village", "--size", "160x90", "--sun-elevation", "20",
                 "--sun-azimuth", "90", "-o", str(exr)]) == 0
    img = read_image(png)
    assert img.shape == (90, 160, 3) and img.dtype == np.uint8 and img.std() > 5
    lin = read_image(exr)
    assert lin.shape == (90, 160, 3) and np.all(np.isfinite(lin)) and lin.max() > 0


@pytest.mark.gl
def test_render_with_camera_option(tmp_path):
    out = tmp_path / "c.png"
    assert main(["render", "--builtin", "thin_wall_room", "--camera", "20,5,20,0,1,0", "--size", "80x60",
                 "-o", str(out)]) == 0
    assert read_image(out).shape == (60, 80, 3)


@pytest.mark.gl
@pytest.mark.parametrize("rel", ["godot-living-room/living_room.glb", "sauerbraten-zdm2/zdm2.glb",
                                 "cornell-box/mcguire/CornellBox-Original.obj", "veach-ajar/scene-v4.pbrt",
                                 "breakfast-room/scene-v4.pbrt"])
def test_render_each_shared_scene(rel, tmp_path, capsys):
    path = shared_scene(rel)
    out = tmp_path / "s.png"
    assert main(["render", str(path), "--size", "96x54", "-o", str(out)]) == 0
    img = read_image(out)
    if rel.endswith(".pbrt"):  # pbrt scenes keep their own camera (and its aspect when --size is given)
        assert img.shape == (54, 96, 3)
    err = capsys.readouterr().err
    if "living_room" in rel or "zdm2" in rel:  # no lights in the file: a default sun and sky, and a note
        assert "default sun and sky" in err and img.std() > 3


@pytest.mark.gl
@pytest.mark.slow
def test_render_with_gi(tmp_path):
    out = tmp_path / "g.png"
    assert main(["render", "--builtin", "cornell_box", "--gi", "--frames", "3", "--quality", "low",
                 "--size", "64x64", "-o", str(out)]) == 0
    assert read_image(out).max() > 0


@pytest.mark.parametrize("argv,needle", [
    (["render", "nope/missing.glb", "-o", "x.png"], "missing.glb"),
    (["render", "scene.xyz", "-o", "x.png"], "scene.xyz"),
    (["render", "--builtin", "castle", "-o", "x.png"], "castle"),
    (["info"], "either a scene file or --builtin"),
    (["render", "--builtin", "village", "--gi", "--quality", "ultra", "-o", "x.png"], "low, medium, high"),
])
def test_bad_input_exits_2_with_a_message(argv, needle, capsys, tmp_path):
    if argv[1:2] == ["scene.xyz"]:
        (tmp_path / "scene.xyz").write_text("hello")
        argv = ["render", str(tmp_path / "scene.xyz"), "-o", str(tmp_path / "x.png")]
    assert main(argv) == 2
    assert needle in capsys.readouterr().err


def test_bad_output_extension(tmp_path, capsys):
    assert main(["render", "--builtin", "cornell_box", "--size", "32x32", "-o", str(tmp_path / "x.gif")]) == 2
    assert ".png" in capsys.readouterr().err
