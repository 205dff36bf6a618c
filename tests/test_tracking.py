"""Fig. 6 and Fig. 7 as statistics over terrains (`analysis.tracking`): known effects on
synthetic results, the selection of rollouts, the files, the command's sweep and its
report record; no simulation."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from mjx_landing.analysis import tracking
from mjx_landing.errors import InvalidConfig

N_BOOT = 400
GROUPS = [("FF", "none"), ("HS+HAC", "large"), ("HS+HAC", "proposed"), ("HS+HAC", "small")]


def _frame(n: int = 40, effect: float = 1.0, seed: int = 0, fail=()) -> pd.DataFrame:
    """One row per rollout of the tracking sweep on ``n`` terrains. Each terrain has its
    own base errors; with ``effect`` 1, large gains have a foot z error 1 mm and a foot z
    velocity error 0.01 m/s lower, and CoM and ZMP errors 0.5 mm higher, than small gains
    on every terrain (proposed halfway), and HS+HAC's placement error is 3 mm below FF's.
    ``fail``: (group, terrain) pairs whose rollout failed."""
    rng = np.random.default_rng(seed)
    shift = {"large": 1.0, "proposed": 0.5, "small": 0.0, "none": 0.0}
    rows = []
    for t in range(n):
        fz, fv = 0.010 + 0.004 * rng.random(), 0.18 + 0.04 * rng.random()
        com, zmp = 0.006 + 0.002 * rng.random(), 0.025 + 0.004 * rng.random()
        pl = 0.02 + 0.01 * rng.random()
        for v, g in GROUPS:
            s = effect * shift[g]
            rows.append(
                {
                    "experiment": "exp1", "variant": v, "gains": g, "trial": t,
                    "terrain_id": f"0:exp1:{t}", "success": ((v, g), t) not in set(fail),
                    "foot_z_error_m": fz - 0.001 * s, "foot_z_vel_error_mps": fv - 0.01 * s,
                    "com_error_rms_m": com + 0.0005 * s, "zmp_error_rms_m": zmp + 0.0005 * s,
                    "foot_placement_error_max_m": pl + (0.003 * effect if v == "FF" else 0.0),
                    "impact_peak_force_n": 600.0 + 10 * rng.random(),
                }
            )  # fmt: skip
    return pd.DataFrame(rows)


def _row(table: pd.DataFrame, **key) -> pd.Series:
    sel = np.ones(len(table), dtype=bool)
    for k, v in key.items():
        sel &= (table[k] == v).to_numpy()
    assert sel.sum() == 1, key
    return table[sel].iloc[0]


def test_a_known_trade_off_holds_with_intervals_excluding_zero():
    t = tracking.tracking_tables(_frame(), n_boot=N_BOOT)
    lg, sg = "HS+HAC (large)", "HS+HAC (small)"
    for metric, diff in [("foot_z_error_m", -0.001), ("foot_z_vel_error_mps", -0.01),
                         ("com_error_rms_m", 0.0005), ("zmp_error_rms_m", 0.0005)]:  # fmt: skip
        r = _row(t.paired, figure="Fig. 6", a=lg, b=sg, metric=metric)
        assert r["diff"] == pytest.approx(diff, rel=1e-6)
        assert r["excludes_0"] and r["lo"] == pytest.approx(diff, rel=1e-6)
        assert r["frac_a_lower"] == (1.0 if diff < 0 else 0.0)
        assert r["p_holm"] < 1e-6 and r["p_holm"] >= r["p_value"]
    whole = _row(t.verdicts, figure="Fig. 6", metric="all")
    assert whole["verdict"] == "holds"
    # Fig. 7: HS+HAC's placement is lower everywhere, its ZMP error higher (the same base
    # plus 0.25 mm): the claim is contradicted by its ZMP part.
    pl = _row(t.paired, figure="Fig. 7", metric="foot_placement_error_max_m")
    assert pl["a"] == "HS+HAC (proposed)" and pl["b"] == "FF"
    assert pl["diff"] == pytest.approx(-0.003) and pl["frac_a_lower"] == 1.0
    assert (
        _row(t.verdicts, figure="Fig. 7", metric="foot_placement_error_max_m")["verdict"] == "holds"
    )
    assert _row(t.verdicts, figure="Fig. 7", metric="all")["verdict"] == "contradicted"


def test_no_effect_does_not_hold():
    t = tracking.tracking_tables(_frame(effect=0.0), n_boot=N_BOOT)
    assert set(t.verdicts.loc[t.verdicts["metric"] == "all", "verdict"]) == {"not shown"}
    r = _row(t.paired, figure="Fig. 6", a="HS+HAC (large)", b="HS+HAC (small)",
             metric="com_error_rms_m")  # fmt: skip
    assert r["diff"] == 0.0 and r["frac_tie"] == 1.0 and r["p_value"] == 1.0


def test_noisy_differences_have_intervals_about_the_true_median():
    """Per-terrain differences N(-1 mm, 2 mm): the interval of the median difference
    holds -1 mm, and the medians of each group sit within their intervals."""
    df = _frame(n=300, effect=0.0)
    rng = np.random.default_rng(3)
    large = (df["gains"] == "large").to_numpy()
    df.loc[large, "foot_z_error_m"] += rng.normal(-0.001, 0.002, large.sum())
    t = tracking.tracking_tables(df, n_boot=N_BOOT)
    r = _row(t.paired, figure="Fig. 6", a="HS+HAC (large)", b="HS+HAC (small)",
             metric="foot_z_error_m")  # fmt: skip
    assert r["lo"] < -0.001 < r["hi"] and r["hi"] < 0
    d = df[large]["foot_z_error_m"].to_numpy() - df[df["gains"] == "small"]["foot_z_error_m"]
    assert r["p_value"] == pytest.approx(sps.wilcoxon(d.to_numpy()).pvalue, rel=1e-9)
    m = t.medians
    assert ((m["lo"] <= m["median"]) & (m["median"] <= m["hi"])).all()


def test_only_terrains_where_every_compared_rollout_succeeded_count():
    fail = [(("HS+HAC", "small"), 0), (("FF", "none"), 1), (("FF", "none"), 2)]
    df = _frame(n=10, fail=fail)
    t = tracking.tracking_tables(df, n_boot=N_BOOT)
    c = t.counts.set_index(["figure", "group"])
    assert c.loc[("Fig. 6", "HS+HAC (small)"), "successes"] == 9
    assert c.loc[("Fig. 6", "HS+HAC (large)"), "kept"] == 9  # terrain 0 out for all three
    assert c.loc[("Fig. 7", "FF"), "kept"] == 8
    assert c.loc[("Fig. 7", "FF"), "terrains"] == 10
    assert set(t.values.loc[t.values["figure"] == "Fig. 6", "terrain"]) == {
        f"0:exp1:{i}" for i in range(1, 10)
    }
    everything = tracking.tracking_tables(df, n_boot=N_BOOT, selection="all")
    assert set(everything.counts["kept"]) == {10}


def test_results_seed_and_order_do_not_change_the_tables():
    df = _frame(n=20)
    a = tracking.tracking_tables(df, n_boot=N_BOOT, seed=4)
    b = tracking.tracking_tables(df.sample(frac=1.0, random_state=1), n_boot=N_BOOT, seed=4)
    pd.testing.assert_frame_equal(a.paired, b.paired)
    pd.testing.assert_frame_equal(a.medians, b.medians)


def test_small_samples_get_the_exact_signed_rank_p_with_ties():
    """Ten terrains, tied and zero differences: p by enumerating the 2**9 sign flips,
    as scipy's permutation test gives it."""
    df = _frame(n=10, effect=0.0)
    large = (df["gains"] == "large").to_numpy()
    d = np.array([1, 1, 2, -1, 3, 3, 3, -2, 0, 4]) * 1e-4
    df["com_error_rms_m"] = 0.005  # one base, so that equal d are equal differences
    df.loc[large, "com_error_rms_m"] += d
    t = tracking.tracking_tables(df, n_boot=N_BOOT)
    r = _row(t.paired, figure="Fig. 6", a="HS+HAC (large)", b="HS+HAC (small)",
             metric="com_error_rms_m")  # fmt: skip
    assert r["p_value"] == pytest.approx(0.0625)
    assert r["frac_a_lower"] == pytest.approx(0.2) and r["frac_tie"] == pytest.approx(0.1)


