"""Terrain presets: the TOML files in ``terrains/``, validated into `TerrainPreset`.

Imports neither MuJoCo nor JAX (only the standard library and `mjx_landing.config`), so
that a sweep file's terrains can be checked without loading the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from mjx_landing.config import paths, registry
from mjx_landing.config.files import read_toml
from mjx_landing.config.validate import is_finite, is_int
from mjx_landing.errors import InvalidConfig

__all__ = [
    "KINDS",
    "LAYOUTS",
    "MAX_SEVERITY",
    "PRESETS",
    "PRESET_DIR",
    "TerrainPreset",
    "list_presets",
    "load_preset",
    "load_with_overrides",
]

PRESET_DIR = paths.terrains_dir()
KINDS = ("tiles", "obstacle", "flat")
LAYOUTS = ("footstep", "grid")
#: Highest landing number a preset may name: far above any plan (sweeps walk at most 200
#: steps), so that a typo is a sentence, not an allocation.
MAX_LANDINGS = 1000
MAX_SEVERITY = 10.0
"""Largest accepted `TerrainPreset.severity`."""

_COMMON_KEYS = (
    "name",
    "kind",
    "description",
    "severity",
    "tile_length",
    "tile_width",
    "tile_thickness",
)
_KIND_KEYS = {
    "tiles": (
        "height_range",
        "tilt_range_deg",
        "first_footstep",
        "n_footsteps",
        "layout",
        "grid_margin",
    ),
    "obstacle": ("footstep", "height", "height_range", "offset_range"),
    "flat": (),
}


@dataclass(frozen=True)
class TerrainPreset:
    """One terrain family (lengths m, angles deg); a TOML file in ``terrains/`` holds one.

    Landings are numbered from 1 (the first swing's touchdown); the two initial feet never
    get a tile. Sizes are full sizes of the box (not MuJoCo half sizes).

    ``severity`` scales the same ground continuously: every trial draws the same random
    numbers whatever the severity, and its tile heights and tilt angles (the obstacle's
    height) are multiplied by it, so 0 is flat ground and 1 the preset's ranges as given.
    The range checks (tilt below 45 deg, tiles thick enough) apply to the scaled ranges.
    """

    name: str
    """Preset name; part of the random stream of every trial (`sample_terrain`)."""
    kind: str = "tiles"
    """'tiles' (random tiles), 'obstacle' (one flat raised tile), 'flat'."""
    height_range: tuple[float, float] = (0.0, 0.0)
    """m, (min, max) of the tile top height above the floor ('tiles'), or of the
    obstacle's ('obstacle', instead of a fixed ``height``; the default (0, 0) there means
    the fixed ``height``), uniform per trial, before ``severity`` scales it."""
    tilt_range_deg: tuple[float, float] = (0.0, 0.0)
    """deg, (min, max) of |tilt| about x and about y, drawn independently with a random
    sign ('tiles'), uniform in magnitude, before ``severity`` scales it."""
    first_footstep: int = 3
    """First landing (1-based) on the uneven section ('tiles')."""
    n_footsteps: int = 6
    """Number of consecutive landings on the uneven section ('tiles'); default landings
    3..8 of 10."""
    layout: str = "footstep"
    """'footstep': one tile centred under each landing of the uneven section; 'grid': a
    field of abutting tile_length x tile_width tiles over those landings and both lanes,
    whatever the footstep plan, its origin shifted at random per trial ('tiles')."""
    grid_margin: tuple[float, float] = (0.12, 0.16)
    """m, (x, y): how far the grid reaches at least beyond the planned sole centres of its
    landings (the random shift of the grid adds up to one cell); the default covers the
    planned soles and their corner spheres in x and |y| <= 0.25 m for the default lanes
    (layout 'grid')."""
    footstep: int = 5
    """Landing (1-based) on the obstacle ('obstacle'); default mid-path of 10 landings."""
    height: float = 0.01
    """m, obstacle top height above the floor ('obstacle'), no tilt (Fig. 5: 1 cm), before
    ``severity`` scales it; unused where ``height_range`` is given."""
    offset_range: tuple[float, float] = (0.0, 0.0)
    """m, (min, max) of the obstacle's shift along x from its footstep, uniform per trial
    ('obstacle'; not scaled by ``severity``); within +-tile_length / 2, so that the
    planned sole centre stays over the tile."""
    severity: float = 1.0
    """Factor on every tile height and tilt angle (0 flat, 1 as given, at most
    `MAX_SEVERITY`); the random draws of a trial do not depend on it."""
    tile_length: float = 0.30
    """m, tile size along x: centred on the footstep (the sole is 0.22 m long), or the
    grid's cell length."""
    tile_width: float = 0.18
    """m, tile size along y: centred on the footstep's lane (the sole is 0.12 m wide), or
    the grid's cell width."""
    tile_thickness: float = 0.10
    """m, full box thickness; the bottom must stay under the floor when raised and tilted
    (`min_thickness`)."""
    description: str = ""
    """Free text."""

    def __post_init__(self) -> None:
        def fail(field: str, msg: str) -> None:
            raise InvalidConfig(f"field '{field}' = {getattr(self, field)!r} {msg}.")

        if not (isinstance(self.name, str) and self.name.strip()):
            fail("name", "must be a non-empty string")
        if self.kind not in KINDS:
            fail("kind", f"is unknown; use one of {', '.join(map(repr, KINDS))}")
        if self.layout not in LAYOUTS:
            fail("layout", f"is unknown; use one of {', '.join(map(repr, LAYOUTS))}")
        if self.layout == "grid" and self.kind != "tiles":
            fail("layout", "needs kind 'tiles' (only random tiles come as a grid)")
        if not isinstance(self.description, str):
            fail("description", "must be a string")
        if not (is_finite(self.severity) and 0.0 <= self.severity <= MAX_SEVERITY):
            fail("severity", f"must be a finite number from 0 to {MAX_SEVERITY:g}")
        object.__setattr__(self, "severity", float(self.severity))
        for f, unit in (("height_range", "m"), ("tilt_range_deg", "deg"), ("grid_margin", "m")):
            v = getattr(self, f)
            ok = (
                isinstance(v, tuple | list)
                and len(v) == 2
                and all(is_finite(x) and x >= 0.0 for x in v)
                and (f == "grid_margin" or v[0] <= v[1])
            )
            if not ok and f == "grid_margin":
                fail(f, "must be [x, y] in m, both >= 0")
            if not ok:
                fail(f, f"must be [min, max] in {unit} with 0 <= min <= max")
            object.__setattr__(self, f, (float(v[0]), float(v[1])))
        if self.tilt_range_deg[1] >= 45.0:
            fail("tilt_range_deg", "must stay below 45 deg")
        if self.max_tilt_deg >= 45.0:
            fail(
                "severity",
                f"scales the largest tilt {self.tilt_range_deg[1]:g} deg to "
                f"{self.max_tilt_deg:g} deg; keep severity x the largest tilt below 45 deg",
            )
        for f in ("first_footstep", "n_footsteps", "footstep"):
            v = getattr(self, f)
            if not (is_int(v) and 1 <= v <= MAX_LANDINGS):
                fail(
                    f,
                    f"must be an integer within 1..{MAX_LANDINGS} (landings are numbered from 1)",
                )
        for f in ("height", "tile_length", "tile_width", "tile_thickness"):
            v = getattr(self, f)
            if not is_finite(v):
                fail(f, "must be a finite number")
            object.__setattr__(self, f, float(v))
        if not self.height >= 0.0:
            fail("height", "must be >= 0 (m above the floor)")
        for f in ("tile_length", "tile_width", "tile_thickness"):
            if not getattr(self, f) > 0.0:
                fail(f, "must be positive (m)")
        v = self.offset_range
        if not (
            isinstance(v, tuple | list) and len(v) == 2 and all(is_finite(x) for x in v)
        ) or not (v[0] <= v[1]):
            fail("offset_range", "must be [min, max] in m with min <= max")
        object.__setattr__(self, "offset_range", (float(v[0]), float(v[1])))
        if self.kind != "obstacle" and self.offset_range != (0.0, 0.0):
            fail("offset_range", "needs kind 'obstacle' (only the obstacle shifts per trial)")
        if max(map(abs, self.offset_range)) > 0.5 * self.tile_length:
            fail(
                "offset_range",
                f"must stay within +-tile_length / 2 = +-{0.5 * self.tile_length:g} m, so that "
                f"the planned sole centre stays over the obstacle",
            )
        if self.kind != "flat" and self.tile_thickness < self.min_thickness():
            fail(
                "tile_thickness",
                f"is too thin: a raised, tilted tile's bottom would lift off the floor at "
                f"severity {self.severity:g}; make it at least {self.min_thickness():.4f} m",
            )

    @property
    def n_tiles(self) -> int:
        """Number of tiles (static for the preset) of the footstep layout, the obstacle and
        flat ground; a grid's depends on the plan (`tile_layout`)."""
        if self.layout == "grid":
            raise InvalidConfig(
                f"preset {self.name!r} has a grid layout whose tile count depends on the gait "
                f"plan; read it from tile_layout(preset, footstep_pos, footstep_foot)."
            )
        return {"tiles": self.n_footsteps, "obstacle": 1, "flat": 0}[self.kind]

    @property
    def landings(self) -> tuple[int, ...]:
        """1-based landing numbers on the uneven section (each under a tile of the footstep
        layout; the grid covers them), in order."""
        if self.kind == "tiles":
            return tuple(range(self.first_footstep, self.first_footstep + self.n_footsteps))
        if self.kind == "obstacle":
            return (self.footstep,)
        return ()

    @property
    def random_height(self) -> bool:
        """Whether the obstacle draws its height from ``height_range`` per trial (kind
        'obstacle' with a range other than the default (0, 0)), not the fixed ``height``."""
        return self.kind == "obstacle" and self.height_range != (0.0, 0.0)

    @property
    def max_tilt_deg(self) -> float:
        """deg, largest |tilt| about x or y a tile can get: severity x the range's max."""
        return self.severity * self.tilt_range_deg[1] if self.kind == "tiles" else 0.0

    @property
    def max_top_height(self) -> float:
        """m, highest tile top-centre height a trial can draw (severity applied)."""
        if self.kind == "obstacle":
            return self.severity * (self.height_range[1] if self.random_height else self.height)
        if self.kind == "flat":
            return 0.0
        return self.severity * self.height_range[1]

    def max_rise(self) -> float:
        """m, highest point any tile's top face can reach (height + tilted corner), with
        ``severity`` applied."""
        if self.kind != "tiles":
            return self.max_top_height
        s = math.sin(math.radians(self.max_tilt_deg))
        return self.max_top_height + 0.5 * (self.tile_length + self.tile_width) * s

    def min_thickness(self) -> float:
        """m, thinnest tile whose bottom face stays under the floor at every draw.

        With the tile rotation ``R_x(tx) R_y(ty)`` a point ``(u, v, w)`` of the tile frame
        (origin at the top-face centre) is at height ``h - cos tx sin ty u + sin tx v + cos
        tx cos ty w``; the highest bottom corner (``w`` = -thickness) is under z = 0 when
        the thickness is at least `max_rise` / cos^2(max tilt).
        """
        c = math.cos(math.radians(self.max_tilt_deg))
        return self.max_rise() / (c * c)


