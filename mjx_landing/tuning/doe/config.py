"""The DOE config: its schema (`Factor`, `DoeConfig`), its checks and its file.

`config_from_dict` checks a TOML table section by section (one function each, every
error one sentence naming the file, the key and the fix); `load_config` reads the file.
The keys are listed in the package docstring (`mjx_landing.tuning.doe`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mjx_landing.config import paths
from mjx_landing.config.files import read_toml
from mjx_landing.config.gains import GAIN_KEYS, GainSet
from mjx_landing.config.validate import is_finite, is_int, is_name
from mjx_landing.config.variants import HAC_VARIANTS, MAX_HEEL_ANGLE_DEG
from mjx_landing.errors import InvalidConfig

__all__ = [
    "CCD_FACES",
    "DEFAULT_WEIGHTS",
    "GAIN_KEYS",
    "MODEL_KINDS",
    "RESPONSES",
    "RESPONSE_KINDS",
    "DoeConfig",
    "Factor",
    "config_from_dict",
    "default_config",
    "load_config",
]

#: Error responses modelled by OLS (per point: mean over its successful rollouts).
RESPONSES: tuple[str, ...] = (
    "foot_z_error_m",
    "foot_z_vel_error_mps",
    "com_error_rms_m",
    "zmp_error_rms_m",
    "impact_peak_force_n",
)
#: Default weights of the scalarized objective.
DEFAULT_WEIGHTS: dict[str, float] = {
    "foot_z_error_m": 1.0,
    "foot_z_vel_error_mps": 1.0,
    "com_error_rms_m": 1.0,
    "zmp_error_rms_m": 1.0,
    "impact_peak_force_n": 0.5,
}
#: What the DOE models (``[analysis] response``, ``--response``): ``errors``, the success
#: GLM and the error surfaces; ``s50``, the robustness margin (`mjx_landing.analysis.margin`)
#: over a severity ladder.
RESPONSE_KINDS: tuple[str, ...] = ("errors", "s50")
#: Bounds of the severity ladder (as ``mjx-landing margin`` checks them).
MAX_LEVELS = 64
MAX_SEVERITY = 10.0
#: Response-surface model kinds, richest first (``auto`` picks the first estimable one).
MODEL_KINDS: tuple[str, ...] = ("quadratic", "pure-quadratic", "interaction", "linear")
#: ``[design] ccd_face`` values and the ``face`` argument of ``pyDOE3.ccdesign``.
CCD_FACES: dict[str, str] = {"faced": "ccf", "inscribed": "cci"}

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
_ANALYSIS_KEYS = (
    "model",
    "success_tolerance",
    "candidates",
    "ridge_alpha",
    "weights",
    "response",
    "levels",
    "max_severity",
)
_CONFIRM_KEYS = ("seed_offset",)
#: Characters a label may not hold (see `validate.NAME_RE`), replaced by ``_``.
_NOT_NAME = re.compile(r"[^A-Za-z0-9_.+-]")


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
    """A validated DOE config (see the package docstring); build with :func:`load_config`."""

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
    response: str = "errors"
    """``errors`` or ``s50`` (:data:`RESPONSE_KINDS`)."""
    severity_levels: int = 6
    """Levels K of the severity ladder (``s50`` only)."""
    max_severity: float = 3.5
    """Highest level of the ladder, levels evenly spaced from 0 (``s50`` only)."""
    setup: str = "default"
    """The named setup the design's rollouts run under (`campaign.setups`; ``--setup``)."""
    source: str = field(default="<dict>", compare=False)

    @property
    def factor_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.factors)

    @property
    def is_s50(self) -> bool:
        return self.response == "s50"

    @property
    def weights_dict(self) -> dict[str, float]:
        return dict(self.weights)

    @property
    def experiment_name(self) -> str:
        """Experiment label of the sweeps: the preset name (or a path's stem)."""
        ref = self.terrain
        if _is_path(ref):
            ref = Path(ref).stem
        return _NOT_NAME.sub("_", ref) or "terrain"

    def to_dict(self) -> dict[str, Any]:
        d = self._dict()
        if self.is_s50:  # the errors run's dict (its sweeps' meta) stays as it was
            d["analysis"].update(
                response=self.response, levels=self.severity_levels, max_severity=self.max_severity
            )
        return d

    def _dict(self) -> dict[str, Any]:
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


# --------------------------------------------------------------------------- checks


