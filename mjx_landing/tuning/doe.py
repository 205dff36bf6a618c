"""Design of experiments over the HAC admittance gains: ``mjx-landing doe``.

The factors are HAC gains (``b1``-``b3``, ``k1``-``k3`` and optionally ``m1``-``m3``:
the z, roll and pitch diagonals of B_d, K_d and M_d, see :mod:`mjx_landing.config.gains`),
coded in log units within the ranges of a TOML file (default ``sweeps/doe.toml``, the
span of Table I): ``x = -1`` at the low end, ``+1`` at the high end, ``0`` at the
geometric mean. Designs come from maintained libraries, never hand-written:
``scipy.stats.qmc`` (``lhs``, ``sobol``) and ``pyDOE3`` (``factorial``, ``fracfact``,
``ccd``), all seeded.

Every design point is an inline gain set (``p000``, ``p001``, ...) of one
:class:`mjx_landing.campaign.sweep.SweepSpec`, so that every point walks the same paired
terrains and the run is chunked, resumable and shows progress
(:func:`mjx_landing.campaign.sweep.run_sweep`, folder ``DIR/design``). The responses per point
are the success ratio (Wilson interval) and the means over its successful rollouts of
the foot z position and velocity errors, the CoM and ZMP errors and the peak impact
force. The analysis fits a binomial logit GLM for success and quadratic OLS models of
the log errors in the coded factors, draws main-effect, interaction and Pareto plots,
recommends gains (rule: :data:`SCALARIZATION`) and confirms them against Table I's
``proposed`` set on fresh terrains (folder ``DIR/confirm``): paired exact McNemar test
of success and paired Wilcoxon signed-rank tests of the errors.

Files in ``--out DIR``: ``design/`` and ``confirm/`` (sweep folders, resumable),
``doe.parquet`` (the design's results, one row per point and rollout, with ``point``,
gains ``m1``..``k3`` and coded factors ``x_<gain>``), ``design.csv`` (the points),
``responses.csv`` (per-point responses and the Pareto flag), ``best_gains.toml`` (for
``mjx-landing table2 --gains``), ``confirm.csv``, ``doe.json`` (summary), ``doe.md`` and
its PNG plots (``doe_main_effects.png``, ``doe_interactions_*.png``, ``doe_pareto.png``).

This module imports neither JAX nor MuJoCo; :func:`cmd_doe` imports the simulator
(:mod:`mjx_landing.sim.runner`) only after every argument has been checked.

Config file (TOML; unknown keys are rejected):

==================== ===================================================================
key                  meaning
==================== ===================================================================
``name``             str, optional: label (default: the file stem)
``description``      str, optional
``terrain``          terrain preset name or .toml path (default ``exp2``; ``--terrain``)
``variant``          ``FF+HAC`` or ``HS+HAC`` (default ``HS+HAC``; ``--variant``)
``heel_angle_deg``   heel-strike angle of HS variants, 0..18 (default 5)
``steps``            walking steps per rollout (default 10)
``[factors]``        ``gain = [lo, hi]`` with 0 < lo < hi, gains from m1..m3, b1..b3, k1..k3
``[fixed]``          ``gain = value`` for gains that are not factors (default: ``proposed``)
``[design]``         ``levels`` (factorial, >= 2, default 2), ``center_points`` (0 or 1,
                     default 1; factorial, fracfact and ccd), ``resolution`` (fracfact,
                     >= 3, default 5), ``ccd_face`` (``faced`` or ``inscribed``)
``[analysis]``       ``model`` (``auto``, ``quadratic``, ``pure-quadratic``,
                     ``interaction``, ``linear``), ``success_tolerance`` (0..1, default
                     0.02), ``candidates`` (default 4096), ``ridge_alpha`` (default 0.05),
                     ``[analysis.weights]`` (response = weight >= 0; unlisted
                     responses keep :data:`DEFAULT_WEIGHTS`)
``[confirm]``        ``seed_offset`` (int > 0, default 1000): confirmation terrains use
                     seed ``--seed + seed_offset``
==================== ===================================================================
"""

from __future__ import annotations

import argparse
import json
import math
import numbers
import re
import sys
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from mjx_landing.config import paths
from mjx_landing.config.files import read_toml
from mjx_landing.errors import InvalidConfig

__all__ = [
    "DEFAULT_CONFIG",
    "DEFAULT_WEIGHTS",
    "DESIGNS",
    "GAIN_KEYS",
    "MODEL_KINDS",
    "RESPONSES",
    "SCALARIZATION",
    "ConfirmResult",
    "DoeConfig",
    "DoeResult",
    "Factor",
    "FittedModel",
    "Recommendation",
    "Surface",
    "add_parser",
    "chunk_size_for",
    "cmd_doe",
    "coded_to_gains",
    "compare_confirmation",
    "config_from_dict",
    "confirm_spec",
    "design_results",
    "design_spec",
    "fit_surface",
    "gains_to_coded",
    "load_config",
    "make_design",
    "pareto_front",
    "point_names",
    "point_responses",
    "recommend",
    "run_doe",
    "stage_chunk_size",
    "write_best_gains",
]

#: Design types of ``--design``.
DESIGNS: tuple[str, ...] = ("lhs", "sobol", "factorial", "fracfact", "ccd")
#: Gain names, in the column order of ``doe.parquet``.
GAIN_KEYS: tuple[str, ...] = tuple(f"{n}{i}" for n in "mbk" for i in (1, 2, 3))
#: Error responses modelled by OLS (per point: mean over its successful rollouts).
RESPONSES: tuple[str, ...] = (
    "foot_z_error_m",
    "foot_z_vel_error_mps",
    "com_error_rms_m",
    "zmp_error_rms_m",
    "peak_impact_force_n",
)
#: Default weights of the scalarized objective.
DEFAULT_WEIGHTS: dict[str, float] = {
    "foot_z_error_m": 1.0,
    "foot_z_vel_error_mps": 1.0,
    "com_error_rms_m": 1.0,
    "zmp_error_rms_m": 1.0,
    "peak_impact_force_n": 0.5,
}
#: Response-surface model kinds, richest first (``auto`` picks the first estimable one).
MODEL_KINDS: tuple[str, ...] = ("quadratic", "pure-quadratic", "interaction", "linear")
DEFAULT_CONFIG = paths.sweeps_dir() / "doe.toml"
#: How the recommendation is chosen (also written into doe.md).
SCALARIZATION = (
    "Among candidate gains inside the factor ranges (a scrambled Sobol set of coded points "
    "plus the design points), keep those whose predicted success probability is within "
    "`success_tolerance` of the best predicted success; among them pick the one that "
    "minimizes J(x) = sum_j w_j * yhat_j(x) / ref_j / sum_j w_j, where yhat_j is the "
    "response surface of error j, ref_j the median of its per-point means over the design "
    "and w_j the weights of [analysis.weights]. Gains are then rounded to 4 significant "
    "digits."
)

_HAC_VARIANTS = ("FF+HAC", "HS+HAC")
_TOP_KEYS = (
    "name",
    "description",
    "terrain",
    "variant",
    "heel_angle_deg",
    "steps",
    "factors",
    "fixed",
    "design",
    "analysis",
    "confirm",
)
_DESIGN_KEYS = ("levels", "center_points", "resolution", "ccd_face")
_ANALYSIS_KEYS = ("model", "success_tolerance", "candidates", "ridge_alpha", "weights")
_CONFIRM_KEYS = ("seed_offset",)
_CCD_FACES = {"faced": "ccf", "inscribed": "cci"}
_MAX_POINTS = 10000
_NAME_RE = re.compile(r"^[A-Za-z0-9_.+-]+$")
_DISPLAY: dict[str, tuple[str, float]] = {
    "success": ("success ratio", 1.0),
    "foot_z_error_m": ("foot z error [mm]", 1e3),
    "foot_z_vel_error_mps": ("foot z vel error [mm/s]", 1e3),
    "com_error_rms_m": ("CoM error RMS [mm]", 1e3),
    "zmp_error_rms_m": ("ZMP error RMS [mm]", 1e3),
    "peak_impact_force_n": ("peak impact force [N]", 1.0),
}
_FOOT = ("foot_z_error_m", "foot_z_vel_error_mps")
_BODY = ("com_error_rms_m", "zmp_error_rms_m")


# --------------------------------------------------------------------------- config


@dataclass(frozen=True)
class Factor:
    """A gain varied in log units: coded ``-1`` at ``lo``, ``+1`` at ``hi``."""

    name: str
    lo: float
    hi: float

    @property
    def center(self) -> float:
        """Log of the geometric mean of the range (coded 0)."""
        return 0.5 * (math.log(self.lo) + math.log(self.hi))

    @property
    def half_width(self) -> float:
        return 0.5 * (math.log(self.hi) - math.log(self.lo))

    def to_gain(self, x):
        return np.exp(self.center + self.half_width * np.asarray(x, np.float64))

    def to_coded(self, g):
        return (np.log(np.asarray(g, np.float64)) - self.center) / self.half_width


@dataclass(frozen=True)
class DoeConfig:
    """A validated DOE config (see the module docstring); build with :func:`load_config`."""

    factors: tuple[Factor, ...]
    fixed: tuple[tuple[str, float], ...]
    """``(gain, value)`` of every gain that is not a factor, in :data:`GAIN_KEYS` order."""
    name: str = "doe"
    description: str = ""
    terrain: str = "exp2"
    variant: str = "HS+HAC"
    heel_angle_deg: float = 5.0
    steps: int = 10
    levels: int = 2
    center_points: int = 1
    resolution: int = 5
    ccd_face: str = "faced"
    model: str = "auto"
    success_tolerance: float = 0.02
    candidates: int = 4096
    ridge_alpha: float = 0.05
    weights: tuple[tuple[str, float], ...] = tuple(DEFAULT_WEIGHTS.items())
    confirm_seed_offset: int = 1000
    source: str = field(default="<dict>", compare=False)

    @property
    def factor_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.factors)

    @property
    def weights_dict(self) -> dict[str, float]:
        return dict(self.weights)

    @property
    def experiment_name(self) -> str:
        """Experiment label of the sweeps: the preset name (or a path's stem)."""
        ref = self.terrain
        if ref.endswith(".toml") or "/" in ref or "\\" in ref:
            ref = Path(ref).stem
        return re.sub(r"[^A-Za-z0-9_.+-]", "_", ref) or "terrain"

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "terrain": self.terrain,
            "variant": self.variant,
            "heel_angle_deg": self.heel_angle_deg,
            "steps": self.steps,
            "factors": {f.name: [f.lo, f.hi] for f in self.factors},
            "fixed": dict(self.fixed),
            "design": {
                "levels": self.levels,
                "center_points": self.center_points,
                "resolution": self.resolution,
                "ccd_face": self.ccd_face,
            },
            "analysis": {
                "model": self.model,
                "success_tolerance": self.success_tolerance,
                "candidates": self.candidates,
                "ridge_alpha": self.ridge_alpha,
                "weights": self.weights_dict,
            },
            "confirm": {"seed_offset": self.confirm_seed_offset},
        }


