"""The paper's claims about Table II, each judged from a run's cells and paired tests.

Section V-B of Jo, Park, Oh makes four claims about its Table II. :func:`table2_claims`
judges each of them on a results table, by rules fixed before any run was judged:

1. **HS succeeds at least as often as FF** (every experiment).
2. **HAC is better than none**: FF+HAC beats FF and HS+HAC beats HS (every experiment and
   HAC gain set; the paper says clearly so on Experiment 2).
3. **HS+HAC is the best variant** (every experiment and gain set): against FF, HS and
   FF+HAC, judged only where all three ran.
4. **The baselines are near 0 on Experiment 2**: FF and HS succeed on at most
   :data:`NEAR_ZERO` of its terrains (the paper: 0/10 each).

Claims 1 to 3 compare variants on the same terrains (exact McNemar, `stats.paired`).
The tests of one claim in one experiment and gain set are one family, Holm-adjusted
together. A variant is *significantly better* when it has more discordant wins and the
adjusted p is below ``alpha``. A verdict is then one of:

- ``reproduced``: claim 1: HS has at least as many discordant wins as FF; claim 2: the
  HAC variant is significantly better; claim 3: HS+HAC has at least as many discordant
  wins as each other variant and none is significantly better than it; claim 4: the
  success interval of the cell lies at or below :data:`NEAR_ZERO`.
- ``contradicted``: claims 1 to 3: the variant the claim puts lower is significantly
  better; claim 4: the interval lies above :data:`NEAR_ZERO`.
- ``inconclusive``: anything else. Few terrains give this verdict, not a reproduction.

:func:`margin_claims` judges claims 1 to 3 on a margin run's paired s50 differences
(`analysis.margin`): ``reproduced`` / ``contradicted`` as above, with *significantly
better* meaning a higher s50 whose bootstrap interval of the difference excludes 0. A
difference that a censored s50 makes a bound counts only in the direction the bound
holds; below ``few`` common terrains every verdict is ``inconclusive`` (a bootstrap over
so few terrains is no evidence).

Reads results only; never imports JAX or MuJoCo.
"""

from __future__ import annotations

import pandas as pd

from mjx_landing.analysis import stats
from mjx_landing.analysis.stats import HAC_TWIN
from mjx_landing.config.variants import NO_GAINS

__all__ = ["NEAR_ZERO", "VERDICTS", "margin_claims", "table2_claims"]

#: Largest success ratio that counts as "near 0" (the paper: 0 of 10 terrains; one in
#: ten is the most a 10-terrain table could show as near 0).
NEAR_ZERO = 0.10
VERDICTS = ("reproduced", "contradicted", "inconclusive")
#: The paper's Experiment 2, where claim 4 applies.
_EXP2 = "exp2"
_COLUMNS = ["claim", "experiment", "gains", "evidence", "verdict"]


def _tests(df: pd.DataFrame, pairs: list[tuple[dict, dict]], alpha: float) -> list[dict]:
    """Paired exact McNemar tests of ``pairs`` in ``df`` (one experiment), Holm-adjusted
    together; pairs without common terrains are left out."""
    found = []
    for ka, kb in pairs:
        try:
            found.append(stats.paired(df, ka, kb))
        except ValueError as e:
            if "selects no rows" in str(e) or "no common terrains" in str(e):
                continue
            raise
    if not found:
        return []
    p_holm = stats.holm([r.p_value for r in found])
    return [
        {
            "a": r.a_label,
            "b": r.b_label,
            "a_only": r.a_only,
            "b_only": r.b_only,
            "p_holm": float(p),
            "a_better": r.a_only > r.b_only and p < alpha,
            "b_better": r.b_only > r.a_only and p < alpha,
        }
        for r, p in zip(found, p_holm, strict=True)
    ]


def _evidence(t: dict) -> str:
    return (
        f"{t['a']} vs {t['b']}: only {t['a']} {t['a_only']}, only {t['b']} {t['b_only']}, "
        f"p (Holm) {t['p_holm']:.3g}"
    )


def _row(claim: str, exp: str, gains: str, tests: list[dict], verdict: str) -> dict:
    return {
        "claim": claim,
        "experiment": exp,
        "gains": gains,
        "evidence": "; ".join(_evidence(t) for t in tests),
        "verdict": verdict,
    }


def _hs_at_least_ff(de: pd.DataFrame, exp: str, alpha: float) -> list[dict]:
    tests = _tests(de, [({"variant": "HS"}, {"variant": "FF"})], alpha)
    if not tests:
        return []
    (t,) = tests
    verdict = (
        "contradicted" if t["b_better"]
        else "reproduced" if t["a_only"] >= t["b_only"]
        else "inconclusive"
    )  # fmt: skip
    return [_row("HS succeeds at least as often as FF", exp, NO_GAINS, tests, verdict)]


def _hac_better(de: pd.DataFrame, exp: str, gains: str, alpha: float) -> list[dict]:
    pairs = [({"variant": hac, "gains": gains}, {"variant": x}) for hac, x in HAC_TWIN.items()]
    rows = []
    for t in _tests(de, pairs, alpha):
        verdict = (
            "reproduced" if t["a_better"] else "contradicted" if t["b_better"] else "inconclusive"
        )
        rows.append(_row(f"{t['a']} beats {t['b']}", exp, gains, [t], verdict))
    return rows


