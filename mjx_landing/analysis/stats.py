"""Success-ratio statistics for landing sweeps (Table II of the paper, with uncertainty).

Reads a results table only: numpy, pandas, scipy and statsmodels. This module never
imports JAX or MuJoCo, so a report can be rebuilt from a saved sweep on any machine.

Results table contract (one row per rollout; a pandas DataFrame or parquet file):

========================== =====================================================================
column                     meaning
========================== =====================================================================
``experiment``             str: ``"exp1"``, ``"exp2"`` or a preset name
``variant``                str: ``"FF"``, ``"HS"``, ``"FF+HAC"``, ``"HS+HAC"``
``gains``                  str: HAC gain set (``"proposed"``, ...) or ``"none"`` without HAC
``heel_angle_deg``         float: heel-strike angle (0 for flat foot)
``trial``                  int: terrain trial index within the experiment
``terrain_id``             str: the ground walked, e.g. ``f"{seed}:{experiment}:{trial}"``; rows
                           with equal ``terrain_id`` walked the same ground (paired design)
``seed``                   int: sweep seed
``success``                bool: the rollout met every success criterion
``failure_mode``           str or None/NaN: ``"nan"``, ``"fell"``, ``"tilt"``, ``"body_contact"``,
                           ``"not_still"``, ``"incomplete"`` (None/NaN when ``success``)
``failure_time_s``         float: time of failure, NaN when ``success``
``failed_landing``         int: 1-based landing whose swing or following double support holds
                           the failure; 0 if none does (success, a failure before the first
                           lift-off or after the last landing, ``not_still``)
``impact_peak_force_n``    float: largest landing-foot sensor normal force over a landing's
                           impact window, [first contact, first contact + 30 ms] or to the
                           planned touchdown if later; largest over landings [N]
``impact_impulse_ns``      float: integral of that force over the window, largest over
                           landings [N s]
``impact_velocity_jump_mps`` float: landing sole's vertical velocity just before the first
                           contact minus at the window's end, magnitude, largest over
                           landings [m/s]
``first_contact_time_error_s`` float: first contact minus planned touchdown (negative:
                           early), the landing's of largest magnitude [s]
``zmp_excursion_after_landing_m`` float: largest ZMP distance outside the support polygon in
                           the 0.5 s after a first contact, largest over landings [m]
``window_peak_force_n``    float: largest sensor normal force from 0.2 s before to 0.3 s
                           after a planned touchdown, largest over landings; it spans the
                           weight transfer (about the robot's weight on flat ground) [N]
``foot_placement_error_max_m`` float: largest landed-foot placement error [m]
``foot_z_error_m``         float: swing/landing foot height error [m]
``foot_z_vel_error_mps``   float: swing/landing foot vertical velocity error [m/s]
``com_error_rms_m``        float: CoM tracking error, RMS [m]
``zmp_error_rms_m``        float: ZMP tracking error, RMS [m]
``slip_max_m``             float: largest stance-foot slip [m]
``severity``               float: scalar terrain severity of the rollout (e.g. max tile height [m])
``max_height_m``           float, optional: largest tile height [m]
``max_tilt_deg``           float, optional: largest tile tilt [deg]
``max_trunk_tilt_deg``     float, optional: largest trunk tilt of the rollout [deg]
``first_tile_impact_peak_force_n`` float, optional: ``impact_peak_force_n`` of the first landing
                           on raised ground of the rollout's preset (its first tile; the
                           obstacle's landing), NaN without one or without a contact there [N]
``first_tile_impact_velocity_jump_mps`` float, optional: ``impact_velocity_jump_mps`` of that
                           landing [m/s]
``first_tile_impact_impulse_ns`` float, optional: ``impact_impulse_ns`` of that landing [N s]
``first_tile_contact_time_error_s`` float, optional: first contact minus planned touchdown at
                           that landing (negative: early) [s]
``obstacle_height_m``      float, optional: the obstacle's top height (kind 'obstacle'), NaN
                           for other terrains [m]
``obstacle_offset_m``      float, optional: the obstacle's shift along x from its footstep
                           (kind 'obstacle'), NaN for other terrains [m]
========================== =====================================================================

The impact columns are NaN for a rollout without any landing contact. Older results
tables call ``window_peak_force_n`` ``peak_impact_force_n``; :func:`normalize_results`
reads that name as an alias (:data:`LEGACY_COLUMNS`).

Every rollout counts in ``n``; only rows with ``success`` true count in ``k`` (an
``"incomplete"`` rollout is a failure). Functions check the columns they use and raise
:class:`ResultsTableError` (a ``ValueError``) naming any that are missing.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from statsmodels.stats.contingency_tables import mcnemar as _sm_mcnemar
from statsmodels.stats.proportion import proportion_confint as _sm_proportion_confint

from mjx_landing.config.variants import HAC_VARIANTS, NO_GAINS, VARIANTS, standard_pairs
from mjx_landing.errors import MjxLandingError

__all__ = [
    "CONTRACT_COLUMNS",
    "FAILURE_MODES",
    "HAC_TWIN",
    "LEGACY_COLUMNS",
    "METRIC_COLUMNS",
    "NO_GAINS",
    "OPTIONAL_COLUMNS",
    "VARIANT_ORDER",
    "McNemarResult",
    "ResultsTableError",
    "cell_table",
    "comparisons",
    "format_cell",
    "holm",
    "mcnemar_exact",
    "normalize_results",
    "paired",
    "proportion_ci",
    "require_columns",
    "natural_key",
    "row_label",
    "sort_groups",
    "severity_curve",
    "table2",
    "validate_results",
]

#: Variants in the order of the paper's Table II, then the ablations of HAC.
VARIANT_ORDER: tuple[str, ...] = VARIANTS
#: Each HAC variant of Table II and the variant it adds HAC to (its non-HAC twin).
HAC_TWIN: dict[str, str] = {"FF+HAC": "FF", "HS+HAC": "HS"}
#: Recognised ``failure_mode`` values.
FAILURE_MODES: tuple[str, ...] = ("nan", "fell", "tilt", "body_contact", "not_still", "incomplete")
#: Per-rollout metrics summarised (median) in :func:`cell_table`.
METRIC_COLUMNS: tuple[str, ...] = (
    "impact_peak_force_n",
    "impact_impulse_ns",
    "impact_velocity_jump_mps",
    "first_contact_time_error_s",
    "zmp_excursion_after_landing_m",
    "window_peak_force_n",
    "foot_placement_error_max_m",
    "foot_z_error_m",
    "foot_z_vel_error_mps",
    "com_error_rms_m",
    "zmp_error_rms_m",
    "slip_max_m",
)
#: Every column of the results-table contract (see the module docstring).
CONTRACT_COLUMNS: tuple[str, ...] = (
    "experiment",
    "variant",
    "gains",
    "heel_angle_deg",
    "trial",
    "terrain_id",
    "seed",
    "success",
    "failure_mode",
    "failure_time_s",
    "failed_landing",
    *METRIC_COLUMNS,
    "severity",
)
#: Column names of older results tables and the contract's name for what they hold.
LEGACY_COLUMNS: dict[str, str] = {"peak_impact_force_n": "window_peak_force_n"}
#: Optional columns of the contract.
OPTIONAL_COLUMNS: tuple[str, ...] = (
    "max_height_m",
    "max_tilt_deg",
    "max_trunk_tilt_deg",
    "first_tile_impact_peak_force_n",
    "first_tile_impact_velocity_jump_mps",
    "first_tile_impact_impulse_ns",
    "first_tile_contact_time_error_s",
    "obstacle_height_m",
    "obstacle_offset_m",
)

_CI_METHODS = {"wilson": "wilson", "clopper-pearson": "beta", "beta": "beta"}


class ResultsTableError(MjxLandingError, ValueError):
    """The results table does not follow the contract (missing columns, bad values)."""


# --------------------------------------------------------------------------- validation


def require_columns(df: pd.DataFrame, columns: Iterable[str], what: str = "this step") -> None:
    """Raise :class:`ResultsTableError` naming every column of ``columns`` not in ``df``."""
    if not isinstance(df, pd.DataFrame):
        raise ResultsTableError(f"{what} needs a pandas DataFrame, got {type(df).__name__}")
    missing = [c for c in dict.fromkeys(columns) if c not in df.columns]
    if missing:
        raise ResultsTableError(
            f"results table is missing required column(s) for {what}: "
            f"{', '.join(repr(c) for c in missing)} "
            f"(present: {', '.join(repr(str(c)) for c in df.columns) or 'none'})"
        )


def validate_results(df: pd.DataFrame, *, strict: bool = True) -> pd.DataFrame:
    """Check ``df`` against the results-table contract and return a normalised copy.

    ``strict``: require every column of :data:`CONTRACT_COLUMNS`; otherwise only the
    identifying columns and ``success``. Also checks that ``success`` has no missing
    values and that ``failure_mode`` values are known.
    """
    cols = CONTRACT_COLUMNS if strict else ("experiment", "variant", "gains", "success")
    named = _contract_names(df)
    require_columns(named, cols, "the results-table contract")
    out = normalize_results(named)
    if "failure_mode" in out.columns:
        modes = out["failure_mode"].dropna()
        unknown = sorted(set(modes.astype(str)) - set(FAILURE_MODES))
        if unknown:
            raise ResultsTableError(
                f"unknown failure_mode value(s) {unknown}; expected one of {list(FAILURE_MODES)}"
            )
    return out


def _contract_names(df):
    """``df`` with each :data:`LEGACY_COLUMNS` column renamed where its new name is absent."""
    if not isinstance(df, pd.DataFrame):
        return df
    cols = df.columns
    renames = {o: n for o, n in LEGACY_COLUMNS.items() if o in cols and n not in cols}
    return df.rename(columns=renames) if renames else df


def _to_bool(s: pd.Series, name: str) -> pd.Series:
    if s.isna().any():
        raise ResultsTableError(
            f"column {name!r} has {int(s.isna().sum())} missing value(s); every rollout needs "
            "a True/False outcome (count an unfinished rollout as failure_mode='incomplete')"
        )
    if s.dtype == bool:
        return s
    ok = s.astype(object).map(lambda v: v in (True, False)).to_numpy(dtype=bool)
    if not ok.all():
        bad = sorted({repr(v) for v in s[~ok]})[:5]
        raise ResultsTableError(f"column {name!r} must be boolean, found value(s) {bad}")
    return s.astype(bool)


def normalize_results(df: pd.DataFrame) -> pd.DataFrame:
    """Return a copy with canonical names and dtypes: ``success`` bool, ids as str,
    ``gains`` filled.

    A column of :data:`LEGACY_COLUMNS` takes its contract name when that is absent.
    Missing ``gains`` (None/NaN/"") become :data:`NO_GAINS`; empty ``failure_mode``
    strings become None.
    """
    out = _contract_names(df).copy()
    if "success" in out.columns:
        out["success"] = _to_bool(out["success"], "success")
    for c in ("experiment", "variant", "terrain_id"):
        if c in out.columns:
            out[c] = out[c].astype(str)
    if "gains" in out.columns:
        g = out["gains"].astype(object)
        g = g.where(g.notna() & (g.astype(str) != ""), NO_GAINS)
        out["gains"] = g.astype(str)
    if "failure_mode" in out.columns:
        fm = out["failure_mode"].astype(object)
        out["failure_mode"] = fm.where(fm.notna() & (fm.astype(str) != ""), None)
    return out


# --------------------------------------------------------------------------- proportions


def proportion_ci(
    k: int, n: int, alpha: float = 0.05, method: str = "wilson"
) -> tuple[float, float]:
    """Two-sided ``1 - alpha`` confidence interval of a success ratio ``k / n``.

    ``method``: ``"wilson"`` (score interval) or ``"clopper-pearson"`` (exact, alias
    ``"beta"``), computed by statsmodels ``proportion_confint``. Returns ``(nan, nan)``
    when ``n == 0``; bounds are clipped to [0, 1].
    """
    if method not in _CI_METHODS:
        raise ValueError(f"unknown CI method {method!r}; use 'wilson' or 'clopper-pearson'")
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    k_i, n_i = int(k), int(n)
    if k_i != k or n_i != n:
        raise ValueError(f"k and n must be whole counts, got k={k}, n={n}")
    if n_i < 0 or k_i < 0 or k_i > n_i:
        raise ValueError(f"need 0 <= k <= n, got k={k_i}, n={n_i}")
    if n_i == 0:
        return (math.nan, math.nan)
    lo, hi = _sm_proportion_confint(k_i, n_i, alpha=alpha, method=_CI_METHODS[method])
    lo, hi = float(np.clip(lo, 0.0, 1.0)), float(np.clip(hi, 0.0, 1.0))
    if k_i == 0:
        lo = 0.0
    if k_i == n_i:
        hi = 1.0
    return (lo, hi)


def format_cell(k: int, n: int, lo: float, hi: float) -> str:
    """Table II cell text: ``"7/10, 0.70 [0.40, 0.89]"`` (k/n, ratio [CI low, CI high])."""
    if n == 0:
        return "0/0, n/a"
    return f"{int(k)}/{int(n)}, {k / n:.2f} [{lo:.2f}, {hi:.2f}]"


# --------------------------------------------------------------------------- McNemar


@dataclass(frozen=True)
class McNemarResult:
    """Exact McNemar test of two paired outcome arrays ``a`` and ``b``.

    ``b01``: pairs where ``a`` failed and ``b`` succeeded; ``b10``: ``a`` succeeded and
    ``b`` failed; ``b11``/``b00``: both succeeded / both failed. ``p_value``: exact
    two-sided binomial test of ``b01`` vs ``b10`` (1.0 without discordant pairs).
    ``better``: ``"a"``, ``"b"`` or ``"tie"`` (more discordant wins, no significance
    implied). ``a_label``/``b_label`` name the compared groups.
    """

    b01: int
    b10: int
    b11: int
    b00: int
    n_pairs: int
    p_value: float
    better: str
    a_label: str = "a"
    b_label: str = "b"

    @property
    def a_only(self) -> int:
        """Pairs where only ``a`` succeeded (= ``b10``)."""
        return self.b10

    @property
    def b_only(self) -> int:
        """Pairs where only ``b`` succeeded (= ``b01``)."""
        return self.b01

    def __str__(self) -> str:
        return (
            f"{self.a_label} vs {self.b_label}: {self.n_pairs} pairs, only {self.a_label} "
            f"{self.b10}, only {self.b_label} {self.b01}, exact McNemar p = {self.p_value:.4g}"
        )


def mcnemar_exact(a, b, *, a_label: str = "a", b_label: str = "b") -> McNemarResult:
    """Exact McNemar test on paired boolean outcomes (pair ``i`` is ``a[i]``, ``b[i]``).

    The caller aligns the pairs (same terrain at the same position); see :func:`paired`.
    """
    a_arr = np.asarray(a)
    b_arr = np.asarray(b)
    if a_arr.ndim != 1 or b_arr.ndim != 1 or a_arr.shape != b_arr.shape:
        raise ValueError(
            f"a and b must be 1-D arrays of equal length, got shapes {a_arr.shape}, {b_arr.shape}"
        )
    a_b = _to_bool(pd.Series(a_arr), "a").to_numpy()
    b_b = _to_bool(pd.Series(b_arr), "b").to_numpy()
    b11 = int(np.sum(a_b & b_b))
    b10 = int(np.sum(a_b & ~b_b))
    b01 = int(np.sum(~a_b & b_b))
    b00 = int(np.sum(~a_b & ~b_b))
    if b01 + b10 == 0:
        p = 1.0
    else:
        p = float(_sm_mcnemar([[b11, b10], [b01, b00]], exact=True).pvalue)
    better = "a" if b10 > b01 else "b" if b01 > b10 else "tie"
    return McNemarResult(b01, b10, b11, b00, int(a_b.size), p, better, a_label, b_label)


def _select(df: pd.DataFrame, key: Mapping[str, object]) -> pd.DataFrame:
    require_columns(df, key.keys(), "selecting rows by key")
    mask = np.ones(len(df), dtype=bool)
    for col, val in key.items():
        mask &= (df[col] == val).to_numpy()
    return df.loc[mask]


def _key_label(key: Mapping[str, object]) -> str:
    if set(key) <= {"variant", "gains", "experiment"} and "variant" in key:
        return row_label(str(key["variant"]), str(key.get("gains", NO_GAINS)))
    return ", ".join(f"{k}={v}" for k, v in key.items())


def paired(
    df: pd.DataFrame,
    key_a: Mapping[str, object],
    key_b: Mapping[str, object],
    on: str = "terrain_id",
) -> McNemarResult:
    """Exact McNemar test of two groups of rollouts paired by the ground they walked.

    ``key_a``/``key_b`` select rows by column equality, e.g. ``{"variant": "FF+HAC",
    "gains": "proposed"}`` and ``{"variant": "FF"}``. The groups are inner-joined on
    ``on`` (and ``experiment`` when present); terrains run by only one group are dropped.
    Raises ``ValueError`` if there is no common terrain or a key selects more than one
    rollout per terrain (add e.g. ``gains`` or ``heel_angle_deg`` to the key).
    """
    join = [on] if on == "experiment" or "experiment" not in df.columns else ["experiment", on]
    require_columns(df, [*join, "success", *key_a, *key_b], "a paired comparison")
    df = normalize_results(df[list(dict.fromkeys([*join, "success", *key_a, *key_b]))])
    ga = _select(df, key_a)
    gb = _select(df, key_b)
    for name, key, g in (("key_a", key_a, ga), ("key_b", key_b, gb)):
        if g.empty:
            raise ValueError(f"{name}={dict(key)} selects no rows")
        dup = g.duplicated(join, keep=False)
        if dup.any():
            raise ValueError(
                f"{name}={dict(key)} selects {int(dup.sum())} rows sharing a {'/'.join(join)}; "
                "narrow the key (e.g. add 'gains' or 'heel_angle_deg') so each terrain "
                "has one rollout"
            )
    m = ga[[*join, "success"]].merge(gb[[*join, "success"]], on=join, suffixes=("_a", "_b"))
    if m.empty:
        raise ValueError(
            f"no common terrains ({'/'.join(join)}) between key_a={dict(key_a)} "
            f"({len(ga)} rows) and key_b={dict(key_b)} ({len(gb)} rows)"
        )
    m = m.sort_values(join, kind="stable")
    return mcnemar_exact(
        m["success_a"].to_numpy(),
        m["success_b"].to_numpy(),
        a_label=_key_label(key_a),
        b_label=_key_label(key_b),
    )


def holm(p: Sequence[float]) -> np.ndarray:
    """Holm's step-down adjustment of the p values ``p`` (NaN stays NaN, not counted)."""
    p = np.asarray(p, dtype=float)
    out = np.full(p.shape, np.nan)
    ok = np.flatnonzero(np.isfinite(p))
    m = ok.size
    if m == 0:
        return out
    order = ok[np.argsort(p[ok], kind="stable")]
    adj = np.minimum(1.0, (m - np.arange(m)) * p[order])
    out[order] = np.maximum.accumulate(adj)
    return out