def _is_int(v: Any) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _is_num(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)


def _table(d: Mapping, key: str, allowed: Sequence[str] | None, src: str) -> dict:
    v = d.get(key, {})
    if not isinstance(v, Mapping):
        raise InvalidConfig(f"{src}: '{key}' must be a table [{key}], got {v!r}.")
    if allowed is not None:
        unknown = sorted(set(v) - set(allowed))
        if unknown:
            raise InvalidConfig(
                f"{src}: [{key}] has unknown key(s) {', '.join(unknown)}; allowed keys are "
                f"{', '.join(allowed)}."
            )
    return dict(v)


def _terrain_exists(ref: str) -> bool:
    from mjx_landing.campaign import sweep

    if ref.endswith(".toml") or "/" in ref or "\\" in ref:
        return Path(ref).is_file()
    return (sweep.TERRAINS_DIR / f"{ref}.toml").is_file()


def config_from_dict(
    d: Mapping[str, Any],
    source: str = "<dict>",
    *,
    terrain: str | None = None,
    variant: str | None = None,
) -> DoeConfig:
    """Validate a DOE config (the TOML's content); ``terrain``/``variant`` override it.

    Raises :class:`InvalidConfig` with one sentence naming ``source``, the key and the fix.
    """
    from mjx_landing.config import gains as gains_lib

    src = source
    if not isinstance(d, Mapping):
        raise InvalidConfig(f"{src}: a DOE config must be a table of keys, got {d!r}.")
    unknown = sorted(set(d) - set(_TOP_KEYS))
    if unknown:
        raise InvalidConfig(
            f"{src}: unknown key(s) {', '.join(unknown)}; allowed keys are {', '.join(_TOP_KEYS)}."
        )
    name = d.get("name", "doe")
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise InvalidConfig(
            f"{src}: 'name' must be a label of letters, digits and _ . + -, got {name!r}."
        )
    description = d.get("description", "")
    if not isinstance(description, str):
        raise InvalidConfig(f"{src}: 'description' must be a string, got {description!r}.")

    terrain_v = d.get("terrain", "exp2") if terrain is None else terrain
    where_t = "--terrain" if terrain is not None else f"{src}: 'terrain'"
    if not isinstance(terrain_v, str) or not terrain_v:
        raise InvalidConfig(f"{where_t} must be a terrain preset name or a .toml path.")
    if not _terrain_exists(terrain_v):
        from mjx_landing.campaign import sweep

        known = ", ".join(sorted(p.stem for p in sweep.TERRAINS_DIR.glob("*.toml"))) or "none"
        raise InvalidConfig(
            f"{where_t} = {terrain_v!r} is neither a terrain preset (available: {known}) nor "
            "an existing .toml file; fix the name or path."
        )
    variant_v = d.get("variant", "HS+HAC") if variant is None else variant
    where_v = "--variant" if variant is not None else f"{src}: 'variant'"
    if variant_v not in _HAC_VARIANTS:
        raise InvalidConfig(
            f"{where_v} = {variant_v!r} is not a variant with HAC gains; use "
            f"{' or '.join(_HAC_VARIANTS)}."
        )
    heel = d.get("heel_angle_deg", 5.0)
    if not _is_num(heel) or not 0.0 <= heel <= 18.0:
        raise InvalidConfig(f"{src}: 'heel_angle_deg' must be a number in 0..18, got {heel!r}.")
    steps = d.get("steps", 10)
    if not _is_int(steps) or steps < 1:
        raise InvalidConfig(f"{src}: 'steps' must be an integer > 0, got {steps!r}.")

    raw_f = _table(d, "factors", GAIN_KEYS, src)
    if not raw_f:
        raise InvalidConfig(
            f"{src}: [factors] is empty; list at least one gain as name = [lo, hi] "
            f"(gains: {', '.join(GAIN_KEYS)})."
        )
    factors = []
    for key in GAIN_KEYS:  # canonical order
        if key not in raw_f:
            continue
        v = raw_f[key]
        if not isinstance(v, list | tuple) or len(v) != 2 or not all(_is_num(x) for x in v):
            raise InvalidConfig(
                f"{src}: factor {key} must be a range [lo, hi] of two finite numbers, got {v!r}."
            )
        lo, hi = float(v[0]), float(v[1])
        if lo <= 0.0 or hi <= 0.0:
            raise InvalidConfig(
                f"{src}: factor {key} = [{lo:g}, {hi:g}] must be positive (factors are coded "
                "in log units); give a range with 0 < lo < hi."
            )
        if lo > hi:
            raise InvalidConfig(
                f"{src}: factor {key} = [{lo:g}, {hi:g}] has lo > hi; write it as [{hi:g}, {lo:g}]."
            )
        if lo == hi:
            raise InvalidConfig(
                f"{src}: factor {key} = [{lo:g}, {hi:g}] has an empty range; move it to "
                f"[fixed] as {key} = {lo:g} or widen it."
            )
        factors.append(Factor(key, lo, hi))

    raw_x = _table(d, "fixed", GAIN_KEYS, src)
    both = sorted(set(raw_x) & set(raw_f))
    if both:
        raise InvalidConfig(
            f"{src}: {', '.join(both)} is both a factor and fixed; keep it in one of "
            "[factors] and [fixed]."
        )
    proposed = gains_lib.GAIN_SETS["proposed"]
    fixed = []
    for key in GAIN_KEYS:
        if key in raw_f:
            continue
        v = raw_x.get(key, proposed[key[0]][int(key[1]) - 1])
        if not _is_num(v) or v < 0 or (key[0] != "b" and v == 0):
            need = "non-negative" if key[0] == "b" else "positive"
            raise InvalidConfig(f"{src}: fixed gain {key} must be a {need} number, got {v!r}.")
        fixed.append((key, float(v)))

    des = _table(d, "design", _DESIGN_KEYS, src)
    levels = des.get("levels", 2)
    if not _is_int(levels) or levels < 2:
        raise InvalidConfig(f"{src}: [design] levels must be an integer >= 2, got {levels!r}.")
    center = des.get("center_points", 1)
    if center not in (0, 1) or isinstance(center, bool):
        raise InvalidConfig(
            f"{src}: [design] center_points must be 0 or 1 (replicates walk the same terrains "
            f"and would repeat identical rollouts), got {center!r}."
        )
    res = des.get("resolution", 5)
    if not _is_int(res) or res < 3:
        raise InvalidConfig(f"{src}: [design] resolution must be an integer >= 3, got {res!r}.")
    face = des.get("ccd_face", "faced")
    if face not in _CCD_FACES:
        raise InvalidConfig(
            f"{src}: [design] ccd_face must be 'faced' or 'inscribed' (points stay inside the "
            f"ranges), got {face!r}."
        )

    ana = _table(d, "analysis", _ANALYSIS_KEYS, src)
    model = ana.get("model", "auto")
    if model not in ("auto", *MODEL_KINDS):
        raise InvalidConfig(
            f"{src}: [analysis] model must be one of auto, {', '.join(MODEL_KINDS)}, got {model!r}."
        )
    tol = ana.get("success_tolerance", 0.02)
    if not _is_num(tol) or not 0.0 <= tol < 1.0:
        raise InvalidConfig(
            f"{src}: [analysis] success_tolerance must be a number in [0, 1), got {tol!r}."
        )
    cand = ana.get("candidates", 4096)
    if not _is_int(cand) or not 16 <= cand <= 1_000_000:
        raise InvalidConfig(
            f"{src}: [analysis] candidates must be an integer in 16..1000000, got {cand!r}."
        )
    ridge = ana.get("ridge_alpha", 0.05)
    if not _is_num(ridge) or ridge <= 0:
        raise InvalidConfig(f"{src}: [analysis] ridge_alpha must be a number > 0, got {ridge!r}.")
    w_raw = ana.get("weights", DEFAULT_WEIGHTS)
    if not isinstance(w_raw, Mapping):
        raise InvalidConfig(f"{src}: [analysis.weights] must be a table response = weight.")
    bad = sorted(set(w_raw) - set(RESPONSES))
    if bad:
        raise InvalidConfig(
            f"{src}: [analysis.weights] has unknown response(s) {', '.join(bad)}; use "
            f"{', '.join(RESPONSES)}."
        )
    weights = {r: float(DEFAULT_WEIGHTS[r]) for r in RESPONSES}  # unlisted: default
    for r, w in w_raw.items():
        if not _is_num(w) or w < 0:
            raise InvalidConfig(f"{src}: [analysis.weights] {r} must be a number >= 0, got {w!r}.")
        weights[r] = float(w)
    if not any(w > 0 for w in weights.values()):
        raise InvalidConfig(f"{src}: [analysis.weights] needs at least one weight > 0.")

    conf = _table(d, "confirm", _CONFIRM_KEYS, src)
    off = conf.get("seed_offset", 1000)
    if not _is_int(off) or off < 1:
        raise InvalidConfig(f"{src}: [confirm] seed_offset must be an integer > 0, got {off!r}.")

    return DoeConfig(
        factors=tuple(factors),
        fixed=tuple(fixed),
        name=name,
        description=description,
        terrain=terrain_v,
        variant=variant_v,
        heel_angle_deg=float(heel),
        steps=int(steps),
        levels=int(levels),
        center_points=int(center),
        resolution=int(res),
        ccd_face=face,
        model=model,
        success_tolerance=float(tol),
        candidates=int(cand),
        ridge_alpha=float(ridge),
        weights=tuple(weights.items()),
        confirm_seed_offset=int(off),
        source=src,
    )


