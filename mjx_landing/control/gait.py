"""Walking pattern of the paper's section V and the online swing-foot reference.

`plan` (numpy, offline, shared by the whole batch) lays out straight walking in +x:
``n_steps`` swings landing at ``x = x0 + step_length * k`` (k = 1..n_steps, alternating
feet, ``x0`` the initial mid-foot x), plus an optional closing swing that brings the
trailing foot alongside the last one, so 10 steps of 0.30 m move the CoM 3.0 m.

Timeline (``dt`` ticks, each phase a half-open interval ``[start, end)``)::

    [0, t_init)          double support; ZMP at the mid-foot, moving to the first
                         stance foot during the last ``init_shift_time``
    per swing i          single support ``single_support`` (one foot swinging, ZMP
                         on the stance sole centre), then double support
                         ``step_time - single_support`` (ZMP moves to the next stance
                         foot, or to the final mid-foot after the last swing)
    [.., + t_final)      double support standing; the CoM settles at the mid-foot

The CoM comes from ZMP preview control of the cart-table model (Kajita et al. 2003).

`swing_reference` / `heel_roll_reference` (pure JAX, for jit/vmap/grad) give the 6D
sole-centre reference online, starting from the foot's measured lift-off position.
Pitch is the rotation about +y (MuJoCo, right-handed): positive pitch moves the toe
DOWN, so a heel strike (toe up) is NEGATIVE pitch, ``-heel_strike_angle``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from mjx_landing.errors import InvalidConfig

GRAVITY = 9.81  # m/s^2, cart-table model
LEFT, RIGHT = 0, 1  # foot index, as everywhere in the package


@dataclass(frozen=True)
class GaitConfig:
    """Walking pattern parameters (lengths m, times s, angles deg)."""

    n_steps: int = 10  # swings of step_length, closing swing not counted
    step_length: float = 0.30
    step_time: float = 1.5  # single + double support of one step
    single_support: float = 1.2
    t_init: float = 1.0  # initial standing double support
    t_final: float = 2.0  # final standing double support
    init_shift_time: float = 0.3  # ZMP shift to the first stance foot, end of t_init
    first_swing: str = "right"  # 'right' | 'left'
    closing_step: bool = True  # extra swing bringing the trailing foot alongside
    com_height: float = 0.75  # cart-table height z_c
    swing_height: float = 0.05  # apex clearance above the higher of lift-off/target
    style: str = "FF"  # 'FF' flat foot | 'HS' heel strike
    heel_strike_angle_deg: float = 5.0  # HS toe-up angle at touchdown, 0..18
    heel_roll_time: float = 0.1  # HS roll heel-down -> flat, start of the following DS
    hs_pitch_reach: float = 0.8  # HS swing phase at which the full angle is reached
    foot_heel_offset: float = 0.08  # sole centre to heel contact line along foot x
    landing_speed: float = 0.0  # m/s downward reference speed at touchdown
    dt: float = 0.001  # control period
    preview_time: float = 1.6  # preview horizon
    preview_r: float = 1e-6  # jerk weight; ZMP error weight is 1

    @property
    def double_support(self) -> float:
        return self.step_time - self.single_support

    @property
    def n_swings(self) -> int:
        return self.n_steps + int(self.closing_step and self.n_steps > 0)

    @property
    def heel_strike_angle(self) -> float:
        """Rad; 0 for FF, so the heel-strike formulas reduce to flat foot."""
        return math.radians(self.heel_strike_angle_deg) if self.style == "HS" else 0.0

    def __post_init__(self):
        def fail(msg):
            raise InvalidConfig(msg)

        if self.style not in ("FF", "HS"):
            fail(f"style must be 'FF' or 'HS', got {self.style!r}.")
        if self.first_swing not in ("right", "left"):
            fail(f"first_swing must be 'right' or 'left', got {self.first_swing!r}.")
        if not isinstance(self.n_steps, int | np.integer) or self.n_steps < 0:
            fail(f"n_steps must be a non-negative integer, got {self.n_steps!r}.")
        if not 0.0 <= self.heel_strike_angle_deg <= 18.0:
            fail(f"heel_strike_angle_deg must be in [0, 18], got {self.heel_strike_angle_deg}.")
        for name in ("dt", "step_time", "single_support", "t_init", "t_final", "com_height",
                     "init_shift_time", "heel_roll_time", "preview_time", "preview_r"):  # fmt: skip
            if not getattr(self, name) > 0.0:
                fail(f"{name} must be positive, got {getattr(self, name)}.")
        for name in ("step_length", "swing_height", "foot_heel_offset", "landing_speed"):
            if not getattr(self, name) >= 0.0:
                fail(f"{name} must be non-negative, got {getattr(self, name)}.")
        if self.single_support >= self.step_time:
            fail(f"single_support ({self.single_support}) must be shorter than step_time.")
        if self.init_shift_time > self.t_init:
            fail(f"init_shift_time ({self.init_shift_time}) must not exceed t_init.")
        if self.heel_roll_time > self.double_support + 1e-12:
            fail(f"heel_roll_time ({self.heel_roll_time}) must fit in the double support.")
        if not 0.0 < self.hs_pitch_reach <= 1.0:
            fail(f"hs_pitch_reach must be in (0, 1], got {self.hs_pitch_reach}.")
        for name in ("single_support", "double_support", "t_init", "t_final",
                     "init_shift_time", "heel_roll_time"):  # fmt: skip
            n = getattr(self, name) / self.dt
            if abs(n - round(n)) > 1e-6:
                fail(f"{name} must be a whole number of control periods dt={self.dt}.")


class GaitPlan(NamedTuple):
    """Offline plan at the control rate; T ticks, K = n_swings + 2 footsteps.

    Feet are indexed 0 left, 1 right. All arrays are numpy (float64, int64 or bool).
    ``config`` is not an array: pick fields before handing the plan to jit.
    """

    time: np.ndarray
    """(T,) s, ``k * dt``."""
    com_pos: np.ndarray
    """(T, 3) m CoM reference; z = com_height."""
    com_vel: np.ndarray
    """(T, 3) m/s, preview-control state (z = 0)."""
    com_acc: np.ndarray
    """(T, 3) m/s^2, preview-control state (z = 0)."""
    zmp: np.ndarray
    """(T, 2) m designed ZMP reference (x, y), the preview controller's input."""
    zmp_planned: np.ndarray
    """(T, 2) m ZMP of the planned CoM, c - z_c/g c'' (dynamically consistent with it)."""
    stance: np.ndarray
    """(T, 2) bool, foot planned on the ground (both in double support)."""
    swing_foot: np.ndarray
    """(T,) int, swinging foot: -1 none, 0 left, 1 right."""
    swing_phase: np.ndarray
    """(T,) [0, 1) progress of the running swing (0 at lift-off); 0 when none."""
    swing_index: np.ndarray
    """(T,) int, running swing 0..n_swings-1, -1 when none."""
    roll_phase: np.ndarray
    """(T, 2) [0, 1] progress of the HS post-touchdown heel roll (1 = flat); FF: ones."""
    footstep_pos: np.ndarray
    """(K, 3) m sole-centre footsteps in order: initial left, initial right, landings."""
    footstep_foot: np.ndarray
    """(K,) int foot of each footstep."""
    footstep_time: np.ndarray
    """(K,) s touchdown time (0 for the two initial feet)."""
    swing_foot_id: np.ndarray
    """(n_swings,) int foot moved by each swing."""
    swing_start: np.ndarray
    """(n_swings, 3) m planned lift-off sole centre (the foot's previous footstep)."""
    swing_target: np.ndarray
    """(n_swings, 3) m planned (flat) landing sole centre."""
    swing_start_time: np.ndarray
    """(n_swings,) s lift-off time."""
    swing_end_time: np.ndarray
    """(n_swings,) s touchdown time."""
    swing_duration: float
    """s, single-support time."""
    roll_duration: float
    """s, HS heel-roll time."""
    foot_ref_pos: np.ndarray
    """(T, 2, 3) m nominal sole-centre reference on flat ground (planned lift-off)."""
    foot_ref_pitch: np.ndarray
    """(T, 2) rad nominal foot pitch (negative = toe up)."""
    config: Any
    """The `GaitConfig` it was made from."""

    @property
    def n_swings(self) -> int:
        return len(self.swing_target)


