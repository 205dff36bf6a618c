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

Why an interior-point method and not OSQP-style ADMM
----------------------------------------------------
The issue recommended dense OSQP-style ADMM (Ruiz equilibration, cost scaling, per-row
rho with x1000 on equalities, sigma = 1e-6, alpha = 1.6, rho adapted between segments).
That was built first and measured on the controller-shaped family of
`tests/qp_problems.py`: there the contact forces are determined only through the
1e-6..1e-4 regularization in the null space of the floating-base equations, far too
ill-conditioned for a first-order method. Worst cold-start relative error vs qpsolvers
over 12-20 problems: float32 0.86 after 25 iterations, 0.80 after 100, 0.7 after 400,
0.37 after 3000 (stalled at float32 round-off); float64 0.45 after 400, 0.15 after
2000, 2.8e-3 after 8000. The target is 1e-3 in float32 and one ADMM iteration costs
about 1/20 of an interior-point iteration, so ADMM cannot compete. The interior-point
method below reaches 1e-3 in float32 within 15 iterations and 1e-6 in float64 within
18, on 600 problems (see the constants).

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
  and their triangular factors are inverted by recursive doubling (`_tri_inv`: batched
  matmuls; batched triangular solves with many right-hand sides are slow on XLA:CPU and
  serial on GPUs), so that every solve is a few matvecs.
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
proportion to how stale it is.
"""

from __future__ import annotations

import operator
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

__all__ = [
    "DEFAULT_ITERATIONS",
    "FLOAT64_ITERATIONS",
    "QP",
    "Settings",
    "Solution",
    "WARM_START_ITERATIONS",
    "solve",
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

# Bounds at or beyond this magnitude count as "no bound" (as +-inf).
_BIG = 1e20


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
    the new problem (see the module docstring)."""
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
    `_tri_inv`), "pallas" (one Triton kernel per factorization, `cholinv.inv_chol`;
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


# ----------------------------------------------------------------------------- checks


def _shape_error(field: str, got: tuple, want: tuple, why: str) -> ValueError:
    return ValueError(f"QP.{field} has shape {got}, expected {want} {why}")


def _canonicalize(qp: QP):
    """Validate shapes (trace time), pick the dtype, fill absent fields."""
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


def _check_warm_start(ws: Solution, n: int, m_eq: int, m_in: int) -> None:
    if not isinstance(ws, Solution):
        raise TypeError(f"warm_start must be a Solution, got {type(ws).__name__}")
    want = {"x": (n,), "y_eq": (m_eq,), "z_ineq": (m_in,), "z_box": (n,)}
    for field, shape in want.items():
        got = jnp.shape(getattr(ws, field))
        if got != shape:
            raise ValueError(
                f"warm_start.{field} has shape {got}, expected {shape} to match the QP"
            )


# ------------------------------------------------------------------- interior point


class _Data(NamedTuple):
    """The problem with inequality rows stacked as [G; -I; I] x <= h ("rows", m_in + 2n)."""

    P: jax.Array  # (n, n)
    q: jax.Array  # (n,)
    A: jax.Array  # (m_eq, n)
    b: jax.Array  # (m_eq,)
    G: jax.Array  # (m_in, n)
    h: jax.Array  # (m_in + 2n,) [h; -lb; ub], 0 where not act
    act: jax.Array  # (m_in + 2n,) bool: the row exists (finite bound, variable not fixed)
    free: jax.Array  # (n,) bool: not fixed by lb == ub
    x_fixed: jax.Array  # (n,) value of fixed variables (0 elsewhere)
    Cf: jax.Array  # (m_eq + m_in, n) [A; G], columns of fixed variables and absent G
    # rows zeroed
    rho: jax.Array  # () augmented-Lagrangian weight, see `_factor`; with Settings.split
    # (m_eq,): each equality row's (0 for rows that touch both blocks)
    PA: jax.Array  # (n, n) P + Af' diag(rho) Af
    split: int  # Settings.split (static)


class _State(NamedTuple):
    x: jax.Array  # (n,)
    y: jax.Array  # (m_eq,)
    z: jax.Array  # (m_in + 2n,) duals of the rows: > 0 on act rows, 0 elsewhere
    s: jax.Array  # (m_in + 2n,) slacks of the rows: > 0 on act rows, 1 elsewhere


class _Factor(NamedTuple):
    Li: jax.Array  # (n, n) inverse Cholesky factor of K (see `_factor`); with
    # Settings.split k, (2, N, N): the inverse factors of K's blocks x[:k], x[k:], each
    # padded with an identity to N = max(k, n - k)
    V: jax.Array  # (n, m_eq + m_in) Li [A; G]' (columns of fixed variables zeroed)
    Lsi: jax.Array  # (m_eq + m_in, m_eq + m_in) inverse Cholesky factor of the Schur matrix


def _gmul(d: _Data, x):
    """[G; -I; I] x."""
    return jnp.concatenate([d.G @ x, -x, x])


def _gtmul(d: _Data, w):
    """[G; -I; I]' w."""
    m_in, n = d.G.shape
    return d.G.T @ w[:m_in] - w[m_in : m_in + n] + w[m_in + n :]


def _boxtmul(d: _Data, w):
    """[0; -I; I]' w: the bound rows' part of `_gtmul`."""
    m_in, n = d.G.shape
    return w[m_in + n :] - w[m_in : m_in + n]


def _diag_blocks(L, t):
    """The (N/t, t, t) diagonal blocks of the (N, N) matrix L."""
    k = L.shape[0] // t
    # (k, k, t, t) blocks in row-major order; the diagonal ones are every (k+1)-th: a
    # strided slice (cheap to compile), not a gather.
    return L.reshape(k, t, k, t).transpose(0, 2, 1, 3).reshape(k * k, t, t)[:: k + 1]


def _tri_inv(L):
    """Inverse of a lower-triangular (n, n) matrix with batched matmuls only.

    Recursive doubling: with X = inverses of the diagonal blocks of size t, the blocks of
    size 2t are [[L11, 0], [L21, L22]]^-1 = [[X1, 0], [-X2 L21 X1, X2]], for all blocks
    at once (one batched matmul pair per level, log2(n) levels, ~n^3/3 flops). Batched
    triangular solves with a matrix right-hand side are slow on XLA:CPU (and serial on
    GPUs); this keeps the compiled graph small (few distinct shapes) and turns every
    later solve into matvecs.
    """
    n = L.shape[-1]
    if n == 0:
        return L
    Lp = _pad_identity(L, 1 << (n - 1).bit_length())  # to a power of 2
    N = Lp.shape[0]
    X = (1.0 / jnp.diagonal(Lp))[:, None, None]  # (N, 1, 1)
    t = 1
    while t < N:
        L21 = _diag_blocks(Lp, 2 * t)[:, t:, :t]  # (N/2t, t, t)
        X1, X2 = X[0::2], X[1::2]
        B = -(X2 @ (L21 @ X1))
        top = jnp.concatenate([X1, jnp.zeros_like(X1)], -1)
        X = jnp.concatenate([top, jnp.concatenate([B, X2], -1)], -2)
        t *= 2
    return X[0, :n, :n]


def _half(n: int, k: int) -> int:
    """Size of the padded blocks of a split at k (Settings.split)."""
    return max(k, n - k)


def _pad_identity(M, N: int):
    """The (m, m) matrix M padded to (N, N) with an identity block."""
    m = M.shape[0]
    return jnp.pad(M, ((0, N - m), (0, N - m))) + jnp.diag(jnp.arange(N) >= m).astype(M.dtype)


def _li_mul(d, Li, r, transpose: bool = False):
    """Li @ r (Li' @ r with `transpose`) for r of shape (n,) or (n, c).

    With Settings.split, Li is the (2, N, N) stack of the blocks' inverse factors: r's
    rows x[:k] and x[k:] are padded to N, multiplied in one batched product, unpadded.
    """
    if not d.split:
        return (Li.T if transpose else Li) @ r
    n, k = d.P.shape[0], d.split
    N = _half(n, k)
    pad = [(0, 0)] * (r.ndim - 1)
    rb = jnp.stack([jnp.pad(r[:k], [(0, N - k)] + pad), jnp.pad(r[k:], [(0, N - n + k)] + pad)])
    out = jnp.einsum("bji,bj...->bi..." if transpose else "bij,bj...->bi...", Li, rb)
    return jnp.concatenate([out[0, :k], out[1, : n - k]])


def _regularized(M, rel, absolute):
    """M + diag(rel |M_ii| + absolute): relative, so it never swamps small curvatures."""
    return M + jnp.diag(rel * jnp.abs(jnp.diagonal(M)) + absolute)


FACTORS = ("xla", "pallas", "pallas-interpret", "auto")
"""The values of Settings.factor."""


def resolve_factor(factor: str, dtype) -> str:
    """Settings.factor "auto": the Pallas kernel for a float32 problem on a GPU (on an
    H100 2.3x faster than XLA's Cholesky and inverse on the controller's Newton blocks,
    and exact in float32 where XLA's matmuls round to TF32), XLA otherwise."""
    if factor != "auto":
        return factor
    f32 = jnp.dtype(dtype) == jnp.float32
    return "pallas" if f32 and jax.default_backend() == "gpu" else "xla"


def _inv_factor(M, factor: str):
    """L^-1 of the Cholesky factor L of each SPD matrix in M (..., n, n)."""
    if factor == "xla":
        inv = _tri_inv
        for _ in range(M.ndim - 2):
            inv = jax.vmap(inv)
        return inv(jnp.linalg.cholesky(M))
    from mjx_landing.control import cholinv

    return cholinv.inv_chol(M, interpret=factor == "pallas-interpret")


def _factor(d: _Data, st: _State, reg, reg_dual, weight_max, factor: str = "xla") -> _Factor:
    """Factor the Newton system at `st`.

    Bound rows are eliminated into K = P + rho A'A + diag(z/s of the bound rows) (fixed
    variables: identity rows/columns): diagonal weights, however large, are harmless to a
    Cholesky factorization. Equality rows and G rows stay in a Schur complement
    C K^-1 C' + diag(reg, s/z) with C = [A; G]: forming G' diag(z/s) G instead would
    cancel catastrophically in float32 once a dense row is active (z/s ~ 1e9). The
    augmented-Lagrangian term rho A'A (compensated in `_newton`, so the step is
    unchanged) keeps K positive definite where P is only semidefinite but the equalities
    pin the solution.
    """
    m_in, n = d.G.shape
    m_eq = d.A.shape[0]
    act = d.act
    s_safe = jnp.where(act, st.s, 1.0)
    w = jnp.minimum(jnp.where(act, st.z / s_safe, 0.0), weight_max)
    f = d.free.astype(d.P.dtype)
    H = d.PA + jnp.diag(w[m_in : m_in + n] + w[m_in + n :])
    K = f[:, None] * H * f[None, :] + jnp.diag(1 - f)
    absolute = reg * 1e-6 * jnp.mean(jnp.abs(jnp.diagonal(K)))
    K = _regularized(K, reg, absolute)
    if d.split:
        # Both diagonal blocks in one batched factorization (P's cross blocks are left
        # out of the Newton matrix, see Settings.split).
        k = d.split
        N = _half(n, k)
        blocks = jnp.stack([_pad_identity(K[:k, :k], N), _pad_identity(K[k:, k:], N)])
        Li = _inv_factor(blocks, factor)
    else:
        Li = _inv_factor(K, factor)
    V = _li_mul(d, Li, d.Cf.T)
    S = V.T @ V
    # G rows: + s/z (inverse weight, >= 1/weight_max); absent rows: 1 (their C row is 0).
    z_g = jnp.maximum(st.z[:m_in], 1 / weight_max)
    inv_w = jnp.where(act[:m_in], st.s[:m_in] / z_g, 1.0)
    extra = jnp.concatenate([jnp.zeros((m_eq,), S.dtype), inv_w])
    S = S + jnp.diag(extra)
    Lsi = _inv_factor(_regularized(S, reg_dual, reg_dual), factor)
    return _Factor(Li, V, Lsi)


def _newton(d: _Data, fac: _Factor, r1, r2):
    """Solve [[K, C'], [C, -D]] [dx; u] = [r1; r2] via the Schur complement on C = [A; G].

    K contains rho A'A, so the first row is K dx + C'u = r1 + rho A'r2[:m_eq] (the same
    solution as with P alone, since A dx = r2[:m_eq]).
    """
    m_eq = d.A.shape[0]
    if d.split:  # rho per row (Settings.split)
        r1 = r1 + d.Cf[:m_eq].T @ (d.rho * r2[:m_eq])
    else:  # scalar rho, in this order: the dense solver's float32 rounding stays as it was
        r1 = r1 + d.rho * (d.Cf[:m_eq].T @ r2[:m_eq])
    t = _li_mul(d, fac.Li, r1)
    u = fac.Lsi.T @ (fac.Lsi @ (fac.V.T @ t - r2))
    dx = _li_mul(d, fac.Li, t - fac.V @ u, transpose=True)
    return dx, u


def _max_step(v, dv, act):
    """Largest a in [0, 1] with v + a dv >= 0 on act rows; no division by zero."""
    neg = act & (dv < 0)
    ratio = jnp.where(neg, v / jnp.where(neg, -dv, 1.0), 1.0)
    return jnp.minimum(jnp.min(ratio, initial=1.0), 1.0)


def _residuals(d: _Data, st: _State):
    f = d.free.astype(st.x.dtype)
    r_d = f * (d.P @ st.x + d.q + d.A.T @ st.y + _gtmul(d, st.z))
    r_e = d.A @ st.x - d.b
    r_i = jnp.where(d.act, _gmul(d, st.x) + st.s - d.h, 0.0)
    return r_d, r_e, r_i


def _direction(d: _Data, st: _State, fac: _Factor, r_d, r_e, r_i, r_c):
    """Newton direction for residuals r_d, r_e, r_i and complementarity target r_c.

    Rows satisfy [G; -I; I] dx + ds = -r_i and z ds + s dz = r_c. Bound rows are
    eliminated (ds = -r_i - (+-dx), dz = (r_c - z ds) / s); G rows keep dz as an unknown:
    G dx - (s/z) dz = -r_i - r_c / z.
    """
    m_in = d.G.shape[0]
    m_eq = d.A.shape[0]
    f = d.free.astype(st.x.dtype)
    act = d.act
    s_safe = jnp.where(act, st.s, 1.0)
    z_safe = jnp.where(act, st.z, 1.0)
    w = jnp.where(act, st.z / s_safe, 0.0)
    box = jnp.where(act, r_c / s_safe + w * r_i, 0.0).at[:m_in].set(0.0)
    r1 = -f * (r_d + _boxtmul(d, box))
    r3 = jnp.where(act[:m_in], -r_i[:m_in] - r_c[:m_in] / z_safe[:m_in], 0.0)
    dx, u = _newton(d, fac, r1, jnp.concatenate([-r_e, r3]))
    dy = u[:m_eq]
    ds = jnp.where(act, -r_i - _gmul(d, dx), 0.0)
    dz = jnp.where(act, (r_c - st.z * ds) / s_safe, 0.0)
    dz = dz.at[:m_in].set(jnp.where(act[:m_in], u[m_eq:], 0.0))
    return dx, dy, dz, ds


def _step_length(st: _State, dirn, act):
    return jnp.minimum(_max_step(st.s, dirn[3], act), _max_step(st.z, dirn[2], act))


def _stop(s: Settings):
    """`lax.stop_gradient`, or the identity with ``s.unrolled_gradient`` (see Settings)."""
    return (lambda x: x) if s.unrolled_gradient else lax.stop_gradient


def _ipm_step(d: _Data, st: _State, mu_min, s: Settings, reg, reg_dual, weight_max, first):
    """One Mehrotra predictor-corrector iteration with Gondzio correctors.

    If `first` (a traced bool; None when warm starting), `st` is `_unit_state` and the
    result is the cold start point instead: both share this iteration's factorization,
    so the solver compiles one factorization, not two.
    """
    act = d.act
    n_act = jnp.maximum(jnp.sum(act), 1).astype(st.x.dtype)
    fac = _factor(d, st, reg, reg_dual, weight_max, s.factor)
    r_d, r_e, r_i = _residuals(d, st)
    sz = jnp.where(act, st.s * st.z, 0.0)
    mu = jnp.sum(sz) / n_act

    # Predictor (affine scaling) direction and Mehrotra's centring parameter.
    aff = _direction(d, st, fac, r_d, r_e, r_i, -sz)
    sg = _stop(s)
    a = sg(_step_length(st, aff, act))
    ds_a, dz_a = aff[3], aff[2]
    mu_aff = jnp.sum(jnp.where(act, (st.s + a * ds_a) * (st.z + a * dz_a), 0.0)) / n_act
    ratio = mu_aff / jnp.maximum(mu, mu_min)
    sigma = sg(jnp.clip(ratio, 0.0, 1.0) ** 3)
    target = jnp.maximum(sigma * mu, mu_min)

    # Corrector: centring plus the second-order term, same factorization.
    r_c = jnp.where(act, -sz - ds_a * dz_a + target, 0.0)
    dirn = _direction(d, st, fac, r_d, r_e, r_i, r_c)
    a = sg(_step_length(st, dirn, act))

    # Gondzio's centrality correctors: move the complementarity products of a point
    # beyond the current step back into [0.1, 10] x target; keep if the step grows.
    zeros = (jnp.zeros_like(r_d), jnp.zeros_like(r_e), jnp.zeros_like(r_i))
    for _ in range(s.correctors):
        a_t = jnp.minimum(1.0, 1.5 * a + 0.1)
        v = (st.s + a_t * dirn[3]) * (st.z + a_t * dirn[2])
        vt = jnp.clip(v, 0.1 * target, 10.0 * target)
        corr = jnp.where(act, jnp.maximum(vt - v, -10.0 * target), 0.0)
        extra = _direction(d, st, fac, *zeros, corr)
        trial = tuple(u + e for u, e in zip(dirn, extra, strict=True))
        a_new = sg(_step_length(st, trial, act))
        keep = a_new >= 1.01 * a
        dirn = tuple(jnp.where(keep, t, u) for t, u in zip(trial, dirn, strict=True))
        a = jnp.where(keep, a_new, a)

    a = jnp.minimum(1.0, s.step_fraction * a)
    dx, dy, dz, ds = dirn
    # Tiny floors keep z/s finite (and its derivative) however long the run is.
    floor = jnp.finfo(st.x.dtype).tiny ** 0.5
    z = jnp.where(act, jnp.maximum(st.z + a * dz, floor), 0.0)
    s_new = jnp.where(act, jnp.maximum(st.s + a * ds, floor), 1.0)
    new = _State(st.x + a * dx, st.y + a * dy, z, s_new)
    if first is not None:
        cold = _cold_start(d, st, fac)
        new = jax.tree.map(lambda c, u: jnp.where(first, c, u), cold, new)
    return new


def _mehrotra_shift(s, z, act):
    """Mehrotra's starting-point heuristic (Nocedal & Wright, 16.6) on the act rows."""
    big = jnp.asarray(jnp.inf, s.dtype)
    ds = jnp.maximum(-1.5 * jnp.min(jnp.where(act, s, big), initial=big), 0.0)
    dz = jnp.maximum(-1.5 * jnp.min(jnp.where(act, z, big), initial=big), 0.0)
    s = jnp.where(act, s + jnp.where(jnp.isfinite(ds), ds, 0.0), 0.0)
    z = jnp.where(act, z + jnp.where(jnp.isfinite(dz), dz, 0.0), 0.0)
    sz = jnp.sum(s * z)
    tiny = jnp.finfo(s.dtype).tiny
    s = s + jnp.where(act, 0.5 * sz / jnp.maximum(jnp.sum(z), tiny), 0.0)
    z = z + jnp.where(act, 0.5 * sz / jnp.maximum(jnp.sum(s), tiny), 0.0)
    # Degenerate start (all slacks exactly 0, e.g. x = 0 on x >= 0 rows): use ones.
    s = jnp.where(act, jnp.where(s > 0, s, 1.0), 1.0)
    z = jnp.where(act, jnp.where(z > 0, z, 1.0), 0.0)
    return s, z


def _unit_state(d: _Data) -> _State:
    """x at 0 (fixed variables at their value), y = 0, s = z = 1: the cold start's
    linearization point."""
    dtype = d.P.dtype
    x0 = jnp.where(d.free, 0.0, d.x_fixed)
    return _State(x0, jnp.zeros_like(d.b), d.act.astype(dtype), jnp.ones(d.act.shape, dtype))


def _cold_start(d: _Data, ones: _State, fac: _Factor) -> _State:
    """Least-squares KKT point with unit weights (`fac` is the factor at `ones`): it
    minimizes 1/2 x'Px + q'x + 1/2 |[G; -I; I] x - h|^2 over the act rows s.t. Ax = b;
    then s = h - Gx, z = -s, shifted into the interior by Mehrotra's heuristic."""
    act = d.act
    x0 = ones.x
    r_d = d.free * (d.P @ x0 + d.q)
    r_e = d.A @ x0 - d.b
    r_i = jnp.where(act, _gmul(d, x0) - d.h, 0.0)
    dx, y, _, _ = _direction(d, ones, fac, r_d, r_e, r_i, jnp.zeros_like(r_i))
    x = x0 + dx
    slack = jnp.where(act, d.h - _gmul(d, x), 0.0)
    s, z = _mehrotra_shift(slack, -slack, act)
    return _State(x, y, z, s)


def _warm_state(d: _Data, ws: Solution, margin) -> _State:
    """Previous x and duals, slacks recomputed for this problem, then lifted inside.

    The products s_i z_i are lifted to at least mu_ws by raising whichever of s_i, z_i
    is (near) zero, with mu_ws = margin * (|r_dual| max|slack| + |r_primal| max|z|) from
    the warm point's residuals on *this* problem: an exact solution is barely moved
    (mu_ws ~ 0), a stale one is re-centred in proportion to how stale it is.
    """
    dtype = d.P.dtype
    act = d.act
    x = jnp.where(d.free, ws.x, d.x_fixed)
    z = jnp.concatenate([ws.z_ineq, jnp.maximum(-ws.z_box, 0.0), jnp.maximum(ws.z_box, 0.0)])
    z = jnp.where(act, jnp.maximum(z, 0.0), 0.0)
    slack = jnp.where(act, d.h - _gmul(d, x), 0.0)
    f = d.free.astype(dtype)
    r_dual = jnp.max(jnp.abs(f * (d.P @ x + d.q + d.A.T @ ws.y_eq + _gtmul(d, z))), initial=0.0)
    r_prim = jnp.maximum(jnp.max(jnp.abs(d.A @ x - d.b), initial=0.0), jnp.max(-slack, initial=0.0))
    s_scale = jnp.max(jnp.abs(slack), initial=0.0)
    z_scale = jnp.max(z, initial=0.0)
    tiny = jnp.finfo(dtype).tiny ** 0.5
    mu_ws = jnp.maximum(margin * (r_dual * s_scale + r_prim * z_scale), tiny)
    root = jnp.sqrt(mu_ws)
    s = jnp.maximum(slack, mu_ws / jnp.maximum(z, root))
    z = jnp.maximum(z, mu_ws / jnp.maximum(s, root))
    return _State(x, ws.y_eq, jnp.where(act, z, 0.0), jnp.where(act, s, 1.0))


# ------------------------------------------------------------------------------ solve


def solve(
    qp: QP,
    *,
    iterations: int = DEFAULT_ITERATIONS,
    warm_start: Solution | None = None,
    settings: Settings | None = None,
) -> Solution:
    """Solve `qp` with a fixed number of interior-point iterations.

    Args:
      qp: the problem; shapes are checked here, at trace time (`ValueError` naming the
        field). Any shapes, including zero-row A or G; dtype float32 or float64.
      iterations: static number of predictor-corrector iterations (one factorization
        each). `DEFAULT_ITERATIONS` reaches relative error 1e-3 in float32 from a cold
        start on controller-shaped problems, `FLOAT64_ITERATIONS` 1e-6 in float64, and
        `WARM_START_ITERATIONS` 1e-3 in float32 from the previous control tick's solution.
        0 returns the start point.
      warm_start: a previous `Solution` for a problem of the same shapes, or None (cold
        start).
      settings: solver constants, see `Settings` (None: the defaults).

    Returns:
      A `Solution` in the dtype of the inputs.
    """
    return _solve(qp, iterations, warm_start, settings or Settings(), trace=False)


def _solve(qp, iterations, warm_start, settings, trace):
    """`solve`; with trace=True returns (Solution, history): history[k] is the Solution
    after k = 0, 1, ..., iterations iterations, stacked on a leading axis (for tests and
    tuning: one compile gives every iteration count)."""
    # Full-precision matmuls: on GPUs JAX's default for float32 may use TF32 (10-bit
    # mantissa), far too coarse for an interior-point method's Newton systems.
    with jax.default_matmul_precision("highest"):
        return _solve_impl(qp, iterations, warm_start, settings, trace)


def _solve_impl(qp, iterations, warm_start, settings, trace):
    iterations = operator.index(iterations)
    if iterations < 0:
        raise ValueError(f"iterations must be >= 0, got {iterations}")
    qp, dtype = _canonicalize(qp)
    P, q, A, b, G, h, lb, ub = qp
    n, m_eq, m_in = P.shape[0], A.shape[0], G.shape[0]
    if warm_start is not None:
        _check_warm_start(warm_start, n, m_eq, m_in)
    f64 = jnp.finfo(dtype).bits == 64
    if settings.factor not in FACTORS:
        raise ValueError(f"Settings.factor must be one of {FACTORS}, got {settings.factor!r}")
    settings = settings._replace(factor=resolve_factor(settings.factor, dtype))
    if settings.factor != "xla":
        if f64:
            raise ValueError(
                f"Settings.factor={settings.factor!r} computes in float32 and this QP is "
                "float64: use factor='xla' for float64 problems."
            )
        if settings.factor == "pallas" and jax.default_backend() != "gpu":
            raise ValueError(
                "Settings.factor='pallas' runs a Triton kernel and needs a GPU; on "
                f"{jax.default_backend()!r} use 'xla' (or 'pallas-interpret' to test it)."
            )
    reg, reg_dual, mu_floor = settings.reg[f64], settings.reg_dual[f64], settings.mu_floor[f64]
    weight_max = settings.weight_max[f64]

    # Masks first, so that infinite bounds never meet arithmetic.
    has_lb_, has_ub_ = lb > -_BIG, ub < _BIG
    fixed = has_lb_ & has_ub_ & (lb == ub)
    has_h = h < _BIG
    has_lb, has_ub = has_lb_ & ~fixed, has_ub_ & ~fixed
    h0 = jnp.where(has_h, h, 0.0)
    lb0 = jnp.where(has_lb_, lb, 0.0)
    ub0 = jnp.where(has_ub_, ub, 0.0)
    act = jnp.concatenate([has_h, has_lb, has_ub])
    Af = A * (~fixed).astype(dtype)[None, :]
    split = operator.index(settings.split)
    if not 0 <= split < n and not (split == 0 and n == 0):
        raise ValueError(f"Settings.split must be 0 or in 1..{n - 1} for n = {n}, got {split}")
    if split:  # only rows within one block join rho A'A (Settings.split)
        both = jnp.any(Af[:, :split] != 0, axis=1) & jnp.any(Af[:, split:] != 0, axis=1)
        rows = (~both).astype(dtype)
        AtA = Af.T @ (rows[:, None] * Af)
    else:
        rows = None
        AtA = Af.T @ Af
    # rho A'A on the scale of P's diagonal (1 if either is 0); compensated exactly.
    p_scale = jnp.mean(jnp.abs(jnp.diagonal(P)))
    a_scale = jnp.mean(jnp.diagonal(AtA))
    rho = jnp.where(
        (p_scale > 0) & (a_scale > 0), p_scale / jnp.where(a_scale > 0, a_scale, 1.0), 1.0
    )
    rho = _stop(settings)(settings.aug * rho)
    d = _Data(
        P=P,
        q=q,
        A=A,
        b=b,
        G=G,
        h=jnp.where(act, jnp.concatenate([h0, -lb0, ub0]), 0.0),
        act=act,
        free=~fixed,
        x_fixed=jnp.where(fixed, lb0, 0.0),
        Cf=jnp.concatenate([Af, G * has_h[:, None] * (~fixed)[None, :]]),
        rho=rho if rows is None else rho * rows,
        PA=P + rho * AtA,
        split=split,
    )

    n_act = jnp.maximum(jnp.sum(act), 1).astype(dtype)

    def floor_of(st):
        mu = jnp.sum(jnp.where(act, st.s * st.z, 0.0)) / n_act
        return _stop(settings)(jnp.maximum(mu_floor * mu, jnp.finfo(dtype).tiny))

    if warm_start is None:
        # Scan step 0 computes the cold start from the unit state (see `_ipm_step`).
        st = _unit_state(d)
        length = iterations + 1
    else:
        ws = jax.tree.map(lambda a: jnp.asarray(a, dtype), warm_start)
        st = _warm_state(d, ws, settings.warm_margin)
        length = iterations

    def finish(st: _State) -> Solution:
        x, y_eq, z_ineq = st.x, st.y, st.z[:m_in]
        z_lb, z_ub = st.z[m_in : m_in + n], st.z[m_in + n :]
        stat = P @ x + q + A.T @ y_eq + G.T @ z_ineq
        # Fixed variables: their multiplier is whatever closes stationarity.
        z_box = jnp.where(fixed, -stat, z_ub - z_lb)
        inf = lambda v: jnp.max(jnp.abs(v), initial=0.0)  # noqa: E731
        pos = lambda v: jnp.max(v, initial=0.0)  # noqa: E731
        viol_h = jnp.where(has_h, G @ x - h0, 0.0)
        viol_lb = jnp.where(has_lb_, lb0 - x, 0.0)
        viol_ub = jnp.where(has_ub_, x - ub0, 0.0)
        primal = jnp.maximum(
            jnp.maximum(inf(A @ x - b), pos(viol_h)), jnp.maximum(pos(viol_lb), pos(viol_ub))
        )
        gap = (
            jnp.sum(jnp.maximum(-viol_h, 0.0) * z_ineq)
            + jnp.sum(jnp.where(has_lb, jnp.maximum(-viol_lb, 0.0) * z_lb, 0.0))
            + jnp.sum(jnp.where(has_ub, jnp.maximum(-viol_ub, 0.0) * z_ub, 0.0))
        )
        return Solution(
            x=x,
            y_eq=y_eq,
            z_ineq=z_ineq,
            z_box=z_box,
            primal_residual=primal,
            dual_residual=inf(stat + z_box),
            gap=gap,
        )

    def step(carry, i):
        st, mu_min = carry
        first = (i == 0) if warm_start is None else None
        st = _ipm_step(d, st, mu_min, settings, reg, reg_dual, weight_max, first)
        if first is not None:  # the floor is relative to the start point's mu
            mu_min = jnp.where(first, floor_of(st), mu_min)
        return (st, mu_min), (finish(st) if trace else None)

    st0 = st
    (st, _), history = lax.scan(
        step, (st, floor_of(st)), jnp.arange(length), unroll=max(1, min(settings.unroll, length))
    )
    sol = finish(st)
    if not trace:
        return sol
    if warm_start is not None:  # prepend the start point: history[k] = k iterations
        start = finish(st0)
        history = jax.tree.map(lambda a, v: jnp.concatenate([a[None], v]), start, history)
    return sol, history
