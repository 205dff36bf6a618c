"""Running a sweep: chunk by chunk into its result store, resumable, then finalized.

The engine never simulates: :func:`run_sweep` calls an injected ``run_chunk(jobs) ->
results`` for each chunk of rollout jobs (the MJX batch runner in the CLI, a fake in the
tests). Nothing here imports JAX or MuJoCo.

Several workers (processes, hosts) can share one output folder: worker ``p`` of ``n``
(``run_sweep(..., process_id=p, num_processes=n)`` or :func:`run_chunks`) runs only the
chunks ``i % n == p``, and the results are finalized once every chunk has a shard
(`store.missing_chunks`); `mjx_landing.campaign.workers.run_sweep_worker` coordinates the
workers through ``jax.distributed``.
"""

from __future__ import annotations

import platform
import shlex
import sys
import time
from collections.abc import Callable, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from mjx_landing.campaign import lock, store
from mjx_landing.campaign.jobs import check_chunk_size, check_worker, expand, worker_chunks
from mjx_landing.campaign.provenance import code_version, environment_meta, git_commit
from mjx_landing.campaign.spec import ENGINE_VERSION, SweepSpec
from mjx_landing.config.variants import parse_variant
from mjx_landing.errors import MjxLandingError, is_out_of_memory

__all__ = ["ChunkResultError", "finalize", "plan_lines", "run_chunks", "run_sweep"]

RunChunk = Callable[[pd.DataFrame], pd.DataFrame]


class ChunkResultError(MjxLandingError, RuntimeError):
    """``run_chunk`` returned a table that does not match its jobs or the contract."""


# --------------------------------------------------------------------------- progress


def _fmt_duration(s: float) -> str:
    s = round(s)
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    if h:
        return f"{h} h {m:02d} min"
    if m:
        return f"{m} min {sec:02d} s"
    return f"{sec} s"


def plan_lines(
    spec: SweepSpec,
    jobs: pd.DataFrame,
    n_chunks: int,
    chunk_size: int,
    done_rows: int,
    seconds_per_rollout: float | None,
) -> list[str]:
    """The plan of a sweep as a dry run prints it: counts, what a terrain runs, the time
    left at ``seconds_per_rollout`` (unknown without it)."""
    nh = len(spec.heel_angles_deg)
    ng = len(spec.gains)

    def per(name: str) -> str:
        v = parse_variant(name)
        parts = [f"{ng} gain set(s)"] * v.hac + [f"{nh} heel angle(s)"] * (v.style == "HS")
        return " x ".join(parts) or "1"

    k = len(spec.configs())
    n = len(jobs)
    lines = [
        f"sweep {spec.name!r}: {n} rollouts in {n_chunks} chunk(s) of up to {chunk_size}",
        f"  {len(spec.experiments)} experiment(s) ({', '.join(e.name for e in spec.experiments)})"
        f" x {spec.terrains} terrain(s) x {k} rollout(s) per terrain",
        "  per terrain: " + " + ".join(f"{v} {per(v)}" for v in spec.variants) + f" = {k}",
        f"  gains: {', '.join(g.name for g in spec.gains)}; heel angles [deg]: "
        f"{', '.join(f'{a:g}' for a in spec.heel_angles_deg)}; steps: {spec.steps}; "
        f"seed: {spec.seed}",
    ]
    if spec.perturbations:
        names = ", ".join(p.name for p in spec.perturbations)
        lines.append(f"  each under {len(spec.perturbations)} perturbation(s): {names}")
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


def _progress_bar(spec: SweepSpec, lay: store.Layout, mine, done, pid: int, n_proc: int, on: bool):
    from tqdm.auto import tqdm

    rows = lambda chunks: sum(lay.bounds[i][1] - lay.bounds[i][0] for i in chunks)  # noqa: E731
    return tqdm(
        total=rows(mine),
        initial=rows(done),
        unit="rollout",
        desc=spec.name if n_proc == 1 else f"{spec.name} [{pid}/{n_proc}]",
        disable=None if on else True,
        dynamic_ncols=True,
    )


