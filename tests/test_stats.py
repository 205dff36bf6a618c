"""Tests of mjx_landing.analysis.stats: intervals, exact McNemar, Table II layout, pairing."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from mjx_landing.analysis import stats

#: Success probability per experiment and variant used by make_fake_results.
FAKE_P = {
    "exp1": {"FF": 0.1, "HS": 0.5, "FF+HAC": 0.8, "HS+HAC": 1.0},
    "exp2": {"FF": 0.0, "HS": 0.3, "FF+HAC": 0.6, "HS+HAC": 0.9},
}


def make_fake_results(
    n_trials: int,
    seed: int,
    gain_sets: tuple[str, ...] = ("proposed",),
    p: dict | None = None,
) -> pd.DataFrame:
    """A results table following the contract, with known success probabilities.

    Each terrain has a latent difficulty u ~ U(0, 1); a variant with success probability
    ``P`` succeeds on it iff ``u < P`` (so outcomes are nested: a variant with larger P
    succeeds wherever a smaller-P one does). ``severity`` = u * 3 cm. HAC variants are
    run once per gain set; gain set number g lowers P by 0.1 * g.
    """
    p = FAKE_P if p is None else p
    rng = np.random.default_rng(seed)
    rows = []
    for exp, probs in p.items():
        u = rng.uniform(size=n_trials)
        for variant, pv in probs.items():
            gsets = gain_sets if variant in stats.HAC_TWIN else (stats.NO_GAINS,)
            for gi, gains in enumerate(gsets):
                pg = pv - 0.1 * gi if variant in stats.HAC_TWIN else pv
                for trial in range(n_trials):
                    ok = bool(u[trial] < pg)
                    rows.append(
                        {
                            "experiment": exp,
                            "variant": variant,
                            "gains": gains,
                            "heel_angle_deg": 5.0 if variant.startswith("HS") else 0.0,
                            "trial": trial,
                            "terrain_id": f"{seed}:{exp}:{trial}",
                            "seed": seed,
                            "success": ok,
                            "failure_mode": None if ok else ("fell" if trial % 2 else "tilt"),
                            "failure_time_s": math.nan if ok else 5.0 + 0.1 * trial,
                            "failed_landing": 0 if ok else 1 + trial % 3,
                            "impact_peak_force_n": 800.0 + 400.0 * u[trial],
                            "impact_impulse_ns": 5.0 * u[trial],
                            "impact_velocity_jump_mps": 0.1 * u[trial],
                            "first_contact_time_error_s": 0.02 * (u[trial] - 0.5),
                            "zmp_excursion_after_landing_m": 0.01 * u[trial],
                            "window_peak_force_n": 1000.0 + 400.0 * u[trial],
                            "foot_placement_error_max_m": 0.01 * u[trial],
                            "foot_z_error_m": 0.005 * u[trial],
                            "foot_z_vel_error_mps": 0.05 * u[trial],
                            "com_error_rms_m": 0.002 + 0.01 * u[trial],
                            "zmp_error_rms_m": 0.005 + 0.02 * u[trial],
                            "slip_max_m": 0.001 * u[trial],
                            "severity": 0.03 * u[trial],
                            "max_height_m": 0.03 * u[trial],
                            "max_tilt_deg": 5.0 * u[trial],
                        }
                    )
    return pd.DataFrame(rows)


def _expected_k(df: pd.DataFrame, exp: str, variant: str, gains: str) -> int:
    sel = df[(df.experiment == exp) & (df.variant == variant) & (df.gains == gains)]
    return int(sel.success.sum())


def wilson(k: int, n: int, z: float = sps.norm.ppf(0.975)) -> tuple[float, float]:
    """Wilson score interval from its formula."""
    ph = k / n
    centre = (ph + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(ph * (1 - ph) / n + z * z / (4 * n * n))
    return centre - half, centre + half


# --------------------------------------------------------------------------- intervals


@pytest.mark.parametrize("k,n", [(0, 10), (1, 10), (7, 10), (10, 10), (3, 7), (1, 1), (50, 100)])
def test_wilson_matches_formula(k, n):
    lo, hi = stats.proportion_ci(k, n, method="wilson")
    elo, ehi = wilson(k, n)
    assert lo == pytest.approx(max(elo, 0.0), abs=1e-12)
    assert hi == pytest.approx(min(ehi, 1.0), abs=1e-12)
    assert 0.0 <= lo <= k / n <= hi <= 1.0


def test_wilson_seven_of_ten_hand_value():
    # z = 1.959964: centre 8.9207/13.8415 = 0.64449, half 0.24755
    lo, hi = stats.proportion_ci(7, 10)
    assert lo == pytest.approx(0.39677, abs=1e-4)
    assert hi == pytest.approx(0.89222, abs=1e-4)


@pytest.mark.parametrize("k,n", [(0, 10), (1, 10), (5, 10), (9, 10), (10, 10), (2, 3)])
@pytest.mark.parametrize("alpha", [0.05, 0.1])
def test_clopper_pearson_matches_beta_quantiles(k, n, alpha):
    lo, hi = stats.proportion_ci(k, n, alpha=alpha, method="clopper-pearson")
    elo = 0.0 if k == 0 else sps.beta.ppf(alpha / 2, k, n - k + 1)
    ehi = 1.0 if k == n else sps.beta.ppf(1 - alpha / 2, k + 1, n - k)
    assert lo == pytest.approx(elo, abs=1e-10)
    assert hi == pytest.approx(ehi, abs=1e-10)
    assert stats.proportion_ci(k, n, alpha=alpha, method="beta") == (lo, hi)


def test_proportion_ci_n_zero_and_bad_input():
    lo, hi = stats.proportion_ci(0, 0)
    assert math.isnan(lo) and math.isnan(hi)
    lo, hi = stats.proportion_ci(0, 0, method="clopper-pearson")
    assert math.isnan(lo) and math.isnan(hi)
    with pytest.raises(ValueError, match="0 <= k <= n"):
        stats.proportion_ci(11, 10)
    with pytest.raises(ValueError, match="unknown CI method"):
        stats.proportion_ci(1, 10, method="wald")
    with pytest.raises(ValueError, match="whole counts"):
        stats.proportion_ci(1.5, 10)


def test_format_cell():
    assert stats.format_cell(7, 10, *stats.proportion_ci(7, 10)) == "7/10, 0.70 [0.40, 0.89]"
    assert stats.format_cell(10, 10, *stats.proportion_ci(10, 10)) == "10/10, 1.00 [0.72, 1.00]"
    assert stats.format_cell(0, 0, math.nan, math.nan) == "0/0, n/a"


# --------------------------------------------------------------------------- McNemar


def test_mcnemar_hand_table():
    a = np.array([True] * 6 + [True] * 3 + [False] * 1)
    b = np.array([False] * 6 + [True] * 3 + [False] * 1)
    r = stats.mcnemar_exact(a, b)
    assert (r.b01, r.b10, r.b11, r.b00, r.n_pairs) == (0, 6, 3, 1, 10)
    assert r.p_value == pytest.approx(2 * 0.5**6)  # 0.03125
    assert r.better == "a"
    assert (r.a_only, r.b_only) == (6, 0)


def test_mcnemar_matches_binomtest_and_ties():
    rng = np.random.default_rng(0)
    a = rng.uniform(size=40) < 0.6
    b = rng.uniform(size=40) < 0.4
    r = stats.mcnemar_exact(a, b)
    disc = r.b01 + r.b10
    assert r.p_value == pytest.approx(sps.binomtest(r.b10, disc, 0.5).pvalue)
    same = stats.mcnemar_exact(a, a)
    assert same.p_value == 1.0 and same.better == "tie" and same.b01 == same.b10 == 0
    r2 = stats.mcnemar_exact([0, 0, 0], [1, 1, 0])
    assert r2.better == "b" and r2.b01 == 2
    with pytest.raises(ValueError, match="equal length"):
        stats.mcnemar_exact([True, False], [True])


# --------------------------------------------------------------------------- tables


def test_cell_table_values_and_format():
    df = make_fake_results(10, seed=3)
    cells = stats.cell_table(df)
    assert list(cells.columns[:3]) == ["experiment", "variant", "gains"]
    for col in ("k", "n", "p", "lo", "hi", "cell", "failures"):
        assert col in cells.columns
    for m in stats.METRIC_COLUMNS:
        assert f"median_{m}" in cells.columns
    assert (cells["n"] == 10).all()
    for r in cells.itertuples():
        assert r.k == _expected_k(df, r.experiment, r.variant, r.gains)
        lo, hi = stats.proportion_ci(r.k, r.n)
        assert r.cell == f"{r.k}/{r.n}, {r.k / r.n:.2f} [{lo:.2f}, {hi:.2f}]"
        sel = df[(df.experiment == r.experiment) & (df.variant == r.variant)]
        assert r.median_impact_peak_force_n == pytest.approx(sel.impact_peak_force_n.median())
        assert r.failures.count(":") <= 2
    # order: experiment, then the paper's variant order
    assert cells["variant"].tolist()[:4] == ["FF", "HS", "FF+HAC", "HS+HAC"]
    assert cells["experiment"].tolist() == ["exp1"] * 4 + ["exp2"] * 4


def test_cell_table_seven_of_ten():
    df = pd.DataFrame(
        {
            "experiment": "exp1",
            "variant": "FF",
            "gains": "none",
            "success": [True] * 7 + [False] * 3,
        }
    )
    cells = stats.cell_table(df)
    assert cells["cell"].tolist() == ["7/10, 0.70 [0.40, 0.89]"]
    assert math.isnan(cells["median_impact_peak_force_n"].iloc[0])  # absent column -> NaN


def test_table2_layout():
    df = make_fake_results(10, seed=1, gain_sets=("proposed", "large"))
    wide = stats.table2(df)
    assert wide.index.tolist() == [
        "FF",
        "HS",
        "FF+HAC (large)",
        "FF+HAC (proposed)",
        "HS+HAC (large)",
        "HS+HAC (proposed)",
    ]
    assert wide.columns.tolist() == ["exp1", "exp2"]
    cells = stats.cell_table(df)
    for r in cells.itertuples():
        assert wide.loc[stats.row_label(r.variant, r.gains), r.experiment] == r.cell
    # natural experiment order, missing cells shown as a dash
    df2 = df.copy()
    df2.loc[df2.experiment == "exp2", "experiment"] = "exp10"
    extra = df[(df.experiment == "exp1") & (df.variant == "FF")].assign(experiment="exp2")
    wide2 = stats.table2(pd.concat([df2, extra]))
    assert wide2.columns.tolist() == ["exp1", "exp2", "exp10"]
    assert wide2.loc["HS", "exp2"] == "—"


def test_table2_gains_missing_means_none():
    df = make_fake_results(6, seed=2)
    df["gains"] = df["gains"].astype(object)
    df.loc[df.variant.isin(["FF", "HS"]), "gains"] = None
    wide = stats.table2(df)
    assert wide.index.tolist() == ["FF", "HS", "FF+HAC (proposed)", "HS+HAC (proposed)"]


# --------------------------------------------------------------------------- pairing


def test_comparisons_counts_and_order():
    df = make_fake_results(30, seed=5)
    comp = stats.comparisons(df)
    first = ["experiment", "a", "b", "n_pairs", "a_only", "b_only", "p_value"]
    assert comp.columns.tolist()[:7] == first
    pairs = list(zip(comp.experiment, comp.a, comp.b, strict=True))
    for exp in ("exp1", "exp2"):
        assert (exp, "HS", "FF") in pairs
        assert (exp, "FF+HAC (proposed)", "FF") in pairs
        assert (exp, "HS+HAC (proposed)", "HS") in pairs
        assert (exp, "HS+HAC (proposed)", "FF+HAC (proposed)") in pairs
    assert len(comp) == 8
    # nested outcomes: the higher-probability variant never loses a pair
    for r in comp.itertuples():
        assert r.n_pairs == 30
        assert r.b_only == 0
        ka = _expected_k(df, r.experiment, *_vg(r.a))
        kb = _expected_k(df, r.experiment, *_vg(r.b))
        assert r.a_only == ka - kb
        expected_p = 1.0 if r.a_only == 0 else min(1.0, 2 * 0.5**r.a_only)
        assert r.p_value == pytest.approx(expected_p)
        assert r.p_holm >= r.p_value - 1e-15


def _vg(label: str) -> tuple[str, str]:
    if " (" in label:
        v, g = label.split(" (")
        return v, g.rstrip(")")
    return label, "none"


def test_comparisons_pair_by_terrain_not_row_order():
    df = make_fake_results(20, seed=7)
    ref = stats.comparisons(df)
    shuffled = df.sample(frac=1.0, random_state=11).reset_index(drop=True)
    pd.testing.assert_frame_equal(stats.comparisons(shuffled), ref)
    # paired() aligns by experiment + terrain_id: both experiments, 20 terrains each
    r = stats.paired(shuffled, {"variant": "FF+HAC", "gains": "proposed"}, {"variant": "FF"})
    assert r.n_pairs == 40 and r.b01 == 0  # FF succeeds only where FF+HAC does
    e1 = shuffled[shuffled.experiment == "exp1"]
    r1 = stats.paired(e1, {"variant": "FF+HAC", "gains": "proposed"}, {"variant": "FF"})
    assert r1.n_pairs == 20 and r1.b01 == 0
    assert r1.b10 == _expected_k(df, "exp1", "FF+HAC", "proposed") - _expected_k(
        df, "exp1", "FF", "none"
    )


def test_paired_inner_join_and_errors():
    df = make_fake_results(10, seed=4)
    # drop 3 FF rollouts of exp1: only 7 common terrains in exp1
    drop = df[(df.experiment == "exp1") & (df.variant == "FF") & (df.trial < 3)].index
    r = stats.paired(
        df.drop(drop).query("experiment == 'exp1'"),
        {"variant": "HS+HAC", "gains": "proposed"},
        {"variant": "FF"},
    )
    assert r.n_pairs == 7
    # no common terrains
    d2 = df.copy()
    d2.loc[d2.variant == "FF", "terrain_id"] = "other:" + d2.loc[d2.variant == "FF", "terrain_id"]
    with pytest.raises(ValueError, match="no common terrains"):
        stats.paired(d2, {"variant": "HS"}, {"variant": "FF"})
    # terrains are paired within an experiment only
    d3 = df.copy()
    d3["terrain_id"] = d3["trial"].astype(str)
    r3 = stats.paired(d3, {"variant": "HS"}, {"variant": "FF"})
    assert r3.n_pairs == 20
    # ambiguous key (two gain sets)
    d4 = make_fake_results(5, seed=1, gain_sets=("proposed", "small"))
    with pytest.raises(ValueError, match="narrow the key"):
        stats.paired(d4, {"variant": "FF+HAC"}, {"variant": "FF"})
    with pytest.raises(ValueError, match="selects no rows"):
        stats.paired(df, {"variant": "XX"}, {"variant": "FF"})


def test_comparisons_skip_absent_variants():
    df = make_fake_results(8, seed=9)
    comp = stats.comparisons(df[df.variant != "HS"])
    assert set(zip(comp.a, comp.b, strict=True)) == {
        ("FF+HAC (proposed)", "FF"),
        ("HS+HAC (proposed)", "FF+HAC (proposed)"),
    }
    assert len(comp) == 4  # two per experiment


# --------------------------------------------------------------------------- severity


def test_severity_curve():
    df = make_fake_results(40, seed=6)
    cur = stats.severity_curve(df, bins=4)
    assert set(cur.columns) >= {"bin", "bin_lo", "bin_hi", "bin_mid", "k", "n", "p", "lo", "hi"}
    for (exp, var, _g), g in cur.groupby(["experiment", "variant", "gains"]):
        assert len(g) == 4
        assert g["n"].sum() == 40
        assert g["k"].sum() == _expected_k(df, exp, var, _g)
        sev = df[df.experiment == exp].severity
        assert g["bin_lo"].min() == pytest.approx(sev.min())
        assert g["bin_hi"].max() == pytest.approx(sev.max())
    # harder terrain, lower success for FF+HAC in exp1 (success iff u < 0.8)
    ff = cur[(cur.experiment == "exp1") & (cur.variant == "FF+HAC")].sort_values("bin")
    assert ff["p"].iloc[0] == 1.0 and ff["p"].iloc[-1] < 1.0
    # explicit edges; empty bins get NaN
    cur2 = stats.severity_curve(df, bins=[0.0, 0.01, 0.02, 0.03, 0.05])
    last = cur2[cur2.bin == 3]
    assert (last["n"] == 0).all() and last["p"].isna().all() and last["lo"].isna().all()


# --------------------------------------------------------------------------- contract


def test_missing_columns_named():
    df = make_fake_results(3, seed=0).drop(columns=["success", "terrain_id"])
    with pytest.raises(stats.ResultsTableError, match="'success'") as ei:
        stats.comparisons(df)
    assert "'terrain_id'" in str(ei.value)
    with pytest.raises(ValueError, match="missing required column"):
        stats.table2(df)
    with pytest.raises(ValueError, match="'severity'"):
        stats.severity_curve(df.assign(success=True).drop(columns=["severity"]))
    with pytest.raises(ValueError, match="'max_tilt_deg'|'heel_angle_deg'"):
        stats.validate_results(df.drop(columns=["heel_angle_deg"]).assign(success=True))


def test_validate_results():
    df = make_fake_results(3, seed=0)
    out = stats.validate_results(df)
    assert out["success"].dtype == bool
    bad = df.copy()
    bad["failure_mode"] = bad["failure_mode"].astype(object)
    bad.loc[0, "failure_mode"] = "exploded"
    with pytest.raises(stats.ResultsTableError, match="exploded"):
        stats.validate_results(bad)
    nan_success = df.astype({"success": object})
    nan_success.loc[0, "success"] = None
    with pytest.raises(stats.ResultsTableError, match="missing value"):
        stats.cell_table(nan_success)
    with pytest.raises(stats.ResultsTableError, match="must be boolean"):
        stats.table2(df.assign(success="yes"))
    ints = df.assign(success=df["success"].astype(int))
    pd.testing.assert_frame_equal(stats.cell_table(ints), stats.cell_table(df))
