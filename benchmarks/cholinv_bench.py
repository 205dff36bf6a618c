"""Inverse Cholesky factors of the QP's stacks: XLA (jnp.linalg.cholesky, then
qp.linalg.tri_inv) against the Pallas kernel (cholinv.inv_chol) per kernel configuration.

    python benchmarks/cholinv_bench.py [--batch 16384]

Per stack the QP factors each iteration at batch B: its two 32 x 32 Newton blocks
(2B matrices) and its 18 x 18 Schur complement (B matrices, padded to 32 by both
paths). Prints the median time of each path and each (matrices per program, warps),
and the backward error max|W A W' - I| against float64 on 256 matrices whose diagonal
spans 1e-6..1e9 (the barrier weights), for both.
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_landing.control import cholinv
from mjx_landing.control import qp as qpm


def spd(B: int, n: int, seed: int) -> np.ndarray:
    r = np.random.default_rng(seed)
    X = r.standard_normal((B, n, 12)).astype(np.float32)
    d = (10.0 ** r.uniform(-6, 9, (B, n))).astype(np.float32)
    return X @ X.transpose(0, 2, 1) / 12 + 1e-6 + d[:, :, None] * np.eye(n, dtype=np.float32)


def median_ms(fn, inputs, reps: int = 30) -> float:
    for a in inputs:  # compile and warm up
        jax.block_until_ready(fn(a))
    ts = []
    for k in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(inputs[k % len(inputs)]))  # two input sets: no cache reuse
        ts.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(ts)


def backward(W, A64) -> float:
    W = np.asarray(W, np.float64)
    return float(np.abs(W @ A64 @ np.swapaxes(W, -1, -2) - np.eye(A64.shape[-1])).max())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=16384)
    args = ap.parse_args(argv)
    B = args.batch
    interpret = jax.default_backend() != "gpu"
    print(f"device {jax.devices()[0].device_kind}, batch {B}, pallas interpret={interpret}")
    xla = jax.jit(lambda A: qpm.inv_factor(A, "xla"))
    # (kernel, matrices per program, warps); the blocked kernel takes one matrix. The
    # defaults first: on an H100 the stacked configurations took about 20 s each to
    # compile and time, so a call with a time limit may not reach the last ones.
    stacked = [(1, 1), (1, 2), (2, 1), (2, 2), (4, 4)]
    configs = [("blocked", 1, nw) for nw in (1, 2)]
    configs += [("stacked", bb, nw) for bb, nw in stacked]
    best = {}
    for label, m, n in (("Newton blocks", 2 * B, 32), ("Schur complement", B, 18)):
        inputs = [jnp.asarray(spd(m, n, s)) for s in (1, 2)]
        A = spd(256, n, 3)
        t_x = median_ms(xla, inputs)
        e_x = backward(xla(jnp.asarray(A)), A.astype(np.float64))
        print(f"\n{label}: {m} matrices of {n} x {n}")
        print(f"  xla: {t_x:.3f} ms, backward error {e_x:.1e}", flush=True)
        for kernel, bb, nw in [configs[0], configs[2]] if interpret else configs:
            f = jax.jit(lambda A, k=kernel, bb=bb, nw=nw: cholinv.inv_chol(
                A, interpret=interpret, kernel=k, block=bb, num_warps=nw))  # fmt: skip
            name = f"pallas {kernel} block={bb} warps={nw}"
            try:
                t = median_ms(f, inputs)
                e = backward(f(jnp.asarray(A)), A.astype(np.float64))
            except Exception as ex:  # noqa: BLE001 (a configuration Triton refuses)
                print(f"  {name}: failed: {type(ex).__name__}: {ex}"[:400])
                continue
            print(f"  {name}: {t:.3f} ms ({t_x / t:.2f}x), backward error {e:.1e}", flush=True)
            if t < best.get(label, (np.inf,))[0]:
                best[label] = (t, kernel, bb, nw)
    # The loop takes the configuration fastest on the Newton blocks (the larger stack);
    # benchmarks/device/call_cholinv.sh reads this line.
    if "Newton blocks" in best:
        _, kernel, bb, nw = best["Newton blocks"]
        print(f"\nbest on the Newton blocks: kernel={kernel} block={bb} warps={nw}")


if __name__ == "__main__":
    main()
