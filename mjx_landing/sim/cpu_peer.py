"""The CPU peer of the GPU bench: the same closed loop as a user without a GPU runs it.

One process per core, each walking the bench's scene (HS+HAC on an Experiment 2
terrain, one trial per process) for the first ``ticks`` control ticks on MuJoCo C
physics (`sim.mujoco_c`: ``mj_step1``, the controller, ``mj_step2``, one more
``mj_step``), with the controller

- ``jax``: the JAX controller jitted for the CPU (float32, as on the GPU), one call a
  tick, or
- ``proxqp``: the same QP built in JAX and solved to optimality by proxqp through
  qpsolvers (`mujoco_c.simulate_mujoco` ``exact_qp``).

Rates are control ticks per second (2 physics steps and one controller call each): per
core (the median of the processes' own rates) and in total (all ticks over the time
from the first process's start to the last one's end, `bench.overlapped_steps_per_s`).
A compiled CPU implementation of this loop can be no faster than MuJoCo C's physics
plus proxqp's solve of the loop's own QPs, both measured here: ``bound`` is that rate,
1 / (2 t_step + t_solve) per core, times the cores.

The timed span starts after the first `WARM_TICKS` ticks (the JAX controller compiles
on its first call) and ends with the last tick.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import statistics
import time

WARM_TICKS = 500
"""Ticks before the timed span: `simulate_mujoco` reports progress every 500 ticks."""


def _worker(args):
    """One process: (mode, ticks, trial) -> (start, end, timed ticks, solve seconds,
    solves, C seconds per step)."""
    mode, ticks, trial = args
    import jax
    import mujoco
    import numpy as np

    from mjx_landing.plant import terrain as terrain_lib
    from mjx_landing.sim import mujoco_c
    from mjx_landing.sim import runner as experiment

    r = experiment.ChunkRunner(1, verbose=False, progress=False)
    c = r.program("exp2", {}, 10, compile=False)
    m_c = c.setup.m_c
    s = terrain_lib.sample_terrain(c.preset, c.layout, 0, int(trial))
    ids = np.asarray(c.tile_ids)
    pos, quat = terrain_lib.tile_poses(m_c.geom_pos[ids, :2], m_c.geom_size[ids, 2], s)
    m_c.geom_pos[ids], m_c.geom_quat[ids] = pos, quat
    w = c.setup.walker(None)
    sched = jax.tree_util.tree_map(lambda a: np.asarray(a)[: WARM_TICKS + ticks], c.sched)
    vp = c.setup.variant._replace(hac=np.float64(1.0))
    marks = {}
    solve = {"s": 0.0, "n": 0}

    def progress(done, total):
        marks.setdefault(done, time.perf_counter())

    def timed_solve(problem):
        t0 = time.perf_counter()
        x = mujoco_c.exact_solve(problem)
        if marks:  # only the timed span's solves
            solve["s"] += time.perf_counter() - t0
            solve["n"] += 1
        return x

    mujoco_c.simulate_mujoco(
        m_c, w, sched, vp, exact_qp=mode == "proxqp", progress=progress, solve=timed_solve
    )
    end = time.perf_counter()
    # MuJoCo C's own step time on this scene, for the bound
    d = mujoco.MjData(m_c)
    mujoco.mj_resetDataKeyframe(m_c, d, 0)
    n = 2000
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(m_c, d)
    t_step = (time.perf_counter() - t0) / n
    return marks[WARM_TICKS], end, ticks, solve["s"], solve["n"], t_step


def measure(ticks: int = 1000, cores: int | None = None, modes=("jax", "proxqp")) -> dict:
    """The CPU peer rows: for each mode, ticks/s per core and in all, on ``cores``
    processes (default: every core); and the bound from the proxqp run's solve times."""
    from mjx_landing.sim.bench import overlapped_steps_per_s

    cores = cores or os.cpu_count() or 1
    ctx = mp.get_context("spawn")
    out: dict = {"cores": cores, "ticks": ticks}
    for mode in modes:
        with ctx.Pool(cores) as pool:
            res = pool.map(_worker, [(mode, ticks, i) for i in range(cores)])
        spans = [(a, b) for a, b, *_ in res]
        out[f"{mode}_ticks_per_s"] = overlapped_steps_per_s(spans, ticks)
        out[f"{mode}_ticks_per_s_per_core"] = statistics.median(t / (b - a) for a, b, t, *_ in res)
        out["c_step_s"] = statistics.median(r[5] for r in res)
        if mode == "proxqp":
            per_solve = sum(r[3] for r in res) / max(1, sum(r[4] for r in res))
            out["proxqp_solve_s"] = per_solve
            per_tick = 2 * out["c_step_s"] + per_solve
            out["bound_ticks_per_s_per_core"] = 1.0 / per_tick
            out["bound_ticks_per_s"] = cores / per_tick
    return out


def markdown(peer: dict) -> str:
    lines = [
        f"CPU peer: the closed loop on MuJoCo C, {peer['cores']} processes (one per core), "
        f"{peer['ticks']} timed control ticks each.\n",
        "| controller | ticks/s per core | ticks/s in all |",
        "|---|---|---|",
    ]
    names = {
        "jax": "JAX controller (CPU, float32)",
        "proxqp": "QP by proxqp (qpsolvers)",
        "bound": "bound: MuJoCo C step x 2 + proxqp solve",
    }
    for k, label in names.items():
        if f"{k}_ticks_per_s" in peer:
            lines.append(
                f"| {label} | {peer[f'{k}_ticks_per_s_per_core']:,.0f} | "
                f"{peer[f'{k}_ticks_per_s']:,.0f} |"
            )
    if "proxqp_solve_s" in peer:
        lines.append(
            f"\nMuJoCo C step {peer['c_step_s'] * 1e6:.0f} us, proxqp solve "
            f"{peer['proxqp_solve_s'] * 1e6:.0f} us (medians over the processes)."
        )
    return "\n".join(lines) + "\n"
