"""Worker processes: the chunks of one sweep split over processes or hosts.

Sweep chunks are independent: :func:`run_sweep_worker` runs the chunks
``i % num_processes == process_id`` of a sweep into a shared output folder
(`engine.run_chunks`) and, once every worker is done, process 0 finalizes the results.
The workers meet through ``jax.distributed`` (coordinator address, process count and
id): at the start (process 0 creates the folder), after the chunks (each worker reports
how it went) and after the results are written. Without a coordinator the workers run
independently and the last one to finish finalizes. See ``docs/cluster.md``.

JAX is imported inside the functions, so the command line can validate the cluster
options (:func:`cluster_error`) before anything heavy is imported.
"""

from __future__ import annotations

import json
import re
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mjx_landing.errors import MjxLandingError

__all__ = ["Cluster", "ClusterError", "cluster_error", "init_distributed", "run_sweep_worker"]

#: How long a worker waits for all workers to join the coordinator, in seconds.
INIT_TIMEOUT_S = 300
#: How long a worker waits at a meeting point for the others (the longest a worker's
#: share of a sweep may take beyond the fastest one's), in seconds.
DEFAULT_BARRIER_TIMEOUT_S = 7 * 24 * 3600

# --------------------------------------------------------------------------- processes


class ClusterError(MjxLandingError, RuntimeError):
    """A worker of a multi-process sweep failed; the message says which and what to do."""


_HOSTPORT_RE = re.compile(r"^(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")


@dataclass(frozen=True)
class Cluster:
    """Where this process stands among the sweep's workers."""

    num_processes: int = 1
    process_id: int = 0
    coordinator: str | None = None
    """``HOST:PORT`` of process 0's coordination service (every worker gives the same);
    None: the workers run independently, without jax.distributed (see
    :func:`run_sweep_worker`)."""

    @property
    def distributed(self) -> bool:
        """Several workers meeting through jax.distributed."""
        return self.num_processes > 1 and bool(self.coordinator)


def cluster_error(c: Cluster) -> str | None:
    """A sentence saying what is wrong with the cluster options, or None (no JAX import)."""
    n, i = c.num_processes, c.process_id
    if not isinstance(n, int) or n < 1:
        return f"--num-processes must be an integer >= 1, got {n!r}."
    if not isinstance(i, int) or not 0 <= i < n:
        return f"--process-id must be within 0..{n - 1} (--num-processes {n}), got {i!r}."
    if c.coordinator is not None:
        if n == 1:
            return "--coordinator is only for --num-processes > 1."
        m = _HOSTPORT_RE.match(c.coordinator)
        if not m or not 1 <= int(m.group(2)) <= 65535:
            return f"--coordinator must be HOST:PORT (e.g. node0:8476), got {c.coordinator!r}."
    return None


def init_distributed(c: Cluster, **kw: Any) -> None:
    """``jax.distributed.initialize`` for workers with a coordinator (nothing otherwise,
    nor when it is already initialized). Call it before anything touches a JAX device.
    ``kw``: further arguments of ``jax.distributed.initialize`` (e.g.
    ``heartbeat_timeout_seconds``)."""
    if not c.distributed:
        return
    import jax

    if jax.distributed.is_initialized():
        return
    err = cluster_error(c)
    if err:
        raise ValueError(err)
    # JAX's coordination service has no authentication. By default it listens on every
    # interface; bind it to the address the workers were given (loopback for a cluster
    # on one host), so it is reachable only where the workers reach it.
    kw.setdefault("coordinator_bind_address", c.coordinator)
    kw.setdefault("initialization_timeout", INIT_TIMEOUT_S)
    try:
        jax.distributed.initialize(
            coordinator_address=c.coordinator,
            num_processes=c.num_processes,
            process_id=c.process_id,
            **kw,
        )
    except Exception as e:  # JAX's runtime error: one sentence says what to check
        raise ClusterError(
            f"worker {c.process_id} of {c.num_processes} could not join the coordinator at "
            f"{c.coordinator} within {kw['initialization_timeout']} s ({type(e).__name__}); "
            "start every worker with the same --coordinator and --num-processes, and a "
            "distinct --process-id."
        ) from None


def _client():
    import jax
    from jax._src import distributed as _dist

    if not jax.distributed.is_initialized() or _dist.global_state.client is None:
        raise ClusterError(
            "jax.distributed is not initialized; call workers.init_distributed first."
        )
    return _dist.global_state.client


