"""Impact map of section III: normalized impulsive force at touchdown, eq. (6)-(10), Fig. 3.

For a rigid, infinitesimally short impact at one contact point with the ground normal
``n_C``, eq. (7)-(9) give the magnitude of the impulse ``Delta lambda = gamma n_C`` for a
unit approach speed::

    gamma = -(1 + e) (xdot / |xdot|)^T n_C / (n_C^T M_x^-1 n_C),   M_x^-1 = Phi M^-1 Phi^T

with ``Phi`` the (3, nv) translational Jacobian of the contact point and ``M`` the
floating-base joint-space inertia (armature included; the robot is free-floating, as in
the paper's formula: the stance contact is not added as a constraint. Welding the stance
sole changes the effective mass of this model by < 0.1 %, see `effective_mass_mujoco`).
``1 / (n^T M_x^-1 n)`` is the effective mass ``m_eff`` of the point along the normal; with
a vertical approach (``xdot = -n``) ``gamma = (1 + e) m_eff``.

Definitions used here (all lengths m, angles rad unless a name says ``_deg``):

* Touchdown configuration (`touchdown_configuration`): single support on the stance
  foot, sole centre at ``(0, +-0.09, 0)``, flat, yaw 0 (the home keyframe's lateral foot
  placement, 0.18 m between the feet). The swing foot lands ``stride`` ahead: its heel
  contact point (below) is where the heel of the flat footstep at ``x = stride`` would
  be, ``x = stride - heel_offset`` (``heel_offset`` = sole centre to heel spheres along
  the foot x, 0.11 m for this model, read from the model), ``y = -+0.09``, ``z = 0``;
  the foot is pitched toe-up by the heel-strike angle (sole pitch about +y is
  ``-angle``, the `gait` sign), i.e. rotated about the heel line, the heel spheres just
  touching the floor. The CoM is where the project's walking pattern (`gait.plan`, ZMP
  preview control of the cart-table model, `GaitConfig` defaults with
  ``step_length = stride``) puts it at the touchdown of a steady-state swing (the third
  swing), expressed relative to the stance foot: ``x = 0.297 stride`` ahead of the stance
  sole centre, 0.055 m inward of it, at the cart-table height ``com_height = 0.75``. The
  pelvis is upright (identity orientation); its position is solved so that the CoM is
  there. (The home pelvis height, CoM at 0.798 m, cannot reach a 0.4 m stride.) Trunk
  and arms stay at ``home``. The 12 leg joints and the pelvis position are solved by
  damped least squares on MuJoCo C: 6D tasks on both sole sites and the CoM (15 x 15).
* Contact point ``contact="heel"`` (default, the first point to touch for any angle >
  0): the midpoint of the two heel spheres' touching points, ``mean(centres) - r n_C``.
  At 0 deg all four spheres touch at once (a flat-foot, multi-point impact); the heel
  midpoint is kept there too, so the curves are continuous in the angle (its limit
  0+). ``contact="sole"``: the sole-centre site, the foot's task frame ``x_{t_k}``
  of eq. (4)-(6), which is what "task space dynamics of the foot" reads as literally.
  Both are attached to the swing foot body.
* Approach direction ``xdot / |xdot|``: the swing-foot reference of the project,
  `gait.swing_reference` from the steady-state lift-off footstep (``-stride`` behind
  the stance foot) to the landing footstep, evaluated at phase ``approach_phase``
  (default ``1 - 1e-4``), in float64. With the default ``landing_speed = 0`` the
  reference velocity vanishes like ``(1 - s)^2`` at touchdown, so this is its limiting
  direction (bias ~1e-4); the pitch has reached its final value at phase 0.8, so every
  point of the foot (heel or sole centre) has this velocity: direction ``~(30 dx, 0,
  -192 h)`` (``dx = 2 stride``, ``h`` = swing height), independent of the angle, so
  ``-dir . n_C`` = 1.00, 0.85, 0.62, 0.47, 0.37 for strides 0, 0.1, ..., 0.4 m. The
  vertical approach ``xdot = -n_C`` gives ``gamma = (1 + e) m_eff`` (`impact_map`
  column ``gamma_vertical``).

Finding for this model (reported, not forced): at the heel contact point gamma (and
m_eff) INCREASES with the heel-strike angle for every stride (about +13 % at 0 m to
+28 % at 0.4 m from 0 to 18 deg), opposite to the paper's Fig. 3; at the sole centre it
DECREASES (about -20 % to -29 %). The leg posture alone lowers the effective mass (the
ankle's m_eff drops with the angle, the swing knee bends more because the pitched foot
raises the ankle), but at the heel the horizontal lever from the ankle axis to the heel
shrinks as the foot pitches toe-up (0.080 m -> 0.054 m at 18 deg: the heel swings
under the ankle), so the ankle rotation lets the heel move down less and m_eff grows.
At the sole centre (0.03 m in front of the ankle) the lever grows (0.030 -> 0.053 m)
and both effects lower m_eff. See `impact_map` columns ``heel_lever_m``,
``effective_mass_ankle_kg`` and ``swing_knee_rad``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx
from mujoco.mjx._src import smooth as mjx_smooth
from mujoco.mjx._src import support as mjx_support

from mjx_landing.control import gait
from mjx_landing.plant import model as model_lib

__all__ = [
    "ContactSpec",
    "ImpactResult",
    "NORMAL",
    "Touchdown",
    "approach_direction",
    "contact_spec",
    "effective_mass_mujoco",
    "impact_map",
    "impulse_gamma_mjx",
    "impulse_gamma_mujoco",
    "plot_impact_map",
    "touchdown",
    "touchdown_configuration",
    "write_fig3",
]

NORMAL = np.array([0.0, 0.0, 1.0])
"""Ground normal n_C of the flat floor."""
APPROACH_PHASE = 1.0 - 1e-4
"""Swing phase at which the approach direction is read (see the module docstring)."""
IK_TOL = 1e-11
"""m and rad, max abs task error at which the touchdown IK stops."""
_IK_MAX_ITER = 200
_IK_DAMPING = 1e-6  # DLS damping lambda; tiny: the 15 x 15 problem is square and regular
_IK_MAX_STEP = 0.2  # rad (and m): step clipped to this infinity norm far from the solution
_SIDES = model_lib.SIDES


def _oid(m: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(m, kind, name)
    if i < 0:
        raise ValueError(f"the model has no {kind.name[6:].lower()} named {name!r}")
    return int(i)


def _other(side: str) -> str:
    if side not in _SIDES:
        raise ValueError(f"swing must be one of {_SIDES}, got {side!r}")
    return _SIDES[1 - _SIDES.index(side)]


def _ry(angle: float) -> np.ndarray:
    """Rotation about +y (positive moves the foot's toe (+x) down)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _pitch_of(R: np.ndarray) -> float:
    """Pitch of a frame that is a pure rotation about +y."""
    return math.atan2(R[0, 2], R[0, 0])


# ----------------------------------------------------------------------------- contact


class ContactSpec(NamedTuple):
    """A contact point of one body: ``xpos[body] + xmat[body] @ local + offset * n_C``."""

    body: int
    """Body id the point is attached to (for Phi)."""
    local: np.ndarray
    """(3,) m, the point (before the offset) in the body frame."""
    offset: float
    """m, shift along the ground normal in world (``-r`` for a sphere's touching point)."""
    name: str
    """'heel' or 'sole'."""


def contact_spec(m: mujoco.MjModel, contact: str = "heel", swing: str = "right") -> ContactSpec:
    """The swing foot's contact point: 'heel' (heel spheres' touching midpoint) or 'sole'."""
    _other(swing)
    body = _oid(m, mujoco.mjtObj.mjOBJ_BODY, f"{swing}_foot")
    if contact == "heel":
        gids = [_oid(m, mujoco.mjtObj.mjOBJ_GEOM, f"{swing}_{c}") for c in ("heel_l", "heel_r")]
        if any(m.geom_bodyid[g] != body for g in gids):
            raise ValueError("heel spheres must be geoms of the foot body")
        radius = m.geom_size[gids, 0]
        if np.ptp(radius) > 0:
            raise ValueError("the two heel spheres must have the same radius")
        local = m.geom_pos[gids].mean(axis=0).copy()
        return ContactSpec(body, local, -float(radius[0]), "heel")
    if contact == "sole":
        sid = _oid(m, mujoco.mjtObj.mjOBJ_SITE, f"{swing}_sole")
        if m.site_bodyid[sid] != body:
            raise ValueError("the sole site must belong to the foot body")
        return ContactSpec(body, m.site_pos[sid].copy(), 0.0, "sole")
    raise ValueError(f"contact must be 'heel' or 'sole', got {contact!r}")


def _point_c(d: mujoco.MjData, spec: ContactSpec, normal: np.ndarray) -> np.ndarray:
    R = d.xmat[spec.body].reshape(3, 3)
    return d.xpos[spec.body] + R @ spec.local + spec.offset * normal


def _heel_in_sole_frame(m: mujoco.MjModel, swing: str) -> tuple[np.ndarray, float]:
    """Heel spheres' mean centre in the sole-site frame (3,), and their radius."""
    heel = contact_spec(m, "heel", swing)
    sid = _oid(m, mujoco.mjtObj.mjOBJ_SITE, f"{swing}_sole")
    Rs = np.zeros(9)
    mujoco.mju_quat2Mat(Rs, m.site_quat[sid])
    rel = Rs.reshape(3, 3).T @ (heel.local - m.site_pos[sid])
    return rel, -heel.offset


# ----------------------------------------------------------------------------- MuJoCo C


def _minv_c(m: mujoco.MjModel, d: mujoco.MjData, A: np.ndarray) -> np.ndarray:
    """M^-1 A^T for A (k, nv), via the factorization (mj_solveM); returns (k, nv)."""
    A = np.ascontiguousarray(A, dtype=np.float64)
    X = np.zeros_like(A)
    mujoco.mj_solveM(m, d, X, A)
    return X


def _prepare_c(m: mujoco.MjModel, qpos: np.ndarray) -> mujoco.MjData:
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    # Position stage: kinematics, com_pos, crb, factor_m (M and its LDL factor).
    mujoco.mj_fwdPosition(m, d)
    return d


def effective_mass_mujoco(
    m: mujoco.MjModel,
    qpos: np.ndarray,
    point: np.ndarray,
    body: int,
    normal: np.ndarray = NORMAL,
    *,
    stance_site: int | None = None,
) -> tuple[float, np.ndarray]:
    """``(1 / (n^T M_x^-1 n), M_x^-1)`` of a world point attached to `body` (float64).

    ``M_x^-1 = Phi M^-1 Phi^T`` with Phi from ``mj_jac`` and M^-1 Phi^T from
    ``mj_solveM``. With `stance_site`, the 6D frame of that site is held fixed (welded
    stance foot): ``M^-1`` is replaced by the constrained ``M^-1 - M^-1 J^T (J M^-1
    J^T)^-1 J M^-1`` (an analysis option; the paper's formula is the free one).
    """
    d = _prepare_c(m, qpos)
    n = np.asarray(normal, dtype=np.float64)
    jacp = np.zeros((3, m.nv))
    mujoco.mj_jac(m, d, jacp, None, np.asarray(point, dtype=np.float64), int(body))
    minv_jt = _minv_c(m, d, jacp)  # rows: (M^-1 Phi^T)^T
    mx_inv = jacp @ minv_jt.T
    if stance_site is not None:
        js = np.zeros((6, m.nv))
        mujoco.mj_jacSite(m, d, js[:3], js[3:], int(stance_site))
        minv_js = _minv_c(m, d, js)  # (6, nv)
        A = js @ minv_js.T
        B = jacp @ minv_js.T  # (3, 6) = Phi M^-1 Js^T
        mx_inv = mx_inv - B @ np.linalg.solve(A, B.T)
    mx_inv = 0.5 * (mx_inv + mx_inv.T)
    return 1.0 / float(n @ mx_inv @ n), mx_inv


def impulse_gamma_mujoco(
    m: mujoco.MjModel,
    qpos: np.ndarray,
    point_vel: np.ndarray,
    point: np.ndarray,
    body: int,
    normal: np.ndarray = NORMAL,
    e: float = 0.0,
) -> float:
    """Eq. (9) in float64 with MuJoCo C (the reference).

    qpos: (nq,); point_vel: (3,) pre-impact velocity of the contact point, any nonzero
    magnitude (only its direction enters); point: (3,) world position of the contact
    point, attached to `body`; normal: (3,) unit ground normal; e: restitution >= 0.
    """
    v = np.asarray(point_vel, dtype=np.float64)
    nrm = float(np.linalg.norm(v))
    if not nrm > 0:
        raise ValueError("point_vel must be nonzero (its direction is used)")
    if e < 0:
        raise ValueError(f"restitution e must be >= 0, got {e}")
    meff, _ = effective_mass_mujoco(m, qpos, point, body, normal)
    return -(1.0 + e) * float(v @ np.asarray(normal, dtype=np.float64)) / nrm * meff


# ----------------------------------------------------------------------------- MJX


class ImpactResult(NamedTuple):
    """Output of `impulse_gamma_mjx`: leading axis = configurations, then contact points."""

    gamma: jax.Array
    """(B, K) kg (N s per m/s of approach speed), eq. (9)."""
    effective_mass: jax.Array
    """(B, K) kg, 1 / (n^T M_x^-1 n)."""
    point: jax.Array
    """(B, K, 3) m, world contact points."""


def _gamma_one(mx, qpos, vel, body, local, offset, normal, e):
    d = mjx.make_data(mx).replace(qpos=qpos)
    d = mjx.kinematics(mx, d)
    d = mjx.com_pos(mx, d)
    d = mjx.crb(mx, d)
    d = mjx.factor_m(mx, d)
    cos = vel @ normal / jnp.linalg.norm(vel)

    def at(loc, off):
        point = d.xpos[body] + d.xmat[body] @ loc + off * normal
        jacp, _ = mjx_support.jac(mx, d, point, body)  # (nv, 3)
        u = jacp @ normal  # Phi^T n
        meff = 1.0 / (u @ mjx_smooth.solve_m(mx, d, u))  # 1 / (n^T Phi M^-1 Phi^T n)
        return ImpactResult(-(1.0 + e) * cos * meff, meff, point)

    return jax.vmap(at)(local, offset)


@functools.partial(jax.jit, static_argnames=("body",))
def _gamma_batch(mx, qpos, vel, body, local, offset, normal, e):
    f = jax.vmap(_gamma_one, in_axes=(None, 0, 0, None, None, None, None, None))
    return f(mx, qpos, vel, body, local, offset, normal, e)


def impulse_gamma_mjx(
    mx: mjx.Model,
    qpos,
    point_vel,
    specs: ContactSpec | Sequence[ContactSpec],
    normal=NORMAL,
    e: float = 0.0,
) -> ImpactResult:
    """Eq. (9) in JAX/MJX, jit-compiled and vmapped over configurations and points.

    mx: `mjx.put_model(m)`; qpos: (B, nq); point_vel: (B, 3) pre-impact velocity
    directions (any nonzero magnitude; the same for every point of a configuration:
    the foot translates at touchdown); specs: one `ContactSpec` or K of them, all on the
    same body (the points are functions of qpos); normal: (3,); e: restitution >= 0.
    Returns arrays of shape (B, K) (K = 1 for a single spec). Runs in the default float
    dtype: float32, or float64 under ``jax.enable_x64(True)`` with `mx` put there too.
    One XLA compilation per (B, K, dtype, body); it takes O(10 s) on a CPU.
    """
    if isinstance(specs, ContactSpec):
        specs = [specs]
    bodies = {int(s.body) for s in specs}
    if len(bodies) != 1:
        raise ValueError("all contact points of one call must be on the same body")
    dt = jnp.result_type(float)
    return _gamma_batch(
        mx,
        jnp.asarray(qpos, dt),
        jnp.asarray(point_vel, dt),
        bodies.pop(),
        jnp.asarray(np.stack([s.local for s in specs]), dt),
        jnp.asarray([s.offset for s in specs], dt),
        jnp.asarray(normal, dt),
        jnp.asarray(e, dt),
    )


# ----------------------------------------------------------------------------- touchdown


class Touchdown(NamedTuple):
    """A solved touchdown configuration (float64 numpy, world frame)."""

    qpos: np.ndarray
    """(nq,) the configuration."""
    heel_target: np.ndarray
    """(3,) m, target of the swing heel contact point (z = 0)."""
    swing_sole_pos: np.ndarray
    """(3,) m, target sole-centre position of the swing foot."""
    swing_pitch: float
    """rad, sole pitch of the swing foot, ``-heel_angle``."""
    stance_sole_pos: np.ndarray
    """(3,) m, stance sole centre (flat)."""
    com_target: np.ndarray
    """(3,) m, CoM the pelvis was placed for."""
    lift_off: np.ndarray
    """(3,) m, flat sole centre the swing started from (steady walking: -stride)."""
    landing: np.ndarray
    """(3,) m, flat landing footstep (sole centre) of the swing, ``x = stride``."""
    ik_error: float
    """max abs task error at exit (m / rad)."""
    ik_iterations: int


@functools.lru_cache(maxsize=64)
def _plan_touchdown(stride: float, swing: str, half_width: float, cfg: gait.GaitConfig):
    """CoM, lift-off and landing sole centres (3,) each at a steady touchdown.

    From `gait.plan` with ``step_length = stride`` and the feet ``+-half_width`` apart
    laterally: swing index 2 (the third) moves the `swing` foot from ``-stride`` to
    ``+stride`` relative to the stance foot; everything is shifted so that the stance
    sole centre is at x = 0.
    """
    c = dataclasses.replace(
        cfg, n_steps=4, step_length=float(stride), first_swing=swing, closing_step=False,
        style="HS",
    )  # fmt: skip
    p = gait.plan(c, np.array([0.0, half_width, 0.0]), np.array([0.0, -half_width, 0.0]))
    i = 2
    if p.swing_foot_id[i - 1] == p.swing_foot_id[i]:
        raise AssertionError("swings must alternate")  # pragma: no cover
    shift = np.array([p.swing_target[i - 1][0], 0.0, 0.0])  # stance footstep
    k = min(int(round(p.swing_end_time[i] / c.dt)), len(p.com_pos) - 1)
    return p.com_pos[k] - shift, p.swing_start[i] - shift, p.swing_target[i] - shift


def _rotvec(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).ravel())
    v = np.zeros(3)
    mujoco.mju_quat2Vel(v, q, 1.0)
    return v


