"""A Monte Carlo sweep's definition: the TOML sweep file, validated into a `SweepSpec`.

Nothing here imports JAX or MuJoCo; gain sets are `config.gains.GainSet` (numpy only).

Sweep file (TOML; every field is checked and unknown fields are rejected):

=================== ========================================================================
field               meaning
=================== ========================================================================
``name``            str: sweep label (default for a file: its stem)
``description``     str, optional: free text (not part of the fingerprint)
``seed``            int >= 0: master seed of the terrain draws
``terrains``        int > 0: terrain trials per experiment (N)
``steps``           int > 0: walking steps per rollout (default 10)
``chunk_size``      int > 0: rollouts per chunk (default 64)
``mix_experiments`` bool, optional (default false): let a chunk hold rows of consecutive
                    experiments, so that a large batch is filled across experiments (the
                    runner must be able to run their terrains in one program)
``experiments``     list of tables ``{name, terrain = preset name or .toml path,
                    overrides = {field = value, ...}}``; ``terrain`` defaults to ``name``
``variants``        subset of ``FF``, ``HS``, ``FF+HAC``, ``HS+HAC`` and the ablations of HAC
                    (`config.variants.ABLATION_VARIANTS`)
``gains``           gain set names (``small``, ``proposed``, ``large``) or inline tables
                    ``{name, m = [..], b = [..], k = [..]}``; +HAC variants only (default
                    ``["proposed"]``)
``heel_angles_deg`` heel-strike angles within 0..18 deg; HS variants only (default ``[5.0]``)
``swing_bandwidths`` factors b of the swing-foot task's gains of eq. (4) (K_p b^2, K_v b), each
                    a rollout of every variant (default ``[1.0]``), on top of the
                    controller's own ``swing_bandwidth``; one compiled program for all
``perturbations``  list of tables ``{name, field = value, ...}``, optional: each rollout
                    config runs under each perturbation of the physics or the robot
                    (`config.perturbations`); the nominal one is added first
``setup``           str, optional: a named setup (`campaign.setups`, ``sweeps/setups/``) whose
                    ``[controller]`` and ``[physics]`` values are the base of the tables below
``controller``      table of `wbc.WBCConfig` fields, optional (`campaign.settings`)
``physics``         table of MJX constraint-solver caps, optional (`campaign.settings`)
=================== ========================================================================

Rollouts per experiment and trial: FF 1, HS one per angle, FF+HAC one per gain set and
HS+HAC one per gain set and angle.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mjx_landing.campaign import settings, setups
from mjx_landing.config import paths
from mjx_landing.config.files import read_toml
from mjx_landing.config.gains import GAIN_SETS, GainSet
from mjx_landing.config.perturbations import Perturbation, parse_perturbations
from mjx_landing.config.validate import is_int, is_name, is_number
from mjx_landing.config.variants import MAX_HEEL_ANGLE_DEG, NO_GAINS, VARIANTS, parse_variant
from mjx_landing.control.config import MAX_SWING_BANDWIDTH  # plain Python, no JAX
from mjx_landing.errors import InvalidConfig

__all__ = [
    "ENGINE_VERSION",
    "Experiment",
    "SweepSpec",
    "field_origins",
    "load_sweep",
    "plan_values",
    "resolve_sweep_path",
    "terrain_path",
]

#: Version of the job order, the folder layout and the defaults of what a sweep leaves
#: unset (its [controller] and [physics] tables hold only what differs from them); part of
#: the fingerprint, so a folder of another version is never resumed. 2: the fast defaults
#: (QP 4 iterations with the split factorization, solver caps 4/4; 1 had 5 unsplit, 8/8).
#: 3: the QP's factorizations by the Pallas kernel on a GPU (WBCConfig.qp_factor "auto";
#: a CPU computes as in 2). 4: the job table's (and so the shards') gains are nine float
#: columns and it has no terrain-overrides column, so shards of 3 do not fit.
#: 5: the job table (and so the shards) has the column swing_bandwidth. 6: the results
#: have the per-landing impact metrics (`sim.rollout.LandingTracker`), and the old window
#: peak is named window_peak_force_n. 7: the controller computes HAC's parts one by one
#: (the ablation flags, the ground normal, the reference before HAC first), which changes
#: float32 rounding though not the equations: a walk of the same spec can differ from 6
#: in its last digits and, through them, in later ticks; and the results have the
#: first_tile_* impact columns.
ENGINE_VERSION = 7

_FIELDS = (
    "name",
    "description",
    "seed",
    "terrains",
    "steps",
    "chunk_size",
    "mix_experiments",
    "experiments",
    "variants",
    "gains",
    "heel_angles_deg",
    "swing_bandwidths",
    "perturbations",
    "setup",
    "controller",
    "physics",
)
_REQUIRED = ("name", "seed", "terrains", "experiments", "variants")
_EXPERIMENT_FIELDS = ("name", "terrain", "overrides")


@dataclass(frozen=True)
class Experiment:
    """One experiment: a label, a terrain preset (name or path) and field overrides."""

    name: str
    terrain: str
    overrides: tuple[tuple[str, Any], ...] = ()
    """Sorted ``(field, value)`` pairs (lists stored as tuples); see :attr:`overrides_dict`."""

    @property
    def overrides_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in self.overrides}

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "terrain": self.terrain, "overrides": self.overrides_dict}


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep definition; build it with :func:`load_sweep` or :meth:`from_dict`."""

    name: str
    seed: int
    terrains: int
    experiments: tuple[Experiment, ...]
    variants: tuple[str, ...]
    gains: tuple[GainSet, ...]
    heel_angles_deg: tuple[float, ...] = (5.0,)
    swing_bandwidths: tuple[float, ...] = (1.0,)
    """Per-rollout factors of the swing-foot task's gains (`controller.VariantParams`)."""
    perturbations: tuple[Perturbation, ...] = ()
    """Perturbations of the physics or robot (`config.perturbations`), nominal first;
    empty: none (the jobs then have no perturbation columns)."""
    steps: int = 10
    chunk_size: int = 64
    description: str = ""
    source: str = field(default="<dict>", compare=False)
    mix_experiments: bool = False
    setup: str = "default"
    """The named setup under the controller and physics tables (`campaign.setups`)."""
    controller: tuple[tuple[str, Any], ...] = ()
    """`wbc.WBCConfig` fields that differ from its defaults, as sorted (name, value)
    pairs (the TOML table ``[controller]``), e.g. the QP's iteration count."""
    physics: tuple[tuple[str, Any], ...] = ()
    """MJX constraint-solver caps (`PHYSICS_FIELDS` of `model.HumanoidParams`) that differ
    from the model's defaults, as sorted (name, value) pairs (the TOML table
    ``[physics]``)."""

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "<cli>") -> SweepSpec:
        """Validate a sweep definition (the TOML fields); errors name ``source`` and field."""
        return _parse(d, source)

    def to_dict(self) -> dict[str, Any]:
        """Canonical plain-data form; ``SweepSpec.from_dict(spec.to_dict())`` round-trips."""
        d: dict[str, Any] = {"name": self.name}
        if self.description:
            d["description"] = self.description
        d.update(
            seed=self.seed,
            terrains=self.terrains,
            steps=self.steps,
            chunk_size=self.chunk_size,
            experiments=[e.to_dict() for e in self.experiments],
            variants=list(self.variants),
            gains=[g.to_spec() for g in self.gains],
            heel_angles_deg=list(self.heel_angles_deg),
        )
        if self.swing_bandwidths != (1.0,):  # absent at the default, likewise
            d["swing_bandwidths"] = list(self.swing_bandwidths)
        if self.perturbations:
            d["perturbations"] = [p.to_spec() for p in self.perturbations]
        if self.mix_experiments:  # absent when false, as in sweeps written before it
            d["mix_experiments"] = True
        if self.setup != "default":
            d["setup"] = self.setup
        if self.controller:  # absent when empty: older sweeps keep their fingerprint
            d["controller"] = dict(self.controller)
        if self.physics:  # absent when empty, likewise
            d["physics"] = dict(self.physics)
        return d

    def wbc_config(self):
        """The whole-body controller's configuration: `wbc.WBCConfig` with `controller`."""
        from mjx_landing.control import wbc

        return wbc.WBCConfig(**dict(self.controller))

    def physics_params(self):
        """The robot model's parameters with `physics`: `model.HumanoidParams`."""
        return settings.physics_params(dict(self.physics))

    @property
    def inputs(self) -> dict[str, str]:
        """A content hash of every file the run reads besides the sweep definition: its
        terrain presets (``{"terrain exp2": "3f1c..."}``); a preset edited after a folder
        was started changes the fingerprint, so the folder is not resumed with it."""
        out = {}
        for e in self.experiments:
            p = terrain_path(e.terrain)
            try:
                out[f"terrain {e.terrain}"] = hashlib.sha256(p.read_bytes()).hexdigest()[:16]
            except OSError:
                out[f"terrain {e.terrain}"] = "missing"
        return out

    @property
    def fingerprint(self) -> str:
        """Hash of what determines the results: the spec less description and the chunk
        layout (chunk size, mix_experiments), which a resumed sweep takes from its folder,
        the content of the files it reads (`inputs`) and the engine version."""
        d = self.to_dict()
        d.pop("description", None)
        d.pop("chunk_size", None)
        d.pop("mix_experiments", None)
        d["inputs"] = self.inputs
        d["engine_version"] = ENGINE_VERSION
        canon = json.dumps(d, sort_keys=True, separators=(",", ":"), allow_nan=False)
        return hashlib.sha256(canon.encode("utf-8")).hexdigest()[:16]

    def configs(self) -> list[dict[str, Any]]:
        """The rollouts of one trial: variant, style, hac, gains (GainSet or None), angle,
        swing-foot bandwidth factor, perturbation (`Perturbation`, or None without any)."""
        out = []
        for name in self.variants:
            v = parse_variant(name)
            angles = self.heel_angles_deg if v.style == "HS" else (0.0,)
            for g in self.gains if v.hac else (None,):
                for a in angles:
                    for b in self.swing_bandwidths:
                        for p in self.perturbations or (None,):
                            out.append(
                                {"variant": name, "style": v.style, "hac": v.hac, "gains": g,
                                 "heel_angle_deg": a, "swing_bandwidth": b, "perturbation": p}
                            )  # fmt: skip
        return out

    @property
    def n_rollouts(self) -> int:
        return len(self.experiments) * self.terrains * len(self.configs())


