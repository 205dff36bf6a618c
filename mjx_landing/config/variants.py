"""The controller variants of Table II, the ablations of HAC, and what each name means."""

from __future__ import annotations

from typing import NamedTuple

from mjx_landing.errors import InvalidConfig

#: Controller variants in the order of Table II: flat foot (FF), heel strike (HS), each
#: without and with hybrid admittance control (HAC).
TABLE2_VARIANTS: tuple[str, ...] = ("FF", "HS", "FF+HAC", "HS+HAC")


class HACParts(NamedTuple):
    """Which parts of hybrid admittance control run (`control.hac`).

    The full HAC of the paper is admittance, reset and hold on, tilt and measured off.
    """

    admittance: bool = True
    """Eq. (12)-(13) on the landing axes (z, roll, pitch in {C})."""
    reset: bool = True
    """The slip axes (x, y, yaw) reset to the pose at contact."""
    hold: bool = True
    """Through a heel strike's planned heel roll the admittance holds its adjustment
    instead of integrating (no effect on flat-foot walking, which has no roll)."""
    tilt: bool = False
    """{C}'s z axis along the ground normal the sole's contacts report at the first
    contact (the tile normal), instead of vertical with the foot's heading."""
    measured: bool = False
    """Eq. (13) driven by the measured pose error of the foot, s - s_d, and its rate,
    instead of integrating the virtual adjustment e on its own."""


FULL_HAC = HACParts()

#: The ablations of HAC: suffix -> (parts, what it means). A name is ``FF+<suffix>`` or
#: ``HS+<suffix>``; each differs from ``X+HAC`` in one part only.
ABLATIONS: dict[str, tuple[HACParts, str]] = {
    "ADM": (HACParts(reset=False), "admittance only: HAC without the slip-axis reset"),
    "RESET": (HACParts(admittance=False), "reset only: HAC without the admittance"),
    "HAC-nohold": (
        HACParts(hold=False),
        "HAC integrating the admittance through the heel roll (FF: the same as HAC)",
    ),
    "HAC-tilt": (HACParts(tilt=True), "HAC in the contact frame along the tile normal"),
    "HAC-meas": (HACParts(measured=True), "HAC with eq. (13) on the measured pose error"),
}

#: The ablation variants, by style then by the order of `ABLATIONS`.
ABLATION_VARIANTS: tuple[str, ...] = tuple(
    f"{style}+{suffix}" for suffix in ABLATIONS for style in ("FF", "HS")
)

#: Every variant a sweep may run: Table II's, then the ablations.
VARIANTS: tuple[str, ...] = TABLE2_VARIANTS + ABLATION_VARIANTS
#: The variants that run HAC (in full or in part), and so take gains.
HAC_VARIANTS: tuple[str, ...] = tuple(v for v in VARIANTS if "+" in v)
#: The gain-set label of a rollout without HAC.
NO_GAINS = "none"
#: Largest heel-strike angle a sweep may ask for (the impact analysis's range), degrees.
MAX_HEEL_ANGLE_DEG = 18.0


class Variant(NamedTuple):
    """A variant name split into its walking style, whether HAC runs, and which parts."""

    name: str
    style: str
    """``"FF"`` or ``"HS"``."""
    hac: bool
    parts: HACParts = FULL_HAC
    """The parts of HAC that run (`FULL_HAC` for a Table II variant)."""

    @property
    def full(self) -> str:
        """The Table II variant this one ablates (``X+HAC``), or its own name."""
        return f"{self.style}+HAC" if self.name in ABLATION_VARIANTS else self.name

    @property
    def base(self) -> str:
        """The variant without HAC of the same style (``FF`` or ``HS``)."""
        return self.style


def parse_variant(name: str) -> Variant:
    """`Variant` of a variant name; `InvalidConfig` for any other string."""
    if name not in VARIANTS:
        raise InvalidConfig(f"unknown variant {name!r}; use one of {', '.join(VARIANTS)}.")
    style, _, suffix = name.partition("+")
    parts = ABLATIONS[suffix][0] if suffix in ABLATIONS else FULL_HAC
    return Variant(name, style, bool(suffix), parts)


def standard_pairs(names) -> list[tuple[str, str]]:
    """The comparisons ``(a, b)`` a report makes among the variants `names`: the paper's
    (HS vs FF; X+HAC vs X; HS+HAC vs FF+HAC), then each ablation against the full X+HAC it
    takes a part out of (what that part buys) and against X (what the rest buys alone).
    Pairs with a variant not in `names` are left out."""
    have = set(names)
    pairs = [("HS", "FF"), ("FF+HAC", "FF"), ("HS+HAC", "HS"), ("HS+HAC", "FF+HAC")]
    for a in ABLATION_VARIANTS:
        v = parse_variant(a)
        pairs += [(a, v.full), (a, v.base)]
    return [(a, b) for a, b in pairs if a in have and b in have]