# --------------------------------------------------------------------------- tables


def natural_key(s: object) -> tuple:
    """Sort key that orders embedded numbers by value (``exp2`` before ``exp10``)."""
    return tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", str(s)))


def _variant_rank(v: str) -> tuple:
    return (
        (VARIANT_ORDER.index(v), ()) if v in VARIANT_ORDER else (len(VARIANT_ORDER), natural_key(v))
    )


def _gains_rank(g: str) -> tuple:
    return (0, ()) if g == NO_GAINS else (1, natural_key(g))


_RANKERS = {"variant": _variant_rank, "gains": _gains_rank}


def sort_groups(df: pd.DataFrame, by: Sequence[str]) -> pd.DataFrame:
    """Rows of ``df`` in report order over the columns ``by``: variants in Table II
    order, gain sets after 'none', anything else in natural order."""
    if df.empty:
        return df
    cols = [df[c].tolist() for c in by]
    rankers = [_RANKERS.get(c, natural_key) for c in by]
    keys = [tuple(f(col[i]) for f, col in zip(rankers, cols, strict=True)) for i in range(len(df))]
    order = sorted(range(len(df)), key=keys.__getitem__)
    return df.iloc[order].reset_index(drop=True)


def row_label(variant: str, gains: str) -> str:
    """Row name of Table II: ``"FF"`` without HAC gains, ``"FF+HAC (proposed)"`` with."""
    if gains is None or gains == NO_GAINS or (isinstance(gains, float) and math.isnan(gains)):
        return str(variant)
    return f"{variant} ({gains})"


