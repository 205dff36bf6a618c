"""Walking pattern (numpy) and swing-foot reference (JAX) of `mjx_landing.control.gait`."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_landing.control import gait
from mjx_landing.errors import InvalidConfig

LEFT0, RIGHT0 = (0.0, 0.09, 0.0), (0.0, -0.09, 0.0)
G = gait.GRAVITY


@pytest.fixture(scope="module")
def ff():
    return gait.plan(gait.GaitConfig(n_steps=10), LEFT0, RIGHT0)


@pytest.fixture(scope="module")
def hs():
    return gait.plan(gait.GaitConfig(n_steps=3, style="HS", first_swing="left"), LEFT0, RIGHT0)


# ------------------------------------------------------------------ configuration


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(style="XX"), "style"),
        (dict(n_steps=-1), "n_steps"),
        (dict(heel_strike_angle_deg=18.5), "heel_strike_angle_deg"),
        (dict(heel_strike_angle_deg=-1.0), "heel_strike_angle_deg"),
        (dict(single_support=1.5), "single_support"),
        (dict(t_final=0.0), "t_final"),
        (dict(dt=-0.001), "dt"),
        (dict(first_swing="up"), "first_swing"),
        (dict(heel_roll_time=0.4), "heel_roll_time"),
        (dict(init_shift_time=1.5), "init_shift_time"),
        (dict(t_init=1.0005), "whole number"),
    ],
)
def test_config_rejects_bad_values(kw, match):
    with pytest.raises(InvalidConfig, match=match) as err:
        gait.GaitConfig(**kw)
    assert isinstance(err.value, ValueError)
    assert str(err.value).endswith(".") and str(err.value).count(". ") == 0


def test_config_accepts_angle_limits():
    assert gait.GaitConfig(style="HS", heel_strike_angle_deg=18.0).heel_strike_angle > 0.31
    assert gait.GaitConfig(style="HS", heel_strike_angle_deg=0.0).heel_strike_angle == 0.0
    assert gait.GaitConfig(heel_strike_angle_deg=5.0).heel_strike_angle == 0.0  # FF


# ------------------------------------------------------------------ plan


def test_timeline_length(ff):
    c = ff.config
    total = c.t_init + ff.n_swings * c.step_time + c.t_final
    assert ff.n_swings == 11
    assert len(ff.time) == round(total / c.dt) == 19500
    np.testing.assert_allclose(np.diff(ff.time), c.dt)
    np.testing.assert_allclose(ff.swing_start_time, c.t_init + c.step_time * np.arange(11))
    np.testing.assert_allclose(ff.swing_end_time - ff.swing_start_time, c.single_support)
    for a in (ff.com_pos, ff.com_vel, ff.com_acc, ff.zmp, ff.stance, ff.roll_phase):
        assert a.shape[0] == len(ff.time)


def test_footsteps_ten_steps_walk_three_metres(ff):
    np.testing.assert_allclose(ff.swing_target[:, 0], 0.3 * np.r_[np.arange(1, 11), 10])
    np.testing.assert_array_equal(ff.swing_foot_id, [1, 0] * 5 + [1])  # right first
    np.testing.assert_allclose(ff.swing_target[:, 1], np.where(ff.swing_foot_id, -0.09, 0.09))
    np.testing.assert_allclose(ff.swing_target[:, 2], 0.0)
    assert ff.footstep_pos.shape == (13, 3)
    np.testing.assert_array_equal(ff.footstep_foot[:2], [0, 1])
    np.testing.assert_allclose(ff.footstep_time[2:], ff.swing_end_time)
    np.testing.assert_allclose(ff.swing_start[1:, 0], 0.3 * np.r_[np.arange(0, 9), 9])  # prev
    np.testing.assert_allclose(ff.foot_ref_pos[-1, :, 0], 3.0)
    np.testing.assert_allclose(ff.com_pos[-1, :2], [3.0, 0.0], atol=1e-3)


def test_plan_variants():
    no_close = gait.plan(gait.GaitConfig(n_steps=4, closing_step=False), LEFT0, RIGHT0)
    assert no_close.n_swings == 4
    np.testing.assert_allclose(no_close.com_pos[-1, :2], [1.05, 0.0], atol=1e-3)  # staggered
    left = gait.plan(gait.GaitConfig(n_steps=2, first_swing="left"), LEFT0, RIGHT0)
    np.testing.assert_array_equal(left.swing_foot_id, [0, 1, 0])
    still = gait.plan(gait.GaitConfig(n_steps=0), LEFT0, RIGHT0)
    assert still.n_swings == 0 and still.stance.all() and len(still.time) == 3000
    np.testing.assert_allclose(still.com_pos[:, :2], 0.0, atol=1e-12)


def test_contact_schedule(ff):
    n_ss = round(ff.config.single_support / ff.config.dt)
    swinging = ff.swing_foot >= 0
    assert (ff.stance.sum(1) == np.where(swinging, 1, 2)).all()  # one foot up in SS only
    k = np.flatnonzero(swinging)
    assert not ff.stance[k, ff.swing_foot[k]].any()
    assert (ff.swing_index[k] >= 0).all() and (ff.swing_index[~swinging] == -1).all()
    assert (ff.swing_phase[~swinging] == 0).all()
    assert ((ff.swing_phase >= 0) & (ff.swing_phase < 1)).all()
    for i in range(ff.n_swings):
        ki = np.flatnonzero(ff.swing_index == i)
        assert len(ki) == n_ss and (np.diff(ki) == 1).all()
        assert (ff.swing_foot[ki] == ff.swing_foot_id[i]).all()
        np.testing.assert_allclose(ff.time[ki[0]], ff.swing_start_time[i])
        np.testing.assert_allclose(ff.swing_phase[ki], np.arange(n_ss) / n_ss)
        # ZMP reference sits on the stance sole in single support
        np.testing.assert_allclose(ff.zmp[ki], ff.foot_ref_pos[ki, 1 - ff.swing_foot_id[i], :2])


def test_zmp_of_planned_com_tracks_reference(ff):
    """Preview control tracks the ZMP reference: measured 3.2 mm (x) / 1.7 mm (y) while
    walking, from the 0.3 s double-support ZMP transfers. In t_init the error is larger
    (7.7 mm, y): the CoM must start at rest on the mid-foot, whereas exact tracking of the
    coming lateral shift would need it already moving (LIPM bounded solution)."""
    c = ff.config
    p = ff.com_pos[:, :2] - c.com_height / G * ff.com_acc[:, :2]
    np.testing.assert_allclose(p, ff.zmp_planned, atol=1e-12)
    err = np.abs(p - ff.zmp)
    walking = ff.time >= c.t_init
    assert err[walking].max() < 5e-3
    assert err[~walking].max() < 10e-3


def test_com_starts_and_ends_still(ff):
    np.testing.assert_allclose(ff.com_pos[0], [0.0, 0.0, 0.75], atol=1e-12)
    np.testing.assert_allclose(ff.com_vel[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(ff.com_acc[0], 0.0, atol=1e-12)
    assert np.linalg.norm(ff.com_vel[-1]) < 1e-3
    np.testing.assert_allclose(ff.com_pos[-1], [3.0, 0.0, 0.75], atol=1e-3)
    np.testing.assert_allclose(ff.zmp[-1], [3.0, 0.0], atol=1e-12)
    assert (ff.com_pos[:, 2] == 0.75).all() and (ff.com_vel[:, 2] == 0).all()
    # velocity / acceleration are the preview states, consistent with the positions
    dt = ff.config.dt
    fd = (ff.com_pos[2:] - ff.com_pos[:-2]) / (2 * dt)
    np.testing.assert_allclose(fd, ff.com_vel[1:-1], atol=1e-5)
    fd = (ff.com_vel[2:] - ff.com_vel[:-2]) / (2 * dt)
    np.testing.assert_allclose(fd, ff.com_acc[1:-1], atol=1e-3)


def test_roll_phase_and_nominal_feet(ff, hs):
    assert (ff.roll_phase == 1).all() and (ff.foot_ref_pitch == 0).all()
    c, th = hs.config, math.radians(5.0)
    n_roll = round(c.heel_roll_time / c.dt)
    for i in range(hs.n_swings):
        f, k = hs.swing_foot_id[i], round(hs.swing_end_time[i] / c.dt)  # touchdown tick
        assert hs.roll_phase[k, f] == 0 and hs.roll_phase[k + n_roll, f] == 1
        assert (np.diff(hs.roll_phase[k : k + n_roll + 1, f]) > 0).all()
        np.testing.assert_allclose(hs.foot_ref_pitch[k, f], -th, rtol=1e-5)
        np.testing.assert_allclose(hs.foot_ref_pitch[k + n_roll, f], 0.0, atol=1e-7)
        np.testing.assert_allclose(hs.foot_ref_pos[k + n_roll, f], hs.swing_target[i], atol=1e-6)
    assert hs.roll_phase.min() == 0 and hs.roll_phase[hs.swing_foot >= 0].min() == 1
    for p in (ff, hs):  # no jumps between stance, swing and roll (peaks ~1 m/s, 1.6 rad/s)
        assert np.abs(np.diff(p.foot_ref_pos, axis=0)).max() < 1.5e-3
        assert np.abs(np.diff(p.foot_ref_pitch, axis=0)).max() < 2.5e-3


# ------------------------------------------------------------------ swing (JAX)

D, H, TH, HEEL = 1.2, 0.05, math.radians(5.0), 0.08
KW = dict(swing_height=H, heel_strike_angle=TH, foot_heel_offset=HEEL)


@jax.jit
def _swing_jit(p0, p1, s, hs, start_pitch, landing_speed):
    return gait.swing_reference(
        p0, p1, s, D, style_is_hs=hs, start_pitch=start_pitch, landing_speed=landing_speed, **KW
    )


def _swing(p0, p1, s, hs, start_pitch=0.0, landing_speed=0.0):
    """Jitted once per input shape: eager op-by-op dispatch would dominate the runtime."""
    return _swing_jit(p0, p1, s, hs, start_pitch, landing_speed)


def _heel(pos, pitch):
    """Heel contact point (D behind the sole centre along the pitched foot x)."""
    pos, pitch = np.asarray(pos, np.float64), float(pitch)
    return pos - HEEL * np.array([math.cos(pitch), 0.0, -math.sin(pitch)])


P0, P1 = np.array([0.0, -0.09, 0.02]), np.array([0.6, -0.09, 0.0])  # starts on a tile


@pytest.mark.parametrize("hs", [False, True])
def test_swing_endpoints(hs):
    a, b = _swing(P0, P1, 0.0, hs), _swing(P0, P1, 1.0, hs)
    np.testing.assert_allclose(a.pos, P0, atol=1e-6)
    assert a.pitch == 0
    for r in (a, b):
        np.testing.assert_allclose(r.vel, 0.0, atol=1e-6)
        np.testing.assert_allclose(r.acc, 0.0, atol=1e-5)
        assert abs(r.pitch_vel) < 1e-6 and abs(r.pitch_acc) < 1e-5
    if not hs:
        np.testing.assert_allclose(b.pos, P1, atol=1e-6)
        assert b.pitch == 0
    else:
        np.testing.assert_allclose(b.pitch, -TH, rtol=1e-6)
        np.testing.assert_allclose(_heel(b.pos, b.pitch), P1 - [HEEL, 0, 0], atol=1e-6)
        np.testing.assert_allclose(b.pos[2], P1[2] + HEEL * math.sin(TH), atol=1e-6)


@pytest.mark.parametrize("hs", [False, True])
def test_swing_derivatives_match_finite_differences(hs):
    with jax.enable_x64(True):
        s = np.linspace(0.02, 0.98, 25)
        f = jax.jit(jax.vmap(lambda s: _swing(P0, P1, s, hs, landing_speed=0.1)))
        r, h = f(s), 1e-5
        rp, rm = f(s + h), f(s - h)
        assert r.pos.dtype == jnp.float64
        for x, v, a in (("pos", "vel", "acc"), ("pitch", "pitch_vel", "pitch_acc")):
            xp, xm, x0 = getattr(rp, x), getattr(rm, x), getattr(r, x)
            np.testing.assert_allclose((xp - xm) / (2 * h * D), getattr(r, v), atol=1e-7)
            fd2 = (xp - 2 * x0 + xm) / (h * D) ** 2
            np.testing.assert_allclose(fd2, getattr(r, a), atol=2e-3)
            vp, vm = getattr(rp, v), getattr(rm, v)
            np.testing.assert_allclose((vp - vm) / (2 * h * D), getattr(r, a), atol=1e-6)


def test_swing_apex_and_landing_speed():
    s = jnp.linspace(0.0, 1.0, 1001)
    flat = jax.vmap(lambda s: _swing(P1 - [0.6, 0, 0], P1, s, False))(s)  # jit inside
    np.testing.assert_allclose(flat.pos[:, 2].max(), H, rtol=1e-5)
    np.testing.assert_allclose(flat.pos[500], [0.3, -0.09, H], atol=1e-6)
    tile = jax.vmap(lambda s: _swing(P0, P1, s, False))(s)  # clearance over the higher end
    assert P0[2] + 0.9 * H < tile.pos[:, 2].max() < P0[2] + 1.1 * H
    land = _swing(P0, P1, 1.0, False, landing_speed=0.2)
    np.testing.assert_allclose(land.vel, [0.0, 0.0, -0.2], atol=1e-6)
    np.testing.assert_allclose(land.pos, P1, atol=1e-6)


def test_heel_strike_heel_lands_first():
    for s in np.linspace(0.85, 1.0, 7):
        r = _swing(P0, P1, s, True)
        heel = _heel(r.pos, r.pitch)
        toe = np.asarray(r.pos) + 0.14 * np.array([math.cos(r.pitch), 0, -math.sin(r.pitch)])
        assert r.pitch < 0 and heel[2] < r.pos[2] < toe[2]  # toe up, heel lowest
    np.testing.assert_allclose(_swing(P0, P1, 0.8, True).pitch, -TH, rtol=1e-6)  # reached
    sp = _swing(P0, P1, 0.0, True, start_pitch=0.03)
    np.testing.assert_allclose([sp.pitch, *sp.pos], [0.03, *P0], atol=1e-6)


def test_heel_roll_pivots_on_heel_and_ends_flat():
    s = jnp.linspace(0.0, 1.0, 51)
    r = jax.jit(jax.vmap(lambda s: gait.heel_roll_reference(P1, s, 0.1, TH, HEEL)))(s)
    pos, pitch = np.asarray(r.pos), np.asarray(r.pitch)  # loop on numpy, not jax, arrays
    heels = np.array([_heel(p, a) for p, a in zip(pos, pitch, strict=True)])
    np.testing.assert_allclose(heels, np.broadcast_to(P1 - [HEEL, 0, 0], heels.shape), atol=1e-6)
    np.testing.assert_allclose(r.pos[-1], P1, atol=1e-6)
    assert r.pitch[-1] == 0 and (np.diff(r.pitch) >= 0).all()
    end = _swing(P0, P1, 1.0, True)  # continuous with the swing at touchdown
    np.testing.assert_allclose(r.pos[0], end.pos, atol=1e-6)
    np.testing.assert_allclose(r.pitch[0], end.pitch, atol=1e-7)
    for v in (r.vel[0], r.vel[-1], r.pitch_vel[0], r.pitch_vel[-1]):
        np.testing.assert_allclose(v, 0.0, atol=1e-6)
    assert np.abs(r.pitch_vel).max() > 1.0  # 5 deg in 0.1 s, peak 1.875 x mean


def test_swing_jit_vmap_grad_over_batch():
    starts = jnp.asarray(P0) + jnp.linspace(-0.02, 0.02, 8)[:, None] * jnp.array([1, 0, 1.0])
    hs = jnp.arange(8) % 2 == 0  # style traced too

    @jax.jit
    def batch(starts, hs, s):
        return jax.vmap(lambda p, h: _swing(p, P1, s, h))(starts, hs)

    r = batch(starts, hs, 0.7)
    assert r.pos.shape == (8, 3) and r.pitch.shape == (8,) and r.pos.dtype == jnp.float32
    assert (r.pitch[::2] < 0).all() and (r.pitch[1::2] == 0).all()
    starts_np, hs_np = np.asarray(starts), np.asarray(hs)
    for i in range(8):
        one = _swing(starts_np[i], P1, 0.7, hs_np[i])
        np.testing.assert_allclose(r.pos[i], one.pos, atol=1e-6)
    # mid-swing height follows the higher end: here the (raised) target
    mid_z = jax.jit(
        jax.grad(lambda z: _swing(P0, P1 + jnp.array([0, 0, 1.0]) * z, 0.5, True).pos[2])
    )
    g = mid_z(0.03)
    np.testing.assert_allclose(g, 1.0, rtol=1e-5)
