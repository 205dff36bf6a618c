"""The robustness margin s50: the fit rule, its censoring, the terrain bootstrap and the
paired differences, on synthetic data with a known s50."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mjx_landing.analysis import margin
from mjx_landing.errors import InvalidConfig

LEVELS = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5])


def _sigmoid(z):
    return 1.0 / (1.0 + np.exp(-z))


def _threshold_rows(name: str, s50: float, u: np.ndarray, scale: float = 0.3) -> pd.DataFrame:
    """Terrain t fails from its own critical severity s50 + scale * logit(u_t) on: success
    is monotone along each terrain and the success curve is logistic with that s50."""
    crit = s50 + scale * np.log(u / (1.0 - u))
    rows = [(name, t, s, bool(s < crit[t])) for t in range(u.size) for s in LEVELS]
    return pd.DataFrame(rows, columns=["variant", "trial", "severity", "success"])


def _pava_decreasing(y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Textbook pool-adjacent-violators (non-increasing), one block merge at a time."""
    blocks = [[float(v), float(wi), 1] for v, wi in zip(y, w, strict=True)]
    i = 0
    while i < len(blocks) - 1:
        if blocks[i][0] < blocks[i + 1][0]:  # violates non-increasing: pool
            v0, w0, c0 = blocks[i]
            v1, w1, c1 = blocks[i + 1]
            blocks[i : i + 2] = [[(v0 * w0 + v1 * w1) / (w0 + w1), w0 + w1, c0 + c1]]
            i = max(i - 1, 0)
        else:
            i += 1
    return np.concatenate([[v] * c for v, _, c in blocks])


# --------------------------------------------------------------------------- fit_s50


def test_logistic_fit_recovers_s50_within_four_standard_errors():
    """Independent rollouts from P = sigmoid(-4 (s - 1.3)), 400 per level: the ML s50 is
    within 4 delta-method standard errors (from the Fisher information at the true
    curve, so the tolerance follows from the sample size) of the true 1.3."""
    rng = np.random.default_rng(11)
    s50_true, slope, n_per = 1.3, -4.0, 400
    s = np.repeat(LEVELS, n_per)
    y = rng.random(s.size) < _sigmoid(slope * (s - s50_true))
    fit = margin.fit_s50(s, y)
    assert fit.method == "logistic" and fit.censored is None
    a, b = -slope * s50_true, slope  # intercept, slope of the true curve
    p = _sigmoid(a + b * LEVELS)
    X = np.stack([np.ones_like(LEVELS), LEVELS], axis=1)
    info = (X * (n_per * p * (1 - p))[:, None]).T @ X
    grad = np.array([-1.0 / b, a / b**2])  # d(-a/b)/d(a, b)
    se = float(np.sqrt(grad @ np.linalg.solve(info, grad)))
    assert se < 0.03  # the data pin s50 down: the test is not vacuous
    assert abs(fit.s50 - s50_true) < 4 * se
    assert fit.slope < 0
    np.testing.assert_allclose(fit.curve([fit.s50]), [0.5], atol=1e-9)


def test_separated_step_gives_finite_logistic_with_the_midpoint():
    s = np.repeat(LEVELS, 10)
    fit = margin.fit_s50(s, s < 1.2)  # all succeed up to 1.0, all fail from 1.5
    assert fit.method == "logistic" and fit.censored is None
    assert np.isfinite(fit.slope) and fit.slope < 0
    assert fit.s50 == pytest.approx(1.25, abs=1e-6)


def test_isotonic_on_a_step_function():
    s = np.repeat(LEVELS, 10)
    fit = margin.fit_s50(s, s < 1.2, method="isotonic")
    assert fit.method == "isotonic"
    assert fit.monotone == (1.0, 1.0, 1.0, 0.0, 0.0, 0.0)
    assert fit.s50 == pytest.approx(1.25)  # linear between (1.0, 1) and (1.5, 0)
    # a step that rests on 0.5 over [0.5, 1.0]: the middle of that stretch
    s4 = np.repeat([0.0, 0.5, 1.0, 1.5], 10)
    y4 = np.r_[[True] * 10, [True, False] * 5, [True, False] * 5, [False] * 10]
    assert margin.fit_s50(s4, y4, method="isotonic").s50 == pytest.approx(0.75)


