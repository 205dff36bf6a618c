"""Inverse Cholesky factors of stacks of small SPD matrices in one Pallas kernel.

The QP (`qp.linalg`) needs W = L^-1 for A = L L' of its Newton blocks and Schur
complement every iteration. On XLA that is `jnp.linalg.cholesky` followed by
`qp.linalg.tri_inv`: on an H100 the batched Cholesky alone runs as 13 kernel launches per
60 x 60 factorization (46 us each at batch 8192,
reports/bench/profile_scan_h100_engine1_8192.log), and the recursive doubling of
`tri_inv` adds slices, matmuls and concatenations per level. Here one
Triton kernel (Pallas) does both for matrices held in registers: the right-looking
Cholesky, with each elimination step applied to the identity alongside,
so that W comes out directly (column j: d = sqrt(A_jj), l = A[j+1:, j] / d; row j of
W divided by d; rows i > j of W minus l_i times it; A[j+1:, j+1:] minus l l'). That
is forward substitution done column by column, the same arithmetic a triangular
inverse does, in one launch with one read of A and one write of W. Two kernel bodies
(`KERNELS`): whole n x n tiles for a block of matrices per program, or one matrix per
program in 16 x 16 blocks joined by matmuls (a quarter of the elimination's work at
n = 32; `benchmarks/cholinv_bench.py` times both).

`inv_chol` is differentiable (a custom JVP: dW = -Phi(W dA W') W, Phi = lower triangle
with the diagonal halved) and vmappable (a custom vmap rule: a batch axis joins the
stack of matrices, so a vmapped QP still makes one launch). A is symmetrized first, as
`jnp.linalg.cholesky` does.
"""

from __future__ import annotations

import functools
import os

import jax
import jax.numpy as jnp

__all__ = ["BLOCK", "BLOCKED_TILE", "KERNEL", "KERNELS", "NUM_WARPS", "inv_chol"]

KERNELS = ("stacked", "blocked")
"""The two kernel bodies: `_stacked_kernel` (several whole matrices per program) and
`_blocked_kernel` (one matrix per program, in BLOCKED_TILE blocks with matmuls)."""
KERNEL = "blocked"
"""The default kernel. On an H100 at batch 16384
(reports/bench/pallas_cholinv_h100_16384.log), with one warp a program: 0.75 ms for the
32768 Newton blocks of 32 x 32 (XLA 1.69 ms, the stacked kernel 1.23 ms), 0.51 ms for the
16384 Schur complements (XLA 0.77, stacked 0.56); the loop 1.09x faster than with XLA
(stacked: 1.04x)."""
BLOCKED_TILE = 16
"""Block size of the blocked kernel (the smallest a Triton dot takes)."""
BLOCK = 1
"""Matrices per program of the stacked kernel (a power of 2; the blocked one takes one).
One program holds A and W of each of its matrices in registers, 2 x 32 x 32 floats per
matrix. On the H100 more matrices per program were slower: 1.17 ms for the Newton blocks
with 1 (1 warp), 2.31 ms with 4 (4 warps)."""
NUM_WARPS = 1
"""Warps per kernel program: the fastest for both kernels on the H100 (blocked: 0.75 ms
with 1, 1.17 with 2, 1.39 with 4). `benchmarks/cholinv_bench.py` times the alternatives;
MJX_LANDING_PALLAS_KERNEL, _BLOCK and _WARPS override the defaults (for benchmarks)."""


def _config() -> tuple[str, int, int]:
    env = os.environ
    return (
        env.get("MJX_LANDING_PALLAS_KERNEL", KERNEL),
        int(env.get("MJX_LANDING_PALLAS_BLOCK", BLOCK)),
        int(env.get("MJX_LANDING_PALLAS_WARPS", NUM_WARPS)),
    )


