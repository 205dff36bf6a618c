"""Table II style report of a landing sweep: CSV, Markdown and a success-vs-severity figure.

Reads a saved results table (see :mod:`mjx_landing.analysis.stats` for the column contract) and
never imports JAX or MuJoCo, so ``mjx-landing report DIR`` can rebuild a report on any
machine without re-simulating.

Files written by :func:`write_table2` into ``out_dir``:

- ``table2.csv``: the long cell table (experiment, variant, gains, label, k, n, p, lo, hi,
  cell, failures, median metrics), one row per experiment x variant x gain set;
- ``table2.md``: title, run metadata, how to read, the wide Table II, the paired exact
  McNemar comparisons, a verdict on each of the paper's claims
  (:mod:`mjx_landing.analysis.claims`), the paper's Table II for reference, failure modes
  and metric medians;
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
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from mjx_landing.analysis import claims as claims_lib  # noqa: E402
from mjx_landing.analysis import html, severity, stats  # noqa: E402
from mjx_landing.config import files  # noqa: E402
from mjx_landing.config import gains as gains_lib  # noqa: E402
from mjx_landing.config.perturbations import NOMINAL as NOMINAL_PERTURBATION  # noqa: E402
from mjx_landing.config.variants import TABLE2_VARIANTS  # noqa: E402

__all__ = [
    "DEFAULT_TITLE",
    "PAPER_N_TERRAINS",
    "PAPER_TABLE2_PERCENT",
    "PAPER_TERRAIN",
    "ReportPaths",
    "load_results",
    "markdown_table",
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

_TILT_PNG = "tilt_vs_severity.png"
_FILES = {
    "csv": "table2.csv",
    "md": "table2.md",
    "png": "success_vs_severity.png",
    "html": "report.html",
}

# (column, header, scale) of the metric table in the Markdown report.
_METRIC_DISPLAY: tuple[tuple[str, str, float, str], ...] = (
    ("impact_peak_force_n", "impact peak [N]", 1.0, ".0f"),
    ("window_peak_force_n", "window peak [N]", 1.0, ".0f"),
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


def _paper_md(method: str = "wilson", alpha: float = 0.05) -> str:
    exps = list(PAPER_TABLE2_PERCENT)
    rows = []
    for v in TABLE2_VARIANTS:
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
        f"{PAPER_N_TERRAINS} terrains the {100 * (1 - alpha):g} % {severity.ci_name(method)} "
        f"interval is {_ci_text(5, method, alpha)} and {_ci_text(10, method, alpha)}.",
    ]
    return "\n".join(lines)


def _claims_md(claims: pd.DataFrame, alpha: float) -> list[str]:
    """The section on the paper's claims: the rules in brief and the verdicts."""
    if claims.empty:
        return []
    return [
        "## The paper's claims",
        "",
        "Each claim the paper makes of its Table II, judged on these results by the rules of "
        "`mjx_landing.analysis.claims`. Comparisons pair variants by terrain (exact McNemar, "
        f"Holm-adjusted within a claim, significant at p < {alpha:g}). `reproduced`: the claim "
        "holds (a claim that one variant beats another only when significant; a claim of "
        f"near 0 only when the whole interval lies at or below {claims_lib.NEAR_ZERO:.0%}); "
        "`contradicted`: the opposite holds significantly; `inconclusive`: neither, which is "
        "what few terrains give.",
        "",
        markdown_table(claims),
        "",
    ]


def _ci_text(k: int, method: str, alpha: float) -> str:
    lo, hi = stats.proportion_ci(k, PAPER_N_TERRAINS, alpha, method)
    return f"[{lo:.2f}, {hi:.2f}] at {k}/{PAPER_N_TERRAINS}"


def _gains_md(df: pd.DataFrame) -> str:
    """The HAC gain sets of the results, with their values (z, roll, pitch)."""
    names = [g for g in stats.sort_groups(df[["gains"]].drop_duplicates(), ["gains"])["gains"]
             if g != stats.NO_GAINS]  # fmt: skip
    rows = []
    for name in names:
        d = df[df["gains"] == name]
        if set(gains_lib.GAIN_COLUMNS) <= set(d.columns):
            g = gains_lib.GainSet.from_row(name, d.iloc[0])
        elif name in gains_lib.GAIN_SETS:
            g = gains_lib.GainSet.preset(name)
        else:
            continue
        rows.append({"gain set": name, **{f"{n} (z, roll, pitch)": ", ".join(
            f"{x:g}" for x in getattr(g, n)) for n in "mbk"}})  # fmt: skip
    if not rows:
        return ""
    return (
        "HAC gains of eq. (13), diagonals of M_d [kg, kg m^2], B_d [N s/m, N m s/rad] and "
        "K_d [N/m, N m/rad]:\n\n" + markdown_table(pd.DataFrame(rows))
    )


