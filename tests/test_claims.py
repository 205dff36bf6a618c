"""The verdicts on the paper's claims (analysis.claims) on synthetic results with known
answers, and their section in table2.md."""

import numpy as np
import pandas as pd
import pytest

from mjx_landing.analysis import claims, report


def _results(success: dict[str, dict[str, np.ndarray]]) -> pd.DataFrame:
    """Rows of experiment -> variant -> per-terrain success (terrain i is row i)."""
    rows = []
    for exp, by_variant in success.items():
        for v, ok in by_variant.items():
            for i, s in enumerate(ok):
                rows.append(
                    {
                        "experiment": exp,
                        "variant": v,
                        "gains": "proposed" if "+HAC" in v else "none",
                        "success": bool(s),
                        "terrain_id": f"{exp}-{i}",
                    }
                )
    return pd.DataFrame(rows)


def _first(n: int, k: int) -> np.ndarray:
    """n terrains of which the first k succeed."""
    return np.arange(n) < k


def _verdicts(df: pd.DataFrame) -> dict[tuple[str, str], str]:
    c = claims.table2_claims(df)
    assert set(c["verdict"]) <= set(claims.VERDICTS)
    return {(r.experiment, r.claim): r.verdict for r in c.itertuples()}


def test_the_paper_ranking_on_many_terrains_reproduces_every_claim():
    n = 200
    df = _results(
        {
            "exp2": {
                "FF": _first(n, 5),
                "HS": _first(n, 10),
                "FF+HAC": _first(n, 160),
                "HS+HAC": _first(n, 190),
            }
        }
    )
    v = _verdicts(df)
    assert v["exp2", "HS succeeds at least as often as FF"] == "reproduced"
    assert v["exp2", "FF+HAC (proposed) beats FF"] == "reproduced"
    assert v["exp2", "HS+HAC (proposed) beats HS"] == "reproduced"
    assert v["exp2", "HS+HAC (proposed) is the best variant"] == "reproduced"
    # 5/200 and 10/200: Wilson upper bounds 5.7 % and 8.9 %, both at most 10 %.
    assert v["exp2", "FF succeeds on at most 10% of the terrains"] == "reproduced"
    assert v["exp2", "HS succeeds on at most 10% of the terrains"] == "reproduced"


def test_the_opposite_ranking_contradicts_every_claim():
    n = 200
    df = _results(
        {
            "exp2": {
                "FF": _first(n, 150),
                "HS": _first(n, 100),
                "FF+HAC": _first(n, 120),
                "HS+HAC": _first(n, 40),
            }
        }
    )
    v = _verdicts(df)
    assert v["exp2", "HS succeeds at least as often as FF"] == "contradicted"
    assert v["exp2", "FF+HAC (proposed) beats FF"] == "contradicted"
    assert v["exp2", "HS+HAC (proposed) beats HS"] == "contradicted"
    assert v["exp2", "HS+HAC (proposed) is the best variant"] == "contradicted"
    assert v["exp2", "FF succeeds on at most 10% of the terrains"] == "contradicted"
    assert v["exp2", "HS succeeds on at most 10% of the terrains"] == "contradicted"


def test_the_paper_own_ten_terrains_leave_the_significance_claims_open():
    """The paper's Table II itself, 10 terrains per cell: FF+HAC 8/10 vs FF 0/10 on
    Experiment 2 is significant (8 discordant terrains, exact p = 0.008, Holm 0.016), HS+HAC
    10/10 vs FF+HAC 8/10 is not a significant difference but HS+HAC is ahead, and 0/10 has
    a Wilson upper bound of 0.28, above the 10 % of near 0."""
    pct = report.PAPER_TABLE2_PERCENT
    df = _results(
        {e: {v: _first(10, p // 10) for v, p in cells.items()} for e, cells in pct.items()}
    )
    v = _verdicts(df)
    assert v["exp2", "FF+HAC (proposed) beats FF"] == "reproduced"
    assert v["exp2", "HS+HAC (proposed) beats HS"] == "reproduced"
    assert v["exp2", "HS+HAC (proposed) is the best variant"] == "reproduced"
    assert v["exp2", "FF succeeds on at most 10% of the terrains"] == "inconclusive"
    # exp1: HS 5/10 vs FF 1/10 has 4 discordant terrains, p = 0.125.
    assert v["exp1", "HS succeeds at least as often as FF"] == "reproduced"
    assert v["exp1", "HS+HAC (proposed) beats HS"] == "inconclusive"


def test_a_small_lead_on_few_terrains_is_inconclusive_not_contradicted():
    df = _results(
        {
            "exp1": {
                "FF": _first(6, 4),
                "HS": _first(6, 3),
                "FF+HAC": _first(6, 5),
                "HS+HAC": _first(6, 4),
            }
        }
    )
    v = _verdicts(df)
    assert v["exp1", "HS succeeds at least as often as FF"] == "inconclusive"
    assert v["exp1", "HS+HAC (proposed) beats HS"] == "inconclusive"
    assert v["exp1", "HS+HAC (proposed) is the best variant"] == "inconclusive"
    # Claim 4 is of Experiment 2 only.
    assert not any(c.endswith("of the terrains") for _, c in v)


def test_claims_without_the_variants_they_compare_are_left_out():
    df = _results({"exp2": {"FF": _first(20, 2), "FF+HAC": _first(20, 15)}})
    c = claims.table2_claims(df)
    assert list(c["claim"]) == [
        "FF+HAC (proposed) beats FF",
        "FF succeeds on at most 10% of the terrains",
    ]


def test_table2_md_carries_the_verdicts(tmp_path):
    n = 30
    df = _results(
        {
            "exp2": {
                "FF": _first(n, 0),
                "HS": _first(n, 0),
                "FF+HAC": _first(n, 25),
                "HS+HAC": _first(n, 30),
            }
        }
    )
    md = report.write_table2(df, tmp_path).md.read_text()
    section = md.split("## The paper's claims")[1].split("\n## ")[0]
    assert "| HS+HAC (proposed) is the best variant | exp2 | proposed |" in section
    assert section.count("reproduced") >= 4


@pytest.mark.parametrize("missing", ["terrain_id", "success"])
def test_a_table_without_the_columns_it_needs_is_refused(missing):
    df = _results({"exp2": {"FF": _first(4, 1)}}).drop(columns=missing)
    with pytest.raises(ValueError, match=missing):
        claims.table2_claims(df)
