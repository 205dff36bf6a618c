"""Reading configuration files and writing result files: TOML in, JSON and text out.

Every result file is written atomically (a temporary file beside it, flushed, then
renamed over it), so an interrupted run leaves either the old file or the new one.
"""

from __future__ import annotations

import json
import math
import os
import platform
import re
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np

from mjx_landing.errors import InvalidConfig


def read_toml(path: str | Path, what: str) -> dict:
    """The TOML table in ``path``; `InvalidConfig` naming ``what`` and the file otherwise.

    ``what`` starts the message ("Sweep file", "DOE config", ...); a missing file is the
    caller's to report, as each knows where to look for alternatives.
    """
    import tomllib

    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise InvalidConfig(f"{what} {path} is not valid TOML ({e}); fix its syntax.") from None
    except UnicodeDecodeError:
        raise InvalidConfig(f"{what} {path} is not UTF-8 text; save it as UTF-8.") from None
    except IsADirectoryError:
        raise InvalidConfig(f"{what} {path} is a folder; give the path of a .toml file.") from None
    except OSError as e:
        raise InvalidConfig(
            f"{what} {path} cannot be read ({e.strerror}); check the path and permissions."
        ) from None


def json_default(o: Any) -> Any:
    """`json.dumps` fallback for numpy scalars and arrays, paths and sets."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, set | frozenset | tuple):
        return list(o)
    return str(o)


def finite_or_none(x: Any) -> Any:
    """``x`` with every non-finite float (nested in dicts and lists) replaced by None,
    for JSON that other tools read (strict JSON has no NaN)."""
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: finite_or_none(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [finite_or_none(v) for v in x]
    return x


def fsync_dir(path: Path) -> None:
    """Flush a folder's entries to disk (best effort: not every file system allows it)."""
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


def temp_name(path: Path) -> Path:
    """The temporary file `atomic_write` writes ``path`` through: host and pid in its
    name, since workers on several hosts may share a folder (network file system)."""
    return path.with_name(f".{path.name}.{platform.node()}.{os.getpid()}.tmp")


def atomic_write(path: Path, write: Callable[[IO[bytes]], Any]) -> None:
    """Write through ``write(fileobj)`` to a temp file beside ``path``, fsync, replace.

    Links are never followed: the temp file is created anew (a link planted at its
    predictable name is removed, not written through), and the rename replaces a link at
    ``path`` itself rather than the file it points to."""
    path = Path(path)
    tmp = temp_name(path)
    try:
        if tmp.is_symlink() or tmp.exists():
            tmp.unlink()
        flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
        with os.fdopen(os.open(tmp, flags, 0o644), "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def write_text(path: Path, text: str) -> Path:
    """Write a UTF-8 text file atomically; returns its path."""
    atomic_write(Path(path), lambda f: f.write(text.encode("utf-8")))
    return Path(path)


_TMP_RE = re.compile(r"^\..+\.(?P<pid>\d+)\.tmp$")


def remove_orphan_temps(folder: Path) -> list[Path]:
    """Delete the temp files in ``folder`` left by dead processes of this host (a killed
    run); another host's or a live process's are kept. Returns what was removed."""
    removed = []
    try:
        names = list(Path(folder).iterdir())
    except OSError:
        return removed
    for p in names:
        m = _TMP_RE.match(p.name)
        if not m or not p.name.endswith(f".{platform.node()}.{m.group('pid')}.tmp"):
            continue
        try:
            os.kill(int(m.group("pid")), 0)
            continue  # alive
        except ProcessLookupError:
            pass
        except PermissionError:
            continue  # alive, another user's
        p.unlink(missing_ok=True)
        removed.append(p)
    return removed


def write_json(path: Path, obj: Any, *, strict: bool = False) -> Path:
    """Write ``obj`` as indented JSON atomically. ``strict``: non-finite floats become
    null (for tools that reject NaN); otherwise they are written as NaN/Infinity."""
    if strict:
        obj = finite_or_none(obj)
    text = json.dumps(obj, indent=2, default=json_default, allow_nan=not strict) + "\n"
    return write_text(path, text)
