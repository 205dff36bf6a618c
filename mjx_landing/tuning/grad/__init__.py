"""`mjx-landing tune --method grad`: gradient-based tuning of the HAC admittance gains.

The gains of eq. (13), b1..b3 and k1..k3 (optionally m1..m3), are optimized with Adam
(optax) and step rejection on a smooth landing objective, differentiated with `jax.grad`
through the MJX physics, the whole-body controller and the unrolled interior-point QP
(`control.qp` with ``unrolled_gradient``: the exact derivative of its iterations, no
stop_gradient), on a batch of terrains of one preset (Experiment 2 by default).

Modules: `config` (`TuneConfig`, `make_config`: every check, no JAX), `objective`
(windows, theta <-> gains, the window loss, smoothing, masked gradients), `problem`
(`GradProblem`, `build_problem`), `optimizer` (`optimize`, `line_scan`), `report`
(tune.json, tuned_gains.toml, tune.md, tune.png) and `run` (`run_tune`, the held-out
comparison, `tune`). The command line is `mjx_landing.cli.tune`. Nothing here imports
JAX at import time.

Parameterization
----------------
theta (P,) is the log of each tuned gain relative to its starting value (``--init``,
Table I's ``proposed`` by default): gain = gain0 * exp(theta). The gains stay positive,
and one Adam step of ``lr`` changes every gain by about the same relative amount,
whatever its units. theta is kept within +-``--max-log-ratio`` (ln 10 by default: a
factor of 10 either way) after each step.

Objective (per rollout window, `LossWeights`)
---------------------------------------------
Over the ticks of the window, with L = 1 cm and W = m g the robot's weight::

    J = w_com  mean_t |c_ref,xy - c_xy|^2 / L^2              CoM tracking
      + w_zmp  mean_t |p_ref - p|^2 / L^2                    ZMP tracking (`smooth_zmp`)
      + w_z    mean_t [pose task on] (z_d* - z)^2 / L^2      landing-foot z vs x_d* (eq. 11)
      + w_f    T log mean_t exp(F_z / (W T))                 soft peak of the landing
                                                             foot's normal force (T = 0.1)

(w_com, w_zmp, w_z, w_f) = (10, 0.01, 10, 1): the same quantities as the rollout's
metrics (`rollout.Monitor`), made smooth: squares instead of RMS/max, a log-mean-exp soft
maximum instead of the peak force. Ticks after a failure (the rollout is frozen,
`rollout.make_tick`) add nothing. The ZMP is that of both feet's wrenches together
(`smooth_zmp`), not the metrics' one, which drops a foot under 30 N and jumps by
several cm whenever the landing foot's load crosses 30 N. "Smooth" still holds only
between contact events: contact onsets (a heel that bounces, toe spheres touching
down) happen at whole physics steps, so the window loss is piecewise smooth with small
jumps across an impact (tests/test_tune.py measures them).

Horizon
-------
One window per landing (``--landings``, default the preset's first tile landing: 3 of
exp2), ``--window`` s long (0.3 s = 300 control ticks), starting on a 25-tick grid at
the last point before HAC engages on the landing foot. The start is searched, rollout by
rollout, from swing phase 0.5 -- where HAC's window opens (`SwingParams.hac_window`):
before it the admittance state is zero whatever the gains -- to 0.2 s after the planned
touchdown (on flat ground the foot lags its reference by ~1 cm and touches down ~0.1 s
late; an Exp. 2 tile can be met as early as phase ~0.6). Before HAC engages nothing in
this landing depends on the gains, so starting there loses nothing of it, and the window
covers the impact, the admittance transient and the heel roll (0.1 s) with the start of
the double support. The state at the window start is simulated once, without
gradients, with the start gains and the full MJX solver, and saved; every iteration
restarts from it. So the gradient is truncated: it ignores how the gains change the
earlier (flat) landings and what happens after the window. With heel strike, HAC
integrates only up to the planned touchdown and holds through the heel roll (`hac.py`):
a window whose contact is detected at or after the planned touchdown (a tile at or below
the plan) does not depend on the gains at all, and its gradient is exactly zero (2 of 4
training windows in reports/tune_cpu). `jax.checkpoint` on each tick
keeps memory to one carry per tick (without it the compile takes longer, not shorter).

Cost on CPU (2 cores): one gradient evaluation costs ~10-20 ms per tick and rollout
(a 300-tick window of 2 rollouts: ~11 s), several times the forward tick, and compiling
it takes 5-7 min; on a GPU the batch over terrains amortizes both.

MJX's constraint solver runs a `lax.while_loop` that reverse-mode AD cannot go through;
inside the differentiated window the model runs one Newton iteration of it per physics
step, the only path MJX takes without the loop (`TuneConfig.grad_solver_iterations`,
no CLI flag: any other value fails in jax.grad); its line search is a scan. That is a
different simulator through an impact: ``--solver-check`` records the window loss at
the start gains under both solvers in tune.json (measured on 2 exp2 terrains: 3.18 and
4.34 with one iteration vs 2.62 and 3.16 converged, i.e. 22-37 % higher).

Failed rollouts
---------------
Per-rollout gradients (vmap of value_and_grad) are averaged over the rollouts that are
still alive at the window end and whose loss and gradient are finite; the others are
counted (``n_masked``) and left out, so a fall can neither give NaN nor pull the
gains. Through an impact the per-rollout gradient norms spread over orders of magnitude
(stiff contact: see tests/test_tune.py), so each is first scaled down to the batch's
median norm (`masked_mean_grad(robust=True)`); the mean is clipped to global norm
``--clip`` before Adam. Gain-insensitive windows (zero gradient) count in that median:
when they are the majority the cap, and so the step direction, is zero.

Optimizer
---------
Adam's direction (optax `scale_by_adam` after a ``--clip`` global-norm clip of the
robust mean gradient) times a step length ``--lr`` that lives outside optax, with step
rejection (`optimize`): each proposed iterate is evaluated by the value_and_grad call
that also gives its gradient; when it does not beat the best iterate so far (fewer failed
windows, or as many and a lower mean loss) it is rejected, and the next proposal goes
back to the best iterate along the same direction with half the step length (halved for
good). Adam's first steps move every gain by about ``lr`` in log units (the sign of the
gradient), far beyond the ~1e-4 on which the window loss is smooth (tests/test_tune.py),
so a plain Adam run follows the loss's jumps as much as its slope; with rejection the
result, the best iterate, can only be at or below the start on the training windows.
``--line-scan`` records the training loss along minus the gradient at a few step lengths
next to its first-order prediction.

Comparison
----------
After tuning, the tuned gains, ``proposed`` and the ``--compare FILE.toml`` gains (if
given) run the full 10-step rollout (`sim.runner.ChunkRunner` through
`campaign.run_sweep`, as `table2`) on ``--holdout`` terrains of ``--holdout-seed``, which
differ from the training terrains; ``tune.md`` reports success ratios and errors.

Outputs in ``--out``: tune.json, tuned_gains.toml (loadable by ``table2 --gains``),
tune.png, tune.md, and holdout/ (a sweep folder) when held-out terrains are run.
"""

