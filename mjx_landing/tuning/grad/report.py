"""The tuner's files: tune.json (the record), tuned_gains.toml, tune.md and tune.png.

Everything here reads the record `run.run_tune` builds (plain JSON values), so a
report can be rebuilt from a tune.json.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjx_landing.config import files
from mjx_landing.config.gains import GainSet, write_gain_file
from mjx_landing.tuning.grad.config import TuneConfig

# ------------------------------------------------------------------ tune.json, gains


def write_record(record: dict, path: str | Path) -> Path:
    """tune.json: the record as indented JSON, non-finite numbers as null."""
    return files.write_json(Path(path), record, strict=True)


def provenance(cfg: TuneConfig, best: dict) -> str:
    """The comment of tuned_gains.toml: how the gains were tuned."""
    return (
        f"tuned by mjx-landing tune --method {cfg.method}: {cfg.terrains} terrain(s) of "
        f"{cfg.terrain!r} (seed {cfg.seed}), landing(s) {', '.join(map(str, cfg.landings))}, "
        f"best of {cfg.iterations} proposed Adam step(s) (iteration {best['iteration']}, "
        f"window loss {best['loss']:.5g}), start gains {cfg.init!r}"
    )


def write_tuned_gains(path: str | Path, gains: GainSet, cfg: TuneConfig, best: dict) -> Path:
    """tuned_gains.toml, which ``table2 --gains FILE.toml`` reads."""
    return write_gain_file(path, gains, provenance(cfg, best))


# ------------------------------------------------------------------ tune.md


def _num(x, f=".3g") -> str:
    return "-" if x is None else format(x, f)


def _md_setup(record: dict, command: str) -> list[str]:
    c = record["config"]
    lines = [
        "# mjx-landing tune",
        "",
        f"Command: `{command}`" if command else "",
        "",
        f"Gradient tuning (`jax.grad` through MJX, the whole-body QP and HAC; Adam with "
        f"step rejection, lr {c['lr']}, clip {c['clip']}) of {', '.join(record['params'])} on "
        f"{c['terrains']} terrain(s) of `{c['terrain']}` (seed {c['seed']}), "
        f"{c['style']}+HAC, start gains `{c['init']}`.",
        "",
    ]
    if c.get("smooth", 0) > 0:
        lines += [
            f"Smoothed loss: J_s(theta) = E J(theta + {c['smooth']:g} eps), eps ~ N(0, I) "
            f"in log-gain units, {c['smooth_samples']} antithetic pair(s) per window drawn "
            f"once (common random numbers); step direction from the "
            f"`{c['smooth_estimator']}`-order estimate (zeroth: loss differences along "
            "eps; first: mean jax.grad at the perturbed gains). Every loss below is J_s. "
            "Cosine between the two estimates per evaluation: "
            + ", ".join(f"{r['cos_zeroth_first']:.2f}" for r in record.get("smoothing", []))
            + ".",
            "",
        ]
    return lines


def _md_horizon(record: dict) -> list[str]:
    c = record["config"]
    win = record["windows"]
    ro = win["rollouts"]
    return [
        "## Horizon",
        "",
        f"Landing(s) {', '.join(map(str, win['landings']))} (planned touchdown "
        f"{', '.join(f'{t:.3f}' for t in win['touchdown_s'])} s). Each rollout's window starts "
        f"on a {win['grid_ticks']}-tick grid at the last point before HAC engages on the "
        "landing foot (searched from swing phase 0.5, where HAC's window opens, to 0.2 s "
        f"after the planned touchdown) and runs {win['ticks']} control ticks, each "
        "`jax.checkpoint`ed. Window start - planned touchdown [s]: "
        f"{', '.join(f'{x:+.3f}' for x in ro['start_minus_touchdown_s'])}; HAC "
        f"engaged in the search in {sum(ro['hac_engaged_in_search'])} of "
        f"{len(ro['hac_engaged_in_search'])}. The state at the window start is "
        "simulated once without gradients at the start gains (exact MJX solver); inside the "
        f"window MJX's constraint solver runs {c['grad_solver_iterations']} Newton "
        "iteration(s) per physics step (reverse-mode AD cannot go through its while loop).",
        "",
    ]


def _md_iterations(record: dict) -> list[str]:
    w = record["config"]["weights"]
    lines = [
        "## Iterations",
        "",
        f"Loss J = {w['com']:g} com + {w['zmp']:g} zmp + "
        f"{w['foot_z']:g} foot_z + {w['impact']:g} impact (the terms "
        "below are unweighted: mean squared errors in cm^2, soft peak force in body weights).",
        "",
        "Each iterate is proposed by an Adam step (length `step`, log-gain units per unit "
        "Adam direction) from the best iterate so far and evaluated; it is accepted when it "
        "has fewer failed windows, or as many and a lower loss; otherwise rejected: the next "
        "proposal goes back to the best iterate with half the step. `predicted`: the change "
        "of the loss that the gradient (of the mean) at the best iterate predicts for the "
        "step; `change`: the measured one; `cos`: cosine between the tuner's gradient "
        "(per-rollout norms capped at the median) and the gradient of the mean loss.",
        "",
        "| it | loss | com | zmp | foot_z | impact | valid | grad norm | cos | step | "
        "predicted | change | verdict | s |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|",
    ]
    for r in record["history"]:
        t = r["loss_terms"]
        verdict = "start" if r["iteration"] == 0 else ("accepted" if r["accepted"] else "rejected")
        lines.append(
            f"| {r['iteration']} | {r['loss']:.5g} | {t['com']:.4g} | {t['zmp']:.4g} | "
            f"{t['foot_z']:.4g} | {t['impact']:.4g} | {r['n_valid']}/{r['n_valid'] + r['n_masked']}"
            f" | {r['grad_norm']:.3g} | {_num(r.get('cos_grad_vs_grad_of_mean'), '.2f')} | "
            f"{_num(r.get('step_lr'))} | "
            f"{_num(r.get('predicted_change'), '+.3g')} | {_num(r.get('change'), '+.3g')} | "
            f"{verdict} | {r['seconds']:.1f} |"
        )
    return lines


def _md_line_scan(record: dict) -> list[str]:
    scan = record.get("line_scan") or []
    if not scan:
        return []
    lines = [
        "",
        "Line scan at the start gains, along minus the tuner's gradient direction "
        "(unit vector in log-gain space), mean over the windows valid at both ends:",
        "",
        "| step | loss | first-order prediction | change | predicted change |",
        "|---:|---:|---:|---:|---:|",
    ]
    for p_ in scan:
        lines.append(
            f"| {p_['step']:g} | {p_['loss']:.5g} | {p_['predicted']:.5g} | "
            f"{p_['loss'] - p_['loss_start']:+.3g} | "
            f"{p_['predicted'] - p_['loss_start']:+.3g} |"
        )
    return lines


def _md_gains(record: dict) -> list[str]:
    lines = [
        "",
        f"Tuned gains: iteration {record['best_iteration']} (the best accepted iterate).",
        "",
        "| gain | start | tuned | ratio |",
        "|---|---:|---:|---:|",
    ]
    s, tg = record["start_gains"], record["tuned_gains"]
    for n in "mbk":
        for i in range(3):
            lines.append(
                f"| {n}{i + 1} | {s[n][i]:.4g} | {tg[n][i]:.4g} | {tg[n][i] / s[n][i]:.3f} |"
            )
    return lines


def _md_holdout(record: dict) -> list[str]:
    c = record["config"]
    ho = record.get("holdout")
    lines = ["", "## Held-out terrains", ""]
    if ho is None:
        return lines + ["Not run (`--holdout 0`)."]
    lines += [
        f"{ho['terrains']} terrain(s) of seed {ho['seed']} (training seed {c['seed']}), "
        f"full {c['steps']}-step rollouts (`experiment.ChunkRunner`), in `{ho['folder']}`. "
        "`tuned`: the selected (best accepted) iterate.",
        "",
        "| gains | success (Wilson 95 %) | failures | median CoM RMS [cm] | median ZMP RMS "
        "[cm] | median foot z err [cm] | median peak force [N] |",
        "|---|---|---|---:|---:|---:|---:|",
    ]
    for r in ho["cells"]:
        lines.append(
            f"| {r['gains']} | {r['cell']} | {r.get('failures') or '-'} | "
            f"{100 * r['median_com_error_rms_m']:.2f} | "
            f"{100 * r['median_zmp_error_rms_m']:.2f} | "
            f"{100 * r['median_foot_z_error_m']:.2f} | "
            f"{r['median_impact_peak_force_n']:.0f} |"
        )
    lines.append("")
    for g, t in ho["mcnemar_vs_tuned"].items():
        lines.append(
            f"- tuned vs {g}: only tuned succeeded on {t['tuned_only']}, only {g} on "
            f"{t['other_only']}; exact McNemar p = {t['p_value']:.3g}"
        )
    return lines


def _md_solver(record: dict) -> list[str]:
    if "solver_mismatch" not in record:
        return []
    sm = record["solver_mismatch"]
    return [
        "",
        "## Solver mismatch",
        "",
        f"Window loss at the start gains, exact solver {sm['loss_exact_solver']} vs "
        f"{record['config']['grad_solver_iterations']} Newton iteration(s) "
        f"{sm['loss_grad_solver']}.",
    ]


def _md_timings(record: dict) -> list[str]:
    return ["", "## Timings", ""] + [f"- {k}: {v:.1f} s" for k, v in record["timings"].items()]


def write_markdown(record: dict, path: str | Path, command: str = "") -> Path:
    """tune.md: set-up, horizon, iterations, gains and the held-out comparison."""
    lines = [
        *_md_setup(record, command),
        *_md_horizon(record),
        *_md_iterations(record),
        *_md_line_scan(record),
        *_md_gains(record),
        *_md_holdout(record),
        *_md_solver(record),
        *_md_timings(record),
    ]
    return files.write_text(Path(path), "\n".join(lines) + "\n")


# ------------------------------------------------------------------ tune.png


def _plot_loss(ax, record: dict, it, acc, loss) -> None:
    h = record["history"]
    best_so_far = [min(loss[: i + 1][acc[: i + 1]], default=np.nan) for i in range(len(h))]
    ax.plot(it, best_so_far, "k-", lw=1.2, label="best so far")
    ax.plot(it[acc], loss[acc], "ko", ms=4, label="accepted")
    ax.plot(it[~acc], loss[~acc], "rx", ms=6, label="rejected")
    wts = record["config"]["weights"]
    for k, st in zip(("com", "zmp", "foot_z", "impact"), ("--", ":", "-.", "--"), strict=True):
        ax.plot(it, [wts[k] * r["loss_terms"][k] for r in h], st, lw=0.8, label=f"{wts[k]:g} x {k}")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.axvline(record["best_iteration"], color="0.6", lw=0.8)
    ax.set_xlabel("iteration")
    ax.set_ylabel("window loss (mean over valid rollouts)")
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("loss")
    lr = [r.get("step_lr") for r in h]
    if any(x is not None for x in lr):
        axr = ax.twinx()
        axr.step(it, [np.nan if x is None else x for x in lr], "b-", where="mid", lw=0.8)
        axr.set_yscale("log")
        axr.set_ylabel("step length of the proposal (log-gain units)", color="b", fontsize=8)


def _plot_gains(ax, record: dict, it) -> None:
    base = record["start_gains"]
    for key in record["params"]:
        n, i = key[0], int(key[1]) - 1
        ax.plot(it, [r["gains"][n][i] / base[n][i] for r in record["history"]], "-o", ms=3,
                label=key)  # fmt: skip
    ax.set_yscale("log")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.axhline(1.0, color="0.6", lw=0.8)
    ax.set_xlabel("iteration")
    ax.set_ylabel("gain / start gain (evaluated iterate)")
    ax.legend(fontsize=8, ncol=2)
    ax.set_title("gains")


def _plot_scan(ax, scan: list[dict]) -> None:
    st = [p_["step"] for p_ in scan]
    ax.plot(st, [p_["loss"] - p_["loss_start"] for p_ in scan], "k-o", ms=4, label="measured")
    ax.plot(st, [p_["predicted"] - p_["loss_start"] for p_ in scan], "b--", label="first order")
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set_xscale("log")
    # symlog: the prediction can be orders of magnitude off (exploding gradients)
    ax.set_yscale("symlog", linthresh=0.01)
    ax.set_xlabel("step along -gradient (log-gain units)")
    ax.set_ylabel("loss change from the start gains")
    ax.legend(fontsize=8)
    ax.set_title("line scan at the start")


def plot_history(record: dict, path: str | Path) -> Path:
    """tune.png: loss (its terms, accepted and rejected iterates, step length), gains
    (relative to the start) vs iteration, and the line scan when there is one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = record["history"]
    scan = record.get("line_scan") or []
    it = np.array([r["iteration"] for r in h])
    acc = np.array([bool(r["accepted"]) for r in h])
    loss = np.array([r["loss"] for r in h], float)
    fig, axes = plt.subplots(1, 3 if scan else 2, figsize=(16 if scan else 11, 4.2))
    _plot_loss(axes[0], record, it, acc, loss)
    _plot_gains(axes[1], record, it)
    if scan:
        _plot_scan(axes[2], scan)
    fig.suptitle(
        f"mjx-landing tune: {record['config']['terrain']}, "
        f"{record['n_rollouts']} window(s) of {record['windows']['ticks']} ticks"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
