"""MJX's constraint-solver caps on real walking states, against MuJoCo C in float64.

    python benchmarks/solver_caps_check.py --walks exp2:1:FF exp2:2:HS+HAC \
        --caps 8,8 4,4 8,4 4,8 3,3 2,4

MJX runs the Newton solver in a `while_loop` that a batch leaves only when its slowest
rollout has converged (or at `opt.iterations`), and each Newton iteration runs the full
`opt.ls_iterations` line-search scan (under `vmap` its `cond` is a `select`: every
iteration is computed). So the caps set the cost of every physics step on a GPU, and
they should be as small as accuracy allows.

1. MuJoCo C (float64) walks the whole Table II rollout (terrain, style, HAC as given)
   with the project's controller (`walk.run_mujoco`), and records, per physics step, the
   Newton iterations and the line-search cost evaluations it needed, and every
   `--every`-th state (qpos, qvel, ctrl, qacc_warmstart).
2. On those states, MuJoCo C with loose caps (100 / 50) gives the reference qacc; MJX
   (float32, this machine's JAX) solves them under each cap pair ``iterations,ls``, and
   the script prints the largest, 99th-percentile and median |qacc - reference| and the
   histogram of the Newton iterations MJX used.

A cap pair that leaves the errors where 8,8 has them costs no accuracy on these states;
whether the verdicts hold is checked at scale by comparing Table II runs
(`qp_iterations_check.py --compare-only`).
"""

from __future__ import annotations

import argparse
import inspect
import sys
import textwrap
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402


def _walk_states(terrain: str, trial: int, variant: str, every: int):
    """MuJoCo C walk: (model, states (n, nq+nv+nu+nv), newton iters, ls evals, success)."""
    import mujoco

    from mjx_landing.plant import terrain as terrain_lib
    from mjx_landing.sim import mujoco_c as reference
    from mjx_landing.sim import rollout, walk
    from mjx_landing.sim import runner as experiment

    preset = experiment.load_terrain(terrain, {})
    m_c, layout, ids = experiment._terrain_model(preset, 10)
    s = terrain_lib.sample_terrain(preset, layout, 0, trial)
    flat = m_c.geom_pos[ids].copy()
    half = m_c.geom_size[ids, 2].copy()
    one = terrain_lib.TerrainSample(*(np.asarray(x)[None] for x in s))
    pos, quat = terrain_lib.tile_poses(flat[:, :2], half, one)
    m_c.geom_pos[ids] = pos[0]
    m_c.geom_quat[ids] = quat[0]
    style = "HS" if variant.startswith("HS") else "FF"
    setup = walk.WalkSetup.create(style, 10, hac=variant.endswith("+HAC"), m_c=m_c)

    niter, nevals, states = [], [], []
    real = mujoco

    class Recorder:
        """`mujoco` as `reference` sees it, recording each physics step's solver stats."""

        def __getattr__(self, k):
            return getattr(real, k)

        def _record(self, d):
            n = int(d.solver_niter[0])
            niter.append(n)
            nevals.append(max((int(d.solver[i].neval) for i in range(n)), default=0))
            if len(niter) % every == 0:
                states.append(np.concatenate([d.qpos, d.qvel, d.ctrl, d.qacc_warmstart]))

        def mj_step2(self, m, d):
            real.mj_step2(m, d)
            self._record(d)

        def mj_step(self, m, d):
            real.mj_step(m, d)
            self._record(d)

    saved = reference.mujoco
    reference.mujoco = Recorder()
    try:
        met, _, _ = walk.run_mujoco(setup)
    finally:
        reference.mujoco = saved
    ok = bool(rollout.summarize(met, setup.plan, setup.rcfg)["success"])
    return m_c, np.array(states), np.array(niter), np.array(nevals), ok


