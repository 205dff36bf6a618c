"""The interior-point method's linear algebra: one block factorization per iteration.

The bound rows are eliminated into K = P + rho A'A + diag(z/s), the equality and G rows
stay in a Schur complement C K^-1 C' + diag(reg, s/z) with C = [A; G] (`factorize`);
both are Cholesky-factored and their triangular factors inverted (`inv_factor`: XLA's
Cholesky and `tri_inv`, or the Pallas kernel of `cholinv`), so that every solve of the
Newton system (`newton`) is a few matvecs.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_landing.control.config import FACTORS  # the values of Settings.factor
from mjx_landing.control.qp.stacked import Data, State

__all__ = [
    "FACTORS",
    "Factor",
    "check_factor",
    "factorize",
    "inv_factor",
    "newton",
    "resolve_factor",
    "tri_inv",
]


class Factor(NamedTuple):
    Li: jax.Array  # (n, n) inverse Cholesky factor of K (see `factorize`); with
    # Settings.split k, (2, N, N): the inverse factors of K's blocks x[:k], x[k:], each
    # padded with an identity to N = max(k, n - k)
    V: jax.Array  # (n, m_eq + m_in) Li [A; G]' (columns of fixed variables zeroed)
    Lsi: jax.Array  # (m_eq + m_in, m_eq + m_in) inverse Cholesky factor of the Schur matrix


def _diag_blocks(L, t):
    """The (N/t, t, t) diagonal blocks of the (N, N) matrix L."""
    k = L.shape[0] // t
    # (k, k, t, t) blocks in row-major order; the diagonal ones are every (k+1)-th: a
    # strided slice (cheap to compile), not a gather.
    return L.reshape(k, t, k, t).transpose(0, 2, 1, 3).reshape(k * k, t, t)[:: k + 1]


def tri_inv(L):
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


def _li_mul(d: Data, Li, r, transpose: bool = False):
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


def resolve_factor(factor: str, dtype) -> str:
    """Settings.factor "auto": the Pallas kernel for a float32 problem on a GPU (on an
    H100 2.3x faster than XLA's Cholesky and inverse on the controller's Newton blocks,
    and exact in float32 where XLA's matmuls round to TF32), XLA otherwise."""
    if factor != "auto":
        return factor
    f32 = jnp.dtype(dtype) == jnp.float32
    return "pallas" if f32 and jax.default_backend() == "gpu" else "xla"


def check_factor(factor: str, dtype) -> str:
    """Settings.factor resolved (`resolve_factor`) for a problem of ``dtype``; raises
    `ValueError` where it cannot run (unknown, a float32 kernel for float64, no GPU)."""
    if factor not in FACTORS:
        raise ValueError(f"Settings.factor must be one of {FACTORS}, got {factor!r}")
    factor = resolve_factor(factor, dtype)
    if factor != "xla":
        if jnp.finfo(dtype).bits == 64:
            raise ValueError(
                f"Settings.factor={factor!r} computes in float32 and this QP is "
                "float64: use factor='xla' for float64 problems."
            )
        if factor == "pallas" and jax.default_backend() != "gpu":
            raise ValueError(
                "Settings.factor='pallas' runs a Triton kernel and needs a GPU; on "
                f"{jax.default_backend()!r} use 'xla' (or 'pallas-interpret' to test it)."
            )
    return factor


def inv_factor(M, factor: str):
    """L^-1 of the Cholesky factor L of each SPD matrix in M (..., n, n)."""
    if factor == "xla":
        inv = tri_inv
        for _ in range(M.ndim - 2):
            inv = jax.vmap(inv)
        return inv(jnp.linalg.cholesky(M))
    from mjx_landing.control import cholinv

    return cholinv.inv_chol(M, interpret=factor == "pallas-interpret")


def factorize(d: Data, st: State, reg, reg_dual, weight_max, factor: str = "xla") -> Factor:
    """Factor the Newton system at `st`.

    Bound rows are eliminated into K = P + rho A'A + diag(z/s of the bound rows) (fixed
    variables: identity rows/columns): diagonal weights, however large, are harmless to a
    Cholesky factorization. Equality rows and G rows stay in a Schur complement
    C K^-1 C' + diag(reg, s/z) with C = [A; G]: forming G' diag(z/s) G instead would
    cancel catastrophically in float32 once a dense row is active (z/s ~ 1e9). The
    augmented-Lagrangian term rho A'A (compensated in `newton`, so the step is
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
        Li = inv_factor(blocks, factor)
    else:
        Li = inv_factor(K, factor)
    V = _li_mul(d, Li, d.Cf.T)
    S = V.T @ V
    # G rows: + s/z (inverse weight, >= 1/weight_max); absent rows: 1 (their C row is 0).
    z_g = jnp.maximum(st.z[:m_in], 1 / weight_max)
    inv_w = jnp.where(act[:m_in], st.s[:m_in] / z_g, 1.0)
    extra = jnp.concatenate([jnp.zeros((m_eq,), S.dtype), inv_w])
    S = S + jnp.diag(extra)
    Lsi = inv_factor(_regularized(S, reg_dual, reg_dual), factor)
    return Factor(Li, V, Lsi)


def newton(d: Data, fac: Factor, r1, r2):
    """Solve [[K, C'], [C, -D]] [dx; u] = [r1; r2] via the Schur complement on C = [A; G].

    K contains rho A'A, so the first row is K dx + C'u = r1 + rho A'r2[:m_eq] (the same
    solution as with P alone, since A dx = r2[:m_eq]).
    """
    m_eq = d.A.shape[0]
    if d.split:  # rho per row (Settings.split)
        r1 = r1 + d.Cf[:m_eq].T @ (d.rho * r2[:m_eq])
    else:  # scalar rho after the product: the float32 rounding the iteration counts assume
        r1 = r1 + d.rho * (d.Cf[:m_eq].T @ r2[:m_eq])
    t = _li_mul(d, fac.Li, r1)
    u = fac.Lsi.T @ (fac.Lsi @ (fac.V.T @ t - r2))
    dx = _li_mul(d, fac.Li, t - fac.V @ u, transpose=True)
    return dx, u