def _solve_ik(m, q0, leg_dofs, leg_qadr, sites, targets, com_target, root_body):
    """Newton/DLS on [pelvis xyz, 12 leg joints] for two 6D site tasks + the CoM."""
    d = mujoco.MjData(m)
    q = q0.copy()
    free = int(m.body_jntadr[root_body])
    if m.jnt_type[free] != mujoco.mjtJoint.mjJNT_FREE:
        raise ValueError("the root body must carry a free joint")
    fq, fv = int(m.jnt_qposadr[free]), int(m.jnt_dofadr[free])
    n_unk = 3 + len(leg_dofs)
    cols = [fv, fv + 1, fv + 2, *leg_dofs]  # free joint linear dofs: world x, y, z
    err = np.inf
    for it in range(_IK_MAX_ITER):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        errs, jacs = [], []
        for s, (p, R) in zip(sites, targets, strict=True):
            jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
            mujoco.mj_jacSite(m, d, jp, jr, s)
            errs += [p - d.site_xpos[s], _rotvec(R @ d.site_xmat[s].reshape(3, 3).T)]
            jacs += [jp[:, cols], jr[:, cols]]
        jc = np.zeros((3, m.nv))
        mujoco.mj_jacSubtreeCom(m, d, jc, root_body)
        errs.append(com_target - d.subtree_com[root_body])
        jacs.append(jc[:, cols])
        e = np.concatenate(errs)
        J = np.vstack(jacs)
        err = float(np.abs(e).max())
        if err < IK_TOL:
            return q, err, it
        dx = J.T @ np.linalg.solve(J @ J.T + _IK_DAMPING**2 * np.eye(n_unk), e)
        dx *= min(1.0, _IK_MAX_STEP / max(float(np.abs(dx).max()), 1e-300))
        q[fq : fq + 3] += dx[:3]
        q[leg_qadr] += dx[3:]
    raise RuntimeError(
        f"touchdown IK did not converge (max task error {err:.2e} after {_IK_MAX_ITER} "
        "iterations): the target is probably out of the legs' reach"
    )


