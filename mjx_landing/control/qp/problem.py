"""The QP as a caller gives it and the solution it gets back: `QP`, `Solution`, `Settings`.

Names and sign conventions are qpsolvers': minimize 1/2 x'Px + q'x subject to Ax = b,
Gx <= h, lb <= x <= ub. `canonicalize` checks the shapes (at trace time, a `ValueError`
naming the field), picks the dtype and fills the absent fields; `check_warm_start`
checks a warm start against the problem's shapes.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

__all__ = [
    "DEFAULT_ITERATIONS",
    "FLOAT64_ITERATIONS",
    "NO_BOUND",
    "QP",
    "Settings",
    "Solution",
    "WARM_START_ITERATIONS",
    "canonicalize",
    "check_warm_start",
    "gradient_stop",
]

DEFAULT_ITERATIONS = 15
"""Default iteration count: cold start, float32, relative error <= 1e-3 vs qpsolvers.

The smallest count that meets 1e-3 on all of 600 controller-shaped problems (300 single,
300 double stance; `tests/qp_problems.wbc_like_problem`): the worst needs 15 (p99 13,
median 9-10); worst error at 15 iterations 9e-5, median ~1e-6.
"""

FLOAT64_ITERATIONS = 20
"""Iterations for relative error <= 1e-6 in float64, cold start: on the same 600
problems the worst needs 18 (p99 17, median 10-12); worst error at 20 iterations 3e-8."""

WARM_START_ITERATIONS = 8
"""Iterations for relative error <= 1e-3 in float32 when warm-started from the previous
tick's solution and P, q, b changed by 1%: worst of 300 problems 8 (p99 7, median 3-4).
With a 5% change the worst needs 13 (median 5)."""

NO_BOUND = 1e20
"""Bounds at or beyond this magnitude count as "no bound" (as +-inf)."""


class QP(NamedTuple):
    """Quadratic program, qpsolvers' names and meaning.

    minimize 1/2 x'Px + q'x subject to Ax = b, Gx <= h, lb <= x <= ub.

    Absent fields (None) mean no such constraint: `A`/`b` and `G`/`h` must be None
    together (zero rows), `lb = None` means -inf, `ub = None` means +inf. Zero-row
    `A` (0, n) / `G` (0, n) work too. Infinite entries of `lb`/`ub`/`h` (or beyond
    1e20 in magnitude) mean no bound on that entry; `lb == ub` fixes a variable. Only the
    symmetric part of `P` matters (it is symmetrized).
    """

    P: jax.Array
    """(n, n) positive semidefinite cost matrix."""
    q: jax.Array
    """(n,) linear cost."""
    A: jax.Array | None = None
    """(m_eq, n) equality matrix, or None."""
    b: jax.Array | None = None
    """(m_eq,) equality right-hand side, or None."""
    G: jax.Array | None = None
    """(m_in, n) inequality matrix, or None."""
    h: jax.Array | None = None
    """(m_in,) inequality right-hand side (+inf: no constraint), or None."""
    lb: jax.Array | None = None
    """(n,) lower bounds (-inf: none), or None."""
    ub: jax.Array | None = None
    """(n,) upper bounds (+inf: none), or None."""


class Solution(NamedTuple):
    """Result of `solve`; a pytree, so it vmaps, and it warm starts the next `solve`.

    Duals follow qpsolvers' convention: P x + q + A'y_eq + G'z_ineq + z_box = 0 at the
    optimum, z_ineq >= 0, z_box < 0 where the lower bound is active and > 0 where the
    upper bound is active. All fields are in the original (unscaled) units and the dtype
    of the problem; x and the duals are all the state a warm start needs.
    """

    x: jax.Array
    """(n,) primal solution."""
    y_eq: jax.Array
    """(m_eq,) multipliers of Ax = b (qpsolvers' `y`), any sign."""
    z_ineq: jax.Array
    """(m_in,) multipliers of Gx <= h (qpsolvers' `z`), >= 0."""
    z_box: jax.Array
    """(n,) multipliers of lb <= x <= ub (qpsolvers' `z_box`): < 0 lower, > 0 upper."""
    primal_residual: jax.Array
    """() max(|Ax - b|_inf, max(Gx - h)+, max(lb - x)+, max(x - ub)+), as qpsolvers."""
    dual_residual: jax.Array
    """() |Px + q + A'y_eq + G'z_ineq + z_box|_inf, as qpsolvers."""
    gap: jax.Array
    """() complementarity sum_i slack_i * dual_i over all inequality and bound rows
    (slacks clipped at 0), the interior-point duality gap; 0 at the optimum."""


class Settings(NamedTuple):
    """Solver constants (static: a different Settings compiles a different solver).

    Pairs are (float32 value, float64 value), picked by the problem's dtype.
    """

    correctors: int = 1
    """Gondzio centrality correctors per iteration (each: one more solve, no refactor)."""
    step_fraction: float = 0.99
    """Fraction of the step to the boundary of s, z > 0 that is taken."""
    reg: tuple = (1e-8, 1e-13)
    """Relative diagonal regularization of K: K_ii (1 + reg) + reg * 1e-6 * mean K_ii.
    Relative, because an absolute one damps the controller's 1e-6-curvature contact
    force directions (1e-6 relative slowed the float32 tail by several iterations)."""
    reg_dual: tuple = (1e-6, 1e-12)
    """Relative (+ absolute, same value) regularization of the Schur complement: keeps
    redundant equality rows (duplicates, zero rows) and dependent active rows solvable."""
    mu_floor: tuple = (1e-12, 1e-16)
    """Barrier parameter floor, relative to its value at the start point: low enough not
    to bias x at the accuracy each dtype reaches, high enough that z/s stays moderate, so
    that the unrolled derivative stays converged for any iteration count."""
    weight_max: tuple = (1e24, 1e40)
    """Cap on the barrier weights z/s: overflow insurance, far above what the mu floor
    lets z/s reach (a capped weight would make the unrolled derivative inexact)."""
    warm_margin: float = 1e-3
    """Warm start: scale of the lift of s_i z_i relative to the warm point's residuals on
    the new problem (see `ipm.warm_state`)."""
    aug: float = 1.0
    """Augmented-Lagrangian weight rho A'A in K, relative to mean(diag P)/mean(diag A'A)."""
    split: int = 0
    """0: the Newton matrix K is factored whole (one n x n Cholesky). k > 0: P is taken
    as block diagonal in x[:k] and x[k:] and K is factored block by block: two Choleskys
    of about n/2 (a quarter of the flops and half the memory traffic of one of size n),
    stacked into one batched call. The Newton matrix then leaves out P's off-diagonal
    blocks, but the residuals keep them, so a P with cross terms still converges (more
    slowly, as an inexact Newton method); the controller's P has none. The augmentation
    rho A'A then keeps only the rows of A that lie within one block (a row touching both
    would couple the blocks); which rows those are is read from A's values, so it adapts
    per problem (the controller's stance rows are on qdd only, its floating-base rows on
    both)."""
    unroll: int = 1
    """Iterations per step of the solver's `lax.scan` (its `unroll`): values unchanged;
    more means fewer loop trips and more fusion across iterations on a GPU, and a longer
    compile."""
    factor: str = "xla"
    """How the inverse Cholesky factors are computed: "xla" (`jnp.linalg.cholesky`, then
    `linalg.tri_inv`), "pallas" (one Triton kernel per factorization, `cholinv.inv_chol`;
    float32 on a GPU), "pallas-interpret" (that kernel through Pallas' interpreter: any
    backend, slow; for tests) or "auto" (`resolve_factor`: "pallas" for float32 on a GPU,
    else "xla"; what the controller uses). The same arithmetic up to rounding."""
    unrolled_gradient: bool = False
    """Differentiate the fixed-iteration map itself: no `stop_gradient` on the step
    lengths, the centring parameter, the mu floor and rho. The default (False) gives the
    derivative of Newton's method with frozen step lengths, which equals the solution's
    implicit-function derivative only once the iterate has converged; with a few
    warm-started iterations per control tick (the controller's 5) it is off by 15-30 %
    over a 40-tick window (tests/test_tune.py, float64 check). True gives the exact
    derivative of what the unrolled solver computes, as gradient tuning needs; values are
    the same either way."""


def gradient_stop(s: Settings):
    """`lax.stop_gradient`, or the identity with ``s.unrolled_gradient`` (see Settings)."""
    return (lambda x: x) if s.unrolled_gradient else lax.stop_gradient


# ----------------------------------------------------------------------------- checks


def _shape_error(field: str, got: tuple, want: tuple, why: str) -> ValueError:
    return ValueError(f"QP.{field} has shape {got}, expected {want} {why}")


def canonicalize(qp: QP):
    """Validate shapes (trace time), pick the dtype, fill absent fields.

    Returns (the QP with every field an array of the dtype and P symmetrized, dtype).
    """
    if not isinstance(qp, QP):
        raise TypeError(f"solve expects a QP, got {type(qp).__name__}")
    present = [jnp.asarray(v) for v in qp if v is not None]
    dtype = jnp.result_type(*present)
    if not jnp.issubdtype(dtype, jnp.floating):
        dtype = jnp.result_type(float)  # ints etc.: JAX's default float

    def arr(v):
        return None if v is None else jnp.asarray(v, dtype)

    P, q, A, b, G, h, lb, ub = (arr(v) for v in qp)
    if P.ndim != 2 or P.shape[0] != P.shape[1]:
        raise ValueError(f"QP.P has shape {P.shape}, expected a square (n, n) matrix")
    n = P.shape[0]
    if q.shape != (n,):
        raise _shape_error("q", q.shape, (n,), "to match P's size")
    for mat, vec, M, v in (("A", "b", A, b), ("G", "h", G, h)):
        if (M is None) != (v is None):
            raise ValueError(f"QP.{mat} and QP.{vec} must both be given or both be None")
        if M is None:
            continue
        if M.ndim != 2 or M.shape[1] != n:
            raise _shape_error(mat, M.shape, ("m", n), "to match P's size")
        if v.shape != (M.shape[0],):
            raise _shape_error(vec, v.shape, (M.shape[0],), f"to match {mat}'s rows")
    for name, v in (("lb", lb), ("ub", ub)):
        if v is not None and v.shape != (n,):
            raise _shape_error(name, v.shape, (n,), "to match P's size")
    if A is None:
        A, b = jnp.zeros((0, n), dtype), jnp.zeros((0,), dtype)
    if G is None:
        G, h = jnp.zeros((0, n), dtype), jnp.zeros((0,), dtype)
    if lb is None:
        lb = jnp.full((n,), -jnp.inf, dtype)
    if ub is None:
        ub = jnp.full((n,), jnp.inf, dtype)
    P = 0.5 * (P + P.T)
    return QP(P, q, A, b, G, h, lb, ub), dtype


def check_warm_start(ws: Solution, n: int, m_eq: int, m_in: int) -> None:
    """Raise unless ``ws`` is a `Solution` of a problem with these shapes."""
    if not isinstance(ws, Solution):
        raise TypeError(f"warm_start must be a Solution, got {type(ws).__name__}")
    want = {"x": (n,), "y_eq": (m_eq,), "z_ineq": (m_in,), "z_box": (n,)}
    for field, shape in want.items():
        got = jnp.shape(getattr(ws, field))
        if got != shape:
            raise ValueError(
                f"warm_start.{field} has shape {got}, expected {shape} to match the QP"
            )
