"""The paper's Fig. 6 and Fig. 7 (section V) as statistics over many terrains.

Fig. 6 compares HAC's three gain sets of Table I (large LG, proposed PG, small SG) on
HS+HAC after a landing contact; the paper reads it as a trade-off: LG gives smaller foot
z position/velocity errors (Fig. 6a, 6b) but larger CoM/ZMP errors (Fig. 6c, 6d) than SG.
Fig. 7 is a top view of one Experiment 1 rollout of FF and of HS+HAC; the paper reads it
as HS+HAC having the smaller foot displacement at each landing and better tracking. Here
each figure becomes a set of per-terrain paired comparisons over the terrains of a sweep.

Input: a sweep's per-rollout results (the contract of `analysis.stats`): ``experiment``,
``variant``, ``gains``, ``success``, ``terrain_id`` (else ``trial``) and the error columns
of :data:`FIG6_METRICS` / :data:`FIG7_METRICS` (a missing one is left out of the tables).
Exactly one rollout per (experiment, variant, gain set, terrain).

Which rollouts count (``selection``): a failed rollout's errors cover only the part of the
walk before it failed (the placement error only its completed steps, the RMS errors only
the ticks before the failure), so they are not comparable with a finished walk's.
``"complete"`` (default) keeps, per figure and experiment, the terrains on which every
rollout the figure compares succeeded: every median and every paired difference of that
figure is then over the same terrains. ``"all"`` keeps every terrain on which each rollout
exists, failed or not. The counts table reports rollouts, successes and kept terrains.

Statistics, per figure and experiment, over the kept terrains (a metric's NaN rows are
dropped for that metric): the median of each error per rollout group and the median of the
paired differences ``a - b`` by terrain, each with a percentile bootstrap interval that
resamples terrains (the same drawn terrains for every group of a replicate); the fraction
of terrains on which ``a`` is lower (and tied); the Wilcoxon signed-rank test of the paired
differences (two-sided, zero differences dropped; exact for small samples), Holm-adjusted
over every test of the figure and experiment. A claim's part holds when the interval of
the median difference excludes 0 on the claimed side and its Holm p is below ``alpha``;
it is contradicted when both point the other way; else it is not shown. A claim holds
when every part holds, and is contradicted when any part is.

Reads tables only (numpy, pandas, scipy, matplotlib); never imports JAX.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from scipy import stats as sps  # noqa: E402

from mjx_landing.analysis import stats  # noqa: E402
from mjx_landing.analysis.report import markdown_table  # noqa: E402
from mjx_landing.analysis.stats import holm  # noqa: E402
from mjx_landing.config import files  # noqa: E402
from mjx_landing.config.variants import NO_GAINS  # noqa: E402
from mjx_landing.errors import InvalidConfig  # noqa: E402

__all__ = [
    "DEFAULT_TITLE",
    "FIG6_CLAIM",
    "FIG6_GAINS",
    "FIG6_PAIRS",
    "FIG6_METRICS",
    "FIG7_BASELINE",
    "FIG7_CLAIM",
    "FIG7_METRICS",
    "FIG7_PROPOSED",
    "HAC_VARIANT",
    "METRIC_LABELS",
    "SELECTIONS",
    "TrackingTables",
    "holm",
    "plot_tracking",
    "tracking_tables",
    "write_tracking",
]

#: The HAC variant whose gain sets Fig. 6 compares.
HAC_VARIANT = "HS+HAC"
#: Table I's gain sets, in the order of the tables.
FIG6_GAINS: tuple[str, ...] = ("large", "proposed", "small")
#: Fig. 6's paired differences ``a - b`` of gain sets.
FIG6_PAIRS: tuple[tuple[str, str], ...] = (
    ("large", "small"),
    ("large", "proposed"),
    ("proposed", "small"),
)
#: Errors of Fig. 6: the landing foot's z position/velocity against the HAC-modified
#: reference (6a, 6b), CoM and ZMP tracking (6c, 6d), and, for context, the landed-foot
#: placement error and the impact peak force.
FIG6_METRICS: tuple[str, ...] = (
    "foot_z_error_m",
    "foot_z_vel_error_mps",
    "com_error_rms_m",
    "zmp_error_rms_m",
    "foot_placement_error_max_m",
    "impact_peak_force_n",
)
#: The paper's trade-off for LG - SG: the sign each difference should have (section V-A).
FIG6_CLAIM: dict[str, int] = {
    "foot_z_error_m": -1,
    "foot_z_vel_error_mps": -1,
    "com_error_rms_m": +1,
    "zmp_error_rms_m": +1,
}
#: Fig. 7's pair (variant, gain set): the proposed control and the baseline it is drawn
#: against. Fig. 7 draws the foot and ZMP paths in the x-y plane, so its errors are the
#: landed-foot placement error (x-y) and the ZMP tracking error; the foot z error is left
#: out, as FF and HS+HAC track different z references (HAC modifies its own).
FIG7_PROPOSED: tuple[str, str] = ("HS+HAC", "proposed")
FIG7_BASELINE: tuple[str, str] = ("FF", NO_GAINS)
FIG7_METRICS: tuple[str, ...] = ("foot_placement_error_max_m", "zmp_error_rms_m")
#: The paper's reading of Fig. 7 for HS+HAC - FF: both errors lower.
FIG7_CLAIM: dict[str, int] = {"foot_placement_error_max_m": -1, "zmp_error_rms_m": -1}
#: Which rollouts count (see the module docstring).
SELECTIONS: tuple[str, ...] = ("complete", "all")
#: (label, unit shown, factor from SI) of each error.
METRIC_LABELS: dict[str, tuple[str, str, float]] = {
    "foot_z_error_m": ("foot z error", "mm", 1e3),
    "foot_z_vel_error_mps": ("foot z velocity error", "m/s", 1.0),
    "com_error_rms_m": ("CoM error (RMS)", "mm", 1e3),
    "zmp_error_rms_m": ("ZMP error (RMS)", "mm", 1e3),
    "foot_placement_error_max_m": ("foot placement error (max)", "mm", 1e3),
    "impact_peak_force_n": ("impact peak force", "N", 1.0),
}
DEFAULT_TITLE = "Tracking errors over terrains: Fig. 6 (gain sets) and Fig. 7 (FF vs HS+HAC)"

_FILES = ("tracking.md", "tracking.csv", "tracking.png")
_ID_COLUMNS = ("experiment", "variant", "gains", "success")
_WALL_KEYS = ("wall_time_s", "wall_s", "wall time [s]")
_FIGURES = ("Fig. 6", "Fig. 7")
# Most nonzero differences whose 2**n sign flips the exact Wilcoxon test enumerates.
_EXACT_MAX = 16
# Fewer kept terrains than this get a note that the intervals and tests are not informative.
_FEW = 10
_PAIRED_COLUMNS = (
    "figure experiment a b metric n diff lo hi rel_diff frac_a_lower frac_tie p_value p_holm "
    "excludes_0"
).split()


@dataclass(frozen=True)
class TrackingTables:
    """The statistic of both figures (SI units; one row per figure and experiment ...).

    ``counts``: figure, experiment, group, rollouts, successes, kept, terrains.
    ``medians``: figure, experiment, group, metric, n, median, lo, hi.
    ``paired``: figure, experiment, a, b, metric, n, diff (median of a - b), lo, hi,
    rel_diff (diff over b's median), frac_a_lower, frac_tie, p_value (Wilcoxon), p_holm,
    excludes_0.
    ``verdicts``: figure, experiment, claim, metric (``"all"`` for the whole claim),
    expected (``"lower"``/``"higher"``), verdict (``"holds"``/``"contradicted"``/
    ``"not shown"``/``"n/a"``).
    ``values``: the kept per-terrain values, figure, experiment, terrain, group, metric,
    value (what the figure draws).
    """

    counts: pd.DataFrame
    medians: pd.DataFrame
    paired: pd.DataFrame
    verdicts: pd.DataFrame
    values: pd.DataFrame
    selection: str
    n_boot: int
    alpha: float


# --------------------------------------------------------------------------- input


def _check(df: pd.DataFrame, hac_variant: str) -> tuple[pd.DataFrame, str]:
    """Canonical copy of the rows and the column that names a terrain; `InvalidConfig`."""
    if not isinstance(df, pd.DataFrame):
        raise InvalidConfig(
            f"tracking results must be a pandas DataFrame, got {type(df).__name__}."
        )
    key = "terrain_id" if "terrain_id" in df.columns else "trial"
    missing = [c for c in (*_ID_COLUMNS, key) if c not in df.columns]
    if missing:
        raise InvalidConfig(
            f"tracking results are missing column(s) {', '.join(map(repr, missing))}; give "
            "the per-rollout results of a sweep (`analysis.stats` contract)."
        )
    if df.empty:
        raise InvalidConfig("tracking results have no rows; run the tracking sweep first.")
    try:
        d = stats.normalize_results(df)
    except stats.ResultsTableError as e:
        raise InvalidConfig(f"tracking results: {str(e).rstrip('.')}.") from None
    d[key] = d[key].astype(str)
    if not any(m in d.columns for m in (*FIG6_METRICS, *FIG7_METRICS)):
        raise InvalidConfig(
            "tracking results have none of the error columns "
            f"{', '.join(dict.fromkeys((*FIG6_METRICS, *FIG7_METRICS)))}; give a sweep's results."
        )
    dup = d.duplicated(["experiment", "variant", "gains", key], keep=False)
    if dup.any():
        r = d[dup].iloc[0]
        raise InvalidConfig(
            f"tracking results hold {int(dup.sum())} rows that repeat a (variant, gain set, "
            f"terrain), e.g. {r['variant']} ({r['gains']}) on {r[key]}: one rollout each is "
            "needed, so give one heel angle and one swing bandwidth per sweep."
        )
    groups = set(zip(d["variant"], d["gains"], strict=True))
    has6 = sum((hac_variant, g) in groups for g in FIG6_GAINS) >= 2
    if not has6 and not {FIG7_PROPOSED, FIG7_BASELINE} <= groups:
        raise InvalidConfig(
            f"tracking results hold neither two of {hac_variant}'s gain sets "
            f"{', '.join(FIG6_GAINS)} (Fig. 6) nor both {_label(FIG7_PROPOSED)} and "
            f"{_label(FIG7_BASELINE)} (Fig. 7); give the results of `mjx-landing tracking`."
        )
    return d, key


def _label(group: tuple[str, str]) -> str:
    return stats.row_label(*group)


def _figure_groups(d: pd.DataFrame, hac_variant: str) -> dict[str, list[tuple[str, str]]]:
    groups = set(zip(d["variant"], d["gains"], strict=True))
    out = {}
    six = [(hac_variant, g) for g in FIG6_GAINS if (hac_variant, g) in groups]
    if len(six) >= 2:
        out["Fig. 6"] = six
    if {FIG7_PROPOSED, FIG7_BASELINE} <= groups:
        out["Fig. 7"] = [FIG7_PROPOSED, FIG7_BASELINE]
    return out


# --------------------------------------------------------------------------- statistics


def _wilcoxon(d: np.ndarray) -> float:
    """Two-sided Wilcoxon signed-rank p of the paired differences ``d``, zero differences
    dropped: exact by enumerating every sign flip up to :data:`_EXACT_MAX` of them (ties
    get average ranks), scipy's beyond (exact without ties, normal approximation with);
    1 when every difference is 0, NaN without any."""
    if d.size == 0:
        return math.nan
    d = d[d != 0]
    if d.size == 0:
        return 1.0
    if d.size <= _EXACT_MAX:
        r = sps.rankdata(np.abs(d))
        t = float(r[d > 0].sum())
        flips = (np.arange(2**d.size)[:, None] >> np.arange(d.size)) & 1
        null = flips @ r
        tol = 1e-9 * float(r.sum())
        p = 2.0 * min(np.mean(null <= t + tol), np.mean(null >= t - tol))
        return float(min(p, 1.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy's notes on ties
        return float(sps.wilcoxon(d, zero_method="wilcox", alternative="two-sided").pvalue)


def _interval(boot: np.ndarray, alpha: float) -> tuple[float, float]:
    if boot.size == 0:
        return math.nan, math.nan
    lo, hi = np.quantile(boot, [alpha / 2, 1 - alpha / 2])
    return float(lo), float(hi)


def _kept(d: pd.DataFrame, key: str, groups: list[tuple[str, str]], selection: str):
    """Terrains kept for a figure (sorted) and each group's rows indexed by terrain."""
    by = {}
    for g in groups:
        by[g] = d[(d["variant"] == g[0]) & (d["gains"] == g[1])].set_index(key)
    common = set.intersection(*(set(r.index) for r in by.values()))
    if selection == "complete":
        common = {t for t in common if all(bool(r.at[t, "success"]) for r in by.values())}
    return sorted(common, key=stats.natural_key), by


def _column(rows: pd.DataFrame, kept: list[str], metric: str) -> np.ndarray:
    return pd.to_numeric(rows.loc[kept, metric], errors="coerce").to_numpy(dtype=float)


def _one_figure(d, key, figure, groups, pairs, selection, n_boot, rng, alpha):
    """Counts, medians, paired rows and kept values of one figure on one experiment."""
    exp = str(d["experiment"].iloc[0])
    kept, by = _kept(d, key, groups, selection)
    head = {"figure": figure, "experiment": exp}
    n_ter = int(d[key].nunique())
    counts = [
        dict(head, group=_label(g), rollouts=len(by[g]), successes=int(by[g]["success"].sum()),
             kept=len(kept), terrains=n_ter)
        for g in groups
    ]  # fmt: skip
    medians, paired, values = [], [], []
    for metric in FIG6_METRICS if figure == "Fig. 6" else FIG7_METRICS:
        if metric not in d.columns:
            continue
        x = np.column_stack([_column(by[g], kept, metric) for g in groups])
        fin = np.isfinite(x).all(axis=1)
        x, ter = x[fin], [t for t, f in zip(kept, fin, strict=True) if f]
        n = x.shape[0]
        # One set of drawn terrains per metric, shared by every group and pair.
        idx = rng.integers(0, n, size=(n_boot, n)) if n >= 2 else None
        boot = np.median(x[idx], axis=1) if idx is not None else np.zeros((0, len(groups)))
        for j, g in enumerate(groups):
            lo, hi = _interval(boot[:, j], alpha)
            med = float(np.median(x[:, j])) if n else math.nan
            medians.append(
                dict(head, group=_label(g), metric=metric, n=n, median=med, lo=lo, hi=hi)
            )
            values += [
                {**head, "terrain": t, "group": _label(g), "metric": metric, "value": float(v)}
                for t, v in zip(ter, x[:, j], strict=True)
            ]
        for a, b in pairs:
            dif = x[:, groups.index(a)] - x[:, groups.index(b)]
            bd = np.median(dif[idx], axis=1) if idx is not None else np.zeros(0)
            lo, hi = _interval(bd, alpha)
            med = float(np.median(dif)) if n else math.nan
            base = float(np.median(x[:, groups.index(b)])) if n else math.nan
            paired.append(
                dict(head, a=_label(a), b=_label(b), metric=metric, n=n, diff=med, lo=lo, hi=hi,
                     rel_diff=med / base if n and base != 0 else math.nan,
                     frac_a_lower=float(np.mean(dif < 0)) if n else math.nan,
                     frac_tie=float(np.mean(dif == 0)) if n else math.nan,
                     p_value=_wilcoxon(dif), excludes_0=bool(lo > 0 or hi < 0))
            )  # fmt: skip
    for r, ph in zip(paired, holm([r["p_value"] for r in paired]), strict=True):
        r["p_holm"] = float(ph)
    return counts, medians, paired, values


def _part_verdict(row: pd.Series | None, sign: int, alpha: float) -> str:
    """A claim's part from its paired row: ``sign`` -1 claims a lower, +1 a higher."""
    if row is None or not (math.isfinite(row["lo"]) and math.isfinite(row["p_holm"])):
        return "n/a"
    significant = row["p_holm"] < alpha
    if significant and sign * row["lo"] > 0 and sign * row["hi"] > 0:
        return "holds"
    if significant and sign * row["lo"] < 0 and sign * row["hi"] < 0:
        return "contradicted"
    return "not shown"


def _claims(hac_variant: str) -> list[tuple[str, str, str, str, dict[str, int]]]:
    lg, sg = _label((hac_variant, "large")), _label((hac_variant, "small"))
    pro, base = _label(FIG7_PROPOSED), _label(FIG7_BASELINE)
    six = "LG vs SG: smaller foot z position/velocity errors, larger CoM and ZMP errors (6a-d)"
    seven = f"{pro} vs {base}: smaller foot placement and ZMP errors"
    return [("Fig. 6", six, lg, sg, FIG6_CLAIM), ("Fig. 7", seven, pro, base, FIG7_CLAIM)]


def _verdicts(paired: pd.DataFrame, hac_variant: str, alpha: float) -> list[dict]:
    rows = []
    for figure, text, a, b, claim in _claims(hac_variant):
        sub = paired[(paired["figure"] == figure) & (paired["a"] == a) & (paired["b"] == b)]
        for exp in sorted(sub["experiment"].unique(), key=stats.natural_key):
            se = sub[sub["experiment"] == exp]
            head = {"figure": figure, "experiment": exp, "claim": text, "a": a, "b": b}
            parts = []
            for metric, sign in claim.items():
                hit = se[se["metric"] == metric]
                parts.append(_part_verdict(hit.iloc[0] if len(hit) else None, sign, alpha))
                way = "lower" if sign < 0 else "higher"
                rows.append(dict(head, metric=metric, expected=way, verdict=parts[-1]))
            if "contradicted" in parts:
                overall = "contradicted"
            else:
                overall = "holds" if all(p == "holds" for p in parts) else "not shown"
            rows.append(dict(head, metric="all", expected="-", verdict=overall))
    return rows


def tracking_tables(
    df: pd.DataFrame,
    *,
    hac_variant: str = HAC_VARIANT,
    selection: str = "complete",
    n_boot: int = 2000,
    seed: int = 0,
    alpha: float = 0.05,
) -> TrackingTables:
    """Fig. 6 and Fig. 7 statistics of a sweep's per-rollout results ``df`` (see the
    module docstring), per experiment.

    ``hac_variant``: the variant whose gain sets Fig. 6 compares; ``selection``: one of
    :data:`SELECTIONS`; ``n_boot`` bootstrap replicates over terrains from ``seed``;
    ``alpha``: 1 - the intervals' level and the tests' level. A figure whose rollouts the
    results lack is left out; `InvalidConfig` when both are, or for bad input.
    """
    if selection not in SELECTIONS:
        raise InvalidConfig(f"selection must be one of {', '.join(SELECTIONS)}, got {selection!r}.")
    if isinstance(n_boot, bool) or not isinstance(n_boot, int | np.integer) or n_boot < 100:
        raise InvalidConfig(f"n_boot must be an integer >= 100, got {n_boot!r}.")
    if not 0.0 < alpha < 0.5:
        raise InvalidConfig(f"alpha must be within (0, 0.5), got {alpha!r}.")
    d, key = _check(df, hac_variant)
    rng = np.random.default_rng(seed)
    parts: list[list[dict]] = [[], [], [], []]
    exps = sorted(d["experiment"].unique(), key=stats.natural_key)
    for figure in _FIGURES:
        for exp in exps:
            de = d[d["experiment"] == exp]
            groups = _figure_groups(de, hac_variant).get(figure)
            if groups is None:
                continue
            if figure == "Fig. 6":
                pairs = [((hac_variant, a), (hac_variant, b)) for a, b in FIG6_PAIRS]
            else:
                pairs = [(FIG7_PROPOSED, FIG7_BASELINE)]
            pairs = [(a, b) for a, b in pairs if a in groups and b in groups]
            out = _one_figure(de, key, figure, groups, pairs, selection, n_boot, rng, alpha)
            for acc, rows in zip(parts, out, strict=True):
                acc.extend(rows)
    cols = {
        "counts": ["figure", "experiment", "group", "rollouts", "successes", "kept", "terrains"],
        "medians": ["figure", "experiment", "group", "metric", "n", "median", "lo", "hi"],
        "paired": _PAIRED_COLUMNS,
        "values": ["figure", "experiment", "terrain", "group", "metric", "value"],
    }
    counts = pd.DataFrame(parts[0], columns=cols["counts"])
    medians = pd.DataFrame(parts[1], columns=cols["medians"])
    paired = pd.DataFrame(parts[2], columns=cols["paired"])
    values = pd.DataFrame(parts[3], columns=cols["values"])
    vcols = ["figure", "experiment", "claim", "a", "b", "metric", "expected", "verdict"]
    verdicts = pd.DataFrame(_verdicts(paired, hac_variant, alpha), columns=vcols)
    return TrackingTables(counts, medians, paired, verdicts, values, selection, n_boot, alpha)


# --------------------------------------------------------------------------- formatting


def _unit(metric: str) -> tuple[str, str, float]:
    return METRIC_LABELS.get(metric, (metric, "", 1.0))


def _metric_name(metric: str) -> str:
    label, unit, _ = _unit(metric)
    return f"{label} [{unit}]" if unit else label


def _num(x: float, metric: str, signed: bool = False) -> str:
    if not math.isfinite(x):
        return "n/a"
    v = x * _unit(metric)[2]
    return (f"{v:+#.3g}" if signed else f"{v:#.3g}").removesuffix(".")


def _with_ci(est: float, lo: float, hi: float, metric: str, signed: bool = False) -> str:
    cell = _num(est, metric, signed)
    if math.isfinite(lo) and math.isfinite(hi):
        cell += f" [{_num(lo, metric, signed)}, {_num(hi, metric, signed)}]"
    return cell


def _fmt_p(p: float) -> str:
    if not math.isfinite(p):
        return "n/a"
    return f"{p:.3g}" if p >= 1e-3 else f"{p:.1e}"


def _pct(x: float, signed: bool = False) -> str:
    if not math.isfinite(x):
        return "n/a"
    return f"{100 * x:+.1f} %" if signed else f"{100 * x:.0f} %"


# --------------------------------------------------------------------------- figure


def plot_tracking(tables: TrackingTables, path: str | Path, *, title: str = "") -> Path:
    """One row per figure and experiment, one panel per error. Fig. 6: the per-terrain
    paired differences of the gain sets (box and points) with the median's bootstrap
    interval; Fig. 7: the baseline's error against the proposed one's on each terrain
    (below the diagonal: the proposed control is lower). Written atomically as PNG."""
    path = Path(path)
    v, pr = tables.values, tables.paired
    rows = [(f, e) for f in _FIGURES for e in sorted(set(v.loc[v["figure"] == f, "experiment"]))]
    ncol = max([len(FIG6_METRICS), len(FIG7_METRICS)]) if rows else 1
    fig, axes = plt.subplots(
        max(len(rows), 1), ncol, figsize=(3.0 * ncol, 3.4 * max(len(rows), 1)), squeeze=False
    )
    conf = f"{100 * (1 - tables.alpha):g} %"
    for r, (figure, exp) in enumerate(rows):
        vf = v[(v["figure"] == figure) & (v["experiment"] == exp)]
        pf = pr[(pr["figure"] == figure) & (pr["experiment"] == exp)]
        metrics = [m for m in dict.fromkeys(vf["metric"])]
        for c in range(ncol):
            ax = axes[r, c]
            if c >= len(metrics):
                ax.axis("off")
                continue
            m = metrics[c]
            label, unit, f = _unit(m)
            vm = vf[vf["metric"] == m].pivot(index="terrain", columns="group", values="value")
            pm = pf[pf["metric"] == m]
            if figure == "Fig. 6":
                _diff_panel(ax, vm * f, pm, f)
                claim = FIG6_CLAIM.get(m)
                said = f"; paper: large {'<' if claim < 0 else '>'} small" if claim else ""
                ax.set_title(f"{label}\n{exp}: a - b [{unit}]{said}", fontsize=8)
            else:
                _scatter_panel(ax, vm * f, pm.iloc[0] if len(pm) else None, unit)
                ax.set_title(
                    f"{label} [{unit}]\n{exp}; paper: {FIG7_PROPOSED[0]} lower", fontsize=8
                )
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
        axes[r, 0].annotate(
            figure,
            xy=(-0.42, 0.5),
            xycoords="axes fraction",
            rotation=90,
            va="center",
            fontsize=11,
            fontweight="bold",
        )
    if not rows:
        axes[0, 0].axis("off")
    sel = (
        "terrains where every compared rollout succeeded"
        if tables.selection == "complete"
        else "every rollout"
    )
    fig.suptitle(
        title or f"Tracking errors by terrain ({sel}); bars: median with {conf} bootstrap CI",
        fontsize=10,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    files.atomic_write(path, lambda fh: fig.savefig(fh, dpi=110, format="png"))
    plt.close(fig)
    return path


def _short(label: str) -> str:
    """``HS+HAC (large)`` -> ``large`` on an axis (the variant is in the row)."""
    return label.split("(", 1)[1].rstrip(")") if "(" in label else label


def _diff_panel(ax, vm: pd.DataFrame, pm: pd.DataFrame, f: float) -> None:
    rng = np.random.default_rng(0)  # jitter only
    for i, (_, p) in enumerate(pm.iterrows()):
        if p["a"] not in vm.columns or p["b"] not in vm.columns:
            continue
        d = (vm[p["a"]] - vm[p["b"]]).to_numpy()
        col = plt.cm.tab10(i)
        ax.boxplot(
            [d],
            positions=[i],
            widths=0.5,
            showfliers=False,
            medianprops={"color": col},
            boxprops={"color": "0.5"},
            whiskerprops={"color": "0.5"},
            capprops={"color": "0.5"},
        )
        ax.plot(i + rng.uniform(-0.18, 0.18, d.size), d, ".", color=col, ms=3, alpha=0.5)
        if math.isfinite(p["lo"]):
            ax.errorbar(
                [i + 0.32],
                [p["diff"] * f],
                yerr=[[(p["diff"] - p["lo"]) * f], [(p["hi"] - p["diff"]) * f]],
                fmt="D",
                color=col,
                ms=4,
                capsize=3,
            )
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(range(len(pm)))
    ax.set_xticklabels(
        [f"{_short(a)}\n-{_short(b)}" for a, b in zip(pm["a"], pm["b"], strict=True)], fontsize=7
    )
    ax.set_xlim(-0.6, len(pm) - 0.3)


def _scatter_panel(ax, vm: pd.DataFrame, p: pd.Series | None, unit: str) -> None:
    if p is None or p["a"] not in vm.columns or p["b"] not in vm.columns:
        ax.axis("off")
        return
    x, y = vm[p["b"]].to_numpy(), vm[p["a"]].to_numpy()
    ax.plot(x, y, "o", color="tab:blue", ms=3.5, alpha=0.6)
    if x.size:
        lo, hi = float(min(x.min(), y.min())), float(max(x.max(), y.max()))
        pad = 0.05 * (hi - lo or 1.0)
        ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], color="k", lw=0.8)
    ax.set_xlabel(f"{p['b']} [{unit}]", fontsize=7)
    ax.set_ylabel(f"{p['a']} [{unit}]", fontsize=7)
    ax.text(
        0.03,
        0.97,
        f"{_short(p['a'])} lower on {_pct(p['frac_a_lower'])}\nWilcoxon p {_fmt_p(p['p_value'])}",
        transform=ax.transAxes,
        va="top",
        fontsize=7,
        bbox={"fc": "w", "ec": "0.7", "alpha": 0.8},
    )


