"""The resumable result store of a sweep: one output folder, written chunk by chunk.

- ``sweep.json``: ``{"format", "engine_version", "fingerprint", "name", "chunk_size",
  "n_rollouts", "n_chunks", "created_utc", "source", "spec"}``; the fingerprint is a hash
  of the canonical spec JSON (without ``description``, ``chunk_size`` and
  ``mix_experiments``) and the engine version. A folder holding another fingerprint is
  refused; the same one resumes (with the chunk size and ``mix_experiments`` stored here,
  as the job order depends on them, unless no shard is saved yet: then this run's).
- ``shards/chunk_{i:05d}.parquet``: the job columns plus the metrics of chunk ``i``,
  sorted by job, written atomically; its schema metadata ``mjx_landing.shard`` records
  the fingerprint, chunk index, row count and the seconds the chunk took (and the
  ``process_id`` of the worker that wrote it, with several workers).
- ``results.parquet``: every shard, sorted by job (results-table contract of
  :mod:`mjx_landing.analysis.stats` plus the job columns).
- ``run.json``: what the run was (the caller's meta, the engine's counts, environment).

Every file is written through a temporary file named with host and pid, so workers on
several hosts sharing the folder never clash.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from mjx_landing.campaign.jobs import check_chunk_size, chunk_bounds, expand
from mjx_landing.campaign.spec import ENGINE_VERSION, SweepSpec
from mjx_landing.config.files import atomic_write, json_default, write_json
from mjx_landing.errors import InvalidConfig

__all__ = [
    "FORMAT",
    "Layout",
    "Audit",
    "audit",
    "check_engine",
    "collect_shards",
    "has_shards",
    "missing_chunks",
    "prepare_sweep",
    "read_results",
    "read_run_json",
    "read_shard",
    "read_sweep_json",
    "resolve",
    "saved_chunks",
    "shard_path",
    "shard_present",
    "stored_spec",
    "table_hash",
    "what_changed",
    "write_results",
    "write_run_json",
    "write_shard",
    "write_sweep_json",
]

#: The ``format`` of a ``sweep.json``.
FORMAT = "mjx-landing-sweep"
_SHARD_KEY = b"mjx_landing.shard"


class Layout(NamedTuple):
    """How a sweep lies in its folder: what :func:`resolve` found and decided."""

    stored: dict | None
    """The folder's ``sweep.json``, or None where it has none (or no shard yet)."""
    chunk_size: int
    jobs: pd.DataFrame
    bounds: list[tuple[int, int]]
    """``(start, stop)`` rows of each chunk of ``jobs``."""


# --------------------------------------------------------------------------- sweep.json


def read_sweep_json(out: Path) -> dict | None:
    """The ``sweep.json`` of folder ``out``, None where there is none; `InvalidConfig`
    when it is unreadable or not a sweep record."""
    p = Path(out) / "sweep.json"
    if not p.exists():
        return None
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise ValueError("not a sweep.json")
        return d
    except (OSError, ValueError) as e:
        raise InvalidConfig(
            f"{p} is unreadable or not a sweep record ({e}); use another --out or delete it."
        ) from None


def write_sweep_json(out: Path, spec: SweepSpec, chunk_size: int, n_rollouts: int, n_chunks: int):
    """Create ``out/shards`` and write ``out/sweep.json`` for ``spec``."""
    (out / "shards").mkdir(parents=True, exist_ok=True)
    write_json(
        out / "sweep.json",
        {
            "format": FORMAT,
            "engine_version": ENGINE_VERSION,
            "fingerprint": spec.fingerprint,
            "name": spec.name,
            "chunk_size": chunk_size,
            "n_rollouts": n_rollouts,
            "n_chunks": n_chunks,
            "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            "source": spec.source,
            "spec": spec.to_dict(),
            "inputs": spec.inputs,
        },
    )