def _resolve_config(ref: str | Path | None) -> Path:
    if ref is None:
        return DEFAULT_CONFIG
    s = str(ref)
    if isinstance(ref, Path) or s.endswith(".toml") or "/" in s or "\\" in s:
        return Path(s)
    return DEFAULT_CONFIG.parent / f"{s}.toml"


def load_config(
    path: str | Path | None = None, *, terrain: str | None = None, variant: str | None = None
) -> DoeConfig:
    """Read and validate a DOE config (a path, a name in ``sweeps/``, default ``doe``)."""
    p = _resolve_config(path)
    if not p.is_file():
        raise InvalidConfig(f"DOE config {p} does not exist; give the path of a .toml file.")
    data = read_toml(p, "DOE config")
    data.setdefault("name", re.sub(r"[^A-Za-z0-9_.+-]", "_", p.stem) or "doe")
    return config_from_dict(data, str(p), terrain=terrain, variant=variant)


# --------------------------------------------------------------------------- coding


def coded_to_gains(cfg: DoeConfig, coded) -> pd.DataFrame:
    """Gains ``m1``..``k3`` (columns, :data:`GAIN_KEYS` order) of coded points ``(n, k)``."""
    X = np.atleast_2d(np.asarray(coded, np.float64))
    if X.shape[1] != len(cfg.factors):
        raise ValueError(f"coded points have {X.shape[1]} columns, expected {len(cfg.factors)}")
    cols: dict[str, np.ndarray] = {}
    fixed = dict(cfg.fixed)
    idx = {f.name: i for i, f in enumerate(cfg.factors)}
    for key in GAIN_KEYS:
        if key in idx:
            cols[key] = cfg.factors[idx[key]].to_gain(X[:, idx[key]])
        else:
            cols[key] = np.full(X.shape[0], fixed[key])
    return pd.DataFrame(cols)


def gains_to_coded(cfg: DoeConfig, gains: pd.DataFrame | Mapping[str, Any]) -> np.ndarray:
    """Coded factors ``(n, k)`` of gains given as columns/keys ``b1``, ``k2``, ..."""
    g = (
        gains
        if isinstance(gains, pd.DataFrame)
        else pd.DataFrame({k: np.atleast_1d(np.asarray(v, np.float64)) for k, v in gains.items()})
    )
    return np.column_stack([f.to_coded(g[f.name].to_numpy(np.float64)) for f in cfg.factors])


def _round_sig(x: float, digits: int) -> float:
    if x == 0 or not math.isfinite(x):
        return float(x)
    return float(f"{x:.{digits}g}")


# --------------------------------------------------------------------------- designs


def _check_points(points: Any, name: str = "--points") -> int:
    if not _is_int(points) or points <= 0:
        raise InvalidConfig(f"{name} must be a positive integer, got {points!r}.")
    return int(points)


def _fixed_design(cfg: DoeConfig, design: str) -> np.ndarray:
    import pyDOE3

    k = len(cfg.factors)
    if design == "factorial":
        L = cfg.levels
        if L**k > _MAX_POINTS:
            raise InvalidConfig(
                f"a {L}-level full factorial of {k} factors has {L**k} points (more than "
                f"{_MAX_POINTS}); use fewer levels or factors, or --design fracfact/lhs."
            )
        idx = np.asarray(pyDOE3.fullfact([L] * k), np.float64)
        X = -1.0 + 2.0 * idx / (L - 1)
    elif design == "fracfact":
        if k < 3:
            raise InvalidConfig(
                f"a fractional factorial needs at least 3 factors, the config has {k}; use "
                "--design factorial."
            )
        try:
            X = np.asarray(pyDOE3.fracfact_by_res(k, cfg.resolution), np.float64)
        except ValueError:
            raise InvalidConfig(
                f"no 2-level fractional factorial of {k} factors reaches resolution "
                f"{cfg.resolution}; lower [design] resolution or use --design factorial."
            ) from None
    elif design == "ccd":
        if k < 2:
            raise InvalidConfig(
                f"a central composite design needs at least 2 factors, the config has {k}; "
                "use --design factorial with levels = 3."
            )
        if 2**k + 2 * k > _MAX_POINTS:
            raise InvalidConfig(
                f"a central composite design of {k} factors is too large; use --design lhs."
            )
        X = np.asarray(pyDOE3.ccdesign(k, center=(0, 0), face=_CCD_FACES[cfg.ccd_face]), np.float64)
    else:  # pragma: no cover - checked by the caller
        raise InvalidConfig(f"unknown design {design!r}.")
    if cfg.center_points:
        X = np.vstack([X, np.zeros((1, k))])
    return X


def _dedupe(X: np.ndarray) -> np.ndarray:
    _, first = np.unique(np.round(X, 12), axis=0, return_index=True)
    return X[np.sort(first)]


def _check_design(design: Any) -> str:
    if design not in DESIGNS:
        raise InvalidConfig(f"unknown --design {design!r}: use one of {', '.join(DESIGNS)}.")
    return str(design)


def make_design(
    cfg: DoeConfig, design: str, points: int | None = None, seed: int = 0
) -> np.ndarray:
    """Coded design points ``(n, k)`` in ``[-1, 1]``, reproducible from ``seed``.

    ``lhs`` (``scipy.stats.qmc.LatinHypercube``) and ``sobol`` (scrambled
    ``scipy.stats.qmc.Sobol``) draw ``points`` points. ``factorial`` (``pyDOE3.fullfact``
    at ``levels`` per factor), ``fracfact`` (2-level ``pyDOE3.fracfact_by_res`` at
    ``resolution``) and ``ccd`` (``pyDOE3.ccdesign``, face-centred or inscribed, so every
    point stays inside the ranges) have the size their definition gives, plus one centre
    point when ``center_points = 1`` (duplicates removed); ``points``, if given, must
    equal it. Raises :class:`InvalidConfig` for a bad design, count or seed.
    """
    design = _check_design(design)
    if not _is_int(seed) or seed < 0:
        raise InvalidConfig(f"--seed must be an integer >= 0, got {seed!r}.")
    k = len(cfg.factors)
    if design in ("lhs", "sobol"):
        if points is None:
            raise InvalidConfig(
                f"--design {design} needs --points N (the number of design points), e.g. "
                f"--points {8 * k}."
            )
        n = _check_points(points)
        if n > _MAX_POINTS:
            raise InvalidConfig(f"--points must be at most {_MAX_POINTS}, got {n}.")
        from scipy.stats import qmc

        rng = np.random.default_rng(seed)
        if design == "lhs":
            U = qmc.LatinHypercube(d=k, rng=rng).random(n)
        else:
            sob = qmc.Sobol(d=k, scramble=True, rng=rng)
            m = int(round(math.log2(n)))
            if 2**m == n:
                U = sob.random_base2(m)
            else:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", UserWarning)  # balance needs 2^m points
                    U = sob.random(n)
        return np.clip(2.0 * U - 1.0, -1.0, 1.0)
    X = _dedupe(np.clip(_fixed_design(cfg, design), -1.0, 1.0))
    if points is not None:
        n = _check_points(points)
        if n != len(X):
            raise InvalidConfig(
                f"--design {design} with {k} factor(s) and these [design] settings has "
                f"{len(X)} points, not {n}; leave out --points or pass --points {len(X)}."
            )
    return X


# --------------------------------------------------------------------------- sweeps


def point_names(n: int) -> list[str]:
    """Gain-set names of the design points: ``p000``, ``p001``, ..."""
    w = max(3, len(str(max(n - 1, 0))))
    return [f"p{i:0{w}d}" for i in range(n)]


def _gain_table(cfg: DoeConfig, coded: np.ndarray) -> pd.DataFrame:
    """Gains of the points, rounded to 6 significant digits and clipped to the ranges."""
    g = coded_to_gains(cfg, coded)
    for key in GAIN_KEYS:
        g[key] = [_round_sig(float(v), 6) for v in g[key]]
    for f in cfg.factors:
        g[f.name] = g[f.name].clip(f.lo, f.hi)
    return g


def _inline(name: str, row: Mapping[str, float]) -> dict[str, Any]:
    return {
        "name": name,
        **{n: [float(row[f"{n}{i}"]) for i in (1, 2, 3)] for n in "mbk"},
    }


def _spec(cfg: DoeConfig, name: str, gains: list, terrains: int, seed: int, batch: int, desc: str):
    from mjx_landing.campaign import sweep

    return sweep.SweepSpec.from_dict(
        {
            "name": name,
            "description": desc,
            "seed": seed,
            "terrains": terrains,
            "steps": cfg.steps,
            "chunk_size": batch,
            "experiments": [{"name": cfg.experiment_name, "terrain": cfg.terrain}],
            "variants": [cfg.variant],
            "gains": gains,
            "heel_angles_deg": [cfg.heel_angle_deg],
        },
        source=f"{cfg.source} ({name})",
    )