def resolve_sweep_path(name_or_path: str | Path) -> Path:
    """A bare name (``"table2"``) means ``sweeps/NAME.toml``; anything else is a path."""
    return paths.sweep_file(name_or_path)


def load_sweep(path: str | Path, overrides: Mapping[str, Any] | None = None) -> SweepSpec:
    """Read and validate a sweep TOML file (a path, or a name in ``sweeps/``).

    ``overrides``: top-level fields replacing the file's (e.g. from command-line flags);
    a ``controller`` or ``physics`` override is merged into the file's table. Raises
    :class:`InvalidConfig` naming the file and the field to fix.
    """
    p = resolve_sweep_path(path)
    if not p.is_file():
        folder = paths.sweeps_dir()
        known = ", ".join(sorted(x.stem for x in folder.glob("*.toml"))) or "none"
        raise InvalidConfig(
            f"Sweep file {p} does not exist; give the path of a .toml file or a name in "
            f"{folder} (available: {known})."
        )
    data = read_toml(p, "Sweep file")
    data.setdefault("name", p.stem)
    source = str(p)
    if overrides:
        overrides = dict(overrides)
        for key in ("controller", "physics"):
            own = data.get(key, {})
            if key in overrides and isinstance(own, Mapping):
                overrides[key] = {**own, **overrides[key]}
        data.update(overrides)
        source = f"{p} (with overrides of {', '.join(sorted(overrides))})"
    return _parse(data, source)


