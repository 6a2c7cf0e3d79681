"""`clipgi bench --quick`: every section runs and the report has its structure (no timing assertion)."""

from __future__ import annotations

import json

import pytest

from clipgi.bench import SECTIONS, run_bench
from clipgi.bench.measure import rel_mse
from clipgi.bench.report import markdown, paired_table, update_readme


@pytest.fixture(scope="module")
def report():
    return run_bench(qualities=("low",), scenes=("village",), quick=True, log=lambda *_: None)


def _positive(x):
    return isinstance(x, (int, float)) and x > 0


@pytest.mark.gl
def test_breakdown_structure(report):
    (b,) = report["breakdown"]
    assert b["scene"] == "village" and b["quality"] == "low" and b["frames"] == 4
    for p in ("movement", "feedback", "irradiance_update", "update", "gbuffer", "lighting", "shading"):
        s = b["passes"][p]
        assert set(s) == {"median", "p95", "mean"}
        assert s["median"] >= 0 and s["p95"] >= s["median"] - 1e-9
    assert _positive(b["passes"]["update"]["median"])
    assert len(b["per_frame"]["update"]) == 4
    assert _positive(b["rays_per_frame"]["median"]) and _positive(b["probe_rays_per_second"])


@pytest.mark.gl
def test_rays_memory_first_frame(report):
    (r,) = report["rays"]
    assert r["rays"] > 0 and r["threads"] == 2
    assert _positive(r["voxel_mrays_s"])
    if r.get("embree_mrays_s") is not None:
        assert _positive(r["embree_mrays_s"]) and _positive(r["ratio"]) and r["triangles"] > 0
    mem = report["memory"]["village"]["low"]
    assert set(mem["bytes"]) == {"irradiance map", "scene representation", "temporal buffers", "total"}
    assert mem["bytes"]["total"] == sum(v for k, v in mem["bytes"].items() if k != "total")
    warm = report["first_frame"]["warm"]
    assert "error" not in warm, warm.get("error")
    for k in ("import_s", "scene_s", "update_s", "render_s", "total_s"):
        assert _positive(warm[k])


@pytest.mark.gl
def test_paired_updates(report):
    """The paired section: every variant on the same fly-through, ratios to the first (the seed's layout)."""
    (p,) = report["paired"]
    assert p["quality"] == "low" and p["frames"] == 4
    v = p["variants"]
    assert list(v)[0].startswith("seed layout") and v[list(v)[0]]["ratio_median"] == pytest.approx(1.0)
    assert all(_positive(x["median_ms"]) and _positive(x["ratio_median"]) for x in v.values())
    assert "paired in one process" in markdown(report)


def test_paired_table_shows_a_variant_a_quality_left_out():
    """Medium's default traces the triangles, so its paired run leaves the exact-hit variant out; the table then
    says so in that cell (it raised KeyError on the union of both presets)."""
    row = {"median_ms": 10.0, "ratio_median": 1.0}
    paired = [{"quality": "low", "frames": 4, "variants": {"seed": row, "default": row, "exact": row}},
              {"quality": "medium", "frames": 4, "variants": {"seed": row, "default": row}}]
    text = "\n".join(paired_table(paired))
    assert "| seed | default | exact |" in text and "| medium (4 frames) | 10.0 ms / 1.00x | 10.0 ms / 1.00x | = default |" in text


@pytest.mark.gl
def test_frame_pipeline_section(report):
    """The displayed frame, NumPy vs GPU pipeline (and its half-res, shadow-cache and no-GI variants), paired."""
    (p,) = report["frame_pipeline"]
    assert p["quality"] == "low" and p["frames"] == 4
    for k in ("numpy_ms", "gpu_ms", "gpu_half_ms", "no_gi_ms", "gpu_cached_ms", "gpu_half_cached_ms", "ratio_median",
              "display_fps_gpu", "gi_update_fps"):
        assert _positive(p[k]), k
    assert "displayed frame" in markdown(report)
    assert "vs the 5x target" in markdown(report)  # issue 15's ratio, met or not


@pytest.mark.gl
def test_mitsuba_and_summary(report, tmp_path):
    m = report["mitsuba"]
    if "skipped" not in m:
        assert m["clipgi_rel_mse"] >= 0 and _positive(m["clipgi_frame_s"])
        assert m["mitsuba"] and all(_positive(x["s"]) for x in m["mitsuba"])
    g = report["host_gauge_ms"]  # before, after the one scene / quality, after the paired and frame-pipeline
    assert len(g) == 5 and all(_positive(x) for x in g)  # sections, after the rest
    assert "Host gauge" in markdown(report)
    names = [row["target"] for row in report["summary"]]
    assert report["errors"] == []
    assert len(names) == 6 and all({"measured", "goal", "met", "limit"} <= set(row) for row in report["summary"])
    json.dumps(report, default=float)  # JSON-ready
    text = markdown(report)
    assert "GI update" in text and "| target |" in text
    readme = tmp_path / "README.md"
    readme.write_text("# x\n\n## Performance\n\n<!-- performance:begin -->\nold\n<!-- performance:end -->\n\nrest\n")
    update_readme(readme, report)
    s = readme.read_text()
    assert "old" not in s and s.count("<!-- performance:begin -->") == 1 and s.endswith("rest\n")
    assert set(SECTIONS) == {"breakdown", "rays", "memory", "first_frame", "mitsuba", "paired", "frame_pipeline",
                             "dynamics", "lights", "world"}


def test_lights_section(report):
    lt = report["lights"]
    assert lt["counts"] == [10, 100] and lt["quality"] == "low"  # --quick: two counts
    for r in lt["rows"]:
        assert _positive(r["update_ms_median"]) and r["update_ms_p95"] >= r["update_ms_median"] - 1e-9
        assert r["mean_candidates"] >= 0 and r["grid_cells"] >= 1
    assert _positive(lt["update_ratio"]) and _positive(lt["update_ratio_per_frame_median"])
    assert "lights per grid cell" in markdown(report)


def test_rel_mse():
    import numpy as np

    ref = np.ones((4, 4, 3))
    assert rel_mse(ref, ref) == 0.0
    assert rel_mse(2 * ref, ref) > rel_mse(1.1 * ref, ref) > 0