@functools.lru_cache(maxsize=512)
def _touchdown_cached(key_model: int, stride: float, angle: float, swing: str, cfg):
    m = _MODELS[key_model]
    stance = _other(swing)
    sid = {s: _oid(m, mujoco.mjtObj.mjOBJ_SITE, f"{s}_sole") for s in _SIDES}
    root = _oid(m, mujoco.mjtObj.mjOBJ_BODY, "pelvis")
    key = _oid(m, mujoco.mjtObj.mjOBJ_KEY, model_lib.HOME_KEY)
    home = m.key_qpos[key].copy()
    d = mujoco.MjData(m)
    d.qpos[:] = home
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    home_com_z = float(d.subtree_com[root, 2])
    y = {s: float(d.site_xpos[sid[s], 1]) for s in _SIDES}
    if abs(y["left"] + y["right"]) > 1e-9 or not y["left"] > 0:
        raise ValueError("expected the home soles symmetric about y = 0, left at +y")
    com, lift_off, landing = _plan_touchdown(stride, swing, y["left"], cfg)
    hc, r = _heel_in_sole_frame(m, swing)  # hc = (-heel_offset, 0, r)
    R = _ry(-angle)
    stance_pos = np.array([0.0, y[stance], 0.0])
    heel = np.array([landing[0] + hc[0], y[swing], 0.0])
    # touching point = sole + R hc - r n  =>  sole = heel + r n - R hc
    sole = heel + r * NORMAL - R @ hc

    legs = [
        mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{s}_{j}")
        for s in _SIDES
        for j in model_lib.LEG_JOINTS
    ]
    leg_dofs = [int(m.jnt_dofadr[j]) for j in legs]
    leg_qadr = np.array([int(m.jnt_qposadr[j]) for j in legs])
    fq = int(m.jnt_qposadr[m.body_jntadr[root]])
    q0 = home.copy()
    q0[fq : fq + 2] = com[:2]
    q0[fq + 2] = home[fq + 2] - (home_com_z - com[2])
    q0[fq + 3 : fq + 7] = (1.0, 0.0, 0.0, 0.0)
    q, err, it = _solve_ik(
        m,
        q0,
        leg_dofs,
        leg_qadr,
        [sid[stance], sid[swing]],
        [(stance_pos, np.eye(3)), (sole, R)],
        com,
        root,
    )
    rng = m.jnt_range[legs]
    qa = q[leg_qadr]
    if np.any(qa < rng[:, 0] - 1e-9) or np.any(qa > rng[:, 1] + 1e-9):
        bad = [m.joint(j).name for j, v, (lo, hi) in zip(legs, qa, rng, strict=True)
               if not lo - 1e-9 <= v <= hi + 1e-9]  # fmt: skip
        raise RuntimeError(f"touchdown configuration violates joint limits of {bad}")
    if q[leg_qadr[list(model_lib.LEG_JOINTS).index("knee") :: 6]].min() <= 0:
        raise RuntimeError("touchdown configuration has a straight or hyperextended knee")
    arrays = [q, heel, sole, stance_pos, com.copy(), lift_off.copy(), landing.copy()]
    for a in arrays:
        a.setflags(write=False)  # cached: shared between callers
    q, heel, sole, stance_pos, com, lift_off, landing = arrays
    return Touchdown(q, heel, sole, -angle, stance_pos, com, lift_off, landing, err, it)


