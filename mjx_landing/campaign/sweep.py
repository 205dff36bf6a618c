"""Monte Carlo sweeps: a TOML sweep definition, its rollout jobs, a resumable chunked run.

The engine never simulates: :func:`run_sweep` calls an injected ``run_chunk(jobs) ->
results`` for each chunk of rollout jobs (the MJX simulator in the CLI, a fake in the
tests). This module imports neither JAX nor MuJoCo at module level; only validating
inline HAC gains uses :mod:`mjx_landing.config.gains` (numpy only).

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
``variants``        subset of ``FF``, ``HS``, ``FF+HAC``, ``HS+HAC``
``gains``           gain set names (``small``, ``proposed``, ``large``) or inline tables
                    ``{name, m = [..], b = [..], k = [..]}``; +HAC variants only (default
                    ``["proposed"]``)
``heel_angles_deg`` heel-strike angles within 0..18 deg; HS variants only (default ``[5.0]``)
=================== ========================================================================

Rollouts per experiment and trial: FF 1, HS one per angle, FF+HAC one per gain set and
HS+HAC one per gain set and angle.

Job order (:func:`expand`): experiments in file order; within an experiment, trials in
blocks of ``B = max(1, chunk_size // K)`` trials (K: rollouts per trial); within a block,
variants in Table II order (FF, HS, FF+HAC, HS+HAC), then gain set (file order), heel
angle (file order) and trial. Each experiment's rows are cut into chunks of
``chunk_size`` consecutive rows (the last chunk of an experiment may be smaller), so a
chunk never mixes experiments (one terrain preset per chunk) and mostly holds every
variant of the same few trials: an interrupted sweep leaves paired results. With
``mix_experiments`` the cut runs over all rows at once: only the sweep's last chunk may be
smaller, and a chunk may span the end of one experiment and the start of the next.

Output folder of :func:`run_sweep`:

- ``sweep.json``: ``{"format", "engine_version", "fingerprint", "name", "chunk_size",
  "n_rollouts", "n_chunks", "created_utc", "source", "spec"}``; the fingerprint is a hash
  of the canonical spec JSON (without ``description``, ``chunk_size`` and
  ``mix_experiments``) and the engine version. A folder holding another fingerprint is
  refused; the same one resumes (with the chunk size and ``mix_experiments`` stored here,
  as the job order depends on them, unless no shard is saved yet: then this run's).
- ``shards/chunk_{i:05d}.parquet``: the job columns plus the metrics of chunk ``i``,
  sorted by job, written atomically; its schema metadata ``mjx_landing.shard`` records
  the fingerprint, chunk index, row count and the seconds ``run_chunk`` took.
- ``results.parquet``: every shard, sorted by job (results-table contract of
  :mod:`mjx_landing.analysis.stats` plus the job columns).
- ``run.json``: the caller's ``meta`` merged with what the engine knows (rollouts,
  chunks, resumed and computed chunks, elapsed and compute seconds, environment).

Several workers (processes, hosts) can share one output folder: worker ``p`` of ``n``
(``run_sweep(..., process_id=p, num_processes=n)`` or :func:`run_chunks`) runs only the
chunks ``i % n == p``, and the results are finalized once every chunk has a shard
(:func:`missing_chunks`); `mjx_landing.campaign.workers.run_sweep_worker` coordinates the
workers through ``jax.distributed``. Shards written by a worker also record its
``process_id``; temporary files carry host and pid, so workers never clash.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import numbers
import os
import platform
import re
import shlex
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from mjx_landing.campaign import settings
from mjx_landing.config import paths
from mjx_landing.config.files import read_toml
from mjx_landing.errors import InvalidConfig, MjxLandingError, is_out_of_memory

__all__ = [
    "ENGINE_VERSION",
    "JOB_COLUMNS",
    "PACKAGE_ROOT",
    "SWEEPS_DIR",
    "TERRAINS_DIR",
    "VARIANTS",
    "ChunkResultError",
    "Experiment",
    "GainSet",
    "SweepSpec",
    "chunk_bounds",
    "environment_meta",
    "expand",
    "finalize",
    "git_commit",
    "load_sweep",
    "missing_chunks",
    "prepare_sweep",
    "resolve_sweep_path",
    "run_chunks",
    "run_sweep",
    "worker_chunks",
]

#: Version of the job order, the folder layout and the defaults of what a sweep leaves
#: unset (its [controller] and [physics] tables hold only what differs from them); part of
#: the fingerprint, so a folder of another version is never resumed. 2: the fast defaults
#: (QP 4 iterations with the split factorization, solver caps 4/4; 1 had 5 unsplit, 8/8).
#: 3: the QP's factorizations by the Pallas kernel on a GPU (WBCConfig.qp_factor "auto";
#: a CPU computes as in 2).
ENGINE_VERSION = 3
#: Repository root (holds ``terrains/`` and ``sweeps/``).
#: Repository root (for the git commit of a source checkout).
PACKAGE_ROOT = Path(__file__).resolve().parents[2]
TERRAINS_DIR = paths.terrains_dir()
SWEEPS_DIR = paths.sweeps_dir()
#: Controller variants in the order of Table II.
VARIANTS: tuple[str, ...] = ("FF", "HS", "FF+HAC", "HS+HAC")
NO_GAINS = "none"
MAX_HEEL_ANGLE_DEG = 18.0

#: Columns of the jobs table of :func:`expand`, in order.
JOB_COLUMNS: tuple[str, ...] = (
    "job",
    "chunk",
    "experiment",
    "terrain",
    "overrides",
    "variant",
    "style",
    "hac",
    "gains",
    "gains_m",
    "gains_b",
    "gains_k",
    "heel_angle_deg",
    "trial",
    "seed",
    "steps",
    "terrain_id",
)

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
    "controller",
    "physics",
)
_REQUIRED = ("name", "seed", "terrains", "experiments", "variants")
_EXPERIMENT_FIELDS = ("name", "terrain", "overrides")
_NAME_RE = re.compile(r"^[A-Za-z0-9_.+-]+$")
_SHARD_KEY = b"mjx_landing.shard"
_FORMAT = "mjx-landing-sweep"


class ChunkResultError(MjxLandingError, RuntimeError):
    """``run_chunk`` returned a table that does not match its jobs or the contract."""


# --------------------------------------------------------------------------- the spec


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

    @property
    def overrides_json(self) -> str:
        return json.dumps(self.overrides_dict, sort_keys=True, separators=(",", ":"))

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "terrain": self.terrain, "overrides": self.overrides_dict}


@dataclass(frozen=True)
class GainSet:
    """HAC gains (z, roll, pitch diagonals of M_d, B_d, K_d), named or inline."""

    name: str
    m: tuple[float, float, float]
    b: tuple[float, float, float]
    k: tuple[float, float, float]
    inline: bool = False

    def to_spec(self) -> str | dict[str, Any]:
        if not self.inline:
            return self.name
        return {"name": self.name, "m": list(self.m), "b": list(self.b), "k": list(self.k)}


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
    steps: int = 10
    chunk_size: int = 64
    description: str = ""
    source: str = field(default="<dict>", compare=False)
    mix_experiments: bool = False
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
        if self.mix_experiments:  # absent when false, as in sweeps written before it
            d["mix_experiments"] = True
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
    def fingerprint(self) -> str:
        """Hash of what determines the results: the spec less description and the chunk
        layout (chunk size, mix_experiments), which a resumed sweep takes from its folder."""
        d = self.to_dict()
        d.pop("description", None)
        d.pop("chunk_size", None)
        d.pop("mix_experiments", None)
        d["engine_version"] = ENGINE_VERSION
        canon = json.dumps(d, sort_keys=True, separators=(",", ":"), allow_nan=False)
        return hashlib.sha256(canon.encode("utf-8")).hexdigest()[:16]

    def configs(self) -> list[dict[str, Any]]:
        """The rollouts of one trial: variant, style, hac, gains (GainSet or None), angle."""
        out = []
        for v in self.variants:
            style = "HS" if v.startswith("HS") else "FF"
            hac = v.endswith("+HAC")
            angles = self.heel_angles_deg if style == "HS" else (0.0,)
            for g in self.gains if hac else (None,):
                for a in angles:
                    out.append(
                        {"variant": v, "style": style, "hac": hac, "gains": g, "heel_angle_deg": a}
                    )
        return out

    @property
    def n_rollouts(self) -> int:
        return len(self.experiments) * self.terrains * len(self.configs())


def resolve_sweep_path(name_or_path: str | Path) -> Path:
    """A bare name (``"table2"``) means ``sweeps/NAME.toml``; anything else is a path."""
    s = str(name_or_path)
    if isinstance(name_or_path, Path) or s.endswith(".toml") or "/" in s or "\\" in s:
        return Path(s)
    return SWEEPS_DIR / f"{s}.toml"


def load_sweep(path: str | Path, overrides: Mapping[str, Any] | None = None) -> SweepSpec:
    """Read and validate a sweep TOML file (a path, or a name in ``sweeps/``).

    ``overrides``: top-level fields replacing the file's (e.g. from command-line flags).
    Raises :class:`InvalidConfig` naming the file and the field to fix.
    """
    p = resolve_sweep_path(path)
    if not p.is_file():
        known = ", ".join(sorted(x.stem for x in SWEEPS_DIR.glob("*.toml"))) or "none"
        raise InvalidConfig(
            f"Sweep file {p} does not exist; give the path of a .toml file or a name in "
            f"{SWEEPS_DIR} (available: {known})."
        )
    data = read_toml(p, "Sweep file")
    data.setdefault("name", p.stem)
    source = str(p)
    if overrides:
        data.update(overrides)
        source = f"{p} (with overrides of {', '.join(sorted(overrides))})"
    return _parse(data, source)


# --------------------------------------------------------------------------- validation


def _fail(source: str, msg: str) -> InvalidConfig:
    return InvalidConfig(f"{source}: {msg}")


def _is_int(v: Any) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _int_field(d: Mapping, key: str, src: str, default: int | None, lo: int, what: str) -> int:
    v = d.get(key, default)
    if not _is_int(v) or v < lo:
        bound = "> 0" if lo == 1 else f">= {lo}"
        raise _fail(src, f"field '{key}' must be an integer {bound} ({what}), got {v!r}.")
    return int(v)


def _list_field(d: Mapping, key: str, src: str, default: list | None, hint: str) -> list:
    v = d.get(key, default)
    if not isinstance(v, list | tuple):
        raise _fail(src, f"field '{key}' must be a list ({hint}), got {v!r}.")
    if not v:
        raise _fail(src, f"field '{key}' is an empty list; give at least one entry ({hint}).")
    return list(v)


def _terrain_ok(ref: str) -> bool:
    if ref.endswith(".toml") or "/" in ref or "\\" in ref:
        return Path(ref).is_file()
    return (TERRAINS_DIR / f"{ref}.toml").is_file()


def _override_value(v: Any) -> Any:
    """A TOML scalar or a list of scalars, lists stored as tuples; None if not allowed."""
    if isinstance(v, bool | str) or _is_int(v):
        return v
    if _is_number(v):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, list | tuple):
        items = [_override_value(x) for x in v]
        if any(x is None or isinstance(x, tuple) for x in items):
            return None
        return tuple(items)
    return None


def _parse_experiments(raw: list, src: str) -> tuple[Experiment, ...]:
    out: list[Experiment] = []
    for i, e in enumerate(raw):
        where = f"experiments[{i}]"
        kind = "{name = ..., terrain = ..., overrides = {...}}"
        settings.check_table(e, src, where, kind, _EXPERIMENT_FIELDS)
        name = e.get("name")
        if not isinstance(name, str) or not _NAME_RE.match(name):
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
            known = ", ".join(sorted(p.stem for p in TERRAINS_DIR.glob("*.toml"))) or "none"
            raise _fail(
                src,
                f"field '{where}.terrain' = {terrain!r} is neither a terrain preset in "
                f"{TERRAINS_DIR} (available: {known}) nor an existing .toml file; fix the "
                "name or path.",
            )
        ov = e.get("overrides", {})
        if not isinstance(ov, Mapping):
            raise _fail(
                src, f"field '{where}.overrides' must be a table of preset fields, got {ov!r}."
            )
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
        out.append(Experiment(name=name, terrain=terrain, overrides=tuple(pairs)))
    return tuple(out)


def _parse_gains(raw: list, src: str) -> tuple[GainSet, ...]:
    from mjx_landing.config import gains as hac  # JAX-free

    out: list[GainSet] = []
    presets = ", ".join(hac.GAIN_SETS)
    for i, g in enumerate(raw):
        where = f"gains[{i}]"
        if isinstance(g, str):
            if g not in hac.GAIN_SETS:
                raise _fail(
                    src,
                    f"field '{where}' names unknown gain set {g!r}; use one of {presets} or "
                    "an inline table {name = ..., m = [...], b = [...], k = [...]}.",
                )
            vals = hac.make_gains(g)
            name, inline = g, False
        elif isinstance(g, Mapping):
            name = g.get("name")
            if not isinstance(name, str) or not _NAME_RE.match(name):
                raise _fail(
                    src,
                    f"field '{where}.name' must be a label of letters, digits and _ . + - "
                    f"(the gain set's name in the results), got {name!r}.",
                )
            if name in hac.GAIN_SETS or name == NO_GAINS:
                raise _fail(
                    src,
                    f"field '{where}.name' = {name!r} is reserved (a preset gain set or "
                    "'none'); give the inline set another name.",
                )
            try:
                vals = hac.make_gains({k: v for k, v in g.items() if k != "name"})
            except InvalidConfig as e:
                raise _fail(src, f"field '{where}' ({name!r}): {e}") from None
            inline = True
        else:
            raise _fail(
                src,
                f"field '{where}' must be a gain set name ({presets}) or an inline table, "
                f"got {g!r}.",
            )
        if any(x.name == name for x in out):
            raise _fail(src, f"field '{where}' repeats gain set {name!r}; list each once.")
        m, b, k = (tuple(float(x) for x in np.asarray(a, np.float64)) for a in vals)
        out.append(GainSet(name=name, m=m, b=b, k=k, inline=inline))
    return tuple(out)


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
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise _fail(
            src, f"field 'name' must be a label of letters, digits and _ . + -, got {name!r}."
        )
    description = d.get("description", "")
    if not isinstance(description, str):
        raise _fail(src, f"field 'description' must be a string, got {description!r}.")
    seed = _int_field(d, "seed", src, None, 0, "master seed of the terrain draws")
    n = _int_field(d, "terrains", src, None, 1, "terrain trials per experiment")
    steps = _int_field(d, "steps", src, 10, 1, "walking steps per rollout")
    chunk = _int_field(d, "chunk_size", src, 64, 1, "rollouts per chunk")
    mix = d.get("mix_experiments", False)
    if not isinstance(mix, bool):
        raise _fail(src, f"field 'mix_experiments' must be true or false, got {mix!r}.")

    experiments = _parse_experiments(
        _list_field(d, "experiments", src, None, "tables {name, terrain, overrides}"), src
    )
    variants = _list_field(d, "variants", src, None, "of " + ", ".join(VARIANTS))
    for v in variants:
        if v not in VARIANTS:
            raise _fail(
                src, f"field 'variants' has unknown variant {v!r}; use {', '.join(VARIANTS)}."
            )
    if len(set(variants)) != len(variants):
        raise _fail(src, "field 'variants' lists a variant twice; list each once.")
    variants_t = tuple(v for v in VARIANTS if v in variants)

    gains = _parse_gains(
        _list_field(d, "gains", src, ["proposed"], "gain set names or inline tables"), src
    )
    angles = _list_field(d, "heel_angles_deg", src, [5.0], "heel-strike angles in deg")
    for a in angles:
        if not _is_number(a) or not math.isfinite(a):
            raise _fail(src, f"field 'heel_angles_deg' must hold numbers (deg), got {a!r}.")
        if not 0.0 <= a <= MAX_HEEL_ANGLE_DEG:
            raise _fail(
                src,
                f"field 'heel_angles_deg' value {a!r} is outside 0..{MAX_HEEL_ANGLE_DEG:g} deg "
                "(the range of the paper's impact analysis); use angles within it.",
            )
    angles_t = tuple(float(a) for a in angles)
    if len(set(angles_t)) != len(angles_t):
        raise _fail(src, "field 'heel_angles_deg' lists an angle twice; list each once.")
    controller = settings.parse_controller(d.get("controller", {}), src)
    physics = settings.parse_physics(d.get("physics", {}), src)
    return SweepSpec(
        name=name,
        seed=seed,
        terrains=n,
        experiments=experiments,
        variants=variants_t,
        gains=gains,
        heel_angles_deg=angles_t,
        steps=steps,
        chunk_size=chunk,
        description=description,
        source=src,
        mix_experiments=mix,
        controller=controller,
        physics=physics,
    )


# --------------------------------------------------------------------------- jobs


def _check_chunk_size(chunk_size: Any) -> int:
    if not _is_int(chunk_size) or chunk_size < 1:
        raise InvalidConfig(f"chunk size must be an integer > 0, got {chunk_size!r}.")
    return int(chunk_size)


def expand(spec: SweepSpec, chunk_size: int | None = None) -> pd.DataFrame:
    """One row per rollout (columns :data:`JOB_COLUMNS`), in the documented job order.

    ``chunk_size`` (default ``spec.chunk_size``) sets the trial block size and the
    ``chunk`` column. ``gains_m``/``gains_b``/``gains_k`` are JSON lists for +HAC rows
    and NaN otherwise; ``overrides`` is a JSON object; ``terrain_id`` is
    ``"{seed}:{experiment}:{trial}"``, shared by every variant of a trial.
    """
    c = _check_chunk_size(spec.chunk_size if chunk_size is None else chunk_size)
    configs = spec.configs()
    block = max(1, c // len(configs))
    cols: dict[str, list] = {k: [] for k in JOB_COLUMNS if k != "job"}
    chunk0 = 0
    for exp in spec.experiments:
        ov = exp.overrides_json
        n_rows = 0
        for b0 in range(0, spec.terrains, block):
            trials = range(b0, min(spec.terrains, b0 + block))
            for cfg in configs:
                g: GainSet | None = cfg["gains"]
                gm, gb, gk = (
                    (json.dumps(list(g.m)), json.dumps(list(g.b)), json.dumps(list(g.k)))
                    if g is not None
                    else (math.nan, math.nan, math.nan)
                )
                for t in trials:
                    if spec.mix_experiments:  # one cut over every experiment's rows
                        cols["chunk"].append(len(cols["chunk"]) // c)
                    else:
                        cols["chunk"].append(chunk0 + n_rows // c)
                    cols["experiment"].append(exp.name)
                    cols["terrain"].append(exp.terrain)
                    cols["overrides"].append(ov)
                    cols["variant"].append(cfg["variant"])
                    cols["style"].append(cfg["style"])
                    cols["hac"].append(cfg["hac"])
                    cols["gains"].append(g.name if g is not None else NO_GAINS)
                    cols["gains_m"].append(gm)
                    cols["gains_b"].append(gb)
                    cols["gains_k"].append(gk)
                    cols["heel_angle_deg"].append(cfg["heel_angle_deg"])
                    cols["trial"].append(t)
                    cols["seed"].append(spec.seed)
                    cols["steps"].append(spec.steps)
                    cols["terrain_id"].append(f"{spec.seed}:{exp.name}:{t}")
                    n_rows += 1
        chunk0 += -(-n_rows // c)
    n = len(cols["chunk"])
    df = pd.DataFrame({"job": np.arange(n, dtype=np.int64), **cols})
    for k in ("chunk", "trial", "seed", "steps"):
        df[k] = df[k].astype(np.int64)
    df["hac"] = df["hac"].astype(bool)
    df["heel_angle_deg"] = df["heel_angle_deg"].astype(np.float64)
    for k in ("gains_m", "gains_b", "gains_k"):
        df[k] = df[k].astype(object)
    return df[list(JOB_COLUMNS)]


def chunk_bounds(jobs: pd.DataFrame) -> list[tuple[int, int]]:
    """``(start, stop)`` row positions of each chunk of a jobs table, in chunk order."""
    ch = jobs["chunk"].to_numpy()
    if ch.size == 0:
        return []
    starts = np.flatnonzero(np.r_[True, ch[1:] != ch[:-1]])
    stops = np.r_[starts[1:], ch.size]
    return [(int(a), int(b)) for a, b in zip(starts, stops, strict=True)]


def largest_chunk(spec: SweepSpec) -> int:
    """Rows in the largest chunk: the batch a runner needs (at most ``spec.chunk_size``;
    fewer when an experiment has fewer rollouts, e.g. one terrain on a CPU)."""
    return max((b - a for a, b in chunk_bounds(expand(spec))), default=1)


# --------------------------------------------------------------------------- files


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _atomic_write(path: Path, write: Callable[[Any], None]) -> None:
    """Write through ``write(fileobj)`` to a temp file beside ``path``, fsync, replace."""
    # host and pid: workers on several hosts may share the folder (network file system)
    tmp = path.with_name(f".{path.name}.{platform.node()}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, set | frozenset | tuple):
        return list(o)
    return str(o)


def _write_json(path: Path, obj: Any) -> None:
    text = json.dumps(obj, indent=2, default=_json_default) + "\n"
    _atomic_write(path, lambda f: f.write(text.encode("utf-8")))


def _read_sweep_json(out: Path) -> dict | None:
    p = out / "sweep.json"
    if not p.exists():
        return None
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
        if not isinstance(d, dict) or d.get("format") != _FORMAT:
            raise ValueError("not a sweep.json")
        return d
    except (OSError, ValueError) as e:
        raise InvalidConfig(
            f"{p} is unreadable or not a sweep record ({e}); use another --out or delete it."
        ) from None


def _shard_path(out: Path, i: int) -> Path:
    return out / "shards" / f"chunk_{i:05d}.parquet"


def _write_shard(path: Path, df: pd.DataFrame, info: Mapping[str, Any]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    md = dict(table.schema.metadata or {})
    md[_SHARD_KEY] = json.dumps(dict(info), default=_json_default).encode("utf-8")
    table = table.replace_schema_metadata(md)
    _atomic_write(path, lambda f: pq.write_table(table, f))


def _read_shard(path: Path, fingerprint: str, chunk: int, job_ids: np.ndarray):
    """The shard's Arrow table and info if it is complete and belongs here, else None."""
    import pyarrow.parquet as pq

    if not path.is_file():
        return None
    try:
        table = pq.read_table(path)
        info = json.loads((table.schema.metadata or {})[_SHARD_KEY])
        jobs = np.asarray(table.column("job").to_numpy(), dtype=np.int64)
    except Exception:  # any unreadable or partial shard is recomputed
        return None
    if info.get("fingerprint") != fingerprint or info.get("chunk") != chunk:
        return None
    if jobs.shape != job_ids.shape or not np.array_equal(np.sort(jobs), job_ids):
        return None
    return table, info


