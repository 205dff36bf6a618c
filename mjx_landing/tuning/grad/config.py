"""The settings of the gradient tuner: loss weights, `TuneConfig` and its checks.

`make_config` takes plain values (the command line's, `cli.tune` parses them) and
checks every one before anything imports JAX; its messages name the command-line flags.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

from mjx_landing.config import files, paths
from mjx_landing.config.gains import GainSet, gain_set_arg, read_gain_file
from mjx_landing.config.validate import is_finite, is_int, require
from mjx_landing.errors import InvalidConfig

METHODS = ("grad",)
SMOOTH_ESTIMATORS = ("zeroth", "first")
STYLES = ("FF", "HS")
BK_NAMES = ("b1", "b2", "b3", "k1", "k2", "k3")
M_NAMES = ("m1", "m2", "m3")
#: The gain-set names of the held-out comparison: the best iterate and the last one.
TUNED_NAME = "tuned"
FINAL_NAME = "final"

# kind of a terrain preset -> (its key of the first landing on terrain, that key's default)
_PRESET_DEFAULT_LANDING = {"tiles": ("first_footstep", 3), "obstacle": ("footstep", 5)}


@dataclass(frozen=True)
class LossWeights:
    """Weights and scales of the landing objective (see the package docstring)."""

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
    init_gains: GainSet = field(default_factory=lambda: GainSet.preset("proposed"))
    style: str = "HS"
    heel_angle_deg: float = 5.0
    steps: int = 10
    clip: float = 1.0
    max_log_ratio: float = math.log(10.0)
    holdout: int = 4
    holdout_seed: int = 1
    compare: str | None = None
    compare_gains: GainSet | None = None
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


def gain_lists(g: GainSet) -> dict[str, list[float]]:
    """A gain set as tune.json writes it: ``{"m": [3], "b": [3], "k": [3]}``."""
    return {n: list(getattr(g, n)) for n in "mbk"}


def config_json(cfg: TuneConfig) -> dict:
    """The config as tune.json's ``config`` entry (gain sets as `gain_lists`)."""
    d = asdict(cfg)
    d["landings"] = list(cfg.landings)
    d["init_gains"] = gain_lists(cfg.init_gains)
    d["compare_gains"] = None if cfg.compare_gains is None else gain_lists(cfg.compare_gains)
    return d


def preset_path(ref: str) -> Path:
    """The TOML file of a terrain preset name or path (`config.paths.preset_file`)."""
    return paths.preset_file(ref)


def default_landing(ref: str) -> int:
    """The preset's first landing on terrain, read from its TOML file (no JAX)."""
    p = preset_path(ref)
    if not p.is_file():
        known = ", ".join(sorted(x.stem for x in paths.terrains_dir().glob("*.toml"))) or "none"
        raise InvalidConfig(
            f"--terrain {ref!r} is neither a terrain preset (available: {known}) nor an "
            "existing .toml file."
        )
    data = files.read_toml(p, "terrain preset file")
    key, default = _PRESET_DEFAULT_LANDING.get(data.get("kind", "tiles"), (None, 3))
    v = data.get(key, default) if key else default
    return int(v) if is_int(v) else default


def _check_numbers(
    *, method, terrains, iterations, seed, lr, clip, max_log_ratio, window, style, heel_angle,
    steps,
) -> None:  # fmt: skip
    require(method in METHODS, f"unknown --method {method!r}: use {', '.join(METHODS)}.")
    require(
        is_int(terrains) and terrains >= 1,
        f"--terrains must be a positive integer, got {terrains}.",
    )
    require(
        is_int(iterations) and iterations >= 1,
        f"--iterations must be a positive integer, got {iterations}.",
    )
    require(is_int(seed) and seed >= 0, f"--seed must be an integer >= 0, got {seed}.")
    require(is_finite(lr) and lr > 0, f"--lr must be a positive number, got {lr}.")
    require(is_finite(clip) and clip > 0, f"--clip must be a positive number, got {clip}.")
    require(
        is_finite(max_log_ratio) and max_log_ratio > 0,
        f"--max-log-ratio must be a positive number, got {max_log_ratio}.",
    )
    require(
        is_finite(window) and 0.0 < window <= 1.0,
        f"--window must be within (0, 1] s, got {window}.",
    )
    require(style in STYLES, f"unknown --style {style!r}: use FF or HS.")
    require(
        is_finite(heel_angle) and 0.0 <= heel_angle <= 18.0,
        f"--heel-angle must be within 0..18 degrees, got {heel_angle}.",
    )
    require(is_int(steps) and steps >= 1, f"--steps must be a positive integer, got {steps}.")


