"""Benchmark of `mjx_landing.control.qp.solve` on controller-shaped QPs (a script, not a test).

    python benchmarks/bench_qp.py [--batches 1,64,1024] [--repeats 5] [--problems 50]

Prints, on jax.devices()[0]:
* QPs per second at each batch size, float32, DEFAULT_ITERATIONS, cold start, and warm
  started at WARM_START_ITERATIONS; compile time reported apart from run time; timings
  after block_until_ready, median (and best) of several repeats after a warm-up call;
* the worst relative error vs qpsolvers over --problems problems per stance (single
  and double) in float32 at DEFAULT_ITERATIONS and in float64 at FLOAT64_ITERATIONS,
  and how many iterations a warm start from the previous tick needs when P, q, b change
  by 1%.
Runs on a GPU machine without qpsolvers: the references are then this solver's own
float64 solutions at 3 x FLOAT64_ITERATIONS (labelled so), which still measures float32
on that device; --no-accuracy skips the part.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]  # run from a checkout, no install needed

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import qp_problems as qpp  # noqa: E402

from mjx_landing.control import qp as qpm  # noqa: E402


def _batch(n_stance: int, size: int, dtype, seed0: int = 0, distinct: int = 64):
    """`size` problems cycling through `distinct` random ones (generation is numpy)."""
    probs = [
        qpp.wbc_like_problem(np.random.default_rng(seed0 + s), n_stance)
        for s in range(min(size, distinct))
    ]
    return [probs[i % len(probs)] for i in range(size)]


def _timed(f, *args, repeats: int):
    jax.block_until_ready(f(*args))  # warm-up (caches, allocation)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(f(*args))
        times.append(time.perf_counter() - t)
    return statistics.median(times), min(times)


def throughput(batches, repeats: int, n_stance: int) -> None:
    print(f"\nThroughput, float32, n_stance={n_stance} (n=60, m_eq={6 + 6 * n_stance}, m_in=44)")
    print(f"{'batch':>6} {'mode':>13} {'iters':>5} {'compile s':>9} {'median s':>9} "
          f"{'best s':>8} {'QPs/s':>9}")  # fmt: skip
    for size in batches:
        problems = _batch(n_stance, size, np.float32)
        batch = qpm.QP(*(jnp.asarray(v) for v in qpp.stack(problems, np.float32)))
        cold = jax.jit(jax.vmap(lambda p: qpm.solve(p)))
        t = time.perf_counter()
        cold_c = cold.lower(batch).compile()
        t_cold = time.perf_counter() - t
        med, best = _timed(cold_c, batch, repeats=repeats)
        print(f"{size:>6} {'cold':>13} {qpm.DEFAULT_ITERATIONS:>5} {t_cold:>9.2f} {med:>9.4f} "
              f"{best:>8.4f} {size / med:>9.0f}")  # fmt: skip
        prev = cold_c(batch)
        rng = np.random.default_rng(1)
        nxt = [qpp.perturb(p, rng, 0.01) for p in problems[: min(size, 64)]]
        nxt = [nxt[i % len(nxt)] for i in range(size)]
        nbatch = qpm.QP(*(jnp.asarray(v) for v in qpp.stack(nxt, np.float32)))
        k = qpm.WARM_START_ITERATIONS
        warm = jax.jit(
            jax.vmap(lambda p, w, k=k: qpm.solve(p, iterations=k, warm_start=w)),
        )
        t = time.perf_counter()
        warm_c = warm.lower(nbatch, prev).compile()
        t_warm = time.perf_counter() - t
        med, best = _timed(warm_c, nbatch, prev, repeats=repeats)
        print(f"{size:>6} {'warm (1% chg)':>13} {k:>5} {t_warm:>9.2f} {med:>9.4f} "
              f"{best:>8.4f} {size / med:>9.0f}")  # fmt: skip


def _errors(x, refs):
    return np.array([qpp.relative_error(xi, r) for xi, r in zip(x, refs, strict=True)])


def _needed(hist_x, refs, tol):
    """Per problem: the smallest k such that the error stays <= tol for all k' >= k."""
    err = np.stack([_errors(hist_x[:, k], refs) for k in range(hist_x.shape[1])], 1)
    ok = err <= tol
    out = []
    for row in ok:
        if not row[-1]:
            out.append(np.inf)
        else:
            bad = np.nonzero(~row)[0]
            out.append(0 if bad.size == 0 else int(bad[-1]) + 1)
    return np.array(out), err


def _self_references(problems, iterations: int):
    """Stand-in references where qpsolvers is missing: this solver in float64 with
    `iterations` iterations (on the CPU it agrees with qpsolvers to ~3e-8)."""
    with jax.enable_x64(True):
        batch = qpm.QP(*(jnp.asarray(v) for v in qpp.stack(problems, np.float64)))
        f = jax.jit(jax.vmap(lambda p: qpm.solve(p, iterations=iterations)))
        return list(np.asarray(f(batch).x))


