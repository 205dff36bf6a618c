"""Hybrid admittance control, HAC (paper section IV, eq. 11-13).

After the force/torque sensor detects an (early) contact of the swing foot, the
swing-foot reference of (4) is modified, x_d* = x_d + x_l + x_s (eq. 11):

- landing-related axes (z, roll, pitch) in the contact frame {C}: the admittance
  M_d e_l'' + B_d e_l' + K_d e_l = P_l^T lambda_C (eq. 12-13), integrated at the control
  rate, lifts and tilts the reference so the foot complies with the ground it met;
- slip-related axes (x, y, yaw): the reference is reset to the pose at the moment of
  contact, with zero velocity, so the foot does not slide towards the original target.

Without contact the reference is the original task (the adjustment is zero). Both are
re-initialized at every lift-off.

Heel strike: the admittance integrates only while a contact is unexpected, i.e. in late
swing up to the planned touchdown. Through the planned heel roll that follows, it holds
the adjustment it reached (no integration, zero rates): the load the heel then takes is
the planned weight transfer, not a disturbance. Integrating through the roll would make
the reference yield to body weight (e = lambda / K_d, about 1 cm), and the hand-over to
stance at the end of the roll would then slam the foot down: Table II with that
integration measured 2000 N impact peaks against 600 N without HAC
(reports/figures/fig6_gain_sets.png).

{C} is the foot's heading at contact with a vertical z axis; tiles tilt by at most a few
degrees, and the roll/pitch admittance takes up the rest.

`HACFlags` switch the parts off one at a time for the ablation variants of
`config.variants.ABLATIONS`: the admittance, the reset, the hold; {C} along the ground
normal the sole's contacts report; eq. (13) on the measured pose error. `update` with the
full HAC's flags computes what it computes without them, bit for bit.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_landing.config.gains import GAIN_SETS, HACGains, make_gains  # noqa: F401  (re-exported)


class HACState(NamedTuple):
    """Per-foot admittance state (leading axis: foot 0 left, 1 right)."""

    active: jax.Array  # (2,) bool, contact detected in this swing
    e: jax.Array  # (2, 3) adjustment of (z [m], roll [rad], pitch [rad]) in {C}
    e_dot: jax.Array  # (2, 3)
    e_ddot: jax.Array  # (2, 3)
    contact_pos: jax.Array  # (2, 3) m sole centre at contact (slip reset)
    contact_yaw: jax.Array  # (2,) rad foot heading at contact
    contact_frame: jax.Array  # (2, 3, 3) {C}: R_z(yaw), or tilted onto the ground normal


class HACFlags(NamedTuple):
    """Which parts of HAC run (1.0 on, 0.0 off; per rollout): `config.variants.HACParts`."""

    admittance: jax.Array | float = 1.0
    reset: jax.Array | float = 1.0
    hold: jax.Array | float = 1.0
    tilt: jax.Array | float = 0.0
    measured: jax.Array | float = 0.0


def flags_of(parts) -> HACFlags:
    """`HACFlags` (numpy float64) of a `config.variants.HACParts`."""
    return HACFlags(*(np.float64(bool(x)) for x in parts))


class Desired(NamedTuple):
    """The swing-foot reference of (4) before HAC, per foot: what eq. (13) on the measured
    pose error compares the foot against."""

    pos: jax.Array  # (2, 3) m
    vel: jax.Array  # (2, 3) m/s
    rot: jax.Array  # (2, 3, 3)
    angvel: jax.Array  # (2, 3) rad/s


def init_state(dtype=jnp.float32) -> HACState:
    z3 = jnp.zeros((2, 3), dtype)
    return HACState(
        active=jnp.zeros((2,), bool),
        e=z3,
        e_dot=z3,
        e_ddot=z3,
        contact_pos=z3,
        contact_yaw=jnp.zeros((2,), dtype),
        contact_frame=jnp.broadcast_to(jnp.eye(3, dtype=dtype), (2, 3, 3)),
    )


def rot_z(yaw):
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    o, i = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.stack([jnp.stack([c, -s, o]), jnp.stack([s, c, o]), jnp.stack([o, o, i])])


def _exp_so3(w):
    """Rotation matrix of a rotation vector (Rodrigues), safe at zero."""
    th = jnp.sqrt(w @ w + 1e-24)
    k = w / th
    K = jnp.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]], w.dtype)
    return jnp.eye(3, dtype=w.dtype) + jnp.sin(th) * K + (1 - jnp.cos(th)) * (K @ K)


def _log_so3(R):
    """Rotation vector of a rotation matrix (inverse of `_exp_so3`), for angles < pi."""
    c = jnp.clip((jnp.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    th = jnp.arccos(c)
    v = jnp.stack([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = jnp.sin(th)
    scale = jnp.where(s > 1e-6, th / jnp.where(s > 1e-6, 2.0 * s, 1.0), 0.5)
    return scale * v


def tilt_to(normal):
    """The smallest rotation taking the world z axis onto a unit `normal` (3,)."""
    w = jnp.cross(jnp.array([0.0, 0.0, 1.0], normal.dtype), normal)  # |w| = sin(angle)
    sn = jnp.sqrt(w @ w)
    angle = jnp.arctan2(sn, normal[2])
    return _exp_so3(w * jnp.where(sn > 1e-9, angle / jnp.where(sn > 1e-9, sn, 1.0), 0.0))


def measured_error(Rc, sole_pos, sole_rot, sole_vel, desired: Desired, k: int):
    """Eq. (13)'s e = s - s_d and its rate on the landing axes (z, roll, pitch in {C})
    of foot k, from the measured sole pose and the reference before HAC."""
    dp = Rc.T @ (sole_pos - desired.pos[k])
    dv = Rc.T @ (sole_vel[:3] - desired.vel[k])
    w_err = _log_so3(sole_rot @ desired.rot[k].T)  # world frame
    dw = sole_vel[3:] - desired.angvel[k]
    e = jnp.concatenate([dp[2:], Rc[:, :2].T @ w_err])
    ed = jnp.concatenate([dv[2:], Rc[:, :2].T @ dw])
    return e, ed


def update(
    gains: HACGains,
    st: HACState,
    *,
    contact: jax.Array,
    window: jax.Array,
    reset: jax.Array,
    hold: jax.Array | None = None,
    sole_pos: jax.Array,
    sole_rot: jax.Array,
    force: jax.Array,
    moment: jax.Array,
    dt: float,
    flags: HACFlags | None = None,
    ground_normal: jax.Array | None = None,
    sole_vel: jax.Array | None = None,
    desired: Desired | None = None,
) -> HACState:
    """Advance the admittance (13) by one control period.

    contact (2,) bool: the sensor reports contact now; window (2,) bool: the foot is in
    a phase where HAC acts (late swing, heel roll); hold (2,) bool, inside the window:
    keep the adjustment without integrating (the planned heel roll; None = never);
    reset (2,) bool: lift-off, state re-initialized. force, moment (2, 3): ground
    reaction on each foot in world frame, the moment about the sole centre.

    flags: the parts that run (None: the full HAC). ground_normal (2, 3): the normal the
    sole's contacts report, for flags.tilt; sole_vel (2, 6) and desired: the measured
    sole velocity and the reference before HAC, for flags.measured.
    """
    fl = HACFlags() if flags is None else flags
    dtype = st.e.dtype
    yaw = jnp.arctan2(sole_rot[:, 1, 0], sole_rot[:, 0, 0])
    start = window & contact & ~st.active
    active = (st.active | start) & window
    contact_pos = jnp.where(start[:, None], sole_pos, st.contact_pos)
    contact_yaw = jnp.where(start, yaw, st.contact_yaw)
    Rc = jax.vmap(rot_z)(contact_yaw)  # (2, 3, 3)
    if ground_normal is not None:
        tilted = jnp.einsum("kij,kjl->kil", jax.vmap(tilt_to)(ground_normal), Rc)
        new_frame = jnp.where(jnp.asarray(fl.tilt) > 0.5, tilted, Rc)
        Rc = jnp.where(start[:, None, None], new_frame, st.contact_frame)
    f_c = jnp.einsum("kji,kj->ki", Rc, force)
    m_c = jnp.einsum("kji,kj->ki", Rc, moment)
    lam = jnp.stack([f_c[:, 2], m_c[:, 0], m_c[:, 1]], axis=1)  # P_l^T lambda_C
    e_src, ed_src = st.e, st.e_dot
    if desired is not None:
        errs = [measured_error(Rc[k], sole_pos[k], sole_rot[k], sole_vel[k], desired, k)
                for k in range(2)]  # fmt: skip
        e_m, ed_m = (jnp.stack([x[i] for x in errs]) for i in (0, 1))
        meas = jnp.asarray(fl.measured) > 0.5
        e_src = jnp.where(meas, e_m.astype(dtype), e_src)
        ed_src = jnp.where(meas, ed_m.astype(dtype), ed_src)
    e_ddot = (lam - gains.b * ed_src - gains.k * e_src) / gains.m  # eq. (13)
    holding = jnp.zeros_like(active) if hold is None else hold & (jnp.asarray(fl.hold) > 0.5)
    integrate = active & ~holding & (jnp.asarray(fl.admittance) > 0.5)
    e_ddot = jnp.where(integrate[:, None], e_ddot, 0.0)
    e_dot = jnp.where(integrate[:, None], ed_src + dt * e_ddot, 0.0)
    e = jnp.where(integrate[:, None], e_src + dt * e_dot, st.e)
    keep = (active & ~reset)[:, None]
    zero = jnp.zeros_like(e)
    return HACState(
        active=active & ~reset,
        e=jnp.where(keep, e, zero).astype(dtype),
        e_dot=jnp.where(keep, e_dot, zero).astype(dtype),
        e_ddot=jnp.where(keep, e_ddot, zero).astype(dtype),
        contact_pos=contact_pos.astype(dtype),
        contact_yaw=contact_yaw.astype(dtype),
        contact_frame=Rc.astype(dtype),
    )


def modify_reference(st: HACState, k: int, pos, vel, acc, rot, angvel, angacc, reset=1.0):
    """x_d* = x_d + x_l + x_s (eq. 11) for foot k; unchanged where HAC is inactive.

    reset (per rollout, 1.0 on): the slip axes reset to the pose at contact; off, they
    keep the original reference and only the admittance's x_l is added.
    """
    Rc = st.contact_frame[k]
    e, ed, edd = st.e[k], st.e_dot[k], st.e_ddot[k]
    # Translation in {C}: slip axes reset to the contact point with zero rates,
    # z = original + admittance adjustment.
    cp = Rc.T @ pos
    cc = Rc.T @ st.contact_pos[k]
    cv, ca = Rc.T @ vel, Rc.T @ acc
    pos_s = Rc @ jnp.stack([cc[0], cc[1], cp[2] + e[0]])
    vel_s = Rc @ jnp.stack([0.0 * cv[0], 0.0 * cv[1], cv[2] + ed[0]])
    acc_s = Rc @ jnp.stack([0.0 * ca[0], 0.0 * ca[1], ca[2] + edd[0]])
    # Orientation: yaw reset to the contact heading, then the roll/pitch adjustment
    # about {C}'s x and y axes.
    yaw_d = jnp.arctan2(rot[1, 0], rot[0, 0])
    w_adj = Rc[:, :2] @ e[1:]
    rot_s = _exp_so3(w_adj) @ rot_z(st.contact_yaw[k] - yaw_d) @ rot
    flat = jnp.array([1.0, 1.0, 0.0], pos.dtype)
    angvel_s = angvel * flat + Rc[:, :2] @ ed[1:]
    angacc_s = angacc * flat + Rc[:, :2] @ edd[1:]
    # Without the reset: the original reference plus the admittance's adjustment only.
    no_reset = (
        pos + Rc[:, 2] * e[0],
        vel + Rc[:, 2] * ed[0],
        acc + Rc[:, 2] * edd[0],
        _exp_so3(w_adj) @ rot,
        angvel + Rc[:, :2] @ ed[1:],
        angacc + Rc[:, :2] @ edd[1:],
    )
    with_reset = (pos_s, vel_s, acc_s, rot_s, angvel_s, angacc_s)
    on_reset = jnp.asarray(reset) > 0.5
    on = st.active[k]
    original = (pos, vel, acc, rot, angvel, angacc)
    return tuple(
        jnp.where(on, jnp.where(on_reset, a, b), c)
        for a, b, c in zip(with_reset, no_reset, original, strict=True)
    )
