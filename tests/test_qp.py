"""Tests of `mjx_landing.control.qp` against qpsolvers (proxqp and quadprog, float64).

Compiling the solver costs seconds per distinct (shapes, dtype, iteration count), so the
tests share a dozen compiled solvers: the controller-shaped problems run at their native
shapes for the headline float32 test, and everything else (qpsolvers' sample problems,
degenerate problems, torque limits, warm starts, gradients) is embedded in one common
padded shape `U` (extra fixed variables, zero equality rows, absent inequality rows --
itself a test of those) and solved in vmapped batches. `solve_with_history` returns the
Solution after every iteration count from one compile.
Float64 runs inside `jax.enable_x64(True)`, so other test modules are unaffected.
"""

from __future__ import annotations

import functools
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import qp_problems as qpp
import qpsolvers

from mjx_landing.control import qp as qpm

# ----------------------------------------------------------------------- tolerances
# All tolerances live here.
F32_REL_TOL = 1e-3
"""|x - x_ref| / |x_ref| in float32 at DEFAULT_ITERATIONS: the solver's target. Measured
worst on 600 controller-shaped problems: 9e-5; the float32 floor (eps 1.2e-7 times the
~1e2..1e3 sensitivity of the contact forces to the data) is ~1e-5."""
F64_REL_TOL = 1e-6
"""Same in float64 at FLOAT64_ITERATIONS: the solver's target (measured worst 3e-8; the
two references themselves, proxqp at 1e-12 and quadprog, agree to ~5e-9)."""
KNOWN_X_TOL = 1e-6
"""qpsolvers' hard-coded sample solutions are printed with ~8 significant digits
(qpsut03's differs from proxqp's by 2e-7)."""
DUAL_REL_TOL = 1e-5
"""Float64 duals vs the reference, relative to the largest dual: duals converge a bit
later than x (the barrier floor leaves z ~ mu / s on inactive rows)."""
VMAP_REL_TOL = 1e-5
"""Batched vs single solve in float32: same algorithm, different XLA kernels (summation
order), amplified by the problem's conditioning; measured 1.6e-6."""
GRAD_REL_TOL = 1e-6
"""Unrolled reverse-mode gradient vs central differences (h = 1e-6) in float64: FD
truncation ~h^2 and round-off ~eps/h ~ 1e-10 relative; measured ~1e-10."""
GRAD_ITERATIONS = 30
"""Iterations for the gradient test: the unrolled derivative has converged by 20 on these
problems (it changes by < 1e-10 between 20 and 100 iterations); 30 for margin."""

F32, F64 = np.float32, np.float64
N_WBC = 4  # controller-shaped problems per stance (the benchmark checks 50+ per stance)
U = (60, 20, 88)  # (n, m_eq, m_in) of the common padded shape


# ------------------------------------------------------------- shared compiled solvers


@functools.partial(jax.jit, static_argnames=("iterations",))
def solve_batch(qp, iterations=qpm.DEFAULT_ITERATIONS):
    return jax.vmap(lambda p: qpm.solve(p, iterations=iterations))(qp)


@functools.partial(jax.jit, static_argnames=("iterations",))
def trace_batch(qp, warm=None, iterations=qpm.DEFAULT_ITERATIONS):
    """(final Solution, Solution after 0, 1, ..., iterations iterations) for a batch."""
    kw = dict(iterations=iterations, settings=qpm.Settings())
    if warm is None:
        return jax.vmap(lambda p: qpm.solve_with_history(p, **kw))(qp)
    return jax.vmap(lambda p, w: qpm.solve_with_history(p, warm_start=w, **kw))(qp, warm)


solve_one = jax.jit(qpm.solve, static_argnames=("iterations",))


def as_jax(qp, dtype):
    return qpm.QP(*(None if v is None else jnp.asarray(v, dtype) for v in qp))


def x64(dtype):
    """Context in which arrays of `dtype` keep their precision."""
    return jax.enable_x64(dtype == F64)


def rel_errors(x_batch, refs):
    return np.array([qpp.relative_error(x, r) for x, r in zip(x_batch, refs, strict=True)])


def assert_finite(sol):
    for name, v in sol._asdict().items():
        assert np.all(np.isfinite(np.asarray(v))), f"Solution.{name} is not finite"


# ---------------------------------------------------------------------------- problems


@functools.cache
def wbc_problems(n_stance):
    """N_WBC controller-shaped problems (numpy float64) and their references."""
    problems = [
        qpp.wbc_like_problem(np.random.default_rng(100 + seed), n_stance) for seed in range(N_WBC)
    ]
    return problems, [qpp.reference_solution(p) for p in problems]


