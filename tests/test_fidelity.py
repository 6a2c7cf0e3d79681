"""The fidelity harness (clipgi.fidelity, `clipgi compare`): metrics on analytic cases, table formatting, the
CLI's bad input, a tiny compare run, and the GI core thresholds it measures on small settings.

Fast tests run the table's settings on fewer frames, points and pixels; the whole table is the slow test at
the end."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clipgi.cli import EXIT_BAD_INPUT, main
from clipgi.fidelity import compare, metrics, report, scenes

MITSUBA_REASON = 'the fidelity comparison needs the reference extra: pip install "clipgi[reference]"'


@pytest.fixture
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("CLIPGI_CACHE_DIR", str(tmp_path / "cache"))


# ---------------------------------------------------------------------------------------------------------
# metrics: analytic values
# ---------------------------------------------------------------------------------------------------------

def test_relative_irradiance_error_analytic():
    ref = np.array([[1.0, 1.0, 1.0], [2.0, 2.0, 2.0], [4.0, 4.0, 4.0]])
    assert metrics.relative_irradiance_error(ref, ref) == 0.0
    # 10 % too bright everywhere, and grey so that luminance = the value: every point 0.1
    assert metrics.relative_irradiance_error(1.1 * ref, ref) == pytest.approx(0.1)
    # black estimate: error 1 at every point (the no-GI baseline of a sky-less scene)
    assert metrics.relative_irradiance_error(np.zeros_like(ref), ref) == pytest.approx(1.0)
    # luminance weights: a pure-blue error counts 0.0722 of a grey one
    e = ref + np.array([0.0, 0.0, 1.0]) * ref
    assert metrics.relative_irradiance_error(e, ref) == pytest.approx(0.0722, abs=1e-4)
    # a black reference point is measured against 1 % of the mean, not against zero
    ref0 = np.array([[0.0] * 3, [3.0] * 3])
    errs = metrics.relative_irradiance_errors(np.array([[0.015] * 3, [3.0] * 3]), ref0)
    assert errs[0] == pytest.approx(0.015 / (0.01 * 1.5)) and errs[1] == 0.0
    with pytest.raises(ValueError):
        metrics.relative_irradiance_error(ref[:2], ref)


def test_reference_noise_is_relative_stderr():
    ref = np.full((4, 3), 2.0)
    assert metrics.reference_noise(ref, np.full((4, 3), 0.1)) == pytest.approx(0.05)


def test_rel_mse_analytic():
    rng = np.random.default_rng(0)
    y = rng.uniform(0.5, 2.0, (16, 24, 3))
    assert metrics.rel_mse(y, y) == 0.0
    # constant image y, estimate 2y: (y)^2 / (y^2 + 0.01 y^2) = 1 / 1.01 everywhere
    c = np.full((8, 8, 3), 3.0)
    assert metrics.rel_mse(2 * c, c) == pytest.approx(1 / 1.01)
    # scale-free: multiplying both by 1000 changes nothing
    assert metrics.rel_mse(1000 * 1.2 * y, 1000 * y) == pytest.approx(metrics.rel_mse(1.2 * y, y))


def test_ssim_identical_is_one_and_noise_lowers_it():
    rng = np.random.default_rng(1)
    y = np.repeat(np.linspace(0.05, 1.0, 64)[None, :, None], 48, axis=0) * np.ones(3)
    assert metrics.ssim(y, y) == pytest.approx(1.0)
    noisy = y * rng.uniform(0.5, 1.5, y.shape)
    assert metrics.ssim(noisy, y) < 0.9
    assert metrics.ssim(y, y * 1.0001) > 0.99


def test_leak_ratio_and_downsample():
    inside = np.full((6, 5, 3), 0.02)
    inside[2, 3] = 0.05
    outside = np.full((6, 7, 3), 10.0)
    assert metrics.leak_ratio(inside, outside) == pytest.approx(0.005)
    with pytest.raises(ValueError):
        metrics.leak_ratio(inside, np.zeros((6, 7, 3)))
    a = np.arange(4 * 6 * 3, dtype=float).reshape(4, 6, 3)
    d = metrics.box_downsample(a, 2)
    assert d.shape == (2, 3, 3) and d[0, 0, 0] == pytest.approx(a[:2, :2, 0].mean())
    with pytest.raises(ValueError):
        metrics.box_downsample(a, 4)


# ---------------------------------------------------------------------------------------------------------
# table formatting and the README markers
# ---------------------------------------------------------------------------------------------------------

def fake_result(name="cornell_box", errs=(1.0, 0.5, 0.4, 0.2, 0.15)):
    img = np.ones((6, 8, 3), np.float32)
    methods = []
    for m, e in zip(compare.METHODS, errs):
        gi = m != "no_gi"
        methods.append(compare.MethodResult(m, e, 0.1, 0.9, 12.0 if gi else None, 1.0 if gi else None, 3.0,
                                            [e + 0.1, e] if gi else [], 1.0 - e, img, np.ones((4, 3))))
    ref = compare.ReferenceResult(np.ones((4, 3)), np.full((4, 3), 0.01), img, 5.0, True, 0.01, 4096, 64,
                                  "scalar_rgb")
    return compare.SceneResult(name, "Cornell box", 2, 8, 6, 4, methods, ref, 0.1, 20.0, "a note")


def test_table_text_and_markdown():
    r = fake_result()
    leak = compare.LeakResult({"no_gi": 1.0, "medium": 1e-4, "reference": 0.0}, 3, 1.0)
    text = report.format_table([r], leak)
    for label in ("no GI (constant ambient)", "single bounce", "clipgi low", "clipgi medium", "clipgi high",
                  "Mitsuba 3 (4096 spp points, 64 spp image)", "20.0 %", "(cached)", "0.0 %"):
        assert label in text, label
    assert "Cornell box: medium 20.0 % beats both baselines" in text
    md = report.format_table([r], leak, markdown=True)
    lines = [ln for ln in md.splitlines() if ln.startswith("|")]
    # every table row has as many cells as its header
    assert all(ln.count("|") in (9, 5, 3) for ln in lines)
    assert report.beats_baselines(fake_result(errs=(1.0, 0.1, 0.4, 0.2, 0.15))) is False


def test_readme_markers_replaced_and_checked():
    text = f"# x\n{report.BEGIN}\nold\n{report.END}\ntail\n"
    out = report.replace_between_markers(text, "new table")
    assert out == f"# x\n{report.BEGIN}\nnew table\n{report.END}\ntail\n"
    with pytest.raises(ValueError):
        report.replace_between_markers("no markers", "x")


def test_scene_cells_scale_with_quality():
    spec = scenes.get("cornell_box")
    med = spec.cells(None, "medium")
    low = spec.cells(None, "low")
    assert (med["voxel_cell_size"], med["probe_cell_size"]) == (0.025, 0.05)
    assert "voxel_resolution" not in med and "voxel_resolution" not in low  # the box runs the preset clipmaps
    assert low["voxel_cell_size"] == pytest.approx(0.05) and low["probe_cell_size"] == pytest.approx(0.1)
    room = scenes.get("living_room").cells(None, "low")
    assert room["voxel_cell_size"] == pytest.approx(0.2)
    for s in scenes.SCENES:  # every row runs the presets' clipmaps: the compact ones moved the living room's
        for q in ("low", "medium"):  # walls into the border fade (fidelity/scenes.py)
            cells = s.cells(None, q) if s.voxel_cell_size is not None else s.config
            assert "voxel_resolution" not in cells and "probe_resolution" not in cells, s.name
    assert {s.name for s in scenes.SCENES} == {"cornell_box", "thin_wall_room", "village", "village_sunsky",
                                               "living_room", "zdm2", "veach_ajar", "breakfast_room"}


# ---------------------------------------------------------------------------------------------------------
# the command line: bad input exits with 2 and says why (before any rendering)
# ---------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("argv, message", [
    (["compare"], "exactly one of"),
    (["compare", "--builtin", "nope"], "unknown built-in scene"),
    (["compare", "no/such/scene.glb"], "no such file"),
    (["compare", "--builtin", "cornell_box", "--frames", "0"], "--frames must be >= 1"),
    (["compare", "--builtin", "cornell_box", "--methods", "medium,ultra"], "unknown ultra"),
    (["compare", "--builtin", "cornell_box", "--readme", "README.md"], "--readme needs --all"),
    (["compare", "--all", "--builtin", "village"], "exactly one of"),
])
def test_compare_bad_input_exits_2(argv, message, capsys):
    assert main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith("clipgi: error:") and message in err


def test_compare_readme_without_markers_exits_2(tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text("# no markers here\n")
    assert main(["compare", "--all", "--readme", str(readme)]) == EXIT_BAD_INPUT
    assert "fidelity:begin" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------------------
# a tiny compare run, and the GI core thresholds (Mitsuba + GL)
# ---------------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def cornell_small(tmp_path_factory, gl_context):
    """The Cornell box through the harness as the table runs it (preset clipmaps, 60 frames, 128 points of a
    128 px view at 65,536 spp: reference noise ~2 %), but only no-GI and medium and a 32-spp reference image.
    (The compact clipmaps of the other scenes put the back half of the box into the coarser probe cascade:
    18.9 % there.)"""
    pytest.importorskip("mitsuba", reason=MITSUBA_REASON)
    mp = pytest.MonkeyPatch()
    mp.setenv("CLIPGI_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
    try:
        yield compare.compare_scene(scenes.get("cornell_box"), methods=("no_gi", "medium"), image_spp=32)
    finally:
        mp.undo()


@pytest.mark.gl
@pytest.mark.mitsuba
def test_tiny_compare_run_and_report(cornell_small, tmp_path):
    r = cornell_small
    assert [m.method for m in r.methods] == ["no_gi", "medium"]
    assert (r.width, r.height, r.points) == (128, 128, 128)
    for m in r.methods:
        assert m.image.shape == (128, 128, 3) and np.all(np.isfinite(m.image))
        assert math.isfinite(m.irradiance_error) and math.isfinite(m.image_rel_mse) and -1 <= m.ssim <= 1
    # the box has no sky: the constant ambient is zero, so the no-GI irradiance error is exactly 1
    assert r.method("no_gi").irradiance_error == pytest.approx(1.0)
    med = r.method("medium")
    assert len(med.errors_per_frame) == 60 and med.ms_per_frame > 0 and med.first_frame_s > 0
    assert med.irradiance_error < r.method("no_gi").irradiance_error
    assert r.reference.noise < 0.04  # 65536 cosine samples per point
    files = report.write_scene_files(r, tmp_path)
    files["all"] = report.write_error_plot([r, r], tmp_path / "error_vs_frame.png")
    for p in files.values():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "clipgi medium" in report.format_table([r])


@pytest.mark.gl
@pytest.mark.mitsuba
def test_cornell_irradiance_error_within_10_percent(cornell_small):
    err = cornell_small.method("medium").irradiance_error
    print(f"Cornell (harness): medium irradiance error {100 * err:.1f} %, reference noise "
          f"{100 * cornell_small.reference.noise:.1f} %")
    assert err <= 0.10


@pytest.mark.gl
@pytest.mark.mitsuba
def test_closed_thin_wall_room_leaks_under_1_percent(gl_context, private_cache):
    """GI core threshold: the closed 10 cm-walled room in full sun lets in <= 1 % of the exterior irradiance
    (worst interior point and normal); the path tracer sees exactly nothing inside; the constant ambient,
    being the same everywhere, 'leaks' its whole value."""
    pytest.importorskip("mitsuba", reason=MITSUBA_REASON)
    leak = compare.leak_test(methods=("no_gi", "medium"), frames=2, **scenes.COMPACT_CLIPMAPS)
    print(leak.rows)
    assert leak.rows["medium"] <= 0.01
    assert leak.rows["reference"] == 0.0  # no path gets into a closed box
    assert leak.rows["no_gi"] > 0.5


# ---------------------------------------------------------------------------------------------------------
# the whole table (slow)
# ---------------------------------------------------------------------------------------------------------

# Where clipgi medium does not beat both baselines, and why (the README's Fidelity note says the same).
KNOWN_SHORTFALLS: dict[str, str] = {
    "veach_ajar": "little light gets through the door gap into the room: medium beats the baselines only just "
                  "(93.5 % vs 94.3 % / 100 %), so noise may flip it",
    "zdm2": "uniform albedo-0.8 map under a uniform sky: the constant ambient is close; clipgi too dark",
}


@pytest.mark.slow
@pytest.mark.gl
@pytest.mark.mitsuba
def test_whole_fidelity_table(tmp_path, gl_context, capsys):
    pytest.importorskip("mitsuba", reason=MITSUBA_REASON)
    out = tmp_path / "fidelity"
    assert main(["compare", "--all", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    print(text)
    ran = [s for s in scenes.SCENES if s.missing() is None]
    for s in ran:
        assert s.label in text
        assert (out / f"{s.name}_side_by_side.png").is_file()
    assert (out / "error_vs_frame.png").is_file()
    for s in ran:
        line = next(ln for ln in text.splitlines() if ln.startswith(f"{s.label}: medium"))
        if s.name not in KNOWN_SHORTFALLS:
            assert "does NOT beat" not in line, line
