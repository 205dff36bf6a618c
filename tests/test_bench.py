"""`mjx_landing.sim.bench`: its rows' record of the controller, and its Warp comparison (MJX's
Warp implementation against its JAX one).

Runs only where warp-lang is installed (not in CI); without it, `bench --warp` must
refuse with a sentence before compiling anything (tests/test_cli.py style).
"""

from __future__ import annotations

import numpy as np
import pytest

from mjx_landing import cli
from mjx_landing.sim import bench

WARP_QPOS_TOL = 1e-4
"""Largest |qpos_warp - qpos_jax| after 100 steps (50 ms) of the walking scene falling
from `home`, both float32 and the same solver settings. Measured on the CPU: 1.5e-7
after 200 steps of this scene (a kernel of a different summation order, not a different
model)."""


def test_rows_record_the_controller_and_physics_settings_that_differ_from_the_defaults():
    from mjx_landing.control import wbc

    assert bench.controller_changes(None) == {}
    assert bench.controller_changes(wbc.WBCConfig()) == {}
    exact = wbc.WBCConfig(qp_iterations=5, qp_split=False)  # engine version 1's defaults
    assert bench.controller_changes(exact) == {"qp_iterations": 5, "qp_split": False}
    from mjx_landing.plant.model import HumanoidParams

    assert bench.physics_changes(None) == {}
    assert bench.physics_changes(HumanoidParams()) == {}
    caps = HumanoidParams(solver_iterations=8, ls_iterations=8)
    assert bench.physics_changes(caps) == {"solver_iterations": 8, "ls_iterations": 8}


@pytest.mark.skipif(bench.warp_available(), reason="warp-lang is installed here")
def test_bench_warp_without_warp_says_how_to_get_it(capsys):
    assert cli.main(["bench", "--warp", "--batch", "2"]) != 0
    err = capsys.readouterr().err.strip()
    assert "pip install warp-lang" in err and err.count("\n") == 0


def test_like_with_like_is_judged_against_mujoco_c():
    """Warp counts as the same physics when it is about as close to MuJoCo C as JAX is:
    both far from C (float32 round-off amplified by the fall) passes; Warp far where JAX
    is close (dropped contacts: 1.49 m) fails; both at round-off passes."""
    assert bench.same_physics(jax_vs_c=6.5e-4, warp_vs_c=8.5e-4)
    assert not bench.same_physics(jax_vs_c=6.5e-4, warp_vs_c=1.49)
    assert not bench.same_physics(jax_vs_c=1e-5, warp_vs_c=1e-3)
    assert bench.same_physics(jax_vs_c=0.0, warp_vs_c=1e-6)
    # The sample: evenly spread plus the rollouts where the two differ most.
    diff = np.zeros(100)
    diff[[3, 57]] = [1.0, 2.0]
    idx = bench.reference_rollouts(diff, k=4)
    assert {0, 33, 66, 99, 3, 57} <= set(idx.tolist()) and (np.diff(idx) > 0).all()
    assert len(bench.reference_rollouts(np.zeros(3), k=4)) == 3


def test_c_reference_starts_where_the_mjx_rollouts_start():
    """`c_final_qpos` with 0 steps is `home` raised by dz: the MJX starts."""
    progs = bench.programs(2, ticks=1, physics_steps=1)
    q = bench.c_final_qpos(progs.m_c, np.array([0.0, 1e-3]), 0)
    assert q.shape == (2, progs.m_c.nq)
    np.testing.assert_allclose(q[1] - q[0], np.eye(progs.m_c.nq)[2] * 1e-3, atol=1e-12)
    np.testing.assert_allclose(q[0], progs.m_c.key_qpos[0], atol=0)


def test_c_reference_counts_only_the_time_its_workers_overlap():
    """Two workers of 1,000 steps, one after the other, ran 1,000 steps/s in all, not
    2,000 (the sum of their own rates); run together, 2,000."""
    assert bench.overlapped_steps_per_s([(0.0, 1.0), (1.0, 2.0)], 1000) == pytest.approx(1000)
    assert bench.overlapped_steps_per_s([(5.0, 6.0), (5.0, 6.0)], 1000) == pytest.approx(2000)
    ref = bench.mujoco_c_steps_per_s(bench.programs(2, ticks=1, physics_steps=1).m_c, 200, 2)
    assert ref["cores"] == 2 and 0 < ref["steps_per_s"] <= 2 * ref["per_core"] * (1 + 1e-9)


@pytest.mark.skipif(not bench.warp_available(), reason="needs warp-lang")
def test_warp_physics_matches_jax_physics():
    """8 rollouts: more contacts in all than Warp allocates by default (48), which it
    would drop (the robot then falls through the ground)."""
    B = 8
    progs = bench.programs(B, ticks=2, physics_steps=4)
    row = bench.warp_vs_jax(progs.m_c, B, 100)
    assert row["warp_physics_steps_per_s"] > 0
    assert row["warp_vs_jax_max_abs_qpos_diff"] < WARP_QPOS_TOL
    assert row["warp_as_close_to_c_as_jax"] and row["c_reference_rollouts"] == B
    assert row["jax_vs_c_max_abs_qpos_diff"] < WARP_QPOS_TOL
    j = bench.same_scene_physics(progs.m_c, B, 100, "jax")["qpos"]
    assert np.isfinite(j).all() and j[0, 2] != j[1, 2]  # the rollouts differ


def test_rows_stand_against_the_cpu_peer():
    from mjx_landing.sim import cpu_peer

    peer = {"cores": 2, "ticks": 200, "jax_ticks_per_s": 150.0, "jax_ticks_per_s_per_core": 75.0,
            "proxqp_ticks_per_s": 100.0, "proxqp_ticks_per_s_per_core": 50.0,
            "bound_ticks_per_s": 1000.0, "bound_ticks_per_s_per_core": 500.0,
            "c_step_s": 2e-5, "proxqp_solve_s": 7e-4}  # fmt: skip
    row = {"control_ticks_per_s": 3000.0}
    assert bench.peer_ratios(row, peer) == {
        "speedup_vs_cpu_peer_jax": 20.0,
        "speedup_vs_cpu_peer_proxqp": 30.0,
        "speedup_vs_cpu_peer_bound": 3.0,
    }
    text = cpu_peer.markdown(peer)
    assert "| JAX controller (CPU, float32) | 75 | 150 |" in text
    assert "proxqp solve 700 us" in text


@pytest.mark.parametrize(
    "argv, says",
    [(["--impl", "cpp"], "physics impl must be one of"), (["--cpu-peer", "0"], "--cpu-peer")],
)
def test_bench_refuses_bad_impl_and_peer_before_running(argv, says, capsys):
    assert cli.main(["bench", "--batch", "2", *argv]) != 0
    assert says in capsys.readouterr().err
