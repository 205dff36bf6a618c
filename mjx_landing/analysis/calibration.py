"""The calibration rule of the paper setup: the swing-foot task's bandwidth factor ``b``.

The paper (Jo, Park, Oh, section V) does not give the swing-foot tracking gains of its
whole-body QP. The paper setup scales them by one factor ``b``: the task's stiffness
``K_p`` by ``b**2`` and its damping ``K_v`` by ``b`` (the closed-loop bandwidth times
``b`` at the same damping ratio). A stiffer swing foot lands harder, so flat-foot walking
without HAC fails more often as ``b`` grows; Table II has FF at 0/10 on Experiment 2.
:data:`CALIBRATION_RULE` fixes ``b`` from FF alone, on calibration terrains only, before
any evaluation; nothing else is tuned.

This module is the rule and its record, not the simulation: :func:`run_calibration` takes
the simulator as a function (``simulate(grid) -> rows``), so the rule is tested with a
fake one. Reads tables only (numpy, pandas, matplotlib); never imports JAX.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from mjx_landing.analysis import stats  # noqa: E402
from mjx_landing.analysis.report import PAPER_TERRAIN, markdown_table  # noqa: E402
from mjx_landing.config import files  # noqa: E402
from mjx_landing.errors import InvalidConfig  # noqa: E402

__all__ = [
    "CALIBRATION_RULE",
    "DEFAULT_GRID",
    "DEFAULT_THRESHOLD",
    "Choice",
    "choose_factor",
    "rule_text",
    "rates_from_results",
    "run_calibration",
    "write_calibration",
]


def rates_from_results(df: pd.DataFrame) -> pd.DataFrame:
    """``factor, successes, n`` per swing-foot bandwidth factor of a calibration sweep's
    results (column ``swing_bandwidth``), for `choose_factor`."""
    missing = [c for c in ("swing_bandwidth", "success") if c not in df.columns]
    if missing:
        raise InvalidConfig(
            f"the results lack the column(s) {', '.join(missing)}; give the results of "
            "`mjx-landing calibrate`."
        )
    return (
        df.groupby("swing_bandwidth")["success"]
        .agg(successes="sum", n="size")
        .reset_index()
        .rename(columns={"swing_bandwidth": "factor"})
    )


#: The fixed grid of swing-foot bandwidth factors b tried, in increasing order.
DEFAULT_GRID: tuple[float, ...] = (1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0)
#: Largest FF success ratio on Experiment 2 terrains at which a factor qualifies.
DEFAULT_THRESHOLD = 0.10

_FILES = ("calibration.md", "calibration.csv", "calibration.png", "calibration.json")
_TITLE = "Calibration of the swing-foot bandwidth factor b"
_X_LABEL = r"swing-foot bandwidth factor b ($K_p \cdot b^2$, $K_v \cdot b$)"


def rule_text(grid: Sequence[float] = DEFAULT_GRID, threshold: float = DEFAULT_THRESHOLD) -> str:
    """The calibration rule in words, for the grid and threshold given."""
    g = ", ".join(f"{b:g}" for b in sorted(grid))
    return (
        "The swing-foot bandwidth factor b (the swing-foot task's K_p multiplied by b^2 and "
        f"its K_v by b) is the smallest value on the fixed grid b in {{{g}}} at which FF "
        "(flat-foot walking, no HAC) succeeds on at most "
        f"{100 * threshold:g} % of the Experiment 2 terrains ({PAPER_TERRAIN['exp2']}) of "
        "the calibration seed, every grid value walking the same terrains; the success "
        "ratio is k/n, successful rollouts over rollouts (its Wilson interval is reported, "
        "not used). If no grid value qualifies, no factor is chosen and the setup is not "
        "calibrated. Nothing else is tuned: the chosen b is used unchanged for every "
        "variant, experiment and evaluation seed, and the calibration seed is not an "
        "evaluation seed."
    )


#: The rule that sets ``b`` (see :func:`rule_text`), for the default grid and threshold.
CALIBRATION_RULE: str = rule_text()


@dataclass(frozen=True)
class Choice:
    """Outcome of the calibration rule.

    ``factor``: the chosen b, or None when no grid value qualifies. ``threshold``: the
    largest qualifying FF success ratio. ``table``: one row per factor, increasing:
    ``factor``, ``successes``, ``n``, ``rate``, ``lo``, ``hi`` (95 % Wilson), ``qualifies``
    (rate <= threshold) and ``chosen``. ``rule``: the rule as applied (grid, threshold).
    """

    factor: float | None
    threshold: float
    table: pd.DataFrame
    rule: str

    @property
    def grid(self) -> tuple[float, ...]:
        """The factors tried, increasing."""
        return tuple(float(b) for b in self.table["factor"])


def _check_threshold(threshold: float) -> float:
    t = float(threshold) if isinstance(threshold, int | float) else math.nan
    if isinstance(threshold, bool) or not 0.0 <= t < 1.0:
        raise InvalidConfig(f"threshold must be a success ratio in [0, 1), got {threshold!r}.")
    return t


def _check_factor(b: object) -> float:
    ok = isinstance(b, int | float | np.integer | np.floating) and not isinstance(b, bool)
    if not ok or not math.isfinite(float(b)) or float(b) <= 0:
        raise InvalidConfig(f"bandwidth factors must be finite positive numbers, got {b!r}.")
    return float(b)


def _count(v: object) -> int | None:
    """``v`` as a whole count, None if it is not one."""
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return int(f) if math.isfinite(f) and f == int(f) and not isinstance(v, bool) else None


def _check_grid(grid: Sequence[float]) -> list[float]:
    values = [_check_factor(b) for b in grid]
    if not values:
        raise InvalidConfig("the factor grid is empty; give at least one bandwidth factor.")
    if len(set(values)) != len(values):
        raise InvalidConfig(f"the factor grid {values} repeats a value; list each factor once.")
    return sorted(values)


def choose_factor(
    rates: Mapping[float, tuple[int, int]] | pd.DataFrame,
    threshold: float = DEFAULT_THRESHOLD,
    alpha: float = 0.05,
) -> Choice:
    """Apply the rule to FF's counts per factor: the smallest qualifying factor.

    ``rates``: ``{factor: (successes, n)}`` or a DataFrame with columns ``factor``,
    ``successes``, ``n`` (one row per factor). Factors are ordered by value; a factor
    qualifies when ``successes <= threshold * n``. ``alpha``: level of the Wilson
    intervals of the table. Raises `InvalidConfig` for an empty or repeated factor,
    counts that are not ``0 <= successes <= n`` with ``n >= 1``, or a bad threshold.
    """
    threshold = _check_threshold(threshold)
    if isinstance(rates, pd.DataFrame):
        missing = [c for c in ("factor", "successes", "n") if c not in rates.columns]
        if missing:
            raise InvalidConfig(
                f"calibration counts are missing column(s) {', '.join(map(repr, missing))}; "
                "give factor, successes and n per row."
            )
        items = list(
            zip(rates["factor"], zip(rates["successes"], rates["n"], strict=True), strict=True)
        )
    elif isinstance(rates, Mapping):
        items = list(rates.items())
    else:
        raise InvalidConfig(
            f"calibration counts must be a mapping or a DataFrame, got {type(rates).__name__}."
        )
    grid = _check_grid([b for b, _ in items])
    by_factor = {_check_factor(b): kn for b, kn in items}
    rows = []
    for b in grid:
        kn = by_factor[b]
        if not (isinstance(kn, tuple | list | np.ndarray) and len(kn) == 2):
            raise InvalidConfig(f"factor {b:g}: give (successes, n), got {kn!r}.")
        k, n = _count(kn[0]), _count(kn[1])
        if k is None or n is None or not 0 <= k <= n or n < 1:
            raise InvalidConfig(
                f"factor {b:g}: need whole counts 0 <= successes <= n with n >= 1, got "
                f"successes={kn[0]!r}, n={kn[1]!r}."
            )
        lo, hi = stats.proportion_ci(k, n, alpha, "wilson")
        # k / n <= threshold; the tolerance keeps a ratio equal to the threshold in despite
        # the rounding of threshold * n (0.57 * 100 = 56.99999999999999)
        rows.append(
            {
                "factor": b,
                "successes": k,
                "n": n,
                "rate": k / n,
                "lo": lo,
                "hi": hi,
                "qualifies": k <= threshold * n + 1e-9,
            }
        )
    table = pd.DataFrame(rows)
    ok = table.index[table["qualifies"]]
    chosen = float(table.loc[ok[0], "factor"]) if len(ok) else None
    table["chosen"] = table["factor"] == chosen if chosen is not None else False
    return Choice(chosen, threshold, table, rule_text(grid, threshold))


def run_calibration(
    simulate: Callable[[Sequence[float]], pd.DataFrame],
    grid: Sequence[float] = DEFAULT_GRID,
    threshold: float = DEFAULT_THRESHOLD,
) -> Choice:
    """Run FF on the calibration terrains at every factor of ``grid`` and apply the rule.

    ``simulate(factors)``: walks FF (flat foot, no HAC) at each of ``factors`` (increasing)
    on the Experiment 2 terrains of the calibration seed and returns one row per rollout
    with columns ``factor``, ``trial`` (the terrain) and ``success``. Every factor must
    have rows, on the same set of trials, one rollout per (factor, trial). Raises
    `InvalidConfig` otherwise.
    """
    factors = _check_grid(grid)
    _check_threshold(threshold)
    rows = simulate(factors)
    if not isinstance(rows, pd.DataFrame):
        raise InvalidConfig(
            f"simulate must return a pandas DataFrame of rollouts, got {type(rows).__name__}."
        )
    missing = [c for c in ("factor", "trial", "success") if c not in rows.columns]
    if missing:
        raise InvalidConfig(
            f"simulate's rows are missing column(s) {', '.join(map(repr, missing))}; "
            "return factor, trial and success per rollout."
        )
    if rows.empty:
        raise InvalidConfig("simulate returned no rollouts; it must walk every grid factor.")
    try:
        success = stats.normalize_results(rows[["success"]])["success"].to_numpy()
    except stats.ResultsTableError as e:
        raise InvalidConfig(f"simulate's rows: {e}.") from None
    factor = pd.to_numeric(rows["factor"], errors="coerce").to_numpy(dtype=float)
    if not np.isfinite(factor).all():
        raise InvalidConfig("simulate returned rows whose factor is not a finite number.")
    d = pd.DataFrame({"factor": factor, "trial": rows["trial"].to_numpy(), "success": success})
    # grid values as given, so float noise in the simulator's column cannot split a factor
    near = np.array([min(factors, key=lambda b, f=f: abs(b - f)) for f in d["factor"]])
    if not np.allclose(near, d["factor"], rtol=1e-9, atol=1e-12):
        bad = sorted(set(d["factor"][~np.isclose(near, d["factor"])]))
        raise InvalidConfig(f"simulate returned factor(s) {bad} not on the grid {factors}.")
    d["factor"] = near
    if d.duplicated(["factor", "trial"]).any():
        raise InvalidConfig(
            "simulate returned two rollouts of one trial at one factor; "
            "return one row per (factor, trial)."
        )
    trials = {b: frozenset(g["trial"]) for b, g in d.groupby("factor")}
    for b in factors:
        if b not in trials:
            raise InvalidConfig(f"simulate returned no rollouts for factor {b:g}.")
    ref = trials[factors[0]]
    for b in factors[1:]:
        if trials[b] != ref:
            raise InvalidConfig(
                f"factor {b:g} walked other terrains than factor {factors[0]:g}; every "
                "factor must walk the same trials."
            )
    counts = {b: (int(g["success"].sum()), len(g)) for b, g in d.groupby("factor")}
    return choose_factor(counts, threshold)


def _plot(choice: Choice, path: Path) -> Path:
    t = choice.table
    fig, ax = plt.subplots(figsize=(7.0, 4.4))
    ax.fill_between(
        t["factor"], t["lo"], t["hi"], color="tab:blue", alpha=0.15, lw=0, label="95 % Wilson band"
    )
    ax.errorbar(
        t["factor"],
        t["rate"],
        yerr=np.vstack([t["rate"] - t["lo"], t["hi"] - t["rate"]]),
        fmt="o-",
        ms=5,
        capsize=3,
        color="tab:blue",
        label="FF success ratio",
    )
    ax.axhline(
        choice.threshold,
        color="tab:red",
        ls="--",
        lw=1.0,
        label=f"threshold {100 * choice.threshold:g} %",
    )
    if choice.factor is not None:
        r = t[t["chosen"]].iloc[0]
        ax.axvline(choice.factor, color="tab:green", lw=1.0, ls=":")
        ax.plot(
            [choice.factor],
            [r["rate"]],
            marker="*",
            ms=16,
            color="tab:green",
            mec="k",
            ls="none",
            label=f"chosen b = {choice.factor:g}",
        )
        head = f"chosen b = {choice.factor:g}"
    else:
        head = "no factor qualifies"
    n = int(t["n"].max())
    ax.set_xlabel(_X_LABEL)
    ax.set_ylabel("FF success ratio on Experiment 2 terrains")
    ax.set_ylim(-0.04, 1.04)
    ax.set_xticks(t["factor"])
    ax.grid(alpha=0.3)
    ax.set_title(f"Calibration: FF success vs b ({n} terrains per factor); {head}")
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    files.atomic_write(path, lambda f: fig.savefig(f, dpi=120, format="png"))
    plt.close(fig)
    return path


def write_calibration(
    out_dir: str | Path, choice: Choice, meta: Mapping[str, object] | None = None
) -> list[Path]:
    """Write ``calibration.md`` (the rule quoted first, then the table per factor and the
    choice), ``calibration.csv`` (the table), ``calibration.png`` (FF success ratio against
    b with its Wilson band, the threshold line and the choice) and ``calibration.json``
    (``rule``, ``threshold``, ``grid``, ``chosen_factor``, ``seed``, the table's rows and
    every other key of ``meta``) into ``out_dir``, each atomically; returns their paths.
    """
    meta = dict(meta or {})
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md_path, csv_path, png_path, json_path = (out / f for f in _FILES)
    t = choice.table
    show = pd.DataFrame(
        {
            "b": t["factor"].map(lambda b: f"{b:g}"),
            "FF successes / n": [f"{k}/{n}" for k, n in zip(t["successes"], t["n"], strict=True)],
            "rate": t["rate"].map(lambda r: f"{r:.2f}"),
            "95 % Wilson CI": [
                f"[{lo:.2f}, {hi:.2f}]" for lo, hi in zip(t["lo"], t["hi"], strict=True)
            ],
            f"qualifies (rate <= {choice.threshold:g})": t["qualifies"].map(
                {True: "yes", False: "no"}
            ),
            "chosen": t["chosen"].map({True: "**chosen**", False: ""}),
        }
    )
    if choice.factor is not None:
        verdict = f"Chosen factor: **b = {choice.factor:g}**."
    else:
        verdict = (
            f"No factor on the grid qualifies (FF succeeds on more than "
            f"{100 * choice.threshold:g} % everywhere): the setup is not calibrated."
        )
    parts = [f"# {_TITLE}", "", "Rule:", "", f"> {choice.rule}", ""]
    if meta:
        parts += [f"- {k}: {v}" for k, v in meta.items()] + [""]
    parts += [markdown_table(show), "", verdict, "", f"![FF success vs b]({png_path.name})", ""]
    record = {
        "rule": choice.rule,
        "threshold": choice.threshold,
        "grid": list(choice.grid),
        "chosen_factor": choice.factor,
        "seed": meta.pop("seed", None),
        **meta,
        "table": t.to_dict(orient="records"),
    }
    files.write_text(csv_path, t.to_csv(index=False))
    _plot(choice, png_path)
    files.write_text(md_path, "\n".join(parts))
    files.write_json(json_path, record, strict=True)
    return [md_path, csv_path, png_path, json_path]