def list_presets() -> list[str]:
    """Names of the packaged presets (``terrains/*.toml``), sorted: what `load_preset`
    takes as a bare name."""
    return registry.list_terrains()


PRESETS: list[str] = list_presets()
"""Names of the packaged presets (``terrains/*.toml``) when the module was imported."""


def load_preset(name_or_path: str | Path) -> TerrainPreset:
    """A preset by packaged name (``'exp1'`` -> ``terrains/exp1.toml``) or by file path.

    Raises `InvalidConfig` naming the file and the field to fix when the file is missing,
    unreadable, not TOML, has an unknown key or an invalid value.
    """
    s = str(name_or_path)
    path = paths.preset_file(name_or_path)
    if not path.is_file():
        known = ", ".join(list_presets()) or "none"
        raise InvalidConfig(
            f"Terrain preset {s!r} not found: there is no file {path} "
            f"(packaged presets: {known}); give a preset name or the path of a .toml file."
        )
    data = read_toml(path, "Terrain preset file")
    if "kind" not in data:
        raise InvalidConfig(
            f"Terrain preset file {path} has no field 'kind'; write kind = \"tiles\", "
            '"obstacle" or "flat" (an empty file is not a terrain).'
        )
    kind = data["kind"]
    if kind not in KINDS:
        raise InvalidConfig(
            f"Terrain preset file {path}: field 'kind' = {kind!r} is unknown; "
            f"use one of {', '.join(map(repr, KINDS))}."
        )
    allowed = _COMMON_KEYS + _KIND_KEYS[kind]
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise InvalidConfig(
            f"Terrain preset file {path}: unknown key(s) {', '.join(unknown)} for kind "
            f"{kind!r}; allowed keys are {', '.join(allowed)}."
        )
    if kind == "obstacle" and "height" in data and "height_range" in data:
        raise InvalidConfig(
            f"Terrain preset file {path} gives both 'height' and 'height_range'; give a fixed "
            "obstacle height or a range to draw it from, not both."
        )
    data.setdefault("name", path.stem)
    try:
        preset = TerrainPreset(**data)
    except InvalidConfig as e:
        raise InvalidConfig(f"Terrain preset file {path}: {e}") from None
    if "height_range" in data and kind == "obstacle" and not preset.random_height:
        raise InvalidConfig(
            f"Terrain preset file {path}: field 'height_range' = [0, 0] draws no height; give "
            "height = 0 for an obstacle level with the floor, or a range with max > 0."
        )
    return preset


def load_with_overrides(ref: str | Path, overrides: dict | None) -> TerrainPreset:
    """A preset by name or path, with field overrides (e.g. {"height_range": [0, 0.02]}),
    checked as the preset's own fields are."""
    preset = load_preset(ref)
    if overrides:
        fields = dict(preset.__dict__)
        for k, v in overrides.items():
            if k not in fields:
                raise InvalidConfig(
                    f"terrain override {k!r} is not a field of preset {preset.name!r}: "
                    f"use one of {', '.join(sorted(fields))}."
                )
            fields[k] = tuple(v) if isinstance(v, list) else v
        preset = type(preset)(**fields)
        if "height" in overrides and preset.random_height:
            raise InvalidConfig(
                f"terrain override 'height' has no effect on preset {preset.name!r}, whose "
                "obstacle height is drawn from height_range; override height_range instead "
                "([h, h] for a fixed height h)."
            )
    return preset
