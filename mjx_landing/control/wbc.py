"""Momentum-based whole-body QP control (paper section II-A, eq. 1-4).

Decision variable z = (xi_ddot, beta): the generalized accelerations (nv) and the
friction-pyramid intensities of the sole contact points, lambda_k = U_k beta_k
(4 points x 4 edges per foot). One robot, pure JAX, every shape fixed: a foot that is
not in contact keeps its rows and columns, masked by weights and bounds.

Objective (2): ||A_ob z - b_ob||^2_W1 + ||z||^2_W2 with rows for
  - centroidal momentum rate: the contact wrench about the CoM equals m (c_ddot_des - g)
    and -K_L k_G (CoM tracking, angular momentum damping). The floating-base rows of (1)
    are constraints, so this is the momentum rate of the whole robot;
  - pelvis and torso orientation (upright, yaw 0);
  - swing-foot 6D pose with the PD reference (4);
  - joint posture; and W2 regularization.
Constraints: floating-base rows of (1); zero stance-foot acceleration; beta >= 0 and
beta = 0 on points not in contact (lb == ub == 0); joint limits as acceleration bounds;
optionally (`WBCConfig.torque_limits_in_qp`) the actuator torque limits as 2 nu rows.
Torque by (3), clipped to the actuator limits.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_landing.control import qp as qp_lib
from mjx_landing.control.config import WBCConfig
from mjx_landing.plant.robot import N_CORNERS, N_FEET, RobotIndex, RobotState

N_EDGES = 4  # friction pyramid edges per contact point
GRAVITY = 9.81  # m/s^2


class TaskRefs(NamedTuple):
    """Per-tick references and contact state for one robot (world frame)."""

    com_pos: jax.Array  # (3,) m
    com_vel: jax.Array  # (3,) m/s
    com_acc: jax.Array  # (3,) m/s^2
    foot_pos: jax.Array  # (2, 3) sole-centre position x_d* of eq. (4)
    foot_vel: jax.Array  # (2, 3)
    foot_acc: jax.Array  # (2, 3)
    foot_rot: jax.Array  # (2, 3, 3) desired sole orientation
    foot_angvel: jax.Array  # (2, 3)
    foot_angacc: jax.Array  # (2, 3)
    foot_task: jax.Array  # (2,) 1 where the foot pose task (4) is active
    stance: jax.Array  # (2,) 1 where the zero-acceleration constraint holds
    corner_active: jax.Array  # (2, 4) 1 where a contact point may carry force
    # () per-rollout factor of the swing-foot gains (VariantParams.swing_bandwidth)
    foot_bandwidth: jax.Array | float = 1.0
    # () per-rollout factor of the QP's friction coefficient (a perturbation, `Perturb`)
    friction_scale: jax.Array | float = 1.0


class QPOutput(NamedTuple):
    """Result of one control tick."""

    tau: jax.Array  # (nu,) N m, clipped to the actuator limits
    qdd: jax.Array  # (nv,) planned accelerations
    contact_force: jax.Array  # (2, 4, 3) N, planned forces at the contact points
    solution: qp_lib.Solution  # for the next tick's warm start (finite)
    ok: jax.Array  # () bool, the QP returned a finite solution


def _skew(v: jax.Array) -> jax.Array:
    x, y, z = v[0], v[1], v[2]
    o = jnp.zeros_like(x)
    return jnp.stack([jnp.stack([o, -z, y]), jnp.stack([z, o, -x]), jnp.stack([-y, x, o])])


def rotation_error(r_des: jax.Array, r: jax.Array) -> jax.Array:
    """World-frame rotation vector of R_des R^T (small-angle safe log map)."""
    e = r_des @ r.T
    w = 0.5 * jnp.array([e[2, 1] - e[1, 2], e[0, 2] - e[2, 0], e[1, 0] - e[0, 1]])
    s = jnp.linalg.norm(w)
    c = 0.5 * (jnp.trace(e) - 1.0)
    angle = jnp.arctan2(s, c)
    scale = jnp.where(s > 1e-6, angle / jnp.maximum(s, 1e-6), 1.0)
    return w * scale


def friction_basis(rot: jax.Array, mu: float) -> jax.Array:
    """(3, 4) pyramid edges n +- mu t1, n +- mu t2 in the sole frame `rot` (columns)."""
    t1, t2, n = rot[:, 0], rot[:, 1], rot[:, 2]
    return jnp.stack([n + mu * t1, n - mu * t1, n + mu * t2, n - mu * t2], axis=1)


def contact_maps(cfg: WBCConfig, rs: RobotState, mu_scale: jax.Array | float = 1.0):
    """Per-point bases U (2,4,3,4) and J^T U (nv, 32) for lambda = U beta; the pyramids'
    coefficient is ``cfg.friction`` times ``mu_scale`` (`TaskRefs.friction_scale`)."""
    unscaled = isinstance(mu_scale, float | int) and mu_scale == 1.0
    mu = cfg.friction if unscaled else cfg.friction * mu_scale
    U = jax.vmap(lambda r: friction_basis(r, mu))(rs.sole_rot)  # (2, 3, 4)
    U = jnp.broadcast_to(U[:, None], (N_FEET, N_CORNERS, 3, N_EDGES))
    JU = jnp.einsum("fcxv,fcxe->vfce", rs.corner_jac, U).reshape(rs.qvel.shape[0], -1)
    return U, JU


# Long (~100 lines): the QP (2) block by block in the paper's order (cost, equalities,
# torque rows, bounds), each block a few lines that read best side by side.
def build_qp(
    cfg: WBCConfig, idx: RobotIndex, rs: RobotState, ref: TaskRefs, maps=None
) -> qp_lib.QP:
    """The QP (2) over z = (qdd, beta) for one control tick (`maps`: `contact_maps`).

    The cost has no qdd-beta cross terms: task rows act on qdd, momentum rows on beta.
    Equalities E qdd - D beta = f: floating-base rows of (1), then zero stance-foot
    acceleration (rows of a foot not in stance are zero).
    """
    nv = rs.qvel.shape[0]
    nb = N_FEET * N_CORNERS * N_EDGES
    dtype = rs.M.dtype
    U, JU = contact_maps(cfg, rs, ref.friction_scale) if maps is None else maps

    # Centroidal momentum rate, in acceleration units (divided by the mass): rows on beta.
    m = idx.mass
    U_flat = U.reshape(N_FEET * N_CORNERS, 3, N_EDGES)
    r = (rs.corner_pos - rs.com).reshape(-1, 3)
    F_lin = jnp.concatenate(list(U_flat), axis=1) / m  # (3, nb)
    F_ang = jnp.concatenate([_skew(r[i]) @ U_flat[i] for i in range(r.shape[0])], axis=1) / m
    c_dd = (
        ref.com_acc + cfg.com_kp * (ref.com_pos - rs.com) + cfg.com_kd * (ref.com_vel - rs.com_vel)
    )
    g = jnp.array([0.0, 0.0, GRAVITY], dtype)
    rows_b = [
        (F_lin, c_dd + g, cfg.w_com),
        (F_ang, -cfg.angmom_kd * rs.angmom / m, cfg.w_angmom),
    ]
    # Rows on qdd. Pelvis and torso upright, facing +x.
    rows_q = []
    eye = jnp.eye(3, dtype=dtype)
    for b in range(rs.trunk_rot.shape[0]):
        a = cfg.trunk_kp * rotation_error(eye, rs.trunk_rot[b]) - cfg.trunk_kd * rs.trunk_angvel[b]
        rows_q.append((rs.trunk_jac[b], a - rs.trunk_jdot_qdot[b], cfg.w_trunk))
    # Swing foot, eq. (4): x_ddot_r = x_ddot_d + K_v (x_dot_d - x_dot) + K_p (x_d - x),
    # with the gains at bandwidth factor b: K_p b^2, K_v b (the damping ratio stays).
    b = cfg.swing_bandwidth * jnp.asarray(ref.foot_bandwidth, dtype)
    kp, kd = cfg.foot_kp * b * b, cfg.foot_kd * b
    kp_rot, kd_rot = cfg.foot_kp_rot * b * b, cfg.foot_kd_rot * b
    for k in range(N_FEET):
        a_lin = (
            ref.foot_acc[k]
            + kd * (ref.foot_vel[k] - rs.sole_vel[k, :3])
            + kp * (ref.foot_pos[k] - rs.sole_pos[k])
        )
        a_ang = (
            ref.foot_angacc[k]
            + kd_rot * (ref.foot_angvel[k] - rs.sole_vel[k, 3:])
            + kp_rot * rotation_error(ref.foot_rot[k], rs.sole_rot[k])
        )
        a = jnp.concatenate([a_lin, a_ang]) - rs.sole_jdot_qdot[k]
        rows_q.append((rs.sole_jac[k], a, cfg.w_foot * ref.foot_task[k]))
    # Posture of the hinges.
    jd, jq = idx.joint_dof, idx.joint_qpos
    sel = jnp.zeros((jd.size, nv), dtype).at[jnp.arange(jd.size), jd].set(1.0)
    q_home = jnp.asarray(idx.q_home[jq], dtype)
    a_post = cfg.posture_kp * (q_home - rs.qpos[jq]) - cfg.posture_kd * rs.qvel[jd]
    rows_q.append((sel, a_post, cfg.w_posture))

    def least_squares(rows, w_reg, n):
        A_ob = jnp.concatenate([r_[0] for r_ in rows])
        b_ob = jnp.concatenate([r_[1] for r_ in rows])
        w = jnp.concatenate([jnp.broadcast_to(r_[2], (r_[0].shape[0],)) for r_ in rows])
        P = A_ob.T @ (w[:, None] * A_ob) + w_reg * jnp.eye(n, dtype=dtype)
        return P, -A_ob.T @ (w * b_ob)

    P_q, q_q = least_squares(rows_q, cfg.w_reg_qdd, nv)
    P_b, q_b = least_squares(rows_b, cfg.w_reg_beta, nb)

    # Equalities: floating-base rows of (1), then zero stance-foot acceleration.
    s = jnp.repeat(ref.stance, 6)
    E = jnp.concatenate([rs.M[:6], s[:, None] * rs.sole_jac.reshape(N_FEET * 6, nv)])
    D = jnp.concatenate([JU[:6], jnp.zeros((N_FEET * 6, nb), dtype)])
    f_st = s * (-rs.sole_jdot_qdot.reshape(-1) - cfg.stance_kd * rs.sole_vel.reshape(-1))
    f = jnp.concatenate([-rs.h[:6], f_st])

    # Torque limits: tau = M_q qdd + h_q - (J^T U)_q beta within +-tau_max.
    G, h = jnp.zeros((0, nv + nb), dtype), jnp.zeros((0,), dtype)
    if cfg.torque_limits_in_qp:
        ad = jnp.asarray(idx.actuator_dof)
        T = jnp.concatenate([rs.M[ad], -JU[ad]], axis=1)
        tmax = jnp.asarray(idx.torque_limit, dtype)
        G = jnp.concatenate([T, -T])
        h = jnp.concatenate([tmax - rs.h[ad], tmax + rs.h[ad]])

    # Bounds: joint limits as accelerations over a short horizon; beta >= 0, or fixed 0.
    dt = cfg.joint_limit_horizon
    qj, qdj = rs.qpos[jq], rs.qvel[jd]
    lo = 2.0 * (jnp.asarray(idx.joint_range[:, 0], dtype) - qj - qdj * dt) / dt**2
    hi = 2.0 * (jnp.asarray(idx.joint_range[:, 1], dtype) - qj - qdj * dt) / dt**2
    lo = jnp.minimum(lo, hi)  # keep lb <= ub when a joint is already past its limit
    inf = jnp.asarray(jnp.inf, dtype)
    act = jnp.repeat(ref.corner_active.reshape(-1), N_EDGES)
    lb_q = jnp.full((nv,), -inf).at[jd].set(lo)
    ub_q = jnp.full((nv,), inf).at[jd].set(hi)
    zero = jnp.zeros((nv, nb), dtype)
    return qp_lib.QP(
        P=jnp.block([[P_q, zero], [zero.T, P_b]]),
        q=jnp.concatenate([q_q, q_b]),
        A=jnp.concatenate([E, -D], axis=1),
        b=f,
        G=G,
        h=h,
        lb=jnp.concatenate([lb_q, jnp.zeros((nb,), dtype)]),
        ub=jnp.concatenate([ub_q, jnp.where(act > 0, inf, 0.0)]),
    )


def torques(idx: RobotIndex, cfg: WBCConfig, rs: RobotState, z: jax.Array, maps=None):
    """Eq. (3): tau = M_q xi_ddot* + C_q xi_dot + g_q - J^T lambda*, clipped."""
    nv = rs.qvel.shape[0]
    qdd, beta = z[:nv], z[nv:]
    U, JU = contact_maps(cfg, rs) if maps is None else maps
    tau_full = rs.M @ qdd + rs.h - JU @ beta
    ad = jnp.asarray(idx.actuator_dof)
    tmax = jnp.asarray(idx.torque_limit, z.dtype)
    tau = jnp.clip(tau_full[ad], -tmax, tmax)
    f = jnp.einsum("fcxe,fce->fcx", U, beta.reshape(N_FEET, N_CORNERS, N_EDGES))
    return tau, qdd, f


def qp_settings(cfg: WBCConfig, nv: int) -> qp_lib.Settings:
    """The QP solver's settings for this controller config (``nv``: the qdd block size)."""
    return qp_lib.Settings(
        correctors=cfg.qp_correctors,
        unroll=cfg.qp_unroll,
        unrolled_gradient=cfg.qp_unrolled_gradient,
        split=nv if cfg.qp_split else 0,
        factor=cfg.qp_factor,
    )


