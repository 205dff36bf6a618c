"""Reference path: the same controller stepping MuJoCo C in float64.

Used to check the fast path: on flat ground both must walk, with CoM trajectories
that agree. Physics is MuJoCo C (`mj_step1` / `mj_step2` split the step exactly where
the MJX rollout calls its controller); the controller is the same JAX code, jitted
once and called every tick on float64 inputs. With `exact_qp=True` every QP is solved
to optimality by `qpsolvers` (proxqp) instead of the unrolled solver.

Call it with 64-bit JAX enabled (`jax.config.update("jax_enable_x64", True)` or inside
`with jax.enable_x64(True):`); otherwise the controller runs in float32.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_landing.control import controller as ctl
from mjx_landing.control import qp as qp_lib
from mjx_landing.control import wbc
from mjx_landing.plant.robot import corner_contact_mujoco, measure_mujoco
from mjx_landing.sim import rollout


def exact_solve(problem: qp_lib.QP) -> np.ndarray:
    """The QP's optimum by proxqp (qpsolvers), float64."""
    import qpsolvers

    p = {k: None if v is None else np.asarray(v, np.float64) for k, v in problem._asdict().items()}
    for mat, vec in (("A", "b"), ("G", "h")):
        if p[mat] is not None and p[mat].shape[0] == 0:  # no such rows in this form
            p[mat] = p[vec] = None
    x = qpsolvers.solve_qp(
        p["P"], p["q"], G=p["G"], h=p["h"], A=p["A"], b=p["b"],
        lb=p["lb"], ub=p["ub"], solver="proxqp", eps_abs=1e-9, eps_rel=0.0,
    )  # fmt: skip
    if x is None:
        raise RuntimeError("qpsolvers (proxqp) found no solution for a controller QP")
    return x


def _tick_functions(w: rollout.Walker, vp: ctl.VariantParams, mon: rollout.Monitor):
    """The jitted per-tick calls: (tick, build, exact_tail).

    ``tick(rs, row, st, met)`` runs the controller and the monitor in one call, so that
    dispatch costs one round trip per tick; ``build(rs, row, st)`` only builds the QP
    (for `exact_qp`), ``exact_tail(rs, row, st, met, refs, x)`` turns its exact solution
    into torques and monitors the tick.
    """

    def finish(met, rs, row, st, refs, tau, primal, dual, qp_ok=True):
        # The NaN check looks at the state the controller just saw; MuJoCo C itself
        # warns and resets on divergence, which the verdict also catches (fell/tilt).
        code = mon.failure_code(rs, mon.finite(rs.qpos, rs.qvel))
        met, ok, sample = mon.update(
            met, rs, row, code, refs, tau, primal, dual, jnp.asarray(qp_ok)
        )
        return met, ok, sample

    @jax.jit
    def tick_fn(rs, row, st, met):
        refs, st = ctl.walk_refs(w.sp, row, rs, st, vp)
        out = wbc.control(w.wcfg, w.idx, rs, refs, warm_start=st.warm, fallback_tau=st.tau)
        st = st._replace(warm=out.solution, tau=out.tau)
        sol = out.solution
        met, ok, sample = finish(
            met, rs, row, st, refs, out.tau, sol.primal_residual, sol.dual_residual, out.ok
        )
        return out.tau, st, met, ok, sample

    @jax.jit
    def build_fn(rs, row, st):
        refs, st = ctl.walk_refs(w.sp, row, rs, st, vp)
        return wbc.build_qp(w.wcfg, w.idx, rs, refs), refs, st

    @jax.jit
    def exact_tail_fn(rs, row, st, met, refs, x):
        tau = wbc.torques(w.idx, w.wcfg, rs, x)[0]
        problem = wbc.build_qp(w.wcfg, w.idx, rs, refs)
        r_in = jnp.max(jnp.maximum(problem.G @ x - problem.h, 0.0), initial=0.0)
        primal = jnp.maximum(jnp.abs(problem.A @ x - problem.b).max(), r_in)
        met, ok, sample = finish(met, rs, row, st, refs, tau, primal, jnp.zeros_like(primal))
        return tau, met, ok, sample

    return tick_fn, build_fn, exact_tail_fn


def _step1_and_measure(m_c: mujoco.MjModel, d: mujoco.MjData, w: rollout.Walker):
    """`mj_step1`, then the robot state the controller sees, with the last step's
    contacts (what the sensors saw), as in `rollout.make_tick`."""
    cc, cp, cn = corner_contact_mujoco(w.idx, d, np.zeros(w.idx.corner_geom.shape + (3,)))
    mujoco.mj_step1(m_c, d)
    rs = measure_mujoco(m_c, d, w.idx)
    cp = np.where(cc[..., None], cp, rs.corner_pos)
    return rs._replace(corner_contact=cc, corner_contact_pos=cp, ground_normal=cn)


def simulate_mujoco(
    m_c: mujoco.MjModel,
    w: rollout.Walker,
    schedule: ctl.Schedule,
    vp: ctl.VariantParams,
    *,
    qpos0=None,
    qvel0=None,
    exact_qp: bool = False,
    progress=None,
    solve=None,
):
    """Run one rollout on MuJoCo C. Returns (Metrics, Log) as numpy, like the MJX path.

    progress: optional callable(ticks_done, ticks_total). solve: with ``exact_qp``, the
    solver of the tick's QP (default `exact_solve`; the CPU peer times it).
    """
    d = rollout.initial_data(m_c, qpos0, qvel0)
    mon = rollout.Monitor(w.idx, w.rcfg, w.swing_foot_id, w.sp.dt)
    T = schedule.com_pos.shape[0]
    every = w.rcfg.log_every if w.rcfg.log_every > 0 else T
    dtype = jnp.result_type(float)

    vp = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype), vp)
    tick_fn, build_fn, exact_tail_fn = _tick_functions(w, vp, mon)
    schedule = ctl.Schedule(*[np.asarray(a) for a in schedule])

    def row_at(i):
        return ctl.Schedule(*[a[i] for a in schedule])

    rs = _step1_and_measure(m_c, d, w)
    st = ctl.initial_ctrl_state(jax.tree_util.tree_map(jnp.asarray, rs))
    problem, _, _ = build_fn(rs, row_at(0), st)
    warm = jax.jit(lambda p: qp_lib.solve(p, iterations=rollout.COLD_ITERATIONS))(problem)
    st = st._replace(warm=warm)
    met = rollout.init_metrics(mon.n_slots, dtype)
    samples = []
    last = None
    for i in range(T):
        row = row_at(i)
        if exact_qp:
            problem, refs, st = build_fn(rs, row, st)
            x = (solve or exact_solve)(problem)
            tau, met, ok, sample = exact_tail_fn(rs, row, st, met, refs, x)
        else:
            tau, st, met, ok, sample = tick_fn(rs, row, st, met)
        d.ctrl[:] = np.asarray(tau)
        mujoco.mj_step2(m_c, d)
        for _ in range(w.rcfg.physics_per_control - 1):
            mujoco.mj_step(m_c, d)
        last = sample
        if (i + 1) % every == 0:
            samples.append(sample)
        if progress is not None and (i + 1) % 500 == 0:
            progress(i + 1, T)
        if not bool(ok):
            break
        rs = _step1_and_measure(m_c, d, w)
    # A failed run stops early; its log holds the last sample from then on, as the
    # frozen MJX rollout does.
    n_samples = -(-T // every)
    while len(samples) < n_samples:
        samples.append(last)
    log = jax.tree_util.tree_map(lambda *a: np.stack([np.asarray(x) for x in a]), *samples)
    return jax.tree_util.tree_map(np.asarray, met), log
