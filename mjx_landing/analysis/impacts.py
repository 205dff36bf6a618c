"""Heel strike against flat foot at an obstacle landing: the paper's Fig. 5 (section V-A)
as a statistic over random obstacles.

Fig. 5 shows one FF and one HS walk over one flat 1 cm obstacle: the heel touches the
obstacle early with a smaller velocity change, so the impulsive force is smaller. Here N
terrains each put one flat obstacle of random height (``terrains/obstacles.toml``: 0.5 to
2 cm) and random position along the path under one landing, and both variants walk every
terrain. Per terrain the rollout's ``first_tile_*`` columns (`analysis.stats`) hold the
impact metrics of that landing; HS and FF are paired by the terrain they walked.

Per obstacle-height bin (and over all terrains), for each metric: the medians of HS, of
FF and of the paired difference HS - FF, each with a percentile bootstrap interval over
terrains (one resample of the terrains serves all three in a replicate), the fraction of
terrains where HS is lower, and the two-sided Wilcoxon signed-rank p-value of the paired
differences. A pair counts for a metric where both rollouts made contact at the landing.

Reads tables only (numpy, pandas, scipy, matplotlib); never imports JAX.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from scipy import stats as sps  # noqa: E402

from mjx_landing.analysis import stats  # noqa: E402
from mjx_landing.analysis.report import markdown_table  # noqa: E402
from mjx_landing.config import files  # noqa: E402

__all__ = [
    "CLAIM_METRICS",
    "DEFAULT_BINS_M",
    "DEFAULT_TITLE",
    "METRICS",
    "claim_verdicts",
    "impact_table",
    "paired_impacts",
    "plot_impacts",
    "wilcoxon_p",
    "write_impacts",
]

#: Metric column -> (label, unit) of the table and figure.
METRICS: dict[str, tuple[str, str]] = {
    "first_tile_impact_peak_force_n": ("impact peak force", "N"),
    "first_tile_impact_velocity_jump_mps": ("velocity jump", "m/s"),
    "first_tile_impact_impulse_ns": ("impact impulse", "N s"),
    "first_tile_contact_time_error_s": ("contact time error", "s"),
}
#: The metrics of the paper's claim "HS lowers the impact peak and the velocity jump".
CLAIM_METRICS: tuple[str, ...] = (
    "first_tile_impact_peak_force_n",
    "first_tile_impact_velocity_jump_mps",
)
#: m, edges of the obstacle-height bins (0.5-1, 1-1.5, 1.5-2 cm); the last bin is closed.
DEFAULT_BINS_M: tuple[float, ...] = (0.005, 0.01, 0.015, 0.02)
DEFAULT_TITLE = "Fig. 5 as a statistic: heel strike vs flat foot at an obstacle landing"
ALL = "all"
_FILES = ("impacts.md", "impacts.csv", "impacts.png")


def _height(df: pd.DataFrame) -> pd.Series:
    """m, each rollout's obstacle height: ``obstacle_height_m``, else ``max_height_m`` (the
    same value on an obstacle preset, whose single tile is its highest)."""
    for col in ("obstacle_height_m", "max_height_m"):
        if col in df.columns and pd.to_numeric(df[col], errors="coerce").notna().any():
            return pd.to_numeric(df[col], errors="coerce")
    raise stats.ResultsTableError(
        "impacts need the obstacle height of each rollout; give the results an "
        "'obstacle_height_m' or 'max_height_m' column (the sweep runner writes both)."
    )


def paired_impacts(df: pd.DataFrame, a: str = "HS", b: str = "FF") -> pd.DataFrame:
    """One row per terrain walked by both variants ``a`` and ``b``: ``terrain`` (the key),
    ``height_m``, ``offset_m`` (NaN without ``obstacle_offset_m``) and ``{metric}_{a}``,
    ``{metric}_{b}`` for each of :data:`METRICS` the results hold.

    Pairs by ``terrain_id`` where the results have it, else by (``experiment``,
    ``trial``). `stats.ResultsTableError` for missing columns, a variant missing, or a
    variant walked twice on one terrain (e.g. HS at several heel angles).
    """
    key = ["terrain_id"] if "terrain_id" in df.columns else ["experiment", "trial"]
    metrics = [m for m in METRICS if m in df.columns]
    stats.require_columns(df, ["variant", *key, *CLAIM_METRICS], "impacts")
    d = df.assign(height_m=_height(df))
    d["offset_m"] = d["obstacle_offset_m"] if "obstacle_offset_m" in d.columns else np.nan
    sides = {}
    for v in (a, b):
        s = d[d["variant"].astype(str) == v]
        if s.empty:
            raise stats.ResultsTableError(
                f"impacts compare {a} with {b}, but the results hold no {v!r} rollout; "
                f"run both variants on the same terrains."
            )
        if s.duplicated(key).any():
            raise stats.ResultsTableError(
                f"the results hold several {v!r} rollouts on one terrain (several heel "
                f"angles or gain sets?); keep one {v!r} rollout per terrain."
            )
        cols = {m: f"{m}_{v}" for m in metrics}
        sides[v] = s.set_index(key)[["height_m", "offset_m", *metrics]].rename(columns=cols)
    left = sides[a]
    right = sides[b].drop(columns=["height_m", "offset_m"])
    out = left.join(right, how="inner").reset_index()
    out.insert(0, "terrain", out[key].astype(str).agg(":".join, axis=1))
    return out.drop(columns=key)


def _bins(height: np.ndarray, edges: Sequence[float]) -> list[tuple[str, np.ndarray]]:
    """(label, mask) per height bin, then ``all``; heights outside the edges count in
    ``all`` only."""
    e = np.asarray(edges, float)
    out = []
    for i, (lo, hi) in enumerate(zip(e[:-1], e[1:], strict=True)):
        last = i == len(e) - 2
        mask = (height >= lo) & ((height <= hi) if last else (height < hi))
        out.append((f"{100 * lo:g}-{100 * hi:g} cm", mask))
    out.append((ALL, np.isfinite(height)))
    return out


def wilcoxon_p(diff: np.ndarray) -> float:
    """Two-sided Wilcoxon signed-rank p-value of paired differences (zeros dropped): NaN
    without any, 1.0 when every difference is 0 (exact for small samples, scipy)."""
    diff = np.asarray(diff, float)
    diff = diff[np.isfinite(diff)]
    if diff.size == 0:
        return math.nan
    if np.all(diff == 0):
        return 1.0
    return float(sps.wilcoxon(diff, alternative="two-sided").pvalue)


def _boot_medians(x: np.ndarray, n_boot: int, rng, alpha: float) -> np.ndarray:
    """(3, k) rows median, lo, hi of each column of ``x`` (n, k): percentile bootstrap of
    the median over rows, the same resampled rows for every column."""
    med = np.median(x, axis=0)
    idx = rng.integers(0, x.shape[0], size=(n_boot, x.shape[0]))
    reps = np.median(x[idx], axis=1)  # (n_boot, k)
    lo, hi = np.quantile(reps, [alpha / 2, 1 - alpha / 2], axis=0)
    return np.stack([med, lo, hi])


def impact_table(
    df: pd.DataFrame,
    *,
    a: str = "HS",
    b: str = "FF",
    bins: Sequence[float] = DEFAULT_BINS_M,
    n_boot: int = 2000,
    seed: int = 0,
    alpha: float = 0.05,
) -> pd.DataFrame:
    """The statistic, one row per (height bin, metric): ``bin``, ``metric``, ``n_pairs``
    (terrains where both made contact), ``height_lo_m``/``height_hi_m`` (the bin's
    observed range), ``median_{a}``, ``median_{b}``, ``median_diff`` (median of ``a - b``),
    each with ``_lo``/``_hi`` (``1 - alpha`` percentile bootstrap over terrains,
    ``n_boot`` replicates, seeded by ``seed``), ``frac_a_lower`` and ``p_wilcoxon``.

    ``df``: results rows of both variants on the same terrains (see
    :func:`paired_impacts`); ``bins``: m, increasing height edges.
    """
    e = np.asarray(bins, float)
    if e.ndim != 1 or e.size < 2 or not np.all(np.diff(e) > 0):
        raise stats.ResultsTableError(
            f"bins must be at least two increasing heights in m, got {list(bins)!r}."
        )
    if not (int(n_boot) >= 1 and 0.0 < alpha < 1.0):
        raise stats.ResultsTableError(
            f"n_boot must be >= 1 and alpha within (0, 1), got {n_boot!r} and {alpha!r}."
        )
    p = paired_impacts(df, a, b)
    h = p["height_m"].to_numpy(float)
    rows = []
    for label, mask in _bins(h, e):
        for m in METRICS:
            if f"{m}_{a}" not in p.columns:
                continue
            va, vb = (p[f"{m}_{v}"].to_numpy(float)[mask] for v in (a, b))
            ok = np.isfinite(va) & np.isfinite(vb)
            va, vb = va[ok], vb[ok]
            row = {"bin": label, "metric": m, "n_pairs": int(ok.sum())}
            hb = h[mask][ok]
            row["height_lo_m"] = float(hb.min()) if hb.size else math.nan
            row["height_hi_m"] = float(hb.max()) if hb.size else math.nan
            # a fresh generator per cell: a cell's interval does not depend on the others
            rng = np.random.default_rng([int(seed), len(rows)])
            cols = (f"median_{a}", f"median_{b}", "median_diff")
            if va.size:
                est = _boot_medians(np.stack([va, vb, va - vb], axis=1), int(n_boot), rng, alpha)
            else:
                est = np.full((3, 3), math.nan)
            for j, c in enumerate(cols):
                row[c], row[f"{c}_lo"], row[f"{c}_hi"] = (float(x) for x in est[:, j])
            row["frac_a_lower"] = float(np.mean(va < vb)) if va.size else math.nan
            row["p_wilcoxon"] = wilcoxon_p(va - vb)
            rows.append(row)
    return pd.DataFrame(rows)


def claim_verdicts(table: pd.DataFrame, alpha: float = 0.05) -> pd.DataFrame:
    """Per bin, whether the paper's claim "HS lowers the impact peak and the velocity jump"
    holds: per claim metric ``lower`` (the interval of the median difference lies below 0
    and p < alpha), ``higher`` (above 0 and p < alpha) or ``inconclusive``; ``claim`` is
    ``holds`` when both are lower, ``contradicted`` when either is higher, else
    ``inconclusive``."""
    out = []
    for label, g in table.groupby("bin", sort=False):
        row: dict[str, object] = {"bin": label}
        verdicts = []
        for m in CLAIM_METRICS:
            r = g[g["metric"] == m]
            v = "inconclusive"
            if not r.empty:
                r = r.iloc[0]
                sig = r["p_wilcoxon"] < alpha
                if sig and r["median_diff_hi"] < 0:
                    v = "lower"
                elif sig and r["median_diff_lo"] > 0:
                    v = "higher"
            row[m] = v
            verdicts.append(v)
        row["claim"] = (
            "holds"
            if all(v == "lower" for v in verdicts)
            else "contradicted"
            if "higher" in verdicts
            else "inconclusive"
        )
        out.append(row)
    return pd.DataFrame(out)


def plot_impacts(
    df: pd.DataFrame,
    path: str | Path,
    *,
    a: str = "HS",
    b: str = "FF",
    bins: Sequence[float] = DEFAULT_BINS_M,
    title: str = "",
) -> Path:
    """Per height bin (columns) and claim metric (rows): box plots of ``b`` and ``a`` with
    each terrain's pair joined by a line (green where ``a`` is lower, red where higher).
    Written atomically as PNG; returns ``path``."""
    path = Path(path)
    p = paired_impacts(df, a, b)
    groups = _bins(p["height_m"].to_numpy(float), bins)
    fig, axes = plt.subplots(
        len(CLAIM_METRICS), len(groups), figsize=(3.0 * len(groups) + 1.0, 6.4), squeeze=False
    )
    for i, m in enumerate(CLAIM_METRICS):
        label, unit = METRICS[m]
        for j, (name, mask) in enumerate(groups):
            ax = axes[i, j]
            vb, va = (p[f"{m}_{v}"].to_numpy(float)[mask] for v in (b, a))
            ok = np.isfinite(va) & np.isfinite(vb)
            vb, va = vb[ok], va[ok]
            if va.size:
                ax.boxplot([vb, va], widths=0.45, showfliers=False)
                fade = 0.6 if va.size <= 30 else 0.25  # hundreds of pairs stay readable
                for y0, y1 in zip(vb, va, strict=True):
                    col = "tab:green" if y1 < y0 else "tab:red" if y1 > y0 else "0.5"
                    ax.plot([1.25, 1.75], [y0, y1], "-o", color=col, alpha=fade, lw=0.8, ms=3)
            else:
                ax.text(0.5, 0.5, "no pairs", ha="center", va="center", transform=ax.transAxes)
                ax.set_yticks([])
            ax.set_xticks([1, 2], [b, a])
            ax.set_xlim(0.5, 2.5)
            ax.grid(alpha=0.3, axis="y")
            if i == 0:
                ax.set_title(f"{name} (n = {va.size})", fontsize=9)
            if j == 0:
                ax.set_ylabel(f"{label} [{unit}]")
    fig.suptitle(
        title
        or f"{a} vs {b} at the obstacle landing, paired by terrain "
        "(green: HS lower, red: HS higher)",
        fontsize=10,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    files.atomic_write(path, lambda f: fig.savefig(f, dpi=120, format="png"))
    plt.close(fig)
    return path


def _fmt(x: float, unit: str) -> str:
    if not math.isfinite(x):
        return "n/a"
    if unit == "s":
        return f"{1000 * x:.1f}"  # the table gives contact times in ms
    return f"{x:.0f}" if abs(x) >= 100 else f"{x:#.3g}"


def _fmt_p(p: float) -> str:
    if not math.isfinite(p):
        return "n/a"
    return f"{p:.3g}" if p >= 1e-3 else f"{p:.1e}"


def _table_md(t: pd.DataFrame, a: str, b: str) -> str:
    rows = []
    for r in t.itertuples(index=False):
        r = r._asdict()
        unit = METRICS[r["metric"]][1]

        def cell(c, r=r, unit=unit):
            v, lo, hi = r[c], r[f"{c}_lo"], r[f"{c}_hi"]
            return f"{_fmt(v, unit)} [{_fmt(lo, unit)}, {_fmt(hi, unit)}]"

        label, _ = METRICS[r["metric"]]
        rows.append(
            {
                "height bin": r["bin"],
                "metric": f"{label} [{'ms' if unit == 's' else unit}]",
                "pairs": r["n_pairs"],
                f"median {b}": cell(f"median_{b}"),
                f"median {a}": cell(f"median_{a}"),
                f"median {a} - {b}": cell("median_diff"),
                f"{a} lower": "n/a" if r["n_pairs"] == 0 else f"{100 * r['frac_a_lower']:.0f} %",
                "p (Wilcoxon)": _fmt_p(r["p_wilcoxon"]),
            }
        )
    return markdown_table(pd.DataFrame(rows))


def write_impacts(
    out_dir: str | Path,
    df: pd.DataFrame,
    meta: Mapping[str, object] | None = None,
    *,
    a: str = "HS",
    b: str = "FF",
    bins: Sequence[float] = DEFAULT_BINS_M,
    n_boot: int = 2000,
    boot_seed: int = 0,
    alpha: float = 0.05,
) -> list[Path]:
    """Write ``impacts.md`` (how to read it, the table, the claim per bin), ``impacts.csv``
    (:func:`impact_table`) and ``impacts.png`` (:func:`plot_impacts`) into ``out_dir``,
    each atomically; returns their paths.

    ``meta``: run facts listed under the title (``title`` replaces the title).
    """
    meta = dict(meta or {})
    title = str(meta.pop("title", DEFAULT_TITLE))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md_path, csv_path, png_path = (out / f for f in _FILES)
    t = impact_table(df, a=a, b=b, bins=bins, n_boot=n_boot, seed=boot_seed, alpha=alpha)
    verdicts = claim_verdicts(t, alpha)
    conf = f"{100 * (1 - alpha):g} %"
    n_all = int(t.loc[t["bin"] == ALL, "n_pairs"].max()) if not t.empty else 0
    parts = [f"# {title}", ""]
    parts += [f"- {k}: {v}" for k, v in meta.items()] + [f"- terrains with both: {n_all}", ""]
    parts += [
        "## How to read it",
        "",
        f"Each terrain puts one flat obstacle of random height and position under one "
        f"landing; {b} and {a} walk the same terrains. The metrics are those of that landing "
        "(the rollout's `first_tile_*` columns): the largest sensor normal force of the "
        "impact window (impact peak), the sole's vertical velocity change over it "
        "(velocity jump), the force's integral (impulse) and first contact minus planned "
        f"touchdown (negative: early). Per height bin: the medians of {b}, of {a} and of "
        f"the paired difference {a} - {b} (negative: {a} lower), each with a {conf} "
        f"percentile bootstrap interval over terrains ({n_boot} replicates, bootstrap seed "
        f"{boot_seed}); `{a} lower`: the fraction of terrains where {a} is below {b}; p: "
        "two-sided Wilcoxon signed-rank test of the paired differences (exact for small "
        "samples: with n pairs it cannot go below 2 / 2^n, 0.25 for 3). A terrain counts "
        "for a metric where both rollouts made contact at the landing.",
        "",
        "## Paired statistic",
        "",
        _table_md(t, a, b) if not t.empty else "_No terrain walked by both variants._",
        "",
        f'## The paper\'s claim: "{a} lowers the impact peak and the velocity jump"',
        "",
        f"Per metric: `lower` where the interval of the median difference lies below 0 and "
        f"p < {alpha:g}, `higher` where it lies above 0 and p < {alpha:g}, else "
        f"`inconclusive`; the claim holds where both are `lower`.",
        "",
    ]
    if not verdicts.empty:
        show = verdicts.rename(
            columns={"bin": "height bin", **{m: METRICS[m][0] for m in CLAIM_METRICS}}
        )
        parts += [markdown_table(show), ""]
    parts += [f"![{a} vs {b} per height bin]({png_path.name})", ""]
    files.write_text(csv_path, t.to_csv(index=False))
    plot_impacts(df, png_path, a=a, b=b, bins=bins)
    files.write_text(md_path, "\n".join(parts))
    return [md_path, csv_path, png_path]
