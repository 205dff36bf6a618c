"""`mjx_landing.control.cholinv`: the Pallas inverse Cholesky kernel against XLA's Cholesky and
triangular inverse, and the QP with it against qpsolvers.

On the CPU the kernel runs through Pallas' interpreter (the same kernel body, lowered to
XLA ops); that it also lowers to Triton, as a GPU needs, is checked by exporting it for
CUDA, which needs no GPU.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import qp_problems as qpp

from mjx_landing.control import cholinv, wbc
from mjx_landing.control import qp as qpm
from mjx_landing.errors import InvalidConfig

F32_EPS = float(np.finfo(np.float32).eps)
WELL_TOL = 64 * F32_EPS
"""|W_pallas - W_xla| / max|W| on matrices of condition ~10: both are float32 Cholesky
inverses of another summation order, each within a few n eps of the exact one (measured
1.5e-8 at n = 18)."""
BACKWARD_RATIO = 8.0
"""Worst backward error max|W A W' - I| of the kernel over that of XLA, on matrices whose
diagonal spans 1e-6..1e9 (the QP's barrier weights): both algorithms are backward
stable with the same order of bound; measured 4.1 (4.9e-4 against 1.2e-4)."""


def spd(rng, *lead, n=18, spread=False):
    X = rng.standard_normal((*lead, n, 12 if spread else n))
    A = X @ np.swapaxes(X, -1, -2) / X.shape[-1]
    if spread:
        A = A + 1e-6 + (10.0 ** rng.uniform(-6, 9, (*lead, n)))[..., None] * np.eye(n)
    else:
        A = A + np.eye(n)
    return A.astype(np.float32)


def pallas(A, kernel=None):
    return cholinv.inv_chol(jnp.asarray(A), interpret=True, kernel=kernel)


def xla(A):
    return qpm.inv_factor(jnp.asarray(A), "xla")


@pytest.mark.parametrize(
    ("n", "kernel"),
    # The blocked kernel (the default) at every shape it treats differently (60: 4 x 4
    # blocks of 16, the whole QP's matrix); the stacked one (for benchmarks) padded.
    [(18, "blocked"), (32, "blocked"), (1, "blocked"), (60, "blocked"), (18, "stacked")],
    ids=lambda v: f"n{v}" if isinstance(v, int) else v,
)  # fmt: skip
def test_kernel_matches_xla_on_stacks(n, kernel):
    A = spd(np.random.default_rng(n), 3, 2, n=n)
    W = np.asarray(pallas(A, kernel))
    ref = np.asarray(xla(A))
    assert W.shape == A.shape
    assert np.abs(W - ref).max() <= WELL_TOL * np.abs(ref).max()
    assert np.all(np.triu(W, 1) == 0)  # lower triangular, exactly


def test_kernel_is_backward_stable_like_xla_at_the_qps_conditioning():
    A = spd(np.random.default_rng(3), 256, n=32, spread=True)
    A64 = A.astype(np.float64)

    def backward(W):
        W = np.asarray(W, np.float64)
        return np.abs(W @ A64 @ np.swapaxes(W, -1, -2) - np.eye(32)).max()

    assert backward(pallas(A)) <= BACKWARD_RATIO * backward(xla(A))


def test_vmap_makes_one_launch_and_equals_the_stack():
    A = jnp.asarray(spd(np.random.default_rng(4), 5, 2, n=32))
    f = jax.vmap(jax.vmap(pallas))
    assert str(jax.make_jaxpr(f)(A)).count("pallas_call") == 1
    np.testing.assert_array_equal(np.asarray(f(A)), np.asarray(pallas(A)))


def test_gradient_matches_xlas():
    """Per rollout, as gradient tuning takes it: vmap of grad (the custom JVP's primal
    goes through the custom vmap rule)."""
    A = jnp.asarray(spd(np.random.default_rng(5), 3, n=18))

    def loss(f):
        return jax.vmap(jax.grad(lambda a: jnp.sum(jnp.sin(3.0 * f(a)))))(A)

    g_p, g_x = np.asarray(loss(pallas)), np.asarray(loss(xla))
    assert np.abs(g_p - g_x).max() <= WELL_TOL * np.abs(g_x).max() * 10  # 10: the chain


@pytest.mark.parametrize("kernel", cholinv.KERNELS)
def test_kernel_lowers_to_triton_for_a_gpu(kernel):
    """Export for CUDA: runs Pallas' Triton lowering on this machine, no GPU needed."""
    from jax import export

    f = jax.jit(lambda a: cholinv.inv_chol(a, kernel=kernel))
    check = export.DisabledSafetyCheck.custom_call("__gpu$xla.gpu.triton")
    exp = export.export(f, platforms=["cuda"], disabled_checks=[check])(
        jax.ShapeDtypeStruct((2, 8, 28, 28), jnp.float32)
    )
    assert exp.mlir_module().count("__gpu$xla.gpu.triton") == 1


@pytest.mark.parametrize(
    ("split", "n_stance"), [(0, 1), (28, 2)], ids=["whole_single", "split_double"]
)
def test_qp_with_the_kernel_meets_the_float32_target(split, n_stance):
    """The controller-shaped problems of tests/test_qp.py, cold, at the default iteration
    count: against qpsolvers, to the tolerance the XLA factorization meets in
    tests/test_qp.py. Whole and split factorization, one stance each, with the default
    kernel (each compile of the interpreted kernel inside the solver costs about 20 s
    here)."""
    problems = [qpp.wbc_like_problem(np.random.default_rng(100 + k), n_stance) for k in range(3)]
    refs = [qpp.reference_solution(p) for p in problems]
    s = qpm.Settings(split=split, factor="pallas-interpret")
    x = jax.jit(jax.vmap(lambda p: qpm.solve(p, settings=s).x))(
        as_f32(qpp.stack(problems, np.float32))
    )
    for x_p, ref in zip(np.asarray(x), refs, strict=True):
        assert np.all(np.isfinite(x_p))
        assert qpp.relative_error(x_p, ref.x) <= 1e-3  # test_qp.F32_REL_TOL: the solver's target


def as_dtype(p, dtype):
    return qpm.QP(*(None if v is None else jnp.asarray(v, dtype) for v in p))


def as_f32(p):
    return as_dtype(p, jnp.float32)


def test_bad_uses_are_refused_with_a_sentence():
    A = spd(np.random.default_rng(6), n=4)
    with pytest.raises(ValueError, match="float32"):
        cholinv.inv_chol(jnp.asarray(A, jnp.float16))
    with pytest.raises(ValueError, match="kernel must be one of"):
        cholinv.inv_chol(jnp.asarray(A), interpret=True, kernel="magma")
    with pytest.raises(ValueError, match="power of 2"):
        cholinv.inv_chol(jnp.asarray(A), interpret=True, block=3)
    p = qpp.wbc_like_problem(np.random.default_rng(1), 2)
    qp32 = as_f32(p)
    with pytest.raises(ValueError, match="factor must be one of"):
        qpm.solve(qp32, settings=qpm.Settings(factor="cusolver"))
    if jax.default_backend() != "gpu":
        with pytest.raises(ValueError, match="needs a GPU"):
            qpm.solve(qp32, settings=qpm.Settings(factor="pallas"))
        with pytest.raises(InvalidConfig, match="qp_factor='pallas' runs a Triton .*needs a GPU"):
            wbc.WBCConfig(qp_factor="pallas")
    with pytest.raises(InvalidConfig, match="qp_factor must be one of"):
        wbc.WBCConfig(qp_factor="cusolver")
    with jax.enable_x64(True):
        qp64 = as_dtype(p, jnp.float64)
        with pytest.raises(ValueError, match="float64"):
            qpm.solve(qp64, settings=qpm.Settings(factor="pallas-interpret"))


def test_auto_is_the_kernel_for_float32_on_a_gpu_and_xla_otherwise():
    """The controller's default (WBCConfig.qp_factor "auto"), resolved per problem."""
    gpu = jax.default_backend() == "gpu"
    assert qpm.resolve_factor("auto", jnp.float32) == ("pallas" if gpu else "xla")
    assert qpm.resolve_factor("auto", jnp.float64) == "xla"  # the kernel is float32 only
    for f in ("xla", "pallas", "pallas-interpret"):
        assert qpm.resolve_factor(f, jnp.float32) == f
    assert wbc.WBCConfig().qp_factor == "auto"
    assert "qp_factor" not in wbc.WBCConfig().changed()
    assert wbc.qp_settings(wbc.WBCConfig(), 28).factor == "auto"
    # On this backend auto computes what its resolution computes: the same program.
    p = as_f32(qpp.wbc_like_problem(np.random.default_rng(2), 2))

    def program(factor):
        s = qpm.Settings(split=28, factor=factor)
        return str(jax.make_jaxpr(lambda p: qpm.solve(p, iterations=2, settings=s).x)(p))

    resolved = qpm.resolve_factor("auto", jnp.float32)
    assert program("auto") == program(resolved)
    assert (program("auto") == program("pallas-interpret")) == (resolved == "pallas")
