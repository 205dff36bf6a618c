"""Hybrid admittance control (eq. 11-13): presets, validation, and its behaviour."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_landing.control import hac
from mjx_landing.errors import InvalidConfig

DT = 0.001


def _update(
    gains, st, contact, window=(True, True), reset=(False, False), f=None, mom=None, hold=None
):
    f = jnp.zeros((2, 3)) if f is None else jnp.asarray(f)
    mom = jnp.zeros((2, 3)) if mom is None else jnp.asarray(mom)
    return hac.update(
        gains,
        st,
        contact=jnp.asarray(contact),
        window=jnp.asarray(window),
        reset=jnp.asarray(reset),
        hold=None if hold is None else jnp.asarray(hold),
        sole_pos=jnp.array([[0.3, 0.09, 0.01], [0.0, -0.09, 0.0]]),
        sole_rot=jnp.stack([jnp.eye(3), jnp.eye(3)]),
        force=f,
        moment=mom,
        dt=DT,
    )


def _gains(name="proposed"):
    return hac.HACGains(*(jnp.asarray(a, jnp.float32) for a in hac.make_gains(name)))


def test_table_one_presets():
    g = hac.make_gains("proposed")
    np.testing.assert_array_equal(g.b, [300.0, 4.2, 2.4])
    np.testing.assert_array_equal(hac.make_gains("large").k, [3730.0, 11.0, 12.0])
    np.testing.assert_array_equal(hac.make_gains("small").b, [54.0, 0.8, 0.9])
    # Every set shares Table I's m values.
    for name in hac.GAIN_SETS:
        np.testing.assert_array_equal(hac.make_gains(name).m, [6.0, 0.11, 0.12])


@pytest.mark.parametrize(
    "spec, words",
    [
        ("huge", "unknown gain set"),
        ({"b": [1.0, 2.0, 3.0], "k": [1.0, -2.0, 3.0]}, "k2 must be positive"),
        ({"b": [1.0, 2.0], "k": [1.0, 2.0, 3.0]}, "list of 3"),
        ({"b": [1.0, 2.0, float("nan")], "k": [1.0, 2.0, 3.0]}, "finite"),
        ({"b1": 1.0, "b2": 1.0, "k": [1.0, 2.0, 3.0]}, "b3"),
        ({"q": [1, 2, 3]}, "unknown gain keys"),
    ],
)
def test_bad_gains_are_refused(spec, words):
    with pytest.raises(InvalidConfig, match=words):
        hac.make_gains(spec)


def test_custom_gains_accept_flat_keys():
    g = hac.make_gains({"b1": 1.0, "b2": 2, "b3": 3, "k1": 4, "k2": 5, "k3": 6})
    np.testing.assert_array_equal(g.b, [1, 2, 3])
    np.testing.assert_array_equal(g.m, hac.GAIN_SETS["proposed"]["m"])


def test_without_contact_the_reference_is_the_original_task():
    st = hac.init_state()
    g = _gains()
    for _ in range(50):  # large sensed forces, but no contact flag: nothing moves
        st = _update(g, st, contact=(False, False), f=[[0, 0, 500.0], [0, 0, 500.0]])
    assert not bool(st.active.any())
    ref = (
        jnp.array([0.2, 0.09, 0.03]),
        jnp.array([0.5, 0.0, -0.2]),
        jnp.array([1.0, 0.0, 0.0]),
        jnp.eye(3),
        jnp.array([0.0, 0.3, 0.0]),
        jnp.array([0.0, 1.0, 0.0]),
    )
    for k in range(2):
        out = hac.modify_reference(st, k, *ref)
        for a, b in zip(out, ref, strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_contact_resets_slip_axes_and_admittance_lifts_the_reference():
    g = _gains()
    st = hac.init_state()
    f = [[0.0, 0.0, 200.0], [0.0, 0.0, 0.0]]
    mom = [[0.0, -5.0, 0.0], [0.0, 0.0, 0.0]]  # ground pushes the toe: pitch moment < 0
    st = _update(g, st, contact=(True, False), f=f, mom=mom)
    assert bool(st.active[0]) and not bool(st.active[1])
    for _ in range(100):
        st = _update(g, st, contact=(True, False), f=f, mom=mom)
    pos, vel, acc, rot, w, wd = hac.modify_reference(
        st, 0, jnp.array([0.25, 0.1, 0.0]), jnp.array([0.4, 0.0, -0.3]), jnp.zeros(3),
        jnp.eye(3), jnp.zeros(3), jnp.zeros(3),
    )  # fmt: skip
    # Slip axes: reset to the contact point (0.3, 0.09), zero velocity.
    np.testing.assert_allclose(np.asarray(pos[:2]), [0.3, 0.09], atol=1e-6)
    np.testing.assert_allclose(np.asarray(vel[:2]), 0.0, atol=1e-6)
    # Landing axes: an upward force raises z; a toe-up moment pitches the toe up.
    assert float(pos[2]) > 0.0 and float(st.e[0, 0]) > 0.0
    assert float(st.e[0, 2]) < 0.0
    pitch = float(jnp.arctan2(-rot[2, 0], rot[0, 0]))
    assert pitch < 0.0


def test_admittance_is_the_mass_spring_damper_of_eq_13():
    """Under a constant force the adjustment settles at F / k (eq. 13's steady state)."""
    with jax.enable_x64(True):
        g = hac.HACGains(*(jnp.asarray(a, jnp.float64) for a in hac.make_gains("large")))
        st = hac.init_state(jnp.float64)
        step = jax.jit(lambda s: _update(g, s, contact=(True, True), f=[[0, 0, 100.0]] * 2))
        for _ in range(3000):
            st = step(st)
        np.testing.assert_allclose(float(st.e[0, 0]), 100.0 / 3730.0, rtol=1e-3)


def test_lift_off_reinitializes():
    g = _gains()
    st = hac.init_state()
    for _ in range(20):
        st = _update(g, st, contact=(True, True), f=[[0, 0, 300.0]] * 2)
    assert float(st.e[0, 0]) > 0
    st = _update(g, st, contact=(True, True), reset=(True, False), f=[[0, 0, 300.0]] * 2)
    assert not bool(st.active[0]) and float(st.e[0, 0]) == 0.0
    assert bool(st.active[1]) and float(st.e[1, 0]) > 0


def test_heel_roll_holds_the_adjustment():
    """Through the planned heel roll (hold) the admittance keeps the adjustment it had at
    touchdown with zero rates, whatever the load; the other foot keeps integrating."""
    g = _gains()
    st = hac.init_state()
    f = [[0, 0, 300.0]] * 2
    for _ in range(30):
        st = _update(g, st, contact=(True, True), f=f)
    e0 = np.asarray(st.e)
    assert e0[0, 0] > 0 and e0[1, 0] > 0
    for _ in range(50):
        st = _update(g, st, contact=(True, True), f=[[0, 0, 700.0]] * 2, hold=(True, False))
    np.testing.assert_array_equal(np.asarray(st.e)[0], e0[0])
    assert np.all(np.asarray(st.e_dot)[0] == 0) and np.all(np.asarray(st.e_ddot)[0] == 0)
    assert bool(st.active[0])
    assert np.asarray(st.e)[1, 0] > e0[1, 0]  # not held: it keeps yielding