def _smoothstep(s):
    """Cubic 0 -> 1 on [0, 1] with zero end slopes; clipped outside."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def preview_gains(dt: float, com_height: float, horizon: float, r: float):
    """LQ preview servo of the cart-table model, cost sum (p - p_ref)^2 + r jerk^2.

    Returns ``(A, B, K, f)``: u_k = -K x_k + sum_j f[j] p_ref[k+1+j], x = (c, dc, ddc).
    The infinite tail of the preview gains is folded into the last one, which is
    exact for a reference held constant beyond the horizon; without it, truncation
    would leave a steady-state offset proportional to the absolute ZMP position.
    """
    A = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    B = np.array([[dt**3 / 6], [dt * dt / 2], [dt]])
    C = np.array([[1.0, 0.0, -com_height / GRAVITY]])
    P = scipy.linalg.solve_discrete_are(A, B, C.T @ C, np.array([[r]]))
    s = r + (B.T @ P @ B).item()
    K = (B.T @ P @ A) / s
    Acl_T = (A - B @ K).T
    n = max(1, round(horizon / dt))
    f = np.empty(n)
    v = C.T.copy()
    for j in range(n - 1):
        f[j] = (B.T @ v).item() / s
        v = Acl_T @ v
    f[n - 1] = (B.T @ np.linalg.solve(np.eye(3) - Acl_T, v)).item() / s
    return A, B, K[0], f


def _preview_com(zmp_ref, c0, cfg: GaitConfig):
    """Simulate preview control; zmp_ref (T, 2), c0 (2,) -> states (T, 3, 2)."""
    A, B, K, f = preview_gains(cfg.dt, cfg.com_height, cfg.preview_time, cfg.preview_r)
    T, n = len(zmp_ref), len(f)
    padded = np.concatenate([zmp_ref, np.repeat(zmp_ref[-1:], n + 1, axis=0)])
    # The feedforward does not depend on the state: one correlation per axis.
    ff = np.stack([np.correlate(padded[1:, i], f, mode="valid")[:T] for i in range(2)], 1)
    Acl, b = A - B @ K[None], B[:, 0]
    x = np.zeros((3, 2))
    x[0] = c0
    out = np.empty((T, 3, 2))
    for k in range(T):
        out[k] = x
        x = Acl @ x + np.outer(b, ff[k])
    return out


@jax.jit
def _nominal_swings(p0, p1, s, duration, height, hs, theta, d, v_land, reach):
    def one(p0, p1, s):
        r = swing_reference(
            p0, p1, s, duration, swing_height=height, style_is_hs=hs, heel_strike_angle=theta,
            foot_heel_offset=d, landing_speed=v_land, pitch_reach=reach,
        )  # fmt: skip
        return r.pos, r.pitch

    return jax.vmap(one)(p0, p1, s)


@jax.jit
def _nominal_rolls(p, s, duration, theta, d):
    def one(p, s):
        r = heel_roll_reference(p, s, duration, theta, d)
        return r.pos, r.pitch

    return jax.vmap(one)(p, s)


def plan(config: GaitConfig, left0, right0) -> GaitPlan:
    """Plan the walk from the initial left/right sole centres (3,) m (flat ground)."""
    cfg = config
    feet0 = np.array([left0, right0], dtype=np.float64)
    names = ("t_init", "init_shift_time", "single_support", "double_support", "t_final")
    n_init, n_shift, n_ss, n_ds, n_final = (round(getattr(cfg, v) / cfg.dt) for v in names)
    n_roll = round(cfg.heel_roll_time / cfg.dt)
    ns, n_step = cfg.n_swings, n_ss + n_ds
    T = n_init + ns * n_step + n_final
    time = np.arange(T) * cfg.dt

    # Footsteps: swing i moves foot `sf[i]` to x0 + L * min(i + 1, n_steps).
    first = RIGHT if cfg.first_swing == "right" else LEFT
    sf = np.array([(first + i) % 2 for i in range(ns)], dtype=np.int64)
    x0 = feet0[:, 0].mean()
    pos = feet0.copy()
    starts, targets = np.zeros((ns, 3)), np.zeros((ns, 3))
    for i in range(ns):
        starts[i] = pos[sf[i]]
        pos[sf[i], 0] = x0 + cfg.step_length * min(i + 1, cfg.n_steps)
        targets[i] = pos[sf[i]]
    t_start = cfg.t_init + np.arange(ns) * cfg.step_time
    t_end = t_start + cfg.single_support

    stance = np.ones((T, 2), dtype=bool)
    swing_foot = np.full(T, -1, dtype=np.int64)
    swing_index = np.full(T, -1, dtype=np.int64)
    swing_phase = np.zeros(T)
    roll_phase = np.ones((T, 2))
    hold = np.repeat(feet0[None], T, axis=0)  # (T, 2, 3) last landed sole centre per foot
    zmp = np.repeat(feet0[:, :2].mean(0)[None], T, axis=0)
    if ns:
        k0 = n_init - n_shift
        s = _smoothstep((np.arange(n_shift) + 1.0) / n_shift)
        zmp[k0:n_init] += s[:, None] * (feet0[1 - first, :2] - zmp[0])
    for i in range(ns):
        a = n_init + i * n_step
        b, e = a + n_ss, a + n_step
        f = sf[i]
        stance[a:b, f] = False
        swing_foot[a:b] = f
        swing_index[a:b] = i
        swing_phase[a:b] = np.arange(n_ss) / n_ss
        hold[b:, f] = targets[i]
        if cfg.style == "HS":
            roll_phase[b:e, f] = np.clip(np.arange(n_ds) / n_roll, 0.0, 1.0)
        # ZMP: on the stance sole in SS, then smoothly to the next stance foot.
        p_from = hold[a, 1 - f, :2]
        p_to = targets[i, :2] if i + 1 < ns else (hold[b, 0, :2] + hold[b, 1, :2]) / 2
        zmp[a:b] = p_from
        s = _smoothstep((np.arange(n_ds) + 1.0) / n_ds)
        zmp[b:] = p_to
        zmp[b:e] = p_from + s[:, None] * (p_to - p_from)

    st = _preview_com(zmp, feet0[:, :2].mean(0), cfg)
    com = np.zeros((3, T, 3))
    com[:, :, :2] = st.transpose(1, 0, 2)
    com[0, :, 2] = cfg.com_height

    # Nominal foot reference on flat ground, through the same JAX functions.
    ref_pos, ref_pitch = hold.copy(), np.zeros((T, 2))
    sw = np.flatnonzero(swing_index >= 0)
    kk, ff = np.nonzero(roll_phase < 1.0)
    if sw.size:
        pos, pitch = _nominal_swings(
            starts[swing_index[sw]], targets[swing_index[sw]], swing_phase[sw],
            cfg.single_support, cfg.swing_height, cfg.style == "HS", cfg.heel_strike_angle,
            cfg.foot_heel_offset, cfg.landing_speed, cfg.hs_pitch_reach,
        )  # fmt: skip
        ref_pos[sw, swing_foot[sw]], ref_pitch[sw, swing_foot[sw]] = pos, pitch
    if kk.size:
        pos, pitch = _nominal_rolls(
            hold[kk, ff], roll_phase[kk, ff], cfg.heel_roll_time, cfg.heel_strike_angle,
            cfg.foot_heel_offset,
        )  # fmt: skip
        ref_pos[kk, ff], ref_pitch[kk, ff] = pos, pitch

    return GaitPlan(
        time=time, com_pos=com[0], com_vel=com[1], com_acc=com[2], zmp=zmp,
        zmp_planned=com[0, :, :2] - cfg.com_height / GRAVITY * com[2, :, :2],
        stance=stance, swing_foot=swing_foot, swing_phase=swing_phase,
        swing_index=swing_index, roll_phase=roll_phase,
        footstep_pos=np.concatenate([feet0, targets]),
        footstep_foot=np.concatenate([[LEFT, RIGHT], sf]).astype(np.int64),
        footstep_time=np.concatenate([[0.0, 0.0], t_end]),
        swing_foot_id=sf, swing_start=starts, swing_target=targets,
        swing_start_time=t_start, swing_end_time=t_end,
        swing_duration=float(cfg.single_support), roll_duration=float(cfg.heel_roll_time),
        foot_ref_pos=ref_pos, foot_ref_pitch=ref_pitch, config=cfg,
    )  # fmt: skip


# ----------------------------------------------------------------------------- JAX


class SwingRef(NamedTuple):
    """Sole-centre reference; time derivatives (the 1/duration chain rule applied)."""

    pos: jax.Array
    """(3,) m sole-centre position."""
    vel: jax.Array
    """(3,) m/s."""
    acc: jax.Array
    """(3,) m/s^2."""
    pitch: jax.Array
    """() rad about +y; negative = toe up (heel strike)."""
    pitch_vel: jax.Array
    """() rad/s."""
    pitch_acc: jax.Array
    """() rad/s^2."""


def _clip01(s):
    # Unlike jnp.clip, passes the full derivative at s == 0 or 1 (clip halves it there).
    return jnp.where(s > 1.0, 1.0, jnp.where(s < 0.0, 0.0, s))


def _quintic(s):
    """0 -> 1 with zero velocity and acceleration at both ends."""
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def _sole_centre(heel, pitch, d):
    # The heel line sits d behind the sole centre along foot x; R_y(pitch) @ (d, 0, 0).
    return heel + d * jnp.stack([jnp.cos(pitch), jnp.zeros_like(pitch), -jnp.sin(pitch)])


def _with_derivatives(profile, phase, duration) -> SwingRef:
    """Evaluate profile(s) -> (4,) [pos, pitch] and its s-derivatives by forward mode."""
    one = jnp.ones_like(phase)

    def d1(s):
        return jax.jvp(profile, (s,), (one,))[1]

    y = profile(phase)
    dy, ddy = jax.jvp(d1, (phase,), (one,))
    dy, ddy = dy / duration, ddy / duration**2
    return SwingRef(y[:3], dy[:3], ddy[:3], y[3], dy[3], ddy[3])


def swing_reference(
    start_pos, target_pos, phase, duration, *, swing_height, style_is_hs,
    heel_strike_angle, foot_heel_offset, start_pitch=0.0, landing_speed=0.0,
    pitch_reach=0.8,
) -> SwingRef:  # fmt: skip
    """Swing-foot reference from lift-off ``start_pos`` to flat footstep ``target_pos``.

    start_pos, target_pos: (3,) m sole centres; phase: () in [0, 1], clipped (the
    reference holds its end values outside); duration: () s; swing_height: m apex
    clearance above the higher of the two end heights, at mid-swing; style_is_hs:
    bool (may be traced); heel_strike_angle: rad, >= 0; foot_heel_offset: m;
    start_pitch: rad, measured pitch at lift-off; landing_speed: m/s >= 0, downward
    speed at touchdown (0: touches down with zero velocity and acceleration, C2 with the
    stance reference); pitch_reach: phase at which the pitch reaches its final value.

    The heel contact line is driven: it moves from its lift-off position to
    ``target - (foot_heel_offset, 0, 0)`` (the pivot of the later roll) with a quintic in
    x/y and a lift/touchdown bump in z, while the pitch goes from start_pitch to
    ``-heel_strike_angle`` (HS) or 0 (FF); the sole centre follows by rigid rotation.
    With the angle 0 this is the flat-foot swing of the sole centre. At an HS touchdown
    the heel is on the target height and the sole centre ``d sin(angle)`` above it.
    """
    d = jnp.asarray(foot_heel_offset, jnp.result_type(float))
    start_pos, target_pos = jnp.asarray(start_pos), jnp.asarray(target_pos)
    theta_end = -jnp.where(style_is_hs, heel_strike_angle, 0.0)
    heel0 = start_pos - (_sole_centre(jnp.zeros(3), start_pitch, d))
    heel1 = target_pos - jnp.stack([d, 0.0 * d, 0.0 * d])
    dz = heel1[2] - heel0[2]
    lift = swing_height + 0.5 * jnp.abs(dz)  # clearance over the higher end
    v_land = landing_speed * duration  # in s-units

    def profile(s):
        s = _clip01(s)
        q = _quintic(s)
        bump = 64.0 * (s * (1.0 - s)) ** 3  # 0 -> 1 -> 0, zero vel/acc at both ends
        # s^3 (s-1)(3s-4): zero at both ends, flat at 0, slope -1 and no curvature
        # at 1: the extra downward landing speed.
        land = v_land * s**3 * (s - 1.0) * (3.0 * s - 4.0)
        heel = heel0 + (heel1 - heel0) * q
        heel = heel.at[2].add(lift * bump + land)
        r = _quintic(_clip01(s / pitch_reach))
        pitch = start_pitch + (theta_end - start_pitch) * r
        return jnp.concatenate([_sole_centre(heel, pitch, d), pitch[None]])

    return _with_derivatives(profile, jnp.asarray(phase, d.dtype), duration)


def heel_roll_reference(
    target_pos, roll_phase, roll_duration, heel_strike_angle, foot_heel_offset
) -> SwingRef:
    """HS post-touchdown roll: pitch -angle -> 0 about the fixed heel contact line.

    target_pos: (3,) m planned flat sole centre; roll_phase: () in [0, 1] (clipped);
    roll_duration: () s; heel_strike_angle: rad; foot_heel_offset: m. At roll_phase 0
    it equals the HS swing at touchdown, at 1 the flat footstep, both with zero rates.
    """
    d = jnp.asarray(foot_heel_offset, jnp.result_type(float))
    heel = jnp.asarray(target_pos) - jnp.stack([d, 0.0 * d, 0.0 * d])

    def profile(s):
        pitch = -heel_strike_angle * (1.0 - _quintic(_clip01(s)))
        return jnp.concatenate([_sole_centre(heel, pitch, d), pitch[None]])

    return _with_derivatives(profile, jnp.asarray(roll_phase, d.dtype), roll_duration)
