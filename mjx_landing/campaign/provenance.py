"""What a sweep's ``run.json`` records about the code and the machine that ran it."""

from __future__ import annotations

import functools
import platform
import subprocess
from collections.abc import Iterable, Sequence
from importlib import metadata
from pathlib import Path

__all__ = ["PACKAGE_ROOT", "code_version", "environment_meta", "git_commit"]

#: Repository root (for the git commit of a source checkout).
PACKAGE_ROOT = Path(__file__).resolve().parents[2]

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


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


@functools.cache
def code_version() -> str:
    """``mjx-landing VERSION`` and, in a git checkout, its commit (``+g1a2b3c4``)."""
    from mjx_landing import __version__

    commit = git_commit()
    return f"mjx-landing {__version__}" + (f"+g{commit}" if commit != "unknown" else "")


def environment_meta(dists: Iterable[str] | None = None) -> dict[str, str]:
    """Python, platform and package versions (read from metadata, nothing imported)."""
    names: Sequence[str] = _ENV_DISTS if dists is None else tuple(dists)
    env = {"python": platform.python_version(), "platform": platform.platform()}
    env.update({d: _version(d) for d in names})
    return env
