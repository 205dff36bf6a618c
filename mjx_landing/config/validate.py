"""Checks shared by every reader of user input (sweep files, DOE and tuning configs,
terrain presets, command-line values). Each returns a bool or raises `InvalidConfig`
with one sentence; none imports JAX."""

from __future__ import annotations

import math
import numbers
import re
from typing import Any

from mjx_landing.errors import InvalidConfig

#: Labels that end up in file names and result tables: letters, digits and _ . + -.
NAME_RE = re.compile(r"^[A-Za-z0-9_.+-]+$")


def is_int(v: Any) -> bool:
    """An integer that is not a bool (TOML and JSON give both)."""
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def is_number(v: Any) -> bool:
    """A real number that is not a bool (may be inf or nan)."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def is_finite(v: Any) -> bool:
    """A finite real number that is not a bool."""
    return is_number(v) and math.isfinite(v)


def is_name(v: Any) -> bool:
    """A label of letters, digits and _ . + - (see `NAME_RE`)."""
    return isinstance(v, str) and bool(NAME_RE.match(v))


def require(ok: bool, message: str) -> None:
    """Raise `InvalidConfig(message)` unless ``ok``."""
    if not ok:
        raise InvalidConfig(message)