def _check_out_dir(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise InvalidConfig(f"output {out} exists and is not a directory; use another --out.")


def _refuse_other_sweep(out: Path, stored: dict | None, spec: SweepSpec) -> None:
    if stored is not None and stored.get("fingerprint") != spec.fingerprint:
        raise InvalidConfig(
            f"{out} holds the results of a different sweep (name {stored.get('name')!r}, "
            f"fingerprint {stored.get('fingerprint')}, this one {spec.name!r} "
            f"{spec.fingerprint}); use another --out or delete it."
        )


# --------------------------------------------------------------------------- running


def _fmt_duration(s: float) -> str:
    s = round(s)
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    if h:
        return f"{h} h {m:02d} min"
    if m:
        return f"{m} min {sec:02d} s"
    return f"{sec} s"


def _plan_lines(
    spec: SweepSpec,
    jobs: pd.DataFrame,
    n_chunks: int,
    chunk_size: int,
    done_rows: int,
    seconds_per_rollout: float | None,
) -> list[str]:
    nh = len(spec.heel_angles_deg)
    ng = len(spec.gains)
    per = {
        "FF": "1",
        "HS": f"{nh} heel angle(s)",
        "FF+HAC": f"{ng} gain set(s)",
        "HS+HAC": f"{ng} gain set(s) x {nh} heel angle(s)",
    }
    k = len(spec.configs())
    n = len(jobs)
    lines = [
        f"sweep {spec.name!r}: {n} rollouts in {n_chunks} chunk(s) of up to {chunk_size}",
        f"  {len(spec.experiments)} experiment(s) ({', '.join(e.name for e in spec.experiments)})"
        f" x {spec.terrains} terrain(s) x {k} rollout(s) per terrain",
        "  per terrain: " + " + ".join(f"{v} {per[v]}" for v in spec.variants) + f" = {k}",
        f"  gains: {', '.join(g.name for g in spec.gains)}; heel angles [deg]: "
        f"{', '.join(f'{a:g}' for a in spec.heel_angles_deg)}; steps: {spec.steps}; "
        f"seed: {spec.seed}",
    ]
    if done_rows:
        lines.append(f"  already done: {done_rows} rollouts (resumed), {n - done_rows} to run")
    remaining = n - done_rows
    if seconds_per_rollout is not None and seconds_per_rollout > 0:
        lines.append(
            f"  estimated time: {_fmt_duration(remaining * seconds_per_rollout)} "
            f"({seconds_per_rollout:g} s per rollout)"
        )
    else:
        lines.append("  estimated time: unknown")
    return lines


def _command_line() -> str:
    argv = list(sys.argv)
    if not argv or not argv[0]:
        return "the same command"
    head = Path(argv[0]).name
    if head == "__main__.py":
        head = "python -m mjx_landing"
    return shlex.join([head, *argv[1:]])


def _merge_chunk(jobs: pd.DataFrame, res: Any, i: int) -> pd.DataFrame:
    if not isinstance(res, pd.DataFrame):
        raise ChunkResultError(
            f"run_chunk must return a pandas DataFrame for chunk {i}, got {type(res).__name__}."
        )
    if "job" not in res.columns:
        raise ChunkResultError(f"run_chunk's result for chunk {i} has no 'job' column; keep it.")
    want = jobs["job"].to_numpy()
    got = np.asarray(res["job"].to_numpy(), dtype=np.int64)
    if got.shape != want.shape or not np.array_equal(np.sort(got), want):
        raise ChunkResultError(
            f"run_chunk's result for chunk {i} has {got.size} rows with job ids that differ "
            f"from its {want.size} jobs; return one row per job, each job id once."
        )
    extra = [c for c in res.columns if c not in jobs.columns]
    r = res[["job", *extra]].copy()
    r["job"] = got
    merged = jobs.merge(r, on="job", how="left", validate="one_to_one")
    merged = merged.sort_values("job", kind="stable").reset_index(drop=True)
    from mjx_landing.analysis import stats

    try:
        stats.validate_results(merged, strict=True)
    except stats.ResultsTableError as e:
        raise ChunkResultError(f"run_chunk's result for chunk {i}: {e}") from e
    return merged


def _check_worker(process_id: Any, num_processes: Any) -> tuple[int, int]:
    if not _is_int(num_processes) or num_processes < 1:
        raise InvalidConfig(f"num_processes must be an integer >= 1, got {num_processes!r}.")
    if not _is_int(process_id) or not 0 <= process_id < num_processes:
        raise InvalidConfig(
            f"process_id must be an integer within 0..{num_processes - 1}, got {process_id!r}."
        )
    return int(process_id), int(num_processes)


def worker_chunks(n_chunks: int, process_id: int = 0, num_processes: int = 1) -> list[int]:
    """The chunk indices worker ``process_id`` of ``num_processes`` runs: ``i % n == id``."""
    pid, n = _check_worker(process_id, num_processes)
    return list(range(pid, int(n_chunks), n))


def has_shards(out: Path) -> bool:
    """Whether any chunk of the sweep in ``out`` has been saved."""
    return any((out / "shards").glob("chunk_*.parquet"))


def _resolve(
    spec: SweepSpec, out: Path, chunk_size: int | None
) -> tuple[dict | None, int, pd.DataFrame, list[tuple[int, int]]]:
    """(stored sweep.json, chunk size, jobs, chunk bounds) of ``spec`` in ``out``."""
    _check_out_dir(out)
    stored = _read_sweep_json(out)
    _refuse_other_sweep(out, stored, spec)
    c = _check_chunk_size(spec.chunk_size if chunk_size is None else chunk_size)
    if not has_shards(out):
        # Nothing computed yet (e.g. the first chunk ran out of device memory): no job
        # order to keep, so this call's chunk size and mixing start the folder afresh.
        stored = None
    if stored is not None and stored.get("chunk_size") != c:
        old = _check_chunk_size(stored.get("chunk_size"))
        if chunk_size is not None:
            print(
                f"note: {out} was started with chunk size {old}; resuming with it "
                f"(not {c}), as the job order depends on it.",
                file=sys.stderr,
            )
        c = old
    if stored is not None:
        mix = bool((stored.get("spec") or {}).get("mix_experiments", False))
        if mix != spec.mix_experiments:
            print(
                f"note: {out} was started with mix_experiments = {str(mix).lower()}; "
                "resuming with it, as the job order depends on it.",
                file=sys.stderr,
            )
            spec = dataclasses.replace(spec, mix_experiments=mix)
    jobs = expand(spec, chunk_size=c)
    return stored, c, jobs, chunk_bounds(jobs)


def _write_sweep_json(out: Path, spec: SweepSpec, c: int, jobs: pd.DataFrame, n_chunks: int):
    (out / "shards").mkdir(parents=True, exist_ok=True)
    _write_json(
        out / "sweep.json",
        {
            "format": _FORMAT,
            "engine_version": ENGINE_VERSION,
            "fingerprint": spec.fingerprint,
            "name": spec.name,
            "chunk_size": c,
            "n_rollouts": len(jobs),
            "n_chunks": n_chunks,
            "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            "source": spec.source,
            "spec": spec.to_dict(),
        },
    )


def prepare_sweep(spec: SweepSpec, out_dir: str | Path, chunk_size: int | None = None) -> dict:
    """Create ``out_dir`` with its ``sweep.json`` (or check the one there belongs to
    ``spec``) without running anything; returns ``{"chunk_size", "n_chunks",
    "n_rollouts"}``. Workers of a multi-process sweep call it once (process 0) before
    any of them runs chunks, so all resume the same folder with the same chunk size."""
    out = Path(out_dir)
    stored, c, jobs, bounds = _resolve(spec, out, chunk_size)
    if stored is None:
        _write_sweep_json(out, spec, c, jobs, len(bounds))
    (out / "shards").mkdir(parents=True, exist_ok=True)
    return {"chunk_size": c, "n_chunks": len(bounds), "n_rollouts": len(jobs)}


def _shard_present(path: Path, fingerprint: str, chunk: int, n_rows: int) -> bool:
    """A cheap check (the parquet footer only) that a shard of this chunk is there."""
    import pyarrow.parquet as pq

    if not path.is_file():
        return False
    try:
        info = json.loads((pq.read_schema(path).metadata or {})[_SHARD_KEY])
    except Exception:  # unreadable: not present
        return False
    return (
        info.get("fingerprint") == fingerprint
        and info.get("chunk") == chunk
        and info.get("n_rows") == n_rows
    )


def missing_chunks(out_dir: str | Path) -> list[int]:
    """Chunk indices of the sweep in ``out_dir`` that have no shard yet (from the
    shards' metadata; :func:`finalize` checks the rows themselves)."""
    out = Path(out_dir)
    stored = _read_sweep_json(out) if out.is_dir() else None
    if stored is None:
        raise InvalidConfig(f"{out} holds no sweep.json; run the sweep into it first.")
    spec = SweepSpec.from_dict(stored.get("spec", {}), source=str(out / "sweep.json"))
    jobs = expand(spec, chunk_size=_check_chunk_size(stored.get("chunk_size")))
    return [
        i
        for i, (a, b) in enumerate(chunk_bounds(jobs))
        if not _shard_present(_shard_path(out, i), spec.fingerprint, i, b - a)
    ]


def run_chunks(
    spec: SweepSpec,
    out_dir: str | Path,
    run_chunk: Callable[[pd.DataFrame], pd.DataFrame],
    *,
    chunk_size: int | None = None,
    progress: bool = True,
    command: str | None = None,
    process_id: int = 0,
    num_processes: int = 1,
) -> dict[str, Any]:
    """Run (or resume) this worker's chunks of ``spec`` into ``out_dir``; no finalizing.

    Worker ``process_id`` of ``num_processes`` takes the chunks ``i % num_processes ==
    process_id`` (:func:`worker_chunks`); the default single worker takes them all.
    Workers may share one folder at the same time (each writes only its own shards,
    atomically). Returns what happened: ``process_id``, ``num_processes``, ``host``,
    ``n_chunks``, ``own_chunks``, ``resumed_chunks``, ``computed_chunks``,
    ``compute_s``, ``elapsed_s`` and ``missing_chunks`` (the sweep's chunks, of every
    worker, still without a shard afterwards).
    """
    t0 = time.perf_counter()
    pid, n_proc = _check_worker(process_id, num_processes)
    out = Path(out_dir)
    stored, c, jobs, bounds = _resolve(spec, out, chunk_size)
    fp = spec.fingerprint
    job_ids = jobs["job"].to_numpy()
    mine = worker_chunks(len(bounds), pid, n_proc)

    done: set[int] = set()
    if out.is_dir():
        for i in mine:
            a, b = bounds[i]
            if _read_shard(_shard_path(out, i), fp, i, job_ids[a:b]) is not None:
                done.add(i)
    own_rows = sum(bounds[i][1] - bounds[i][0] for i in mine)
    done_rows = sum(bounds[i][1] - bounds[i][0] for i in done)

    if stored is None:
        _write_sweep_json(out, spec, c, jobs, len(bounds))
    (out / "shards").mkdir(parents=True, exist_ok=True)

    from tqdm.auto import tqdm

    desc = spec.name if n_proc == 1 else f"{spec.name} [{pid}/{n_proc}]"
    pbar = tqdm(
        total=own_rows,
        initial=done_rows,
        unit="rollout",
        desc=desc,
        disable=None if progress else True,
        dynamic_ncols=True,
    )
    computed = 0
    compute_s = 0.0
    current = 0
    try:
        for i in mine:
            if i in done:
                continue
            current = i
            a, b = bounds[i]
            chunk_jobs = jobs.iloc[a:b].reset_index(drop=True)
            tc = time.perf_counter()
            res = run_chunk(chunk_jobs.copy())
            seconds = time.perf_counter() - tc
            merged = _merge_chunk(chunk_jobs, res, i)
            info = {
                "fingerprint": fp,
                "chunk": i,
                "n_rows": len(merged),
                "seconds": seconds,
                "engine_version": ENGINE_VERSION,
            }
            if n_proc > 1:
                info["process_id"] = pid
            _write_shard(_shard_path(out, i), merged, info)
            computed += 1
            compute_s += seconds
            pbar.update(len(merged))
    except BaseException as e:
        pbar.close()
        saved = len(done) + computed
        kind = (
            "interrupted" if isinstance(e, KeyboardInterrupt) else f"stopped ({type(e).__name__})"
        )
        whose = "" if n_proc == 1 else f" of worker {pid}/{n_proc}"
        print(
            f"{kind} at chunk {current + 1}/{len(bounds)}: {saved} chunk(s){whose} are saved "
            f"in {out / 'shards'}; run the same command again to resume: "
            f"{command or _command_line()}",
            file=sys.stderr,
        )
        if is_out_of_memory(e):
            # Resuming as is would run out of memory again.
            print(
                f"the chunk of up to {c} rollouts did not fit in device memory: resume "
                f"with a smaller one (--chunk-size {max(1, c // 2)}, or chunk_size in the "
                "sweep file)"
                + (
                    "."
                    if saved == 0
                    else f"; as {saved} chunk(s) are saved with this size, use another --out."
                ),
                file=sys.stderr,
            )
        raise
    pbar.close()
    missing = (
        []
        if n_proc == 1
        else [
            i
            for i, (a, b) in enumerate(bounds)
            if not _shard_present(_shard_path(out, i), fp, i, b - a)
        ]
    )
    return {
        "process_id": pid,
        "num_processes": n_proc,
        "host": platform.node(),
        "n_chunks": len(bounds),
        "own_chunks": len(mine),
        "resumed_chunks": len(done),
        "computed_chunks": computed,
        "compute_s": round(compute_s, 3),
        "elapsed_s": round(time.perf_counter() - t0, 3),
        "missing_chunks": missing,
    }


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    run_chunk: Callable[[pd.DataFrame], pd.DataFrame],
    *,
    chunk_size: int | None = None,
    dry_run: bool = False,
    progress: bool = True,
    meta: Mapping[str, Any] | None = None,
    seconds_per_rollout: float | None = None,
    command: str | None = None,
    process_id: int = 0,
    num_processes: int = 1,
    finalize_when_complete: bool = True,
) -> pd.DataFrame | None:
    """Run (or resume) every rollout of ``spec`` chunk by chunk into ``out_dir``.

    ``run_chunk(jobs)`` gets a chunk of the jobs table (:func:`expand`) and returns one
    row per job with its ``job`` column plus the metric columns of the results
    contract; job columns of the table win over same-named result columns. Finished
    chunks are written as shards and skipped on the next run of the same sweep; a
    folder of another sweep is refused before anything runs. ``chunk_size`` overrides
    ``spec.chunk_size`` on a fresh folder (a resumed folder keeps its own).
    ``dry_run``: print the plan, write nothing, return the jobs table. Otherwise returns
    the results table (also in ``out_dir/results.parquet``, see :func:`finalize`).
    ``command``: the command shown in the resume hint (default: ``sys.argv``).

    Several workers: with ``num_processes`` > 1 this call runs only the chunks of worker
    ``process_id`` (:func:`run_chunks`; other workers may run theirs into the same
    folder at the same time) and finalizes only if every chunk of the sweep then has a
    shard; otherwise it returns None. ``finalize_when_complete=False``: never finalize
    here, return None (a coordinator finalizes, see `workers.run_sweep_worker`).
    """
    t0 = time.perf_counter()
    out = Path(out_dir)
    pid, n_proc = _check_worker(process_id, num_processes)
    if dry_run:
        stored, c, jobs, bounds = _resolve(spec, out, chunk_size)
        fp = spec.fingerprint
        job_ids = jobs["job"].to_numpy()
        done: set[int] = set()
        if out.is_dir():
            for i, (a, b) in enumerate(bounds):
                if _read_shard(_shard_path(out, i), fp, i, job_ids[a:b]) is not None:
                    done.add(i)
        done_rows = sum(b - a for i, (a, b) in enumerate(bounds) if i in done)
        for line in _plan_lines(spec, jobs, len(bounds), c, done_rows, seconds_per_rollout):
            print(line)
        if n_proc > 1:
            mine = worker_chunks(len(bounds), pid, n_proc)
            rows = sum(bounds[i][1] - bounds[i][0] for i in mine)
            left = sum(bounds[i][1] - bounds[i][0] for i in mine if i not in done)
            print(
                f"  worker {pid} of {n_proc}: {len(mine)} chunk(s) (i % {n_proc} == {pid}), "
                f"{rows} rollouts, {left} to run"
            )
        print(f"  dry run: nothing written to {out}")
        return jobs

    info = run_chunks(
        spec, out, run_chunk, chunk_size=chunk_size, progress=progress, command=command,
        process_id=pid, num_processes=n_proc,
    )  # fmt: skip
    if not finalize_when_complete:
        return None
    if info["missing_chunks"]:
        print(
            f"worker {pid} of {n_proc} is done; {len(info['missing_chunks'])} chunk(s) of "
            f"other workers are still missing in {out / 'shards'}: the last worker to finish "
            "writes the results (or run `mjx-landing sweep` once more without "
            "--num-processes).",
            file=sys.stderr,
        )
        return None
    run_info = {
        "resumed_chunks": info["resumed_chunks"],
        "computed_chunks": info["computed_chunks"],
        "elapsed_s": round(time.perf_counter() - t0, 3),
    }
    if n_proc > 1:
        run_info["num_processes"] = n_proc
    return finalize(out, meta, run_info=run_info)


