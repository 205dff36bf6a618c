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


# The ablations of HAC: each flag changes its own part only.


def _run(flags, steps=40, f=((0, 0, 200.0), (0, 0, 0.0)), mom=((0, -5.0, 0), (0, 0, 0)),
         hold=None, normal=None, sole_z=0.01, desired_z=0.01):  # fmt: skip
    g = _gains()
    st = hac.init_state()
    sole_pos = jnp.array([[0.3, 0.09, sole_z], [0.0, -0.09, 0.0]])
    desired = hac.Desired(
        pos=jnp.array([[0.3, 0.09, desired_z], [0.0, -0.09, 0.0]]),
        vel=jnp.zeros((2, 3)),
        rot=jnp.stack([jnp.eye(3)] * 2),
        angvel=jnp.zeros((2, 3)),
    )
    for _ in range(steps):
        st = hac.update(
            g, st, contact=jnp.array([True, False]), window=jnp.array([True, True]),
            reset=jnp.array([False, False]), hold=None if hold is None else jnp.asarray(hold),
            sole_pos=sole_pos, sole_rot=jnp.stack([jnp.eye(3)] * 2),
            force=jnp.asarray(f, jnp.float32), moment=jnp.asarray(mom, jnp.float32), dt=DT,
            flags=flags,
            ground_normal=jnp.array([[0, 0, 1.0]] * 2) if normal is None else normal,
            sole_vel=jnp.zeros((2, 6)), desired=desired,
        )  # fmt: skip
    return st


REF = (
    jnp.array([0.25, 0.1, 0.0]),
    jnp.array([0.4, 0.0, -0.3]),
    jnp.zeros(3),
    jnp.eye(3),
    jnp.zeros(3),
    jnp.zeros(3),
)


def test_full_flags_are_bit_for_bit_the_hac_without_flags():
    full = _run(hac.flags_of(hac_parts()))
    none = _run(None)
    for a, b in zip(full, none, strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def hac_parts(**kw):
    from mjx_landing.config.variants import HACParts

    return HACParts(**kw)


def test_without_admittance_only_the_slip_axes_reset():
    st = _run(hac.flags_of(hac_parts(admittance=False)))
    assert bool(st.active[0]) and np.all(np.asarray(st.e) == 0.0)
    pos, vel, *_ = hac.modify_reference(st, 0, *REF)
    np.testing.assert_allclose(np.asarray(pos), [0.3, 0.09, 0.0], atol=1e-7)
    np.testing.assert_allclose(np.asarray(vel), [0.0, 0.0, -0.3], atol=1e-7)


def test_without_reset_the_slip_axes_keep_the_original_reference():
    fl = hac.flags_of(hac_parts(reset=False))
    st = _run(fl)
    full = _run(None)
    np.testing.assert_array_equal(np.asarray(st.e), np.asarray(full.e))  # same admittance
    yawed = (*REF[:3], hac.rot_z(jnp.float32(0.2)), *REF[4:])
    pos, vel, acc, rot, w, wd = hac.modify_reference(st, 0, *yawed, reset=fl.reset)
    np.testing.assert_allclose(np.asarray(pos[:2]), [0.25, 0.1], atol=1e-7)
    np.testing.assert_allclose(np.asarray(vel[:2]), [0.4, 0.0], atol=1e-7)
    assert float(pos[2]) == pytest.approx(float(st.e[0, 0]), abs=1e-7) and float(pos[2]) > 0
    yaw = float(jnp.arctan2(rot[1, 0], rot[0, 0]))
    # The heading is not reset (the roll/pitch adjustment turns it by about 1e-4 rad).
    assert yaw == pytest.approx(0.2, abs=1e-3)
    pos_r, *_, rot_r, _, _ = hac.modify_reference(st, 0, *yawed)  # with the reset
    assert float(jnp.arctan2(rot_r[1, 0], rot_r[0, 0])) == pytest.approx(0.0, abs=1e-3)


def test_without_hold_the_admittance_integrates_through_the_roll():
    held = _run(None, hold=(True, False))
    free = _run(hac.flags_of(hac_parts(hold=False)), hold=(True, False))
    assert np.all(np.asarray(held.e)[0] == 0.0)  # held from the first contact on
    np.testing.assert_array_equal(np.asarray(free.e), np.asarray(_run(None).e))


def test_tilt_puts_the_contact_frame_along_the_ground_normal():
    a = np.deg2rad(5.0)
    n = jnp.array([[np.sin(a), 0.0, np.cos(a)], [0, 0, 1.0]], jnp.float32)
    # The ground pushes along its normal: in the tilted frame that is all z force.
    f = np.zeros((2, 3), np.float32)
    f[0] = 200.0 * np.asarray(n[0])
    st = _run(hac.flags_of(hac_parts(tilt=True)), f=f, mom=np.zeros((2, 3)), normal=n)
    np.testing.assert_allclose(np.asarray(st.contact_frame[0][:, 2]), np.asarray(n[0]), atol=1e-6)
    vert = _run(None, f=f, mom=np.zeros((2, 3)), normal=n)
    np.testing.assert_allclose(np.asarray(vert.contact_frame[0]), np.eye(3), atol=1e-7)
    # Same magnitude, but all on z in the tilted frame, cos(5 deg) of it in the vertical.
    assert float(st.e[0, 0]) == pytest.approx(float(vert.e[0, 0]) / np.cos(a), rel=1e-4)
    pos, *_ = hac.modify_reference(st, 0, *REF)
    # The adjustment moves the foot along the normal, the slip reset within the plane.
    assert float(pos[0]) > 0.3


def test_measured_error_drives_eq_13_from_the_foot_pose():
    """With no force, the virtual adjustment stays at zero; eq. (13) on the measured
    error relaxes the reference from where the foot is (1 cm above its reference) back
    towards the reference, as the spring K_d and damper B_d pull it."""
    zero = ((0, 0, 0.0), (0, 0, 0.0))
    virt = _run(None, steps=1, f=zero, mom=zero, sole_z=0.02, desired_z=0.01)
    assert np.all(np.asarray(virt.e) == 0.0)
    fl = hac.flags_of(hac_parts(measured=True))
    meas = _run(fl, steps=1, f=zero, mom=zero, sole_z=0.02, desired_z=0.01)
    g = hac.make_gains("proposed")
    e_dot = DT * (-g.k[0] * 0.01 / g.m[0])
    assert float(meas.e[0, 0]) == pytest.approx(0.01 + DT * e_dot, rel=1e-4)
    assert float(meas.e_dot[0, 0]) == pytest.approx(e_dot, rel=1e-4)


def test_variant_names_map_to_their_parts():
    from mjx_landing.config.variants import ABLATION_VARIANTS, FULL_HAC, parse_variant

    assert parse_variant("FF+HAC").parts == FULL_HAC and parse_variant("HS").parts == FULL_HAC
    for name in ABLATION_VARIANTS:
        v = parse_variant(name)
        assert v.hac and v.full == f"{v.style}+HAC" and v.base == v.style
        # One part differs from the full HAC, never more.
        assert sum(a != b for a, b in zip(v.parts, FULL_HAC, strict=True)) == 1, name
    assert not parse_variant("FF+ADM").parts.reset
    assert not parse_variant("HS+RESET").parts.admittance
    assert not parse_variant("HS+HAC-nohold").parts.hold
    assert parse_variant("FF+HAC-tilt").parts.tilt
    assert parse_variant("HS+HAC-meas").parts.measured
    with pytest.raises(InvalidConfig, match="unknown variant"):
        parse_variant("FF+HAC-typo")
