"""Rollout: 2 kHz MJX physics, 1 kHz whole-body control, lax.scan over time.

Written for one robot; `jax.vmap` is applied once, in `simulate_batch`. A physics step is
split in two halves, `pre_control` (position and velocity stages) and `post_control`
(the rest), and the scan carries the state between them: each control tick the
controller reads the mass matrix, bias forces and Jacobians MJX has just computed for
the current state instead of recomputing them, then `physics_per_control` times
`post_control` with its torque followed by `pre_control` of the next state. That inner
loop is a `lax.scan`, so the program holds one copy of the physics step, not one per
substep, which is what most of the compile time goes to.

A rollout that fails (NaN, fall, trunk tilt, a non-foot geom on the ground) records
the failure and is frozen in its last valid state, so it cannot poison its batch.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from mjx_landing.control import controller as ctl
from mjx_landing.control import gait as gait_lib
from mjx_landing.control import wbc
from mjx_landing.plant.robot import RobotIndex, measure_mjx
from mjx_landing.sim import perturb, physics, progress

COLD_ITERATIONS = 30  # QP iterations of the cold solve that seeds the first warm start

# Failure modes (codes 1..5); 0 = none.
FAILURE_MODES = ("nan", "fell", "tilt", "body_contact", "not_still")
_F_NAN, _F_FELL, _F_TILT, _F_BODY, _F_STILL = range(1, 6)


@dataclass(frozen=True)
class RolloutConfig:
    """Static settings of a rollout (Python values; changing them recompiles)."""

    physics_per_control: int = 2  # 2 kHz physics / 1 kHz control
    log_every: int = 10  # control ticks per log sample (100 Hz); 0 = no logs
    ft_threshold: float = 30.0  # N, sensor normal force that means "in contact"
    # The model's force sensor reads the force of the shank on the foot (down when
    # standing); the ground reaction on the foot is its negative.
    ft_sign: float = -1.0
    min_height_fraction: float = 0.6  # pelvis height / nominal below which it fell
    max_tilt_deg: float = 30.0  # trunk tilt above which it fell
    still_speed: float = 0.1  # m/s CoM speed at the end under which it stands still
    max_qvel: float = 200.0  # |qvel| above which the state counts as diverged
    # Impact of a landing (`LandingTracker`): its window runs from the first contact for
    # this long or to the planned touchdown, whichever is later; the ZMP excursion is
    # taken for `landing_zmp_window` after the first contact; a contact counts as the
    # landing's from this swing phase on (earlier, the sensor sees the lift-off).
    impact_window: float = 0.03  # s
    landing_zmp_window: float = 0.5  # s
    contact_search_phase: float = 0.5
    # Once per simulated second, hand time and failures to the host (sim.progress); off
    # only to measure what it costs (bench).
    progress: bool = True
    # The rollouts carry perturbations (`VariantParams.pert`, `sim.perturb`): what the
    # controller reads and the torso's CoM error. Off, none of it is traced.
    perturbed: bool = False


def pre_control(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """Position and velocity stages of `mjx.forward` (what the controller reads); on a
    Warp model, MuJoCo Warp's ``step1`` (`sim.physics`)."""
    if physics.is_warp(m):
        return physics.warp_step1(m, d)
    d = mjx.fwd_position(m, d)
    d = mjx.sensor_pos(m, d)
    d = mjx.fwd_velocity(m, d)
    return mjx.sensor_vel(m, d)


