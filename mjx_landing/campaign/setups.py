"""Named setups: what the paper leaves unspecified, chosen once and named.

A setup is a TOML file in ``sweeps/setups/`` (or any path) with ``name``, ``description``
and the tables ``[controller]`` (`wbc.WBCConfig` fields) and ``[physics]``; it is the base
under a sweep: the sweep file's own tables and then command-line options override its
values. ``default`` is the controller as built (a compliant swing foot: eq. (4) with K_p
600 /s^2, K_v 50 /s); ``paper`` sets the swing-foot bandwidth by the calibration rule of
`analysis.calibration` (its file says where its value comes from).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mjx_landing.campaign import settings
from mjx_landing.config import paths
from mjx_landing.config.files import read_toml
from mjx_landing.config.validate import is_name
from mjx_landing.errors import InvalidConfig

__all__ = ["DEFAULT_SETUP", "Setup", "list_setups", "load_setup", "setups_dir"]

DEFAULT_SETUP = "default"
_KEYS = ("name", "description", "controller", "physics")


@dataclass(frozen=True)
class Setup:
    """A validated setup: its name and the (field, value) pairs it sets."""

    name: str
    description: str = ""
    controller: dict[str, Any] = field(default_factory=dict)
    physics: dict[str, Any] = field(default_factory=dict)
    source: str = "<default>"

    def under(self, sweep: Mapping[str, Any]) -> dict[str, Any]:
        """A sweep definition (raw TOML fields) with this setup as its base: the sweep's
        own ``[controller]`` and ``[physics]`` values win over the setup's."""
        d = dict(sweep)
        for key in ("controller", "physics"):
            base = getattr(self, key)
            own = d.get(key, {})
            if base and isinstance(own, Mapping):
                d[key] = {**base, **own}
        return d


def setups_dir() -> Path:
    return paths.sweeps_dir() / "setups"


def list_setups() -> list[str]:
    """Names of the shipped setups, sorted."""
    return sorted(p.stem for p in setups_dir().glob("*.toml"))


def load_setup(ref: str | Path | None) -> Setup:
    """A setup by shipped name (``"paper"``) or file path; None or ``"default"`` is the
    controller as built. `InvalidConfig` names the file and the field to fix."""
    if ref is None or str(ref) == DEFAULT_SETUP:
        return Setup(DEFAULT_SETUP)
    path = Path(ref) if paths.is_path_ref(ref) else setups_dir() / f"{ref}.toml"
    if not path.is_file():
        known = ", ".join(sorted({DEFAULT_SETUP, *list_setups()}))
        raise InvalidConfig(
            f"Setup {str(ref)!r} not found: there is no file {path}; use one of {known} or "
            "the path of a setup .toml file."
        )
    data = read_toml(path, "Setup file")
    src = f"Setup file {path}"
    unknown = sorted(set(data) - set(_KEYS))
    if unknown:
        raise InvalidConfig(
            f"{src}: unknown key(s) {', '.join(unknown)}; allowed keys are {', '.join(_KEYS)}."
        )
    name = data.get("name", path.stem)
    if not is_name(name):
        raise InvalidConfig(f"{src}: field 'name' must be a label, got {name!r}.")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise InvalidConfig(f"{src}: field 'description' must be a string.")
    controller = dict(settings.parse_controller(data.get("controller", {}), src))
    physics = dict(settings.parse_physics(data.get("physics", {}), src))
    return Setup(name, description, controller, physics, str(path))
