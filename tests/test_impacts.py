"""Random obstacles (height and position per trial) and the HS-vs-FF impact statistic of
the paper's Fig. 5 (`analysis.impacts`, ``mjx-landing impacts``); no simulation."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from test_bad_inputs import HARNESS  # the same JAX-free harness

from mjx_landing.analysis import impacts
from mjx_landing.analysis.stats import OPTIONAL_COLUMNS, ResultsTableError
from mjx_landing.errors import InvalidConfig
from mjx_landing.plant import terrain
from mjx_landing.plant.terrain import preset as preset_lib


def _plan(n_landings: int = 10):
    """Footsteps of a straight walk: two initial feet, then alternating landings."""
    k = n_landings + 2
    foot = np.array([0, 1] + [(j + 1) % 2 for j in range(n_landings)])
    pos = np.zeros((k, 3))
    pos[2:, 0] = 0.2 * np.arange(1, n_landings + 1)
    pos[:, 1] = np.where(foot == 0, 0.1, -0.1)
    return pos, foot


@pytest.fixture(scope="module")
def layout():
    return terrain.tile_layout(terrain.load_preset("obstacles"), *_plan())


# --------------------------------------------------------------------------- the preset


def test_random_obstacle_is_deterministic_within_its_ranges(layout):
    p = terrain.load_preset("obstacles")
    assert p.random_height and p.landings == (5,)
    assert (p.height_range, p.offset_range) == ((0.005, 0.02), (-0.03, 0.03))
    one = terrain.sample_terrain(p, layout, 7, 3)
    again = terrain.sample_terrain(p, layout, 7, 3)
    for a, b in zip(one, again, strict=True):
        np.testing.assert_array_equal(a, b)
    s = terrain.sample_batch(p, layout, 7, np.arange(300))
    np.testing.assert_array_equal(s.height[3], one.height)
    np.testing.assert_array_equal(s.offset[3], one.offset)
    assert 0.005 <= s.height.min() and s.height.max() <= 0.02
    assert s.height.min() < 0.006 and s.height.max() > 0.019  # the range is covered
    assert -0.03 <= s.offset[:, 0].min() and s.offset[:, 0].max() <= 0.03
    assert s.offset[:, 0].min() < -0.025 and s.offset[:, 0].max() > 0.025
    np.testing.assert_array_equal(s.offset[:, 1], 0.0)
    np.testing.assert_array_equal(s.max_height, s.height[:, 0])
    np.testing.assert_array_equal(s.tilt_x, 0.0)
    other = terrain.sample_batch(p, layout, 8, np.arange(300))
    assert not np.allclose(other.height, s.height)
    # the tile's top-face centre is shifted along x from the footstep by the offset
    pos, _ = terrain.tile_poses(layout.center, layout.half_size[:, 2], one)
    np.testing.assert_allclose(pos[0, :2], layout.center[0] + one.offset, atol=1e-12)


def test_severity_scales_the_height_not_the_offset(layout):
    p = terrain.load_preset("obstacles")
    twice = terrain.load_with_overrides("obstacles", {"severity": 2.0})
    a, b = (terrain.sample_terrain(q, layout, 1, 4) for q in (p, twice))
    np.testing.assert_allclose(b.height, 2.0 * a.height, rtol=1e-15)
    np.testing.assert_array_equal(b.offset, a.offset)
    assert twice.max_top_height == pytest.approx(0.04)
    assert twice.max_rise() == pytest.approx(0.04)
    assert twice.min_thickness() == pytest.approx(0.04)


def test_the_fixed_obstacle_gives_the_same_samples(layout):
    p = terrain.load_preset("obstacle")
    assert not p.random_height and p.offset_range == (0.0, 0.0)
    assert (p.max_top_height, p.max_rise(), p.min_thickness()) == (0.01, 0.01, 0.01)
    for seed, trial in ((0, 0), (3, 17), (12345, 999)):
        s = terrain.sample_terrain(p, layout, seed, trial)
        np.testing.assert_array_equal(s.height, [0.01])
        np.testing.assert_array_equal(s.tilt_x, [0.0])
        np.testing.assert_array_equal(s.tilt_y, [0.0])
        np.testing.assert_array_equal(s.offset, [0.0, 0.0])
        assert float(s.max_height) == 0.01 and float(s.max_tilt) == 0.0
    # a range [h, h] is the fixed height h
    fixed = terrain.load_with_overrides("obstacles", {"height_range": [0.01, 0.01]})
    np.testing.assert_array_equal(terrain.sample_terrain(fixed, layout, 3, 17).height, [0.01])


@pytest.mark.parametrize(
    "text, match",
    [
        ("height = 0.01\nheight_range = [0.005, 0.02]\n", "both 'height' and 'height_range'"),
        ("height_range = [0.0, 0.0]\n", "draws no height"),
        ("height_range = [0.02, 0.005]\n", "height_range.*min <= max"),
        ("height_range = [0.005, 0.2]\n", "tile_thickness.*too thin"),
        ("offset_range = [0.03, -0.03]\n", "offset_range.*min <= max"),
        ("offset_range = [-0.2, 0.0]\n", r"offset_range.*tile_length / 2 = \+-0.15"),
        ("offset_range = [0.0, nan]\n", "offset_range.*min <= max"),
        ("offset_range = 0.01\n", "offset_range.*min <= max"),
    ],
)
def test_bad_obstacle_fields_are_refused(tmp_path, text, match):
    f = tmp_path / "bad.toml"
    f.write_text('kind = "obstacle"\n' + text)
    with pytest.raises(InvalidConfig, match=match) as e:
        preset_lib.load_preset(f)
    msg = str(e.value)
    assert "\n" not in msg and msg.endswith(".")


def test_offsets_and_heights_belong_to_their_kind(tmp_path):
    f = tmp_path / "tiles.toml"
    f.write_text('kind = "tiles"\noffset_range = [0.0, 0.01]\n')
    with pytest.raises(InvalidConfig, match="unknown key.*offset_range"):
        preset_lib.load_preset(f)
    with pytest.raises(InvalidConfig, match="offset_range.*needs kind 'obstacle'"):
        preset_lib.TerrainPreset(name="x", offset_range=(0.0, 0.01))
    with pytest.raises(InvalidConfig, match="override height_range instead"):
        preset_lib.load_with_overrides("obstacles", {"height": 0.02})


# --------------------------------------------------------------------------- the statistic


def _frame(n: int = 40, effect: str = "lower", seed: int = 0) -> pd.DataFrame:
    """FF and HS rows on n terrains: HS 100 N and 0.05 m/s lower on every terrain
    (``lower``), or differences of either sign in equal measure (``none``)."""
    rng = np.random.default_rng(seed)
    h = rng.uniform(0.005, 0.02, n)
    ff_peak = 600 + 2e4 * h + rng.normal(0, 30, n)
    ff_jump = 0.3 + rng.normal(0, 0.03, n)
    if effect == "lower":
        d_peak, d_jump = np.full(n, -100.0), np.full(n, -0.05)
    else:
        sign = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
        mag = np.repeat(np.arange(1, n // 2 + 1), 2)[:n].astype(float)
        d_peak, d_jump = 10 * sign * mag, 0.001 * sign * mag
    rows = []
    for v, peak, jump in (("FF", ff_peak, ff_jump), ("HS", ff_peak + d_peak, ff_jump + d_jump)):
        for t in range(n):
            rows.append(
                {
                    "experiment": "obstacles", "variant": v, "trial": t,
                    "terrain_id": f"2:obstacles:{t}", "heel_angle_deg": 5.0 if v == "HS" else 0,
                    "first_tile_impact_peak_force_n": peak[t],
                    "first_tile_impact_velocity_jump_mps": jump[t],
                    "first_tile_impact_impulse_ns": 0.01 * peak[t],
                    "first_tile_contact_time_error_s": -0.01,
                    "obstacle_height_m": h[t], "max_height_m": h[t], "obstacle_offset_m": 0.0,
                }
            )  # fmt: skip
    return pd.DataFrame(rows)


def test_a_known_effect_is_found():
    t = impacts.impact_table(_frame(), n_boot=500)
    assert list(t["bin"].unique()) == ["0.5-1 cm", "1-1.5 cm", "1.5-2 cm", "all"]
    assert t.groupby("bin")["n_pairs"].first().sum() == 80  # the bins, then all 40
    peak = t[(t["metric"] == "first_tile_impact_peak_force_n") & (t["bin"] == "all")].iloc[0]
    assert peak["n_pairs"] == 40
    assert peak["median_diff"] == pytest.approx(-100.0)
    assert peak["median_diff_lo"] == pytest.approx(-100.0)
    assert peak["median_diff_hi"] == pytest.approx(-100.0)
    assert peak["frac_a_lower"] == 1.0 and peak["p_wilcoxon"] < 1e-6
    assert peak["median_HS_lo"] <= peak["median_HS"] <= peak["median_HS_hi"]
    jump = t[(t["metric"] == "first_tile_impact_velocity_jump_mps") & (t["bin"] == "all")]
    assert jump["median_diff"].iloc[0] == pytest.approx(-0.05)
    v = impacts.claim_verdicts(t).set_index("bin")
    assert v.loc["all", "claim"] == "holds"


def test_no_effect_is_not_significant():
    t = impacts.impact_table(_frame(effect="none"), n_boot=500)
    allb = t[t["bin"] == "all"].set_index("metric")
    for m in impacts.CLAIM_METRICS:
        assert allb.loc[m, "p_wilcoxon"] > 0.5
        assert allb.loc[m, "median_diff_lo"] <= 0 <= allb.loc[m, "median_diff_hi"]
        assert allb.loc[m, "frac_a_lower"] == 0.5
    assert impacts.claim_verdicts(t).set_index("bin").loc["all", "claim"] == "inconclusive"


def test_pairs_need_both_variants_once_per_terrain():
    df = _frame(n=6)
    by_trial = impacts.paired_impacts(df.drop(columns="terrain_id"))
    assert len(by_trial) == 6 and by_trial["terrain"].iloc[0] == "obstacles:0"
    # a missing contact drops that terrain from the metric only
    df.loc[(df["variant"] == "HS") & (df["trial"] == 0), "first_tile_impact_peak_force_n"] = np.nan
    t = impacts.impact_table(df, n_boot=50).set_index(["bin", "metric"])
    assert t.loc[("all", "first_tile_impact_peak_force_n"), "n_pairs"] == 5
    assert t.loc[("all", "first_tile_impact_velocity_jump_mps"), "n_pairs"] == 6
    with pytest.raises(ResultsTableError, match="no 'HS' rollout"):
        impacts.paired_impacts(df[df["variant"] == "FF"])
    twice = pd.concat([df, df[df["variant"] == "HS"].assign(heel_angle_deg=8.0)])
    with pytest.raises(ResultsTableError, match="several 'HS' rollouts"):
        impacts.paired_impacts(twice)
    assert impacts.wilcoxon_p(np.zeros(4)) == 1.0 and np.isnan(impacts.wilcoxon_p([]))


def test_the_contract_names_the_new_columns():
    for c in (*impacts.METRICS, "obstacle_height_m", "obstacle_offset_m"):
        assert c in OPTIONAL_COLUMNS


def test_the_report_files_are_written(tmp_path):
    paths = impacts.write_impacts(tmp_path, _frame(n=12), {"seed": 2, "device": "cpu"}, n_boot=100)
    assert [p.name for p in paths] == ["impacts.md", "impacts.csv", "impacts.png"]
    md = paths[0].read_text()
    order = [md.index(s) for s in ("## How to read it", "## Paired statistic", "claim")]
    assert order == sorted(order)
    assert "- seed: 2" in md and "holds" in md
    assert len(pd.read_csv(paths[1])) == 4 * len(impacts.METRICS)
    assert paths[2].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --------------------------------------------------------------------------- the command


def test_bad_command_inputs_are_refused_before_jax(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('kind = "obstacle"\noffset_range = [0.1, -0.1]\n')
    cases = {
        "tiles_preset": ["impacts", "--terrain", "exp1"],
        "bad_preset_file": ["impacts", "--terrain", str(bad)],
        "terrains_0": ["impacts", "--terrains", "0"],
        "chunk_size_0": ["impacts", "--terrains", "2", "--chunk-size", "0"],
        "seed_negative": ["impacts", "--seed", "-1"],
    }
    for i, argv in enumerate(cases.values()):
        argv += ["--out", str(tmp_path / f"out{i}")]
    cmd = [sys.executable, "-c", HARNESS, json.dumps(cases)]
    env = {**os.environ, "MJX_LANDING_CACHE_DIR": ""}
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    outcomes = json.loads(proc.stdout.strip().splitlines()[-1])
    for name, o in outcomes.items():
        lines = [ln for ln in o["stderr"].splitlines() if ln.strip()]
        assert o["code"] == 2 and len(lines) == 1, f"{name}: {o}"
        assert lines[0].startswith("mjx-landing: error: ") and lines[0].endswith("."), name
    assert "kind 'tiles'" in outcomes["tiles_preset"]["stderr"]
    assert "offset_range" in outcomes["bad_preset_file"]["stderr"]
    assert not any(o["sweep_json"] for o in outcomes.values())
