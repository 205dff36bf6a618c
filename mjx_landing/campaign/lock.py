"""One writer per result folder: an exclusive lock held while a run writes into it.

Each worker holds ``.mjx-landing.P-of-N.lock`` (P its id, N the worker count; a single
run is 0 of 1) with `fcntl.flock`, which the operating system releases when the process
ends, however it ends: a killed run leaves no lock behind. A second run on the same
folder, or a second worker with the same id, finds the lock held and stops at once with
one sentence naming the holder. Workers of one cluster share the folder by design, each
with its own id; a live worker of another layout (another N) is refused, since the
chunks of the two layouts would overlap.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import platform
import re
import sys
import time
from collections.abc import Iterator
from pathlib import Path

from mjx_landing.config import files
from mjx_landing.errors import InvalidConfig

__all__ = ["LOCK_RE", "FolderBusy", "hold", "lock_path"]

LOCK_RE = re.compile(r"^\.mjx-landing\.(\d+)-of-(\d+)\.lock$")

_held: dict[Path, int] = {}  # lock file -> fd, for this process (re-entrant holds)


class FolderBusy(InvalidConfig):
    """Another run (or a worker with the same id or another layout) writes the folder."""


def lock_path(out: Path, process_id: int = 0, num_processes: int = 1) -> Path:
    return Path(out) / f".mjx-landing.{process_id}-of-{num_processes}.lock"


def _holder(path: Path) -> str:
    try:
        d = json.loads(path.read_text(encoding="utf-8") or "{}")
    except (OSError, ValueError):
        d = {}
    if not d:
        return "another process"
    since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(d.get("since", 0)))
    return f"process {d.get('pid')} on {d.get('host')} (since {since}: {d.get('command', '?')})"


def _try_lock(path: Path) -> int | None:
    """An fd holding ``path`` exclusively, or None if another process holds it."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    return fd


def _other_layouts(out: Path, num_processes: int) -> list[tuple[Path, str]]:
    """Live lock holders of another worker count in ``out``."""
    live = []
    for p in sorted(out.glob(".mjx-landing.*.lock")):
        m = LOCK_RE.match(p.name)
        if not m or int(m.group(2)) == num_processes or p in _held:
            continue
        fd = _try_lock(p)
        if fd is None:
            live.append((p, f"worker {m.group(1)} of {m.group(2)}: {_holder(p)}"))
        else:  # a stale file of a finished run
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)
    return live


@contextlib.contextmanager
def hold(out: str | Path, process_id: int = 0, num_processes: int = 1) -> Iterator[Path]:
    """Hold the folder's lock of worker ``process_id`` of ``num_processes`` (re-entrant
    within a process); `FolderBusy` if another process holds it or a worker of another
    layout is alive."""
    out = Path(out)
    path = lock_path(out, process_id, num_processes)
    if path in _held:
        yield path
        return
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd = _try_lock(path)
    except OSError as e:
        raise InvalidConfig(
            f"cannot write into the output folder {out} ({e.strerror}); check its "
            "permissions or give another --out."
        ) from None
    if fd is None:
        who = "a worker with the same --process-id" if num_processes > 1 else "another run"
        raise FolderBusy(
            f"{out} is being written by {who}: {_holder(path)}; wait for it to finish or "
            "give another --out."
        )
    try:
        others = _other_layouts(out, num_processes)
        if others:
            raise FolderBusy(
                f"{out} is being written by {others[0][1]}, a layout of other worker "
                f"counts than --num-processes {num_processes}; every worker of a folder "
                "must use the same --num-processes."
            )
        info = {"pid": os.getpid(), "host": platform.node(), "since": time.time(),
                "command": " ".join(sys.argv)}  # fmt: skip
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps(info).encode("utf-8"))
        _held[path] = fd
        # what killed runs of this host left half-written (the lock says none is running)
        for folder in (out, out / "shards"):
            files.remove_orphan_temps(folder)
        yield path
    finally:
        _held.pop(path, None)
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)