class _Meeting:
    """Named meeting points of all workers through the jax.distributed coordinator: each
    worker posts how its part went, waits for the others, and reads every report."""

    def __init__(self, c: Cluster, timeout_s: float, tag: str):
        self.c = c
        self.client = _client()
        self.timeout_ms = int(timeout_s * 1000)
        self.tag = tag

    def meet(self, step: str, fn: Callable[[], Any] | None) -> tuple[Any, list[dict]]:
        """Run ``fn`` here (None: nothing to do), post its outcome, wait for everyone.

        Returns (fn's value, every worker's report). An exception of ``fn`` is posted
        rather than raised, so the others do not hang; after the meeting every worker
        raises :class:`ClusterError` if any worker failed. KeyboardInterrupt is not
        caught: the process ends, and jax.distributed then stops the others.
        """
        value, report = None, {"ok": True}
        if fn is not None:
            try:
                value = fn()
            except Exception as e:  # posted, then re-raised on every worker below
                report = {"ok": False, "error": f"{type(e).__name__}: {e}"}
                print(f"worker {self.c.process_id}: {step} failed: {e}", file=sys.stderr)
            else:
                if isinstance(value, Mapping):
                    report["info"] = dict(value)
        key = f"{self.tag}/{step}"
        self.client.key_value_set(
            f"{key}/{self.c.process_id}", json.dumps(report, default=str), allow_overwrite=True
        )
        self.client.wait_at_barrier(key, self.timeout_ms)
        reports = [
            json.loads(self.client.blocking_key_value_get(f"{key}/{j}", self.timeout_ms))
            for j in range(self.c.num_processes)
        ]
        bad = [(j, r) for j, r in enumerate(reports) if not r["ok"]]
        if bad:
            lines = "; ".join(f"worker {j}: {r['error']}" for j, r in bad)
            raise ClusterError(
                f"{step} failed on {len(bad)} of {self.c.num_processes} worker(s) ({lines}); "
                "finished chunks are saved: fix the cause and run the same commands again "
                "to resume."
            )
        return value, reports


def run_sweep_worker(
    spec: Any,
    out_dir: str | Path,
    run_chunk: Callable,
    cluster: Cluster,
    *,
    chunk_size: int | None = None,
    progress: bool = True,
    meta: Mapping[str, Any] | None = None,
    command: str | None = None,
    finish: Callable[[Any], Any] | None = None,
    barrier_timeout_s: float = DEFAULT_BARRIER_TIMEOUT_S,
):
    """This worker's share of a sweep run by ``cluster.num_processes`` worker processes.

    Worker ``cluster.process_id`` runs (or resumes) chunks ``i % num_processes ==
    process_id`` into ``out_dir`` (shared by every worker: a network file system for
    several hosts). When every worker is done, process 0 writes ``results.parquet`` and
    ``run.json`` (`engine.finalize`) and calls ``finish(results)`` (e.g. the report);
    it returns the results table, the other workers return None.

    Without a coordinator (``cluster.coordinator`` None) there is no meeting: each
    worker runs its chunks (``engine.run_sweep(..., process_id, num_processes)``) and the
    one that finds every chunk done when it ends finalizes and calls ``finish`` (if two
    end at once, both write the same results); the others return None. A single process
    (``num_processes == 1``) is plain `engine.run_sweep` plus ``finish``.

    Needs ``init_distributed(cluster)`` first when there is a coordinator. Raises
    :class:`ClusterError` on every worker when any worker failed (the shards that were
    finished stay; rerun every worker with the same command to complete the sweep).
    """
    from mjx_landing.campaign import engine, store

    t0 = time.perf_counter()
    if not cluster.distributed:
        df = engine.run_sweep(
            spec, out_dir, run_chunk, chunk_size=chunk_size, progress=progress, meta=meta,
            command=command, process_id=cluster.process_id,
            num_processes=cluster.num_processes,
        )  # fmt: skip
        if df is not None and finish is not None:
            finish(df)
        return df

    import jax

    if jax.process_count() != cluster.num_processes or jax.process_index() != cluster.process_id:
        raise ClusterError(
            f"jax.distributed runs process {jax.process_index()} of {jax.process_count()}, "
            f"not {cluster.process_id} of {cluster.num_processes}; call init_distributed."
        )
    out = Path(out_dir)
    pid, n = cluster.process_id, cluster.num_processes
    m = _Meeting(cluster, barrier_timeout_s, f"mjx_landing/sweep/{spec.fingerprint}")

    # 1. Process 0 creates (or checks) the folder, so every worker resumes the same one.
    m.meet("prepare", (lambda: store.prepare_sweep(spec, out, chunk_size)) if pid == 0 else None)

    # 2. Every worker runs its chunks.
    _, reports = m.meet(
        "chunks",
        lambda: engine.run_chunks(
            spec,
            out,
            run_chunk,
            chunk_size=chunk_size,
            progress=progress,
            command=command,
            process_id=pid,
            num_processes=n,
        ),  # fmt: skip
    )

    # 3. Process 0 finalizes; the others wait, so all end together and know the outcome.
    def final():
        infos = [r.get("info", {}) for r in reports]
        run_info = {
            "num_processes": n,
            "resumed_chunks": sum(i.get("resumed_chunks", 0) for i in infos),
            "computed_chunks": sum(i.get("computed_chunks", 0) for i in infos),
            "elapsed_s": round(time.perf_counter() - t0, 3),
            "workers": [
                {k: i.get(k) for k in ("process_id", "computed_chunks", "resumed_chunks",
                                       "compute_s", "elapsed_s", "host")}
                for i in infos
            ],
        }  # fmt: skip
        df = engine.finalize(out, meta, run_info=run_info)
        if finish is not None:
            finish(df)
        return df

    if pid == 0:
        df, _ = m.meet("finalize", final)
        return df
    m.meet("finalize", None)
    return None
