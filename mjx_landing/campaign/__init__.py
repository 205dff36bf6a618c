"""Monte Carlo campaigns: sweep definitions (`spec`), their rollout jobs (`jobs`), the
resumable result store (`store`), the engine that runs a sweep into it (`engine`) and
the worker processes that share it (`workers`). Nothing here simulates: the engine calls
an injected ``run_chunk(jobs) -> results`` (the batch runner of `mjx_landing.sim`)."""

from mjx_landing.campaign.engine import ChunkResultError, finalize, run_chunks, run_sweep
from mjx_landing.campaign.jobs import (
    JOB_COLUMNS,
    chunk_bounds,
    expand,
    largest_chunk,
    worker_chunks,
)
from mjx_landing.campaign.provenance import environment_meta, git_commit
from mjx_landing.campaign.spec import (
    ENGINE_VERSION,
    Experiment,
    SweepSpec,
    load_sweep,
    resolve_sweep_path,
)
from mjx_landing.campaign.store import (
    has_shards,
    missing_chunks,
    prepare_sweep,
    read_sweep_json,
)

__all__ = [
    "ENGINE_VERSION",
    "JOB_COLUMNS",
    "ChunkResultError",
    "Experiment",
    "SweepSpec",
    "chunk_bounds",
    "environment_meta",
    "expand",
    "finalize",
    "git_commit",
    "has_shards",
    "largest_chunk",
    "load_sweep",
    "missing_chunks",
    "prepare_sweep",
    "read_sweep_json",
    "resolve_sweep_path",
    "run_chunks",
    "run_sweep",
    "worker_chunks",
]