def _failure_summary(modes: pd.Series) -> str:
    counts = modes.dropna().astype(str).value_counts()
    if counts.empty:
        return ""
    order = sorted(
        counts.index, key=lambda m: (FAILURE_MODES.index(m) if m in FAILURE_MODES else 99, m)
    )
    return ", ".join(f"{m}:{int(counts[m])}" for m in order)


def cell_table(
    df: pd.DataFrame,
    by: Sequence[str] = ("experiment", "variant", "gains"),
    method: str = "wilson",
    alpha: float = 0.05,
) -> pd.DataFrame:
    """Long table, one row per group of ``by``: success counts, ratio and CI, metric medians.

    Columns: the ``by`` columns, ``k`` (successes), ``n`` (rollouts), ``p`` (= k/n),
    ``lo``/``hi`` (``1 - alpha`` CI by ``method``), ``cell`` (``"7/10, 0.70 [0.40,
    0.89]"``), ``failures`` (failure-mode counts, e.g. ``"fell:3, tilt:1"``; needs
    ``failure_mode``) and ``median_<metric>`` for each of :data:`METRIC_COLUMNS`
    (median over the group's rollouts, NaN values skipped; NaN if the column is absent).
    Rows sorted by experiment (natural order), the paper's variant order, then gains.
    """
    by = list(by)
    require_columns(df, [*by, "success"], "cell_table")
    d = normalize_results(df)
    g = d.groupby(by, sort=False, dropna=False)
    out = g["success"].agg(k="sum", n="size").reset_index()
    out["k"] = out["k"].astype(int)
    out["n"] = out["n"].astype(int)
    out["p"] = out["k"] / out["n"]
    cis = [proportion_ci(k, n, alpha, method) for k, n in zip(out["k"], out["n"], strict=True)]
    out["lo"] = [c[0] for c in cis]
    out["hi"] = [c[1] for c in cis]
    out["cell"] = [
        format_cell(k, n, lo, hi)
        for k, n, lo, hi in zip(out["k"], out["n"], out["lo"], out["hi"], strict=True)
    ]
    if "failure_mode" in d.columns:
        fs = g["failure_mode"].agg(_failure_summary).reset_index(drop=True)
        out["failures"] = fs.to_numpy()
    for col in METRIC_COLUMNS:
        if col in d.columns:
            med = g[col].agg(lambda s: pd.to_numeric(s, errors="coerce").median())
            out[f"median_{col}"] = med.to_numpy(dtype=float)
        else:
            out[f"median_{col}"] = np.nan
    return sort_groups(out, by)


