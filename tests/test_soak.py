"""The soak (issue 17; clipgi.bench.soak, `clipgi bench --soak`): the village fly-through with the sun moving,
walls removed and rebuilt and teleports stays finite and does not leak.

The slow test runs 1,000 frames at low (two teleports, three wall edits, 49 sun moves) and asserts no NaN / Inf /
negative values in any state check and resident memory growth < 5 % after the warm-up (which ends after the first
teleport and its return). The fast tests run a few frames on tiny clipmaps: the command's wiring and the
checker's counting, not the figures. Nothing asserts a time.
"""

from __future__ import annotations

import numpy as np
import pytest

import clipgi
from clipgi.bench import QUICK_OVERRIDES, soak
from clipgi.bench.soak import MEMORY_GROWTH_LIMIT, run_soak, state_check

pytestmark = pytest.mark.gl


def test_state_check_counts_bad_values():
    """A clean GI is clean; a saturated probe face and a NaN in a float buffer are counted."""
    s = clipgi.Scene("empty")
    s.sky = clipgi.UniformSky(1.0)
    gi = clipgi.GI(s, "low", voxel_resolution=(8, 8, 8), probe_resolution=(8, 8, 8))
    assert state_check(gi)["bad"] == 0
    from clipgi.packing import RGB9E5_MAX, encode_rgb9e5_array

    gi.probes.faces[0, 0, 0, 0, 0] = encode_rgb9e5_array(np.full(3, RGB9E5_MAX))
    gi.voxels.emissive_radiance = np.array([[np.nan, 0.0, 0.0]], np.float32)
    c = state_check(gi)
    assert c["saturated"] == 1 and c["nonfinite"] == 1 and c["bad"] == 2


def test_soak_command_quick(tmp_path, capsys):
    """`clipgi bench --soak --quick --frames 12`: the summary line and the plot."""
    from clipgi.cli import main

    plot = tmp_path / "soak.png"
    assert main(["bench", "--soak", "--quick", "--frames", "12", "--plot", str(plot),
                 "--json", str(tmp_path / "soak.json")]) == 0
    out = capsys.readouterr().out
    assert "soak: village / low: 12 frames" in out and "NaN/Inf values: 0" in out
    assert plot.stat().st_size > 1000


@pytest.mark.slow
def test_soak_1000_frames_stays_finite_and_does_not_leak():
    res = run_soak(1000, "low", log_every=2)
    s = res["summary"]
    print(soak.text(res))
    assert s["frames"] == 1000 and s["checks"] == 10
    assert s["events"]["teleports"] >= 2 and s["events"]["walls_removed"] >= 3 and s["events"]["sun"] >= 40
    assert s["nonfinite"] == 0 and s["negative"] == 0
    assert s["memory_growth"] < MEMORY_GROWTH_LIMIT


def test_quick_overrides_are_small():
    """The fast test above runs on QUICK_OVERRIDES' tiny clipmaps (its cost stays seconds)."""
    assert np.prod(QUICK_OVERRIDES["voxel_resolution"]) <= 32 * 16 * 32