def _is_path(ref: str) -> bool:
    return paths.is_path_ref(ref)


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


def _check_top(d: Any, src: str) -> dict[str, Any]:
    """The table itself, its keys, ``name`` and ``description``."""
    if not isinstance(d, Mapping):
        raise InvalidConfig(f"{src}: a DOE config must be a table of keys, got {d!r}.")
    unknown = sorted(set(d) - set(_TOP_KEYS))
    if unknown:
        raise InvalidConfig(
            f"{src}: unknown key(s) {', '.join(unknown)}; allowed keys are {', '.join(_TOP_KEYS)}."
        )
    name = d.get("name", "doe")
    if not is_name(name):
        raise InvalidConfig(
            f"{src}: 'name' must be a label of letters, digits and _ . + -, got {name!r}."
        )
    description = d.get("description", "")
    if not isinstance(description, str):
        raise InvalidConfig(f"{src}: 'description' must be a string, got {description!r}.")
    return {"name": name, "description": description}


def _terrain_exists(ref: str) -> bool:
    return paths.preset_file(ref).is_file()


def _check_terrain(d: Mapping, src: str, terrain: str | None) -> str:
    terrain_v = d.get("terrain", "exp2") if terrain is None else terrain
    where = "--terrain" if terrain is not None else f"{src}: 'terrain'"
    if not isinstance(terrain_v, str) or not terrain_v:
        raise InvalidConfig(f"{where} must be a terrain preset name or a .toml path.")
    if not _terrain_exists(terrain_v):
        known = ", ".join(sorted(p.stem for p in paths.terrains_dir().glob("*.toml"))) or "none"
        raise InvalidConfig(
            f"{where} = {terrain_v!r} is neither a terrain preset (available: {known}) nor "
            "an existing .toml file; fix the name or path."
        )
    return terrain_v


def _check_walk(d: Mapping, src: str, variant: str | None) -> dict[str, Any]:
    """``variant`` (``--variant`` overrides it), ``heel_angle_deg`` and ``steps``."""
    variant_v = d.get("variant", "HS+HAC") if variant is None else variant
    where = "--variant" if variant is not None else f"{src}: 'variant'"
    if variant_v not in HAC_VARIANTS:
        raise InvalidConfig(
            f"{where} = {variant_v!r} is not a variant with HAC gains; use "
            f"{' or '.join(HAC_VARIANTS)}."
        )
    heel = d.get("heel_angle_deg", 5.0)
    if not is_finite(heel) or not 0.0 <= heel <= MAX_HEEL_ANGLE_DEG:
        raise InvalidConfig(
            f"{src}: 'heel_angle_deg' must be a number in 0..{MAX_HEEL_ANGLE_DEG:g}, got {heel!r}."
        )
    steps = d.get("steps", 10)
    if not is_int(steps) or steps < 1:
        raise InvalidConfig(f"{src}: 'steps' must be an integer > 0, got {steps!r}.")
    return {"variant": variant_v, "heel_angle_deg": float(heel), "steps": int(steps)}


def _factor(key: str, v: Any, src: str) -> Factor:
    if not isinstance(v, list | tuple) or len(v) != 2 or not all(is_finite(x) for x in v):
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
    return Factor(key, lo, hi)


def _check_gains(d: Mapping, src: str) -> dict[str, Any]:
    """``[factors]`` and ``[fixed]``: every gain is one or the other (default: fixed at
    Table I's ``proposed`` value), in :data:`GAIN_KEYS` order."""
    raw_f = _table(d, "factors", GAIN_KEYS, src)
    if not raw_f:
        raise InvalidConfig(
            f"{src}: [factors] is empty; list at least one gain as name = [lo, hi] "
            f"(gains: {', '.join(GAIN_KEYS)})."
        )
    factors = tuple(_factor(key, raw_f[key], src) for key in GAIN_KEYS if key in raw_f)
    raw_x = _table(d, "fixed", GAIN_KEYS, src)
    both = sorted(set(raw_x) & set(raw_f))
    if both:
        raise InvalidConfig(
            f"{src}: {', '.join(both)} is both a factor and fixed; keep it in one of "
            "[factors] and [fixed]."
        )
    proposed = GainSet.preset("proposed").flat()
    fixed = []
    for key in GAIN_KEYS:
        if key in raw_f:
            continue
        v = raw_x.get(key, proposed[key])
        if not is_finite(v) or v < 0 or (key[0] != "b" and v == 0):
            need = "non-negative" if key[0] == "b" else "positive"
            raise InvalidConfig(f"{src}: fixed gain {key} must be a {need} number, got {v!r}.")
        fixed.append((key, float(v)))
    return {"factors": factors, "fixed": tuple(fixed)}


