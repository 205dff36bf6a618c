"""The iterations: Mehrotra predictor-corrector with Gondzio correctors, start points, `solve`.

Each iteration factors the Newton system once (`linalg.factorize`) and solves it for the
predictor (affine) direction, the corrector with centring sigma = (mu_aff / mu)^3 and
`Settings.correctors` centrality correctors, then takes `Settings.step_fraction` of the
step to the boundary, one length for primal and dual variables (Nocedal & Wright 16.6).
The cold start (Mehrotra's heuristic on the least-squares KKT point) is computed inside
scan step 0 with that step's factorization; a warm start lifts the previous solution
into the interior (`warm_state`).
"""

from __future__ import annotations

import operator

import jax
import jax.numpy as jnp
from jax import lax

from mjx_landing.control.qp import linalg, stacked
from mjx_landing.control.qp.linalg import Factor
from mjx_landing.control.qp.problem import (
    DEFAULT_ITERATIONS,
    QP,
    Settings,
    Solution,
    canonicalize,
    check_warm_start,
    gradient_stop,
)
from mjx_landing.control.qp.stacked import Data, State, gmul, gtmul

__all__ = ["solve", "solve_with_history", "warm_state"]


def _max_step(v, dv, act):
    """Largest a in [0, 1] with v + a dv >= 0 on act rows; no division by zero."""
    neg = act & (dv < 0)
    ratio = jnp.where(neg, v / jnp.where(neg, -dv, 1.0), 1.0)
    return jnp.minimum(jnp.min(ratio, initial=1.0), 1.0)


def _residuals(d: Data, st: State):
    f = d.free.astype(st.x.dtype)
    r_d = f * (d.P @ st.x + d.q + d.A.T @ st.y + gtmul(d, st.z))
    r_e = d.A @ st.x - d.b
    r_i = jnp.where(d.act, gmul(d, st.x) + st.s - d.h, 0.0)
    return r_d, r_e, r_i


def _direction(d: Data, st: State, fac: Factor, r_d, r_e, r_i, r_c):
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
    r1 = -f * (r_d + stacked.boxtmul(d, box))
    r3 = jnp.where(act[:m_in], -r_i[:m_in] - r_c[:m_in] / z_safe[:m_in], 0.0)
    dx, u = linalg.newton(d, fac, r1, jnp.concatenate([-r_e, r3]))
    dy = u[:m_eq]
    ds = jnp.where(act, -r_i - gmul(d, dx), 0.0)
    dz = jnp.where(act, (r_c - st.z * ds) / s_safe, 0.0)
    dz = dz.at[:m_in].set(jnp.where(act[:m_in], u[m_eq:], 0.0))
    return dx, dy, dz, ds


def _step_length(st: State, dirn, act):
    return jnp.minimum(_max_step(st.s, dirn[3], act), _max_step(st.z, dirn[2], act))


def _ipm_step(d: Data, st: State, mu_min, s: Settings, reg, reg_dual, weight_max, first):
    """One Mehrotra predictor-corrector iteration with Gondzio correctors.

    If `first` (a traced bool; None when warm starting), `st` is `_unit_state` and the
    result is the cold start point instead: both share this iteration's factorization,
    so the solver compiles one factorization, not two.
    """
    act = d.act
    n_act = jnp.maximum(jnp.sum(act), 1).astype(st.x.dtype)
    fac = linalg.factorize(d, st, reg, reg_dual, weight_max, s.factor)
    r_d, r_e, r_i = _residuals(d, st)
    sz = jnp.where(act, st.s * st.z, 0.0)
    mu = jnp.sum(sz) / n_act

    # Predictor (affine scaling) direction and Mehrotra's centring parameter.
    aff = _direction(d, st, fac, r_d, r_e, r_i, -sz)
    sg = gradient_stop(s)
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
    new = State(st.x + a * dx, st.y + a * dy, z, s_new)
    if first is not None:
        cold = _cold_start(d, st, fac)
        new = jax.tree.map(lambda c, u: jnp.where(first, c, u), cold, new)
    return new


# ------------------------------------------------------------------------ start points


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


def _unit_state(d: Data) -> State:
    """x at 0 (fixed variables at their value), y = 0, s = z = 1: the cold start's
    linearization point."""
    dtype = d.P.dtype
    x0 = jnp.where(d.free, 0.0, d.x_fixed)
    return State(x0, jnp.zeros_like(d.b), d.act.astype(dtype), jnp.ones(d.act.shape, dtype))


