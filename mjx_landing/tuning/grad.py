"""`mjx-landing tune --method grad`: gradient-based tuning of the HAC admittance gains.

The gains of eq. (13), b1..b3 and k1..k3 (optionally m1..m3), are optimized with Adam
(optax) and step rejection on a smooth landing objective, differentiated with `jax.grad`
through the MJX physics, the whole-body controller and the unrolled interior-point QP
(`qp.py`: step lengths stop_gradient'ed), on a batch of terrains of one preset
(Experiment 2 by default).

Parameterization
----------------
theta (P,) is the log of each tuned gain relative to its starting value (``--init``,
Table I's ``proposed`` by default): gain = gain0 * exp(theta). The gains stay positive,
and one Adam step of ``lr`` changes every gain by about the same relative amount,
whatever its units. theta is kept within +-``--max-log-ratio`` (ln 10 by default: a
factor of 10 either way) after each step.

Objective (per rollout window, `LossWeights`)
---------------------------------------------
Over the ticks of the window, with L = 1 cm and W = m g the robot's weight::

    J = w_com  mean_t |c_ref,xy - c_xy|^2 / L^2              CoM tracking
      + w_zmp  mean_t |p_ref - p|^2 / L^2                    ZMP tracking (`smooth_zmp`)
      + w_z    mean_t [pose task on] (z_d* - z)^2 / L^2      landing-foot z vs x_d* (eq. 11)
      + w_f    T log mean_t exp(F_z / (W T))                 soft peak of the landing
                                                             foot's normal force (T = 0.1)

(w_com, w_zmp, w_z, w_f) = (10, 0.01, 10, 1): the same quantities as the rollout's
metrics (`rollout.Monitor`), made smooth: squares instead of RMS/max, a log-mean-exp soft
maximum instead of the peak force. Ticks after a failure (the rollout is frozen,
`rollout.make_tick`) add nothing. The ZMP is that of both feet's wrenches together
(`smooth_zmp`), not the metrics' one, which drops a foot under 30 N and jumped by
several cm whenever the landing foot's load crossed 30 N. "Smooth" still holds only
between contact events: contact onsets (a heel that bounces, toe spheres touching
down) happen at whole physics steps, so the window loss is piecewise smooth with small
jumps across an impact (tests/test_tune.py measures them).

Horizon
-------
One window per landing (``--landings``, default the preset's first tile landing: 3 of
exp2), ``--window`` s long (0.3 s = 300 control ticks), starting on a 25-tick grid at
the last point before HAC engages on the landing foot. The start is searched, rollout by
rollout, from swing phase 0.5 -- where HAC's window opens (`SwingParams.hac_window`):
before it the admittance state is zero whatever the gains -- to 0.2 s after the planned
touchdown (on flat ground the foot lags its reference by ~1 cm and touches down ~0.1 s
late; an Exp. 2 tile can be met as early as phase ~0.6). Before HAC engages nothing in
this landing depends on the gains, so starting there loses nothing of it, and the window
covers the impact, the admittance transient and the heel roll (0.1 s) with the start of
the double support. The state at the window start is simulated once, without
gradients, with the start gains and the full MJX solver, and saved; every iteration
restarts from it. So the gradient is truncated: it ignores how the gains change the
earlier (flat) landings and what happens after the window. With heel strike, HAC
integrates only up to the planned touchdown and holds through the heel roll (`hac.py`):
a window whose contact is detected at or after the planned touchdown (a tile at or below
the plan) does not depend on the gains at all, and its gradient is exactly zero (2 of 4
training windows in reports/tune_cpu). `jax.checkpoint` on each tick
keeps memory to one carry per tick (without it the compile took longer, not shorter).

Cost on CPU (2 cores): one gradient evaluation costs ~10-20 ms per tick and rollout
(a 300-tick window of 2 rollouts: ~11 s), several times the forward tick, and compiling
it takes 5-7 min; on a GPU the batch over terrains amortizes both.

MJX's constraint solver runs a `lax.while_loop` that reverse-mode AD cannot go through;
inside the differentiated window the model runs one Newton iteration of it per physics
step, the only path MJX takes without the loop (`TuneConfig.grad_solver_iterations`,
no CLI flag: any other value fails in jax.grad); its line search is a scan. That is a
different simulator through an impact: ``--solver-check`` records the window loss at
the start gains under both solvers in tune.json (measured on 2 exp2 terrains: 3.18 and
4.34 with one iteration vs 2.62 and 3.16 converged, i.e. 22-37 % higher).

Failed rollouts
---------------
Per-rollout gradients (vmap of value_and_grad) are averaged over the rollouts that are
still alive at the window end and whose loss and gradient are finite; the others are
counted (``n_masked``) and left out, so a fall can neither give NaN nor pull the
gains. Through an impact the per-rollout gradient norms spread over orders of magnitude
(stiff contact: see tests/test_tune.py), so each is first scaled down to the batch's
median norm (`masked_mean_grad(robust=True)`); the mean is clipped to global norm
``--clip`` before Adam. Gain-insensitive windows (zero gradient) count in that median:
when they are the majority the cap, and so the step direction, is zero.

Optimizer
---------
Adam's direction (optax `scale_by_adam` after a ``--clip`` global-norm clip of the
robust mean gradient) times a step length ``--lr`` that lives outside optax, with step
rejection (`optimize`): each proposed iterate is evaluated by the value_and_grad call
that also gives its gradient; when it does not beat the best iterate so far (fewer failed
windows, or as many and a lower mean loss) it is rejected, and the next proposal goes
back to the best iterate along the same direction with half the step length (halved for
good). Adam's first steps move every gain by about ``lr`` in log units (the sign of the
gradient), far beyond the ~1e-4 on which the window loss is smooth (tests/test_tune.py),
so a plain Adam run follows the loss's jumps as much as its slope; with rejection the
result, the best iterate, can only be at or below the start on the training windows.
``--line-scan`` records the training loss along minus the gradient at a few step lengths
next to its first-order prediction.

Comparison
----------
After tuning, the tuned gains, ``proposed`` and the ``--compare FILE.toml`` gains (if
given) run the full 10-step rollout (`experiment.ChunkRunner` through
`sweep.run_sweep`, as `table2`) on ``--holdout`` terrains of ``--holdout-seed``, which
differ from the training terrains; ``tune.md`` reports success ratios and errors.

Outputs in ``--out``: tune.json, tuned_gains.toml (loadable by ``table2 --gains``),
tune.png, tune.md, and holdout/ (a sweep folder) when held-out terrains are run.
"""

from __future__ import annotations

import argparse
import json
import math
import time
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from mjx_landing.config import gains as gains_lib
from mjx_landing.config import paths
from mjx_landing.errors import InvalidConfig

__all__ = [
    "METHODS",
    "LossWeights",
    "TuneConfig",
    "Windows",
    "add_parser",
    "cmd_tune",
    "config_from_args",
    "load_gains_file",
    "write_gains_toml",
]

METHODS = ("grad",)
BK_NAMES = ("b1", "b2", "b3", "k1", "k2", "k3")
M_NAMES = ("m1", "m2", "m3")
GRAVITY = 9.81
TUNED_NAME = "tuned"
FINAL_NAME = "final"

_TERRAINS_DIR = paths.terrains_dir()
_PRESET_DEFAULT_LANDING = {"tiles": ("first_footstep", 3), "obstacle": ("footstep", 5)}


# ----------------------------------------------------------------------------- config


@dataclass(frozen=True)
class LossWeights:
    """Weights and scales of the landing objective (see the module docstring)."""

    # Each term O(1) on a flat heel-strike landing with the proposed gains (measured over
    # a 40-tick window from HAC engaging: com 0.10, zmp 106, foot_z 0.09, impact 1.0
    # unweighted; the ZMP error of the double-support transition is large whatever the
    # gains, and would otherwise be all of J).
    com: float = 10.0
    zmp: float = 0.01
    foot_z: float = 10.0
    impact: float = 1.0
    length_scale: float = 0.01  # m, L
    force_temperature: float = 0.1  # body weights, T of the soft peak


