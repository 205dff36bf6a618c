"""Adam with step rejection on the window loss (`optimize`), and the `line_scan`
diagnostic along minus the gradient.

Both take ``value_and_grad``: theta (P,) -> (J (R,), G (R, P), WindowAux), as
`GradProblem.value_and_grad` (or its smoothed version); numpy here, optax for Adam.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from mjx_landing.config.gains import GainSet
from mjx_landing.tuning.grad.config import TuneConfig
from mjx_landing.tuning.grad.objective import gains_from_theta, masked_mean_grad


def better(a: dict, b: dict | None) -> bool:
    """Whether evaluated iterate `a` beats `b` on the training batch: fewer failed
    windows first (a loss averaged over other rollouts is not comparable), then a lower
    mean window loss. A NaN loss (every window failed) never wins."""
    if not math.isfinite(a["loss"]):
        return False
    if b is None:
        return True
    if a["n_masked"] != b["n_masked"]:
        return a["n_masked"] < b["n_masked"]
    return a["loss"] < b["loss"]


def line_scan(value_and_grad, theta, g, steps: Sequence[float], J0, G0, ok0) -> list[dict]:
    """The training loss along u = -g/|g| (log-gain units) at each step length in `steps`.

    `g`: the tuner's direction (robust mean gradient); `J0` (R,), `G0` (R, P), `ok0` (R,):
    per-rollout losses, gradients and validity at theta. Each point is the mean over the
    rollouts valid both at theta and there (so it is comparable with the start), next to
    the first-order prediction mean(J0) + s mean(G0) . u: where they part, the step is
    past the scale on which the window loss is smooth (contact events, the QP's active
    set), or the gradient is wrong.
    """
    u = -np.asarray(g, float) / max(float(np.linalg.norm(g)), 1e-30)
    out = []
    for s in steps:
        J, _, aux = value_and_grad(np.asarray(theta, float) + s * u)
        ok = ok0 & np.asarray(aux.alive, bool) & np.isfinite(J)
        base = float(np.mean(J0[ok])) if ok.any() else math.nan
        slope = float(np.mean(G0[ok], axis=0) @ u) if ok.any() else math.nan
        out.append(
            {
                "step": float(s),
                "loss": float(np.mean(J[ok])) if ok.any() else math.nan,
                "loss_start": base,
                "predicted": base + s * slope,
                "loss_per_rollout": [float(x) for x in J],
                "predicted_per_rollout": [float(x) for x in J0 + s * (G0 @ u)],
                "n_valid": int(ok.sum()),
            }
        )
    return out


def evaluate(value_and_grad, theta, base: GainSet, names: Sequence[str]):
    """One evaluation of an iterate: its history record (without the step and verdict
    entries, which `optimize` adds), per-rollout J and G, and the valid rollouts."""
    J, G, aux = value_and_grad(theta)
    loss, g, ok = masked_mean_grad(J, G, aux, robust=True)
    gnorm = float(np.linalg.norm(g))
    norms = np.linalg.norm(np.where(np.isfinite(G), G, 0.0), axis=1)
    # the gradient of the mean loss (no per-rollout capping): first-order predictions
    g_mean = G[ok].mean(axis=0) if ok.any() else np.zeros(len(names))
    rec = {
        "loss": loss,
        "loss_terms": {
            k: float(np.asarray(getattr(aux, k))[ok].mean()) if ok.any() else math.nan
            for k in ("com", "zmp", "foot_z", "impact")
        },
        "loss_per_rollout": [float(x) for x in J],
        "n_valid": int(ok.sum()),
        "n_masked": int((~ok).sum()),
        "theta": [float(x) for x in theta],
        "gains": gains_from_theta(theta, base, names),
        "grad": [float(x) for x in g],
        "grad_of_mean": [float(x) for x in g_mean],
        # whether capping the per-rollout norms (robust) turned the step direction
        # away from the gradient of the mean loss
        "cos_grad_vs_grad_of_mean": float(
            g @ g_mean / max(gnorm * float(np.linalg.norm(g_mean)), 1e-30)
        ),
        "grad_norm": gnorm,
        "grad_norm_per_rollout": [float(x) for x in norms],
    }
    return rec, g, np.asarray(J, float), G, ok


def _print_iteration(rec: dict, n_rollouts: int, scan: list[dict]) -> None:
    it = rec["iteration"]
    verdict = "start" if it == 0 else ("accepted" if rec["accepted"] else "rejected")
    print(
        f"iteration {it:3d}: loss {rec['loss']:.5g} (valid {rec['n_valid']}/{n_rollouts}), "
        f"{verdict}, |grad| {rec['grad_norm']:.3g}, next lr {rec['lr_next']}, "
        f"{rec['seconds']:.1f} s",
        flush=True,
    )
    for p in scan if it == 0 else ():
        print(
            f"  line scan along -grad: step {p['step']:g}: loss {p['loss']:.5g} "
            f"(first order {p['predicted']:.5g}, start {p['loss_start']:.5g})",
            flush=True,
        )


def optimize(
    value_and_grad,
    cfg: TuneConfig,
    base: GainSet,
    line_scan_steps: Sequence[float] = (),
    verbose: bool = True,
    timings: dict | None = None,
) -> tuple[list[dict], list[dict], dict]:
    """Adam with step rejection on the window loss; returns (history, line scan, best).

    Adam (optax `scale_by_adam` after a global-norm clip of the robust mean gradient,
    `masked_mean_grad`) proposes each iterate; it is evaluated (the value_and_grad call
    that gives the next gradient) and accepted when it beats the best so far (`better`).
    Otherwise the step is rejected: back to the best iterate and its Adam direction,
    with half the step length, which stays halved. The result is the best iterate, so
    the training loss cannot end above the start.
    """
    import jax.numpy as jnp
    import optax

    names = cfg.param_names
    timings = {} if timings is None else timings
    opt = optax.chain(optax.clip_by_global_norm(cfg.clip), optax.scale_by_adam())
    theta = np.zeros(len(names))
    state = opt.init(jnp.zeros(len(names), jnp.float32))
    lr = cfg.lr
    best = None  # the best evaluated record so far
    best_dir = None  # Adam's direction at the best iterate (unit step length)
    best_theta = theta
    step_lr, predicted = None, None
    history: list[dict] = []
    scan: list[dict] = []
    for it in range(cfg.iterations + 1):
        ti = time.perf_counter()
        rec, g, J, G, ok = evaluate(value_and_grad, theta, base, names)
        rec = {"iteration": it, **rec}
        # the step that proposed this iterate: its length (log units, per Adam's unit
        # direction) and the change of the loss its gradient predicted
        rec["step_lr"] = step_lr
        rec["predicted_change"] = predicted
        rec["change"] = None if best is None else rec["loss"] - best["loss"]
        rec["accepted"] = better(rec, best)
        if it == 0 and line_scan_steps and ok.any():
            ts = time.perf_counter()
            scan = line_scan(value_and_grad, theta, g, line_scan_steps, J, G, ok)
            timings["line_scan_s"] = time.perf_counter() - ts
        if rec["accepted"]:
            best, best_theta = rec, theta
            if it < cfg.iterations:
                d, state = opt.update(jnp.asarray(g, jnp.float32), state)
                best_dir = -np.asarray(d, float)
        elif best is not None:
            lr *= 0.5
        if best is None:  # iteration 0 failed on every window: nothing to step from
            rec["lr_next"] = None
            rec["seconds"] = time.perf_counter() - ti
            history.append(rec)
            break
        rec["lr_next"] = lr if it < cfg.iterations else None
        if it < cfg.iterations:
            theta = np.clip(best_theta + lr * best_dir, -cfg.max_log_ratio, cfg.max_log_ratio)
            step_lr = lr
            predicted = float(np.asarray(best["grad_of_mean"]) @ (theta - best_theta))
        rec["seconds"] = time.perf_counter() - ti
        history.append(rec)
        if verbose:
            _print_iteration(rec, len(J), scan)
    if best is None:
        best = history[0]
    return history, scan, best
