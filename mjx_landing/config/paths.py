"""Where the data the package ships lives: the model, the terrain presets, the sweeps.

The three folders stay at the top of the repository (``models/``, ``terrains/``,
``sweeps/``) and are installed inside the package as ``mjx_landing/_data/<kind>``; in a
source checkout that is not installed they are read from the repository itself.
"""

from __future__ import annotations

from functools import cache
from importlib import resources
from pathlib import Path

KINDS = ("models", "terrains", "sweeps")


@cache
def data_dir(kind: str) -> Path:
    """The folder of one kind of shipped data (``models``, ``terrains`` or ``sweeps``)."""
    if kind not in KINDS:
        raise ValueError(f"unknown data kind {kind!r}; use one of {', '.join(KINDS)}.")
    try:
        installed = Path(str(resources.files("mjx_landing") / "_data" / kind))
    except (ModuleNotFoundError, TypeError):  # pragma: no cover - zip imports
        installed = None
    if installed is not None and installed.is_dir():
        return installed
    return Path(__file__).resolve().parents[2] / kind


def is_path_ref(ref: str | Path) -> bool:
    """Whether a reference to a preset or sweep is a file path (``.toml``, a folder in
    it) rather than the name of a shipped one."""
    s = str(ref)
    return isinstance(ref, Path) or s.endswith(".toml") or "/" in s or "\\" in s


def preset_file(ref: str | Path) -> Path:
    """The file of a terrain preset reference: a path as given, or ``terrains/NAME.toml``
    for a shipped preset's name."""
    return Path(ref) if is_path_ref(ref) else terrains_dir() / f"{ref}.toml"


def sweep_file(ref: str | Path) -> Path:
    """The file of a sweep (or DOE config) reference: a path as given, or
    ``sweeps/NAME.toml`` for a shipped one's name."""
    return Path(ref) if is_path_ref(ref) else sweeps_dir() / f"{ref}.toml"


def models_dir() -> Path:
    return data_dir("models")


def terrains_dir() -> Path:
    return data_dir("terrains")


def sweeps_dir() -> Path:
    return data_dir("sweeps")