def test_isotonic_fallback_when_the_logistic_slope_would_be_positive():
    """A drop after the first level and a rise after it: the free logistic slope is
    positive, the constraint puts it at 0 (degenerate), so the monotone curve decides:
    PAVA pools levels 1-3 to 14/60 and the crossing is interpolated from (0, 1)."""
    s = np.r_[[0.0] * 2, [1.0] * 20, [2.0] * 20, [3.0] * 20]
    y = np.r_[[1] * 2, [0] * 20, [1] * 5 + [0] * 15, [1] * 9 + [0] * 11].astype(bool)
    fit = margin.fit_s50(s, y)
    assert fit.method == "isotonic" and fit.censored is None
    assert fit.slope == 0.0
    q = 14 / 60
    np.testing.assert_allclose(fit.monotone, [1.0, q, q, q])
    assert fit.s50 == pytest.approx(0.5 / (1.0 - q))


def test_monotone_curve_is_the_pool_adjacent_violators_solution():
    rng = np.random.default_rng(3)
    for _ in range(50):
        K = int(rng.integers(2, 9))
        n = rng.integers(1, 12, size=K)
        k = rng.binomial(n, rng.random(K))
        s = np.repeat(np.arange(K, dtype=float), n)
        y = np.concatenate([[True] * ki + [False] * (ni - ki) for ki, ni in zip(k, n, strict=True)])
        fit = margin.fit_s50(s, y)
        np.testing.assert_allclose(fit.monotone, _pava_decreasing(k / n, n), atol=1e-12)


def test_censoring_both_ways():
    s = np.repeat(LEVELS, 20)
    up = margin.fit_s50(s, np.ones(s.size, dtype=bool))
    assert (up.censored, up.s50) == ("above", 2.5)
    # still >= 50 % at the highest level: censored, not extrapolated past it
    mostly = margin.fit_s50(s, (s < 2.2) | (np.arange(s.size) % 20 < 12))
    assert (mostly.censored, mostly.s50) == ("above", 2.5)
    down = margin.fit_s50(s, np.zeros(s.size, dtype=bool))
    assert (down.censored, down.s50) == ("below", 0.0)
    low = margin.fit_s50(s, np.arange(s.size) % 20 < 8)  # 40 % everywhere
    assert (low.censored, low.s50) == ("below", 0.0)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (([0.0, 0.0, 0.0], [True, False, True]), "at least 2 severity levels"),
        (([0.0, 1.0], [True]), "one value per rollout"),
        (([0.0, np.nan], [True, False]), "finite"),
        (([0.0, 1.0], ["yes", "no"]), "boolean"),
    ],
)
def test_fit_s50_rejects_bad_input(args, match):
    with pytest.raises(InvalidConfig, match=match):
        margin.fit_s50(*args)


# --------------------------------------------------------------------------- margin_table


def test_bootstrap_interval_covers_the_true_s50_and_shrinks_with_terrains():
    rng = np.random.default_rng(5)
    widths = {}
    for n in (50, 400):
        pv, paired = margin.margin_table(_threshold_rows("FF", 1.3, rng.random(n)), n_boot=1000)
        r = pv.iloc[0]
        assert r["n_terrains"] == n and r["n_levels"] == LEVELS.size
        assert r["lo"] <= 1.3 <= r["hi"]
        assert r["lo"] <= r["s50"] <= r["hi"]
        widths[n] = r["hi"] - r["lo"]
        assert paired.empty
    # width ~ 1/sqrt(N): 8x the terrains gives about 0.35x; 0.6x leaves room for noise
    assert widths[400] < 0.6 * widths[50]


def test_bootstrap_coverage_is_near_nominal():
    """40 independent data sets of 60 terrains: the 95 % interval covers the true s50 in
    at least 33 (fewer has probability 0.07 % at 95 % coverage)."""
    rng = np.random.default_rng(8)
    covered = 0
    for rep in range(40):
        pv, _ = margin.margin_table(_threshold_rows("FF", 1.3, rng.random(60)), 300, seed=rep)
        covered += bool(pv["lo"].iloc[0] <= 1.3 <= pv["hi"].iloc[0])
    assert covered >= 33