def _hs_hac_best(de: pd.DataFrame, exp: str, gains: str, alpha: float) -> list[dict]:
    best = {"variant": "HS+HAC", "gains": gains}
    others = [{"variant": "FF"}, {"variant": "HS"}, {"variant": "FF+HAC", "gains": gains}]
    tests = _tests(de, [(best, o) for o in others], alpha)
    if len(tests) < len(others):  # "best" needs every other variant of Table II
        return []
    if any(t["b_better"] for t in tests):
        verdict = "contradicted"
    elif all(t["a_only"] >= t["b_only"] for t in tests):
        verdict = "reproduced"
    else:
        verdict = "inconclusive"
    return [_row(f"{tests[0]['a']} is the best variant", exp, gains, tests, verdict)]


def _baselines_near_zero(cells: pd.DataFrame) -> list[dict]:
    rows = []
    for v in ("FF", "HS"):
        c = cells[(cells["experiment"] == _EXP2) & (cells["variant"] == v)]
        if c.empty:
            continue
        c = c.iloc[0]
        verdict = (
            "reproduced" if c["hi"] <= NEAR_ZERO
            else "contradicted" if c["lo"] > NEAR_ZERO
            else "inconclusive"
        )  # fmt: skip
        rows.append(
            {
                "claim": f"{v} succeeds on at most {NEAR_ZERO:.0%} of the terrains",
                "experiment": _EXP2,
                "gains": NO_GAINS,
                "evidence": f"{v}: {c['cell']}",
                "verdict": verdict,
            }
        )
    return rows


def table2_claims(df: pd.DataFrame, *, method: str = "wilson", alpha: float = 0.05):
    """One row per claim, experiment and gain set that the results can judge: columns
    ``claim``, ``experiment``, ``gains``, ``evidence`` (the tests or the cell) and
    ``verdict`` (one of :data:`VERDICTS`; the rules are in the module docstring).
    ``method``/``alpha``: the cells' confidence interval and the tests' level."""
    stats.require_columns(
        df, ["experiment", "variant", "gains", "success", "terrain_id"], "the paper's claims"
    )
    d = stats.normalize_results(df)
    rows: list[dict] = []
    for exp in sorted(d["experiment"].unique(), key=stats.natural_key):
        de = d[d["experiment"] == exp]
        rows += _hs_at_least_ff(de, exp, alpha)
        hac_gains = sorted(set(de.loc[de["variant"].isin(list(HAC_TWIN)), "gains"]))
        for g in hac_gains:
            rows += _hac_better(de, exp, g, alpha)
        for g in hac_gains:
            rows += _hs_hac_best(de, exp, g, alpha)
    rows += _baselines_near_zero(stats.cell_table(d, method=method, alpha=alpha))
    return pd.DataFrame(rows, columns=_COLUMNS)


def _s50_test(p: pd.Series, few: int) -> dict:
    """One paired s50 difference as the tests of claims 1 to 3 see it."""
    diff, bound = float(p["diff"]), p["bound"]
    bound = None if bound is None or (isinstance(bound, float) and bound != bound) else bound
    judged = int(p["n_common"]) >= few and bool(p["excludes_0"]) and bound != "none"
    up = judged and diff > 0 and bound in (None, "lower")
    down = judged and diff < 0 and bound in (None, "upper")
    evidence = f"{p['a']} - {p['b']}: {diff:+.3g} [{p['lo']:+.3g}, {p['hi']:+.3g}]"
    return {"a_better": up, "b_better": down, "ahead": diff >= 0, "evidence": evidence}


def margin_claims(paired: pd.DataFrame, few: int) -> pd.DataFrame:
    """Claims 1 to 3 on s50: ``paired`` is `analysis.margin.margin_table`'s second table
    (``a``, ``b``, ``n_common``, ``diff``, ``lo``, ``hi``, ``excludes_0``, ``bound``);
    ``few``: fewer common terrains than this leave every verdict ``inconclusive``. One
    row per claim whose pairs are all present: ``claim``, ``evidence``, ``verdict``."""
    tests = {(r["a"], r["b"]): _s50_test(r, few) for _, r in paired.iterrows()}
    rows = []

    def add(claim: str, keys: list[tuple[str, str]], holds) -> None:
        if not keys or not all(k in tests for k in keys):
            return
        ts = [tests[k] for k in keys]
        verdict = (
            "contradicted" if any(t["b_better"] for t in ts)
            else "reproduced" if all(holds(t) for t in ts)
            else "inconclusive"
        )  # fmt: skip
        rows.append(
            {"claim": claim, "evidence": "; ".join(t["evidence"] for t in ts), "verdict": verdict}
        )

    add("s50 of HS at least that of FF", [("HS", "FF")], lambda t: t["ahead"])
    for hac, x in HAC_TWIN.items():
        add(f"{hac} has a higher s50 than {x}", [(hac, x)], lambda t: t["a_better"])
    best = "HS+HAC"
    others = [(best, v) for v in ("FF", "HS", "FF+HAC")]  # "highest" needs all of them
    add(f"{best} has the highest s50", others, lambda t: t["ahead"])
    return pd.DataFrame(rows, columns=["claim", "evidence", "verdict"])