def _u_sources():
    """(name, original problem, transform) of every problem of the common batch."""
    out = []
    for n_stance in (1, 2):
        for i, p in enumerate(wbc_problems(n_stance)[0]):
            out.append((f"wbc{n_stance}_{i}", p, None))
    for i, p in enumerate(wbc_problems(1)[0][:2]):
        out.append((f"redundant_{i}", p, qpp.with_redundant_equalities))
    torque = qpp.wbc_like_problem(np.random.default_rng(5), 2, torque_limits=True)
    out.append(("torque_limits", torque, None))
    for name, p, _ in qpp.qpsolvers_problems():
        out.append((name, p, None))
    return out


@functools.cache
def u_batch():
    """The common batch: names, padded numpy problems, references (padded duals too)."""
    names, padded, refs, known = [], [], [], []
    for name, p, transform in _u_sources():
        ref = qpp.reference_solution(p)  # of the original: redundancy changes nothing
        q = transform(p) if transform else p
        names.append(name)
        padded.append(qpp.pad_problem(q, *U))
        refs.append(ref)
        if transform is not None:  # a valid dual: 0 on the duplicate and the zero row
            y = np.concatenate([ref.y, np.zeros(q.A.shape[0] - ref.y.shape[0])])
            ref = types.SimpleNamespace(x=ref.x, y=y, z=ref.z, z_box=ref.z_box)
        known.append(qpp.pad_duals(ref, q, *U))
    return names, padded, refs, known


@functools.cache
def u_solutions(dtype):
    """The common batch solved (cold) at the dtype's documented iteration count."""
    _, padded, _, _ = u_batch()
    iters = qpm.DEFAULT_ITERATIONS if dtype == F32 else qpm.FLOAT64_ITERATIONS
    with x64(dtype):
        sol, hist = trace_batch(as_jax(qpp.stack(padded, dtype), dtype), iterations=iters)
        return jax.tree.map(np.asarray, sol), jax.tree.map(np.asarray, hist)


# -------------------------------------------------------------- the problem generator


def test_generator_family_has_the_controllers_structure():
    for n_stance in (1, 2):
        for seed in range(3):
            qp = qpp.wbc_like_problem(np.random.default_rng(seed), n_stance)
            assert qp.P.shape == (60, 60) and qp.A.shape == (6 + 6 * n_stance, 60)
            assert qp.G.shape == (44, 60)
            assert np.all(np.linalg.eigvalsh(qp.P) > 0)
            ref = qpp.reference_solution(qp)  # raises unless solution.found
            # quadprog (exact active set) agrees with proxqp: the reference is sound.
            assert qpp.relative_error(qpp.reference_solution(qp, "quadprog").x, ref.x) < 1e-7
            beta = ref.x[28 : 28 + 16 * n_stance]
            assert np.sum(beta < 1e-8) >= 1, "some contact force bound is active"
            assert np.sum(qp.G @ ref.x > qp.h - 1e-8) >= 1, "some joint limit is active"
            assert np.sum(qp.lb == qp.ub) == 16 * (2 - n_stance)


# --------------------------------------------------------------------------- accuracy


@pytest.mark.parametrize("n_stance", [1, 2], ids=["single_stance", "double_stance"])
def test_wbc_float32_default_iterations_native_shapes(n_stance):
    problems, refs = wbc_problems(n_stance)
    sol, hist = trace_batch(as_jax(qpp.stack(problems, F32), F32))
    assert sol.x.dtype == jnp.float32
    assert_finite(sol)
    assert_finite(hist)  # no NaN/inf after any number of iterations up to the default
    err = rel_errors(np.asarray(sol.x), [r.x for r in refs])
    assert err.max() <= F32_REL_TOL, err


@pytest.mark.parametrize("dtype", [F32, F64], ids=["float32", "float64"])
def test_common_batch_accuracy(dtype):
    """Controller-shaped (both stances, redundant equalities, torque limits) and
    qpsolvers' sample problems, padded to one shape; x vs qpsolvers."""
    names, padded, refs, _ = u_batch()
    sol, hist = u_solutions(dtype)
    assert sol.x.dtype == dtype
    assert_finite(sol)
    assert_finite(hist)
    tol = F32_REL_TOL if dtype == F32 else F64_REL_TOL
    for i, (name, ref) in enumerate(zip(names, refs, strict=True)):
        n0 = ref.x.shape[0]
        assert qpp.relative_error(sol.x[i, :n0], ref.x) <= tol, name
        np.testing.assert_array_equal(sol.x[i, n0:], 0.0)  # padding: fixed at 0
    if dtype == F64:
        for name, _, known in qpp.qpsolvers_problems():
            if known is not None:
                i = names.index(name)
                assert qpp.relative_error(sol.x[i, : known.shape[0]], known) <= KNOWN_X_TOL