# --------------------------------------------------------------------------- report


def _meta_line(tables: TrackingTables, meta: Mapping[str, object]) -> str:
    c = tables.counts
    parts = [f"terrains: {int(c['terrains'].max()) if len(c) else 0} per experiment"]
    parts.append(f"experiments: {', '.join(dict.fromkeys(c['experiment'])) or 'none'}")
    for k in ("seed", "device"):
        if k in meta:
            parts.append(f"{k}: {meta[k]}")
    for k in _WALL_KEYS:
        if k in meta:
            w = meta[k]
            parts.append(f"wall time: {w:.1f} s" if isinstance(w, int | float) else f"wall: {w}")
            break
    return "; ".join(parts)


def _counts_md(c: pd.DataFrame) -> str:
    return markdown_table(
        pd.DataFrame(
            {
                "figure": c["figure"],
                "experiment": c["experiment"],
                "rollouts of": c["group"],
                "terrains": c["terrains"],
                "rollouts": c["rollouts"],
                "successes": c["successes"],
                "terrains kept": c["kept"],
            }
        )
    )


def _medians_md(m: pd.DataFrame, conf: str) -> str:
    rows = []
    for (exp, metric), g in m.groupby(["experiment", "metric"], sort=False):
        row = {"experiment": exp, "error": _metric_name(metric), "n": int(g["n"].iloc[0])}
        for _, r in g.iterrows():
            row[f"{r['group']}: median [{conf} CI]"] = _with_ci(
                r["median"], r["lo"], r["hi"], metric
            )
        rows.append(row)
    return markdown_table(pd.DataFrame(rows))


