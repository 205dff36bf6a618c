"""Running the tuner: build the problem, optimize, write the files (`run_tune`), then
compare the gain sets on held-out terrains through a sweep (`evaluate_holdout`);
`tune` does all of it, as ``mjx-landing tune``.
"""

from __future__ import annotations

import dataclasses
import json
import re
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mjx_landing.config.gains import GAIN_SETS, GainSet
from mjx_landing.tuning.grad.config import (
    FINAL_NAME,
    TUNED_NAME,
    TuneConfig,
    config_json,
    gain_lists,
)
from mjx_landing.tuning.grad.objective import smoothed_value_and_grad
from mjx_landing.tuning.grad.optimizer import optimize
from mjx_landing.tuning.grad.problem import GradProblem, build_problem, exact_solver_loss
from mjx_landing.tuning.grad.report import (
    plot_history,
    write_markdown,
    write_record,
    write_tuned_gains,
)


def _windows_record(prob: GradProblem) -> dict:
    win, dt = prob.windows, prob.setup.gait.dt
    return {
        "landings": win.landing.tolist(),
        "foot": win.foot.tolist(),
        "touchdown_s": (win.touchdown * dt).tolist(),
        "search_s": [[a * dt, b * dt] for a, b in zip(win.earliest, win.latest, strict=True)],
        "grid_ticks": win.grid,
        "ticks": win.length,
        "rollouts": prob.rollouts,
    }


def run_tune(
    cfg: TuneConfig,
    *,
    solver_check: bool = False,
    line_scan_steps: Sequence[float] = (),
    verbose: bool = True,
) -> dict:
    """Tune (`optimize`), write tune.json / tuned_gains.toml / tune.png, return the record
    (no held-out). `line_scan_steps`: step lengths of the `line_scan` at the start."""
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    names = cfg.param_names
    prob = build_problem(
        terrain=cfg.terrain,
        seed=cfg.seed,
        trials=range(cfg.terrains),
        landings=cfg.landings,
        init_gains=cfg.init_gains,
        names=names,
        style=cfg.style,
        heel_angle_deg=cfg.heel_angle_deg,
        steps=cfg.steps,
        window=cfg.window,
        grad_solver_iterations=cfg.grad_solver_iterations,
        verbose=verbose,
    )
    smooth_log: list[dict] = []
    if cfg.smooth > 0:
        R = prob.foot.shape[0]
        rep = prob.replicate(2 * cfg.smooth_samples)
        rep.compile(weights=cfg.weights, verbose=verbose)
        prob.timings.update(rep.timings)
        vg = smoothed_value_and_grad(
            rep.value_and_grad, R, prob.n_params, cfg.smooth, cfg.smooth_samples,
            cfg.smooth_estimator, seed=cfg.seed, log=smooth_log,
        )  # fmt: skip
    else:
        prob.compile(weights=cfg.weights, verbose=verbose)
        vg = prob.value_and_grad
    history, scan, best = optimize(
        vg, cfg, prob.base, line_scan_steps, verbose, timings=prob.timings
    )
    record = {
        "format": "mjx-landing-tune",
        "method": cfg.method,
        "config": config_json(cfg),
        "params": list(names),
        "start_gains": gain_lists(prob.base),
        "windows": _windows_record(prob),
        "n_rollouts": int(prob.foot.shape[0]),
        "history": history,
        "line_scan": scan,
        "smoothing": smooth_log,
        "best_iteration": best["iteration"],
        "tuned_gains": best["gains"],
        "timings": dict(prob.timings),
    }
    record["timings"]["tune_s"] = time.perf_counter() - t0
    write_tuned_gains(out / "tuned_gains.toml", tuned_gain_set(record), cfg, best)
    write_record(record, out / "tune.json")
    plot_history(record, out / "tune.png")
    if solver_check:
        ts = time.perf_counter()
        chk = exact_solver_loss(prob, cfg.weights, verbose)
        if cfg.smooth > 0:  # history holds the smoothed loss: take the raw one at the start
            J0 = rep.value_and_grad(np.zeros(prob.n_params))[0][: prob.foot.shape[0]]
            chk["loss_grad_solver"] = [float(x) for x in J0]
        else:
            chk["loss_grad_solver"] = history[0]["loss_per_rollout"]
        record["solver_mismatch"] = chk
        record["timings"]["solver_check_s"] = time.perf_counter() - ts
        write_record(record, out / "tune.json")
    return record


def tuned_gain_set(record: dict) -> GainSet:
    """The tuned gains of a tune record (the best iterate), as gain set ``tuned``."""
    return GainSet.from_mapping(record["tuned_gains"], TUNED_NAME)


# ------------------------------------------------------------------ held out


def _name_ok(name: str) -> str:
    """A gain-set label from a file stem, not one of the reserved names."""
    s = re.sub(r"[^A-Za-z0-9_.+-]", "_", name) or "compare"
    return s if s not in (*GAIN_SETS, "none", TUNED_NAME, FINAL_NAME) else f"{s}_file"


