"""Walking controller: the gait schedule and the robot state -> QP task references.

The plan (numpy, offline, flat ground) becomes a `Schedule` of arrays over control
ticks shared by the batch. Each tick, `walk_refs` turns the schedule row, the measured
`RobotState` and the controller's own state into the `TaskRefs` of the whole-body QP:
a swing starts from the foot's actual pose at lift-off (captured in `CtrlState`), a
heel-strike foot rolls about its heel after touchdown, and a foot in stance is held by
the zero-acceleration constraint.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_landing.config.variants import FULL_HAC
from mjx_landing.control import gait as gait_lib
from mjx_landing.control import hac as hac_lib
from mjx_landing.control import qp as qp_lib
from mjx_landing.control.wbc import TaskRefs
from mjx_landing.plant.robot import N_CORNERS, N_FEET, RobotState

# Corner order is model.CONTACT_CORNERS = (toe_l, toe_r, heel_l, heel_r).
HEEL_CORNERS = np.array([0.0, 0.0, 1.0, 1.0])


class Schedule(NamedTuple):
    """Per-tick plan arrays (leading axis T, control ticks), shared by the batch."""

    com_pos: np.ndarray  # (T, 3) m
    com_vel: np.ndarray  # (T, 3) m/s
    com_acc: np.ndarray  # (T, 3) m/s^2
    zmp: np.ndarray  # (T, 2) m reference
    swing_foot: np.ndarray  # (T,) int, -1 none, 0 left, 1 right
    swing_phase: np.ndarray  # (T,) [0, 1]
    liftoff: np.ndarray  # (T, 2) bool, first tick of a swing of that foot
    target: np.ndarray  # (T, 2, 3) m, planned footstep each foot is heading to / stands on
    roll_phase: np.ndarray  # (T, 2) HS heel roll progress, 1 = flat
    land_slot: np.ndarray  # (T,) int, swing whose landing pose is recorded now, else -1
    impact_slot: np.ndarray  # (T,) int, swing whose touchdown window this is, else -1
    slip_start_slot: np.ndarray  # (T,) int, swing whose slip reference is taken now
    slip_end_slot: np.ndarray  # (T,) int, swing whose slip is measured now


@dataclass(frozen=True)
class SwingParams:
    """Static parameters of the walking controller (Python values)."""

    duration: float  # s, single support
    roll_duration: float  # s
    swing_height: float  # m
    foot_heel_offset: float  # m
    landing_speed: float  # m/s
    pitch_reach: float
    dt: float  # s, control period
    ft_sign: float = -1.0  # sensor reading -> ground reaction on the foot
    ft_threshold: float = 30.0  # N, contact detection (above the foot's own inertia)
    hac_window: float = 0.5  # swing phase from which a contact counts as a landing


def swing_params(cfg: gait_lib.GaitConfig, ft_sign=-1.0, ft_threshold=30.0) -> SwingParams:
    return SwingParams(
        duration=cfg.single_support,
        roll_duration=cfg.heel_roll_time,
        swing_height=cfg.swing_height,
        foot_heel_offset=cfg.foot_heel_offset,
        landing_speed=cfg.landing_speed,
        pitch_reach=cfg.hs_pitch_reach,
        dt=cfg.dt,
        ft_sign=ft_sign,
        ft_threshold=ft_threshold,
    )


class Perturb(NamedTuple):
    """Per-rollout perturbations the controller sees (`config.perturbations`; `sim.perturb`
    applies the plant's side). Factors are 1 and offsets 0 at the nominal."""

    qp_friction_scale: jax.Array  # () factor of WBCConfig.friction in the QP
    ft_threshold_scale: jax.Array  # () factor of the contact-detection threshold
    mass_scale: jax.Array  # () the plant's masses over the controller's model's
    com_error_m: jax.Array  # () m, the torso's CoM ahead of the model's (torso x)
    ft_noise_n: jax.Array  # () N, std of the force readings' white noise
    ft_bias_n: jax.Array  # () N, offset of the sensors' normal force
    noise_seed: jax.Array  # () the noise stream's seed (a whole number below 2^24)


class VariantParams(NamedTuple):
    """What differs between the variants of a trial; arrays, so they can be batched.

    FF is heel_strike = 0 (no toe-up, lands flat); HS rolls about the heel after a
    touchdown pitched by heel_angle. HAC on or off, with its gains.
    """

    heel_strike: jax.Array  # () 1.0 for HS, 0.0 for FF
    heel_angle: jax.Array  # () rad toe-up angle at touchdown (HS)
    hac: jax.Array  # () 1.0 with hybrid admittance control
    gains: hac_lib.HACGains  # (3,) each
    # () factor b of the swing-foot task's gains, eq. (4): K_p b^2, K_v b (1: WBCConfig's)
    swing_bandwidth: jax.Array | float = 1.0
    # The parts of HAC that run (the ablation variants); the full HAC by default.
    hac_flags: hac_lib.HACFlags = hac_lib.HACFlags()
    # Perturbations of a perturbed sweep (None: none, and none of their code is traced).
    pert: Perturb | None = None


def variant_params(
    style: str,
    heel_angle_deg: float,
    hac: bool,
    gains,
    swing_bandwidth: float = 1.0,
    parts=None,
) -> VariantParams:
    """VariantParams for one variant (numpy float64; cast by the caller). `parts`: a
    `config.variants.HACParts` (None: the full HAC)."""
    g = hac_lib.make_gains(gains) if isinstance(gains, str | dict) else gains
    hs = style == "HS"
    return VariantParams(
        heel_strike=np.float64(hs),
        heel_angle=np.float64(np.deg2rad(heel_angle_deg) if hs else 0.0),
        hac=np.float64(bool(hac)),
        gains=hac_lib.HACGains(*(np.asarray(a, np.float64) for a in g)),
        swing_bandwidth=np.float64(swing_bandwidth),
        hac_flags=hac_lib.flags_of(FULL_HAC if parts is None else parts),
    )


def make_schedule(plan: gait_lib.GaitPlan, impact_window=(0.2, 0.3), slip_delay=0.05):
    """Schedule arrays from a GaitPlan (numpy).

    impact_window: s before and after each planned touchdown in which the peak
    sensor force of that landing is taken. slip_delay: s after touchdown at which the
    slip reference pose is taken; slip is measured until the foot lifts again.
    """
    t = plan.time
    T = t.size
    dt = float(plan.config.dt)
    sw = plan.swing_index
    liftoff = np.zeros((T, N_FEET), bool)
    starts = np.flatnonzero((sw >= 0) & np.r_[True, sw[1:] != sw[:-1]])
    for i in starts:
        liftoff[i, plan.swing_foot[i]] = True
    # Each foot's current target: the footstep it stands on, switching to its next
    # landing at lift-off.
    target = np.zeros((T, N_FEET, 3))
    target[:, 0] = plan.footstep_pos[0]
    target[:, 1] = plan.footstep_pos[1]
    for s in range(plan.n_swings):
        k = plan.swing_foot_id[s]
        i0 = int(round(plan.swing_start_time[s] / dt))
        target[i0:, k] = plan.swing_target[s]
    land = np.full(T, -1)
    impact = np.full(T, -1)
    slip0 = np.full(T, -1)
    slip1 = np.full(T, -1)
    ds = plan.config.double_support
    for s in range(plan.n_swings):
        k = plan.swing_foot_id[s]
        td = int(round(plan.swing_end_time[s] / dt))
        land[min(T - 1, td + int(round(ds / dt)) - 1)] = s
        a = max(0, td - int(round(impact_window[0] / dt)))
        b = min(T, td + int(round(impact_window[1] / dt)))
        impact[a:b] = s
        slip0[min(T - 1, td + int(round(slip_delay / dt)))] = s
        later = [q for q in range(s + 1, plan.n_swings) if plan.swing_foot_id[q] == k]
        end = int(round(plan.swing_start_time[later[0]] / dt)) - 1 if later else T - 1
        while slip1[end] >= 0:  # the last two swings both end with the plan: one tick apart
            end -= 1
        slip1[end] = s
    return Schedule(
        com_pos=plan.com_pos,
        com_vel=plan.com_vel,
        com_acc=plan.com_acc,
        zmp=plan.zmp,
        swing_foot=plan.swing_foot.astype(np.int32),
        swing_phase=plan.swing_phase,
        liftoff=liftoff,
        target=target,
        roll_phase=plan.roll_phase,
        land_slot=land.astype(np.int32),
        impact_slot=impact.astype(np.int32),
        slip_start_slot=slip0.astype(np.int32),
        slip_end_slot=slip1.astype(np.int32),
    )


class CtrlState(NamedTuple):
    """Controller memory carried from tick to tick (a pytree)."""

    swing_start: jax.Array  # (2, 3) m sole position measured at the last lift-off
    swing_start_pitch: jax.Array  # (2,) rad
    hac: hac_lib.HACState
    tau: jax.Array  # (nu,) N m, last torque (held if a QP fails)
    warm: qp_lib.Solution  # previous tick's QP solution


def sole_pitch(rot: jax.Array) -> jax.Array:
    """Pitch of a sole frame about world y (negative = toe up)."""
    x = rot[:, 0]
    return jnp.arctan2(-x[2], x[0])


def rot_y(pitch: jax.Array) -> jax.Array:
    c, s = jnp.cos(pitch), jnp.sin(pitch)
    o, i = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.stack([jnp.stack([c, o, s]), jnp.stack([o, i, o]), jnp.stack([-s, o, c])])


def walk_refs(
    sp: SwingParams, row: Schedule, rs: RobotState, st: CtrlState, vp: VariantParams
) -> tuple[TaskRefs, CtrlState]:
    """TaskRefs for one tick from one Schedule row (leading axis removed)."""
    dtype = rs.M.dtype
    lift = row.liftoff
    pitch_now = jax.vmap(sole_pitch)(rs.sole_rot)
    swing_start = jnp.where(lift[:, None], rs.sole_pos, st.swing_start)
    swing_start_pitch = jnp.where(lift, pitch_now, st.swing_start_pitch)
    hs = vp.heel_strike > 0.5
    angle = jnp.where(hs, vp.heel_angle, 0.0)
    swinging = jnp.stack([row.swing_foot == k for k in range(N_FEET)])
    rolling = ~swinging & (row.roll_phase < 1.0) & hs

    # The references of (4) before HAC: the swing, or the heel roll that follows it.
    orig = []
    for k in range(N_FEET):
        sw = gait_lib.swing_reference(
            swing_start[k],
            row.target[k],
            row.swing_phase,
            sp.duration,
            swing_height=sp.swing_height,
            style_is_hs=hs,
            heel_strike_angle=angle,
            foot_heel_offset=sp.foot_heel_offset,
            start_pitch=swing_start_pitch[k],
            landing_speed=sp.landing_speed,
            pitch_reach=sp.pitch_reach,
        )
        rl = gait_lib.heel_roll_reference(
            row.target[k], row.roll_phase[k], sp.roll_duration, angle, sp.foot_heel_offset
        )
        pick = lambda a, b, s=swinging[k]: jnp.where(s, a, b)  # noqa: E731
        pv = pick(sw.pitch_vel, rl.pitch_vel)
        zero = 0.0 * pv
        orig.append(
            (
                pick(sw.pos, rl.pos),
                pick(sw.vel, rl.vel),
                pick(sw.acc, rl.acc),
                rot_y(pick(sw.pitch, rl.pitch)),
                jnp.stack([zero, pv, zero]),
                jnp.stack([zero, pick(sw.pitch_acc, rl.pitch_acc), zero]),
            )
        )

    # HAC: admittance state from the sensed wrench in late swing, held through the heel
    # roll (see hac.py).
    f, t = foot_wrench_world(rs, sp.ft_sign)
    moment = t + jnp.cross(rs.ft_pos - rs.sole_pos, f)  # about the sole centre
    threshold = sp.ft_threshold
    if vp.pert is not None:
        threshold = threshold * vp.pert.ft_threshold_scale
    contact = f[:, 2] > threshold
    window = ((swinging & (row.swing_phase >= sp.hac_window)) | rolling) & (vp.hac > 0.5)
    desired = hac_lib.Desired(*(jnp.stack([o[i] for o in orig]) for i in (0, 1, 3, 4)))
    hac_st = hac_lib.update(
        vp.gains,
        st.hac,
        contact=contact,
        window=window,
        hold=rolling,
        reset=lift,
        sole_pos=rs.sole_pos,
        sole_rot=rs.sole_rot,
        force=f,
        moment=moment,
        dt=sp.dt,
        flags=vp.hac_flags,
        ground_normal=rs.ground_normal,
        sole_vel=rs.sole_vel,
        desired=desired,
    )

    pos, vel, acc, rot, w, wd, task, stance, corners = ([] for _ in range(9))
    for k in range(N_FEET):
        ref_k = hac_lib.modify_reference(hac_st, k, *orig[k], reset=vp.hac_flags.reset)
        for lst, v in zip((pos, vel, acc, rot, w, wd), ref_k, strict=True):
            lst.append(v.astype(dtype))
        in_task = swinging[k] | rolling[k]
        task.append(in_task.astype(dtype))
        stance.append((~in_task).astype(dtype))
        c = jnp.where(
            swinging[k], 0.0, jnp.where(rolling[k], jnp.asarray(HEEL_CORNERS, dtype), 1.0)
        )
        corners.append(jnp.broadcast_to(c, (N_CORNERS,)).astype(dtype))
    refs = TaskRefs(
        com_pos=row.com_pos.astype(dtype),
        com_vel=row.com_vel.astype(dtype),
        com_acc=row.com_acc.astype(dtype),
        foot_pos=jnp.stack(pos),
        foot_vel=jnp.stack(vel),
        foot_acc=jnp.stack(acc),
        foot_rot=jnp.stack(rot),
        foot_angvel=jnp.stack(w),
        foot_angacc=jnp.stack(wd),
        foot_task=jnp.stack(task),
        stance=jnp.stack(stance),
        corner_active=jnp.stack(corners),
        foot_bandwidth=jnp.asarray(vp.swing_bandwidth, dtype),
        friction_scale=1.0 if vp.pert is None else jnp.asarray(vp.pert.qp_friction_scale, dtype),
    )
    st = st._replace(swing_start=swing_start, swing_start_pitch=swing_start_pitch, hac=hac_st)
    return refs, st


def initial_ctrl_state(rs: RobotState) -> CtrlState:
    """Controller memory at the start of a rollout (warm start filled in by the caller)."""
    dtype = rs.M.dtype
    return CtrlState(
        swing_start=rs.sole_pos,
        swing_start_pitch=jnp.zeros((N_FEET,), dtype),
        hac=hac_lib.init_state(dtype),
        tau=jnp.zeros((rs.qvel.shape[0] - 6,), dtype),
        warm=None,
    )


def foot_wrench_world(rs: RobotState, sign: float = 1.0):
    """Ground-reaction force and moment (about the sensor) acting on each foot (2, 3).

    `sign` converts MuJoCo's force-sensor convention to "acting on the foot from the
    ground through the leg"; see `model` for which it is.
    """
    f = sign * jnp.einsum("kij,kj->ki", rs.ft_rot, rs.ft_force)
    t = sign * jnp.einsum("kij,kj->ki", rs.ft_rot, rs.ft_torque)
    return f, t


def zmp_from_wrenches(
    f: jax.Array, t: jax.Array, p: jax.Array, z0, fz_min: float = 10.0, foot=None
):
    """ZMP (2,) on the plane z = z0 from per-foot forces f, moments t about points p.

    Moment balance about the ZMP (eq. 5 without the inertial side): the horizontal
    moment of all ground reaction wrenches vanishes there. Feet whose ground force is
    under fz_min N are ignored; with no load at all the result is the mean of p.

    `foot` = (mass, com (2, 3), acc (2, 3), angmom_rate (2, 3)) compensates what the
    ankle sensor cannot see because it sits above the foot: the ground force is the
    sensor's plus mass * acc at the foot's centre of mass (acc = acceleration minus
    gravity, so standing still it is the foot's weight), and the ground moment gains the
    foot's angular momentum rate. The weight alone biases the ZMP by up to m g d / F
    (about 4 mm at a heel edge); the inertial force matters at touchdown, when the foot
    stops in a few milliseconds (m a of tens of newtons against a sensor force of the
    same size) and when an unloaded foot is flung up: without it the sensor ZMP leaves
    the support polygon at every heel strike while the contact forces' centre of
    pressure does not (benchmarks/zmp_audit.py).
    """
    if foot is not None:
        mass, com, acc, ldot = foot
        fg = mass * acc  # (2, 3) the foot's own share of the ground force
        # The compensation is a wrench about the foot's centre of mass: its force at com
        # and a pure moment ldot; written as moments about p for the sum below.
        f = f + fg
        t = t + ldot + jnp.cross(com - p, fg)
    load = (f[:, 2] > fz_min).astype(f.dtype)
    h = p[:, 2] - z0
    num_x = ((-t[:, 1] - h * f[:, 0] + p[:, 0] * f[:, 2]) * load).sum()
    num_y = ((t[:, 0] - h * f[:, 1] + p[:, 1] * f[:, 2]) * load).sum()
    fz = (f[:, 2] * load).sum()
    ok = fz > fz_min
    safe = jnp.where(ok, fz, 1.0)
    mean = p[:, :2].mean(axis=0)
    return jnp.where(ok, jnp.stack([num_x / safe, num_y / safe]), mean)
