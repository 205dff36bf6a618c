"""Dense, fixed-iteration, differentiable QP solver in pure JAX (primal-dual interior point).

Solves

    minimize    1/2 x'Px + q'x
    subject to  Ax = b,  Gx <= h,  lb <= x <= ub

with qpsolvers' names for the data (`QP`) and qpsolvers' sign convention for the duals
(`Solution`). It is written for the whole-body controller, which calls it 1000 times per
simulated second inside `jit` + `vmap` over thousands of rollouts and differentiates
through it, so:

* every shape is fixed at trace time and checked then (`ValueError` naming the field);
* it runs a fixed number of iterations in `lax.scan` -- no data-dependent loop, no
  while_loop -- so it jits and vmaps, and reverse-mode `jax.grad` goes through the
  unrolled iterations;
* it is dense (n = 60 in the controller, where a 60x60 Cholesky factor is cheap);
* the dtype follows the inputs (float32 or float64);
* it never produces NaN/inf on a valid (convex, feasible) problem, for any iteration
  count: every division is guarded and infinite bounds never meet arithmetic.

Modules: `problem` (`QP`, `Solution`, `Settings`, the iteration counts, the shape
checks), `stacked` (the solver's row form of the problem and the way back to a
`Solution`), `linalg` (the block factorization of the Newton system, `tri_inv`,
`inv_factor`, `resolve_factor`) and `ipm` (the iterations, the start points, `solve`).

Why an interior-point method and not OSQP-style ADMM
----------------------------------------------------
Dense OSQP-style ADMM (Ruiz equilibration, cost scaling, per-row rho with x1000 on
equalities, sigma = 1e-6, alpha = 1.6, rho adapted between segments) was measured on
the controller-shaped family of `tests/qp_problems.py`: there the contact forces are
determined only through the 1e-6..1e-4 regularization in the null space of the
floating-base equations, far too ill-conditioned for a first-order method. Worst
cold-start relative error vs qpsolvers over 12-20 problems: float32 0.86 after 25
iterations, 0.80 after 100, 0.7 after 400, 0.37 after 3000 (stalled at float32
round-off); float64 0.45 after 400, 0.15 after 2000, 2.8e-3 after 8000. The target is
1e-3 in float32 and one ADMM iteration costs about 1/20 of an interior-point iteration,
so ADMM cannot compete. The interior-point method here reaches 1e-3 in float32 within
15 iterations and 1e-6 in float64 within 18, on 600 problems (see the constants).

Algorithm
---------
Primal-dual interior point, Mehrotra predictor-corrector (Nocedal & Wright 16.6), one
factorization per iteration, everything dense and branch-free:

* Rows: inequalities are stacked as [G; -I; I] x <= [h; -lb; ub] with slacks s > 0 and
  duals z > 0. Rows whose bound is infinite are masked out (they never meet arithmetic);
  a variable with lb == ub is fixed: it starts at lb, its Newton step is 0, and its
  `z_box` is whatever closes stationarity. Equalities keep multipliers y.
* Newton system: the bound rows are eliminated into K = P + rho A'A + diag(z/s)
  (diagonal weights, however large, do not hurt a Cholesky factorization; rho A'A is
  compensated in the right-hand side and keeps K definite where P is only semidefinite
  but the equalities pin x). The equality and G rows stay in a Schur complement
  C K^-1 C' + diag(reg, s/z) with C = [A; G], instead of forming G' diag(z/s) G: that
  cancels catastrophically in float32 once a dense row is active (z/s ~ 1e9 next to the
  1e-6 curvatures of the contact forces; it gave NaN on qpsolvers' qptest and with
  torque-limit rows). Both matrices get a relative diagonal regularization (`reg`,
  `reg_dual`: redundant or zero equality rows stay solvable), are Cholesky-factored,
  and their triangular factors are inverted by recursive doubling (`linalg.tri_inv`:
  batched matmuls; batched triangular solves with many right-hand sides are slow on
  XLA:CPU and serial on GPUs), so that every solve is a few matvecs.
* Each iteration: predictor (affine) direction, centring sigma = (mu_aff / mu)^3,
  corrector, `correctors` Gondzio centrality correctors (each kept only if it lengthens
  the step), then `step_fraction` = 0.99 of the step to the boundary, one length for
  primal and dual variables.
* Start: Mehrotra's heuristic on the least-squares KKT point with unit weights,
  computed inside scan step 0 with that step's factorization (one factorization in the
  compiled graph, not two).
* Safety: the barrier target never goes below `mu_floor` times its value at the start
  point, s and z never below sqrt(tiny), z/s never above `weight_max`, every division
  has a guarded denominator; so no NaN/inf for any iteration count, and the unrolled
  derivative stays converged however many iterations run (it matches finite
  differences to 1e-11 in float64 from 15 to 100 iterations).
* Gradients: step lengths and sigma are `stop_gradient`'ed (they are non-smooth
  functions of the iterate); the derivative is then that of Newton's method with fixed
  step lengths, which converges to the implicit-function derivative of the solution.
  `Settings.unrolled_gradient` drops those stop_gradients instead: the exact derivative
  of the fixed-iteration map, for few unconverged iterations (gradient tuning).
* No Ruiz equilibration: a Newton step is invariant to diagonal scaling except through
  the start point and the regularization, and on the family the unscaled start point
  converged faster (worst 12/13 vs 13/14 iterations over 200 problems); float32
  robustness comes from the Schur formulation and the relative regularization instead.

Warm start: x, y and the duals of a previous `Solution`; the slacks are recomputed for
the new problem, then each product s_i z_i is lifted to at least mu_ws = `warm_margin` *
(|dual residual| max|slack| + |primal residual| max|z|) of the warm point on the new
problem: an exact solution stays where it is (mu_ws ~ 0), a stale one is re-centred in
proportion to how stale it is (`ipm.warm_state`).
"""

from __future__ import annotations

from mjx_landing.control.qp.ipm import solve, solve_with_history
from mjx_landing.control.qp.linalg import FACTORS, inv_factor, resolve_factor, tri_inv
from mjx_landing.control.qp.problem import (
    DEFAULT_ITERATIONS,
    FLOAT64_ITERATIONS,
    QP,
    WARM_START_ITERATIONS,
    Settings,
    Solution,
)

__all__ = [
    "DEFAULT_ITERATIONS",
    "FACTORS",
    "FLOAT64_ITERATIONS",
    "QP",
    "Settings",
    "Solution",
    "WARM_START_ITERATIONS",
    "inv_factor",
    "resolve_factor",
    "solve",
    "solve_with_history",
    "tri_inv",
]