def post_control(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """The rest of `mjx.step` after `pre_control`, with d.ctrl set by the controller; on a
    Warp model, MuJoCo Warp's ``step2``."""
    if physics.is_warp(m):
        return physics.warp_step2(m, d)
    d = mjx.fwd_actuation(m, d)
    d = mjx.fwd_acceleration(m, d)
    if d._impl.efc_J.size == 0:
        d = d.replace(qacc=d.qacc_smooth)
    else:
        d = mjx.solve(m, d)
        d = mjx.sensor_acc(m, d)
    if m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER:
        return mjx.euler(m, d)
    if m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST:
        return mjx.implicit(m, d)
    raise NotImplementedError(f"integrator {m.opt.integrator} is not supported here")


class Landings(NamedTuple):
    """Impact accumulators of each landing (swing slot), and the landing being watched.

    Ticks are control ticks since the start (float, exact below 2**24).
    """

    slot: jax.Array  # () int, the watched landing: the swing of the latest lift-off, -1 before
    prev_vz: jax.Array  # () m/s the watched foot's sole z velocity at the previous tick
    zmp_slot: jax.Array  # () int, the landing whose post-contact ZMP window runs, -1 none
    contact_tick: jax.Array  # (S,) tick of the first contact, -1 while none
    peak: jax.Array  # (S,) N largest sensor normal force in the impact window
    impulse: jax.Array  # (S,) N s integral of that force over the window
    vz_before: jax.Array  # (S,) m/s sole z velocity at the tick before the first contact
    vz_end: jax.Array  # (S,) m/s sole z velocity at the window's last tick
    zmp_excursion: jax.Array  # (S,) m largest ZMP distance outside the support polygon


class Metrics(NamedTuple):
    """Per-rollout accumulators (no leading batch axis inside the scan)."""

    failure: jax.Array  # () int, 0 none, else 1 + index into FAILURE_MODES
    failure_time: jax.Array  # () s, inf if none
    com_err_sq: jax.Array  # () m^2, sum of squared CoM xy errors over ticks
    zmp_err_sq: jax.Array  # () m^2, sum of squared ZMP errors over loaded ticks
    zmp_ticks: jax.Array  # () ticks with a measurable ZMP
    zmp_outside: jax.Array  # () ticks with the ZMP outside the support polygon
    zmp_outside_max: jax.Array  # () m, largest distance outside the support polygon
    ticks: jax.Array  # () control ticks simulated before failing
    landing_pos: jax.Array  # (S, 3) m sole position at the end of each step's DS
    # (S,) N largest sensor normal force from 0.2 s before to 0.3 s after each planned
    # touchdown (the schedule's impact window; it spans the weight transfer)
    window_peak_force: jax.Array
    slip_ref: jax.Array  # (S, 2) m sole xy shortly after each touchdown
    slip: jax.Array  # (S,) m sole xy drift from then until the foot lifts again
    foot_z_err: jax.Array  # (S,) m max |z_d* - z| of the landing foot in its impact window
    foot_zvel_err: jax.Array  # (S,) m/s max |z_d*' - z'| likewise (x_d* as HAC modifies it)
    final_com_speed: jax.Array  # () m/s
    qp_failures: jax.Array  # () ticks whose QP returned non-finite values (torque held)
    max_tilt: jax.Array  # () rad largest trunk tilt (pelvis or torso) while alive
    landings: Landings  # per-landing impact metrics from the first contact on


class Log(NamedTuple):
    """Decimated per-rollout logs (leading axis: samples)."""

    time: jax.Array
    qpos: jax.Array
    qvel: jax.Array
    com: jax.Array
    com_ref: jax.Array
    zmp: jax.Array
    zmp_ref: jax.Array
    sole_pos: jax.Array  # (2, 3)
    sole_vel: jax.Array  # (2, 6)
    foot_ref: jax.Array  # (2, 3)
    force: jax.Array  # (2, 3) ground reaction on each foot, world frame
    contact: jax.Array  # (2,) sensor says contact
    tau: jax.Array  # (nu,)
    qp_primal: jax.Array  # () QP primal residual
    qp_dual: jax.Array  # ()


def _support_distance(points: jax.Array, active: jax.Array, p: jax.Array) -> jax.Array:
    """Distance (m) of p outside the convex hull of the active points (0 inside).

    Fixed shape: every ordered pair (i, j) of active points is a hull edge when all
    active points lie left of it; p's distance outside is the largest violation over
    hull edges. Exact for a convex polygon, with no data-dependent shapes.
    """
    n = points.shape[0]
    a = points[:, None, :]
    b = points[None, :, :]
    e = b - a  # (n, n, 2)
    length = jnp.linalg.norm(e, axis=-1)
    nrm = jnp.stack([e[..., 1], -e[..., 0]], -1) / jnp.maximum(length, 1e-9)[..., None]
    # signed distance of each point to the right of edge (i, j)
    side = (
        jnp.einsum("ijk,mk->ijm", nrm, points)
        - jnp.einsum("ijk,ijk->ij", nrm, a[:, 0:1].repeat(n, 1))[..., None]
    )
    act = active.astype(bool)
    valid_edge = act[:, None] & act[None, :] & (length > 1e-6)
    all_left = jnp.all(jnp.where(act[None, None, :], side <= 1e-6, True), axis=-1)
    hull = valid_edge & all_left
    dp = jnp.einsum("ijk,k->ij", nrm, p) - jnp.einsum("ijk,ijk->ij", nrm, a[:, 0:1].repeat(n, 1))
    return jnp.max(jnp.where(hull, dp, 0.0)).clip(0.0)


def init_landings(n_swings: int, dtype) -> Landings:
    """Landings of a rollout before its first tick: no landing watched, no contact yet."""
    zs = jnp.zeros((n_swings,), dtype)
    none = jnp.asarray(-1, jnp.int32)
    return Landings(
        slot=none,
        prev_vz=jnp.zeros((), dtype),
        zmp_slot=none,
        contact_tick=jnp.full((n_swings,), -1.0, dtype),
        peak=zs,
        impulse=zs,
        vz_before=zs,
        vz_end=zs,
        zmp_excursion=zs,
    )


def init_metrics(n_swings: int, dtype) -> Metrics:
    z = jnp.zeros((), dtype)
    return Metrics(
        failure=jnp.zeros((), jnp.int32),
        failure_time=jnp.asarray(jnp.inf, dtype),
        com_err_sq=z,
        zmp_err_sq=z,
        zmp_ticks=z,
        zmp_outside=z,
        zmp_outside_max=z,
        ticks=z,
        landing_pos=jnp.zeros((n_swings, 3), dtype),
        window_peak_force=jnp.zeros((n_swings,), dtype),
        slip_ref=jnp.zeros((n_swings, 2), dtype),
        slip=jnp.zeros((n_swings,), dtype),
        foot_z_err=jnp.zeros((n_swings,), dtype),
        foot_zvel_err=jnp.zeros((n_swings,), dtype),
        final_com_speed=z,
        qp_failures=z,
        max_tilt=z,
        landings=init_landings(n_swings, dtype),
    )


def _scatter(arr, slot, value):
    """arr[slot] = value when slot >= 0 (fixed shape)."""
    ok = slot >= 0
    i = jnp.maximum(slot, 0)
    return arr.at[i].set(jnp.where(ok, value, arr[i]))


class LandingTracker:
    """Impact metrics of each landing, from the landing foot's first contact (section V).

    The planned impact window of `ctl.make_schedule` (0.2 s before to 0.3 s after the
    planned touchdown) spans the weight transfer, so its peak is about the robot's
    weight on every step. Here a landing's impact starts at its first contact: the
    first tick after the first half of its swing (`RolloutConfig.contact_search_phase`;
    earlier the sensor sees the lift-off) and before the next lift-off at which the
    landing foot's sensor normal force exceeds `RolloutConfig.ft_threshold`. Its window
    is [first contact, max(first contact + impact_window, planned touchdown)), so an
    early contact's spike before the planned touchdown counts. Over the window: the
    largest force, the impulse (rectangle rule over control ticks), and the sole's
    vertical velocity at its last tick (the jump is the one at the tick before the
    contact minus that). The ZMP excursion is the largest distance of the ZMP outside
    the support polygon over [first contact, first contact + landing_zmp_window).

    Pure JAX with fixed shapes: a few scalars per swing slot, written with `_scatter`.
    """

    def __init__(self, swing_foot_id, rcfg: RolloutConfig, dt: float):
        ids = np.asarray(swing_foot_id, int)
        self.foot = jnp.asarray(ids if ids.size else np.zeros(1, int))
        self.threshold = float(rcfg.ft_threshold)
        self.dt = float(dt)
        self.impact_ticks = float(round(rcfg.impact_window / dt))
        self.zmp_ticks = float(round(rcfg.landing_zmp_window / dt))
        self.search_phase = float(rcfg.contact_search_phase)

    def update(
        self, lm: Landings, *, tick, ok, liftoff, swing_foot, swing_phase, force_z, sole_vz,
        zmp_out,
    ) -> Landings:  # fmt: skip
        """Landings after one control tick.

        tick: the tick's index; ok: the robot is alive and not failing now; liftoff (2,),
        swing_foot, swing_phase: the schedule row's; force_z (2,): each foot's sensor
        normal force (N); sole_vz (2,): each sole's z velocity (m/s); zmp_out: the ZMP's
        distance outside the support polygon now (m, 0 without a measurable ZMP).
        """
        slot = lm.slot + jnp.any(liftoff).astype(lm.slot.dtype)
        i = jnp.maximum(slot, 0)
        k = self.foot[i]
        fz, vz = force_z[k], sole_vz[k]
        planned_swing = swing_foot == k
        found = lm.contact_tick[i] >= 0
        searching = (slot >= 0) & ~found & ~(planned_swing & (swing_phase < self.search_phase))
        hit = ok & searching & (fz > self.threshold)
        tc = jnp.where(hit, tick, lm.contact_tick[i])
        in_window = ok & (slot >= 0) & (found | hit)
        in_window = in_window & ((tick - tc < self.impact_ticks) | planned_swing)
        w = jnp.where(in_window, slot, -1)
        h = jnp.where(hit, slot, -1)
        contact_tick = _scatter(lm.contact_tick, h, tick)
        zmp_slot = jnp.where(hit, slot, lm.zmp_slot)
        j = jnp.maximum(zmp_slot, 0)
        in_zmp = ok & (zmp_slot >= 0) & (tick - contact_tick[j] < self.zmp_ticks)
        return Landings(
            slot=slot,
            prev_vz=vz,
            zmp_slot=zmp_slot,
            contact_tick=contact_tick,
            peak=_scatter(lm.peak, w, jnp.maximum(lm.peak[i], fz)),
            impulse=_scatter(lm.impulse, w, lm.impulse[i] + fz * self.dt),
            vz_before=_scatter(lm.vz_before, h, lm.prev_vz),
            vz_end=_scatter(lm.vz_end, w, vz),
            zmp_excursion=_scatter(
                lm.zmp_excursion,
                jnp.where(in_zmp, zmp_slot, -1),
                jnp.maximum(lm.zmp_excursion[j], zmp_out),
            ),
        )


def _tilt(rot):
    return jnp.arccos(jnp.clip(rot[2, 2], -1.0, 1.0))


def trunk_tilt(rs) -> jax.Array:
    """rad, the larger tilt from vertical of the pelvis and the torso."""
    return jnp.maximum(_tilt(rs.trunk_rot[0]), _tilt(rs.trunk_rot[1]))


class Walker(NamedTuple):
    """Everything static about a walking rollout, bundled for `make_simulate`."""

    m: mjx.Model
    idx: RobotIndex
    wcfg: wbc.WBCConfig
    sp: ctl.SwingParams
    rcfg: RolloutConfig
    swing_foot_id: np.ndarray


class Monitor:
    """Verdict checks, metrics and log samples of one robot, shared by both paths.

    Pure JAX on a `RobotState`, so the MJX rollout and the MuJoCo C reference path
    (which calls it jitted once per tick) compute exactly the same numbers.
    """

    def __init__(
        self, idx: RobotIndex, rcfg: RolloutConfig, swing_foot_id: np.ndarray,
        dt: float = gait_lib.GaitConfig.dt,
    ):  # fmt: skip
        """dt: the control period (s), `SwingParams.dt` of the walk."""
        self.idx, self.rcfg = idx, rcfg
        # A dummy slot keeps shapes non-empty for a plan without steps; it never fires.
        ids = np.asarray(swing_foot_id, int)
        self.swing_foot_id = jnp.asarray(ids if ids.size else np.zeros(1, int))
        self.n_slots = max(1, ids.size)
        self.landings = LandingTracker(ids, rcfg, dt)
        self.min_h = rcfg.min_height_fraction * idx.pelvis_height_home
        self.max_tilt = float(np.deg2rad(rcfg.max_tilt_deg))

    def failure_code(self, rs, finite_next) -> jax.Array:
        """0 if the robot is fine, else the code of the first failure mode that holds."""
        pelvis_z = rs.qpos[2]  # the floating base is the pelvis
        tilt = trunk_tilt(rs)
        code = jnp.where(rs.floor_contact, _F_BODY, 0)
        code = jnp.where(tilt > self.max_tilt, _F_TILT, code)
        code = jnp.where(pelvis_z < self.min_h, _F_FELL, code)
        return jnp.where(~finite_next, _F_NAN, code).astype(jnp.int32)

    def finite(self, qpos, qvel) -> jax.Array:
        ok = jnp.all(jnp.isfinite(qpos)) & jnp.all(jnp.isfinite(qvel))
        return ok & (jnp.max(jnp.abs(qvel)) < self.rcfg.max_qvel)

    def update(self, met: Metrics, rs, row: ctl.Schedule, code, refs, tau, primal, dual, qp_ok):
        """(metrics, ok, log sample) after one tick; ok = alive and not failing now."""
        rcfg = self.rcfg
        dtype = rs.com.dtype
        alive = met.failure == 0
        new_fail = alive & (code > 0)
        ok = alive & ~new_fail
        f, t = ctl.foot_wrench_world(rs, rcfg.ft_sign)
        contact = f[:, 2] > rcfg.ft_threshold
        # The ZMP's plane: the ground where the soles touch it (tangential forces make the
        # ZMP depend on this height; a sphere bottom along a pitched sole is below it).
        cz = rs.corner_contact_pos[..., 2]
        z0 = jnp.where(
            rs.corner_contact.any(),
            jnp.min(jnp.where(rs.corner_contact, cz, jnp.inf)),
            jnp.min(rs.corner_pos[..., 2]),
        )
        foot = (self.idx.foot_mass, rs.foot_com, rs.foot_acc, rs.foot_angmom_rate)
        zmp = ctl.zmp_from_wrenches(f, t, rs.ft_pos, z0, rcfg.ft_threshold, foot=foot)
        aw = ok.astype(dtype)
        zw = aw * contact.any().astype(dtype)
        com_e = row.com_pos[:2] - rs.com[:2]
        zmp_e = row.zmp - zmp
        # Support polygon: the sole corners that really touch the ground.
        pts = rs.corner_contact_pos[..., :2].reshape(-1, 2)
        out_d = _support_distance(pts, rs.corner_contact.reshape(-1), zmp)
        # Landing bookkeeping per swing slot.
        foot_of = lambda s: self.swing_foot_id[jnp.maximum(s, 0)]  # noqa: E731
        land = jnp.where(ok, row.land_slot, -1)
        imp = jnp.where(ok, row.impact_slot, -1)
        s0 = jnp.where(ok, row.slip_start_slot, -1)
        s1 = jnp.where(ok, row.slip_end_slot, -1)
        fz = f[foot_of(imp), 2]
        kf = foot_of(imp)
        tracked = refs.foot_task[kf] > 0.5  # error of the pose task, while it is active
        z_err = jnp.where(tracked, jnp.abs(refs.foot_pos[kf, 2] - rs.sole_pos[kf, 2]), 0.0)
        zv_err = jnp.where(tracked, jnp.abs(refs.foot_vel[kf, 2] - rs.sole_vel[kf, 2]), 0.0)
        i_imp = jnp.maximum(imp, 0)
        slip_ref = _scatter(met.slip_ref, s0, rs.sole_pos[foot_of(s0), :2])
        drift = jnp.linalg.norm(rs.sole_pos[foot_of(s1), :2] - slip_ref[jnp.maximum(s1, 0)])
        met = Metrics(
            failure=jnp.where(new_fail, code, met.failure),
            failure_time=jnp.where(new_fail, rs.time, met.failure_time),
            com_err_sq=met.com_err_sq + aw * (com_e @ com_e),
            zmp_err_sq=met.zmp_err_sq + zw * (zmp_e @ zmp_e),
            zmp_ticks=met.zmp_ticks + zw,
            zmp_outside=met.zmp_outside + zw * (out_d > 0.0),
            zmp_outside_max=jnp.maximum(met.zmp_outside_max, zw * out_d),
            ticks=met.ticks + aw,
            landing_pos=_scatter(met.landing_pos, land, rs.sole_pos[foot_of(land)]),
            window_peak_force=_scatter(
                met.window_peak_force, imp, jnp.maximum(met.window_peak_force[i_imp], fz)
            ),
            slip_ref=slip_ref,
            slip=_scatter(met.slip, s1, drift),
            foot_z_err=_scatter(met.foot_z_err, imp, jnp.maximum(met.foot_z_err[i_imp], z_err)),
            foot_zvel_err=_scatter(
                met.foot_zvel_err, imp, jnp.maximum(met.foot_zvel_err[i_imp], zv_err)
            ),
            final_com_speed=jnp.where(ok, jnp.linalg.norm(rs.com_vel), met.final_com_speed),
            qp_failures=met.qp_failures + aw * (~qp_ok).astype(dtype),
            # the tick that fails counts: a tilt failure's value is above the criterion
            max_tilt=jnp.where(alive, jnp.maximum(met.max_tilt, trunk_tilt(rs)), met.max_tilt),
            landings=self.landings.update(
                met.landings,
                tick=met.ticks,
                ok=ok,
                liftoff=row.liftoff,
                swing_foot=row.swing_foot,
                swing_phase=row.swing_phase,
                force_z=f[:, 2],
                sole_vz=rs.sole_vel[:, 2],
                zmp_out=zw * out_d,
            ),
        )
        sample = Log(
            time=rs.time,
            qpos=rs.qpos,
            qvel=rs.qvel,
            com=rs.com,
            com_ref=row.com_pos,
            zmp=zmp,
            zmp_ref=row.zmp,
            sole_pos=rs.sole_pos,
            sole_vel=rs.sole_vel,
            foot_ref=refs.foot_pos,
            force=f,
            contact=contact,
            tau=tau,
            qp_primal=primal,
            qp_dual=dual,
        )
        return met, ok, sample


def physics_substeps(m: mjx.Model, d1: mjx.Data, ctrl: jax.Array, n: int):
    """n physics steps holding ``ctrl``, from and to the split state of `pre_control`.

    Returns the next split state and what the last step's sensors saw
    (`physics.readings`: the contact list its force/torque readings saw, or on Warp its
    sensor data): `pre_control` runs collision for the new state, so they are taken
    before that.
    """

    def step(carry, _):
        d = post_control(m, carry[0].replace(ctrl=ctrl))
        return (pre_control(m, d), physics.readings(d)), None

    return jax.lax.scan(step, (d1, physics.readings(d1)), None, length=n)[0]


def make_tick(m: mjx.Model, w: Walker):  # noqa: D103
    """One control tick for one robot: (carry, schedule row) -> (carry, log sample).

    The carry's data is split-stepped (`pre_control` done, as `split_initial` returns it)
    and comes with the contact list of the last physics step.
    """
    mon = Monitor(w.idx, w.rcfg, w.swing_foot_id, w.sp.dt)

    def tick(carry, row: ctl.Schedule):
        (d1, contact), st, met, vp = carry
        # The sensors' ZMP belongs to the last physics step (MuJoCo computes force/torque
        # in its acceleration stage), so the support polygon it is judged against is that
        # step's contact set, not the one pre_control found for the new state.
        # The named scopes only label the compiled ops (benchmarks/profile_scan.py sums
        # device time per part of the tick); they do not change the computation.
        with jax.named_scope("measure"):
            rs = measure_mjx(m, d1, w.idx, contact)
        rs_c = rs  # what the controller reads; the monitor judges the plant as it is
        if w.rcfg.perturbed:
            rs_c = perturb.controller_view(rs, m, d1, vp.pert, w.sp.dt)
            d1 = d1.replace(xfrc_applied=perturb.torso_wrench(m, d1, w.idx, vp.pert))
        with jax.named_scope("refs"):
            refs, st = ctl.walk_refs(w.sp, row, rs_c, st, vp)
        out = wbc.control(w.wcfg, w.idx, rs_c, refs, warm_start=st.warm, fallback_tau=st.tau)
        with jax.named_scope("physics"):
            tau = out.tau.astype(d1.qpos.dtype)
            nxt = physics_substeps(m, d1, tau, w.rcfg.physics_per_control)
        st = st._replace(warm=out.solution, tau=out.tau)
        with jax.named_scope("monitor"):
            code = mon.failure_code(rs, mon.finite(nxt[0].qpos, nxt[0].qvel))
            sol = out.solution
            met, ok, sample = mon.update(
                met, rs, row, code, refs, out.tau, sol.primal_residual, sol.dual_residual, out.ok
            )
            # Freeze a failed rollout in its last valid state: nothing it does afterwards
            # can reach the metrics or, through NaN, anything else.
            kept = physics.keep(ok, nxt, (d1, contact))
        return (kept, st, met, vp), sample

    return tick


def split_initial(m: mjx.Model, d0: mjx.Data):
    """The carry's physics part for `make_tick` from MJX data after `mj_forward`: the
    split state, and d0's own readings (what its sensors saw)."""
    return pre_control(m, d0), physics.readings(d0)


def initial_data(m_c: mujoco.MjModel, qpos=None, qvel=None) -> mujoco.MjData:
    """MuJoCo data at `home`, optionally with a perturbed qpos/qvel, after mj_forward."""
    d = mujoco.MjData(m_c)
    key = mujoco.mj_name2id(m_c, mujoco.mjtObj.mjOBJ_KEY, "home")
    mujoco.mj_resetDataKeyframe(m_c, d, key)
    if qpos is not None:
        d.qpos[:] = qpos
    if qvel is not None:
        d.qvel[:] = qvel
    mujoco.mj_forward(m_c, d)
    return d


def _pad_rows(sched: ctl.Schedule, multiple: int) -> ctl.Schedule:
    """Pad the schedule with its last row to a multiple of the log period."""
    T = sched.com_pos.shape[0]
    extra = (-T) % multiple
    if extra == 0:
        return sched

    def pad(a):
        last = np.repeat(a[-1:], extra, axis=0)
        if a.dtype.kind == "i" and a.ndim == 1:
            last = np.full_like(last, -1)  # no swing, and slots never fire in the padding
        return np.concatenate([a, last])

    return ctl.Schedule(*[pad(np.asarray(a)) for a in sched])


def pad_schedule(w: Walker, schedule: ctl.Schedule) -> ctl.Schedule:
    """The schedule padded to whole log periods, as `make_simulate`'s function wants it."""
    return _pad_rows(schedule, _log_period(w, schedule.com_pos.shape[0]))


def _log_period(w: Walker, T: int) -> int:
    return w.rcfg.log_every if w.rcfg.log_every > 0 else T


def make_simulate(w: Walker):
    """A function (m, d0, schedule) -> (Metrics, Log, final data) for one robot.

    The final data is split-stepped: `pre_control` has run on it.

    jit it, and vmap it over d0 (and over m for per-rollout terrains). `m` and the
    schedule are arguments, not constants, so one compiled program serves every
    terrain and every plan of the same length; give it `pad_schedule(w, schedule)`.
    The log has one sample every `rcfg.log_every` control ticks; with log_every = 0 it
    holds only the last tick.
    """
    mon = Monitor(w.idx, w.rcfg, w.swing_foot_id, w.sp.dt)

    def simulate(m: mjx.Model, d0: mjx.Data, sched: ctl.Schedule, vp: ctl.VariantParams):
        T = sched.com_pos.shape[0]
        every = _log_period(w, T)
        if T % every:
            raise ValueError(f"schedule length {T} is not a multiple of {every}: use pad_schedule")
        tick = make_tick(m, w)
        dtype = d0.qpos.dtype
        xs = jax.tree_util.tree_map(
            lambda a: jnp.asarray(a, dtype if jnp.asarray(a).dtype.kind == "f" else None), sched
        )
        vp = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype), vp)
        row0 = jax.tree_util.tree_map(lambda a: a[0], xs)
        phys = split_initial(m, d0)
        # (Warp's step1 zeroed the sensor data: the readings come from d0)
        rs = measure_mjx(m, phys[0], w.idx, phys[1] if physics.is_warp(m) else None)
        st = ctl.initial_ctrl_state(rs)
        refs, _ = ctl.walk_refs(w.sp, row0, rs, st, vp)
        # A well-converged cold solve seeds the warm start of the first tick.
        warm = wbc.cold_solution(w.wcfg, w.idx, rs, refs, COLD_ITERATIONS)
        st = st._replace(warm=warm)
        met = init_metrics(mon.n_slots, dtype)
        xs = jax.tree_util.tree_map(lambda a: a.reshape((T // every, every) + a.shape[1:]), xs)
        # The tick index: unbatched under the batch's vmap, so the progress report below
        # stays one conditional host call per simulated second, not a per-rollout select.
        ticks = jnp.arange(T, dtype=jnp.int32).reshape(T // every, every)

        carry0 = (phys, st, met, vp)
        # The inner scan carries the newest sample instead of stacking one per tick and
        # keeping the last: a stacked output is stored, 490 bytes per tick and rollout,
        # which for a 19.5 s walk (log_every = 0: one period of 19,500 ticks) is about
        # 9.5 MB a rollout; Table II's 8,000 rollouts asked an H100 for 69 GiB.
        sample0 = jax.tree_util.tree_map(
            lambda s: jnp.zeros(s.shape, s.dtype), jax.eval_shape(tick, carry0, row0)[1]
        )

        def inner(carry, x):
            i, row = x
            carry, sample = tick(carry[0], row)
            if w.rcfg.progress:
                phys, st_, met_, vp_ = carry
                z = progress.report(i, sample.time, met_.failure != 0)
                # an exact zero that keeps the host call in the program (sim.progress)
                met_ = met_._replace(ticks=met_.ticks + z.astype(met_.ticks.dtype))
                carry = (phys, st_, met_, vp_)
            return (carry, sample), None

        def outer(carry, chunk):
            (carry, sample), _ = jax.lax.scan(inner, (carry, sample0), chunk)
            return carry, sample

        ((d, _), st, met, _), log = jax.lax.scan(outer, carry0, (ticks, xs))
        return met, log, d

    return simulate


def _none_if_nan(x) -> float | None:
    return None if not np.isfinite(x) else float(x)


def landing_summary(met, plan, steps: int) -> dict:
    """Per-landing impact metrics of one rollout (`LandingTracker`) and their worst case.

    Lists hold one value per planned landing (None where the foot made no contact);
    the per-rollout values are the largest over landings (the contact-time error of
    largest magnitude, with its sign) and None without any contact. ``failed_landing``
    (1-based) is the landing whose swing or following double support holds the
    failure, the one after the ``steps`` completed ones; 0 without a failure in one.
    """
    lm = met.landings
    n = plan.n_swings
    dt = float(plan.config.dt)
    hit = np.asarray(lm.contact_tick[:n]) >= 0
    touchdown = np.round(np.asarray(plan.swing_end_time) / dt)
    err = np.where(hit, (np.asarray(lm.contact_tick[:n]) - touchdown) * dt, np.nan)
    per = {
        "first_contact_time_error_s": err,
        "impact_peak_force_n": np.where(hit, lm.peak[:n], np.nan),
        "impact_impulse_ns": np.where(hit, lm.impulse[:n], np.nan),
        "impact_velocity_jump_mps": np.where(hit, np.abs(lm.vz_before[:n] - lm.vz_end[:n]), np.nan),
        "zmp_excursion_after_landing_m": np.where(hit, lm.zmp_excursion[:n], np.nan),
    }
    out = {"landings": {k: [_none_if_nan(x) for x in v] for k, v in per.items()}}
    for k, v in per.items():
        if not hit.any():
            out[k] = None
        elif k == "first_contact_time_error_s":
            out[k] = float(v[hit][np.argmax(np.abs(v[hit]))])
        else:
            out[k] = float(v[hit].max())
    t_fail = float(met.failure_time)
    started = n > 0 and t_fail >= float(plan.swing_start_time[0])
    out["failed_landing"] = steps + 1 if int(met.failure) and started and steps < n else 0
    return out


def summarize(met, plan, rcfg: RolloutConfig) -> dict:
    """Verdict and metrics of one rollout (numpy / Python values, JSON-ready).

    Success: no failure, every planned step completed, standing still at the end.
    """
    met = jax.tree_util.tree_map(np.asarray, met)
    n = plan.n_swings
    failure = int(met.failure)
    t_fail = float(met.failure_time)
    ends = np.asarray(plan.swing_end_time) + plan.config.double_support
    steps = int(np.sum(ends <= t_fail)) if failure else n
    mode = FAILURE_MODES[failure - 1] if failure else None
    still = float(met.final_com_speed) < rcfg.still_speed
    if mode is None and not still:
        mode = "not_still"
    err = np.linalg.norm(met.landing_pos[:n, :2] - plan.swing_target[:n, :2], axis=1)
    done = np.arange(n) < steps
    ticks = max(float(met.ticks), 1.0)
    zt = max(float(met.zmp_ticks), 1.0)
    return {
        "success": mode is None,
        "failure_mode": mode,
        "failure_time_s": t_fail if failure else None,
        "steps_planned": n,
        "steps_completed": steps,
        "foot_placement_error_m": [float(e) for e in err[done]],
        "foot_placement_error_max_m": float(err[done].max()) if done.any() else 0.0,
        "com_tracking_rms_m": float(np.sqrt(met.com_err_sq / ticks)),
        "zmp_tracking_rms_m": float(np.sqrt(met.zmp_err_sq / zt)),
        "zmp_outside_support_ticks": int(met.zmp_outside),
        "zmp_outside_support_max_m": float(met.zmp_outside_max),
        # largest sensor force from 0.2 s before to 0.3 s after each planned touchdown
        "window_peak_force_n": [float(f) for f in met.window_peak_force[:n]],
        **landing_summary(met, plan, steps),
        "slip_max_m": float(met.slip[:n][done].max()) if done.any() else 0.0,
        "foot_z_error_m": float(met.foot_z_err[:n].max()) if n else 0.0,
        "foot_z_vel_error_mps": float(met.foot_zvel_err[:n].max()) if n else 0.0,
        "final_com_speed_mps": float(met.final_com_speed),
        "qp_failures": int(met.qp_failures),
        "max_trunk_tilt_deg": float(np.rad2deg(met.max_tilt)),
    }
