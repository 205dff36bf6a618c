"""What the sweeps' result tables say: the design's responses per point and the paired
comparison of the confirmation run. Tables are read through `mjx_landing.analysis.stats`.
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
    "ConfirmResult",
    "compare_confirmation",
    "design_results",
    "point_responses",
    "response_label",
]

_LABELS: dict[str, tuple[str, float]] = {
    "success": ("success ratio", 1.0),
    "foot_z_error_m": ("foot z error [mm]", 1e3),
    "foot_z_vel_error_mps": ("foot z vel error [mm/s]", 1e3),
    "com_error_rms_m": ("CoM error RMS [mm]", 1e3),
    "zmp_error_rms_m": ("ZMP error RMS [mm]", 1e3),
    "impact_peak_force_n": ("peak impact force [N]", 1.0),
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


def design_results(results: pd.DataFrame, cfg: DoeConfig, coded) -> pd.DataFrame:
    """The design sweep's results with ``point``, gains ``m1``..``k3`` and ``x_<factor>``.

    The gains are those the sweep ran (its gain columns, see `_gain_values`); the coded
    factors are computed from them.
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
    return df.sort_values(["point", "trial"], kind="stable").reset_index(drop=True)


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