def test_holm_matches_the_step_down_rule():
    p = [0.01, 0.04, 0.03, float("nan"), 0.2]
    adj = tracking.holm(p)
    assert np.isnan(adj[3])
    np.testing.assert_allclose(adj[[0, 2, 1, 4]], [0.04, 0.09, 0.09, 0.2])


def test_write_tracking_writes_the_three_files(tmp_path):
    meta = {"seed": 2, "device": "cpu", "wall time [s]": 12.5, "title": "T", "setup": "paper"}
    paths = tracking.write_tracking(tmp_path, _frame(n=12), meta, n_boot=N_BOOT)
    assert [p.name for p in paths] == ["tracking.md", "tracking.csv", "tracking.png"]
    md = paths[0].read_text()
    assert md.startswith("# T\n") and "wall time: 12.5 s" in md and "- setup: paper" in md
    assert "**holds**" in md and "## Rollouts counted" in md and "Wilcoxon p" in md
    csv = pd.read_csv(paths[1])
    assert set(csv["kind"]) == {"median", "difference"}
    assert paths[2].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_only_fig7_rollouts_give_fig7_alone(tmp_path):
    df = _frame(n=8)
    df = df[df["gains"].isin(["none", "proposed"])]
    t = tracking.tracking_tables(df, n_boot=N_BOOT)
    assert set(t.paired["figure"]) == {"Fig. 7"}
    md = tracking.write_tracking(tmp_path, df, n_boot=N_BOOT)[0].read_text()
    assert "## Fig. 6: HS+HAC at each gain set\n\n_Not in these results._" in md