def table2(df: pd.DataFrame, method: str = "wilson", alpha: float = 0.05) -> pd.DataFrame:
    """Wide Table II: rows = variant (+ gain set), columns = experiments, values = cells.

    Rows follow the paper's order FF, HS, FF+HAC, HS+HAC, with one row per HAC variant
    and gain set present (labelled ``"FF+HAC (proposed)"``, see :func:`row_label`);
    other variants follow. Columns are the ``experiment`` values in natural order.
    Cells are :func:`format_cell` strings; a variant not run in an experiment is ``"—"``.
    """
    require_columns(df, ["experiment", "variant", "gains", "success"], "table2")
    cells = cell_table(df, ("experiment", "variant", "gains"), method=method, alpha=alpha)
    cells["row"] = [row_label(v, g) for v, g in zip(cells["variant"], cells["gains"], strict=True)]
    rows = sort_groups(cells[["variant", "gains", "row"]].drop_duplicates(), ["variant", "gains"])
    exps = sorted(cells["experiment"].unique(), key=natural_key)
    wide = cells.pivot(index="row", columns="experiment", values="cell")
    wide = wide.reindex(index=rows["row"].tolist(), columns=exps).fillna("—")
    wide.index.name = "variant"
    wide.columns.name = "experiment"
    return wide