def _paired_md(p: pd.DataFrame, conf: str) -> str:
    return markdown_table(
        pd.DataFrame(
            {
                "experiment": p["experiment"],
                "a - b": [f"{a} - {b}" for a, b in zip(p["a"], p["b"], strict=True)],
                "error": p["metric"].map(_metric_name),
                "n": p["n"],
                f"median of a - b [{conf} CI]": [
                    _with_ci(r["diff"], r["lo"], r["hi"], r["metric"], signed=True)
                    for _, r in p.iterrows()
                ],
                "relative to b": p["rel_diff"].map(lambda x: _pct(x, signed=True)),
                "a lower on": p["frac_a_lower"].map(_pct),
                "ties": p["frac_tie"].map(_pct),
                "Wilcoxon p": p["p_value"].map(_fmt_p),
                "p (Holm)": p["p_holm"].map(_fmt_p),
            }
        )
    )


def _verdicts_md(v: pd.DataFrame, p: pd.DataFrame, conf: str) -> str:
    rows = []
    for _, r in v.iterrows():
        hit = p[
            (p["figure"] == r["figure"])
            & (p["experiment"] == r["experiment"])
            & (p["a"] == r["a"])
            & (p["b"] == r["b"])
            & (p["metric"] == r["metric"])
        ]
        obs = holm_p = "-"
        if len(hit):
            h = hit.iloc[0]
            obs = _with_ci(h["diff"], h["lo"], h["hi"], h["metric"], signed=True)
            holm_p = _fmt_p(h["p_holm"])
        rows.append(
            {
                "figure": r["figure"],
                "experiment": r["experiment"],
                "a - b": f"{r['a']} - {r['b']}",
                "error": "**whole claim**" if r["metric"] == "all" else _metric_name(r["metric"]),
                "paper: a is": r["expected"],
                f"median of a - b [{conf} CI]": obs,
                "p (Holm)": holm_p,
                "verdict": f"**{r['verdict']}**" if r["metric"] == "all" else r["verdict"],
            }
        )
    return markdown_table(pd.DataFrame(rows))