#: What a plan line shows (`plan_values`, `field_origins`), in order.
PLAN_FIELDS = (
    "seed", "terrains", "steps", "experiments", "variants", "gains", "heel_angles_deg",
    "swing_bandwidths", "chunk_size", "setup", "controller", "physics",
)  # fmt: skip


def plan_values(s: SweepSpec) -> dict[str, str]:
    """Each of `PLAN_FIELDS` of a spec as a short text."""
    pairs = lambda t: ", ".join(f"{k}={v}" for k, v in t) or "defaults"  # noqa: E731
    return {
        "seed": str(s.seed),
        "terrains": str(s.terrains),
        "steps": str(s.steps),
        "experiments": ", ".join(f"{e.name}={e.terrain}" for e in s.experiments),
        "variants": ", ".join(s.variants),
        "gains": ", ".join(g.name for g in s.gains),
        "heel_angles_deg": ", ".join(f"{a:g}" for a in s.heel_angles_deg),
        "swing_bandwidths": ", ".join(f"{b:g}" for b in s.swing_bandwidths),
        "chunk_size": str(s.chunk_size),
        "setup": s.setup,
        "controller": pairs(s.controller),
        "physics": pairs(s.physics),
    }


def field_origins(path: str | Path, flags: Mapping[str, str]) -> dict[str, str]:
    """Where each of `PLAN_FIELDS` comes from: the option in ``flags`` that set it, else
    the sweep file when the file has it, else "default"."""
    p = resolve_sweep_path(path)
    try:
        raw = read_toml(p, "Sweep file")
    except InvalidConfig:
        raw = {}
    return {f: flags.get(f) or (str(p) if f in raw else "default") for f in PLAN_FIELDS}


