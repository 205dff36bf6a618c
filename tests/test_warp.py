"""Warp physics in the closed loop (`sim.physics`): the sole-contact sensors a Warp model
reads, checked against MuJoCo C's contact list, and the Warp loop against the JAX loop
(Warp runs its kernels on the CPU; skipped without warp-lang)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_landing.campaign import settings
from mjx_landing.errors import InvalidConfig
from mjx_landing.plant import robot as robot_lib
from mjx_landing.plant import terrain as terrain_lib
from mjx_landing.plant.params import HumanoidParams
from mjx_landing.sim import physics, rollout, runner

WARP = HumanoidParams(impl="warp")
SHORT = {"t_init": 0.6, "t_final": 0.8}


def _exp2_model(params, name="exp2"):
    preset = runner.load_terrain(name, {})
    return preset, *runner._terrain_model(preset, 8, SHORT, params)


def test_warp_model_adds_sensors_after_the_force_torque_ones():
    _, m_j, _, _ = _exp2_model(None)
    _, m_w, _, _ = _exp2_model(WARP)
    i_j, i_w = robot_lib.RobotIndex.from_model(m_j), robot_lib.RobotIndex.from_model(m_w)
    assert i_j.corner_sensor_adr.shape == (0, 4)
    assert i_w.corner_sensor_adr.shape == (2, 4)
    assert (i_j.ft_force_adr, i_j.ft_torque_adr) == (i_w.ft_force_adr, i_w.ft_torque_adr)
    # the same dynamics: only sensors were added
    assert (m_j.nq, m_j.nv, m_j.ngeom, m_j.npair) == (m_w.nq, m_w.nv, m_w.ngeom, m_w.npair)
    assert m_w.nsensordata - m_j.nsensordata == 8 * 4 * 8


@pytest.mark.parametrize("on_tiles", [False, True])
def test_corner_sensors_read_like_the_contact_list(on_tiles):
    """`corner_contact_sensors` on MuJoCo C's sensor data gives what
    `corner_contact_mujoco` gives on its contact list: standing on the floor, and with
    the robot moved onto the raised, tilted tiles of a drawn terrain (several spheres
    on several tiles at once)."""
    preset, m, layout, ids = _exp2_model(WARP, "exp2_grid" if on_tiles else "exp2")
    idx = robot_lib.RobotIndex.from_model(m)
    d = rollout.initial_data(m)
    if on_tiles:
        s = terrain_lib.sample_terrain(preset, layout, 3, 0)
        pos, quat = terrain_lib.tile_poses(m.geom_pos[ids, :2], m.geom_size[ids, 2], s)
        m.geom_pos[ids], m.geom_quat[ids] = pos, quat
        d.qpos[0] = float(np.median(layout.center[:, 0]))
        d.qpos[2] += 0.05
        tiles = set(ids.tolist())
        for _ in range(100):  # lower the robot onto the tiles until it stands on two
            mujoco.mj_forward(m, d)
            if len((set(d.contact.geom1[: d.ncon]) | set(d.contact.geom2[: d.ncon])) & tiles) > 1:
                break
            d.qpos[2] -= 0.001
    mujoco.mj_forward(m, d)
    rs = robot_lib.measure_mujoco(m, d, idx)
    sd, corners = jnp.asarray(d.sensordata), jnp.asarray(rs.corner_pos)
    got = robot_lib.corner_contact_sensors(idx, sd, corners)
    want = (rs.corner_contact, rs.corner_contact_pos, rs.ground_normal)
    assert rs.corner_contact.any()
    if on_tiles:
        touched = set(d.contact.geom1[: d.ncon]) | set(d.contact.geom2[: d.ncon])
        assert len(touched & set(ids.tolist())) > 1
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(np.asarray(g, float), np.asarray(w, float), atol=1e-6)


def test_impl_is_checked_before_anything_runs(monkeypatch):
    with pytest.raises(ValueError, match="impl"):
        HumanoidParams(impl="cpp")
    with pytest.raises(InvalidConfig, match="physics.impl"):
        settings.parse_physics({"impl": "gpu"}, "sweep.toml")
    assert settings.parse_physics({"impl": "jax"}, "s") == ()
    assert settings.parse_physics({"impl": "warp"}, "s") == (("impl", "warp"),)
    monkeypatch.setattr(physics, "warp_available", lambda: False)
    with pytest.raises(InvalidConfig, match="warp-lang"):
        runner.ChunkRunner(2, params=WARP, verbose=False)


@pytest.mark.skipif(not physics.warp_available(), reason="warp-lang is not installed")
def test_warp_loop_matches_the_jax_loop():
    """The closed loop on Warp physics against the JAX one: two exp2 rollouts, 150
    control ticks (300 physics steps) of standing and shifting weight, through the same
    runner program (its data, batching and vmap). float32 both: the states agree to
    round-off, and so do the metrics the verdicts are made of."""
    T = 150
    out = {}
    for params in (None, WARP):
        r = runner.ChunkRunner(2, params=params, gait_overrides=SHORT, verbose=False,
                               progress=False)  # fmt: skip
        c = r.program("exp2", None, 8, compile=False)
        samples = terrain_lib.sample_batch(c.preset, c.layout, 2, np.arange(2))
        mx_b, _ = terrain_lib.batch_model(c.mx, c.tile_ids, samples)
        vp = jax.tree_util.tree_map(
            lambda a: jnp.broadcast_to(jnp.asarray(a, jnp.float32), (2,) + np.shape(a)),
            c.setup.variant,
        )
        sched = jax.tree_util.tree_map(lambda a: a[:T], c.sched)
        met, _, d = jax.block_until_ready(c.fn(mx_b, c.d0, sched, vp))
        out["warp" if params else "jax"] = (met, np.asarray(d.qpos), np.asarray(d.qvel))
    (mj, qj, vj), (mw, qw, vw) = out["jax"], out["warp"]
    assert physics.is_warp(r.program("exp2", None, 8, compile=False).mx)
    np.testing.assert_array_equal(mw.failure, 0)
    np.testing.assert_array_equal(mw.ticks, mj.ticks)
    assert np.abs(qw - qj).max() < 1e-4
    assert np.abs(vw - vj).max() < 1e-2
    for f in ("com_err_sq", "zmp_err_sq", "zmp_ticks", "max_tilt"):
        np.testing.assert_allclose(getattr(mw, f), getattr(mj, f), rtol=2e-2, atol=1e-6)
