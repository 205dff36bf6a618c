"""`run_doe`: design, run (or resume), analyse, confirm, and write every file.

The stages, in order: the plan (:func:`design_spec`; a dry run prints it and stops), the
design sweep (``DIR/design``, through `mjx_landing.campaign.run_sweep`: chunked,
resumable), its tables (``doe.parquet``, ``design.csv``), the analysis
(``responses.csv``, ``best_gains.toml``, the plots), the summary (``doe.json``,
``doe.md``), then the confirmation sweep (``DIR/confirm``, ``confirm.csv``) and the
summary again with it. The ``s50`` response (``DoeConfig.response``) runs both sweeps at
every level of its severity ladder and analyses s50 per point instead of the errors.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from mjx_landing.config.files import write_json
from mjx_landing.config.gains import GainSet, write_gain_file
from mjx_landing.config.validate import is_int
from mjx_landing.errors import InvalidConfig
from mjx_landing.tuning.doe.config import DoeConfig
from mjx_landing.tuning.doe.design import (
    check_count,
    check_design,
    chunk_size_for,
    confirm_spec,
    design_library,
    design_spec,
    gain_table,
    make_design,
    point_names,
)
from mjx_landing.tuning.doe.fit import (
    S50_RULE,
    SCALARIZATION,
    Recommendation,
    S50Surface,
    Surface,
    fit_s50_surface,
    fit_surface,
    model_front,
    objective,
    pareto_front,
    recommend,
    recommend_s50,
    trade_off_point,
)
from mjx_landing.tuning.doe.plots import (
    plot_interactions,
    plot_main_effects,
    plot_pareto,
    plot_s50_slices,
)
from mjx_landing.tuning.doe.report import DoeReport, write_report
from mjx_landing.tuning.doe.responses import (
    S50_N_BOOT,
    ConfirmResult,
    S50Confirm,
    compare_confirmation,
    compare_confirmation_s50,
    design_results,
    point_responses,
    point_s50,
)

__all__ = ["DoeResult", "run_doe", "stage_chunk_size"]

RunChunk = Callable[[pd.DataFrame], pd.DataFrame]


@dataclass
class DoeResult:
    """What :func:`run_doe` computed and where it wrote it."""

    out: Path
    coded: np.ndarray
    results: pd.DataFrame
    points: pd.DataFrame
    surface: Surface | S50Surface
    recommendation: Recommendation
    confirm: ConfirmResult | S50Confirm | None
    files: dict[str, Path]


@dataclass
class _Run:
    """What every stage of one run needs, and the files written so far."""

    cfg: DoeConfig
    design: str
    coded: np.ndarray
    terrains: int
    seed: int
    out: Path
    confirm_terrains: int
    chunk: int
    meta: dict[str, Any]
    progress: bool
    command: str | None
    severities: dict[str, float] | None = None
    """Experiment -> severity level of the ``s50`` response's ladder (None: ``errors``)."""
    t0: float = 0.0
    """When the design sweep started (``wall_s`` of doe.json counts from it)."""
    files: dict[str, Path] = field(default_factory=dict)

    def wrote(self, name: str) -> Path:
        """Record ``out/name`` as written; returns its path."""
        self.files[name] = self.out / name
        return self.files[name]


@dataclass
class _Analysis:
    points: pd.DataFrame
    surface: Surface | S50Surface
    rec: Recommendation
    front: pd.DataFrame
    plots: list[tuple[str, str]]


def _stored_fingerprint(folder: Path) -> str | None:
    p = folder / "sweep.json"
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text(encoding="utf-8")).get("fingerprint")
    except (OSError, ValueError):
        return None


def stage_chunk_size(folder: str | Path, default: int) -> int:
    """The chunk size a started sweep folder resumes with, else ``default``."""
    p = Path(folder) / "sweep.json"
    try:
        c = json.loads(p.read_text(encoding="utf-8")).get("chunk_size")
        return int(c) if is_int(c) and c > 0 else default
    except (OSError, ValueError):
        return default


def _print_plan(run: _Run, spec, run_chunk: RunChunk, seconds_per_rollout: float | None):
    """The dry run: the design, the design sweep's plan and the confirmation's size."""
    from mjx_landing import campaign

    cfg, out, ct = run.cfg, run.out, run.confirm_terrains
    print(
        f"doe {cfg.name!r}: design {run.design} ({design_library(cfg, run.design)}), "
        f"{len(run.coded)} points over {len(cfg.factors)} factor(s):"
    )
    for f in cfg.factors:
        print(f"  {f.name}: {f.lo:g} .. {f.hi:g} (log-coded)")
    print(f"  fixed: {', '.join(f'{k} = {v:g}' for k, v in cfg.fixed)}")
    campaign.run_sweep(
        spec, out / "design", run_chunk, dry_run=True, seconds_per_rollout=seconds_per_rollout
    )
    if ct:
        lv = len(run.severities) if run.severities else 1
        at = f" at {lv} severity levels" if run.severities else ""
        print(
            f"confirmation (after the design): best vs proposed, {cfg.variant} on {ct} "
            f"terrain(s) of seed {run.seed + cfg.confirm_seed_offset}{at}: {2 * ct * lv} "
            f"rollouts into {out / 'confirm'}"
        )


