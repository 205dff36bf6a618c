"""The controller and physics settings a sweep may change, and their command-line form.

A ``[controller]`` table holds `control.wbc.WBCConfig` fields, a ``[physics]`` table
MJX's constraint-solver caps of `plant.model.HumanoidParams`; both are stored as the
sorted (name, value) pairs that differ from the defaults, so that the same settings give
the same sweep fingerprint. JAX and MuJoCo are imported only where a table is not empty.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

from mjx_landing.config.validate import is_int
from mjx_landing.errors import InvalidConfig

#: Most constraint-solver iterations a sweep may ask for: MuJoCo's own default is 100.
MAX_SOLVER_ITERATIONS = 1000


def _fail(source: str, msg: str) -> InvalidConfig:
    return InvalidConfig(f"{source}: {msg}")


def check_table(raw: Any, src: str, where: str, kind: str, allowed, listed: str = "") -> None:
    """``raw`` must be a table (``kind`` says of what) whose keys are all in ``allowed``
    (``listed`` names them in the error; default: the keys)."""
    if not isinstance(raw, Mapping):
        raise _fail(src, f"field '{where}' must be a table {kind}, got {raw!r}.")
    unknown = sorted(set(raw) - set(allowed))
    if unknown:
        raise _fail(
            src,
            f"field '{where}' has unknown key(s) {', '.join(unknown)}; allowed keys are "
            f"{listed or ', '.join(allowed)}.",
        )


def parse_controller(raw: Any, src: str) -> tuple[tuple[str, Any], ...]:
    """The ``[controller]`` table: `wbc.WBCConfig` fields, checked by WBCConfig itself."""
    if isinstance(raw, Mapping) and not raw:
        return ()
    import dataclasses

    from mjx_landing.control import config as wbc  # WBCConfig, without JAX

    names = [f.name for f in dataclasses.fields(wbc.WBCConfig)]
    listed = "the fields of wbc.WBCConfig: " + ", ".join(names)
    check_table(raw, src, "controller", "of WBCConfig fields", names, listed)
    try:
        cfg = wbc.WBCConfig(**raw)
    except InvalidConfig as e:
        raise _fail(src, f"field 'controller': {e}") from None
    # Only what differs from the defaults: the same controller, the same fingerprint.
    return tuple(sorted(cfg.changed().items()))


def controller_config(fields: Mapping[str, Any], source: str = "<cli>"):
    """`wbc.WBCConfig` with ``fields`` (a ``[controller]`` table), checked as in a sweep."""
    from mjx_landing.control import config as wbc

    return wbc.WBCConfig(**dict(parse_controller(dict(fields), source)))


from mjx_landing.plant.params import PHYSICS_FIELDS, PHYSICS_IMPLS  # noqa: E402  (re-exported)


def parse_physics(raw: Any, src: str) -> tuple[tuple[str, Any], ...]:
    """The ``[physics]`` table: `PHYSICS_FIELDS`, checked by `model.HumanoidParams`."""
    listed = ", ".join(PHYSICS_FIELDS)
    check_table(raw, src, "physics", f"of {listed}", PHYSICS_FIELDS,
                 f"{listed} (MJX's constraint-solver caps and implementation)")  # fmt: skip
    for k, v in raw.items():
        if k == "impl":
            if v not in PHYSICS_IMPLS:
                raise _fail(
                    src, f"field 'physics.impl' must be one of {', '.join(PHYSICS_IMPLS)}, "
                    f"got {v!r}.",
                )  # fmt: skip
            continue
        if not is_int(v) or not 1 <= v <= MAX_SOLVER_ITERATIONS:
            raise _fail(
                src,
                f"field 'physics.{k}' must be an integer within 1..{MAX_SOLVER_ITERATIONS}, "
                f"got {v!r}.",
            )
    if not raw:
        return ()
    from mjx_landing.plant.model import HumanoidParams  # imports MuJoCo: only where it is set

    default = HumanoidParams()
    # Only what differs from the defaults: the same model, the same fingerprint.
    diff = {k: v for k, v in raw.items() if getattr(default, k) != v}
    return tuple(sorted((k, v if k == "impl" else int(v)) for k, v in diff.items()))


def physics_params(fields: Mapping[str, Any] | None = None, source: str = "<cli>"):
    """`model.HumanoidParams` with ``fields`` (a ``[physics]`` table), checked as in a
    sweep."""
    import dataclasses

    from mjx_landing.plant.model import HumanoidParams

    return dataclasses.replace(HumanoidParams(), **dict(parse_physics(dict(fields or {}), source)))


def parse_fields(text: str) -> dict[str, Any]:
    """'qp_iterations=4,qp_split=true,qp_factor=xla' -> {'qp_iterations': 4, 'qp_split':
    True, 'qp_factor': 'xla'}: the command-line form of a table of scalars (ints, floats,
    booleans, and words such as xla for the fields that name a choice)."""
    out: dict[str, Any] = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        key, eq, val = item.partition("=")
        if not eq or not key.strip():
            raise InvalidConfig(
                f"{item!r} is not of the form name=value; write e.g. qp_iterations=4."
            )
        low = val.strip().lower()
        if low in ("true", "false"):
            out[key.strip()] = low == "true"
            continue
        try:
            num = float(val)
        except ValueError:
            if re.fullmatch(r"[A-Za-z][A-Za-z0-9_-]*", val.strip()):
                out[key.strip()] = val.strip()  # a word; the field's check says if it fits
                continue
            raise InvalidConfig(
                f"{item!r}: the value must be a number, true, false or a word, got {val.strip()!r}."
            ) from None
        out[key.strip()] = (
            int(num) if num.is_integer() and "." not in val and "e" not in low else num
        )
    return out