@dataclass(frozen=True)
class TuneConfig:
    """Validated settings of `mjx-landing tune` (plain Python values, no JAX)."""

    out: str
    method: str = "grad"
    terrain: str = "exp2"
    terrains: int = 4
    iterations: int = 20
    seed: int = 0
    lr: float = 0.05
    landings: tuple[int, ...] = (3,)
    window: float = 0.3
    tune_mass: bool = False
    init: str = "proposed"
    init_gains: dict = field(default_factory=dict)  # {"m": [..], "b": [..], "k": [..]}
    style: str = "HS"
    heel_angle_deg: float = 5.0
    steps: int = 10
    clip: float = 1.0
    max_log_ratio: float = math.log(10.0)
    holdout: int = 4
    holdout_seed: int = 1
    compare: str | None = None
    compare_gains: dict | None = None
    grad_solver_iterations: int = 1
    # Gaussian smoothing of the window loss (`smoothed_value_and_grad`): the std of the
    # log-gain perturbations (0: none), antithetic pairs per window, and the estimator.
    smooth: float = 0.0
    smooth_samples: int = 2
    smooth_estimator: str = "zeroth"
    weights: LossWeights = field(default_factory=LossWeights)

    @property
    def param_names(self) -> tuple[str, ...]:
        return BK_NAMES + (M_NAMES if self.tune_mass else ())


def _gains_dict(g) -> dict[str, list[float]]:
    return {n: [float(x) for x in np.asarray(getattr(g, n), float)] for n in "mbk"}


