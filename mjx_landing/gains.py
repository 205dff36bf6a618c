"""HAC gain sets (Table I) and their validation; numpy only, no JAX.

Kept apart from `hac` so that sweep files and CLI arguments are validated without
importing JAX.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from mjx_landing.exceptions import InvalidConfig

# Table I of the paper: (m1, m2, m3), (b1, b2, b3), (k1, k2, k3) for z, roll, pitch.
# Units: kg and kg m^2; N s/m and N m s/rad; N/m and N m/rad.
GAIN_SETS: dict[str, dict[str, tuple[float, float, float]]] = {
    "small": {"m": (6.0, 0.11, 0.12), "b": (54.0, 0.8, 0.9), "k": (1340.0, 1.8, 1.9)},
    "proposed": {"m": (6.0, 0.11, 0.12), "b": (300.0, 4.2, 2.4), "k": (1340.0, 11.0, 5.4)},
    "large": {"m": (6.0, 0.11, 0.12), "b": (300.0, 4.2, 4.6), "k": (3730.0, 11.0, 12.0)},
}


class HACGains(NamedTuple):
    """Diagonals of M_d, B_d, K_d for (z, roll, pitch) in {C}; arrays (3,) each."""

    m: np.ndarray
    b: np.ndarray
    k: np.ndarray


def make_gains(spec: str | Mapping) -> HACGains:
    """Gains from a preset name (`small`, `proposed`, `large`) or a mapping.

    A mapping has keys m, b, k (three values each) or m1..m3, b1..b3, k1..k3; missing
    m values default to Table I's. Every value must be finite and positive (m, k) or
    non-negative (b).
    """
    if isinstance(spec, str):
        if spec not in GAIN_SETS:
            raise InvalidConfig(
                f"unknown gain set {spec!r}: use one of {', '.join(GAIN_SETS)} or a TOML file."
            )
        g = GAIN_SETS[spec]
        return HACGains(*(np.asarray(g[n], np.float64) for n in "mbk"))
    values: dict[str, list[float]] = {}
    allowed = {"m", "b", "k"} | {f"{n}{i}" for n in "mbk" for i in (1, 2, 3)}
    unknown = sorted(set(spec) - allowed)
    if unknown:
        raise InvalidConfig(
            f"unknown gain keys {unknown}: use m, b, k (3 values each) or m1..m3, b1..b3, k1..k3."
        )
    for n in "mbk":
        if n in spec:
            v = spec[n]
            if not isinstance(v, list | tuple) or len(v) != 3:
                raise InvalidConfig(f"gain {n!r} must be a list of 3 numbers (z, roll, pitch).")
            values[n] = [v[0], v[1], v[2]]
        else:
            default = GAIN_SETS["proposed"][n] if n == "m" else (None, None, None)
            values[n] = [spec.get(f"{n}{i + 1}", default[i]) for i in range(3)]
            if None in values[n]:
                raise InvalidConfig(f"gain {n} needs values for {n}1, {n}2 and {n}3.")
    for n in "mbk":
        for i, x in enumerate(values[n]):
            if not isinstance(x, int | float) or isinstance(x, bool) or not math.isfinite(x):
                raise InvalidConfig(f"gain {n}{i + 1} must be a finite number, got {x!r}.")
            if x < 0 or (n != "b" and x == 0):
                need = "non-negative" if n == "b" else "positive"
                raise InvalidConfig(f"gain {n}{i + 1} must be {need}, got {x!r}.")
    return HACGains(*(np.asarray(values[n], np.float64) for n in "mbk"))