def test_duals_and_residuals_float64():
    """qpsolvers' sign convention and KKT conditions for the duals, the residual fields
    are qpsolvers' definitions, fixed variables sit exactly at their value; duals equal
    the reference's where they are unique (controller-shaped problems, qpsut01)."""
    names, padded, refs, known = u_batch()
    sol, _ = u_solutions(F64)
    for i, (name, qp) in enumerate(zip(names, padded, strict=True)):
        x = sol.x[i]
        scale = max(np.abs(np.concatenate(known[i][1:])).max(), 1.0)
        tol = DUAL_REL_TOL * scale
        fixed = qp.lb == qp.ub
        np.testing.assert_array_equal(x[fixed], qp.lb[fixed])
        # z_ineq >= 0, zero where the row is slack; z_box < 0 only on an active lower
        # bound, > 0 only on an active upper bound.
        slack = np.where(np.isfinite(qp.h), qp.h - qp.G @ x, np.inf)
        assert np.all(sol.z_ineq[i] >= -tol), name
        assert np.all(np.abs(sol.z_ineq[i][slack > 1e-6]) <= tol), name
        zb = sol.z_box[i]
        assert np.all((zb >= -tol) | (np.abs(x - qp.lb) < 1e-6) | fixed), name
        assert np.all((zb <= tol) | (np.abs(x - qp.ub) < 1e-6) | fixed), name
        if name.startswith("wbc") or name == "qpsut01":
            _, y, z, z_box = known[i]
            np.testing.assert_allclose(sol.y_eq[i], y, atol=tol, err_msg=name)
            np.testing.assert_allclose(sol.z_ineq[i], z, atol=tol, err_msg=name)
            np.testing.assert_allclose(zb[~fixed], z_box[~fixed], atol=tol, err_msg=name)
        mine = qpsolvers.Solution(qpsolvers.Problem(*(qp[k] for k in (0, 1, 4, 5, 2, 3, 6, 7))))
        mine.found, mine.x = True, x
        mine.y, mine.z, mine.z_box = sol.y_eq[i], sol.z_ineq[i], zb
        np.testing.assert_allclose(sol.primal_residual[i], mine.primal_residual(), atol=1e-12)
        np.testing.assert_allclose(
            sol.dual_residual[i], mine.dual_residual(), rtol=1e-6, atol=1e-12
        )
        assert mine.dual_residual() <= 1e-6 * max(np.abs(qp.q).max(), 1.0), name
    # Redundant rows: the zero row gets 0, the two copies split the original multiplier.
    m = wbc_problems(1)[0][0].A.shape[0]
    for i, name in enumerate(names):
        if name.startswith("redundant"):
            np.testing.assert_allclose(sol.y_eq[i, m + 1], 0.0, atol=1e-6)
            y0 = refs[i].y[0]
            np.testing.assert_allclose(sol.y_eq[i, 0] + sol.y_eq[i, m], y0, rtol=1e-4)
    # Published duals of qpsut01: y = -5.8, z = 0, z_box = [0, -1.8, 3] (lower < 0).
    i = names.index("qpsut01")
    np.testing.assert_allclose(sol.y_eq[i, :1], [-5.8], atol=1e-7)
    np.testing.assert_allclose(sol.z_box[i, :3], [0.0, -1.8, 3.0], atol=1e-7)
    assert sol.gap[i] < 1e-9


def test_absent_fields_equal_zero_row_fields():
    """qpsut03 with A, b, G, h None and partly infinite bounds."""
    problem, known = qpsolvers.problems.get_qpsut03()
    P, q, _, _, _, _, lb, ub = problem.unpack()
    with x64(F64):
        sol = solve_one(as_jax(qpm.QP(P, q, lb=lb, ub=ub), F64), iterations=20)
    assert sol.y_eq.shape == (0,) and sol.z_ineq.shape == (0,)
    assert qpp.relative_error(sol.x, known.x) <= KNOWN_X_TOL
    names, _, _, _ = u_batch()
    padded_x = u_solutions(F64)[0].x[names.index("qpsut03"), :4]
    np.testing.assert_allclose(sol.x, padded_x, rtol=1e-9, atol=1e-12)


