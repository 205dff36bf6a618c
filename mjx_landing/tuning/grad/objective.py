"""The landing objective: where its windows start, theta <-> gains, the window loss and
its gradient over a batch (masking failed rollouts, Gaussian smoothing).

numpy at import; JAX is imported inside the functions that trace.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from mjx_landing.config.gains import GainSet, HACGains
from mjx_landing.errors import InvalidConfig
from mjx_landing.tuning.grad.config import LossWeights

GRAVITY = 9.81


class Windows(NamedTuple):
    """Where the windows of a plan may start (numpy; one entry per landing).

    A landing's window starts on the `grid` (ticks) at the last point before HAC engages
    on the landing foot, searched from `earliest` (swing phase 0.5, where HAC's window
    opens) to `latest` (`search_after` s past the planned touchdown); it is `length`
    ticks long.
    """

    landing: np.ndarray  # (W,) 1-based landing number
    foot: np.ndarray  # (W,) landing foot, 0 left 1 right
    earliest: np.ndarray  # (W,) tick
    latest: np.ndarray  # (W,) tick
    touchdown: np.ndarray  # (W,) planned touchdown tick
    length: int  # ticks per window
    grid: int  # ticks between candidate starts


def landing_windows(
    plan, landings: Sequence[int], window: float, grid: int = 25, search_after: float = 0.2
) -> Windows:
    """The candidate window starts of `landings` (1-based) for a plan; see `Windows`."""
    cfg = plan.config
    dt = float(cfg.dt)
    T = plan.time.size
    sw = np.asarray(landings, int) - 1
    if np.any(sw < 0) or np.any(sw >= plan.n_swings):
        raise InvalidConfig(f"landings must be within 1..{plan.n_swings} for this plan.")
    td = np.rint(np.asarray(plan.swing_end_time)[sw] / dt).astype(int)
    t0 = np.rint(np.asarray(plan.swing_start_time)[sw] / dt).astype(int)
    n_ss = round(float(cfg.single_support) / dt)
    earliest = (t0 + n_ss // 2) // grid * grid
    latest = (td + round(search_after / dt)) // grid * grid
    length = round(window / dt)
    if np.any(earliest < grid):
        raise InvalidConfig("a window could start before the first control tick; land later.")
    if np.any(latest + length > T):
        raise InvalidConfig(
            f"a window of landing {int(sw.max()) + 1} could run past the end of the plan "
            f"({T} ticks); shorten --window or pick an earlier landing."
        )
    return Windows(
        landing=sw + 1,
        foot=np.asarray(plan.swing_foot_id)[sw].astype(int),
        earliest=earliest.astype(int),
        latest=latest.astype(int),
        touchdown=td,
        length=int(length),
        grid=int(grid),
    )


# ------------------------------------------------------------------ parameterization


def theta_to_gains(theta, base: GainSet, names: Sequence[str]) -> HACGains:
    """HACGains (jnp) = base * exp(theta) on the tuned entries (names like 'b1', 'k3')."""
    import jax.numpy as jnp

    out = []
    for n in "mbk":
        vals = []
        for i in range(3):
            key = f"{n}{i + 1}"
            v = jnp.asarray(getattr(base, n)[i], theta.dtype)
            if key in names:
                v = v * jnp.exp(theta[names.index(key)])
            vals.append(v)
        out.append(jnp.stack(vals))
    return HACGains(*out)


def gains_from_theta(theta: np.ndarray, base: GainSet, names: Sequence[str]) -> dict:
    """numpy version of `theta_to_gains`: {m, b, k} lists of floats (tune.json's form;
    unchecked, `GainSet.from_mapping` checks them)."""
    out = {n: list(map(float, getattr(base, n))) for n in "mbk"}
    for j, key in enumerate(names):
        n, i = key[0], int(key[1]) - 1
        out[n][i] = float(getattr(base, n)[i] * np.exp(theta[j]))
    return out


# ------------------------------------------------------------------ the window loss


class WindowAux(NamedTuple):
    """Per-rollout diagnostics of a window."""

    alive: Any  # () bool, no failure by the window end
    com: Any  # () mean CoM term (unweighted, in L^2)
    zmp: Any
    foot_z: Any
    impact: Any  # () soft peak force, body weights
    ticks: Any  # () alive ticks


def cast_rows(rows, dtype):
    """Schedule rows with their float leaves in ``dtype`` (the data's precision)."""
    import jax
    import jax.numpy as jnp

    return jax.tree_util.tree_map(
        lambda a: jnp.asarray(a, dtype if jnp.asarray(a).dtype.kind == "f" else None), rows
    )


def smooth_zmp(d, idx, ft_sign: float, weight: float):
    """ZMP (2,) of both feet's ground reactions together, without load thresholds.

    From the ankle force/torque sensors of MJX data `d` after a step (readings and site
    poses of that step), with each foot's own weight at its centre of mass (what the
    sensor does not see), on the plane of the lower sole. `rollout.Monitor`'s ZMP drops
    a foot below 30 N, which jumps when the landing foot's load crosses 30 N (the
    measured cause of most of the loss's discontinuities across an impact); this one is
    continuous in the state while the feet carry the robot.
    """
    import jax.numpy as jnp

    sd = d.sensordata
    fs = jnp.stack([sd[a : a + 3] for a in idx.ft_force_adr])
    ts = jnp.stack([sd[a : a + 3] for a in idx.ft_torque_adr])
    sites = jnp.asarray(idx.ft_site)
    R = d.site_xmat[sites].reshape(2, 3, 3)
    p = d.site_xpos[sites]
    f = ft_sign * jnp.einsum("kij,kj->ki", R, fs)
    t = ft_sign * jnp.einsum("kij,kj->ki", R, ts)
    z0 = jnp.min(d.site_xpos[jnp.asarray(idx.sole_site)][:, 2])
    h = p[:, 2] - z0
    c = d.xipos[jnp.asarray(idx.foot_body)]
    wf = idx.foot_mass * GRAVITY
    nx = (-t[:, 1] - h * f[:, 0] + p[:, 0] * f[:, 2]).sum() + wf * c[:, 0].sum()
    ny = (t[:, 0] - h * f[:, 1] + p[:, 1] * f[:, 2]).sum() + wf * c[:, 1].sum()
    fz = jnp.maximum(f[:, 2].sum() + 2.0 * wf, 0.1 * weight)
    return jnp.stack([nx, ny]) / fz


def make_window_loss(w, weights: LossWeights, names: Sequence[str], base: GainSet, mass: float):
    """loss(theta, m, carry, rows, foot) -> (J, WindowAux) over one window of rows.

    `carry` is a saved `make_tick` carry; its gains are replaced by theta's. Each tick
    is `jax.checkpoint`ed (recomputed in the backward pass).
    """
    import jax
    import jax.numpy as jnp

    from mjx_landing.sim import rollout

    L = weights.length_scale
    W = mass * GRAVITY
    temp = weights.force_temperature

    def loss(theta, m, carry, rows, foot):
        phys, st, met, vp = carry
        dtype = phys[0].qpos.dtype
        theta = jnp.asarray(theta, dtype)
        vp = vp._replace(gains=theta_to_gains(theta, base, names))
        rows = cast_rows(rows, dtype)
        tick = jax.checkpoint(rollout.make_tick(m, w))
        hs = vp.heel_strike > 0.5
        n = rows.com_pos.shape[0]

        def body(c, row):
            carry, acc = c
            carry, s = tick(carry, row)
            a = (carry[2].failure == 0).astype(dtype)
            com_e = (s.com_ref[:2] - s.com[:2]) / L
            # carry[0][0]: the split state after the tick; its force/torque readings are
            # those of the tick's last physics step, its site poses half a step later.
            zmp_e = (s.zmp_ref - smooth_zmp(carry[0][0], w.idx, w.rcfg.ft_sign, W)) / L
            swinging = row.swing_foot == foot
            rolling = (~swinging) & (row.roll_phase[foot] < 1.0) & hs
            task = (swinging | rolling).astype(dtype)
            z_e = (s.foot_ref[foot, 2] - s.sole_pos[foot, 2]) / L
            f = s.force[foot, 2] / W / temp
            acc = (
                acc[0] + a * (com_e @ com_e),
                acc[1] + a * (zmp_e @ zmp_e),
                acc[2] + a * task * z_e * z_e,
                jnp.logaddexp(acc[3], jnp.where(a > 0, f, -1e4)),
                acc[4] + a,
            )
            return (carry, acc), None

        z = jnp.zeros((), dtype)
        acc0 = (z, z, z, jnp.asarray(-1e4, dtype), z)
        ((_, _, met_end, _), acc), _ = jax.lax.scan(body, ((phys, st, met, vp), acc0), rows)
        com, zmp, fz = acc[0] / n, acc[1] / n, acc[2] / n
        impact = temp * (acc[3] - jnp.log(jnp.asarray(n, dtype)))
        J = weights.com * com + weights.zmp * zmp + weights.foot_z * fz + weights.impact * impact
        aux = WindowAux(met_end.failure == 0, com, zmp, fz, impact, acc[4])
        return J, aux

    return loss


# ------------------------------------------------------------------ batch gradients


def masked_mean_grad(loss, grads, aux, robust: bool = False):
    """Mean loss and gradient over rollouts alive at the end with finite values (numpy).

    robust: each rollout's gradient is first scaled down to at most the median norm of
    the valid rollouts' gradients, so one rollout whose gradient went through a stiff
    contact event (norms spread over orders of magnitude there) cannot set the step.
    """
    loss, grads = np.asarray(loss, float), np.asarray(grads, float)
    ok = np.asarray(aux.alive, bool) & np.isfinite(loss) & np.all(np.isfinite(grads), axis=1)
    if not ok.any():
        return math.nan, np.zeros(grads.shape[1]), ok
    g = grads[ok]
    if robust:
        n = np.linalg.norm(g, axis=1)
        cap = float(np.median(n))
        g = g * np.minimum(1.0, cap / np.maximum(n, 1e-30))[:, None]
    return float(loss[ok].mean()), g.mean(axis=0), ok


def smoothed_value_and_grad(
    value_and_grad,
    R: int,
    P: int,
    sigma: float,
    pairs: int,
    estimator: str = "zeroth",
    seed: int = 0,
    log=None,
):
    """The window loss smoothed by Gaussian perturbations of the log gains, and its gradient.

    J_s(theta) = E[J(theta + sigma eps)], eps ~ N(0, I), estimated per window with `pairs`
    antithetic pairs theta +- sigma eps_k. The eps_k are drawn once (common random
    numbers), so J_s is one deterministic function of theta and step rejection compares
    like with like. `value_and_grad` takes (2 pairs R, P) thetas, row r + R j being
    window r at sample j (`GradProblem.replicate(2 pairs)`). Gradient estimators:

    - "zeroth": sum_k (J(theta + sigma eps_k) - J(theta - sigma eps_k)) eps_k / (2 sigma K),
      the gradient of J_s (Stein's identity) including the jumps that contact events put
      into J, which the pathwise gradient never sees;
    - "first": the mean of the pathwise gradients at the 2K points (`jax.grad`), unbiased
      for J_s only where J has no jumps.

    Both are computed on every call; `log` (a list) receives, per call, the cosine
    between them and their norms. Returns theta -> (J_s (R,), G_s (R, P), aux), aux
    averaged over the samples and alive only where every sample is.
    """
    rng = np.random.default_rng(seed)
    eps = rng.standard_normal((pairs, P))
    signs = np.concatenate([np.ones(pairs), -np.ones(pairs)])
    E = np.concatenate([eps, eps])  # (2K, P): sample j perturbs by signs[j] * sigma * E[j]

    def vg(theta):
        theta = np.asarray(theta, float).reshape(-1)
        th = theta[None, None, :] + sigma * (signs[:, None] * E)[:, None, :]  # (2K, 1, P)
        th = np.broadcast_to(th, (2 * pairs, R, P)).reshape(-1, P)
        J, G, aux = value_and_grad(th)
        J = np.asarray(J, float).reshape(2 * pairs, R)
        G = np.asarray(G, float).reshape(2 * pairs, R, P)
        zeroth = np.einsum("kr,kp->rp", J[:pairs] - J[pairs:], eps) / (2 * sigma * pairs)
        first = G.mean(axis=0)
        if log is not None:
            ok = np.isfinite(zeroth).all() and np.isfinite(first).all()
            a, b = zeroth.mean(axis=0), first.mean(axis=0)
            log.append({
                "cos_zeroth_first": float(a @ b / max(np.linalg.norm(a) * np.linalg.norm(b),
                                                      1e-30)) if ok else math.nan,
                "norm_zeroth": float(np.linalg.norm(a)),
                "norm_first": float(np.linalg.norm(b)),
            })  # fmt: skip

        def avg(x):
            x = np.asarray(x).reshape(2 * pairs, R)
            return x.all(axis=0) if x.dtype == bool else x.mean(axis=0)

        return (
            J.mean(axis=0),
            zeroth if estimator == "zeroth" else first,
            type(aux)(*(avg(v) for v in aux)),
        )

    return vg