_MODELS: dict[int, mujoco.MjModel] = {}
"""Models seen by `touchdown`, by id (the strong reference keeps each id unique)."""


def touchdown(
    m: mujoco.MjModel,
    stride: float,
    heel_angle_rad: float,
    *,
    swing: str = "right",
    gait_config: gait.GaitConfig | None = None,
) -> Touchdown:
    """The touchdown configuration and its targets (cached per model, stride, angle).

    stride: m, >= 0, landing footstep ahead of the stance foot (`GaitConfig.step_length`);
    heel_angle_rad: >= 0, toe-up pitch of the swing foot; swing: 'right' | 'left'.
    Raises RuntimeError when the IK does not converge or breaks a joint limit. The
    returned arrays are read-only (shared by the cache).
    """
    if not stride >= 0:
        raise ValueError(f"stride must be >= 0 m, got {stride}")
    if not 0 <= heel_angle_rad < math.pi / 2:
        raise ValueError(f"heel_angle_rad must be in [0, pi/2), got {heel_angle_rad}")
    _other(swing)
    cfg = gait_config if gait_config is not None else gait.GaitConfig(style="HS")
    _MODELS.setdefault(id(m), m)
    return _touchdown_cached(id(m), float(stride), float(heel_angle_rad), swing, cfg)


