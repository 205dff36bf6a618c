"""The gradient problem: a batch of rollouts simulated once to their window starts, and
the compiled per-rollout value_and_grad of the window loss from there (`GradProblem`).

numpy at import; JAX, MuJoCo and the simulator are imported inside the functions.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from mjx_landing.config.gains import GainSet, HACGains
from mjx_landing.errors import InvalidConfig
from mjx_landing.tuning.grad.config import LossWeights
from mjx_landing.tuning.grad.objective import Windows, cast_rows, landing_windows, make_window_loss

# ------------------------------------------------------------------ the plain tick scan


def initial_carry(m, w, d0, row0, vp):
    """The scan carry of `rollout.make_tick` at a rollout's start (as `make_simulate`):
    ((split-stepped data, contacts), controller state, metrics, variant)."""
    import jax.numpy as jnp

    from mjx_landing.control import controller as ctl
    from mjx_landing.control import wbc
    from mjx_landing.plant.robot import measure_mjx
    from mjx_landing.sim import rollout

    dtype = d0.qpos.dtype
    vp = ctl.VariantParams(
        *[jnp.asarray(a, dtype) for a in vp[:3]],
        HACGains(*[jnp.asarray(a, dtype) for a in vp.gains]),
    )
    row0 = cast_rows(row0, dtype)
    phys = rollout.split_initial(m, d0)  # (split-stepped data, last step's contacts)
    # put_data's contact list has int32 geom ids, an MJX step's JAX's default int (int64
    # under jax_enable_x64): cast, so the scan carry keeps its type (no-op in float32).
    c = phys[1]
    phys = (
        phys[0],
        c.replace(**{k: getattr(c, k).astype(int) for k in ("geom1", "geom2", "geom")}),
    )
    rs = measure_mjx(m, phys[0], w.idx)
    st = ctl.initial_ctrl_state(rs)
    refs, _ = ctl.walk_refs(w.sp, row0, rs, st, vp)
    warm = wbc.cold_solution(w.wcfg, w.idx, rs, refs, rollout.COLD_ITERATIONS)
    st = st._replace(warm=warm)
    n_slots = rollout.Monitor(w.idx, w.rcfg, w.swing_foot_id).n_slots
    return (phys, st, rollout.init_metrics(n_slots, dtype), vp)


def initial_carry_fn(w):
    """(m, d0, row0, vp) -> `initial_carry` of walker ``w``."""
    return lambda m, d0, row0, vp: initial_carry(m, w, d0, row0, vp)


def make_advance(w):
    """(m, carry, rows) -> carry: the plain tick scan, no gradients (the prefix)."""
    import jax

    from mjx_landing.sim import rollout

    def advance(m, carry, rows):
        tick = rollout.make_tick(m, w)
        rows = cast_rows(rows, carry[0][0].qpos.dtype)
        carry, _ = jax.lax.scan(lambda c, r: (tick(c, r)[0], None), carry, rows)
        return carry

    return advance


# ------------------------------------------------------------------ the problem


@dataclass
class GradProblem:
    """Saved window-start states of a batch of rollouts and the compiled gradient.

    Built by `build_problem`; `value_and_grad(theta)` returns per-rollout losses,
    gradients (R, P) and WindowAux for the R = terrains x landings windows.
    """

    names: tuple[str, ...]
    base: GainSet
    windows: Windows
    setup: Any
    walker_grad: Any
    mx_grad_b: Any
    in_axes: Any
    carry0: Any
    rows: Any
    foot: Any
    fn: Any = None
    timings: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    rollouts: dict = field(default_factory=dict)

    @property
    def n_params(self) -> int:
        return len(self.names)

    @property
    def dtype(self):
        """The float dtype of the saved states (float32; float64 under jax_enable_x64):
        theta is passed in it, so the gradient is taken in the data's precision."""
        return self.carry0[0][0].qpos.dtype

    def value_and_grad(self, theta):
        import jax
        import jax.numpy as jnp

        if self.fn is None:
            raise RuntimeError("call compile() first")
        R = self.foot.shape[0]
        th = jnp.broadcast_to(jnp.asarray(theta, self.dtype), (R, self.n_params))  # (P,)|(R,P)
        (J, aux), g = jax.block_until_ready(
            self.fn(th, self.mx_grad_b, self.carry0, self.rows, self.foot)
        )
        return np.asarray(J), np.asarray(g), jax.tree_util.tree_map(np.asarray, aux)

    def replicate(self, n: int) -> GradProblem:
        """The same windows repeated n times (rollout r of the copy is r % R): a batch in
        which each row can get its own theta (finite differences in one call)."""
        import dataclasses

        import jax

        from mjx_landing.plant import terrain as terrain_lib

        R = self.foot.shape[0]
        idx = np.arange(n * R) % R
        samples = terrain_lib.TerrainSample(*(np.asarray(x)[idx] for x in self.extra["samples_r"]))
        mx, _ = terrain_lib.batch_model(self.extra["mx_grad"], self.extra["tile_ids"], samples)

        def rep(a):
            return a[idx]

        return dataclasses.replace(
            self,
            mx_grad_b=mx,
            carry0=jax.tree_util.tree_map(rep, self.carry0),
            rows=jax.tree_util.tree_map(rep, self.rows),
            foot=self.foot[idx],
            fn=None,
            timings={},
            extra={**self.extra, "samples_r": samples},
            rollouts={k: [v[i] for i in idx] for k, v in self.rollouts.items()},
        )

    def compile(self, weights: LossWeights | None = None, verbose: bool = True):
        import jax
        import jax.numpy as jnp

        loss = make_window_loss(
            self.walker_grad,
            weights or LossWeights(),
            self.names,
            self.base,
            self.setup.idx.mass,
        )
        vg = jax.value_and_grad(loss, has_aux=True)
        fn = jax.jit(jax.vmap(vg, in_axes=(0, self.in_axes, 0, 0, 0)))
        R = self.foot.shape[0]
        th = jnp.zeros((R, self.n_params), self.dtype)
        if verbose:
            print(
                f"compiling the gradient of {R} window(s) of {self.windows.length} ticks ...",
                flush=True,
            )
        t0 = time.perf_counter()
        self.fn = fn.lower(th, self.mx_grad_b, self.carry0, self.rows, self.foot).compile()
        self.timings["grad_compile_s"] = time.perf_counter() - t0
        return self


