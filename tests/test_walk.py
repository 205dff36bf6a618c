"""Walking: physics split, controller inputs (MJX vs MuJoCo C), standing, a batched walk.

MJX compiles slowly on 2 CPU cores, so every compiled rollout is built once per pytest run
and reused; horizons are short. Long walks belong to the CLI and benchmarks.
"""

from __future__ import annotations

import jax
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjx_landing.control import wbc
from mjx_landing.errors import InvalidConfig
from mjx_landing.plant.robot import RobotIndex, measure_mjx, measure_mujoco
from mjx_landing.sim import rollout
from mjx_landing.sim.walk import WalkSetup, run_mujoco

# float32 MJX against float64 MuJoCo C after identical inputs: relative rounding of
# 1.2e-7 amplified by the kinematic chain and by mass-matrix entries spanning
# 0.02..67 kg; 1e-4 relative (with an absolute floor per quantity) is ~1000 ulp.
F32_RTOL = 1e-4
# Batch vs single in float32: the same program on the same inputs, vmapped or not.
# XLA's batched and unbatched kernels (Cholesky, matmuls) round differently: the QP
# alone differs by ~1e-5 relative (test_qp_reference), and the closed loop carries that
# over 4000 ticks; measured max 1.0e-4 rad on one joint. 1e-3 m/rad is still far below
# anything that changes a verdict (foot placement is judged at 1 cm).
BATCH_ATOL_QPOS = 1e-3  # m or rad


@pytest.fixture(scope="session")
def m_c():
    from mjx_landing.plant import model as model_lib

    return model_lib.load_model()


@pytest.fixture(scope="session")
def idx(m_c):
    return RobotIndex.from_model(m_c)


def _perturbed(m_c, seed=0):
    rng = np.random.default_rng(seed)
    d = rollout.initial_data(m_c)
    d.qpos[7:] += rng.normal(0, 0.05, m_c.nq - 7)
    d.qvel[:] = rng.normal(0, 0.3, m_c.nv)
    mujoco.mj_forward(m_c, d)
    return d


def test_split_step_equals_mjx_step_and_measure_matches_mujoco(m_c, idx):
    """post_control(pre_control(d)) is mjx.step; measure_mjx equals measure_mujoco."""
    m = mjx.put_model(m_c)
    d_c = _perturbed(m_c)
    d_c.ctrl[:] = np.random.default_rng(1).normal(0, 20, m_c.nu)
    mujoco.mj_forward(m_c, d_c)  # accelerations (cacc, sensors) of this ctrl on both paths
    dx = mjx.put_data(m_c, d_c)

    @jax.jit
    def both(dx):
        d1 = rollout.pre_control(m, dx)
        return rollout.post_control(m, d1), mjx.step(m, dx), measure_mjx(m, d1, idx)

    split, ref, rs = both(dx)
    np.testing.assert_array_equal(np.asarray(split.qpos), np.asarray(ref.qpos))
    np.testing.assert_array_equal(np.asarray(split.qvel), np.asarray(ref.qvel))

    mujoco.mj_forward(m_c, d_c)
    rc = measure_mujoco(m_c, d_c, idx)
    for name in rs._fields:
        if name in ("time", "ft_force", "ft_torque"):
            continue
        a, b = np.asarray(getattr(rs, name), np.float64), np.asarray(getattr(rc, name))
        scale = max(1.0, float(np.abs(b).max()))
        np.testing.assert_allclose(a, b, rtol=0, atol=F32_RTOL * scale, err_msg=name)


def test_schedule_consistent():
    s = WalkSetup.create("HS", 3)
    sch, plan = s.schedule, s.plan
    assert sch.liftoff.sum() == plan.n_swings == 4
    assert sorted(set(sch.land_slot[sch.land_slot >= 0])) == list(range(plan.n_swings))
    assert sorted(set(sch.slip_end_slot[sch.slip_end_slot >= 0])) == list(range(plan.n_swings))
    # A swinging foot is never planned in stance; in double support nobody swings.
    sw = sch.swing_foot
    assert np.all(~plan.stance[sw == 0, 0]) and np.all(~plan.stance[sw == 1, 1])
    assert np.all(sw[plan.stance.all(axis=1)] == -1)
    # The schedule carries the heel roll after each touchdown; a flat-foot variant
    # ignores it (one compiled program serves both styles).
    assert (sch.roll_phase < 1).any()
    assert float(WalkSetup.create("FF", 3).variant.heel_strike) == 0.0
    assert float(s.variant.heel_strike) == 1.0


def test_bad_walk_arguments():
    with pytest.raises(InvalidConfig, match="unknown walking style"):
        WalkSetup.create("XX", 2)
    with pytest.raises(InvalidConfig, match="steps"):
        WalkSetup.create("FF", -1)
    with pytest.raises(InvalidConfig):
        WalkSetup.create("HS", 2, heel_angle_deg=25.0)
    with pytest.raises(InvalidConfig):
        wbc.WBCConfig(foot_kp=-1.0)


