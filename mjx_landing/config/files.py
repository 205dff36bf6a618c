"""Reading configuration files and writing result files: TOML in, JSON and text out.

Every result file is written atomically (a temporary file beside it, flushed, then
renamed over it), so an interrupted run leaves either the old file or the new one.
"""

from __future__ import annotations

import json
import math
import os
import platform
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


def atomic_write(path: Path, write: Callable[[IO[bytes]], Any]) -> None:
    """Write through ``write(fileobj)`` to a temp file beside ``path``, fsync, replace."""
    path = Path(path)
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
    fsync_dir(path.parent)


def write_text(path: Path, text: str) -> Path:
    """Write a UTF-8 text file atomically; returns its path."""
    atomic_write(Path(path), lambda f: f.write(text.encode("utf-8")))
    return Path(path)


def write_json(path: Path, obj: Any, *, strict: bool = False) -> Path:
    """Write ``obj`` as indented JSON atomically. ``strict``: non-finite floats become
    null (for tools that reject NaN); otherwise they are written as NaN/Infinity."""
    if strict:
        obj = finite_or_none(obj)
    text = json.dumps(obj, indent=2, default=json_default, allow_nan=not strict) + "\n"
    return write_text(path, text)