def _write_design_tables(run: _Run, df: pd.DataFrame) -> None:
    """``doe.parquet`` (one row per point and rollout) and ``design.csv`` (the points)."""
    df.to_parquet(run.wrote("doe.parquet"), index=False)
    coded = run.coded
    dcsv = pd.DataFrame({"point": range(len(coded)), "name": point_names(len(coded))})
    for j, f in enumerate(run.cfg.factors):
        dcsv[f"x_{f.name}"] = coded[:, j]
    dcsv = pd.concat([dcsv, gain_table(run.cfg, coded)], axis=1)
    dcsv.to_csv(run.wrote("design.csv"), index=False)


def _write_best_gains(run: _Run, rec: Recommendation) -> None:
    """``best_gains.toml``, read back by ``mjx-landing table2 --gains best_gains.toml``."""
    header = [
        f"Recommended HAC gains from `mjx-landing doe` ({run.design}, {len(run.coded)} points "
        f"x {run.terrains} terrain(s), seed {run.seed}, {run.cfg.variant} on {run.cfg.terrain}).",
        "Rule: maximize the predicted s50 (robustness margin, see doe.md)."
        if run.cfg.is_s50
        else "Rule: maximize the predicted success, then minimize the weighted normalized "
        "errors (see doe.md).",
        "Use: mjx-landing table2 --gains best_gains.toml",
    ]
    g = rec.gains
    best = GainSet("best", *(tuple(g[f"{n}{i}"] for i in (1, 2, 3)) for n in "mbk"), inline=True)
    write_gain_file(run.wrote("best_gains.toml"), best, comment="\n".join(header))


def _write_plots(run: _Run, P, surface: Surface, rec: Recommendation, front) -> list:
    """The figures; returns ``(title, file name)`` of each one drawn."""
    cfg, out = run.cfg, run.out
    plots: list[tuple[str, str]] = []
    p = plot_main_effects(P, surface, cfg, rec, out / "doe_main_effects.png")
    plots.append(("main effects", p.name))
    pj = plot_interactions(
        lambda Z: objective(surface, cfg, Z),
        "objective J",
        cfg,
        out / "doe_interactions_objective.png",
    )
    if pj is not None and surface.errors:
        plots.append(("interactions of the objective", pj.name))
    if not surface.success.flat:
        ps = plot_interactions(
            surface.success.predict,
            "success probability",
            cfg,
            out / "doe_interactions_success.png",
        )
        if ps is not None:
            plots.append(("interactions of success", ps.name))
    mfront = model_front(surface, cfg, run.seed)
    rec_xy = trade_off_point(surface, rec.predicted)
    pp = plot_pareto(front, mfront, rec_xy, out / "doe_pareto.png")
    plots.append(("trade-off of foot error against CoM/ZMP error", pp.name))
    for _, name in plots:
        run.wrote(name)
    return plots


def _analyse_s50(run: _Run, df: pd.DataFrame) -> _Analysis:
    """s50 per point, its surface, the recommendation and the figures."""
    cfg = run.cfg
    assert run.severities is not None
    P = point_s50(df, cfg, run.severities, n_boot=S50_N_BOOT, seed=run.seed)
    surface = fit_s50_surface(P, cfg)
    X = P[[f"x_{f}" for f in cfg.factor_names]].to_numpy(np.float64)
    rec = recommend_s50(surface, cfg, X, run.seed, points=P)
    P.to_csv(run.wrote("responses.csv"), index=False)
    _write_best_gains(run, rec)
    ps = plot_s50_slices(P, surface, cfg, rec, run.out / "doe_s50.png")
    plots = [("s50 surface slices", ps.name)]
    if not surface.model.flat:
        pi = plot_interactions(
            surface.model.predict, "s50", cfg, run.out / "doe_interactions_s50.png"
        )
        if pi is not None:
            plots.append(("interactions of s50", pi.name))
    for _, name in plots:
        run.wrote(name)
    return _Analysis(P, surface, rec, P, plots)


