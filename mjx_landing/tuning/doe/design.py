"""Designs in coded units and the sweeps that run them.

Coding: factor ``x = -1`` at the low end of its range, ``+1`` at the high end, ``0`` at
the geometric mean (log units, `Factor`). Designs come from maintained libraries, all
seeded: ``scipy.stats.qmc`` (``lhs``, ``sobol``) and ``pyDOE3`` (``factorial``,
``fracfact``, ``ccd``). Every design point becomes an inline gain set (``p000``, ...) of
one `mjx_landing.campaign.SweepSpec`, so that every point walks the same terrains. With
the ``s50`` response the sweep has one experiment per level of the severity ladder
(:func:`ladder_experiments`, the ladder of ``mjx-landing margin``), so that every point
walks the same terrains at every level.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from mjx_landing.config.validate import is_int
from mjx_landing.errors import InvalidConfig
from mjx_landing.tuning.doe.config import CCD_FACES, GAIN_KEYS, DoeConfig

__all__ = [
    "DESIGNS",
    "check_count",
    "check_design",
    "chunk_size_for",
    "coded_to_gains",
    "confirm_spec",
    "design_library",
    "design_spec",
    "gain_table",
    "gains_to_coded",
    "ladder_experiments",
    "make_design",
    "point_names",
    "round_sig",
]

#: Design types of ``--design``.
DESIGNS: tuple[str, ...] = ("lhs", "sobol", "factorial", "fracfact", "ccd")
_MAX_POINTS = 10000
_LIBS = {
    "lhs": "scipy.stats.qmc.LatinHypercube",
    "sobol": "scipy.stats.qmc.Sobol, scrambled",
    "factorial": "pyDOE3.fullfact",
    "fracfact": "pyDOE3.fracfact_by_res",
    "ccd": "pyDOE3.ccdesign",
}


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


def round_sig(x: float, digits: int) -> float:
    """``x`` rounded to ``digits`` significant digits (0 and non-finite values as they are)."""
    if x == 0 or not math.isfinite(x):
        return float(x)
    return float(f"{x:.{digits}g}")


# --------------------------------------------------------------------------- designs


def check_count(points: Any, name: str = "--points") -> int:
    """A positive integer count (points, terrains, batch), else `InvalidConfig` naming
    the flag ``name``."""
    if not is_int(points) or points <= 0:
        raise InvalidConfig(f"{name} must be a positive integer, got {points!r}.")
    return int(points)


def check_design(design: Any) -> str:
    """One of :data:`DESIGNS`, else `InvalidConfig`."""
    if design not in DESIGNS:
        raise InvalidConfig(f"unknown --design {design!r}: use one of {', '.join(DESIGNS)}.")
    return str(design)


def design_library(cfg: DoeConfig, design: str) -> str:
    """The library function behind ``design`` and its settings, in words."""
    extra = {
        "factorial": f", {cfg.levels} levels",
        "fracfact": f", resolution {cfg.resolution}",
        "ccd": f", {cfg.ccd_face}",
    }.get(design, "")
    if design in ("factorial", "fracfact", "ccd") and cfg.center_points:
        extra += ", plus a centre point"
    return _LIBS[design] + extra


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
        X = np.asarray(pyDOE3.ccdesign(k, center=(0, 0), face=CCD_FACES[cfg.ccd_face]), np.float64)
    else:  # pragma: no cover - checked by the caller
        raise InvalidConfig(f"unknown design {design!r}.")
    if cfg.center_points:
        X = np.vstack([X, np.zeros((1, k))])
    return X


def _dedupe(X: np.ndarray) -> np.ndarray:
    _, first = np.unique(np.round(X, 12), axis=0, return_index=True)
    return X[np.sort(first)]


def _space_filling(design: str, k: int, n: int, seed: int) -> np.ndarray:
    """``n`` points of a Latin hypercube or a scrambled Sobol set in ``[-1, 1]^k``."""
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
    design = check_design(design)
    if not is_int(seed) or seed < 0:
        raise InvalidConfig(f"--seed must be an integer >= 0, got {seed!r}.")
    k = len(cfg.factors)
    if design in ("lhs", "sobol"):
        if points is None:
            raise InvalidConfig(
                f"--design {design} needs --points N (the number of design points), e.g. "
                f"--points {8 * k}."
            )
        n = check_count(points)
        if n > _MAX_POINTS:
            raise InvalidConfig(f"--points must be at most {_MAX_POINTS}, got {n}.")
        return _space_filling(design, k, n, seed)
    X = _dedupe(np.clip(_fixed_design(cfg, design), -1.0, 1.0))
    if points is not None:
        n = check_count(points)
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


def gain_table(cfg: DoeConfig, coded: np.ndarray) -> pd.DataFrame:
    """Gains of the points, rounded to 6 significant digits and clipped to the ranges."""
    g = coded_to_gains(cfg, coded)
    for key in GAIN_KEYS:
        g[key] = [round_sig(float(v), 6) for v in g[key]]
    for f in cfg.factors:
        g[f.name] = g[f.name].clip(f.lo, f.hi)
    return g


def _inline(name: str, row: Mapping[str, float]) -> dict[str, Any]:
    return {
        "name": name,
        **{n: [float(row[f"{n}{i}"]) for i in (1, 2, 3)] for n in "mbk"},
    }


def ladder_experiments(cfg: DoeConfig) -> list[dict[str, Any]]:
    """The sweeps' experiments: the one terrain preset (``errors``), or one experiment per
    severity level (``s50``: `mjx_landing.analysis.margin.severity_ladder`, named
    ``s<level>``, the same preset and so the same draws at every level, one tile
    thickness for all levels and so one compiled program)."""
    if not cfg.is_s50:
        return [{"name": cfg.experiment_name, "terrain": cfg.terrain}]
    from mjx_landing.analysis import margin
    from mjx_landing.plant.terrain import preset as preset_lib

    return margin.severity_ladder(
        cfg.terrain, cfg.severity_levels, cfg.max_severity, preset_lib.load_with_overrides
    )


def _spec(cfg: DoeConfig, name: str, gains: list, terrains: int, seed: int, batch: int, desc: str):
    from mjx_landing import campaign

    setup = {} if cfg.setup == "default" else {"setup": cfg.setup}
    # The ladder's levels share one tile geometry (one program): a chunk may hold rows of
    # several levels, so that a batch is filled across them.
    mix = {"mix_experiments": True} if cfg.is_s50 else {}
    return campaign.SweepSpec.from_dict(
        {
            **setup,
            **mix,
            "name": name,
            "description": desc,
            "seed": seed,
            "terrains": terrains,
            "steps": cfg.steps,
            "chunk_size": batch,
            "experiments": ladder_experiments(cfg),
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
    """The sweep of the design: one inline gain set per point, all on the same terrains
    (at every level of the severity ladder with the ``s50`` response)."""
    coded = np.atleast_2d(np.asarray(coded, np.float64))
    check_count(terrains, "--terrains")
    check_count(batch, "--batch")
    g = gain_table(cfg, coded)
    names = point_names(len(g))
    gains = [_inline(n, row) for n, row in zip(names, g.to_dict("records"), strict=True)]
    desc = (
        f"DOE over HAC gains {', '.join(cfg.factor_names)}: {len(g)} points x {terrains} "
        f"terrain(s), {cfg.variant} on {cfg.terrain}"
    )
    if cfg.is_s50:
        desc += f" at {cfg.severity_levels} severity levels 0..{cfg.max_severity:g} (s50)"
    return _spec(cfg, f"{cfg.name}-design", gains, terrains, seed, batch, desc)


def confirm_spec(
    cfg: DoeConfig, best: Mapping[str, float], terrains: int, seed: int, batch: int = 64
):
    """Confirmation sweep: ``best`` (gains m1..k3) vs ``proposed`` on fresh terrains (at
    the design's severity ladder with the ``s50`` response).

    ``seed`` is the design's; the terrains use ``seed + cfg.confirm_seed_offset``.
    """
    check_count(terrains, "--confirm-terrains")
    s = seed + cfg.confirm_seed_offset
    desc = f"DOE confirmation: recommended gains vs proposed, {cfg.variant} on {cfg.terrain}"
    return _spec(
        cfg, f"{cfg.name}-confirm", ["proposed", _inline("best", best)], terrains, s, batch, desc
    )