def stored_spec(out: Path) -> tuple[dict, SweepSpec]:
    """The folder's ``sweep.json`` and the spec it records; `InvalidConfig` where it has
    none."""
    stored = read_sweep_json(out) if out.is_dir() else None
    if stored is None:
        raise InvalidConfig(f"{out} holds no sweep.json; run the sweep into it first.")
    spec = SweepSpec.from_dict(stored.get("spec", {}), source=str(out / "sweep.json"))
    return stored, spec


def check_engine(out: Path, stored: Mapping, spec: SweepSpec) -> None:
    """`InvalidConfig` unless the recorded fingerprint is what this engine computes for the
    recorded spec (a folder of another engine version is not finalized)."""
    if spec.fingerprint != stored.get("fingerprint"):
        raise InvalidConfig(
            f"{out / 'sweep.json'} does not match this engine (version {ENGINE_VERSION}, "
            f"recorded {stored.get('engine_version')}); rerun the sweep into another --out."
        )


def _check_out_dir(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise InvalidConfig(f"output {out} exists and is not a directory; use another --out.")


def what_changed(stored: Mapping, spec: SweepSpec) -> list[str]:
    """What differs between a folder's ``sweep.json`` and ``spec``: engine version, spec
    fields, input files (names only)."""
    changed = []
    if stored.get("engine_version") != ENGINE_VERSION:
        changed.append(f"engine version {stored.get('engine_version')} -> {ENGINE_VERSION}")
    old, new = dict(stored.get("spec") or {}), spec.to_dict()
    for k in ("description", "chunk_size", "mix_experiments"):  # not part of the fingerprint
        old.pop(k, None)
        new.pop(k, None)
    changed += [f"field {k!r}" for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)]
    old_in, new_in = dict(stored.get("inputs") or {}), spec.inputs
    changed += [f"the content of {k}" for k in sorted(set(old_in) | set(new_in))
                if k in old_in and old_in.get(k) != new_in.get(k)]  # fmt: skip
    return changed


def _refuse_other_sweep(out: Path, stored: dict | None, spec: SweepSpec) -> None:
    if stored is not None and stored.get("fingerprint") != spec.fingerprint:
        what = what_changed(stored, spec)
        raise InvalidConfig(
            f"{out} holds the results of a different sweep (name {stored.get('name')!r}; "
            f"changed: {', '.join(what) or 'the fingerprint'}); use another --out or "
            "delete it."
        )


def resolve(spec: SweepSpec, out: Path, chunk_size: int | None) -> Layout:
    """The layout of ``spec`` in folder ``out``: a folder of another sweep is refused; one
    with saved shards keeps its chunk size and experiment mixing (the job order depends on
    them; a note says so where they differ from this call's); otherwise ``chunk_size``
    (default ``spec.chunk_size``)."""
    _check_out_dir(out)
    stored = read_sweep_json(out)
    _refuse_other_sweep(out, stored, spec)
    c = check_chunk_size(spec.chunk_size if chunk_size is None else chunk_size)
    if not has_shards(out):
        # Nothing computed yet (e.g. the first chunk ran out of device memory): no job
        # order to keep, so this call's chunk size and mixing start the folder afresh.
        stored = None
    if stored is not None and stored.get("chunk_size") != c:
        old = check_chunk_size(stored.get("chunk_size"))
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
    return Layout(stored, c, jobs, chunk_bounds(jobs))


def prepare_sweep(spec: SweepSpec, out_dir: str | Path, chunk_size: int | None = None) -> dict:
    """Create ``out_dir`` with its ``sweep.json`` (or check the one there belongs to
    ``spec``) without running anything; returns ``{"chunk_size", "n_chunks",
    "n_rollouts"}``. Workers of a multi-process sweep call it once (process 0) before
    any of them runs chunks, so all resume the same folder with the same chunk size."""
    out = Path(out_dir)
    lay = resolve(spec, out, chunk_size)
    if lay.stored is None:
        write_sweep_json(out, spec, lay.chunk_size, len(lay.jobs), len(lay.bounds))
    (out / "shards").mkdir(parents=True, exist_ok=True)
    return {"chunk_size": lay.chunk_size, "n_chunks": len(lay.bounds), "n_rollouts": len(lay.jobs)}


