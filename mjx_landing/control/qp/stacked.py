"""The QP in the solver's form: every inequality and bound a row of [G; -I; I] x <= h.

`stack` masks the rows whose bound is infinite (so infinite bounds never meet
arithmetic), fixes the variables with lb == ub and precomputes what every iteration
reuses (`Data`); `State` is the iterate; `solution` maps an iterate back to a
qpsolvers-style `Solution` with its residuals and gap.
"""

from __future__ import annotations

import operator
from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_landing.control.qp.problem import NO_BOUND, QP, Settings, Solution, gradient_stop

__all__ = ["Bounds", "Data", "State", "boxtmul", "gmul", "gtmul", "solution", "stack"]


class Data(NamedTuple):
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
    rho: jax.Array  # () augmented-Lagrangian weight, see `linalg.factorize`; with
    # Settings.split (m_eq,): each equality row's (0 for rows that touch both blocks)
    PA: jax.Array  # (n, n) P + Af' diag(rho) Af
    split: int  # Settings.split (static)


class Bounds(NamedTuple):
    """Which bounds exist, for the residuals of `solution` (all (n,) but h0: (m_in,))."""

    fixed: jax.Array  # bool: lb == ub, both finite
    has_h: jax.Array  # (m_in,) bool: finite h
    lb_finite: jax.Array  # bool: finite lb (fixed variables included)
    ub_finite: jax.Array  # bool: finite ub (fixed variables included)
    has_lb: jax.Array  # bool: a lower-bound row (finite, not fixed)
    has_ub: jax.Array  # bool: an upper-bound row (finite, not fixed)
    h0: jax.Array  # (m_in,) h, 0 where infinite
    lb0: jax.Array  # lb, 0 where infinite
    ub0: jax.Array  # ub, 0 where infinite


class State(NamedTuple):
    x: jax.Array  # (n,)
    y: jax.Array  # (m_eq,)
    z: jax.Array  # (m_in + 2n,) duals of the rows: > 0 on act rows, 0 elsewhere
    s: jax.Array  # (m_in + 2n,) slacks of the rows: > 0 on act rows, 1 elsewhere


def stack(qp: QP, dtype, settings: Settings) -> tuple[Data, Bounds]:
    """`Data` and `Bounds` of a canonical `qp` (`problem.canonicalize`)."""
    P, q, A, b, G, h, lb, ub = qp
    n = P.shape[0]
    # Masks first, so that infinite bounds never meet arithmetic.
    lb_finite, ub_finite = lb > -NO_BOUND, ub < NO_BOUND
    fixed = lb_finite & ub_finite & (lb == ub)
    has_h = h < NO_BOUND
    has_lb, has_ub = lb_finite & ~fixed, ub_finite & ~fixed
    h0 = jnp.where(has_h, h, 0.0)
    lb0 = jnp.where(lb_finite, lb, 0.0)
    ub0 = jnp.where(ub_finite, ub, 0.0)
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
    rho = gradient_stop(settings)(settings.aug * rho)
    d = Data(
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
    return d, Bounds(fixed, has_h, lb_finite, ub_finite, has_lb, has_ub, h0, lb0, ub0)


def gmul(d: Data, x):
    """[G; -I; I] x."""
    return jnp.concatenate([d.G @ x, -x, x])


def gtmul(d: Data, w):
    """[G; -I; I]' w."""
    m_in, n = d.G.shape
    return d.G.T @ w[:m_in] - w[m_in : m_in + n] + w[m_in + n :]


def boxtmul(d: Data, w):
    """[0; -I; I]' w: the bound rows' part of `gtmul`."""
    m_in, n = d.G.shape
    return w[m_in + n :] - w[m_in : m_in + n]


def solution(d: Data, bd: Bounds, st: State) -> Solution:
    """The `Solution` at iterate ``st``, with qpsolvers' residuals of the original problem."""
    m_in, n = d.G.shape
    x, y_eq, z_ineq = st.x, st.y, st.z[:m_in]
    z_lb, z_ub = st.z[m_in : m_in + n], st.z[m_in + n :]
    stat = d.P @ x + d.q + d.A.T @ y_eq + d.G.T @ z_ineq
    # Fixed variables: their multiplier is whatever closes stationarity.
    z_box = jnp.where(bd.fixed, -stat, z_ub - z_lb)
    inf = lambda v: jnp.max(jnp.abs(v), initial=0.0)  # noqa: E731
    pos = lambda v: jnp.max(v, initial=0.0)  # noqa: E731
    viol_h = jnp.where(bd.has_h, d.G @ x - bd.h0, 0.0)
    viol_lb = jnp.where(bd.lb_finite, bd.lb0 - x, 0.0)
    viol_ub = jnp.where(bd.ub_finite, x - bd.ub0, 0.0)
    primal = jnp.maximum(
        jnp.maximum(inf(d.A @ x - d.b), pos(viol_h)), jnp.maximum(pos(viol_lb), pos(viol_ub))
    )
    gap = (
        jnp.sum(jnp.maximum(-viol_h, 0.0) * z_ineq)
        + jnp.sum(jnp.where(bd.has_lb, jnp.maximum(-viol_lb, 0.0) * z_lb, 0.0))
        + jnp.sum(jnp.where(bd.has_ub, jnp.maximum(-viol_ub, 0.0) * z_ub, 0.0))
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