# ---------------------------------------------------------------- jit / vmap / NaN


def test_vmap_equals_loop_of_single_solves():
    problems, _ = wbc_problems(1)
    batch = as_jax(qpp.stack(problems, F32), F32)
    xb = np.asarray(trace_batch(batch)[0].x)
    for i in range(len(problems)):
        xi = np.asarray(solve_one(jax.tree.map(lambda v, i=i: v[i], batch)).x)
        assert np.linalg.norm(xb[i] - xi) <= VMAP_REL_TOL * np.linalg.norm(xi)


def test_unrolled_scan_gives_the_same_solution():
    """Settings.unroll only changes how the iterations are looped, not what they compute:
    5 warm-started iterations, rolled and fully unrolled, on controller-shaped problems."""
    problems, _ = wbc_problems(1)
    batch = as_jax(qpp.stack(problems[:4], F32), F32)
    cold = jax.vmap(lambda p: qpm.solve(p, iterations=3))(batch)

    def run(unroll):
        s = qpm.Settings(unroll=unroll)
        f = jax.jit(jax.vmap(lambda p, w: qpm.solve(p, iterations=5, warm_start=w, settings=s)))
        return np.asarray(f(batch, cold).x)

    rolled, unrolled = run(1), run(5)
    assert np.isfinite(rolled).all()
    np.testing.assert_allclose(unrolled, rolled, rtol=1e-5, atol=1e-6 * np.abs(rolled).max())


def test_no_nan_at_zero_one_two_iterations():
    """history[k] is exactly what solve(iterations=k) returns (same function, same
    ops); the traces above are all finite, here k = 0, 1, 2 explicitly."""
    for dtype in (F32, F64):
        _, hist = u_solutions(dtype)
        for k in (0, 1, 2):
            assert_finite(jax.tree.map(lambda v, k=k: v[:, k], hist))


# -------------------------------------------------------------------------- gradients


def test_gradients_match_finite_differences():
    """d(w . x*)/dq and /db, unrolled through GRAD_ITERATIONS iterations, in float64, on a
    problem with active G rows, active lower and upper bounds and a fixed variable whose
    active set survives the perturbations (strict complementarity margins >= 0.5).

    One compiled vmapped value_and_grad serves everything: row 0 is the problem itself,
    then +-h along each coordinate of q and b (for central differences), then the
    gradient of x after 0, 1 and 2 iterations (must be finite)."""
    qp0, x_star, *_ = qpp.kkt_problem(np.random.default_rng(3))
    n, m = qp0.q.shape[0], qp0.b.shape[0]
    w = np.concatenate([np.random.default_rng(4).standard_normal(n), np.zeros(U[0] - n)])
    h = 1e-6
    few = (0, 1, 2)
    rows = 1 + 2 * (n + m) + len(few)
    dq, db = np.zeros((rows, U[0])), np.zeros((rows, U[1]))
    for k in range(n):
        dq[1 + k, k], dq[1 + n + m + k, k] = h, -h
    for k in range(m):
        db[1 + n + k, k], db[1 + 2 * n + m + k, k] = h, -h
    select = np.zeros((rows, GRAD_ITERATIONS + 1))  # which iteration count's x
    select[: 1 + 2 * (n + m), -1] = 1.0
    for r, k in enumerate(few):
        select[1 + 2 * (n + m) + r, k] = 1.0
    with x64(F64):
        qp = as_jax(qpp.pad_problem(qp0, *U), F64)

        def loss(q, b, sel):
            _, hist = qpm.solve_with_history(
                qp._replace(q=q, b=b), iterations=GRAD_ITERATIONS, settings=qpm.Settings()
            )
            return jnp.dot(sel, hist.x @ w), hist.x[-1]

        vg = jax.jit(jax.vmap(jax.value_and_grad(loss, argnums=(0, 1), has_aux=True)))
        (f, x), (gq, gb) = vg(qp.q + dq, qp.b + db, jnp.asarray(select))
    f, x, gq, gb = (np.asarray(v) for v in (f, x, gq, gb))
    assert np.all(np.isfinite(gq)) and np.all(np.isfinite(gb))
    assert np.abs(x[:, :n] - x_star).max() < 1e-4  # same active set everywhere
    fd = (f[1 : 1 + n + m] - f[1 + n + m : 1 + 2 * (n + m)]) / (2 * h)
    grad = np.concatenate([gq[0, :n], gb[0, :m]])
    np.testing.assert_allclose(grad, fd, rtol=GRAD_REL_TOL, atol=GRAD_REL_TOL * np.abs(fd).max())