def _check_design(d: Mapping, src: str) -> dict[str, Any]:
    """``[design]``: sizes of the factorial, fractional factorial and CCD designs."""
    des = _table(d, "design", _DESIGN_KEYS, src)
    levels = des.get("levels", 2)
    if not is_int(levels) or levels < 2:
        raise InvalidConfig(f"{src}: [design] levels must be an integer >= 2, got {levels!r}.")
    center = des.get("center_points", 1)
    if center not in (0, 1) or isinstance(center, bool):
        raise InvalidConfig(
            f"{src}: [design] center_points must be 0 or 1 (replicates walk the same terrains "
            f"and would repeat identical rollouts), got {center!r}."
        )
    res = des.get("resolution", 5)
    if not is_int(res) or res < 3:
        raise InvalidConfig(f"{src}: [design] resolution must be an integer >= 3, got {res!r}.")
    face = des.get("ccd_face", "faced")
    if face not in CCD_FACES:
        raise InvalidConfig(
            f"{src}: [design] ccd_face must be 'faced' or 'inscribed' (points stay inside the "
            f"ranges), got {face!r}."
        )
    return {
        "levels": int(levels),
        "center_points": int(center),
        "resolution": int(res),
        "ccd_face": face,
    }


def _check_weights(w_raw: Any, src: str) -> tuple[tuple[str, float], ...]:
    """``[analysis.weights]``: unlisted responses keep :data:`DEFAULT_WEIGHTS`."""
    if not isinstance(w_raw, Mapping):
        raise InvalidConfig(f"{src}: [analysis.weights] must be a table response = weight.")
    bad = sorted(set(w_raw) - set(RESPONSES))
    if bad:
        raise InvalidConfig(
            f"{src}: [analysis.weights] has unknown response(s) {', '.join(bad)}; use "
            f"{', '.join(RESPONSES)}."
        )
    weights = {r: float(DEFAULT_WEIGHTS[r]) for r in RESPONSES}
    for r, w in w_raw.items():
        if not is_finite(w) or w < 0:
            raise InvalidConfig(f"{src}: [analysis.weights] {r} must be a number >= 0, got {w!r}.")
        weights[r] = float(w)
    if not any(w > 0 for w in weights.values()):
        raise InvalidConfig(f"{src}: [analysis.weights] needs at least one weight > 0.")
    return tuple(weights.items())


def _check_ladder(ana: Mapping, src: str, cli: Mapping[str, Any]) -> dict[str, Any]:
    """``response``, ``levels`` and ``max_severity`` of ``[analysis]``; ``cli`` holds the
    flags that override them (``--response``, ``--levels``, ``--max-severity``; None:
    not given)."""

    def get(key: str, flag: str, default: Any) -> tuple[Any, str]:
        if cli.get(key) is not None:
            return cli[key], flag
        return ana.get(key, default), f"{src}: [analysis] {key}"

    response, where = get("response", "--response", "errors")
    if response not in RESPONSE_KINDS:
        raise InvalidConfig(
            f"{where} must be one of {', '.join(RESPONSE_KINDS)}, got {response!r}."
        )
    levels, where = get("levels", "--levels", 6)
    if not is_int(levels) or not 2 <= levels <= MAX_LEVELS:
        raise InvalidConfig(
            f"{where} (severity levels) must be an integer within 2..{MAX_LEVELS}, got {levels!r}."
        )
    s_max, where = get("max_severity", "--max-severity", 3.5)
    if not is_finite(s_max) or not 0.0 < s_max <= MAX_SEVERITY:
        raise InvalidConfig(
            f"{where} must be a number within (0, {MAX_SEVERITY:g}], got {s_max!r}."
        )
    if response != "s50":
        flags = [f for k, f in (("levels", "--levels"), ("max_severity", "--max-severity"))
                 if cli.get(k) is not None]  # fmt: skip
        if flags:
            raise InvalidConfig(
                f"{' and '.join(flags)} set(s) the severity ladder of the s50 response; add "
                "--response s50 or drop it."
            )
    return {"response": response, "severity_levels": int(levels), "max_severity": float(s_max)}


