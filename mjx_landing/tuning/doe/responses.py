"""What the sweeps' result tables say: the design's responses per point and the paired
comparison of the confirmation run. Tables are read through `mjx_landing.analysis.stats`;
with the ``s50`` response, through `mjx_landing.analysis.margin` (s50 per gain set, its
terrain-bootstrap interval and the paired difference).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from mjx_landing.config.gains import GAIN_COLUMNS
from mjx_landing.errors import InvalidConfig
from mjx_landing.tuning.doe.config import GAIN_KEYS, RESPONSES, DoeConfig
from mjx_landing.tuning.doe.design import gains_to_coded, point_names

__all__ = [
    "S50_N_BOOT",
    "ConfirmResult",
    "S50Confirm",
    "compare_confirmation",
    "compare_confirmation_s50",
    "design_results",
    "margin_rows",
    "point_responses",
    "point_s50",
    "response_label",
]

#: Terrain-bootstrap replicates of every s50 interval (per point and of the confirmation):
#: fewer than ``mjx-landing margin``'s 2000, so that a design of many points stays quick.
S50_N_BOOT = 500

_LABELS: dict[str, tuple[str, float]] = {
    "success": ("success ratio", 1.0),
    "foot_z_error_m": ("foot z error [mm]", 1e3),
    "foot_z_vel_error_mps": ("foot z vel error [mm/s]", 1e3),
    "com_error_rms_m": ("CoM error RMS [mm]", 1e3),
    "zmp_error_rms_m": ("ZMP error RMS [mm]", 1e3),
    "impact_peak_force_n": ("peak impact force [N]", 1.0),
    "s50": ("s50 (severity at 50 % success)", 1.0),
}


def response_label(r: str) -> tuple[str, float]:
    """``(label, scale)`` of a response for plots and tables: its value times ``scale``
    is in the label's unit."""
    return _LABELS.get(r, (r, 1.0))


def _gain_values(df: pd.DataFrame) -> dict[str, np.ndarray]:
    """Gains ``m1``..``k3`` the sweep ran: its float columns `GAIN_COLUMNS`, or the
    JSON-list columns ``gains_m``, ``gains_b``, ``gains_k`` of tables written before them."""
    if all(c in df.columns for c in GAIN_COLUMNS):
        return {
            key: pd.to_numeric(df[c]).to_numpy(np.float64)
            for key, c in zip(GAIN_KEYS, GAIN_COLUMNS, strict=True)
        }
    out = {}
    for n in "mbk":
        vals = np.array([json.loads(s) for s in df[f"gains_{n}"]], np.float64)
        for i in range(3):
            out[f"{n}{i + 1}"] = vals[:, i]
    return out


def design_results(
    results: pd.DataFrame, cfg: DoeConfig, coded, severities: dict[str, float] | None = None
) -> pd.DataFrame:
    """The design sweep's results with ``point``, gains ``m1``..``k3`` and ``x_<factor>``.

    The gains are those the sweep ran (its gain columns, see `_gain_values`); the coded
    factors are computed from them. ``severities`` (experiment -> level, the ``s50``
    response's ladder) adds the column ``level`` (the severity of the row's experiment;
    ``severity`` is the sweep's own column, the terrain's highest tile top).
    """
    coded = np.atleast_2d(np.asarray(coded, np.float64))
    names = point_names(len(coded))
    index = {n: i for i, n in enumerate(names)}
    df = results.copy()
    pts = df["gains"].map(index)
    if pts.isna().any():
        bad = sorted(set(df.loc[pts.isna(), "gains"].astype(str)))[:3]
        raise InvalidConfig(
            f"the design results hold gain sets {bad} that are not design points; use "
            "another --out."
        )
    df.insert(0, "point", pts.astype(np.int64))
    for key, v in _gain_values(df).items():
        df[key] = v
    x = np.clip(gains_to_coded(cfg, df), -1.0, 1.0)
    for j, f in enumerate(cfg.factors):
        df[f"x_{f.name}"] = x[:, j]
    order = ["point", "trial"]
    if severities is not None:
        df["level"] = df["experiment"].map(dict(severities)).astype(np.float64)
        order.append("level")
    return df.sort_values(order, kind="stable").reset_index(drop=True)