def accuracy(n_problems: int, have_qpsolvers: bool) -> None:
    settings = qpm.Settings()
    extra = 10  # iterations traced beyond the documented counts

    def trace(dtype, iters, warm=None):
        if warm is None:
            f = jax.vmap(lambda p: qpm.solve_with_history(p, iterations=iters, settings=settings))
            return jax.jit(f)
        return jax.jit(
            jax.vmap(
                lambda p, w: qpm.solve_with_history(
                    p, iterations=iters, warm_start=w, settings=settings
                )
            )
        )

    if have_qpsolvers:
        what = "qpsolvers (proxqp, float64)"

        def reference(problems):
            return [qpp.reference_solution(p).x for p in problems]
    else:
        k_ref = 3 * qpm.FLOAT64_ITERATIONS
        what = f"this solver in float64 at {k_ref} iterations (qpsolvers not installed)"

        def reference(problems):
            return _self_references(problems, k_ref)

    print(f"\nAccuracy vs {what}, {n_problems} problems per stance")
    for n_stance in (1, 2):
        problems = _batch(n_stance, n_problems, np.float64, seed0=10_000, distinct=n_problems)
        refs = reference(problems)
        # float32, cold, DEFAULT_ITERATIONS (and how many it takes).
        batch32 = qpm.QP(*(jnp.asarray(v) for v in qpp.stack(problems, np.float32)))
        it32 = qpm.DEFAULT_ITERATIONS + extra
        sol32, hist32 = trace(np.float32, it32)(batch32)
        need32, err32 = _needed(np.asarray(hist32.x), refs, 1e-3)
        d = qpm.DEFAULT_ITERATIONS
        print(f"  n_stance={n_stance} float32 cold: worst rel err {err32[:, d].max():.2e} at "
              f"{d} iterations (median {np.median(err32[:, d]):.1e}); iterations to 1e-3: "
              f"max {need32.max():.0f}, median {np.median(need32):.0f}")  # fmt: skip
        # float64, cold, FLOAT64_ITERATIONS.
        with jax.enable_x64(True):
            batch64 = qpm.QP(*(jnp.asarray(v) for v in qpp.stack(problems, np.float64)))
            it64 = qpm.FLOAT64_ITERATIONS + extra
            _, hist64 = trace(np.float64, it64)(batch64)
            need64, err64 = _needed(np.asarray(hist64.x), refs, 1e-6)
        d = qpm.FLOAT64_ITERATIONS
        print(f"  n_stance={n_stance} float64 cold: worst rel err {err64[:, d].max():.2e} at "
              f"{d} iterations (median {np.median(err64[:, d]):.1e}); iterations to 1e-6: "
              f"max {need64.max():.0f}, median {np.median(need64):.0f}")  # fmt: skip
        # float32 warm start from the previous tick's solution (1% change of P, q, b).
        rng = np.random.default_rng(7)
        nxt = [qpp.perturb(p, rng, 0.01) for p in problems]
        nrefs = reference(nxt)
        prev = jax.tree.map(lambda v: v, sol32)
        nbatch = qpm.QP(*(jnp.asarray(v) for v in qpp.stack(nxt, np.float32)))
        wk = qpm.WARM_START_ITERATIONS + extra
        _, histw = trace(np.float32, wk, warm=True)(nbatch, prev)
        needw, errw = _needed(np.asarray(histw.x), nrefs, 1e-3)
        k = qpm.WARM_START_ITERATIONS
        start = _errors(np.asarray(prev.x), nrefs)
        print(f"  n_stance={n_stance} float32 warm (1% change; previous solution's error "
              f"{np.median(start):.1e} median): worst rel err {errw[:, k].max():.2e} at {k} "
              f"iterations; iterations to 1e-3: max {needw.max():.0f}, median "
              f"{np.median(needw):.0f}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batches", default="1,64,1024")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--problems", type=int, default=50, help="per stance, accuracy part")
    ap.add_argument("--stance", type=int, default=1, choices=(1, 2), help="throughput part")
    ap.add_argument("--no-accuracy", action="store_true")
    args = ap.parse_args()
    dev = jax.devices()[0]
    print(f"device: {dev} ({dev.platform}), jax {jax.__version__}")
    print(
        f"DEFAULT_ITERATIONS={qpm.DEFAULT_ITERATIONS} "
        f"FLOAT64_ITERATIONS={qpm.FLOAT64_ITERATIONS} "
        f"WARM_START_ITERATIONS={qpm.WARM_START_ITERATIONS}"
    )
    throughput([int(b) for b in args.batches.split(",")], args.repeats, args.stance)
    if args.no_accuracy:
        return
    try:
        import qpsolvers  # noqa: F401

        have_qpsolvers = True
    except ImportError:
        have_qpsolvers = False
    accuracy(args.problems, have_qpsolvers)


if __name__ == "__main__":
    main()