# --------------------------------------------------------------------------- validation


def _fail(source: str, msg: str) -> InvalidConfig:
    return InvalidConfig(f"{source}: {msg}")


#: Upper bounds of a sweep's counts: far above any run that fits a machine, low enough
#: that a typo (10**9 terrains, 10**6 steps) is one sentence, not a MemoryError later.
MAX_SEED = 2**32 - 1
MAX_TERRAINS = 10_000_000
MAX_STEPS = 200
MAX_CHUNK = 1_048_576
MAX_ROLLOUTS = 50_000_000


def _int_field(
    d: Mapping, key: str, src: str, default: int | None, lo: int, what: str, hi: int
) -> int:
    v = d.get(key, default)
    if not is_int(v) or not lo <= v <= hi:
        raise _fail(src, f"field '{key}' must be an integer within {lo}..{hi} ({what}), got {v!r}.")
    return int(v)


def _list_field(d: Mapping, key: str, src: str, default: list | None, hint: str) -> list:
    v = d.get(key, default)
    if not isinstance(v, list | tuple):
        raise _fail(src, f"field '{key}' must be a list ({hint}), got {v!r}.")
    if not v:
        raise _fail(src, f"field '{key}' is an empty list; give at least one entry ({hint}).")
    return list(v)


def terrain_path(ref: str) -> Path:
    """The file of a terrain preset reference (`config.paths.preset_file`)."""
    return paths.preset_file(ref)


def _terrain_ok(ref: str) -> bool:
    return terrain_path(ref).is_file()


def _override_value(v: Any) -> Any:
    """A TOML scalar or a list of scalars, lists stored as tuples; None if not allowed."""
    if isinstance(v, bool | str) or is_int(v):
        return v
    if is_number(v):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, list | tuple):
        items = [_override_value(x) for x in v]
        if any(x is None or isinstance(x, tuple) for x in items):
            return None
        return tuple(items)
    return None


def _parse_overrides(ov: Any, src: str, where: str) -> tuple[tuple[str, Any], ...]:
    if not isinstance(ov, Mapping):
        raise _fail(src, f"field '{where}.overrides' must be a table of preset fields, got {ov!r}.")
    pairs = []
    for k in sorted(ov):
        val = _override_value(ov[k])
        if val is None:
            raise _fail(
                src,
                f"field '{where}.overrides.{k}' must be a finite number, string, boolean "
                f"or a flat list of them, got {ov[k]!r}.",
            )
        pairs.append((str(k), val))
    return tuple(pairs)


