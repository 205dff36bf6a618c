"""Impact metrics per landing (`rollout.LandingTracker`): first contact, impact peak,
impulse, velocity jump and ZMP excursion, on a hand-made trace and on a short MJX walk."""

from __future__ import annotations

from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_landing.sim import rollout

DT = 0.001
STAND = 300.0  # N on a stance foot


def _trace():
    """Three swings of feet (1, 0, 1), 200 ticks each, lift-off at ticks 100, 1000, 1500.

    Swing 0 makes contact 10 ms early (tick 290, planned touchdown 300) after a lift-off
    transient the tracker must not take, and the weight transfer reaches 600 N after its
    window; swing 1 lands 10 ms late (tick 1210); the robot fails (ok false) at tick 1600,
    before swing 2's contact.
    """
    T = 2000
    liftoff = np.zeros((T, 2), bool)
    swing_foot = np.full(T, -1)
    phase = np.zeros(T)
    fz = np.full((T, 2), STAND)
    vz = np.zeros((T, 2))
    zmp = np.zeros(T)
    ok = np.ones(T, bool)
    for start, k in ((100, 1), (1000, 0), (1500, 1)):
        liftoff[start, k] = True
        swing_foot[start : start + 200] = k
        phase[start : start + 200] = np.arange(200) / 200
    # swing 0, foot 1: off the ground from tick 100, a 50 N lift-off transient at 105
    fz[100:290, 1] = 0.0
    fz[105, 1] = 50.0
    vz[200:290, 1] = -0.3
    spike = np.array([40.0, 120.0, 250.0, 180.0, 150.0])
    fz[290:295, 1] = spike
    fz[295:330, 1] = 140.0
    fz[330, 1] = 600.0  # weight transfer, after the window [290, 320)
    vz[290:400, 1] = -0.3 * np.exp(-np.arange(110) / 3.0)
    zmp[295] = 0.01
    zmp[789] = 0.02  # the last tick of [290, 790)
    zmp[790] = 0.05  # outside it
    # swing 1, foot 0: still in the air 10 ticks after its planned touchdown (1200)
    fz[1000:1210, 0] = 0.0
    vz[1150:1210, 0] = -0.2
    fz[1210:1215, 0] = [35.0, 90.0, 210.0, 160.0, 130.0]
    fz[1215:1300, 0] = 120.0
    vz[1210:1300, 0] = -0.2 * np.exp(-np.arange(90) / 2.0)
    # swing 2, foot 1: fails before it lands
    fz[1500:1750, 1] = 0.0
    fz[1750:, 1] = 400.0
    ok[1600:] = False
    return dict(
        tick=np.arange(T, dtype=np.float32),
        ok=ok,
        liftoff=liftoff,
        swing_foot=swing_foot.astype(np.int32),
        swing_phase=phase.astype(np.float32),
        force_z=fz.astype(np.float32),
        sole_vz=vz.astype(np.float32),
        zmp_out=zmp.astype(np.float32),
    )


@pytest.fixture(scope="module")
def traced():
    tr = _trace()
    tracker = rollout.LandingTracker(np.array([1, 0, 1]), rollout.RolloutConfig(), DT)

    @jax.jit
    def run(xs):
        def step(lm, x):
            return tracker.update(lm, **x), None

        return jax.lax.scan(step, rollout.init_landings(3, jnp.float32), xs)[0]

    return tr, jax.tree_util.tree_map(np.asarray, run(tr))


def test_first_contact_skips_the_lift_off_and_stops_at_failure(traced):
    _, lm = traced
    np.testing.assert_array_equal(lm.contact_tick, [290.0, 1210.0, -1.0])
    assert int(lm.slot) == 2