def _comparison_pairs(variants_gains: pd.DataFrame) -> list[tuple[dict, dict]]:
    """The comparisons of :func:`comparisons` for one experiment's (variant, gains) set:
    `config.variants.standard_pairs`, those between variants with HAC once per gain set."""
    present = set(map(tuple, variants_gains[["variant", "gains"]].to_numpy()))
    variants = {v for v, _ in present}
    hac_gains = {g for v, g in present if v in HAC_VARIANTS}
    pairs: list[tuple[dict, dict]] = []
    std = standard_pairs(variants)
    for a, b in std:
        if a not in HAC_VARIANTS and b not in HAC_VARIANTS:
            pairs.append(({"variant": a}, {"variant": b}))
    for g in sorted(hac_gains, key=_gains_rank):
        for a, b in std:
            if a not in HAC_VARIANTS and b not in HAC_VARIANTS:
                continue
            keys = [{"variant": v, "gains": g} if v in HAC_VARIANTS else {"variant": v}
                    for v in (a, b)]  # fmt: skip
            if all((k["variant"], g) in present for k in keys if "gains" in k):
                pairs.append((keys[0], keys[1]))
    return pairs


def comparisons(df: pd.DataFrame, on: str = "terrain_id") -> pd.DataFrame:
    """Paired exact McNemar tests of the variants, per experiment, paired by terrain.

    For each experiment: HS vs FF, and for each HAC gain set: FF+HAC vs FF, HS+HAC vs HS
    (each HAC variant against its non-HAC twin), HS+HAC vs FF+HAC, and each ablation of
    HAC (`config.variants.ABLATIONS`) against the full X+HAC and against X. Pairs whose
    variants are not both present are skipped. Columns: ``experiment``, ``a``, ``b``
    (row labels), ``n_pairs`` (common terrains), ``a_only`` (a succeeds, b fails),
    ``b_only``, ``p_value`` (exact two-sided), ``p_holm`` (Holm-adjusted within the
    experiment), ``both``, ``neither`` and ``better`` (``a``/``b``/``tie``).
    """
    require_columns(df, ["experiment", "variant", "gains", "success", on], "comparisons")
    d = normalize_results(df)
    rows = []
    for exp in sorted(d["experiment"].unique(), key=natural_key):
        de = d[d["experiment"] == exp]
        vg = de[["variant", "gains"]].drop_duplicates()
        exp_rows = []
        for ka, kb in _comparison_pairs(vg):
            try:
                r = paired(de, ka, kb, on=on)
            except ValueError as e:
                if "no common terrains" in str(e):
                    continue
                raise
            exp_rows.append(
                {
                    "experiment": exp,
                    "a": r.a_label,
                    "b": r.b_label,
                    "n_pairs": r.n_pairs,
                    "a_only": r.a_only,
                    "b_only": r.b_only,
                    "both": r.b11,
                    "neither": r.b00,
                    "p_value": r.p_value,
                    "better": r.better,
                }
            )
        if exp_rows:
            p = np.array([r["p_value"] for r in exp_rows])
            holm_p = holm(p)
            for r, ph in zip(exp_rows, holm_p, strict=True):
                r["p_holm"] = float(ph)
        rows.extend(exp_rows)
    cols = ["experiment", "a", "b", "n_pairs", "a_only", "b_only", "p_value", "p_holm"]
    cols += ["both", "neither", "better"]
    return pd.DataFrame(rows, columns=cols)


