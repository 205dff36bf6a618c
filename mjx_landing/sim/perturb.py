"""The perturbations of a perturbed sweep (`config.perturbations`) inside the compiled
rollout: the plant's side as batched model fields (ground friction, contact softness,
masses), the controller's side as what it reads (the sensors, its model's M and h) and a
torque on the torso (the CoM error).

Everything here runs only in a program built with `RolloutConfig.perturbed`; an
unperturbed program traces none of it.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from mjx_landing.config.perturbations import FIELDS
from mjx_landing.control import controller as ctl
from mjx_landing.errors import InvalidConfig
from mjx_landing.plant.robot import RobotIndex, RobotState

__all__ = ["BATCHED_FIELDS", "batch_fields", "controller_view", "perturb_params", "torso_wrench"]

#: Model fields a perturbed program batches (one value per rollout).
BATCHED_FIELDS = (
    "geom_friction",
    "geom_solref",
    "geom_solimp",
    "pair_friction",
    "pair_solref",
    "pair_solimp",
    "body_mass",
    "body_inertia",
    "body_subtreemass",
    "body_invweight0",
    "dof_invweight0",
)
#: m, the lever of the torque noise: a force noise of 1 N gives 0.05 N m of torque noise.
TORQUE_NOISE_LEVER = 0.05


def _col(rows: pd.DataFrame, name: str) -> np.ndarray:
    return rows[f"pert_{name}"].to_numpy(np.float64)


def _or(values: np.ndarray, nominal: float) -> np.ndarray:
    return np.where(np.isfinite(values), values, nominal)


def perturb_params(rows: pd.DataFrame, qp_friction: float, ft_threshold: float) -> ctl.Perturb:
    """`ctl.Perturb` (numpy float64, leading axis over ``rows``) of a perturbed job table
    (`config.perturbations.COLUMNS`, NaN for nominal); ``qp_friction`` and
    ``ft_threshold``: the controller's nominal values. The noise stream is a function of
    (seed, trial), so the variants walking one terrain read the same noise."""
    missing = [c for c in (f"pert_{k}" for k in FIELDS) if c not in rows.columns]
    if missing:
        raise InvalidConfig(
            f"the jobs lack the perturbation columns {', '.join(missing)}; build them "
            "with campaign.jobs.expand from a sweep with perturbations."
        )
    seed = rows["seed"].to_numpy(np.int64) * 1_000_003 + rows["trial"].to_numpy(np.int64)
    return ctl.Perturb(
        qp_friction_scale=_or(_col(rows, "qp_friction"), qp_friction) / qp_friction,
        ft_threshold_scale=_or(_col(rows, "contact_threshold_n"), ft_threshold) / ft_threshold,
        mass_scale=1.0 + _or(_col(rows, "mass_error"), 0.0),
        com_error_m=_or(_col(rows, "com_error_m"), 0.0),
        ft_noise_n=_or(_col(rows, "ft_noise_n"), 0.0),
        ft_bias_n=_or(_col(rows, "ft_bias_n"), 0.0),
        noise_seed=(seed % (1 << 24)).astype(np.float64),
    )


def nominal_params() -> ctl.Perturb:
    """The `ctl.Perturb` that changes nothing (one rollout, numpy float64)."""
    one, zero = np.float64(1.0), np.float64(0.0)
    return ctl.Perturb(one, one, one, zero, zero, zero, zero)


def batch_fields(mx, idx: RobotIndex, rows: pd.DataFrame | None, batch: int) -> dict:
    """The `BATCHED_FIELDS` of model ``mx`` (the terrain model) with a leading axis of
    ``batch`` rollouts, perturbed per row of ``rows`` (None or missing rows: nominal).

    Every sole contact gets the ground friction (floor, tiles and the soles' spheres, as
    MuJoCo combines two geoms by their larger friction; the explicit sphere-tile pairs
    theirs), and the contact time constant and impedance (geoms and pairs); the masses
    and inertias of every body scale by ``1 + mass_error``, with the quantities MuJoCo
    derived from them at compile time (subtree masses, inverse weights).
    """
    b = int(batch)
    out = {k: np.broadcast_to(np.asarray(getattr(mx, k)), (b,) + np.shape(getattr(mx, k))).copy()
           for k in BATCHED_FIELDS}  # fmt: skip
    if rows is None or len(rows) == 0:
        return {k: jnp.asarray(v, getattr(mx, k).dtype) for k, v in out.items()}
    n = len(rows)
    geoms = _sole_and_ground_geoms(mx, idx)
    mu = _col(rows, "ground_friction")
    tc = _col(rows, "solref_timeconst")
    dmin, dmax = _col(rows, "solimp_dmin"), _col(rows, "solimp_dmax")
    scale = 1.0 + _or(_col(rows, "mass_error"), 0.0)
    for i in range(n):
        if math.isfinite(mu[i]):
            out["geom_friction"][i, geoms, 0] = mu[i]
            out["pair_friction"][i, :, :2] = mu[i]
        if math.isfinite(tc[i]):
            out["geom_solref"][i, geoms, 0] = tc[i]
            out["pair_solref"][i, :, 0] = tc[i]
        for j, v in ((0, dmin[i]), (1, dmax[i])):
            if math.isfinite(v):
                out["geom_solimp"][i, geoms, j] = v
                out["pair_solimp"][i, :, j] = v
        if scale[i] != 1.0:
            for k in ("body_mass", "body_inertia", "body_subtreemass"):
                out[k][i] = out[k][i] * scale[i]
            for k in ("body_invweight0", "dof_invweight0"):
                out[k][i] = out[k][i] / scale[i]
    return {k: jnp.asarray(v, getattr(mx, k).dtype) for k, v in out.items()}


def _sole_and_ground_geoms(mx, idx: RobotIndex) -> np.ndarray:
    """The sole spheres and every world geom (the floor and the tiles)."""
    world = np.flatnonzero(np.asarray(mx.geom_bodyid) == 0)
    return np.concatenate([np.asarray(idx.corner_geom).ravel(), world]).astype(int)


def controller_view(rs: RobotState, m, d, pert: ctl.Perturb, dt: float) -> RobotState:
    """What the controller reads under ``pert``: its model's M and h (the plant's masses
    over ``mass_scale``: M - armature and the bias forces are linear in them, the
    joints' damping and armature are not) and centroidal momentum, and the sensors with
    their noise and bias."""
    s = pert.mass_scale
    arm = jnp.diag(jnp.asarray(m.dof_armature, rs.M.dtype))
    passive = d.qfrc_passive.astype(rs.h.dtype)
    M = (rs.M - arm) / s + arm
    h = (rs.h + passive) / s - passive
    tick = jnp.round(rs.time / dt).astype(jnp.int32)
    key = jax.random.fold_in(jax.random.PRNGKey(pert.noise_seed.astype(jnp.int32)), tick)
    noise = jax.random.normal(key, (2, 6), rs.ft_force.dtype) * pert.ft_noise_n
    bias = jnp.zeros((2, 3), rs.ft_force.dtype).at[:, 2].set(pert.ft_bias_n)
    return rs._replace(
        M=M,
        h=h,
        angmom=rs.angmom / s,
        ft_force=rs.ft_force + noise[:, :3] + bias,
        ft_torque=rs.ft_torque + TORQUE_NOISE_LEVER * noise[:, 3:],
    )


def torso_wrench(m, d, idx: RobotIndex, pert: ctl.Perturb):
    """``xfrc_applied`` (nbody, 6) that moves the torso's weight ``com_error_m`` ahead
    along its own x: the torque of that weight about the modelled CoM (world frame)."""
    torso = idx.trunk_body[1]
    R = d.xmat[torso].reshape(3, 3)
    lever = R[:, 0] * pert.com_error_m
    weight = m.body_mass[torso] * jnp.asarray(m.opt.gravity, d.qpos.dtype)
    torque = jnp.cross(lever, weight)
    return jnp.zeros_like(d.xfrc_applied).at[torso, 3:].set(torque.astype(d.xfrc_applied.dtype))
