"""QPs per second of `mjx_landing.qp.solve` on controller-shaped problems (not a test).

Usage: python benchmarks/bench_qp.py [--batches 1 64 1024] [--iterations N]
Prints, on the first JAX device, float32: compile time apart, then the best of a few
timed runs after block_until_ready; and, where qpsolvers is installed, the worst
relative error against proxqp (float64) over 20 problems at the timed iteration count.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from qp_problems import wbc_like_problem  # noqa: E402

from mjx_landing import qp  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024])
    ap.add_argument("--iterations", type=int, default=qp.DEFAULT_ITERATIONS)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    dev = jax.devices()[0]
    print(f"device {dev.platform}:{dev.device_kind}, float32, {a.iterations} iterations")
    rng = np.random.default_rng(0)
    base = [wbc_like_problem(rng, n_stance=2) for _ in range(16)]
    fn = jax.jit(jax.vmap(lambda p: qp.solve(p, iterations=a.iterations).x))
    for B in a.batches:
        ps = [base[i % len(base)] for i in range(B)]
        batch = jax.tree_util.tree_map(lambda *x: jnp.asarray(np.stack(x), jnp.float32), *ps)
        t0 = time.perf_counter()
        c = fn.lower(batch).compile()
        compile_s = time.perf_counter() - t0
        jax.block_until_ready(c(batch))
        best = np.inf
        for _ in range(a.repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(c(batch))
            best = min(best, time.perf_counter() - t0)
        print(f"batch {B:5d}: {B / best:12,.0f} QPs/s  (compile {compile_s:.1f} s)")
    try:
        from qp_problems import reference_solution, relative_error
    except ImportError:
        return
    try:
        import qpsolvers  # noqa: F401
    except ImportError:
        print("qpsolvers missing: accuracy skipped")
        return
    errs = []
    one = jax.jit(lambda p: qp.solve(p, iterations=a.iterations).x)
    for s in range(20):
        p = wbc_like_problem(np.random.default_rng(100 + s), n_stance=1 + s % 2)
        ref = reference_solution(p)
        x = one(qp.QP(*(jnp.asarray(v, jnp.float32) for v in p)))
        errs.append(relative_error(x, ref.x))
    print(f"worst relative error vs proxqp over 20 problems: {max(errs):.2e}")


if __name__ == "__main__":
    main()