def _parse_experiments(raw: list, src: str) -> tuple[Experiment, ...]:
    out: list[Experiment] = []
    for i, e in enumerate(raw):
        where = f"experiments[{i}]"
        kind = "{name = ..., terrain = ..., overrides = {...}}"
        settings.check_table(e, src, where, kind, _EXPERIMENT_FIELDS)
        name = e.get("name")
        if not is_name(name):
            raise _fail(
                src,
                f"field '{where}.name' must be a non-empty label of letters, digits and "
                f"_ . + - (it labels the results), got {name!r}.",
            )
        if any(x.name == name for x in out):
            raise _fail(src, f"field '{where}.name' repeats experiment {name!r}; use unique names.")
        terrain = e.get("terrain", name)
        if not isinstance(terrain, str) or not terrain:
            raise _fail(
                src, f"field '{where}.terrain' must be a preset name or a path, got {terrain!r}."
            )
        if not _terrain_ok(terrain):
            folder = paths.terrains_dir()
            known = ", ".join(sorted(p.stem for p in folder.glob("*.toml"))) or "none"
            raise _fail(
                src,
                f"field '{where}.terrain' = {terrain!r} is neither a terrain preset in "
                f"{folder} (available: {known}) nor an existing .toml file; fix the "
                "name or path.",
            )
        overrides = _parse_overrides(e.get("overrides", {}), src, where)
        out.append(Experiment(name=name, terrain=terrain, overrides=overrides))
    return tuple(out)


def _parse_gains(raw: list, src: str) -> tuple[GainSet, ...]:
    """Each entry a preset name or an inline table, into a `GainSet` (which checks the
    values); the sweep's own rules: unique names, inline names not a preset's."""
    out: list[GainSet] = []
    presets = ", ".join(GAIN_SETS)
    for i, g in enumerate(raw):
        where = f"gains[{i}]"
        if isinstance(g, str):
            if g not in GAIN_SETS:
                raise _fail(
                    src,
                    f"field '{where}' names unknown gain set {g!r}; use one of {presets} or "
                    "an inline table {name = ..., m = [...], b = [...], k = [...]}.",
                )
            gs = GainSet.preset(g)
        elif isinstance(g, Mapping):
            name = g.get("name")
            if not is_name(name):
                raise _fail(
                    src,
                    f"field '{where}.name' must be a label of letters, digits and _ . + - "
                    f"(the gain set's name in the results), got {name!r}.",
                )
            if name in GAIN_SETS or name == NO_GAINS:
                raise _fail(
                    src,
                    f"field '{where}.name' = {name!r} is reserved (a preset gain set or "
                    "'none'); give the inline set another name.",
                )
            try:
                gs = GainSet.from_mapping({k: v for k, v in g.items() if k != "name"}, name)
            except InvalidConfig as e:
                raise _fail(src, f"field '{where}' ({name!r}): {e}") from None
        else:
            raise _fail(
                src,
                f"field '{where}' must be a gain set name ({presets}) or an inline table, "
                f"got {g!r}.",
            )
        if any(x.name == gs.name for x in out):
            raise _fail(src, f"field '{where}' repeats gain set {gs.name!r}; list each once.")
        out.append(gs)
    return tuple(out)


def _parse_variants(raw: list, src: str) -> tuple[str, ...]:
    for v in raw:
        if v not in VARIANTS:
            raise _fail(
                src, f"field 'variants' has unknown variant {v!r}; use {', '.join(VARIANTS)}."
            )
    if len(set(raw)) != len(raw):
        raise _fail(src, "field 'variants' lists a variant twice; list each once.")
    return tuple(v for v in VARIANTS if v in raw)


def _parse_angles(raw: list, src: str) -> tuple[float, ...]:
    for a in raw:
        if not is_number(a) or not math.isfinite(a):
            raise _fail(src, f"field 'heel_angles_deg' must hold numbers (deg), got {a!r}.")
        if not 0.0 <= a <= MAX_HEEL_ANGLE_DEG:
            raise _fail(
                src,
                f"field 'heel_angles_deg' value {a!r} is outside 0..{MAX_HEEL_ANGLE_DEG:g} deg "
                "(the range of the paper's impact analysis); use angles within it.",
            )
    angles = tuple(float(a) for a in raw)
    if len(set(angles)) != len(angles):
        raise _fail(src, "field 'heel_angles_deg' lists an angle twice; list each once.")
    return angles


