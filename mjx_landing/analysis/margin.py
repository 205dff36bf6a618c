"""Robustness margin of a controller variant: s50, the terrain severity at which half the
rollouts succeed, with terrain-bootstrap intervals and paired differences between variants.

A margin run walks each of N terrains at K severity levels ``s`` with every variant. The
levels scale the same random draws of a terrain preset (``s = 0`` flat ground, ``s = 1``
the preset's ranges, ``s > 1`` harsher), so severity is a continuous knob on the same
ground and the success ratio does not saturate the way Table II's two fixed experiments
do. Reads tables only (numpy, pandas, matplotlib); never imports JAX.

Input rows, one per rollout: ``variant`` (str), ``trial`` (int, the terrain), ``severity``
(float, the level ``s``) and ``success`` (bool); other columns are ignored.

How s50 is estimated (:func:`fit_s50`; the same rule in every bootstrap replicate):

1. The per-level success ratios are made non-increasing in ``s`` by isotonic regression
   (the pool-adjacent-violators solution, weighted by the rollouts per level).
2. Censoring is read off that monotone curve: if it is still >= 0.5 at the highest
   level, s50 is reported as the highest level with ``censored="above"`` (the variant
   never drops to 50 % on the tested range); if it is already < 0.5 at the lowest level,
   s50 is the lowest level with ``censored="below"``. s50 is never extrapolated.
3. Otherwise a logistic curve ``P(success | s) = 1 / (1 + exp(-(intercept + slope * s)))``
   is fitted by maximum likelihood (Newton's method on the binomial counts, a ridge of
   :data:`RIDGE` on both coefficients of the standardised severity so that perfectly
   separated data give finite coefficients), with the slope constrained to ``<= 0``.
   Its s50 ``= -intercept / slope`` is used when the fit converged, the slope is negative
   and s50 lies within the tested levels; ``method="logistic"``.
4. Otherwise (a degenerate logistic fit) s50 is where the monotone curve of step 1,
   interpolated linearly between levels, crosses 0.5 (the middle of the crossing when it
   sits at 0.5 over an interval); ``method="isotonic"``.

Intervals: the bootstrap resamples terrains (trials) with replacement, all levels of a
drawn terrain together, and the same drawn terrains for every variant in a replicate, so
the variants' s50 differences are paired on the ground they walked. Percentile intervals.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from mjx_landing.analysis import claims, stats  # noqa: E402
from mjx_landing.analysis.report import markdown_table  # noqa: E402
from mjx_landing.config import files  # noqa: E402
from mjx_landing.config.variants import VARIANTS, standard_pairs  # noqa: E402
from mjx_landing.errors import InvalidConfig  # noqa: E402

__all__ = [
    "COLUMNS",
    "DEFAULT_TITLE",
    "METHODS",
    "RIDGE",
    "SEVERITY_LABEL",
    "S50Fit",
    "fit_s50",
    "level_table",
    "margin_table",
    "plot_margin",
    "results_frame",
    "severity_ladder",
    "severity_levels",
    "write_margin",
]


def severity_levels(k: int, s_max: float) -> list[float]:
    """K severities evenly spaced over [0, s_max], rounded to 4 decimals (their labels)."""
    return [round(s_max * i / (k - 1), 4) for i in range(k)]


def severity_ladder(terrain: str, k: int, s_max: float, load: Callable) -> list[dict]:
    """The experiments of a margin run: one per level of :func:`severity_levels`, named
    ``s<level>``, all on the preset ``terrain`` (same name: the same random draws) with
    overrides ``severity`` and one common ``tile_thickness``.

    Every level keeps the same tile geometry, so one compiled program runs them all: the
    preset's thickness, or more where the highest level's draws need it (its
    ``min_thickness()`` + 5 mm). ``load(terrain, overrides)`` reads a preset with
    overrides (`mjx_landing.plant.terrain.preset.load_with_overrides`; passed in because
    this module reads tables only).
    """
    ss = severity_levels(k, s_max)
    top = load(terrain, {"severity": ss[-1], "tile_thickness": 10.0})
    thick = max(load(terrain, None).tile_thickness, top.min_thickness() + 0.005)
    return [
        {
            "name": f"s{s:g}",
            "terrain": terrain,
            "overrides": {"severity": s, "tile_thickness": round(thick, 4)},
        }
        for s in ss
    ]


def results_frame(df: pd.DataFrame, severities: Mapping[str, float]) -> pd.DataFrame:
    """The rows a margin reads from a sweep's results (the contract of `analysis.stats`):
    ``severities`` maps each experiment (one per level) to its severity; a HAC variant is
    named with its gain set (``FF+HAC[proposed]``) where the results hold several."""
    stats.require_columns(df, ["experiment", "variant", "gains", "trial", "success"], "margin")
    unknown = sorted(set(df["experiment"]) - set(severities))
    if unknown:
        raise InvalidConfig(
            f"experiment(s) {', '.join(map(repr, unknown))} have no severity level; give "
            "the results of a margin run."
        )
    several = df.loc[df["variant"].str.contains("HAC"), "gains"].nunique() > 1
    label = [
        f"{v}[{g}]" if several and "HAC" in v else v
        for v, g in zip(df["variant"], df["gains"], strict=True)
    ]
    return pd.DataFrame(
        {
            "variant": label,
            "trial": df["trial"].to_numpy(),
            "severity": df["experiment"].map(dict(severities)).to_numpy(dtype=float),
            "success": df["success"].to_numpy(dtype=bool),
        }
    )


#: Columns a margin table needs.
COLUMNS: tuple[str, ...] = ("variant", "trial", "severity", "success")
#: How an s50 was obtained (see the module docstring).
METHODS: tuple[str, ...] = ("logistic", "isotonic")
#: Ridge on the logistic coefficients of the standardised severity: small against the
#: information of even one terrain per level, large enough to keep separation finite.
RIDGE = 1e-4
#: Axis label of the severity knob.
SEVERITY_LABEL = "severity s (1 = preset ranges)"
DEFAULT_TITLE = "Robustness margin: severity at 50 % success (s50)"

_FILES = ("margin.md", "margin.csv", "margin.png")
_MAX_NEWTON = 200
_NEWTON_TOL = 1e-9
_MAX_HALVING = 40
# A slope this close to 0 (per unit of standardised severity) is a flat, degenerate fit.
_FLAT_SLOPE = 1e-6
_CENSORED = (None, "above", "below")
# meta keys of the run's wall time (the sweep writer's and the engine's spellings)
_WALL_KEYS = ("wall_time_s", "wall_s", "wall time [s]")


@dataclass(frozen=True)
class S50Fit:
    """s50 of one variant and the curves it came from (see the module docstring).

    ``s50``: severity at 50 % success (the boundary level when censored). ``method``:
    ``"logistic"`` or ``"isotonic"``, the curve whose crossing gave s50 (for a censored
    fit, the curve drawn: logistic when its fit converged with a negative slope).
    ``censored``: None, ``"above"`` (success >= 50 % up to the highest level) or
    ``"below"`` (< 50 % already at the lowest level). ``intercept``, ``slope``: the
    logistic curve ``1 / (1 + exp(-(intercept + slope * s)))`` (slope 0 when the
    constraint ``slope <= 0`` binds; NaN when not fitted: ``method="isotonic"`` asked
    for, or Newton's method did not converge).
    ``levels``: the severity levels (increasing); ``k``, ``n``: successes and rollouts
    per level; ``monotone``: the non-increasing (isotonic) success ratio per level.
    """

    s50: float
    method: str
    censored: str | None
    intercept: float
    slope: float
    levels: tuple[float, ...]
    k: tuple[int, ...]
    n: tuple[int, ...]
    monotone: tuple[float, ...]

    @property
    def rates(self) -> tuple[float, ...]:
        """Observed success ratio per level (NaN where a level has no rollout)."""
        return tuple(k / n if n else math.nan for k, n in zip(self.k, self.n, strict=True))

    def curve(self, s) -> np.ndarray:
        """Success probability of the fitted curve (of ``method``) at severities ``s``."""
        s = np.asarray(s, dtype=float)
        if self.method == "logistic":
            return 1.0 / (1.0 + np.exp(-(self.intercept + self.slope * s)))
        lv, q = np.asarray(self.levels), np.asarray(self.monotone)
        ok = np.isfinite(q)
        return np.interp(s, lv[ok], q[ok])


# --------------------------------------------------------------------------- fitting


def _isotonic_decreasing(k: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Weighted non-increasing isotonic regression of ``k / n`` along the last axis.

    The pool-adjacent-violators solution by its min-max formula, ``q_j = min_{i<=j}
    max_{l>=j} mean(i..l)``, so all bootstrap replicates (leading axes) are solved at once.
    Levels without rollouts take the value of the blocks around them; NaN if none has any.
    """
    K = k.shape[-1]
    ck = np.concatenate([np.zeros(k.shape[:-1] + (1,)), np.cumsum(k, axis=-1)], axis=-1)
    cn = np.concatenate([np.zeros(n.shape[:-1] + (1,)), np.cumsum(n, axis=-1)], axis=-1)
    i = np.arange(K)[:, None]
    l = np.arange(K)[None, :]
    w = cn[..., l + 1] - cn[..., i]  # (..., i, l): rollouts in levels i..l
    with np.errstate(invalid="ignore", divide="ignore"):
        avg = (ck[..., l + 1] - ck[..., i]) / w
    avg = np.where((l >= i) & (w > 0), avg, np.nan)
    q = np.empty(k.shape, dtype=float)
    for j in range(K):
        # fmax/fmin skip NaN (empty or reversed intervals) without warnings
        inner = np.fmax.reduce(avg[..., : j + 1, j:], axis=-1)  # max over l >= j
        q[..., j] = np.fmin.reduce(inner, axis=-1)  # min over i <= j
    return q


def _isotonic_crossing(levels: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Where the piecewise-linear non-increasing curve ``q`` (rows) crosses 0.5: the middle
    of the interval where it equals 0.5. Rows must start >= 0.5 and end < 0.5."""
    B, K = q.shape
    out = np.full(B, np.nan)
    for b in range(B):
        ok = np.isfinite(q[b])
        s, y = levels[ok], q[b, ok]
        if y.size < 2 or not (y[0] >= 0.5 > y[-1]):
            continue
        j = int(np.argmax(y <= 0.5))  # first level at or below 0.5 (j >= 1 unless y[0]=0.5)
        left = (
            s[j]
            if y[j] == 0.5
            else s[j - 1] + (y[j - 1] - 0.5) / (y[j - 1] - y[j]) * (s[j] - s[j - 1])
        )
        r = int(np.nonzero(y >= 0.5)[0][-1])  # last level at or above 0.5 (r < last)
        right = s[r] + (y[r] - 0.5) / (y[r] - y[r + 1]) * (s[r + 1] - s[r])
        out[b] = 0.5 * (left + right)
    return out


def _penalised_loglik(a, b, x, k, n):
    eta = a[:, None] + b[:, None] * x[None, :]
    ll = np.sum(k * eta - n * np.logaddexp(0.0, eta), axis=-1)
    return ll - 0.5 * RIDGE * (a * a + b * b)


def _logistic_batch(x: np.ndarray, k: np.ndarray, n: np.ndarray):
    """Ridge-penalised logistic ML fit of ``k`` successes in ``n`` at standardised
    severities ``x`` (one row per replicate), by damped Newton steps with step halving.
    Returns (a, b, converged) in standardised units; ``b <= 0`` is imposed after the fit
    (the penalised likelihood is strictly concave, so when the free optimum has b > 0
    the constrained one lies on b = 0)."""
    B = k.shape[0]
    a = np.zeros(B)
    b = np.zeros(B)
    ll = _penalised_loglik(a, b, x, k, n)
    converged = np.zeros(B, dtype=bool)
    for _ in range(_MAX_NEWTON):
        act = ~converged
        if not act.any():
            break
        eta = a[act, None] + b[act, None] * x[None, :]
        p = 1.0 / (1.0 + np.exp(-eta))
        r = k[act] - n[act] * p
        w = n[act] * p * (1.0 - p)
        ga = r.sum(-1) - RIDGE * a[act]
        gb = (r * x).sum(-1) - RIDGE * b[act]
        haa = w.sum(-1) + RIDGE
        hab = (w * x).sum(-1)
        hbb = (w * x * x).sum(-1) + RIDGE
        det = haa * hbb - hab * hab
        da = (hbb * ga - hab * gb) / det
        db = (haa * gb - hab * ga) / det
        big = np.maximum(np.abs(da), np.abs(db))
        scale = np.minimum(1.0, 5.0 / np.maximum(big, 1e-300))  # no overflowing jumps
        da, db = da * scale, db * scale
        idx = np.nonzero(act)[0]
        t = np.ones(idx.size)
        for _h in range(_MAX_HALVING):
            na, nb = a[idx] + t * da, b[idx] + t * db
            nll = _penalised_loglik(na, nb, x, k[idx], n[idx])
            worse = nll < ll[idx] - 1e-12 * (1.0 + np.abs(ll[idx]))
            if not worse.any():
                break
            t = np.where(worse, 0.5 * t, t)
        a[idx], b[idx], ll[idx] = na, nb, nll
        step = t * big * scale
        converged[idx] = step < _NEWTON_TOL * (1.0 + np.maximum(np.abs(na), np.abs(nb)))
    return a, b, converged


def _fit_batch(levels: np.ndarray, k: np.ndarray, n: np.ndarray, method: str = "auto"):
    """The rule of the module docstring for every row of ``k``, ``n`` (B, K) at once;
    ``method="isotonic"`` skips the logistic fit (steps 3 and 4 become step 4).

    Returns s50, method index (into METHODS), censored index (into _CENSORED), intercept,
    slope (original severity units) and the monotone curve q (B, K).
    """
    k = np.asarray(k, dtype=float)
    n = np.asarray(n, dtype=float)
    q = _isotonic_decreasing(k, n)
    has = n > 0
    first = np.argmax(has, axis=1)
    last = levels.size - 1 - np.argmax(has[:, ::-1], axis=1)
    rows = np.arange(k.shape[0])
    s_lo, s_hi = levels[first], levels[last]
    above = q[rows, last] >= 0.5
    below = q[rows, first] < 0.5

    centre = 0.5 * (levels[0] + levels[-1])
    half = 0.5 * (levels[-1] - levels[0])
    x = (levels - centre) / half
    if method == "isotonic":
        a, b, conv = np.full(k.shape[0], np.nan), np.zeros(k.shape[0]), np.zeros(k.shape[0], bool)
    else:
        a, b, conv = _logistic_batch(x, k, n)
    free_up = b > 0
    if free_up.any():  # constrained optimum on b = 0: the (ridge) logit of the pooled ratio
        kk, nn = k[free_up].sum(-1), n[free_up].sum(-1)
        a[free_up] = np.log((kk + 0.5) / (nn - kk + 0.5))
        b[free_up] = 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        s50_logit = centre - half * a / b
    usable = conv & (b < -_FLAT_SLOPE)
    in_range = usable & (s50_logit >= s_lo) & (s50_logit <= s_hi)
    slope = np.where(conv, b / half, np.nan)
    intercept = np.where(conv, a - b * centre / half, np.nan)

    censored = np.where(above, 1, np.where(below, 2, 0))
    method = np.where(np.where(censored > 0, usable, in_range), 0, 1)
    s50 = np.where(above, s_hi, np.where(below, s_lo, np.nan))
    mid = censored == 0
    s50 = np.where(mid & in_range, s50_logit, s50)
    iso = mid & ~in_range
    if iso.any():
        s50[iso] = _isotonic_crossing(levels, q[iso])
    return s50, method, censored, intercept, slope, q


def _levels_of(severity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted distinct levels and each value's level index (float noise merged)."""
    key = np.round(severity, 12)
    levels, idx = np.unique(key, return_inverse=True)
    return levels, idx


def _check_method(method: str) -> str:
    if method not in ("auto", "isotonic"):
        raise InvalidConfig(f"method must be 'auto' or 'isotonic', got {method!r}.")
    return method


def fit_s50(severity, success, method: str = "auto") -> S50Fit:
    """s50 of one variant's rollouts: ``severity[i]`` level and ``success[i]`` outcome.

    The rule (logistic ML fit with slope <= 0, isotonic fallback, censoring at the tested
    range) is in the module docstring. ``method``: ``"auto"`` (that rule) or
    ``"isotonic"`` (the monotone curve only, no logistic fit: a model-free check).
    Raises `InvalidConfig` for arrays of unequal length, non-finite severities,
    non-boolean outcomes, fewer than 2 levels or an unknown ``method``.
    """
    _check_method(method)
    s = np.asarray(severity, dtype=float).ravel()
    y = np.asarray(success).ravel()
    if s.size != y.size:
        raise InvalidConfig(
            f"severity and success must have one value per rollout, got {s.size} and {y.size}."
        )
    if not np.isfinite(s).all():
        raise InvalidConfig("every severity must be a finite number; drop or fix the NaN rows.")
    y = _as_bool(pd.Series(y))
    levels, idx = _levels_of(s)
    if levels.size < 2:
        raise InvalidConfig(
            f"an s50 fit needs at least 2 severity levels, got {levels.size}; run more levels."
        )
    k = np.bincount(idx, weights=y.astype(float), minlength=levels.size)
    n = np.bincount(idx, minlength=levels.size).astype(float)
    s50, m, c, a, b, q = _fit_batch(levels, k[None], n[None], method)
    return S50Fit(
        s50=float(s50[0]),
        method=METHODS[int(m[0])],
        censored=_CENSORED[int(c[0])],
        intercept=float(a[0]),
        slope=float(b[0]),
        levels=tuple(float(v) for v in levels),
        k=tuple(int(v) for v in k),
        n=tuple(int(v) for v in n),
        monotone=tuple(float(v) for v in q[0]),
    )


# --------------------------------------------------------------------------- tables


def _as_bool(s: pd.Series) -> np.ndarray:
    try:
        return stats.normalize_results(pd.DataFrame({"success": s}))["success"].to_numpy()
    except stats.ResultsTableError as e:
        raise InvalidConfig(f"{e}.") from None


def _check(df: pd.DataFrame) -> pd.DataFrame:
    """The four margin columns with canonical dtypes; `InvalidConfig` for bad input."""
    if not isinstance(df, pd.DataFrame):
        raise InvalidConfig(f"margin results must be a pandas DataFrame, got {type(df).__name__}.")
    missing = [c for c in COLUMNS if c not in df.columns]
    if missing:
        raise InvalidConfig(
            f"margin results are missing column(s) {', '.join(map(repr, missing))}; "
            f"each rollout row needs {', '.join(COLUMNS)}."
        )
    if df.empty:
        raise InvalidConfig("margin results have no rows; run the margin sweep first.")
    out = pd.DataFrame({"variant": df["variant"].astype(str).to_numpy()})
    trial = pd.to_numeric(df["trial"], errors="coerce")
    if trial.isna().any() or not np.all(trial == np.round(trial)):
        raise InvalidConfig("column 'trial' must hold whole terrain indices; fix the bad rows.")
    out["trial"] = trial.astype(np.int64).to_numpy()
    sev = pd.to_numeric(df["severity"], errors="coerce").to_numpy(dtype=float)
    if not np.isfinite(sev).all():
        raise InvalidConfig("column 'severity' must hold finite numbers; fix the NaN rows.")
    out["severity"] = np.round(sev, 12)
    out["success"] = _as_bool(df["success"].reset_index(drop=True))
    for v, g in out.groupby("variant", sort=False):
        nl = g["severity"].nunique()
        if nl < 2:
            raise InvalidConfig(
                f"variant {v!r} has {nl} severity level(s); an s50 fit needs at least 2."
            )
    return out


def _variant_key(v: str) -> tuple:
    """Table II order of the base variant (before any ``[gain set]``), then natural order."""
    base = v.split("[", 1)[0].split(" (", 1)[0]
    order = stats.VARIANT_ORDER
    rank = order.index(base) if base in order else len(order)
    return (rank, stats.natural_key(base), stats.natural_key(v))


def _variants(d: pd.DataFrame) -> list[str]:
    return sorted(d["variant"].unique(), key=_variant_key)


def _counts(d: pd.DataFrame, trials: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Levels of one variant's rows and its successes / rollouts per (trial, level)."""
    levels, lidx = _levels_of(d["severity"].to_numpy())
    tidx = np.searchsorted(trials, d["trial"].to_numpy())
    c = np.zeros((trials.size, levels.size))
    m = np.zeros((trials.size, levels.size))
    np.add.at(c, (tidx, lidx), d["success"].to_numpy(dtype=float))
    np.add.at(m, (tidx, lidx), 1.0)
    return levels, c, m


def _fmt_s50(s50: float, censored: str | None) -> str:
    if not math.isfinite(s50):
        return "n/a"
    return {"above": ">= ", "below": "<= "}.get(censored, "") + f"{s50:#.3g}"


def _diff_bound(cens_a: str | None, cens_b: str | None) -> str | None:
    """What a censored s50 makes of ``s50_a - s50_b``: a lower or upper bound (or none)."""
    ways = {("above", "a"): "lower", ("below", "b"): "lower"}
    ways |= {("below", "a"): "upper", ("above", "b"): "upper"}
    found = {ways[(c, side)] for c, side in ((cens_a, "a"), (cens_b, "b")) if c in _CENSORED[1:]}
    return None if not found else found.pop() if len(found) == 1 else "none"


def _fmt_diff(diff: float, bound: str | None) -> str:
    prefix = {"lower": ">= ", "upper": "<= ", "none": "? "}.get(bound, "")
    return prefix + f"{diff:+#.3g}"


def _fmt_p(p: float, n_boot: int) -> str:
    if not math.isfinite(p):
        return "n/a"
    if p == 0.0:
        return f"< {2.0 / n_boot:.2g}"
    return f"{p:.3g}" if p >= 1e-3 else f"{p:.1e}"


def margin_table(
    df: pd.DataFrame,
    n_boot: int = 2000,
    seed: int = 0,
    *,
    pairs: Sequence[tuple[str, str]] | None = None,
    alpha: float = 0.05,
    method: str = "auto",
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """s50 per variant with bootstrap intervals, and paired s50 differences.

    ``df``: rollout rows (see the module docstring). ``n_boot`` bootstrap replicates, each
    drawing the terrains (``trial`` values) with replacement, the same draw for every
    variant; ``seed`` fixes the draws. ``pairs``: ``(a, b)`` variant pairs to compare
    (default: every pair, the later variant of the Table II order as ``a``; with more
    than four variants, all of them named in `config.variants`, its `standard_pairs`).
    ``alpha``: the intervals are ``1 - alpha`` percentile intervals. ``method``: see
    :func:`fit_s50`, used for the estimate and every replicate.

    Per variant (rows in Table II order): ``variant``, ``n_terrains``, ``n_rollouts``,
    ``n_levels``, ``s_min``, ``s_max``, ``s50``, ``lo``, ``hi``, ``method``, ``censored``
    (``"above"``, ``"below"`` or missing),
    ``boot_censored`` (fraction of replicates with a censored s50), ``intercept``,
    ``slope``. Paired: ``a``, ``b``, ``n_common`` (terrains both ran), ``s50_a``,
    ``s50_b``, ``diff`` (= s50_a - s50_b), ``lo``, ``hi``, ``p_value`` (two-sided: twice
    the fraction of replicates whose difference is on the other side of 0 from ``diff``,
    or equal to 0; capped at 1; 1 when ``diff`` is 0), ``excludes_0`` and ``bound``: None,
    or ``"lower"`` / ``"upper"`` when a censored s50 makes ``diff`` a bound on the true
    difference (``a`` above or ``b`` below: lower; the reverse: upper; ``"none"`` when
    the two censorings point opposite ways; missing when neither is censored).
    """
    if not (isinstance(n_boot, int | np.integer) and not isinstance(n_boot, bool)) or n_boot < 1:
        raise InvalidConfig(f"n_boot must be a positive whole number, got {n_boot!r}.")
    if not 0.0 < alpha < 1.0:
        raise InvalidConfig(f"alpha must be between 0 and 1, got {alpha!r}.")
    _check_method(method)
    d = _check(df)
    variants = _variants(d)
    if pairs is None and len(variants) > 4 and set(variants) <= set(VARIANTS):
        pairs = standard_pairs(variants)  # the ablations: not all of their many pairs
    if pairs is None:
        pairs = [(b, a) for a, b in combinations(variants, 2)]
    for a, b in pairs:
        for v in (a, b):
            if v not in variants:
                raise InvalidConfig(
                    f"pair ({a!r}, {b!r}) names variant {v!r}, which has no rows; "
                    f"use one of {', '.join(variants)}."
                )
    trials = np.unique(d["trial"].to_numpy())
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, trials.size, size=(int(n_boot), trials.size))
    mult = np.zeros((int(n_boot), trials.size))
    np.add.at(mult, (np.repeat(np.arange(int(n_boot)), trials.size), draws.ravel()), 1.0)

    q_lo, q_hi = 0.5 * alpha, 1.0 - 0.5 * alpha
    rows, boot, ran = [], {}, {}
    for v in variants:
        dv = d[d["variant"] == v]
        levels, c, m = _counts(dv, trials)
        fit = fit_s50(dv["severity"].to_numpy(), dv["success"].to_numpy(), method)
        s50_b, _, cens_b, *_ = _fit_batch(levels, mult @ c, mult @ m, method)
        boot[v] = s50_b
        ran[v] = m.sum(axis=1) > 0
        lo, hi = np.nanquantile(s50_b, [q_lo, q_hi]) if np.isfinite(s50_b).any() else (np.nan,) * 2
        rows.append(
            {
                "variant": v,
                "n_terrains": int(ran[v].sum()),
                "n_rollouts": int(len(dv)),
                "n_levels": int(levels.size),
                "s_min": float(levels[0]),
                "s_max": float(levels[-1]),
                "s50": fit.s50,
                "lo": float(lo),
                "hi": float(hi),
                "method": fit.method,
                "censored": fit.censored,
                "boot_censored": float(np.mean(cens_b > 0)),
                "intercept": fit.intercept,
                "slope": fit.slope,
            }
        )
    per_variant = pd.DataFrame(rows)
    s50_of = dict(zip(per_variant["variant"], per_variant["s50"], strict=True))
    cens_of = dict(zip(per_variant["variant"], per_variant["censored"], strict=True))

    prow = []
    for a, b in pairs:
        diff = s50_of[a] - s50_of[b]
        db = boot[a] - boot[b]
        db = db[np.isfinite(db)]
        lo, hi = np.quantile(db, [q_lo, q_hi]) if db.size else (np.nan, np.nan)
        if not db.size or not math.isfinite(diff):
            p = math.nan
        elif diff > 0:
            p = min(1.0, 2.0 * float(np.mean(db <= 0)))
        elif diff < 0:
            p = min(1.0, 2.0 * float(np.mean(db >= 0)))
        else:
            p = 1.0
        prow.append(
            {
                "a": a,
                "b": b,
                "n_common": int(np.sum(ran[a] & ran[b])),
                "s50_a": s50_of[a],
                "s50_b": s50_of[b],
                "diff": diff,
                "lo": float(lo),
                "hi": float(hi),
                "p_value": p,
                "excludes_0": bool(lo > 0 or hi < 0),
                "bound": _diff_bound(cens_of[a], cens_of[b]),
            }
        )
    cols = ["a", "b", "n_common", "s50_a", "s50_b", "diff", "lo", "hi", "p_value", "excludes_0"]
    cols.append("bound")
    return per_variant, pd.DataFrame(prow, columns=cols)


def level_table(df: pd.DataFrame, alpha: float = 0.05, method: str = "wilson") -> pd.DataFrame:
    """Success ratio per variant and severity level with its ``1 - alpha`` interval.

    Columns: ``variant``, ``severity``, ``k``, ``n``, ``p``, ``lo``, ``hi`` (Wilson by
    default, see :func:`mjx_landing.analysis.stats.proportion_ci`) and ``cell``
    (``"7/10, 0.70 [0.40, 0.89]"``). Rows: variants in Table II order, levels increasing.
    """
    d = _check(df)
    rows = []
    for v in _variants(d):
        g = d[d["variant"] == v].groupby("severity")["success"].agg(["sum", "size"])
        for s, (k, n) in g.sort_index().iterrows():
            lo, hi = stats.proportion_ci(int(k), int(n), alpha, method)
            rows.append(
                {
                    "variant": v,
                    "severity": float(s),
                    "k": int(k),
                    "n": int(n),
                    "p": k / n,
                    "lo": lo,
                    "hi": hi,
                    "cell": stats.format_cell(int(k), int(n), lo, hi),
                }
            )
    return pd.DataFrame(rows, columns=["variant", "severity", "k", "n", "p", "lo", "hi", "cell"])


# --------------------------------------------------------------------------- figure


def plot_margin(
    df: pd.DataFrame,
    per_variant: pd.DataFrame,
    path: str | Path,
    *,
    title: str = "",
    alpha: float = 0.05,
    method: str = "auto",
) -> Path:
    """Success ratio against severity, one colour per variant: points at the levels with
    their Wilson band, the fitted curve (logistic or isotonic, as :func:`fit_s50` chose),
    and s50 with its bootstrap interval at the 50 % line (an arrow for a censored s50).

    ``per_variant``: the first table of :func:`margin_table` (s50, lo, hi, censored);
    ``method``: the one it was made with.
    Written atomically as PNG; returns ``path``.
    """
    path = Path(path)
    d = _check(df)
    lv = level_table(d, alpha=alpha)
    variants = [v for v in per_variant["variant"] if v in set(d["variant"])]
    fig, ax = plt.subplots(figsize=(11.0, 5.4))
    s_all = d["severity"].to_numpy()
    span = float(s_all.max() - s_all.min()) or 1.0
    grid = np.linspace(s_all.min(), s_all.max(), 400)
    conf = f"{100 * (1 - alpha):g} %"
    for i, v in enumerate(variants):
        col = plt.cm.tab10(i % 10)
        dx = (i - (len(variants) - 1) / 2) * 0.008 * span  # keep error bars apart
        c = lv[lv["variant"] == v]
        ax.fill_between(c["severity"], c["lo"], c["hi"], color=col, alpha=0.13, lw=0)
        ax.errorbar(
            c["severity"] + dx,
            c["p"],
            yerr=np.vstack([c["p"] - c["lo"], c["hi"] - c["p"]]),
            fmt="o",
            ms=4,
            capsize=2,
            lw=0.9,
            color=col,
        )
        dv = d[d["variant"] == v]
        fit = fit_s50(dv["severity"].to_numpy(), dv["success"].to_numpy(), method)
        ax.plot(
            grid, fit.curve(grid), color=col, lw=1.6, ls="-" if fit.method == "logistic" else "--"
        )
        r = per_variant[per_variant["variant"] == v].iloc[0]
        s50, lo, hi, cens = float(r["s50"]), float(r["lo"]), float(r["hi"]), r["censored"]
        cens = cens if isinstance(cens, str) else None
        y = 0.5 + (i - (len(variants) - 1) / 2) * 0.025
        if math.isfinite(lo) and math.isfinite(hi):
            ax.errorbar(
                [s50], [y], xerr=[[s50 - lo], [hi - s50]], fmt="none", ecolor=col, capsize=4, lw=2.0
            )
        marker = {"above": ">", "below": "<"}.get(cens, "D")
        ci = f" [{lo:.2f}, {hi:.2f}]" if math.isfinite(lo) else ""
        label = f"{v}: s50 {_fmt_s50(s50, cens)}{ci} ({fit.method})"
        ax.plot(
            [s50], [y], marker=marker, ms=8, color=col, mec="k", mew=0.6, ls="none", label=label
        )
    ax.axhline(0.5, color="0.5", lw=0.8, ls=":")
    ax.set_xlabel(SEVERITY_LABEL)
    ax.set_ylabel(f"success ratio per level ({conf} Wilson band)")
    ax.set_ylim(-0.04, 1.04)
    ax.set_yticks(np.linspace(0, 1, 6))
    ax.grid(alpha=0.3)
    n_ter = d["trial"].nunique()
    ax.set_title(title or f"Success vs severity on {n_ter} terrains; s50 with {conf} bootstrap CI")
    ax.legend(
        fontsize=8,
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        frameon=False,
        title="solid: logistic fit, dashed: isotonic",
        title_fontsize=7,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    files.atomic_write(path, lambda f: fig.savefig(f, dpi=120, format="png"))
    plt.close(fig)
    return path


# --------------------------------------------------------------------------- report


def _meta_line(d: pd.DataFrame, meta: Mapping[str, object]) -> str:
    levels = np.unique(d["severity"].to_numpy())
    parts = [
        f"N terrains: {d['trial'].nunique()}",
        f"levels: {', '.join(f'{s:g}' for s in levels)}",
    ]
    if "seed" in meta:
        parts.append(f"seed: {meta['seed']}")
    if "device" in meta:
        parts.append(f"device: {meta['device']}")
    for key in _WALL_KEYS:
        if key in meta:
            w = meta[key]
            parts.append(f"wall time: {w:.1f} s" if isinstance(w, int | float) else f"wall: {w}")
            break
    return "; ".join(parts)


#: Fewer terrains than this: the report says its intervals and p are no evidence.
FEW_TERRAINS = 10


def _few_terrains(n: int) -> list[str]:
    if n >= FEW_TERRAINS:
        return []
    return [
        f"_Only {n} terrain(s): a bootstrap over so few terrains draws the same few again "
        "and again, so its intervals are far too narrow and its p far too small to trust; "
        "run at least 100 terrains._",
        "",
    ]


def write_margin(
    out_dir: str | Path,
    df: pd.DataFrame,
    meta: Mapping[str, object] | None = None,
    *,
    n_boot: int = 2000,
    boot_seed: int = 0,
    pairs: Sequence[tuple[str, str]] | None = None,
    alpha: float = 0.05,
    method: str = "auto",
) -> list[Path]:
    """Write ``margin.md``, ``margin.csv`` (the per-variant s50 table) and ``margin.png``
    into ``out_dir``, each atomically; returns their paths.

    ``meta``: run facts; ``seed``, ``device`` and the wall time (``wall_time_s``,
    ``wall_s`` or ``"wall time [s]"``) go on the line under the title with the terrain
    count and levels, ``title`` replaces the title, other keys are listed. ``n_boot``,
    ``boot_seed``, ``pairs``, ``alpha``, ``method``: see :func:`margin_table`. With one
    variant the paired section says there is nothing to pair.
    """
    meta = dict(meta or {})
    title = str(meta.pop("title", DEFAULT_TITLE))
    d = _check(df)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md_path, csv_path, png_path = (out / f for f in _FILES)
    per_variant, paired = margin_table(
        d, n_boot=n_boot, seed=boot_seed, pairs=pairs, alpha=alpha, method=method
    )
    levels = level_table(d, alpha=alpha)
    conf = f"{100 * (1 - alpha):g} %"

    s50_md = pd.DataFrame(
        {
            "variant": per_variant["variant"],
            "terrains": per_variant["n_terrains"],
            "levels": per_variant["n_levels"],
            "s50": [
                _fmt_s50(s, c)
                for s, c in zip(per_variant["s50"], per_variant["censored"], strict=True)
            ],
            f"{conf} CI": [
                f"[{lo:#.3g}, {hi:#.3g}]"
                for lo, hi in zip(per_variant["lo"], per_variant["hi"], strict=True)
            ],
            "method": per_variant["method"],
            "censored": per_variant["censored"].fillna("-"),
            "replicates censored": per_variant["boot_censored"].map(lambda f: f"{100 * f:.0f} %"),
        }
    )
    parts = [f"# {title}", "", _meta_line(d, meta), ""]
    extra = {k: v for k, v in meta.items() if k not in ("seed", "device", *_WALL_KEYS)}
    if extra:
        parts += [f"- {k}: {v}" for k, v in extra.items()] + [""]
    how = (
        "the isotonic (monotone) success curve, interpolated linearly between levels (no "
        "logistic fit)"
        if method == "isotonic"
        else "a logistic fit of success against severity (slope <= 0), or from the isotonic "
        "(monotone) success curve when that fit is degenerate"
    )
    parts += [
        "s50 is the terrain severity at which a variant succeeds on half the rollouts "
        "(severity scales the same terrain draws; 1 = the preset's ranges). It comes from "
        f"{how}. `>= s` / `<= s`: censored at the tested range (success stays >= 50 % up to "
        "the highest level / is below 50 % already at the lowest); a difference with a "
        "censored s50 is then a bound (`>=`, `<=`; `?` when the bounds point both ways). "
        f"Intervals: {conf} percentile bootstrap over terrains ({n_boot} replicates, "
        f"bootstrap seed {boot_seed}), the same terrains drawn for every variant, so "
        "differences are paired; p is twice the fraction of replicates on the other side of 0.",
        "",
        *_few_terrains(int(d["trial"].nunique())),
        "## s50 per variant",
        "",
        markdown_table(s50_md),
        "",
        "## Paired differences of s50 (a - b, same terrains)",
        "",
    ]
    if paired.empty:
        parts += ["_One variant: nothing to pair._", ""]
    else:
        paired_md = pd.DataFrame(
            {
                "a": paired["a"],
                "b": paired["b"],
                "terrains": paired["n_common"],
                "s50 a - b": [
                    _fmt_diff(x, bd) for x, bd in zip(paired["diff"], paired["bound"], strict=True)
                ],
                f"{conf} CI": [
                    f"[{lo:+#.3g}, {hi:+#.3g}]"
                    for lo, hi in zip(paired["lo"], paired["hi"], strict=True)
                ],
                "p (bootstrap)": paired["p_value"].map(lambda p: _fmt_p(p, n_boot)),
                "CI excludes 0": paired["excludes_0"].map({True: "yes", False: "no"}),
            }
        )
        parts += [markdown_table(paired_md), ""]
        verdicts = claims.margin_claims(paired, FEW_TERRAINS)
        if not verdicts.empty:
            parts += ["## The paper's claims on s50 (rules in `analysis.claims`)", ""]
            parts += [markdown_table(verdicts), ""]
    wide = levels.pivot(index="severity", columns="variant", values="cell")
    wide = wide.reindex(columns=list(per_variant["variant"])).fillna("—")
    wide.index = [f"{s:g}" for s in wide.index]
    wide.index.name = "severity s"
    wide.columns.name = None
    parts += [
        f"## Success by severity level (k/n, ratio [{conf} Wilson CI])",
        "",
        markdown_table(wide, index=True),
        "",
        f"![success vs severity]({png_path.name})",
        "",
    ]
    files.write_text(csv_path, per_variant.to_csv(index=False))
    plot_margin(d, per_variant, png_path, alpha=alpha, method=method)
    files.write_text(md_path, "\n".join(parts))
    return [md_path, csv_path, png_path]
