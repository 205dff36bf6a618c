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


def models_dir() -> Path:
    return data_dir("models")


def terrains_dir() -> Path:
    return data_dir("terrains")


def sweeps_dir() -> Path:
    return data_dir("sweeps")