def test_impact_window_peak_impulse_and_velocity_jump(traced):
    tr, lm = traced
    fz, vz = tr["force_z"], tr["sole_vz"]
    # early contact: [290, max(290 + 30, 300)) -- the 600 N weight transfer is outside
    np.testing.assert_allclose(lm.peak[0], 250.0)
    np.testing.assert_allclose(lm.impulse[0], fz[290:320, 1].sum() * DT, rtol=1e-5)
    np.testing.assert_allclose(lm.vz_before[0], -0.3)
    np.testing.assert_allclose(lm.vz_end[0], vz[319, 1], rtol=1e-5)
    # late contact: [1210, 1240)
    np.testing.assert_allclose(lm.peak[1], 210.0)
    np.testing.assert_allclose(lm.impulse[1], fz[1210:1240, 0].sum() * DT, rtol=1e-5)
    np.testing.assert_allclose(lm.vz_before[1], -0.2)
    np.testing.assert_allclose(lm.vz_end[1], vz[1239, 0], rtol=1e-5, atol=1e-9)
    np.testing.assert_array_equal(lm.peak[2], 0.0)


def test_zmp_excursion_over_half_a_second_after_contact(traced):
    _, lm = traced
    np.testing.assert_allclose(lm.zmp_excursion, [0.02, 0.0, 0.0])


def test_landing_summary_worst_landing_and_failed_landing(traced):
    tr, lm = traced
    plan = SimpleNamespace(
        n_swings=3,
        config=SimpleNamespace(dt=DT),
        swing_start_time=np.array([0.1, 1.0, 1.5]),
        swing_end_time=np.array([0.3, 1.2, 1.7]),
    )
    met = SimpleNamespace(landings=lm, failure=np.int32(2), failure_time=np.float32(1.6))
    s = rollout.landing_summary(met, plan, steps=2)
    per = s["landings"]
    np.testing.assert_allclose(per["first_contact_time_error_s"][:2], [-0.01, 0.01], atol=1e-9)
    assert per["impact_peak_force_n"][2] is None  # it never made contact
    assert s["impact_peak_force_n"] == pytest.approx(250.0)
    jump0 = abs(-0.3 - float(tr["sole_vz"][319, 1]))
    jump1 = abs(-0.2 - float(tr["sole_vz"][1239, 0]))
    assert s["impact_velocity_jump_mps"] == pytest.approx(max(jump0, jump1), rel=1e-5)
    assert abs(s["first_contact_time_error_s"]) == pytest.approx(0.01, abs=1e-9)
    assert s["zmp_excursion_after_landing_m"] == pytest.approx(0.02)
    assert s["failed_landing"] == 3
    # no failure; a failure before the first lift-off: no failed landing
    ok = SimpleNamespace(landings=lm, failure=np.int32(0), failure_time=np.float32(np.inf))
    assert rollout.landing_summary(ok, plan, steps=3)["failed_landing"] == 0
    early = SimpleNamespace(landings=lm, failure=np.int32(2), failure_time=np.float32(0.05))
    assert rollout.landing_summary(early, plan, steps=0)["failed_landing"] == 0


@pytest.fixture(scope="module")
def flat_walk(short_walk):
    """The healthy rollout 0 of conftest's 1-step FF walk on flat ground (compiled once
    for the whole run)."""
    s, *_, met, _ = short_walk
    m0 = jax.tree_util.tree_map(lambda a: np.asarray(a[0]), met)
    return s, rollout.summarize(m0, s.plan, s.rcfg)


def test_flat_walk_impact_is_far_below_the_weight(flat_walk):
    s, summary = flat_walk
    assert summary["success"], summary
    assert summary["failed_landing"] == 0
    per = summary["landings"]
    # The planned window spans the weight transfer: on the first landing it reads about
    # the weight the sensor carries (about 594 N); the impact itself is far below that.
    window = summary["window_peak_force_n"]
    assert window[0] > 0.5 * s.idx.mass * 9.81
    assert summary["impact_peak_force_n"] < 0.3 * window[0]
    for peak, w_peak in zip(per["impact_peak_force_n"], window, strict=True):
        assert peak is not None and peak < w_peak
    assert all(abs(e) < 0.05 for e in per["first_contact_time_error_s"])
    assert summary["impact_impulse_ns"] > 0.0
    assert summary["impact_velocity_jump_mps"] < 1.0
