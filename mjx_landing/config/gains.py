"""HAC gain sets (Table I): one typed value from the command line to the rollout.

A gain set is read once, from a preset name, a TOML file or an inline table, into a
`GainSet` (validated on construction); the job table carries its nine numbers as
float columns (`GAIN_COLUMNS`), and the rollout takes them as `HACGains` arrays. numpy
only, no JAX, so sweep files and command-line values are checked before anything
compiles.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mjx_landing.config import files
from mjx_landing.config.validate import is_name, is_number
from mjx_landing.errors import InvalidConfig

# Table I of the paper: (m1, m2, m3), (b1, b2, b3), (k1, k2, k3) for z, roll, pitch.
# Units: kg and kg m^2; N s/m and N m s/rad; N/m and N m/rad.
GAIN_SETS: dict[str, dict[str, tuple[float, float, float]]] = {
    "small": {"m": (6.0, 0.11, 0.12), "b": (54.0, 0.8, 0.9), "k": (1340.0, 1.8, 1.9)},
    "proposed": {"m": (6.0, 0.11, 0.12), "b": (300.0, 4.2, 2.4), "k": (1340.0, 11.0, 5.4)},
    "large": {"m": (6.0, 0.11, 0.12), "b": (300.0, 4.2, 4.6), "k": (3730.0, 11.0, 12.0)},
}
#: The nine gains by name: m1..m3, b1..b3, k1..k3 (1: z, 2: roll, 3: pitch).
GAIN_KEYS: tuple[str, ...] = tuple(f"{n}{i}" for n in "mbk" for i in (1, 2, 3))
#: Their float columns in a job table (NaN for a rollout without HAC).
GAIN_COLUMNS: tuple[str, ...] = tuple(f"gains_{k}" for k in GAIN_KEYS)
#: Largest gain accepted: far above any physical admittance, small enough that the
#: float32 rollout cannot overflow on it.
MAX_GAIN = 1e7


class HACGains(NamedTuple):
    """Diagonals of M_d, B_d, K_d for (z, roll, pitch) in {C}; arrays (3,) each: the form
    the controller (`control.hac`) takes."""

    m: np.ndarray
    b: np.ndarray
    k: np.ndarray


Triple = tuple[float, float, float]


@dataclass(frozen=True)
class GainSet:
    """A named, validated HAC gain set (z, roll, pitch diagonals of M_d, B_d, K_d).

    ``inline``: not one of Table I's presets, so a sweep file writes its values out.
    """

    name: str
    m: Triple
    b: Triple
    k: Triple
    inline: bool = False

    def __post_init__(self) -> None:
        if not is_name(self.name):
            raise InvalidConfig(
                f"gain set name {self.name!r} must be a label of letters, digits and _ . + -."
            )
        for n in "mbk":
            v = getattr(self, n)
            if not isinstance(v, tuple | list) or len(v) != 3:
                raise InvalidConfig(f"gain {n!r} must be 3 numbers (z, roll, pitch), got {v!r}.")
            for i, x in enumerate(v):
                _check_gain(f"{n}{i + 1}", x)
            object.__setattr__(self, n, tuple(float(x) for x in v))

    @classmethod
    def preset(cls, name: str) -> GainSet:
        """One of Table I's sets: ``small``, ``proposed``, ``large``."""
        if name not in GAIN_SETS:
            raise InvalidConfig(
                f"unknown gain set {name!r}: use one of {', '.join(GAIN_SETS)} or a TOML file."
            )
        g = GAIN_SETS[name]
        return cls(name, g["m"], g["b"], g["k"])

    @classmethod
    def from_mapping(cls, values: Mapping, name: str) -> GainSet:
        """An inline set from m, b, k (3 values each) or m1..m3, b1..b3, k1..k3; missing
        m values default to Table I's (the same in every set)."""
        if not isinstance(values, Mapping):
            raise InvalidConfig(
                f"gains must be a table of m, b, k values (3 each), got {values!r}."
            )
        allowed = {"m", "b", "k", *GAIN_KEYS}
        unknown = sorted(str(k) for k in set(values) - allowed)
        if unknown:
            raise InvalidConfig(
                f"unknown gain keys {unknown}: use m, b, k (3 values each) or m1..m3, "
                "b1..b3, k1..k3."
            )
        out = {}
        for n in "mbk":
            if n in values:
                v = values[n]
                if not isinstance(v, list | tuple) or len(v) != 3:
                    raise InvalidConfig(f"gain {n!r} must be a list of 3 numbers (z, roll, pitch).")
                out[n] = tuple(v)
            else:
                default = GAIN_SETS["proposed"][n] if n == "m" else (None, None, None)
                out[n] = tuple(values.get(f"{n}{i + 1}", default[i]) for i in range(3))
                if None in out[n]:
                    raise InvalidConfig(f"gain {n} needs values for {n}1, {n}2 and {n}3.")
        return cls(name, out["m"], out["b"], out["k"], inline=True)

    @classmethod
    def from_row(cls, name: str, row: Mapping) -> GainSet:
        """The set stored in a job row's `GAIN_COLUMNS`."""
        v = [float(row[c]) for c in GAIN_COLUMNS]
        return cls(name, tuple(v[0:3]), tuple(v[3:6]), tuple(v[6:9]), name not in GAIN_SETS)

    def arrays(self) -> HACGains:
        """The float64 arrays the controller takes."""
        return HACGains(*(np.asarray(getattr(self, n), np.float64) for n in "mbk"))

    def flat(self) -> dict[str, float]:
        """``{"m1": ..., ..., "k3": ...}``."""
        return {f"{n}{i + 1}": getattr(self, n)[i] for n in "mbk" for i in range(3)}

    def to_spec(self) -> str | dict:
        """A preset's name, or an inline table ``{name, m, b, k}`` (sweep-file form)."""
        if not self.inline:
            return self.name
        return {"name": self.name, "m": list(self.m), "b": list(self.b), "k": list(self.k)}