def test_standing_reference_path_holds_home():
    """The controller on MuJoCo C (float64, exact physics) holds `home` for 2 s."""
    s = WalkSetup.create("FF", 0, t_init=1.0, t_final=1.0)
    met, log, _ = run_mujoco(s)
    summary = rollout.summarize(met, s.plan, s.rcfg)
    assert summary["success"], summary
    q0 = s.idx.q_home
    drift = np.abs(log.qpos[:, :3] - q0[:3]).max(axis=0)
    assert drift.max() < 0.01, drift  # pelvis stays within 1 cm of home
    assert summary["com_tracking_rms_m"] < 0.005
    assert summary["zmp_outside_support_ticks"] == 0


from conftest import BROKEN  # noqa: E402  (the short_walk fixture of conftest)

HEALTHY = [i for i in range(5) if i != BROKEN]


def test_short_batched_walk_walks(short_walk):
    s, _, _, _, _, met, log = short_walk
    for i in HEALTHY:
        mi = jax.tree_util.tree_map(lambda a, i=i: np.asarray(a[i]), met)
        summary = rollout.summarize(mi, s.plan, s.rcfg)
        assert summary["success"], (i, summary)
        assert summary["foot_placement_error_max_m"] < 0.01
        assert summary["com_tracking_rms_m"] < 0.01
    # It moved forward by one step (0.30 m): the closing step brings both feet there.
    travel = np.asarray(log.qpos[HEALTHY, -1, 0] - log.qpos[HEALTHY, 0, 0])
    np.testing.assert_allclose(travel, 0.30, atol=0.03)


def test_batch_equals_loop_of_single_rollouts(short_walk):
    """Each healthy rollout of the batch equals the same rollout run alone, though the
    batch also holds one that diverged."""
    s, w, sched, d0, single, _, log_b = short_walk
    for i in HEALTHY:
        d_i = jax.tree_util.tree_map(lambda a, i=i: a[i], d0)
        _, log_i, _ = single(w.m, d_i, sched, s.variant)
        np.testing.assert_allclose(
            np.asarray(log_b.qpos[i]), np.asarray(log_i.qpos), atol=BATCH_ATOL_QPOS
        )


def test_diverged_rollout_does_not_poison_the_batch(short_walk):
    """The robot starting in a broken state fails alone; the others still walk (and equal
    their single runs: test above), and nothing in the batch's log is NaN."""
    *_, met, log = short_walk
    fails = np.asarray(met.failure)
    assert fails[BROKEN] != 0 and np.all(fails[HEALTHY] == 0)
    assert np.all(np.isfinite(np.asarray(log.qpos)))


def _scan_outputs(jaxpr):
    """(length, bytes of the stacked outputs) of every scan in a jaxpr, nested ones too."""
    found = []
    for eqn in jaxpr.eqns:
        if eqn.primitive.name == "scan":
            n = eqn.params["num_carry"]
            ys = eqn.outvars[n:]
            nbytes = sum(v.aval.size * v.aval.dtype.itemsize for v in ys)
            found.append((eqn.params["length"], nbytes))
        for p in eqn.params.values():
            for sub in p if isinstance(p, tuple | list) else [p]:
                if isinstance(sub, jax.extend.core.ClosedJaxpr):
                    found += _scan_outputs(sub.jaxpr)
                elif isinstance(sub, jax.extend.core.Jaxpr):
                    found += _scan_outputs(sub)
    return found


def test_rollout_memory_does_not_grow_with_the_horizon():
    """Without logs (log_every = 0, as sweeps run) no scan stacks a sample per tick: a
    19.5 s walk stacked 490 bytes per tick and rollout (about 9.5 MB), and Table II's
    8,000 rollouts ran out of an H100's 80 GB. Traced only, not compiled."""
    rcfg = rollout.RolloutConfig(log_every=0)
    s = WalkSetup.create("FF", 1, t_init=0.6, t_final=0.8, rcfg=rcfg)
    w = s.walker()
    sched = rollout.pad_schedule(w, s.schedule)
    T = sched.com_pos.shape[0]
    d0 = jax.tree_util.tree_map(lambda a: a[0], s.initial_batch(s.idx.q_home[None]))
    closed = jax.make_jaxpr(rollout.make_simulate(w))(w.m, d0, sched, s.variant)
    scans = _scan_outputs(closed.jaxpr)
    assert any(length == T for length, _ in scans)  # the tick scan is there
    sample = max(b for length, b in scans if length == 1)  # the one log sample
    assert sample > 0
    for length, b in scans:
        assert b <= sample, f"a scan of length {length} stacks {b} bytes (one sample is {sample})"