def exact_solver_loss(prob: GradProblem, weights: LossWeights, verbose: bool = True) -> dict:
    """The window loss at the start gains under MJX's exact (converged) constraint solver,
    for comparison with the differentiated one: ``{"loss_exact_solver": [R]}``."""
    import jax
    import jax.numpy as jnp

    from mjx_landing.plant import terrain as terrain_lib

    ex = prob.extra
    w_exact = prob.setup.walker(ex["mx_exact"])
    loss = make_window_loss(w_exact, weights, prob.names, prob.base, prob.setup.idx.mass)
    mx_b, in_axes = terrain_lib.batch_model(ex["mx_exact"], ex["tile_ids"], ex["samples_r"])
    fn = jax.jit(jax.vmap(loss, in_axes=(0, in_axes, 0, 0, 0)))
    R = prob.foot.shape[0]
    th = jnp.zeros((R, prob.n_params), prob.dtype)
    if verbose:
        print(
            "solver check: the window loss under the exact MJX solver (compiling) ...", flush=True
        )
    J, _ = jax.block_until_ready(fn(th, mx_b, prob.carry0, prob.rows, prob.foot))
    return {"loss_exact_solver": np.asarray(J).tolist()}


# ------------------------------------------------------------------ building it


class _Models(NamedTuple):
    """The walk and terrain models of a problem: exact (the prefix) and differentiated."""

    preset: Any
    setup: Any  # WalkSetup at the start gains
    windows: Windows
    layout: Any
    tile_ids: Any
    mx_exact: Any
    mx_grad: Any
    walker: Any  # of mx_exact
    walker_grad: Any  # of mx_grad


def _build_models(
    terrain, init_gains: GainSet, style, heel_angle_deg, steps, landings, window,
    grad_solver_iterations, gait_overrides,
) -> _Models:  # fmt: skip
    import copy

    from mujoco import mjx

    from mjx_landing.control import wbc
    from mjx_landing.plant import terrain as terrain_lib
    from mjx_landing.sim import rollout
    from mjx_landing.sim.walk import WalkSetup

    preset = terrain_lib.load_preset(terrain)
    gkw = dict(gait_overrides or {})
    base = WalkSetup.create(style, steps, heel_angle_deg, **gkw)
    m_c, layout, ids = terrain_lib.build_terrain_model(
        preset, base.plan.footstep_pos, base.plan.footstep_foot
    )
    rcfg = rollout.RolloutConfig(log_every=0)
    # The controller's QP runs 5 warm-started iterations a tick, not to convergence: its
    # frozen-step derivative is 15-30 % off over a window (float64 check in
    # tests/test_tune.py), so the window differentiates the unrolled solver exactly.
    # The simulated values are the same as with the default controller.
    wcfg = wbc.WBCConfig(qp_unrolled_gradient=True)
    setup = WalkSetup.create(
        style, steps, heel_angle_deg, hac=True, gains=init_gains.arrays(), m_c=m_c, rcfg=rcfg,
        wcfg=wcfg, **gkw,
    )  # fmt: skip
    win = landing_windows(setup.plan, landings, window)
    # The differentiated window runs a fixed number of solver iterations: reverse-mode AD
    # cannot go through the while loop of the converged solver.
    m_grad = copy.deepcopy(m_c)
    m_grad.opt.iterations = int(grad_solver_iterations)
    mx = mjx.put_model(m_c)
    mx_g = mjx.put_model(m_grad)
    return _Models(preset, setup, win, layout, ids, mx, mx_g, setup.walker(mx), setup.walker(mx_g))