def touchdown_configuration(
    m: mujoco.MjModel,
    stride: float,
    heel_angle_rad: float,
    *,
    swing: str = "right",
    gait_config: gait.GaitConfig | None = None,
) -> np.ndarray:
    """(nq,) qpos of `touchdown` (a copy)."""
    return touchdown(m, stride, heel_angle_rad, swing=swing, gait_config=gait_config).qpos.copy()


@jax.jit
def _swing_ref64(start, target, phase, duration, height, theta, heel_offset, v_land, reach):
    r = gait.swing_reference(
        start, target, phase, duration, swing_height=height, style_is_hs=True,
        heel_strike_angle=theta, foot_heel_offset=heel_offset, landing_speed=v_land,
        pitch_reach=reach,
    )  # fmt: skip
    return r.vel, r.pitch, r.pitch_vel


def approach_direction(
    m: mujoco.MjModel,
    td: Touchdown,
    contact: str = "heel",
    *,
    swing: str = "right",
    gait_config: gait.GaitConfig | None = None,
    approach_phase: float = APPROACH_PHASE,
) -> np.ndarray:
    """(3,) unit pre-impact velocity direction of the contact point, from the swing reference.

    `gait.swing_reference` (float64) from ``td.lift_off`` to the flat landing footstep,
    with the `gait_config` swing height, duration, pitch reach and landing speed, the
    model's heel offset, and the angle of `td`; the point's velocity is the sole's plus
    ``omega x (point - sole)`` (omega = pitch rate about +y, zero after the pitch reach).
    """
    cfg = gait_config if gait_config is not None else gait.GaitConfig(style="HS")
    if not 0.0 <= approach_phase <= 1.0:
        raise ValueError(f"approach_phase must be in [0, 1], got {approach_phase}")
    hc, _ = _heel_in_sole_frame(m, swing)
    args = (
        td.lift_off, td.landing, approach_phase, cfg.single_support, cfg.swing_height,
        -td.swing_pitch, -float(hc[0]), cfg.landing_speed, cfg.hs_pitch_reach,
    )  # fmt: skip
    with jax.enable_x64(True):
        out = _swing_ref64(*(jnp.asarray(a, jnp.float64) for a in args))
        vel, pitch, pitch_vel = (np.asarray(x, np.float64) for x in out)
    spec = contact_spec(m, contact, swing)
    sid = _oid(m, mujoco.mjtObj.mjOBJ_SITE, f"{swing}_sole")
    # point relative to the sole centre, in the sole frame (foot at the reference pitch)
    Rs = np.zeros(9)
    mujoco.mju_quat2Mat(Rs, m.site_quat[sid])
    rel = Rs.reshape(3, 3).T @ (spec.local - m.site_pos[sid])
    arm = _ry(float(pitch)) @ rel + spec.offset * NORMAL
    v = vel + np.cross(np.array([0.0, float(pitch_vel), 0.0]), arm)
    n = float(np.linalg.norm(v))
    if not n > 0:
        raise ValueError("the swing reference has zero velocity at approach_phase")
    return v / n


