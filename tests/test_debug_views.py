"""Debug views drawn over renders (clipgi.render.debug): volume edges from planes, tinted surfaces, the CLI's
``render --debug``."""

from __future__ import annotations

import numpy as np
import pytest

import clipgi
from clipgi.render.debug import VOLUME_COLOURS, draw_volumes, polytope_edges
from clipgi.scene.volumes import box_volume, hull_volume, oriented_box_volume


def test_polytope_edges_of_a_box_an_oriented_box_and_a_tetrahedron():
    v, e = polytope_edges(box_volume("indoor", (0, 0, 0), (1, 2, 3)).planes)
    assert len(v) == 8 and len(e) == 12
    np.testing.assert_allclose(sorted(map(tuple, v)), sorted((x, y, z) for x in (0, 1) for y in (0, 2) for z in (0, 3)),
                               atol=1e-9)
    lengths = sorted(round(float(np.linalg.norm(v[i] - v[j])), 9) for i, j in e)
    assert lengths == [1.0] * 4 + [2.0] * 4 + [3.0] * 4  # only the box's edges, no face or space diagonals
    c, r = np.array([1.0, 2.0, 3.0]), np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    r *= np.sign(np.linalg.det(r))
    v, e = polytope_edges(oriented_box_volume("window", c, (0.5, 1.0, 0.25), r).planes)
    assert len(v) == 8 and len(e) == 12
    np.testing.assert_allclose(v.mean(axis=0), c, atol=1e-9)
    tet = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    v, e = polytope_edges(hull_volume("indoor", tet).planes)
    assert len(v) == 4 and len(e) == 6


@pytest.mark.gl
def test_draw_volumes_tints_the_surfaces_inside_and_draws_the_edges():
    from clipgi.render import Renderer

    s = clipgi.scenes.thin_wall_room(window=True)
    m = s.metadata
    s.add_indoor_volume(m["interior_lo"], m["interior_hi"], name="room")
    cam = s.camera.with_size(160, 90)  # inside the room: every wall faces into the volume
    _, gb = Renderer().render(s, cam, return_gbuffer=True)
    grey = np.full(gb.shape + (3,), 128, np.uint8)
    out = draw_volumes(grey, cam, gb, s, ("indoor",))
    blue = np.array(VOLUME_COLOURS["indoor"])
    # inside the room every surface pixel is tinted toward the indoor colour (the window shows the outside)
    tinted = np.abs(out.astype(int) - grey).sum(axis=2) > 0
    inside = gb.mask & ~np.all(out == grey, axis=2)
    print(f"tinted {tinted[gb.mask].mean():.3f} of the surface pixels; edge pixels {np.all(out == blue, axis=2).sum()}")
    assert tinted[gb.mask].mean() > 0.9 and inside.sum() > 0
    assert np.all(out == blue, axis=2).sum() > 100  # the box's edges, where walls meet, in full colour
    # from outside, far away: the house's walls face out of the volume, nothing is tinted but the edges show
    far = clipgi.Camera((12, 5, 12), (0, 1.2, 0), width=160, height=90)
    _, gb2 = Renderer().render(s, far, return_gbuffer=True)
    out2 = draw_volumes(np.full(gb2.shape + (3,), 128, np.uint8), far, gb2, s, ("indoor",))
    changed = ~np.all(out2 == 128, axis=2)
    assert 20 < changed.sum() < 0.1 * changed.size
    with pytest.raises(ValueError, match="rgb must be"):
        draw_volumes(np.zeros((4, 4, 3), np.uint8), cam, gb, s)
    with pytest.raises(ValueError, match="volume kinds"):
        draw_volumes(grey, cam, gb, s, ("rooms",))


@pytest.mark.gl
def test_cli_render_debug_indoor(tmp_path, capsys):
    from test_loaders import _volume_doc, _write_glb

    from clipgi.cli import main
    from clipgi.render import read_image

    doc, blob = _volume_doc()
    scene = tmp_path / "house.glb"
    _write_glb(scene, doc, blob)
    out = tmp_path / "indoor.png"
    assert main(["render", str(scene), "--camera", "1,1.2,1,-1,1.0,-1", "--size", "96x54", "--debug", "indoor",
                 "-o", str(out)]) == 0
    img = read_image(out)
    blue = np.array(VOLUME_COLOURS["indoor"])
    assert img.shape == (54, 96, 3) and np.all(img == blue, axis=2).sum() > 10
    # no volumes of that kind: a note, the plain image; an EXR cannot take the overlay
    capsys.readouterr()
    assert main(["render", "--builtin", "cornell_box", "--size", "48x48", "--debug", "indoor",
                 "-o", str(tmp_path / "c.png")]) == 0
    assert "no indoor volumes" in capsys.readouterr().out
    assert main(["render", "--builtin", "cornell_box", "--size", "48x48", "--debug", "indoor",
                 "-o", str(tmp_path / "c.exr")]) == 2
    assert "write a .png" in capsys.readouterr().err