def _bin_edges(x: np.ndarray, bins: int) -> np.ndarray:
    x = x[np.isfinite(x)]
    if x.size == 0:
        return np.array([0.0, 1.0])
    lo, hi = float(x.min()), float(x.max())
    if hi <= lo:
        pad = max(abs(lo) * 1e-6, 1e-12)
        lo, hi = lo - pad, hi + pad
    return np.linspace(lo, hi, bins + 1)


def severity_curve(
    df: pd.DataFrame,
    bins: int | Sequence[float] = 5,
    by: Sequence[str] = ("experiment", "variant", "gains"),
    column: str = "severity",
    method: str = "wilson",
    alpha: float = 0.05,
) -> pd.DataFrame:
    """Success ratio with CI per group of ``by`` per severity bin.

    ``bins``: an int (equal-width bins over the observed ``column`` range, computed per
    experiment when ``experiment`` is in ``by``, so every variant of an experiment shares
    the edges) or a sequence of bin edges used everywhere. Bins are closed on the left
    (the last also on the right); rows with NaN severity or outside the edges are left
    out. Columns: the ``by`` columns, ``bin`` (0-based index), ``bin_lo``, ``bin_hi``,
    ``bin_mid``, ``k``, ``n``, ``p``, ``lo``, ``hi`` (NaN ratio/CI for empty bins).
    """
    by = list(by)
    require_columns(df, [*by, "success", column], "severity_curve")
    d = normalize_results(df)
    d[column] = pd.to_numeric(d[column], errors="coerce")
    if isinstance(bins, int | np.integer):
        if bins < 1:
            raise ValueError(f"bins must be >= 1, got {bins}")
        split = ["experiment"] if "experiment" in by else []
    else:
        edges_fixed = np.asarray(bins, dtype=float)
        if edges_fixed.ndim != 1 or edges_fixed.size < 2 or np.any(np.diff(edges_fixed) <= 0):
            raise ValueError("bins as edges must be an increasing sequence of >= 2 values")
        split = []
    parts = [d] if not split else [g for _, g in d.groupby(split, sort=False)]
    rows = []
    for part in parts:
        x = part[column].to_numpy(dtype=float)
        edges = _bin_edges(x, int(bins)) if isinstance(bins, int | np.integer) else edges_fixed
        idx = np.searchsorted(edges, x, side="right") - 1
        idx[x == edges[-1]] = len(edges) - 2
        ok = np.isfinite(x) & (idx >= 0) & (idx < len(edges) - 1)
        part = part.assign(_bin=idx)[ok]
        for key, grp in part.groupby(by, sort=False, dropna=False):
            key = key if isinstance(key, tuple) else (key,)
            counts = grp.groupby("_bin")["success"].agg(["sum", "size"])
            for b in range(len(edges) - 1):
                k = int(counts["sum"].get(b, 0))
                n = int(counts["size"].get(b, 0))
                lo, hi = proportion_ci(k, n, alpha, method)
                rows.append(
                    {
                        **dict(zip(by, key, strict=True)),
                        "bin": b,
                        "bin_lo": float(edges[b]),
                        "bin_hi": float(edges[b + 1]),
                        "bin_mid": float(0.5 * (edges[b] + edges[b + 1])),
                        "k": k,
                        "n": n,
                        "p": k / n if n else math.nan,
                        "lo": lo,
                        "hi": hi,
                    }
                )
    cols = [*by, "bin", "bin_lo", "bin_hi", "bin_mid", "k", "n", "p", "lo", "hi"]
    out = pd.DataFrame(rows, columns=cols)
    return sort_groups(out, [*by, "bin"]) if not out.empty else out