def _resumable(e: BaseException) -> bool:
    """Whether running the same command again can finish the sweep: after an interrupt, a
    file-system error (once space is freed), running out of device memory (with a smaller
    chunk) or a device runtime failure; not after an input or code error, which a rerun
    meets again."""
    if isinstance(e, KeyboardInterrupt | OSError) or is_out_of_memory(e):
        return True
    return type(e).__name__ in ("XlaRuntimeError", "JaxRuntimeError")


def _report_stop(e: BaseException, at: int, lay: store.Layout, saved: int, out: Path,
                 pid: int, n_proc: int, command: str | None) -> None:  # fmt: skip
    """What a stopped run prints: where it stopped, that the shards are kept and, where it
    helps, how to resume (with a smaller chunk where the chunk did not fit in device
    memory)."""
    kind = "interrupted" if isinstance(e, KeyboardInterrupt) else f"stopped ({type(e).__name__})"
    whose = "" if n_proc == 1 else f" of worker {pid}/{n_proc}"
    where = f"{kind} at chunk {at + 1}/{len(lay.bounds)}: {saved} chunk(s){whose} are saved in "
    if not _resumable(e):
        print(f"{where}{out / 'shards'}.", file=sys.stderr)
        return
    print(
        f"{where}{out / 'shards'}; run the same command again to resume: "
        f"{command or _command_line()}",
        file=sys.stderr,
    )
    if is_out_of_memory(e):
        # Resuming as is would run out of memory again.
        c = lay.chunk_size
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


# --------------------------------------------------------------------------- running


def _merge_chunk(jobs: pd.DataFrame, res: Any, i: int) -> pd.DataFrame:
    """The chunk's job columns joined with ``run_chunk``'s result, checked against the
    results contract."""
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


def _run_one(spec: SweepSpec, out: Path, lay: store.Layout, i: int, run_chunk: RunChunk,
             pid: int, n_proc: int) -> tuple[int, float]:  # fmt: skip
    """Run chunk ``i`` and save its shard; returns (rows, seconds ``run_chunk`` took)."""
    a, b = lay.bounds[i]
    chunk_jobs = lay.jobs.iloc[a:b].reset_index(drop=True)
    tc = time.perf_counter()
    res = run_chunk(chunk_jobs.copy())
    seconds = time.perf_counter() - tc
    merged = _merge_chunk(chunk_jobs, res, i)
    info = {
        "fingerprint": spec.fingerprint,
        "chunk": i,
        "n_rows": len(merged),
        "seconds": seconds,
        "engine_version": ENGINE_VERSION,
        # where the rows come from: a resumed folder may have been filled by several
        "code_version": code_version(),
        "host": platform.node(),
        "device": getattr(run_chunk, "device_kind", None),
    }
    if n_proc > 1:
        info["process_id"] = pid
    store.write_shard(store.shard_path(out, i), merged, info)
    return len(merged), seconds


def run_chunks(
    spec: SweepSpec,
    out_dir: str | Path,
    run_chunk: RunChunk,
    *,
    chunk_size: int | None = None,
    progress: bool = True,
    command: str | None = None,
    process_id: int = 0,
    num_processes: int = 1,
) -> dict[str, Any]:
    """Run (or resume) this worker's chunks of ``spec`` into ``out_dir``; no finalizing.

    Worker ``process_id`` of ``num_processes`` takes the chunks ``i % num_processes ==
    process_id`` (`jobs.worker_chunks`); the default single worker takes them all.
    Workers may share one folder at the same time (each writes only its own shards,
    atomically). Returns what happened: ``process_id``, ``num_processes``, ``host``,
    ``n_chunks``, ``own_chunks``, ``resumed_chunks``, ``computed_chunks``,
    ``compute_s``, ``elapsed_s`` and ``missing_chunks`` (the sweep's chunks, of every
    worker, still without a shard afterwards).
    """
    pid, n_proc = check_worker(process_id, num_processes)
    with lock.hold(out_dir, pid, n_proc):
        return _run_chunks(
            spec, Path(out_dir), run_chunk, chunk_size, progress, command, pid, n_proc
        )