def _holdout(terrains: int, seed: int, holdout, holdout_seed) -> tuple[int, int]:
    holdout = terrains if holdout is None else holdout
    require(is_int(holdout) and holdout >= 0, f"--holdout must be an integer >= 0, got {holdout}.")
    hseed = seed + 1 if holdout_seed is None else holdout_seed
    require(is_int(hseed) and hseed >= 0, f"--holdout-seed must be an integer >= 0, got {hseed}.")
    require(
        hseed != seed or holdout == 0,
        f"--holdout-seed must differ from --seed ({seed}) so the held-out terrains are new.",
    )
    return int(holdout), int(hseed)


def _check_smoothing(smooth, smooth_samples, estimator) -> None:
    require(is_finite(smooth) and smooth >= 0, f"--smooth must be a number >= 0, got {smooth}.")
    require(
        is_int(smooth_samples) and smooth_samples >= 1,
        f"--smooth-samples must be a positive integer, got {smooth_samples}.",
    )
    require(
        estimator in SMOOTH_ESTIMATORS,
        f"unknown --smooth-estimator {estimator!r}: use {', '.join(SMOOTH_ESTIMATORS)}.",
    )


def _landings(terrain: str, landings: Sequence[int] | None, steps: int) -> tuple[int, ...]:
    out = (default_landing(terrain),) if landings is None else landings
    out = tuple(int(x) for x in out)
    n_swings = steps + 1  # with the closing step
    bad = [x for x in out if not 1 <= x <= n_swings]
    require(
        not bad,
        f"--landings {bad[0] if bad else ''} is outside 1..{n_swings} "
        f"(the landings of a {steps}-step walk).",
    )
    require(len(set(out)) == len(out), "--landings lists a landing twice; list each once.")
    return out


def make_config(
    *,
    out: str,
    method: str = "grad",
    terrain: str = "exp2",
    terrains: int = 4,
    iterations: int = 20,
    seed: int = 0,
    lr: float = 0.05,
    landings: Sequence[int] | None = None,
    window: float = 0.3,
    tune_mass: bool = False,
    init: str = "proposed",
    style: str = "HS",
    heel_angle: float = 5.0,
    steps: int = 10,
    clip: float = 1.0,
    max_log_ratio: float = math.log(10.0),
    holdout: int | None = None,
    holdout_seed: int | None = None,
    compare: str | None = None,
    smooth: float = 0.0,
    smooth_samples: int = 2,
    smooth_estimator: str = "zeroth",
) -> TuneConfig:
    """Check every setting (no JAX import) and return the `TuneConfig`; raises
    InvalidConfig with one sentence naming the command-line flag.

    ``landings`` None: the preset's first landing on terrain. ``holdout`` None: as many
    as ``terrains``; ``holdout_seed`` None: ``seed + 1``. ``init``: a gain-set name or a
    gain .toml file; ``compare``: a gain .toml file or None.
    """
    _check_numbers(
        method=method, terrains=terrains, iterations=iterations, seed=seed, lr=lr, clip=clip,
        max_log_ratio=max_log_ratio, window=window, style=style, heel_angle=heel_angle,
        steps=steps,
    )  # fmt: skip
    holdout, hseed = _holdout(terrains, seed, holdout, holdout_seed)
    _check_smoothing(smooth, smooth_samples, smooth_estimator)
    landings = _landings(terrain, landings, steps)
    path = Path(out)
    require(
        not (path.exists() and not path.is_dir()), f"--out {path} exists and is not a directory."
    )
    init_gains = gain_set_arg(init, "--init")
    compare_gains = None if compare is None else read_gain_file(compare)
    require(
        compare is None or compare.endswith(".toml"),
        f"--compare must be a .toml gain file, got {compare!r}.",
    )
    return TuneConfig(
        out=str(path),
        method=method,
        terrain=terrain,
        terrains=int(terrains),
        iterations=int(iterations),
        seed=int(seed),
        lr=float(lr),
        landings=landings,
        window=float(window),
        tune_mass=bool(tune_mass),
        init=init,
        init_gains=init_gains,
        style=style,
        heel_angle_deg=float(heel_angle),
        steps=int(steps),
        clip=float(clip),
        max_log_ratio=float(max_log_ratio),
        holdout=holdout,
        holdout_seed=hseed,
        compare=compare,
        compare_gains=compare_gains,
        smooth=float(smooth),
        smooth_samples=int(smooth_samples),
        smooth_estimator=smooth_estimator,
    )


def line_scan_steps(steps: Sequence[float] | None) -> tuple[float, ...]:
    """The step lengths of ``--line-scan`` (None: none), each a positive number."""
    scan = tuple(steps or ())
    require(
        all(is_finite(x) and x > 0 for x in scan),
        f"--line-scan steps must be positive numbers, got {list(scan)}.",
    )
    return scan