class _Prefix(NamedTuple):
    """The rollouts simulated to their window starts: per landing and start delay."""

    samples: Any  # TerrainSample of the B trials
    saved: list  # [landing][delay] batched carry at the window start
    start: list  # [landing][delay] (B,) start tick
    engaged: list  # [landing] (B,) whether HAC engaged within the search
    delays: list  # start delays in ticks
    seconds: float


def _simulate_prefix(mod: _Models, seed: int, trials: np.ndarray, start_delays, verbose):
    """Run the B rollouts with the exact solver in chunks of the window grid, keeping,
    per landing and start delay, each rollout's state at its window start."""
    import jax
    import jax.numpy as jnp

    from mjx_landing.plant import terrain as terrain_lib

    setup, win = mod.setup, mod.windows
    B = trials.size
    samples = terrain_lib.sample_batch(mod.preset, mod.layout, seed, trials)
    mx_b, in_axes = terrain_lib.batch_model(mod.mx_exact, mod.tile_ids, samples)
    d1 = setup.initial_batch()
    d0 = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (B,) + a.shape), d1)
    vp = jax.tree_util.tree_map(
        lambda a: jnp.broadcast_to(jnp.asarray(a, d1.qpos.dtype), (B,) + np.shape(a)),
        setup.variant,
    )
    sched = setup.schedule
    row0 = jax.tree_util.tree_map(lambda a: a[0], sched)
    C = win.grid
    init = jax.jit(jax.vmap(initial_carry_fn(mod.walker), in_axes=(in_axes, 0, None, 0)))
    adv = jax.jit(jax.vmap(make_advance(mod.walker), in_axes=(in_axes, 0, None)))
    if verbose:
        print(
            f"simulating {B} rollout(s) to the landing(s) {', '.join(map(str, win.landing))} "
            f"(t = {win.earliest.min() * setup.gait.dt:.2f}..{win.latest.max() * setup.gait.dt:.2f}"
            " s; compiling first) ...",
            flush=True,
        )
    t0 = time.perf_counter()
    carry = init(mx_b, d0, row0, vp)

    def step(carry, t):
        rows_c = jax.tree_util.tree_map(lambda a: a[t : t + C], sched)
        return adv(mx_b, carry, rows_c), t + C

    def pick(mask, a, b):
        m = jnp.asarray(mask).reshape((B,) + (1,) * (a.ndim - 1))
        return jnp.where(m, a, b)

    delays = [int(round(x / setup.gait.dt)) // C * C for x in start_delays]
    saved, start, engaged = [], [], []  # [landing][delay]
    t = 0
    for j in range(len(win.landing)):
        while t < win.earliest[j]:
            carry, t = step(carry, t)
        keep = [carry] * len(delays)
        s_j = [np.full(B, t) for _ in delays]
        eng_at = np.full(B, np.iinfo(np.int64).max // 2)  # first boundary with HAC engaged
        done = np.zeros(B, bool)
        while t < win.latest[j] + max(delays) and (
            not done.all() or t < eng_at.max() - C + max(delays)
        ):
            carry, t = step(carry, t)
            if t <= win.latest[j]:
                act = np.asarray(carry[1].hac.active[:, win.foot[j]])
                eng_at = np.where(~done & act, t, eng_at)
                done |= act
            for q, dl in enumerate(delays):
                upd = t <= np.minimum(eng_at - C, win.latest[j]) + dl
                keep[q] = jax.tree_util.tree_map(lambda a, b, m=upd: pick(m, a, b), carry, keep[q])
                s_j[q] = np.where(upd, t, s_j[q])
        saved.append([jax.block_until_ready(k) for k in keep])
        start.append(s_j)
        engaged.append(done)
    return _Prefix(samples, saved, start, engaged, delays, time.perf_counter() - t0)


def _assemble(mod: _Models, pre: _Prefix, trials: np.ndarray, names, init_gains: GainSet):
    """The GradProblem of the saved states: one window per trial, landing and start
    delay, batched in that order, with its rows of the schedule."""
    import jax
    import jax.numpy as jnp

    from mjx_landing.plant import terrain as terrain_lib

    setup, win = mod.setup, mod.windows
    sched = setup.schedule
    dt = float(setup.gait.dt)
    per, rows, foot, trial_of, st_r, eng_r, land_r, del_r = ([] for _ in range(8))
    for i in range(trials.size):
        for j in range(len(win.landing)):
            for q, dl in enumerate(pre.delays):
                s = int(pre.start[j][q][i])
                per.append(jax.tree_util.tree_map(lambda a, i=i: a[i], pre.saved[j][q]))
                rows.append(jax.tree_util.tree_map(lambda a, s=s: a[s : s + win.length], sched))
                foot.append(int(win.foot[j]))
                trial_of.append(i)
                st_r.append(s)
                eng_r.append(bool(pre.engaged[j][i]))
                land_r.append(int(win.landing[j]))
                del_r.append(dl * dt)
    carry0 = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *per)
    rows = jax.tree_util.tree_map(lambda *a: np.stack(a), *rows)
    rep = np.asarray(trial_of)
    samples_r = terrain_lib.TerrainSample(*(np.asarray(x)[rep] for x in pre.samples))
    mx_grad_b, in_axes_g = terrain_lib.batch_model(mod.mx_grad, mod.tile_ids, samples_r)
    prob = GradProblem(
        names=tuple(names),
        base=init_gains,
        windows=win,
        setup=setup,
        walker_grad=mod.walker_grad,
        mx_grad_b=mx_grad_b,
        in_axes=in_axes_g,
        carry0=carry0,
        rows=rows,
        foot=jnp.asarray(np.asarray(foot, np.int32)),
    )
    td_of = {int(lnd): int(tt) for lnd, tt in zip(win.landing, win.touchdown, strict=True)}
    prob.rollouts = {
        "trial": [int(trials[i]) for i in trial_of],
        "landing": land_r,
        "start_tick": st_r,
        "start_minus_touchdown_s": [
            (s - td_of[lnd]) * dt for s, lnd in zip(st_r, land_r, strict=True)
        ],
        "hac_engaged_in_search": eng_r,
        "start_delay_s": del_r,
    }
    prob.extra = dict(
        samples=pre.samples,
        samples_r=samples_r,
        trials=trials,
        preset=mod.preset,
        mx_exact=mod.mx_exact,
        mx_grad=mod.mx_grad,
        tile_ids=mod.tile_ids,
    )
    return prob


def build_problem(
    *,
    terrain: str,
    seed: int,
    trials: Sequence[int],
    landings: Sequence[int],
    init_gains: GainSet,
    names: Sequence[str],
    style: str = "HS",
    heel_angle_deg: float = 5.0,
    steps: int = 10,
    window: float = 0.3,
    start_delays: Sequence[float] = (0.0,),
    grad_solver_iterations: int = 1,
    gait_overrides: dict | None = None,
    verbose: bool = True,
) -> GradProblem:
    """Simulate every rollout (one per trial) to each window's start without gradients.

    The prefix runs the exact MJX solver at `init_gains` in chunks of `Windows.grid`
    ticks; from swing phase 0.5 of each landing on, a rollout's saved state is the last
    chunk boundary at which HAC had not yet engaged on the landing foot, or, for a
    start delay > 0, that many seconds (rounded to the grid) later (HAC then runs at the
    start gains until the window). One window per trial, landing and start delay,
    batched in that order.
    """
    t_start = time.perf_counter()
    mod = _build_models(
        terrain, init_gains, style, heel_angle_deg, steps, landings, window,
        grad_solver_iterations, gait_overrides,
    )  # fmt: skip
    trials = np.asarray(trials, int)
    pre = _simulate_prefix(mod, seed, trials, start_delays, verbose)
    n_ticks = mod.setup.schedule.com_pos.shape[0]
    if any(int(s.max()) + mod.windows.length > n_ticks for sj in pre.start for s in sj):
        raise InvalidConfig("a window runs past the end of the plan; shorten --window.")
    prob = _assemble(mod, pre, trials, names, init_gains)
    prob.timings.update(prefix_s=pre.seconds, build_s=time.perf_counter() - t_start)
    return prob