# ----------------------------------------------------------------------------- map


def impact_map(
    strides: Sequence[float],
    angles_deg: Sequence[float],
    e: float = 0.0,
    *,
    m: mujoco.MjModel | None = None,
    mx: mjx.Model | None = None,
    swing: str = "right",
    gait_config: gait.GaitConfig | None = None,
    approach_phase: float = APPROACH_PHASE,
    backend: str = "mjx",
):
    """Fig. 3: gamma over (stride, heel-strike angle), one row per pair.

    Configurations are solved with MuJoCo C (`touchdown`); gamma with MJX in one vmapped
    batch (``backend="mjx"``, default float dtype) or with the MuJoCo C reference
    (``"mujoco"``, float64). Columns: stride_m, heel_angle_deg, gamma (heel contact
    point, trajectory approach), gamma_vertical (heel, xdot = -n), effective_mass_kg
    (heel), approach_cos (-dir . n), gamma_sole / effective_mass_sole_kg (sole centre,
    trajectory approach), effective_mass_ankle_kg (ankle centre, foot body origin),
    contact ('heel': the point of gamma / effective_mass_kg), contact_x/y/z (that
    point), vel_dir_x/z, heel_lever_m (horizontal distance of the heel point behind the
    ankle axis), swing_knee_rad, pelvis_z, ik_error.
    """
    import pandas as pd

    if backend not in ("mjx", "mujoco"):
        raise ValueError(f"backend must be 'mjx' or 'mujoco', got {backend!r}")
    if e < 0:
        raise ValueError(f"restitution e must be >= 0, got {e}")
    m = model_lib.load_model() if m is None else m
    heel, sole = contact_spec(m, "heel", swing), contact_spec(m, "sole", swing)
    ankle = ContactSpec(heel.body, np.zeros(3), 0.0, "ankle")
    knee_adr = int(m.jnt_qposadr[_oid(m, mujoco.mjtObj.mjOBJ_JOINT, f"{swing}_knee")])
    rows, qs, vs = [], [], []
    for s in strides:
        for a in angles_deg:
            td = touchdown(m, float(s), math.radians(float(a)), swing=swing,
                           gait_config=gait_config)  # fmt: skip
            v = approach_direction(m, td, "heel", swing=swing, gait_config=gait_config,
                                   approach_phase=approach_phase)  # fmt: skip
            d = _prepare_c(m, td.qpos)
            p_heel = _point_c(d, heel, NORMAL)
            p_ankle = d.xpos[heel.body].copy()
            rows.append(
                dict(
                    stride_m=float(s),
                    heel_angle_deg=float(a),
                    approach_cos=float(-v @ NORMAL),
                    contact_x=p_heel[0],
                    contact_y=p_heel[1],
                    contact_z=p_heel[2],
                    vel_dir_x=v[0],
                    vel_dir_z=v[2],
                    heel_lever_m=float(p_ankle[0] - p_heel[0]),
                    swing_knee_rad=float(td.qpos[knee_adr]),
                    pelvis_z=float(td.qpos[2]),
                    ik_error=td.ik_error,
                )
            )
            qs.append(td.qpos)
            vs.append(v)
    Q, V = np.array(qs), np.array(vs)
    specs = (heel, sole, ankle)
    if backend == "mjx":
        out = impulse_gamma_mjx(mjx.put_model(m) if mx is None else mx, Q, V, specs, NORMAL, e)
        meff = np.asarray(out.effective_mass, np.float64)  # (B, 3)
    else:
        meff = np.empty((len(Q), len(specs)))
        for i, q in enumerate(Q):
            d = _prepare_c(m, q)
            for k, spec in enumerate(specs):
                p = _point_c(d, spec, NORMAL)
                meff[i, k] = effective_mass_mujoco(m, q, p, spec.body)[0]
    masses = {spec.name: meff[:, k] for k, spec in enumerate(specs)}
    df = pd.DataFrame(rows)
    df.insert(2, "contact", "heel")
    df["effective_mass_kg"] = masses["heel"]
    df["gamma"] = (1.0 + e) * df["approach_cos"] * df["effective_mass_kg"]
    df["gamma_vertical"] = (1.0 + e) * df["effective_mass_kg"]
    df["effective_mass_sole_kg"] = masses["sole"]
    df["gamma_sole"] = (1.0 + e) * df["approach_cos"] * df["effective_mass_sole_kg"]
    df["effective_mass_ankle_kg"] = masses["ankle"]
    first = ["stride_m", "heel_angle_deg", "gamma", "gamma_vertical", "effective_mass_kg"]
    return df[first + [c for c in df.columns if c not in first]]