def load_gains_file(path: str | Path) -> dict[str, list[float]]:
    """Gains from a TOML file as `table2 --gains FILE.toml` reads it ({m, b, k} lists).

    The file holds m, b, k (3 values each) or m1..k3, at the top level or in a
    ``[gains]`` table; missing m values default to Table I's.
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise InvalidConfig(f"gain file {p} does not exist.") from None
    except IsADirectoryError:
        raise InvalidConfig(f"gain file {p} is a directory, not a TOML file.") from None
    except tomllib.TOMLDecodeError as e:
        raise InvalidConfig(f"gain file {p} is not valid TOML: {e}.") from None
    spec = data.get("gains", data)
    if not isinstance(spec, Mapping):
        raise InvalidConfig(f"gain file {p}: 'gains' must be a table of m, b, k values.")
    try:
        return _gains_dict(gains_lib.make_gains(dict(spec)))
    except InvalidConfig as e:
        raise InvalidConfig(f"gain file {p}: {e}") from None


def _gains_spec(value: str, flag: str) -> dict[str, list[float]]:
    if value.endswith(".toml"):
        return load_gains_file(value)
    if value not in gains_lib.GAIN_SETS:
        raise InvalidConfig(
            f"{flag} {value!r} is neither a gain set ({', '.join(gains_lib.GAIN_SETS)}) "
            "nor a .toml file."
        )
    return _gains_dict(gains_lib.make_gains(value))


def _preset_path(ref: str) -> Path:
    if ref.endswith(".toml") or "/" in ref or "\\" in ref:
        return Path(ref)
    return _TERRAINS_DIR / f"{ref}.toml"


def _default_landing(ref: str) -> int:
    """The preset's first landing on terrain, read from its TOML file (no JAX)."""
    p = _preset_path(ref)
    if not p.is_file():
        known = ", ".join(sorted(x.stem for x in _TERRAINS_DIR.glob("*.toml"))) or "none"
        raise InvalidConfig(
            f"--terrain {ref!r} is neither a terrain preset (available: {known}) nor an "
            "existing .toml file."
        )
    try:
        data = tomllib.loads(p.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise InvalidConfig(f"terrain preset file {p} cannot be read as TOML ({e}).") from None
    key, default = _PRESET_DEFAULT_LANDING.get(data.get("kind", "tiles"), (None, 3))
    v = data.get(key, default) if key else default
    return int(v) if isinstance(v, int) and not isinstance(v, bool) else default


def _finite(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def config_from_args(args: argparse.Namespace) -> TuneConfig:
    """Check every argument (no JAX import); raises InvalidConfig with one sentence."""

    def need(ok: bool, msg: str) -> None:
        if not ok:
            raise InvalidConfig(msg)

    need(args.method in METHODS, f"unknown --method {args.method!r}: use {', '.join(METHODS)}.")
    need(args.terrains >= 1, f"--terrains must be a positive integer, got {args.terrains}.")
    need(args.iterations >= 1, f"--iterations must be a positive integer, got {args.iterations}.")
    need(args.seed >= 0, f"--seed must be an integer >= 0, got {args.seed}.")
    need(_finite(args.lr) and args.lr > 0, f"--lr must be a positive number, got {args.lr}.")
    need(
        _finite(args.clip) and args.clip > 0, f"--clip must be a positive number, got {args.clip}."
    )
    need(
        _finite(args.max_log_ratio) and args.max_log_ratio > 0,
        f"--max-log-ratio must be a positive number, got {args.max_log_ratio}.",
    )
    need(
        _finite(args.window) and 0.0 < args.window <= 1.0,
        f"--window must be within (0, 1] s, got {args.window}.",
    )
    need(args.style in ("FF", "HS"), f"unknown --style {args.style!r}: use FF or HS.")
    need(
        _finite(args.heel_angle) and 0.0 <= args.heel_angle <= 18.0,
        f"--heel-angle must be within 0..18 degrees, got {args.heel_angle}.",
    )
    need(args.steps >= 1, f"--steps must be a positive integer, got {args.steps}.")
    holdout = args.terrains if args.holdout is None else args.holdout
    need(holdout >= 0, f"--holdout must be an integer >= 0, got {holdout}.")
    hseed = args.seed + 1 if args.holdout_seed is None else args.holdout_seed
    need(hseed >= 0, f"--holdout-seed must be an integer >= 0, got {hseed}.")
    need(
        hseed != args.seed or holdout == 0,
        f"--holdout-seed must differ from --seed ({args.seed}) so the held-out terrains are new.",
    )
    smooth = getattr(args, "smooth", 0.0)
    smooth_samples = getattr(args, "smooth_samples", 2)
    estimator = getattr(args, "smooth_estimator", "zeroth")
    need(_finite(smooth) and smooth >= 0, f"--smooth must be a number >= 0, got {smooth}.")
    need(
        smooth_samples >= 1,
        f"--smooth-samples must be a positive integer, got {smooth_samples}.",
    )
    need(
        estimator in SMOOTH_ESTIMATORS,
        f"unknown --smooth-estimator {estimator!r}: use {', '.join(SMOOTH_ESTIMATORS)}.",
    )
    landings = (_default_landing(args.terrain),) if args.landings is None else args.landings
    landings = tuple(int(x) for x in landings)
    n_swings = args.steps + 1  # with the closing step
    bad = [x for x in landings if not 1 <= x <= n_swings]
    need(
        not bad,
        f"--landings {bad[0] if bad else ''} is outside 1..{n_swings} "
        f"(the landings of a {args.steps}-step walk).",
    )
    need(len(set(landings)) == len(landings), "--landings lists a landing twice; list each once.")
    out = Path(args.out)
    need(not (out.exists() and not out.is_dir()), f"--out {out} exists and is not a directory.")
    init = _gains_spec(args.init, "--init")
    compare = None if args.compare is None else load_gains_file(args.compare)
    if args.compare is not None and not args.compare.endswith(".toml"):
        raise InvalidConfig(f"--compare must be a .toml gain file, got {args.compare!r}.")
    return TuneConfig(
        out=str(out),
        method=args.method,
        terrain=args.terrain,
        terrains=int(args.terrains),
        iterations=int(args.iterations),
        seed=int(args.seed),
        lr=float(args.lr),
        landings=landings,
        window=float(args.window),
        tune_mass=bool(args.tune_mass),
        init=args.init,
        init_gains=init,
        style=args.style,
        heel_angle_deg=float(args.heel_angle),
        steps=int(args.steps),
        clip=float(args.clip),
        max_log_ratio=float(args.max_log_ratio),
        holdout=int(holdout),
        holdout_seed=int(hseed),
        compare=args.compare,
        compare_gains=compare,
        smooth=float(smooth),
        smooth_samples=int(smooth_samples),
        smooth_estimator=estimator,
    )


# ------------------------------------------------------------------------ the windows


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


# ------------------------------------------------------------------------ JAX core


def theta_to_gains(theta, base: dict, names: Sequence[str]):
    """HACGains (jnp) = base * exp(theta) on the tuned entries (names like 'b1', 'k3')."""
    import jax.numpy as jnp

    out = []
    for n in "mbk":
        vals = []
        for i in range(3):
            key = f"{n}{i + 1}"
            v = jnp.asarray(base[n][i], theta.dtype)
            if key in names:
                v = v * jnp.exp(theta[names.index(key)])
            vals.append(v)
        out.append(jnp.stack(vals))
    return gains_lib.HACGains(*out)


def gains_from_theta(theta: np.ndarray, base: dict, names: Sequence[str]) -> dict:
    """numpy version of `theta_to_gains`: {m, b, k} lists of floats."""
    out = {n: list(map(float, base[n])) for n in "mbk"}
    for j, key in enumerate(names):
        out[key[0]][int(key[1]) - 1] = float(base[key[0]][int(key[1]) - 1] * np.exp(theta[j]))
    return out


class WindowAux(NamedTuple):
    """Per-rollout diagnostics of a window."""

    alive: Any  # () bool, no failure by the window end
    com: Any  # () mean CoM term (unweighted, in L^2)
    zmp: Any
    foot_z: Any
    impact: Any  # () soft peak force, body weights
    ticks: Any  # () alive ticks


def initial_carry(m, w, d0, row0, vp):
    """The scan carry of `rollout.make_tick` at a rollout's start (as `make_simulate`):
    ((split-stepped data, contacts), controller state, metrics, variant)."""
    import jax.numpy as jnp

    from mjx_landing.control import controller as ctl
    from mjx_landing.control import wbc
    from mjx_landing.plant.robot import measure_mjx
    from mjx_landing.sim import rollout

    dtype = d0.qpos.dtype
    vp = ctl.VariantParams(
        *[jnp.asarray(a, dtype) for a in vp[:3]],
        gains_lib.HACGains(*[jnp.asarray(a, dtype) for a in vp.gains]),
    )
    row0 = _cast_rows(row0, dtype)
    phys = rollout.split_initial(m, d0)  # (split-stepped data, last step's contacts)
    # put_data's contact list has int32 geom ids, an MJX step's JAX's default int (int64
    # under jax_enable_x64): cast, so the scan carry keeps its type (no-op in float32).
    c = phys[1]
    phys = (
        phys[0],
        c.replace(**{k: getattr(c, k).astype(int) for k in ("geom1", "geom2", "geom")}),
    )
    rs = measure_mjx(m, phys[0], w.idx)
    st = ctl.initial_ctrl_state(rs)
    refs, _ = ctl.walk_refs(w.sp, row0, rs, st, vp)
    warm = wbc.cold_solution(w.wcfg, w.idx, rs, refs, rollout.COLD_ITERATIONS)
    st = st._replace(warm=warm)
    n_slots = rollout.Monitor(w.idx, w.rcfg, w.swing_foot_id).n_slots
    return (phys, st, rollout.init_metrics(n_slots, dtype), vp)


def _cast_rows(rows, dtype):
    import jax
    import jax.numpy as jnp

    return jax.tree_util.tree_map(
        lambda a: jnp.asarray(a, dtype if jnp.asarray(a).dtype.kind == "f" else None), rows
    )


def make_advance(w):
    """(m, carry, rows) -> carry: the plain tick scan, no gradients (the prefix)."""
    import jax

    from mjx_landing.sim import rollout

    def advance(m, carry, rows):
        tick = rollout.make_tick(m, w)
        rows = _cast_rows(rows, carry[0][0].qpos.dtype)
        carry, _ = jax.lax.scan(lambda c, r: (tick(c, r)[0], None), carry, rows)
        return carry

    return advance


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


def make_window_loss(w, weights: LossWeights, names: Sequence[str], base: dict, mass: float):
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
        rows = _cast_rows(rows, dtype)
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


SMOOTH_ESTIMATORS = ("zeroth", "first")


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


@dataclass
class GradProblem:
    """Saved window-start states of a batch of rollouts and the compiled gradient.

    Built by `build_problem`; `value_and_grad(theta)` returns per-rollout losses,
    gradients (R, P) and WindowAux for the R = terrains x landings windows.
    """

    names: tuple[str, ...]
    base: dict
    windows: Windows
    setup: Any
    walker_grad: Any
    mx_grad_b: Any
    in_axes: Any
    carry0: Any
    rows: Any
    foot: Any
    fn: Any = None
    timings: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    rollouts: dict = field(default_factory=dict)

    @property
    def n_params(self) -> int:
        return len(self.names)

    @property
    def dtype(self):
        """The float dtype of the saved states (float32; float64 under jax_enable_x64):
        theta is passed in it, so the gradient is taken in the data's precision."""
        return self.carry0[0][0].qpos.dtype

    def value_and_grad(self, theta):
        import jax
        import jax.numpy as jnp

        if self.fn is None:
            raise RuntimeError("call compile() first")
        R = self.foot.shape[0]
        th = jnp.broadcast_to(jnp.asarray(theta, self.dtype), (R, self.n_params))  # (P,)|(R,P)
        (J, aux), g = jax.block_until_ready(
            self.fn(th, self.mx_grad_b, self.carry0, self.rows, self.foot)
        )
        return np.asarray(J), np.asarray(g), jax.tree_util.tree_map(np.asarray, aux)

    def replicate(self, n: int) -> GradProblem:
        """The same windows repeated n times (rollout r of the copy is r % R): a batch in
        which each row can get its own theta (finite differences in one call)."""
        import dataclasses

        import jax

        R = self.foot.shape[0]
        idx = np.arange(n * R) % R

        from mjx_landing.plant import terrain as terrain_lib

        samples = terrain_lib.TerrainSample(*(np.asarray(x)[idx] for x in self.extra["samples_r"]))
        mx, _ = terrain_lib.batch_model(self.extra["mx_grad"], self.extra["tile_ids"], samples)

        def rep(a):
            return a[idx]

        return dataclasses.replace(
            self,
            mx_grad_b=mx,
            carry0=jax.tree_util.tree_map(rep, self.carry0),
            rows=jax.tree_util.tree_map(rep, self.rows),
            foot=self.foot[idx],
            fn=None,
            timings={},
            extra={**self.extra, "samples_r": samples},
            rollouts={k: [v[i] for i in idx] for k, v in self.rollouts.items()},
        )

    def compile(self, weights: LossWeights | None = None, verbose: bool = True):
        import jax

        loss = make_window_loss(
            self.walker_grad,
            weights or LossWeights(),
            self.names,
            self.base,
            self.setup.idx.mass,
        )
        vg = jax.value_and_grad(loss, has_aux=True)
        fn = jax.jit(jax.vmap(vg, in_axes=(0, self.in_axes, 0, 0, 0)))
        R = self.foot.shape[0]
        import jax.numpy as jnp

        th = jnp.zeros((R, self.n_params), self.dtype)
        if verbose:
            print(
                f"compiling the gradient of {R} window(s) of {self.windows.length} ticks ...",
                flush=True,
            )
        t0 = time.perf_counter()
        self.fn = fn.lower(th, self.mx_grad_b, self.carry0, self.rows, self.foot).compile()
        self.timings["grad_compile_s"] = time.perf_counter() - t0
        return self


def _model_variants(m_c, grad_iterations: int):
    """(exact MjModel, MjModel for the differentiated window) of a terrain model."""
    import copy

    m_g = copy.deepcopy(m_c)
    m_g.opt.iterations = int(grad_iterations)
    return m_c, m_g


def build_problem(
    *,
    terrain: str,
    seed: int,
    trials: Sequence[int],
    landings: Sequence[int],
    init_gains: dict,
    names: Sequence[str],
    style: str = "HS",
    heel_angle_deg: float = 5.0,
    steps: int = 10,
    window: float = 0.3,
    start_delays: Sequence[float] = (0.0,),
    grad_solver_iterations: int = 1,
    gait_overrides: dict | None = None,
    verbose: bool = True,
) -> GradProblem:
    """Simulate every rollout (one per trial) to each window's start without gradients.

    The prefix runs the exact MJX solver at `init_gains` in chunks of `Windows.grid`
    ticks; from swing phase 0.5 of each landing on, a rollout's saved state is the last
    chunk boundary at which HAC had not yet engaged on the landing foot, or, for a
    start delay > 0, that many seconds (rounded to the grid) later (HAC then runs at the
    start gains until the window). One window per trial, landing and start delay,
    batched in that order.
    """
    import jax
    import jax.numpy as jnp
    from mujoco import mjx

    from mjx_landing.control import wbc
    from mjx_landing.plant import terrain as terrain_lib
    from mjx_landing.sim import rollout
    from mjx_landing.sim.walk import WalkSetup

    t_start = time.perf_counter()
    preset = terrain_lib.load_preset(terrain)
    gkw = dict(gait_overrides or {})
    hac_gains = gains_lib.make_gains(init_gains)
    base = WalkSetup.create(style, steps, heel_angle_deg, **gkw)
    m_c, layout, ids = terrain_lib.build_terrain_model(
        preset, base.plan.footstep_pos, base.plan.footstep_foot
    )
    rcfg = rollout.RolloutConfig(log_every=0)
    # The controller's QP runs 5 warm-started iterations a tick, not to convergence: its
    # frozen-step derivative is 15-30 % off over a window (float64 check in
    # tests/test_tune.py), so the window differentiates the unrolled solver exactly.
    # The simulated values are the same as with the default controller.
    wcfg = wbc.WBCConfig(qp_unrolled_gradient=True)
    setup = WalkSetup.create(
        style, steps, heel_angle_deg, hac=True, gains=hac_gains, m_c=m_c, rcfg=rcfg,
        wcfg=wcfg, **gkw,
    )  # fmt: skip
    win = landing_windows(setup.plan, landings, window)
    m_exact, m_grad = _model_variants(m_c, grad_solver_iterations)
    mx = mjx.put_model(m_exact)
    mx_g = mjx.put_model(m_grad)
    w = setup.walker(mx)
    w_g = setup.walker(mx_g)
    trials = np.asarray(trials, int)
    B = trials.size
    samples = terrain_lib.sample_batch(preset, layout, seed, trials)
    mx_b, in_axes = terrain_lib.batch_model(mx, ids, samples)
    d1 = setup.initial_batch()
    d0 = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (B,) + a.shape), d1)
    vp = jax.tree_util.tree_map(
        lambda a: jnp.broadcast_to(jnp.asarray(a, d1.qpos.dtype), (B,) + np.shape(a)),
        setup.variant,
    )
    sched = setup.schedule
    row0 = jax.tree_util.tree_map(lambda a: a[0], sched)
    C = win.grid
    init = jax.jit(jax.vmap(initial_carry_fn(w), in_axes=(in_axes, 0, None, 0)))
    adv = jax.jit(jax.vmap(make_advance(w), in_axes=(in_axes, 0, None)))
    if verbose:
        print(
            f"simulating {B} rollout(s) to the landing(s) {', '.join(map(str, win.landing))} "
            f"(t = {win.earliest.min() * setup.gait.dt:.2f}..{win.latest.max() * setup.gait.dt:.2f}"
            " s; compiling first) ...",
            flush=True,
        )
    t0 = time.perf_counter()
    carry = init(mx_b, d0, row0, vp)
    t = 0

    def step(carry, t):
        rows_c = jax.tree_util.tree_map(lambda a: a[t : t + C], sched)
        return adv(mx_b, carry, rows_c), t + C

    def pick(mask, a, b):
        m = jnp.asarray(mask).reshape((B,) + (1,) * (a.ndim - 1))
        return jnp.where(m, a, b)

    delays = [int(round(x / setup.gait.dt)) // C * C for x in start_delays]
    saved, start, engaged = [], [], []  # [landing][delay]
    for j in range(len(win.landing)):
        while t < win.earliest[j]:
            carry, t = step(carry, t)
        keep = [carry] * len(delays)
        s_j = [np.full(B, t) for _ in delays]
        eng_at = np.full(B, np.iinfo(np.int64).max // 2)  # first boundary with HAC engaged
        done = np.zeros(B, bool)
        while t < win.latest[j] + max(delays) and (
            not done.all() or t < eng_at.max() - C + max(delays)
        ):
            carry, t = step(carry, t)
            if t <= win.latest[j]:
                act = np.asarray(carry[1].hac.active[:, win.foot[j]])
                eng_at = np.where(~done & act, t, eng_at)
                done |= act
            for q, dl in enumerate(delays):
                upd = t <= np.minimum(eng_at - C, win.latest[j]) + dl
                keep[q] = jax.tree_util.tree_map(lambda a, b, m=upd: pick(m, a, b), carry, keep[q])
                s_j[q] = np.where(upd, t, s_j[q])
        saved.append([jax.block_until_ready(k) for k in keep])
        start.append(s_j)
        engaged.append(done)
    prefix_s = time.perf_counter() - t0
    if any(int(s.max()) + win.length > sched.com_pos.shape[0] for sj in start for s in sj):
        raise InvalidConfig("a window runs past the end of the plan; shorten --window.")
    # Batch: trial-major, then landing, then start delay.
    per, rows, foot, trial_of, st_r, eng_r, land_r, del_r = ([] for _ in range(8))
    for i in range(B):
        for j in range(len(win.landing)):
            for q, dl in enumerate(delays):
                s = int(start[j][q][i])
                per.append(jax.tree_util.tree_map(lambda a, i=i: a[i], saved[j][q]))
                rows.append(jax.tree_util.tree_map(lambda a, s=s: a[s : s + win.length], sched))
                foot.append(int(win.foot[j]))
                trial_of.append(i)
                st_r.append(s)
                eng_r.append(bool(engaged[j][i]))
                land_r.append(int(win.landing[j]))
                del_r.append(dl * float(setup.gait.dt))
    carry0 = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *per)
    rows = jax.tree_util.tree_map(lambda *a: np.stack(a), *rows)
    rep = np.asarray(trial_of)
    samples_r = terrain_lib.TerrainSample(*(np.asarray(x)[rep] for x in samples))
    mx_grad_b, in_axes_g = terrain_lib.batch_model(mx_g, ids, samples_r)
    prob = GradProblem(
        names=tuple(names),
        base={n: list(map(float, init_gains[n])) for n in "mbk"},
        windows=win,
        setup=setup,
        walker_grad=w_g,
        mx_grad_b=mx_grad_b,
        in_axes=in_axes_g,
        carry0=carry0,
        rows=rows,
        foot=jnp.asarray(np.asarray(foot, np.int32)),
    )
    td_of = {int(lnd): int(tt) for lnd, tt in zip(win.landing, win.touchdown, strict=True)}
    prob.rollouts = {
        "trial": [int(trials[i]) for i in trial_of],
        "landing": land_r,
        "start_tick": st_r,
        "start_minus_touchdown_s": [
            (s - td_of[lnd]) * float(setup.gait.dt) for s, lnd in zip(st_r, land_r, strict=True)
        ],
        "hac_engaged_in_search": eng_r,
        "start_delay_s": del_r,
    }
    prob.timings.update(prefix_s=prefix_s, build_s=time.perf_counter() - t_start)
    prob.extra = dict(
        samples=samples,
        samples_r=samples_r,
        trials=trials,
        preset=preset,
        mx_exact=mx,
        mx_grad=mx_g,
        tile_ids=ids,
    )
    return prob


def initial_carry_fn(w):
    return lambda m, d0, row0, vp: initial_carry(m, w, d0, row0, vp)


# ------------------------------------------------------------------------ tuning


def _solver_check(prob: GradProblem, weights: LossWeights, verbose: bool) -> dict:
    """Window loss at the start gains under the exact solver vs the differentiated one."""
    import jax
    import jax.numpy as jnp

    from mjx_landing.plant import terrain as terrain_lib

    ex = prob.extra
    w_exact = prob.setup.walker(ex["mx_exact"])
    loss = make_window_loss(w_exact, weights, prob.names, prob.base, prob.setup.idx.mass)
    mx_b, in_axes = terrain_lib.batch_model(ex["mx_exact"], ex["tile_ids"], ex["samples_r"])
    fn = jax.jit(jax.vmap(loss, in_axes=(0, in_axes, 0, 0, 0)))
    R = prob.foot.shape[0]
    th = jnp.zeros((R, prob.n_params), prob.dtype)
    if verbose:
        print(
            "solver check: the window loss under the exact MJX solver (compiling) ...", flush=True
        )
    J, _ = jax.block_until_ready(fn(th, mx_b, prob.carry0, prob.rows, prob.foot))
    return {"loss_exact_solver": np.asarray(J).tolist()}


def _better(a: dict, b: dict | None) -> bool:
    """Whether evaluated iterate `a` beats `b` on the training batch: fewer failed
    windows first (a loss averaged over other rollouts is not comparable), then a lower
    mean window loss. A NaN loss (every window failed) never wins."""
    if not math.isfinite(a["loss"]):
        return False
    if b is None:
        return True
    if a["n_masked"] != b["n_masked"]:
        return a["n_masked"] < b["n_masked"]
    return a["loss"] < b["loss"]


def line_scan(value_and_grad, theta, g, steps: Sequence[float], J0, G0, ok0) -> list[dict]:
    """The training loss along u = -g/|g| (log-gain units) at each step length in `steps`.

    `value_and_grad`: theta (P,) -> (J (R,), G (R, P), WindowAux), as
    `GradProblem.value_and_grad`. `g`: the tuner's direction (robust mean gradient);
    `J0` (R,), `G0` (R, P), `ok0` (R,):
    per-rollout losses, gradients and validity at theta. Each point is the mean over the
    rollouts valid both at theta and there (so it is comparable with the start), next to
    the first-order prediction mean(J0) + s mean(G0) . u: where they part, the step is
    past the scale on which the window loss is smooth (contact events, the QP's active
    set), or the gradient is wrong.
    """
    u = -np.asarray(g, float) / max(float(np.linalg.norm(g)), 1e-30)
    out = []
    for s in steps:
        J, _, aux = value_and_grad(np.asarray(theta, float) + s * u)
        ok = ok0 & np.asarray(aux.alive, bool) & np.isfinite(J)
        base = float(np.mean(J0[ok])) if ok.any() else math.nan
        slope = float(np.mean(G0[ok], axis=0) @ u) if ok.any() else math.nan
        out.append(
            {
                "step": float(s),
                "loss": float(np.mean(J[ok])) if ok.any() else math.nan,
                "loss_start": base,
                "predicted": base + s * slope,
                "loss_per_rollout": [float(x) for x in J],
                "predicted_per_rollout": [float(x) for x in J0 + s * (G0 @ u)],
                "n_valid": int(ok.sum()),
            }
        )
    return out


def optimize(
    value_and_grad,
    cfg: TuneConfig,
    base: dict,
    line_scan_steps: Sequence[float] = (),
    verbose: bool = True,
    timings: dict | None = None,
) -> tuple[list[dict], list[dict], dict]:
    """Adam with step rejection on the window loss; returns (history, line scan, best).

    `value_and_grad`: theta (P,) -> (J (R,), G (R, P), WindowAux), as
    `GradProblem.value_and_grad`. Adam (optax `scale_by_adam` after a global-norm clip of
    the robust mean gradient, `masked_mean_grad`) proposes each iterate; it is evaluated
    (the value_and_grad call that gives the next gradient) and accepted when it beats the
    best so far (`_better`). Otherwise the step is rejected: back to the best iterate and
    its Adam direction, with half the step length, which stays halved. The result is the
    best iterate, so the training loss cannot end above the start.
    """
    import jax.numpy as jnp
    import optax

    names = cfg.param_names
    timings = {} if timings is None else timings
    opt = optax.chain(optax.clip_by_global_norm(cfg.clip), optax.scale_by_adam())
    theta = np.zeros(len(names))
    state = opt.init(jnp.zeros(len(names), jnp.float32))
    lr = cfg.lr
    best = None  # the best evaluated record so far
    best_dir = None  # Adam's direction at the best iterate (unit step length)
    best_theta = theta
    step_lr, predicted = None, None
    history: list[dict] = []
    scan: list[dict] = []
    for it in range(cfg.iterations + 1):
        ti = time.perf_counter()
        J, G, aux = value_and_grad(theta)
        loss, g, ok = masked_mean_grad(J, G, aux, robust=True)
        gnorm = float(np.linalg.norm(g))
        norms = np.linalg.norm(np.where(np.isfinite(G), G, 0.0), axis=1)
        # the gradient of the mean loss (no per-rollout capping): first-order predictions
        g_mean = G[ok].mean(axis=0) if ok.any() else np.zeros(len(names))
        rec = {
            "iteration": it,
            "loss": loss,
            "loss_terms": {
                k: float(np.asarray(getattr(aux, k))[ok].mean()) if ok.any() else math.nan
                for k in ("com", "zmp", "foot_z", "impact")
            },
            "loss_per_rollout": [float(x) for x in J],
            "n_valid": int(ok.sum()),
            "n_masked": int((~ok).sum()),
            "theta": [float(x) for x in theta],
            "gains": gains_from_theta(theta, base, names),
            "grad": [float(x) for x in g],
            "grad_of_mean": [float(x) for x in g_mean],
            # whether capping the per-rollout norms (robust) turned the step direction
            # away from the gradient of the mean loss
            "cos_grad_vs_grad_of_mean": float(
                g @ g_mean / max(gnorm * float(np.linalg.norm(g_mean)), 1e-30)
            ),
            "grad_norm": gnorm,
            "grad_norm_per_rollout": [float(x) for x in norms],
            # the step that proposed this iterate: its length (log units, per Adam's
            # unit direction) and the change of the loss its gradient predicted
            "step_lr": step_lr,
            "predicted_change": predicted,
            "change": None if best is None else loss - best["loss"],
        }
        rec["accepted"] = _better(rec, best)
        if it == 0 and line_scan_steps and ok.any():
            ts = time.perf_counter()
            scan = line_scan(value_and_grad, theta, g, line_scan_steps, np.asarray(J, float), G, ok)
            timings["line_scan_s"] = time.perf_counter() - ts
        if rec["accepted"]:
            best, best_theta = rec, theta
            if it < cfg.iterations:
                d, state = opt.update(jnp.asarray(g, jnp.float32), state)
                best_dir = -np.asarray(d, float)
        elif best is not None:
            lr *= 0.5
        if best is None:  # iteration 0 failed on every window: nothing to step from
            rec["lr_next"] = None
            rec["seconds"] = time.perf_counter() - ti
            history.append(rec)
            break
        rec["lr_next"] = lr if it < cfg.iterations else None
        if it < cfg.iterations:
            theta = np.clip(best_theta + lr * best_dir, -cfg.max_log_ratio, cfg.max_log_ratio)
            step_lr = lr
            predicted = float(np.asarray(best["grad_of_mean"]) @ (theta - best_theta))
        rec["seconds"] = time.perf_counter() - ti
        history.append(rec)
        if verbose:
            verdict = "start" if it == 0 else ("accepted" if rec["accepted"] else "rejected")
            print(
                f"iteration {it:3d}: loss {loss:.5g} (valid {rec['n_valid']}/{len(J)}), "
                f"{verdict}, |grad| {gnorm:.3g}, next lr {rec['lr_next']}, "
                f"{rec['seconds']:.1f} s",
                flush=True,
            )
            for p in scan if it == 0 else ():
                print(
                    f"  line scan along -grad: step {p['step']:g}: loss {p['loss']:.5g} "
                    f"(first order {p['predicted']:.5g}, start {p['loss_start']:.5g})",
                    flush=True,
                )
    if best is None:
        best = history[0]
    return history, scan, best


def run_tune(
    cfg: TuneConfig,
    *,
    solver_check: bool = False,
    line_scan_steps: Sequence[float] = (),
    verbose: bool = True,
) -> dict:
    """Tune (`optimize`), write tune.json / tuned_gains.toml / tune.png, return the record
    (no held-out). `line_scan_steps`: step lengths of the `line_scan` at the start."""
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    names = cfg.param_names
    prob = build_problem(
        terrain=cfg.terrain,
        seed=cfg.seed,
        trials=range(cfg.terrains),
        landings=cfg.landings,
        init_gains=cfg.init_gains,
        names=names,
        style=cfg.style,
        heel_angle_deg=cfg.heel_angle_deg,
        steps=cfg.steps,
        window=cfg.window,
        grad_solver_iterations=cfg.grad_solver_iterations,
        verbose=verbose,
    )
    smooth_log: list[dict] = []
    if cfg.smooth > 0:
        R = prob.foot.shape[0]
        rep = prob.replicate(2 * cfg.smooth_samples)
        rep.compile(weights=cfg.weights, verbose=verbose)
        prob.timings.update(rep.timings)
        vg = smoothed_value_and_grad(
            rep.value_and_grad, R, prob.n_params, cfg.smooth, cfg.smooth_samples,
            cfg.smooth_estimator, seed=cfg.seed, log=smooth_log,
        )  # fmt: skip
    else:
        prob.compile(weights=cfg.weights, verbose=verbose)
        vg = prob.value_and_grad
    history, scan, best = optimize(
        vg, cfg, prob.base, line_scan_steps, verbose, timings=prob.timings
    )
    record = {
        "format": "mjx-landing-tune",
        "method": cfg.method,
        "config": _config_json(cfg),
        "params": list(names),
        "start_gains": prob.base,
        "windows": {
            "landings": prob.windows.landing.tolist(),
            "foot": prob.windows.foot.tolist(),
            "touchdown_s": (prob.windows.touchdown * prob.setup.gait.dt).tolist(),
            "search_s": [
                [a * prob.setup.gait.dt, b * prob.setup.gait.dt]
                for a, b in zip(prob.windows.earliest, prob.windows.latest, strict=True)
            ],
            "grid_ticks": prob.windows.grid,
            "ticks": prob.windows.length,
            "rollouts": prob.rollouts,
        },
        "n_rollouts": int(prob.foot.shape[0]),
        "history": history,
        "line_scan": scan,
        "smoothing": smooth_log,
        "best_iteration": best["iteration"],
        "tuned_gains": best["gains"],
        "timings": dict(prob.timings),
    }
    record["timings"]["tune_s"] = time.perf_counter() - t0
    write_gains_toml(out / "tuned_gains.toml", best["gains"], _provenance(cfg, best))
    _write_json(out / "tune.json", record)
    plot_history(record, out / "tune.png")
    if solver_check:
        ts = time.perf_counter()
        chk = _solver_check(prob, cfg.weights, verbose)
        if cfg.smooth > 0:  # history holds the smoothed loss: take the raw one at the start
            J0 = rep.value_and_grad(np.zeros(prob.n_params))[0][: prob.foot.shape[0]]
            chk["loss_grad_solver"] = [float(x) for x in J0]
        else:
            chk["loss_grad_solver"] = history[0]["loss_per_rollout"]
        record["solver_mismatch"] = chk
        record["timings"]["solver_check_s"] = time.perf_counter() - ts
        _write_json(out / "tune.json", record)
    return record


def _config_json(cfg: TuneConfig) -> dict:
    d = asdict(cfg)
    d["landings"] = list(cfg.landings)
    return d


def _provenance(cfg: TuneConfig, best: dict) -> str:
    return (
        f"tuned by mjx-landing tune --method {cfg.method}: {cfg.terrains} terrain(s) of "
        f"{cfg.terrain!r} (seed {cfg.seed}), landing(s) {', '.join(map(str, cfg.landings))}, "
        f"best of {cfg.iterations} proposed Adam step(s) (iteration {best['iteration']}, "
        f"window loss {best['loss']:.5g}), start gains {cfg.init!r}"
    )


def write_gains_toml(path: str | Path, gains: dict, comment: str = "") -> Path:
    """A gains TOML that `table2 --gains FILE.toml` (and `load_gains_file`) reads."""
    p = Path(path)
    lines = [f"# {line}" for line in comment.splitlines()] if comment else []
    lines.append("# HAC gains of eq. (13) for (z, roll, pitch): M_d, B_d, K_d diagonals.")
    lines.append("[gains]")
    for n in "mbk":
        lines.append(f"{n} = [{', '.join(repr(float(x)) for x in gains[n])}]")
    p.write_text("\n".join(lines) + "\n")
    gains_lib.make_gains(load_gains_file(p))  # round-trip check
    return p


def _write_json(path: Path, obj) -> None:
    def clean(x):
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [clean(v) for v in x]
        if isinstance(x, np.generic):
            return clean(x.item())
        return x

    path.write_text(json.dumps(clean(obj), indent=2) + "\n")


def plot_history(record: dict, path: str | Path) -> Path:
    """tune.png: loss (its terms, accepted and rejected iterates, step length), gains
    (relative to the start) vs iteration, and the line scan when there is one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = record["history"]
    scan = record.get("line_scan") or []
    it = np.array([r["iteration"] for r in h])
    acc = np.array([bool(r["accepted"]) for r in h])
    loss = np.array([r["loss"] for r in h], float)
    fig, axes = plt.subplots(1, 3 if scan else 2, figsize=(16 if scan else 11, 4.2))
    a0, a1 = axes[0], axes[1]
    best_so_far = [min(loss[: i + 1][acc[: i + 1]], default=np.nan) for i in range(len(h))]
    a0.plot(it, best_so_far, "k-", lw=1.2, label="best so far")
    a0.plot(it[acc], loss[acc], "ko", ms=4, label="accepted")
    a0.plot(it[~acc], loss[~acc], "rx", ms=6, label="rejected")
    wts = record["config"]["weights"]
    for k, st in zip(("com", "zmp", "foot_z", "impact"), ("--", ":", "-.", "--"), strict=True):
        a0.plot(it, [wts[k] * r["loss_terms"][k] for r in h], st, lw=0.8, label=f"{wts[k]:g} x {k}")
    a0.xaxis.get_major_locator().set_params(integer=True)
    a0.axvline(record["best_iteration"], color="0.6", lw=0.8)
    a0.set_xlabel("iteration")
    a0.set_ylabel("window loss (mean over valid rollouts)")
    a0.legend(fontsize=7, loc="upper left")
    a0.set_title("loss")
    lr = [r.get("step_lr") for r in h]
    if any(x is not None for x in lr):
        a0r = a0.twinx()
        a0r.step(it, [np.nan if x is None else x for x in lr], "b-", where="mid", lw=0.8)
        a0r.set_yscale("log")
        a0r.set_ylabel("step length of the proposal (log-gain units)", color="b", fontsize=8)
    base = record["start_gains"]
    for key in record["params"]:
        n, i = key[0], int(key[1]) - 1
        a1.plot(it, [r["gains"][n][i] / base[n][i] for r in h], "-o", ms=3, label=key)
    a1.set_yscale("log")
    a1.xaxis.get_major_locator().set_params(integer=True)
    a1.axhline(1.0, color="0.6", lw=0.8)
    a1.set_xlabel("iteration")
    a1.set_ylabel("gain / start gain (evaluated iterate)")
    a1.legend(fontsize=8, ncol=2)
    a1.set_title("gains")
    if scan:
        a2 = axes[2]
        st = [p_["step"] for p_ in scan]
        a2.plot(st, [p_["loss"] - p_["loss_start"] for p_ in scan], "k-o", ms=4, label="measured")
        a2.plot(st, [p_["predicted"] - p_["loss_start"] for p_ in scan], "b--", label="first order")
        a2.axhline(0.0, color="0.6", lw=0.8)
        a2.set_xscale("log")
        # symlog: the prediction can be orders of magnitude off (exploding gradients)
        a2.set_yscale("symlog", linthresh=0.01)
        a2.set_xlabel("step along -gradient (log-gain units)")
        a2.set_ylabel("loss change from the start gains")
        a2.legend(fontsize=8)
        a2.set_title("line scan at the start")
    fig.suptitle(
        f"mjx-landing tune: {record['config']['terrain']}, "
        f"{record['n_rollouts']} window(s) of {record['windows']['ticks']} ticks"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


# ------------------------------------------------------------------------ held out


def _name_ok(name: str) -> str:
    import re

    s = re.sub(r"[^A-Za-z0-9_.+-]", "_", name) or "compare"
    return s if s not in (*gains_lib.GAIN_SETS, "none", TUNED_NAME, FINAL_NAME) else f"{s}_file"


def holdout_spec(cfg: TuneConfig, tuned: dict, final: dict | None = None):
    """The sweep of the held-out comparison: tuned, proposed (and --compare) gains.

    `final`: the last iterate, added as gain set "final" when it is not the tuned one.
    """
    from mjx_landing.campaign import sweep

    gain_sets: list = [{"name": TUNED_NAME, **tuned}, "proposed"]
    if final is not None and final != tuned:
        gain_sets.insert(1, {"name": FINAL_NAME, **final})
    if cfg.compare_gains is not None:
        gain_sets.append({"name": _name_ok(Path(cfg.compare).stem), **cfg.compare_gains})
    exp = _name_ok(Path(cfg.terrain).stem) if cfg.terrain.endswith(".toml") else cfg.terrain
    d = {
        "name": "tune_holdout",
        "description": "mjx-landing tune: held-out comparison of gain sets",
        "seed": cfg.holdout_seed,
        "terrains": cfg.holdout,
        "steps": cfg.steps,
        "chunk_size": cfg.holdout * len(gain_sets),
        "experiments": [{"name": exp, "terrain": cfg.terrain}],
        "variants": [f"{cfg.style}+HAC"],
        "gains": gain_sets,
        "heel_angles_deg": [cfg.heel_angle_deg if cfg.style == "HS" else 5.0],
    }
    return sweep.SweepSpec.from_dict(d, source="mjx-landing tune (held-out terrains)")


def evaluate_holdout(cfg: TuneConfig, tuned: dict, final: dict | None = None, verbose=True):
    """Full rollouts of each gain set on the held-out terrains (a sweep in out/holdout)."""
    import shutil

    from mjx_landing.analysis import stats
    from mjx_landing.campaign import sweep
    from mjx_landing.sim import runner as experiment

    spec = holdout_spec(cfg, tuned, final)
    folder = Path(cfg.out) / "holdout"
    sj = folder / "sweep.json"
    if sj.is_file():
        try:
            fp = json.loads(sj.read_text()).get("fingerprint")
        except (OSError, ValueError):
            fp = None
        if fp != spec.fingerprint:  # an earlier tune's comparison: replaced
            shutil.rmtree(folder)
    if verbose:
        print(
            f"held-out terrains: {spec.n_rollouts} full rollouts ({cfg.holdout} terrain(s) of "
            f"seed {cfg.holdout_seed} x {len(spec.gains)} gain sets) ...",
            flush=True,
        )
    runner = experiment.ChunkRunner(spec.chunk_size, verbose=verbose)
    t0 = time.perf_counter()
    df = sweep.run_sweep(spec, folder, runner, progress=verbose, meta={"command": "tune"})
    cells = stats.cell_table(df, ("experiment", "variant", "gains"))
    tests = {}
    for g in spec.gains:
        if g.name == TUNED_NAME:
            continue
        r = stats.paired(df, {"gains": TUNED_NAME}, {"gains": g.name})
        tests[g.name] = {"tuned_only": r.a_only, "other_only": r.b_only, "p_value": r.p_value}
    means = (
        df.groupby("gains")[
            [
                "com_error_rms_m",
                "zmp_error_rms_m",
                "foot_z_error_m",
                "peak_impact_force_n",
                "slip_max_m",
            ]
        ]
        .mean()
        .reset_index()
    )
    return {
        "folder": str(folder),
        "seed": cfg.holdout_seed,
        "terrains": cfg.holdout,
        "seconds": time.perf_counter() - t0,
        "compile_s": sum(
            getattr(c, "compile_s", 0.0) for c in getattr(runner, "_cache", {}).values()
        ),
        "cells": cells.to_dict("records"),
        "mean_errors": means.to_dict("records"),
        "mcnemar_vs_tuned": tests,
    }


# ------------------------------------------------------------------------ report


def write_markdown(record: dict, path: str | Path, command: str = "") -> Path:
    """tune.md: set-up, horizon, iterations, gains and the held-out comparison."""
    c = record["config"]
    h = record["history"]
    win = record["windows"]
    lines = [
        "# mjx-landing tune",
        "",
        f"Command: `{command}`" if command else "",
        "",
        f"Gradient tuning (`jax.grad` through MJX, the whole-body QP and HAC; Adam with "
        f"step rejection, lr {c['lr']}, clip {c['clip']}) of {', '.join(record['params'])} on "
        f"{c['terrains']} terrain(s) of `{c['terrain']}` (seed {c['seed']}), "
        f"{c['style']}+HAC, start gains `{c['init']}`.",
        "",
        *(
            [
                f"Smoothed loss: J_s(theta) = E J(theta + {c['smooth']:g} eps), eps ~ N(0, I) "
                f"in log-gain units, {c['smooth_samples']} antithetic pair(s) per window drawn "
                f"once (common random numbers); step direction from the "
                f"`{c['smooth_estimator']}`-order estimate (zeroth: loss differences along "
                "eps; first: mean jax.grad at the perturbed gains). Every loss below is J_s. "
                "Cosine between the two estimates per evaluation: "
                + ", ".join(f"{r['cos_zeroth_first']:.2f}" for r in record.get("smoothing", []))
                + ".",
                "",
            ]
            if c.get("smooth", 0) > 0
            else []
        ),
        "## Horizon",
        "",
        f"Landing(s) {', '.join(map(str, win['landings']))} (planned touchdown "
        f"{', '.join(f'{t:.3f}' for t in win['touchdown_s'])} s). Each rollout's window starts "
        f"on a {win['grid_ticks']}-tick grid at the last point before HAC engages on the "
        "landing foot (searched from swing phase 0.5, where HAC's window opens, to 0.2 s "
        f"after the planned touchdown) and runs {win['ticks']} control ticks, each "
        "`jax.checkpoint`ed. Window start - planned touchdown [s]: "
        f"{', '.join(f'{x:+.3f}' for x in win['rollouts']['start_minus_touchdown_s'])}; HAC "
        f"engaged in the search in {sum(win['rollouts']['hac_engaged_in_search'])} of "
        f"{len(win['rollouts']['hac_engaged_in_search'])}. The state at the window start is "
        "simulated once without gradients at the start gains (exact MJX solver); inside the "
        f"window MJX's constraint solver runs {c['grad_solver_iterations']} Newton "
        "iteration(s) per physics step (reverse-mode AD cannot go through its while loop).",
        "",
        "## Iterations",
        "",
        f"Loss J = {c['weights']['com']:g} com + {c['weights']['zmp']:g} zmp + "
        f"{c['weights']['foot_z']:g} foot_z + {c['weights']['impact']:g} impact (the terms "
        "below are unweighted: mean squared errors in cm^2, soft peak force in body weights).",
        "",
        "Each iterate is proposed by an Adam step (length `step`, log-gain units per unit "
        "Adam direction) from the best iterate so far and evaluated; it is accepted when it "
        "has fewer failed windows, or as many and a lower loss; otherwise rejected: the next "
        "proposal goes back to the best iterate with half the step. `predicted`: the change "
        "of the loss that the gradient (of the mean) at the best iterate predicts for the "
        "step; `change`: the measured one; `cos`: cosine between the tuner's gradient "
        "(per-rollout norms capped at the median) and the gradient of the mean loss.",
        "",
        "| it | loss | com | zmp | foot_z | impact | valid | grad norm | cos | step | "
        "predicted | change | verdict | s |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|",
    ]

    def num(x, f=".3g"):
        return "-" if x is None else format(x, f)

    for r in h:
        t = r["loss_terms"]
        verdict = "start" if r["iteration"] == 0 else ("accepted" if r["accepted"] else "rejected")
        lines.append(
            f"| {r['iteration']} | {r['loss']:.5g} | {t['com']:.4g} | {t['zmp']:.4g} | "
            f"{t['foot_z']:.4g} | {t['impact']:.4g} | {r['n_valid']}/{r['n_valid'] + r['n_masked']}"
            f" | {r['grad_norm']:.3g} | {num(r.get('cos_grad_vs_grad_of_mean'), '.2f')} | "
            f"{num(r.get('step_lr'))} | "
            f"{num(r.get('predicted_change'), '+.3g')} | {num(r.get('change'), '+.3g')} | "
            f"{verdict} | {r['seconds']:.1f} |"
        )
    scan = record.get("line_scan") or []
    if scan:
        lines += [
            "",
            "Line scan at the start gains, along minus the tuner's gradient direction "
            "(unit vector in log-gain space), mean over the windows valid at both ends:",
            "",
            "| step | loss | first-order prediction | change | predicted change |",
            "|---:|---:|---:|---:|---:|",
        ]
        for p_ in scan:
            lines.append(
                f"| {p_['step']:g} | {p_['loss']:.5g} | {p_['predicted']:.5g} | "
                f"{p_['loss'] - p_['loss_start']:+.3g} | "
                f"{p_['predicted'] - p_['loss_start']:+.3g} |"
            )
    lines += [
        "",
        f"Tuned gains: iteration {record['best_iteration']} (the best accepted iterate).",
        "",
        "| gain | start | tuned | ratio |",
        "|---|---:|---:|---:|",
    ]
    s, tg = record["start_gains"], record["tuned_gains"]
    for n in "mbk":
        for i in range(3):
            lines.append(
                f"| {n}{i + 1} | {s[n][i]:.4g} | {tg[n][i]:.4g} | {tg[n][i] / s[n][i]:.3f} |"
            )
    ho = record.get("holdout")
    lines += ["", "## Held-out terrains", ""]
    if ho is None:
        lines.append("Not run (`--holdout 0`).")
    else:
        lines += [
            f"{ho['terrains']} terrain(s) of seed {ho['seed']} (training seed {c['seed']}), "
            f"full {c['steps']}-step rollouts (`experiment.ChunkRunner`), in `{ho['folder']}`. "
            "`tuned`: the selected (best accepted) iterate.",
            "",
            "| gains | success (Wilson 95 %) | failures | median CoM RMS [cm] | median ZMP RMS "
            "[cm] | median foot z err [cm] | median peak force [N] |",
            "|---|---|---|---:|---:|---:|---:|",
        ]
        for r in ho["cells"]:
            lines.append(
                f"| {r['gains']} | {r['cell']} | {r.get('failures') or '-'} | "
                f"{100 * r['median_com_error_rms_m']:.2f} | "
                f"{100 * r['median_zmp_error_rms_m']:.2f} | "
                f"{100 * r['median_foot_z_error_m']:.2f} | "
                f"{r['median_peak_impact_force_n']:.0f} |"
            )
        lines.append("")
        for g, t in ho["mcnemar_vs_tuned"].items():
            lines.append(
                f"- tuned vs {g}: only tuned succeeded on {t['tuned_only']}, only {g} on "
                f"{t['other_only']}; exact McNemar p = {t['p_value']:.3g}"
            )
    if "solver_mismatch" in record:
        sm = record["solver_mismatch"]
        lines += [
            "",
            "## Solver mismatch",
            "",
            f"Window loss at the start gains, exact solver {sm['loss_exact_solver']} vs "
            f"{c['grad_solver_iterations']} Newton iteration(s) {sm['loss_grad_solver']}.",
        ]
    tm = record["timings"]
    lines += ["", "## Timings", ""] + [f"- {k}: {v:.1f} s" for k, v in tm.items()]
    p = Path(path)
    p.write_text("\n".join(lines) + "\n")
    return p


# ------------------------------------------------------------------------ CLI


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the `tune` command to the CLI's subparsers; sets func=cmd_tune."""
    p = subparsers.add_parser(
        "tune", help="tune the HAC gains by gradient descent through the MJX rollout"
    )
    p.add_argument("--method", default="grad", help="grad (Adam on jax.grad of the landing loss)")
    p.add_argument("--terrain", default="exp2", help="terrain preset or .toml (default exp2)")
    p.add_argument("--terrains", type=int, default=4, help="training terrains per batch")
    p.add_argument("--iterations", type=int, default=20, help="Adam steps")
    p.add_argument("--seed", type=int, default=0, help="master seed of the training terrains")
    p.add_argument("--lr", type=float, default=0.05, help="Adam step size in log-gain units")
    p.add_argument(
        "--landings",
        type=int,
        nargs="+",
        default=None,
        help="1-based landings to differentiate (default: the preset's first tile)",
    )
    p.add_argument(
        "--window",
        type=float,
        default=0.3,
        help="s of rollout differentiated per landing, from just before HAC engages (0.3)",
    )
    p.add_argument("--tune-mass", action="store_true", help="also tune m1..m3")
    p.add_argument("--init", default="proposed", help="start gains: a gain set or FILE.toml")
    p.add_argument("--style", default="HS", help="HS (heel strike, default) or FF")
    p.add_argument("--heel-angle", type=float, default=5.0, help="HS heel-strike angle, deg")
    p.add_argument("--steps", type=int, default=10, help="walking steps per rollout")
    p.add_argument("--clip", type=float, default=1.0, help="gradient global-norm clip")
    p.add_argument(
        "--smooth", type=float, default=0.0,
        help="std of Gaussian log-gain perturbations smoothing the loss (0: none)",
    )  # fmt: skip
    p.add_argument(
        "--smooth-samples", type=int, default=2,
        help="antithetic perturbation pairs per window (with --smooth)",
    )  # fmt: skip
    p.add_argument(
        "--smooth-estimator", default="zeroth",
        help="zeroth (loss differences, sees contact jumps) or first (mean jax.grad)",
    )  # fmt: skip
    p.add_argument(
        "--max-log-ratio",
        type=float,
        default=math.log(10.0),
        help="bound on |ln(gain / start gain)| (default ln 10)",
    )
    p.add_argument(
        "--holdout",
        type=int,
        default=None,
        help="held-out terrains for the comparison (default --terrains; 0: none)",
    )
    p.add_argument(
        "--holdout-seed",
        type=int,
        default=None,
        help="seed of the held-out terrains (default --seed + 1)",
    )
    p.add_argument("--compare", default=None, help="gains FILE.toml to compare (e.g. from doe)")
    p.add_argument(
        "--line-scan",
        type=float,
        nargs="+",
        default=None,
        metavar="STEP",
        help="diagnostic: the training loss along -gradient at these log-gain step lengths, "
        "at the start gains (tune.json, tune.md)",
    )
    p.add_argument(
        "--solver-check",
        action="store_true",
        help="also evaluate the window loss under the exact MJX solver",
    )
    p.add_argument("--out", required=True, help="output directory")
    p.set_defaults(func=cmd_tune)
    return p


def cmd_tune(args: argparse.Namespace) -> int:
    """`mjx-landing tune`: validate (InvalidConfig before anything compiles), tune, report."""
    import shlex
    import sys

    cfg = config_from_args(args)
    scan = tuple(getattr(args, "line_scan", None) or ())
    if not all(_finite(x) and x > 0 for x in scan):
        raise InvalidConfig(f"--line-scan steps must be positive numbers, got {list(scan)}.")
    t0 = time.perf_counter()
    record = run_tune(
        cfg, solver_check=bool(getattr(args, "solver_check", False)), line_scan_steps=scan
    )
    out = Path(cfg.out)
    if cfg.holdout > 0:
        # The best iterate only: the last evaluated one may be a rejected step.
        record["holdout"] = evaluate_holdout(cfg, record["tuned_gains"])
    record["timings"]["total_s"] = time.perf_counter() - t0
    _write_json(out / "tune.json", record)
    command = shlex.join(["mjx-landing", *sys.argv[1:]]) if sys.argv else ""
    write_markdown(record, out / "tune.md", command)
    best = record["history"][record["best_iteration"]]
    print(
        f"tuned gains: iteration {record['best_iteration']}, window loss {best['loss']:.5g} "
        f"(start {record['history'][0]['loss']:.5g})"
    )
    g = record["tuned_gains"]
    print("  " + ", ".join(f"{n}{i + 1}={g[n][i]:.4g}" for n in "bkm" for i in range(3)))
    if "holdout" in record:
        for r in record["holdout"]["cells"]:
            print(f"  held-out {r['gains']:>10s}: {r['cell']}")
    print(
        f"wrote {out}/tune.json, tuned_gains.toml, tune.png, tune.md "
        f"({record['timings']['total_s']:.0f} s)"
    )
    return 0