def finalize(
    out_dir: str | Path,
    meta: Mapping[str, Any] | None = None,
    *,
    run_info: Mapping[str, Any] | None = None,
) -> pd.DataFrame:
    """Concatenate a finished sweep's shards into ``results.parquet`` and write ``run.json``.

    Checks every chunk is present (else :class:`InvalidConfig`: rerun the sweep) and the
    results contract; ``run.json`` is the previous ``run.json`` updated with ``meta``
    and the engine's facts (``run_info`` from :func:`run_sweep`; environment and git
    commit unless ``meta`` gives them). Returns the results table as read back.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    from mjx_landing.analysis import stats

    out = Path(out_dir)
    stored = _read_sweep_json(out) if out.is_dir() else None
    if stored is None:
        raise InvalidConfig(f"{out} holds no sweep.json; run the sweep into it first.")
    spec = SweepSpec.from_dict(stored.get("spec", {}), source=str(out / "sweep.json"))
    if spec.fingerprint != stored.get("fingerprint"):
        raise InvalidConfig(
            f"{out / 'sweep.json'} does not match this engine (version {ENGINE_VERSION}, "
            f"recorded {stored.get('engine_version')}); rerun the sweep into another --out."
        )
    c = _check_chunk_size(stored.get("chunk_size"))
    jobs = expand(spec, chunk_size=c)
    job_ids = jobs["job"].to_numpy()
    tables, missing, compute_s = [], [], 0.0
    for i, (a, b) in enumerate(chunk_bounds(jobs)):
        got = _read_shard(_shard_path(out, i), spec.fingerprint, i, job_ids[a:b])
        if got is None:
            missing.append(i)
            continue
        table, info = got
        compute_s += float(info.get("seconds", 0.0))
        tables.append(table.replace_schema_metadata(None))
    if missing:
        raise InvalidConfig(
            f"{out} is incomplete: {len(missing)} of {len(tables) + len(missing)} chunk(s) are "
            f"missing or unreadable (first: {_shard_path(out, missing[0]).name}); run the "
            "sweep command again to compute them."
        )
    table = pa.concat_tables(tables, promote_options="permissive").sort_by("job")
    df = table.to_pandas()
    if not np.array_equal(df["job"].to_numpy(), job_ids):
        raise ChunkResultError(f"the shards in {out} do not hold each job exactly once.")
    stats.validate_results(df, strict=True)
    _atomic_write(out / "results.parquet", lambda f: pq.write_table(table, f))

    run: dict[str, Any] = {}
    if (out / "run.json").is_file():
        try:
            prev = json.loads((out / "run.json").read_text(encoding="utf-8"))
            run = prev if isinstance(prev, dict) else {}
        except (OSError, ValueError):
            run = {}
    run.update(dict(meta or {}))
    if "environment" not in (meta or {}):
        run["environment"] = environment_meta()
    if "git_commit" not in (meta or {}):
        run["git_commit"] = git_commit()
    n = len(df)
    run.update(
        {
            "sweep": spec.name,
            "fingerprint": spec.fingerprint,
            "engine_version": ENGINE_VERSION,
            "n_rollouts": n,
            "n_chunks": len(tables),
            "chunk_size": c,
            "compute_s": round(compute_s, 3),
            "seconds_per_rollout": compute_s / n if n else None,
            "results": "results.parquet",
            "finished_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        }
    )
    run.update(dict(run_info or {}))
    _write_json(out / "run.json", run)
    return pd.read_parquet(out / "results.parquet")


# --------------------------------------------------------------------------- provenance


def git_commit() -> str:
    """Short commit hash of the package's repository, ``-dirty`` appended when the
    working tree differs from it (the run's code is then not that commit), or
    ``"unknown"``."""
    if not (PACKAGE_ROOT / ".git").exists():
        return "unknown"
    try:
        res = subprocess.run(
            ["git", "-C", str(PACKAGE_ROOT), "describe", "--always", "--dirty", "--abbrev=7"],
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    h = res.stdout.strip()
    return h if res.returncode == 0 and h else "unknown"


_ENV_DISTS = (
    "mjx-landing",
    "numpy",
    "pandas",
    "pyarrow",
    "jax",
    "jaxlib",
    "mujoco",
    "mujoco-mjx",
)


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


def environment_meta(dists: Iterable[str] | None = None) -> dict[str, str]:
    """Python, platform and package versions (read from metadata, nothing imported)."""
    names: Sequence[str] = _ENV_DISTS if dists is None else tuple(dists)
    env = {"python": platform.python_version(), "platform": platform.platform()}
    env.update({d: _version(d) for d in names})
    return env