def _run_chunks(spec, out, run_chunk, chunk_size, progress, command, pid, n_proc) -> dict:
    """`run_chunks` with the folder's lock held."""
    t0 = time.perf_counter()
    lay = store.resolve(spec, out, chunk_size)
    mine = worker_chunks(len(lay.bounds), pid, n_proc)
    done = store.saved_chunks(out, spec, lay, mine)
    if lay.stored is None:
        store.write_sweep_json(out, spec, lay.chunk_size, len(lay.jobs), len(lay.bounds))
    (out / "shards").mkdir(parents=True, exist_ok=True)

    pbar = _progress_bar(spec, lay, mine, done, pid, n_proc, progress)
    computed, compute_s, current = 0, 0.0, 0
    try:
        for i in (i for i in mine if i not in done):
            current = i
            rows, seconds = _run_one(spec, out, lay, i, run_chunk, pid, n_proc)
            computed += 1
            compute_s += seconds
            pbar.update(rows)
    except BaseException as e:
        pbar.close()
        _report_stop(e, current, lay, len(done) + computed, out, pid, n_proc, command)
        raise
    pbar.close()
    fp = spec.fingerprint
    missing = (
        []
        if n_proc == 1
        else [
            i
            for i, (a, b) in enumerate(lay.bounds)
            if not store.shard_present(store.shard_path(out, i), fp, i, b - a)
        ]
    )
    return {
        "process_id": pid,
        "num_processes": n_proc,
        "host": platform.node(),
        "n_chunks": len(lay.bounds),
        "own_chunks": len(mine),
        "resumed_chunks": len(done),
        "computed_chunks": computed,
        "compute_s": round(compute_s, 3),
        "elapsed_s": round(time.perf_counter() - t0, 3),
        "missing_chunks": missing,
    }


def _dry_run(spec: SweepSpec, out: Path, chunk_size: int | None,
             seconds_per_rollout: float | None, pid: int, n_proc: int) -> pd.DataFrame:  # fmt: skip
    """Print the plan (what is saved already, this worker's share); returns the jobs."""
    lay = store.resolve(spec, out, chunk_size)
    n = len(lay.bounds)
    done = store.saved_chunks(out, spec, lay, range(n))
    rows = lambda chunks: sum(lay.bounds[i][1] - lay.bounds[i][0] for i in chunks)  # noqa: E731
    for line in plan_lines(spec, lay.jobs, n, lay.chunk_size, rows(done), seconds_per_rollout):
        print(line)
    if n_proc > 1:
        mine = worker_chunks(n, pid, n_proc)
        print(
            f"  worker {pid} of {n_proc}: {len(mine)} chunk(s) (i % {n_proc} == {pid}), "
            f"{rows(mine)} rollouts, {rows(i for i in mine if i not in done)} to run"
        )
    print(f"  dry run: nothing written to {out}")
    return lay.jobs


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    run_chunk: RunChunk,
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

    ``run_chunk(jobs)`` gets a chunk of the jobs table (`jobs.expand`) and returns one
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
    pid, n_proc = check_worker(process_id, num_processes)
    if dry_run:
        return _dry_run(spec, out, chunk_size, seconds_per_rollout, pid, n_proc)

    with lock.hold(out, pid, n_proc):  # held until the results are written
        return _run_and_finalize(spec, out, run_chunk, chunk_size, progress, meta, command,
                                 pid, n_proc, finalize_when_complete, t0)  # fmt: skip


def _run_and_finalize(spec, out, run_chunk, chunk_size, progress, meta, command, pid, n_proc,
                      finalize_when_complete, t0):  # fmt: skip
    """`run_sweep` past the dry run, with the folder's lock held."""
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
    from mjx_landing.analysis import stats

    out = Path(out_dir)
    stored, spec = store.stored_spec(out)
    store.check_engine(out, stored, spec)
    c = check_chunk_size(stored.get("chunk_size"))
    jobs = expand(spec, chunk_size=c)
    table, n_chunks, compute_s = store.collect_shards(out, spec, jobs)
    df = table.to_pandas()
    if not np.array_equal(df["job"].to_numpy(), jobs["job"].to_numpy()):
        raise ChunkResultError(f"the shards in {out} do not hold each job exactly once.")
    stats.validate_results(df, strict=True)
    store.write_results(out, table)

    run = store.read_run_json(out)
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
            "n_chunks": n_chunks,
            "chunk_size": c,
            "compute_s": round(compute_s, 3),
            "seconds_per_rollout": compute_s / n if n else None,
            "results": "results.parquet",
            "finished_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        }
    )
    run.update(dict(run_info or {}))
    store.write_run_json(out, run)
    return store.read_results(out)
