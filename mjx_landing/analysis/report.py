"""Table II style report of a landing sweep: CSV, Markdown and a success-vs-severity figure.

Reads a saved results table (see :mod:`mjx_landing.analysis.stats` for the column contract) and
never imports JAX or MuJoCo, so ``mjx-landing report DIR`` can rebuild a report on any
machine without re-simulating.

Files written by :func:`write_table2` into ``out_dir``:

- ``table2.csv``: the long cell table (experiment, variant, gains, label, k, n, p, lo, hi,
  cell, failures, median metrics), one row per experiment x variant x gain set;
- ``table2.md``: title, run metadata, how to read, the wide Table II, the paired exact
  McNemar comparisons, the paper's Table II for reference, failure modes and metric medians;
- ``success_vs_severity.png``: success ratio (CI error bars) per severity bin, one line per
  variant, one panel per experiment;
- ``report.html``: ``table2.md`` as one self-contained page (figures embedded, videos of
  the folder linked; see :mod:`mjx_landing.analysis.html`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from mjx_landing.analysis import html, stats  # noqa: E402
from mjx_landing.config import files  # noqa: E402

__all__ = [
    "DEFAULT_TITLE",
    "PAPER_N_TERRAINS",
    "PAPER_TABLE2_PERCENT",
    "PAPER_TERRAIN",
    "ReportPaths",
    "load_results",
    "markdown_table",
    "plot_success_vs_severity",
    "rebuild_report",
    "write_table2",
]

DEFAULT_TITLE = "Landing robustness on uneven terrain: Table II"

#: Table II of Jo, Park, Oh: success ratio [%] over 10 random terrains per experiment.
PAPER_TABLE2_PERCENT: dict[str, dict[str, int]] = {
    "exp1": {"FF": 10, "HS": 50, "FF+HAC": 100, "HS+HAC": 100},
    "exp2": {"FF": 0, "HS": 0, "FF+HAC": 80, "HS+HAC": 100},
}
#: Number of terrains per experiment in the paper.
PAPER_N_TERRAINS = 10
#: Terrain variation of the paper's experiments (section V-B).
PAPER_TERRAIN: dict[str, str] = {
    "exp1": "small variation: tile height 0-1.2 cm, tilt 0-2 deg about x and y",
    "exp2": "critical variation: tile height 0-3 cm, tilt 0-5 deg about x and y",
}

_FILES = {
    "csv": "table2.csv",
    "md": "table2.md",
    "png": "success_vs_severity.png",
    "html": "report.html",
}

# (column, header, scale) of the metric table in the Markdown report.
_METRIC_DISPLAY: tuple[tuple[str, str, float, str], ...] = (
    ("peak_impact_force_n", "peak force [N]", 1.0, ".0f"),
    ("foot_placement_error_max_m", "foot place. err max [mm]", 1e3, ".1f"),
    ("foot_z_error_m", "foot z err [mm]", 1e3, ".1f"),
    ("foot_z_vel_error_mps", "foot z vel err [mm/s]", 1e3, ".0f"),
    ("com_error_rms_m", "CoM err RMS [mm]", 1e3, ".1f"),
    ("zmp_error_rms_m", "ZMP err RMS [mm]", 1e3, ".1f"),
    ("slip_max_m", "slip max [mm]", 1e3, ".1f"),
)


class ReportPaths(NamedTuple):
    """Paths of the report files written by :func:`write_table2`."""

    csv: Path
    md: Path
    png: Path
    html: Path


# --------------------------------------------------------------------------- loading


def load_results(path: str | Path) -> pd.DataFrame:
    """Read a sweep's results table.

    ``path``: a parquet file, or a directory holding ``results.parquet`` (preferred) or
    parquet shards ``shards/*.parquet`` (or ``*.parquet`` directly in it), concatenated
    in file-name order. Raises ``FileNotFoundError`` naming the places looked at.
    """
    p = Path(path)
    if p.is_file():
        return pd.read_parquet(p)
    if not p.is_dir():
        raise FileNotFoundError(f"no results at {p}: not a parquet file or a directory")
    if (p / "results.parquet").is_file():
        return pd.read_parquet(p / "results.parquet")
    for shard_dir in (p / "shards", p):
        shards = sorted(shard_dir.glob("*.parquet"))
        if shards:
            return pd.concat([pd.read_parquet(s) for s in shards], ignore_index=True)
    raise FileNotFoundError(
        f"no results in {p}: looked for {p / 'results.parquet'}, {p / 'shards'}/*.parquet "
        f"and {p}/*.parquet"
    )


# --------------------------------------------------------------------------- markdown


def _md_escape(x: object) -> str:
    return str(x).replace("|", "\\|").replace("\n", " ")


def markdown_table(df: pd.DataFrame, index: bool = False) -> str:
    """GitHub-flavoured Markdown table of ``df`` (values as ``str``; no tabulate needed)."""
    if index:
        df = df.reset_index()
    header = [_md_escape(c) for c in df.columns]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for row in df.itertuples(index=False):
        lines.append("| " + " | ".join(_md_escape(v) for v in row) + " |")
    return "\n".join(lines)


def _fmt_p(p: float) -> str:
    if p is None or (isinstance(p, float) and math.isnan(p)):
        return "n/a"
    return f"{p:.3g}" if p >= 1e-3 else f"{p:.1e}"


def _comparison_md(comp: pd.DataFrame) -> str:
    if comp.empty:
        return "_No pairs to compare (each comparison needs both variants on common terrains)._"
    show = pd.DataFrame(
        {
            "experiment": comp["experiment"],
            "a": comp["a"],
            "b": comp["b"],
            "pairs": comp["n_pairs"],
            "only a succeeds": comp["a_only"],
            "only b succeeds": comp["b_only"],
            "both": comp["both"],
            "neither": comp["neither"],
            "p (exact)": comp["p_value"].map(_fmt_p),
            "p (Holm)": comp["p_holm"].map(_fmt_p),
        }
    )
    return markdown_table(show)


def _ci_name(method: str, long: bool = False) -> str:
    cp = ("Clopper-Pearson", "Clopper-Pearson exact")
    names = {"wilson": ("Wilson", "Wilson score"), "clopper-pearson": cp, "beta": cp}
    return names.get(method, (method, method))[int(long)]


def _paper_md(method: str = "wilson", alpha: float = 0.05) -> str:
    exps = list(PAPER_TABLE2_PERCENT)
    rows = []
    for v in stats.VARIANT_ORDER:
        row = {"variant": v}
        for e in exps:
            pct = PAPER_TABLE2_PERCENT[e][v]
            k = round(pct * PAPER_N_TERRAINS / 100)
            row[e] = f"{k}/{PAPER_N_TERRAINS} ({pct} %)"
        rows.append(row)
    lines = [
        markdown_table(pd.DataFrame(rows)),
        "",
        *(f"- {e}: {PAPER_TERRAIN[e]}." for e in exps),
        "- The paper gives percentages only, without intervals or the HAC gain set used "
        "(Table I lists SG, LG and PG). For scale, with "
        f"{PAPER_N_TERRAINS} terrains the {100 * (1 - alpha):g} % {_ci_name(method)} "
        f"interval is {_ci_text(5, method, alpha)} and {_ci_text(10, method, alpha)}.",
    ]
    return "\n".join(lines)


def _ci_text(k: int, method: str, alpha: float) -> str:
    lo, hi = stats.proportion_ci(k, PAPER_N_TERRAINS, alpha, method)
    return f"[{lo:.2f}, {hi:.2f}] at {k}/{PAPER_N_TERRAINS}"


def _metrics_md(cells: pd.DataFrame) -> str:
    show = pd.DataFrame({"experiment": cells["experiment"], "variant": cells["label"]})
    show["n"] = cells["n"]
    for col, header, scale, fmt in _METRIC_DISPLAY:
        vals = cells[f"median_{col}"] * scale
        show[header] = [("n/a" if not np.isfinite(v) else format(v, fmt)) for v in vals]
    return markdown_table(show)


def _failures_md(cells: pd.DataFrame) -> str:
    if "failures" not in cells.columns:
        return "_No `failure_mode` column in the results._"
    show = pd.DataFrame(
        {
            "experiment": cells["experiment"],
            "variant": cells["label"],
            "failed": cells["n"] - cells["k"],
            "failure modes (count)": cells["failures"].replace("", "-"),
        }
    )
    return markdown_table(show)


# --------------------------------------------------------------------------- figure


def plot_success_vs_severity(
    df: pd.DataFrame,
    path: str | Path,
    *,
    bins: int | Sequence[float] = 5,
    method: str = "wilson",
    alpha: float = 0.05,
    column: str = "severity",
    title: str = "",
) -> Path:
    """Success ratio with CI error bars against severity bins; one panel per experiment.

    One line per Table II row (variant + gain set); lines are shifted slightly along x so
    error bars do not hide each other. Empty bins leave a gap in the line. Without a usable
    ``column`` the figure says so instead of failing.
    """
    path = Path(path)
    have = column in df.columns and pd.to_numeric(df[column], errors="coerce").notna().any()
    exps = (
        sorted(df["experiment"].astype(str).unique(), key=stats.natural_key)
        if "experiment" in df.columns
        else []
    )
    n_pan = max(1, len(exps))
    fig, axes = plt.subplots(1, n_pan, figsize=(5.2 * n_pan, 4.2), squeeze=False, sharey=True)
    axes = axes[0]
    if not have or not exps:
        axes[0].text(0.5, 0.5, f"no '{column}' values to plot", ha="center", va="center")
        axes[0].set_axis_off()
    else:
        curve = stats.severity_curve(df, bins=bins, column=column, method=method, alpha=alpha)
        curve["label"] = [
            stats.row_label(v, g) for v, g in zip(curve["variant"], curve["gains"], strict=True)
        ]
        labels = stats.sort_groups(
            curve[["variant", "gains", "label"]].drop_duplicates(), ["variant", "gains"]
        )["label"].tolist()
        colors = {lab: plt.cm.tab10(i % 10) for i, lab in enumerate(labels)}
        for ax, exp in zip(axes, exps, strict=True):
            ce = curve[curve["experiment"] == exp]  # empty bins (NaN) break the lines
            width = float((ce["bin_hi"] - ce["bin_lo"]).median()) if not ce.empty else 1.0
            present = [lab for lab in labels if ((ce["label"] == lab) & (ce["n"] > 0)).any()]
            for j, lab in enumerate(present):
                c = ce[ce["label"] == lab].sort_values("bin")
                dx = (j - (len(present) - 1) / 2) * 0.06 * width
                yerr = np.vstack([c["p"] - c["lo"], c["hi"] - c["p"]])
                ax.errorbar(
                    c["bin_mid"] + dx, c["p"], yerr=yerr, marker="o", ms=4, capsize=3,
                    lw=1.4, color=colors[lab], label=lab,
                )  # fmt: skip
            n_roll = int(ce["n"].sum())
            ax.set_title(f"{exp} ({n_roll} rollouts)")
            ax.set_xlabel(f"terrain {column} (centre of equal-width bin)")
            ax.set_ylim(-0.05, 1.14)
            ax.set_yticks(np.linspace(0, 1, 6))
            ax.grid(alpha=0.3)
            if not ce.empty:
                edges = np.unique(np.r_[ce["bin_lo"].to_numpy(), ce["bin_hi"].to_numpy()])
                for e in edges:
                    ax.axvline(e, color="0.85", lw=0.6, zorder=0)
                # terrains per bin (the largest n over the variants of this experiment)
                per_bin = ce.groupby("bin").agg(mid=("bin_mid", "first"), n=("n", "max"))
                for mid, n in zip(per_bin["mid"], per_bin["n"], strict=True):
                    if n == 0:
                        continue
                    ax.text(mid, 1.07, f"n={n}", ha="center", va="bottom", fontsize=7,
                            color="0.35")  # fmt: skip
        axes[0].set_ylabel(f"success ratio ({100 * (1 - alpha):g} % {_ci_name(method)} CI)")
        handles, labs = [], []
        for ax in axes:
            for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
                if lab not in labs:
                    handles.append(h)
                    labs.append(lab)
        order = [labs.index(lab) for lab in labels if lab in labs]
        fig.legend(
            [handles[i] for i in order],
            [labs[i] for i in order],
            loc="lower center",
            ncol=min(len(order), 6),
            fontsize=8,
            frameon=False,
        )
    fig.suptitle(title or "Success ratio vs terrain severity")
    fig.tight_layout(rect=(0, 0.08 if have and exps else 0, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------- report


def write_table2(
    df: pd.DataFrame,
    out_dir: str | Path,
    *,
    method: str = "wilson",
    alpha: float = 0.05,
    title: str = DEFAULT_TITLE,
    meta: Mapping[str, object] | None = None,
    bins: int | Sequence[float] = 5,
) -> ReportPaths:
    """Write ``table2.csv``, ``table2.md``, ``success_vs_severity.png`` and ``report.html``
    into ``out_dir``.

    ``df``: results table (columns: see :mod:`mjx_landing.analysis.stats`; needs at least
    ``experiment``, ``variant``, ``gains``, ``success`` and ``terrain_id``; metric and
    ``severity`` columns are used when present). ``method``/``alpha``: CI of the cells.
    ``meta``: run metadata (seed, model, commit, ...) listed under the title. ``bins``:
    severity bins of the figure (see :func:`mjx_landing.analysis.stats.severity_curve`).
    Returns their paths.
    """
    stats.require_columns(
        df, ["experiment", "variant", "gains", "success", "terrain_id"], "write_table2"
    )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = ReportPaths(*(out / _FILES[k] for k in ("csv", "md", "png", "html")))

    cells = stats.cell_table(df, method=method, alpha=alpha)
    cells.insert(
        3,
        "label",
        [stats.row_label(v, g) for v, g in zip(cells["variant"], cells["gains"], strict=True)],
    )
    cells.to_csv(paths.csv, index=False)

    wide = stats.table2(df, method=method, alpha=alpha)
    comp = stats.comparisons(df)
    conf = f"{100 * (1 - alpha):g} %"
    ci_name = _ci_name(method, long=True)
    parts = [f"# {title}", ""]
    if meta:
        parts += [f"- {_md_escape(k)}: {_md_escape(v)}" for k, v in meta.items()] + [""]
    parts += [
        f"How to read: each cell is `k/n, p [lo, hi]`: k successful rollouts out of n "
        f"(one per terrain), success ratio p = k/n and its {conf} {ci_name} confidence "
        "interval. Comparisons pair variants on the same ground (`terrain_id`) and test "
        "the discordant terrains with an exact McNemar test.",
        "",
        f"Total: {len(df)} rollouts; {df['terrain_id'].nunique()} distinct terrains.",
        "",
        "## Table II: success ratio",
        "",
        markdown_table(wide, index=True),
        "",
        "## Paired comparisons (exact McNemar, paired by terrain_id)",
        "",
        "`only a succeeds` / `only b succeeds` count the discordant terrains; p is two-sided; "
        "`p (Holm)` adjusts for the comparisons within each experiment.",
        "",
        _comparison_md(comp),
        "",
        "## Paper's Table II (reference)",
        "",
        _paper_md(method, alpha),
        "",
        "## Failure modes",
        "",
        _failures_md(cells),
        "",
        "## Metrics (median over each cell's rollouts)",
        "",
        _metrics_md(cells),
        "",
        "## Success vs terrain severity",
        "",
        f"![success ratio vs severity]({paths.png.name})",
        "",
    ]
    plot_success_vs_severity(df, paths.png, bins=bins, method=method, alpha=alpha, title=title)
    files.write_text(paths.md, "\n".join(parts))
    html.write_html(paths.md, paths.html)
    return paths


def rebuild_report(
    out_dir: str | Path,
    *,
    method: str = "wilson",
    alpha: float = 0.05,
    title: str | None = None,
    bins: int | Sequence[float] = 5,
) -> ReportPaths:
    """Re-read the results saved in ``out_dir`` and rewrite its report files.

    ``out_dir``: a sweep directory (or its parquet file; the report goes next to it).
    Results: see :func:`load_results`. Metadata: ``meta.json`` beside the results if present (a
    JSON object; its ``title`` key, if any, is the default title).
    """
    out = Path(out_dir)
    df = load_results(out)
    target = out if out.is_dir() else out.parent
    meta = None
    meta_path = target / "meta.json"
    if meta_path.is_file():
        loaded = json.loads(meta_path.read_text(encoding="utf-8"))
        meta = loaded if isinstance(loaded, dict) else {"meta": loaded}
    if title is None:
        title = str(meta.pop("title")) if meta and "title" in meta else DEFAULT_TITLE
    return write_table2(df, target, method=method, alpha=alpha, title=title, meta=meta, bins=bins)