def _inline(g: GainSet, name: str) -> str | dict:
    return dataclasses.replace(g, name=name, inline=True).to_spec()


def holdout_spec(cfg: TuneConfig, tuned: GainSet, final: GainSet | None = None):
    """The sweep of the held-out comparison: tuned, proposed (and --compare) gains.

    `final`: the last iterate, added as gain set "final" when it is not the tuned one.
    """
    from mjx_landing import campaign

    gain_sets: list = [_inline(tuned, TUNED_NAME), "proposed"]
    if final is not None and (final.m, final.b, final.k) != (tuned.m, tuned.b, tuned.k):
        gain_sets.insert(1, _inline(final, FINAL_NAME))
    if cfg.compare_gains is not None:
        gain_sets.append(_inline(cfg.compare_gains, _name_ok(Path(cfg.compare).stem)))
    exp = _name_ok(Path(cfg.terrain).stem) if cfg.terrain.endswith(".toml") else cfg.terrain
    d = {
        "name": "tune_holdout",
        "description": "mjx-landing tune: held-out comparison of gain sets",
        "seed": cfg.holdout_seed,
        "terrains": cfg.holdout,
        "steps": cfg.steps,
        "chunk_size": cfg.holdout * len(gain_sets),
        "experiments": [{"name": exp, "terrain": cfg.terrain}],
        "variants": [f"{cfg.style}+HAC"],
        "gains": gain_sets,
        "heel_angles_deg": [cfg.heel_angle_deg if cfg.style == "HS" else 5.0],
    }
    return campaign.SweepSpec.from_dict(d, source="mjx-landing tune (held-out terrains)")


_ERROR_COLUMNS = [
    "com_error_rms_m",
    "zmp_error_rms_m",
    "foot_z_error_m",
    "impact_peak_force_n",
    "slip_max_m",
]


def evaluate_holdout(
    cfg: TuneConfig, tuned: GainSet, final: GainSet | None = None, verbose: bool = True
) -> dict:
    """Full rollouts of each gain set on the held-out terrains (a sweep in out/holdout)."""
    import shutil

    from mjx_landing import campaign
    from mjx_landing.analysis import stats
    from mjx_landing.sim.runner import ChunkRunner

    spec = holdout_spec(cfg, tuned, final)
    folder = Path(cfg.out) / "holdout"
    sj = folder / "sweep.json"
    if sj.is_file():
        try:
            fp = json.loads(sj.read_text()).get("fingerprint")
        except (OSError, ValueError):
            fp = None
        if fp != spec.fingerprint:  # an earlier tune's comparison: replaced
            shutil.rmtree(folder)
    if verbose:
        print(
            f"held-out terrains: {spec.n_rollouts} full rollouts ({cfg.holdout} terrain(s) of "
            f"seed {cfg.holdout_seed} x {len(spec.gains)} gain sets) ...",
            flush=True,
        )
    runner = ChunkRunner(spec.chunk_size, verbose=verbose)
    t0 = time.perf_counter()
    df = campaign.run_sweep(spec, folder, runner, progress=verbose, meta={"command": "tune"})
    cells = stats.cell_table(df, ("experiment", "variant", "gains"))
    tests = {}
    for g in spec.gains:
        if g.name == TUNED_NAME:
            continue
        r = stats.paired(df, {"gains": TUNED_NAME}, {"gains": g.name})
        tests[g.name] = {"tuned_only": r.a_only, "other_only": r.b_only, "p_value": r.p_value}
    means = df.groupby("gains")[_ERROR_COLUMNS].mean().reset_index()
    return {
        "folder": str(folder),
        "seed": cfg.holdout_seed,
        "terrains": cfg.holdout,
        "seconds": time.perf_counter() - t0,
        "compile_s": sum(c.compile_s for c in runner.programs()),
        "cells": cells.to_dict("records"),
        "mean_errors": means.to_dict("records"),
        "mcnemar_vs_tuned": tests,
    }


# ------------------------------------------------------------------ the command


def tune(
    cfg: TuneConfig,
    *,
    solver_check: bool = False,
    line_scan_steps: Sequence[float] = (),
    command: str = "",
    verbose: bool = True,
) -> dict:
    """`run_tune`, then the held-out comparison of the tuned gains (``cfg.holdout`` > 0),
    tune.json and tune.md (``command`` shown in it); returns the record."""
    t0 = time.perf_counter()
    record = run_tune(
        cfg, solver_check=solver_check, line_scan_steps=line_scan_steps, verbose=verbose
    )
    out = Path(cfg.out)
    if cfg.holdout > 0:
        # The best iterate only: the last evaluated one may be a rejected step.
        record["holdout"] = evaluate_holdout(cfg, tuned_gain_set(record), verbose=verbose)
    record["timings"]["total_s"] = time.perf_counter() - t0
    write_record(record, out / "tune.json")
    write_markdown(record, out / "tune.md", command)
    return record