# --------------------------------------------------------------------------- shards


def has_shards(out: Path) -> bool:
    """Whether any chunk of the sweep in ``out`` has been saved."""
    return any((Path(out) / "shards").glob("chunk_*.parquet"))


def shard_path(out: Path, i: int) -> Path:
    return out / "shards" / f"chunk_{i:05d}.parquet"


def table_hash(table) -> str:
    """sha256 of an Arrow table's rows (pandas' per-row hashes of its values, in order,
    and the column names): equal for equal data however Arrow lays out its buffers."""
    df = table.to_pandas()
    rows = pd.util.hash_pandas_object(df, index=False).to_numpy()
    h = hashlib.sha256("\x1f".join(map(str, df.columns)).encode("utf-8"))
    h.update(rows.tobytes())
    return h.hexdigest()


def write_shard(path: Path, df: pd.DataFrame, info: Mapping[str, Any]) -> None:
    """Write a chunk's rows atomically, ``info`` and the hash of the rows in the schema
    metadata, with parquet page checksums: a damaged shard is detected, not read."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    md = dict(table.schema.metadata or {})
    info = {**dict(info), "sha256": table_hash(table)}
    md[_SHARD_KEY] = json.dumps(info, default=json_default).encode("utf-8")
    table = table.replace_schema_metadata(md)
    atomic_write(path, lambda f: pq.write_table(table, f, write_page_checksum=True))


def read_shard(path: Path, fingerprint: str, chunk: int, job_ids: np.ndarray):
    """The shard's Arrow table and info if it is complete and belongs here, else None."""
    import pyarrow.parquet as pq

    if not path.is_file():
        return None
    try:
        table = pq.read_table(path, page_checksum_verification=True)
        info = json.loads((table.schema.metadata or {})[_SHARD_KEY])
        jobs = np.asarray(table.column("job").to_numpy(), dtype=np.int64)
        if info.get("sha256") != table_hash(table):
            return None  # damaged on disk: recomputed
    except Exception:  # any unreadable or partial shard is recomputed
        return None
    if info.get("fingerprint") != fingerprint or info.get("chunk") != chunk:
        return None
    if jobs.shape != job_ids.shape or not np.array_equal(np.sort(jobs), job_ids):
        return None
    return table, info


def shard_present(path: Path, fingerprint: str, chunk: int, n_rows: int) -> bool:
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


def saved_chunks(out: Path, spec: SweepSpec, lay: Layout, chunks) -> set[int]:
    """Those of ``chunks`` whose shard in ``out`` is complete and of ``spec``."""
    if not out.is_dir():
        return set()
    fp = spec.fingerprint
    job_ids = lay.jobs["job"].to_numpy()
    done = set()
    for i in chunks:
        a, b = lay.bounds[i]
        if read_shard(shard_path(out, i), fp, i, job_ids[a:b]) is not None:
            done.add(i)
    return done


def missing_chunks(out_dir: str | Path) -> list[int]:
    """Chunk indices of the sweep in ``out_dir`` that have no shard yet (from the
    shards' metadata; `engine.finalize` checks the rows themselves)."""
    out = Path(out_dir)
    stored, spec = stored_spec(out)
    jobs = expand(spec, chunk_size=check_chunk_size(stored.get("chunk_size")))
    return [
        i
        for i, (a, b) in enumerate(chunk_bounds(jobs))
        if not shard_present(shard_path(out, i), spec.fingerprint, i, b - a)
    ]


