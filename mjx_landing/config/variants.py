"""The controller variants of Table II and what each name means."""

from __future__ import annotations

from typing import NamedTuple

from mjx_landing.errors import InvalidConfig

#: Controller variants in the order of Table II: flat foot (FF), heel strike (HS), each
#: without and with hybrid admittance control (HAC).
VARIANTS: tuple[str, ...] = ("FF", "HS", "FF+HAC", "HS+HAC")
#: The variants that run HAC, and so take gains.
HAC_VARIANTS: tuple[str, ...] = tuple(v for v in VARIANTS if v.endswith("+HAC"))
#: The gain-set label of a rollout without HAC.
NO_GAINS = "none"
#: Largest heel-strike angle a sweep may ask for (the impact analysis's range), degrees.
MAX_HEEL_ANGLE_DEG = 18.0


class Variant(NamedTuple):
    """A variant name split into its walking style and whether HAC runs."""

    name: str
    style: str
    """``"FF"`` or ``"HS"``."""
    hac: bool


def parse_variant(name: str) -> Variant:
    """`Variant` of a Table II name; `InvalidConfig` for any other string."""
    if name not in VARIANTS:
        raise InvalidConfig(f"unknown variant {name!r}; use one of {', '.join(VARIANTS)}.")
    return Variant(name, "HS" if name.startswith("HS") else "FF", name.endswith("+HAC"))