def _analyse(run: _Run, df: pd.DataFrame) -> _Analysis:
    """Responses per point, the models, the recommendation and the figures."""
    if run.cfg.is_s50:
        return _analyse_s50(run, df)
    cfg = run.cfg
    P = point_responses(df, cfg)
    surface = fit_surface(P, cfg)
    X = P[[f"x_{f}" for f in cfg.factor_names]].to_numpy(np.float64)
    rec = recommend(surface, cfg, X, run.seed, points=P)
    front = pareto_front(P, surface.refs)
    front.to_csv(run.wrote("responses.csv"), index=False)
    _write_best_gains(run, rec)
    plots = _write_plots(run, P, surface, rec, front)
    return _Analysis(P, surface, rec, front, plots)


def _records(df: pd.DataFrame) -> list[dict[str, Any]]:
    """Rows as JSON-ready dicts (NaN and missing as None)."""
    return json.loads(df.to_json(orient="records"))


def _summary_s50(run: _Run, a: _Analysis, conf: S50Confirm | None) -> dict[str, Any]:
    """The content of ``doe.json`` with the ``s50`` response."""
    cfg, surface, rec = run.cfg, a.surface, a.rec
    assert isinstance(surface, S50Surface)
    m = surface.model
    summary = {
        "response": "s50",
        "design": run.design,
        "design_library": design_library(cfg, run.design),
        "points": len(run.coded),
        "terrains": run.terrains,
        "seed": run.seed,
        "severity_levels": sorted((run.severities or {}).values()),
        "n_boot": S50_N_BOOT,
        "config": cfg.to_dict(),
        "model": {"method": m.method, "kind": m.kind, "r2": m.r2},
        "censored": {"above": surface.n_above, "below": surface.n_below},
        "notes": surface.notes + rec.notes,
        "rule": S50_RULE,
        "recommended": {"gains": rec.gains, "coded": rec.coded, "predicted": rec.predicted},
        "proposed": {"coded": rec.proposed_coded, "predicted": rec.proposed_predicted},
        "wall_s": round(time.perf_counter() - run.t0, 3),
    }
    if conf is not None:
        pr = conf.paired
        summary["confirm"] = {
            "seed": conf.seed,
            "terrains": conf.n_terrains,
            "s50": _records(conf.per_gain),
            "diff_best_minus_proposed": {
                "diff": float(pr["diff"]),
                "lo": float(pr["lo"]),
                "hi": float(pr["hi"]),
                "p_value": float(pr["p_value"]),
                "excludes_0": bool(pr["excludes_0"]),
                "bound": pr["bound"],
            },
        }
    return summary


def _summary(run: _Run, a: _Analysis, conf: ConfirmResult | S50Confirm | None) -> dict[str, Any]:
    """The content of ``doe.json``."""
    if run.cfg.is_s50:
        return _summary_s50(run, a, conf)
    cfg, surface, rec = run.cfg, a.surface, a.rec
    summary = {
        "design": run.design,
        "design_library": design_library(cfg, run.design),
        "points": len(run.coded),
        "terrains": run.terrains,
        "seed": run.seed,
        "config": cfg.to_dict(),
        "models": {
            "success": {"method": surface.success.method, "kind": surface.success.kind},
            **{
                r: {"method": m.method, "kind": m.kind, "r2": m.r2}
                for r, m in surface.errors.items()
            },
        },
        "notes": surface.notes + rec.notes,
        "scalarization": SCALARIZATION,
        "recommended": {"gains": rec.gains, "coded": rec.coded, "predicted": rec.predicted},
        "proposed": {"coded": rec.proposed_coded, "predicted": rec.proposed_predicted},
        "wall_s": round(time.perf_counter() - run.t0, 3),
    }
    if conf is not None:
        mc = conf.mcnemar
        summary["confirm"] = {
            "seed": conf.seed,
            "terrains": conf.n_terrains,
            "success": conf.success.to_dict("records"),
            "mcnemar": {
                "best_only": mc.a_only,
                "proposed_only": mc.b_only,
                "both": mc.b11,
                "neither": mc.b00,
                "p_value": mc.p_value,
            },
            "errors": conf.metrics.to_dict("records"),
        }
    return summary


def _write_summary(run: _Run, a: _Analysis, conf: ConfirmResult | S50Confirm | None) -> None:
    """``doe.json`` and ``doe.md``."""
    write_json(run.wrote("doe.json"), _summary(run, a, conf))
    report = DoeReport(
        cfg=run.cfg,
        points=a.points,
        surface=a.surface,
        rec=a.rec,
        confirm=conf,
        design=run.design,
        design_lib=design_library(run.cfg, run.design),
        seed=run.seed,
        terrains=run.terrains,
        front=a.front,
        plots=a.plots,
        confirm_planned=run.confirm_terrains,
    )
    write_report(run.wrote("doe.md"), report)