def chunk_size_for(batch: int, n_points: int) -> int:
    """Rollouts per chunk for a batch of ``batch``: the largest multiple of ``n_points``
    that fits (chunks hold whole terrains, so the rest of the batch would be padding),
    or ``batch`` itself when one terrain's points do not fit in it."""
    return batch if n_points <= 0 or batch < n_points else (batch // n_points) * n_points


def design_spec(cfg: DoeConfig, coded, terrains: int, seed: int, batch: int = 64):
    """The sweep of the design: one inline gain set per point, all on the same terrains."""
    coded = np.atleast_2d(np.asarray(coded, np.float64))
    _check_points(terrains, "--terrains")
    _check_points(batch, "--batch")
    g = _gain_table(cfg, coded)
    names = point_names(len(g))
    gains = [_inline(n, row) for n, row in zip(names, g.to_dict("records"), strict=True)]
    desc = (
        f"DOE over HAC gains {', '.join(cfg.factor_names)}: {len(g)} points x {terrains} "
        f"terrain(s), {cfg.variant} on {cfg.terrain}"
    )
    return _spec(cfg, f"{cfg.name}-design", gains, terrains, seed, batch, desc)


def confirm_spec(
    cfg: DoeConfig, best: Mapping[str, float], terrains: int, seed: int, batch: int = 64
):
    """Confirmation sweep: ``best`` (gains m1..k3) vs ``proposed`` on fresh terrains.

    ``seed`` is the design's; the terrains use ``seed + cfg.confirm_seed_offset``.
    """
    _check_points(terrains, "--confirm-terrains")
    s = seed + cfg.confirm_seed_offset
    desc = f"DOE confirmation: recommended gains vs proposed, {cfg.variant} on {cfg.terrain}"
    return _spec(
        cfg, f"{cfg.name}-confirm", ["proposed", _inline("best", best)], terrains, s, batch, desc
    )


# --------------------------------------------------------------------------- responses


def design_results(results: pd.DataFrame, cfg: DoeConfig, coded) -> pd.DataFrame:
    """The design sweep's results with ``point``, gains ``m1``..``k3`` and ``x_<factor>``.

    The gains are those the sweep ran (its ``gains_m/b/k`` columns); the coded factors
    are computed from them.
    """
    coded = np.atleast_2d(np.asarray(coded, np.float64))
    names = point_names(len(coded))
    index = {n: i for i, n in enumerate(names)}
    df = results.copy()
    pts = df["gains"].map(index)
    if pts.isna().any():
        bad = sorted(set(df.loc[pts.isna(), "gains"].astype(str)))[:3]
        raise InvalidConfig(
            f"the design results hold gain sets {bad} that are not design points; use "
            "another --out."
        )
    df.insert(0, "point", pts.astype(np.int64))
    for n in "mbk":
        vals = np.array([json.loads(s) for s in df[f"gains_{n}"]], np.float64)
        for i in range(3):
            df[f"{n}{i + 1}"] = vals[:, i]
    x = np.clip(gains_to_coded(cfg, df), -1.0, 1.0)
    for j, f in enumerate(cfg.factors):
        df[f"x_{f.name}"] = x[:, j]
    return df.sort_values(["point", "trial"], kind="stable").reset_index(drop=True)


def point_responses(df: pd.DataFrame, cfg: DoeConfig) -> pd.DataFrame:
    """One row per design point: gains, coded factors, success (k, n, p, Wilson lo/hi)
    and, per error response, the mean over the point's successful rollouts (``NaN``
    without one) and the number of values it averages (``n_<response>``)."""
    from mjx_landing.analysis import stats

    xcols = [f"x_{f}" for f in cfg.factor_names]
    rows = []
    for p, g in df.groupby("point", sort=True):
        ok = g["success"].astype(bool).to_numpy()
        k, n = int(ok.sum()), int(len(g))
        lo, hi = stats.proportion_ci(k, n, method="wilson")
        row: dict[str, Any] = {"point": int(p), "name": str(g["gains"].iloc[0])}
        row.update({c: float(g[c].iloc[0]) for c in (*GAIN_KEYS, *xcols)})
        row.update(k=k, n=n, p=k / n if n else math.nan, lo=lo, hi=hi)
        for r in RESPONSES:
            v = pd.to_numeric(g[r], errors="coerce").to_numpy(np.float64)[ok]
            v = v[np.isfinite(v)]
            row[r] = float(v.mean()) if v.size else math.nan
            row[f"n_{r}"] = int(v.size)
        rows.append(row)
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- models


def _terms(k: int, kind: str) -> list[tuple[int, ...]]:
    lin = [(i,) for i in range(k)]
    inter = [(i, j) for i in range(k) for j in range(i + 1, k)]
    sq = [(i, i) for i in range(k)]
    return {
        "quadratic": lin + inter + sq,
        "pure-quadratic": lin + sq,
        "interaction": lin + inter,
        "linear": lin,
        "constant": [],
    }[kind]


def _matrix(X: np.ndarray, terms: Sequence[tuple[int, ...]]) -> np.ndarray:
    X = np.atleast_2d(np.asarray(X, np.float64))
    cols = [np.ones(X.shape[0])]
    for t in terms:
        c = np.ones(X.shape[0])
        for i in t:
            c = c * X[:, i]
        cols.append(c)
    return np.column_stack(cols)


def _term_name(t: tuple[int, ...], names: Sequence[str]) -> str:
    if len(t) == 1:
        return names[t[0]]
    if t[0] == t[1]:
        return f"{names[t[0]]}^2"
    return f"{names[t[0]]}:{names[t[1]]}"


def _choose_kind(X: np.ndarray, wanted: str) -> tuple[str, list[str]]:
    """The richest estimable model kind (full rank, some residual dof) for points ``X``."""
    n, k = X.shape
    kinds = MODEL_KINDS if wanted == "auto" else MODEL_KINDS[MODEL_KINDS.index(wanted) :]
    notes: list[str] = []
    for kind in kinds:
        terms = _terms(k, kind)
        p = 1 + len(terms)
        margin = max(2, math.ceil(0.25 * p))
        if n >= p + margin and np.linalg.matrix_rank(_matrix(X, terms)) == p:
            if wanted != "auto" and kind != wanted:
                notes.append(
                    f"the {wanted} model is not estimable from {n} points; fitted the "
                    f"{kind} model instead"
                )
            return kind, notes
    notes.append(f"{n} point(s) are too few for a linear model; fitted a constant")
    return "constant", notes


@dataclass
class FittedModel:
    """A fitted response surface in the coded factors.

    ``link``: ``"logit"`` (success probability) or ``"log"`` (error response). ``method``
    says how it was fitted; ``notes`` what went wrong, in words.
    """

    response: str
    kind: str
    terms: list[tuple[int, ...]]
    params: np.ndarray
    link: str
    method: str
    n_points: int
    factor_names: tuple[str, ...]
    r2: float | None = None
    constant: float | None = None
    notes: list[str] = field(default_factory=list)

    def predict(self, X) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, np.float64))
        if self.constant is not None:
            return np.full(X.shape[0], self.constant)
        eta = _matrix(X, self.terms) @ self.params
        if self.link == "logit":
            return 1.0 / (1.0 + np.exp(-np.clip(eta, -50, 50)))
        return np.exp(np.clip(eta, -700, 700))

    def coefficients(self) -> pd.DataFrame:
        names = ["intercept", *(_term_name(t, self.factor_names) for t in self.terms)]
        if self.constant is not None:
            return pd.DataFrame({"term": ["constant"], "coef": [self.constant]})
        return pd.DataFrame({"term": names, "coef": self.params})

    @property
    def flat(self) -> bool:
        return self.constant is not None or len(self.terms) == 0


@dataclass
class Surface:
    """The fitted models: ``success`` and one per modelled error response."""

    success: FittedModel
    errors: dict[str, FittedModel]
    refs: dict[str, float]
    """Normalizers of the objective: median of the per-point means of each response."""
    notes: list[str]