def collect_shards(out: Path, spec: SweepSpec, jobs: pd.DataFrame):
    """Every chunk's shard as one Arrow table sorted by job, with the number of chunks and
    the seconds they took; `InvalidConfig` naming the first missing or unreadable one."""
    import pyarrow as pa

    job_ids = jobs["job"].to_numpy()
    tables, missing, compute_s = [], [], 0.0
    for i, (a, b) in enumerate(chunk_bounds(jobs)):
        got = read_shard(shard_path(out, i), spec.fingerprint, i, job_ids[a:b])
        if got is None:
            missing.append(i)
            continue
        table, info = got
        compute_s += float(info.get("seconds", 0.0))
        tables.append(table.replace_schema_metadata(None))
    if missing:
        raise InvalidConfig(
            f"{out} is incomplete: {len(missing)} of {len(tables) + len(missing)} chunk(s) are "
            f"missing or unreadable (first: {shard_path(out, missing[0]).name}); run the "
            "sweep command again to compute them."
        )
    table = pa.concat_tables(tables, promote_options="permissive").sort_by("job")
    return table, len(tables), compute_s


class Audit(NamedTuple):
    """What a finished (or partial) folder holds, checked shard by shard."""

    spec: SweepSpec
    stored: dict
    n_chunks: int
    missing: list[int]
    """Chunks without a valid shard of this sweep."""
    foreign: list[str]
    """Files in ``shards/`` that are not a valid shard of this sweep (another sweep's,
    damaged, or no shard at all)."""
    table: Any
    """The valid shards' rows as one Arrow table sorted by job (None if there are none)."""


def audit(out: str | Path) -> Audit:
    """Check a result folder before reporting it: its ``sweep.json``, the fingerprint and
    rows of every shard, completeness, and files that do not belong. `InvalidConfig` for a
    folder that is no sweep folder (a DOE folder, say)."""
    import pyarrow as pa

    out = Path(out)
    if not (out / "sweep.json").is_file():
        if (out / "doe.json").is_file() or (out / "design").is_dir():
            raise InvalidConfig(
                f"{out} is a design-of-experiments folder, not a sweep: its report is "
                "doe.md, which `mjx-landing doe` with the same arguments rebuilds."
            )
        raise InvalidConfig(f"{out} holds no sweep.json; give the output folder of a sweep.")
    stored, spec = stored_spec(out)
    check_engine(out, stored, spec)
    jobs = expand(spec, chunk_size=check_chunk_size(stored.get("chunk_size")))
    bounds = chunk_bounds(jobs)
    job_ids = jobs["job"].to_numpy()
    tables, missing, valid = [], [], set()
    for i, (a, b) in enumerate(bounds):
        got = read_shard(shard_path(out, i), spec.fingerprint, i, job_ids[a:b])
        if got is None:
            missing.append(i)
        else:
            tables.append(got[0].replace_schema_metadata(None))
            valid.add(shard_path(out, i).name)
    shards = out / "shards"
    files = sorted(p.name for p in shards.iterdir()) if shards.is_dir() else []
    foreign = [f for f in files if f not in valid and not f.startswith(".")]
    table = (
        pa.concat_tables(tables, promote_options="permissive").sort_by("job") if tables else None
    )
    return Audit(spec, stored, len(bounds), missing, foreign, table)


# --------------------------------------------------------------------------- results


def write_results(out: Path, table) -> None:
    """Write the Arrow ``table`` as ``out/results.parquet``, atomically."""
    import pyarrow.parquet as pq

    atomic_write(out / "results.parquet", lambda f: pq.write_table(table, f))


def read_results(out: Path) -> pd.DataFrame:
    """The folder's ``results.parquet``."""
    return pd.read_parquet(out / "results.parquet")


def read_run_json(out: Path) -> dict:
    """The folder's ``run.json`` ({} where it has none or it is unreadable)."""
    p = out / "run.json"
    if not p.is_file():
        return {}
    try:
        prev = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return prev if isinstance(prev, dict) else {}


def write_run_json(out: Path, run: Mapping[str, Any]) -> None:
    """Write ``out/run.json`` atomically."""
    write_json(out / "run.json", dict(run))