# ------------------------------------------------------------------------- warm start


@pytest.mark.parametrize("dtype", [F32, F64], ids=["float32", "float64"])
def test_warm_start_from_exact_solution_stays(dtype):
    names, padded, refs, known = u_batch()
    tol = F32_REL_TOL if dtype == F32 else F64_REL_TOL
    k = len(names)
    with x64(dtype):
        exact = qpm.Solution(
            *(jnp.asarray(np.stack([kn[j] for kn in known]), dtype) for j in range(4)),
            *(jnp.zeros(k, dtype),) * 3,
        )
        batch = as_jax(qpp.stack(padded, dtype), dtype)
        sol, hist = trace_batch(batch, exact, qpm.WARM_START_ITERATIONS)
    assert_finite(sol)
    for it in range(qpm.WARM_START_ITERATIONS + 1):  # after 0, 1, 2, ... iterations
        for i, ref in enumerate(refs):
            n0 = ref.x.shape[0]
            err = qpp.relative_error(np.asarray(hist.x[i, it, :n0]), ref.x)
            assert err <= tol, (names[i], it, err)


def test_warm_start_next_tick():
    """Previous tick's float32 solution; P, q, b of the controller-shaped problems
    perturbed by 1%: WARM_START_ITERATIONS iterations reach F32_REL_TOL again."""
    names, padded, _, _ = u_batch()
    rng = np.random.default_rng(9)
    nxt, refs = [], []
    for (name, p, transform), q in zip(_u_sources(), padded, strict=True):
        if name.startswith(("wbc", "redundant", "torque")):
            p = qpp.perturb(p, rng, 0.01)
            refs.append(qpp.reference_solution(p).x)
            q = qpp.pad_problem(transform(p) if transform else p, *U)
        else:
            refs.append(None)
        nxt.append(q)
    prev = jax.tree.map(jnp.asarray, u_solutions(F32)[0])
    sol, _ = trace_batch(as_jax(qpp.stack(nxt, F32), F32), prev, qpm.WARM_START_ITERATIONS)
    for i, ref in enumerate(refs):
        if ref is not None:
            err = qpp.relative_error(np.asarray(sol.x[i, : ref.shape[0]]), ref)
            assert err <= F32_REL_TOL, (names[i], err)


# ----------------------------------------------------------------------------- errors


def test_shape_mismatches_raise_value_errors_naming_the_field():
    qp, *_ = qpp.kkt_problem(np.random.default_rng(0))  # n = 8, m_eq = 2, m_in = 5
    cases = {
        "QP.b has shape (3,), expected (2,) to match A's rows": qp._replace(b=np.ones(3)),
        "QP.h has shape (4,)": qp._replace(h=np.ones(4)),
        "QP.q has shape (7,)": qp._replace(q=np.ones(7)),
        "QP.A has shape (2, 7)": qp._replace(A=np.ones((2, 7))),
        "QP.G has shape (5, 9)": qp._replace(G=np.ones((5, 9))),
        "QP.lb has shape (9,)": qp._replace(lb=np.ones(9)),
        "QP.ub has shape (8, 1)": qp._replace(ub=np.ones((8, 1))),
        "QP.P has shape (8, 7)": qp._replace(P=np.ones((8, 7))),
        "QP.A and QP.b must both be given or both be None": qp._replace(b=None),
    }
    for message, bad in cases.items():
        pattern = message.replace("(", r"\(").replace(")", r"\)")
        with pytest.raises(ValueError, match=pattern):
            qpm.solve(bad)
        with pytest.raises(ValueError, match=pattern):
            jax.jit(qpm.solve)(bad)  # at trace time, before anything runs
    good = qpm.QP(*(jnp.asarray(v, jnp.float32) for v in qp))
    ws = qpm.Solution(
        x=jnp.zeros(8), y_eq=jnp.zeros(3), z_ineq=jnp.zeros(5), z_box=jnp.zeros(8),
        primal_residual=jnp.zeros(()), dual_residual=jnp.zeros(()), gap=jnp.zeros(()),
    )  # fmt: skip
    with pytest.raises(ValueError, match=r"warm_start.y_eq has shape \(3,\)"):
        qpm.solve(good, warm_start=ws)
    with pytest.raises(ValueError, match="iterations must be >= 0"):
        qpm.solve(good, iterations=-1)