def point_responses(df: pd.DataFrame, cfg: DoeConfig) -> pd.DataFrame:
    """One row per design point: gains, coded factors, success (k, n, p, Wilson lo/hi)
    and, per error response, the mean over the point's successful rollouts (``NaN``
    without one) and the number of values it averages (``n_<response>``)."""
    from mjx_landing.analysis import stats

    xcols = [f"x_{f}" for f in cfg.factor_names]
    rows = []
    for p, g in df.groupby("point", sort=True):
        ok = g["success"].astype(bool).to_numpy()
        k, n = int(ok.sum()), int(len(g))
        lo, hi = stats.proportion_ci(k, n, method="wilson")
        row: dict[str, Any] = {"point": int(p), "name": str(g["gains"].iloc[0])}
        row.update({c: float(g[c].iloc[0]) for c in (*GAIN_KEYS, *xcols)})
        row.update(k=k, n=n, p=k / n if n else math.nan, lo=lo, hi=hi)
        for r in RESPONSES:
            v = pd.to_numeric(g[r], errors="coerce").to_numpy(np.float64)[ok]
            v = v[np.isfinite(v)]
            row[r] = float(v.mean()) if v.size else math.nan
            row[f"n_{r}"] = int(v.size)
        rows.append(row)
    return pd.DataFrame(rows)


@dataclass
class ConfirmResult:
    """Confirmation run: success per gain set, paired McNemar, paired error tests."""

    success: pd.DataFrame
    mcnemar: Any
    metrics: pd.DataFrame
    seed: int
    n_terrains: int


def _paired_errors(a: pd.DataFrame, b: pd.DataFrame, both: np.ndarray) -> pd.DataFrame:
    """Per error response over the pairs where both succeeded: medians, the median
    difference ``a - b`` and the two-sided Wilcoxon signed-rank p-value."""
    from scipy import stats as sps

    rows = []
    for r in RESPONSES:
        va = pd.to_numeric(a[r], errors="coerce").to_numpy(np.float64)
        vb = pd.to_numeric(b[r], errors="coerce").to_numpy(np.float64)
        ok = both & np.isfinite(va) & np.isfinite(vb)
        diff = va[ok] - vb[ok]
        if diff.size == 0:
            pval = math.nan
        elif np.all(diff == 0):
            pval = 1.0
        else:
            pval = float(sps.wilcoxon(va[ok], vb[ok]).pvalue)
        rows.append(
            {
                "response": r,
                "n_pairs": int(ok.sum()),
                "median_best": float(np.median(va[ok])) if ok.any() else math.nan,
                "median_proposed": float(np.median(vb[ok])) if ok.any() else math.nan,
                "median_diff": float(np.median(diff)) if diff.size else math.nan,
                "wilcoxon_p": pval,
            }
        )
    return pd.DataFrame(rows)


def compare_confirmation(df: pd.DataFrame, variant: str, seed: int = 0) -> ConfirmResult:
    """``best`` vs ``proposed`` on the confirmation terrains (paired by ``terrain_id``).

    Success: Wilson intervals and the exact McNemar test (``a`` = best, ``b`` =
    proposed). Errors: over the terrains where both succeeded, medians, the median of
    the paired differences (best - proposed) and the two-sided Wilcoxon signed-rank
    p-value (scipy; 1.0 when every difference is 0, NaN without pairs).
    """
    from mjx_landing.analysis import stats

    cells = stats.cell_table(df, by=("gains",))
    succ = cells[["gains", "k", "n", "p", "lo", "hi", "cell"]].copy()
    mc = stats.paired(
        df,
        {"variant": variant, "gains": "best"},
        {"variant": variant, "gains": "proposed"},
    )
    d = stats.normalize_results(df)
    key = ["experiment", "terrain_id"]
    a = d[d["gains"] == "best"].set_index(key)
    b = d[d["gains"] == "proposed"].set_index(key)
    common = a.index.intersection(b.index)
    a, b = a.loc[common], b.loc[common]
    both = a["success"].to_numpy(bool) & b["success"].to_numpy(bool)
    return ConfirmResult(succ, mc, _paired_errors(a, b, both), seed, int(len(common)))


# --------------------------------------------------------------------------- s50


