"""What exists: the terrain presets, sweeps and gain sets that ship with the package.

Each list is read from the shipped data folders (`config.paths`), so a preset or sweep
added there is listed without code changes. numpy-free and JAX-free.
"""

from __future__ import annotations

import tomllib

from mjx_landing.config import paths
from mjx_landing.config.gains import list_gain_sets

__all__ = ["list_doe_configs", "list_gain_sets", "list_sweeps", "list_terrains"]


def list_terrains() -> list[str]:
    """Names of the terrain presets (``terrains/NAME.toml``), for ``terrain = NAME``."""
    return sorted(p.stem for p in paths.terrains_dir().glob("*.toml"))


def _tables(kind: str) -> dict[str, dict]:
    out = {}
    for p in sorted(paths.data_dir(kind).glob("*.toml")):
        try:
            out[p.stem] = tomllib.loads(p.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            out[p.stem] = {}
    return out


def list_sweeps() -> list[str]:
    """Names of the sweep files (``sweeps/NAME.toml`` with ``experiments``), for
    ``mjx-landing sweep NAME`` and `mjx_landing.load_sweep`."""
    return [name for name, t in _tables("sweeps").items() if "experiments" in t]


def list_doe_configs() -> list[str]:
    """Names of the design-of-experiments configs in ``sweeps/`` (``mjx-landing doe
    --config NAME``): the files there that are not sweeps."""
    return [name for name, t in _tables("sweeps").items() if "experiments" not in t]
