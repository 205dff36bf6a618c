"""Perturbations of the physics and of the robot that the paper does not specify (a
sweep's ``perturbations`` axis): each rollout of a sweep runs under one of them, as
per-rollout data of one compiled program (`sim.perturb`).

A perturbation is a name and any of the fields of `FIELDS`; a field left out keeps the
model's own value (the *nominal*). What each field does:

- ``ground_friction``: sliding friction of the ground (floor and tiles) and of the soles,
  so that every sole contact has it (MuJoCo takes the larger of two geoms'). Nominal:
  the model's floor friction, 1.0.
- ``qp_friction``: the friction coefficient of the QP's contact pyramids
  (`WBCConfig.friction`, nominal 0.6): what the controller assumes.
- ``solref_timeconst``: MuJoCo's contact time constant (s) of every sole contact: the
  softness of the ground (nominal 0.02 s, MuJoCo's default; at least two physics steps).
- ``solimp_dmin``, ``solimp_dmax``: MuJoCo's contact impedance at zero and full
  penetration (nominal 0.9 and 0.95).
- ``contact_threshold_n``: the sensed normal force above which the controller counts a
  contact (HAC's trigger; nominal 30 N).
- ``mass_error``: every link's mass and inertia are ``1 + mass_error`` times the model's,
  while the controller keeps the model's: exact for a uniform scale, since M(q) and the
  bias forces are linear in the masses (the controller's M and h are the plant's divided
  by the factor, armature and damping kept).
- ``com_error_m``: the torso's centre of mass sits this far ahead (+x, torso frame) of
  where the controller's model has it: the torso's weight acts there (a torque on the
  torso; its inertia is left as it is).
- ``ft_noise_n``: white noise on the ankle force/torque sensors as the controller reads
  them: standard deviation in N per force axis (the torques get 0.05 m times it, in N m).
- ``ft_bias_n``: a constant offset of the sensors' normal force (N, sensor z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from mjx_landing.config.validate import is_name, is_number
from mjx_landing.errors import InvalidConfig

__all__ = ["COLUMNS", "FIELDS", "NOMINAL", "Perturbation", "parse_perturbations"]

#: field -> (lowest, highest, unit): the values a perturbation may take.
FIELDS: dict[str, tuple[float, float, str]] = {
    "ground_friction": (0.05, 3.0, ""),
    "qp_friction": (0.05, 3.0, ""),
    "solref_timeconst": (0.002, 0.5, "s"),
    "solimp_dmin": (0.01, 0.9999, ""),
    "solimp_dmax": (0.01, 0.9999, ""),
    "contact_threshold_n": (1.0, 500.0, "N"),
    "mass_error": (-0.5, 0.5, ""),
    "com_error_m": (-0.2, 0.2, "m"),
    "ft_noise_n": (0.0, 200.0, "N"),
    "ft_bias_n": (-200.0, 200.0, "N"),
}
#: The job and result columns of a perturbed sweep: the name, then one per field (NaN:
#: the nominal value).
COLUMNS: tuple[str, ...] = ("perturbation", *(f"pert_{k}" for k in FIELDS))
#: The name of the perturbation that changes nothing.
NOMINAL = "nominal"


@dataclass(frozen=True)
class Perturbation:
    """A named set of perturbed values (`FIELDS`); a field not given is nominal."""

    name: str = NOMINAL
    values: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for k, v in self.values.items():
            if k not in FIELDS:
                raise InvalidConfig(
                    f"perturbation {self.name!r} has unknown field {k!r}; use {', '.join(FIELDS)}."
                )
            lo, hi, unit = FIELDS[k]
            if not (is_number(v) and math.isfinite(v) and lo <= v <= hi):
                raise InvalidConfig(
                    f"perturbation {self.name!r}: {k} must be a number within "
                    f"[{lo:g}, {hi:g}]{' ' + unit if unit else ''}, got {v!r}."
                )
        lo_d = self.values.get("solimp_dmin")
        hi_d = self.values.get("solimp_dmax")
        if lo_d is not None and hi_d is not None and lo_d > hi_d:
            raise InvalidConfig(
                f"perturbation {self.name!r}: solimp_dmin ({lo_d:g}) must not exceed "
                f"solimp_dmax ({hi_d:g})."
            )
        if self.name == NOMINAL and self.values:
            raise InvalidConfig(
                f"the perturbation named {NOMINAL!r} changes nothing; give this one another name."
            )

    def row(self) -> dict[str, Any]:
        """The job columns (`COLUMNS`) of this perturbation."""
        return {"perturbation": self.name} | {
            f"pert_{k}": float(self.values.get(k, math.nan)) for k in FIELDS
        }

    def to_spec(self) -> dict[str, Any]:
        return {"name": self.name, **{k: float(v) for k, v in self.values.items()}}


def parse_perturbations(raw: Any, src: str) -> tuple[Perturbation, ...]:
    """A sweep's ``perturbations`` list of tables (each ``name`` and fields) as
    `Perturbation` values; `InvalidConfig` naming ``src`` and what to fix. The nominal
    (no field) comes first, added when the list lacks it, so each conclusion can be
    compared against it on the same terrains."""
    if not isinstance(raw, list) or not raw:
        raise InvalidConfig(
            f"{src}: field 'perturbations' must be a non-empty list of tables "
            "([[perturbations]] with a name and fields)."
        )
    out: list[Perturbation] = []
    for i, t in enumerate(raw):
        if not isinstance(t, dict):
            raise InvalidConfig(
                f"{src}: perturbations[{i}] must be a table with a name and fields, got {t!r}."
            )
        name = t.get("name")
        if not (isinstance(name, str) and is_name(name)):
            raise InvalidConfig(
                f"{src}: perturbations[{i}] needs a name of letters, digits and _ . + -, "
                f"got {name!r}."
            )
        try:
            p = Perturbation(name, {k: v for k, v in t.items() if k != "name"})
        except InvalidConfig as e:
            raise InvalidConfig(f"{src}: {e}") from None
        if any(q.name == name for q in out):
            raise InvalidConfig(f"{src}: perturbation {name!r} is listed twice; name each once.")
        out.append(p)
    nominal = [p for p in out if p.name == NOMINAL]
    return (nominal[0] if nominal else Perturbation(),) + tuple(p for p in out if p.name != NOMINAL)