def _check_analysis(d: Mapping, src: str, cli: Mapping[str, Any]) -> dict[str, Any]:
    """``[analysis]``: the model kind, the recommendation rule's settings and weights, the
    response and its severity ladder."""
    ana = _table(d, "analysis", _ANALYSIS_KEYS, src)
    model = ana.get("model", "auto")
    if model not in ("auto", *MODEL_KINDS):
        raise InvalidConfig(
            f"{src}: [analysis] model must be one of auto, {', '.join(MODEL_KINDS)}, got {model!r}."
        )
    tol = ana.get("success_tolerance", 0.02)
    if not is_finite(tol) or not 0.0 <= tol < 1.0:
        raise InvalidConfig(
            f"{src}: [analysis] success_tolerance must be a number in [0, 1), got {tol!r}."
        )
    cand = ana.get("candidates", 4096)
    if not is_int(cand) or not 16 <= cand <= 1_000_000:
        raise InvalidConfig(
            f"{src}: [analysis] candidates must be an integer in 16..1000000, got {cand!r}."
        )
    ridge = ana.get("ridge_alpha", 0.05)
    if not is_finite(ridge) or ridge <= 0:
        raise InvalidConfig(f"{src}: [analysis] ridge_alpha must be a number > 0, got {ridge!r}.")
    return {
        "model": model,
        "success_tolerance": float(tol),
        "candidates": int(cand),
        "ridge_alpha": float(ridge),
        "weights": _check_weights(ana.get("weights", DEFAULT_WEIGHTS), src),
        **_check_ladder(ana, src, cli),
    }


def _check_confirm(d: Mapping, src: str) -> dict[str, Any]:
    conf = _table(d, "confirm", _CONFIRM_KEYS, src)
    off = conf.get("seed_offset", 1000)
    if not is_int(off) or off < 1:
        raise InvalidConfig(f"{src}: [confirm] seed_offset must be an integer > 0, got {off!r}.")
    return {"confirm_seed_offset": int(off)}


def config_from_dict(
    d: Mapping[str, Any],
    source: str = "<dict>",
    *,
    terrain: str | None = None,
    variant: str | None = None,
    response: str | None = None,
    levels: int | None = None,
    max_severity: float | None = None,
) -> DoeConfig:
    """Validate a DOE config (the TOML's content); ``terrain``, ``variant``, ``response``,
    ``levels`` and ``max_severity`` (the command's flags; None: not given) override it.

    Raises :class:`InvalidConfig` with one sentence naming ``source``, the key and the fix.
    """
    src = source
    kw = _check_top(d, src)  # checked in this order: the first error is the one reported
    kw["terrain"] = _check_terrain(d, src, terrain)
    kw.update(_check_walk(d, src, variant))
    kw.update(_check_gains(d, src))
    kw.update(_check_design(d, src))
    cli = {"response": response, "levels": levels, "max_severity": max_severity}
    kw.update(_check_analysis(d, src, cli))
    kw.update(_check_confirm(d, src))
    return DoeConfig(**kw, source=src)


# --------------------------------------------------------------------------- file


def default_config() -> Path:
    """The default DOE config: ``doe.toml`` of the shipped sweeps folder (the span of
    Table I)."""
    return paths.sweeps_dir() / "doe.toml"


def _resolve_config(ref: str | Path | None) -> Path:
    if ref is None:
        return default_config()
    s = str(ref)
    if isinstance(ref, Path) or _is_path(s):
        return Path(s)
    return paths.sweeps_dir() / f"{s}.toml"


def load_config(
    path: str | Path | None = None,
    *,
    terrain: str | None = None,
    variant: str | None = None,
    response: str | None = None,
    levels: int | None = None,
    max_severity: float | None = None,
) -> DoeConfig:
    """Read and validate a DOE config (a path, a name in ``sweeps/``, default ``doe``);
    the keywords override it as in :func:`config_from_dict`."""
    p = _resolve_config(path)
    if not p.is_file():
        raise InvalidConfig(f"DOE config {p} does not exist; give the path of a .toml file.")
    data = read_toml(p, "DOE config")
    data.setdefault("name", _NOT_NAME.sub("_", p.stem) or "doe")
    return config_from_dict(
        data,
        str(p),
        terrain=terrain,
        variant=variant,
        response=response,
        levels=levels,
        max_severity=max_severity,
    )