_SETTING_LABELS = (
    ("engine_version", "engine version"),
    ("controller", "controller settings (differing from the defaults)"),
    ("physics", "physics settings (differing from the defaults)"),
    ("packages", "package versions"),
)


def _settings_md(df: pd.DataFrame, settings: Mapping[str, object] | None) -> str:
    """What this run was: success criteria, gains, engine, controller, physics, versions."""
    s = dict(settings or {})
    parts = []
    crit = s.pop("success_criteria", None)
    if isinstance(crit, Mapping) and crit:
        parts += [
            "A rollout succeeds when it walks every planned step and none of these happens "
            "(the first one that happens is its failure mode):",
            "",
            *(f"- `{k}`: {_md_escape(v)}" for k, v in crit.items()),
            "",
        ]
    g = _gains_md(df)
    if g:
        parts += [g, ""]
    for key, label in _SETTING_LABELS:
        v = s.pop(key, None)
        if v is None:
            continue
        if isinstance(v, Mapping):
            v = ", ".join(f"{k} {x}" for k, x in v.items()) or "none"
        parts.append(f"- {label}: {_md_escape(v)}")
    parts += [f"- {_md_escape(k)}: {_md_escape(v)}" for k, v in s.items()]
    return "\n".join(parts).strip()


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


# --------------------------------------------------------------------------- report


def _tilt_md(df: pd.DataFrame, out: Path, limit_deg, title: str) -> list[str]:
    """The trunk-tilt figure and its section, where the results have the trunk tilt."""
    tilt = severity.plot_tilt_vs_severity(df, out / _TILT_PNG, limit_deg=limit_deg, title=title)
    if tilt is None:
        return []
    return [
        "## Trunk tilt vs terrain severity",
        "",
        "The largest trunk tilt of each rollout; crosses failed. Rollouts above the "
        "dashed line failed by `tilt`.",
        "",
        f"![largest trunk tilt vs severity]({tilt.name})",
        "",
    ]


def write_table2(
    df: pd.DataFrame,
    out_dir: str | Path,
    *,
    method: str = "wilson",
    alpha: float = 0.05,
    title: str = DEFAULT_TITLE,
    meta: Mapping[str, object] | None = None,
    bins: int | Sequence[float] = 5,
    settings: Mapping[str, object] | None = None,
    margin: str | Path | None = None,
) -> ReportPaths:
    """Write ``table2.csv``, ``table2.md``, ``success_vs_severity.png`` and ``report.html``
    into ``out_dir``.

    ``df``: results table (columns: see :mod:`mjx_landing.analysis.stats`; needs at least
    ``experiment``, ``variant``, ``gains``, ``success`` and ``terrain_id``; metric and
    ``severity`` columns are used when present). ``method``/``alpha``: CI of the cells.
    ``meta``: run metadata (seed, model, commit, ...) listed under the title. ``bins``:
    severity bins of the figure (see :func:`mjx_landing.analysis.stats.severity_curve`).
    ``settings``: what the run was, for its "Settings" section: ``success_criteria``
    (failure mode -> its definition), ``engine_version``, ``controller``, ``physics``,
    ``packages`` (name -> version) and any other key: value. The gain sets and their
    values come from the results themselves. A ``max_trunk_tilt_deg`` column adds
    ``tilt_vs_severity.png`` (the criterion line from ``success_criteria_tilt_deg`` in
    ``settings``, if given). ``margin``: a margin run's folder (``margin.csv`` of
    `analysis.margin`): its s50 per variant stands beside the cells. The results of a
    perturbed sweep (a ``perturbation`` column) give the cells from the nominal rows
    (`analysis.sensitivity` reports the rest). Returns the paths.
    """
    stats.require_columns(
        df, ["experiment", "variant", "gains", "success", "terrain_id"], "write_table2"
    )
    if "perturbation" in df.columns:  # a perturbed sweep: the cells are the nominal's
        df = df[df["perturbation"] == NOMINAL_PERTURBATION]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = ReportPaths(*(out / _FILES[k] for k in ("csv", "md", "png", "html")))

    settings = dict(settings or {})
    tilt_limit_deg = settings.pop("success_criteria_tilt_deg", None)
    cells = stats.cell_table(df, method=method, alpha=alpha)
    cells.insert(
        3,
        "label",
        [stats.row_label(v, g) for v, g in zip(cells["variant"], cells["gains"], strict=True)],
    )
    files.write_text(paths.csv, cells.to_csv(index=False))

    wide = stats.table2(df, method=method, alpha=alpha)
    margin_note = []
    if margin is not None:
        wide, margin_note = _with_s50(wide, Path(margin))
    comp = stats.comparisons(df)
    conf = f"{100 * (1 - alpha):g} %"
    ci_name = severity.ci_name(method, long=True)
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
        *margin_note,
        "## Paired comparisons (exact McNemar, paired by terrain_id)",
        "",
        "`only a succeeds` / `only b succeeds` count the discordant terrains; p is two-sided; "
        "`p (Holm)` adjusts for the comparisons within each experiment.",
        "",
        _comparison_md(comp),
        "",
        *_claims_md(claims_lib.table2_claims(df, method=method, alpha=alpha), alpha),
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
    parts += _tilt_md(df, out, tilt_limit_deg, title)
    settings_md = _settings_md(df, settings)
    if settings_md:
        parts += ["## Settings of this run", "", settings_md, ""]
    severity.plot_success_vs_severity(
        df, paths.png, bins=bins, method=method, alpha=alpha, title=title
    )
    files.write_text(paths.md, "\n".join(parts))
    html.write_html(paths.md, paths.html)
    return paths