def margin_rows(df: pd.DataFrame, severities: dict[str, float]) -> pd.DataFrame:
    """The rows `mjx_landing.analysis.margin` reads (``variant``, ``trial``, ``severity``,
    ``success``), with ``variant`` the row's gain set (a design point's name, ``best``,
    ``proposed``): the sweeps run one variant, so the gain set is what is compared."""
    from mjx_landing.analysis import margin

    m = margin.results_frame(df, severities)
    m["variant"] = df["gains"].astype(str).to_numpy()
    return m


def point_s50(
    df: pd.DataFrame,
    cfg: DoeConfig,
    severities: dict[str, float],
    n_boot: int = S50_N_BOOT,
    seed: int = 0,
) -> pd.DataFrame:
    """One row per design point: gains, coded factors, success over every level (k, n,
    p, Wilson lo/hi) and its s50 (`mjx_landing.analysis.margin.margin_table`): ``s50``,
    its terrain-bootstrap interval ``s50_lo``, ``s50_hi`` (``n_boot`` replicates, bootstrap
    seed ``seed``), ``method``, ``censored`` (``"above"``: success >= 50 % up to the
    highest level, s50 is that level; ``"below"``: < 50 % already at the lowest, s50 is
    that level; else missing) and ``boot_censored``.

    ``df``: :func:`design_results` of the ladder's sweep; ``severities``: experiment ->
    level.
    """
    from mjx_landing.analysis import margin, stats

    per, _ = margin.margin_table(margin_rows(df, severities), n_boot=n_boot, seed=seed, pairs=[])
    per = per.set_index("variant")
    xcols = [f"x_{f}" for f in cfg.factor_names]
    rows = []
    for p, g in df.groupby("point", sort=True):
        name = str(g["gains"].iloc[0])
        ok = g["success"].astype(bool).to_numpy()
        k, n = int(ok.sum()), int(len(g))
        lo, hi = stats.proportion_ci(k, n, method="wilson")
        r = per.loc[name]
        cens = r["censored"] if isinstance(r["censored"], str) else None
        row: dict[str, Any] = {"point": int(p), "name": name}
        row.update({c: float(g[c].iloc[0]) for c in (*GAIN_KEYS, *xcols)})
        row.update(k=k, n=n, p=k / n if n else math.nan, lo=lo, hi=hi)
        row.update(
            s50=float(r["s50"]),
            s50_lo=float(r["lo"]),
            s50_hi=float(r["hi"]),
            method=str(r["method"]),
            censored=cens,
            boot_censored=float(r["boot_censored"]),
        )
        rows.append(row)
    return pd.DataFrame(rows)


@dataclass
class S50Confirm:
    """Confirmation at the severity ladder: s50 of ``best`` and ``proposed`` and their
    paired difference (`mjx_landing.analysis.margin.margin_table`)."""

    per_gain: pd.DataFrame
    """One row per gain set: ``variant`` (the gain set), ``s50``, ``lo``, ``hi``,
    ``method``, ``censored``, ... (margin_table's first table)."""
    paired: pd.Series
    """``best - proposed``: ``diff``, ``lo``, ``hi``, ``p_value``, ``excludes_0``,
    ``bound``, ``n_common`` (margin_table's second table, one row)."""
    levels: pd.DataFrame
    """Success per gain set and level (`mjx_landing.analysis.margin.level_table`)."""
    seed: int
    n_terrains: int
    n_boot: int


def compare_confirmation_s50(
    df: pd.DataFrame,
    severities: dict[str, float],
    seed: int = 0,
    n_boot: int = S50_N_BOOT,
    boot_seed: int = 0,
) -> S50Confirm:
    """``best`` vs ``proposed`` on the confirmation terrains at every level: s50 of each
    with its terrain-bootstrap interval, and ``s50(best) - s50(proposed)`` with its paired
    interval (the same drawn terrains for both) and bootstrap p-value. ``seed``: the
    terrains' seed (reported); ``boot_seed``: the bootstrap's."""
    from mjx_landing.analysis import margin

    rows = margin_rows(df, severities)
    per, paired = margin.margin_table(
        rows, n_boot=n_boot, seed=boot_seed, pairs=[("best", "proposed")]
    )
    levels = margin.level_table(rows)
    return S50Confirm(per, paired.iloc[0], levels, seed, int(rows["trial"].nunique()), int(n_boot))
