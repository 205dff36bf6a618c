"""Monte Carlo campaigns: sweep definitions, their rollout jobs, the resumable result
store and the worker processes that share it. Nothing here simulates: the engine calls
an injected ``run_chunk(jobs) -> results`` (the batch runner of `mjx_landing.sim`)."""

from mjx_landing.campaign.sweep import (
    ENGINE_VERSION,
    JOB_COLUMNS,
    ChunkResultError,
    Experiment,
    SweepSpec,
    chunk_bounds,
    environment_meta,
    expand,
    finalize,
    git_commit,
    load_sweep,
    missing_chunks,
    prepare_sweep,
    resolve_sweep_path,
    run_chunks,
    run_sweep,
    worker_chunks,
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
    "load_sweep",
    "missing_chunks",
    "prepare_sweep",
    "resolve_sweep_path",
    "run_chunks",
    "run_sweep",
    "worker_chunks",
]