def _with_s50(wide: pd.DataFrame, folder: Path) -> tuple[pd.DataFrame, list[str]]:
    """Table II with a column of each row's s50 from a margin run (``margin.csv``)."""
    path = folder / "margin.csv" if folder.is_dir() else folder
    try:
        m = pd.read_csv(path)
    except (OSError, ValueError) as e:
        raise FileNotFoundError(
            f"cannot read the margin table {path} ({e}); give the folder of a finished "
            "`mjx-landing margin` run."
        ) from None
    by = {str(v): r for v, r in zip(m["variant"], m.itertuples(index=False), strict=True)}
    cells = []
    for label in wide.index:
        base, _, rest = str(label).partition(" (")
        r = by.get(f"{base}[{rest.rstrip(')')}]") if rest else None
        r = r or by.get(base)
        if r is None:
            cells.append("—")
            continue
        bound = {"above": ">= ", "below": "<= "}.get(str(getattr(r, "censored", "")), "")
        cells.append(f"{bound}{r.s50:.2f} [{r.lo:.2f}, {r.hi:.2f}]")
    wide = wide.copy()
    wide["s50 (margin)"] = cells
    note = [
        f"s50 (margin): the terrain severity at which the variant succeeds half the time, "
        f"with its 95 % bootstrap interval over terrains, from `{path}` (1 = the preset's "
        "ranges; its own terrains and seed).",
        "",
    ]
    return wide, note


def rebuild_report(
    out_dir: str | Path,
    *,
    method: str = "wilson",
    alpha: float = 0.05,
    title: str | None = None,
    bins: int | Sequence[float] = 5,
    results: pd.DataFrame | None = None,
) -> ReportPaths:
    """Re-read the results saved in ``out_dir`` and rewrite its report files.

    ``out_dir``: a sweep directory (or its parquet file; the report goes next to it).
    Results: see :func:`load_results`. Title, metadata and settings: the ``report`` record
    that the run kept in ``run.json``, so a finished folder is rebuilt to the same files;
    else ``meta.json`` beside the results if present (a JSON object; its ``title`` key, if
    any, is the default title). ``results``: the table to report instead of reading it
    (e.g. the shards as checked one by one).
    """
    out = Path(out_dir)
    df = load_results(out) if results is None else results
    target = out if out.is_dir() else out.parent
    meta = settings = None
    stored_title = None
    run_path = target / "run.json"
    run = json.loads(run_path.read_text(encoding="utf-8")) if run_path.is_file() else {}
    rep = run.get("report") if isinstance(run, dict) else None
    margin = None
    if isinstance(rep, dict):
        stored_title, meta, settings = rep.get("title"), rep.get("meta"), rep.get("settings")
        margin = rep.get("margin")
    elif (target / "meta.json").is_file():
        loaded = json.loads((target / "meta.json").read_text(encoding="utf-8"))
        meta = loaded if isinstance(loaded, dict) else {"meta": loaded}
        stored_title = meta.pop("title", None)
    if title is None:
        title = str(stored_title) if stored_title else DEFAULT_TITLE
    return write_table2(
        df, target, method=method, alpha=alpha, title=title, meta=meta, bins=bins,
        settings=settings, margin=margin,
    )  # fmt: skip