def _csv_frame(t: TrackingTables) -> pd.DataFrame:
    """Medians and paired differences in one long table (SI units)."""
    m = t.medians.rename(columns={"group": "a", "median": "estimate"}).assign(kind="median", b="")
    p = t.paired.rename(columns={"diff": "estimate"}).assign(kind="difference")
    cols = ["figure", "experiment", "kind", "a", "b", "metric", "n", "estimate", "lo", "hi"]
    cols += _PAIRED_COLUMNS[-6:]
    return pd.concat([m, p], ignore_index=True).reindex(columns=cols)


def write_tracking(
    out_dir: str | Path,
    df: pd.DataFrame,
    meta: Mapping[str, object] | None = None,
    *,
    hac_variant: str = HAC_VARIANT,
    selection: str = "complete",
    n_boot: int = 2000,
    boot_seed: int = 0,
    alpha: float = 0.05,
) -> list[Path]:
    """Write ``tracking.md`` (how to read it, the tables, the verdict per claim),
    ``tracking.csv`` (medians and paired differences, SI units) and ``tracking.png`` into
    ``out_dir``, each atomically; returns their paths.

    ``df``: a sweep's per-rollout results; ``meta``: run facts (``title`` replaces the
    title; ``seed``, ``device`` and the wall time go on the line under it; other keys are
    listed). Other arguments: see :func:`tracking_tables`.
    """
    meta = dict(meta or {})
    title = str(meta.pop("title", DEFAULT_TITLE))
    t = tracking_tables(
        df,
        hac_variant=hac_variant,
        selection=selection,
        n_boot=n_boot,
        seed=boot_seed,
        alpha=alpha,
    )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md_path, csv_path, png_path = (out / f for f in _FILES)
    conf = f"{100 * (1 - alpha):g} %"
    kept = (
        "only the terrains on which every rollout a figure compares succeeded (a failed "
        "rollout's errors cover only the walk before its failure), so each figure's "
        "medians and differences are over the same terrains"
        if selection == "complete"
        else "every rollout, failed or not (a failed rollout's errors cover only the walk "
        "before its failure: read with care)"
    )
    parts = [f"# {title}", "", _meta_line(t, meta), ""]
    extra = {k: v for k, v in meta.items() if k not in ("seed", "device", *_WALL_KEYS)}
    if extra:
        parts += [f"- {k}: {v}" for k, v in extra.items()] + [""]
    parts += [
        "The paper's Fig. 6 (HAC's gain sets of Table I on HS+HAC: LG large, PG proposed, SG "
        "small) and Fig. 7 (FF against HS+HAC on Experiment 1) each show one rollout. Here "
        "every terrain of the sweep is walked by every rollout the figures compare, and each "
        "error is compared terrain by terrain. Errors: foot z error / foot z velocity error "
        "= largest landing-foot z position / velocity error against the reference as HAC "
        "modifies it, in each landing's impact window (Fig. 6a, 6b); CoM and ZMP errors = "
        "RMS tracking errors over the walk (Fig. 6c, 6d); foot placement error = largest "
        "x-y distance of a landed foot from its planned step (Fig. 7); impact peak force = "
        "largest landing-foot normal force in an impact window (context).",
        "",
        f"Counted: {kept}. Medians and the median of the paired differences a - b by "
        f"terrain carry {conf} percentile bootstrap intervals over terrains "
        f"({t.n_boot} replicates, the same drawn terrains for every group). `a lower on`: "
        "the fraction of terrains where a's error is below b's. Wilcoxon p: signed-rank "
        "test of the paired differences (two-sided, zero differences dropped); `p (Holm)` "
        "adjusts over every test of a figure and experiment. A claim's part **holds** when "
        f"the interval excludes 0 on the paper's side and p (Holm) < {alpha:g}, is "
        "**contradicted** when both point the other way, and is **not shown** otherwise; "
        "the whole claim holds when every part does and is contradicted when any part is.",
        "",
        "## Verdicts",
        "",
    ]
    if t.verdicts.empty:
        parts.append("_Neither claim's pair of rollouts is in these results._")
    else:
        claims = t.verdicts.drop_duplicates(["figure", "claim"])
        parts += [f"- {f}: {c}" for f, c in zip(claims["figure"], claims["claim"], strict=True)]
        parts += ["", _verdicts_md(t.verdicts, t.paired, conf)]
    parts += ["", "## Rollouts counted", "", _counts_md(t.counts), ""]
    few = int(t.counts["kept"].min()) if len(t.counts) else 0
    if few < _FEW:
        parts += [
            f"_Only {few} terrain(s) kept: percentile bootstrap intervals from so few terrains "
            f"are too narrow to trust, and the smallest two-sided Wilcoxon p of n terrains is "
            f"2^(1-n) ({2.0 ** (1 - max(few, 1)):.2g} here, before Holm's adjustment); run "
            "at least 100 terrains._",
            "",
        ]
    for figure, what in (
        ("Fig. 6", f"{hac_variant} at each gain set"),
        ("Fig. 7", f"{_label(FIG7_PROPOSED)} against {_label(FIG7_BASELINE)}"),
    ):
        m = t.medians[t.medians["figure"] == figure]
        p = t.paired[t.paired["figure"] == figure]
        parts += [f"## {figure}: {what}", ""]
        if m.empty:
            parts += ["_Not in these results._", ""]
            continue
        parts += [
            "### Medians",
            "",
            _medians_md(m, conf),
            "",
            "### Paired differences by terrain",
            "",
            _paired_md(p, conf),
            "",
        ]
    parts += [f"![tracking errors by terrain]({png_path.name})", ""]
    files.write_text(csv_path, _csv_frame(t).to_csv(index=False))
    plot_tracking(t, png_path)
    files.write_text(md_path, "\n".join(parts))
    return [md_path, csv_path, png_path]