def _eliminate(A, steps: int):
    """W = L^-1 of each A (..., n, n) whose columns from `steps` on are identity padding
    (`_padded_stack`): there an elimination step changes nothing, so it is skipped (the 18 x 18
    Schur complements, padded to 32, take 18 steps, not 32)."""
    n = A.shape[-1]
    # Rows and columns are picked with one-hot masks and reductions and kept as (.., n, 1)
    # / (.., 1, n) tiles: Pallas' Triton lowering slices no values (only refs), and a
    # reduction keeps the tile's layout where a transpose would shuffle it.
    ri = jax.lax.broadcasted_iota(jnp.int32, (n, 1), 0)
    ci = jax.lax.broadcasted_iota(jnp.int32, (1, n), 1)
    W = jnp.broadcast_to((ri == ci).astype(jnp.float32), A.shape)
    for j in range(steps):
        e_c = (ci == j).astype(jnp.float32)
        e_r = (ri == j).astype(jnp.float32)
        col = jnp.sum(A * e_c, axis=-1, keepdims=True)  # A[:, j]
        row = jnp.sum(A * e_r, axis=-2, keepdims=True)  # A[j, :], equal: A stays symmetric
        inv_d = jax.lax.rsqrt(jnp.sum(col * e_r, axis=-2, keepdims=True))  # 1 / L_jj
        l_c = jnp.where(ri > j, col * inv_d, 0.0)  # L[i, j] for i > j
        l_r = jnp.where(ci > j, row * inv_d, 0.0)
        w_j = jnp.sum(W * e_r, axis=-2, keepdims=True) * inv_d  # row j of L^-1
        W = W * (1.0 - e_r) + e_r * w_j - l_c * w_j
        A = A - l_c * l_r
    return W


def _stacked_kernel(a_ref, w_ref, *, steps: int):
    """The "stacked" kernel: a block of whole matrices (bb, n, n) per program, eliminated
    column by column (n steps over n x n tiles: ~11 n^3 flops a matrix, all in registers)."""
    w_ref[...] = _eliminate(a_ref[...].astype(jnp.float32), steps).astype(w_ref.dtype)


def _blocked_kernel(a_ref, w_ref, *, steps: int, h: int):
    """The "blocked" kernel: one matrix per program in h x h blocks (left-looking block
    Cholesky): each diagonal block's inverse factor by `_eliminate` on an h x h tile, the
    blocks below it as L_ij = (A_ij - sum_k L_ik L_jk') W_jj' and then W = L^-1 block by
    block, W_ij = -W_ii sum_{j<=k<i} L_ik W_kj, with matmuls (Triton dots need h >= 16).
    For n = 32 and h = 16 the elimination does a quarter of the stacked kernel's work."""
    n = a_ref.shape[-1]
    nb = n // h
    hi = jax.lax.Precision.HIGHEST  # IEEE float32 products, not TF32

    def blk(i, j):
        return a_ref[0, i * h : (i + 1) * h, j * h : (j + 1) * h].astype(jnp.float32)

    def mul(x, y):
        return jnp.dot(x, y, precision=hi)

    def mul_t(x, y):  # x y'
        return jax.lax.dot_general(x, y, (((1,), (1,)), ((), ())), precision=hi)

    L, Wd = {}, {}
    for j in range(nb):
        S = blk(j, j)
        for k in range(j):
            S = S - mul_t(L[j, k], L[j, k])
        Wd[j] = _eliminate(S, min(max(steps - j * h, 0), h))
        for i in range(j + 1, nb):
            X = blk(i, j)
            for k in range(j):
                X = X - mul_t(L[i, k], L[j, k])
            L[i, j] = mul_t(X, Wd[j])
    W = {}
    for i in range(nb):
        for j in range(nb):
            if j > i:
                out = jnp.zeros((h, h), jnp.float32)
            elif j == i:
                out = W[i, j] = Wd[i]
            else:
                acc = mul(L[i, j], Wd[j])
                for k in range(j + 1, i):
                    acc = acc + mul(L[i, k], W[k, j])
                out = W[i, j] = -mul(Wd[i], acc)
            w_ref[0, i * h : (i + 1) * h, j * h : (j + 1) * h] = out.astype(w_ref.dtype)