def _expose_newton_iterations() -> bool:
    """Make `mjx.forward` return the Newton iterations in ``d._impl.solver_niter`` (MJX
    computes but drops them). Rebuilds `solver.solve` from its source with that one field
    added; False (histogram not shown) where the source is not as expected."""
    from mujoco.mjx._src import solver

    src = textwrap.dedent(inspect.getsource(solver.solve))
    key = "'qacc': ctx.qacc,"
    if key not in src:
        return False
    src = src.replace(key, key + " '_impl.solver_niter': ctx.solver_niter,")
    ns = dict(solver.__dict__)
    exec(src, ns)  # noqa: S102 - MJX's own source, one field added
    solver.solve = ns["solve"]
    return True


def check(m_c, states: np.ndarray, caps: list[tuple[int, int]], counted: bool) -> None:
    import jax
    import jax.numpy as jnp
    import mujoco
    from mujoco import mjx

    nq, nv, nu = m_c.nq, m_c.nv, m_c.nu
    qpos, qvel, ctrl, qw = np.split(states, np.cumsum([nq, nv, nu]), axis=1)
    loose = _copy(m_c)
    loose.opt.iterations, loose.opt.ls_iterations = 100, 50
    d = mujoco.MjData(loose)
    ref = np.zeros((len(states), nv))
    for i in range(len(states)):
        d.qpos[:], d.qvel[:], d.ctrl[:], d.qacc_warmstart[:] = qpos[i], qvel[i], ctrl[i], qw[i]
        mujoco.mj_forward(loose, d)
        ref[i] = d.qacc
    print(
        f"  {len(states)} states; reference |qacc| max per state, mean "
        f"{np.abs(ref).max(1).mean():.1f}"
    )
    d0 = mjx.put_data(m_c, mujoco.MjData(m_c))
    args = tuple(jnp.asarray(x, jnp.float32) for x in (qpos, qvel, ctrl, qw))
    for it, ls in caps:
        m = _copy(m_c)
        m.opt.iterations, m.opt.ls_iterations = it, ls
        mx = mjx.put_model(m)

        def f(q, v, c, w, mx=mx):
            out = mjx.forward(mx, d0.replace(qpos=q, qvel=v, ctrl=c, qacc_warmstart=w))
            return out.qacc, out._impl.solver_niter

        qa, ni = jax.jit(jax.vmap(f))(*args)
        err = np.abs(np.asarray(qa, np.float64) - ref).max(axis=1)
        hist = f"; Newton iterations used {np.bincount(np.asarray(ni)).tolist()}" if counted else ""
        print(
            f"  iterations={it} ls_iterations={ls}: |qacc err| max {err.max():.3g}, "
            f"p99 {np.quantile(err, 0.99):.3g}, median {np.median(err):.3g}{hist}"
        )


def _copy(m):
    import copy

    return copy.deepcopy(m)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--walks", nargs="+", default=["exp2:1:FF", "exp2:2:HS+HAC"],
                    help="TERRAIN:TRIAL:VARIANT of each MuJoCo C walk")  # fmt: skip
    ap.add_argument("--caps", nargs="+", default=["8,8", "4,4", "8,4", "4,8", "3,3", "2,4"])
    ap.add_argument("--every", type=int, default=14, help="keep every k-th physics step")
    args = ap.parse_args()
    caps = [tuple(int(x) for x in c.split(",")) for c in args.caps]
    counted = _expose_newton_iterations()
    for w in args.walks:
        terrain, trial, variant = w.split(":")
        t0 = time.perf_counter()
        m_c, states, niter, nevals, ok = _walk_states(terrain, int(trial), variant, args.every)
        print(
            f"{w}: MuJoCo C walk {'succeeds' if ok else 'fails'}, {len(niter)} physics steps "
            f"in {time.perf_counter() - t0:.0f} s (caps {m_c.opt.iterations}, "
            f"{m_c.opt.ls_iterations})"
        )
        print(f"  C Newton iterations per step: {np.bincount(niter).tolist()}")
        print(f"  C line-search evaluations, most in one iteration: {np.bincount(nevals).tolist()}")
        check(m_c, states, caps, counted)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