def _parse_bandwidths(raw: list, src: str) -> tuple[float, ...]:
    for b in raw:
        if not is_number(b) or not 0.0 < b <= MAX_SWING_BANDWIDTH:
            raise _fail(
                src,
                f"field 'swing_bandwidths' must hold factors within (0, "
                f"{MAX_SWING_BANDWIDTH:g}], got {b!r}.",
            )
    out = tuple(float(b) for b in raw)
    if len(set(out)) != len(out):
        raise _fail(src, "field 'swing_bandwidths' lists a factor twice; list each once.")
    return out


def _parse(d: Mapping[str, Any], src: str) -> SweepSpec:
    if not isinstance(d, Mapping):
        raise InvalidConfig(f"{src}: a sweep definition must be a table of fields, got {d!r}.")
    unknown = sorted(set(d) - set(_FIELDS))
    if unknown:
        raise _fail(
            src,
            f"unknown field(s) {', '.join(repr(k) for k in unknown)}; allowed fields are "
            f"{', '.join(_FIELDS)}.",
        )
    missing = [k for k in _REQUIRED if k not in d]
    if missing:
        raise _fail(
            src,
            f"required field(s) {', '.join(repr(k) for k in missing)} missing; add them "
            f"(required: {', '.join(_REQUIRED)}).",
        )
    name = d["name"]
    if not is_name(name):
        raise _fail(
            src, f"field 'name' must be a label of letters, digits and _ . + -, got {name!r}."
        )
    description = d.get("description", "")
    if not isinstance(description, str):
        raise _fail(src, f"field 'description' must be a string, got {description!r}.")
    seed = _int_field(d, "seed", src, None, 0, "master seed of the terrain draws", MAX_SEED)
    n = _int_field(d, "terrains", src, None, 1, "terrain trials per experiment", MAX_TERRAINS)
    steps = _int_field(d, "steps", src, 10, 1, "walking steps per rollout", MAX_STEPS)
    chunk = _int_field(d, "chunk_size", src, 64, 1, "rollouts per chunk", MAX_CHUNK)
    mix = d.get("mix_experiments", False)
    if not isinstance(mix, bool):
        raise _fail(src, f"field 'mix_experiments' must be true or false, got {mix!r}.")

    experiments = _parse_experiments(
        _list_field(d, "experiments", src, None, "tables {name, terrain, overrides}"), src
    )
    variants = _parse_variants(
        _list_field(d, "variants", src, None, "of " + ", ".join(VARIANTS)), src
    )
    gains = _parse_gains(
        _list_field(d, "gains", src, ["proposed"], "gain set names or inline tables"), src
    )
    angles = _parse_angles(
        _list_field(d, "heel_angles_deg", src, [5.0], "heel-strike angles in deg"), src
    )
    bandwidths = _parse_bandwidths(
        _list_field(d, "swing_bandwidths", src, [1.0], "swing-foot bandwidth factors"), src
    )
    perts = ()
    if "perturbations" in d:
        perts = parse_perturbations(d["perturbations"], src)
    setup_ref = d.get("setup", setups.DEFAULT_SETUP)
    if not isinstance(setup_ref, str):
        raise _fail(src, f"field 'setup' must be a setup name or path, got {setup_ref!r}.")
    d = setups.load_setup(setup_ref).under(d)
    controller = settings.parse_controller(d.get("controller", {}), src)
    physics = settings.parse_physics(d.get("physics", {}), src)
    return SweepSpec(
        name=name,
        seed=seed,
        terrains=n,
        experiments=experiments,
        variants=variants,
        gains=gains,
        heel_angles_deg=angles,
        swing_bandwidths=bandwidths,
        perturbations=perts,
        steps=steps,
        chunk_size=chunk,
        description=description,
        source=src,
        mix_experiments=mix,
        setup=setup_ref,
        controller=controller,
        physics=physics,
    )