def _cold_start(d: Data, ones: State, fac: Factor) -> State:
    """Least-squares KKT point with unit weights (`fac` is the factor at `ones`): it
    minimizes 1/2 x'Px + q'x + 1/2 |[G; -I; I] x - h|^2 over the act rows s.t. Ax = b;
    then s = h - Gx, z = -s, shifted into the interior by Mehrotra's heuristic."""
    act = d.act
    x0 = ones.x
    r_d = d.free * (d.P @ x0 + d.q)
    r_e = d.A @ x0 - d.b
    r_i = jnp.where(act, gmul(d, x0) - d.h, 0.0)
    dx, y, _, _ = _direction(d, ones, fac, r_d, r_e, r_i, jnp.zeros_like(r_i))
    x = x0 + dx
    slack = jnp.where(act, d.h - gmul(d, x), 0.0)
    s, z = _mehrotra_shift(slack, -slack, act)
    return State(x, y, z, s)


def warm_state(d: Data, ws: Solution, margin) -> State:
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
    slack = jnp.where(act, d.h - gmul(d, x), 0.0)
    f = d.free.astype(dtype)
    r_dual = jnp.max(jnp.abs(f * (d.P @ x + d.q + d.A.T @ ws.y_eq + gtmul(d, z))), initial=0.0)
    r_prim = jnp.maximum(jnp.max(jnp.abs(d.A @ x - d.b), initial=0.0), jnp.max(-slack, initial=0.0))
    s_scale = jnp.max(jnp.abs(slack), initial=0.0)
    z_scale = jnp.max(z, initial=0.0)
    tiny = jnp.finfo(dtype).tiny ** 0.5
    mu_ws = jnp.maximum(margin * (r_dual * s_scale + r_prim * z_scale), tiny)
    root = jnp.sqrt(mu_ws)
    s = jnp.maximum(slack, mu_ws / jnp.maximum(z, root))
    z = jnp.maximum(z, mu_ws / jnp.maximum(s, root))
    return State(x, ws.y_eq, jnp.where(act, z, 0.0), jnp.where(act, s, 1.0))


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


def solve_with_history(
    qp: QP,
    *,
    iterations: int = DEFAULT_ITERATIONS,
    warm_start: Solution | None = None,
    settings: Settings | None = None,
) -> tuple[Solution, Solution]:
    """`solve`, and the iterates: returns (Solution, history), where history[k] is the
    Solution after k = 0, 1, ..., iterations iterations, stacked on a leading axis (for
    tests and tuning: one compile gives every iteration count)."""
    return _solve(qp, iterations, warm_start, settings or Settings(), trace=True)


def _solve(qp, iterations, warm_start, settings, trace):
    # Full-precision matmuls: on GPUs JAX's default for float32 may use TF32 (10-bit
    # mantissa), far too coarse for an interior-point method's Newton systems.
    with jax.default_matmul_precision("highest"):
        return _solve_impl(qp, iterations, warm_start, settings, trace)


def _solve_impl(qp, iterations, warm_start, settings, trace):
    iterations = operator.index(iterations)
    if iterations < 0:
        raise ValueError(f"iterations must be >= 0, got {iterations}")
    qp, dtype = canonicalize(qp)
    n, m_eq, m_in = qp.P.shape[0], qp.A.shape[0], qp.G.shape[0]
    if warm_start is not None:
        check_warm_start(warm_start, n, m_eq, m_in)
    f64 = jnp.finfo(dtype).bits == 64
    settings = settings._replace(factor=linalg.check_factor(settings.factor, dtype))
    reg, reg_dual, mu_floor = settings.reg[f64], settings.reg_dual[f64], settings.mu_floor[f64]
    weight_max = settings.weight_max[f64]
    d, bounds = stacked.stack(qp, dtype, settings)
    act = d.act
    n_act = jnp.maximum(jnp.sum(act), 1).astype(dtype)

    def floor_of(st):
        mu = jnp.sum(jnp.where(act, st.s * st.z, 0.0)) / n_act
        return gradient_stop(settings)(jnp.maximum(mu_floor * mu, jnp.finfo(dtype).tiny))

    if warm_start is None:
        # Scan step 0 computes the cold start from the unit state (see `_ipm_step`).
        st = _unit_state(d)
        length = iterations + 1
    else:
        ws = jax.tree.map(lambda a: jnp.asarray(a, dtype), warm_start)
        st = warm_state(d, ws, settings.warm_margin)
        length = iterations

    def step(carry, i):
        st, mu_min = carry
        first = (i == 0) if warm_start is None else None
        st = _ipm_step(d, st, mu_min, settings, reg, reg_dual, weight_max, first)
        if first is not None:  # the floor is relative to the start point's mu
            mu_min = jnp.where(first, floor_of(st), mu_min)
        return (st, mu_min), (stacked.solution(d, bounds, st) if trace else None)

    st0 = st
    (st, _), history = lax.scan(
        step, (st, floor_of(st)), jnp.arange(length), unroll=max(1, min(settings.unroll, length))
    )
    sol = stacked.solution(d, bounds, st)
    if not trace:
        return sol
    if warm_start is not None:  # prepend the start point: history[k] = k iterations
        start = stacked.solution(d, bounds, st0)
        history = jax.tree.map(lambda a, v: jnp.concatenate([a[None], v]), start, history)
    return sol, history
