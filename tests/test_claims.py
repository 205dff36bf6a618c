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


@pytest.mark.parametrize(
    "successes, verdict",
    [
        # The paper's ranking; 5/200 and 10/200 have Wilson upper bounds of 5.7 % and 8.9 %.
        ({"FF": 5, "HS": 10, "FF+HAC": 160, "HS+HAC": 190}, "reproduced"),
        ({"FF": 150, "HS": 100, "FF+HAC": 120, "HS+HAC": 40}, "contradicted"),
    ],
)
def test_a_clear_ranking_on_200_terrains_decides_every_claim(successes, verdict):
    df = _results({"exp2": {v: _first(200, k) for v, k in successes.items()}})
    v = _verdicts(df)
    assert len(v) == 6
    assert set(v.values()) == {verdict}, v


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
    # HS+HAC against FF only: ahead of one variant is not the best of four.
    df = _results({"exp2": {"FF": _first(20, 2), "HS+HAC": _first(20, 18)}})
    assert not any("best" in c for c in claims.table2_claims(df)["claim"])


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


def _paired(rows: dict[tuple[str, str], tuple[float, float, float]], n: int = 40, bound=None):
    """A margin_table paired frame from (a, b) -> (diff, lo, hi)."""
    return pd.DataFrame(
        [
            {
                "a": a,
                "b": b,
                "n_common": n,
                "diff": d,
                "lo": lo,
                "hi": hi,
                "excludes_0": lo > 0 or hi < 0,
                "bound": bound,
            }
            for (a, b), (d, lo, hi) in rows.items()
        ]
    )


_S50_PAPER = {
    ("HS", "FF"): (0.1, -0.1, 0.3),
    ("FF+HAC", "FF"): (0.8, 0.5, 1.1),
    ("HS+HAC", "FF"): (1.2, 0.9, 1.5),
    ("FF+HAC", "HS"): (0.7, 0.4, 1.0),
    ("HS+HAC", "HS"): (1.1, 0.8, 1.4),
    ("HS+HAC", "FF+HAC"): (0.4, 0.1, 0.7),
}


def test_s50_claims_follow_the_intervals():
    v = claims.margin_claims(_paired(_S50_PAPER), few=10).set_index("claim")["verdict"]
    assert v.to_dict() == {
        "s50 of HS at least that of FF": "reproduced",
        "FF+HAC has a higher s50 than FF": "reproduced",
        "HS+HAC has a higher s50 than HS": "reproduced",
        "HS+HAC has the highest s50": "reproduced",
    }
    flipped = {k: (-d, -hi, -lo) for k, (d, lo, hi) in _S50_PAPER.items()}
    v = claims.margin_claims(_paired(flipped), few=10).set_index("claim")["verdict"]
    # HS - FF = -0.1 [-0.3, +0.1]: behind, but not significantly.
    assert v["s50 of HS at least that of FF"] == "inconclusive"
    assert set(v.drop("s50 of HS at least that of FF")) == {"contradicted"}
    # An interval that straddles 0 with HS+HAC behind FF+HAC: neither.
    mixed = {**_S50_PAPER, ("HS+HAC", "FF+HAC"): (-0.1, -0.4, 0.2)}
    v = claims.margin_claims(_paired(mixed), few=10).set_index("claim")["verdict"]
    assert v["HS+HAC has the highest s50"] == "inconclusive"
    # Against FF alone, being ahead is no claim to be the best.
    two = claims.margin_claims(_paired({("HS+HAC", "FF"): (1.2, 0.9, 1.5)}), few=10)
    assert two.empty


def test_s50_claims_need_terrains_and_a_bound_that_points_their_way():
    few = claims.margin_claims(_paired(_S50_PAPER, n=4), few=10)
    assert set(few["verdict"]) <= {"inconclusive", "reproduced"}
    assert few.set_index("claim")["verdict"]["FF+HAC has a higher s50 than FF"] == "inconclusive"
    # A censored s50 that makes a positive difference an upper bound proves no gain.
    upper = claims.margin_claims(_paired(_S50_PAPER, bound="upper"), few=10)
    assert upper.set_index("claim")["verdict"]["FF+HAC has a higher s50 than FF"] == "inconclusive"
    lower = claims.margin_claims(_paired(_S50_PAPER, bound="lower"), few=10)
    assert lower.set_index("claim")["verdict"]["FF+HAC has a higher s50 than FF"] == "reproduced"