def _fit_success(P: pd.DataFrame, X: np.ndarray, cfg: DoeConfig) -> FittedModel:
    import statsmodels.api as sm
    from statsmodels.tools.sm_exceptions import (
        ConvergenceWarning,
        PerfectSeparationError,
        PerfectSeparationWarning,
    )

    names = cfg.factor_names
    k = P["k"].to_numpy(np.float64)
    n = P["n"].to_numpy(np.float64)
    keep = n > 0
    k, n, X = k[keep], n[keep], X[keep]
    K, N = float(k.sum()), float(n.sum())
    if N == 0:
        return FittedModel(
            "success",
            "constant",
            [],
            np.zeros(1),
            "logit",
            "no rollouts",
            0,
            names,
            constant=math.nan,
            notes=["success: no rollouts to model"],
        )
    if K == N or K == 0:
        what = "succeeded" if K == N else "failed"
        return FittedModel(
            "success",
            "constant",
            [],
            np.zeros(1),
            "logit",
            "constant (no GLM)",
            len(k),
            names,
            constant=K / N,
            notes=[
                f"success: every rollout {what} at every design point ({int(K)}/{int(N)}); "
                "the success surface is flat, so the recommendation "
                + ("minimizes the errors only" if K == N else "cannot rank the gains by success")
            ],
        )
    kind, notes = _choose_kind(X, cfg.model)
    notes = [f"success: {s}" for s in notes]
    terms = _terms(X.shape[1], kind)
    M = _matrix(X, terms)
    endog = np.column_stack([k, n - k])
    model = sm.GLM(endog, M, family=sm.families.Binomial())
    problem = None
    params = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            res = model.fit()
            params = np.asarray(res.params, np.float64)
            if not bool(getattr(res, "converged", True)):
                problem = "the IRLS fit did not converge"
        except (PerfectSeparationError, np.linalg.LinAlgError, ValueError) as e:
            problem = f"the fit failed ({type(e).__name__})"
    cats = {w.category for w in caught}
    if problem is None and PerfectSeparationWarning in cats:
        problem = "perfect separation (some points are fitted at exactly 0 % or 100 %)"
    if problem is None and ConvergenceWarning in cats:
        problem = "the IRLS fit did not converge"
    if problem is None and (params is None or not np.all(np.isfinite(params))):
        problem = "the fit returned non-finite coefficients"
    if problem is None and np.max(np.abs(params[1:]), initial=0.0) > 10.0:
        problem = "quasi-separation (coefficients beyond 10 logits per coded unit)"
    if problem is None:
        return FittedModel(
            "success",
            kind,
            terms,
            params,
            "logit",
            f"binomial GLM, logit link, maximum likelihood ({kind})",
            len(k),
            names,
            notes=notes,
        )
    alpha = np.r_[0.0, np.full(len(terms), cfg.ridge_alpha)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reg = model.fit_regularized(method="elastic_net", alpha=alpha, L1_wt=0.0)
    params = np.asarray(reg.params, np.float64)
    notes.append(
        f"success: the maximum-likelihood logit fit is unusable ({problem}); fitted a "
        f"ridge-penalized logit instead (alpha = {cfg.ridge_alpha:g}, intercept unpenalized): "
        "its coefficients are shrunk towards 0 and have no standard errors"
    )
    return FittedModel(
        "success",
        kind,
        terms,
        params,
        "logit",
        f"binomial GLM, logit link, ridge-penalized ({kind})",
        len(k),
        names,
        notes=notes,
    )


def _fit_error(P: pd.DataFrame, X: np.ndarray, r: str, cfg: DoeConfig) -> FittedModel | None:
    import statsmodels.api as sm

    y = P[r].to_numpy(np.float64)
    ok = np.isfinite(y) & (y > 0)
    names = cfg.factor_names
    if not ok.any():
        return None
    Xo, yo = X[ok], np.log(y[ok])
    kind, notes = _choose_kind(Xo, cfg.model)
    notes = [f"{r}: {s}" for s in notes]
    if ok.sum() < len(y):
        notes.append(
            f"{r}: {int(len(y) - ok.sum())} point(s) without a successful rollout are left out"
        )
    terms = _terms(X.shape[1], kind)
    res = sm.OLS(yo, _matrix(Xo, terms)).fit()
    r2 = float(res.rsquared) if kind != "constant" and np.isfinite(res.rsquared) else None
    return FittedModel(
        r,
        kind,
        terms,
        np.asarray(res.params, np.float64),
        "log",
        f"OLS of log({r}) ({kind})",
        int(ok.sum()),
        names,
        r2=r2,
        notes=notes,
    )


def fit_surface(points: pd.DataFrame, cfg: DoeConfig) -> Surface:
    """Fit the success GLM and the error OLS models to :func:`point_responses`'s table.

    The model kind is the richest of :data:`MODEL_KINDS` that the points can estimate
    (full rank and at least ``max(2, p / 4)`` residual degrees of freedom), or the one
    of ``[analysis] model``. Perfect or quasi separation falls back to a ridge-penalized
    logit, all-success (or all-failure) to a constant, both said in ``notes``.
    """
    X = points[[f"x_{f}" for f in cfg.factor_names]].to_numpy(np.float64)
    success = _fit_success(points, X, cfg)
    errors: dict[str, FittedModel] = {}
    refs: dict[str, float] = {}
    notes = list(success.notes)
    for r in RESPONSES:
        m = _fit_error(points, X, r, cfg)
        if m is None:
            notes.append(f"{r}: no point has a successful rollout with a value; not modelled")
            continue
        errors[r] = m
        notes.extend(m.notes)
        v = points[r].to_numpy(np.float64)
        v = v[np.isfinite(v) & (v > 0)]
        refs[r] = float(np.median(v))
    return Surface(success, errors, refs, notes)


# --------------------------------------------------------------------------- recommend


@dataclass
class Recommendation:
    """The recommended gains and what the models predict there and at ``proposed``."""

    gains: dict[str, float]
    """``m1``..``k3``, rounded to 4 significant digits."""
    coded: dict[str, float]
    predicted: dict[str, float]
    """``success`` probability, each modelled error and ``objective`` (J)."""
    proposed_coded: dict[str, float]
    proposed_predicted: dict[str, float]
    p_max: float
    n_candidates: int
    n_feasible: int
    notes: list[str]


def _objective(surface: Surface, cfg: DoeConfig, X: np.ndarray) -> np.ndarray:
    w = cfg.weights_dict
    num = np.zeros(len(X))
    den = 0.0
    for r, m in surface.errors.items():
        if w.get(r, 0.0) > 0 and surface.refs.get(r, 0.0) > 0:
            num += w[r] * m.predict(X) / surface.refs[r]
            den += w[r]
    return num / den if den > 0 else np.full(len(X), math.nan)


def _observed_objective(points: pd.DataFrame, surface: Surface, cfg: DoeConfig) -> np.ndarray:
    """J of the observed per-point means (NaN where a weighted response is missing)."""
    w = cfg.weights_dict
    num = np.zeros(len(points))
    den = 0.0
    for r, ref in surface.refs.items():
        if w.get(r, 0.0) > 0 and ref > 0:
            num = num + w[r] * points[r].to_numpy(np.float64) / ref
            den += w[r]
    return num / den if den > 0 else np.full(len(points), np.nan)


def _predict_all(surface: Surface, cfg: DoeConfig, X: np.ndarray) -> dict[str, float]:
    out = {"success": float(surface.success.predict(X)[0])}
    for r, m in surface.errors.items():
        out[r] = float(m.predict(X)[0])
    out["objective"] = float(_objective(surface, cfg, X)[0])
    return out


def _candidates(k: int, n: int, seed: int) -> np.ndarray:
    from scipy.stats import qmc

    m = max(4, math.ceil(math.log2(n)))
    U = qmc.Sobol(d=k, scramble=True, rng=np.random.default_rng([seed, 7919])).random_base2(m)
    return 2.0 * U - 1.0


def recommend(
    surface: Surface,
    cfg: DoeConfig,
    design_coded,
    seed: int = 0,
    points: pd.DataFrame | None = None,
) -> Recommendation:
    """Recommended gains by the rule :data:`SCALARIZATION` (no extrapolation).

    When every model is flat (too few points, or nothing varies), the models cannot rank
    the candidates: the best observed design point of ``points`` (highest success, then
    lowest observed J) is recommended instead, or the centre without ``points``; a note
    says so.
    """
    from mjx_landing.config import gains as gains_lib

    k = len(cfg.factors)
    Xd = np.atleast_2d(np.asarray(design_coded, np.float64))
    C = np.vstack([_candidates(k, cfg.candidates, seed), Xd, np.zeros((1, k))])
    p = surface.success.predict(C)
    notes: list[str] = []
    if not np.all(np.isfinite(p)):
        p = np.zeros(len(C))
    p_max = float(p.max())
    feas = p >= p_max - cfg.success_tolerance - 1e-12
    J = _objective(surface, cfg, C)
    if not np.all(np.isfinite(J)):
        J = -p
        notes.append("no error response could be modelled: the recommendation maximizes success")
    if surface.success.flat and all(m.flat for m in surface.errors.values()):
        if points is not None and len(points):
            obs = points[[f"x_{f}" for f in cfg.factor_names]].to_numpy(np.float64)
            jo = _observed_objective(points, surface, cfg)
            order = np.lexsort((np.nan_to_num(jo, nan=np.inf), -points["p"].to_numpy(float)))
            best = obs[order[0]]
            name = points["name"].iloc[order[0]]
            notes.append(
                "every response surface is flat (too few points for a model that depends on "
                f"the gains): recommended the best observed design point, {name}"
            )
        else:
            best = np.zeros(k)
            notes.append("every response surface is flat: recommended the centre of the ranges")
    else:
        idx_f = np.flatnonzero(feas)
        best = C[idx_f[int(np.argmin(J[idx_f]))]]
    raw = coded_to_gains(cfg, best[None, :]).iloc[0].to_dict()
    gains = {key: _round_sig(float(raw[key]), 4) for key in GAIN_KEYS}
    for f in cfg.factors:
        gains[f.name] = float(min(max(gains[f.name], f.lo), f.hi))
    xb = np.clip(gains_to_coded(cfg, gains)[0], -1.0, 1.0)
    edge = [f.name for f, x in zip(cfg.factors, xb, strict=True) if abs(x) > 0.98]
    if edge:
        notes.append(
            f"{', '.join(edge)} sit(s) at the edge of the range: the optimum may lie outside; "
            "consider widening the range in the config"
        )
    prop = gains_lib.GAIN_SETS["proposed"]
    prop_g = {key: prop[key[0]][int(key[1]) - 1] for key in GAIN_KEYS}
    xp = gains_to_coded(cfg, prop_g)[0]
    out_of = [f.name for f, x in zip(cfg.factors, xp, strict=True) if abs(x) > 1.0 + 1e-9]
    if out_of:
        notes.append(
            f"the proposed gains lie outside the ranges in {', '.join(out_of)}: their "
            "predictions are extrapolated"
        )
    return Recommendation(
        gains=gains,
        coded={f.name: float(x) for f, x in zip(cfg.factors, xb, strict=True)},
        predicted=_predict_all(surface, cfg, xb[None, :]),
        proposed_coded={f.name: float(x) for f, x in zip(cfg.factors, xp, strict=True)},
        proposed_predicted=_predict_all(surface, cfg, xp[None, :]),
        p_max=p_max,
        n_candidates=len(C),
        n_feasible=int(feas.sum()),
        notes=notes,
    )


def pareto_front(points: pd.DataFrame, refs: Mapping[str, float] | None = None) -> pd.DataFrame:
    """Per point: ``foot_error`` (mean of the normalized foot z position and velocity
    errors), ``body_error`` (mean of the normalized CoM and ZMP errors) and ``pareto``
    (True where no other point is at least as good in both and better in one).

    Normalized: divided by ``refs`` (default: the median over the points).
    """
    P = points.copy()

    def comp(cols):
        parts = []
        for c in cols:
            v = P[c].to_numpy(np.float64)
            ref = (refs or {}).get(c)
            if ref is None or not ref > 0:
                fin = v[np.isfinite(v) & (v > 0)]
                ref = float(np.median(fin)) if fin.size else math.nan
            parts.append(v / ref)
        return np.mean(parts, axis=0)

    P["foot_error"] = comp(_FOOT)
    P["body_error"] = comp(_BODY)
    P["pareto"] = _nondominated(P["foot_error"].to_numpy(), P["body_error"].to_numpy())
    return P


# --------------------------------------------------------------------------- outputs


def _fmt_float(x: float) -> str:
    s = repr(float(x))
    return s if any(c in s for c in ".en") else s + ".0"


def write_best_gains(path: str | Path, gains: Mapping[str, float], header: Sequence[str] = ()):
    """``best_gains.toml``: a ``[gains]`` table with ``m``, ``b``, ``k`` (z, roll, pitch),
    the format of ``mjx-landing table2 --gains FILE.toml`` and ``walk --gains``."""
    lines = [f"# {h}" for h in header]
    lines += [
        "# z, roll, pitch: m [kg, kg m^2], b [N s/m, N m s/rad], k [N/m, N m/rad]",
        "[gains]",
    ]
    for n in "mbk":
        vals = ", ".join(_fmt_float(gains[f"{n}{i}"]) for i in (1, 2, 3))
        lines.append(f"{n} = [{vals}]")
    p = Path(path)
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p


@dataclass
class ConfirmResult:
    """Confirmation run: success per gain set, paired McNemar, paired error tests."""

    success: pd.DataFrame
    mcnemar: Any
    metrics: pd.DataFrame
    seed: int
    n_terrains: int


def compare_confirmation(df: pd.DataFrame, variant: str, seed: int = 0) -> ConfirmResult:
    """``best`` vs ``proposed`` on the confirmation terrains (paired by ``terrain_id``).

    Success: Wilson intervals and the exact McNemar test (``a`` = best, ``b`` =
    proposed). Errors: over the terrains where both succeeded, medians, the median of
    the paired differences (best - proposed) and the two-sided Wilcoxon signed-rank
    p-value (scipy; 1.0 when every difference is 0, NaN without pairs).
    """
    from scipy import stats as sps

    from mjx_landing.analysis import stats

    cells = stats.cell_table(df, by=("gains",))
    succ = cells[["gains", "k", "n", "p", "lo", "hi", "cell"]].copy()
    mc = stats.paired(
        df,
        {"variant": variant, "gains": "best"},
        {"variant": variant, "gains": "proposed"},
    )
    d = stats.normalize_results(df)
    key = ["experiment", "terrain_id"]
    a = d[d["gains"] == "best"].set_index(key)
    b = d[d["gains"] == "proposed"].set_index(key)
    common = a.index.intersection(b.index)
    a, b = a.loc[common], b.loc[common]
    both = a["success"].to_numpy(bool) & b["success"].to_numpy(bool)
    rows = []
    for r in RESPONSES:
        va = pd.to_numeric(a[r], errors="coerce").to_numpy(np.float64)
        vb = pd.to_numeric(b[r], errors="coerce").to_numpy(np.float64)
        ok = both & np.isfinite(va) & np.isfinite(vb)
        diff = va[ok] - vb[ok]
        if diff.size == 0:
            pval = math.nan
        elif np.all(diff == 0):
            pval = 1.0
        else:
            pval = float(sps.wilcoxon(va[ok], vb[ok]).pvalue)
        rows.append(
            {
                "response": r,
                "n_pairs": int(ok.sum()),
                "median_best": float(np.median(va[ok])) if ok.any() else math.nan,
                "median_proposed": float(np.median(vb[ok])) if ok.any() else math.nan,
                "median_diff": float(np.median(diff)) if diff.size else math.nan,
                "wilcoxon_p": pval,
            }
        )
    return ConfirmResult(succ, mc, pd.DataFrame(rows), seed, int(len(common)))


# --------------------------------------------------------------------------- plots


def _disp(r: str) -> tuple[str, float]:
    return _DISPLAY.get(r, (r, 1.0))


def _plot_main_effects(P, surface, cfg, rec, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    resp = ["success", *surface.errors]
    k = len(cfg.factors)
    fig, axes = plt.subplots(
        len(resp), k, figsize=(2.3 * k + 1, 1.9 * len(resp) + 0.8), squeeze=False, sharex=True
    )
    grid = np.linspace(-1, 1, 41)
    for i, r in enumerate(resp):
        label, scale = _disp(r)
        model = surface.success if r == "success" else surface.errors[r]
        obs = P["p"] if r == "success" else P[r]
        for j, f in enumerate(cfg.factors):
            ax = axes[i, j]
            ax.scatter(P[f"x_{f.name}"], obs * scale, s=9, c="0.55", lw=0)
            Xg = np.zeros((grid.size, k))
            Xg[:, j] = grid
            ax.plot(grid, model.predict(Xg) * scale, "C0", lw=1.5)
            ax.axvline(rec.coded[f.name], color="C3", ls="--", lw=0.9)
            if j == 0:
                ax.set_ylabel(label, fontsize=8)
            if i == len(resp) - 1:
                ax.set_xlabel(f"{f.name} coded\n[{f.lo:g} .. {f.hi:g}]", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.locator_params(nbins=4)
    fig.suptitle(
        "Main effects: design points (grey), model with the other factors at the centre "
        "(blue), recommended (red dashed)",
        fontsize=9,
    )
    _adjust(fig, wspace=0.35, hspace=0.25)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _adjust(fig, **kw) -> None:
    """Fixed margins in inches (tight_layout is slow with many panels)."""
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=0.75 / w, right=1 - 0.15 / w, bottom=0.65 / h, top=1 - 0.45 / h, **kw)


def _plot_interactions(predict, label: str, cfg, path: Path) -> Path | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = len(cfg.factors)
    if k < 2:
        return None
    names = cfg.factor_names
    fig, axes = plt.subplots(
        k - 1, k - 1, figsize=(2.3 * (k - 1) + 1, 2.0 * (k - 1) + 0.8), squeeze=False
    )
    grid = np.linspace(-1, 1, 31)
    for a in range(k - 1):
        for b in range(k - 1):
            ax = axes[a, b]
            i, j = a, b + 1
            if j <= i:
                ax.axis("off")
                continue
            for lvl, ls in ((-1.0, "--"), (1.0, "-")):
                Xg = np.zeros((grid.size, k))
                Xg[:, i] = grid
                Xg[:, j] = lvl
                ax.plot(grid, predict(Xg), "k", ls=ls, lw=1.2, label=f"{names[j]}={lvl:+g}")
            ax.set_title(f"{names[i]} x {names[j]}", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.locator_params(nbins=4)
            ax.legend(fontsize=6, frameon=False)
            if b == a:
                ax.set_ylabel(label, fontsize=8)
                ax.set_xlabel(f"{names[i]} coded", fontsize=8)
    fig.suptitle(f"Interactions of the fitted {label} (other factors at the centre)", fontsize=9)
    _adjust(fig, wspace=0.35, hspace=0.45)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _plot_pareto(front: pd.DataFrame, cand: pd.DataFrame | None, rec_xy, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.2, 4.8))
    ok = np.isfinite(front["foot_error"]) & np.isfinite(front["body_error"])
    F = front[ok]
    if cand is not None and len(cand):
        ax.plot(
            cand["foot_error"],
            cand["body_error"],
            color="0.6",
            lw=1.0,
            label="model front (feasible candidates)",
        )
    sc = ax.scatter(
        F["foot_error"],
        F["body_error"],
        c=F["p"],
        cmap="viridis",
        vmin=0,
        vmax=1,
        s=22,
        label="design points",
    )
    pf = F[F["pareto"]].sort_values("foot_error")
    ax.plot(
        pf["foot_error"],
        pf["body_error"],
        "C3-o",
        ms=4,
        lw=1.2,
        mfc="none",
        label="Pareto front (observed)",
    )
    for _, r in pf.iterrows():
        ax.annotate(
            r["name"],
            (r["foot_error"], r["body_error"]),
            fontsize=6,
            xytext=(3, 3),
            textcoords="offset points",
        )
    if rec_xy is not None and all(np.isfinite(rec_xy)):
        ax.plot(*rec_xy, "r*", ms=12, label="recommended (predicted)")
    fig.colorbar(sc, ax=ax, label="success ratio")
    ax.set_xlabel("foot error: mean of z and z-velocity errors / their medians")
    ax.set_ylabel("balance error: mean of CoM and ZMP errors / their medians")
    ax.set_title("Trade-off of foot tracking against CoM/ZMP tracking (cf. Fig. 6)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _nondominated(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """True where no other finite pair is <= in both and < in one (minimizing both)."""
    ok = np.isfinite(a) & np.isfinite(b)
    front = np.zeros(a.shape, bool)
    for i in np.flatnonzero(ok):
        dom = ok & (a <= a[i]) & (b <= b[i]) & ((a < a[i]) | (b < b[i]))
        front[i] = not dom.any()
    return front


def _model_front(surface: Surface, cfg: DoeConfig, seed: int) -> pd.DataFrame:
    """Predicted Pareto front over the candidates within the success tolerance."""
    if not all(r in surface.errors for r in (*_FOOT, *_BODY)):
        return pd.DataFrame(columns=["foot_error", "body_error"])
    C = _candidates(len(cfg.factors), min(cfg.candidates, 2048), seed)
    p = surface.success.predict(C)
    C = C[p >= p.max() - cfg.success_tolerance - 1e-12]
    foot = np.mean([surface.errors[r].predict(C) / surface.refs[r] for r in _FOOT], axis=0)
    body = np.mean([surface.errors[r].predict(C) / surface.refs[r] for r in _BODY], axis=0)
    df = pd.DataFrame({"foot_error": foot, "body_error": body})
    return df[_nondominated(foot, body)].sort_values("foot_error")


# --------------------------------------------------------------------------- report


def _fmt(v: Any, fmt: str = ".3g") -> str:
    if v is None:
        return "n/a"
    try:
        f = float(v)
    except (TypeError, ValueError):
        return str(v)
    return "n/a" if not math.isfinite(f) else format(f, fmt)


def _md_table(df: pd.DataFrame) -> str:
    from mjx_landing.analysis.report import markdown_table

    return markdown_table(df)


def _write_md(path: Path, ctx: dict[str, Any]) -> Path:
    cfg: DoeConfig = ctx["cfg"]
    P: pd.DataFrame = ctx["points"]
    surface: Surface = ctx["surface"]
    rec: Recommendation = ctx["rec"]
    conf: ConfirmResult | None = ctx["confirm"]
    lines = [
        f"# DOE over the HAC admittance gains: {cfg.name}",
        "",
        f"- design: **{ctx['design']}** ({ctx['design_lib']}), {len(P)} points, seed "
        f"{ctx['seed']}; each point walks the same {ctx['terrains']} terrain(s) "
        f"(terrain preset `{cfg.terrain}`, variant {cfg.variant}, "
        f"{cfg.steps} steps"
        + (f", heel angle {cfg.heel_angle_deg:g} deg" if cfg.variant.startswith("HS") else "")
        + ")",
        f"- config: `{cfg.source}`; results: `doe.parquet` (one row per point and rollout), "
        "`design.csv`, `responses.csv`, sweep folders `design/` and `confirm/`",
        f"- fixed gains: {', '.join(f'{k} = {v:g}' for k, v in cfg.fixed)}",
        "",
        "## Factors (coded in log units)",
        "",
        "x = (ln g - (ln lo + ln hi)/2) / ((ln hi - ln lo)/2): x = -1 at lo, +1 at hi, 0 at "
        "the geometric mean.",
        "",
        _md_table(
            pd.DataFrame(
                [
                    {
                        "factor": f.name,
                        "lo": f"{f.lo:g}",
                        "hi": f"{f.hi:g}",
                        "centre (x=0)": f"{math.exp(f.center):.4g}",
                    }
                    for f in cfg.factors
                ]
            )
        ),
        "",
        "## Responses per design point",
        "",
        "Success: k/n with the 95 % Wilson interval. Errors: mean over the point's "
        "successful rollouts (n/a without one).",
        "",
    ]
    show = pd.DataFrame({"point": P["name"]})
    for f in cfg.factors:
        show[f.name] = [f"{v:.4g}" for v in P[f.name]]
    show["success"] = [
        f"{k}/{n} {p:.2f} [{lo:.2f}, {hi:.2f}]"
        for k, n, p, lo, hi in zip(P["k"], P["n"], P["p"], P["lo"], P["hi"], strict=True)
    ]
    for r in RESPONSES:
        label, scale = _disp(r)
        show[label] = [_fmt(v * scale, ".3g") for v in P[r]]
    if "pareto" in ctx["front"].columns:
        show["Pareto"] = np.where(ctx["front"]["pareto"].to_numpy(bool), "yes", "")
    cap = 120
    lines.append(_md_table(show.head(cap)))
    if len(show) > cap:
        lines.append(f"\n_First {cap} of {len(show)} points; all in `responses.csv`._")
    lines += ["", "## Response surfaces", ""]
    mrows = [
        {
            "response": "success",
            "model": surface.success.method,
            "points": surface.success.n_points,
            "R^2": "n/a",
        }
    ]
    for r, m in surface.errors.items():
        mrows.append(
            {"response": r, "model": m.method, "points": m.n_points, "R^2": _fmt(m.r2, ".3f")}
        )
    lines.append(_md_table(pd.DataFrame(mrows)))
    lines += [
        "",
        "Linear coefficients in the coded factors (logit for success, log for the errors): "
        "the sign says which way a gain moves the response within its range.",
        "",
    ]
    coef = {"factor": list(cfg.factor_names)}
    for r, m in [("success", surface.success), *surface.errors.items()]:
        if m.flat:
            coef[r] = ["flat"] * len(cfg.factors)
        else:
            lin = {t[0]: c for t, c in zip(m.terms, m.params[1:], strict=True) if len(t) == 1}
            coef[r] = [_fmt(lin.get(j), "+.3f") for j in range(len(cfg.factors))]
    lines.append(_md_table(pd.DataFrame(coef)))
    if surface.notes:
        lines += ["", "Notes:", ""]
        lines += [f"- {n}" for n in surface.notes]
    lines += ["", "## Plots", ""]
    for title, fname in ctx["plots"]:
        lines += [f"![{title}]({fname})", ""]
    lines += [
        "The trade-off plot places every design point by its foot tracking error against "
        "its balance (CoM/ZMP) error, as the paper's Fig. 6 compares the small, proposed and "
        "large gain sets; points on the red line are not beaten in both at once, so the "
        "line is the trade-off these runs show (if any). The star is the recommendation, "
        "as predicted by the models; the grey line is the models' front over the candidates "
        "within the success tolerance.",
        "",
        "## Recommended gains",
        "",
        f"Rule: {SCALARIZATION}",
        "",
        f"Weights: {', '.join(f'{k} {v:g}' for k, v in cfg.weights)}; success tolerance "
        f"{cfg.success_tolerance:g}; {rec.n_candidates} candidates, {rec.n_feasible} within "
        f"the tolerance of the best predicted success ({rec.p_max:.3f}).",
        "",
    ]
    from mjx_landing.config import gains as gains_lib

    prop = gains_lib.GAIN_SETS["proposed"]
    grows = []
    for key in GAIN_KEYS:
        grows.append(
            {
                "gain": key,
                "recommended": f"{rec.gains[key]:.4g}",
                "coded": _fmt(rec.coded.get(key), "+.2f") if key in rec.coded else "fixed",
                "proposed": f"{prop[key[0]][int(key[1]) - 1]:.4g}",
                "proposed coded": _fmt(rec.proposed_coded.get(key), "+.2f")
                if key in rec.proposed_coded
                else "",
            }
        )
    lines.append(_md_table(pd.DataFrame(grows)))
    lines += ["", "Predicted by the response surfaces:", ""]
    prow = []
    for r in ["success", *surface.errors, "objective"]:
        label, scale = _disp(r) if r != "objective" else ("objective J", 1.0)
        prow.append(
            {
                "response": label,
                "recommended": _fmt(rec.predicted.get(r, math.nan) * scale, ".4g"),
                "proposed": _fmt(rec.proposed_predicted.get(r, math.nan) * scale, ".4g"),
            }
        )
    lines.append(_md_table(pd.DataFrame(prow)))
    if rec.notes:
        lines += [""] + [f"- {n}" for n in rec.notes]
    lines += [
        "",
        "`best_gains.toml` holds the recommended gains: `mjx-landing table2 --gains "
        "best_gains.toml` runs Table II with them.",
        "",
        "## Confirmation run",
        "",
    ]
    if conf is None and ctx.get("confirm_planned"):
        lines.append(
            "_Not finished yet (running or interrupted): run the same command again to "
            "finish it; this section is then filled in._"
        )
    elif conf is None:
        lines.append("_Not run (`--confirm-terrains 0`)._")
    else:
        mc = conf.mcnemar
        lines += [
            f"Recommended (`best`) vs `proposed`, {cfg.variant}, on {conf.n_terrains} fresh "
            f"terrain(s) (seed {conf.seed}), every terrain walked by both.",
            "",
            _md_table(
                conf.success.rename(columns={"cell": "k/n, ratio [95 % Wilson]"})[
                    ["gains", "k/n, ratio [95 % Wilson]"]
                ]
            ),
            "",
            f"Paired exact McNemar: only best succeeds {mc.a_only}, only proposed succeeds "
            f"{mc.b_only}, both {mc.b11}, neither {mc.b00}; p = {mc.p_value:.4g}.",
            "",
            "Errors on the terrains where both succeeded (paired Wilcoxon signed-rank test, "
            "difference = best - proposed):",
            "",
        ]
        mrows = []
        for row in conf.metrics.itertuples():
            label, scale = _disp(row.response)
            mrows.append(
                {
                    "response": label,
                    "pairs": row.n_pairs,
                    "median best": _fmt(row.median_best * scale, ".4g"),
                    "median proposed": _fmt(row.median_proposed * scale, ".4g"),
                    "median diff": _fmt(row.median_diff * scale, "+.3g"),
                    "Wilcoxon p": _fmt(row.wilcoxon_p, ".3g"),
                }
            )
        lines.append(_md_table(pd.DataFrame(mrows)))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


# --------------------------------------------------------------------------- driver


@dataclass
class DoeResult:
    """What :func:`run_doe` computed and where it wrote it."""

    out: Path
    coded: np.ndarray
    results: pd.DataFrame
    points: pd.DataFrame
    surface: Surface
    recommendation: Recommendation
    confirm: ConfirmResult | None
    files: dict[str, Path]


_LIBS = {
    "lhs": "scipy.stats.qmc.LatinHypercube",
    "sobol": "scipy.stats.qmc.Sobol, scrambled",
    "factorial": "pyDOE3.fullfact",
    "fracfact": "pyDOE3.fracfact_by_res",
    "ccd": "pyDOE3.ccdesign",
}


def _design_lib(cfg: DoeConfig, design: str) -> str:
    extra = {
        "factorial": f", {cfg.levels} levels",
        "fracfact": f", resolution {cfg.resolution}",
        "ccd": f", {cfg.ccd_face}",
    }.get(design, "")
    if design in ("factorial", "fracfact", "ccd") and cfg.center_points:
        extra += ", plus a centre point"
    return _LIBS[design] + extra


def _stored_fingerprint(folder: Path) -> str | None:
    p = folder / "sweep.json"
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text(encoding="utf-8")).get("fingerprint")
    except (OSError, ValueError):
        return None


def stage_chunk_size(folder: str | Path, default: int) -> int:
    """The chunk size a started sweep folder resumes with, else ``default``."""
    p = Path(folder) / "sweep.json"
    try:
        c = json.loads(p.read_text(encoding="utf-8")).get("chunk_size")
        return int(c) if _is_int(c) and c > 0 else default
    except (OSError, ValueError):
        return default


def run_doe(
    cfg: DoeConfig,
    *,
    design: str,
    points: int | None,
    terrains: int,
    seed: int,
    out: str | Path,
    run_chunk: Callable[[pd.DataFrame], pd.DataFrame],
    confirm_run_chunk: Callable[[pd.DataFrame], pd.DataFrame] | None = None,
    batch: int = 64,
    confirm_terrains: int | None = None,
    dry_run: bool = False,
    progress: bool = True,
    meta: Mapping[str, Any] | None = None,
    seconds_per_rollout: float | None = None,
    command: str | None = None,
) -> DoeResult | None:
    """Design, run (or resume), analyse, confirm; write everything into ``out``.

    ``run_chunk``: the ``run_chunk`` of :func:`mjx_landing.campaign.sweep.run_sweep` (the MJX
    ``experiment.ChunkRunner`` in the CLI, a fake in tests); ``confirm_run_chunk``
    (default ``run_chunk``) runs the confirmation. ``confirm_terrains``: terrains of the
    confirmation (default ``terrains``; 0 skips it). ``dry_run``: print the plan, write
    nothing, return None.
    """
    design = _check_design(design)
    terrains = _check_points(terrains, "--terrains")
    batch = _check_points(batch, "--batch")
    ct = terrains if confirm_terrains is None else confirm_terrains
    if not _is_int(ct) or ct < 0:
        raise InvalidConfig(f"--confirm-terrains must be an integer >= 0, got {ct!r}.")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InvalidConfig(f"--out {out} exists and is not a directory; use another --out.")
    coded = make_design(cfg, design, points, seed)
    chunk = chunk_size_for(batch, len(coded))
    spec = design_spec(cfg, coded, terrains, seed, chunk)
    from mjx_landing.campaign import sweep

    if dry_run:
        print(
            f"doe {cfg.name!r}: design {design} ({_design_lib(cfg, design)}), {len(coded)} "
            f"points over {len(cfg.factors)} factor(s):"
        )
        for f in cfg.factors:
            print(f"  {f.name}: {f.lo:g} .. {f.hi:g} (log-coded)")
        print(f"  fixed: {', '.join(f'{k} = {v:g}' for k, v in cfg.fixed)}")
        sweep.run_sweep(
            spec, out / "design", run_chunk, dry_run=True, seconds_per_rollout=seconds_per_rollout
        )
        if ct:
            print(
                f"confirmation (after the design): best vs proposed, {cfg.variant} on {ct} "
                f"terrain(s) of seed {seed + cfg.confirm_seed_offset}: {2 * ct} rollouts "
                f"into {out / 'confirm'}"
            )
        return None

    meta_d = {
        **dict(meta or {}),
        "doe": {"design": design, "points": len(coded), "seed": seed, "config": cfg.to_dict()},
    }
    t0 = time.perf_counter()
    res = sweep.run_sweep(
        spec,
        out / "design",
        run_chunk,
        progress=progress,
        meta=meta_d,
        seconds_per_rollout=seconds_per_rollout,
        command=command,
    )
    df = design_results(res, cfg, coded)
    files: dict[str, Path] = {}
    df.to_parquet(out / "doe.parquet", index=False)
    files["doe.parquet"] = out / "doe.parquet"
    dcsv = pd.DataFrame({"point": range(len(coded)), "name": point_names(len(coded))})
    for j, f in enumerate(cfg.factors):
        dcsv[f"x_{f.name}"] = coded[:, j]
    dcsv = pd.concat([dcsv, _gain_table(cfg, coded)], axis=1)
    dcsv.to_csv(out / "design.csv", index=False)
    files["design.csv"] = out / "design.csv"

    P = point_responses(df, cfg)
    surface = fit_surface(P, cfg)
    X = P[[f"x_{f}" for f in cfg.factor_names]].to_numpy(np.float64)
    rec = recommend(surface, cfg, X, seed, points=P)
    front = pareto_front(P, surface.refs)
    front.to_csv(out / "responses.csv", index=False)
    files["responses.csv"] = out / "responses.csv"
    header = [
        f"Recommended HAC gains from `mjx-landing doe` ({design}, {len(coded)} points x "
        f"{terrains} terrain(s), seed {seed}, {cfg.variant} on {cfg.terrain}).",
        "Rule: maximize the predicted success, then minimize the weighted normalized errors "
        "(see doe.md).",
        "Use: mjx-landing table2 --gains best_gains.toml",
    ]
    files["best_gains.toml"] = write_best_gains(out / "best_gains.toml", rec.gains, header)

    plots: list[tuple[str, str]] = []
    p = _plot_main_effects(P, surface, cfg, rec, out / "doe_main_effects.png")
    plots.append(("main effects", p.name))
    pj = _plot_interactions(
        lambda Z: _objective(surface, cfg, Z),
        "objective J",
        cfg,
        out / "doe_interactions_objective.png",
    )
    if pj is not None and surface.errors:
        plots.append(("interactions of the objective", pj.name))
    if not surface.success.flat:
        ps = _plot_interactions(
            surface.success.predict,
            "success probability",
            cfg,
            out / "doe_interactions_success.png",
        )
        if ps is not None:
            plots.append(("interactions of success", ps.name))
    mfront = _model_front(surface, cfg, seed)
    rec_xy = (math.nan, math.nan)
    if all(r in surface.errors for r in (*_FOOT, *_BODY)):
        rec_xy = (
            float(np.mean([rec.predicted[r] / surface.refs[r] for r in _FOOT])),
            float(np.mean([rec.predicted[r] / surface.refs[r] for r in _BODY])),
        )
    pp = _plot_pareto(front, mfront, rec_xy, out / "doe_pareto.png")
    plots.append(("trade-off of foot error against CoM/ZMP error", pp.name))
    for _, name in plots:
        files[name] = out / name

    def write_summary(conf: ConfirmResult | None) -> None:
        summary = {
            "design": design,
            "design_library": _design_lib(cfg, design),
            "points": len(coded),
            "terrains": terrains,
            "seed": seed,
            "config": cfg.to_dict(),
            "models": {
                "success": {"method": surface.success.method, "kind": surface.success.kind},
                **{
                    r: {"method": m.method, "kind": m.kind, "r2": m.r2}
                    for r, m in surface.errors.items()
                },
            },
            "notes": surface.notes + rec.notes,
            "scalarization": SCALARIZATION,
            "recommended": {"gains": rec.gains, "coded": rec.coded, "predicted": rec.predicted},
            "proposed": {"coded": rec.proposed_coded, "predicted": rec.proposed_predicted},
            "wall_s": round(time.perf_counter() - t0, 3),
        }
        if conf is not None:
            mc = conf.mcnemar
            summary["confirm"] = {
                "seed": conf.seed,
                "terrains": conf.n_terrains,
                "success": conf.success.to_dict("records"),
                "mcnemar": {
                    "best_only": mc.a_only,
                    "proposed_only": mc.b_only,
                    "both": mc.b11,
                    "neither": mc.b00,
                    "p_value": mc.p_value,
                },
                "errors": conf.metrics.to_dict("records"),
            }
        (out / "doe.json").write_text(
            json.dumps(summary, indent=2, default=_json_default, allow_nan=True) + "\n",
            encoding="utf-8",
        )
        files["doe.json"] = out / "doe.json"
        ctx = {
            "cfg": cfg,
            "points": P,
            "surface": surface,
            "rec": rec,
            "confirm": conf,
            "design": design,
            "design_lib": _design_lib(cfg, design),
            "seed": seed,
            "terrains": terrains,
            "front": front,
            "plots": plots,
            "confirm_planned": ct,
        }
        files["doe.md"] = _write_md(out / "doe.md", ctx)

    write_summary(None)  # the design's analysis, before the confirmation
    conf = None
    if ct:
        cspec = confirm_spec(cfg, rec.gains, ct, seed, chunk)
        cdir = out / "confirm"
        fp = _stored_fingerprint(cdir)
        if fp is not None and fp != cspec.fingerprint:
            raise InvalidConfig(
                f"{cdir} holds a confirmation of other gains or terrains (the analysis "
                f"settings or --confirm-terrains changed); delete {cdir} to confirm the "
                "current recommendation."
            )
        cres = sweep.run_sweep(
            cspec,
            cdir,
            confirm_run_chunk or run_chunk,
            progress=progress,
            meta=meta_d,
            command=command,
        )
        conf = compare_confirmation(cres, cfg.variant, seed + cfg.confirm_seed_offset)
        c = conf.metrics.copy()
        c.insert(0, "table", "errors")
        s = conf.success.copy()
        s.insert(0, "table", "success")
        pd.concat([s, c], ignore_index=True).to_csv(out / "confirm.csv", index=False)
        files["confirm.csv"] = out / "confirm.csv"

        write_summary(conf)
    return DoeResult(out, coded, df, P, surface, rec, conf, files)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


# --------------------------------------------------------------------------- CLI


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``doe`` subcommand to ``subparsers`` (of ``cli.build_parser``)."""
    p = subparsers.add_parser(
        "doe", help="design of experiments over the HAC admittance gains (resumable)"
    )
    p.add_argument("--design", default="lhs", help=f"{'|'.join(DESIGNS)} (default lhs)")
    p.add_argument(
        "--points",
        type=int,
        default=None,
        help="design points (lhs, sobol); factorial/fracfact/ccd have their own size",
    )
    p.add_argument("--terrains", type=int, default=8, help="terrains per point (default 8)")
    p.add_argument("--seed", type=int, default=0, help="seed of the design and the terrains")
    p.add_argument("--out", required=True, help="output directory (resumable)")
    p.add_argument("--config", default=None, help="DOE config TOML (default sweeps/doe.toml)")
    p.add_argument("--terrain", default=None, help="terrain preset or .toml (config: exp2)")
    p.add_argument("--variant", default=None, help="FF+HAC or HS+HAC (config: HS+HAC)")
    p.add_argument(
        "--batch", type=int, default=64, help="rollouts per batch (64), cut to whole terrains"
    )
    p.add_argument(
        "--confirm-terrains",
        type=int,
        default=None,
        help="terrains of the confirmation run (default --terrains; 0 skips it)",
    )
    p.add_argument("--dry-run", action="store_true", help="print the plan, run nothing")
    p.add_argument("--estimate", type=float, default=None, help="seconds per rollout (dry run)")
    p.set_defaults(func=cmd_doe)
    return p


def cmd_doe(args: argparse.Namespace) -> int:
    """``mjx-landing doe``: every argument is checked before JAX is imported.

    Raises :class:`InvalidConfig` (one sentence) for bad input.
    """
    design = _check_design(args.design)
    if args.points is not None:
        _check_points(args.points)
    _check_points(args.terrains, "--terrains")
    _check_points(args.batch, "--batch")
    if args.confirm_terrains is not None and args.confirm_terrains < 0:
        raise InvalidConfig(
            f"--confirm-terrains must be an integer >= 0 (0 skips it), got {args.confirm_terrains}."
        )
    if args.seed < 0:
        raise InvalidConfig(f"--seed must be an integer >= 0, got {args.seed}.")
    if args.estimate is not None and not args.estimate > 0:
        raise InvalidConfig(
            f"--estimate must be a positive number of seconds, got {args.estimate}."
        )
    cfg = load_config(args.config, terrain=args.terrain, variant=args.variant)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InvalidConfig(f"--out {out} exists and is not a directory; use another --out.")
    coded = make_design(cfg, design, args.points, args.seed)  # checks sizes, before JAX
    chunk = chunk_size_for(args.batch, len(coded))
    design_spec(cfg, coded, args.terrains, args.seed, chunk)
    common = dict(
        design=design,
        points=args.points,
        terrains=args.terrains,
        seed=args.seed,
        out=out,
        confirm_terrains=args.confirm_terrains,
        seconds_per_rollout=args.estimate,
    )
    if args.dry_run:
        run_doe(cfg, run_chunk=lambda jobs: None, batch=args.batch, dry_run=True, **common)
        return 0

    import jax

    from mjx_landing.sim import runner as experiment

    d = jax.devices()[0]
    device = f"{d.platform}:{d.device_kind}"
    print(f"device: {device} ({len(jax.devices())} device(s))", flush=True)
    runners: dict[int, Any] = {}

    def runner(b: int):
        if b not in runners:
            runners[b] = experiment.ChunkRunner(b)
        return runners[b]

    bd = stage_chunk_size(out / "design", chunk)  # a resumed folder keeps its chunk size
    bc = stage_chunk_size(out / "confirm", chunk)
    meta = {"command": " ".join(sys.argv), "device": device, "gpu": d.platform != "cpu"}
    res = run_doe(
        cfg,
        run_chunk=runner(bd),
        confirm_run_chunk=runner(bc),
        batch=args.batch,
        meta=meta,
        **common,
    )
    assert res is not None
    rec = res.recommendation
    print("recommended gains: " + ", ".join(f"{k} = {rec.gains[k]:.4g}" for k in GAIN_KEYS))
    print(
        f"predicted success {rec.predicted['success']:.3f} (proposed "
        f"{rec.proposed_predicted['success']:.3f})"
    )
    if res.confirm is not None:
        print(f"confirmation: {res.confirm.mcnemar}")
    print("wrote " + ", ".join(str(p) for p in res.files.values()))
    return 0