def _check_gain(key: str, x) -> None:
    if not is_number(x) or not math.isfinite(x):
        raise InvalidConfig(f"gain {key} must be a finite number, got {x!r}.")
    if x < 0 or (key[0] != "b" and x == 0):
        need = "non-negative" if key[0] == "b" else "positive"
        raise InvalidConfig(f"gain {key} must be {need}, got {x!r}.")
    if x > MAX_GAIN:
        raise InvalidConfig(f"gain {key} = {x!r} is above {MAX_GAIN:g}; give a physical value.")


def make_gains(spec: str | Mapping | GainSet) -> HACGains:
    """`HACGains` arrays from a preset name, a mapping (see `GainSet.from_mapping`) or a
    `GainSet`; every value checked."""
    if isinstance(spec, GainSet):
        return spec.arrays()
    if isinstance(spec, str):
        return GainSet.preset(spec).arrays()
    return GainSet.from_mapping(spec, "inline").arrays()


def read_gain_file(path: str | Path, name: str | None = None) -> GainSet:
    """The gain set of a TOML file (m, b, k or m1..k3, at the top level or in a
    ``[gains]`` table), named ``name`` (default: the file's stem)."""
    p = Path(path)
    if not p.exists():
        raise InvalidConfig(f"gain file {p} does not exist; check the path.")
    data = files.read_toml(p, "gain file")
    spec = data.get("gains", data)
    if not isinstance(spec, Mapping):
        raise InvalidConfig(f"gain file {p}: 'gains' must be a table of m, b, k values.")
    label = name or p.stem
    if not is_name(label):
        label = "file"
    try:
        return GainSet.from_mapping(dict(spec), label)
    except InvalidConfig as e:
        raise InvalidConfig(f"gain file {p}: {e}") from None


def _fmt(x: float) -> str:
    return repr(float(x))


def write_gain_file(path: str | Path, gains: GainSet, comment: str = "") -> Path:
    """Write a ``[gains]`` TOML that `read_gain_file` (and ``--gains FILE.toml``) reads
    back to the same values; ``comment`` becomes ``#`` lines above it."""
    lines = [f"# {line}" for line in comment.splitlines()] if comment else []
    lines.append("# HAC gains of eq. (13) for (z, roll, pitch): M_d, B_d, K_d diagonals;")
    lines.append("# m [kg, kg m^2], b [N s/m, N m s/rad], k [N/m, N m/rad].")
    lines.append("[gains]")
    for n in "mbk":
        lines.append(f"{n} = [{', '.join(_fmt(x) for x in getattr(gains, n))}]")
    p = files.write_text(Path(path), "\n".join(lines) + "\n")
    back = read_gain_file(p, gains.name)
    assert (back.m, back.b, back.k) == (gains.m, gains.b, gains.k), "gain file round trip"
    return p


def gain_set_arg(value: str, flag: str = "--gains") -> GainSet:
    """A command-line gain value: a preset name or the path of a ``.toml`` gain file."""
    if value.endswith(".toml") or "/" in value or "\\" in value:
        return read_gain_file(value)
    if value not in GAIN_SETS:
        raise InvalidConfig(
            f"{flag} {value!r} is neither a gain set ({', '.join(GAIN_SETS)}) nor a .toml file."
        )
    return GainSet.preset(value)


def list_gain_sets() -> list[str]:
    """The names of Table I's gain sets."""
    return list(GAIN_SETS)