def cold_solution(
    cfg: WBCConfig, idx: RobotIndex, rs: RobotState, ref: TaskRefs, iterations: int
) -> qp_lib.Solution:
    """A cold solve of this tick's QP, to seed the warm starts of the following ticks."""
    return qp_lib.solve(
        build_qp(cfg, idx, rs, ref),
        iterations=iterations,
        settings=qp_settings(cfg, rs.qvel.shape[0]),
    )


def control(
    cfg: WBCConfig,
    idx: RobotIndex,
    rs: RobotState,
    ref: TaskRefs,
    warm_start: qp_lib.Solution | None = None,
    fallback_tau: jax.Array | None = None,
) -> QPOutput:
    """One control tick: build (2), solve it with the unrolled solver, torque by (3).

    The QP can be infeasible when the robot is already falling (torque limits against
    the floating-base and stance rows); the solver then returns non-finite values. The
    tick then holds `fallback_tau` (the previous torque) and warm-starts the next tick
    from a zeroed solution, so one bad tick neither poisons the state nor the solver.
    """
    with jax.named_scope("build_qp"):  # labels for benchmarks/profile_scan.py
        maps = contact_maps(cfg, rs, ref.friction_scale)
        problem = build_qp(cfg, idx, rs, ref, maps)
    with jax.named_scope("qp_solve"):
        sol = qp_lib.solve(
            problem, iterations=cfg.qp_iterations, warm_start=warm_start,
            settings=qp_settings(cfg, rs.qvel.shape[0]),
        )  # fmt: skip
    with jax.named_scope("torques"):
        ok = jnp.all(jnp.isfinite(sol.x))
        sol = jax.tree_util.tree_map(lambda a: jnp.where(ok, a, jnp.zeros_like(a)), sol)
        tau, qdd, f = torques(idx, cfg, rs, sol.x, maps)
        if fallback_tau is not None:
            tau = jnp.where(ok, tau, fallback_tau.astype(tau.dtype))
    return QPOutput(tau=tau, qdd=qdd, contact_force=f, solution=sol, ok=ok)
