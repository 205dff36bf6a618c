"""The calibration rule of the swing-foot bandwidth factor, on a fake simulator whose FF
success ratio against the factor is known."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from mjx_landing.analysis import calibration as cal
from mjx_landing.errors import InvalidConfig

GRID = (1.0, 1.25, 1.5, 1.75, 2.0)
N_TERRAINS = 20


def _fake_simulator(rate, n=N_TERRAINS, calls=None):
    """``simulate(factors)``: FF succeeds on the first ``round(rate(b) * n)`` terrains."""

    def simulate(factors):
        if calls is not None:
            calls.append(list(factors))
        rows = [
            {"factor": b, "trial": t, "success": t < round(rate(b) * n)}
            for b in factors
            for t in range(n)
        ]
        return pd.DataFrame(rows)

    return simulate


def _step_rate(b: float) -> float:
    return 1.0 if b <= 1.4 else 0.05


def test_rule_is_complete():
    rule = cal.CALIBRATION_RULE
    for part in (
        "smallest",
        "FF",
        "no HAC",
        "10 %",
        "Experiment 2",
        "calibration seed",
        "K_p",
        "b^2",
        "K_v",
        "1, 1.25, 1.5, 1.75, 2",
        "Nothing else is tuned",
    ):
        assert part in rule, part
    assert cal.rule_text((2.0, 1.0), 0.2).count("{1, 2}") == 1


def test_fake_simulator_gives_the_known_factor():
    calls = []
    choice = cal.run_calibration(_fake_simulator(_step_rate, calls=calls), GRID, 0.10)
    assert calls == [list(GRID)]  # one call, the grid in increasing order
    assert choice.factor == 1.5
    t = choice.table
    assert list(t["factor"]) == list(GRID)
    assert list(t["successes"]) == [20, 20, 1, 1, 1]
    assert list(t["qualifies"]) == [False, False, True, True, True]
    assert list(t["chosen"]) == [False, False, True, False, False]
    assert ((t["lo"] <= t["rate"]) & (t["rate"] <= t["hi"])).all()
    assert choice.rule == cal.rule_text(GRID, 0.10)


def test_grid_order_does_not_matter_and_the_threshold_is_inclusive():
    shuffled = (2.0, 1.0, 1.75, 1.25, 1.5)
    assert cal.run_calibration(_fake_simulator(_step_rate), shuffled).factor == 1.5
    # 2/20 = 10 % exactly qualifies; 3/20 does not
    assert cal.choose_factor({1.0: (3, 20), 1.5: (2, 20), 2.0: (0, 20)}).factor == 1.5
    assert cal.choose_factor({2.0: (0, 20), 1.0: (2, 20)}).factor == 1.0


def test_none_when_no_factor_qualifies():
    choice = cal.run_calibration(_fake_simulator(lambda b: 0.5), GRID)
    assert choice.factor is None
    assert not choice.table["qualifies"].any() and not choice.table["chosen"].any()


def test_choose_factor_from_a_dataframe():
    df = pd.DataFrame({"factor": [1.5, 1.0], "successes": [0, 9], "n": [10, 10]})
    choice = cal.choose_factor(df, threshold=0.1)
    assert choice.factor == 1.5
    assert choice.grid == (1.0, 1.5)


@pytest.mark.parametrize(
    ("rates", "match"),
    [
        ({}, "empty"),
        ({1.0: (5, 4)}, "0 <= successes <= n"),
        ({1.0: (0, 0)}, "n >= 1"),
        ({-1.0: (0, 10)}, "positive"),
        (pd.DataFrame({"factor": [1.0, 1.0], "successes": [0, 1], "n": [10, 10]}), "repeats"),
        (pd.DataFrame({"factor": [1.0]}), "'successes'"),
    ],
)
def test_choose_factor_rejects_bad_counts(rates, match):
    with pytest.raises(InvalidConfig, match=match):
        cal.choose_factor(rates)


def test_run_calibration_checks_what_the_simulator_returns():
    def other_terrains(factors):
        df = _fake_simulator(_step_rate)(factors)
        return df[~((df["factor"] == 2.0) & (df["trial"] == 0))]

    with pytest.raises(InvalidConfig, match="same trials"):
        cal.run_calibration(other_terrains, GRID)
    with pytest.raises(InvalidConfig, match="no rollouts for factor 2"):
        cal.run_calibration(lambda f: _fake_simulator(_step_rate)(f[:-1]), GRID)
    with pytest.raises(InvalidConfig, match="threshold"):
        cal.run_calibration(_fake_simulator(_step_rate), GRID, threshold=1.5)


def test_write_calibration(tmp_path):
    choice = cal.run_calibration(_fake_simulator(_step_rate), GRID)
    meta = {"seed": 1001, "device": "NVIDIA H100", "wall_time_s": 42.0}
    paths = cal.write_calibration(tmp_path, choice, meta)
    assert [p.name for p in paths] == [
        "calibration.md",
        "calibration.csv",
        "calibration.png",
        "calibration.json",
    ]
    md = paths[0].read_text()
    assert choice.rule in md
    assert md.index(choice.rule) < md.index("| b |")  # the rule first
    assert "| 1.5 | 1/20 | 0.05 |" in md and "**chosen**" in md
    assert "Chosen factor: **b = 1.5**" in md
    csv = pd.read_csv(paths[1])
    assert list(csv["factor"]) == list(GRID)
    assert paths[2].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rec = json.loads(paths[3].read_text())
    assert rec["rule"] == choice.rule
    assert (rec["threshold"], rec["grid"], rec["chosen_factor"]) == (0.1, list(GRID), 1.5)
    assert (rec["seed"], rec["device"], rec["wall_time_s"]) == (1001, "NVIDIA H100", 42.0)
    assert len(rec["table"]) == len(GRID)


def test_write_calibration_without_a_choice(tmp_path):
    choice = cal.run_calibration(_fake_simulator(lambda b: 0.5), GRID)
    paths = cal.write_calibration(tmp_path, choice, {})
    assert "No factor on the grid qualifies" in paths[0].read_text()
    rec = json.loads(paths[3].read_text())
    assert rec["chosen_factor"] is None and rec["seed"] is None


def test_the_command_and_the_rule_share_the_grid_written_in_the_docs():
    from pathlib import Path

    from mjx_landing.cli import calibrate

    assert calibrate.DEFAULT_GRID == cal.DEFAULT_GRID
    docs = (Path(__file__).resolve().parents[1] / "docs" / "setups.md").read_text()
    assert "{" + ", ".join(f"{b:g}" for b in cal.DEFAULT_GRID) + "}" in docs
