"""Sensitivity of the paper's conclusions to what it does not specify: one table with a
row per perturbation of the physics or the robot (`config.perturbations`, a sweep's
``perturbations`` axis) and a column per conclusion.

A conclusion is a paired comparison of two variants on the same terrains
(`config.variants.standard_pairs`: HS vs FF, X+HAC vs X, HS+HAC vs FF+HAC). Its effect
under a perturbation is the difference of the success ratios, a - b, over the terrains
both walked, with a 95 % percentile interval from a bootstrap over terrains and the exact
McNemar p of the discordant terrains. The conclusion *holds* where the interval lies above
0 and p < 0.05, is *reversed* where it lies below 0 and p < 0.05, and is *not shown*
otherwise (a bootstrap over one or two terrains gives a point, not an interval: the
McNemar p keeps such a table from claiming anything). Each cell also gives
the change of the effect against the nominal (the same terrain draws: paired), with its
interval, so a perturbation that weakens a conclusion without reversing it shows.
A HAC variant is taken at the first gain set of the results.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from mjx_landing.analysis import margin, stats  # noqa: E402
from mjx_landing.analysis.report import markdown_table  # noqa: E402
from mjx_landing.config import files  # noqa: E402
from mjx_landing.config.perturbations import NOMINAL  # noqa: E402
from mjx_landing.config.variants import HAC_VARIANTS, standard_pairs  # noqa: E402

__all__ = [
    "s50_table",
    "sensitivity_table",
    "write_margin_run",
    "write_s50_sensitivity",
    "write_sensitivity",
]

_VERDICT_COLOR = {"holds": "tab:green", "not shown": "tab:gray", "reversed": "tab:red"}


def _success_matrix(d: pd.DataFrame, variant: str, gains: str | None) -> pd.Series:
    sel = d["variant"] == variant
    if gains is not None:
        sel &= d["gains"] == gains
    g = d.loc[sel]
    return g.groupby("trial")["success"].first().astype(bool)


def _verdict(lo: float, hi: float, p: float, alpha: float) -> str:
    if p >= alpha:  # too few discordant terrains, whatever the bootstrap says
        return "not shown"
    return "holds" if lo > 0 else "reversed" if hi < 0 else "not shown"


def sensitivity_table(
    df: pd.DataFrame, n_boot: int = 2000, seed: int = 0, alpha: float = 0.05
) -> pd.DataFrame:
    """One row per (experiment, perturbation, conclusion): ``experiment``,
    ``perturbation``, ``a``, ``b``, ``n_pairs``, ``rate_a``, ``rate_b``, ``diff`` (a - b),
    ``lo``, ``hi``, ``p_value`` (exact McNemar), ``verdict`` (holds / not shown /
    reversed), ``change`` (diff - the nominal's diff), ``change_lo``, ``change_hi``.
    The bootstrap draws the same terrains for every perturbation and conclusion of an
    experiment (``seed``), so the changes are paired."""
    stats.require_columns(
        df, ["experiment", "variant", "gains", "success", "trial", "perturbation"],
        "the sensitivity table",
    )  # fmt: skip
    d = stats.normalize_results(df)
    hac_gains = sorted(set(d.loc[d["variant"].isin(HAC_VARIANTS), "gains"]))
    gain = hac_gains[0] if hac_gains else None
    rng = np.random.default_rng(seed)
    rows = []
    # The nominal first, then the sweep's order (its jobs list them in the file's order).
    perts = sorted(dict.fromkeys(d["perturbation"]), key=lambda p: p != NOMINAL)
    for exp in sorted(d["experiment"].unique(), key=stats.natural_key):
        de = d[d["experiment"] == exp]
        trials = np.unique(de["trial"].to_numpy())
        boot = rng.integers(0, trials.size, size=(n_boot, trials.size))
        nominal: dict[tuple[str, str], np.ndarray] = {}
        for pert in perts:
            dp = de[de["perturbation"] == pert]
            for a, b in standard_pairs(set(dp["variant"])):
                sa = _success_matrix(dp, a, gain if a in HAC_VARIANTS else None)
                sb = _success_matrix(dp, b, gain if b in HAC_VARIANTS else None)
                both = sa.index.intersection(sb.index)
                if both.empty:
                    continue
                x = np.full(trials.size, np.nan)
                pos = np.searchsorted(trials, both.to_numpy())
                x[pos] = sa[both].to_numpy(float) - sb[both].to_numpy(float)
                reps = np.nanmean(x[boot], axis=1)
                lo, hi = np.nanquantile(reps, [alpha / 2, 1 - alpha / 2])
                mc = stats.mcnemar_exact(sa[both].to_numpy(), sb[both].to_numpy())
                row = {
                    "experiment": exp, "perturbation": pert, "a": a, "b": b,
                    "n_pairs": int(both.size), "rate_a": float(sa[both].mean()),
                    "rate_b": float(sb[both].mean()), "diff": float(np.nanmean(x)),
                    "lo": float(lo), "hi": float(hi), "p_value": mc.p_value,
                    "verdict": _verdict(lo, hi, mc.p_value, alpha),
                    "change": np.nan, "change_lo": np.nan, "change_hi": np.nan,
                }  # fmt: skip
                if pert == NOMINAL:
                    nominal[(a, b)] = x
                elif (a, b) in nominal:
                    dx = x - nominal[(a, b)]
                    rc = np.nanmean(dx[boot], axis=1)
                    row["change"] = float(np.nanmean(dx))
                    row["change_lo"], row["change_hi"] = map(
                        float, np.nanquantile(rc, [alpha / 2, 1 - alpha / 2])
                    )
                rows.append(row)
    cols = ["experiment", "perturbation", "a", "b", "n_pairs", "rate_a", "rate_b", "diff"]
    cols += ["lo", "hi", "p_value", "verdict", "change", "change_lo", "change_hi"]
    return pd.DataFrame(rows, columns=cols)


def _cell(r) -> str:
    s = f"{r.diff:+.2f} [{r.lo:+.2f}, {r.hi:+.2f}] {r.verdict}"
    if np.isfinite(r.change):
        s += f"; change {r.change:+.2f} [{r.change_lo:+.2f}, {r.change_hi:+.2f}]"
    return s


def _wide(t: pd.DataFrame) -> pd.DataFrame:
    t = t.assign(conclusion=t["a"] + " vs " + t["b"], cell=[_cell(r) for r in t.itertuples()])
    order = list(dict.fromkeys(t["conclusion"]))
    w = t.pivot_table(
        index=["experiment", "perturbation"], columns="conclusion", values="cell",
        aggfunc="first", sort=False,
    )  # fmt: skip
    return w.reindex(columns=order).fillna("—").reset_index()


def _plot(t: pd.DataFrame, path: Path) -> Path:
    t = t.assign(conclusion=t["a"] + " vs " + t["b"])
    concl = list(dict.fromkeys(t["conclusion"]))
    exps = sorted(t["experiment"].unique(), key=stats.natural_key)
    perts = list(dict.fromkeys(t["perturbation"]))
    fig, axes = plt.subplots(
        len(exps), len(concl), figsize=(3.2 * len(concl), 0.32 * len(perts) + 1.6),
        squeeze=False, sharey=True,
    )  # fmt: skip
    y = {p: -i for i, p in enumerate(perts)}  # the nominal on top
    for i, exp in enumerate(exps):
        for j, c in enumerate(concl):
            ax = axes[i, j]
            s = t[(t["experiment"] == exp) & (t["conclusion"] == c)]
            for r in s.itertuples():
                col = _VERDICT_COLOR[r.verdict]
                ax.plot([r.lo, r.hi], [y[r.perturbation]] * 2, color=col, lw=2)
                ax.plot(r.diff, y[r.perturbation], "o", color=col, ms=4)
            ax.axvline(0, color="k", lw=0.8)
            ax.set_xlim(-1.05, 1.05)
            ax.set_title(f"{exp}: {c}", fontsize=8)
            ax.set_yticks([-i for i in range(len(perts))], perts, fontsize=7)
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
            if i == len(exps) - 1:
                ax.set_xlabel("success ratio a - b", fontsize=8)
    fig.suptitle(
        "Conclusions under perturbations (green: holds, grey: not shown, red: reversed)",
        fontsize=9,
    )
    fig.tight_layout()
    files.atomic_write(path, lambda f: fig.savefig(f, dpi=120, format="png"))
    plt.close(fig)
    return path


def write_sensitivity(
    out_dir: str | Path, df: pd.DataFrame, meta: Mapping[str, object] | None = None
) -> list[Path]:
    """Write ``sensitivity.md``, ``sensitivity.csv`` and ``sensitivity.png`` (a forest
    plot of every conclusion under every perturbation) into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = sensitivity_table(df)
    csv = files.write_text(out / "sensitivity.csv", t.to_csv(index=False))
    png = _plot(t, out / "sensitivity.png") if not t.empty else None
    n = df.groupby(["experiment", "perturbation"])["trial"].nunique()
    head = [
        "# Sensitivity of the conclusions to the physics and the robot",
        "",
        *(f"- {k}: {v}" for k, v in (meta or {}).items()),
        f"- terrains per experiment and perturbation: {int(n.min())}..{int(n.max())}"
        if len(n) else "- no rows",
        "",
        "How to read: each cell is the difference of the success ratios of the two variants "
        "(a - b) over the terrains both walked, with its 95 % bootstrap interval over "
        "terrains, and the verdict: *holds* (the interval is above 0 and the exact McNemar "
        "p < 0.05), *reversed* (below 0, p < 0.05), *not shown* (otherwise). Under a "
        "perturbation, *change* is the effect minus "
        "the nominal's on the same terrains, with its interval. Perturbations: "
        "`config.perturbations` (docs/sensitivity.md).",
        "",
    ]  # fmt: skip
    body = markdown_table(_wide(t)) if not t.empty else "_No pair of variants to compare._"
    held = t[t["perturbation"] != NOMINAL]
    summary = []
    if not held.empty:
        nom = t[t["perturbation"] == NOMINAL].set_index(["experiment", "a", "b"])["verdict"]
        flips = [
            f"- {r.experiment}, {r.a} vs {r.b}: {nom.get((r.experiment, r.a, r.b), '?')} "
            f"nominally, {r.verdict} under {r.perturbation}"
            for r in held.itertuples()
            if nom.get((r.experiment, r.a, r.b)) != r.verdict
        ]
        summary = ["", "## Verdicts that differ from the nominal", "", *(flips or ["- none"])]
    md = files.write_text(out / "sensitivity.md", "\n".join([*head, body, *summary, ""]))
    return [p for p in (md, csv, png) if p is not None]


def s50_table(
    df: pd.DataFrame, severities: Mapping[str, float], n_boot: int = 2000, seed: int = 0,
    alpha: float = 0.05,
) -> tuple[pd.DataFrame, pd.DataFrame]:  # fmt: skip
    """The robustness margin under each perturbation, from a margin run with a
    ``perturbations`` axis (`analysis.margin`: one experiment per severity level).

    Returns (ranking, pairs). ``ranking``: per perturbation (nominal first) the s50 of
    every variant, ``ranking`` (the variants by s50, highest first; ``=`` joins equal
    ones) and ``same_ranking``
    (as the nominal's). ``pairs``: per perturbation and conclusion (`standard_pairs`)
    the paired s50 difference a - b with its bootstrap interval over terrains, its
    ``verdict`` (holds: the interval above 0; reversed: below 0; not shown) and
    ``change``, the difference minus the nominal's. The bootstrap draws the same terrains
    under every perturbation (``seed``)."""
    stats.require_columns(df, ["perturbation"], "the s50 sensitivity table")
    perts = sorted(dict.fromkeys(df["perturbation"]), key=lambda p: p != NOMINAL)
    ranks, pairs = [], []
    nominal_order: list[str] | None = None
    nominal_diff: dict[tuple[str, str], float] = {}
    for pert in perts:
        frame = margin.results_frame(df[df["perturbation"] == pert], severities)
        names = list(dict.fromkeys(frame["variant"]))
        per, paired = margin.margin_table(
            frame, n_boot, seed, pairs=standard_pairs(names), alpha=alpha
        )
        order = _ranking(per)
        if pert == NOMINAL or nominal_order is None:
            nominal_order = order
        ranks.append({
            "perturbation": pert, "ranking": order,
            "same_ranking": order == nominal_order,
            **{f"s50 {r.variant}": float(r.s50) for r in per.itertuples()},
        })  # fmt: skip
        for r in paired.itertuples():
            # Below margin.FEW_TERRAINS terrains the bootstrap redraws the same few, and
            # its interval is no evidence (margin.md says so too): nothing is shown.
            verdict = "holds" if r.lo > 0 else "reversed" if r.hi < 0 else "not shown"
            if r.n_common < margin.FEW_TERRAINS:
                verdict = "not shown"
            key = (r.a, r.b)
            if pert == NOMINAL:
                nominal_diff[key] = float(r.diff)
            pairs.append({
                "perturbation": pert, "a": r.a, "b": r.b, "diff": float(r.diff),
                "n_terrains": int(r.n_common),
                "lo": float(r.lo), "hi": float(r.hi), "p_value": float(r.p_value),
                "verdict": verdict,
                "change": float(r.diff) - nominal_diff[key]
                if pert != NOMINAL and key in nominal_diff else np.nan,
            })  # fmt: skip
    return pd.DataFrame(ranks), pd.DataFrame(pairs)


def _ranking(per: pd.DataFrame) -> str:
    """The variants by s50, highest first: ``A > B = C`` (equal s50 tie, in Table II
    order)."""
    d = per.sort_values("s50", ascending=False, kind="stable")
    out, last = "", None
    for v, s50 in zip(d["variant"], d["s50"], strict=True):
        if last is not None:
            out += " = " if np.isclose(s50, last, rtol=0.0, atol=1e-9) else " > "
        out, last = out + v, s50
    return out


def write_s50_sensitivity(
    out_dir: str | Path, df: pd.DataFrame, severities: Mapping[str, float],
    meta: Mapping[str, object] | None = None,
) -> list[Path]:  # fmt: skip
    """Write ``s50_sensitivity.md`` and ``s50_sensitivity.csv`` (the pairs) of
    `s50_table` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ranks, pairs = s50_table(df, severities)
    csv = files.write_text(out / "s50_sensitivity.csv", pairs.to_csv(index=False))
    cell = [
        f"{r.diff:+.2f} [{r.lo:+.2f}, {r.hi:+.2f}] {r.verdict}"
        + (f"; change {r.change:+.2f}" if np.isfinite(r.change) else "")
        for r in pairs.itertuples()
    ]
    wide = pairs.assign(conclusion=pairs["a"] + " vs " + pairs["b"], cell=cell).pivot_table(
        index="perturbation", columns="conclusion", values="cell", aggfunc="first", sort=False
    )
    wide = wide.reindex(columns=list(dict.fromkeys(pairs["a"] + " vs " + pairs["b"])))
    table = ranks[["perturbation", "ranking", "same_ranking"]].merge(
        wide.reset_index(), on="perturbation", how="left"
    )
    table["same_ranking"] = table["same_ranking"].map({True: "yes", False: "NO"})
    n = df.groupby("perturbation")["trial"].nunique()
    md = [
        "# The robustness margin s50 under perturbations",
        "",
        *(f"- {k}: {v}" for k, v in (meta or {}).items()),
        f"- terrains per perturbation: {int(n.min())}..{int(n.max())}; severity levels: "
        f"{len(severities)}",
        "",
        "How to read: *ranking* orders the variants by s50 (the severity at 50 % success, "
        "`margin.md`) under each perturbation, *same_ranking* compares it with the "
        "nominal's; each other cell is the paired s50 difference a - b with its 95 % "
        "bootstrap interval over terrains, *holds* where the interval lies above 0, "
        "*reversed* below 0, *not shown* otherwise (and on fewer than "
        f"{margin.FEW_TERRAINS} terrains, where a bootstrap interval is no evidence), and its "
        "change against the nominal.",
        "",
        markdown_table(table.fillna("—")),
        "",
    ]
    return [files.write_text(out / "s50_sensitivity.md", "\n".join(md)), csv]


def write_margin_run(
    out_dir: str | Path, df: pd.DataFrame, severities: Mapping[str, float],
    meta: Mapping[str, object] | None = None,
) -> list[Path]:  # fmt: skip
    """The report of a margin run: `margin.write_margin` (of the nominal rows where the
    run has a perturbations axis) and, with perturbations, `write_s50_sensitivity`."""
    perturbed = "perturbation" in df.columns and df["perturbation"].nunique() > 1
    base = df[df["perturbation"] == NOMINAL] if perturbed else df
    paths = margin.write_margin(out_dir, margin.results_frame(base, severities), meta)
    if perturbed:
        paths += write_s50_sensitivity(out_dir, df, severities, meta)
    return paths