@pytest.mark.parametrize(
    "df, kw, match",
    [
        (_frame(n=3).drop(columns=["success"]), {}, "missing column"),
        (_frame(n=3).iloc[:0], {}, "no rows"),
        (_frame(n=3).assign(variant="HS"), {}, "neither two of"),
        (pd.concat([_frame(n=3), _frame(n=3)]), {}, "repeat a"),
        (_frame(n=3).assign(success="maybe"), {}, "boolean"),
        (_frame(n=3), {"selection": "some"}, "selection must be one of"),
        (_frame(n=3), {"n_boot": 5}, "n_boot must be"),
        ([1, 2], {}, "must be a pandas DataFrame"),
    ],
)
def test_bad_input_is_refused_with_one_sentence(df, kw, match):
    with pytest.raises(InvalidConfig, match=match) as e:
        tracking.tracking_tables(df, **kw)
    msg = str(e.value)
    assert msg.endswith(".") and "\n" not in msg


# --------------------------------------------------------------------------- command


def _args(**kw) -> argparse.Namespace:
    d = dict(experiment="exp1", seed=2, chunk_size=None, setup=None, layout=None)
    return argparse.Namespace(**(d | kw))


def test_the_command_sweep_holds_both_figures_rollouts():
    from mjx_landing.cli import tracking as tracking_cli

    s = tracking_cli.tracking_spec(_args(setup="paper"), 5)
    assert s.variants == ("FF", "HS+HAC") and s.terrains == 5 and s.seed == 2
    assert [g.name for g in s.gains] == ["large", "proposed", "small"]
    assert [e.terrain for e in s.experiments] == ["exp1"] and s.setup == "paper"
    assert s.n_rollouts == 5 * 4  # FF once, HS+HAC per gain set
    assert (
        tracking_cli.tracking_spec(_args(experiment="exp2", layout="grid"), 1)
        .experiments[0]
        .terrain
        == "exp2_grid"
    )


def test_bad_command_input_fails_before_jax(capsys):
    from mjx_landing import cli

    assert cli.main(["tracking", "--terrains", "0", "--out", "/tmp/x"]) == 2
    assert "--terrains must be a positive integer" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["tracking", "--experiment", "exp9", "--out", "/tmp/x"])


def test_a_tracking_folder_is_reported_as_tracking(tmp_path, capsys):
    """The command's sweep run with fake chunks: `report DIR` writes tracking.md/csv/png
    from the record in run.json, not a Table II."""
    from test_sweep import fake_metrics

    from mjx_landing import campaign, cli
    from mjx_landing.cli import tracking as tracking_cli

    spec = tracking_cli.tracking_spec(_args(), 6)
    out = tmp_path / "t"
    df = campaign.run_sweep(spec, out, fake_metrics, progress=False)
    assert sorted(set(zip(df["variant"], df["gains"], strict=True))) == sorted(GROUPS)
    run = json.loads((out / "run.json").read_text())
    run["report"] = {"kind": "tracking", "title": "t", "meta": {"seed": 2, "title": "t"}}
    (out / "run.json").write_text(json.dumps(run))
    assert cli.main(["report", str(out)]) == 0
    assert (out / "tracking.md").read_text().startswith("# t\n")
    assert not (out / "table2.md").exists()
    assert "tracking.md" in capsys.readouterr().out