def _confirm(run: _Run, rec: Recommendation, run_chunk: RunChunk) -> ConfirmResult | S50Confirm:
    """Run (or resume) the confirmation sweep, compare ``best`` with ``proposed`` and
    write ``confirm.csv``."""
    from mjx_landing import campaign

    cfg = run.cfg
    cspec = confirm_spec(cfg, rec.gains, run.confirm_terrains, run.seed, run.chunk)
    cdir = run.out / "confirm"
    fp = _stored_fingerprint(cdir)
    if fp is not None and fp != cspec.fingerprint:
        raise InvalidConfig(
            f"{cdir} holds a confirmation of other gains or terrains (the analysis "
            f"settings or --confirm-terrains changed); delete {cdir} to confirm the "
            "current recommendation."
        )
    cres = campaign.run_sweep(
        cspec, cdir, run_chunk, progress=run.progress, meta=run.meta, command=run.command
    )
    cseed = run.seed + cfg.confirm_seed_offset
    if run.severities is not None:
        sconf = compare_confirmation_s50(cres, run.severities, cseed, S50_N_BOOT, run.seed)
        s = sconf.per_gain.copy()
        s.insert(0, "table", "s50")
        d = sconf.paired.to_frame().T
        d.insert(0, "table", "diff")
        pd.concat([s, d], ignore_index=True).to_csv(run.wrote("confirm.csv"), index=False)
        return sconf
    conf = compare_confirmation(cres, cfg.variant, cseed)
    c = conf.metrics.copy()
    c.insert(0, "table", "errors")
    s = conf.success.copy()
    s.insert(0, "table", "success")
    pd.concat([s, c], ignore_index=True).to_csv(run.wrote("confirm.csv"), index=False)
    return conf


def run_doe(
    cfg: DoeConfig,
    *,
    design: str,
    points: int | None,
    terrains: int,
    seed: int,
    out: str | Path,
    run_chunk: RunChunk,
    confirm_run_chunk: RunChunk | None = None,
    batch: int = 64,
    confirm_terrains: int | None = None,
    dry_run: bool = False,
    progress: bool = True,
    meta: Mapping[str, Any] | None = None,
    seconds_per_rollout: float | None = None,
    command: str | None = None,
) -> DoeResult | None:
    """Design, run (or resume), analyse, confirm; write everything into ``out``.

    ``run_chunk``: the ``run_chunk`` of :func:`mjx_landing.campaign.run_sweep` (the MJX
    `mjx_landing.sim.runner.ChunkRunner` in the CLI, a fake in tests);
    ``confirm_run_chunk`` (default ``run_chunk``) runs the confirmation.
    ``confirm_terrains``: terrains of the confirmation (default ``terrains``; 0 skips
    it). ``dry_run``: print the plan, write nothing, return None.
    """
    from mjx_landing import campaign

    design = check_design(design)
    terrains = check_count(terrains, "--terrains")
    batch = check_count(batch, "--batch")
    ct = terrains if confirm_terrains is None else confirm_terrains
    if not is_int(ct) or ct < 0:
        raise InvalidConfig(f"--confirm-terrains must be an integer >= 0, got {ct!r}.")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InvalidConfig(f"--out {out} exists and is not a directory; use another --out.")
    coded = make_design(cfg, design, points, seed)
    chunk = chunk_size_for(batch, len(coded))
    spec = design_spec(cfg, coded, terrains, seed, chunk)
    meta_d = {
        **dict(meta or {}),
        "doe": {"design": design, "points": len(coded), "seed": seed, "config": cfg.to_dict()},
    }
    sev = None
    if cfg.is_s50:
        sev = {e.name: float(e.overrides_dict["severity"]) for e in spec.experiments}
    run = _Run(cfg, design, coded, terrains, seed, out, ct, chunk, meta_d, progress, command, sev)
    if dry_run:
        _print_plan(run, spec, run_chunk, seconds_per_rollout)
        return None

    run.t0 = time.perf_counter()
    res = campaign.run_sweep(
        spec,
        out / "design",
        run_chunk,
        progress=progress,
        meta=meta_d,
        seconds_per_rollout=seconds_per_rollout,
        command=command,
    )
    df = design_results(res, cfg, coded, run.severities)
    _write_design_tables(run, df)
    analysis = _analyse(run, df)
    _write_summary(run, analysis, None)  # the design's analysis, before the confirmation
    conf = None
    if ct:
        conf = _confirm(run, analysis.rec, confirm_run_chunk or run_chunk)
        _write_summary(run, analysis, conf)
    return DoeResult(
        out, coded, df, analysis.points, analysis.surface, analysis.rec, conf, run.files
    )