from mjx_landing.tuning.grad.config import (
    BK_NAMES,
    FINAL_NAME,
    M_NAMES,
    METHODS,
    SMOOTH_ESTIMATORS,
    TUNED_NAME,
    LossWeights,
    TuneConfig,
    config_json,
    gain_lists,
    line_scan_steps,
    make_config,
)
from mjx_landing.tuning.grad.objective import (
    WindowAux,
    Windows,
    gains_from_theta,
    landing_windows,
    make_window_loss,
    masked_mean_grad,
    smooth_zmp,
    smoothed_value_and_grad,
    theta_to_gains,
)
from mjx_landing.tuning.grad.optimizer import line_scan, optimize
from mjx_landing.tuning.grad.problem import GradProblem, build_problem, exact_solver_loss
from mjx_landing.tuning.grad.report import (
    plot_history,
    write_markdown,
    write_record,
    write_tuned_gains,
)
from mjx_landing.tuning.grad.run import (
    evaluate_holdout,
    holdout_spec,
    run_tune,
    tune,
    tuned_gain_set,
)

__all__ = [
    "BK_NAMES",
    "FINAL_NAME",
    "METHODS",
    "M_NAMES",
    "SMOOTH_ESTIMATORS",
    "TUNED_NAME",
    "GradProblem",
    "LossWeights",
    "TuneConfig",
    "WindowAux",
    "Windows",
    "build_problem",
    "config_json",
    "evaluate_holdout",
    "exact_solver_loss",
    "gain_lists",
    "gains_from_theta",
    "holdout_spec",
    "landing_windows",
    "line_scan",
    "line_scan_steps",
    "make_config",
    "make_window_loss",
    "masked_mean_grad",
    "optimize",
    "plot_history",
    "run_tune",
    "smooth_zmp",
    "smoothed_value_and_grad",
    "theta_to_gains",
    "tune",
    "tuned_gain_set",
    "write_markdown",
    "write_record",
    "write_tuned_gains",
]
