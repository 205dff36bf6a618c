"""One walking experiment end to end: plan, controller, rollout on MJX or MuJoCo C.

`WalkSetup.create` does every check and every numpy-side step (model, gait plan,
schedule) before anything is traced, so bad input fails at once with a sentence.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from mjx_landing.control import controller as ctl
from mjx_landing.control import gait as gait_lib
from mjx_landing.control import wbc
from mjx_landing.errors import InvalidConfig
from mjx_landing.plant import model as model_lib
from mjx_landing.plant.robot import RobotIndex
from mjx_landing.sim import rollout

STYLES = ("FF", "HS")
BACKENDS = ("mjx", "mujoco")


@dataclass(frozen=True)
class WalkSetup:
    """Everything static about a walk on flat ground."""

    m_c: mujoco.MjModel
    idx: RobotIndex
    gait: gait_lib.GaitConfig
    plan: gait_lib.GaitPlan
    schedule: ctl.Schedule
    wcfg: wbc.WBCConfig
    rcfg: rollout.RolloutConfig
    variant: ctl.VariantParams
    extra: dict[str, Any] = field(default_factory=dict)

    @staticmethod
    def create(
        style: str = "FF",
        steps: int = 10,
        heel_angle_deg: float | None = None,
        *,
        hac: bool = False,
        gains="proposed",
        wcfg: wbc.WBCConfig | None = None,
        rcfg: rollout.RolloutConfig | None = None,
        m_c: mujoco.MjModel | None = None,
        **gait_overrides,
    ) -> WalkSetup:
        if style not in STYLES:
            raise InvalidConfig(f"unknown walking style {style!r}: use one of {', '.join(STYLES)}.")
        if not isinstance(steps, int | np.integer) or steps < 0:
            raise InvalidConfig(f"the number of steps must be an integer >= 0, got {steps!r}.")
        m_c = model_lib.load_model() if m_c is None else m_c
        idx = RobotIndex.from_model(m_c)
        d = rollout.initial_data(m_c)
        sole = d.site_xpos[list(idx.sole_site)].copy()
        # The schedule always carries the heel-strike roll phase; a flat-foot variant
        # ignores it (VariantParams), so every variant can share one compiled program.
        kw = dict(
            n_steps=int(steps),
            closing_step=steps > 0,
            style="HS",
            com_height=float(d.subtree_com[idx.root_body, 2]),
            foot_heel_offset=idx.sole_heel_offset,
        )
        if heel_angle_deg is not None:
            kw["heel_strike_angle_deg"] = float(heel_angle_deg)
        kw.update(gait_overrides)
        gcfg = gait_lib.GaitConfig(**kw)
        plan = gait_lib.plan(gcfg, sole[0], sole[1])
        variant = ctl.variant_params(style, gcfg.heel_strike_angle_deg, hac, gains)
        return WalkSetup(
            m_c=m_c,
            idx=idx,
            gait=gcfg,
            plan=plan,
            schedule=ctl.make_schedule(plan),
            wcfg=wcfg or wbc.WBCConfig(),
            rcfg=rcfg or rollout.RolloutConfig(),
            variant=variant,
        )

    def walker(self, m: mjx.Model | None = None) -> rollout.Walker:
        return rollout.Walker(
            m=m if m is not None else mjx.put_model(self.m_c),
            idx=self.idx,
            wcfg=self.wcfg,
            sp=ctl.swing_params(self.gait, self.rcfg.ft_sign, self.rcfg.ft_threshold),
            rcfg=self.rcfg,
            swing_foot_id=self.plan.swing_foot_id,
        )

    def initial_batch(self, qpos: np.ndarray | None = None) -> mjx.Data:
        """MJX data for a batch of initial qpos (B, nq), or one robot at home."""
        if qpos is None:
            return mjx.put_data(self.m_c, rollout.initial_data(self.m_c))
        ds = [mjx.put_data(self.m_c, rollout.initial_data(self.m_c, q)) for q in qpos]
        return jax.tree_util.tree_map(lambda *a: jnp.stack(a), *ds)


class Timing(dict):
    """compile_s, run_s, sim_seconds, wall_seconds."""


def run_mjx(setup: WalkSetup, qpos_batch: np.ndarray | None = None):
    """Simulate on MJX; a batch if qpos_batch (B, nq) is given. Returns (met, log, timing).

    Compilation is timed apart from the run.
    """
    w = setup.walker()
    sim = rollout.make_simulate(w)
    sched = rollout.pad_schedule(w, setup.schedule)
    d0 = setup.initial_batch(qpos_batch)
    if qpos_batch is None:
        fn = jax.jit(sim)
    else:
        fn = jax.jit(jax.vmap(sim, in_axes=(None, 0, None, None)))
    vp = setup.variant
    t0 = time.perf_counter()
    compiled = fn.lower(w.m, d0, sched, vp).compile()
    t1 = time.perf_counter()
    met, log, _ = jax.block_until_ready(compiled(w.m, d0, sched, vp))
    t2 = time.perf_counter()
    timing = Timing(
        compile_s=t1 - t0,
        run_s=t2 - t1,
        sim_seconds=float(setup.plan.time[-1] + setup.gait.dt),
    )
    timing["wall_seconds"] = timing["compile_s"] + timing["run_s"]
    return jax.tree_util.tree_map(np.asarray, met), jax.tree_util.tree_map(np.asarray, log), timing


def run_mujoco(setup: WalkSetup, exact_qp: bool = False, progress=None):
    """Simulate on MuJoCo C with the float64 controller. Returns (met, log, timing)."""
    from mjx_landing.sim import mujoco_c as reference

    t0 = time.perf_counter()
    with jax.enable_x64(True):
        w = setup.walker(m=None)
        met, log = reference.simulate_mujoco(
            setup.m_c, w, setup.schedule, setup.variant, exact_qp=exact_qp, progress=progress
        )
    t1 = time.perf_counter()
    timing = Timing(
        compile_s=0.0,
        run_s=t1 - t0,
        sim_seconds=float(setup.plan.time[-1] + setup.gait.dt),
        wall_seconds=t1 - t0,
    )
    return met, log, timing