def test_paired_difference_of_known_margins():
    rng = np.random.default_rng(7)
    n = 150
    df = pd.concat(
        [
            _threshold_rows("FF", 1.0, rng.random(n)),
            _threshold_rows("FF+HAC", 1.5, rng.random(n)),
        ]
    )
    pv, paired = margin.margin_table(df, n_boot=1000, seed=1)
    assert list(pv["variant"]) == ["FF", "FF+HAC"]
    assert len(paired) == 1
    r = paired.iloc[0]
    assert (r["a"], r["b"]) == ("FF+HAC", "FF")  # the later variant minus the earlier
    assert r["diff"] == pytest.approx(r["s50_a"] - r["s50_b"])
    assert r["lo"] > 0 and r["excludes_0"]
    assert r["lo"] <= 0.5 <= r["hi"]
    assert r["p_value"] < 0.01
    assert r["n_common"] == n


def test_identical_and_equal_variants_give_intervals_containing_zero():
    rng = np.random.default_rng(9)
    u = rng.random(120)
    same = pd.concat([_threshold_rows("FF", 1.2, u), _threshold_rows("HS", 1.2, u)])
    _, paired = margin.margin_table(same, n_boot=500)
    r = paired.iloc[0]
    assert (r["diff"], r["lo"], r["hi"], r["p_value"]) == (0.0, 0.0, 0.0, 1.0)
    assert not r["excludes_0"]
    # the same true s50 on independent terrain draws
    other = pd.concat([_threshold_rows("FF", 1.2, u), _threshold_rows("HS", 1.2, rng.random(120))])
    _, paired = margin.margin_table(other, n_boot=1000)
    r = paired.iloc[0]
    assert r["lo"] <= 0 <= r["hi"] and not r["excludes_0"]
    assert r["p_value"] > 0.05


def test_a_censored_margin_makes_the_difference_a_bound():
    rng = np.random.default_rng(12)
    df = pd.concat(
        [_threshold_rows("FF", 1.0, rng.random(60)), _threshold_rows("HS", 9.0, rng.random(60))]
    )
    pv, paired = margin.margin_table(df, n_boot=200)
    assert pd.isna(pv["censored"].iloc[0]) and pv["censored"].iloc[1] == "above"
    assert pv["boot_censored"].tolist()[1] == 1.0
    r = paired.iloc[0]
    assert (r["a"], r["b"], r["bound"]) == ("HS", "FF", "lower")
    assert r["diff"] == pytest.approx(2.5 - pv["s50"].iloc[0])


def test_margin_table_is_deterministic_and_uses_the_same_terrains_for_all_variants():
    rng = np.random.default_rng(4)
    df = pd.concat([_threshold_rows(v, s, rng.random(40)) for v, s in (("FF", 1.0), ("HS", 1.2))])
    a = margin.margin_table(df, n_boot=200, seed=3)
    b = margin.margin_table(df.sample(frac=1.0, random_state=1), n_boot=200, seed=3)
    pd.testing.assert_frame_equal(a[0], b[0])
    pd.testing.assert_frame_equal(a[1], b[1])
    c = margin.margin_table(df, n_boot=200, seed=4)
    assert not c[0]["lo"].equals(a[0]["lo"])


def test_variant_order_and_explicit_pairs():
    rng = np.random.default_rng(6)
    names = ["HS+HAC", "FF+HAC[proposed]", "FF", "HS"]
    df = pd.concat([_threshold_rows(v, 1.0 + 0.2 * i, rng.random(30)) for i, v in enumerate(names)])
    pv, paired = margin.margin_table(df, n_boot=100)
    assert list(pv["variant"]) == ["FF", "HS", "FF+HAC[proposed]", "HS+HAC"]
    assert len(paired) == 6
    _, one = margin.margin_table(df, n_boot=100, pairs=[("HS", "FF")])
    assert list(zip(one["a"], one["b"], strict=True)) == [("HS", "FF")]
    with pytest.raises(InvalidConfig, match="'XX'"):
        margin.margin_table(df, n_boot=100, pairs=[("XX", "FF")])


def test_level_table_has_wilson_intervals():
    df = _threshold_rows("FF", 1.3, np.random.default_rng(1).random(20))
    lv = margin.level_table(df)
    assert list(lv["severity"]) == list(LEVELS)
    assert (lv["n"] == 20).all()
    assert ((lv["lo"] <= lv["p"]) & (lv["p"] <= lv["hi"])).all()
    assert lv["cell"].iloc[0].startswith("20/20, 1.00 [")


