"""The unrolled QP solver against qpsolvers (float64 proxqp), on controller-shaped QPs.

Tolerances (one place):
- F32_REL: the solver's target, 1e-3 relative error in float32 at the default iteration count.
- F64_REL: 1e-6 in float64 at qp.FLOAT64_ITERATIONS.
- BATCH_RTOL: vmap vs a loop runs the same float32 algorithm, but XLA's batched and
  unbatched Cholesky/matmul kernels sum in different orders; amplified by the KKT
  conditioning that is ~1e-5 relative (measured 1.1e-5), so 1e-4 with a 1e-5 floor.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from qp_problems import kkt_problem, reference_solution, relative_error, wbc_like_problem

from mjx_landing.control import qp

F32_REL = 1e-3
F64_REL = 1e-6
BATCH_RTOL = 1e-4

_solve32 = jax.jit(lambda p: qp.solve(p))


def _as(p, dtype):
    return qp.QP(*(jnp.asarray(v, dtype) for v in p))


@pytest.mark.parametrize("seed, n_stance", [(0, 1), (1, 2), (2, 1), (3, 2)])
def test_float32_default_iterations_match_qpsolvers(seed, n_stance):
    p = wbc_like_problem(np.random.default_rng(seed), n_stance=n_stance)
    ref = reference_solution(p)
    sol = _solve32(_as(p, jnp.float32))
    assert relative_error(sol.x, ref.x) <= F32_REL


def test_float64_reaches_1e6():
    with jax.enable_x64(True):
        solve64 = jax.jit(lambda p: qp.solve(p, iterations=qp.FLOAT64_ITERATIONS))
        for seed in (10, 11):
            p = wbc_like_problem(np.random.default_rng(seed), n_stance=2)
            ref = reference_solution(p)
            sol = solve64(_as(p, jnp.float64))
            assert relative_error(sol.x, ref.x) <= F64_REL


SPLIT = qp.Settings(split=28)  # the controller's blocks: qdd (28), beta (32)


def test_split_factorization_meets_both_targets():
    """Settings.split on the family (block-diagonal P): 1e-3 in float32 at the default
    iteration count, 1e-6 in float64 at FLOAT64_ITERATIONS, as the dense factorization."""
    solve = jax.jit(lambda p: qp.solve(p, settings=SPLIT).x)
    for seed, n_stance in ((0, 1), (1, 2)):
        p = wbc_like_problem(np.random.default_rng(seed), n_stance=n_stance)
        assert relative_error(solve(_as(p, jnp.float32)), reference_solution(p).x) <= F32_REL
    with jax.enable_x64(True):
        solve64 = jax.jit(lambda p: qp.solve(p, iterations=qp.FLOAT64_ITERATIONS, settings=SPLIT).x)
        for seed in (10, 11):
            p = wbc_like_problem(np.random.default_rng(seed), n_stance=2)
            assert relative_error(solve64(_as(p, jnp.float64)), reference_solution(p).x) <= F64_REL


def test_split_with_cross_terms_still_converges():
    """A dense P split in two: the Newton matrix lacks the cross blocks, the residuals
    keep them, so the iteration still reaches the known KKT point (inexact Newton)."""
    with jax.enable_x64(True):
        for seed in (0, 2):
            p, x, *_ = kkt_problem(np.random.default_rng(seed), n=8)
            assert np.abs(p.P[:4, 4:]).max() > 0.1  # real cross terms
            sol = qp.solve(_as(p, jnp.float64), iterations=30, settings=qp.Settings(split=4))
            assert relative_error(sol.x, x) <= 1e-10


@pytest.mark.parametrize("split", [-1, 60, 61])
def test_split_out_of_range_says_so(split):
    p = _as(wbc_like_problem(np.random.default_rng(40)), jnp.float32)
    with pytest.raises(ValueError, match="Settings.split must be 0 or in 1..59"):
        qp.solve(p, settings=qp.Settings(split=split))


def test_vmap_equals_loop_and_no_nan_for_any_iteration_count():
    ps = [wbc_like_problem(np.random.default_rng(20 + i), n_stance=2) for i in range(4)]
    batch = jax.tree_util.tree_map(lambda *a: jnp.asarray(np.stack(a), jnp.float32), *ps)
    xb = jax.jit(jax.vmap(lambda p: qp.solve(p).x))(batch)
    for i, p in enumerate(ps):
        np.testing.assert_allclose(
            np.asarray(xb[i]),
            np.asarray(_solve32(_as(p, jnp.float32)).x),
            rtol=BATCH_RTOL,
            atol=1e-5,
        )
    p = _as(ps[0], jnp.float32)
    for it in (0, 1, 2):
        sol = qp.solve(p, iterations=it)
        assert all(np.all(np.isfinite(np.asarray(a))) for a in sol)


def test_warm_start_from_the_solution_stays_there():
    p = _as(wbc_like_problem(np.random.default_rng(30), n_stance=2), jnp.float32)
    sol = _solve32(p)
    again = qp.solve(p, iterations=qp.WARM_START_ITERATIONS, warm_start=sol)
    assert relative_error(again.x, np.asarray(sol.x)) <= F32_REL


def test_shape_mismatch_names_the_field():
    p = _as(wbc_like_problem(np.random.default_rng(40)), jnp.float32)
    with pytest.raises(ValueError, match="b"):
        qp.solve(p._replace(b=p.b[:-1]))


@pytest.mark.parametrize("settings", [None, SPLIT], ids=["dense", "split"])
def test_gradient_matches_finite_differences_float64(settings):
    """d(w . x*)/dq and /db by reverse mode through the unrolled iterations."""
    with jax.enable_x64(True):
        rng = np.random.default_rng(50)
        p = _as(wbc_like_problem(rng, n_stance=2), jnp.float64)
        w = jnp.asarray(rng.normal(size=p.q.shape))
        it = qp.FLOAT64_ITERATIONS + 10

        def f(q, b):
            return w @ qp.solve(p._replace(q=q, b=b), iterations=it, settings=settings).x

        gq, gb = jax.jit(jax.grad(f, argnums=(0, 1)))(p.q, p.b)
        fj = jax.jit(f)
        for g, which in ((gq, 0), (gb, 1)):
            base = (p.q, p.b)[which]
            for i in rng.choice(base.shape[0], 3, replace=False):
                e = jnp.zeros_like(base).at[i].set(1e-6)
                args_p = [p.q, p.b]
                args_m = [p.q, p.b]
                args_p[which] = base + e
                args_m[which] = base - e
                fd = (fj(*args_p) - fj(*args_m)) / 2e-6
                assert abs(float(g[i]) - float(fd)) <= 1e-4 * max(1.0, abs(float(fd)))


def test_unrolled_gradient_is_exact_for_few_iterations():
    """With 4 iterations (far from converged) the frozen-step derivative of the default
    differs from finite differences of what the solver computes; ``unrolled_gradient``
    matches them, and the values are the same either way."""
    with jax.enable_x64(True):
        rng = np.random.default_rng(51)
        p = _as(wbc_like_problem(rng, n_stance=2), jnp.float64)
        w = jnp.asarray(rng.normal(size=p.q.shape))
        exact = qp.Settings(unrolled_gradient=True)

        def f(q, settings):
            return w @ qp.solve(p._replace(q=q), iterations=4, settings=settings).x

        f_default = jax.jit(lambda q: f(q, None))
        f_exact = jax.jit(lambda q: f(q, exact))
        assert float(f_default(p.q)) == float(f_exact(p.q))
        g_default = jax.jit(jax.grad(lambda q: f(q, None)))(p.q)
        g_exact = jax.jit(jax.grad(lambda q: f(q, exact)))(p.q)
        u = jnp.asarray(rng.normal(size=p.q.shape))
        h = 1e-6
        fd = float(f_exact(p.q + h * u) - f_exact(p.q - h * u)) / (2 * h)
        scale = max(1.0, abs(fd))
        assert abs(float(g_exact @ u) - fd) <= 1e-5 * scale, (float(g_exact @ u), fd)
        # the frozen-step derivative is not that of 4 iterations (here by far more)
        assert abs(float(g_default @ u) - fd) > 1e-3 * scale, (float(g_default @ u), fd)
