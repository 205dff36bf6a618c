"""``doe.md``: the DOE's report in Markdown, one function per section (the ``s50``
response has its own sections for the points, the surface, the recommendation and the
confirmation)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from mjx_landing.config.files import write_text
from mjx_landing.config.gains import GainSet
from mjx_landing.tuning.doe.config import GAIN_KEYS, RESPONSES, DoeConfig
from mjx_landing.tuning.doe.fit import (
    S50_RULE,
    SCALARIZATION,
    Recommendation,
    S50Surface,
    Surface,
)
from mjx_landing.tuning.doe.responses import (
    S50_N_BOOT,
    ConfirmResult,
    S50Confirm,
    response_label,
)

__all__ = ["DoeReport", "write_report"]

#: Rows of the per-point table in doe.md (all of them are in responses.csv).
_MAX_ROWS = 120


@dataclass
class DoeReport:
    """What ``doe.md`` reports: the config, the design, its analysis and, once run, the
    confirmation."""

    cfg: DoeConfig
    points: pd.DataFrame
    """Per-point responses (:func:`point_responses`)."""
    surface: Surface | S50Surface
    rec: Recommendation
    confirm: ConfirmResult | S50Confirm | None
    design: str
    design_lib: str
    seed: int
    terrains: int
    front: pd.DataFrame
    """:func:`pareto_front` of ``points`` (``points`` itself with the ``s50`` response)."""
    plots: list[tuple[str, str]]
    """``(title, file name)`` of each figure."""
    confirm_planned: int
    """Terrains of the confirmation run (0: not run)."""


def _fmt(v: Any, fmt: str = ".3g") -> str:
    if v is None:
        return "n/a"
    try:
        f = float(v)
    except (TypeError, ValueError):
        return str(v)
    return "n/a" if not math.isfinite(f) else format(f, fmt)


def _md_table(df: pd.DataFrame) -> str:
    from mjx_landing.analysis.report import markdown_table

    return markdown_table(df)


def _header(r: DoeReport) -> list[str]:
    cfg = r.cfg
    heel = f", heel angle {cfg.heel_angle_deg:g} deg" if cfg.variant.startswith("HS") else ""
    return [
        f"# DOE over the HAC admittance gains: {cfg.name}",
        "",
        f"- design: **{r.design}** ({r.design_lib}), {len(r.points)} points, seed "
        f"{r.seed}; each point walks the same {r.terrains} terrain(s) "
        f"(terrain preset `{cfg.terrain}`, variant {cfg.variant}, "
        f"{cfg.steps} steps" + heel + ")",
        f"- config: `{cfg.source}`; results: `doe.parquet` (one row per point and rollout), "
        "`design.csv`, `responses.csv`, sweep folders `design/` and `confirm/`",
        f"- fixed gains: {', '.join(f'{k} = {v:g}' for k, v in cfg.fixed)}",
        *_response_line(cfg),
        "",
    ]


def _response_line(cfg: DoeConfig) -> list[str]:
    if not cfg.is_s50:
        return []
    return [
        f"- response: **s50**, the robustness margin (terrain severity at 50 % success, "
        f"`mjx-landing margin`): every point walks every terrain at {cfg.severity_levels} "
        f"severity levels 0..{cfg.max_severity:g} (1 = the preset's ranges, the same draws "
        "scaled)"
    ]


def _factors(r: DoeReport) -> list[str]:
    rows = [
        {
            "factor": f.name,
            "lo": f"{f.lo:g}",
            "hi": f"{f.hi:g}",
            "centre (x=0)": f"{math.exp(f.center):.4g}",
        }
        for f in r.cfg.factors
    ]
    return [
        "## Factors (coded in log units)",
        "",
        "x = (ln g - (ln lo + ln hi)/2) / ((ln hi - ln lo)/2): x = -1 at lo, +1 at hi, 0 at "
        "the geometric mean.",
        "",
        _md_table(pd.DataFrame(rows)),
        "",
    ]


def _responses(r: DoeReport) -> list[str]:
    P = r.points
    show = pd.DataFrame({"point": P["name"]})
    for f in r.cfg.factors:
        show[f.name] = [f"{v:.4g}" for v in P[f.name]]
    show["success"] = [
        f"{k}/{n} {p:.2f} [{lo:.2f}, {hi:.2f}]"
        for k, n, p, lo, hi in zip(P["k"], P["n"], P["p"], P["lo"], P["hi"], strict=True)
    ]
    for resp in RESPONSES:
        label, scale = response_label(resp)
        show[label] = [_fmt(v * scale, ".3g") for v in P[resp]]
    if "pareto" in r.front.columns:
        show["Pareto"] = np.where(r.front["pareto"].to_numpy(bool), "yes", "")
    lines = [
        "## Responses per design point",
        "",
        "Success: k/n with the 95 % Wilson interval. Errors: mean over the point's "
        "successful rollouts (n/a without one).",
        "",
        _md_table(show.head(_MAX_ROWS)),
    ]
    if len(show) > _MAX_ROWS:
        lines.append(f"\n_First {_MAX_ROWS} of {len(show)} points; all in `responses.csv`._")
    return lines


def _surfaces(r: DoeReport) -> list[str]:
    cfg, surface = r.cfg, r.surface
    mrows = [
        {
            "response": "success",
            "model": surface.success.method,
            "points": surface.success.n_points,
            "R^2": "n/a",
        }
    ]
    for resp, m in surface.errors.items():
        mrows.append(
            {"response": resp, "model": m.method, "points": m.n_points, "R^2": _fmt(m.r2, ".3f")}
        )
    coef = {"factor": list(cfg.factor_names)}
    for resp, m in [("success", surface.success), *surface.errors.items()]:
        if m.flat:
            coef[resp] = ["flat"] * len(cfg.factors)
        else:
            lin = {t[0]: c for t, c in zip(m.terms, m.params[1:], strict=True) if len(t) == 1}
            coef[resp] = [_fmt(lin.get(j), "+.3f") for j in range(len(cfg.factors))]
    lines = [
        "",
        "## Response surfaces",
        "",
        _md_table(pd.DataFrame(mrows)),
        "",
        "Linear coefficients in the coded factors (logit for success, log for the errors): "
        "the sign says which way a gain moves the response within its range.",
        "",
        _md_table(pd.DataFrame(coef)),
    ]
    if surface.notes:
        lines += ["", "Notes:", ""]
        lines += [f"- {n}" for n in surface.notes]
    return lines


def _plots(r: DoeReport) -> list[str]:
    lines = ["", "## Plots", ""]
    for title, fname in r.plots:
        lines += [f"![{title}]({fname})", ""]
    lines += [
        "The trade-off plot places every design point by its foot tracking error against "
        "its balance (CoM/ZMP) error, as the paper's Fig. 6 compares the small, proposed and "
        "large gain sets; points on the red line are not beaten in both at once, so the "
        "line is the trade-off these runs show (if any). The star is the recommendation, "
        "as predicted by the models; the grey line is the models' front over the candidates "
        "within the success tolerance.",
        "",
    ]
    return lines


def _gain_rows(rec) -> list[dict]:
    """The recommended gains beside the proposed ones, raw and coded, a row per gain."""
    prop = GainSet.preset("proposed").flat()
    return [
        {
            "gain": key,
            "recommended": f"{rec.gains[key]:.4g}",
            "coded": _fmt(rec.coded.get(key), "+.2f") if key in rec.coded else "fixed",
            "proposed": f"{prop[key]:.4g}",
            "proposed coded": _fmt(rec.proposed_coded.get(key), "+.2f")
            if key in rec.proposed_coded
            else "",
        }
        for key in GAIN_KEYS
    ]


def _recommendation(r: DoeReport) -> list[str]:
    cfg, rec = r.cfg, r.rec
    grows = _gain_rows(rec)
    prow = []
    for resp in ["success", *r.surface.errors, "objective"]:
        label, scale = response_label(resp) if resp != "objective" else ("objective J", 1.0)
        prow.append(
            {
                "response": label,
                "recommended": _fmt(rec.predicted.get(resp, math.nan) * scale, ".4g"),
                "proposed": _fmt(rec.proposed_predicted.get(resp, math.nan) * scale, ".4g"),
            }
        )
    lines = [
        "## Recommended gains",
        "",
        f"Rule: {SCALARIZATION}",
        "",
        f"Weights: {', '.join(f'{k} {v:g}' for k, v in cfg.weights)}; success tolerance "
        f"{cfg.success_tolerance:g}; {rec.n_candidates} candidates, {rec.n_feasible} within "
        f"the tolerance of the best predicted success ({rec.p_max:.3f}).",
        "",
        _md_table(pd.DataFrame(grows)),
        "",
        "Predicted by the response surfaces:",
        "",
        _md_table(pd.DataFrame(prow)),
    ]
    if rec.notes:
        lines += [""] + [f"- {n}" for n in rec.notes]
    lines += [
        "",
        "`best_gains.toml` holds the recommended gains: `mjx-landing table2 --gains "
        "best_gains.toml` runs Table II with them.",
    ]
    return lines


def _confirmation_head(r: DoeReport) -> tuple[list[str], bool]:
    """The confirmation section's first lines, and whether they are all of it (the run is
    unfinished or skipped)."""
    lines = ["", "## Confirmation run", ""]
    if r.confirm is None and r.confirm_planned:
        return lines + [
            "_Not finished yet (running or interrupted): run the same command again to "
            "finish it; this section is then filled in._"
        ], True
    if r.confirm is None:
        return lines + ["_Not run (`--confirm-terrains 0`)._"], True
    return lines, False


def _confirmation(r: DoeReport) -> list[str]:
    lines, done = _confirmation_head(r)
    if done:
        return lines
    conf = r.confirm
    mc = conf.mcnemar
    success = conf.success.rename(columns={"cell": "k/n, ratio [95 % Wilson]"})
    mrows = []
    for row in conf.metrics.itertuples():
        label, scale = response_label(row.response)
        mrows.append(
            {
                "response": label,
                "pairs": row.n_pairs,
                "median best": _fmt(row.median_best * scale, ".4g"),
                "median proposed": _fmt(row.median_proposed * scale, ".4g"),
                "median diff": _fmt(row.median_diff * scale, "+.3g"),
                "Wilcoxon p": _fmt(row.wilcoxon_p, ".3g"),
            }
        )
    return lines + [
        f"Recommended (`best`) vs `proposed`, {r.cfg.variant}, on {conf.n_terrains} fresh "
        f"terrain(s) (seed {conf.seed}), every terrain walked by both.",
        "",
        _md_table(success[["gains", "k/n, ratio [95 % Wilson]"]]),
        "",
        f"Paired exact McNemar: only best succeeds {mc.a_only}, only proposed succeeds "
        f"{mc.b_only}, both {mc.b11}, neither {mc.b00}; p = {mc.p_value:.4g}.",
        "",
        "Errors on the terrains where both succeeded (paired Wilcoxon signed-rank test, "
        "difference = best - proposed):",
        "",
        _md_table(pd.DataFrame(mrows)),
    ]


# --------------------------------------------------------------------------- s50


def _s50_cell(s50: float, cens: Any) -> str:
    prefix = {"above": ">= ", "below": "<= "}.get(cens if isinstance(cens, str) else "", "")
    return "n/a" if not math.isfinite(s50) else f"{prefix}{s50:.3g}"


def _s50_points(r: DoeReport) -> list[str]:
    P = r.points
    show = pd.DataFrame({"point": P["name"]})
    for f in r.cfg.factors:
        show[f.name] = [f"{v:.4g}" for v in P[f.name]]
    show["success (all levels)"] = [
        f"{k}/{n} {p:.2f}" for k, n, p in zip(P["k"], P["n"], P["p"], strict=True)
    ]
    show["s50"] = [_s50_cell(v, c) for v, c in zip(P["s50"], P["censored"], strict=True)]
    show["95 % CI"] = [
        f"[{lo:.3g}, {hi:.3g}]" for lo, hi in zip(P["s50_lo"], P["s50_hi"], strict=True)
    ]
    show["method"] = P["method"]
    lines = [
        "## s50 per design point",
        "",
        "s50 from `mjx_landing.analysis.margin` (logistic fit of success against severity, "
        "isotonic fallback); `>=` / `<=`: censored at the ladder's highest / lowest level. "
        f"Interval: 95 % percentile bootstrap over terrains ({S50_N_BOOT} replicates).",
        "",
        _md_table(show.head(_MAX_ROWS)),
    ]
    if len(show) > _MAX_ROWS:
        lines.append(f"\n_First {_MAX_ROWS} of {len(show)} points; all in `responses.csv`._")
    return lines


def _s50_surface(r: DoeReport) -> list[str]:
    surface = r.surface
    m = surface.model
    coef = m.coefficients()
    coef["coef"] = [_fmt(v, "+.4g") for v in coef["coef"]]
    lines = [
        "",
        "## Surface of s50",
        "",
        f"{m.method} over {m.n_points} point(s), R^2 = {_fmt(m.r2, '.3f')}; "
        f"{surface.n_above} point(s) censored above, {surface.n_below} below (kept at the "
        "bound). Coefficients in the coded factors (severity units):",
        "",
        _md_table(coef),
    ]
    if surface.notes:
        lines += ["", "Notes:", ""] + [f"- {n}" for n in surface.notes]
    return lines


def _s50_plots(r: DoeReport) -> list[str]:
    lines = ["", "## Plots", ""]
    for title, fname in r.plots:
        lines += [f"![{title}]({fname})", ""]
    return lines


def _s50_recommendation(r: DoeReport) -> list[str]:
    rec = r.rec
    grows = _gain_rows(rec)
    lines = [
        "## Recommended gains",
        "",
        f"Rule: {S50_RULE}",
        "",
        f"{rec.n_candidates} candidates; the largest predicted s50 is {_fmt(rec.p_max, '.3g')}.",
        "",
        _md_table(pd.DataFrame(grows)),
        "",
        f"Predicted s50: recommended {_fmt(rec.predicted.get('s50'), '.3g')}, proposed "
        f"{_fmt(rec.proposed_predicted.get('s50'), '.3g')}.",
    ]
    if rec.notes:
        lines += [""] + [f"- {n}" for n in rec.notes]
    lines += [
        "",
        "`best_gains.toml` holds the recommended gains: `mjx-landing table2 --gains "
        "best_gains.toml` runs Table II with them, `mjx-landing margin --gains "
        "best_gains.toml` their margin.",
    ]
    return lines


def _s50_confirmation(r: DoeReport) -> list[str]:
    lines, done = _confirmation_head(r)
    if done:
        return lines
    conf = r.confirm
    assert isinstance(conf, S50Confirm)
    per = conf.per_gain
    s50_md = pd.DataFrame(
        {
            "gains": per["variant"],
            "terrains": per["n_terrains"],
            "s50": [_s50_cell(v, c) for v, c in zip(per["s50"], per["censored"], strict=True)],
            "95 % CI": [
                f"[{lo:.3g}, {hi:.3g}]" for lo, hi in zip(per["lo"], per["hi"], strict=True)
            ],
            "method": per["method"],
        }
    )
    pr = conf.paired
    bound = {"lower": ">= ", "upper": "<= ", "none": "? "}.get(pr["bound"] or "", "")
    wide = conf.levels.pivot(index="severity", columns="variant", values="cell")
    wide.index = [f"{v:g}" for v in wide.index]
    wide.index.name = "severity s"
    wide.columns.name = None
    return lines + [
        f"Recommended (`best`) vs `proposed`, {r.cfg.variant}, on {conf.n_terrains} fresh "
        f"terrain(s) (seed {conf.seed}) at the same {r.cfg.severity_levels} severity levels, "
        "every terrain walked by both at every level.",
        "",
        _md_table(s50_md),
        "",
        f"Paired difference s50(best) - s50(proposed) = **{bound}{pr['diff']:+.3g}**, 95 % "
        f"CI [{pr['lo']:+.3g}, {pr['hi']:+.3g}] (percentile bootstrap over the terrains, the "
        f"same drawn terrains for both, {conf.n_boot} replicates), bootstrap p = "
        f"{_fmt(pr['p_value'], '.3g')}; the interval "
        + ("excludes 0." if pr["excludes_0"] else "includes 0."),
        "",
        "Success by level (k/n, ratio [95 % Wilson]):",
        "",
        _md_table(wide.reset_index()),
    ]


_SECTIONS = (_header, _factors, _responses, _surfaces, _plots, _recommendation, _confirmation)
_S50_SECTIONS = (
    _header,
    _factors,
    _s50_points,
    _s50_surface,
    _s50_plots,
    _s50_recommendation,
    _s50_confirmation,
)


def write_report(path: str | Path, report: DoeReport) -> Path:
    """Write ``doe.md`` (atomically); returns its path."""
    sections = _S50_SECTIONS if report.cfg.is_s50 else _SECTIONS
    lines = [line for section in sections for line in section(report)]
    return write_text(Path(path), "\n".join(lines) + "\n")