def _launch(A, steps: int, interpret: bool, kernel: str, block: int, num_warps: int):
    """W for A of shape (m, n, n), n a power of 2, identity from row and column `steps`
    on: one pallas_call over m / block programs (the stack padded with identities to a
    multiple of `block`; one matrix per program for the blocked kernel)."""
    from jax.experimental import pallas as pl

    m, n, _ = A.shape
    if kernel == "blocked":
        h = min(n, BLOCKED_TILE)
        body, block = functools.partial(_blocked_kernel, steps=steps, h=h), 1
    else:
        body = functools.partial(_stacked_kernel, steps=steps)
    pad = (-m) % block
    if pad:
        A = jnp.concatenate([A, jnp.broadcast_to(jnp.eye(n, dtype=A.dtype), (pad, n, n))])
    extra = {}
    if not interpret:
        from jax.experimental.pallas import triton as plt

        extra["compiler_params"] = plt.CompilerParams(num_warps=num_warps, num_stages=1)
    spec = pl.BlockSpec((block, n, n), lambda i: (i, 0, 0))
    W = pl.pallas_call(
        body,
        out_shape=jax.ShapeDtypeStruct(A.shape, A.dtype),
        grid=(A.shape[0] // block,),
        in_specs=[spec],
        out_specs=spec,
        interpret=interpret,
        **extra,
    )(A)
    return W[:m]


def _padded_stack(A, interpret: bool, kernel: str, block: int, num_warps: int):
    """W for A of shape (..., n, n): symmetrized, padded to a power-of-2 size with an
    identity block (Triton tiles are powers of 2), flattened to one stack."""
    *lead, n, _ = A.shape
    A = 0.5 * (A + jnp.swapaxes(A, -1, -2))
    N = 1 << max(n - 1, 0).bit_length()
    if N != n:
        eye = jnp.diag((jnp.arange(N) >= n).astype(A.dtype))
        A = jnp.pad(A, [(0, 0)] * len(lead) + [(0, N - n), (0, N - n)]) + eye
    W = _launch(A.reshape(-1, N, N), n, interpret, kernel, block, num_warps)
    return W.reshape(*lead, N, N)[..., :n, :n]


@functools.cache
def _op(interpret: bool, kernel: str, block: int, num_warps: int):
    """The differentiable, vmappable W(A) for one kernel configuration."""

    @jax.custom_batching.custom_vmap
    def primal(A):
        return _padded_stack(A, interpret, kernel, block, num_warps)

    @primal.def_vmap
    def _(axis_size, in_batched, A):
        # The batch axis (at 0) becomes one more leading axis of the stack: still one
        # launch, however many vmaps (rollouts, the QP's two blocks) wrap the call.
        del axis_size
        return primal(A), True

    @jax.custom_jvp
    def f(A):
        return primal(A)

    @f.defjvp
    def _(primals, tangents):
        (A,), (dA,) = primals, tangents
        W = primal(A)
        # A = L L', W = L^-1: W dA W' = W dL + (W dL)' with W dL lower triangular, so
        # W dL = Phi(W dA W') and dW = -W dL W.
        dA = 0.5 * (dA + jnp.swapaxes(dA, -1, -2))
        X = W @ dA @ jnp.swapaxes(W, -1, -2)
        phi = jnp.tril(X) - 0.5 * jnp.eye(X.shape[-1], dtype=X.dtype) * X
        return W, -phi @ W

    return f


def inv_chol(
    A,
    *,
    interpret: bool = False,
    kernel: str | None = None,
    block: int | None = None,
    num_warps: int | None = None,
):
    """L^-1 of the Cholesky factor of each SPD matrix in A (..., n, n), float32.

    `interpret` runs the kernel through Pallas' interpreter (any backend; slow, for
    tests on the CPU); otherwise it needs a GPU. `kernel` is one of `KERNELS` (`block`,
    matrices per program, applies to the stacked one).
    """
    if A.dtype != jnp.float32:
        raise ValueError(f"inv_chol computes in float32; got {A.dtype}.")
    k, b, w = _config()
    kernel, block, num_warps = kernel or k, block or b, num_warps or w
    if kernel not in KERNELS:
        raise ValueError(f"inv_chol: kernel must be one of {KERNELS}, got {kernel!r}.")
    if block < 1 or block & (block - 1):
        raise ValueError(f"inv_chol: block must be a power of 2, got {block}.")
    return _op(bool(interpret), kernel, int(block), int(num_warps))(A)
