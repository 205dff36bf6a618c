"""A sweep's rollout jobs: one row per rollout, in an order cut into chunks.

Job order (:func:`expand`): experiments in file order; within an experiment, trials in
blocks of ``B = max(1, chunk_size // K)`` trials (K: rollouts per trial); within a block,
variants in Table II order (FF, HS, FF+HAC, HS+HAC), then gain set (file order), heel
angle (file order) and trial. Each experiment's rows are cut into chunks of
``chunk_size`` consecutive rows (the last chunk of an experiment may be smaller), so a
chunk never mixes experiments (one terrain preset per chunk) and mostly holds every
variant of the same few trials: an interrupted sweep leaves paired results. With
``mix_experiments`` the cut runs over all rows at once: only the sweep's last chunk may be
smaller, and a chunk may span the end of one experiment and the start of the next.

A row names its experiment and terrain preset; the experiment's terrain overrides stay
in the spec (`spec.Experiment`), where the batch runner takes them from.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from mjx_landing.campaign.spec import SweepSpec
from mjx_landing.config.gains import GAIN_COLUMNS, GAIN_KEYS, GainSet
from mjx_landing.config.perturbations import COLUMNS as PERTURBATION_COLUMNS
from mjx_landing.config.validate import is_int
from mjx_landing.config.variants import NO_GAINS
from mjx_landing.errors import InvalidConfig

__all__ = [
    "JOB_COLUMNS",
    "check_chunk_size",
    "check_worker",
    "chunk_bounds",
    "expand",
    "largest_chunk",
    "worker_chunks",
]

#: Columns of the jobs table of :func:`expand`, in order.
JOB_COLUMNS: tuple[str, ...] = (
    "job",
    "chunk",
    "experiment",
    "terrain",
    "variant",
    "style",
    "hac",
    "gains",
    *GAIN_COLUMNS,
    "heel_angle_deg",
    "swing_bandwidth",
    "trial",
    "seed",
    "steps",
    "terrain_id",
)

_NO_GAIN_VALUES = dict.fromkeys(GAIN_KEYS, math.nan)


def check_chunk_size(chunk_size: Any) -> int:
    """``chunk_size`` as an int; `InvalidConfig` unless it is an integer > 0."""
    if not is_int(chunk_size) or chunk_size < 1:
        raise InvalidConfig(f"chunk size must be an integer > 0, got {chunk_size!r}.")
    return int(chunk_size)


def check_worker(process_id: Any, num_processes: Any) -> tuple[int, int]:
    """``(process_id, num_processes)`` as ints; `InvalidConfig` unless ``num_processes``
    >= 1 and ``process_id`` within 0..num_processes - 1."""
    if not is_int(num_processes) or num_processes < 1:
        raise InvalidConfig(f"num_processes must be an integer >= 1, got {num_processes!r}.")
    if not is_int(process_id) or not 0 <= process_id < num_processes:
        raise InvalidConfig(
            f"process_id must be an integer within 0..{num_processes - 1}, got {process_id!r}."
        )
    return int(process_id), int(num_processes)


def expand(spec: SweepSpec, chunk_size: int | None = None) -> pd.DataFrame:
    """One row per rollout (columns :data:`JOB_COLUMNS`), in the documented job order.

    ``chunk_size`` (default ``spec.chunk_size``) sets the trial block size and the
    ``chunk`` column. The gain columns (`config.gains.GAIN_COLUMNS`, ``gains_m1`` ..
    ``gains_k3``) hold the +HAC rows' gains as float64, NaN for the other rows;
    ``terrain_id`` is ``"{seed}:{experiment}:{trial}"``, shared by every variant of a trial.
    A sweep with ``perturbations`` adds `config.perturbations.COLUMNS` after them.
    """
    c = check_chunk_size(spec.chunk_size if chunk_size is None else chunk_size)
    configs = spec.configs()
    block = max(1, c // len(configs))
    cols: dict[str, list] = {k: [] for k in JOB_COLUMNS if k != "job"}
    perturbed = bool(spec.perturbations)
    if perturbed:  # only then: the job table of an unperturbed sweep is as it always was
        cols |= {k: [] for k in PERTURBATION_COLUMNS}
    chunk0 = 0
    for exp in spec.experiments:
        n_rows = 0
        for b0 in range(0, spec.terrains, block):
            trials = range(b0, min(spec.terrains, b0 + block))
            for cfg in configs:
                g: GainSet | None = cfg["gains"]
                flat = g.flat() if g is not None else _NO_GAIN_VALUES
                for t in trials:
                    if spec.mix_experiments:  # one cut over every experiment's rows
                        cols["chunk"].append(len(cols["chunk"]) // c)
                    else:
                        cols["chunk"].append(chunk0 + n_rows // c)
                    cols["experiment"].append(exp.name)
                    cols["terrain"].append(exp.terrain)
                    cols["variant"].append(cfg["variant"])
                    cols["style"].append(cfg["style"])
                    cols["hac"].append(cfg["hac"])
                    cols["gains"].append(g.name if g is not None else NO_GAINS)
                    for key, col in zip(GAIN_KEYS, GAIN_COLUMNS, strict=True):
                        cols[col].append(flat[key])
                    cols["heel_angle_deg"].append(cfg["heel_angle_deg"])
                    cols["swing_bandwidth"].append(cfg["swing_bandwidth"])
                    if perturbed:
                        for k, x in cfg["perturbation"].row().items():
                            cols[k].append(x)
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
    for k in ("heel_angle_deg", "swing_bandwidth", *GAIN_COLUMNS):
        df[k] = df[k].astype(np.float64)
    extra = list(PERTURBATION_COLUMNS) if perturbed else []
    for k in extra[1:]:
        df[k] = df[k].astype(np.float64)
    return df[list(JOB_COLUMNS) + extra]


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


def worker_chunks(n_chunks: int, process_id: int = 0, num_processes: int = 1) -> list[int]:
    """The chunk indices worker ``process_id`` of ``num_processes`` runs: ``i % n == id``."""
    pid, n = check_worker(process_id, num_processes)
    return list(range(pid, int(n_chunks), n))