@pytest.mark.parametrize(
    ("df", "match"),
    [
        (pd.DataFrame({"variant": ["FF"], "trial": [0], "severity": [1.0]}), "'success'"),
        (pd.DataFrame(columns=["variant", "trial", "severity", "success"]), "no rows"),
        (
            pd.DataFrame(
                {
                    "variant": ["FF"] * 2,
                    "trial": [0, 1],
                    "severity": [1.0, 1.0],
                    "success": [True, False],
                }
            ),
            "at least 2",
        ),
        ([1, 2], "DataFrame"),
    ],
)
def test_margin_table_rejects_bad_input(df, match):
    with pytest.raises(InvalidConfig, match=match):
        margin.margin_table(df, n_boot=10)


# --------------------------------------------------------------------------- files


def test_write_margin_writes_the_three_files(tmp_path):
    rng = np.random.default_rng(2)
    df = pd.concat(
        [
            _threshold_rows("FF", 0.9, rng.random(40)),
            _threshold_rows("FF+HAC[proposed]", 1.6, rng.random(40)),
        ]
    )
    meta = {"seed": 17, "device": "NVIDIA H100", "wall_time_s": 12.5, "preset": "exp2"}
    paths = margin.write_margin(tmp_path, df, meta, n_boot=200)
    assert [p.name for p in paths] == ["margin.md", "margin.csv", "margin.png"]
    md = paths[0].read_text()
    assert md.startswith("# Robustness margin")
    assert "N terrains: 40; levels: 0, 0.5, 1, 1.5, 2, 2.5; seed: 17; device: NVIDIA H100" in md
    assert "wall time: 12.5 s" in md and "- preset: exp2" in md
    for section in ("## s50 per variant", "## Paired differences", "## Success by severity"):
        assert section in md
    assert "| FF+HAC[proposed] | FF |" in md
    assert "| FF | 40 | 6 |" in md
    assert "40/40, 1.00" in md
    assert "terrain(s): a bootstrap" not in md  # 40 terrains: no warning
    few = margin.write_margin(tmp_path / "few", df[df["trial"] < 3], meta, n_boot=50)
    assert "_Only 3 terrain(s): a bootstrap" in few[0].read_text()
    csv = pd.read_csv(paths[1])
    assert list(csv["variant"]) == ["FF", "FF+HAC[proposed]"]
    assert {"s50", "lo", "hi", "method", "censored"} <= set(csv.columns)
    png = paths[2].read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert not list(tmp_path.glob(".*.tmp"))


def test_write_margin_one_censored_variant(tmp_path):
    df = _threshold_rows("HS+HAC", 5.0, np.random.default_rng(0).random(25))
    paths = margin.write_margin(tmp_path, df, {})
    md = paths[0].read_text()
    assert "nothing to pair" in md
    assert "| HS+HAC | 25 | 6 | >= 2.50 |" in md
    assert "above" in md
    assert pd.read_csv(paths[1])["censored"].tolist() == ["above"]
    assert paths[2].stat().st_size > 0


def test_a_margin_folder_is_reported_as_a_margin(tmp_path, capsys):
    """The margin command's sweep (one experiment per level on the same terrains), run
    with fake chunks: `report DIR` writes margin.md/csv/png from the record in run.json,
    not a Table II."""
    import argparse
    import json

    from test_sweep import fake_metrics

    from mjx_landing import campaign, cli
    from mjx_landing.cli import margin as margin_cli

    args = argparse.Namespace(
        variants=["FF", "HS+HAC"], levels=3, max_severity=2.0, seed=5, terrain="exp2",
        gains=None, chunk_size=None, setup=None, layout=None,
    )  # fmt: skip
    spec = margin_cli.margin_spec(args, 6)
    assert [e.name for e in spec.experiments] == ["s0", "s1", "s2"]
    assert {e.overrides_dict["tile_thickness"] for e in spec.experiments} != {0.1}
    out = tmp_path / "m"
    df = campaign.run_sweep(spec, out, fake_metrics, progress=False)
    sev = {e.name: float(e.overrides_dict["severity"]) for e in spec.experiments}
    frame = margin.results_frame(df, sev)
    assert sorted(frame["severity"].unique()) == [0.0, 1.0, 2.0] and len(frame) == len(df)
    run = json.loads((out / "run.json").read_text())
    run["report"] = {"kind": "margin", "title": "t", "meta": {"seed": 5}, "severities": sev}
    (out / "run.json").write_text(json.dumps(run))
    assert cli.main(["report", str(out)]) == 0
    assert (out / "margin.md").is_file() and not (out / "table2.md").exists()
    assert "margin.md" in capsys.readouterr().out