def plot_impact_map(df, path) -> Path:
    """Fig. 3 style PNG: gamma vs heel-strike angle, one line per stride (matplotlib Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    panels = [
        ("gamma", "heel contact point, swing-reference approach"),
        ("gamma_vertical", "heel contact point, vertical approach (= m_eff)"),
        ("gamma_sole", "sole centre (foot task frame), swing-reference approach"),
    ]
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.6), constrained_layout=True)
    for ax, (col, title) in zip(axes, panels, strict=True):
        for s, g in df.groupby("stride_m"):
            g = g.sort_values("heel_angle_deg")
            ax.plot(g["heel_angle_deg"], g[col], "o-", ms=3, label=f"{s:.1f} m")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("heel strike angle (deg)")
        ax.set_ylabel("normalized impulsive force gamma (N s / (m/s))")
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, title="step stride", loc="outside right center", fontsize=9)
    fig.suptitle("Impact map, eq. (9), e = 0: gamma vs heel-strike angle per stride")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_fig3(
    out_dir,
    strides: Sequence[float] = (0.0, 0.1, 0.2, 0.3, 0.4),
    angles_deg: Sequence[float] = tuple(range(0, 19, 2)),
    e: float = 0.0,
    **kw,
) -> tuple[Path, Path]:
    """Write ``fig3_impact_map.png`` and ``fig3_impact_map.csv`` into `out_dir`."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    df = impact_map(strides, angles_deg, e, **kw)
    csv = out / "fig3_impact_map.csv"
    df.to_csv(csv, index=False, float_format="%.9g")
    png = plot_impact_map(df, out / "fig3_impact_map.png")
    return png, csv
